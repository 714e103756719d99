"""PD control: policy actions to joint targets, and the joint torques that PD applies.

Actions in [-1, 1] map to targets q* = base + scale * a, where the base is a constant
(absolute targets, MaskedMimic) or the reference pose of the step (residual targets, see
``actions_to_targets``). The torque is
tau = clamp(kp (q* - q) - kd qd, -limit, limit), evaluated at every physics substep.

Two ways to apply it (``SimConfig.pd_mode``):
- ``"implicit"`` (default): MuJoCo's position actuators apply the same PD law and
  integrate the damping implicitly (implicitfast), which stays stable for light links
  where explicit damping would not (kd dt / I > 2 for the hands at 120 Hz). The kernel
  below then only reports the torques, for the reward's power term.
- ``"explicit"``: the kernel writes tau into ``control.joint_f`` itself. Kept for
  comparison; it diverges with the paper's gains (docs/recipe.md, "PD control").
"""

from __future__ import annotations

import warp as wp


@wp.func
def finite_or_zero(x: float):
    # NaN/inf actions must never reach the solver: a bad env holds its targets at the offset.
    if wp.isfinite(x):
        return x
    return 0.0


@wp.kernel
def actions_to_targets(
    actions: wp.array2d[float],
    offset: float,
    scale: wp.array[float],
    residual: int,
    ref_q: wp.array2d[float],
    ref_qd: wp.array2d[float],
    kp: wp.array[float],
    kd: wp.array[float],
    coords_per_world: int,
    first_coord: int,
    joint_target_q: wp.array[float],
    joint_targets: wp.array2d[float],
    power: wp.array[float],
):
    """targets = base + scale * clamp(a, -1, 1), where base is ``offset`` or, with ``residual``,
    q_ref + (kd / kp) qd_ref: with a = 0 the PD law kp (q* - q) - kd qd then becomes
    kp (q_ref - q) + kd (qd_ref - qd), tracking the reference's joint velocity too instead of
    braking every moving joint towards rest. Also zeroes the per-step power sum."""
    w, j = wp.tid()
    base = offset
    if residual != 0:
        gain = float(0.0)
        if kp[j] > 0.0:
            gain = kd[j] / kp[j]
        base = ref_q[w, j] + gain * ref_qd[w, j]
    a = wp.clamp(finite_or_zero(actions[w, j]), -1.0, 1.0)
    q_star = base + scale[j] * a
    joint_targets[w, j] = q_star
    joint_target_q[w * coords_per_world + first_coord + j] = q_star
    if j == 0:
        power[w] = 0.0


@wp.func
def pd_torque(q_star: float, q: float, qd: float, kp: float, kd: float, limit: float):
    return wp.clamp(kp * (q_star - q) - kd * qd, -limit, limit)


@wp.kernel
def pd_torques(
    joint_targets: wp.array2d[float],
    joint_q: wp.array[float],
    joint_qd: wp.array[float],
    kp: wp.array[float],
    kd: wp.array[float],
    effort_limit: wp.array[float],
    coords_per_world: int,
    first_coord: int,
    dofs_per_world: int,
    first_dof: int,
    power_weight: float,
    write_joint_f: int,
    joint_f: wp.array[float],
    torques: wp.array2d[float],
    power: wp.array[float],
):
    """One substep of PD: torques[w, j]; power[w] += power_weight * |tau qd|."""
    w, j = wp.tid()
    q = joint_q[w * coords_per_world + first_coord + j]
    qd = joint_qd[w * dofs_per_world + first_dof + j]
    tau = pd_torque(joint_targets[w, j], q, qd, kp[j], kd[j], effort_limit[j])
    torques[w, j] = tau
    if write_joint_f != 0:
        joint_f[w * dofs_per_world + first_dof + j] = tau
    wp.atomic_add(power, w, power_weight * wp.abs(tau * qd))
