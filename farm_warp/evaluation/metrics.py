"""Tracking metrics on trajectories of body positions (..., 24, 3), in metres, beside the
per-step MPJPE that the reward kernel measures (kernels/rewards.py).

Velocity / acceleration error: mean over bodies of the difference between first / second time
differences of sim and ref (per frame, so m/frame and m/frame^2). Time is the first dimension
of a trajectory."""

from __future__ import annotations

import torch


def velocity_error(sim: torch.Tensor, ref: torch.Tensor) -> torch.Tensor:
    """(T, ..., 24, 3) -> (T - 1, ...)."""
    return ((sim[1:] - sim[:-1]) - (ref[1:] - ref[:-1])).norm(dim=-1).mean(dim=-1)


def acceleration_error(sim: torch.Tensor, ref: torch.Tensor) -> torch.Tensor:
    """(T, ..., 24, 3) -> (T - 2, ...)."""
    acc = lambda x: x[2:] - 2 * x[1:-1] + x[:-2]  # noqa: E731
    return (acc(sim) - acc(ref)).norm(dim=-1).mean(dim=-1)


def relative_change(new: float, old: float) -> float:
    """(new - old) / |old|, the paper's "(+3.0%)" columns; nan where old is 0."""
    return (new - old) / abs(old) if old != 0 else float("nan")
