"""Sim2sim: one policy evaluated on MuJoCo Warp and on MuJoCo's C engine, clip by clip.

    python benchmarks/sim2sim.py --checkpoint checkpoints/base_fast.pt \\
        --motions embedded ../shared/data/asap_smpl --speeds 1.0 1.25

Every clip is played from its first frame with deterministic actions on both engines (the
evaluation's rules, on the CPU). One JSON line per speed: each engine's success rate, MPJPE_g
(mm, over its successful clips) and seconds; the share of clips whose outcome (success or
failure) agrees, and the clips where it does not, with each engine's largest global error.
Beside it, ``diagnose_failures.py --weight-scales 1e-5`` on each engine says how many clips flip
under a perturbation far below any training step: the floor that two runs of one engine reach.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import device_name, emit  # noqa: E402

from farm_warp.evaluation.rollout import ClipEvaluator  # noqa: E402
from farm_warp.motion.sources import load_motions  # noqa: E402
from farm_warp.policy.files import load_checkpoint, policy_from_checkpoint  # noqa: E402
from farm_warp.training.checkpoint import checkpoint_config  # noqa: E402
from farm_warp.utils.cli import Parser, positive_float  # noqa: E402

ENGINES = ("mujoco_warp", "mujoco_c")


def main(argv: list[str] | None = None) -> int:
    p = Parser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--checkpoint", required=True, help="a base or FARM checkpoint (a weights-only file will do)")
    p.add_argument("--motions", nargs="+", metavar="SPEC", help="motion specs (default: the checkpoint's)")
    p.add_argument("--speeds", nargs="+", type=positive_float, default=[1.0], help="playback speeds (default 1.0)")
    args = p.parse_args(argv)
    ckpt = load_checkpoint(args.checkpoint)
    cfg = checkpoint_config(ckpt)
    policy = policy_from_checkpoint(ckpt, "cpu")
    motions = load_motions(args.motions or ckpt.get("motion_specs") or None, device="cpu", progress=False)
    evaluators = {
        e: ClipEvaluator(motions, "cpu", dataclasses.replace(cfg.env, sim=dataclasses.replace(cfg.env.sim, physics=e)))
        for e in ENGINES
    }
    for speed in args.speeds:
        results, seconds = {}, {}
        for engine, evaluator in evaluators.items():
            start = time.perf_counter()
            results[engine] = evaluator.run(policy, speed=speed)
            seconds[engine] = round(time.perf_counter() - start, 1)
        line = {
            "bench": "sim2sim",
            "checkpoint": args.checkpoint,
            "device": device_name("cpu"),
            "speed": speed,
            "clips": motions.num_clips,
        }
        for engine, out in results.items():
            ok = [r for r in out if r.success]
            line[f"{engine}_success"] = round(len(ok) / len(out), 4)
            line[f"{engine}_mpjpe_g_mm"] = round(float(np.mean([r.mpjpe_g for r in ok])), 1) if ok else None
            line[f"{engine}_seconds"] = seconds[engine]
        pairs = list(zip(*(results[e] for e in ENGINES), strict=True))
        differ = [(a, b) for a, b in pairs if a.success != b.success]
        line["outcome_agreement"] = round(1 - len(differ) / len(pairs), 4)
        line["disagreeing_clips"] = {
            a.name: {f"{e}_max_mpjpe_g_m": round(r.max_mpjpe_g, 4) for e, r in zip(ENGINES, (a, b), strict=True)}
            for a, b in differ
        }
        emit(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
