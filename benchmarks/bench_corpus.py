"""What a corpus costs a training run: one iteration, a sampled evaluation pass, a full pass.

    python benchmarks/bench_corpus.py --motions corpus.npz --split benchmarks/splits/corpus_v1.json
    python benchmarks/bench_corpus.py --device cpu --num-envs 64 --sample-clips 32 ...

Builds the trainer of a corpus run (``--preset``, default wide; the split's training clips, its
validation clips evaluated beside them) and times, each once after a warm-up: a training
iteration (rollout and PPO update), a sampled evaluation pass (``--sample-clips`` of the
training clips) and a full pass (every training clip and the validation clips). One JSON line:
seconds of each, the longest clip (a pass lasts as long as its longest clip), and the share of
wall time evaluation takes at ``--eval-every`` iterations per pass with a full pass every
``--full-every`` passes.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import default_device, device_name, emit, synchronize  # noqa: E402

from farm_warp.motion.selection import select_clips  # noqa: E402
from farm_warp.motion.sources import load_motions  # noqa: E402
from farm_warp.training.presets import make_config  # noqa: E402
from farm_warp.training.runner import Trainer  # noqa: E402
from farm_warp.utils.cli import Parser, add_physics_flag  # noqa: E402


def timed_once(fn, device: str) -> float:
    synchronize(device)
    start = time.perf_counter()
    fn()
    synchronize(device)
    return time.perf_counter() - start


def main(argv: list[str] | None = None) -> int:
    p = Parser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--motions", nargs="+", required=True)
    p.add_argument("--split", required=True)
    p.add_argument("--preset", default="wide")
    p.add_argument("--device", default=default_device())
    p.add_argument("--num-envs", type=int, default=None)
    p.add_argument("--sample-clips", type=int, default=32)
    p.add_argument("--eval-every", type=int, default=10)
    p.add_argument("--full-every", type=int, default=5)
    p.add_argument("--bf16", action="store_true")
    add_physics_flag(p, "auto")
    p.add_argument(
        "--skip-full", action="store_true", help="stop after the sampled pass (a CPU's full pass takes long)"
    )
    args = p.parse_args(argv)
    library = load_motions(args.motions, device=args.device, progress=False)
    train, validation = select_clips(library, split_path=args.split)
    cfg = make_config("base", args.preset, num_envs=args.num_envs, bf16=args.bf16)
    cfg.evaluation.every = args.eval_every
    cfg.evaluation.sample_clips = args.sample_clips
    cfg.evaluation.full_every = args.full_every
    cfg.env.sim.physics = args.physics or "auto"
    record = {
        "bench": "corpus",
        "device": args.device,
        "device_name": device_name(args.device),
        "preset": args.preset,
        "physics": args.physics or "auto",
        "envs": cfg.env.num_envs,
        "train_clips": train.num_clips,
        "validation_clips": validation.num_clips if validation is not None else 0,
        "train_minutes_of_motion": round(float(train.durations.sum()) / 60, 2),
        "longest_clip_s": round(float(max(library.durations.max(), 0.0)), 1),
        "sample_clips": args.sample_clips,
        "eval_every": args.eval_every,
        "full_every": args.full_every,
    }
    with tempfile.TemporaryDirectory() as tmp:
        started = time.perf_counter()
        trainer = Trainer(cfg, train, args.device, tmp, progress=False, validation=validation)
        record["build_s"] = round(time.perf_counter() - started, 1)
        trainer.train_iteration()  # warm-up: compiles, allocates
        iteration = timed_once(trainer.train_iteration, args.device)
        record.update(
            iteration_s=round(iteration, 3), env_steps_per_s=round(cfg.ppo.horizon * cfg.env.num_envs / iteration, 1)
        )
        policy, speed = trainer.evaluated_policy, cfg.evaluation_speed
        sampled = timed_once(lambda: trainer.monitor.evaluate(policy, speed=speed, full=False), args.device)
        record["sampled_pass_s"] = round(sampled, 2)
        emit({**record, "partial": True})  # what is known before the (long) full pass
        if args.skip_full:
            return 0
        full = timed_once(lambda: trainer.monitor.evaluate(policy, speed=speed, full=True), args.device)
    per_pass = ((args.full_every - 1) * sampled + full) / args.full_every
    record.update(
        full_pass_s=round(full, 2),
        eval_share_of_wall_time=round(per_pass / (per_pass + args.eval_every * iteration), 3),
    )
    emit(record)
    return 0


if __name__ == "__main__":
    sys.exit(main())
