"""The tracking env on CPU: kernels against torch references, resets, terminations, determinism."""

import dataclasses

import numpy as np
import pytest
import torch
import torch_reference as ref

from farm_warp import skeleton as sk
from farm_warp.env import EnvConfig, TerrainConfig, TrackingEnv


def _sim(env):
    a = env.art
    return a.body_pos.clone(), a.body_quat.clone(), a.body_lin_vel.clone(), a.body_ang_vel.clone()


def _random_actions(n, seed, scale=0.3):
    g = torch.Generator().manual_seed(seed)
    return (torch.rand(n, sk.NUM_DOFS, generator=g) * 2 - 1) * scale


def _ground(env):
    if not env.terrain.rough:
        return None
    return lambda x, y: torch.as_tensor(env.terrain.height(x.numpy(), y.numpy()), dtype=torch.float32)


@pytest.mark.parametrize("terrain", ["flat", "rough"])
def test_observations_match_the_torch_reference(embedded_library, terrain):
    cfg = EnvConfig(num_envs=4, terrain=TerrainConfig(kind=terrain), seed=1)
    env = TrackingEnv(cfg, embedded_library, "cpu")
    for s in range(6):
        obs, *_ = env.step(_random_actions(4, s))
    pos, quat, lin, ang = _sim(env)
    ground = _ground(env)
    expected_self = ref.self_obs(pos, quat, lin, ang, ground)
    torch.testing.assert_close(obs["self"], expected_self, atol=2e-5, rtol=1e-4)
    t = env.targets.torch
    expected_targets = ref.target_obs(pos, quat, t["pos"], t["quat"], t["time"], env.now.torch["time"][:, 0],
                                      env.info["speed"])  # fmt: skip
    torch.testing.assert_close(obs["targets"], expected_targets, atol=2e-5, rtol=1e-4)
    p = cfg.terrain.obs_points
    torch.testing.assert_close(obs["terrain"], ref.terrain_obs(pos, quat, p, cfg.terrain.obs_spacing, ground),
                               atol=2e-5, rtol=1e-4)  # fmt: skip
    speed = ref.reference_speed(pos, t["pos"][:, 0], env.info["speed"], env.dt)
    torch.testing.assert_close(env.info["ref_speed"], speed, atol=1e-4, rtol=1e-4)
    assert obs["self"].shape == (4, 358) and obs["targets"].shape == (4, 15, 433) and obs["terrain"].shape == (4, 256)
    if terrain == "rough":  # the terrain is really there under some env
        assert env.terrain.heights.max() > 0.05


def test_reward_and_metrics_match_the_torch_reference(embedded_library):
    env = TrackingEnv(EnvConfig(num_envs=5, seed=2, termination_distance=None), embedded_library, "cpu")
    for s in range(8):
        env.step(_random_actions(5, 100 + s))
    reward, terminated, truncated, info = env.measure()
    pos, quat, lin, ang = _sim(env)
    now = {k: v[:, 0] for k, v in env.now.torch.items() if k != "time"}
    step = torch.as_tensor(env._step.numpy())
    r, terms, g, l, worst = ref.reward(pos, quat, lin, ang, now["pos"], now["quat"], now["lin_vel"], now["ang_vel"],
                                       env.art.power, step, env.config.reward)  # fmt: skip
    torch.testing.assert_close(info["reward_terms"], terms, atol=1e-5, rtol=1e-4)
    torch.testing.assert_close(reward, r, atol=1e-5, rtol=1e-4)
    torch.testing.assert_close(info["mpjpe_g"], g, atol=1e-6, rtol=1e-5)
    torch.testing.assert_close(info["mpjpe_l"], l, atol=1e-6, rtol=1e-5)
    torch.testing.assert_close(info["max_body_error"], worst, atol=1e-6, rtol=1e-5)
    assert (info["reward_terms"][:, 5] < 0).any(), "the power penalty should be active after the first steps"


def test_the_reference_state_has_zero_error_and_maximal_reward(embedded_library):
    env = TrackingEnv(EnvConfig(num_envs=4, reset_height_offset=0.0), embedded_library, "cpu")
    clips = torch.tensor([embedded_library.names.index(n) for n in ("walk", "run", "kick", "cartwheel")])
    env.reset(clips=clips, times=torch.tensor([0.0, 5 / 30, 10 / 30, 20 / 30]))
    reward, terminated, truncated, info = env.measure()
    assert info["mpjpe_g"].max() < 1e-5 and info["mpjpe_l"].max() < 1e-5
    terms = info["reward_terms"]
    cfg = env.config.reward
    torch.testing.assert_close(terms[:, 0], torch.full((4,), cfg.w_pos))
    torch.testing.assert_close(terms[:, 1], torch.full((4,), cfg.w_rot))
    torch.testing.assert_close(terms[:, 4], torch.full((4,), cfg.w_root_height))
    # velocities come from finite differences of positions vs of joint angles: equal to O(dt^2)
    assert reward.min() > cfg.max_reward - 0.005
    assert not terminated.any() and not truncated.any()
    # the target observation of a tracked state: zero offset to frame 1 at v = 1 only where the clip is still
    assert torch.isfinite(env.obs["targets"]).all()


def test_displacing_one_env_terminates_only_it_after_the_grace_period(embedded_library):
    cfg = EnvConfig(num_envs=3, grace_steps=5)
    env = TrackingEnv(cfg, embedded_library, "cpu")
    walk = embedded_library.names.index("walk")
    env.reset(clips=torch.full((3,), walk), times=torch.zeros(3))
    for step in range(1, 8):
        a = env.art
        push = a.root_pos[1:2].clone() + torch.tensor([[0.6, 0.0, 0.0]])
        a.reset(torch.tensor([1]), push, a.root_quat[1:2].clone(), a.joint_q[1:2].clone())
        _, _, terminated, truncated, info = env.step(env.reference_joint_q / torch.pi)
        assert not terminated[[0, 2]].any() and not truncated.any()
        if step <= cfg.grace_steps:
            assert not terminated[1], f"terminated during the grace period (step {step})"
        else:
            assert terminated[1]
            assert info["episode_length"][1] == step
            break
    else:
        pytest.fail("the displaced env never terminated")


def test_resets_touch_only_done_envs(embedded_library):
    cfg = EnvConfig(num_envs=4, seed=7, grace_steps=0)
    a = TrackingEnv(cfg, embedded_library, "cpu")
    b = TrackingEnv(cfg, embedded_library, "cpu")
    for step in range(12):
        actions = a.reference_joint_q / torch.pi  # same actions in both; PD towards the reference
        if step == 6:  # push env 2 of b far away: it terminates this step and restarts
            w = b.art
            w.reset(torch.tensor([2]), w.root_pos[2:3] + torch.tensor([[2.0, 0.0, 0.0]]), w.root_quat[2:3].clone(),
                    w.joint_q[2:3].clone())  # fmt: skip
        oa, ra, ta, _, ia = a.step(actions)
        ob, rb, tb, _, ib = b.step(actions)
        if step == 6:
            assert tb[2] and b._step.numpy()[2] == 0
            assert not ta[2]
    keep = [0, 1, 3]
    for x, y in zip(_sim(a), _sim(b), strict=True):
        assert torch.equal(x[keep], y[keep])
    for key in ("self", "targets", "terrain"):
        assert torch.equal(oa[key][keep], ob[key][keep])
    assert torch.equal(ia["time"][keep], ib["time"][keep]) and torch.equal(ia["clip"][keep], ib["clip"][keep])
    assert not torch.equal(a.art.body_pos[2], b.art.body_pos[2])


def test_a_fixed_seed_gives_identical_rollouts(embedded_library):
    cfg = EnvConfig(num_envs=4, seed=11)
    runs = []
    for seed in (11, 11, 12):
        env = TrackingEnv(dataclasses.replace(cfg, seed=seed), embedded_library, "cpu")
        rewards, clips = [], []
        for step in range(25):
            _, r, *_ , info = env.step(_random_actions(4, step))
            rewards.append(r.clone())
            clips.append(info["clip"].clone())
        runs.append((torch.stack(rewards), torch.stack(clips), env.obs["targets"].clone()))
    assert all(torch.equal(x, y) for x, y in zip(runs[0], runs[1], strict=True))
    assert not torch.equal(runs[0][1], runs[2][1]) or not torch.equal(runs[0][0], runs[2][0])


def test_bad_actions_raise_and_nan_never_poisons_other_envs(embedded_library):
    env = TrackingEnv(EnvConfig(num_envs=3), embedded_library, "cpu")
    with pytest.raises(ValueError, match=r"shape \(3, 69\)"):
        env.step(torch.zeros(3, 70))
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros((3, 69)))
    before = env.art.joint_q.clone()
    bad = torch.zeros(3, sk.NUM_DOFS)
    bad[1, 3] = float("nan")
    with pytest.raises(ValueError, match=r"NaN or inf in envs \[1\]"):
        env.step(bad)
    assert torch.equal(env.art.joint_q, before), "a refused step must not simulate"
    # With the check off, a NaN action holds that env's targets; every state stays finite and
    # the other envs evolve exactly as they would have.
    cfg = EnvConfig(num_envs=3, check_actions=False)
    x = TrackingEnv(cfg, embedded_library, "cpu")
    y = TrackingEnv(cfg, embedded_library, "cpu")
    for step in range(5):
        actions = _random_actions(3, step)
        poisoned = actions.clone()
        poisoned[1] = float("nan")
        x.step(poisoned)
        y.step(actions)
        assert torch.isfinite(x.art.joint_q).all() and torch.isfinite(x.obs["self"]).all()
    for p, q in zip(_sim(x), _sim(y), strict=True):
        assert torch.equal(p[[0, 2]], q[[0, 2]])
