"""See why a clip fails: one or two checkpoints play a clip beside its reference in the browser,
with the error over time and FARM's routes (viser; works offline, on a CPU or a GPU machine).

  python -m farm_warp.view --checkpoint checkpoints/base_fast.pt --clip walk
  python -m farm_warp.view --checkpoint runs/base --checkpoint runs/farm --motions corpus.npz --clip X
  python -m farm_warp.view --from-eval runs/eval        # an evaluation's clips, worst first

It prints the local URL. On a remote machine, forward the port: ssh -L 8080:localhost:8080 host.
"""

from __future__ import annotations

import argparse
import json
import math
import socket
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from farm_warp.motion.formats import motion_sources
from farm_warp.utils.cli import Parser, command_main

if TYPE_CHECKING:
    from farm_warp.evaluation.rollout import ClipResult

DEFAULT_PORT = 8080


def build_parser() -> argparse.ArgumentParser:
    p = Parser(
        prog="python -m farm_warp.view", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument(
        "--checkpoint",
        action="append",
        metavar="CKPT",
        help="a checkpoint file or run directory (its checkpoints/latest.pt); give it twice to see two side by side "
        "(the first blue, the second orange)",
    )
    p.add_argument("--motions", nargs="+", metavar="SPEC", help=f"{motion_sources()} (default: embedded)")
    p.add_argument("--clip", help="the clip to open first (default: the first, or with --from-eval the worst)")
    p.add_argument("--speed", type=float, default=None, help="playback speed, 1.0 to 1.5 (default: 1.0, or the eval's)")
    p.add_argument(
        "--from-eval",
        metavar="DIR",
        help="an evaluate --out folder: its checkpoints, motions and speed, and its clips listed worst first",
    )
    p.add_argument("--port", type=int, default=DEFAULT_PORT, help=f"the local port (default {DEFAULT_PORT})")
    p.add_argument("--host", default="127.0.0.1", help="the address to listen on (default: this machine only)")
    p.add_argument("--device", default="cpu", help="where the clips are simulated (default cpu: the C engine)")
    return p


def main(argv: list[str] | None = None) -> int:
    def early(args) -> dict:
        return {"checkpoints": {"--checkpoint": args.checkpoint}, "motions": args.motions, "device": args.device}

    return command_main(argv, build_parser().parse_args, early, run)


def from_eval(folder: Path) -> tuple[list[str], list[str], float, dict[str, list[ClipResult]]]:
    """An evaluation folder's checkpoints, motion specs, speed, and per-clip results by label."""
    from farm_warp.evaluation.report import read_clip_csv

    summary_path = folder / "summary.json"
    if not summary_path.is_file():
        raise ValueError(f"--from-eval {folder}: no summary.json (an evaluate --out folder holds one)")
    summary = json.loads(summary_path.read_text())
    checkpoints = summary.get("checkpoints") or {}
    rows = {}
    for label in checkpoints:
        path = folder / f"clips_{label}.csv"
        if not path.is_file():
            raise ValueError(f"--from-eval {folder}: {path.name} is missing")
        rows[label] = read_clip_csv(path)
    return list(checkpoints.values()), summary.get("motions") or ["embedded"], float(summary.get("speed", 1.0)), rows


def worst_first(results: list[ClipResult]) -> list[str]:
    """Failed clips first, earliest failure first; then the rest by MPJPE_g, largest first."""

    def key(r: ClipResult):
        return (r.success, r.survived_share, -(r.mpjpe_g if math.isfinite(r.mpjpe_g) else 0.0))

    return [r.name for r in sorted(results, key=key)]


def port_free(host: str, port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        try:
            s.bind((host, port))
        except OSError:
            return False
    return True


def run(args) -> int:
    from farm_warp.motion.sources import load_motions
    from farm_warp.policy.files import load_checkpoint, policy_from_checkpoint
    from farm_warp.training.checkpoint import checkpoint_config
    from farm_warp.viewer.app import SPEEDS, ClipEntry
    from farm_warp.viewer.frames import ClipPlayer

    rows: dict[str, list[ClipResult]] = {}
    checkpoints, specs, speed = args.checkpoint or [], args.motions, args.speed
    if args.from_eval:
        eval_ckpts, eval_specs, eval_speed, rows = from_eval(Path(args.from_eval))
        checkpoints = checkpoints or eval_ckpts
        specs = specs or eval_specs
        speed = eval_speed if speed is None else speed
    if not checkpoints:
        raise ValueError("give --checkpoint CKPT (or --from-eval DIR)")
    if len(checkpoints) > 2:
        raise ValueError(f"--checkpoint: one, or two to compare (got {len(checkpoints)})")
    speed = 1.0 if speed is None else speed
    if not SPEEDS[0] <= speed <= SPEEDS[1]:
        raise ValueError(f"--speed {speed:g}: the viewer plays {SPEEDS[0]:g}x to {SPEEDS[1]:g}x")
    if not 0 < args.port < 65536:
        raise ValueError(f"--port {args.port}: not a port number")
    if not port_free(args.host, args.port):
        raise ValueError(f"--port {args.port}: in use on {args.host} (choose another with --port)")
    ckpts = [load_checkpoint(c) for c in checkpoints]
    motions = load_motions(specs or ["embedded"], device=args.device, progress=True)
    names = motions.names
    order = [c for c in worst_first(next(iter(rows.values()))) if c in names] if rows else list(names)
    order += [c for c in names if c not in order]
    clip = args.clip or order[0]
    if clip not in names:
        from farm_warp.utils.names import unknown

        raise ValueError(f"--clip: {unknown('clips', [clip], names, 'in the motions')}")
    labels = [Path(c).stem if Path(c).suffix else Path(c).name for c in checkpoints]
    if len(set(labels)) < len(labels):
        labels = [f"{i + 1}:{label}" for i, label in enumerate(labels)]
    by_name = [{r.name: r for r in table} for table in rows.values()]  # one lookup per clip, not a scan
    entries = []
    for name in order:
        entry = ClipEntry(name)
        for label, table in zip(labels, by_name, strict=False):
            row = table.get(name)
            if row is not None:
                entry.scores[label] = (row.success, row.mpjpe_g if math.isfinite(row.mpjpe_g) else None)
        entries.append(entry)
    players = [
        ClipPlayer(label, policy_from_checkpoint(c, args.device), checkpoint_config(c).env, motions, args.device)
        for label, c in zip(labels, ckpts, strict=True)
    ]
    return serve(args, players, entries, clip, speed)


def serve(args, players, entries, clip, speed) -> int:
    """The page, until Ctrl-C."""
    import viser

    from farm_warp.viewer.app import ViewerApp

    server = viser.ViserServer(host=args.host, port=args.port, verbose=False)
    app = ViewerApp(players, entries, clip, speed, server)
    print(f"viewer: http://{'localhost' if args.host in ('127.0.0.1', '0.0.0.0') else args.host}:{args.port}")
    print("(a remote machine: ssh -L PORT:localhost:PORT HOST, then open the URL here; Ctrl-C stops)", file=sys.stderr)
    try:
        server.sleep_forever()
    except KeyboardInterrupt:
        pass
    finally:
        app.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
