"""An exponential moving average of the policy's weights: the policy a run evaluates and saves.

PPO's last few updates leave noise in the weights, and the mean of nearby iterates tracks better
than either (docs/results.md, "The mean of two iterates"). Averaging the iterates as training
goes does that at every evaluation, with no extra env-steps. The rollouts and the PPO update
keep the raw weights (the average is not on-policy); the evaluation, the clip re-weighting,
best.pt and the checkpoint's ``policy`` are the average's. The average starts at the weights it
is made from, with no warm-up: from a random policy, 0.95^40 = 13% of a 0.95 average is still
the initial weights after 40 updates.
"""

from __future__ import annotations

import copy
from typing import Generic, TypeVar

import torch
from torch import nn

M = TypeVar("M", bound=nn.Module)


class WeightAverage(Generic[M]):
    """``average <- decay * average + (1 - decay) * weights`` after every update, for every
    floating-point parameter and buffer (the normalisers' statistics too); other tensors are
    copied. It starts at the policy's weights when it is made."""

    def __init__(self, policy: M, decay: float):
        if not 0.0 < decay < 1.0:
            raise ValueError(f"the weight average's decay must lie in (0, 1), got {decay}")
        self.decay = decay
        self.model: M = copy.deepcopy(policy).requires_grad_(False)

    @torch.no_grad()
    def update(self, policy: nn.Module) -> None:
        current = policy.state_dict()
        for key, average in self.model.state_dict().items():
            value = current[key]
            if average.is_floating_point():
                average.lerp_(value, 1.0 - self.decay)  # a deep copy: the same dtypes
            else:
                average.copy_(value)
