"""Episode bookkeeping on device: motion time, episode starts (reference state init), resets."""

from __future__ import annotations

import warp as wp

from farm_warp.kernels.state import write_world
from farm_warp.kernels.terrain import HeightGrid, terrain_height


@wp.kernel
def advance_time(env_speed: wp.array[float], dt: float, env_time: wp.array[float], episode_step: wp.array[wp.int32]):
    i = wp.tid()
    env_time[i] = env_time[i] + dt * env_speed[i]
    episode_step[i] = episode_step[i] + 1


@wp.kernel
def keep_actions(actions: wp.array2d[float], previous: wp.array2d[float]):
    """This step's actions as the next step's previous ones (a reset then clears its envs' rows)."""
    i, j = wp.tid()
    previous[i, j] = actions[i, j]


@wp.kernel
def increment(counter: wp.array[wp.int32]):
    counter[0] = counter[0] + 1


@wp.func
def pick_in_range(cumulative: wp.array[float], first: int, end: int, u: float):
    """Index in [first, end) of the first entry of a non-decreasing ``cumulative`` above u."""
    lo = first
    hi = end - 1
    while lo < hi:
        mid = (lo + hi) // 2
        if cumulative[mid] > u:
            hi = mid
        else:
            lo = mid + 1
    return lo


@wp.func
def pick_clip(cumulative: wp.array[float], u: float):
    """Index of the clip whose cumulative-weight interval holds u in [0, 1)."""
    return pick_in_range(cumulative, 0, cumulative.shape[0], u)


@wp.struct
class StartParams:
    seed: int
    start_at_zero_prob: float
    start_margin: float  # s: random starts leave at least this much of the clip
    speed_min: float
    speed_max: float
    fixed_speed: float  # > 0: every episode plays at this speed
    anchor_spread: float  # m: half-width of the area where episodes are placed (rough terrain)
    bin_seconds: float  # > 0: random starts draw a bin of the clip by bin_cdf, then a time in it


@wp.kernel
def sample_episode_starts(
    params: StartParams,
    counter: wp.array[wp.int32],
    mask: wp.array[wp.bool],
    cumulative_weight: wp.array[float],
    clip_duration: wp.array[float],
    bin_offset: wp.array[wp.int32],
    bin_cdf: wp.array[float],
    env_clip: wp.array[wp.int32],
    env_time: wp.array[float],
    env_speed: wp.array[float],
    episode_step: wp.array[wp.int32],
    env_anchor: wp.array[wp.vec2],
):
    """For each masked env: a clip drawn by weight, a start time, a playback speed v.

    The start time is 0 with ``start_at_zero_prob``, else uniform over the clip less its last
    ``start_margin`` seconds; with bins (``bin_seconds > 0``) it is uniform within a bin of
    the clip drawn by ``bin_cdf`` (bins ``bin_offset[c]`` to ``bin_offset[c + 1]``)."""
    i = wp.tid()
    if not mask[i]:
        return
    rng = wp.rand_init(params.seed, counter[0] * env_clip.shape[0] + i)
    c = pick_clip(cumulative_weight, wp.randf(rng))
    env_clip[i] = c
    t0 = float(0.0)
    if wp.randf(rng) >= params.start_at_zero_prob:
        latest = wp.max(clip_duration[c] - params.start_margin, 0.0)
        if params.bin_seconds > 0.0:
            b = pick_in_range(bin_cdf, bin_offset[c], bin_offset[c + 1], wp.randf(rng)) - bin_offset[c]
            lo = wp.min(float(b) * params.bin_seconds, latest)
            hi = wp.min(float(b + 1) * params.bin_seconds, latest)
            t0 = lo + wp.randf(rng) * (hi - lo)
        else:
            t0 = wp.randf(rng) * latest
    env_time[i] = t0
    if params.fixed_speed > 0.0:
        env_speed[i] = params.fixed_speed
    else:
        env_speed[i] = wp.randf(rng, params.speed_min, params.speed_max)
    episode_step[i] = 0
    env_anchor[i] = wp.vec2(wp.randf(rng, -1.0, 1.0), wp.randf(rng, -1.0, 1.0)) * params.anchor_spread


@wp.kernel
def count_bin_events(
    bin_seconds: float,
    bin_offset: wp.array[wp.int32],
    env_clip: wp.array[wp.int32],
    env_time: wp.array[float],
    episode_step: wp.array[wp.int32],
    terminated: wp.array[wp.bool],
    env_bin: wp.array[wp.int32],
    bin_entries: wp.array[float],
    bin_failures: wp.array[float],
):
    """After a step is scored, before resets: the bin each env is in now (by motion time).

    An episode enters a bin on its first step or when its time crosses into it (counted in
    ``bin_entries``); a termination counts a failure in the bin it happened in."""
    i = wp.tid()
    c = env_clip[i]
    first = bin_offset[c]
    count = bin_offset[c + 1] - first
    b = first + wp.clamp(int(env_time[i] / bin_seconds), 0, count - 1)
    if episode_step[i] == 1 or b != env_bin[i]:
        wp.atomic_add(bin_entries, b, 1.0)
        env_bin[i] = b
    if terminated[i]:
        wp.atomic_add(bin_failures, b, 1.0)


ORIGIN_ZERO = wp.constant(0)
ORIGIN_FROM_ANCHOR = wp.constant(1)
ORIGIN_KEEP = wp.constant(2)


@wp.kernel
def write_reset_state(
    mask: wp.array[wp.bool],
    ref_pos: wp.array3d[wp.vec3],
    ref_quat: wp.array3d[wp.quat],
    ref_lin_vel: wp.array3d[wp.vec3],
    ref_ang_vel: wp.array3d[wp.vec3],
    ref_q: wp.array2d[float],
    ref_qd: wp.array2d[float],
    env_anchor: wp.array[wp.vec2],
    origin_mode: int,
    grid: HeightGrid,
    height_offset: float,
    root_com: wp.vec3,
    coords_per_world: int,
    dofs_per_world: int,
    env_origin: wp.array[wp.vec3],
    joint_q: wp.array[float],
    joint_qd: wp.array[float],
    previous_actions: wp.array2d[float],
):
    """Reference state initialisation: the simulated state of masked envs := the reference's,
    written into the worlds' joint arrays; their previous actions (the reward's action history)
    are zero.

    ref_* is the reference at each env's start time in the clip's frame. ``origin_mode``: the
    episode stays where the clip is (ORIGIN_ZERO, flat ground), moves so the reference
    root starts at the env's anchor (ORIGIN_FROM_ANCHOR, rough terrain), or keeps its
    origin (ORIGIN_KEEP). The root is lifted by the terrain height under it, and by
    ``height_offset`` to keep the feet off the ground."""
    i = wp.tid()
    if not mask[i]:
        return
    origin = wp.vec3(0.0, 0.0, 0.0)
    if origin_mode == ORIGIN_FROM_ANCHOR:
        a = env_anchor[i]
        origin = wp.vec3(a[0] - ref_pos[i, 0, 0][0], a[1] - ref_pos[i, 0, 0][1], 0.0)
    elif origin_mode == ORIGIN_KEEP:
        origin = env_origin[i]
    env_origin[i] = origin
    p = ref_pos[i, 0, 0] + origin
    p = wp.vec3(p[0], p[1], p[2] + terrain_height(grid, p[0], p[1]) + height_offset)
    write_world(
        i,
        p,
        ref_quat[i, 0, 0],
        ref_lin_vel[i, 0, 0],
        ref_ang_vel[i, 0, 0],
        root_com,
        coords_per_world,
        dofs_per_world,
        joint_q,
        joint_qd,
    )
    c = i * coords_per_world
    d = i * dofs_per_world
    for j in range(ref_q.shape[1]):
        joint_q[c + 7 + j] = ref_q[i, j]
        joint_qd[d + 6 + j] = ref_qd[i, j]
    for j in range(previous_actions.shape[1]):
        previous_actions[i, j] = 0.0
