"""The SMPL-shaped humanoid as a table of facts: the one place that knows body orders.

Everything else (the MJCF generator, forward kinematics, the AMASS importer, the
kernels) reads its layout from here. Frames: Z up, x forward, y left, metres. In
the zero pose every body frame is aligned with the world (SMPL's T-pose).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Depth-first order: the order of bodies in the MJCF, in Newton and in every tensor.
BODY_NAMES: tuple[str, ...] = (
    "Pelvis",
    "L_Hip", "L_Knee", "L_Ankle", "L_Toe",
    "R_Hip", "R_Knee", "R_Ankle", "R_Toe",
    "Torso", "Spine", "Chest", "Neck", "Head",
    "L_Thorax", "L_Shoulder", "L_Elbow", "L_Wrist", "L_Hand",
    "R_Thorax", "R_Shoulder", "R_Elbow", "R_Wrist", "R_Hand",
)  # fmt: skip

# SMPL's own joint order and parents (indices into SMPL_NAMES), as in SMPL/AMASS files.
SMPL_NAMES: tuple[str, ...] = (
    "Pelvis", "L_Hip", "R_Hip", "Torso", "L_Knee", "R_Knee", "Spine", "L_Ankle", "R_Ankle",
    "Chest", "L_Toe", "R_Toe", "Neck", "L_Thorax", "R_Thorax", "Head", "L_Shoulder",
    "R_Shoulder", "L_Elbow", "R_Elbow", "L_Wrist", "R_Wrist", "L_Hand", "R_Hand",
)  # fmt: skip
SMPL_PARENTS: tuple[int, ...] = (
    -1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 20, 21
)  # fmt: skip

# Offset of each body's origin (its joint) from its parent's origin, in the zero pose.
OFFSETS: dict[str, tuple[float, float, float]] = {
    "Pelvis": (0.0, 0.0, 0.0),
    "L_Hip": (-0.0068, 0.0695, -0.0914),
    "L_Knee": (-0.0045, 0.0343, -0.3752),
    "L_Ankle": (-0.0437, -0.0136, -0.3980),
    "L_Toe": (0.1193, 0.0264, -0.0558),
    "R_Hip": (-0.0043, -0.0677, -0.0905),
    "R_Knee": (-0.0089, -0.0383, -0.3826),
    "R_Ankle": (-0.0423, 0.0158, -0.3984),
    "R_Toe": (0.1233, -0.0254, -0.0481),
    "Torso": (-0.0267, -0.0025, 0.1090),
    "Spine": (0.0011, 0.0055, 0.1352),
    "Chest": (0.0254, 0.0015, 0.0529),
    "Neck": (-0.0429, -0.0028, 0.2139),
    "Head": (0.0513, 0.0052, 0.0650),
    "L_Thorax": (-0.0341, 0.0788, 0.1217),
    "L_Shoulder": (-0.0089, 0.0910, 0.0305),
    "L_Elbow": (-0.0275, 0.2596, -0.0128),
    "L_Wrist": (-0.0012, 0.2492, 0.0090),
    "L_Hand": (-0.0149, 0.0840, -0.0082),
    "R_Thorax": (-0.0386, -0.0818, 0.1188),
    "R_Shoulder": (-0.0091, -0.0960, 0.0326),
    "R_Elbow": (-0.0214, -0.2537, -0.0133),
    "R_Wrist": (-0.0056, -0.2553, 0.0078),
    "R_Hand": (-0.0103, -0.0846, -0.0061),
}

NUM_BODIES = len(BODY_NAMES)  # 24
NUM_JOINTS = NUM_BODIES - 1  # 23 non-root bodies, each with an x, y, z hinge
NUM_DOFS = 3 * NUM_JOINTS  # 69
HINGE_AXES = ("x", "y", "z")  # order of the three hinges on every body: R = Rx(a) Ry(b) Rz(c)


def _parent_indices() -> tuple[int, ...]:
    smpl_index = {name: i for i, name in enumerate(SMPL_NAMES)}
    ours = {name: i for i, name in enumerate(BODY_NAMES)}
    parents = []
    for name in BODY_NAMES:
        p = SMPL_PARENTS[smpl_index[name]]
        parents.append(-1 if p < 0 else ours[SMPL_NAMES[p]])
    return tuple(parents)


PARENTS: tuple[int, ...] = _parent_indices()
# SMPL_TO_OURS[i] = our index of SMPL joint i; OURS_TO_SMPL[j] = SMPL index of our body j.
SMPL_TO_OURS: tuple[int, ...] = tuple(BODY_NAMES.index(n) for n in SMPL_NAMES)
OURS_TO_SMPL: tuple[int, ...] = tuple(SMPL_NAMES.index(n) for n in BODY_NAMES)
OFFSET_ARRAY = np.array([OFFSETS[n] for n in BODY_NAMES], dtype=np.float64)  # (24, 3)


def leg_length(sides: str = "LR") -> float:
    """Thigh + shin of our humanoid, the mean over ``sides`` ("LR": both legs): the length a
    retargeter scales a source's legs to. Both legs is the right measure: the SMPL shape's right
    thigh is 8 mm longer than its left, and a scale from one side carries that 0.5% into every
    clip (docs/results.md, "Leg length")."""
    legs = [np.linalg.norm(OFFSETS[f"{s}_Knee"]) + np.linalg.norm(OFFSETS[f"{s}_Ankle"]) for s in sides]
    return float(np.mean(legs))


# ---------------------------------------------------------------------------- geometry
DENSITY = 1000.0
DENSITY_THIGH_TORSO = 2040.8
DENSITY_SHIN = 1234.6

# Capsules run along the segment from a body's origin to its child's origin, covering
# its middle so neighbouring capsules do not overlap at the joints.
CAPSULE_SPAN = (0.2, 0.8)
CAPSULE_CHILD: dict[str, str] = {
    "L_Hip": "L_Knee", "R_Hip": "R_Knee", "L_Knee": "L_Ankle", "R_Knee": "R_Ankle",
    "Torso": "Spine", "Spine": "Chest", "Chest": "Neck", "Neck": "Head",
    "L_Thorax": "L_Shoulder", "R_Thorax": "R_Shoulder",
    "L_Shoulder": "L_Elbow", "R_Shoulder": "R_Elbow",
    "L_Elbow": "L_Wrist", "R_Elbow": "R_Wrist",
    "L_Wrist": "L_Hand", "R_Wrist": "R_Hand",
}  # fmt: skip
CAPSULE_RADIUS: dict[str, float] = {
    "L_Hip": 0.0615, "R_Hip": 0.0606, "L_Knee": 0.0541, "R_Knee": 0.0541,
    "Torso": 0.0769, "Spine": 0.0755, "Chest": 0.1002, "Neck": 0.0436,
    "L_Thorax": 0.0521, "R_Thorax": 0.0511, "L_Shoulder": 0.0517, "R_Shoulder": 0.0531,
    "L_Elbow": 0.0405, "R_Elbow": 0.0408, "L_Wrist": 0.0318, "R_Wrist": 0.0326,
}  # fmt: skip

# Feet soles sit this far below the toe joints in the zero pose (both feet share one sole height).
SOLE_BELOW_TOE = 0.025
FOOT_HALF_WIDTH = 0.045


def _feet_boxes() -> dict[str, tuple[tuple[float, float, float], tuple[float, float, float]]]:
    boxes = {}
    for side in ("L", "R"):
        toe = OFFSETS[f"{side}_Toe"]
        sole = toe[2] - SOLE_BELOW_TOE  # relative to the ankle
        # Foot: heel 6 cm behind the ankle to the toe joint, 7 cm tall from the sole.
        x0, x1, z0, z1 = -0.06, toe[0], sole, sole + 0.07
        boxes[f"{side}_Ankle"] = (
            ((x0 + x1) / 2, toe[1] / 2, (z0 + z1) / 2),
            ((x1 - x0) / 2, FOOT_HALF_WIDTH, (z1 - z0) / 2),
        )
        # Toes: from just ahead of the toe joint, 4 cm tall from the sole.
        tz0 = -SOLE_BELOW_TOE
        boxes[f"{side}_Toe"] = ((0.0325, 0.0, tz0 + 0.02), (0.0275, FOOT_HALF_WIDTH, 0.02))
    return boxes


# Boxes: body -> (centre in body frame, half extents).
BOXES: dict[str, tuple[tuple[float, float, float], tuple[float, float, float]]] = {
    "Pelvis": ((0.0, 0.0, 0.0), (0.09, 0.11, 0.075)),
    "Head": ((0.01, 0.0, 0.08), (0.08, 0.07, 0.1)),
    "L_Hand": ((0.0, 0.04, 0.0), (0.04, 0.05, 0.02)),
    "R_Hand": ((0.0, -0.04, 0.0), (0.04, 0.05, 0.02)),
    **_feet_boxes(),
}


# Non-adjacent pairs whose shapes overlap in the zero pose (the wide chest capsule);
# excluded like parent/child pairs so the rest pose carries no self-contact.
EXTRA_CONTACT_EXCLUDES: tuple[tuple[str, str], ...] = (("Torso", "Chest"), ("Chest", "Head"))


def contact_excludes() -> list[tuple[str, str]]:
    pairs = [(BODY_NAMES[p], BODY_NAMES[i]) for i, p in enumerate(PARENTS) if p >= 0]
    return pairs + list(EXTRA_CONTACT_EXCLUDES)


def density(body: str) -> float:
    if body in ("L_Hip", "R_Hip", "Torso"):
        return DENSITY_THIGH_TORSO
    if body in ("L_Knee", "R_Knee"):
        return DENSITY_SHIN
    return DENSITY


# ---------------------------------------------------------------------------- joints
ARMATURE = 0.02
EFFORT_LIMIT = 500.0  # N m
JOINT_RANGE_DEG: dict[str, float] = {"L_Shoulder": 720.0, "R_Shoulder": 720.0, "L_Elbow": 720.0, "R_Elbow": 720.0}
DEFAULT_RANGE_DEG = 180.0


@dataclass(frozen=True)
class Gains:
    stiffness: float  # N m / rad
    damping: float  # N m s / rad


def _gains(body: str) -> Gains:
    part = body[2:] if body[:2] in ("L_", "R_") else body
    if part in ("Hip", "Knee", "Ankle"):
        return Gains(800.0, 80.0)
    if part == "Toe":
        return Gains(500.0, 50.0)
    if part in ("Torso", "Spine", "Chest"):
        return Gains(1000.0, 100.0)
    if part in ("Neck", "Head", "Thorax", "Shoulder", "Elbow"):
        return Gains(500.0, 50.0)
    if part in ("Wrist", "Hand"):
        return Gains(300.0, 30.0)
    raise KeyError(body)


GAINS: dict[str, Gains] = {name: _gains(name) for name in BODY_NAMES[1:]}


def joint_names() -> list[str]:
    """The 69 hinge names, in DoF order: body by body, x, y, z."""
    return [f"{body}_{axis}" for body in BODY_NAMES[1:] for axis in HINGE_AXES]


def dof_arrays() -> dict[str, np.ndarray]:
    """Per-DoF stiffness, damping, effort limit and range (radians), each of shape (69,)."""
    kp, kd, lo, hi = [], [], [], []
    for body in BODY_NAMES[1:]:
        r = np.deg2rad(JOINT_RANGE_DEG.get(body, DEFAULT_RANGE_DEG))
        for _ in HINGE_AXES:
            kp.append(GAINS[body].stiffness)
            kd.append(GAINS[body].damping)
            lo.append(-r)
            hi.append(r)
    n = len(kp)
    return {
        "stiffness": np.array(kp),
        "damping": np.array(kd),
        "effort_limit": np.full(n, EFFORT_LIMIT),
        "lower": np.array(lo),
        "upper": np.array(hi),
    }


def capsule_fromto(body: str) -> tuple[np.ndarray, np.ndarray]:
    d = np.array(OFFSETS[CAPSULE_CHILD[body]])
    return CAPSULE_SPAN[0] * d, CAPSULE_SPAN[1] * d


def body_surface_points(body: str) -> tuple[np.ndarray, np.ndarray]:
    """Points and radii whose union bounds the body's shapes (box corners with radius 0,
    capsule end centres with the capsule radius); used to find a pose's lowest point."""
    pts, radii = [], []
    if body in BOXES:
        c, h = (np.array(v) for v in BOXES[body])
        for sx in (-1, 1):
            for sy in (-1, 1):
                for sz in (-1, 1):
                    pts.append(c + h * np.array([sx, sy, sz]))
                    radii.append(0.0)
    if body in CAPSULE_CHILD:
        a, b = capsule_fromto(body)
        pts += [a, b]
        radii += [CAPSULE_RADIUS[body]] * 2
    return np.array(pts).reshape(-1, 3), np.array(radii)


def zero_pose_lowest_point() -> float:
    """Lowest z of the zero pose with the root at the origin (negative: soles below the pelvis).
    Every rotation is the identity there, so each body sits at the sum of the offsets down its chain."""
    pos = np.zeros((NUM_BODIES, 3))
    for b in range(1, NUM_BODIES):  # parents come before their children
        pos[b] = pos[PARENTS[b]] + OFFSET_ARRAY[b]
    low = np.inf
    for b, name in enumerate(BODY_NAMES):
        points, radii = body_surface_points(name)
        if len(points):
            low = min(low, float((pos[b, 2] + points[:, 2] - radii).min()))
    return low
