"""In-house PPO: rollout storage, GAE, clipped losses; the actor adds its own auxiliary loss."""

from farm_warp.ppo.config import PPOConfig
from farm_warp.ppo.ppo import PPO
from farm_warp.ppo.storage import RolloutStorage

__all__ = ["PPO", "PPOConfig", "RolloutStorage"]
