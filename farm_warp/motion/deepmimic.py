"""DeepMimic clips (the embedded default dataset) retargeted onto our humanoid.

Source: pybullet's ``humanoid3d_*.txt`` (JSON ``Frames``; per row: frame duration, root
position (y up), root rotation w x y z, then chest, neck, right hip (quaternions), right
knee (angle), right ankle, right shoulder (quaternions), right elbow (angle), left hip,
left knee, left ankle, left shoulder, left elbow) on the skeleton of ``humanoid.urdf``
(units x 0.25 = metres, as pybullet loads it).

Retargeting: resample to 30 fps (slerp), run the source FK, scale it to our leg length,
then optimise our root trajectory and 69 hinge angles so our joints follow the source
joints, our feet keep the source's orientation and ground contacts, and the motion
stays smooth. The rotation transfer of the source pose gives the starting point.
"""

from __future__ import annotations

import functools
import hashlib
import json
import sys
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from farm_warp import skeleton as sk
from farm_warp.assets import asset_dir
from farm_warp.motion import clip as clip_module
from farm_warp.motion import fk
from farm_warp.motion import rotations as rot
from farm_warp.motion.clip import FPS, Clip, MotionFileError, check_finite, continuous_hinge_angles, make_clip, resample
from farm_warp.motion.clip_cache import cache_dir, cached_clip, code_fingerprint
from farm_warp.motion.fk import forward_kinematics, lowest_point

DATA_DIR = asset_dir() / "deepmimic"
CLIP_NAMES = (
    "walk", "run", "jump", "kick", "punch", "spin", "spinkick", "backflip", "cartwheel",
    "roll", "crawl", "dance_a", "dance_b", "getup_faceup", "getup_facedown",
)  # fmt: skip
URDF_SCALE = 0.25
RETARGET_VERSION = 1  # part of the cache key, with the source of the modules below

# Row layout after the duration: (joint, width) in order.
ROW_LAYOUT = (
    ("root_pos", 3), ("root_rot", 4), ("chest", 4), ("neck", 4), ("right_hip", 4), ("right_knee", 1),
    ("right_ankle", 4), ("right_shoulder", 4), ("right_elbow", 1), ("left_hip", 4), ("left_knee", 1),
    ("left_ankle", 4), ("left_shoulder", 4), ("left_elbow", 1),
)  # fmt: skip
ROW_WIDTH = 1 + sum(w for _, w in ROW_LAYOUT)  # 44
SOURCE_JOINTS = (
    "chest",
    "neck",
    "right_hip",
    "right_knee",
    "right_ankle",
    "right_shoulder",
    "right_elbow",
    "left_hip",
    "left_knee",
    "left_ankle",
    "left_shoulder",
    "left_elbow",
)
SOURCE_PARENT = {
    "chest": "root", "neck": "chest", "right_hip": "root", "right_knee": "right_hip", "right_ankle": "right_knee",
    "right_shoulder": "chest", "right_elbow": "right_shoulder", "right_wrist": "right_elbow",
    "left_hip": "root", "left_knee": "left_hip", "left_ankle": "left_knee", "left_shoulder": "chest",
    "left_elbow": "left_shoulder", "left_wrist": "left_elbow",
}  # fmt: skip
HEAD_OFFSET = (0.0, 0.7, 0.0)  # centre of the neck link's head sphere (urdf units)

# Source y-up (x forward, z right) -> ours z-up (x forward, y left): p_ours = C p_src.
C_SRC_TO_OURS = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])

# Our body -> the source point it follows, with the weight of that position term. The pelvis
# and neck are left out: the source's root and neck joints sit ~10 cm from SMPL's.
POSITION_TARGETS = {
    "L_Hip": ("left_hip", 2.0),
    "R_Hip": ("right_hip", 2.0),
    "L_Knee": ("left_knee", 1.0),
    "R_Knee": ("right_knee", 1.0),
    "L_Ankle": ("left_ankle", 2.0),
    "R_Ankle": ("right_ankle", 2.0),
    "Head": ("head", 0.5),
    "L_Shoulder": ("left_shoulder", 0.3),
    "R_Shoulder": ("right_shoulder", 0.3),
    "L_Elbow": ("left_elbow", 1.0),
    "R_Elbow": ("right_elbow", 1.0),
    "L_Wrist": ("left_wrist", 1.0),
    "R_Wrist": ("right_wrist", 1.0),
}
# Bodies whose world orientation follows the source link (same rest frames on both skeletons).
ORIENTATION_TARGETS = {"Pelvis": "root", "L_Ankle": "left_ankle", "R_Ankle": "right_ankle", "Chest": "chest"}


@dataclass
class SourceSkeleton:
    offsets: dict[str, np.ndarray]  # joint -> origin in its parent link frame (metres, source axes)
    foot_box: tuple[np.ndarray, np.ndarray]  # centre and half extents in the ankle frame


def _attribute(path: Path, element: ET.Element, child: str, key: str) -> str:
    """``key`` of ``element``'s ``child``; MotionFileError where either is missing."""
    found = element.find(child)
    value = found.get(key) if found is not None else None
    if value is None:
        raise MotionFileError(path, f"<{element.tag}> has no {child} with a {key!r}")
    return value


def parse_urdf(path: Path = DATA_DIR / "humanoid.urdf") -> SourceSkeleton:
    try:
        # pybullet's copy ends in a NUL byte, which XML parsers reject.
        root = ET.fromstring(Path(path).read_bytes().rstrip(b"\0"))
    except (OSError, ET.ParseError) as e:
        raise MotionFileError(path, f"cannot parse the URDF ({e})") from None
    offsets: dict[str, np.ndarray] = {}
    for joint in root.iter("joint"):
        name = joint.get("name")
        if name is None:  # never looked up: only named joints are
            continue
        origin = joint.find("origin")
        xyz = np.array([float(v) for v in origin.get("xyz", "0 0 0").split()]) if origin is not None else np.zeros(3)
        offsets[name] = xyz * URDF_SCALE
    offsets["head"] = np.array(HEAD_OFFSET) * URDF_SCALE
    foot = None
    for link in root.iter("link"):
        if link.get("name") == "right_ankle":
            col = link.find("collision")
            if col is None:
                raise MotionFileError(path, "the right_ankle link has no <collision>")
            centre = np.array([float(v) for v in _attribute(path, col, "origin", "xyz").split()]) * URDF_SCALE
            size = np.array([float(v) for v in _attribute(path, col, "geometry/box", "size").split()]) * URDF_SCALE
            foot = (centre, size / 2)
    missing = [j for j in (*SOURCE_JOINTS, "right_wrist", "left_wrist") if j not in offsets]
    if missing or foot is None:
        raise MotionFileError(path, f"not the DeepMimic humanoid: missing joints {missing} or the foot box")
    return SourceSkeleton(offsets=offsets, foot_box=foot)


def read_clip(path: Path) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Frame times (s) and per-joint tracks (quaternions x, y, z, w; angles; root position)."""
    try:
        frames = np.asarray(json.loads(Path(path).read_text())["Frames"], dtype=np.float64)
    except FileNotFoundError:
        raise MotionFileError(path, "file not found") from None
    except (ValueError, KeyError, TypeError) as e:
        raise MotionFileError(path, f"not a DeepMimic motion file ({type(e).__name__}: {e})") from None
    if frames.ndim != 2 or frames.shape[1] != ROW_WIDTH or len(frames) < 2:
        raise MotionFileError(path, f"wrong shape: 'Frames' is {frames.shape}, expected (T >= 2, {ROW_WIDTH})")
    check_finite(path, "Frames", frames)
    durations = frames[:-1, 0]
    if np.any(durations <= 0):
        raise MotionFileError(path, "unknown frame rate: non-positive frame durations")
    times = np.concatenate([[0.0], np.cumsum(durations)])
    tracks, col = {}, 1
    for name, width in ROW_LAYOUT:
        v = frames[:, col : col + width]
        col += width
        if width == 4:  # w, x, y, z -> x, y, z, w
            v = v[:, [1, 2, 3, 0]] / np.linalg.norm(v, axis=1, keepdims=True)
        tracks[name] = v
    return times, tracks


def source_fk(tracks: dict[str, np.ndarray], skel: SourceSkeleton) -> tuple[dict, dict]:
    """World positions and rotations of the source joints (source axes, metres)."""
    t = lambda a: torch.as_tensor(a, dtype=torch.float64)  # noqa: E731
    pos = {"root": t(tracks["root_pos"])}
    quat = {"root": t(tracks["root_rot"])}
    z = torch.zeros(len(pos["root"]), dtype=torch.float64)
    for joint in (
        "chest",
        "neck",
        "head",
        "right_hip",
        "right_knee",
        "right_ankle",
        "right_shoulder",
        "right_elbow",
        "right_wrist",
        "left_hip",
        "left_knee",
        "left_ankle",
        "left_shoulder",
        "left_elbow",
        "left_wrist",
    ):
        parent = SOURCE_PARENT.get(joint, "neck")
        offset = t(skel.offsets[joint]).expand(len(z), 3)
        pos[joint] = pos[parent] + rot.rotate(quat[parent], offset)
        if joint in ("head", "right_wrist", "left_wrist"):
            quat[joint] = quat[parent]
        elif joint.endswith(("knee", "elbow")):  # revolute about the link's z axis
            quat[joint] = rot.multiply(quat[parent], rot.axis_quat(2, t(tracks[joint][:, 0])))
        else:
            quat[joint] = rot.multiply(quat[parent], t(tracks[joint]))
    return pos, quat


def _to_ours(pos: dict, quat: dict, scale: float) -> tuple[dict, dict]:
    c = torch.as_tensor(C_SRC_TO_OURS)
    qc = rot.from_matrix(c)
    p = {k: scale * v @ c.T for k, v in pos.items()}
    q = {k: rot.multiply(rot.multiply(qc, v), rot.conjugate(qc)) for k, v in quat.items()}
    return p, q


def leg_length_source(skel: SourceSkeleton) -> float:
    """Thigh + shin of the DeepMimic humanoid, the mean of both legs (they are equal)."""
    o = skel.offsets
    legs = [np.linalg.norm(o[f"{s}_knee"]) + np.linalg.norm(o[f"{s}_ankle"]) for s in ("left", "right")]
    return float(np.mean(legs))


def _initial_pose(quat: dict) -> torch.Tensor:
    """Hinge angles from transferring the source's local rotations (our arms rest in a T-pose,
    the source's hang down: the shoulders carry that 90 degree offset)."""
    n = len(quat["root"])
    local = {body: torch.tensor([0.0, 0.0, 0.0, 1.0], dtype=torch.float64).repeat(n, 1) for body in sk.BODY_NAMES[1:]}

    def rel(child, parent):
        return rot.multiply(rot.conjugate(quat[parent]), quat[child])

    chest = rel("chest", "root")
    third = rot.from_axis_angle(rot.to_axis_angle(chest) / 3.0)
    for body in ("Torso", "Spine", "Chest"):
        local[body] = third
    local["Neck"] = rel("neck", "chest")
    for side, src in (("L", "left"), ("R", "right")):
        local[f"{side}_Hip"] = rel(f"{src}_hip", "root")
        local[f"{side}_Knee"] = rel(f"{src}_knee", f"{src}_hip")
        local[f"{side}_Ankle"] = rel(f"{src}_ankle", f"{src}_knee")
        down = rot.axis_quat(0, torch.tensor(-np.pi / 2 if side == "L" else np.pi / 2, dtype=torch.float64))
        local[f"{side}_Shoulder"] = rot.multiply(rel(f"{src}_shoulder", "chest"), down.expand(n, 4))
        elbow = rel(f"{src}_elbow", f"{src}_shoulder")
        local[f"{side}_Elbow"] = rot.multiply(rot.multiply(rot.conjugate(down).expand(n, 4), elbow), down.expand(n, 4))
    q = torch.stack([local[b] for b in sk.BODY_NAMES[1:]], dim=1)
    return torch.as_tensor(continuous_hinge_angles(q))


def _source_contacts(pos: dict, quat: dict, skel: SourceSkeleton, scale: float, threshold: float = 0.03):
    """Per frame and foot: is the source foot box's lowest corner within ``threshold`` of the ground?"""
    centre, half = (torch.as_tensor(a, dtype=torch.float64) for a in skel.foot_box)
    signs = torch.tensor([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=torch.float64)
    corners = centre + signs * half  # (8, 3) in the ankle frame
    out = []
    for foot in ("left_ankle", "right_ankle"):  # the box is centred on the foot's midline: same for both
        world = pos[foot][:, None] + rot.rotate(
            quat[foot][:, None].expand(-1, 8, 4), corners.expand(len(pos[foot]), 8, 3)
        )
        out.append(world[..., 1].amin(dim=-1) * scale < threshold)  # y is up in the source
    return torch.stack(out, dim=1)  # (T, 2): left, right


def retarget(path: Path, skel: SourceSkeleton | None = None, iterations: int = 400) -> Clip:
    """One DeepMimic clip as a 30 fps clip on our humanoid."""
    skel = skel or parse_urdf()
    times, tracks = read_clip(path)
    quat_keys = [k for k, w in ROW_LAYOUT if w == 4]
    lin_keys = [k for k, w in ROW_LAYOUT if w != 4]
    _, lin, quats = resample(times, FPS, {k: tracks[k] for k in lin_keys}, {k: tracks[k] for k in quat_keys})
    tracks = {**lin, **quats}
    src_pos, src_quat = source_fk(tracks, skel)
    # Our left leg alone, as the embedded clips were retargeted (and every result on them measured);
    # both legs, the right measure (skeleton.leg_length), moves them by 0.5% (docs/results.md).
    scale = sk.leg_length("L") / leg_length_source(skel)
    contacts = _source_contacts(src_pos, src_quat, skel, scale)
    pos, quat = _to_ours(src_pos, src_quat, scale)
    n = len(pos["root"])

    index = {name: i for i, name in enumerate(sk.BODY_NAMES)}
    pos_bodies = [index[b] for b in POSITION_TARGETS]
    pos_target = torch.stack([pos[s] for s, _ in POSITION_TARGETS.values()], dim=1)
    pos_weight = torch.tensor([w for _, w in POSITION_TARGETS.values()], dtype=torch.float64)
    ori_bodies = [index[b] for b in ORIENTATION_TARGETS]
    ori_target = torch.stack([quat[s] for s in ORIENTATION_TARGETS.values()], dim=1)
    feet = {"L": [index["L_Ankle"], index["L_Toe"]], "R": [index["R_Ankle"], index["R_Toe"]]}

    joint_q = _initial_pose(quat).clone().requires_grad_(True)
    root_pos = pos["root"].clone().requires_grad_(True)
    root_rot = torch.zeros(n, 3, dtype=torch.float64, requires_grad=True)  # correction of the source root rotation
    root_quat0 = quat["root"]
    optim = torch.optim.Adam([joint_q, root_pos, root_rot], lr=0.02)
    for it in range(iterations):
        if it == iterations // 2:
            for g in optim.param_groups:
                g["lr"] = 0.005
        optim.zero_grad()
        rq = rot.multiply(rot.from_axis_angle(root_rot), root_quat0)
        body_pos, body_quat = forward_kinematics(root_pos, rq, joint_q)
        loss_pos = ((body_pos[:, pos_bodies] - pos_target).pow(2).sum(-1) * pos_weight).mean()
        # 1 - <q, q*>^2 is 0 for equal rotations, smooth in both.
        loss_ori = (1.0 - (body_quat[:, ori_bodies] * ori_target).sum(-1).pow(2)).mean()
        loss_ground = body_pos.new_zeros(())
        for side, col in (("L", 0), ("R", 1)):
            low = lowest_point(body_pos, body_quat, feet[side])
            c = contacts[:, col]
            if c.any():
                loss_ground = loss_ground + (low[c] - 0.003).pow(2).mean()
        penetration = torch.relu(-lowest_point(body_pos, body_quat)).pow(2).mean()
        smooth = (joint_q[2:] - 2 * joint_q[1:-1] + joint_q[:-2]).pow(2).mean() + 10 * (
            root_pos[2:] - 2 * root_pos[1:-1] + root_pos[:-2]
        ).pow(2).mean()
        loss = loss_pos + 0.05 * loss_ori + 10.0 * loss_ground + 100.0 * penetration + 0.1 * smooth
        loss = loss + 1e-4 * joint_q.pow(2).mean()  # unobserved DoFs (thorax, wrists, toes) stay near rest
        loss.backward()
        optim.step()
    with torch.no_grad():
        rq = rot.multiply(rot.from_axis_angle(root_rot), root_quat0)
        clip = make_clip(
            path.stem.removeprefix("humanoid3d_"),
            str(path),
            root_pos.numpy(),
            rq.numpy(),
            joint_q.numpy(),
            fps=FPS,
            meta={"format": "deepmimic", "source_duration": float(times[-1]), "scale": scale},
        )
    clip.meta["source_contacts"] = contacts.numpy()
    return clip


# ---------------------------------------------------------------------------- cache
def _fingerprint(names: tuple[str, ...]) -> str:
    """The embedded library's cache key: the retargeting's (``fingerprint``) and the clips' files."""
    h = hashlib.sha256(fingerprint().encode())
    for name in names:
        h.update((DATA_DIR / f"humanoid3d_{name}.txt").read_bytes())
    return h.hexdigest()[:16]


def is_clip_file(path: Path) -> bool:
    """A ``.txt`` is taken for a DeepMimic clip when it holds a JSON object (a LICENSE.txt is not one)."""
    try:
        with open(path, "rb") as f:
            return f.read(64).lstrip().startswith(b"{")
    except OSError:
        return True  # let the reader name the problem


@functools.lru_cache(maxsize=1)
def fingerprint() -> str:
    """The retargeting's cache key: this code, the clip and FK modules, the URDF and RETARGET_VERSION."""
    urdf = (DATA_DIR / "humanoid.urdf").read_bytes()
    modules = [sys.modules[__name__], clip_module, fk, rot, sk]
    return code_fingerprint(modules, urdf + str(RETARGET_VERSION).encode())


def read_file(path: Path) -> Clip:
    """A DeepMimic clip file retargeted onto our humanoid, through the per-file cache."""

    def retargeted(p: Path) -> Clip:
        c = retarget(p)
        c.meta.pop("source_contacts", None)  # an array: the cache keeps JSON metadata only
        return c

    return cached_clip(path, "deepmimic", fingerprint(), retargeted, path.stem.removeprefix("humanoid3d_"))


def default_library_path(names: tuple[str, ...] = CLIP_NAMES) -> Path:
    return cache_dir() / f"deepmimic_{_fingerprint(names)}.npz"


def default_library(names: tuple[str, ...] = CLIP_NAMES, device: str = "cpu", progress: bool = True):
    """The embedded default dataset (retargeted DeepMimic clips), from the cache when present."""
    from farm_warp.motion.library import MotionLibrary

    unknown = [n for n in names if n not in CLIP_NAMES]
    if unknown:
        raise ValueError(f"unknown embedded clips {unknown}; available: {list(CLIP_NAMES)}")
    path = default_library_path(tuple(names))
    if path.exists():
        try:
            return MotionLibrary.load(path, device=device)
        except (MotionFileError, OSError, ValueError):
            pass  # a damaged cache is rebuilt below
    skel = parse_urdf()
    clips = []
    from farm_warp.utils.progress import progress_bar

    for name in progress_bar(
        names, desc="retargeting DeepMimic clips (cached after this run)", unit="clip", disable=not progress
    ):
        clip = retarget(DATA_DIR / f"humanoid3d_{name}.txt", skel)
        clip.meta.pop("source_contacts", None)
        clip.source = f"embedded:deepmimic/{name}"
        clips.append(clip)
    library = MotionLibrary.from_clips(clips, dataset="deepmimic")
    path.parent.mkdir(parents=True, exist_ok=True)
    library.save(path)
    return MotionLibrary.load(path, device=device)
