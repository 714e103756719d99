"""MuJoCo Warp as the worlds' engine: Newton's SolverMuJoCo stepping every world in Warp kernels
(cuda or cpu), warm-starting each substep's constraint solve from the last."""

from __future__ import annotations

from typing import Any

import warp as wp

from farm_warp.articulation.config import SimConfig
from farm_warp.articulation.engine import EngineContext, PhysicsEngine
from farm_warp.articulation.step_graph import Segment


def newton_mujoco_solver(model: Any, config: SimConfig, **options: Any) -> Any:
    """Newton's SolverMuJoCo over ``model`` with the config's MuJoCo options (both engines
    start from it: MuJoCo Warp steps with it, the C engine takes its converted model)."""
    from newton.solvers import SolverMuJoCo

    return SolverMuJoCo(
        model,
        solver=config.solver,
        integrator=config.integrator,
        cone=config.cone,
        iterations=config.iterations,
        ls_iterations=config.ls_iterations,
        impratio=config.impratio,
        njmax=config.njmax,
        nconmax=config.nconmax,
        **options,
    )


class MuJoCoWarpEngine(PhysicsEngine):
    def __init__(self, ctx: EngineContext) -> None:
        super().__init__(ctx)
        import mujoco_warp as mjw

        self.solver = newton_mujoco_solver(ctx.model, ctx.config)
        # Hitting the iteration cap is routine with few iterations (mjlab's setting is 10);
        # capacity overflows (contacts, constraint rows) still print.
        opt = self.solver.mjw_model.opt
        opt.warn_overflow = int(opt.warn_overflow) & ~int(mjw.OverflowType.ITERATIONS | mjw.OverflowType.LS_ITERATIONS)

    def segments(self) -> list[Segment]:
        return [Segment(self._substeps)]

    def _substeps(self) -> None:
        ctx, cfg = self.ctx, self.ctx.config
        s0, s1 = ctx.states
        for _ in range(cfg.substeps):  # an even count: the buffers end where they began
            ctx.pd_torques(s0)
            self.solver.step(s0, s1, ctx.control, None, cfg.physics_dt)
            s0, s1 = s1, s0

    def persistent_arrays(self) -> dict[str, wp.array]:
        return {"qacc_warmstart": self.solver.mjw_data.qacc_warmstart}

    def restart(self, mask: wp.array) -> None:
        from newton import StateFlags

        self.solver.reset(self.ctx.states[0], world_mask=mask, flags=int(StateFlags(0)))
