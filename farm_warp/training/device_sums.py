"""Named sums kept on the device during a rollout and read back in one host sync."""

from __future__ import annotations

import torch

from farm_warp.utils.distributed import SINGLE, Dist


class Totals:
    """What ``DeviceSums.read`` returns: ``totals[name]`` for a scalar sum, ``vector(name)``
    for a vector's."""

    def __init__(self, sums: dict[str, list[float]]) -> None:
        self._sums = sums

    def __contains__(self, name: str) -> bool:
        return name in self._sums

    def __getitem__(self, name: str) -> float:
        (value,) = self._sums[name]
        return value

    def vector(self, name: str) -> list[float]:
        return self._sums[name]


class DeviceSums:
    """``add(name, tensor)`` accumulates (scalars or fixed-size vectors); ``read`` sums them over
    every rank and returns them as :class:`Totals`, with one transfer to the host."""

    def __init__(self) -> None:
        self._sums: dict[str, torch.Tensor] = {}

    def add(self, name: str, value: torch.Tensor) -> None:
        value = value.detach().float().reshape(-1)
        if name in self._sums:
            self._sums[name] += value
        else:
            self._sums[name] = value.clone()

    def read(self, dist: Dist = SINGLE) -> Totals:
        if not self._sums:
            return Totals({})
        names = list(self._sums)
        flat = dist.all_reduce_sum(torch.cat([self._sums[k] for k in names])).tolist()
        out: dict[str, list[float]] = {}
        i = 0
        for name in names:
            n = self._sums[name].numel()
            out[name] = flat[i : i + n]
            i += n
        return Totals(out)
