"""Kernels that move whole-world state in and out of Newton's flat arrays."""

from __future__ import annotations

import warp as wp


@wp.kernel
def body_origin_velocity(
    body_q: wp.array[wp.transform],
    body_qd: wp.array[wp.spatial_vector],
    body_com: wp.array[wp.vec3],
    lin_vel: wp.array[wp.vec3],
):
    """Newton reports the velocity of each body's centre of mass; we track body origins."""
    b = wp.tid()
    rot = wp.transform_get_rotation(body_q[b])
    v_com = wp.spatial_top(body_qd[b])
    w = wp.spatial_bottom(body_qd[b])
    lin_vel[b] = v_com - wp.cross(w, wp.quat_rotate(rot, body_com[b]))


@wp.func
def write_world(
    w: int,
    root_pos: wp.vec3,
    root_quat: wp.quat,
    root_lin_vel: wp.vec3,
    root_ang_vel: wp.vec3,
    root_com: wp.vec3,
    coords_per_world: int,
    dofs_per_world: int,
    joint_q: wp.array[float],
    joint_qd: wp.array[float],
):
    """World w's root pose and velocity (the origin's, world frame) into Newton's joint arrays;
    the caller writes the hinges (joint_q[c + 7 + j], joint_qd[d + 6 + j])."""
    c = w * coords_per_world
    d = w * dofs_per_world
    q = wp.normalize(root_quat)
    for i in range(3):
        joint_q[c + i] = root_pos[i]
    joint_q[c + 3] = q[0]
    joint_q[c + 4] = q[1]
    joint_q[c + 5] = q[2]
    joint_q[c + 6] = q[3]
    # The free joint's linear velocity is that of the root's centre of mass.
    v_com = root_lin_vel + wp.cross(root_ang_vel, wp.quat_rotate(q, root_com))
    for i in range(3):
        joint_qd[d + i] = v_com[i]
        joint_qd[d + 3 + i] = root_ang_vel[i]


@wp.kernel
def write_world_state(
    mask: wp.array[bool],
    root_pos: wp.array2d[float],
    root_quat: wp.array2d[float],
    root_lin_vel: wp.array2d[float],
    root_ang_vel: wp.array2d[float],
    dof_q: wp.array2d[float],
    dof_qd: wp.array2d[float],
    root_com: wp.vec3,
    coords_per_world: int,
    dofs_per_world: int,
    joint_q: wp.array[float],
    joint_qd: wp.array[float],
):
    """Write root pose/velocity (origin velocity, world frame) and hinge state of masked worlds."""
    w = wp.tid()
    if not mask[w]:
        return
    write_world(
        w,
        wp.vec3(root_pos[w, 0], root_pos[w, 1], root_pos[w, 2]),
        wp.quat(root_quat[w, 0], root_quat[w, 1], root_quat[w, 2], root_quat[w, 3]),
        wp.vec3(root_lin_vel[w, 0], root_lin_vel[w, 1], root_lin_vel[w, 2]),
        wp.vec3(root_ang_vel[w, 0], root_ang_vel[w, 1], root_ang_vel[w, 2]),
        root_com,
        coords_per_world,
        dofs_per_world,
        joint_q,
        joint_qd,
    )
    c = w * coords_per_world
    d = w * dofs_per_world
    for j in range(dof_q.shape[1]):
        joint_q[c + 7 + j] = dof_q[w, j]
        joint_qd[d + 6 + j] = dof_qd[w, j]
