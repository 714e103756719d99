"""MuJoCo's C engine as the worlds' physics (SimConfig.physics = "mujoco_c") against MuJoCo Warp:
the state conversion against MuJoCo's own kinematics, the same trajectories, torques and resets."""

import mujoco
import numpy as np
import pytest
import torch

from farm_warp import skeleton as sk
from farm_warp.articulation import HumanoidWorlds, SimConfig
from farm_warp.articulation.config import resolve_physics
from farm_warp.articulation.humanoid import COORDS_PER_WORLD, DOFS_PER_WORLD


def _pair(n: int, **kw) -> tuple[HumanoidWorlds, HumanoidWorlds]:
    warp = HumanoidWorlds(n, "cpu", SimConfig(physics="mujoco_warp", **kw))
    c = HumanoidWorlds(n, "cpu", SimConfig(physics="mujoco_c", cpu_threads=2, **kw))
    return warp, c


def _random_states(n: int, seed: int) -> tuple[torch.Tensor, ...]:
    g = torch.Generator().manual_seed(seed)
    root = torch.randn(n, 3, generator=g) * 0.3 + torch.tensor([0.0, 0.0, 1.2])
    quat = torch.nn.functional.normalize(torch.randn(n, 4, generator=g), dim=1)
    q = (torch.rand(n, sk.NUM_DOFS, generator=g) - 0.5) * 0.4  # no deep self-penetration (below)
    lin, ang = torch.randn(n, 3, generator=g), torch.randn(n, 3, generator=g)
    qd = torch.randn(n, sk.NUM_DOFS, generator=g)
    return root, quat, q, lin, ang, qd


def _actions(step: int, n: int) -> torch.Tensor:
    g = torch.Generator().manual_seed(500 + step)
    return (torch.rand(n, sk.NUM_DOFS, generator=g) * 2 - 1) * 0.3


def test_state_conversion_matches_mujoco_kinematics():
    """Newton's state as MuJoCo's qpos / qvel gives, through MuJoCo's own kinematics, the body
    poses and velocities Newton's FK gives; and MuJoCo's state converts back unchanged."""
    n = 3
    worlds = HumanoidWorlds(n, "cpu", SimConfig(physics="mujoco_c", cpu_threads=1))
    worlds.reset(torch.arange(n), *_random_states(n, 1))
    c = worlds.engine.stepper
    s0 = worlds.state_0
    c.load(s0.joint_q, s0.joint_qd, worlds.root_com, COORDS_PER_WORLD, DOFS_PER_WORLD)
    m, d = c.mj_model, mujoco.MjData(c.mj_model)
    full = mujoco.mjtState.mjSTATE_FULLPHYSICS.value
    body_qd = worlds.state_0.body_qd.numpy().reshape(n, sk.NUM_BODIES, 6)
    for w in range(n):
        mujoco.mj_setState(m, d, c.initial.numpy()[w], full)
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_comVel(m, d)
        np.testing.assert_allclose(d.xpos[1:], worlds.body_pos[w].numpy(), atol=2e-6)
        xquat = d.xquat[1:][:, [1, 2, 3, 0]]  # w, x, y, z -> x, y, z, w
        assert np.abs(np.abs((xquat * worlds.body_quat[w].numpy()).sum(1)) - 1).max() < 1e-6
        for b in range(1, m.nbody):  # (angular, linear) at the body's centre of mass, world frame
            vel = np.zeros(6)
            mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, b, vel, 0)
            np.testing.assert_allclose(vel[:3], worlds.body_ang_vel[w, b - 1].numpy(), atol=1e-5)
            np.testing.assert_allclose(vel[3:], body_qd[w, b - 1, :3], atol=1e-5)
    before = (worlds.joint_q.clone(), worlds.joint_qd.clone(), worlds.root_pos.clone(), worlds.root_quat.clone())
    c.states.numpy()[:, 0] = c.initial.numpy()
    c.store(0, s0.joint_q, s0.joint_qd, worlds.root_com, COORDS_PER_WORLD, DOFS_PER_WORLD)
    after = (worlds.joint_q, worlds.joint_qd, worlds.root_pos, worlds.root_quat)
    for x, y in zip(before, after, strict=True):
        torch.testing.assert_close(x, y, atol=1e-6, rtol=0)


def test_one_control_step_gives_the_same_bodies_and_torques():
    """From the same random states (in the air and tumbling) and actions, one control step on
    both engines: every body within 1e-4 m, the PD torques and the power the reward reads alike."""
    n = 4
    warp, c = _pair(n)
    for worlds in (warp, c):
        worlds.reset(torch.arange(n), *_random_states(n, 2))
        worlds.step(_actions(0, n))
    assert (warp.body_pos - c.body_pos).abs().max() < 1e-4
    assert (warp.body_quat - c.body_quat).abs().max() < 1e-4
    assert (warp.body_lin_vel - c.body_lin_vel).abs().max() < 1e-3
    assert (warp.body_ang_vel - c.body_ang_vel).abs().max() < 1e-3
    torch.testing.assert_close(c.joint_targets, warp.joint_targets)
    assert (warp.torques - c.torques).abs().max() < 0.05  # N m, of torques up to ~500
    torch.testing.assert_close(c.power, warp.power, rtol=1e-3, atol=0.1)


def test_pd_holding_a_standing_pose_agrees_for_ten_steps():
    """PD holding a pose near the zero pose, feet on the ground. (Random leg targets would cross
    the feet: box-box contacts between the feet are where the two engines' collision code
    differs, docs/results.md.)"""
    n = 2
    warp, c = _pair(n)
    hold = torch.full((n, sk.NUM_DOFS), 0.02)
    hold[1] = -0.02
    for step in range(10):
        actions = hold
        warp.step(actions)
        c.step(actions)
        assert (warp.joint_q - c.joint_q).abs().max() < 1e-3, step
    assert (warp.root_pos - c.root_pos).abs().max() < 1e-3
    assert (c.root_pos[:, 2] > 0.8).all()  # standing on the ground: contacts hold on both


def test_resetting_a_subset_gives_the_same_states_on_both_engines():
    n = 3
    warp, c = _pair(n)
    root, quat, q, lin, ang, qd = _random_states(2, 3)
    hold = torch.full((n, sk.NUM_DOFS), 0.02)
    for step in range(6):
        for worlds in (warp, c):
            worlds.step(hold)
            if step == 2:
                worlds.reset(torch.tensor([0, 2]), root, quat, q, lin, ang, qd)
        if step == 2:  # just reset: exactly the state given, body poses by the same FK
            for x, y in ((warp.joint_q, c.joint_q), (warp.body_pos, c.body_pos), (warp.body_lin_vel, c.body_lin_vel)):
                torch.testing.assert_close(x[[0, 2]], y[[0, 2]], atol=1e-6, rtol=0)
    assert (warp.body_pos - c.body_pos).abs().max() < 1e-3


def test_c_engine_resumes_from_its_persistent_state_bit_exactly():
    """What persistent_arrays holds is everything the next step depends on: a copy restored
    into other worlds continues bit for bit."""
    n = 2
    a = HumanoidWorlds(n, "cpu", SimConfig(physics="mujoco_c", cpu_threads=2))
    b = HumanoidWorlds(n, "cpu", SimConfig(physics="mujoco_c", cpu_threads=1))
    for step in range(3):
        a.step(_actions(step, n))
    saved = {k: v.numpy().copy() for k, v in a.persistent_arrays().items()}
    assert "qacc_warmstart" not in saved
    for k, v in b.persistent_arrays().items():
        v.assign(saved[k])
    for step in range(3, 6):
        a.step(_actions(step, n))
        b.step(_actions(step, n))
    assert torch.equal(a.body_pos, b.body_pos) and torch.equal(a.joint_qd, b.joint_qd)


def test_explicit_pd_applies_the_same_torques_on_both_engines():
    n = 2
    warp, c = _pair(n, pd_mode="explicit", gain_scale=0.1)  # explicit damping diverges within steps
    warp.step(_actions(0, n))
    c.step(_actions(0, n))
    assert (warp.body_pos - c.body_pos).abs().max() < 1e-4
    assert (warp.torques - c.torques).abs().max() < 0.05


def test_c_engine_is_refused_by_name_where_it_cannot_run():
    with pytest.raises(ValueError, match="physics must be one of auto, mujoco_warp, mujoco_c"):
        SimConfig(physics="bullet").validate()
    with pytest.raises(ValueError, match="cpu_threads"):
        SimConfig(cpu_threads=-1).validate()
    with pytest.raises(ValueError, match="'mujoco_c' .* does not run on cuda; use 'mujoco_warp'"):
        resolve_physics("mujoco_c", on_cuda=True)
    assert resolve_physics("auto", on_cuda=True) == "mujoco_warp" and resolve_physics("auto", False) == "mujoco_c"
    if torch.cuda.is_available():
        with pytest.raises(ValueError, match="does not run on cuda"):
            HumanoidWorlds(1, "cuda", SimConfig(physics="mujoco_c"))


@pytest.mark.parametrize("pd_mode", ["implicit", "explicit"])
def test_the_c_engine_step_replays_graphs_around_its_rollouts(embedded_library, pd_mode):
    """On the C engine an env step is Warp CPU graphs with the rollouts between them (one rollout
    a step with position actuators, one a substep with explicit torques), and it gives what the
    same launches give uncaptured, bit for bit."""
    from farm_warp.env import EnvConfig, TrackingEnv

    steps = 6 if pd_mode == "implicit" else 1  # explicit PD diverges after a step (docs/recipe.md)
    runs, graphs = [], []
    for use_graph in (True, False):
        cfg = EnvConfig(num_envs=3, seed=4)
        cfg.sim.physics, cfg.sim.use_graph, cfg.sim.pd_mode, cfg.sim.cpu_threads = "mujoco_c", use_graph, pd_mode, 1
        env = TrackingEnv(cfg, embedded_library, "cpu")
        out = []
        for s in range(steps):
            obs, reward, *_ = env.step(_actions(s, 3))
            out.append((reward.clone(), obs["self"].clone(), env.art.joint_q.clone()))
        runs.append(out)
        graphs.append(env._step_graph.graphs)  # white-box: how the step was cut
    rollouts = 1 if pd_mode == "implicit" else SimConfig().substeps
    assert graphs == [rollouts + 1, 0]
    for captured, plain in zip(*runs, strict=True):
        for a, b in zip(captured, plain, strict=True):
            assert torch.equal(a, b)
