"""The reward terms, one registered entry each: the Warp function that measures the term (its
error or penalty e for env i), its default ``Term`` (how e counts, and its weight), an optional
torch reference of the measure, and a line saying what it measures. The reward table
(``RewardConfig``), checkpoint loading, the fused reward kernel (kernels/rewards.py) and the tests'
torch reference all read this registry, so a plugin adds a term with one registration and no
edit of the package (docs/extending.md). Warp-free: the configs import it."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any


@dataclass
class Term:
    """How a reward term's measure e counts: ``weight * exp(-scale * e)``, or with no scale the
    penalty ``-weight * min(e, cap)``; zero for an episode's first ``free_steps`` steps."""

    weight: float
    scale: float | None = None
    free_steps: int = 0
    # A penalty's bound per env and step (None: unbounded). A few envs whose physics blows up can
    # otherwise outweigh every other env's reward in the batch (docs/recipe.md, "PD control").
    cap: float | None = None


def term(weight: float, scale: float | None = None, free_steps: int = 0, cap: float | None = None):
    """A dataclass field holding ``Term(weight, scale, free_steps, cap)``."""
    return field(default_factory=lambda: Term(weight, scale, free_steps, cap))


@dataclass(frozen=True)
class RewardTerm:
    """One registered term. ``measure``: a Warp function ``(i: int, s: TrackingState) -> float``,
    or "module:function" imported when a kernel is built. ``reference``: an optional torch
    function of the same measure, ``(state: dict[str, torch.Tensor]) -> (N,)`` (the keys of
    ``torch_state`` in tests/torch_reference.py), which the tests compare the kernel against."""

    name: str
    measure: Any
    default: Term
    doc: str = ""
    reference: Callable | None = None


REWARD_TERMS: dict[str, RewardTerm] = {}  # by name, in the reward table's order


def register_reward_term(
    name: str, measure: Any, default: Term, doc: str = "", reference: Callable | None = None
) -> RewardTerm:
    """Add a term to the reward table (after the terms registered before it). Registering a name
    again replaces its entry in place."""
    if not name.isidentifier():
        raise ValueError(f"reward term {name!r} must be an identifier (it is a --set env.reward.<name> key)")
    if not isinstance(default, Term):
        raise TypeError(f"reward term {name!r}: default must be a Term, got {type(default).__name__}")
    entry = RewardTerm(name, measure, default, doc, reference)
    REWARD_TERMS[name] = entry
    return entry


def unregister_reward_term(name: str) -> None:
    """Remove a term (a test's own registration, say); unknown names are an error."""
    if name not in REWARD_TERMS:
        raise KeyError(f"no reward term {name!r} is registered")
    del REWARD_TERMS[name]


def reward_term(name: str, default: Term, doc: str = "", reference: Callable | None = None):
    """Decorator form of :func:`register_reward_term` for a Warp function:
    ``@reward_term("action_rate", Term(0.02))`` above ``@wp.func``."""

    def register(func):
        register_reward_term(name, func, default, doc or (func.__doc__ or "").strip().split("\n")[0], reference)
        return func

    return register


_RW = "farm_warp.kernels.rewards:"
register_reward_term("pos", _RW + "body_position_error", Term(0.5, 100.0), "body positions, mean squared error, m^2")
register_reward_term("rot", _RW + "body_rotation_error", Term(0.3, 10.0), "body rotation angles, rad^2")
register_reward_term("vel", _RW + "body_velocity_error", Term(0.1, 0.5), "body linear velocities, (m/s)^2")
register_reward_term(
    "ang_vel", _RW + "body_angular_velocity_error", Term(0.1, 0.1), "body angular velocities, (rad/s)^2"
)
register_reward_term("root_height", _RW + "root_height_error", Term(0.2, 100.0), "the root's height, m^2")
# Off while PD settles after a reset; at most 0.2 a step (20 kW, beyond which the corpus holds only
# physics blow-ups: docs/results.md).
register_reward_term("power", _RW + "pd_power", Term(1e-5, free_steps=5, cap=2e4), "PD power, sum |tau qd|, W")
