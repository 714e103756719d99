"""Contact buffers: lying on the ground fits training's buffers, a crumpled fall fits evaluation's."""

import numpy as np
import torch

from farm_warp import skeleton as sk
from farm_warp.env import EnvConfig, TrackingEnv
from farm_warp.evaluation.rollout import evaluation_env_config


def _overflow_bits():
    import mujoco_warp as mjw

    t = mjw.OverflowType
    return int(t.NEFC | t.BROADPHASE | t.NARROWPHASE)


def _run(env, actions, steps):
    """Steps with ``actions(step)``; returns the most contacts in one world, the most constraint rows
    in one world, and the overflow flags MuJoCo Warp raised (Newton clears them before every
    physics step, so they are read after each control step: its last substep's)."""
    d = env.art.engine.solver.mjw_data
    most_contacts = most_rows = flags = 0
    for s in range(steps):
        env.step(actions(s))
        flags |= int(np.bitwise_or.reduce(d.overflow.numpy()))
        k = min(int(d.nacon.numpy()[0]), d.naconmax)
        per_world = np.bincount(d.contact.worldid.numpy()[:k], minlength=env.num_envs)
        most_contacts = max(most_contacts, int(per_world.max()))
        most_rows = max(most_rows, int(d.nefc.numpy().max()))
    return most_contacts, most_rows, flags & _overflow_bits()


def test_lying_on_the_ground_fits_the_training_buffers(embedded_library):
    """The getup, roll and crawl clips lie on the ground: replayed there, no buffer overflows."""
    lib = embedded_library.select(["getup_faceup", "getup_facedown", "roll", "crawl"])
    cfg = EnvConfig(num_envs=16, residual_actions=True, termination_distance=None, auto_reset=False, fixed_speed=1.0)
    cfg.sim.physics = "mujoco_warp"  # MuJoCo Warp's fixed buffers (the GPU path)
    env = TrackingEnv(cfg, lib, "cpu")
    times = torch.tensor([0.0, 0.5, 1.0, 1.5]).repeat_interleave(4)
    env.reset(
        clips=torch.arange(16) % 4, times=torch.minimum(times, torch.as_tensor(lib.durations)[torch.arange(16) % 4])
    )
    contacts, rows, overflow = _run(env, lambda s: torch.zeros(16, sk.NUM_DOFS), 20)
    assert contacts >= 12, "the humanoids should be lying on the ground"
    assert overflow == 0 and contacts < cfg.sim.nconmax and rows < cfg.sim.njmax, (contacts, rows, overflow)


def test_a_crumpled_fall_fits_the_evaluation_buffers(embedded_library):
    """Random absolute targets crumple the humanoids onto the ground (the failed clips of an
    evaluation, which plays on after a fall): the evaluation env's buffers hold them. Which
    world crumples worst, and when, is chaotic (it changed with the CPU: 8 worlds x 60 steps
    stayed under 256 rows on one machine), so 16 worlds play 150 steps: measured 463 rows at most
    in one world, first above training's 256 at step 44."""
    n = 16
    cfg = evaluation_env_config(EnvConfig(), num_envs=n, speed=1.0)
    cfg.sim.physics = "mujoco_warp"
    env = TrackingEnv(cfg, embedded_library, "cpu")
    env.reset(clips=torch.arange(n) % embedded_library.num_clips)
    g = torch.Generator().manual_seed(0)
    contacts, rows, overflow = _run(env, lambda s: torch.rand(n, sk.NUM_DOFS, generator=g) * 2 - 1, 150)
    assert rows > EnvConfig().sim.njmax, f"no fall exceeded training's constraint rows ({rows} at most)"
    assert overflow == 0, f"overflow flags {overflow:#x} ({contacts} contacts, {rows} rows in one world)"
