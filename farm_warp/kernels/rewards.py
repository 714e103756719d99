"""Tracking reward, terminations, truncations and per-step metrics, in one fused pass per env.

The reward is a sum over the terms of the reward table (env/config.py's RewardConfig, built
from the registry of env/reward_terms.py): a term named ``x`` is measured by the Warp function
registered for it, which returns its error (or penalty) e for env i from the
:class:`TrackingState`; the table's entry says how e counts: ``weight * exp(-scale * e)`` or,
without a scale, ``-weight * min(e, cap)`` (kernel below). The kernel for a table is built once
with every term's function unrolled into it (``wp.static``).
"""

from __future__ import annotations

import functools

import warp as wp

from farm_warp.env.reward_terms import REWARD_TERMS, Term, reward_term  # noqa: F401 (the terms' API)
from farm_warp.kernels.math import quat_angle
from farm_warp.registry import resolve
from farm_warp.skeleton import NUM_BODIES


@wp.struct
class TrackingState:
    """What a reward term reads, after the step's physics. Per env i: its joint coordinates and
    velocities (row i: the free root, then the 69 hinges), its bodies (rows i * 24 .. i * 24 + 23
    of the flat arrays), the reference now (frame 0 of ref_*, and its hinges), this step's actions
    and the last step's (zero after a reset), the PD power, and the step count of the episode."""

    joint_q: wp.array2d[float]  # (N, 76): root position xyz, root quaternion xyzw, 69 hinge angles (rad)
    joint_qd: wp.array2d[float]  # (N, 75): the free root's 6 velocity coordinates (Newton's), 69 hinges (rad/s)
    body_q: wp.array[wp.transform]
    body_lin_vel: wp.array[wp.vec3]  # each body origin's velocity, world frame
    body_qd: wp.array[wp.spatial_vector]  # (COM velocity, angular velocity), world frame
    ref_pos: wp.array3d[wp.vec3]  # (N, 1, 24)
    ref_quat: wp.array3d[wp.quat]
    ref_lin_vel: wp.array3d[wp.vec3]
    ref_ang_vel: wp.array3d[wp.vec3]
    ref_joint_q: wp.array2d[float]  # (N, 69) the reference's hinge angles now, rad
    ref_joint_qd: wp.array2d[float]  # (N, 69) rad/s
    actions: wp.array2d[float]  # (N, 69) in [-1, 1] as the policy gave them
    previous_actions: wp.array2d[float]
    power: wp.array[float]  # (N,) mean over substeps of sum |tau qd|, W
    episode_step: wp.array[wp.int32]


def mean_over_bodies(body_error):
    """A term's measure from a per-body one: the mean over env i's 24 bodies of
    ``body_error(i, b, s)`` (a Warp function of the env, the body and the state)."""

    @wp.func
    def measure(i: int, s: TrackingState) -> float:
        e = float(0.0)
        for b in range(NUM_BODIES):
            e += wp.static(body_error)(i, b, s)
        return e / float(NUM_BODIES)

    return measure


@wp.func
def body_position_sq(i: int, b: int, s: TrackingState) -> float:
    """Squared position error of one body, m^2."""
    d = wp.transform_get_translation(s.body_q[i * NUM_BODIES + b]) - s.ref_pos[i, 0, b]
    return wp.dot(d, d)


@wp.func
def body_rotation_sq(i: int, b: int, s: TrackingState) -> float:
    """Squared angle between one body's simulated and reference rotation, rad^2."""
    angle = quat_angle(wp.quat_inverse(wp.transform_get_rotation(s.body_q[i * NUM_BODIES + b])) * s.ref_quat[i, 0, b])
    return angle * angle


@wp.func
def body_velocity_sq(i: int, b: int, s: TrackingState) -> float:
    """Squared linear velocity error of one body's origin, (m/s)^2."""
    d = s.body_lin_vel[i * NUM_BODIES + b] - s.ref_lin_vel[i, 0, b]
    return wp.dot(d, d)


@wp.func
def body_angular_velocity_sq(i: int, b: int, s: TrackingState) -> float:
    """Squared angular velocity error of one body, (rad/s)^2."""
    d = wp.spatial_bottom(s.body_qd[i * NUM_BODIES + b]) - s.ref_ang_vel[i, 0, b]
    return wp.dot(d, d)


body_position_error = mean_over_bodies(body_position_sq)
body_rotation_error = mean_over_bodies(body_rotation_sq)
body_velocity_error = mean_over_bodies(body_velocity_sq)
body_angular_velocity_error = mean_over_bodies(body_angular_velocity_sq)


@wp.func
def root_height_error(i: int, s: TrackingState) -> float:
    """Squared error of the root's height, m^2."""
    dh = wp.transform_get_translation(s.body_q[i * NUM_BODIES])[2] - s.ref_pos[i, 0, 0][2]
    return dh * dh


@wp.func
def pd_power(i: int, s: TrackingState) -> float:
    """The PD's mechanical power, sum over the joints of |tau qd|, W (a penalty)."""
    return s.power[i]


@wp.struct
class RewardParams:
    term_weight: wp.array[float]  # per term of the table, in its order
    term_scale: wp.array[float]
    term_shaped: wp.array[wp.int32]  # 1: weight exp(-scale e); 0: -weight e
    term_free_steps: wp.array[wp.int32]  # the term is 0 for an episode's steps 1..free_steps
    term_cap: wp.array[float]  # a penalty's bound (inf: none)
    termination_distance: float  # <= 0 disables termination
    grace_steps: int
    max_episode_steps: int
    auto_reset: int


def tracking_reward_kernel(names: tuple[str, ...]):
    """The fused reward, termination and metrics kernel for the terms ``names`` (the table's order),
    built once for each list of measure functions."""
    missing = [n for n in names if n not in REWARD_TERMS]
    if missing:
        raise ValueError(
            f"reward terms {missing} are not registered (env/reward_terms.py: register_reward_term, or "
            f"@reward_term on a Warp function; registered: {', '.join(REWARD_TERMS)})"
        )
    return _fused_kernel(tuple(resolve(REWARD_TERMS[n].measure) for n in names))


@functools.cache
def _fused_kernel(measures: tuple):
    @wp.kernel(module="unique")
    def tracking_reward(
        params: RewardParams,
        s: TrackingState,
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
        """One thread per env."""
        i = wp.tid()
        step = s.episode_step[i]
        total = float(0.0)
        for t in range(wp.static(len(measures))):
            e = wp.static(measures[t])(i, s)
            r_t = float(0.0)
            free = params.term_free_steps[t]
            if free == 0 or step > free:
                if params.term_shaped[t] != 0:
                    r_t = params.term_weight[t] * wp.exp(-params.term_scale[t] * e)
                else:
                    cap = params.term_cap[t]  # compared, not min(): a NaN stays NaN and terminates below
                    r_t = -params.term_weight[t] * wp.where(e > cap, cap, e)
            terms[i, t] = r_t
            total += r_t
        finite = wp.isfinite(total)
        if not finite:  # a state the physics lost (NaN): no reward, the episode terminates below
            total = 0.0
            for t in range(wp.static(len(measures))):
                terms[i, t] = 0.0
        reward[i] = total
        # The metrics: MPJPE (global and root-relative) and the worst body's distance, which termination tests.
        root_p = wp.transform_get_translation(s.body_q[i * NUM_BODIES])
        ref_root = s.ref_pos[i, 0, 0]
        g = float(0.0)
        l = float(0.0)
        worst = float(0.0)
        for b in range(NUM_BODIES):
            p = wp.transform_get_translation(s.body_q[i * NUM_BODIES + b])
            dist = wp.length(p - s.ref_pos[i, 0, b])
            g += dist
            l += wp.length((p - root_p) - (s.ref_pos[i, 0, b] - ref_root))
            worst = wp.max(worst, dist)
        n = float(NUM_BODIES)
        mpjpe_g[i] = g / n
        mpjpe_l[i] = l / n
        max_body_error[i] = worst
        fell = params.termination_distance > 0.0 and worst > params.termination_distance and step > params.grace_steps
        term = fell or not finite
        trunc = (not term) and (env_time[i] >= clip_duration[env_clip[i]] - 1.0e-6 or step >= params.max_episode_steps)
        terminated[i] = term
        truncated[i] = trunc
        episode_length[i] = step
        reset_mask[i] = params.auto_reset != 0 and (term or trunc)

    return tracking_reward
