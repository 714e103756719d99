"""In-house PPO: rollout storage, GAE, clipped losses, FARM's router loss."""

from farm_warp.ppo.config import PPOConfig
from farm_warp.ppo.ppo import PPO, UpdateStats
from farm_warp.ppo.storage import RolloutStorage

__all__ = ["PPO", "PPOConfig", "RolloutStorage", "UpdateStats"]
