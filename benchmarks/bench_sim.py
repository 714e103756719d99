"""Physics throughput of the humanoid worlds, against plain MuJoCo Warp on the same MJCF.

    python benchmarks/bench_sim.py                 # CPU: N = 1, 16, 64; GPU: N = 1024, 4096, 16384
    python benchmarks/bench_sim.py --worlds 256 --steps 50

One JSON line per case and engine (``physics``, ``--physics``; default both on a CPU).
``impl``: ``farm_warp`` (HumanoidWorlds: PD kernels + Newton + SolverMuJoCo, graph-captured on
MuJoCo Warp), and the same engine bare: ``mujoco_warp`` (put_model/put_data of the same MJCF,
same solver options and contact gap, ``mjw.step`` x substeps in one graph) or ``mujoco_c``
(``mujoco.rollout`` of Newton's converted model, x substeps, one MjData per thread).
``overhead`` = raw / ours - 1: the cost of our wrapper. A ``pd_variant`` line per PD mode records
stability (2 s at rest with the paper's gains) for the PD section of docs/recipe.md.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np
import torch
import warp as wp

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import default_device, device_name, emit, timed  # noqa: E402

from farm_warp.articulation import HumanoidWorlds, SimConfig, standing_height  # noqa: E402
from farm_warp.articulation.config import physics_names  # noqa: E402
from farm_warp.articulation.humanoid import ASSET  # noqa: E402
from farm_warp.utils.cli import Parser  # noqa: E402


def bench_ours(n: int, device: str, steps: int, cfg: SimConfig) -> float:
    worlds = HumanoidWorlds(n, device, cfg)
    worlds.actions.uniform_(-0.05, 0.05)
    sec = timed(worlds.step, steps, device, warmup=3)
    return n / sec


def bench_raw(n: int, device: str, steps: int, cfg: SimConfig, reference: HumanoidWorlds | None) -> float:
    import mujoco
    import mujoco_warp as mjw

    mjm = mujoco.MjModel.from_xml_path(str(ASSET))
    mjm.opt.timestep = cfg.physics_dt
    mjm.opt.iterations = cfg.iterations
    mjm.opt.ls_iterations = cfg.ls_iterations
    mjm.opt.impratio = cfg.impratio
    mjm.geom_gap[:] = cfg.contact_gap
    if reference is not None:  # the same flags Newton compiled (e.g. its collision settings)
        mjm.opt.disableflags = reference.engine.solver.mj_model.opt.disableflags
    mjd = mujoco.MjData(mjm)
    mjd.qpos[2] = standing_height()
    mujoco.mj_forward(mjm, mjd)
    with wp.ScopedDevice(device):
        m = mjw.put_model(mjm)
        m.opt.warn_overflow = int(m.opt.warn_overflow) & ~int(
            mjw.OverflowType.ITERATIONS | mjw.OverflowType.LS_ITERATIONS
        )
        d = mjw.put_data(mjm, mjd, nworld=n, nconmax=cfg.nconmax, njmax=cfg.njmax)
        ctrl = wp.to_torch(d.ctrl)
        ctrl.uniform_(-0.05 * math.pi, 0.05 * math.pi)

        def control_step():
            for _ in range(cfg.substeps):
                mjw.step(m, d)

        control_step()
        with wp.ScopedCapture(device=device) as capture:
            control_step()
        graph = capture.graph
        sec = timed(lambda: wp.capture_launch(graph), steps, device, warmup=3)
    return n / sec


def bench_raw_c(n: int, steps: int, worlds: HumanoidWorlds) -> float:
    """Bare mujoco.rollout on the model and threads ``worlds`` uses: the C engine's own speed."""
    import mujoco
    from mujoco import rollout

    engine = worlds.engine.stepper
    m, k = engine.mj_model, worlds.config.substeps
    d = mujoco.MjData(m)
    d.qpos[2], d.qpos[3] = standing_height(), 1.0
    mujoco.mj_forward(m, d)
    full = mujoco.mjtState.mjSTATE_FULLPHYSICS.value
    state0 = np.zeros((n, mujoco.mj_stateSize(m, full)))
    for i in range(n):  # setup only, outside the timing
        mujoco.mj_getState(m, d, state0[i], full)
    ctrl = np.random.default_rng(0).uniform(-0.05 * math.pi, 0.05 * math.pi, (n, k, m.nu))
    out = np.zeros((n, k, state0.shape[1]))
    sensors = np.zeros((n, k, 0))
    datas = [mujoco.MjData(m) for _ in range(engine.threads)]
    with rollout.Rollout(nthread=0 if engine.threads == 1 else engine.threads) as pool:

        def control_step():
            pool.rollout([m] * n, datas, state0, ctrl, skip_checks=True, nstep=k, state=out, sensordata=sensors)

        sec = timed(control_step, steps, "cpu", warmup=3)
    return n / sec


def pd_variant(mode: str, device: str) -> dict:
    worlds = HumanoidWorlds(1, device, SimConfig(pd_mode=mode, physics="mujoco_warp"))
    z0 = float(worlds.root_pos[0, 2])
    heights = []
    for _ in range(60):  # 2 s
        worlds.step()
        heights.append(float(worlds.root_pos[0, 2]))
    finite = bool(np.isfinite(heights).all() and torch.isfinite(worlds.joint_qd).all())
    return {
        "bench": "sim",
        "case": "pd_variant",
        "pd_mode": mode,
        "device": device,
        "stable": finite and abs(heights[-1] - z0) < 0.05,
        "pelvis_start_m": round(z0, 4),
        "pelvis_end_m": round(heights[-1], 4) if finite else None,
        "max_abs_qd": round(float(worlds.joint_qd.abs().max()), 4) if finite else None,
    }


def bench_contacts(n: int, device: str, steps: int, buffers: tuple[int, int], pose: str) -> dict:
    """Env-step throughput with contact buffers (contacts, constraint rows per world), the
    humanoids replaying standing clips (walk) or lying ones (getups, roll, crawl: the most
    ground contact of the embedded clips)."""
    from farm_warp.env import EnvConfig, TrackingEnv
    from farm_warp.motion.deepmimic import default_library

    names = ["walk"] if pose == "standing" else ["getup_faceup", "getup_facedown", "roll", "crawl"]
    lib = default_library(progress=False).select(names)
    cfg = EnvConfig(
        num_envs=n,
        residual_actions=True,
        termination_distance=None,
        auto_reset=False,
        fixed_speed=1.0,
        max_episode_steps=10**9,
    )
    cfg.sim.nconmax, cfg.sim.njmax = buffers
    cfg.sim.physics = "mujoco_warp"  # MuJoCo Warp's contact buffers
    env = TrackingEnv(cfg, lib, device)
    env.reset(clips=torch.arange(n, device=env.torch_device) % lib.num_clips)
    actions = torch.zeros(n, 69, device=env.torch_device)
    sec = timed(lambda: env.step(actions), steps, device, warmup=2)
    d = env.art.engine.solver.mjw_data
    return {
        "bench": "sim_contacts",
        "device": device,
        "device_name": device_name(device),
        "worlds": n,
        "nconmax": buffers[0],
        "njmax": buffers[1],
        "pose": pose,
        "env_steps_per_s": round(n / sec, 1),
        "contacts_per_world": round(int(d.nacon.numpy()[0]) / n, 1),
    }


def main(argv: list[str] | None = None) -> None:
    parser = Parser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--device", default=default_device())
    parser.add_argument("--worlds", type=int, nargs="*", help="world counts (default depends on the device)")
    parser.add_argument("--steps", type=int, default=None, help="timed control steps per case")
    parser.add_argument("--no-raw", action="store_true", help="skip the bare engine comparison")
    parser.add_argument(
        "--physics",
        nargs="*",
        choices=physics_names()[1:],  # the engines themselves, not auto
        help="engines (default: mujoco_warp on a GPU, both on a CPU)",
    )
    parser.add_argument("--threads", type=int, default=0, help="mujoco_c: threads (default 0: every core)")
    parser.add_argument(
        "--contact-buffers",
        nargs="*",
        metavar="CONTACTS:ROWS",
        help="compare contact buffers per world (e.g. 64:256 256:1024: training's and evaluation's), "
        "standing and lying on the ground",
    )
    args = parser.parse_args(argv)
    if args.contact_buffers:
        pairs = [tuple(int(x) for x in b.split(":")) for b in args.contact_buffers]
        for n in args.worlds or ([4096] if args.device.startswith("cuda") else [16]):
            for pair in pairs:
                for pose in ("standing", "lying"):
                    emit(bench_contacts(n, args.device, args.steps or 50, pair, pose))
        return
    gpu = args.device.startswith("cuda")
    worlds = args.worlds or ([1024, 4096, 16384] if gpu else [1, 16, 64])
    steps = args.steps or (200 if gpu else 30)
    engines = args.physics or (["mujoco_warp"] if gpu else ["mujoco_warp", "mujoco_c"])
    for mode in ("implicit", "explicit"):
        emit(pd_variant(mode, args.device))
    for physics in engines:
        cfg = SimConfig(physics=physics, cpu_threads=args.threads)
        for n in worlds:
            ours = bench_ours(n, args.device, steps, cfg)
            record = {
                "bench": "sim",
                "impl": "farm_warp",
                "physics": physics,
                "device": args.device,
                "device_name": device_name(args.device),
                "worlds": n,
                "env_steps_per_s": round(ours, 1),
                "physics_steps_per_s": round(ours * cfg.substeps, 1),
            }
            c_worlds = HumanoidWorlds(1, "cpu", cfg) if physics == "mujoco_c" else None  # its model and threads
            if c_worlds is not None:
                record["threads"] = c_worlds.engine.stepper.threads
            if not args.no_raw:
                if c_worlds is not None:
                    raw = bench_raw_c(n, steps, c_worlds)
                else:
                    ref = HumanoidWorlds(1, args.device, SimConfig(use_graph=False, physics=physics))
                    raw = bench_raw(n, args.device, steps, cfg, ref)
                emit(
                    {
                        **record,
                        "impl": physics,
                        "env_steps_per_s": round(raw, 1),
                        "physics_steps_per_s": round(raw * cfg.substeps, 1),
                    }
                )
                record["ratio_ours_over_raw"] = round(ours / raw, 3)
                record["overhead"] = round(raw / ours - 1.0, 3)
            emit(record)


if __name__ == "__main__":
    main()
