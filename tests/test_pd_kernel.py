"""The PD kernels against a numpy reference, clamping included."""

import numpy as np
import warp as wp

from farm_warp import skeleton as sk
from farm_warp.kernels import pd


def test_pd_torques_match_numpy_including_clamping():
    rng = np.random.default_rng(0)
    n, nd, coords, dofs = 5, sk.NUM_DOFS, 7 + sk.NUM_DOFS, 6 + sk.NUM_DOFS
    g = sk.dof_arrays()
    targets = rng.uniform(-3, 3, (n, nd)).astype(np.float32)
    joint_q = rng.uniform(-3, 3, n * coords).astype(np.float32)
    joint_qd = rng.uniform(-20, 20, n * dofs).astype(np.float32)
    q = joint_q.reshape(n, coords)[:, 7:]
    qd = joint_qd.reshape(n, dofs)[:, 6:]
    expected = np.clip(g["stiffness"] * (targets - q) - g["damping"] * qd, -g["effort_limit"], g["effort_limit"])
    assert (np.abs(expected) == 500.0).any() and (np.abs(expected) < 500.0).any()  # both regimes covered

    joint_f = wp.zeros(n * dofs, dtype=float)
    torques = wp.zeros((n, nd), dtype=float)
    power = wp.zeros(n, dtype=float)
    f32 = lambda a: wp.array(a.astype(np.float32))  # noqa: E731
    wp.launch(
        pd.pd_torques,
        dim=(n, nd),
        inputs=[
            wp.array(targets),
            wp.array(joint_q),
            wp.array(joint_qd),
            f32(g["stiffness"]),
            f32(g["damping"]),
            f32(g["effort_limit"]),
            coords,
            7,
            dofs,
            6,
            0.25,
            1,
        ],
        outputs=[joint_f, torques, power],
    )
    np.testing.assert_allclose(torques.numpy(), expected, rtol=1e-5, atol=1e-3)
    np.testing.assert_allclose(joint_f.numpy().reshape(n, dofs)[:, 6:], expected, rtol=1e-5, atol=1e-3)
    assert np.all(joint_f.numpy().reshape(n, dofs)[:, :6] == 0.0)  # the free root is never actuated
    np.testing.assert_allclose(power.numpy(), 0.25 * np.abs(expected * qd).sum(1), rtol=1e-4)


def _targets(actions, offset, scale, residual, ref_q, ref_qd, kp, kd):
    n, nd = actions.shape
    coords = 7 + nd
    target_q = wp.zeros(n * coords, dtype=float)
    targets = wp.zeros((n, nd), dtype=float)
    power = wp.array(np.ones(n, np.float32))
    f32 = lambda a: wp.array(np.asarray(a, np.float32))  # noqa: E731
    wp.launch(
        pd.actions_to_targets,
        dim=(n, nd),
        inputs=[f32(actions), offset, f32(scale), residual, f32(ref_q), f32(ref_qd), f32(kp), f32(kd), coords, 7],
        outputs=[target_q, targets, power],
    )
    np.testing.assert_array_equal(target_q.numpy().reshape(n, coords)[:, 7:], targets.numpy())
    assert np.all(power.numpy() == 0.0)  # the step's power sum starts at zero
    return targets.numpy()


def test_actions_map_to_targets_with_clamping_and_nan_guard():
    n, nd = 3, sk.NUM_DOFS
    actions = np.linspace(-2, 2, n * nd).reshape(n, nd).astype(np.float32)
    actions[2, 5] = np.nan
    scale = np.full(nd, np.pi, np.float32)
    unread = np.zeros((1, nd), np.float32)  # absolute targets read no reference
    targets = _targets(actions, 0.1, scale, 0, unread, unread, np.ones(nd), np.ones(nd))
    a = np.nan_to_num(actions, nan=0.0).clip(-1, 1)
    np.testing.assert_allclose(targets, 0.1 + np.pi * a, rtol=1e-6, atol=1e-6)


def test_residual_targets_turn_pd_into_velocity_tracking():
    """With base = q_ref + (kd/kp) qd_ref, kp (q* - q) - kd qd == kp (q_ref - q) + kd (qd_ref - qd) at a = 0,
    and an action adds scale * a around it."""
    rng = np.random.default_rng(0)
    n, nd = 4, sk.NUM_DOFS
    kp = rng.uniform(100, 1000, nd).astype(np.float32)
    kd = (kp / 10).astype(np.float32)
    kp[3] = 0.0  # a limp joint gets no feed-forward (no division by zero)
    ref_q, ref_qd = (rng.normal(size=(n, nd)).astype(np.float32) for _ in range(2))
    q, qd = (rng.normal(size=(n, nd)).astype(np.float32) for _ in range(2))
    scale = np.full(nd, 0.5, np.float32)
    base = _targets(np.zeros((n, nd), np.float32), 7.0, scale, 1, ref_q, ref_qd, kp, kd)
    assert np.all(base[:, 3] == ref_q[:, 3])
    live = kp > 0
    tau = kp * (base - q) - kd * qd
    expected = kp * (ref_q - q) + kd * (ref_qd - qd)
    np.testing.assert_allclose(tau[:, live], expected[:, live], rtol=1e-4, atol=1e-2)
    actions = rng.uniform(-1, 1, (n, nd)).astype(np.float32)
    moved = _targets(actions, 7.0, scale, 1, ref_q, ref_qd, kp, kd)
    np.testing.assert_allclose(moved - base, 0.5 * actions, rtol=1e-4, atol=1e-5)
