"""PPO's pieces as pure functions (each tested against a hand computation)."""

from __future__ import annotations

import torch


def bootstrap_truncations(rewards: torch.Tensor, values: torch.Tensor, truncated: torch.Tensor, gamma: float):
    """An episode cut by a time limit would have continued: add gamma * V(s_t) to its last reward.

    ``values`` are V(s_t) of the state the last action was taken from (the env returns the
    next episode's first observation, so the cut state's successor is not available)."""
    return rewards + gamma * values * truncated.to(rewards.dtype)


def gae(
    rewards: torch.Tensor,
    values: torch.Tensor,
    dones: torch.Tensor,
    last_values: torch.Tensor,
    gamma: float,
    lam: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Generalised advantage estimation over (T, N) rollouts; ``dones`` end episodes after step t.

    Returns advantages and returns (advantages + values)."""
    horizon = rewards.shape[0]
    advantages = torch.zeros_like(rewards)
    running = torch.zeros_like(last_values)
    next_values = last_values
    for t in reversed(range(horizon)):
        alive = 1.0 - dones[t].to(rewards.dtype)
        delta = rewards[t] + gamma * next_values * alive - values[t]
        running = delta + gamma * lam * alive * running
        advantages[t] = running
        next_values = values[t]
    return advantages, advantages + values


def surrogate_loss(log_prob: torch.Tensor, old_log_prob: torch.Tensor, advantages: torch.Tensor, clip: float):
    """Clipped policy objective (to minimise), and the fraction of samples that were clipped."""
    ratio = torch.exp(log_prob - old_log_prob)
    unclipped = ratio * advantages
    clipped = ratio.clamp(1.0 - clip, 1.0 + clip) * advantages
    loss = -torch.min(unclipped, clipped).mean()
    clip_fraction = ((ratio - 1.0).abs() > clip).float().mean()
    return loss, clip_fraction


def value_loss(values: torch.Tensor, old_values: torch.Tensor, returns: torch.Tensor, clip: float) -> torch.Tensor:
    """Clipped value loss: 0.5 * mean(max((v - R)^2, (v_old + clip(v - v_old) - R)^2))."""
    clipped = old_values + (values - old_values).clamp(-clip, clip)
    return 0.5 * torch.max((values - returns).pow(2), (clipped - returns).pow(2)).mean()


def bounds_loss(pre_tanh: torch.Tensor, bound: float = 1.0) -> torch.Tensor:
    """ProtoMotions' bounds loss: squared excess of the pre-tanh means beyond +-bound (keeps
    tanh out of saturation, where the means stop responding to gradients)."""
    pre = pre_tanh.float()
    return ((pre - bound).clamp_min(0).pow(2) + (pre + bound).clamp_max(0).pow(2)).sum(-1).mean()


def normalize_advantages(advantages: torch.Tensor, eps: float = 1e-8) -> torch.Tensor:
    return (advantages - advantages.mean()) / (advantages.std() + eps)
