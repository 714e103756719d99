"""MotionLibrary: many clips packed into flat frame arrays, on cpu or cuda, saved as one file.

Frame arrays are concatenated over clips; clip c owns frames
``clip_start[c] : clip_start[c] + clip_frames[c]``. The file is a plain ``.npz`` (read
with ``allow_pickle=False``) holding those arrays and a JSON string of clip metadata.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import warp as wp

from farm_warp import skeleton as sk
from farm_warp.motion.clip import Clip, MotionFileError, hinge_ranges, into_range, make_clip
from farm_warp.utils.io import atomic_path
from farm_warp.utils.names import unknown

FORMAT = "farm_warp.motion_library/1"
FRAME_ARRAYS = {  # name -> trailing shape per frame
    "body_pos": (sk.NUM_BODIES, 3),
    "body_quat": (sk.NUM_BODIES, 4),
    "body_lin_vel": (sk.NUM_BODIES, 3),
    "body_ang_vel": (sk.NUM_BODIES, 3),
    "joint_q": (sk.NUM_DOFS,),
    "joint_qd": (sk.NUM_DOFS,),
}


COMPACT_ARRAYS = ("root_pos", "root_quat", "joint_q")  # what a compact library file stores


@dataclass
class ClipInfo:
    name: str
    source: str
    dataset: str
    num_frames: int
    fps: float
    weight: float = 1.0

    @property
    def duration(self) -> float:
        return (self.num_frames - 1) / self.fps


class MotionLibrary:
    """Clips in flat arrays. ``self.wp`` holds Warp arrays on ``device`` for the kernels;
    ``self.frames`` the same memory as torch tensors."""

    def __init__(self, frames: dict[str, np.ndarray], clips: list[ClipInfo], device: str = "cpu"):
        if not clips:
            raise ValueError("a MotionLibrary needs at least one clip")
        self.clips = clips
        self.device = device
        counts = np.array([c.num_frames for c in clips], dtype=np.int64)
        self.clip_start_np = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int32)
        self.clip_frames_np = counts.astype(np.int32)
        total = int(counts.sum())
        for name, shape in FRAME_ARRAYS.items():
            if frames[name].shape != (total, *shape):
                raise ValueError(f"frame array {name} has shape {frames[name].shape}, expected {(total, *shape)}")
        self._np = {k: np.ascontiguousarray(frames[k], dtype=np.float32) for k in FRAME_ARRAYS}
        dev = wp.get_device(device)
        vec = {3: wp.vec3, 4: wp.quat}
        self.wp: dict[str, wp.array] = {}
        for name, shape in FRAME_ARRAYS.items():
            a = self._np[name]
            if len(shape) == 2:  # per body: (frames, bodies) of vec3 / quat
                self.wp[name] = wp.array(a, dtype=vec[shape[1]], device=dev)
            else:
                self.wp[name] = wp.array(a, dtype=float, device=dev)
        self.wp["clip_start"] = wp.array(self.clip_start_np, dtype=wp.int32, device=dev)
        self.wp["clip_frames"] = wp.array(self.clip_frames_np, dtype=wp.int32, device=dev)
        self.wp["clip_fps"] = wp.array(np.array([c.fps for c in clips], np.float32), dtype=float, device=dev)
        self.wp["clip_weight"] = wp.array(self.weights, dtype=float, device=dev)
        self.frames = {k: wp.to_torch(self.wp[k]).view(total, *FRAME_ARRAYS[k]) for k in FRAME_ARRAYS}

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_clips(cls, clips: list[Clip], dataset: str | None = None, device: str = "cpu") -> MotionLibrary:
        if not clips:
            raise ValueError("no clips to pack")
        frames = {k: np.concatenate([getattr(c, k) for c in clips]) for k in FRAME_ARRAYS}
        infos = [
            ClipInfo(c.name, c.source, dataset or c.meta.get("dataset", "default"), c.num_frames, c.fps, c.weight)
            for c in clips
        ]
        return cls(frames, infos, device)

    @classmethod
    def concat(cls, libraries: list[MotionLibrary], device: str | None = None) -> MotionLibrary:
        frames = {k: np.concatenate([lib._np[k] for lib in libraries]) for k in FRAME_ARRAYS}
        clips = [c for lib in libraries for c in lib.clips]
        return cls(frames, clips, device or libraries[0].device)

    def subset(self, indices: list[int]) -> MotionLibrary:
        if not indices:
            raise ValueError("an empty subset of clips")
        frames = {k: np.concatenate([self._np[k][self._slice(i)] for i in indices]) for k in FRAME_ARRAYS}
        return MotionLibrary(frames, [self.clips[i] for i in indices], self.device)

    def select(self, names: list[str]) -> MotionLibrary:
        """The clips with these names, in this order; unknown names are an error."""
        index = {c.name: i for i, c in enumerate(self.clips)}
        missing = [n for n in names if n not in index]
        if missing:
            raise ValueError(unknown("clips", missing, self.names, "in the motion library"))
        return self.subset([index[n] for n in names])

    def to(self, device: str) -> MotionLibrary:
        return self if device == self.device else MotionLibrary(self._np, self.clips, device)

    # ------------------------------------------------------------------ access
    @property
    def num_clips(self) -> int:
        return len(self.clips)

    @property
    def num_frames(self) -> int:
        return int(self.clip_frames_np.sum())

    @property
    def names(self) -> list[str]:
        return [c.name for c in self.clips]

    @property
    def durations(self) -> np.ndarray:
        return np.array([c.duration for c in self.clips], dtype=np.float32)

    @property
    def weights(self) -> np.ndarray:
        return np.array([c.weight for c in self.clips], dtype=np.float32)

    @property
    def datasets(self) -> list[str]:
        return list(dict.fromkeys(c.dataset for c in self.clips))

    def _slice(self, i: int) -> slice:
        s = int(self.clip_start_np[i])
        return slice(s, s + int(self.clip_frames_np[i]))

    def clip_arrays(self, i: int) -> dict[str, np.ndarray]:
        """Frame arrays of clip i (numpy views)."""
        return {k: v[self._slice(i)] for k, v in self._np.items()}

    def manifest(self) -> list[dict]:
        """What a checkpoint records of its training motions: names, sources, sizes, a content hash."""
        out = []
        for i, c in enumerate(self.clips):
            digest = hashlib.sha256(self._np["joint_q"][self._slice(i)].tobytes()).hexdigest()[:16]
            out.append(
                {
                    "name": c.name,
                    "source": c.source,
                    "dataset": c.dataset,
                    "frames": c.num_frames,
                    "fps": c.fps,
                    "weight": c.weight,
                    "sha256_16": digest,
                }
            )
        return out

    # ------------------------------------------------------------------ files
    def save(self, path: str | Path, compact: bool = False) -> Path:
        """``compact``: only the root trajectory and the hinge angles (a sixth of the size); loading
        re-derives the bodies' states from them by FK, as importing did."""
        path = Path(path)
        if path.suffix != ".npz":
            raise ValueError(f"{path}: a motion library file must end in .npz")
        meta = {"format": FORMAT, "compact": compact, "clips": [c.__dict__ for c in self.clips]}
        arrays = self._np
        if compact:
            arrays = {
                "root_pos": self._np["body_pos"][:, 0],
                "root_quat": self._np["body_quat"][:, 0],
                "joint_q": self._np["joint_q"],
            }
        write = np.savez_compressed if compact else np.savez
        with atomic_path(path, suffix=".npz") as tmp:
            # Float arrays only, as load wants; naming allow_pickle keeps mypy from matching **arrays to it.
            write(tmp, meta=np.array(json.dumps(meta)), allow_pickle=False, **arrays)
        return path

    @classmethod
    def load(cls, path: str | Path, device: str = "cpu") -> MotionLibrary:
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as data:
                if "meta" not in data.files:
                    raise MotionFileError(
                        path,
                        "not a farm_warp motion library (no 'meta'); import AMASS files with "
                        "`python -m farm_warp.data import`",
                    )
                meta = json.loads(str(data["meta"]))
                names = COMPACT_ARRAYS if meta.get("compact") else FRAME_ARRAYS
                frames = {k: data[k] for k in names if k in data.files}
        except MotionFileError:
            raise
        except FileNotFoundError:
            raise MotionFileError(path, "file not found") from None
        except Exception as e:
            raise MotionFileError(path, f"cannot be read as a motion library ({type(e).__name__}: {e})") from None
        if meta.get("format") != FORMAT:
            raise MotionFileError(path, f"unsupported library format {meta.get('format')!r} (expected {FORMAT!r})")
        missing = [k for k in (COMPACT_ARRAYS if meta.get("compact") else FRAME_ARRAYS) if k not in frames]
        if missing:
            raise MotionFileError(path, f"missing arrays {missing}")
        try:
            clips = [ClipInfo(**c) for c in meta["clips"]]
            if meta.get("compact"):
                frames = _derive_frames(frames, clips)
            else:  # files written before the importers kept the hinge ranges: the same poses, in range
                frames["joint_q"] = into_range(frames["joint_q"].astype(np.float64), *hinge_ranges())
            return cls(frames, clips, device)
        except (TypeError, KeyError, ValueError) as e:
            raise MotionFileError(path, f"inconsistent library ({e})") from None

    @staticmethod
    def is_library_file(path: str | Path) -> bool:
        try:
            with np.load(path, allow_pickle=False) as data:
                return "meta" in data.files and FORMAT in str(data["meta"])
        except Exception:
            return False

    def __repr__(self) -> str:
        return f"MotionLibrary({self.num_clips} clips, {self.num_frames} frames, device={self.device})"


def _derive_frames(compact: dict[str, np.ndarray], clips: list[ClipInfo]) -> dict[str, np.ndarray]:
    """A compact file's frame arrays, re-derived clip by clip as ``make_clip`` derived them."""
    counts = [c.num_frames for c in clips]
    if sum(counts) != len(compact["joint_q"]) or any(len(a) != sum(counts) for a in compact.values()):
        raise ValueError(f"the clips hold {sum(counts)} frames, the arrays {[len(a) for a in compact.values()]}")
    out: dict[str, list[np.ndarray]] = {k: [] for k in FRAME_ARRAYS}
    start = 0
    for c, n in zip(clips, counts, strict=True):
        part = {k: v[start : start + n].astype(np.float64) for k, v in compact.items()}
        clip = make_clip(
            c.name, c.source, part["root_pos"], part["root_quat"], part["joint_q"], fps=c.fps, ground=False
        )
        for k in FRAME_ARRAYS:
            out[k].append(getattr(clip, k))
        start += n
    return {k: np.concatenate(v) for k, v in out.items()}
