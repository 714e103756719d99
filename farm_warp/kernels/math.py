"""Small Warp functions shared by the kernels (quaternions x, y, z, w, as Warp's wp.quat)."""

from __future__ import annotations

import warp as wp


@wp.func
def slerp_short(q0: wp.quat, q1: wp.quat, t: float):
    """Spherical interpolation along the shorter arc (q and -q are the same rotation)."""
    if t <= 0.0:
        return q0
    if t >= 1.0:
        return q1
    d = wp.dot(q0, q1)
    if d < 0.0:
        q1 = -q1
        d = -d
    if d > 0.9995:  # nearly equal: normalised lerp avoids dividing by sin(~0)
        return wp.normalize(q0 * (1.0 - t) + q1 * t)
    theta = wp.acos(wp.min(d, 1.0))
    s = wp.sin(theta)
    return q0 * (wp.sin((1.0 - t) * theta) / s) + q1 * (wp.sin(t * theta) / s)


@wp.func
def heading_quat(q: wp.quat):
    """Rotation about z by the yaw of the body's forward (x) axis."""
    fwd = wp.quat_rotate(q, wp.vec3(1.0, 0.0, 0.0))
    yaw = wp.atan2(fwd[1], fwd[0])
    return wp.quat_from_axis_angle(wp.vec3(0.0, 0.0, 1.0), yaw)


@wp.func
def quat_angle(q: wp.quat):
    """Rotation angle of a unit quaternion, in [0, pi]."""
    v = wp.vec3(q[0], q[1], q[2])
    return 2.0 * wp.atan2(wp.length(v), wp.abs(q[3]))


@wp.func
def tan_norm_tangent(q: wp.quat):
    return wp.quat_rotate(q, wp.vec3(1.0, 0.0, 0.0))


@wp.func
def tan_norm_normal(q: wp.quat):
    return wp.quat_rotate(q, wp.vec3(0.0, 0.0, 1.0))
