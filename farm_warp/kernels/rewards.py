"""Tracking reward, terminations, truncations and per-step metrics, in one fused pass per env.

The reward is a sum over the terms of env/config.py's RewardConfig table: a term named ``x``
is measured by the Warp function registered as ``@reward_term("x")``, which returns its error
(or penalty) e for env i from the :class:`TrackingState`; the table's entry says how e counts:
``weight * exp(-scale * e)`` or, without a scale, ``-weight * min(e, cap)`` (kernel below). The kernel
for a table is built once with every term's function unrolled into it (``wp.static``).
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import warp as wp

from farm_warp.kernels.math import quat_angle
from farm_warp.skeleton import NUM_BODIES


@wp.struct
class TrackingState:
    """What a reward term reads. Per env i: its bodies (rows i * 24 .. i * 24 + 23 of the flat
    arrays), the reference now (frame 0 of ref_*), this step's actions and the last step's
    (zero after a reset), the PD power, and the step count of the episode."""

    body_q: wp.array[wp.transform]
    body_lin_vel: wp.array[wp.vec3]  # each body origin's velocity, world frame
    body_qd: wp.array[wp.spatial_vector]  # (COM velocity, angular velocity), world frame
    ref_pos: wp.array3d[wp.vec3]  # (N, 1, 24)
    ref_quat: wp.array3d[wp.quat]
    ref_lin_vel: wp.array3d[wp.vec3]
    ref_ang_vel: wp.array3d[wp.vec3]
    actions: wp.array2d[float]  # (N, 69) in [-1, 1] as the policy gave them
    previous_actions: wp.array2d[float]
    power: wp.array[float]  # (N,) mean over substeps of sum |tau qd|, W
    episode_step: wp.array[wp.int32]


MEASURES: dict[str, Callable] = {}  # term name -> its Warp function (i: int, s: TrackingState) -> float


def reward_term(name: str):
    """Register a Warp function as the measure of the reward table's term ``name``."""

    def register(func):
        MEASURES[name] = func
        return func

    return register


@reward_term("pos")
@wp.func
def body_position_error(i: int, s: TrackingState) -> float:
    """Mean over the bodies of the squared position error, m^2."""
    e = float(0.0)
    for b in range(NUM_BODIES):
        d = wp.transform_get_translation(s.body_q[i * NUM_BODIES + b]) - s.ref_pos[i, 0, b]
        e += wp.dot(d, d)
    return e / float(NUM_BODIES)


@reward_term("rot")
@wp.func
def body_rotation_error(i: int, s: TrackingState) -> float:
    """Mean over the bodies of the squared angle between simulated and reference rotation, rad^2."""
    e = float(0.0)
    for b in range(NUM_BODIES):
        angle = quat_angle(
            wp.quat_inverse(wp.transform_get_rotation(s.body_q[i * NUM_BODIES + b])) * s.ref_quat[i, 0, b]
        )
        e += angle * angle
    return e / float(NUM_BODIES)


@reward_term("vel")
@wp.func
def body_velocity_error(i: int, s: TrackingState) -> float:
    """Mean over the bodies of the squared linear velocity error, (m/s)^2."""
    e = float(0.0)
    for b in range(NUM_BODIES):
        d = s.body_lin_vel[i * NUM_BODIES + b] - s.ref_lin_vel[i, 0, b]
        e += wp.dot(d, d)
    return e / float(NUM_BODIES)


@reward_term("ang_vel")
@wp.func
def body_angular_velocity_error(i: int, s: TrackingState) -> float:
    """Mean over the bodies of the squared angular velocity error, (rad/s)^2."""
    e = float(0.0)
    for b in range(NUM_BODIES):
        d = wp.spatial_bottom(s.body_qd[i * NUM_BODIES + b]) - s.ref_ang_vel[i, 0, b]
        e += wp.dot(d, d)
    return e / float(NUM_BODIES)


@reward_term("root_height")
@wp.func
def root_height_error(i: int, s: TrackingState) -> float:
    """Squared error of the root's height, m^2."""
    dh = wp.transform_get_translation(s.body_q[i * NUM_BODIES])[2] - s.ref_pos[i, 0, 0][2]
    return dh * dh


@reward_term("power")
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


def unknown_terms(names: tuple[str, ...]) -> list[str]:
    """The table's terms that no registered function measures."""
    return [n for n in names if n not in MEASURES]


def tracking_reward_kernel(names: tuple[str, ...]):
    """The fused reward, termination and metrics kernel for the terms ``names`` (the table's order),
    built once for each list of measure functions."""
    missing = unknown_terms(names)
    if missing:
        raise ValueError(
            f"reward terms {missing} have no measure: register a Warp function with @reward_term(name) "
            f"(kernels/rewards.py; registered: {', '.join(MEASURES)})"
        )
    return _fused_kernel(tuple(MEASURES[n] for n in names))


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
