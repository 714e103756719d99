"""Train humanoid motion trackers with FARM: ``python -m farm_warp.train --help`` gives the
pipeline (``description()``, written from the constants it names)."""

from __future__ import annotations

import argparse
import copy
import dataclasses
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from farm_warp.env.config import FARM_SPEEDS
from farm_warp.motion.formats import motion_sources
from farm_warp.policy.config import MoEVariant
from farm_warp.training.config import MINE_FROM_SUCCESS, MINING_SPEED
from farm_warp.training.presets import PRESETS
from farm_warp.utils.cli import (
    Parser,
    command_main,
    fraction,
    non_negative_int,
    physics_flag_options,
    playback_speed,
    positive_float,
    positive_int,
)
from farm_warp.utils.names import count, listed
from farm_warp.utils.progress import announce_build

VARIANTS = MoEVariant.__args__  # type: ignore[attr-defined]


def description() -> str:
    """--help's account of the pipeline, its speeds read from the configs."""
    low, high = FARM_SPEEDS
    return f"""Train humanoid motion trackers with FARM.

The FARM pipeline, in three commands:

  1. python -m farm_warp.train --stage base --motions amass.npz --out runs/base
        PPO-trains the FC transformer tracker on the motions at normal speed.
  2. python -m farm_warp.train --stage mine --base-checkpoint runs/base --motions amass.npz --out runs/mine
        Plays every clip at {MINING_SPEED:g}x with the base policy and lists those it fails
        (evaluate's failure: MPJPE_g over its threshold at any frame) in runs/mine/mined_clips.json.
  3. python -m farm_warp.train --stage farm --base-checkpoint runs/base --clips runs/mine/mined_clips.json \\
        --motions amass.npz --out runs/farm
        Fine-tunes the residual mixture of experts on the mined clips with each episode
        played at a random speed in [{low:g}, {high:g}].

Several GPUs: torchrun --nproc-per-node N -m farm_warp.train ... --out runs/x runs one process
per GPU (--num-envs per process); gradients are averaged every update (NCCL; gloo on CPU).

With no arguments it trains a base policy on the embedded DeepMimic clips with the preset
that suits the machine (small on a CPU: a few minutes; fast on a GPU). Runs write
progress.csv, TensorBoard logs (tensorboard --logdir runs) and checkpoints; --resume
continues a run exactly where its checkpoint left it.
"""


@dataclass(frozen=True)
class Flag:
    """One option of the command line and what a run does with it. Every option parses to None
    when left out, so that one given can be told from one left out; ``default`` fills it in
    after (and ``{default}`` in the help names it)."""

    name: str
    options: dict[str, Any] | Callable[[], dict[str, Any]]  # argparse's keyword arguments (or made when parsing)
    default: Any = None
    mining: bool = False  # --stage mine takes it (any other flag given is an error there)
    # The checkpoint config's value of a flag that chooses the config: a run from a checkpoint
    # refuses the flag given with another value, where it would not take effect.
    from_config: Callable[[Any], Any] | None = None
    init_applies: bool = False  # --init-from applies it anyway (a new run: new episodes)

    @property
    def dest(self) -> str:
        return self.name[2:].replace("-", "_")


# Every option of the command line, in --help's order: the parser, the defaults, the mining guard
# and the refusals of a run from a checkpoint all read this table.
FLAGS: tuple[Flag, ...] = (
    Flag(
        "--stage",
        dict(choices=("base", "mine", "farm"), help="pipeline stage (default: {default})"),
        default="base",
        mining=True,
        from_config=lambda c: c.stage,
    ),
    Flag(  # the motion formats and engines as registered when the parser is built (plugins included)
        "--motions",
        lambda: dict(nargs="+", metavar="SPEC", help=f"{motion_sources()} (default: embedded)"),
        mining=True,
    ),
    Flag(
        "--clips",
        dict(
            nargs="+",
            metavar="CLIP",
            help="train (or, --stage mine, mine) on these clips only: names, or a JSON list such as "
            "mined_clips.json (--stage farm)",
        ),
        mining=True,
    ),
    Flag(
        "--split",
        dict(
            metavar="FILE",
            help="a train / validation split of the motions (e.g. benchmarks/splits/corpus_v1.json): train "
            "(or mine) on its training clips; its validation clips are evaluated beside training",
        ),
        mining=True,
    ),
    Flag("--device", dict(help="cpu, cuda or cuda:N (default: cuda if present, else cpu)"), mining=True),
    Flag(
        "--threads",
        dict(
            type=positive_int,
            help="CPU threads of torch and of MuJoCo's C engine (default: FARM_WARP_THREADS, else the cores "
            "this process may use; farm_warp/threads.py)",
        ),
        mining=True,
    ),
    Flag(
        "--physics",
        lambda: physics_flag_options("auto; --resume and --init-from: the run's"),
        mining=True,
        from_config=lambda c: c.env.sim.physics,
        init_applies=True,
    ),
    Flag(
        "--preset",
        dict(
            choices=PRESETS,
            help="recipe (training/presets.py): paper (FARM/ProtoMotions values), fast (minutes on one GPU), "
            "wide (fast with a policy for hundreds of clips and start bins), small (fast at CPU scale) "
            "(default: fast on cuda, small on cpu)",
        ),
        from_config=lambda c: c.preset,
    ),
    Flag(
        "--num-envs",
        dict(
            type=positive_int,
            help="parallel envs (default: 16 small, 4096 fast, wide and paper; from a checkpoint, its count, "
            "on a CPU at most 16)",
        ),
    ),
    Flag("--iterations", dict(type=positive_int, help="PPO iterations (default: the preset's)")),
    Flag(
        "--set",
        dict(
            action="append",
            metavar="KEY=VALUE",
            help="override any config field, e.g. --set ppo.actor_lr=3e-4 --set env.termination_distance=0.3 "
            "(repeatable; names are checked)",
        ),
        default=[],
    ),
    Flag(
        "--eval-every",
        dict(
            type=non_negative_int,
            help="iterations between deterministic evaluations of every training clip (0: none; default: the preset's)",
        ),
    ),
    Flag(
        "--target-success",
        dict(type=fraction, metavar="RATE", help="stop once the evaluation's success rate reaches RATE (e.g. 0.9)"),
    ),
    Flag(
        "--time-limit",
        dict(
            type=positive_float,
            metavar="MIN",
            help="stop once the run has trained MIN minutes in all (counted across --resume)",
        ),
    ),
    Flag(
        "--stop-after",
        dict(
            type=positive_float,
            metavar="MIN",
            help="stop this invocation after MIN minutes, with a checkpoint (for machines lent by the hour)",
        ),
    ),
    Flag("--out", dict(help="run directory (default: runs/<stage>-<time>)"), mining=True),
    Flag(
        "--keep-checkpoints",
        dict(
            action="store_const",
            const=True,
            help="keep a checkpoint every few iterations (default: only latest.pt and best.pt)",
        ),
        default=False,
    ),
    Flag(
        "--resume",
        dict(
            metavar="CKPT",
            help="checkpoint file or run directory (its checkpoints/latest.pt) to continue exactly; a run "
            "writes its latest.pt every checkpoint_every iterations (the preset's: 25 small, 50 fast and wide, "
            "250 paper), once a minute (checkpoint_every_min; --set checkpoint_every_min=none: by iterations "
            "only) and when it stops (Ctrl-C: after the iteration it is in), so a killed run re-runs at most "
            "the iterations of about a minute",
        ),
    ),
    Flag(
        "--init-from",
        dict(
            metavar="CKPT",
            help="start a new run from a checkpoint's policy (e.g. checkpoints/base_fast.pt) with fresh "
            "optimisers and episodes, in its config; its iteration, env-step and minute counts go on "
            "(with --stage farm: a FARM run's policy of the same variant, its base recorded again)",
        ),
    ),
    Flag(
        "--seed",
        dict(
            type=non_negative_int,
            help="seeds the initial networks, the action noise, the episodes and the terrain (default: "
            "{default}; --init-from: the checkpoint's unless given; --resume keeps the run's)",
        ),
        default=0,
        from_config=lambda c: c.seed,
        init_applies=True,
    ),
    Flag(
        "--base-checkpoint",
        dict(metavar="CKPT", help="base policy for --stage mine and farm (a file, or a run directory: its latest.pt)"),
        mining=True,
    ),
    Flag(
        "--variant",
        dict(choices=VARIANTS, help="FARM variant / ablation (default: {default})"),
        default="res_moe",
        from_config=lambda c: c.policy.moe.variant,
    ),
    Flag(
        "--speed",
        dict(type=playback_speed, help="playback speed for --stage mine, at most 3 (default: {default})"),
        default=MINING_SPEED,
        mining=True,
    ),
    Flag(
        "--terrain",
        dict(choices=("flat", "rough"), help="training ground (default: the preset's)"),
        from_config=lambda c: c.env.terrain.kind,
    ),
    Flag(
        "--bf16",
        dict(
            action="store_const",
            const=True,
            help="bf16 autocast for the networks (CUDA; --stage farm: its base's precision unless given, "
            "--set ppo.bf16=false for fp32)",
        ),
        default=False,
        from_config=lambda c: c.ppo.bf16,
        init_applies=True,
    ),
    Flag("--quiet", dict(action="store_const", const=True, help="no progress bars"), default=False, mining=True),
)


def build_parser() -> argparse.ArgumentParser:
    p = Parser(
        prog="python -m farm_warp.train",
        description=description(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    for flag in FLAGS:
        options = flag.options() if callable(flag.options) else dict(flag.options)
        options["help"] = options["help"].replace("{default}", str(flag.default))
        p.add_argument(flag.name, dest=flag.dest, default=None, **options)
    return p


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """The command line, with ``given``: the flags it names (before the defaults fill the rest)."""
    args = build_parser().parse_args(argv)
    args.given = {flag.dest for flag in FLAGS if getattr(args, flag.dest) is not None}
    for flag in FLAGS:
        if getattr(args, flag.dest) is None:
            setattr(args, flag.dest, copy.copy(flag.default))  # a list default is this parse's own
    return args


def main(argv: list[str] | None = None) -> int:
    def early(args) -> dict:
        return {
            "checkpoints": {
                "--resume": args.resume,
                "--init-from": args.init_from,
                "--base-checkpoint": args.base_checkpoint,
            },
            "motions": args.motions,
            "files": {"--split": args.split},
            "device": args.device,
        }

    return command_main(argv, parse_args, early, run_on_ranks)


def run_on_ranks(args) -> int:
    """``run`` in this process's rank (one process without torchrun). A bad input ends every rank:
    the others wait in a collective, so the job stops (torchrun reports it)."""
    from farm_warp.utils.distributed import init_from_env, shutdown

    try:
        dist, device = init_from_env(args.device)
    except (ValueError, RuntimeError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    try:
        return run(args, dist, device)
    except ValueError as e:  # MotionFileError and CheckpointError among them
        prefix = f"rank {dist.rank}: " if dist.enabled else ""
        print(f"error: {prefix}{e}", file=sys.stderr)
        if dist.enabled:
            sys.stderr.flush()
            os._exit(2)
        return 2
    finally:
        shutdown(dist)


def run(args, dist, device: str | None) -> int:
    from farm_warp.articulation.config import engine_phrase
    from farm_warp.articulation.humanoid import resolve_device
    from farm_warp.threads import apply_thread_policy
    from farm_warp.training.checkpoint import resumed, reward_note
    from farm_warp.training.runner import Trainer

    device = str(resolve_device(device))
    threads = apply_thread_policy(args.threads)
    out = Path(args.out or f"runs/{args.stage}-{time.strftime('%Y%m%d-%H%M%S')}")
    if dist.enabled and args.out is None and args.resume is None:
        raise ValueError("with torchrun, give --out (every rank must agree on the run directory)")
    progress = not args.quiet and dist.is_main
    if args.stage == "mine":
        return run_mining(args, dist, device, out, progress)
    if "speed" in args.given:  # training plays clips at env.speed_min..speed_max
        raise ValueError(
            "--speed is the playback speed of --stage mine; training speeds are set with "
            "--set env.speed_min=... --set env.speed_max=..."
        )
    cfg, specs, start, out = run_config(args, device, out)
    if start is None or start.mode != "resume":
        refuse_existing_run(out)
    motions, validation = run_motions(args, specs, start, device, progress)
    resume = resumed(start)
    split = args.split or (resume.get("split_file") if resume is not None else None)
    if dist.is_main:
        ranks = f" x {dist.world_size} processes" if dist.enabled else ""
        held = f" (+ {validation.num_clips} validation clips)" if validation is not None else ""
        print(
            f"{cfg.stage} training: preset {cfg.preset}, {cfg.env.num_envs} envs on {device}{ranks}, "
            f"physics {engine_phrase(cfg.env.sim.physics, device)}, "
            f"{count(motions.num_clips, 'clip')}{held}, {count(cfg.iterations, 'iteration')} -> {out}"
            + (f"; {threads}" if device == "cpu" else ""),
            file=sys.stderr,
        )
        if resume is not None:
            print(resume_note(resume, out, cfg.iterations), file=sys.stderr)
        note = reward_note(cfg, start.checkpoint.get("path", "the checkpoint")) if start is not None else None
        if note and start.mode != "fine_tune":  # FARM trains with its preset's table, not its base's
            print(note, file=sys.stderr)
    with announce_build(f"{cfg.env.num_envs} envs and the {cfg.preset} policy", device, enabled=dist.is_main):
        trainer = Trainer(
            cfg,
            motions,
            device,
            out,
            start=start,
            motion_specs=specs,
            progress=progress,
            dist=dist,
            validation=validation,
            split_file=split,
        )
    values = trainer.train(stop_after_s=60.0 * args.stop_after if args.stop_after else None)
    if dist.is_main:
        ev = trainer.last_eval
        headline = (
            f"evaluation success {ev['eval/success']:.2f} ({int(ev['eval/clips_failed'])} of "
            f"{motions.num_clips} clips fail), MPJPE_g {ev['eval/mpjpe_g_all_mm']:.0f} mm (all clips)"
            if ev
            else f"reward {values.get('train/reward', float('nan')):.3f}"
        )
        why = trainer.stop_reason or f"iteration {trainer.iteration}"
        print(f"done ({why}): {headline}; checkpoints in {out / 'checkpoints'} (latest.pt, best.pt)")
        success = ev.get("eval/success") if ev else None
        print(
            next_commands(
                cfg.stage,
                out,
                specs,
                trainer.base_checkpoint_path,
                trainer.resumable_stop,
                split,
                success,
                trainer.iteration,
            )
        )
    return 130 if trainer.interrupted else 0  # a shell's code for Ctrl-C: the run did not end


def resume_note(ckpt: dict, out: Path, iterations: int) -> str:
    """Where --resume continues: the checkpoint's iteration and time, and the iterations a killed
    run logged after it, which run again."""
    from farm_warp.training.logger import last_logged_iteration

    at = int(ckpt["iteration"])
    path = Path(ckpt["path"])
    saved = time.strftime("%Y-%m-%d %H:%M", time.localtime(path.stat().st_mtime))
    minutes = float(ckpt.get("train_seconds", 0.0)) / 60.0
    note = f"resuming from {path}: iteration {at} of {iterations}, {minutes:.1f} training minutes, saved {saved}"
    logged = last_logged_iteration(out)
    if logged is not None and logged > at:
        again = f"iteration {at + 1}" if logged == at + 1 else f"iterations {at + 1}-{logged}"
        note += f"; {again}, logged after it, run again"
    return note


def run_mining(args, dist, device: str, out: Path, progress: bool) -> int:
    """--stage mine: the base plays every clip at --speed; the clips it fails are listed."""
    from farm_warp.motion.selection import select_clips
    from farm_warp.motion.sources import load_motions
    from farm_warp.policy.files import load_checkpoint
    from farm_warp.training.mining import mine

    if dist.enabled:
        raise ValueError("--stage mine runs in one process: start it without torchrun")
    if not args.base_checkpoint:
        raise ValueError("--stage mine needs --base-checkpoint")
    refuse_training_flags_when_mining(args)
    ckpt = load_checkpoint(args.base_checkpoint)
    motions = load_motions(args.motions or ckpt.get("motion_specs") or None, device=device, progress=progress)
    motions, _ = select_clips(motions, args.clips, split_path=args.split)
    path = out / "mined_clips.json"
    report = mine(ckpt, motions, device, path, speed=args.speed, progress=progress, physics=args.physics)
    print(
        f"{len(report['clips'])} of {motions.num_clips} clips fail at {args.speed:g}x "
        f"(global MPJPE > {report['threshold_m']} m): wrote {path}"
    )
    return 0


def run_config(args, device: str, out: Path):
    """The run's config, motion specs, start (checkpoint.Start or None) and directory, in three
    steps: where the run starts (``resolve_start``: a run continued exactly, --resume; a new run
    from a policy, --init-from; FARM from its base, --base-checkpoint; or a new run in a preset),
    the config that start gives (``start_config``), then the command line's settings."""
    from farm_warp.utils.configs import apply_overrides

    start = resolve_start(args)
    cfg = start_config(args, start, device)
    if start is not None and start.mode == "resume" and args.out is None:
        out = Path(start.checkpoint["path"]).parent.parent  # runs/x/checkpoints/latest.pt -> runs/x
    specs = args.motions or (start.checkpoint.get("motion_specs") if start is not None else None) or None
    if args.physics:  # --resume refused another engine (refuse_ignored_config_flags)
        cfg.env.sim.physics = args.physics
    apply_overrides(cfg, args.set)
    if args.eval_every is not None:
        cfg.evaluation.every = args.eval_every
    if args.target_success is not None:
        cfg.evaluation.target_success = args.target_success
    if args.time_limit is not None:
        cfg.time_limit_min = args.time_limit
    if args.keep_checkpoints:
        cfg.keep_checkpoints = True
    cfg.validate()
    if start is not None and start.mode in ("resume", "init"):
        refuse_nothing_to_train(cfg, start.checkpoint, "--resume" if start.mode == "resume" else "--init-from")
    return cfg, specs, start, out


def resolve_start(args):
    """The checkpoint the run starts from and how (checkpoint.Start), or None for a new run in a
    preset; each checkpoint loaded once, the flags that contradict each other refused."""
    from farm_warp.policy.files import load_checkpoint
    from farm_warp.training.checkpoint import Start

    if args.resume and args.init_from:
        raise ValueError("give --resume (continue a run exactly) or --init-from (a new run from its policy), not both")
    if args.resume:
        return Start.resume(load_checkpoint(args.resume))
    if args.init_from:
        return Start.init_from(load_checkpoint(args.init_from))
    if args.stage == "farm":
        if not args.base_checkpoint:
            raise ValueError("--stage farm needs --base-checkpoint (a checkpoint of --stage base)")
        return Start.fine_tune(load_checkpoint(args.base_checkpoint))
    return None


def start_config(args, start, device: str):
    """The config a start gives: a checkpoint's own (--resume exactly; --init-from with the flags
    that still apply), or the preset's (FARM: its base's preset and policy sizes, unless --preset
    says otherwise)."""
    from farm_warp.training.checkpoint import checkpoint_config
    from farm_warp.training.config import set_num_envs, set_seed
    from farm_warp.training.presets import make_config

    if start is not None and start.mode in ("resume", "init"):
        cfg = checkpoint_config(start.checkpoint)
        exact = start.mode == "resume"
        refuse_ignored_config_flags(args, cfg, start.checkpoint.get("path", "checkpoint"), exact=exact)
        if not exact:  # a new run: its own noise and episodes, and the precision asked for
            if "seed" in args.given:
                set_seed(cfg, args.seed)
            if args.bf16:
                cfg.ppo.bf16 = True
            if args.num_envs:  # new episodes anyway: any count, same minibatch size
                set_num_envs(cfg, args.num_envs)
        if args.iterations:
            cfg.iterations = args.iterations
    else:
        base_cfg = checkpoint_config(start.checkpoint) if start is not None else None  # FARM's base
        default = base_cfg.preset if base_cfg is not None and base_cfg.preset in PRESETS else None
        preset = args.preset or default or ("fast" if device.startswith("cuda") else "small")
        cfg = make_config(
            args.stage,
            preset,
            num_envs=args.num_envs,
            iterations=args.iterations,
            seed=args.seed,
            variant=args.variant,
            bf16=args.bf16,
            terrain=args.terrain,
        )
        if base_cfg is not None:  # what FARM takes from its base, whatever the preset:
            # the transformer's sizes, which the experts copy
            cfg.policy = dataclasses.replace(base_cfg.policy, kind=cfg.policy.kind, moe=cfg.policy.moe)
            # and its precision (without it a bf16 base's FARM stage ran in fp32, its update 1.8x slower)
            cfg.ppo.bf16 = cfg.ppo.bf16 or base_cfg.ppo.bf16
    if args.base_checkpoint and cfg.stage == "base":
        raise ValueError(
            "--base-checkpoint is the base policy of --stage mine and farm; a base run starts "
            "from a policy with --init-from"
        )
    if start is not None and start.mode != "resume":  # a new run, in a checkpoint's config or its preset
        source = "the checkpoint's" if start.mode == "init" else f"the {cfg.preset} preset's"
        envs = cpu_scale_envs(args, cfg.env.num_envs, device, source)
        if envs:
            set_num_envs(cfg, envs)  # the minibatches keep their size, as the preset's own count would
    return cfg


def cpu_scale_envs(args, envs: int, device: str, source: str) -> int | None:
    """The env count of a new run whose config comes from a checkpoint (--init-from; FARM: its base's
    preset) on a CPU when no flag names one: the CPU preset's where ``source`` has more (a GPU run's
    4096 would fill a small machine's memory); None to keep ``envs``."""
    from farm_warp.training.presets import SMALL_ENVS

    if device.startswith("cuda") or args.num_envs or args.preset or envs <= SMALL_ENVS:
        return None
    print(f"on {device}: {SMALL_ENVS} envs, not {source} {envs} (--num-envs N to choose)", file=sys.stderr)
    return SMALL_ENVS


def refuse_existing_run(out: Path) -> None:
    """A new run writes its own checkpoints, progress.csv and TensorBoard logs: into a folder that
    holds another run's checkpoint it would replace it. (Logs alone, of a run that died before its
    first save, are replaced: there is nothing to resume.)"""
    if (out / "checkpoints" / "latest.pt").exists():
        raise ValueError(
            f"--out {out} already holds a run (checkpoints/latest.pt): --resume {out} continues it; "
            "give another --out for a new run (or delete that folder)"
        )


def refuse_nothing_to_train(cfg, ckpt: dict, flag: str) -> None:
    """A start from a checkpoint counts on from its iteration and training minutes: a run whose
    end is already behind it would train nothing."""
    at, minutes = int(ckpt.get("iteration", 0)), float(ckpt.get("train_seconds", 0.0)) / 60.0
    where = f"{flag} {ckpt.get('path', 'checkpoint')}"
    if cfg.iterations <= at:
        raise ValueError(
            f"{where} is at iteration {at}, and the run ends at iteration {cfg.iterations}: nothing to "
            f"train (the count goes on from the checkpoint; give --iterations above {at})"
        )
    if cfg.time_limit_min is not None and minutes >= cfg.time_limit_min:
        raise ValueError(
            f"{where} has trained {minutes:.1f} minutes, and the run stops at {cfg.time_limit_min:g}: "
            f"nothing to train (the minutes count on from the checkpoint; give --time-limit above {minutes:.1f})"
        )


def run_motions(args, specs, start, device: str, progress: bool):
    """The training and validation clips: a resumed run's own, else --clips / --split's."""
    from farm_warp.motion.selection import select_clips
    from farm_warp.motion.sources import load_motions
    from farm_warp.training.checkpoint import resumed

    motions = load_motions(specs, device=device, progress=progress)
    resume = resumed(start)
    if resume is None:
        return select_clips(motions, args.clips, split_path=args.split)
    if args.split or args.clips:
        given = "--split" if args.split else "--clips"
        raise ValueError(
            f"--resume continues on the clips the run trained and validated on: {given} would not "
            "take effect (start a new run, or --init-from, to choose other clips)"
        )
    names = [m["name"] for m in resume.get("motion_manifest", [])]
    held_out = [m["name"] for m in resume.get("validation_manifest", [])]
    known = set(motions.names)
    absent = [n for n in names + held_out if n not in known]
    if absent:
        saved = " ".join(resume.get("motion_specs") or ["embedded"])
        raise ValueError(
            f"--resume {resume.get('path', 'checkpoint')}: the run's clips {listed(absent, 5)} are not in "
            f"the motions given; resume with the run's own (--motions {saved}, or no --motions)"
        )
    validation = motions.select(held_out) if held_out else None
    if names and motions.names != names:  # e.g. a run trained on a subset of its motions
        motions = motions.select(names)
    return motions, validation


def refuse_training_flags_when_mining(args) -> None:
    """--stage mine plays the base checkpoint as it was trained: any other flag given (every
    flag of FLAGS not marked ``mining``) is an error, not silently dropped."""
    given = [flag.name for flag in FLAGS if flag.dest in args.given and not flag.mining]
    if given:
        takes = ", ".join(flag.name for flag in FLAGS if flag.mining and flag.name != "--stage")
        raise ValueError(
            f"--stage mine evaluates --base-checkpoint in its own config, one clip at a time: "
            f"{', '.join(given)} would not take effect (it takes {takes})"
        )


def refuse_ignored_config_flags(args, cfg, where: str, exact: bool) -> None:
    """A run from a checkpoint takes its config from it: a flag that would choose another value
    of it (FLAGS' ``from_config``) is an error, not silently dropped; --init-from still applies
    the flags marked ``init_applies``."""
    for flag in FLAGS:
        if flag.from_config is None or flag.dest not in args.given:
            continue
        given, value = getattr(args, flag.dest), flag.from_config(cfg)
        if given == value or (flag.init_applies and not exact):
            continue
        applied = ", ".join(f.name for f in FLAGS if f.init_applies)
        how = (
            "--resume continues it exactly in its own config"
            if exact
            else f"--init-from starts a new run in its config ({applied} still apply)"
        )
        shown = flag.name if given is True else f"{flag.name} {given}"
        hint = (
            "FARM starts from a base with --stage farm --base-checkpoint"
            if flag.dest == "stage"
            else "change one setting with --set KEY=VALUE"
        )
        raise ValueError(f"{where}: {how}, whose {flag.dest} is {value}: {shown} would not take effect ({hint})")


def next_commands(
    stage: str,
    out: Path,
    specs: list[str] | None,
    base: str | None,
    resumable: bool,
    split: str | None = None,
    success: float | None = None,
    iteration: int = 0,
) -> str:
    """What to run next, spelled out (``resumable``: the run stopped before its own end; ``split``:
    mine and evaluate with the run's split, so that validation clips stay out of FARM's data;
    ``success``: the last evaluation's, which decides whether a base is ready to mine from)."""
    motions = f" --motions {' '.join(specs)}" if specs else ""
    motions += f" --split {split}" if split else ""
    best = out / "checkpoints" / "best.pt"
    lines = ["next:"]
    if resumable:
        lines.append(f"  python -m farm_warp.train --resume {out}          # continue training")
    if stage != "base":
        base_arg = f" --checkpoint {base}" if base else ""
        lines.append(f"  python -m farm_warp.evaluate{base_arg} --checkpoint {best}{motions} --speed {MINING_SPEED:g}")
        return "\n".join(lines)
    lines.append(f"  python -m farm_warp.evaluate --checkpoint {best}{motions}")
    if success is not None and success >= MINE_FROM_SUCCESS:
        lines.append(f"  python -m farm_warp.train --stage mine --base-checkpoint {best}{motions}")
        return "\n".join(lines)
    measured = "no evaluation" if success is None else f"{success:.0%} of its clips tracked"
    lines[0] = f"next ({measured}; mining for FARM wants a base that tracks {MINE_FROM_SUCCESS:.0%}):"
    if not resumable:
        lines.append(
            f"  python -m farm_warp.train --resume {out} --iterations {max(2 * iteration, 1)}   # train longer"
        )
    shipped = Path(__file__).resolve().parents[1] / "checkpoints" / "base_fast.pt"
    if shipped.is_file():
        lines.append(
            f"  python -m farm_warp.train --stage mine --base-checkpoint {shipped}{motions}   # the shipped base"
        )
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
