"""The corpus split (benchmarks/splits/corpus_v1.json): embedded + ASAP + CMU + Bandai Namco clips,
85% train and 15% validation, stratified by source and motion family, the high-dynamic families
(spins, flips, kicks and punches, ballet) pooled across sources so that each is in both lists.

    python benchmarks/make_split.py --data ../shared/data --out benchmarks/splits/corpus_v1.json

Families: DeepMimic clips by motion; ASAP clips by their name's motion (levels together); CMU
trials by their description in cmu_data.csv; Bandai Namco clips by content (walks in every
direction together, the greetings and gestures together)."""

from __future__ import annotations

import argparse
import csv
import re
import sys
from pathlib import Path

from farm_warp.motion.deepmimic import CLIP_NAMES
from farm_warp.motion.splits import make_split, write_split
from farm_warp.utils.cli import Parser

HIGH_DYNAMIC = ("spin", "flip", "strike", "ballet")  # kicks and punches: one "strike" family (one of each here)
DEEPMIMIC = {
    "walk": "walk",
    "run": "run",
    "jump": "jump",
    "kick": "strike",
    "punch": "strike",
    "spin": "spin",
    "spinkick": "spin",
    "backflip": "flip",
    "cartwheel": "flip",
    "roll": "floor",
    "crawl": "floor",
    "dance_a": "dance",
    "dance_b": "dance",
    "getup_faceup": "floor",
    "getup_facedown": "floor",
}
ASAP = {
    "jump_forward": "jump",
    "side_jump": "jump",
    "shoot": "shoot",
    "single_foot_balance": "balance",
    "squat": "squat",
    "step_forward_back": "step",
    "step_forward_forward": "step",
    "walk": "walk",
}
BANDAI = {
    "walk": "walk",
    "walk-back": "walk",
    "walk-left": "walk",
    "walk-right": "walk",
    "run": "run",
    "dash": "run",
    "bow": "gesture",
    "bye": "gesture",
    "byebye": "gesture",
    "guide": "gesture",
    "call": "gesture",
    "respond": "gesture",
    "dance-short": "dance",
    "dance-long": "dance",
    "punch": "strike",
    "kick": "strike",
    "slash": "slash",
}


def cmu_family(description: str) -> str:
    d = description.lower()
    for key, family in (
        ("dance", "ballet"),
        ("basketball", "basketball"),
        ("walk", "walk"),
        ("run", "run"),
        ("jump", "jump"),
        ("punch", "strike"),
        ("sword", "swordplay"),
        ("bend", "bend"),
        ("wash", "wash"),
    ):
        if key in d:
            return family
    return "other"


def corpus_families(data: Path) -> tuple[dict[str, str], dict[str, str]]:
    families, datasets = {}, {}
    for name in CLIP_NAMES:
        families[name], datasets[name] = DEEPMIMIC[name], "deepmimic"
    for f in sorted((data / "asap_smpl").glob("*.npz")):
        motion = re.sub(r"^video_|_level\d+_filter_amass$", "", f.stem)
        families[f.stem], datasets[f.stem] = ASAP[motion], "asap_smpl"
    with open(data / "cmu_bvh" / "cmu_data.csv", newline="") as fh:
        described = {
            f"{int(r['Subject']):03d}_{int(r['Trial #']):02d}": r["Motion Description"] for r in csv.DictReader(fh)
        }
    for f in sorted((data / "cmu_bvh").glob("*.bvh")):
        families[f.stem], datasets[f.stem] = cmu_family(described.get(f.stem, "")), "cmu_bvh"
    for f in sorted((data / "bandai1_bvh").glob("*.bvh")):
        content = f.stem.split("_")[1]
        families[f.stem], datasets[f.stem] = BANDAI[content], "bandai1_bvh"
    return families, datasets


def main(argv: list[str] | None = None) -> int:
    p = Parser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--data", type=Path, default=Path("../shared/data"))
    p.add_argument("--out", type=Path, default=Path("benchmarks/splits/corpus_v1.json"))
    p.add_argument("--validation-share", type=float, default=0.15)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    families, datasets = corpus_families(args.data)
    split = make_split(families, datasets, args.validation_share, args.seed, pooled=HIGH_DYNAMIC)
    write_split(
        split,
        args.out,
        corpus="embedded + asap_smpl + cmu_bvh + bandai1_bvh",
        seed=args.seed,
        validation_share=args.validation_share,
        pooled=list(HIGH_DYNAMIC),
    )
    print(f"wrote {args.out}: {len(split.train)} train, {len(split.validation)} validation clips")
    for family in sorted(set(families.values())):
        t = sum(families[n] == family for n in split.train)
        v = sum(families[n] == family for n in split.validation)
        print(f"  {family:12s} train {t:3d}  validation {v:3d}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
