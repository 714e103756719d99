"""Simulation settings of the humanoid worlds, and the registry of the engines that step them
(a plain module: the command lines list the engines before Warp loads; the engines' interface is
articulation/engine.py)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal


@dataclass(frozen=True)
class EngineEntry:
    name: str
    target: str | type  # "module:Class" (imported on first use) or the PhysicsEngine subclass
    help: str  # for --physics: what it is and where it runs
    devices: tuple[str, ...] = ("cpu", "cuda")  # device kinds it runs on


ENGINES: dict[str, EngineEntry] = {}


def register_engine(name: str, target: str | type, help: str, devices: tuple[str, ...] = ("cpu", "cuda")) -> None:
    """Make ``name`` a value of ``SimConfig.physics`` and of every ``--physics`` flag."""
    if name == "auto" or not name.isidentifier():
        raise ValueError(f"engine name {name!r} must be an identifier other than 'auto'")
    ENGINES[name] = EngineEntry(name, target, help, tuple(devices))


register_engine(
    "mujoco_warp",
    "farm_warp.articulation.mujoco_warp:MuJoCoWarpEngine",
    "MuJoCo Warp, in Warp kernels on cuda or cpu",
)
register_engine(
    "mujoco_c",
    "farm_warp.articulation.mujoco_c:MuJoCoCEngine",
    "MuJoCo's C engine, cpu only: many worlds across threads, several times faster there",
    devices=("cpu",),
)

AUTO_ENGINES = {"cuda": "mujoco_warp", "cpu": "mujoco_c"}  # what physics "auto" runs on each device


def physics_names() -> tuple[str, ...]:
    """The values of ``SimConfig.physics``: auto and every registered engine."""
    return ("auto", *ENGINES)


def engine_phrase(physics: str, device: str) -> str:
    """The engine a setting runs on ``device``, as the commands print it: "mujoco_c (auto on cpu)"."""
    engine = resolve_physics(physics, str(device).startswith("cuda"))
    return f"{engine} (auto on {str(device).split(':')[0]})" if physics == "auto" else engine


def device_name_problem(device: object) -> str | None:
    """Why ``device`` is no device name ('cpu', 'cuda' or 'cuda:N'), or None: checked before
    Warp loads (the CLIs) and when the worlds are built."""
    if isinstance(device, str) and (device in ("cpu", "cuda") or (device.startswith("cuda:") and device[5:].isdigit())):
        return None
    return f"unknown device {device!r}: use 'cpu', 'cuda' or 'cuda:N'"


def resolve_physics(physics: str, on_cuda: bool) -> str:
    """The engine ``physics`` names on this device. ``auto``: AUTO_ENGINES' choice, the faster
    engine on each (docs/benchmarks.md; on a CPU the two give the same trajectories to under 1e-6 m
    per control step, docs/results.md, "Sim2sim"). An engine that cannot run on the device is
    refused by name."""
    names = physics_names()
    if physics not in names:
        raise ValueError(f"SimConfig.physics must be one of {', '.join(names)}, got {physics!r}")
    kind = "cuda" if on_cuda else "cpu"
    if physics == "auto":
        return AUTO_ENGINES[kind]
    entry = ENGINES[physics]
    if kind not in entry.devices:
        others = [n for n, e in ENGINES.items() if kind in e.devices]
        raise ValueError(
            f"SimConfig.physics {physics!r} ({entry.help}) does not run on {kind}; use {' or '.join(map(repr, others))}"
        )
    return physics


@dataclass
class SimConfig:
    """Physics and PD settings. Defaults: 30 Hz control, 120 Hz physics, the faster engine of the device."""

    # The engine that steps the worlds, by its registered name (ENGINES above): mujoco_warp, mujoco_c,
    # or auto (AUTO_ENGINES: the faster one on each device).
    physics: str = "auto"
    cpu_threads: int = 0  # mujoco_c: threads that step the worlds (0: the thread policy, farm_warp/threads.py)
    control_hz: float = 30.0
    substeps: int = 4  # physics steps per control step (4: 120 Hz); must be even (state double-buffering)
    pd_mode: Literal["implicit", "explicit"] = "implicit"  # see farm_warp/kernels/pd.py
    gain_scale: float = 1.0  # multiplies every kp and kd (0 = limp)
    action_scale: float = math.pi  # q* = action_offset + action_scale * a
    action_offset: float = 0.0
    self_collisions: bool = True  # parent/child and zero-pose-overlapping pairs are always excluded
    contact_gap: float = 0.02  # m; contacts are detected this far before touching
    friction: float = 1.0
    # MuJoCo solver (mjlab's settings; ProtoMotions uses iterations 100, ls 50, impratio 10).
    solver: Literal["newton", "cg"] = "newton"
    integrator: Literal["implicitfast", "euler", "implicit"] = "implicitfast"
    cone: Literal["pyramidal", "elliptic"] = "pyramidal"
    iterations: int = 10
    ls_iterations: int = 20
    impratio: float = 1.0
    njmax: int = 256  # constraint rows per world
    nconmax: int = 64  # contacts per world
    use_graph: bool = True  # capture the control step (CUDA graph on cuda, Warp CPU graph on cpu)

    @property
    def physics_dt(self) -> float:
        return 1.0 / (self.control_hz * self.substeps)

    @property
    def control_dt(self) -> float:
        return 1.0 / self.control_hz

    def validate(self) -> None:
        if self.substeps < 2 or self.substeps % 2:
            raise ValueError(
                f"SimConfig.substeps must be even and >= 2 (state buffers swap each substep), got {self.substeps}"
            )
        if self.control_hz <= 0:
            raise ValueError(f"SimConfig.control_hz must be positive, got {self.control_hz}")
        if self.pd_mode not in ("implicit", "explicit"):
            raise ValueError(f"SimConfig.pd_mode must be 'implicit' or 'explicit', got {self.pd_mode!r}")
        if self.physics not in physics_names():  # the device is checked where the worlds are built
            raise ValueError(f"SimConfig.physics must be one of {', '.join(physics_names())}, got {self.physics!r}")
        if self.cpu_threads < 0:
            raise ValueError(f"SimConfig.cpu_threads must be >= 0 (0: every core), got {self.cpu_threads}")
        if self.gain_scale < 0:
            raise ValueError(f"SimConfig.gain_scale must be >= 0, got {self.gain_scale}")
