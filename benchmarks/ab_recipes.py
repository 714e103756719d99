"""A/B of training recipes: the same clips, seed and training minutes for each, one curve file.

    python benchmarks/ab_recipes.py --minutes 6 --motions embedded ../shared/data/asap_smpl \\
        --recipe fast fast-bins=fast,env.start_bins.enabled=true wide --out runs/ab46
    python benchmarks/ab_recipes.py ... --seeds 0 1            # the same recipes with two seeds (the noise)
    python benchmarks/ab_recipes.py --out runs/ab46 --report   # curves and plot from what has run

A recipe is ``NAME=PRESET[,KEY=VALUE...]`` (``--set`` overrides of farm_warp.train), or just a
preset name. Each (recipe, seed) trains with ``python -m farm_warp.train`` into
``OUT/NAME-sSEED`` for ``--minutes`` of training (counted across resumes, evaluations
included), with the deterministic evaluation of every training clip every ``--eval-every``
iterations. A run that has a checkpoint resumes, so a call that runs out of machine
(``--stop-after MIN`` per invocation) continues in the next. Then ``OUT/curves.jsonl`` holds
one line per evaluation (recipe, seed, minutes, env-steps, success, survived share, MPJPE_g
all clips) and ``OUT/curves.png`` plots success and survived share against minutes.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from farm_warp import train as train_cli
from farm_warp.training.presets import PRESETS
from farm_warp.utils.cli import Parser, positive_float


@dataclass
class Recipe:
    name: str
    preset: str
    overrides: list[str]


def parse_recipe(text: str) -> Recipe:
    name, sep, rest = text.partition("=")
    parts = rest.split(",") if sep else [name]
    preset, overrides = parts[0], [p for p in parts[1:] if p]
    if preset not in PRESETS:
        raise SystemExit(f"--recipe {text!r}: unknown preset {preset!r} (choose from {', '.join(PRESETS)})")
    bad = [o for o in overrides if "=" not in o]
    if bad:
        raise SystemExit(f"--recipe {text!r}: overrides must be KEY=VALUE, got {bad}")
    if not name.replace("-", "").replace("_", "").replace(".", "").isalnum():
        raise SystemExit(f"--recipe {text!r}: the name {name!r} must be letters, digits, '-', '_' or '.'")
    return Recipe(name, preset, overrides)


def train_args(recipe: Recipe, seed: int, args, run: Path) -> list[str]:
    if (run / "checkpoints" / "latest.pt").exists():
        out = ["--resume", str(run)]
    else:
        out = ["--preset", recipe.preset, "--seed", str(seed), "--out", str(run)]
        for kv in recipe.overrides:
            out += ["--set", kv]
        if args.motions:
            out += ["--motions", *args.motions]
        if args.clips:
            out += ["--clips", *args.clips]
        if args.num_envs:
            out += ["--num-envs", str(args.num_envs)]
        if args.bf16:
            out += ["--bf16"]
    out += ["--time-limit", str(args.minutes), "--eval-every", str(args.eval_every), "--quiet"]
    if args.device:
        out += ["--device", args.device]
    return out


def curve(recipe: str, seed: int, run: Path) -> list[dict]:
    path = run / "progress.csv"
    if not path.exists():
        return []
    with open(path, newline="") as f:
        rows = [r for r in csv.DictReader(f) if r.get("eval/success")]
    number = lambda r, k: float(r[k]) if r.get(k) else None  # noqa: E731
    return [
        {
            "recipe": recipe,
            "seed": seed,
            "iteration": int(r["iteration"]),
            "minutes": number(r, "time/train_min"),
            "env_steps": number(r, "env_steps"),
            "success": number(r, "eval/success"),
            "survived_share": number(r, "eval/survived_share"),
            "mpjpe_g_all_mm": number(r, "eval/mpjpe_g_all_mm"),
            "clips_failed": number(r, "eval/clips_failed"),
        }
        for r in rows
    ]


def plot(lines: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharex=True)
    runs = sorted({(r["recipe"], r["seed"]) for r in lines})
    for recipe, seed in runs:
        rows = [r for r in lines if (r["recipe"], r["seed"]) == (recipe, seed)]
        for ax, key in zip(axes, ("success", "survived_share"), strict=True):
            ax.plot([r["minutes"] for r in rows], [r[key] for r in rows], marker=".", label=f"{recipe} (seed {seed})")
    for ax, title in zip(axes, ("deterministic evaluation: success", "survived share of frames"), strict=True):
        ax.set_title(title)
        ax.set_xlabel("training minutes")
        ax.set_ylim(0, 1)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def report(out: Path, recipes: list[Recipe] | None, seeds: list[int] | None) -> list[dict]:
    """Every run under ``out`` (or the given recipes and seeds): curves.jsonl, curves.png."""
    runs = []
    if recipes is not None and seeds is not None:
        runs = [(r.name, s, out / f"{r.name}-s{s}") for r in recipes for s in seeds]
    else:
        for run in sorted(p for p in out.iterdir() if (p / "progress.csv").exists()):
            name, _, seed = run.name.rpartition("-s")
            if name and seed.isdigit():
                runs.append((name, int(seed), run))
    lines = [line for name, seed, run in runs for line in curve(name, seed, run)]
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "curves.jsonl", "w") as f:
        for line in lines:
            f.write(json.dumps(line) + "\n")
    if lines:
        plot(lines, out / "curves.png")
    return lines


def main(argv: list[str] | None = None) -> int:
    p = Parser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--recipe", nargs="+", default=["fast"], metavar="NAME=PRESET[,KEY=VALUE...]")
    p.add_argument("--seeds", nargs="+", type=int, default=[0])
    p.add_argument("--minutes", type=positive_float, default=6.0, help="training minutes per run (default 6)")
    p.add_argument(
        "--stop-after",
        type=positive_float,
        metavar="MIN",
        help="end this invocation after MIN minutes of wall time (the runs resume next time)",
    )
    p.add_argument("--eval-every", type=int, default=10, help="iterations between evaluations (default 10)")
    p.add_argument("--motions", nargs="+")
    p.add_argument("--clips", nargs="+")
    p.add_argument("--num-envs", type=int)
    p.add_argument("--bf16", action="store_true")
    p.add_argument("--device")
    p.add_argument("--out", type=Path, default=Path("runs/ab"))
    p.add_argument("--report", action="store_true", help="only write curves.jsonl and curves.png from OUT")
    p.add_argument(
        "--no-warmup",
        action="store_true",
        help="skip the one-iteration run that compiles the kernels first (else the first recipe's minutes include it)",
    )
    args = p.parse_args(argv)
    if args.report:
        lines = report(args.out, None, None)
        print(f"wrote {args.out / 'curves.jsonl'} ({len(lines)} evaluations)")
        return 0
    recipes = [parse_recipe(r) for r in args.recipe]
    if len({r.name for r in recipes}) != len(recipes):
        raise SystemExit("--recipe: two recipes share a name")
    if not args.no_warmup:  # compile the kernels and warm torch outside every run's minutes
        with tempfile.TemporaryDirectory() as tmp:
            warm = train_args(recipes[0], args.seeds[0], args, Path(tmp) / "warmup")
            warm[warm.index("--time-limit") + 1] = "0.01"
            train_cli.main(warm + ["--iterations", "1"])
    started = time.perf_counter()
    for recipe in recipes:
        for seed in args.seeds:
            left = None if args.stop_after is None else args.stop_after - (time.perf_counter() - started) / 60
            if left is not None and left <= 0.2:
                print(f"== {recipe.name} seed {seed}: no time left in this invocation", file=sys.stderr)
                continue
            run = args.out / f"{recipe.name}-s{seed}"
            extra = [] if left is None else ["--stop-after", f"{left:.2f}"]
            print(f"== {recipe.name} seed {seed} -> {run}", file=sys.stderr)
            code = train_cli.main(train_args(recipe, seed, args, run) + extra)
            if code != 0:
                print(f"== {recipe.name} seed {seed}: farm_warp.train exited {code}", file=sys.stderr)
    lines = report(args.out, recipes, args.seeds)
    for recipe in recipes:
        for seed in args.seeds:
            rows = [r for r in lines if (r["recipe"], r["seed"]) == (recipe.name, seed)]
            if rows:
                print(json.dumps({"bench": "ab", **rows[-1], "best_success": max(r["success"] for r in rows)}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
