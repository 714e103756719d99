"""Tracking reward, terminations, truncations and per-step metrics.

r = sum_t weight_t exp(-scale_t e_t) - power_coef * sum |tau qd|, over the shaped terms of
env/config.py's RewardConfig, whose order the errors e_t follow: body positions, rotation
angles, linear and angular velocities (each a mean over the 24 bodies of a squared error),
then the squared root-height error. The power term is zero for the first steps after a
reset, while PD settles onto the reference.
"""

from __future__ import annotations

import warp as wp

from farm_warp.kernels.math import quat_angle
from farm_warp.skeleton import NUM_BODIES

NUM_SHAPED = 5  # the errors the kernel measures; terms[:, NUM_SHAPED] is the power term
NUM_TERMS = NUM_SHAPED + 1
shaped_vec = wp.types.vector(length=NUM_SHAPED, dtype=float)


@wp.struct
class RewardParams:
    weight: shaped_vec
    scale: shaped_vec
    power_coef: float
    power_free_steps: int
    termination_distance: float  # <= 0 disables termination
    grace_steps: int
    max_episode_steps: int
    auto_reset: int


@wp.kernel
def tracking_reward(
    params: RewardParams,
    body_q: wp.array[wp.transform],
    body_lin_vel: wp.array[wp.vec3],
    body_qd: wp.array[wp.spatial_vector],
    ref_pos: wp.array3d[wp.vec3],
    ref_quat: wp.array3d[wp.quat],
    ref_lin_vel: wp.array3d[wp.vec3],
    ref_ang_vel: wp.array3d[wp.vec3],
    power: wp.array[float],
    episode_step: wp.array[wp.int32],
    env_time: wp.array[float],
    clip_duration: wp.array[float],
    env_clip: wp.array[wp.int32],
    reward: wp.array[float],
    terms: wp.array2d[float],
    terminated: wp.array[wp.bool],
    truncated: wp.array[wp.bool],
    mpjpe_g: wp.array[float],
    mpjpe_l: wp.array[float],
    max_body_error: wp.array[float],
    episode_length: wp.array[wp.int32],
    reset_mask: wp.array[wp.bool],
):
    """One thread per env; ref_* hold the reference at the env's current time (frame 0)."""
    i = wp.tid()
    root_p = wp.transform_get_translation(body_q[i * NUM_BODIES])
    ref_root = ref_pos[i, 0, 0]
    e_pos = float(0.0)
    e_rot = float(0.0)
    e_vel = float(0.0)
    e_ang = float(0.0)
    g = float(0.0)
    l = float(0.0)
    worst = float(0.0)
    for b in range(NUM_BODIES):
        x = body_q[i * NUM_BODIES + b]
        p = wp.transform_get_translation(x)
        d = p - ref_pos[i, 0, b]
        dist = wp.length(d)
        e_pos += wp.dot(d, d)
        g += dist
        l += wp.length((p - root_p) - (ref_pos[i, 0, b] - ref_root))
        worst = wp.max(worst, dist)
        angle = quat_angle(wp.quat_inverse(wp.transform_get_rotation(x)) * ref_quat[i, 0, b])
        e_rot += angle * angle
        dv = body_lin_vel[i * NUM_BODIES + b] - ref_lin_vel[i, 0, b]
        e_vel += wp.dot(dv, dv)
        dw = wp.spatial_bottom(body_qd[i * NUM_BODIES + b]) - ref_ang_vel[i, 0, b]
        e_ang += wp.dot(dw, dw)
    n = float(NUM_BODIES)
    e_pos = e_pos / n
    e_rot = e_rot / n
    e_vel = e_vel / n
    e_ang = e_ang / n
    dh = root_p[2] - ref_root[2]
    step = episode_step[i]
    errors = shaped_vec(e_pos, e_rot, e_vel, e_ang, dh * dh)
    total = float(0.0)
    for t in range(NUM_SHAPED):
        r_t = params.weight[t] * wp.exp(-params.scale[t] * errors[t])
        terms[i, t] = r_t
        total += r_t
    r_power = float(0.0)
    if step > params.power_free_steps:
        r_power = -params.power_coef * power[i]
    terms[i, NUM_SHAPED] = r_power
    reward[i] = total + r_power
    mpjpe_g[i] = g / n
    mpjpe_l[i] = l / n
    max_body_error[i] = worst
    fell = params.termination_distance > 0.0 and worst > params.termination_distance and step > params.grace_steps
    term = fell or not wp.isfinite(reward[i])
    trunc = (not term) and (env_time[i] >= clip_duration[env_clip[i]] - 1.0e-6 or step >= params.max_episode_steps)
    terminated[i] = term
    truncated[i] = trunc
    episode_length[i] = step
    reset_mask[i] = params.auto_reset != 0 and (term or trunc)
