"""The CPU demo's training speed alone and beside busy processes, in one run: its fair share.

    python benchmarks/bench_contention.py                       # alone, beside 1 and beside 2 busy processes
    python benchmarks/bench_contention.py --busy 0 1 --iterations 12 --variant one:FARM_WARP_THREADS=1

Each case trains the README's first command (``python -m farm_warp.train``: the ``small`` preset,
16 envs, no evaluations) for ``--iterations`` PPO iterations in a fresh process while ``--busy``
processes spin on the other cores (``while True: pass``, one each), and reads its progress.csv:
env-steps/s over whole iterations (rollout + update), the rollout and the update seconds, from
the second iteration on (the first compiles and warms up). A line per case, then per variant
the ratios to its own alone case and to the first variant's alone case.

``--variant NAME:VAR=VALUE[,VAR=VALUE...]`` runs the cases again with those environment
variables (e.g. FARM_WARP_THREADS, OMP_WAIT_POLICY): thread policies measured side by side. The
variable ARGS, if given, adds its words to the training command (e.g. ARGS=--set env.sim.cpu_threads=1).
"""

from __future__ import annotations

import argparse
import csv
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from common import emit  # noqa: E402

from farm_warp.utils.cli import Parser, non_negative_int, positive_int  # noqa: E402

BUSY = "while True: pass"


def parse_variant(text: str) -> tuple[str, dict[str, str]]:
    name, _, assignments = text.partition(":")
    env = {}
    for item in filter(None, assignments.split(",")):
        key, sep, value = item.partition("=")
        if not sep:
            raise argparse.ArgumentTypeError(f"{item!r}: expected VAR=VALUE")
        env[key] = value
    if not name:
        raise argparse.ArgumentTypeError(f"{text!r}: expected NAME:VAR=VALUE,...")
    return name, env


def run_demo(iterations: int, busy: int, env: dict[str, str], extra: list[str]) -> dict:
    """One training run beside ``busy`` spinning processes; its progress.csv's per-iteration figures."""
    spinners = [subprocess.Popen([sys.executable, "-c", BUSY]) for _ in range(busy)]
    try:
        time.sleep(0.5 if busy else 0.0)  # the spinners running before the demo starts
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "run"
            cmd = [sys.executable, "-m", "farm_warp.train", "--device", "cpu", "--iterations", str(iterations)]
            cmd += ["--eval-every", "0", "--out", str(out), "--quiet", *extra, *env.get("ARGS", "").split()]
            variables = {k: v for k, v in env.items() if k != "ARGS"}
            start = time.perf_counter()
            done = subprocess.run(cmd, env={**os.environ, **variables}, capture_output=True, text=True)
            wall = time.perf_counter() - start
            if done.returncode != 0:
                raise SystemExit(f"the demo failed ({done.returncode}): {done.stderr.strip()[-800:]}")
            with open(out / "progress.csv", newline="") as f:
                rows = [r for r in csv.DictReader(f) if r.get("perf/env_steps_per_s")]
    finally:
        for p in spinners:
            p.kill()
            p.wait()
    timed = rows[1:] or rows

    def median(key: str) -> float:
        return statistics.median(float(r[key]) for r in timed)

    return {
        "env_steps_per_s": round(median("perf/env_steps_per_s"), 1),
        "rollout_s": round(median("perf/rollout_s"), 3),
        "update_s": round(median("perf/update_s"), 3),
        "iterations_timed": len(timed),
        "wall_s": round(wall, 1),
    }


def main(argv: list[str] | None = None) -> None:
    parser = Parser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--busy", type=non_negative_int, nargs="+", default=[0, 1, 2], help="busy processes per case")
    parser.add_argument("--iterations", type=positive_int, default=10, help="PPO iterations per case (default 10)")
    parser.add_argument(
        "--variant",
        type=parse_variant,
        action="append",
        default=None,
        metavar="NAME:VAR=VALUE,...",
        help="environment of a thread policy to measure (repeatable; default: the project's own, 'default')",
    )
    parser.add_argument("--rounds", type=positive_int, default=1, help="repeat every case this many times")
    parser.add_argument("extra", nargs="*", help="further arguments for farm_warp.train (after --)")
    args = parser.parse_args(argv)
    variants = args.variant or [("default", {})]
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    results: dict[tuple[str, int], list[dict]] = {}
    for _ in range(args.rounds):
        for name, env in variants:
            for busy in args.busy:
                r = run_demo(args.iterations, busy, env, args.extra)
                results.setdefault((name, busy), []).append(r)
                record = {"bench": "contention", "case": "run", "variant": name, "env": env, "busy": busy}
                emit({**record, "cores": cores, **r})
    first_alone = None
    for name, env in variants:
        alone = results.get((name, 0))
        base = statistics.median(r["env_steps_per_s"] for r in alone) if alone else None
        first_alone = first_alone or base
        for busy in args.busy:
            speed = statistics.median(r["env_steps_per_s"] for r in results[(name, busy)])
            emit(
                {
                    "bench": "contention",
                    "case": "ratio",
                    "variant": name,
                    "env": env,
                    "busy": busy,
                    "cores": cores,
                    "env_steps_per_s": speed,
                    "of_alone": round(speed / base, 3) if base else None,
                    "of_first_variant_alone": round(speed / first_alone, 3) if first_alone else None,
                }
            )


if __name__ == "__main__":
    main()
