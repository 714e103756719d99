"""Reference-motion sampling with a per-env speed factor (frame-accelerated augmentation).

For env i playing clip c_i from motion time t_i at speed v_i, frame k of the output is
the reference at time min(t_i + (k0 + k) * dt * v_i, T_c), interpolated between the two
neighbouring stored frames: lerp for positions and velocities, shortest-path slerp for
rotations. Velocities are multiplied by v: a clip played 1.5x faster moves 1.5x faster.
"""

from __future__ import annotations

import warp as wp

from farm_warp.kernels.math import slerp_short

SNAP = 1.0e-4  # frames: times this close to a stored frame return it exactly


@wp.func
def frame_position(clip_frames: int, fps: float, t: float):
    """Fractional frame index of time t in a clip (clamped to the clip, snapped to integers)."""
    f = wp.clamp(t * fps, 0.0, float(clip_frames - 1))
    r = wp.round(f)
    if wp.abs(f - r) < SNAP:
        f = r
    return f


@wp.func
def lower_frame(clip_frames: int, f: float):
    return wp.min(int(wp.floor(f)), clip_frames - 2)


@wp.kernel
def sample_reference(
    clip_start: wp.array[wp.int32],
    clip_frames: wp.array[wp.int32],
    clip_fps: wp.array[float],
    lib_pos: wp.array2d[wp.vec3],
    lib_quat: wp.array2d[wp.quat],
    lib_lin_vel: wp.array2d[wp.vec3],
    lib_ang_vel: wp.array2d[wp.vec3],
    env_clip: wp.array[wp.int32],
    env_time: wp.array[float],
    env_speed: wp.array[float],
    mask: wp.array[wp.bool],
    first_offset: int,
    dt: float,
    out_pos: wp.array3d[wp.vec3],
    out_quat: wp.array3d[wp.quat],
    out_lin_vel: wp.array3d[wp.vec3],
    out_ang_vel: wp.array3d[wp.vec3],
    out_time: wp.array2d[float],
):
    """One thread per (env, frame k, body), for the envs in ``mask``; out_* shaped (N, K, 24);
    out_time (N, K) is the clamped time."""
    i, k, b = wp.tid()
    if not mask[i]:
        return
    c = env_clip[i]
    n = clip_frames[c]
    fps = clip_fps[c]
    v = env_speed[i]
    duration = float(n - 1) / fps
    t = wp.clamp(env_time[i] + float(first_offset + k) * dt * v, 0.0, duration)
    f = frame_position(n, fps, t)
    f0 = lower_frame(n, f)
    a = f - float(f0)
    g0 = clip_start[c] + f0
    g1 = g0 + 1
    out_pos[i, k, b] = wp.lerp(lib_pos[g0, b], lib_pos[g1, b], a)
    out_quat[i, k, b] = slerp_short(lib_quat[g0, b], lib_quat[g1, b], a)
    out_lin_vel[i, k, b] = wp.lerp(lib_lin_vel[g0, b], lib_lin_vel[g1, b], a) * v
    out_ang_vel[i, k, b] = wp.lerp(lib_ang_vel[g0, b], lib_ang_vel[g1, b], a) * v
    if b == 0:
        out_time[i, k] = t


@wp.kernel
def sample_joints(
    clip_start: wp.array[wp.int32],
    clip_frames: wp.array[wp.int32],
    clip_fps: wp.array[float],
    lib_q: wp.array2d[float],
    lib_qd: wp.array2d[float],
    env_clip: wp.array[wp.int32],
    env_time: wp.array[float],
    env_speed: wp.array[float],
    mask: wp.array[wp.bool],
    lead: float,
    out_q: wp.array2d[float],
    out_qd: wp.array2d[float],
):
    """Hinge angles (lerp, the short way round) and velocities (lerp x v) at each env's time t + lead * v (lead in
    seconds of playback, clamped to the clip): one thread per (env, dof), for the envs in ``mask``."""
    i, j = wp.tid()
    if not mask[i]:
        return
    c = env_clip[i]
    n = clip_frames[c]
    fps = clip_fps[c]
    t = wp.clamp(env_time[i] + lead * env_speed[i], 0.0, float(n - 1) / fps)
    f = frame_position(n, fps, t)
    f0 = lower_frame(n, f)
    a = f - float(f0)
    g0 = clip_start[c] + f0
    q0 = lib_q[g0, j]
    q1 = lib_q[g0 + 1, j]
    if wp.abs(q1 - q0) > wp.pi:  # a track moved into its joint's range by a whole turn: the short way
        q1 = q1 - 2.0 * wp.pi * wp.round((q1 - q0) / (2.0 * wp.pi))
    out_q[i, j] = wp.lerp(q0, q1, a)
    out_qd[i, j] = wp.lerp(lib_qd[g0, j], lib_qd[g0 + 1, j], a) * env_speed[i]
