"""Tracking-env throughput, and the observation + reward kernels against the same math in torch.

    python benchmarks/bench_env.py                 # GPU: N = 1024, 4096, 16384; CPU: N = 16
    python benchmarks/bench_env.py --envs 256 --no-compile

One JSON line per case:
- ``case: step``: env-steps/s of ``TrackingEnv.step`` (PD, the physics substeps and every
  kernel, replayed as captured graphs) with random actions.
- ``case: obs_reward``: ms per call of the observation and reward kernels alone, and of the
  same computation in torch (``tests/torch_reference.py``) eager and ``torch.compile``d,
  with the ratios torch / warp.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent / "tests"))
sys.path.insert(0, str(HERE.parent))  # farm_warp from this checkout, installed or not (a GPU machine)
import torch_reference as ref  # noqa: E402
from common import default_device, device_name, emit, timed  # noqa: E402

from farm_warp import skeleton as sk  # noqa: E402
from farm_warp.env import EnvConfig, TrackingEnv  # noqa: E402
from farm_warp.motion.sources import load_motions  # noqa: E402
from farm_warp.utils.cli import Parser, add_physics_flag  # noqa: E402


def torch_obs_reward(env: TrackingEnv):
    """Inputs gathered once (views), and a closure computing every observation and the reward in torch."""
    a, t, now = env.art, env.targets.torch, env.now.torch
    cfg = env.config
    step = env.info["episode_length"]  # any int tensor of the right shape

    def compute(pos, quat, lin, ang):
        s = ref.self_obs(pos, quat, lin, ang)
        g = ref.target_obs(pos, quat, t["pos"], t["quat"], t["time"], now["time"][:, 0], env.info["speed"])
        h = ref.terrain_obs(pos, quat, cfg.terrain.obs_points, cfg.terrain.obs_spacing)
        state = {  # what the built-in terms' torch measures read (torch_reference.torch_state)
            "body_pos": pos,
            "body_quat": quat,
            "body_lin_vel": lin,
            "body_ang_vel": ang,
            "ref_pos": now["pos"][:, 0],
            "ref_quat": now["quat"][:, 0],
            "ref_lin_vel": now["lin_vel"][:, 0],
            "ref_ang_vel": now["ang_vel"][:, 0],
            "power": a.power,
            "episode_step": step,
        }
        r = ref.reward(state, cfg.reward)
        return s, g, h, r[0]

    return compute, (a.body_pos, a.body_quat, a.body_lin_vel, a.body_ang_vel)


def main(argv: list[str] | None = None) -> None:
    parser = Parser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--device", default=default_device())
    parser.add_argument("--envs", type=int, nargs="*")
    parser.add_argument("--steps", type=int, default=None)
    parser.add_argument("--motions", nargs="*", help="motion sources (default: the embedded clips)")
    parser.add_argument("--no-compile", action="store_true", help="skip the torch.compile comparison")
    add_physics_flag(parser, "auto")
    args = parser.parse_args(argv)
    gpu = args.device.startswith("cuda")
    sizes = args.envs or ([1024, 4096, 16384] if gpu else [16])
    steps = args.steps or (100 if gpu else 20)
    motions = load_motions(args.motions, device=args.device, progress=False)
    for n in sizes:
        cfg = EnvConfig(num_envs=n, check_actions=False)
        cfg.sim.physics = args.physics or "auto"
        env = TrackingEnv(cfg, motions, args.device)
        actions = torch.empty(n, sk.NUM_DOFS, device=env.torch_device)

        def step(env=env, actions=actions):
            actions.uniform_(-0.2, 0.2)
            env.step(actions)

        sec = timed(step, steps, args.device, warmup=3)
        common = {
            "bench": "env",
            "device": args.device,
            "device_name": device_name(args.device),
            "physics": env.art.physics,
            "envs": n,
        }
        emit({**common, "case": "step", "env_steps_per_s": round(n / sec, 1), "ms_per_step": round(sec * 1e3, 3)})

        warp_sec = timed(env.measure_and_observe, steps, args.device, warmup=2)
        compute, inputs = torch_obs_reward(env)
        eager_sec = timed(
            lambda compute=compute, inputs=inputs: compute(*inputs), max(steps // 4, 3), args.device, warmup=1
        )
        record = {
            **common,
            "case": "obs_reward",
            "warp_ms": round(warp_sec * 1e3, 4),
            "torch_eager_ms": round(eager_sec * 1e3, 4),
            "eager_over_warp": round(eager_sec / warp_sec, 2),
        }
        if not args.no_compile:
            compiled = torch.compile(compute)
            try:
                comp_sec = timed(
                    lambda compiled=compiled, inputs=inputs: compiled(*inputs),
                    max(steps // 4, 3),
                    args.device,
                    warmup=2,
                )
                record.update(
                    torch_compile_ms=round(comp_sec * 1e3, 4), compile_over_warp=round(comp_sec / warp_sec, 2)
                )
            except Exception as e:  # a missing compiler toolchain must not hide the other numbers
                record["torch_compile_error"] = f"{type(e).__name__}: {str(e)[:200]}"
        emit(record)
        del env


if __name__ == "__main__":
    main()
