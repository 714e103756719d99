"""Which clips lose their simulated state, or spike the PD's power, under a preset's env and its
exploration noise: what to look at before a GPU lease trains on a corpus.

    python benchmarks/diagnose_physics.py --motions corpus.npz --split benchmarks/splits/corpus_v1.json
    python benchmarks/diagnose_physics.py --motions corpus.npz --envs 256 --steps 200 --physics mujoco_warp

The env is the preset's training env (random starts, its speeds, start bins, terrain, auto
resets); the actions are the untrained policy's: zero means (the residual presets replay the
reference) plus the preset's exploration noise, exp(policy.log_std). Each env-step's outcome is
tallied per clip: steps played, states lost (the reward kernel's non-finite state: NaN bodies),
terminations, and the PD power (mean, and the steps above --power-limit W). One JSON line per clip
with a lost state or a power spike, worst first, then one summary line.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from common import emit  # noqa: E402

from farm_warp import skeleton as sk  # noqa: E402
from farm_warp.utils.cli import Parser, add_physics_flag, positive_float, positive_int  # noqa: E402


def main(argv: list[str] | None = None) -> None:
    from farm_warp.env import TrackingEnv
    from farm_warp.motion.selection import select_clips
    from farm_warp.motion.sources import load_motions
    from farm_warp.training.presets import PRESETS, make_config

    p = Parser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--motions", nargs="+", metavar="SPEC", help="motion specs (default: embedded)")
    p.add_argument("--split", metavar="FILE", help="use the split's training clips")
    p.add_argument("--preset", choices=PRESETS, default="wide", help="the env and noise of this preset (default wide)")
    p.add_argument("--envs", type=positive_int, default=64, help="parallel envs (default 64)")
    p.add_argument("--steps", type=positive_int, default=300, help="env steps (default 300)")
    p.add_argument("--power-limit", type=positive_float, default=2e4, help="W: a step above it is a spike")
    p.add_argument("--device", default="cpu")
    p.add_argument("--seed", type=int, default=0)
    add_physics_flag(p, "auto")
    args = p.parse_args(argv)
    cfg = make_config("base", args.preset, num_envs=args.envs, seed=args.seed)
    if args.physics:
        cfg.env.sim.physics = args.physics
    motions = load_motions(args.motions, device=args.device, progress=False)
    motions, _ = select_clips(motions, None, split_path=args.split)
    env = TrackingEnv(cfg.env, motions, args.device, defer_action_check=True)
    dev = env.torch_device
    n, clips = args.envs, motions.num_clips
    std = float(np.exp(cfg.policy.log_std))
    generator = torch.Generator(device=dev).manual_seed(args.seed)
    tally = {k: torch.zeros(clips, dtype=torch.float64, device=dev) for k in ("steps", "lost", "terminated", "spikes")}
    power_sum = torch.zeros(clips, dtype=torch.float64, device=dev)
    for _ in range(args.steps):
        clip = env.info["clip"].long().clone()  # the clip each env plays in this step
        actions = torch.randn(n, sk.NUM_DOFS, device=dev, generator=generator) * std
        _, _, terminated, _, info = env.step(actions)
        lost = ~torch.isfinite(info["mpjpe_g"])
        power = env.art.power.double()
        tally["steps"].index_add_(0, clip, torch.ones(n, dtype=torch.float64, device=dev))
        tally["lost"].index_add_(0, clip, lost.double())
        tally["terminated"].index_add_(0, clip, terminated.double())
        tally["spikes"].index_add_(0, clip, (~lost & (power > args.power_limit)).double())
        power_sum.index_add_(0, clip, torch.where(lost, 0.0, power))
    t = {k: v.cpu().numpy() for k, v in tally.items()}
    mean_power = power_sum.cpu().numpy() / np.maximum(t["steps"] - t["lost"], 1)
    worst = sorted(range(clips), key=lambda c: (-t["lost"][c], -t["spikes"][c], -mean_power[c]))
    for c in worst:
        if t["lost"][c] == 0 and t["spikes"][c] == 0:
            break
        info = motions.clips[c]
        emit(
            {
                "clip": info.name,
                "dataset": info.dataset,
                "steps": int(t["steps"][c]),
                "lost": int(t["lost"][c]),
                "spikes": int(t["spikes"][c]),
                "terminated": int(t["terminated"][c]),
                "mean_power_w": round(float(mean_power[c]), 1),
            }
        )
    emit(
        {
            "bench": "diagnose_physics",
            "preset": args.preset,
            "physics": env.art.physics,
            "device": args.device,
            "envs": n,
            "steps": args.steps,
            "clips": clips,
            "env_steps": int(t["steps"].sum()),
            "lost_states": int(t["lost"].sum()),
            "power_spikes": int(t["spikes"].sum()),
            "power_limit_w": args.power_limit,
            "clips_with_lost_states": int((t["lost"] > 0).sum()),
            "clips_with_spikes": int((t["spikes"] > 0).sum()),
            "median_clip_power_w": round(float(np.median(mean_power[t["steps"] > 0])), 1),
        }
    )


if __name__ == "__main__":
    main()
