"""Policy kinds: what an actor provides to the generic code (the ActorCritic, PPO, rollouts,
evaluation, checkpoints, ONNX).

A kind is one file with an :class:`Actor` subclass and one ``register_policy_kind`` line
(policy/config.py, beside the built-in kinds, or in the user's own code). Nothing outside the
kind's file knows what it is: the generic code asks the actor for its auxiliary loss, its
routing counts, its deployed outputs and how it takes a base policy's weights.
"""

from __future__ import annotations

from typing import ClassVar

import torch
from torch import nn

from farm_warp.policy.config import POLICY_KINDS, PolicyConfig
from farm_warp.registry import subclass

ObsShapes = dict[str, tuple[int, ...]]


class Actor(nn.Module):
    """Normalised observations -> action means in [-1, 1] and extras (``aux``), built as
    ``Kind(cfg, obs_shapes, action_dim)``. ``aux["pre_tanh"]`` feeds PPO's bounds loss."""

    # The deployed model's outputs (ONNX): "actions" first, then what deployed() returns after it.
    outputs: ClassVar[tuple[str, ...]] = ("actions",)
    # The statistics auxiliary_loss returns, logged by PPO (names with "loss" go under loss/).
    aux_stats: ClassVar[tuple[str, ...]] = ()
    # The env info (TrackingEnv.info key, one value per env) that the rollout records each step as
    # the rows' labels for auxiliary_loss; None: none recorded (the labels are zeros).
    label_source: ClassVar[str | None] = None
    # The kind a fine-tuning run (--stage farm) starts from; None: this kind is not fine-tuned from a base.
    base_kind: ClassVar[str | None] = None
    # Per-row routing choices the actor reports (route()), counted in rollouts and evaluations and
    # logged as <route_name>_<k>; 0: none.
    routes: int = 0
    route_name: ClassVar[str] = "route"

    def forward(self, obs: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict]:
        raise NotImplementedError

    def frozen_features(self, obs: dict[str, torch.Tensor]) -> dict[str, torch.Tensor] | None:
        """The part of the forward that no training step changes (a frozen base's outputs), per
        row. PPO computes it once per update, instead of once per minibatch and epoch, and passes
        it back as ``forward(obs, frozen)``: a kind that returns something here takes that
        argument. None (the default): every parameter the forward uses trains."""
        return None

    @classmethod
    def dynamic_shapes(cls, cfg: PolicyConfig) -> str | None:
        """Why this kind's forward, built with ``cfg``, changes its shapes from call to call (which
        ppo.compile cannot compile); None when every call of a batch size has the same shapes."""
        return None

    def auxiliary_loss(self, aux: dict, labels: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """A loss PPO adds to the actor's (already weighted), and its statistics (``aux_stats``),
        from this minibatch's ``aux`` and its rows' ``labels`` (the env info ``label_source``
        names, recorded during the rollout; zeros without one); none by default."""
        zero = torch.zeros((), device=labels.device)
        return zero, zero.new_zeros(len(self.aux_stats))

    def route(self, aux: dict) -> torch.Tensor:
        """Each row's routing choice in [0, routes) (with ``routes`` > 0)."""
        raise NotImplementedError(f"{type(self).__name__} reports no routes")

    def deployed(self, obs: dict[str, torch.Tensor]) -> tuple[torch.Tensor, ...]:
        """The outputs a deployed model computes (``outputs``), with static shapes for export."""
        return (self(obs)[0],)

    def base_module(self) -> nn.Module:
        """The module that takes a ``base_kind`` policy's actor weights when fine-tuning starts."""
        raise NotImplementedError(f"{type(self).__name__} is not fine-tuned from a base policy")

    def after_base_loaded(self) -> None:  # noqa: B027  (most kinds need nothing)
        """Called once a base policy's weights are in ``base_module()``."""


def actor_class(name: str) -> type[Actor]:
    if name not in POLICY_KINDS:
        raise ValueError(f"PolicyConfig.kind must be one of {', '.join(POLICY_KINDS)}, got {name!r}")
    return subclass(POLICY_KINDS[name], Actor, f"policy kind {name!r}")


def build_actor(cfg: PolicyConfig, obs_shapes: ObsShapes, action_dim: int) -> Actor:
    return actor_class(cfg.kind)(cfg, obs_shapes, action_dim)
