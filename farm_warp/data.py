"""Motion data tools.

    python -m farm_warp.data import ~/AMASS/CMU ~/AMASS/KIT --out amass.npz   # AMASS .npz -> one library
    python -m farm_warp.data import ~/mocap/bvh --out mocap.npz                # .bvh (and .npz, DeepMimic .txt)
    python -m farm_warp.data inspect amass.npz                                # clips, durations, fps
    python -m farm_warp.data stats embedded amass.npz --png speeds.png        # joint-speed statistics
    python -m farm_warp.data play cartwheel --motions embedded --out cartwheel.gif  # look at a clip

``import`` skips files it cannot use (naming each with the problem) and still writes the
rest; the output file appears only once complete. BVH and DeepMimic files are retargeted
onto the humanoid (cached per file in FARM_WARP_CACHE). Motion arguments accept a library
file, a motion file or folder (AMASS .npz, .bvh, DeepMimic .txt, mixed), or ``embedded``
(the default DeepMimic clips).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from farm_warp.motion.formats import formats_help, motion_sources
from farm_warp.utils.cli import Parser, add_physics_flag, command_main, open_fraction, positive_float
from farm_warp.utils.names import count, listed, unknown


def cmd_import(args) -> int:
    from itertools import groupby

    from farm_warp.motion.library import MotionLibrary
    from farm_warp.motion.sources import ImportReport, combine, find_motion_files, import_motions

    files, libraries = [], []
    for p in args.paths:
        if p == "embedded":  # the retargeted DeepMimic clips, as --motions embedded loads them
            from farm_warp.motion.sources import load_spec

            libraries.append(load_spec(p, progress=not args.quiet))
            continue
        p = Path(p)
        if not p.exists():
            print(f"  SKIP  {p}: no such file or folder", file=sys.stderr)
            continue
        if p.is_file() and MotionLibrary.is_library_file(p):  # a library written here: its clips as they are
            libraries.append(MotionLibrary.load(p))
            print(f"  ok    {p}  (a motion library: {count(libraries[-1].num_clips, 'clip')})")
            continue
        label = p.name if p.is_dir() else p.parent.name  # each folder given (or a file's folder) is one dataset
        files += [(f, label) for f in find_motion_files(p)]
    if not files and not libraries:
        print("error: no motion files (.npz, .bvh, DeepMimic .txt) found in the given paths", file=sys.stderr)
        return 2
    report = ImportReport()
    progress = not args.quiet and len(files) > 1  # a bar for one file says nothing
    for folder, group in groupby(files, key=lambda f: f[1]):
        part = import_motions([f for f, _ in group], dataset=args.dataset or folder, progress=progress)
        report.imported += part.imported
        report.skipped += part.skipped
    if not report.imported and not libraries and len(files) == 1:  # one file refused: one line says why
        ((path, why),) = report.skipped
        print(f"error: {path}: {why}; {args.out} not written", file=sys.stderr)
        return 2
    for line in report.lines():
        print(line)
    if not report.imported and not libraries:
        print(f"error: none of the {len(files)} files could be imported; {args.out} not written", file=sys.stderr)
        return 2
    if report.imported:
        libraries.append(MotionLibrary.from_clips([c for _, c in report.imported]))
    library = combine(libraries, "cpu")
    if args.drop_implausible:
        library = drop_implausible(library, args)
    library.save(args.out, compact=args.compact)
    total = library.durations.sum()
    skipped = f"; {len(report.skipped)} of {count(len(files), 'file')} skipped" if files else ""
    size = f"{count(library.num_clips, 'clip')}, {count(library.num_frames, 'frame')} ({total / 60:.1f} min)"
    print(f"wrote {args.out}: {size}{skipped}")
    return 0


def plausibility(library, args):
    """Each clip's plausibility check (evaluation/plausibility.py), with the fast recipe's physics."""
    from farm_warp.evaluation.plausibility import PlausibilityConfig, check_clips
    from farm_warp.training.presets import make_config

    cfg = PlausibilityConfig(min_hold_s=args.min_hold)
    env = make_config("base", "fast").env
    if args.physics:
        env.sim.physics = args.physics
    return check_clips(library, env, args.device or "cpu", cfg, progress=not args.quiet)


def drop_implausible(library, args):
    checks = plausibility(library, args)
    bad = [c for c in checks if not c.plausible]
    for c in bad:
        print(f"  DROP  {c.name} ({c.dataset}): {'; '.join(c.problems)}")
    if len(bad) == len(checks):
        raise ValueError(f"every one of the {len(checks)} clips is implausible; {args.out} not written")
    print(f"{len(bad)} of {len(checks)} clips dropped as implausible")
    return library.select([c.name for c in checks if c.plausible])


def cmd_inspect(args) -> int:
    from farm_warp.motion.sources import load_motions

    library = load_motions([args.motions], progress=not args.quiet)
    print(
        f"{count(library.num_clips, 'clip')}, {count(library.num_frames, 'frame')}, {library.durations.sum():.1f} s; "
        f"datasets: {', '.join(library.datasets)}"
    )
    w = max(16, *(len(d) for d in library.datasets))
    print(f"{'clip':40s} {'dataset':{w}s} {'frames':>7s} {'seconds':>8s} {'fps':>5s}")
    for c in library.clips:
        print(f"{c.name[:40]:40s} {c.dataset:{w}s} {c.num_frames:7d} {c.duration:8.2f} {c.fps:5.0f}")
    if args.check:
        checks = plausibility(library, args)
        bad = [c for c in checks if not c.plausible]
        print(f"\nplausibility: {len(bad)} of {len(checks)} clips flagged")
        for c in bad:
            print(f"  {c.name} ({c.dataset}): {'; '.join(c.problems)}")
        for d in library.datasets:
            n = sum(c.dataset == d for c in checks)
            print(f"  {d}: {sum(c.dataset == d for c in bad)} of {n} flagged")
    return 0


def cmd_split(args) -> int:
    from farm_warp.motion.sources import load_motions
    from farm_warp.motion.splits import make_split, write_split
    from farm_warp.motion.stats import clip_bands

    if not str(args.out).endswith(".json"):
        raise ValueError(f"--out {args.out}: a split file must end in .json")
    if Path(args.out).exists():  # runs record their split file by name: replacing it changes theirs
        raise ValueError(f"--out {args.out}: the file exists; give another name (or delete it)")
    library = load_motions(args.motions, progress=not args.quiet)
    bands = clip_bands(library)
    split = make_split(bands, {c.name: c.dataset for c in library.clips}, args.validation, args.seed)
    if not split.validation:
        raise ValueError(
            f"no (dataset, band) group of {', '.join(args.motions)} has two clips to split: nothing for validation"
        )
    write_split(split, args.out, motions=args.motions, seed=args.seed, stratified_by="dataset and dynamic band")
    print(f"wrote {args.out}: {len(split.train)} training and {len(split.validation)} validation clips")
    held_out = set(split.validation)
    counts: dict[tuple[str, str], list[int]] = {}  # (dataset, band) -> [train, validation]
    for c in library.clips:
        counts.setdefault((c.dataset, bands[c.name]), [0, 0])[c.name in held_out] += 1
    for (dataset, band), (train, held) in sorted(counts.items()):
        print(f"  {dataset}, {band}: {train} train, {held} validation")
    return 0


def cmd_stats(args) -> int:
    import numpy as np

    from farm_warp.motion.sources import load_spec
    from farm_warp.motion.stats import clip_speed_table, frame_joint_speed, plot_speed_survival

    if args.png and Path(args.png).suffix.lower() not in (".png", ".svg", ".pdf"):
        raise ValueError(f"--png {args.png}: the plot is written as .png, .svg or .pdf; name the file so")
    per_dataset = {}
    libraries = {spec: load_spec(spec, progress=not args.quiet) for spec in args.motions}
    w = max(16, *(len(d) for library in libraries.values() for d in library.datasets))
    print(f"{'clip':40s} {'dataset':{w}s} {'mean m/s':>9s} {'peak m/s':>9s}")
    for spec, library in libraries.items():
        label = Path(spec).stem if spec != "embedded" else "embedded (DeepMimic)"
        for row in clip_speed_table(library):
            print(
                f"{row['clip'][:40]:40s} {row['dataset']:{w}s} {row['mean_joint_speed']:9.3f} "
                f"{row['peak_joint_speed']:9.3f}"
            )
        per_dataset[label] = np.concatenate([frame_joint_speed(library, i) for i in range(library.num_clips)])
    for label, v in per_dataset.items():
        print(f"{label}: {len(v)} frames, mean {v.mean():.3f} m/s, 95th percentile {np.percentile(v, 95):.3f} m/s")
    if args.png:
        plot_speed_survival(per_dataset, args.png)
        print(f"wrote {args.png}")
    return 0


def cmd_play(args) -> int:
    """Render one reference clip alone (no physics): to inspect imported data before training."""
    from farm_warp.evaluation.video import render
    from farm_warp.motion.sources import load_motions

    library = load_motions([args.motions], progress=not args.quiet)
    if args.clip not in library.names:
        containing = [n for n in library.names if args.clip.lower() in n.lower()]
        hint = (
            f"; names containing it: {listed(containing, 8)}" if containing else f"; its clips: {listed(library.names)}"
        )
        raise ValueError(unknown("clips", [args.clip], library.names, f"in {args.motions}") + hint)
    c = library.names.index(args.clip)
    start, frames = int(library.clip_start_np[c]), int(library.clip_frames_np[c])
    ref = library.frames["body_pos"][start : start + frames].numpy()
    if args.speed != 1.0:  # resample the positions as the env plays them: frame k at time k dt v
        times = np.arange(0.0, (frames - 1) / library.clips[c].fps + 1e-9, args.speed / 30.0) * library.clips[c].fps
        lo = np.minimum(times.astype(int), frames - 2)
        a = (times - lo)[:, None, None]
        ref = (1 - a) * ref[lo] + a * ref[lo + 1]
    out = Path(args.out or f"{args.clip.replace('/', '_')}.gif")
    stride = 2  # render's default: every other 1/30 s frame
    render(ref, out, title=f"{args.clip} (reference, {args.speed:g}x)", speed=args.speed, stride=stride)
    print(f"wrote {out}: {len(range(0, len(ref), stride))} frames (every other one of the {len(ref)} played)")
    return 0


def plausible_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--min-hold",
        type=positive_float,
        default=0.3,
        metavar="S",
        help="the PD replay of a plausible clip keeps the reference at least S seconds from any start (default 0.3)",
    )
    p.add_argument("--device", help="device of the plausibility replay (default: cpu)")
    add_physics_flag(p, "auto")


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(
        prog="python -m farm_warp.data", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    common = Parser(add_help=False)  # a parent only (its flags); argparse's stubs want the subparsers' class
    common.add_argument("--quiet", action="store_true", help="no progress bars")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("import", parents=[common], help="motion files or folders -> one motion library file")
    p.add_argument(
        "paths",
        nargs="+",
        help=f"{formats_help()} files, folders of them (recursive), 'embedded', or motion libraries written "
        "by this command (merged, their clips and datasets as they are)",
    )
    p.add_argument("--out", required=True, help="library file to write (.npz)")
    p.add_argument("--dataset", help="dataset label of every imported file's clip (default: each clip's folder name)")
    p.add_argument(
        "--compact",
        action="store_true",
        help="store only the root trajectory and hinge angles (about 1/6 the size; loading re-derives the "
        "rest by FK): a corpus small enough to carry to a GPU machine",
    )
    p.add_argument(
        "--drop-implausible",
        action="store_true",
        help="leave out clips that fail the plausibility check (see inspect --check), with the reason",
    )
    plausible_flags(p)
    p.set_defaults(func=cmd_import)
    p = sub.add_parser("inspect", parents=[common], help="list the clips of a motion source")
    p.add_argument("motions", help=motion_sources())
    p.add_argument(
        "--check",
        action="store_true",
        help="also check each clip's plausibility: the reference sinking into or floating above the "
        "ground, and a PD replay (no policy) from every second that loses the reference at once",
    )
    plausible_flags(p)
    p.set_defaults(func=cmd_inspect)
    p = sub.add_parser(
        "stats",
        parents=[common],
        help="per clip, the mean and the peak over frames of the joints' mean speed (m/s; 'high-dynamic' "
        "is a mean above 1.25), and their survival function",
    )
    p.add_argument("motions", nargs="+", help="one or more motion sources (each is one dataset)")
    p.add_argument("--png", metavar="OUT.png", help="write the survival-function plot here")
    p.set_defaults(func=cmd_stats)
    p = sub.add_parser(
        "split",
        parents=[common],
        help="a train / validation split of a motion source for train --split and evaluate --split",
        description="Draws a split stratified by dataset and dynamic band (a mean joint speed above "
        "1.25 m/s is high-dynamic): of every such group of two clips or more, about --validation of "
        "them (at least one, and never all) are held out. Clips are held out one by one: takes of one performer or "
        "one motion may fall on both sides; list them yourself for a stricter split (the file format: "
        "farm_warp/motion/splits.py).",
    )
    p.add_argument("motions", nargs="+", help=motion_sources())
    p.add_argument("--out", required=True, metavar="SPLIT.json", help="the split file to write")
    p.add_argument("--validation", type=open_fraction, default=0.15, help="share held out (default 0.15)")
    p.add_argument("--seed", type=int, default=0, help="which clips are drawn (default 0)")
    p.set_defaults(func=cmd_split)
    p = sub.add_parser("play", parents=[common], help="render one reference clip to a GIF (headless)")
    p.add_argument("clip", help="clip name (see inspect)")
    p.add_argument("--motions", default="embedded", help=f"{motion_sources()} (default: embedded)")
    p.add_argument("--out", help="animation to write, .gif or .mp4 (default: <clip>.gif)")
    p.add_argument("--speed", type=positive_float, default=1.0, help="playback speed (default 1.0)")
    p.set_defaults(func=cmd_play)
    return parser


def main(argv: list[str] | None = None) -> int:
    def early(args) -> dict:
        sources = getattr(args, "paths", None) or getattr(args, "motions", None)
        return {"motions": [sources] if isinstance(sources, str) else sources, "device": getattr(args, "device", None)}

    def body(args) -> int:
        if args.command == "import" and not str(args.out).endswith(".npz"):
            raise ValueError(f"--out {args.out}: a motion library file must end in .npz")
        return args.func(args)

    return command_main(argv, build_parser().parse_args, early, body)


if __name__ == "__main__":
    sys.exit(main())
