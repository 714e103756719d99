"""BVH motions retargeted onto our humanoid: through a rig's skeleton map, an analytic pose, a short refinement.

The rig's :class:`~farm_warp.motion.bvh_rigs.SkeletonMap` (bvh_rigs.py) says which source joints
drive which of our 24 bodies, the source's up axis and units, and the rig's rest correction C per
body: the rotation from the source joint's frame to our body frame (R_ours = R_src C) when both
skeletons stand in our T-pose. Rigs rarely
agree on joint frames (the CC_Base rig's bones run along local y, Bandai's along local x), so
local angles cannot be copied; global rotations through C can.

Per file, all frames at once:

1. source FK (``bvh.py``) on our axes (z up) in metres, resampled to 30 fps;
2. scaled to our leg length, as the DeepMimic retargeter does; the upper body, whose proportions
   differ most between rigs, further by its own segment ratios (``upper_body_scales``);
3. analytic pose: every mapped body takes R_src C, then swings (minimal rotation) so that its
   bone points exactly at the source's child joint; the pelvis sits on the source hips;
4. a vertical shift puts our feet on the ground in the frames where the source feet are low
   and slow (the source's floor and foot geometry are not ours);
5. a few Levenberg-Marquardt steps (``pose_fit.py``) on the root and 69 hinges, every frame at
   once, fit the source joint positions, the analytic orientations (feet most), ground contact,
   no body below the ground, and smoothness; frames still below the ground lift locally.

The rest corrections of the shipped rigs were measured with :func:`calibrate_rest` on the
real CMU and Bandai sets (``python -m farm_warp.motion.bvh_retarget calibrate FILES``); a map
without them (``rest=None``) takes the rig's zero pose as its T-pose (Mixamo's convention), or,
where that zero pose is no T-pose (LAFAN1's bones along local x), calibrates on the clip itself.
"""

from __future__ import annotations

import functools
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from farm_warp import skeleton as sk
from farm_warp.motion import bvh, bvh_rigs, fk, pose_fit
from farm_warp.motion import clip as clip_module
from farm_warp.motion import rotations as rot
from farm_warp.motion.bvh import BvhMotion, forward_kinematics, read_bvh, rest_pose
from farm_warp.motion.bvh_rigs import RIGS, SkeletonMap, detect_rig, strip_namespace
from farm_warp.motion.clip import FPS, Clip, MotionFileError, continuous_hinge_angles, make_clip, resample
from farm_warp.motion.clip_cache import cached_clip, code_fingerprint
from farm_warp.motion.fk import forward_kinematics as our_fk
from farm_warp.motion.fk import lowest_point
from farm_warp.motion.pose_fit import FitTargets, FitWeights, fit_pose
from farm_warp.threads import one_torch_thread
from farm_warp.utils.cli import Parser

BODY = {name: i for i, name in enumerate(sk.BODY_NAMES)}
# Bodies whose bone swings onto the source bone: body -> the child joint it points at.
AIM = {
    f"{s}_{a}": f"{s}_{b}"
    for s in "LR"
    for a, b in (
        ("Hip", "Knee"),
        ("Knee", "Ankle"),
        ("Thorax", "Shoulder"),
        ("Shoulder", "Elbow"),
        ("Elbow", "Wrist"),
        ("Wrist", "Hand"),
    )
}
TRUNK = ("Pelvis", "Torso", "Spine", "Chest")


# ---------------------------------------------------------------------------- the source on our axes
@dataclass
class SourceMotion:
    """The source joints that drive our bodies, on our axes (z up) in metres, at 30 fps."""

    pos: np.ndarray  # (T, 24, 3); NaN where our body has no source joint
    quat: np.ndarray  # (T, 24, 4) global rotations of those joints' frames (identity where unmapped)
    mapped: np.ndarray  # (24,) bool
    landmarks: dict[str, np.ndarray]  # name -> (T, 3)
    rest_pos: np.ndarray  # (24, 3) the same joints in the rig's zero pose
    rest_quat: np.ndarray  # (24, 4)
    source_fps: float
    dropped_frames: int = 0  # leading source frames left out (leading_jumps)

    @property
    def num_frames(self) -> int:
        return int(self.pos.shape[0])

    def joint(self, body: str) -> np.ndarray:
        """(T, 3) positions of the source joint that drives our ``body``."""
        return self.pos[:, BODY[body]]


# The joint groups the retargeting error is reported by (tests, benchmarks/bench_bvh.py).
JOINT_GROUPS = {
    g: (f"L_{j}", f"R_{j}")
    for g, j in (
        ("hips", "Hip"),
        ("knees", "Knee"),
        ("ankles", "Ankle"),
        ("shoulders", "Shoulder"),
        ("elbows", "Elbow"),
        ("wrists", "Wrist"),
    )
}
MAX_HUMAN_SPEED = 12.0  # m/s; a root, or joints on average, faster than this between two source frames: a glitch
LEADING_GLITCH_FRAMES = 5  # how far into a file a glitch is cut away rather than refused


def leading_jumps(pos: np.ndarray, root: int, fps: float) -> int | None:
    """Source frames to drop at the start (``pos``: (T, J, 3) joint positions in m): up to the last
    of the first few frames from which the root, or the joints on average, move faster than a
    person can. CMU subject 7's trials begin with one frame 1.8 m away from the rest, which the
    plausibility check found; the common "cgspeed" conversions of CMU begin with a rest pose, arms
    out, from which the joints snap to the first captured pose. None: the jumps go on past those
    frames (not a glitch at the start: the file is refused)."""
    head = pos[: LEADING_GLITCH_FRAMES + 2]
    steps = np.linalg.norm(np.diff(head, axis=0), axis=-1) * fps  # (frames - 1, J)
    speed = np.maximum(steps[:, root], steps.mean(axis=1))
    fast = np.flatnonzero(speed > MAX_HUMAN_SPEED)
    if not len(fast):
        return 0
    cut = int(fast[-1]) + 1
    return cut if cut <= LEADING_GLITCH_FRAMES and cut < len(speed) else None


def axes_to_ours(up_axis: str) -> np.ndarray:
    """p_ours = M p_src: a y-up source turns +90 degrees about x (y -> z, z -> -y); right-handed both."""
    if up_axis == "y":
        return np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    if up_axis == "z":
        return np.eye(3)
    raise ValueError(f"up_axis must be 'y' or 'z', got {up_axis!r}")


def source_motion(motion: BvhMotion, smap: SkeletonMap, index: dict[str, int]) -> SourceMotion:
    m = axes_to_ours(smap.up_axis)
    pos, mat = forward_kinematics(motion)
    root = next(i for i, j in enumerate(motion.joints) if j.parent < 0)
    skip = leading_jumps(smap.unit_scale * pos, root, motion.fps)
    if skip is None:
        raise MotionFileError(
            motion.path,
            f"the root or the joints on average move faster than {MAX_HUMAN_SPEED:g} m/s between its first "
            f"{LEADING_GLITCH_FRAMES + 1} frames (a unit or capture glitch)",
        )
    pos, mat = pos[skip:], mat[skip:]
    rpos, rmat = rest_pose(motion)
    names = [strip_namespace(n) for n in motion.names]
    lm_index = {k: names.index(v[0]) for k, v in smap.landmarks.items() if v[0] in names}
    cols = [index.get(b, 0) for b in sk.BODY_NAMES]
    mapped = np.array([b in index for b in sk.BODY_NAMES])
    p = smap.unit_scale * pos[:, cols] @ m.T
    q = _quats(m @ mat[:, cols])
    lms = {k: smap.unit_scale * pos[:, i] @ m.T for k, i in lm_index.items()}
    if len(pos) > 1 and abs(motion.fps - FPS) > 1e-3:
        times = np.arange(len(pos)) * motion.frame_time
        _, lin, quats = resample(times, FPS, {"pos": p, **{f"lm:{k}": v for k, v in lms.items()}}, {"q": q})
        p, q = lin["pos"], quats["q"]
        lms = {k: lin[f"lm:{k}"] for k in lms}
    p[:, ~mapped] = np.nan
    q[:, ~mapped] = (0.0, 0.0, 0.0, 1.0)
    rest_q = _quats(m @ rmat[cols])
    rest_q[~mapped] = (0.0, 0.0, 0.0, 1.0)
    return SourceMotion(p, q, mapped, lms, smap.unit_scale * rpos[cols] @ m.T, rest_q, motion.fps, skip)


def _quats(m: np.ndarray) -> np.ndarray:
    return rot.from_matrix(torch.as_tensor(m)).numpy()


def leg_length(src: SourceMotion) -> float:
    """Thigh + shin, from the joint positions (some rigs animate bone lengths), mean of both legs."""
    out = []
    for s in "LR":
        hip, knee, ankle = (src.pos[:, BODY[f"{s}_{j}"]] for j in ("Hip", "Knee", "Ankle"))
        out.append(np.median(np.linalg.norm(knee - hip, axis=-1)) + np.median(np.linalg.norm(ankle - knee, axis=-1)))
    return float(np.mean(out))


# The upper body scales apart: rigs differ most in torso length relative to the legs (the CMU and
# Bandai actors' hips-to-shoulders is 10-15 cm shorter than ours at our leg length, their arms
# shorter too). So the trunk scales about the hips by the hips-to-shoulders ratio and each arm
# segment by its own length ratio, from the scaled shoulder down: raised arms stay straight and
# hanging hands at the thighs. Where a hand must reach the floor, the fit's ground terms keep it above.
LEGS = tuple(f"{s}_{j}" for s in "LR" for j in ("Hip", "Knee", "Ankle", "Toe"))
ARM_SEGMENTS = tuple(
    (f"{s}_{a}", f"{s}_{b}") for s in "LR" for a, b in (("Shoulder", "Elbow"), ("Elbow", "Wrist"), ("Wrist", "Hand"))
)
TRUNK_SCALED = tuple(
    b for b in sk.BODY_NAMES if b not in LEGS and b != "Pelvis" and b not in dict(ARM_SEGMENTS).values()
)


def rest_positions() -> np.ndarray:
    """Our body origins (24, 3) in the zero pose, the pelvis at the origin."""
    out = np.zeros((sk.NUM_BODIES, 3))
    for i, p in enumerate(sk.PARENTS):
        if p >= 0:
            out[i] = out[p] + sk.OFFSET_ARRAY[i]
    return out


def _hips(pos: np.ndarray) -> np.ndarray:
    return (pos[..., BODY["L_Hip"], :] + pos[..., BODY["R_Hip"], :]) / 2


def _length(pos: np.ndarray, a: str, b: str) -> np.ndarray:
    return np.linalg.norm(pos[..., BODY[b], :] - pos[..., BODY[a], :], axis=-1)


def _hips_to_shoulders(pos: np.ndarray) -> np.ndarray:
    shoulders = (pos[..., BODY["L_Shoulder"], :] + pos[..., BODY["R_Shoulder"], :]) / 2
    return np.linalg.norm(shoulders - _hips(pos), axis=-1)


def upper_body_scales(pos: np.ndarray) -> dict[str, float]:
    """Scale factors of the upper body, ours over the source's (medians over frames) for leg-scaled
    source joints ``pos`` (T, 24, 3): "trunk" (hips to shoulders), and per arm segment its child body."""
    ours = rest_positions()
    scales = {"trunk": float(_hips_to_shoulders(ours) / np.median(_hips_to_shoulders(pos)))}
    for a, b in ARM_SEGMENTS:
        if np.isfinite(pos[:, BODY[b]]).all():
            scales[b] = float(_length(ours, a, b) / np.median(_length(pos, a, b)))
    return scales


def scale_upper_body(pos: np.ndarray, scales: dict[str, float]) -> np.ndarray:
    """Leg-scaled source joints (T, 24, 3) with the upper body scaled by ``upper_body_scales``."""
    hips = _hips(pos)[:, None]
    out = pos.copy()
    trunk = [BODY[b] for b in TRUNK_SCALED]
    out[:, trunk] = hips + scales["trunk"] * (pos[:, trunk] - hips)
    for a, b in ARM_SEGMENTS:  # parents first: shoulder -> elbow -> wrist -> hand
        if b in scales:
            out[:, BODY[b]] = out[:, BODY[a]] + scales[b] * (pos[:, BODY[b]] - pos[:, BODY[a]])
    return out


# ---------------------------------------------------------------------------- contacts
CONTACT_HEIGHT = 0.03  # m above the joint's own lowest height in the clip (after scaling)
CONTACT_SPEED = 0.4  # m/s, horizontal


def source_contacts(pos: np.ndarray, fps: float = FPS) -> np.ndarray:
    """(T, 2) left/right: is the source foot low and slow? ``pos`` (T, 24, 3) on our axes and scale.

    A foot stands where its ankle or its toe joint is within CONTACT_HEIGHT of that joint's
    lowest height in the clip (both feet pooled: the floor is not known) and moves slower than
    CONTACT_SPEED horizontally."""
    out = np.zeros((len(pos), 2), dtype=bool)
    for joint in ("Ankle", "Toe"):
        cols = [BODY[f"L_{joint}"], BODY[f"R_{joint}"]]
        p = pos[:, cols]
        if np.isnan(p).any():
            continue
        floor = np.percentile(p[..., 2], 2)
        speed = np.linalg.norm(np.gradient(p[..., :2], axis=0), axis=-1) * fps if len(p) > 1 else np.zeros((1, 2))
        out |= (p[..., 2] < floor + CONTACT_HEIGHT) & (speed < CONTACT_SPEED)
    return out


# ---------------------------------------------------------------------------- rest corrections
def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def _mat(q: np.ndarray) -> np.ndarray:
    return rot.to_matrix(torch.as_tensor(q, dtype=torch.float64)).numpy()


def nearest_rotation(b: np.ndarray) -> np.ndarray:
    """The rotation matrix nearest to b (3, 3) (Wahba's problem, by SVD)."""
    u, _, vt = np.linalg.svd(b)
    d = np.sign(np.linalg.det(u @ vt)) or 1.0
    return u @ np.diag([1.0, 1.0, d]) @ vt


@dataclass
class _Pairs:
    """Accumulates sum w a v^T: body-frame vectors v (ours) against source-local vectors a."""

    b: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))
    weight: float = 0.0

    def add(self, r_src: np.ndarray, v: np.ndarray, u: np.ndarray, w: np.ndarray) -> None:
        """r_src (T, 3, 3) source joint frames, v (3,) our body-frame vector, u (T, 3) world vectors."""
        a = np.einsum("tji,tj->ti", r_src, _unit(u))  # R_src^T u
        ok = np.isfinite(a).all(-1) & (w > 0)
        self.b += np.einsum("t,ti,j->ij", w[ok], a[ok], _unit(v))
        self.weight += float(w[ok].sum())


X, Y, Z, UP = np.eye(3)[0], np.eye(3)[1], np.eye(3)[2], np.eye(3)[2]


def _rules(body: str, src: SourceMotion, contacts: np.ndarray) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """What the source's joint positions say of our ``body``'s frame: per rule, a vector v in our
    body frame, the world direction u (T, 3) it should point along, and a weight per frame."""
    get, t = src.joint, src.num_frames
    ones = np.ones(t)
    side, part = (body[0], body[2:]) if body[:2] in ("L_", "R_") else ("", body)
    if part in TRUNK:  # upright in upright frames, y across the hips (low) or shoulders (high)
        across = ("L_Hip", "R_Hip") if body in ("Pelvis", "Torso") else ("L_Shoulder", "R_Shoulder")
        trunk = _unit(get("Neck") - (get("L_Hip") + get("R_Hip")) / 2)
        upright = (trunk[:, 2] > np.cos(np.radians(20))).astype(float)
        return [(Y, get(across[0]) - get(across[1]), ones), (UP, np.broadcast_to(UP, (t, 3)), upright)]
    if part in ("Hip", "Knee", "Shoulder", "Elbow"):  # the bone, and the hinge of the bend
        joints = ("Hip", "Knee", "Ankle") if part in ("Hip", "Knee") else ("Shoulder", "Elbow", "Wrist")
        pa, pb, pc = (get(f"{side}_{j}") for j in joints)
        normal = np.cross(pb - pa, pc - pb)
        lengths = np.linalg.norm(pb - pa, axis=-1) * np.linalg.norm(pc - pb, axis=-1)
        bend = np.linalg.norm(normal, axis=-1) / np.maximum(lengths, 1e-12)  # sine of the bend
        w = np.clip((bend - np.sin(np.radians(10))) / np.sin(np.radians(20)), 0.0, 1.0)
        # Knees bend about y; elbows of a palms-down T-pose about z (-z on the left).
        hinge = Y if part in ("Hip", "Knee") else (-Z if side == "L" else Z)
        child = AIM[body]
        return [(np.asarray(sk.OFFSETS[child]), get(child) - get(body), ones), (hinge, normal, w)]
    if part in ("Ankle", "Toe") and src.mapped[BODY[f"{side}_Toe"]]:  # flat in standing frames
        heading = get(f"{side}_Toe") - get(f"{side}_Ankle")
        heading[:, 2] = 0.0
        w = contacts[:, 0 if side == "L" else 1].astype(float)
        if part == "Toe":  # the toes flat too: the toe joint as low as it gets
            toe = get(f"{side}_Toe")[:, 2]
            w = w * (toe < np.percentile(toe, 2) + 0.01)
        ours = np.array([*sk.OFFSETS[f"{side}_Toe"][:2], 0.0])  # our foot's heading, toe-out included
        return [(ours, heading, w), (UP, np.broadcast_to(UP, (t, 3)), w)]
    if part == "Wrist" and f"{side}_Index" in src.landmarks and src.mapped[BODY[f"{side}_Hand"]]:
        palm = src.landmarks[f"{side}_Index"] - src.landmarks[f"{side}_Pinky"]  # thumb side forward
        hand = f"{side}_Hand"
        return [(np.asarray(sk.OFFSETS[hand]), get(hand) - get(body), ones), (X, palm, ones)]
    return []


def calibrate_rest(clips: list[tuple[SourceMotion, np.ndarray]], min_weight: float = 10.0) -> np.ndarray:
    """Rest corrections C (24, 4) measured on clips (source motion, contacts) of one rig.

    Per body, C best maps our body-frame vectors onto the directions the source positions give
    them (``_rules``): trunk segments stand upright in upright frames, with y across the hips or
    shoulders; thigh and shin bend about y, upper arm and forearm about z; feet and toes lie flat
    in standing frames, heading from ankle to toe; the palm faces down between the index and
    pinky knuckles. Bodies without a rule, or with less than ``min_weight`` frames of it, rest
    neutral on their parent (the same frame as the parent, as in our T-pose)."""
    c = np.tile(np.array([0.0, 0.0, 0.0, 1.0]), (sk.NUM_BODIES, 1))
    solved: dict[int, np.ndarray] = {}
    for i, body in enumerate(sk.BODY_NAMES):
        if not clips[0][0].mapped[i]:
            continue
        pairs = _Pairs()
        for src, contacts in clips:
            r = _mat(src.quat[:, i])
            for v, u, w in _rules(body, src, contacts):
                pairs.add(r, v, u, w)
        if pairs.weight < min_weight and i > 0:
            pairs = _Pairs()
            parent = _nearest_solved(i, solved)
            for src, _ in clips:
                target = np.einsum("tij,jk->tik", _mat(src.quat[:, parent]), solved[parent])
                r = _mat(src.quat[:, i])
                for k in range(3):
                    pairs.add(r, np.eye(3)[k], target[..., k], np.ones(src.num_frames))
        solved[i] = nearest_rotation(pairs.b)
        c[i] = rot.from_matrix(torch.as_tensor(solved[i])).numpy()
    return c


def _nearest_solved(i: int, solved: dict[int, np.ndarray]) -> int:
    p = sk.PARENTS[i]
    while p not in solved:
        p = sk.PARENTS[p]
    return p


def rest_from_zero_pose(src: SourceMotion) -> np.ndarray | None:
    """C (24, 4) taking the rig's zero pose as our T-pose (Mixamo's convention), turned to the
    zero pose's heading; None when that pose is no T-pose (a bone more than 50 degrees off)."""
    p, q = src.rest_pos, src.rest_quat
    lateral = p[BODY["L_Hip"]] - p[BODY["R_Hip"]]
    yaw = np.arctan2(-lateral[0], lateral[1])  # our +y (left) turns onto the zero pose's left
    heading = rot.axis_quat(2, torch.tensor(yaw, dtype=torch.float64))
    trunk = _unit(p[BODY["Neck"]] - (p[BODY["L_Hip"]] + p[BODY["R_Hip"]]) / 2)
    if trunk[2] < np.cos(np.radians(50)):
        return None
    c = np.tile(np.array([0.0, 0.0, 0.0, 1.0]), (sk.NUM_BODIES, 1))
    for i, body in enumerate(sk.BODY_NAMES):
        if not src.mapped[i]:
            continue
        ours = heading
        child = AIM.get(body)
        if child is not None and src.mapped[BODY[child]]:
            d = rot.rotate(heading, torch.as_tensor(sk.OFFSETS[child], dtype=torch.float64))
            u = torch.as_tensor(p[BODY[child]] - p[i])
            if torch.dot(_t_unit(d), _t_unit(u)) < np.cos(np.radians(50)):
                return None
            ours = rot.multiply(rotation_between(d, u), heading)
        c[i] = rot.multiply(rot.conjugate(torch.as_tensor(q[i])), ours).numpy()
    return c


def rest_corrections(smap: SkeletonMap, src: SourceMotion, contacts: np.ndarray) -> tuple[np.ndarray, str]:
    """C (24, 4) for this clip and how it was obtained."""
    if smap.rest is not None:
        c = np.tile(np.array([0.0, 0.0, 0.0, 1.0]), (sk.NUM_BODIES, 1))
        for body, angles in smap.rest.items():
            c[BODY[body]] = rot.from_euler_xyz(torch.tensor(np.radians(angles), dtype=torch.float64)).numpy()
        return c, "map"
    zero = rest_from_zero_pose(src)
    if zero is not None:
        return zero, "zero pose"
    return calibrate_rest([(src, contacts)]), "calibrated on the clip"


# ---------------------------------------------------------------------------- analytic pose
def _t_unit(v: torch.Tensor) -> torch.Tensor:
    return v / v.norm(dim=-1, keepdim=True).clamp_min(1e-12)


def rotation_between(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """The smallest rotation taking direction a onto direction b (..., 3) -> (..., 4)."""
    a, b = _t_unit(a), _t_unit(b)
    w = 1.0 + (a * b).sum(-1, keepdim=True)
    axis = torch.cross(a, b, dim=-1)
    # Opposite directions: a half turn about any axis perpendicular to a.
    other = torch.where(
        a[..., :1].abs() < 0.9,
        torch.tensor([1.0, 0.0, 0.0], dtype=a.dtype),
        torch.tensor([0.0, 1.0, 0.0], dtype=a.dtype),
    )
    flip = torch.cross(a, other.expand_as(a), dim=-1)
    opposite = w < 1e-9
    q = torch.where(opposite, torch.cat([_t_unit(flip), torch.zeros_like(w)], -1), torch.cat([axis, w], -1))
    return rot.normalize(q)


def analytic_pose(src: SourceMotion, c: np.ndarray, pos: torch.Tensor) -> torch.Tensor:
    """World rotations (T, 24, 4) of our bodies; ``pos`` (T, 24, 3) the scaled source joints."""
    q = rot.multiply(torch.as_tensor(src.quat), torch.as_tensor(c).expand(src.num_frames, -1, -1))
    q = q.clone()
    mapped = src.mapped
    for body, child in AIM.items():
        i, j = BODY[body], BODY[child]
        if mapped[i] and mapped[j]:
            d = rot.rotate(q[:, i], torch.as_tensor(sk.OFFSETS[child], dtype=torch.float64).expand(len(q), 3))
            q[:, i] = rot.multiply(rotation_between(d, pos[:, j] - pos[:, i]), q[:, i])
    for i, body in enumerate(sk.BODY_NAMES):  # unmapped: halfway along the spine, else as the parent
        if mapped[i]:
            continue
        if body == "Spine" and mapped[BODY["Torso"]] and mapped[BODY["Chest"]]:
            q[:, i] = rot.slerp(q[:, BODY["Torso"]], q[:, BODY["Chest"]], torch.full((len(q), 1), 0.5))
        else:
            q[:, i] = q[:, sk.PARENTS[i]]
    return q


def hinges_from_world(q: torch.Tensor) -> np.ndarray:
    parents = list(sk.PARENTS[1:])
    local = rot.multiply(rot.conjugate(q[:, parents]), q[:, 1:])
    return continuous_hinge_angles(local)


def root_on_hips(q_pelvis: torch.Tensor, pos: torch.Tensor) -> torch.Tensor:
    """Root positions that put our hip joints best on the source's (least squares: the mean)."""
    out = []
    for s in "LR":
        off = torch.as_tensor(sk.OFFSETS[f"{s}_Hip"], dtype=torch.float64).expand(len(pos), 3)
        out.append(pos[:, BODY[f"{s}_Hip"]] - rot.rotate(q_pelvis, off))
    return (out[0] + out[1]) / 2


# ---------------------------------------------------------------------------- refinement
# Our body -> weight (per m^2) of its position term against the (scaled) source joint that drives
# it. The spine joints are left out: rigs place them differently along the back. The shoulders
# and clavicles weigh little: a rig's shoulder width is not ours after the trunk's scale.
POSITION_WEIGHTS = {
    **{
        f"{s}_{j}": w
        for s in "LR"
        for j, w in (
            ("Hip", 2.0),
            ("Knee", 1.0),
            ("Ankle", 2.0),
            ("Toe", 0.5),
            ("Thorax", 0.1),
            ("Shoulder", 0.2),
            ("Elbow", 0.5),
            ("Wrist", 1.0),
            ("Hand", 0.2),
        )
    },
    "Neck": 0.1,
    "Head": 0.5,
}
# Orientation terms (per rad^2) against the analytic pose: the feet most (the analytic foot lies
# flat where the source's does), the trunk so that it leans as the source's does.
ORIENTATION_WEIGHTS = {
    "L_Ankle": 0.05,
    "R_Ankle": 0.05,
    "L_Toe": 0.02,
    "R_Toe": 0.02,
    "Pelvis": 0.05,
    "Chest": 0.05,
    "Head": 0.01,
    "L_Wrist": 0.005,
    "R_Wrist": 0.005,
}
FIT = FitWeights()


def fit_targets(
    pos: torch.Tensor, mapped: np.ndarray, q_world: torch.Tensor, joint_q: torch.Tensor, contacts: np.ndarray
) -> FitTargets:
    pos_w = torch.zeros(sk.NUM_BODIES, dtype=torch.float64)
    for body, w in POSITION_WEIGHTS.items():
        if mapped[BODY[body]]:
            pos_w[BODY[body]] = w
    quat_w = torch.zeros(sk.NUM_BODIES, dtype=torch.float64)
    for body, w in ORIENTATION_WEIGHTS.items():
        quat_w[BODY[body]] = w
    return FitTargets(torch.nan_to_num(pos), pos_w, q_world, quat_w, joint_q, torch.as_tensor(contacts))


# ---------------------------------------------------------------------------- the importer
def retarget_motion(
    motion: BvhMotion, name: str | None = None, fit: FitWeights = FIT, rigs: tuple[SkeletonMap, ...] = RIGS
) -> Clip:
    """One parsed BVH motion as a 30 fps clip on our humanoid (see the module docstring)."""
    with one_torch_thread():
        return _retarget(motion, name, fit, rigs)


def _retarget(motion: BvhMotion, name: str | None, fit: FitWeights, rigs: tuple[SkeletonMap, ...]) -> Clip:
    smap, index = detect_rig(motion, rigs)
    src = source_motion(motion, smap, index)
    if src.num_frames < 2:
        raise MotionFileError(motion.path, f"a clip needs at least 2 frames at {FPS:g} fps, got {src.num_frames}")
    scale = sk.leg_length() / leg_length(src)
    if not np.isfinite(scale) or scale <= 0:
        raise MotionFileError(motion.path, "degenerate legs: the thigh or shin has zero length")
    scaled = src.pos * scale
    contacts = source_contacts(scaled)
    upper = upper_body_scales(scaled)
    pos = torch.as_tensor(scale_upper_body(scaled, upper))
    c, rest_how = rest_corrections(smap, src, contacts)
    q_world = analytic_pose(src, c, pos)
    joint_q = torch.as_tensor(hinges_from_world(q_world))
    root_pos = root_on_hips(q_world[:, 0], pos)
    # Feet on the ground where the source's stand: shift everything by one height.
    body_pos, body_quat = our_fk(root_pos, q_world[:, 0], joint_q)
    lows = [lowest_point(body_pos, body_quat, [BODY[f"{s}_Ankle"], BODY[f"{s}_Toe"]]) for s in "LR"]
    standing = torch.cat([lows[k][torch.as_tensor(contacts[:, k])] for k in range(2)])
    low = standing if len(standing) else torch.minimum(*lows)
    dz = 0.005 - float(low.median())
    shift = torch.tensor([0.0, 0.0, dz], dtype=torch.float64)
    targets = fit_targets(pos + shift, src.mapped, q_world, joint_q, contacts)
    root_pos, root_quat, joint_q, _ = fit_pose(root_pos + shift, q_world[:, 0], joint_q, targets, fit)
    # Frames the fit leaves below the ground (a hand on the floor, our arms being longer) lift
    # locally, not the whole clip: make_clip's lift of the lowest point would float every step.
    body_pos, body_quat = our_fk(root_pos, root_quat, joint_q)
    lift = local_lift(lowest_point(body_pos, body_quat).numpy(), fit.clearance)
    root_pos[:, 2] += torch.as_tensor(lift)
    meta = {
        "format": "bvh",
        "rig": smap.rig,
        "source_fps": float(src.source_fps),
        "scale": scale,
        "upper_body_scale": upper,
        "rest": rest_how,
        "local_lift_max": float(lift.max()),
        "dropped_leading_frames": src.dropped_frames,
    }
    name = name or Path(motion.path).stem
    clip = make_clip(name, motion.path, root_pos.numpy(), root_quat.numpy(), joint_q.numpy(), fps=FPS, meta=meta)
    # make_clip may lift the clip further (its lowest point just above the ground): one offset in all.
    grounded = float(clip.root_pos[0, 2] - root_pos[0, 2])
    clip.meta["offset"] = [0.0, 0.0, dz + grounded]  # ours ~ the scaled source (scale_upper_body) + offset
    return clip


def local_lift(low: np.ndarray, clearance: float, ramp_s: float = 0.25) -> np.ndarray:
    """Per-frame lift (T,) that raises every frame's lowest point ``low`` to ``clearance``, ramped in
    and out over ``ramp_s``: the largest need within the ramp, smoothed by a triangle as wide
    (so never less than a frame's own need)."""
    need = np.maximum(clearance - low, 0.0)
    if not need.any():
        return need
    w = max(1, round(ramp_s * FPS))
    padded = np.pad(need, w)
    peak = np.lib.stride_tricks.sliding_window_view(padded, 2 * w + 1).max(-1)
    kernel = np.concatenate([np.arange(1, w + 2), np.arange(w, 0, -1)]).astype(float)
    return np.convolve(np.pad(peak, w, mode="edge"), kernel / kernel.sum(), mode="valid")


def retarget(path: str | Path, fit: FitWeights = FIT) -> Clip:
    """One BVH file as a 30 fps clip on our humanoid (name: the file stem)."""
    return retarget_motion(read_bvh(path), fit=fit)


# ---------------------------------------------------------------------------- calibration CLI
@functools.lru_cache(maxsize=1)
def fingerprint() -> str:
    """The retargeting's cache key: the source of every module a BVH clip passes through."""
    return code_fingerprint([bvh, bvh_rigs, sys.modules[__name__], pose_fit, clip_module, fk, rot, sk])


def read_file(path: Path) -> Clip:
    """A BVH file retargeted onto our humanoid, through the per-file cache."""
    return cached_clip(path, "bvh", fingerprint(), retarget, path.stem)


def main(argv: list[str] | None = None) -> int:
    parser = Parser(prog="python -m farm_warp.motion.bvh_retarget")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("calibrate", help="measure a rig's rest corrections (SkeletonMap.rest) on BVH files")
    p.add_argument("files", nargs="+")
    args = parser.parse_args(argv)
    clips, rig = [], None
    for f in args.files:
        try:
            motion = read_bvh(f)
            smap, index = detect_rig(motion)
        except MotionFileError as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
        if rig not in (None, smap.rig):
            print(f"error: {f} is a {smap.rig} file, the others {rig}", file=sys.stderr)
            return 2
        rig = smap.rig
        src = source_motion(motion, smap, index)
        scale = sk.leg_length() / leg_length(src)
        clips.append((src, source_contacts(src.pos * scale)))
    c = calibrate_rest(clips)
    angles = np.degrees(rot.to_euler_xyz(torch.as_tensor(c)).numpy())
    print(f"# {rig}: rest corrections measured on {len(clips)} files")
    print("rest={")
    for i, body in enumerate(sk.BODY_NAMES):
        if clips[0][0].mapped[i]:
            a, b, g = (round(float(v), 1) + 0.0 for v in angles[i])
            print(f'    "{body}": ({a}, {b}, {g}),')
    print("}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
