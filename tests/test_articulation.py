"""The humanoid worlds on CPU: standing, collapsing, resets, zero-copy views, bad arguments."""

import numpy as np
import pytest
import torch
import warp as wp

from farm_warp import skeleton as sk
from farm_warp.articulation import HumanoidWorlds, SimConfig
from farm_warp.motion.fk import forward_kinematics

THREE_SECONDS = 90  # control steps at 30 Hz
PHYSICS = ["mujoco_warp", "mujoco_c"]  # MuJoCo Warp (the GPU path) and MuJoCo's C engine (the CPU default)


def _run(worlds: HumanoidWorlds, steps: int) -> torch.Tensor:
    heights = []
    for _ in range(steps):
        worlds.step()
        heights.append(worlds.root_pos[:, 2].clone())
    return torch.stack(heights)


@pytest.mark.parametrize("physics", PHYSICS)
def test_pd_holds_the_zero_pose_upright_for_three_seconds(physics):
    worlds = HumanoidWorlds(2, "cpu", SimConfig(physics=physics))
    z0 = worlds.root_pos[:, 2].clone()
    z = _run(worlds, THREE_SECONDS)
    assert torch.isfinite(z).all()
    assert (z - z0).abs().max() < 0.05
    # feet stay planted: no drift of the pelvis either
    assert worlds.root_pos[:, :2].abs().max() < 0.05


def test_without_gains_the_humanoid_collapses():
    worlds = HumanoidWorlds(1, "cpu", SimConfig(gain_scale=0.0))
    z = _run(worlds, THREE_SECONDS)
    assert z.min() < 0.5


def _random_actions(step: int, n: int) -> torch.Tensor:
    g = torch.Generator().manual_seed(1000 + step)
    return torch.rand(n, sk.NUM_DOFS, generator=g) * 0.4 - 0.2


def _snapshot(worlds: HumanoidWorlds, idx: list[int]) -> list[torch.Tensor]:
    return [
        t[idx].clone()
        for t in (
            worlds.joint_q,
            worlds.joint_qd,
            worlds.root_pos,
            worlds.root_quat,
            worlds.body_pos,
            worlds.body_quat,
            worlds.body_lin_vel,
            worlds.body_ang_vel,
        )
    ]


@pytest.mark.parametrize("physics", PHYSICS)
def test_resetting_a_subset_leaves_the_other_worlds_bit_identical(physics):
    a = HumanoidWorlds(3, "cpu", SimConfig(physics=physics))
    b = HumanoidWorlds(3, "cpu", SimConfig(physics=physics))
    q = torch.full((1, sk.NUM_DOFS), 0.1)
    for step in range(12):
        actions = _random_actions(step, 3)
        a.step(actions)
        b.step(actions)
        if step == 5:
            b.reset(
                torch.tensor([1]), torch.tensor([[0.5, 0.5, 1.2]]), torch.tensor([[0.0, 0.0, 0.3826834, 0.9238795]]), q
            )
            # the reset world is exactly where it was put
            pos, _ = forward_kinematics(
                torch.tensor([[0.5, 0.5, 1.2]]), torch.tensor([[0.0, 0.0, 0.3826834, 0.9238795]]), q
            )
            assert torch.allclose(b.body_pos[1], pos[0], atol=1e-5)
            assert torch.equal(b.joint_qd[1], torch.zeros(sk.NUM_DOFS))
    for x, y in zip(_snapshot(a, [0, 2]), _snapshot(b, [0, 2]), strict=True):
        assert torch.equal(x, y)
    assert not torch.equal(a.body_pos[1], b.body_pos[1])


@pytest.mark.parametrize("physics", PHYSICS)
def test_reset_applies_forward_kinematics_and_velocities(physics):
    worlds = HumanoidWorlds(2, "cpu", SimConfig(physics=physics))
    g = torch.Generator().manual_seed(3)
    q = torch.rand(2, sk.NUM_DOFS, generator=g) - 0.5
    root_quat = torch.nn.functional.normalize(torch.randn(2, 4, generator=g), dim=-1)
    root_pos = torch.tensor([[0.0, 0.0, 1.0], [1.0, 2.0, 1.5]])
    lin = torch.tensor([[1.0, 0.0, 0.0], [0.0, -2.0, 0.5]])
    ang = torch.tensor([[0.0, 0.0, 1.0], [0.3, 0.0, 0.0]])
    qd = torch.rand(2, sk.NUM_DOFS, generator=g)
    worlds.reset(torch.tensor([True, True]), root_pos, root_quat, q, lin, ang, qd)
    pos, quat = forward_kinematics(root_pos.double(), root_quat.double(), q.double())
    assert torch.allclose(worlds.body_pos.double(), pos, atol=1e-5)
    assert torch.allclose(
        (worlds.body_quat.double() * quat).sum(-1).abs(), torch.ones(2, 24, dtype=torch.float64), atol=1e-5
    )
    assert torch.allclose(worlds.root_lin_vel, lin, atol=1e-5)  # origin velocity, not the COM's
    assert torch.allclose(worlds.root_ang_vel, ang)
    assert torch.equal(worlds.joint_qd, qd)


@pytest.mark.parametrize("physics", PHYSICS)
def test_torch_views_share_memory_with_warp(physics):
    worlds = HumanoidWorlds(2, "cpu", SimConfig(use_graph=False, physics=physics))
    worlds.joint_q[1, 4] = 0.25
    assert worlds.state_0.joint_q.numpy()[76 + 7 + 4] == np.float32(0.25)
    worlds.actions[0, 2] = 0.5
    assert worlds._actions.numpy()[0, 2] == np.float32(0.5)
    assert worlds.body_pos.data_ptr() == wp.to_torch(worlds.state_0.body_q).data_ptr()
    # the views survive stepping (the double buffer ends each control step where it started)
    ptr = worlds.joint_q.data_ptr()
    worlds.step()
    assert wp.to_torch(worlds.state_0.joint_q).data_ptr() + 7 * 4 == ptr


def test_bad_arguments_raise_clear_errors():
    with pytest.raises(ValueError, match="unknown device"):
        HumanoidWorlds(1, "tpu")
    with pytest.raises(ValueError, match="num_worlds"):
        HumanoidWorlds(0, "cpu")
    with pytest.raises(ValueError, match="substeps"):
        HumanoidWorlds(1, "cpu", SimConfig(substeps=3))
    worlds = HumanoidWorlds(2, "cpu", SimConfig(use_graph=False))
    with pytest.raises(ValueError, match=r"shape \(2, 69\)"):
        worlds.step(torch.zeros(2, 68))
    with pytest.raises(ValueError, match="env ids"):
        worlds.reset(torch.tensor([5]), torch.zeros(1, 3), torch.tensor([[0, 0, 0, 1.0]]), torch.zeros(1, 69))
    with pytest.raises(ValueError, match="root_pos must have shape"):
        worlds.reset(torch.tensor([0]), torch.zeros(2, 3), torch.tensor([[0, 0, 0, 1.0]]), torch.zeros(1, 69))


@pytest.mark.parametrize("physics", PHYSICS)
def test_nan_actions_hold_targets_and_never_reach_the_solver(physics):
    worlds = HumanoidWorlds(2, "cpu", SimConfig(physics=physics))
    actions = torch.zeros(2, sk.NUM_DOFS)
    actions[1, :] = float("nan")
    for _ in range(10):
        worlds.step(actions)
    assert torch.isfinite(worlds.joint_q).all()
    assert torch.equal(worlds.joint_targets[1], torch.zeros(sk.NUM_DOFS))
