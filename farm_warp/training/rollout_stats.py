"""What one rollout reports: sums kept on the device step by step (training/device_sums.py) and
read in one host sync, as the log's train/*, tracking/*, episode/*, reward/<term>, the actor's
routing shares and the start bins' statistics."""

from __future__ import annotations

import torch

from farm_warp.training.device_sums import DeviceSums, Totals
from farm_warp.utils.distributed import SINGLE, Dist


class RolloutStats:
    """The running episode returns of the envs (kept in checkpoints, so a resumed run reports
    as an uncut one) and one rollout's sums at a time: ``begin``, ``step`` per env step, ``end``."""

    def __init__(
        self,
        num_envs: int,
        device: torch.device,
        reward_terms: tuple[str, ...],
        routes: int = 0,
        route_name: str = "route",
        dist: Dist = SINGLE,
    ):
        self.reward_terms = reward_terms
        self.routes, self.route_name = routes, route_name
        self.dist = dist
        self.episode_return = torch.zeros(num_envs, device=device)
        self.num_envs = num_envs
        self._sums = DeviceSums()
        self._steps = 0

    def begin(self) -> None:
        self._sums = DeviceSums()
        self._steps = 0

    def step(self, reward, terminated, truncated, info: dict, route: torch.Tensor | None = None) -> None:
        """One env step's outcome (the env's outputs; ``route``: the actor's per-env routing choice)."""
        sums = self._sums
        done = terminated | truncated
        done_f = done.float()
        self.episode_return += reward
        sums.add("reward", reward.sum())
        sums.add("terms", info["reward_terms"].sum(0))
        mpjpe = info["mpjpe_g"]  # NaN where the physics lost a state (terminated, reset at once)
        sums.add("mpjpe", mpjpe.nansum())
        sums.add("mpjpe_envs", torch.isfinite(mpjpe).float().sum())
        sums.add("done", done_f.sum())
        sums.add("success", (truncated & done).float().sum())
        sums.add("length", (info["episode_length"].float() * done_f).sum())
        sums.add("return", (self.episode_return * done_f).sum())
        if self.routes and route is not None:
            sums.add("routes", torch.bincount(route, minlength=self.routes))
        self.episode_return *= 1.0 - done_f
        self._steps += 1

    def end(self, extra: dict[str, torch.Tensor] | None = None) -> tuple[dict[str, float], Totals]:
        """The rollout's values over every rank (one host sync), and the totals of ``extra``
        device sums read in the same transfer."""
        for name, value in (extra or {}).items():
            self._sums.add(name, value)
        totals = self._sums.read(self.dist)
        n = float(self._steps * self.num_envs * self.dist.world_size)
        episodes = max(totals["done"], 1.0)
        values = {
            "train/reward": totals["reward"] / n,
            "tracking/mpjpe_g_mm": 1000 * totals["mpjpe"] / max(totals["mpjpe_envs"], 1.0),
            "physics/lost_states": n - totals["mpjpe_envs"],  # env-steps whose state became NaN
            "episode/count": totals["done"],
            "episode/length": totals["length"] / episodes,
            "episode/success": totals["success"] / episodes,
            "episode/return": totals["return"] / episodes,
        }
        for name, v in zip(self.reward_terms, totals.vector("terms"), strict=True):
            values[f"reward/{name}"] = v / n
        if "routes" in totals:
            for k, count in enumerate(totals.vector("routes")):
                values[f"{self.route_name}_{k}"] = count / n
        return values, totals
