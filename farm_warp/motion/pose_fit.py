"""Fit our humanoid's root and 69 hinges to per-frame targets: batched Levenberg-Marquardt.

The residuals of one frame (joint positions, body orientations, a foot on the ground, no
foot below it, a pull towards prior hinge angles) depend on that frame's 75 unknowns only,
so every frame solves its own 75 x 75 normal equations, all frames at once. The Jacobians
are analytic: a hinge of body i with world axis a turns every point x of body i and of its
descendants at the rate a x (x - origin_i), and their orientations at the rate a.
Smoothness couples neighbouring frames; it enters as a pull of each frame towards the mean
of its neighbours at the previous iterate (a Jacobi step), which keeps the solve per frame.
Each frame keeps its own damping: a step that raises that frame's cost is undone and the
frame's damping grows.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from farm_warp import skeleton as sk
from farm_warp.motion import rotations as rot
from farm_warp.motion.fk import forward_kinematics

NUM_UNKNOWNS = 6 + sk.NUM_DOFS  # root translation, root rotation (world rotation vector), hinges
HINGE_BODY = np.repeat(np.arange(1, sk.NUM_BODIES), 3)  # (69,) the body each hinge turns


def _ancestry() -> np.ndarray:
    """a[i, j]: body i is body j or one of its ancestors."""
    a = np.zeros((sk.NUM_BODIES, sk.NUM_BODIES), dtype=bool)
    for j in range(sk.NUM_BODIES):
        i = j
        while i >= 0:
            a[i, j] = True
            i = sk.PARENTS[i]
    return a


ANCESTRY = _ancestry()
HINGE_MOVES = torch.as_tensor(ANCESTRY[HINGE_BODY])  # (69, 24): hinge k moves body j


@dataclass
class FitTargets:
    pos: torch.Tensor  # (T, 24, 3) targets of the body origins (rows of zero weight are ignored)
    pos_weight: torch.Tensor  # (24,) per m^2
    quat: torch.Tensor  # (T, 24, 4) target world rotations
    quat_weight: torch.Tensor  # (24,) per rad^2
    prior_q: torch.Tensor  # (T, 69) hinge angles the fit is pulled towards
    contacts: torch.Tensor  # (T, 2) bool: the left / right foot stands on the ground


@dataclass(frozen=True)
class FitWeights:
    prior: float = 0.002  # per rad^2 and hinge
    smooth: float = 0.02  # per rad^2 and hinge (and per m^2 of the root)
    ground: float = 20.0  # per m^2: a standing foot's lowest point at `clearance`
    penetration: float = 200.0  # per m^2 below the ground
    clearance: float = 0.005  # m
    iterations: int = 8
    chunk: int = 1024  # frames per batched solve (memory)


def hinge_axes(body_quat: torch.Tensor, joint_q: torch.Tensor) -> torch.Tensor:
    """World axes (T, 69, 3) of every hinge: R_local = Rx(a) Ry(b) Rz(c) below the parent."""
    t = joint_q.shape[0]
    parent = body_quat[:, list(sk.PARENTS[1:])]  # (T, 23, 4)
    angles = joint_q.reshape(t, sk.NUM_JOINTS, 3)
    qa = rot.multiply(parent, rot.axis_quat(0, angles[..., 0]))
    qab = rot.multiply(qa, rot.axis_quat(1, angles[..., 1]))
    eye = torch.eye(3, dtype=joint_q.dtype)
    axes = [rot.rotate(q, eye[k].expand(*q.shape[:-1], 3)) for k, q in enumerate((parent, qa, qab))]
    return torch.stack(axes, dim=2).reshape(t, sk.NUM_DOFS, 3)


def point_jacobian(
    points: torch.Tensor, bodies: torch.Tensor, root: torch.Tensor, body_pos: torch.Tensor, axes: torch.Tensor
) -> torch.Tensor:
    """d points / d unknowns (T, n, 3, 75) for points (T, n, 3) fixed on bodies (n,) or (T, n)."""
    t, n = points.shape[:2]
    jac = points.new_zeros(t, n, 3, NUM_UNKNOWNS)
    jac[..., :3] = torch.eye(3, dtype=points.dtype)
    rel = points - root[:, None]
    eye = torch.eye(3, dtype=points.dtype)
    for m in range(3):  # d/d(delta): delta x (x - root)
        jac[..., 3 + m] = torch.cross(eye[m].expand_as(rel), rel, dim=-1)
    pivots = body_pos[:, HINGE_BODY]  # (T, 69, 3)
    arm = points[:, :, None] - pivots[:, None]  # (T, n, 69, 3)
    d = torch.cross(axes[:, None].expand_as(arm), arm, dim=-1)
    moves = HINGE_MOVES[:, bodies].movedim(0, -1)  # (n, 69) or (T, n, 69)
    jac[..., 6:] = (d * moves[..., None]).transpose(-1, -2)
    return jac


def orientation_jacobian(bodies: torch.Tensor, axes: torch.Tensor) -> torch.Tensor:
    """d(world rotation vector) / d unknowns (T, n, 3, 75) of bodies (n,)."""
    t, n = axes.shape[0], len(bodies)
    jac = axes.new_zeros(t, n, 3, NUM_UNKNOWNS)
    jac[..., 3:6] = torch.eye(3, dtype=axes.dtype)
    moves = HINGE_MOVES[:, bodies].T  # (n, 69)
    jac[..., 6:] = (axes[:, None] * moves[None, ..., None]).transpose(-1, -2)
    return jac


def _surface(bodies: list[str]) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Body index, body-frame point and radius of each surface point of these bodies."""
    b, p, r = [], [], []
    for name in bodies:
        pts, rad = sk.body_surface_points(name)
        b += [sk.BODY_NAMES.index(name)] * len(pts)
        p.append(pts)
        r.append(rad)
    return torch.tensor(b), torch.as_tensor(np.concatenate(p)), torch.as_tensor(np.concatenate(r))


FEET = (("L_Ankle", "L_Toe"), ("R_Ankle", "R_Toe"))
FEET_SURFACE = [_surface(list(foot)) for foot in FEET]
# Nothing else may go below the ground either (a hand on the floor, a kneeling knee): one
# term per group, so that a hand and a knee on the floor in the same frame both count.
GROUPS = tuple(
    tuple(n for n in names if len(sk.body_surface_points(n)[0]))
    for names in (
        ("L_Elbow", "L_Wrist", "L_Hand"),
        ("R_Elbow", "R_Wrist", "R_Hand"),
        ("L_Hip", "L_Knee"),
        ("R_Hip", "R_Knee"),
        ("Pelvis", "Torso", "Spine", "Chest", "Neck", "Head", "L_Thorax", "R_Thorax", "L_Shoulder", "R_Shoulder"),
    )
)
GROUP_SURFACES = [_surface(list(g)) for g in GROUPS]


class _Frames:
    """FK of the current unknowns and every residual block, for a slice of frames."""

    def __init__(self, root_pos, root_quat, joint_q, targets: FitTargets, w: FitWeights, neighbours):
        self.body_pos, self.body_quat = forward_kinematics(root_pos, root_quat, joint_q)
        self.root, self.joint_q, self.targets, self.w = root_pos, joint_q, targets, w
        self.neighbours = neighbours  # (mean hinge angles, mean root position) of the neighbours

    def residuals(self, with_jacobian: bool):
        """[(r (T, k), J (T, k, 75) or None)] with the weights folded in."""
        tg, w = self.targets, self.w
        out = []
        axes = hinge_axes(self.body_quat, self.joint_q) if with_jacobian else None  # None: no Jacobians
        pb = torch.nonzero(tg.pos_weight > 0).flatten()
        if len(pb):
            sw = tg.pos_weight[pb].sqrt()[None, :, None]
            r = (sw * (self.body_pos[:, pb] - tg.pos[:, pb])).flatten(1)
            jac = None
            if axes is not None:
                jac = (
                    sw[..., None] * point_jacobian(self.body_pos[:, pb], pb, self.root, self.body_pos, axes)
                ).flatten(1, 2)
            out.append((r, jac))
        ob = torch.nonzero(tg.quat_weight > 0).flatten()
        if len(ob):
            sw = tg.quat_weight[ob].sqrt()[None, :, None]
            err = rot.to_axis_angle(rot.multiply(self.body_quat[:, ob], rot.conjugate(tg.quat[:, ob])))
            jac = (sw[..., None] * orientation_jacobian(ob, axes)).flatten(1, 2) if axes is not None else None
            out.append(((sw * err).flatten(1), jac))
        for side, surface in enumerate([*FEET_SURFACE, *GROUP_SURFACES]):
            low, point, body = self._lowest(surface)
            stand = tg.contacts[:, side].to(low.dtype) if side < 2 else torch.zeros_like(low)
            below = (low < 0).to(low.dtype)
            r = torch.stack([np.sqrt(w.ground) * stand * (low - w.clearance), np.sqrt(w.penetration) * below * low], 1)
            jac = None
            if axes is not None:
                jz = point_jacobian(point[:, None], body[:, None], self.root, self.body_pos, axes)[:, 0, 2]  # (T, 75)
                jac = torch.stack(
                    [np.sqrt(w.ground) * stand[:, None] * jz, np.sqrt(w.penetration) * below[:, None] * jz], 1
                )
            out.append((r, jac))
        return out

    def _lowest(self, surface):
        """Per frame: height of the lowest surface point (radius included), that point, its body."""
        bodies, pts, radii = surface
        world = self.body_pos[:, bodies] + rot.rotate(self.body_quat[:, bodies], pts.expand(len(self.root), -1, -1))
        low, k = (world[..., 2] - radii).min(dim=-1)
        return low, world[torch.arange(len(k)), k], bodies[k]

    def diagonal_terms(self):
        """Prior and smoothness: residuals on single unknowns, as (weight (75,), residual (T, 75))."""
        t = len(self.root)
        res = self.root.new_zeros(t, NUM_UNKNOWNS)
        weight = self.root.new_zeros(NUM_UNKNOWNS)
        q_mean, root_mean = self.neighbours
        res[:, 6:] = self.w.prior * (self.joint_q - self.targets.prior_q) + self.w.smooth * (self.joint_q - q_mean)
        res[:, :3] = self.w.smooth * (self.root - root_mean)
        weight[6:] = self.w.prior + self.w.smooth
        weight[:3] = self.w.smooth
        return weight, res

    def cost(self) -> torch.Tensor:
        """Per-frame cost (T,): half the squared residuals."""
        c = sum(0.5 * r.pow(2).sum(-1) for r, _ in self.residuals(with_jacobian=False))
        q_mean, root_mean = self.neighbours
        c = c + 0.5 * self.w.prior * (self.joint_q - self.targets.prior_q).pow(2).sum(-1)
        c = c + 0.5 * self.w.smooth * ((self.joint_q - q_mean).pow(2).sum(-1) + (self.root - root_mean).pow(2).sum(-1))
        return c


def _neighbour_means(x: torch.Tensor) -> torch.Tensor:
    """Mean of the previous and next frame (the one neighbour at the ends)."""
    if len(x) < 2:
        return x.clone()
    out = torch.empty_like(x)
    out[1:-1] = 0.5 * (x[:-2] + x[2:])
    out[0], out[-1] = x[1], x[-2]
    return out


def _slice(targets: FitTargets, s: slice) -> FitTargets:
    return FitTargets(
        targets.pos[s],
        targets.pos_weight,
        targets.quat[s],
        targets.quat_weight,
        targets.prior_q[s],
        targets.contacts[s],
    )


def _chunks(t: int, size: int) -> list[slice]:
    return [slice(a, a + size) for a in range(0, t, size)]


def fit_pose(
    root_pos: torch.Tensor,
    root_quat: torch.Tensor,
    joint_q: torch.Tensor,
    targets: FitTargets,
    weights: FitWeights = FitWeights(),
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, list[float]]:
    """Refined (root_pos, root_quat, joint_q) and the total cost before each iteration and at the end."""
    root_pos, root_quat, joint_q = root_pos.clone(), rot.normalize(root_quat.clone()), joint_q.clone()
    t = len(root_pos)
    damping = torch.full((t,), 1e-3, dtype=root_pos.dtype)
    history = []

    def frames(s: slice, root, quat, q, neighbours) -> _Frames:
        return _Frames(root[s], quat[s], q[s], _slice(targets, s), weights, (neighbours[0][s], neighbours[1][s]))

    for _ in range(weights.iterations):
        neighbours = (_neighbour_means(joint_q), _neighbour_means(root_pos))
        step = torch.zeros(t, NUM_UNKNOWNS, dtype=root_pos.dtype)
        cost = torch.zeros(t, dtype=root_pos.dtype)
        for s in _chunks(t, weights.chunk):
            now = frames(s, root_pos, root_quat, joint_q, neighbours)
            blocks = now.residuals(with_jacobian=True)
            h = sum(jac.transpose(1, 2) @ jac for _, jac in blocks)
            g = sum((jac.transpose(1, 2) @ r[..., None])[..., 0] for r, jac in blocks)
            dw, dr = now.diagonal_terms()
            g = g + dr
            diag = torch.diagonal(h, dim1=-2, dim2=-1)
            diag += dw + damping[s, None] * (1.0 + diag)  # Levenberg-Marquardt, scaled by the curvature
            chol, info = torch.linalg.cholesky_ex(h)
            solved = -torch.cholesky_solve(g[..., None], chol)[..., 0]
            step[s] = torch.where((info == 0)[:, None], solved, torch.zeros_like(solved))
            cost[s] = now.cost()
        history.append(float(cost.sum()))
        new_root = root_pos + step[:, :3]
        new_quat = rot.normalize(rot.multiply(rot.from_axis_angle(step[:, 3:6]), root_quat))
        new_q = joint_q + step[:, 6:]
        new_cost = torch.cat(
            [frames(s, new_root, new_quat, new_q, neighbours).cost() for s in _chunks(t, weights.chunk)]
        )
        better = new_cost <= cost  # per frame: keep a step that helps, else damp that frame harder
        root_pos = torch.where(better[:, None], new_root, root_pos)
        root_quat = torch.where(better[:, None], new_quat, root_quat)
        joint_q = torch.where(better[:, None], new_q, joint_q)
        damping = torch.where(better, (damping * 0.3).clamp_min(1e-6), damping * 10.0)
    neighbours = (_neighbour_means(joint_q), _neighbour_means(root_pos))
    history.append(
        float(sum(frames(s, root_pos, root_quat, joint_q, neighbours).cost().sum() for s in _chunks(t, weights.chunk)))
    )
    return root_pos, root_quat, joint_q, history
