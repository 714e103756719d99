"""The tracking env on CPU: kernels against torch references, resets, terminations, determinism."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import torch
import torch_reference as ref

from farm_warp import skeleton as sk
from farm_warp.env import EnvConfig, TerrainConfig, TrackingEnv
from farm_warp.env.config import Term
from farm_warp.env.reward_terms import REWARD_TERMS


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


PHYSICS = ["mujoco_warp", "mujoco_c"]  # the kernels read the state either engine leaves


@pytest.mark.parametrize("physics", PHYSICS)
@pytest.mark.parametrize("terrain", ["flat", "rough"])
def test_observations_match_the_torch_reference(embedded_library, terrain, physics):
    cfg = EnvConfig(num_envs=4, terrain=TerrainConfig(kind=terrain), seed=1)
    cfg.sim.physics = physics
    env = TrackingEnv(cfg, embedded_library, "cpu")
    for s in range(6):
        obs, *_ = env.step(_random_actions(4, s))
    pos, quat, lin, ang = _sim(env)
    ground = _ground(env)
    expected_self = ref.self_obs(pos, quat, lin, ang, ground)
    torch.testing.assert_close(obs["self"], expected_self, atol=2e-5, rtol=1e-4)
    t = env.targets.torch
    expected_targets = ref.target_obs(
        pos, quat, t["pos"], t["quat"], t["time"], env.now.torch["time"][:, 0], env.info["speed"]
    )
    torch.testing.assert_close(obs["targets"], expected_targets, atol=2e-5, rtol=1e-4)
    p = cfg.terrain.obs_points
    torch.testing.assert_close(
        obs["terrain"], ref.terrain_obs(pos, quat, p, cfg.terrain.obs_spacing, ground), atol=2e-5, rtol=1e-4
    )
    assert obs["self"].shape == (4, 358) and obs["targets"].shape == (4, 15, 433) and obs["terrain"].shape == (4, 256)
    if terrain == "rough":  # the terrain is really there under some env
        assert env.terrain.heights.max() > 0.05


@pytest.mark.parametrize("physics", PHYSICS)
def test_reward_and_metrics_match_the_torch_reference(embedded_library, physics):
    cfg = EnvConfig(num_envs=5, seed=2, termination_distance=None)
    cfg.sim.physics = physics
    cfg.reward.vel = Term(0.7, 2.0)  # off the defaults: the kernel's parameters come from the table
    cfg.reward.rot.scale = 3.0
    cfg.reward.power.cap = 31e3  # W: random absolute targets give 29-39 kW here, so it binds for some envs
    env = TrackingEnv(cfg, embedded_library, "cpu")
    assert env.reward_terms == tuple(cfg.reward.terms()) == tuple(REWARD_TERMS)
    assert len(env.reward_terms) == env.info["reward_terms"].shape[1]
    for s in range(8):
        env.step(_random_actions(5, 100 + s))
    reward, terminated, truncated, info = env.measure()
    r, terms, g, l, worst, checked = ref.reward(ref.torch_state(env), env.config.reward, info["reward_terms"])
    assert set(ref.BUILT_IN) <= set(checked)
    torch.testing.assert_close(info["reward_terms"], terms, atol=1e-5, rtol=1e-4)
    torch.testing.assert_close(reward, r, atol=1e-5, rtol=1e-4)
    torch.testing.assert_close(info["mpjpe_g"], g, atol=1e-6, rtol=1e-5)
    torch.testing.assert_close(info["mpjpe_l"], l, atol=1e-6, rtol=1e-5)
    torch.testing.assert_close(info["max_body_error"], worst, atol=1e-6, rtol=1e-5)
    power = env.reward_terms.index("power")
    assert (info["reward_terms"][:, power] < 0).any(), "the power penalty should be active after the first steps"
    capped = env.art.power > cfg.reward.power.cap
    assert capped.any() and not capped.all(), env.art.power  # the cap binds for some envs, not all
    torch.testing.assert_close(info["reward_terms"][capped, power], torch.full((int(capped.sum()),), -0.31))


def test_a_bad_reward_term_is_refused_by_name():
    from farm_warp.env.config import RewardConfig

    for name, bad in [("pos", Term(0.5, 100.0, cap=5.0)), ("power", Term(1e-5, cap=0.0)), ("vel", Term(-1.0, 0.5))]:
        reward = RewardConfig().with_terms(**{name: bad})
        with pytest.raises(ValueError, match=f"RewardConfig.{name}: "):
            reward.validate()
    RewardConfig().validate()
    with pytest.raises(ValueError, match=r"unknown terms \['speed'\]"):
        RewardConfig(speed=Term(1.0))


@pytest.fixture
def penalty_plugin(monkeypatch):
    """tests/recipes/penalty_terms.py, docs/extending.md's recipe, loaded as a plugin; its terms
    unregistered afterwards."""
    import importlib
    import sys

    from farm_warp.env.reward_terms import unregister_reward_term
    from farm_warp.registry import PLUGINS_ENV, load_plugins

    monkeypatch.syspath_prepend(str(Path(__file__).parent / "recipes"))
    monkeypatch.setenv(PLUGINS_ENV, "penalty_terms")
    sys.modules.pop("penalty_terms", None)
    assert "penalty_terms" in load_plugins()
    try:
        yield importlib.import_module("penalty_terms")
    finally:
        for name in ("action_rate", "hinge_speed"):
            unregister_reward_term(name)
        sys.modules.pop("penalty_terms", None)


def test_a_penalty_term_is_one_plugin_file(penalty_plugin, embedded_library):
    """The recipe's action-rate and hinge-speed penalties join the table from their file alone: the
    kernel, the term names, the torch reference (their own) and the env's saved state follow, and
    the step still replays as captured graphs."""
    from farm_warp.env.config import RewardConfig

    assert tuple(RewardConfig().terms())[-2:] == ("action_rate", "hinge_speed")
    assert RewardConfig().action_rate == Term(0.02)
    cfg = EnvConfig(num_envs=4, seed=5, termination_distance=None)
    env = TrackingEnv(cfg, embedded_library, "cpu")
    assert env.reward_terms[-2:] == ("action_rate", "hinge_speed")
    assert env.info["reward_terms"].shape[1] == len(env.reward_terms)
    previous = torch.zeros(4, sk.NUM_DOFS)
    saved = None
    for s in range(6):
        if s == 2:
            saved = env.state_dict()  # the action history is part of the env's state
        if s == 4:  # a reset clears it; a restored state brings it back
            env.reset()
            previous.zero_()
        actions = _random_actions(4, 300 + s)
        _, reward, *_ = env.step(actions)
        r, terms, *_, checked = ref.reward(ref.torch_state(env, previous), cfg.reward)
        assert checked == list(env.reward_terms)  # every term has a reference: nothing unchecked
        torch.testing.assert_close(env.info["reward_terms"], terms, atol=1e-5, rtol=1e-4)
        torch.testing.assert_close(reward, r, atol=1e-5, rtol=1e-4)
        assert (env.info["reward_terms"][:, -2:] < 0).all()
        previous = actions
    assert saved is not None and "previous_actions" in saved
    env.load_state_dict(saved)
    assert torch.equal(env.state_dict()["previous_actions"], saved["previous_actions"])
    assert saved["previous_actions"].abs().sum() > 0
    old = {k: v for k, v in saved.items() if k != "previous_actions"}  # saved before the history was kept
    env.load_state_dict(old)
    assert env.state_dict()["previous_actions"].abs().sum() == 0


def test_a_checkpoint_keeps_the_reward_it_was_trained_with(penalty_plugin):
    """A checkpoint saved before a term was registered loads it at weight 0 and says so in one line;
    its own terms keep their values, and --set can still turn the new one on."""
    from farm_warp.policy.files import load_checkpoint
    from farm_warp.training.checkpoint import checkpoint_config, reward_note
    from farm_warp.utils.configs import apply_overrides

    ckpt = load_checkpoint(Path(__file__).parents[1] / "checkpoints" / "base_fast.pt")
    cfg = checkpoint_config(ckpt)
    reward = cfg.env.reward
    assert reward.missing == ("action_rate", "hinge_speed")
    assert reward.action_rate == Term(0.0) and reward.hinge_speed == Term(0.0, cap=1e4)
    assert reward.pos == Term(0.5, 100.0)
    note = reward_note(cfg, "base_fast.pt")
    assert note is not None and "\n" not in note
    assert "base_fast.pt was trained without action_rate, hinge_speed: at weight 0" in note
    apply_overrides(cfg, ["env.reward.action_rate.weight=0.01"])
    assert cfg.env.reward.action_rate == Term(0.01)
    from farm_warp.training.config import TrainConfig
    from farm_warp.training.presets import make_config
    from farm_warp.utils.configs import from_dict, to_dict

    fresh = make_config("base", "small")
    again = from_dict(TrainConfig, to_dict(fresh))
    assert again == fresh and again.env.reward.missing == () and reward_note(again, "x") is None


def test_the_reference_state_has_zero_error_and_maximal_reward(embedded_library):
    env = TrackingEnv(EnvConfig(num_envs=4, reset_height_offset=0.0), embedded_library, "cpu")
    clips = torch.tensor([embedded_library.names.index(n) for n in ("walk", "run", "kick", "cartwheel")])
    env.reset(clips=clips, times=torch.tensor([0.0, 5 / 30, 10 / 30, 20 / 30]))
    reward, terminated, truncated, info = env.measure()
    assert info["mpjpe_g"].max() < 1e-5 and info["mpjpe_l"].max() < 1e-5
    terms = info["reward_terms"]
    cfg = env.config.reward
    for name in ("pos", "rot", "root_height"):
        column = env.reward_terms.index(name)
        torch.testing.assert_close(terms[:, column], torch.full((4,), cfg.terms()[name].weight))
    # velocities come from finite differences of positions vs of joint angles: equal to O(dt^2)
    shaped = [t.weight for t in cfg.terms().values() if t.scale is not None]
    assert reward.min() > sum(shaped) - 0.005
    assert not terminated.any() and not truncated.any()
    # The target offsets of a tracked state are the clip's own displacements to frames f + k, in
    # the heading frame of the root at f; the time feature is k dt (these clips are long enough).
    lib, first = embedded_library, torch.tensor([0, 5, 10, 20])
    for i, (c, f) in enumerate(zip(clips.tolist(), first.tolist(), strict=True)):
        start = int(lib.clip_start_np[c])
        pos = lib.frames["body_pos"][start : start + lib.clips[c].num_frames].double()
        root = lib.frames["body_quat"][start + f, 0].double()  # x, y, z, w
        x, y, z, w = root.tolist()
        yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))  # heading of the root's x axis
        rot = torch.tensor([[np.cos(yaw), np.sin(yaw), 0], [-np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
        for k in (1, 4, 15):
            offset = (pos[f + k] - pos[f]) @ rot.T  # world -> heading frame
            got = env.obs["targets"][i, k - 1, :-1].view(24, 18)[:, 0:3].double()
            torch.testing.assert_close(got, offset, atol=2e-5, rtol=1e-4)
            assert abs(float(env.obs["targets"][i, k - 1, -1]) - k / 30) < 1e-5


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
            w.reset(
                torch.tensor([2]),
                w.root_pos[2:3] + torch.tensor([[2.0, 0.0, 0.0]]),
                w.root_quat[2:3].clone(),
                w.joint_q[2:3].clone(),
            )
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
            _, r, *_, info = env.step(_random_actions(4, step))
            rewards.append(r.clone())
            clips.append(info["clip"].clone())
        runs.append((torch.stack(rewards), torch.stack(clips), env.obs["targets"].clone()))
    assert all(torch.equal(x, y) for x, y in zip(runs[0], runs[1], strict=True))
    assert not torch.equal(runs[0][1], runs[2][1]) or not torch.equal(runs[0][0], runs[2][0])


def test_a_deferred_action_check_counts_bad_steps_without_raising(embedded_library):
    env = TrackingEnv(EnvConfig(num_envs=3), embedded_library, "cpu", defer_action_check=True)
    bad = torch.zeros(3, sk.NUM_DOFS)
    bad[0, 2], bad[2, 5] = float("nan"), float("inf")
    env.step(bad)
    env.step(torch.zeros(3, sk.NUM_DOFS))
    env.step(bad)
    assert int(env.nonfinite_action_steps) == 4
    with pytest.raises(ValueError, match="shape"):  # shapes are still checked at once
        env.step(torch.zeros(3, 70))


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


def test_residual_targets_at_zero_action_replay_the_reference(embedded_library):
    """With residual targets, a = 0 makes the PD targets the reference's next hinge angles plus the
    velocity feed-forward (kd / kp) qd_ref: what the articulation receives, exactly."""
    cfg = EnvConfig(num_envs=3, residual_actions=True, seed=3)
    env = TrackingEnv(cfg, embedded_library, "cpu")
    env.step(torch.zeros(3, sk.NUM_DOFS))
    clips, times, speeds = env.info["clip"].clone(), env.info["time"].clone(), env.info["speed"].clone()
    before = env.art.joint_targets.clone()
    env.step(torch.zeros(3, sk.NUM_DOFS))
    lib = env.motions
    dofs = sk.dof_arrays()
    gain = torch.as_tensor(dofs["damping"] / dofs["stiffness"], dtype=torch.float32)
    for i in range(3):  # the episode each env was in when the step began
        c = int(clips[i])
        f = (float(times[i]) + env.dt * float(speeds[i])) * lib.clips[c].fps  # the next frame, fractional
        f0 = min(int(f), lib.clips[c].num_frames - 2)
        a = f - f0
        start = int(lib.clip_start_np[c])
        q = (1 - a) * lib.frames["joint_q"][start + f0] + a * lib.frames["joint_q"][start + f0 + 1]
        qd = ((1 - a) * lib.frames["joint_qd"][start + f0] + a * lib.frames["joint_qd"][start + f0 + 1]) * speeds[i]
        torch.testing.assert_close(env.art.joint_targets[i], q + gain * qd, atol=1e-4, rtol=1e-4)
    assert not torch.equal(before, env.art.joint_targets)


def test_the_reference_replay_tracks_the_asap_clips(asap_dir):
    """The untrained residual policy (a = 0) replays each real ASAP clip from its first frame. Over
    12 steps it stays close to the reference (measured on CPU: 23 mm mean, 35 mm on the worst clip,
    no body ever 0.25 m off). A regression in the data, the reset state, PD or the contacts shows here."""
    from farm_warp.motion.sources import load_motions

    lib = load_motions([str(asap_dir)], device="cpu", progress=False)
    n = lib.num_clips
    cfg = EnvConfig(num_envs=n, residual_actions=True, termination_distance=None, auto_reset=False, fixed_speed=1.0)
    env = TrackingEnv(cfg, lib, "cpu")
    env.reset(clips=torch.arange(n))
    errors, worst_body = [], torch.zeros(n)
    for _ in range(12):
        env.step(torch.zeros(n, sk.NUM_DOFS))
        errors.append(env.info["mpjpe_g"].clone())
        worst_body = torch.maximum(worst_body, env.info["max_body_error"])
    per_clip = torch.stack(errors).mean(0)
    assert float(per_clip.mean()) < 0.035, f"mean replay error {1000 * float(per_clip.mean()):.1f} mm"
    worst = int(per_clip.argmax())
    assert float(per_clip[worst]) < 0.05, (
        f"{lib.clips[worst].name}: replay error {1000 * float(per_clip[worst]):.1f} mm"
    )
    assert float(worst_body.max()) < 0.25, "a body drifted past the termination distance"


def test_the_speed_label_is_the_references_body_speed(embedded_library):
    """FARM's router label: the reference's mean body linear speed at the current frame, times
    the playback speed. Checked against finite differences of the clip's body positions (not a
    copy of the kernel), at reset and after a step that moves the humanoid off the reference
    (the simulated state must not leak into it)."""
    lib = embedded_library
    names = ["spin", "cartwheel", "walk", "run"]
    clips = torch.tensor([lib.names.index(n) for n in names])
    frames = torch.tensor([10, 20, 5, 8])
    speeds = torch.tensor([1.0, 2.0, 1.0, 2.0])  # integer frames before and after one step
    cfg = EnvConfig(num_envs=4, termination_distance=None, auto_reset=False)
    env = TrackingEnv(cfg, lib, "cpu")

    def expected(offset):
        out = []
        for c, f, v in zip(clips.tolist(), frames.tolist(), speeds.tolist(), strict=True):
            start, n = int(lib.clip_start_np[c]), int(lib.clip_frames_np[c])
            pos = lib.frames["body_pos"][start : start + n].numpy().astype(np.float64)
            vel = np.gradient(pos, 1.0 / lib.clips[c].fps, axis=0)
            out.append(v * np.linalg.norm(vel[f + int(offset * v)], axis=-1).mean())
        return torch.tensor(out, dtype=torch.float32)

    env.reset(clips=clips, times=frames / 30.0, speeds=speeds)
    torch.testing.assert_close(env.info["ref_body_speed"], expected(0), rtol=1e-4, atol=1e-4)
    env.step(_random_actions(4, 9, scale=1.0))
    assert env.info["mpjpe_g"].min() > 0.01, "the humanoids should be off their references"
    torch.testing.assert_close(env.info["ref_body_speed"], expected(1), rtol=1e-4, atol=1e-4)  # v counted once
