"""The physics engine seam: what an engine that steps the humanoid worlds provides.

An engine is one file with a :class:`PhysicsEngine` subclass, and one ``register_engine`` line
(articulation/config.py, beside the built-in engines, or in the user's own code before the
worlds are built). ``HumanoidWorlds`` owns the Newton model, the two state buffers, the controls
and the PD law; the engine turns one control step's PD targets into the state at the step's end.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from farm_warp.articulation.config import ENGINES, SimConfig
from farm_warp.registry import subclass

if TYPE_CHECKING:
    import warp as wp

    from farm_warp.articulation.step_graph import Segment


@dataclass(frozen=True)
class EngineContext:
    """What the worlds hand their engine. ``states[0]`` holds the worlds' state between control
    steps (the arrays every other part reads); ``states[1]`` is the engine's to use within one."""

    model: Any  # newton.Model: every world, one articulation each, worlds contiguous
    config: SimConfig
    num_worlds: int
    states: tuple[Any, Any]  # (newton.State, newton.State)
    control: Any  # newton.Control: joint_target_q holds this step's PD targets
    targets: wp.array  # (N, 69) this step's PD targets
    pd_torques: Callable[[Any], None]  # one substep's PD torques (and power) from a state
    root_com: Any  # wp.vec3: the root body's centre of mass in its frame
    coords_per_world: int  # joint_q entries per world: free joint (7) + hinges
    dofs_per_world: int  # joint_qd entries per world: free joint (6) + hinges


class PhysicsEngine(ABC):
    """Steps the worlds' physics for one control step, as :class:`Segment`s (Warp launches that a
    graph may capture, or host calls between them)."""

    def __init__(self, ctx: EngineContext) -> None:
        self.ctx = ctx

    @abstractmethod
    def segments(self) -> list[Segment]:
        """One control step after the PD targets are set: ``config.substeps`` physics substeps,
        ``pd_torques`` called once per substep, leaving in ``states[0]`` the joint state and the
        body poses and COM velocities at the step's end."""

    def persistent_arrays(self) -> dict[str, wp.array]:
        """Solver state carried from one control step to the next (a warm start), which a
        checkpoint must keep to continue exactly; none by default."""
        return {}

    def restart(self, mask: wp.array) -> None:  # noqa: B027  (an engine with no carried state needs none)
        """Clear the carried solver state of the worlds in ``mask`` (N + 1 bools, Newton's global
        slot last) after their state was written."""


def engine_class(name: str) -> type[PhysicsEngine]:
    """The engine class registered as ``name`` (imported on first use)."""
    return subclass(ENGINES[name].target, PhysicsEngine, f"engine {name!r}")
