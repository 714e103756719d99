"""Policies: the kinds (the FC transformer tracker, FARM's residual MoE), the critic, policy files."""

from farm_warp.policy.actor_critic import ActorCritic
from farm_warp.policy.config import MoEConfig, PolicyConfig, register_policy_kind
from farm_warp.policy.files import BaseWeightsError
from farm_warp.policy.kinds import Actor
from farm_warp.policy.moe import dea_assignment, speed_labels

__all__ = [
    "Actor",
    "ActorCritic",
    "BaseWeightsError",
    "MoEConfig",
    "PolicyConfig",
    "dea_assignment",
    "register_policy_kind",
    "speed_labels",
]
