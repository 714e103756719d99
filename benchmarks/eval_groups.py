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
(SEEN_NAME's training clips, its validation clips, neither: "never seen by SEEN_NAME"); with
--families, each split's clips per family (the split file's `families`).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import NoReturn

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from farm_warp.evaluation.report import read_clip_csv, summarize_group  # noqa: E402
from farm_warp.evaluation.rollout import ClipResult  # noqa: E402
from farm_warp.motion.splits import Split, read_split  # noqa: E402
from farm_warp.motion.stats import BANDS, dynamic_band  # noqa: E402

SPLITS = {"validation": "validation", "train": "training"}  # a split file's key: its name here


def fail(message: str) -> NoReturn:
    raise SystemExit(f"eval_groups.py: {message}")


def read_summary(path: Path) -> dict:
    try:
        data = json.loads(path.read_text())
        float(data["speed"]), float(data["band_threshold_m_s"]), dict(data["checkpoints"]), dict(data["physics"])
    except (OSError, json.JSONDecodeError) as e:
        fail(f"{path}: cannot read the evaluation's summary ({e})")
    except (KeyError, TypeError, ValueError) as e:
        fail(f"{path}: not a farm_warp.evaluate summary ({type(e).__name__}: {e})")
    return data


def load_split(path: Path) -> Split:
    try:
        return read_split(path)
    except ValueError as e:
        fail(str(e))


def read_clips(path: Path) -> list[ClipResult]:
    try:
        return read_clip_csv(path)
    except ValueError as e:
        fail(str(e))


def summary_of(clips: list[ClipResult]) -> dict:
    """Counts, and the MPJPEs' means over the successful clips (None where none succeeded)."""
    s = summarize_group(clips)
    succeeded = s["clips"] - s["failures"]
    mean = {k: None if math.isnan(s[k]) else s[k] for k in ("mpjpe_g", "mpjpe_l")}
    return {
        "clips": s["clips"],
        "succeeded": succeeded,
        "success": succeeded / s["clips"],
        "falls": s["falls"],
        "mpjpe_g_mm": mean["mpjpe_g"],
        "mpjpe_l_mm": mean["mpjpe_l"],
    }


def groups(
    clips: list[ClipResult], split: Split, seen: Split | None, seen_name: str, families: bool
) -> list[tuple[str, list[ClipResult]]]:
    """[(group name, clips)] in reading order."""
    out = []
    for key, name in SPLITS.items():
        members = [c for c in clips if split.label(c.name) == key]
        if not members:
            continue
        out.append((name, members))
        if seen is not None:
            for earlier in ("train", "validation"):
                part = [c for c in members if seen.label(c.name) == earlier]
                if part:
                    out.append((f"{name}, {seen_name}'s {SPLITS[earlier]} clips", part))
            new = [c for c in members if seen.label(c.name) is None]
            if new:
                out.append((f"{name}, never seen by {seen_name}", new))
        if families:
            family = {c.name: split.families.get(c.name, "(none)") for c in members}
            for f in sorted(set(family.values())):
                out.append((f"{name}, family {f}", [c for c in members if family[c.name] == f]))
    return out


def check_bands(band_of: dict[str, str], clips: list[ClipResult], split: Split, results: dict, where: Path) -> None:
    """The bands rebuilt from the CSV (speeds to 4 decimals) must hold the clips evaluate counted."""
    for key in SPLITS:
        for band in BANDS:
            counted = results.get(f"Total {key} {band}", {}).get("clips")
            mine = sum(split.label(c.name) == key and band_of[c.name] == band for c in clips)
            if counted is not None and counted != mine:
                fail(f"{where}: {mine} {key} clips are {band} here, the summary counts {counted}")


def rounded(record: dict) -> dict:
    out = dict(record, success=round(record["success"], 4))
    for key in ("mpjpe_g_mm", "mpjpe_l_mm"):
        out[key] = None if record[key] is None else round(record[key], 1)
    return out


def table(records: list[dict]) -> str:
    bands = ("all", *BANDS)
    lines = ["| checkpoint | group | " + " | ".join(bands) + " |", "|---|---|" + "---:|" * len(bands)]
    cells: dict[tuple[str, str], dict[str, str]] = {}
    for r in records:
        error = "-" if r["mpjpe_g_mm"] is None else f"{r['mpjpe_g_mm']:.0f} mm"
        falls = f"{r['falls']} fall" + ("" if r["falls"] == 1 else "s")
        cells.setdefault((r["label"], r["clips_of"]), {})[r["band"]] = (
            f"{100 * r['success']:.1f}% of {r['clips']}, {error}, {falls}"
        )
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

    summary = read_summary(args.eval_dir / "summary.json")
    speed, threshold = float(summary["speed"]), float(summary["band_threshold_m_s"])
    split = load_split(args.split)
    seen = load_split(args.seen_split) if args.seen_split else None
    if args.families and not split.families:
        fail(f"{args.split}: --families, but the split lists no families")
    records = []
    for label, checkpoint in summary["checkpoints"].items():
        path = args.eval_dir / f"clips_{label}.csv"
        if not path.is_file():
            fail(f"{path}: missing (the summary names checkpoint {label!r})")
        clips = read_clips(path)
        unlisted = sum(split.label(c.name) is None for c in clips)
        if unlisted:
            fail(f"{args.split}: {unlisted} of the evaluation's {len(clips)} clips are in neither split")
        band_of = {c.name: dynamic_band(c.mean_joint_speed / speed, threshold) for c in clips}
        check_bands(band_of, clips, split, summary.get("results", {}).get(label, {}), path)
        head = {"bench": "eval_groups", "label": label, "checkpoint": checkpoint, "motions": summary.get("motions")}
        head |= {"split": str(args.split), "physics": summary["physics"].get(label), "speed": speed}
        for name, members in groups(clips, split, seen, args.seen_name, args.families):
            for band in ("all", *BANDS):
                part = [c for c in members if band in ("all", band_of[c.name])]
                if part:
                    records.append(head | {"clips_of": name, "band": band} | summary_of(part))
    lines = "".join(json.dumps(rounded(r)) + "\n" for r in records)
    if args.out:
        args.out.write_text(lines)
    else:
        sys.stdout.write(lines)
    print(table(records), file=sys.stdout if args.out else sys.stderr)


if __name__ == "__main__":
    main()
