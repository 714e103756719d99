"""Quaternion and rotation helpers in torch (x, y, z, w order, as Warp and Newton).

Used off the hot path: importers, retargeting, forward kinematics, test references.
Every function broadcasts over leading dimensions and works in float32 or float64.
"""

from __future__ import annotations

import torch


def normalize(q: torch.Tensor) -> torch.Tensor:
    return q / q.norm(dim=-1, keepdim=True).clamp_min(1e-12)


def conjugate(q: torch.Tensor) -> torch.Tensor:
    return torch.cat([-q[..., :3], q[..., 3:]], dim=-1)


def multiply(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    ax, ay, az, aw = a.unbind(-1)
    bx, by, bz, bw = b.unbind(-1)
    return torch.stack(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ],
        dim=-1,
    )


def rotate(q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """Rotate vectors v (..., 3) by unit quaternions q (..., 4)."""
    u, w = q[..., :3], q[..., 3:]
    t = 2.0 * torch.cross(u, v, dim=-1)
    return v + w * t + torch.cross(u, t, dim=-1)


def from_axis_angle(aa: torch.Tensor) -> torch.Tensor:
    """Axis-angle vectors (..., 3) to quaternions; exact near zero."""
    angle = aa.norm(dim=-1, keepdim=True)
    half = 0.5 * angle
    # sin(x/2)/x with its series near 0 so that tiny rotations stay accurate.
    small = angle < 1e-6
    k = torch.where(small, 0.5 - angle**2 / 48.0, torch.sin(half) / torch.where(small, torch.ones_like(angle), angle))
    return torch.cat([aa * k, torch.cos(half)], dim=-1)


def to_axis_angle(q: torch.Tensor) -> torch.Tensor:
    q = normalize(q)
    q = torch.where(q[..., 3:] < 0, -q, q)  # shortest rotation
    s = q[..., :3].norm(dim=-1, keepdim=True)
    angle = 2.0 * torch.atan2(s, q[..., 3:])
    k = torch.where(s < 1e-8, 2.0 / q[..., 3:].clamp_min(1e-12), angle / s.clamp_min(1e-12))
    return q[..., :3] * k


def angle_between(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Rotation angle (rad, in [0, pi]) of a^-1 b."""
    d = multiply(conjugate(a), b)
    return 2.0 * torch.atan2(d[..., :3].norm(dim=-1), d[..., 3].abs())


def axis_quat(axis: int, angle: torch.Tensor) -> torch.Tensor:
    """Rotation by ``angle`` about the x (0), y (1) or z (2) axis."""
    half = 0.5 * angle
    zero = torch.zeros_like(angle)
    parts = [zero, zero, zero, torch.cos(half)]
    parts[axis] = torch.sin(half)
    return torch.stack(parts, dim=-1)


def from_euler_xyz(angles: torch.Tensor) -> torch.Tensor:
    """Three consecutive hinges x, y, z (the first nearest the parent): R = Rx(a) Ry(b) Rz(c)."""
    return multiply(multiply(axis_quat(0, angles[..., 0]), axis_quat(1, angles[..., 1])), axis_quat(2, angles[..., 2]))


def to_matrix(q: torch.Tensor) -> torch.Tensor:
    x, y, z, w = normalize(q).unbind(-1)
    return torch.stack(
        [
            1 - 2 * (y * y + z * z),
            2 * (x * y - z * w),
            2 * (x * z + y * w),
            2 * (x * y + z * w),
            1 - 2 * (x * x + z * z),
            2 * (y * z - x * w),
            2 * (x * z - y * w),
            2 * (y * z + x * w),
            1 - 2 * (x * x + y * y),
        ],
        dim=-1,
    ).reshape(*q.shape[:-1], 3, 3)


def from_matrix(m: torch.Tensor) -> torch.Tensor:
    """Rotation matrices (..., 3, 3) to unit quaternions (Shepperd's method, branch by largest term)."""
    m00, m11, m22 = m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]
    trace = m00 + m11 + m22
    cands = torch.stack(
        [
            torch.stack(
                [m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1], 1 + trace], -1
            ),
            torch.stack(
                [
                    1 + m00 - m11 - m22,
                    m[..., 0, 1] + m[..., 1, 0],
                    m[..., 0, 2] + m[..., 2, 0],
                    m[..., 2, 1] - m[..., 1, 2],
                ],
                -1,
            ),
            torch.stack(
                [
                    m[..., 0, 1] + m[..., 1, 0],
                    1 - m00 + m11 - m22,
                    m[..., 1, 2] + m[..., 2, 1],
                    m[..., 0, 2] - m[..., 2, 0],
                ],
                -1,
            ),
            torch.stack(
                [
                    m[..., 0, 2] + m[..., 2, 0],
                    m[..., 1, 2] + m[..., 2, 1],
                    1 - m00 - m11 + m22,
                    m[..., 1, 0] - m[..., 0, 1],
                ],
                -1,
            ),
        ],
        dim=-2,
    )
    best = torch.stack([trace, m00, m11, m22], dim=-1).argmax(dim=-1)
    q = torch.gather(cands, -2, best[..., None, None].expand(*best.shape, 1, 4)).squeeze(-2)
    return normalize(q)


def to_euler_xyz(q: torch.Tensor) -> torch.Tensor:
    """Inverse of :func:`from_euler_xyz`: angles (a, b, c) with b in [-pi/2, pi/2]."""
    m = to_matrix(q)
    a = torch.atan2(-m[..., 1, 2], m[..., 2, 2])
    b = torch.atan2(m[..., 0, 2], torch.sqrt(m[..., 1, 2] ** 2 + m[..., 2, 2] ** 2))
    c = torch.atan2(-m[..., 0, 1], m[..., 0, 0])
    return torch.stack([a, b, c], dim=-1)


def slerp(a: torch.Tensor, b: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
    """Shortest-path spherical interpolation; t broadcasts against (..., 1)."""
    t = torch.as_tensor(t, dtype=a.dtype, device=a.device)
    if t.dim() < a.dim():
        t = t[..., None]
    dot = (a * b).sum(-1, keepdim=True)
    b = torch.where(dot < 0, -b, b)
    dot = dot.abs().clamp(max=1.0)
    theta = torch.acos(dot)
    sin_theta = torch.sin(theta)
    near = sin_theta < 1e-6
    safe = torch.where(near, torch.ones_like(sin_theta), sin_theta)
    wa = torch.where(near, 1.0 - t, torch.sin((1.0 - t) * theta) / safe)
    wb = torch.where(near, t, torch.sin(t * theta) / safe)
    return normalize(wa * a + wb * b)


def angular_velocity(q0: torch.Tensor, q1: torch.Tensor, dt: float) -> torch.Tensor:
    """World-frame angular velocity that turns q0 into q1 in dt."""
    return to_axis_angle(multiply(q1, conjugate(q0))) / dt
