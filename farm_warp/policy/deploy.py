"""The actor as deployed: raw observations in, deterministic actions out.

The observation normalisers are folded in (their statistics become constants), the critic
and the exploration noise are dropped, and the actor computes its kind's deployed outputs
(``Actor.deployed``: a mixture of experts runs densely, every expert on every row masked by
the dynamic expert assignment, so that the graph has static shapes).
"""

from __future__ import annotations

import copy

import torch
from torch import nn

from farm_warp.policy.actor_critic import OBS_KEYS, ActorCritic


class DeployedActor(nn.Module):
    def __init__(self, policy: ActorCritic):
        super().__init__()
        self.actor = copy.deepcopy(policy.actor).eval()
        self.outputs = type(policy.actor).outputs
        for key in OBS_KEYS:
            norm = policy.obs_norm[key]
            self.register_buffer(f"{key}_mean", norm.mean.detach().clone())
            self.register_buffer(f"{key}_inv_std", torch.rsqrt(norm.var.detach() + norm.eps))
        self.clip = policy.obs_norm[OBS_KEYS[0]].clip

    def _normalize(self, key: str, x: torch.Tensor) -> torch.Tensor:
        return ((x - getattr(self, f"{key}_mean")) * getattr(self, f"{key}_inv_std")).clamp(-self.clip, self.clip)

    def forward(self, self_obs: torch.Tensor, targets: torch.Tensor, terrain: torch.Tensor):
        """(B, 358), (B, K, 433), (B, P*P) -> actions (B, 69) in [-1, 1], then the kind's other
        outputs (a mixture of experts: the number of active experts per row, (B,) int64)."""
        obs = {
            "self": self._normalize("self", self_obs),
            "targets": self._normalize("targets", targets),
            "terrain": self._normalize("terrain", terrain),
        }
        out = self.actor.deployed(obs)
        return out if len(out) > 1 else out[0]
