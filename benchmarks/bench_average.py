"""Weight averaging, paired: one PPO run, and at every evaluation its raw weights and moving
averages of several decays, each played over every clip deterministically.

    python benchmarks/bench_average.py --clips walk --iterations 40 --every 5 --seed 0
    python benchmarks/bench_average.py --motions embedded ../shared/data/asap_smpl \\
        --init-from checkpoints/base_fast.pt --iterations 60 --every 10   # GPU, in the file's config

The run itself trains the raw weights (no re-weighting of clips, no averaging of its own), so
every policy is judged on the same iterates: the comparison is free of seed noise. One JSON
line per evaluation: for each policy ("raw", "average_<decay>") the success rate, the
survived share of frames and the all-clip MPJPE_g / MPJPE_l (mm).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import default_device, device_name, emit  # noqa: E402

from farm_warp.evaluation.rollout import ClipEvaluator  # noqa: E402
from farm_warp.motion.sources import load_motions  # noqa: E402
from farm_warp.policy.files import load_checkpoint  # noqa: E402
from farm_warp.training.checkpoint import Start, checkpoint_config  # noqa: E402
from farm_warp.training.config import set_num_envs, set_seed  # noqa: E402
from farm_warp.training.monitor import summary_values  # noqa: E402
from farm_warp.training.presets import PRESETS, make_config  # noqa: E402
from farm_warp.training.runner import Trainer  # noqa: E402
from farm_warp.training.weight_average import WeightAverage  # noqa: E402
from farm_warp.utils.cli import Parser, non_negative_int, positive_int  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    p = Parser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument(
        "--motions", nargs="+", metavar="SPEC", help="motion specs as for farm_warp.train (default: embedded)"
    )
    p.add_argument("--clips", nargs="+", metavar="CLIP", help="only these clips")
    p.add_argument("--preset", choices=PRESETS, default="small", help="recipe (default: small)")
    p.add_argument("--num-envs", type=positive_int, help="parallel envs (default: 32 for small, else the preset's)")
    p.add_argument(
        "--init-from",
        metavar="CKPT",
        help="start from this checkpoint's policy, in its config (--preset is then ignored)",
    )
    p.add_argument("--iterations", type=positive_int, default=40)
    p.add_argument("--every", type=positive_int, default=5, help="iterations between evaluations")
    p.add_argument("--decays", type=float, nargs="+", default=[0.8, 0.9, 0.95])
    p.add_argument("--seed", type=non_negative_int, default=0)
    p.add_argument("--device", default=None)
    args = p.parse_args(argv)
    device = args.device or default_device()
    motions = load_motions(args.motions, device=device, progress=False)
    if args.clips:
        motions = motions.select(args.clips)
    init = load_checkpoint(args.init_from) if args.init_from else None
    if init is not None:
        cfg = checkpoint_config(init)
        set_seed(cfg, args.seed)
    else:
        cfg = make_config(
            "base", args.preset, num_envs=args.num_envs or (32 if args.preset == "small" else None), seed=args.seed
        )
    if args.num_envs and init is not None:  # as farm_warp.train does: the same minibatch size
        set_num_envs(cfg, args.num_envs)
    # This script evaluates and stops; the run neither re-weights clips nor averages by itself.
    cfg.evaluation.every, cfg.evaluation.target_success = 0, None
    cfg.time_limit_min, cfg.weight_average_decay = None, 0.0
    with tempfile.TemporaryDirectory() as out:
        trainer = Trainer(
            cfg, motions, device, out, progress=False, start=Start.init_from(init) if init is not None else None
        )
        evaluator = ClipEvaluator(trainer.env.motions, device, cfg.env)
        averages = {d: WeightAverage(trainer.policy, d) for d in args.decays}
        common = {
            "bench": "average",
            "device": device_name(device),
            "preset": cfg.preset,
            "envs": cfg.env.num_envs,
            "clips": motions.num_clips,
            "seed": args.seed,
        }
        for it in range(args.iterations + 1):
            if it:
                trainer.train_iteration()
                for average in averages.values():
                    average.update(trainer.policy)
            if it % args.every and it != args.iterations:
                continue
            record = {**common, "iteration": trainer.iteration, "env_steps": trainer.env_steps}
            policies = {"raw": trainer.policy, **{f"average_{d:g}": a.model for d, a in averages.items()}}
            for name, policy in policies.items():
                values = summary_values(evaluator.run(policy, speed=1.0))
                record[name] = {k.split("/", 1)[1]: round(v, 4) for k, v in values.items()}
            emit(record)
    return 0


if __name__ == "__main__":
    sys.exit(main())
