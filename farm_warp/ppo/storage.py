"""Rollout storage on the training device: (T, N, ...) tensors filled step by step.

The observations live in one (T, N, D) buffer, the keys side by side in the order given (the
critic's input order, ``ActorCritic.OBS_KEYS``); ``obs[key]`` are views into it. The update then
gathers a minibatch's observations in one indexing of that buffer and the critic reads the rows
as they are, with no per-minibatch concatenation."""

from __future__ import annotations

import math

import torch


class RolloutStorage:
    def __init__(
        self,
        horizon: int,
        num_envs: int,
        obs_shapes: dict[str, tuple[int, ...]],
        action_dim: int,
        device: torch.device,
        dtype: torch.dtype = torch.float32,
    ):
        t, n = horizon, num_envs
        z = lambda *shape, dtype=dtype: torch.zeros(t, n, *shape, dtype=dtype, device=device)  # noqa: E731
        self.obs_shapes = {k: tuple(s) for k, s in obs_shapes.items()}
        self.obs_flat = z(sum(math.prod(s) for s in self.obs_shapes.values()))
        self.obs = split_obs(self.obs_flat, self.obs_shapes)
        self.actions = z(action_dim)
        self.log_probs = z()
        self.values = z()  # raw (de-normalised) value estimates
        self.rewards = z()
        self.dones = z()  # episode ended after this step (terminated or truncated)
        self.truncated = z()
        self.labels = z()  # the actor's auxiliary labels (Actor.label_source), zero where it has none
        self.horizon = t
        self.step = 0

    def add_observation(self, obs: dict[str, torch.Tensor], labels: torch.Tensor | None = None) -> None:
        """Record the observation an action is about to be taken from (before the env overwrites
        it), and the actor's auxiliary labels of this step, if it takes any."""
        for k, v in obs.items():
            self.obs[k][self.step].copy_(v)
        if labels is not None:
            self.labels[self.step].copy_(labels)

    def add_transition(self, actions, log_probs, values, rewards, terminated, truncated) -> None:
        t = self.step
        self.actions[t].copy_(actions)
        self.log_probs[t].copy_(log_probs)
        self.values[t].copy_(values)
        self.rewards[t].copy_(rewards)
        self.truncated[t].copy_(truncated)
        self.dones[t].copy_(terminated | truncated)
        self.step += 1

    def clear(self) -> None:
        self.step = 0

    def flat(self, name: str) -> torch.Tensor:
        return getattr(self, name).flatten(0, 1)

    def flat_obs(self) -> dict[str, torch.Tensor]:
        """The observations by key, (T * N, ...) each: views into ``obs_flat``."""
        return split_obs(self.obs_flat.flatten(0, 1), self.obs_shapes)


def split_obs(flat: torch.Tensor, shapes: dict[str, tuple[int, ...]]) -> dict[str, torch.Tensor]:
    """Views of ``flat`` (..., D) by key, (..., *shape) each, the keys side by side in ``shapes``' order."""
    out, start = {}, 0
    for k, shape in shapes.items():
        size = math.prod(shape)
        out[k] = flat[..., start : start + size].unflatten(-1, shape)
        start += size
    return out
