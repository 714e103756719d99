"""GAE and each PPO loss term against hand computation."""

import math

import torch

from farm_warp.ppo import losses


def test_gae_by_hand():
    # T = 3, one env; the episode ends after step 1 (index 1).
    r = torch.tensor([[1.0], [2.0], [3.0]])
    v = torch.tensor([[0.5], [0.4], [0.3]])
    d = torch.tensor([[0.0], [1.0], [0.0]])
    last = torch.tensor([0.2])
    g, lam = 0.9, 0.8
    d2 = 3.0 + g * 0.2 - 0.3  # step 2 bootstraps from the last value
    d1 = 2.0 - 0.4  # step 1 ends its episode: no bootstrap
    d0 = 1.0 + g * 0.4 - 0.5
    a2 = d2
    a1 = d1
    a0 = d0 + g * lam * a1
    adv, ret = losses.gae(r, v, d, last, g, lam)
    torch.testing.assert_close(adv[:, 0], torch.tensor([a0, a1, a2]))
    torch.testing.assert_close(ret[:, 0], torch.tensor([a0 + 0.5, a1 + 0.4, a2 + 0.3]))


def test_truncation_bootstrap_by_hand():
    r = torch.tensor([1.0, 1.0])
    v = torch.tensor([2.0, 3.0])
    out = losses.bootstrap_truncations(r, v, torch.tensor([True, False]), 0.9)
    torch.testing.assert_close(out, torch.tensor([1.0 + 0.9 * 2.0, 1.0]))


def test_clipped_surrogate_by_hand():
    old = torch.log(torch.tensor([0.5, 0.5, 0.5]))
    new = torch.log(torch.tensor([0.75, 0.55, 0.25]))  # ratios 1.5, 1.1, 0.5
    adv = torch.tensor([1.0, -2.0, -1.0])
    loss, frac = losses.surrogate_loss(new, old, adv, clip=0.2)
    # min(r A, clip(r) A): 1.5*1 vs 1.2*1 -> 1.2; 1.1*-2 vs 1.1*-2 -> -2.2; 0.5*-1 vs 0.8*-1 -> -0.8
    assert math.isclose(float(loss), -(1.2 - 2.2 - 0.8) / 3, rel_tol=1e-6)
    assert math.isclose(float(frac), 2 / 3, rel_tol=1e-6)


def test_clipped_value_loss_by_hand():
    v = torch.tensor([1.0, 0.0])
    old = torch.tensor([0.5, 0.1])
    ret = torch.tensor([2.0, 0.0])
    # sample 0: unclipped (1-2)^2 = 1; clipped 0.5+0.2=0.7 -> (0.7-2)^2 = 1.69; max 1.69
    # sample 1: unclipped 0; clipped 0.1-0.1=0.0 -> 0; max 0
    assert math.isclose(float(losses.value_loss(v, old, ret, 0.2)), 0.5 * (1.69 + 0.0) / 2, rel_tol=1e-6)


def test_advantage_normalisation():
    a = losses.normalize_advantages(torch.tensor([1.0, 2.0, 3.0, 4.0]))
    assert abs(float(a.mean())) < 1e-6 and math.isclose(float(a.std()), 1.0, rel_tol=1e-5)
