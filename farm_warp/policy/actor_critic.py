"""Actor (FC tracker or residual MoE) + critic + observation and value normalisers."""

from __future__ import annotations

import math

import torch
from torch import nn

from farm_warp.policy.config import PolicyConfig
from farm_warp.policy.layers import Normalizers, RunningNorm, mlp
from farm_warp.policy.moe import ResidualMoETracker, check_keys, load_strict
from farm_warp.policy.tracker import FCTracker

OBS_KEYS = ("self", "targets", "terrain")


class ActorCritic(nn.Module):
    """``obs_shapes``: {"self": (358,), "targets": (K, 433), "terrain": (P*P,)}."""

    actor: FCTracker | ResidualMoETracker
    log_std: torch.Tensor

    def __init__(self, cfg: PolicyConfig, obs_shapes: dict[str, tuple[int, ...]], action_dim: int, moe: bool = False):
        super().__init__()
        cfg.validate()
        self.cfg = cfg
        self.obs_shapes = {k: tuple(obs_shapes[k]) for k in OBS_KEYS}
        k, target_dim = self.obs_shapes["targets"]
        self.obs_norm = Normalizers(
            {
                "self": RunningNorm(self.obs_shapes["self"]),
                "targets": RunningNorm((target_dim,)),  # one set of statistics shared by the K frames
                "terrain": RunningNorm(self.obs_shapes["terrain"]),
            }
        )
        base = FCTracker(cfg, self.obs_shapes["self"][0], target_dim, k, self.obs_shapes["terrain"][0], action_dim)
        self.actor = ResidualMoETracker(cfg, base) if moe else base
        flat = sum(math.prod(s) for s in self.obs_shapes.values())
        self.critic = mlp(flat, cfg.critic_hidden, 1)
        self.value_norm = RunningNorm(())
        self.register_buffer("log_std", torch.full((action_dim,), cfg.log_std))
        self.is_moe = moe

    # ------------------------------------------------------------------ inference
    def normalize(self, obs: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        return {k: self.obs_norm[k](obs[k]) for k in OBS_KEYS}

    def update_normalizers(self, obs: dict[str, torch.Tensor], dist=None) -> None:
        for k in OBS_KEYS:
            self.obs_norm[k].update(obs[k], dist)

    def actor_mean(self, norm_obs: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict]:
        return self.actor(norm_obs)

    def value(self, norm_obs: dict[str, torch.Tensor]) -> torch.Tensor:
        """Normalised value estimate (B,)."""
        flat = torch.cat([norm_obs[k].flatten(1) for k in OBS_KEYS], dim=1)
        return self.critic(flat).squeeze(-1)

    def distribution(self, mean: torch.Tensor) -> torch.distributions.Normal:
        return torch.distributions.Normal(mean.float(), self.log_std.exp().expand_as(mean), validate_args=False)

    @torch.no_grad()
    def act(self, obs: dict[str, torch.Tensor], deterministic: bool = False, generator: torch.Generator | None = None):
        """Actions, their log-probabilities, normalised values and the actor's extras (router outputs)."""
        norm = self.normalize(obs)
        mean, aux = self.actor_mean(norm)
        mean = mean.float()
        if deterministic:
            actions = mean
        else:
            noise = torch.randn(mean.shape, device=mean.device, generator=generator)
            actions = mean + self.log_std.exp() * noise
        log_prob = self.distribution(mean).log_prob(actions).sum(-1)
        return actions, log_prob, self.value(norm).float(), aux

    # ------------------------------------------------------------------ training
    def trainable_actor_parameters(self) -> list[nn.Parameter]:
        return [p for p in self.actor.parameters() if p.requires_grad]

    def freeze_base(self) -> None:
        """FARM fine-tuning: the base's input MLPs and transformer stay fixed; its output MLP,
        the experts and the router learn. The observation statistics stay the base's."""
        if not isinstance(self.actor, ResidualMoETracker):
            raise ValueError("freeze_base applies to a MoE policy")
        base = self.actor.base
        for module in (base.tokenizer, base.transformer):
            for p in module.parameters():
                p.requires_grad_(False)

    def load_base(self, state: dict[str, torch.Tensor]) -> None:
        """Load a base (non-MoE) policy's weights strictly: every key must match, or the error
        names the missing, unexpected and mis-shaped ones. A MoE policy takes them as its
        ``actor.base`` and copies the base transformer into its experts."""
        if not isinstance(self.actor, ResidualMoETracker):
            load_strict(self, state, "the base checkpoint")
            return
        mapped = {("actor.base." + k[len("actor.") :] if k.startswith("actor.") else k): v for k, v in state.items()}
        own = self.state_dict()
        base_part = {k: v for k, v in own.items() if not k.startswith(("actor.experts.", "actor.router."))}
        check_keys(base_part, mapped, "the base checkpoint")
        own.update(mapped)
        self.load_state_dict(own, strict=True)
        self.actor.refresh_experts()
