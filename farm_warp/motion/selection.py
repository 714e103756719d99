"""Which clips a command works on: names or JSON clip lists (--clips, --skip-clips), and a split's
training and validation clips (--split). train, evaluate, mining and the benchmarks choose here."""

from __future__ import annotations

import json
from pathlib import Path

from farm_warp.motion.library import MotionLibrary
from farm_warp.motion.splits import read_split
from farm_warp.utils.names import listed
from farm_warp.utils.names import unknown as unknown_names


def clip_names(items: list[str]) -> list[str]:
    """--clips values: clip names, or JSON files holding a list of names (a mining report)."""
    names: list[str] = []
    for item in items:
        names += read_clip_list(item) if item.endswith(".json") else [item]
    return names


def read_clip_list(path: str | Path) -> list[str]:
    """Clip names from a mining report (or a plain JSON list of names)."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise ValueError(f"{path}: no such clip list") from None
    except (OSError, json.JSONDecodeError) as e:
        raise ValueError(f"{path}: not a JSON clip list ({e})") from None
    names = data.get("clips") if isinstance(data, dict) else data
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        raise ValueError(f"{path}: expected a list of clip names (or a mining report with 'clips')")
    if not names:
        raise ValueError(f"{path}: the clip list is empty (did the base policy fail no clip at the mining speed?)")
    return names


def select_clips(
    motions: MotionLibrary,
    clips: list[str] | None = None,
    skip: list[str] | None = None,
    split_path: str | None = None,
) -> tuple[MotionLibrary, MotionLibrary | None]:
    """The clips to work on, and the validation clips (None without ``split_path``).

    ``clips``: only these (names or JSON lists); with a split they must be training clips.
    ``skip``: leave these out. ``split_path``: the split's training clips (``clips`` within them)
    and, apart, its validation clips."""
    names = clip_names(clips) if clips else None
    if names is not None:
        known = set(motions.names)
        absent = [n for n in names if n not in known]
        if absent:
            raise ValueError(f"--clips: {unknown_names('clips', absent, motions.names, 'in the motions')}")
    validation = None
    if split_path is not None:
        split = read_split(split_path)
        split.check(motions.names)
        if names is not None:
            held_out = [n for n in names if split.label(n) == "validation"]
            if held_out:
                raise ValueError(
                    f"--clips names validation clips of {split_path}: {listed(held_out, 8)} (train on the "
                    "split's training clips only)"
                )
        else:
            names = split.train
        validation = motions.select(split.validation) if split.validation else None
    if skip:
        dropped = set(clip_names(skip))
        unknown = sorted(dropped - set(motions.names))
        if unknown:
            raise ValueError(f"--skip-clips: {unknown_names('clips', unknown, motions.names, 'in the motions')}")
        names = [n for n in (names if names is not None else motions.names) if n not in dropped]
        if not names:
            raise ValueError("--clips / --skip-clips leave no clip")
    return (motions.select(names) if names is not None else motions), validation
