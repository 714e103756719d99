"""BVH files: a strict parser and vectorised forward kinematics (numpy float64).

A BVH file is a HIERARCHY (one ROOT, nested JOINTs and End Sites, each joint with an
OFFSET from its parent and a list of CHANNELS) and a MOTION section (``Frames:``,
``Frame Time:`` and one line of channel values per frame, in the joints' order of
appearance). A joint's rotation channels compose in the order they are listed
(``Zrotation Xrotation Yrotation``: R = Rz Rx Ry, angles in degrees); position channels,
where present, replace the joint's OFFSET in that frame. Files come from anywhere, so
every defect is a :class:`MotionFileError` naming the file and the problem.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from farm_warp.motion.clip import MotionFileError

POSITION_CHANNELS = ("Xposition", "Yposition", "Zposition")
ROTATION_CHANNELS = ("Xrotation", "Yrotation", "Zrotation")
KNOWN_CHANNELS = POSITION_CHANNELS + ROTATION_CHANNELS


MIN_FRAME_TIME, MAX_FRAME_TIME = 1e-4, 1.0  # s: what a motion-capture file can mean (1 to 10000 fps)
MAX_DURATION = 3600.0  # s: a longer clip is a defect (it would be resampled into millions of frames)


@dataclass(frozen=True)
class BvhJoint:
    name: str
    parent: int  # index into BvhMotion.joints; -1 for the root
    offset: np.ndarray  # (3,) from the parent joint, in the parent's frame (file units)
    channels: tuple[str, ...]
    end_site: np.ndarray | None = None  # offset of the joint's End Site, if it has one


@dataclass(frozen=True)
class BvhMotion:
    path: str
    joints: tuple[BvhJoint, ...]  # depth first: parents before children
    frame_time: float  # seconds
    values: np.ndarray  # (frames, channels) as in the file

    @property
    def names(self) -> list[str]:
        return [j.name for j in self.joints]

    @property
    def num_frames(self) -> int:
        return int(self.values.shape[0])

    @property
    def fps(self) -> float:
        return 1.0 / self.frame_time

    def index(self, name: str) -> int:
        return self.names.index(name)


# ---------------------------------------------------------------------------- parsing
def read_bvh(path: str | Path) -> BvhMotion:
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except FileNotFoundError:
        raise MotionFileError(path, "file not found") from None
    except OSError as e:
        raise MotionFileError(path, f"unreadable ({e})") from None
    return parse_bvh(text, path)


def parse_bvh(text: str, path: str | Path = "<bvh>") -> BvhMotion:
    lines = text.removeprefix("\ufeff").splitlines()  # a byte-order mark is no defect
    start = next((i for i, line in enumerate(lines) if line.strip()), None)
    if start is None or lines[start].split()[0] != "HIERARCHY":
        raise MotionFileError(path, "not a BVH file: it does not start with HIERARCHY")
    motion_at = next((i for i, line in enumerate(lines) if line.strip().split()[:1] == ["MOTION"]), None)
    if motion_at is None:
        raise MotionFileError(path, "no MOTION section (the file holds a skeleton but no frames)")
    joints = _parse_hierarchy(lines, start + 1, motion_at, path)
    frame_time, values = _parse_motion(lines, motion_at + 1, joints, path)
    bones = tuple(BvhJoint(j["name"], j["parent"], j["offset"], j["channels"], j["end_site"]) for j in joints)
    return BvhMotion(path=str(path), joints=bones, frame_time=frame_time, values=values)


def _tokens(lines: list[str], begin: int, end: int) -> list[tuple[str, int, list[str]]]:
    """(token, line number, rest of the line) for each token; braces are tokens of their own."""
    out = []
    for i in range(begin, end):
        words = lines[i].replace("{", " { ").replace("}", " } ").split()
        for k, w in enumerate(words):
            out.append((w, i + 1, words[k + 1 :]))
    return out


def _parse_hierarchy(lines: list[str], begin: int, end: int, path) -> list[dict]:
    tokens = _tokens(lines, begin, end)
    joints: list[dict] = []
    stack: list[int | None] = []  # open blocks: a joint index, or None for an End Site
    roots: list[int] = []
    i = 0

    def fail(problem: str, line: int) -> MotionFileError:
        return MotionFileError(path, f"malformed hierarchy: {problem} (line {line})")

    def numbers(count: int, what: str, line: int) -> np.ndarray:
        nonlocal i
        words = [w for w, _, _ in tokens[i + 1 : i + 1 + count]]
        try:
            vals = np.array([float(w) for w in words])
        except ValueError:
            raise fail(f"{what} needs {count} numbers, got {' '.join(words)!r}", line) from None
        if len(vals) != count or not np.all(np.isfinite(vals)):
            raise fail(f"{what} needs {count} finite numbers", line)
        i += count
        return vals

    while i < len(tokens):
        word, line, rest = tokens[i]
        if word in ("ROOT", "JOINT"):
            if word == "ROOT" and stack:
                raise fail("ROOT inside another joint", line)
            if word == "JOINT" and (not stack or stack[-1] is None):
                raise fail("JOINT outside a joint's braces", line)
            name_words = rest[: rest.index("{")] if "{" in rest else rest
            if not name_words:
                raise fail(f"{word} without a name", line)
            name = " ".join(name_words)
            if any(j["name"] == name for j in joints):
                raise fail(f"joint name {name!r} appears twice", line)
            if word == "ROOT":
                roots.append(line)
                if len(roots) > 1:
                    raise MotionFileError(
                        path,
                        f"the file holds several skeletons (ROOT at lines {roots[0]} and {roots[1]}); "
                        "one skeleton per file is supported",
                    )
            i += 1 + len(name_words)
            if i >= len(tokens) or tokens[i][0] != "{":
                raise fail(f"expected '{{' after {word} {name}", line)
            parent = stack[-1] if stack else -1
            joints.append(
                {"name": name, "parent": parent, "offset": None, "channels": None, "end_site": None, "line": line}
            )
            stack.append(len(joints) - 1)
            i += 1
        elif word == "End":
            if not rest or rest[0] != "Site":
                raise fail("'End' must be followed by 'Site'", line)
            owner = stack[-1] if stack else None
            if owner is None:
                raise fail("End Site outside a joint", line)
            i += 2
            if i >= len(tokens) or tokens[i][0] != "{":
                raise fail("expected '{' after End Site", line)
            stack.append(None)
            i += 1
            if i >= len(tokens) or tokens[i][0] != "OFFSET":
                raise fail("End Site without an OFFSET", line)
            joints[owner]["end_site"] = numbers(3, "End Site OFFSET", tokens[i][1])
            i += 1
        elif word == "OFFSET":
            if not stack or stack[-1] is None:
                raise fail("OFFSET outside a joint", line)
            joint = joints[stack[-1]]
            if joint["offset"] is not None:
                raise fail(f"joint {joint['name']} has two OFFSETs", line)
            joint["offset"] = numbers(3, "OFFSET", line)
            i += 1
        elif word == "CHANNELS":
            if not stack or stack[-1] is None:
                raise fail("CHANNELS outside a joint", line)
            joint = joints[stack[-1]]
            if joint["channels"] is not None:
                raise fail(f"joint {joint['name']} has two CHANNELS lines", line)
            try:
                count = int(rest[0]) if rest else -1
            except ValueError:
                count = -1
            if count < 0 or count > len(KNOWN_CHANNELS):
                raise fail(f"CHANNELS needs a count of 0 to 6, got {' '.join(rest[:1])!r}", line)
            names = tuple(w for w, _, _ in tokens[i + 2 : i + 2 + count])
            unknown = [n for n in names if n not in KNOWN_CHANNELS]
            if unknown:
                raise MotionFileError(
                    path,
                    f"unknown channel name {unknown[0]!r} for joint {joint['name']} (line "
                    f"{line}); known: {', '.join(KNOWN_CHANNELS)}",
                )
            if len(names) != count or len(set(names)) != count:
                raise fail(f"CHANNELS {count} must list {count} distinct channel names", line)
            joint["channels"] = names
            i += 2 + count
        elif word == "{":
            raise fail("unexpected '{'", line)
        elif word == "}":
            if not stack:
                raise fail("unbalanced '}'", line)
            stack.pop()
            i += 1
        else:
            raise fail(f"unexpected {word!r}", line)
    if stack:
        raise fail("unclosed '{' before MOTION", end)
    if not joints:
        raise fail("no ROOT joint", end)
    for j in joints:
        if j["offset"] is None:
            raise fail(f"joint {j['name']} has no OFFSET", j["line"])
        if j["channels"] is None:
            raise fail(f"joint {j['name']} has no CHANNELS", j["line"])
    return joints


def _parse_motion(lines: list[str], begin: int, joints: list[dict], path) -> tuple[float, np.ndarray]:
    rest = [(i + 1, line) for i, line in enumerate(lines[begin:], start=begin) if line.strip()]
    frames = _header_value(rest, 0, "Frames", path)
    frame_time = _header_value(rest, 1, "Frame Time", path)
    try:
        num_frames = int(frames)
    except ValueError:
        raise MotionFileError(path, f"'Frames:' must be a whole number, got {frames!r}") from None
    try:
        dt = float(frame_time)
    except ValueError:
        raise MotionFileError(path, f"'Frame Time:' must be a number, got {frame_time!r}") from None
    if num_frames <= 0:
        raise MotionFileError(path, f"no frames (Frames: {num_frames})")
    if not np.isfinite(dt) or dt <= 0:
        raise MotionFileError(path, f"unknown frame rate: Frame Time must be positive, got {frame_time}")
    if not MIN_FRAME_TIME <= dt <= MAX_FRAME_TIME:
        raise MotionFileError(
            path,
            f"Frame Time {frame_time} s is no motion-capture rate (expected "
            f"{MIN_FRAME_TIME:g} to {MAX_FRAME_TIME:g} s, i.e. 1 to 10000 fps)",
        )
    if num_frames * dt > MAX_DURATION:
        raise MotionFileError(
            path,
            f"{num_frames} frames of {frame_time} s last {num_frames * dt / 3600:.1f} h; "
            f"clips longer than {MAX_DURATION / 3600:g} h are refused",
        )
    body = rest[2:]
    width = sum(len(j["channels"]) for j in joints)
    words = [line.split() for _, line in body[:num_frames]]
    for k, w in enumerate(words):  # first, so that a cut-off last line is named as such
        if len(w) != width:
            raise MotionFileError(
                path, f"frame {k} (line {body[k][0]}) has {len(w)} values, expected {width} (one per channel)"
            )
    if len(body) < num_frames:
        raise MotionFileError(path, f"truncated: 'Frames: {num_frames}' but only {len(body)} frame lines")
    if len(body) > num_frames:
        raise MotionFileError(
            path, f"'Frames: {num_frames}' but {len(body)} frame lines follow (line {body[num_frames][0]} is extra)"
        )
    try:
        values = np.array(words, dtype=np.float64)
    except ValueError:
        for k, w in enumerate(words):  # find the culprit only on failure
            try:
                np.array(w, dtype=np.float64)
            except ValueError:
                bad = next(x for x in w if not _is_number(x))
                raise MotionFileError(path, f"frame {k} (line {body[k][0]}): {bad!r} is not a number") from None
        raise
    if not np.all(np.isfinite(values)):
        frame, col = (int(v) for v in np.argwhere(~np.isfinite(values))[0])
        names = [f"{j['name']} {c}" for j in joints for c in j["channels"]]
        raise MotionFileError(path, f"NaN or inf value in frame {frame} (line {body[frame][0]}, channel {names[col]})")
    return dt, values


def _header_value(rest: list[tuple[int, str]], k: int, key: str, path) -> str:
    if len(rest) <= k or not rest[k][1].strip().startswith(key + ":"):
        found = repr(rest[k][1].strip()[:40]) if len(rest) > k else "the end of the file"
        raise MotionFileError(path, f"MOTION section: expected '{key}:' but found {found}")
    value = rest[k][1].strip()[len(key) + 1 :].strip()
    return value


def _is_number(word: str) -> bool:
    try:
        float(word)
    except ValueError:
        return False
    return True


# ---------------------------------------------------------------------------- kinematics
def axis_rotations(axis: int, degrees: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) about the x (0), y (1) or z (2) axis."""
    a = np.deg2rad(degrees)
    c, s = np.cos(a), np.sin(a)
    m = np.zeros((*a.shape, 3, 3))
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    m[..., axis, axis] = 1.0
    m[..., i, i] = c
    m[..., j, j] = c
    m[..., i, j] = -s
    m[..., j, i] = s
    return m


def local_transforms(motion: BvhMotion) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Per joint: translation from the parent (T, 3) and rotation (T, 3, 3), in file units."""
    t = motion.num_frames
    col = 0
    trans, rots = [], []
    for joint in motion.joints:
        p = np.broadcast_to(joint.offset, (t, 3)).copy()
        r = np.broadcast_to(np.eye(3), (t, 3, 3))
        for name in joint.channels:
            v = motion.values[:, col]
            col += 1
            if name in POSITION_CHANNELS:
                p[:, POSITION_CHANNELS.index(name)] = v
            else:
                r = r @ axis_rotations(ROTATION_CHANNELS.index(name), v)
        trans.append(p)
        rots.append(np.ascontiguousarray(r))
    return trans, rots


def rest_pose(motion: BvhMotion) -> tuple[np.ndarray, np.ndarray]:
    """The zero pose (every rotation channel 0, every bone at its OFFSET): positions (J, 3), rotations (J, 3, 3)."""
    pos = np.zeros((len(motion.joints), 3))
    for k, joint in enumerate(motion.joints):
        if joint.parent >= 0:
            pos[k] = pos[joint.parent] + joint.offset
    return pos, np.broadcast_to(np.eye(3), (len(motion.joints), 3, 3)).copy()


def forward_kinematics(motion: BvhMotion) -> tuple[np.ndarray, np.ndarray]:
    """Global joint positions (T, J, 3) and rotation matrices (T, J, 3, 3), file units and axes."""
    trans, rots = local_transforms(motion)
    pos = np.empty((motion.num_frames, len(motion.joints), 3))
    rot = np.empty((motion.num_frames, len(motion.joints), 3, 3))
    for k, joint in enumerate(motion.joints):
        if joint.parent < 0:
            pos[:, k], rot[:, k] = trans[k], rots[k]
        else:
            rp = rot[:, joint.parent]
            pos[:, k] = pos[:, joint.parent] + np.einsum("tij,tj->ti", rp, trans[k])
            rot[:, k] = rp @ rots[k]
    return pos, rot
