"""Export a trained policy for sharing or deployment.

  python -m farm_warp.export --checkpoint runs/base --weights checkpoints/base.pt
        weights only (float16 by default): no optimiser or env state, a fraction of the size;
        loadable by evaluate, by --stage mine and by --stage farm as --base-checkpoint.
  python -m farm_warp.export --checkpoint runs/farm --onnx policy.onnx
        the actor for deployment (base or FARM): raw observations in, deterministic actions out,
        the observation normalisation folded in, a mixture of experts as dense masked experts
        (static shapes). The model's metadata says how actions become PD targets.
  python -m farm_warp.export --checkpoint runs/base/checkpoints/iter_000400.pt \\
        --checkpoint runs/base/checkpoints/latest.pt --weights checkpoints/base.pt
        several checkpoints of one run (iter_*.pt: train --keep-checkpoints): the mean of
        their policy weights (checkpoint averaging;
        it smooths the last updates' noise, see docs/results.md). Counters and config
        are the latest one's.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from farm_warp.utils.cli import Parser, command_main


def build_parser() -> argparse.ArgumentParser:
    p = Parser(
        prog="python -m farm_warp.export", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument(
        "--checkpoint",
        required=True,
        action="append",
        metavar="CKPT",
        help="checkpoint file or run directory (its checkpoints/latest.pt); repeat it to export the mean of "
        "several checkpoints' weights (same policy architecture)",
    )
    p.add_argument("--weights", metavar="OUT.pt", help="write a weights-only checkpoint here")
    p.add_argument("--fp32", action="store_true", help="keep float32 weights (default: float16)")
    p.add_argument(
        "--critic-apart",
        action="store_true",
        help="with --weights: write the critic to OUT_critic.pt beside OUT.pt (files that must stay "
        "small, e.g. for git or a transfer limit); every loader joins the two and needs both",
    )
    p.add_argument("--onnx", metavar="OUT.onnx", help="write the actor as an ONNX model here")
    return p


def main(argv: list[str] | None = None) -> int:
    def parse(argv):
        p = build_parser()
        args = p.parse_args(argv)
        if not (args.weights or args.onnx):
            p.error("nothing to export: give --weights OUT.pt and/or --onnx OUT.onnx")
        if args.critic_apart and not args.weights:
            p.error("--critic-apart splits a --weights file: give --weights OUT.pt")
        for flag, path, suffix in (("--weights", args.weights, ".pt"), ("--onnx", args.onnx, ".onnx")):
            if path is not None and Path(path).suffix != suffix:
                p.error(f"{flag} {path}: the file name must end in {suffix}")
        return args

    checks = lambda a: {"checkpoints": {"--checkpoint": a.checkpoint}}  # noqa: E731
    return command_main(argv, parse, checks, run, (ValueError, OSError))


def run(args) -> int:
    from farm_warp.policy.files import (
        average_checkpoints,
        load_checkpoint,
        policy_from_checkpoint,
        require_critic,
        save_weights,
    )
    from farm_warp.training.checkpoint import checkpoint_config

    ckpts = [load_checkpoint(path) for path in args.checkpoint]
    for c in ckpts if args.weights else ():  # a weights file holds the whole policy
        require_critic(c, "--weights")
    ckpt = ckpts[0] if len(ckpts) == 1 else average_checkpoints(ckpts)
    written = []
    if args.weights:
        refuse_replacing_a_run(Path(args.weights))
        written += save_weights(ckpt, Path(args.weights), half=not args.fp32, critic_apart=args.critic_apart)
    if args.onnx:
        from farm_warp.policy.onnx_export import deployment_metadata, export_onnx

        policy = policy_from_checkpoint(ckpt, "cpu").float()
        meta = deployment_metadata(checkpoint_config(ckpt), policy.obs_shapes, type(policy.actor).outputs)
        written.append(export_onnx(policy, Path(args.onnx), meta))
    source = f"iteration {ckpt.get('iteration')}"
    if len(ckpts) > 1:
        source = "the mean of iterations " + ", ".join(str(a["iteration"]) for a in ckpt["averaged_from"])
    for path in written:
        print(f"wrote {path} ({path.stat().st_size / 1e6:.1f} MB, {source})")
    return 0


def refuse_replacing_a_run(path: Path) -> None:
    """A weights file written over a training checkpoint (a run's latest.pt, say) would end that
    run's --resume: refused. Any other file there is the user's to replace."""
    from farm_warp.policy.files import load_checkpoint

    if not path.is_file():
        return
    try:
        held = load_checkpoint(path)
    except ValueError:  # not a checkpoint of ours
        return
    if not held.get("weights_only"):
        raise ValueError(
            f"--weights {path}: a training checkpoint (iteration {held.get('iteration')}) is there, and a "
            "weights file would replace it, ending its run's --resume; give another path"
        )


if __name__ == "__main__":
    sys.exit(main())
