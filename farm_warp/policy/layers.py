"""Building blocks: MLPs, running normalisers."""

from __future__ import annotations

from typing import cast

import torch
from torch import nn


def mlp(inputs: int, hidden: tuple[int, ...], outputs: int) -> nn.Sequential:
    """Linear layers with ReLU between them (none after the last)."""
    layers: list[nn.Module] = []
    width = inputs
    for h in hidden:
        layers += [nn.Linear(width, h), nn.ReLU()]
        width = h
    layers.append(nn.Linear(width, outputs))
    return nn.Sequential(*layers)


class RunningNorm(nn.Module):
    """Running mean / variance over a batch's leading dimensions (Chan's parallel update).

    ``update`` is called on rollout data while the statistics are being learned; the
    buffers live in the state dict, so a checkpoint carries them."""

    mean: torch.Tensor
    var: torch.Tensor
    count: torch.Tensor

    def __init__(self, shape: tuple[int, ...], clip: float = 5.0, eps: float = 1e-5):
        super().__init__()
        self.register_buffer("mean", torch.zeros(shape))
        self.register_buffer("var", torch.ones(shape))
        self.register_buffer("count", torch.tensor(eps, dtype=torch.float64))
        self.clip = clip
        self.eps = eps

    @torch.no_grad()
    def update(self, x: torch.Tensor, dist=None, chunk_elements: int = 2**25) -> None:
        """Merge the statistics of batch ``x`` (over all ranks when ``dist`` is given). The sums are
        taken in float64 a chunk of rows at a time (``chunk_elements`` values, 256 MB in float64):
        a whole rollout's targets in float64, and their squares, would take 54 GB at 16384 envs."""
        x = x.reshape(-1, *self.mean.shape)
        k = self.mean.numel()
        moments = torch.zeros(1 + 2 * k, dtype=torch.float64, device=x.device)
        moments[0] = float(x.shape[0])
        for part in x.split(max(chunk_elements // max(k, 1), 1)):
            part = part.double()
            moments[1 : 1 + k] += part.sum(0).reshape(-1)
            moments[1 + k :] += part.pow(2).sum(0).reshape(-1)
        if dist is not None:
            dist.all_reduce_sum(moments)
        n = moments[0]
        if n <= 0:
            return
        mean = (moments[1 : 1 + k] / n).reshape(self.mean.shape)
        var = (moments[1 + k :] / n).reshape(self.mean.shape) - mean.pow(2)
        total = self.count + n
        a, b = self.count / total, n / total
        delta = mean - self.mean.double()
        self.var.copy_((self.var.double() * a + var.clamp_min(0) * b + delta.pow(2) * a * b).float())
        self.mean.copy_((self.mean.double() + delta * b).float())
        self.count.copy_(total)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return ((x - self.mean) / torch.sqrt(self.var + self.eps)).clamp(-self.clip, self.clip)

    def denormalize(self, x: torch.Tensor) -> torch.Tensor:
        return x * torch.sqrt(self.var + self.eps) + self.mean


class Normalizers(nn.ModuleDict):
    """Running normalisers by observation key: a ModuleDict that says what it holds."""

    def __getitem__(self, key: str) -> RunningNorm:
        return cast(RunningNorm, super().__getitem__(key))
