"""Learning benchmarks: minutes and env-steps until the tracker reaches a success rate.

    python benchmarks/bench_learn.py --case walk --clips walk --target 1.0 --minutes 5
    python benchmarks/bench_learn.py --case asap_walk --motions ../shared/data/asap_smpl \\
        --clips video_walk_level1_filter_amass --target 1.0 --minutes 5
    python benchmarks/bench_learn.py --case all46 --motions embedded ../shared/data/asap_smpl \\
        --target 0.9 --minutes 20 --stop-after 9          # then again with --resume to continue
    python benchmarks/bench_learn.py --plot learn.png runs/learn_all46 runs/learn_walk

Each run trains with ``python -m farm_warp.train`` (the preset's recipe, deterministic
evaluation of every training clip every few iterations, training stops at the target) into
``--out`` (default runs/learn_<case>) and prints one JSON line: whether and when the target
was reached (minutes of training, counted across --resume; env-steps), and the last
evaluation's success rate and MPJPE_g / MPJPE_l (mm, over successful clips). ``--stop-after``
ends a segment early with a checkpoint; ``--resume`` continues it, so a run survives losing
the machine between segments. Any other argument goes to farm_warp.train unchanged.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import default_device, device_name, emit  # noqa: E402

from farm_warp import train as train_cli  # noqa: E402
from farm_warp.policy.files import load_checkpoint  # noqa: E402
from farm_warp.utils.cli import Parser, fraction, positive_float  # noqa: E402


def summarize(case: str, out: Path, target: float, minutes: float, device: str) -> dict:
    with open(out / "progress.csv", newline="") as f:
        rows = [r for r in csv.DictReader(f) if r.get("eval/success")]
    if not rows:
        raise SystemExit(f"{out / 'progress.csv'}: no evaluation rows (is --eval-every 0?)")
    hit = next((r for r in rows if float(r["eval/success"]) >= target - 1e-9), None)
    last = rows[-1]  # training ends with an evaluation of the final policy
    ckpt = load_checkpoint(out)
    cfg = ckpt["config"]
    number = lambda r, k: round(float(r[k]), 1) if r.get(k) else None  # noqa: E731
    return {
        "bench": "learn",
        "case": case,
        "device": device_name(device),
        "preset": cfg["preset"],
        "envs": cfg["env"]["num_envs"],
        "weight_average_decay": cfg.get("weight_average_decay", 0.0),
        "clips": len(ckpt["motion_manifest"]),
        "target_success": target,
        "budget_min": minutes,
        "reached": hit is not None,
        "minutes_to_target": number(hit, "time/train_min") if hit else None,
        "env_steps_to_target": int(float(hit["env_steps"])) if hit else None,
        "minutes_trained": number(last, "time/train_min"),
        "env_steps": int(float(last["env_steps"])),
        "iterations": int(ckpt["iteration"]),
        "final_success": float(last["eval/success"]),
        "final_mpjpe_g_mm": number(last, "eval/mpjpe_g_mm"),
        "final_mpjpe_l_mm": number(last, "eval/mpjpe_l_mm"),
        "final_mpjpe_g_all_mm": number(last, "eval/mpjpe_g_all_mm"),
        "run": str(out),
    }


def main(argv: list[str] | None = None) -> int:
    p = Parser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--case", help="name of the case (JSON field and default run directory)")
    p.add_argument("--target", type=fraction, default=0.9, help="target success rate (default 0.9)")
    p.add_argument("--minutes", type=positive_float, default=20.0, help="training budget in minutes")
    p.add_argument("--out", help="run directory (default: runs/learn_<case>)")
    p.add_argument("--resume", action="store_true", help="continue the run in --out")
    p.add_argument("--plot", metavar="PNG", help="draw the learning curves of the given run directories instead")
    args, rest = p.parse_known_args(argv)
    if args.plot:
        from farm_warp.evaluation.plots import learning_curves

        runs = {Path(r).name: Path(r) / "progress.csv" for r in rest}
        missing = [str(c) for c in runs.values() if not c.exists()]
        if not runs or missing:
            p.error(f"--plot needs run directories with a progress.csv (missing: {missing or 'no runs given'})")
        print(learning_curves(runs, Path(args.plot)) or "no evaluation rows to plot")
        return 0
    if not args.case:
        p.error("--case is required")
    out = Path(args.out or f"runs/learn_{args.case}")
    device = next((rest[i + 1] for i, a in enumerate(rest[:-1]) if a == "--device"), None) or default_device()
    train_args = ["--target-success", str(args.target), "--time-limit", str(args.minutes), *rest]
    train_args = (["--resume", str(out)] if args.resume else ["--out", str(out)]) + train_args
    with contextlib.redirect_stdout(sys.stderr):  # stdout carries the JSON line alone
        code = train_cli.main(train_args)
    if code != 0:
        return code
    emit(summarize(args.case, out, args.target, args.minutes, device))
    return 0


if __name__ == "__main__":
    sys.exit(main())
