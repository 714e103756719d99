"""An evaluation's clips regrouped by what a checkpoint was trained on: JSON lines and a table.

    python benchmarks/eval_groups.py runs/eval_v2 --split benchmarks/splits/corpus_v2.json \\
        --seen-split benchmarks/splits/corpus_v1.json --seen-name base_corpus --families

`farm_warp.evaluate --split` reports each split and dynamic band. A base continued on a larger
corpus (corpus_v2 from a corpus_v1 base) needs more: which of its validation clips the base it
started from had already trained on, which were new to both, and each motion family apart. This
reads the evaluation's `summary.json` and `clips_<label>.csv` (every checkpoint it holds) and
writes, per checkpoint, group and band (all, low-dynamic, high-dynamic, by the clip's mean joint
speed at 1.0x): clips, successes, success, falls, and MPJPE_g / MPJPE_l over successful clips.

Groups: each split of --split; with --seen-split, a split's clips by the earlier split each was in
(SEEN_NAME's training clips, its validation clips, neither: "never seen by SEEN_NAME"); with --families,
each split's clips per family (the split file's `families`).
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from farm_warp.motion.splits import Split, read_split  # noqa: E402
from farm_warp.motion.stats import BANDS, dynamic_band  # noqa: E402

SPLITS = {"validation": "validation", "train": "training"}


def fail(message: str) -> None:
    print(f"eval_groups.py: {message}", file=sys.stderr)
    raise SystemExit(2)


def read_json(path: Path, what: str) -> dict:
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as e:
        fail(f"{path}: cannot read the {what} ({e})")
    if not isinstance(data, dict):
        fail(f"{path}: not a {what} (a JSON object)")
    return data


def load_split(path: Path) -> Split:
    try:
        return read_split(path)
    except ValueError as e:
        fail(str(e))
        raise


def read_clips(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    need = {"clip", "success", "fell", "mpjpe_g_mm", "mpjpe_l_mm", "mean_joint_speed_m_s"}
    if not rows or not need <= set(rows[0]):
        fail(f"{path}: not an evaluation's per-clip CSV (needs {', '.join(sorted(need))})")
    return rows


def summary_of(rows: list[dict]) -> dict:
    ok = [r for r in rows if r["success"] == "1"]

    def mean(key: str) -> float | None:
        return round(float(np.mean([float(r[key]) for r in ok])), 1) if ok else None

    return {
        "clips": len(rows),
        "succeeded": len(ok),
        "success": round(len(ok) / len(rows), 4),
        "falls": sum(r["fell"] == "1" for r in rows),
        "mpjpe_g_mm": mean("mpjpe_g_mm"),
        "mpjpe_l_mm": mean("mpjpe_l_mm"),
    }


def groups(rows: list[dict], split: Split, seen: Split | None, seen_name: str, families: bool):
    """[(group name, rows)] in reading order."""
    out = []
    for key, name in SPLITS.items():
        members = [r for r in rows if split.label(r["clip"]) == key]
        if not members:
            continue
        out.append((name, members))
        if seen is not None:
            for earlier in ("train", "validation"):
                part = [r for r in members if seen.label(r["clip"]) == earlier]
                if part:
                    out.append((f"{name}, {seen_name}'s {SPLITS[earlier]} clips", part))
            new = [r for r in members if seen.label(r["clip"]) is None]
            if new:
                out.append((f"{name}, never seen by {seen_name}", new))
        if families:
            family = {r["clip"]: split.families.get(r["clip"], "?") for r in members}
            for f in sorted(set(family.values())):
                out.append((f"{name}, family {f}", [r for r in members if family[r["clip"]] == f]))
    return out


def table(records: list[dict]) -> str:
    bands = ("all", *BANDS)
    lines = ["| checkpoint | clips | " + " | ".join(bands) + " |", "|---|---|" + "---:|" * len(bands)]
    cells: dict[tuple[str, str], dict[str, str]] = {}
    for r in records:
        g = "-" if r["mpjpe_g_mm"] is None else f"{r['mpjpe_g_mm']:.0f} mm"
        text = f"{100 * r['succeeded'] / r['clips']:.1f}% of {r['clips']}, {g}, {r['falls']} falls"
        cells.setdefault((r["label"], r["clips_of"]), {})[r["band"]] = text
    for (label, group), row in cells.items():
        lines.append(f"| {label} | {group} | " + " | ".join(row.get(b, "-") for b in bands) + " |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("eval_dir", type=Path, help="an evaluate --out directory (summary.json, clips_*.csv)")
    p.add_argument("--split", type=Path, required=True, help="the split the evaluation used")
    p.add_argument("--seen-split", type=Path, help="the split an earlier checkpoint trained on")
    p.add_argument("--seen-name", default="the earlier checkpoint", help="that checkpoint's name in the groups")
    p.add_argument("--families", action="store_true", help="each split's families apart")
    p.add_argument("--out", type=Path, help="write the JSON lines here (default: stdout, then the table)")
    args = p.parse_args(argv)

    summary = read_json(args.eval_dir / "summary.json", "evaluation summary")
    try:
        speed, threshold = float(summary["speed"]), float(summary["band_threshold_m_s"])
        checkpoints, physics = dict(summary["checkpoints"]), dict(summary["physics"])
    except (KeyError, TypeError, ValueError) as e:
        fail(f"{args.eval_dir / 'summary.json'}: not a farm_warp.evaluate summary ({e})")
    split = load_split(args.split)
    seen = load_split(args.seen_split) if args.seen_split else None
    records = []
    for label, checkpoint in checkpoints.items():
        path = args.eval_dir / f"clips_{label}.csv"
        if not path.is_file():
            fail(f"{path}: missing (the summary names checkpoint {label!r})")
        rows = read_clips(path)
        unlisted = sum(split.label(r["clip"]) is None for r in rows)
        if unlisted:
            fail(f"{args.split}: {unlisted} of the evaluation's {len(rows)} clips are in neither split")
        for name, members in groups(rows, split, seen, args.seen_name, args.families):
            band_of = [dynamic_band(float(r["mean_joint_speed_m_s"]) / speed, threshold) for r in members]
            for band in ("all", *BANDS):
                part = [r for r, b in zip(members, band_of, strict=True) if band in ("all", b)]
                if part:
                    head = {"bench": "eval_groups", "label": label, "checkpoint": checkpoint}
                    head |= {"motions": summary.get("motions"), "split": str(args.split)}
                    head |= {"physics": physics.get(label), "speed": speed, "clips_of": name, "band": band}
                    records.append(head | summary_of(part))
    lines = "".join(json.dumps(r) + "\n" for r in records)
    if args.out:
        args.out.write_text(lines)
    else:
        sys.stdout.write(lines)
    print(table(records), file=sys.stderr if not args.out else sys.stdout)


if __name__ == "__main__":
    main()
