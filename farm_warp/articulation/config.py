"""Simulation settings of the humanoid worlds."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, get_args

Physics = Literal["auto", "mujoco_warp", "mujoco_c"]
PHYSICS: tuple[str, ...] = get_args(Physics)


def device_name_problem(device: object) -> str | None:
    """Why ``device`` is no device name ('cpu', 'cuda' or 'cuda:N'), or None: checked before
    Warp loads (the CLIs) and when the worlds are built."""
    if isinstance(device, str) and (device in ("cpu", "cuda") or (device.startswith("cuda:") and device[5:].isdigit())):
        return None
    return f"unknown device {device!r}: use 'cpu', 'cuda' or 'cuda:N'"


def resolve_physics(physics: str, on_cuda: bool) -> str:
    """The engine ``physics`` names on this device. ``auto``: MuJoCo Warp on a GPU, MuJoCo's C
    engine on a CPU (the same trajectories to under 1e-6 m per control step, and the env step
    5-7x faster there; docs/results.md, "Sim2sim"). The C engine on a GPU is refused by name."""
    if physics not in PHYSICS:
        raise ValueError(f"SimConfig.physics must be one of {', '.join(PHYSICS)}, got {physics!r}")
    if physics == "auto":
        return "mujoco_warp" if on_cuda else "mujoco_c"
    if physics == "mujoco_c" and on_cuda:
        raise ValueError("SimConfig.physics 'mujoco_c' (MuJoCo's C engine) runs on the CPU only; use 'mujoco_warp'")
    return physics


@dataclass
class SimConfig:
    """Physics and PD settings. Defaults: 30 Hz control, 120 Hz physics, MuJoCo Warp."""

    # The engine that steps the worlds: MuJoCo Warp (Warp kernels, cuda or cpu), MuJoCo's C engine
    # (cpu only: Newton's converted model, many worlds across threads, articulation/mujoco_c.py),
    # or auto: MuJoCo Warp on cuda, the C engine on cpu.
    physics: Physics = "auto"
    cpu_threads: int = 0  # mujoco_c: threads that step the worlds (0: every core this process may use)
    control_hz: float = 30.0
    substeps: int = 4  # physics steps per control step (120 Hz); must be even (state double-buffering)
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
        resolve_physics(self.physics, False)
        if self.cpu_threads < 0:
            raise ValueError(f"SimConfig.cpu_threads must be >= 0 (0: every core), got {self.cpu_threads}")
        if self.gain_scale < 0:
            raise ValueError(f"SimConfig.gain_scale must be >= 0, got {self.gain_scale}")
