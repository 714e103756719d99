"""N humanoid worlds on MuJoCo's C engine: Newton's converted MjModel, batched by mujoco.rollout.

Newton's own C option (``SolverMuJoCo(use_mujoco_cpu=True)``) steps one world only; here its
converted model (one humanoid and the ground, the same options, geoms and actuators MuJoCo Warp
gets) steps every world at once: the Newton state goes into one (N, nstate) array by a kernel,
``mujoco.rollout`` steps the worlds across a thread pool (one MjData per thread), and a kernel
brings the states back. The PD law is MuJoCo's position actuators on both backends (their ctrl is
the PD target, constant over a control step); the explicit mode's torques go in as qfrc_applied.

One difference from MuJoCo Warp: ``mujoco.rollout`` starts each call's constraint solve cold
(it neither takes nor returns the solver's warm start between calls), so a control step's first
substep starts from zero acceleration instead of the last substep's.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from farm_warp.articulation.engine import EngineContext, PhysicsEngine
from farm_warp.articulation.mujoco_warp import newton_mujoco_solver
from farm_warp.articulation.step_graph import Segment
from farm_warp.kernels import mujoco_state
from farm_warp.threads import cpu_threads


class MuJoCoCStepper:
    """Steps N worlds of Newton state (joint_q / joint_qd) with MuJoCo's C engine."""

    def __init__(
        self, mj_model, num_worlds: int, physics_dt: float, substeps_per_call: int, explicit: bool, threads: int
    ):
        import mujoco
        from mujoco import rollout

        m = self.mj_model = mj_model
        m.opt.timestep = physics_dt
        # MuJoCo Warp raises the solver tolerance to 1e-6 for float32 (its io.put_model); the
        # same here, so that both engines stop their constraint solves at the same point.
        m.opt.tolerance = max(m.opt.tolerance, 1e-6)
        full = mujoco.mjtState.mjSTATE_FULLPHYSICS.value
        self.nstate = mujoco.mj_stateSize(m, full)
        if self.nstate != 1 + m.nq + m.nv:  # activations, history or plugin state would need moving too
            raise RuntimeError(f"MuJoCo model state has {self.nstate} numbers, expected time + qpos + qvel")
        joint = int(mujoco.mjtTrn.mjTRN_JOINT)
        if m.nu and (np.any(m.actuator_trntype != joint) or np.any(m.actuator_gear[:, 0] != 1.0)):
            raise RuntimeError("every MuJoCo actuator must drive one joint with gear 1 (position PD)")
        # Each actuator's hinge: its joint's first coordinate, after the free joint's seven.
        hinge = m.jnt_qposadr[m.actuator_trnid[:, 0]] - 7 if m.nu else np.zeros(0, np.int64)
        self.actuator_hinge: wp.array = wp.array(hinge.astype(np.int32), dtype=wp.int32, device="cpu")
        self.control_spec = mujoco.mjtState.mjSTATE_CTRL.value
        if explicit:
            self.control_spec |= mujoco.mjtState.mjSTATE_QFRC_APPLIED.value
        self.explicit = explicit
        self.ncontrol = mujoco.mj_stateSize(m, self.control_spec)
        n, k = num_worlds, substeps_per_call
        self.num_worlds, self.steps = n, k
        self.threads = max(int(threads), 1)
        # nthread 0: the rollouts run on the calling thread (no pool to hand work to).
        self._pool = rollout.Rollout(nthread=0 if self.threads == 1 else self.threads)
        self._models = [m] * n
        self._datas = [mujoco.MjData(m) for _ in range(self.threads)]
        # Warp arrays whose numpy views rollout reads and writes (the same memory, on the CPU).
        self.initial = wp.zeros((n, self.nstate), dtype=wp.float64, device="cpu")
        self.control = wp.zeros((n, k, self.ncontrol), dtype=wp.float64, device="cpu")
        self.states = wp.zeros((n, k, self.nstate), dtype=wp.float64, device="cpu")
        self._sensors = np.zeros((n, k, m.nsensordata), dtype=np.float64)
        self._np = (self.initial.numpy(), self.control.numpy(), self.states.numpy())

    def load(self, joint_q: wp.array, joint_qd: wp.array, root_com: wp.vec3, coords: int, dofs: int) -> None:
        """The worlds' Newton state as the rollout's initial states."""
        wp.launch(
            mujoco_state.newton_to_mujoco,
            dim=self.num_worlds,
            inputs=[joint_q, joint_qd, root_com, coords, dofs, self.mj_model.nq],
            outputs=[self.initial],
            device="cpu",
        )

    def set_controls(self, targets: wp.array, joint_f: wp.array, dofs: int) -> None:
        wp.launch(
            mujoco_state.fill_controls,
            dim=(self.num_worlds, self.steps),
            inputs=[targets, self.actuator_hinge, joint_f, dofs, self.mj_model.nv, int(self.explicit)],
            outputs=[self.control],
            device="cpu",
        )

    def run(self) -> None:
        """``steps`` substeps of every world from ``initial`` under ``control``, into ``states``."""
        initial, control, states = self._np
        self._pool.rollout(
            self._models,
            self._datas,
            initial,
            control,
            control_spec=self.control_spec,
            skip_checks=True,
            nstep=self.steps,
            state=states,
            sensordata=self._sensors,
        )

    def store(self, step: int, joint_q: wp.array, joint_qd: wp.array, root_com: wp.vec3, coords: int, dofs: int):
        """The state after substep ``step`` of the last run back into Newton's arrays."""
        wp.launch(
            mujoco_state.mujoco_to_newton,
            dim=self.num_worlds,
            inputs=[self.states, step, root_com, coords, dofs, self.mj_model.nq],
            outputs=[joint_q, joint_qd],
            device="cpu",
        )


class MuJoCoCEngine(PhysicsEngine):
    """The control step in rollouts of ``stepper.steps`` substeps (all of it with position
    actuators; one substep with explicit torques, which change every substep). The PD torques and
    power of the substeps inside a rollout come from the states it returns, as on MuJoCo Warp; the
    body poses stay in the rollout, so Newton's FK follows the last one."""

    def __init__(self, ctx: EngineContext) -> None:
        super().__init__(ctx)
        cfg = ctx.config
        # Newton converts the model from its template world alone (separate_worlds); every world
        # then steps on that one MjModel.
        self.solver = newton_mujoco_solver(ctx.model, cfg, use_mujoco_cpu=True, separate_worlds=True)
        explicit = cfg.pd_mode == "explicit"
        steps = 1 if explicit else cfg.substeps
        threads = cfg.cpu_threads or cpu_threads()  # 0: the project's thread policy (farm_warp/threads.py)
        self.stepper = MuJoCoCStepper(self.solver.mj_model, ctx.num_worlds, cfg.physics_dt, steps, explicit, threads)

    def segments(self) -> list[Segment]:
        c = self.stepper
        segments: list[Segment] = []
        for _ in range(self.ctx.config.substeps // c.steps):
            segments += [Segment(self._load), Segment(c.run, host=True), Segment(self._store)]
        return [*segments, Segment(self._forward_kinematics)]

    def _load(self) -> None:
        ctx = self.ctx
        s0 = ctx.states[0]
        ctx.pd_torques(s0)
        self.stepper.load(s0.joint_q, s0.joint_qd, ctx.root_com, ctx.coords_per_world, ctx.dofs_per_world)
        self.stepper.set_controls(ctx.targets, ctx.control.joint_f, ctx.dofs_per_world)

    def _store(self) -> None:
        ctx, c = self.ctx, self.stepper
        s0, s1 = ctx.states
        for step in range(c.steps - 1):
            c.store(step, s1.joint_q, s1.joint_qd, ctx.root_com, ctx.coords_per_world, ctx.dofs_per_world)
            ctx.pd_torques(s1)
        c.store(c.steps - 1, s0.joint_q, s0.joint_qd, ctx.root_com, ctx.coords_per_world, ctx.dofs_per_world)

    def _forward_kinematics(self) -> None:
        import newton

        s0 = self.ctx.states[0]
        newton.eval_fk(self.ctx.model, s0.joint_q, s0.joint_qd, s0)
