"""Kernels that move whole-world state between Newton's flat arrays and MuJoCo's state vectors.

MuJoCo's full physics state per world is [time, qpos (nq), qvel (nv)] (no activations or
plugins in this model). The free joint differs between the two: Newton holds (x, y, z, qx, qy,
qz, qw) and the velocity of the root's centre of mass and its angular velocity, both in the
world frame; MuJoCo holds (x, y, z, qw, qx, qy, qz), the velocity of the body's origin in the
world frame and the angular velocity in the body frame. Hinges are the same numbers in both.
"""

from __future__ import annotations

import warp as wp


@wp.kernel
def newton_to_mujoco(
    joint_q: wp.array[float],
    joint_qd: wp.array[float],
    root_com: wp.vec3,
    coords_per_world: int,
    dofs_per_world: int,
    nq: int,
    state: wp.array2d[wp.float64],
):
    """Each world's Newton joint state as MuJoCo's full physics state (time 0)."""
    w = wp.tid()
    c = w * coords_per_world
    d = w * dofs_per_world
    q = wp.quat(joint_q[c + 3], joint_q[c + 4], joint_q[c + 5], joint_q[c + 6])
    ang = wp.vec3(joint_qd[d + 3], joint_qd[d + 4], joint_qd[d + 5])
    v_origin = wp.vec3(joint_qd[d + 0], joint_qd[d + 1], joint_qd[d + 2]) - wp.cross(ang, wp.quat_rotate(q, root_com))
    ang_body = wp.quat_rotate_inv(q, ang)
    qp = 1
    qv = 1 + nq
    state[w, 0] = wp.float64(0.0)
    for i in range(3):
        state[w, qp + i] = wp.float64(joint_q[c + i])
        state[w, qv + i] = wp.float64(v_origin[i])
        state[w, qv + 3 + i] = wp.float64(ang_body[i])
    state[w, qp + 3] = wp.float64(q[3])
    state[w, qp + 4] = wp.float64(q[0])
    state[w, qp + 5] = wp.float64(q[1])
    state[w, qp + 6] = wp.float64(q[2])
    for j in range(coords_per_world - 7):
        state[w, qp + 7 + j] = wp.float64(joint_q[c + 7 + j])
        state[w, qv + 6 + j] = wp.float64(joint_qd[d + 6 + j])


@wp.kernel
def mujoco_to_newton(
    states: wp.array3d[wp.float64],
    step: int,
    root_com: wp.vec3,
    coords_per_world: int,
    dofs_per_world: int,
    nq: int,
    joint_q: wp.array[float],
    joint_qd: wp.array[float],
):
    """Each world's MuJoCo state after substep ``step`` of a rollout back into Newton's arrays."""
    w = wp.tid()
    c = w * coords_per_world
    d = w * dofs_per_world
    qp = 1
    qv = 1 + nq
    q = wp.quat(
        float(states[w, step, qp + 4]),
        float(states[w, step, qp + 5]),
        float(states[w, step, qp + 6]),
        float(states[w, step, qp + 3]),
    )
    ang_body = wp.vec3(float(states[w, step, qv + 3]), float(states[w, step, qv + 4]), float(states[w, step, qv + 5]))
    ang = wp.quat_rotate(q, ang_body)
    v_origin = wp.vec3(float(states[w, step, qv + 0]), float(states[w, step, qv + 1]), float(states[w, step, qv + 2]))
    v_com = v_origin + wp.cross(ang, wp.quat_rotate(q, root_com))
    for i in range(3):
        joint_q[c + i] = float(states[w, step, qp + i])
        joint_qd[d + i] = v_com[i]
        joint_qd[d + 3 + i] = ang[i]
    joint_q[c + 3] = q[0]
    joint_q[c + 4] = q[1]
    joint_q[c + 5] = q[2]
    joint_q[c + 6] = q[3]
    for j in range(coords_per_world - 7):
        joint_q[c + 7 + j] = float(states[w, step, qp + 7 + j])
        joint_qd[d + 6 + j] = float(states[w, step, qv + 6 + j])


@wp.kernel
def fill_controls(
    targets: wp.array2d[float],
    actuator_hinge: wp.array[wp.int32],
    joint_f: wp.array[float],
    dofs_per_world: int,
    nv: int,
    with_forces: int,
    control: wp.array3d[wp.float64],
):
    """MuJoCo's control vector of every substep of a rollout: each position actuator's target
    (the hinge it drives), then, with ``with_forces``, the hinges' applied forces (qfrc_applied,
    explicit PD); the free joint gets none."""
    w, s = wp.tid()
    nu = actuator_hinge.shape[0]
    for a in range(nu):
        control[w, s, a] = wp.float64(targets[w, actuator_hinge[a]])
    if with_forces != 0:
        for i in range(6):
            control[w, s, nu + i] = wp.float64(0.0)
        for j in range(nv - 6):
            control[w, s, nu + 6 + j] = wp.float64(joint_f[w * dofs_per_world + 6 + j])
