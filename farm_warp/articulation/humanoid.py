"""N SMPL humanoid worlds in Newton, stepped by a registered physics engine, as torch views.

    worlds = HumanoidWorlds(num_worlds=16, device="cpu")
    worlds.actions.uniform_(-0.1, 0.1)   # (N, 69) in [-1, 1]
    worlds.step()                         # one control step: PD targets, then the physics substeps
    worlds.body_pos                       # (N, 24, 3) torch view of Newton's state

All state tensors share memory with the Warp arrays that the solver writes: nothing
is copied, and writing into them writes the simulation state (``reset`` writes a state and
applies forward kinematics to it).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
import torch
import warp as wp

from farm_warp import skeleton as sk
from farm_warp.articulation.config import SimConfig, device_name_problem, resolve_physics
from farm_warp.articulation.engine import EngineContext, engine_class
from farm_warp.articulation.step_graph import Segment, StepGraph
from farm_warp.assets import asset_dir
from farm_warp.kernels import pd as pd_kernels
from farm_warp.kernels import state as state_kernels

if TYPE_CHECKING:  # imported where it is used: Newton loads only there
    import newton

ASSET = asset_dir() / "smpl_humanoid.xml"
COORDS_PER_WORLD = 7 + sk.NUM_DOFS  # free joint (px py pz qx qy qz qw) + hinges
DOFS_PER_WORLD = 6 + sk.NUM_DOFS


def resolve_device(device: str | None) -> wp.Device:
    """'cpu', 'cuda' or 'cuda:N' (None: cuda if present, else cpu); a clear error otherwise."""
    import newton  # noqa: F401  (initialises Warp with Newton's settings)

    if device is None:
        device = "cuda" if wp.is_cuda_available() else "cpu"
    problem = device_name_problem(device)
    if problem:
        raise ValueError(problem)
    if device.startswith("cuda") and not wp.is_cuda_available():
        raise ValueError(f"device {device!r} requested but Warp sees no CUDA device on this machine; use 'cpu'")
    try:
        return wp.get_device(device)
    except (RuntimeError, ValueError) as e:
        raise ValueError(f"unknown device {device!r}: {e}") from None


def torch_device(device: wp.Device) -> torch.device:
    return torch.device(wp.device_to_torch(device))


def build_humanoid_builder(config: SimConfig):
    """A Newton ModelBuilder holding one humanoid, with PD drives set from the asset's gains."""
    import newton
    from newton import JointTargetMode
    from newton.solvers import SolverMuJoCo

    builder = newton.ModelBuilder()
    SolverMuJoCo.register_custom_attributes(builder)
    builder.rigid_gap = config.contact_gap
    builder.default_shape_cfg.mu = config.friction
    builder.add_mjcf(
        str(ASSET),
        enable_self_collisions=config.self_collisions,
        parse_sites=False,
        ignore_names=["floor"],  # the scene adds its own ground
    )
    # The MJCF's geoms carry their own friction; MuJoCo takes the larger of two touching geoms'.
    builder.shape_material_mu = [config.friction] * builder.shape_count
    if builder.body_count != sk.NUM_BODIES or builder.joint_dof_count != DOFS_PER_WORLD:
        raise RuntimeError(
            f"{ASSET}: expected {sk.NUM_BODIES} bodies and {DOFS_PER_WORLD} DoFs, "
            f"got {builder.body_count} and {builder.joint_dof_count}"
        )
    for dof in range(6, DOFS_PER_WORLD):
        if config.pd_mode == "explicit":
            # No MuJoCo actuators: the PD kernel writes joint_f.
            builder.joint_target_mode[dof] = int(JointTargetMode.NONE)
            builder.joint_target_ke[dof] = 0.0
            builder.joint_target_kd[dof] = 0.0
        else:
            builder.joint_target_ke[dof] *= config.gain_scale
            builder.joint_target_kd[dof] *= config.gain_scale
    return builder


class HumanoidWorlds:
    """N independent humanoid worlds on shared ground, PD-controlled at ``config.control_hz``.

    Actions in [-1, 1] become PD targets q* = base + action_scale * a, where the base is
    ``config.action_offset`` or, with ``pd_reference``, the reference pose given in
    ``arrays.reference_q`` / ``reference_qd`` each step: q_ref + (kd / kp) qd_ref (kernels/pd.py)."""

    def __init__(
        self,
        num_worlds: int,
        device: str | None = "cpu",
        config: SimConfig | None = None,
        add_ground: Callable | None = None,
        pd_reference: bool = False,
    ):
        """``add_ground(builder)`` adds the terrain; default: a flat ground plane at z = 0."""
        if not isinstance(num_worlds, (int, np.integer)) or isinstance(num_worlds, bool) or num_worlds < 1:
            raise ValueError(f"num_worlds must be an integer >= 1, got {num_worlds!r}")
        self.config = config = config or SimConfig()
        config.validate()
        self.device = resolve_device(device)
        self.torch_device = torch_device(self.device)
        self.num_worlds = n = int(num_worlds)
        self.pd_reference = pd_reference

        self.model = model = build_model(config, n, self.device, add_ground)
        self.physics = resolve_physics(config.physics, self.device.is_cuda)
        self.state_0, self.state_1 = model.state(), model.state()
        self.control = model.control()

        self._allocate(pd_reference)
        self.engine = engine_class(self.physics)(
            EngineContext(
                model=model,
                config=config,
                num_worlds=n,
                states=(self.state_0, self.state_1),
                control=self.control,
                targets=self._targets,
                pd_torques=self._pd_torques,
                root_com=self.root_com,
                coords_per_world=COORDS_PER_WORLD,
                dofs_per_world=DOFS_PER_WORLD,
            )
        )
        self._make_views()
        # What kernels outside this class read and write (the env's step): the same arrays after
        # every control step, since an even number of substeps swaps the state buffers back.
        self.arrays = WorldArrays(
            *state_arrays(self.state_0),
            self._body_lin_vel,
            self._power,
            self._actions,
            self._reference_q,
            self._reference_qd,
        )
        self._step = StepGraph(self.segments(), self.device, capture=config.use_graph)
        self.stand_all()  # undoes the warm-up step of the capture

    def _allocate(self, pd_reference: bool) -> None:
        """The PD parameters and inputs, the step's outputs, and the states reset() writes."""
        config, n = self.config, self.num_worlds
        # Per-DoF PD parameters (the asset's gains times gain_scale), shared by all worlds.
        dofs = sk.dof_arrays()
        dev = self.device
        self.kp: wp.array = wp.array(dofs["stiffness"] * config.gain_scale, dtype=float, device=dev)
        self.kd: wp.array = wp.array(dofs["damping"] * config.gain_scale, dtype=float, device=dev)
        self.effort_limit: wp.array = wp.array(dofs["effort_limit"], dtype=float, device=dev)
        self.action_scale = wp.full(sk.NUM_DOFS, config.action_scale, dtype=float, device=dev)
        shape = (n, sk.NUM_DOFS) if pd_reference else (1, sk.NUM_DOFS)  # unread without pd_reference
        self._reference_q = wp.zeros(shape, dtype=float, device=dev)
        self._reference_qd = wp.zeros(shape, dtype=float, device=dev)

        self._actions = wp.zeros((n, sk.NUM_DOFS), dtype=float, device=dev)
        self._targets = wp.zeros((n, sk.NUM_DOFS), dtype=float, device=dev)
        self._torques = wp.zeros((n, sk.NUM_DOFS), dtype=float, device=dev)
        self._power = wp.zeros(n, dtype=float, device=dev)
        self._body_lin_vel = wp.zeros(n * sk.NUM_BODIES, dtype=wp.vec3, device=dev)
        self.root_com = wp.vec3(*present(self.model.body_com, "model.body_com").numpy()[0].tolist())

        # The states reset() writes (rows of the masked worlds are read): its torch inputs, on the device.
        self._reset_mask = wp.zeros(n + 1, dtype=bool, device=dev)  # +1: Newton's global world slot
        self._reset_root_pos = wp.zeros((n, 3), dtype=float, device=dev)
        self._reset_root_quat = wp.zeros((n, 4), dtype=float, device=dev)
        self._reset_root_lin_vel = wp.zeros((n, 3), dtype=float, device=dev)
        self._reset_root_ang_vel = wp.zeros((n, 3), dtype=float, device=dev)
        self._reset_q = wp.zeros((n, sk.NUM_DOFS), dtype=float, device=dev)
        self._reset_qd = wp.zeros((n, sk.NUM_DOFS), dtype=float, device=dev)

    def stand_all(self) -> None:
        """Every world in the zero pose at rest, soles just above the ground, solver buffers cleared."""
        n = self.num_worlds
        zeros = torch.zeros(n, sk.NUM_DOFS, device=self.torch_device)
        root_pos = torch.tensor([0.0, 0.0, standing_height()], device=self.torch_device).repeat(n, 1)
        root_quat = torch.tensor([0.0, 0.0, 0.0, 1.0], device=self.torch_device).repeat(n, 1)
        self.actions.zero_()
        self.reset(torch.arange(n, device=self.torch_device), root_pos, root_quat, zeros)

    # ------------------------------------------------------------------ views
    def _make_views(self) -> None:
        n, nb = self.num_worlds, sk.NUM_BODIES
        s0 = state_arrays(self.state_0)
        jq = wp.to_torch(s0.joint_q).view(n, COORDS_PER_WORLD)
        jqd = wp.to_torch(s0.joint_qd).view(n, DOFS_PER_WORLD)
        body_q = wp.to_torch(s0.body_q).view(n, nb, 7)
        body_qd = wp.to_torch(s0.body_qd).view(n, nb, 6)
        lin = wp.to_torch(self._body_lin_vel).view(n, nb, 3)
        self.root_pos = jq[:, 0:3]  # world frame, m
        self.root_quat = jq[:, 3:7]  # x, y, z, w
        self.joint_q = jq[:, 7:]  # (N, 69) hinge angles, rad
        self.joint_qd = jqd[:, 6:]  # (N, 69) rad/s
        self.root_ang_vel = jqd[:, 3:6]  # world frame, rad/s
        self.body_pos = body_q[..., 0:3]  # (N, 24, 3)
        self.body_quat = body_q[..., 3:7]  # (N, 24, 4) x, y, z, w
        self.body_lin_vel = lin  # (N, 24, 3) velocity of each body's origin, world frame
        self.body_ang_vel = body_qd[..., 3:6]  # (N, 24, 3)
        self.root_lin_vel = lin[:, 0]  # origin velocity of the pelvis
        self.actions = wp.to_torch(self._actions)  # (N, 69): write actions here, then step()
        self.joint_targets = wp.to_torch(self._targets)  # (N, 69) PD targets of the last step
        self.torques = wp.to_torch(self._torques)  # (N, 69) PD torques of the last substep
        self.power = wp.to_torch(self._power)  # (N,) mean over substeps of sum |tau * qd|, W

    # ------------------------------------------------------------------ stepping
    def segments(self) -> list[Segment]:
        """The control step (PD targets from ``actions``, the engine's physics substeps, the body
        velocities) as Warp launches and host calls, for :class:`StepGraph`."""
        return [Segment(self._actions_to_targets), *self.engine.segments(), Segment(self._update_body_velocities)]

    def _actions_to_targets(self) -> None:
        wp.launch(
            pd_kernels.actions_to_targets,
            dim=(self.num_worlds, sk.NUM_DOFS),
            inputs=[
                self._actions,
                self.config.action_offset,
                self.action_scale,
                int(self.pd_reference),
                self._reference_q,
                self._reference_qd,
                self.kp,
                self.kd,
                COORDS_PER_WORLD,
                7,
            ],
            outputs=[self.control.joint_target_q, self._targets, self._power],
            device=self.device,
        )

    def _pd_torques(self, state) -> None:
        """One substep's PD torques from ``state`` (into joint_f too in explicit mode) and power."""
        cfg = self.config
        wp.launch(
            pd_kernels.pd_torques,
            dim=(self.num_worlds, sk.NUM_DOFS),
            inputs=[
                self._targets,
                state.joint_q,
                state.joint_qd,
                self.kp,
                self.kd,
                self.effort_limit,
                COORDS_PER_WORLD,
                7,
                DOFS_PER_WORLD,
                6,
                1.0 / cfg.substeps,
                int(cfg.pd_mode == "explicit"),
            ],
            outputs=[self.control.joint_f, self._torques, self._power],
            device=self.device,
        )

    def _update_body_velocities(self) -> None:
        wp.launch(
            state_kernels.body_origin_velocity,
            dim=self.model.body_count,
            inputs=[self.state_0.body_q, self.state_0.body_qd, self.model.body_com],
            outputs=[self._body_lin_vel],
            device=self.device,
        )

    def step(self, actions: torch.Tensor | None = None) -> None:
        """One control step: PD targets from ``self.actions`` (or ``actions``), then the physics substeps."""
        if actions is not None:
            self.set_actions(actions)
        self._step()

    def set_actions(self, actions: torch.Tensor) -> None:
        check_action_shape(actions, self.num_worlds)
        self.actions.copy_(actions)

    def persistent_arrays(self) -> dict[str, wp.array]:
        """Everything the next step depends on: the state and the engine's carried solver state."""
        s0 = state_arrays(self.state_0)
        arrays = {
            "joint_q": s0.joint_q,
            "joint_qd": s0.joint_qd,
            "body_q": s0.body_q,
            "body_qd": s0.body_qd,
            "body_lin_vel": self._body_lin_vel,
        }
        return {**arrays, **self.engine.persistent_arrays()}

    # ------------------------------------------------------------------ resets
    def reset(
        self,
        env_ids: torch.Tensor,
        root_pos: torch.Tensor,
        root_quat: torch.Tensor,
        joint_q: torch.Tensor,
        root_lin_vel: torch.Tensor | None = None,
        root_ang_vel: torch.Tensor | None = None,
        joint_qd: torch.Tensor | None = None,
    ) -> None:
        """Set the worlds ``env_ids`` (indices, or a bool mask of length N) to the given states.

        Values are shaped (len(env_ids), ...); velocities default to zero; quaternions are
        x, y, z, w. Forward kinematics is applied to these worlds only; others are untouched.
        """
        ids = self._ids(env_ids)
        k = int(ids.numel())
        given = {
            "root_pos": (root_pos, 3, self._reset_root_pos),
            "root_quat": (root_quat, 4, self._reset_root_quat),
            "joint_q": (joint_q, sk.NUM_DOFS, self._reset_q),
            "root_lin_vel": (root_lin_vel, 3, self._reset_root_lin_vel),
            "root_ang_vel": (root_ang_vel, 3, self._reset_root_ang_vel),
            "joint_qd": (joint_qd, sk.NUM_DOFS, self._reset_qd),
        }
        for name, (t, width, _) in given.items():
            if t is not None and tuple(t.shape) != (k, width):
                raise ValueError(f"reset: {name} must have shape ({k}, {width}), got {tuple(t.shape)}")
        for value, _, buf in given.values():
            view = wp.to_torch(buf)
            view[ids] = 0.0 if value is None else value.to(view.device, view.dtype)
        mask = wp.to_torch(self._reset_mask)
        mask.zero_()
        mask[ids] = True
        n = self.num_worlds
        wp.launch(
            state_kernels.write_world_state,
            dim=n,
            inputs=[
                self._reset_mask,
                self._reset_root_pos,
                self._reset_root_quat,
                self._reset_root_lin_vel,
                self._reset_root_ang_vel,
                self._reset_q,
                self._reset_qd,
                self.root_com,
                COORDS_PER_WORLD,
                DOFS_PER_WORLD,
            ],
            outputs=[self.state_0.joint_q, self.state_0.joint_qd],
            device=self.device,
        )
        self.restart(self._reset_mask)

    def restart(self, mask: wp.array) -> None:
        """After the joint state (joint_q / joint_qd) of the worlds in ``mask`` (N + 1 bools,
        Newton's global slot last) was written: clear their carried solver state and recompute
        their body poses and velocities. Pure launches on the device, so it can run inside a
        captured graph."""
        import newton

        self.engine.restart(mask)
        s0 = state_arrays(self.state_0)
        newton.eval_fk(self.model, s0.joint_q, s0.joint_qd, self.state_0, mask=mask[: self.num_worlds])
        self._update_body_velocities()

    def _ids(self, env_ids) -> torch.Tensor:
        t = torch.as_tensor(env_ids, device=self.torch_device)
        if t.dtype == torch.bool:
            if t.shape != (self.num_worlds,):
                raise ValueError(f"a reset mask must have shape ({self.num_worlds},), got {tuple(t.shape)}")
            return t.nonzero().flatten()
        t = t.flatten().long()
        if t.numel() and (int(t.min()) < 0 or int(t.max()) >= self.num_worlds):
            raise ValueError(f"env ids must lie in [0, {self.num_worlds}), got {t.tolist()}")
        return t


@dataclass(frozen=True)
class WorldArrays:
    """The worlds' state and PD inputs as Warp arrays, for kernels outside this class (the env's
    step). The same objects after every control step (an even number of substeps swaps the state
    buffers back), so a captured graph may hold them."""

    joint_q: wp.array  # (N * 76,) free joint (x, y, z, qx, qy, qz, qw) + 69 hinges per world
    joint_qd: wp.array  # (N * 75,) the root's COM velocity and angular velocity (world) + hinges
    body_q: wp.array  # (N * 24,) transforms
    body_qd: wp.array  # (N * 24,) spatial velocities at each body's COM
    body_lin_vel: wp.array  # (N * 24,) vec3: velocity of each body's origin
    power: wp.array  # (N,): mean over substeps of sum |tau * qd|
    actions: wp.array  # (N, 69): the step's actions in [-1, 1] (the torch view ``actions``)
    # With pd_reference, (N, 69): the reference hinge angles and velocities that this step's PD
    # targets are residual around; written by their owner (the env's reference) before each step.
    reference_q: wp.array
    reference_qd: wp.array


def build_model(config: SimConfig, num_worlds: int, device: wp.Device, add_ground: Callable | None) -> newton.Model:
    """Newton's model of ``num_worlds`` humanoids, one world each, over the ground ``add_ground``
    adds (default: a flat plane at z = 0)."""
    import newton
    from newton.solvers import SolverMuJoCo

    scene = newton.ModelBuilder()
    SolverMuJoCo.register_custom_attributes(scene)
    scene.rigid_gap = config.contact_gap
    scene.default_shape_cfg.mu = config.friction
    if add_ground is None:
        scene.add_ground_plane()
    else:
        add_ground(scene)
    scene.replicate(build_humanoid_builder(config), num_worlds)
    model = scene.finalize(device=device)
    if model.joint_coord_count != num_worlds * COORDS_PER_WORLD or model.body_count != num_worlds * sk.NUM_BODIES:
        raise RuntimeError("unexpected Newton model layout: worlds are not contiguous")
    return model


class StateArrays(NamedTuple):
    """A Newton State's arrays that an articulation always has (Newton types them optional)."""

    joint_q: wp.array
    joint_qd: wp.array
    body_q: wp.array
    body_qd: wp.array


def state_arrays(state) -> StateArrays:
    return StateArrays(*(present(getattr(state, k), f"state.{k}") for k in StateArrays._fields))


def present(array: wp.array | None, what: str) -> wp.array:
    """An array Newton types optional, which a model with an articulation always has."""
    if array is None:
        raise RuntimeError(f"Newton's {what} is missing: the model has no articulation")
    return array


def check_action_shape(actions, num_worlds: int) -> None:
    """Actions must be a torch tensor (N, 69); a one-line error says what came instead."""
    expected = (num_worlds, sk.NUM_DOFS)
    if not isinstance(actions, torch.Tensor) or tuple(actions.shape) != expected:
        got = tuple(actions.shape) if isinstance(actions, torch.Tensor) else type(actions).__name__
        raise ValueError(f"actions must be a torch tensor of shape {expected}, got {got}")


def standing_height(clearance: float = 0.005) -> float:
    """Root height that puts the soles ``clearance`` above z = 0 in the zero pose."""
    return clearance - sk.zero_pose_lowest_point()
