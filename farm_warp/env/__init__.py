"""The batched motion-tracking environment."""

from farm_warp.env.config import EnvConfig, RewardConfig
from farm_warp.env.terrain import TerrainConfig
from farm_warp.env.tracking_env import SELF_DIM, TARGET_DIM, TrackingEnv

__all__ = ["EnvConfig", "RewardConfig", "SELF_DIM", "TARGET_DIM", "TerrainConfig", "TrackingEnv"]
