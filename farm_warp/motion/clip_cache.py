"""A per-file cache of retargeted clips, so that a second load of a folder takes seconds.

An entry is keyed on the source file's bytes and a fingerprint of the code that made it
(the source of the retargeting modules): editing either re-imports the file. Entries live
in ``cache_dir()/clips`` (``FARM_WARP_CACHE``, as the DeepMimic library) as plain ``.npz``
files read with ``allow_pickle=False``; a damaged or foreign entry is rebuilt.
"""

from __future__ import annotations

import hashlib
import json
import os
import zipfile
from collections.abc import Callable
from pathlib import Path
from types import ModuleType

import numpy as np

from farm_warp.motion.clip import Clip, MotionFileError
from farm_warp.utils.io import atomic_path

FORMAT = "farm_warp.clip_cache/1"
ARRAYS = ("root_pos", "root_quat", "joint_q", "joint_qd", "body_pos", "body_quat", "body_lin_vel", "body_ang_vel")


def cache_dir() -> Path:
    """Where farm_warp keeps what it derives from motion files (``FARM_WARP_CACHE``)."""
    return Path(os.environ.get("FARM_WARP_CACHE", Path.home() / ".cache" / "farm_warp"))


def code_fingerprint(modules: list[ModuleType], extra: bytes = b"") -> str:
    """Hash of the modules' source files (and ``extra``): any code change gives a new key."""
    h = hashlib.sha256(FORMAT.encode())
    for module in modules:
        if module.__file__ is None:
            raise ValueError(f"{module.__name__}: no source file to fingerprint")
        h.update(Path(module.__file__).read_bytes())
    h.update(extra)
    return h.hexdigest()[:16]


def entry_path(path: Path, kind: str, fingerprint: str) -> Path:
    digest = hashlib.sha256(Path(path).read_bytes() + fingerprint.encode()).hexdigest()[:24]
    return cache_dir() / "clips" / f"{kind}-{digest}.npz"


def save_clip(clip: Clip, path: Path) -> None:
    meta = {k: v for k, v in clip.meta.items() if _jsonable(v)}
    info = {
        "format": FORMAT,
        "name": clip.name,
        "source": clip.source,
        "fps": clip.fps,
        "weight": clip.weight,
        "meta": meta,
    }
    with atomic_path(path, suffix=".npz") as tmp:
        np.savez(tmp, info=np.array(json.dumps(info)), **{k: getattr(clip, k) for k in ARRAYS})


def load_clip(path: Path) -> Clip:
    """A cached clip; MotionFileError for anything that is not a complete entry."""
    try:
        with np.load(path, allow_pickle=False) as data:
            info = json.loads(str(data["info"]))
            arrays = {k: np.ascontiguousarray(data[k], dtype=np.float32) for k in ARRAYS}
    except (OSError, EOFError, ValueError, KeyError, TypeError, zipfile.BadZipFile) as e:  # all mean "rebuild"
        raise MotionFileError(path, f"not a usable cache entry ({type(e).__name__}: {e})") from None
    if not isinstance(info, dict) or info.get("format") != FORMAT:
        got = info.get("format") if isinstance(info, dict) else type(info).__name__
        raise MotionFileError(path, f"cache entry of another format {got!r}")
    t = len(arrays["root_pos"])
    if t < 2 or any(len(a) != t or not np.isfinite(a).all() for a in arrays.values()):
        raise MotionFileError(path, "inconsistent cache entry")
    try:
        return Clip(
            name=str(info["name"]),
            source=str(info["source"]),
            fps=float(info["fps"]),
            weight=float(info["weight"]),
            meta=dict(info["meta"]),
            **arrays,
        )
    except (KeyError, TypeError, ValueError) as e:
        raise MotionFileError(path, f"incomplete cache entry ({type(e).__name__}: {e})") from None


def cached_clip(path: Path, kind: str, fingerprint: str, build: Callable[[Path], Clip], name: str) -> Clip:
    """``build(path)`` named ``name``, or its result from an earlier call on a file with the same bytes."""
    path = Path(path)
    try:
        entry = entry_path(path, kind, fingerprint)
    except FileNotFoundError:
        raise MotionFileError(path, "file not found") from None
    except OSError as e:
        raise MotionFileError(path, f"unreadable ({e})") from None
    if entry.exists():
        try:
            clip = load_clip(entry)
        except MotionFileError:
            pass  # damaged: rebuilt below
        else:
            clip.name, clip.source = name, str(path)  # the same bytes may sit elsewhere now
            return clip
    clip = build(path)
    clip.name, clip.source = name, str(path)
    try:
        save_clip(clip, entry)
    except OSError:
        pass  # a read-only cache only costs speed
    return clip


def _jsonable(v) -> bool:
    try:
        json.dumps(v)
    except (TypeError, ValueError):
        return False
    return True
