"""The reference-sampling kernel against a plain numpy implementation."""

import numpy as np
import pytest
import warp as wp

from farm_warp import skeleton as sk
from farm_warp.motion.library import FRAME_ARRAYS, ClipInfo, MotionLibrary
from farm_warp.motion.reference import ReferenceSampler

DT = 1.0 / 30.0


def _random_library(seed=0, frames=(12, 7, 20)) -> MotionLibrary:
    rng = np.random.default_rng(seed)
    total = sum(frames)
    data = {k: rng.normal(size=(total, *shape)).astype(np.float32) for k, shape in FRAME_ARRAYS.items()}
    q = data["body_quat"]
    data["body_quat"] = (q / np.linalg.norm(q, axis=-1, keepdims=True)).astype(np.float32)
    clips = [ClipInfo(f"c{i}", "test", "test", n, 30.0) for i, n in enumerate(frames)]
    return MotionLibrary(data, clips)


def _np_slerp(a, b, t):
    d = np.sum(a * b, -1, keepdims=True)
    b = np.where(d < 0, -b, b)
    d = np.abs(d).clip(max=1.0)
    theta = np.arccos(d)
    s = np.sin(theta)
    near = s < 1e-6
    wa = np.where(near, 1 - t, np.sin((1 - t) * theta) / np.where(near, 1, s))
    wb = np.where(near, t, np.sin(t * theta) / np.where(near, 1, s))
    out = wa * a + wb * b
    return out / np.linalg.norm(out, axis=-1, keepdims=True)


def numpy_reference(lib: MotionLibrary, clip, time, speed, k_frames, first=0):
    """The same computation written out plainly: clamp time, split frame, lerp / slerp, scale by v."""
    out = {
        k: np.zeros((len(clip), k_frames, sk.NUM_BODIES, 4 if k == "body_quat" else 3))
        for k in ("body_pos", "body_quat", "body_lin_vel", "body_ang_vel")
    }
    for i, (c, t0, v) in enumerate(zip(clip, time, speed, strict=True)):
        arr = lib.clip_arrays(int(c))
        n = lib.clips[c].num_frames
        for k in range(k_frames):
            t = min(max(t0 + (first + k) * DT * v, 0.0), (n - 1) / 30.0)
            f = t * 30.0
            if abs(f - round(f)) < 1e-4:
                f = round(f)
            f0 = min(int(np.floor(f)), n - 2)
            a = f - f0
            for key in ("body_pos", "body_lin_vel", "body_ang_vel"):
                val = (1 - a) * arr[key][f0] + a * arr[key][f0 + 1]
                out[key][i, k] = val * (v if "vel" in key else 1.0)
            out["body_quat"][i, k] = _np_slerp(arr["body_quat"][f0], arr["body_quat"][f0 + 1], a)
    return out


def _sample(lib, clip, time, speed, k_frames, first=0):
    sampler = ReferenceSampler(lib, len(clip), k_frames, first_offset=first)
    sampler.sample(
        wp.array(np.asarray(clip, np.int32), dtype=wp.int32),
        wp.array(np.asarray(time, np.float32)),
        wp.array(np.asarray(speed, np.float32)),
    )
    return {
        "body_pos": sampler.pos.numpy(),
        "body_quat": sampler.quat.numpy(),
        "body_lin_vel": sampler.lin_vel.numpy(),
        "body_ang_vel": sampler.ang_vel.numpy(),
        "time": sampler.time.numpy(),
    }


def _same_rotation(a, b, atol):
    return np.allclose(np.abs(np.sum(a * b, -1)), 1.0, atol=atol)


def test_speed_one_at_integer_frames_returns_stored_frames_exactly():
    lib = _random_library()
    clip, frame = np.array([0, 1, 2, 2]), np.array([3, 0, 5, 19])
    out = _sample(lib, clip, frame / 30.0, np.ones(4), k_frames=1)
    for i, (c, f) in enumerate(zip(clip, frame, strict=True)):
        arr = lib.clip_arrays(c)
        assert np.array_equal(out["body_pos"][i, 0], arr["body_pos"][f])
        assert np.array_equal(out["body_quat"][i, 0], arr["body_quat"][f])
        assert np.array_equal(out["body_lin_vel"][i, 0], arr["body_lin_vel"][f])
    # future targets at v = 1 land on the following stored frames
    out = _sample(lib, [2], [2 / 30.0], [1.0], k_frames=4)
    assert np.array_equal(out["body_pos"][0], lib.clip_arrays(2)["body_pos"][2:6])


def test_fast_playback_matches_analytic_interpolation():
    lib = _random_library(1)
    rng = np.random.default_rng(5)
    n = 16
    clip = rng.integers(0, 3, n)
    time = rng.uniform(0, 0.3, n)
    speed = rng.uniform(1.0, 1.5, n)
    speed[0] = 1.5
    out = _sample(lib, clip, time, speed, k_frames=15, first=1)
    ref = numpy_reference(lib, clip, time, speed, 15, first=1)
    for key in ("body_pos", "body_lin_vel", "body_ang_vel"):
        np.testing.assert_allclose(out[key], ref[key], rtol=1e-4, atol=1e-5)
    assert _same_rotation(out["body_quat"], ref["body_quat"], 1e-5)
    # velocities scale with v: compare v = 1.5 with v = 1 at the same motion time
    slow = _sample(lib, [1], [0.1], [1.0], k_frames=1)
    fast = _sample(lib, [1], [0.1], [1.5], k_frames=1)
    np.testing.assert_allclose(fast["body_lin_vel"], 1.5 * slow["body_lin_vel"], rtol=1e-6)
    np.testing.assert_allclose(fast["body_pos"], slow["body_pos"])


def test_slerp_takes_the_short_way_across_a_sign_flip():
    lib = _random_library(2, frames=(2,))
    arr = lib._np["body_quat"]
    a10, a30 = np.deg2rad(10) / 2, np.deg2rad(30) / 2
    arr[0, :] = [0, 0, np.sin(a10), np.cos(a10)]
    arr[1, :] = [0, 0, -np.sin(a30), -np.cos(a30)]  # the 30 degree rotation, stored with a flipped sign
    lib = MotionLibrary(lib._np, lib.clips)
    out = _sample(lib, [0], [0.5 / 30.0], [1.0], k_frames=1)
    q = out["body_quat"][0, 0, 0]
    angle = 2 * np.arctan2(q[2], q[3]) if q[3] >= 0 else 2 * np.arctan2(-q[2], -q[3])
    assert np.isclose(np.rad2deg(angle), 20.0, atol=1e-3)


def test_times_clamp_at_the_clip_end():
    lib = _random_library(3)
    out = _sample(lib, [1], [0.15], [1.5], k_frames=15)
    last = lib.clip_arrays(1)["body_pos"][-1]
    end = (7 - 1) / 30.0
    assert np.isclose(out["time"][0].max(), end)
    clamped = out["time"][0] >= end - 1e-7
    assert clamped.sum() > 5
    for k in np.nonzero(clamped)[0]:
        assert np.array_equal(out["body_pos"][0, k], last)
    assert np.all(np.diff(out["time"][0]) >= 0)


@pytest.mark.parametrize("v", [1.0, 1.25])
def test_time_output_is_the_clamped_motion_time(v):
    lib = _random_library(4)
    out = _sample(lib, [2], [0.1], [v], k_frames=5)
    np.testing.assert_allclose(out["time"][0], 0.1 + np.arange(5) * DT * v, rtol=1e-6)


def test_hinge_angles_interpolate_the_short_way_across_a_turn():
    """Between 3.0 and -3.0 rad (a track moved into its joint's range by a turn) the angle halfway is
    pi, not 0; a step within half a turn interpolates exactly as before."""
    from farm_warp.kernels.motion import sample_joints

    q = np.zeros((2, sk.NUM_DOFS), np.float32)
    q[0, :2], q[1, :2] = (3.0, 0.2), (-3.0, 0.4)
    lib_q, lib_qd = wp.array(q), wp.array(np.zeros_like(q))
    out_q, out_qd = wp.zeros((1, sk.NUM_DOFS), dtype=float), wp.zeros((1, sk.NUM_DOFS), dtype=float)
    ints = lambda *v: wp.array(np.asarray(v, np.int32), dtype=wp.int32)  # noqa: E731
    floats = lambda *v: wp.array(np.asarray(v, np.float32))  # noqa: E731
    mask = wp.array([True], dtype=wp.bool)
    inputs = [ints(0), ints(2), floats(30.0), lib_q, lib_qd, ints(0), floats(0.5 / 30.0), floats(1.0), mask, 0.0]
    wp.launch(sample_joints, dim=(1, sk.NUM_DOFS), inputs=[*inputs, out_q, out_qd])
    got = out_q.numpy()[0]
    assert abs(got[0] - (3.0 + 0.5 * (2 * np.pi - 6.0))) < 1e-5, got[0]
    assert abs(got[1] - 0.3) < 1e-7 and (got[2:] == 0).all()
