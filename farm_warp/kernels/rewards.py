"""Tracking reward, terminations, truncations and per-step metrics.

r = w_pos exp(-k_pos e_pos) + w_rot exp(-k_rot e_rot) + w_vel exp(-k_vel e_vel)
  + w_ang exp(-k_ang e_ang) + w_height exp(-k_height e_height) - c_power * sum |tau qd|

Each e is a mean over the 24 bodies of a squared error (position m^2, rotation angle
rad^2, velocities (m/s)^2 and (rad/s)^2); e_height is the squared root-height error. The
power term is zero for the first steps after a reset, while PD settles onto the
reference.
"""

from __future__ import annotations

import warp as wp

from farm_warp.kernels.math import quat_angle
from farm_warp.skeleton import NUM_BODIES

# The reward's terms, in the order the kernel writes them (the power term is the negative one);
# the logged names (reward/<term>) and info["reward_terms"] columns follow this tuple.
TERMS = ("pos", "rot", "vel", "ang_vel", "root_height", "power")
NUM_TERMS = len(TERMS)


@wp.struct
class RewardParams:
    w_pos: float
    k_pos: float
    w_rot: float
    k_rot: float
    w_vel: float
    k_vel: float
    w_ang: float
    k_ang: float
    w_height: float
    k_height: float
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
    r_pos = params.w_pos * wp.exp(-params.k_pos * e_pos)
    r_rot = params.w_rot * wp.exp(-params.k_rot * e_rot)
    r_vel = params.w_vel * wp.exp(-params.k_vel * e_vel)
    r_ang = params.w_ang * wp.exp(-params.k_ang * e_ang)
    r_h = params.w_height * wp.exp(-params.k_height * dh * dh)
    r_power = float(0.0)
    if step > params.power_free_steps:
        r_power = -params.power_coef * power[i]
    reward[i] = r_pos + r_rot + r_vel + r_ang + r_h + r_power
    terms[i, 0] = r_pos
    terms[i, 1] = r_rot
    terms[i, 2] = r_vel
    terms[i, 3] = r_ang
    terms[i, 4] = r_h
    terms[i, 5] = r_power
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
