"""Evaluate motion trackers the way the FARM paper reports them.

  python -m farm_warp.evaluate --checkpoint runs/farm --motions amass_test.npz asap.npz --out runs/eval_farm
  python -m farm_warp.evaluate --checkpoint runs/base --checkpoint runs/farm --motions hard.npz --speed 1.25
  python -m farm_warp.evaluate --checkpoint base.pt --checkpoint farm_a.pt --checkpoint farm_b.pt --split s.json
  python -m farm_warp.evaluate --checkpoint runs/farm --motions embedded --plot-clips cartwheel --export-usd runs/usd

Every clip is played once from its first frame, one env per clip, with deterministic
actions, on flat ground, at --speed. As in the paper, a clip fails if its global MPJPE
exceeds 0.5 m at any frame (falls are counted beside it). The paper reports native speed
(1.0, the default); FARM mines its training clips at 1.25x. Each motion argument is one
dataset. Writes, under --out:
  table.md        Success / MPJPE_g / MPJPE_l per dataset and in total, one row per checkpoint,
                  then failures / falls and the all-clip means, then the low-dynamic and the
                  high-dynamic clips apart (mean joint speed at 1.0x above --band-threshold) with,
                  for FARM, the active experts per band
  compare.md      (two checkpoints or more) every metric of each later checkpoint relative to the
                  first, and the relative reduction of the failure rate
  clips_<run>.csv per-clip results; summary.json everything above as numbers
  plots/          expert usage per dataset, MPJPE_g over time for --plot-clips, and the share of
                  the reference clips' frames above each joint speed (reference_joint_speeds.png)
With --export-usd DIR, an animated .usda per --plot-clips clip (simulated humanoid coloured by
its active experts, reference as a ghost); with --video DIR, the same as a GIF rendered headless.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from farm_warp.motion.formats import motion_sources
from farm_warp.motion.stats import HIGH_DYNAMIC_M_S
from farm_warp.policy.files import CheckpointError
from farm_warp.utils.cli import (
    Parser,
    add_physics_flag,
    command_main,
    playback_speed,
    positive_float,
    positive_int,
)
from farm_warp.utils.names import unknown as unknown_names

if TYPE_CHECKING:
    from farm_warp.motion.library import MotionLibrary


def build_parser() -> argparse.ArgumentParser:
    p = Parser(
        prog="python -m farm_warp.evaluate", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument(
        "--checkpoint",
        action="append",
        required=True,
        metavar="CKPT",
        help="checkpoint file or run directory (its checkpoints/latest.pt); repeat it to compare several "
        "against the first (e.g. a base and its FARM variants), each on the same clips",
    )
    p.add_argument(
        "--motions",
        nargs="+",
        metavar="SPEC",
        help=f"datasets, one per argument: {motion_sources()} (default: embedded)",
    )
    p.add_argument(
        "--clips",
        nargs="+",
        metavar="CLIP",
        help="evaluate these clips only: names, or a JSON list such as mined_clips.json",
    )
    p.add_argument(
        "--skip-clips",
        nargs="+",
        metavar="CLIP",
        help="leave these clips out (names or JSON lists), e.g. the mined ones to score the rest",
    )
    p.add_argument(
        "--split",
        metavar="FILE",
        help="a train / validation split (benchmarks/splits/): report each dataset's training and "
        "validation clips apart, and each split's total",
    )
    p.add_argument("--speed", type=playback_speed, default=1.0, help="playback speed, at most 3 (default 1.0)")
    p.add_argument(
        "--band-threshold",
        type=positive_float,
        default=HIGH_DYNAMIC_M_S,
        metavar="M/S",
        help="a clip whose mean joint speed at 1.0x exceeds this is high-dynamic, the rest low-dynamic; "
        f"each band is reported apart (default {HIGH_DYNAMIC_M_S:g}, docs/results.md)",
    )
    p.add_argument(
        "--out",
        help="output directory (default: runs/eval/, or runs/eval-2/, runs/eval-3/, ... where it holds an "
        "earlier evaluation: nothing is overwritten unless --out names it)",
    )
    p.add_argument("--device", help="cpu, cuda or cuda:N (default: cuda if present, else cpu)")
    p.add_argument(
        "--threads",
        type=positive_int,
        help="CPU threads of torch and of MuJoCo's C engine (default: FARM_WARP_THREADS, else the cores this "
        "process may use; farm_warp/threads.py)",
    )
    add_physics_flag(
        p,
        "the checkpoint's; one that says auto, as checkpoints/base_fast.pt and every run trained without "
        "--physics, runs auto's engine of this device, named in the header and the table; another engine "
        "than training's is a sim2sim check",
    )
    p.add_argument(
        "--max-envs",
        type=positive_int,
        help="clips played at a time, streamed longest first: an env that finishes its clip takes the next "
        "(default: 1024 on a GPU, 16 on a CPU, where every env-step costs)",
    )
    p.add_argument(
        "--plot-clips",
        nargs="*",
        default=None,
        metavar="CLIP",
        help="clips to plot over time (default: the first clip of each dataset)",
    )
    p.add_argument("--export-usd", metavar="DIR", help="write animated USD stages of the --plot-clips clips here")
    p.add_argument(
        "--video",
        metavar="DIR",
        help="write an animation (GIF; .mp4 with --video-format mp4 and ffmpeg) of each --plot-clips clip: "
        "the simulated humanoid over the reference ghost, a time bar, the active experts",
    )
    p.add_argument("--video-format", choices=("gif", "mp4"), default="gif", help="animation format (default gif)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    return p


def _labels(paths: list[str]) -> list[str]:
    labels: list[str] = []
    for p in paths:
        path = Path(p)
        run_file = path.parent.name == "checkpoints" and (
            path.stem in ("latest", "best") or path.stem.startswith("iter_")
        )
        name = path.name if path.is_dir() else (path.parent.parent.resolve().name if run_file else path.stem)
        labels.append(name if name not in labels else f"{name}_{len(labels)}")
    return labels


def main(argv: list[str] | None = None) -> int:
    return command_main(
        argv,
        build_parser().parse_args,
        lambda a: {
            "checkpoints": {"--checkpoint": a.checkpoint},
            "motions": a.motions,
            "files": {"--split": a.split},
            "device": a.device,
        },
        run,
    )


@dataclass
class Job:
    """An evaluation, read and checked: the checkpoints (each with its config and policy), the clips
    and their labels, and where the outputs go."""

    device: str
    threads: str
    labels: list[str]
    ckpts: list[dict]
    policies: list[tuple]  # (TrainConfig, ActorCritic) per checkpoint
    specs: list[str]
    motions: MotionLibrary
    split_of: dict[str, str] | None  # clip -> "train" / "validation" (--split)
    band_of: dict[str, str]  # clip -> dynamic band
    plot_clips: list[str]
    out_dir: Path


def run(args) -> int:
    job = load_and_check(args)
    results, summaries, engines = evaluate_all(args, job)
    write_outputs(args, job, results, summaries, engines)
    return 0


def load_and_check(args) -> Job:
    """Everything an evaluation reads, checked before anything is evaluated or written."""
    from farm_warp import skeleton as sk
    from farm_warp.articulation.humanoid import resolve_device
    from farm_warp.motion.selection import select_clips
    from farm_warp.motion.sources import load_motions
    from farm_warp.motion.stats import clip_bands
    from farm_warp.policy.files import check_pair, load_checkpoint, policy_from_checkpoint
    from farm_warp.threads import apply_thread_policy
    from farm_warp.training.checkpoint import checkpoint_config

    device = str(resolve_device(args.device))
    threads = apply_thread_policy(args.threads)
    ckpts = [load_checkpoint(c) for c in args.checkpoint]
    specs = args.motions or ["embedded"]
    motions = load_motions(specs, device=device, progress=not args.quiet)  # datasets named as training names them
    motions, _ = select_clips(motions, args.clips, args.skip_clips)  # --split labels the clips, below
    split_of: dict[str, str] | None = None
    if args.split:
        from farm_warp.motion.splits import read_split

        split = read_split(args.split)
        labelled = {n: split.label(n) for n in motions.names}
        split_of = {n: s for n, s in labelled.items() if s}
        if not split_of:
            raise ValueError(f"--split {args.split}: none of its clips is among the motions evaluated")
    plot_clips = args.plot_clips
    if plot_clips is None:
        plot_clips = list(
            dict.fromkeys(next(c.name for c in motions.clips if c.dataset == d) for d in motions.datasets)
        )
    unknown = [c for c in plot_clips if c not in motions.names]
    if unknown:
        raise ValueError(f"--plot-clips: {unknown_names('clips', unknown, motions.names, 'in the motions')}")
    for ckpt in ckpts[1:]:  # FARM against the first checkpoint, its base: the right one?
        problem = check_pair(ckpts[0], ckpt) if checkpoint_config(ckpt).stage == "farm" else None
        if problem:
            print(f"warning: {problem}", file=sys.stderr)
    policies = []
    for ckpt in ckpts:  # every checkpoint is checked before the (long) evaluation starts
        if ckpt.get("action_dim", sk.NUM_DOFS) != sk.NUM_DOFS:
            raise CheckpointError(
                ckpt["path"], f"controls {ckpt['action_dim']} joints, this humanoid has {sk.NUM_DOFS}"
            )
        cfg = checkpoint_config(ckpt)
        if args.physics:
            cfg.env.sim = dataclasses.replace(cfg.env.sim, physics=args.physics)
        policies.append((cfg, policy_from_checkpoint(ckpt, device)))
    out_dir = Path(args.out) if args.out else unused_dir(Path("runs") / "eval")
    if not args.out:
        print(f"tables, per-clip CSVs and plots go to {out_dir}/ (--out chooses)", file=sys.stderr)
    band_of = clip_bands(motions, args.band_threshold)
    labels = _labels(args.checkpoint)
    return Job(device, threads, labels, ckpts, policies, specs, motions, split_of, band_of, plot_clips, out_dir)


def evaluate_all(args, job: Job) -> tuple[dict, dict, dict]:
    """Each checkpoint on every clip: per-clip results, summaries and the engine each ran on, by label."""
    from farm_warp.articulation.config import engine_phrase
    from farm_warp.evaluation import report
    from farm_warp.evaluation.rollout import ClipEvaluator, ObservationMismatch, eval_envs
    from farm_warp.training.checkpoint import reward_note
    from farm_warp.utils.progress import announce_build

    device, progress = job.device, not args.quiet
    results, summaries, engines = {}, {}, {}
    for label, ckpt, (cfg, policy) in zip(job.labels, job.ckpts, job.policies, strict=True):
        given = "--physics" if args.physics else "the checkpoint's"
        on = f", on {job.threads}" if device == "cpu" else ""
        print(f"{label}: physics {engine_phrase(cfg.env.sim.physics, device)}, {given}{on}", file=sys.stderr)
        note = reward_note(cfg, label)
        if note:
            print(note, file=sys.stderr)
        try:
            envs = eval_envs(job.motions.num_clips, device, args.max_envs)
            with announce_build(f"{envs} evaluation envs", device, enabled=progress):
                evaluator = ClipEvaluator(job.motions, device, cfg.env, max_envs=args.max_envs)
            out = evaluator.run(policy, speed=args.speed, record=set(job.plot_clips), progress=progress)
        except ObservationMismatch as e:
            raise CheckpointError(ckpt["path"], str(e)) from None
        results[label], summaries[label] = out, report.summarize(out, job.split_of, job.band_of)
        engines[label] = evaluator.env.art.physics
    return results, summaries, engines


def write_outputs(args, job: Job, results: dict, summaries: dict, engines: dict) -> None:
    """table.md (and compare.md), summary.json, the per-clip CSVs and the plots, into job.out_dir."""
    from farm_warp.articulation.config import engine_phrase
    from farm_warp.evaluation import report
    from farm_warp.utils.io import write_text_atomic

    out_dir, labels = job.out_dir, job.labels
    settings = {label: cfg.env.sim.physics for label, (cfg, _) in zip(labels, job.policies, strict=True)}
    out_dir.mkdir(parents=True, exist_ok=True)
    phrases = {k: engine_phrase(settings[k], job.device) for k in summaries}
    table = report.markdown_table(summaries, args.speed, phrases)
    table += "\n" + report.band_table(summaries, args.band_threshold)
    write_text_atomic(out_dir / "table.md", table)
    print(table)
    summary = {
        "speed": args.speed,
        "checkpoints": dict(zip(labels, args.checkpoint, strict=True)),
        "motions": job.specs,
        "datasets": job.motions.datasets,
        "physics": engines,  # the engine each checkpoint ran on
        "physics_setting": settings,  # as the checkpoint (or --physics) said it: auto, or an engine
        "band_threshold_m_s": args.band_threshold,
        "results": summaries,
    }
    if len(labels) > 1:  # each later checkpoint against the first
        first = labels[0]
        text = "\n".join(report.comparison_table(new, first, summaries[new], summaries[first]) for new in labels[1:])
        write_text_atomic(out_dir / "compare.md", text)
        summary["comparisons"] = [
            {"new": new, "old": first, "relative": report.comparison(summaries[new], summaries[first])}
            for new in labels[1:]
        ]
        print(text)
    for label, out in results.items():
        report.write_clip_csv(out, out_dir / f"clips_{label}.csv")
    write_text_atomic(out_dir / "summary.json", json.dumps(report.json_safe(summary), indent=2, allow_nan=False) + "\n")
    write_plots_and_animations(args, results, summaries, job.motions, out_dir / "plots")
    print(f"wrote {out_dir}/table.md, summary.json, clips_*.csv and plots/")


def write_plots_and_animations(args, results: dict, summaries: dict, motions, plot_dir: Path) -> None:
    """Expert usage, MPJPE over time and the references' joint speeds; --video and --export-usd files."""
    import numpy as np

    from farm_warp.evaluation import plots
    from farm_warp.motion.stats import frame_joint_speed, plot_speed_survival

    for label, out in results.items():
        plots.expert_usage_pies(summaries[label], plot_dir / f"experts_{label}.png", title=f"{label}: active experts")
        plots.expert_usage_vs_speed(
            out, plot_dir / f"experts_vs_speed_{label}.png", title=f"{label} at {args.speed:g}x"
        )
        for r in out:
            if r.trace:
                plots.mpjpe_timeline(r, plot_dir / f"mpjpe_{label}_{_safe(r.name)}.png", args.speed)
    speeds = {
        d: np.concatenate(
            [frame_joint_speed(motions, i) * args.speed for i, c in enumerate(motions.clips) if c.dataset == d]
        )
        for d in motions.datasets
    }
    plot_speed_survival(
        speeds,
        plot_dir / "reference_joint_speeds.png",
        title=f"The reference clips' joint speeds at {args.speed:g}x (not the policy's)",
    )
    if args.video:
        from farm_warp.evaluation.video import clip_video

        for label, out in results.items():
            for r in out:
                if r.trace:
                    path = clip_video(r, Path(args.video) / f"{label}_{_safe(r.name)}.{args.video_format}", args.speed)
                    print(f"wrote {path}")
    if args.export_usd:
        from farm_warp.evaluation.usd_export import export_clip

        for label, out in results.items():
            for r in out:
                if r.trace:
                    path = export_clip(r, Path(args.export_usd) / f"{label}_{_safe(r.name)}.usda")
                    print(f"wrote {path}")


def unused_dir(path: Path) -> Path:
    """``path``, or the first of path-2, path-3, ... that does not hold files yet."""
    candidate, k = path, 1
    while candidate.exists() and any(candidate.iterdir()):
        k += 1
        candidate = path.with_name(f"{path.name}-{k}")
    return candidate


def _safe(name: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in name)


if __name__ == "__main__":
    sys.exit(main())
