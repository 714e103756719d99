"""Actor (of the config's policy kind) + critic + observation and value normalisers."""

from __future__ import annotations

import math

import torch
from torch import nn

from farm_warp.policy.config import PolicyConfig
from farm_warp.policy.kinds import Actor, build_actor
from farm_warp.policy.layers import Normalizers, RunningNorm, mlp

OBS_KEYS = ("self", "targets", "terrain")


class ActorCritic(nn.Module):
    """``obs_shapes``: {"self": (358,), "targets": (K, 433), "terrain": (P*P,)}; the actor is
    ``cfg.kind``'s (policy/kinds.py)."""

    actor: Actor
    log_std: torch.Tensor

    def __init__(self, cfg: PolicyConfig, obs_shapes: dict[str, tuple[int, ...]], action_dim: int):
        super().__init__()
        cfg.validate()
        self.cfg = cfg
        self.obs_shapes = {k: tuple(obs_shapes[k]) for k in OBS_KEYS}
        _, target_dim = self.obs_shapes["targets"]
        self.obs_norm = Normalizers(
            {
                "self": RunningNorm(self.obs_shapes["self"]),
                "targets": RunningNorm((target_dim,)),  # one set of statistics shared by the K frames
                "terrain": RunningNorm(self.obs_shapes["terrain"]),
            }
        )
        self.actor = build_actor(cfg, self.obs_shapes, action_dim)
        flat = sum(math.prod(s) for s in self.obs_shapes.values())
        self.critic = mlp(flat, cfg.critic_hidden, 1)
        self.value_norm = RunningNorm(())
        self.register_buffer("log_std", torch.full((action_dim,), cfg.log_std))

    # ------------------------------------------------------------------ inference
    def normalize(self, obs: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        return {k: self.obs_norm[k](obs[k]) for k in OBS_KEYS}

    @torch.no_grad()
    def normalize_flat(self, flat: torch.Tensor) -> torch.Tensor:
        """``normalize`` of observations laid side by side in ``OBS_KEYS`` order, (B, D): each
        column by its own key's statistics (the targets' repeated for each of the K frames), the
        same numbers as ``normalize`` key by key, into one new (B, D) tensor."""
        pieces: dict[str, list[torch.Tensor]] = {"mean": [], "var": [], "eps": [], "clip": []}
        for k in OBS_KEYS:
            norm, repeat = self.obs_norm[k], math.prod(self.obs_shapes[k]) // self.obs_norm[k].mean.numel()
            pieces["mean"].append(norm.mean.flatten().repeat(repeat))
            pieces["var"].append(norm.var.flatten().repeat(repeat))
            pieces["eps"].append(norm.var.new_full((norm.var.numel() * repeat,), norm.eps))
            pieces["clip"].append(norm.var.new_full((norm.var.numel() * repeat,), norm.clip))
        mean, var, eps, clip = (torch.cat(v) for v in pieces.values())
        if flat.shape[-1] != mean.numel():
            raise ValueError(f"flat observations of width {flat.shape[-1]}, expected {mean.numel()} ({OBS_KEYS})")
        std = torch.sqrt(var + eps)  # in the statistics' precision, as RunningNorm.forward
        out = flat - mean.to(flat.dtype)
        out.div_(std.to(flat.dtype))
        clip = clip.to(flat.dtype)
        return torch.clamp(out, -clip, clip, out=out)

    def update_normalizers(self, obs: dict[str, torch.Tensor], dist=None) -> None:
        for k in OBS_KEYS:
            self.obs_norm[k].update(obs[k], dist)

    def actor_mean(self, norm_obs: dict[str, torch.Tensor], frozen: dict | None = None) -> tuple[torch.Tensor, dict]:
        """``frozen``: the actor's ``frozen_features`` of these rows, computed earlier (or None)."""
        return self.actor(norm_obs) if frozen is None else self.actor(norm_obs, frozen)

    def value(self, norm_obs: dict[str, torch.Tensor]) -> torch.Tensor:
        """Normalised value estimate (B,)."""
        return self.value_flat(torch.cat([norm_obs[k].flatten(1) for k in OBS_KEYS], dim=1))

    def value_flat(self, norm_flat: torch.Tensor) -> torch.Tensor:
        """``value`` of normalised observations laid side by side in ``OBS_KEYS`` order, (B, D)."""
        return self.critic(norm_flat).squeeze(-1)

    def distribution(self, mean: torch.Tensor) -> torch.distributions.Normal:
        return torch.distributions.Normal(mean.float(), self.log_std.exp().expand_as(mean), validate_args=False)

    def exploration_noise(self, rows: int, generator: torch.Generator | None = None) -> torch.Tensor:
        """Standard normal noise for ``rows`` actions, drawn from ``generator``."""
        return torch.randn((rows, self.log_std.numel()), device=self.log_std.device, generator=generator)

    @torch.no_grad()
    def act(self, obs: dict[str, torch.Tensor], deterministic: bool = False, generator: torch.Generator | None = None):
        """Actions, their log-probabilities, normalised values and the actor's extras (``aux``)."""
        noise = None if deterministic else self.exploration_noise(obs["self"].shape[0], generator)
        return self.act_with_noise(obs, noise)

    def act_with_noise(self, obs: dict[str, torch.Tensor], noise: torch.Tensor | None):
        """``act`` with its noise given (None: the means): no random draws, so that it compiles
        whole (``PPOConfig.compile_rollout``)."""
        norm = self.normalize(obs)
        mean, aux = self.actor_mean(norm)
        mean = mean.float()
        actions = mean if noise is None else mean + self.log_std.exp() * noise
        log_prob = self.distribution(mean).log_prob(actions).sum(-1)
        return actions, log_prob, self.value(norm).float(), aux

    # ------------------------------------------------------------------ training
    def trainable_actor_parameters(self) -> list[nn.Parameter]:
        return [p for p in self.actor.parameters() if p.requires_grad]
