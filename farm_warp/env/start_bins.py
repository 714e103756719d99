"""Failure-weighted episode starts within clips.

Each clip is cut into bins of ``StartBinsConfig.seconds``. During rollouts the env counts, per
bin and on the device, how many episodes entered it and how many failed (terminated) in it
(``kernels/episodes.count_bin_events``). Once per iteration :meth:`StartBins.update` folds the
counts into exponential moving averages (their ratio is a bin's failure rate, also when an
episode enters a bin in one rollout and fails in the next) and redraws the start distribution: a
clip's starts fall in its bins in proportion to their averaged failure rate (each bin also
drawing ``lookback`` of the next bin's, since what makes an episode fail comes before the
failure), mixed with a uniform floor. The clip itself is still drawn by the clip weights.
BeyondMimic samples its start times the same way (per-bin failure EMA, uniform floor).
"""

from __future__ import annotations

import math

import numpy as np
import torch
import warp as wp

from farm_warp.env.config import StartBinsConfig

TOP_SHARE = 0.1  # the logged share of starts that go to the top 10% of bins


class StartBins:
    def __init__(
        self, cfg: StartBinsConfig, durations: np.ndarray, start_margin: float, num_envs: int, device: wp.Device
    ):
        cfg.validate()
        self.cfg = cfg
        durations = np.asarray(durations, dtype=np.float64)
        # Bins that hold some of the clip; starts come from those that begin before the margin.
        counts = np.maximum(np.ceil(durations / cfg.seconds - 1e-9).astype(np.int64), 1)
        starts = np.clip(np.ceil(np.maximum(durations - start_margin, 0.0) / cfg.seconds - 1e-9), 1, counts)
        offset = np.concatenate([[0], np.cumsum(counts)]).astype(np.int32)
        self.num_bins = int(offset[-1])
        self.num_clips = len(durations)
        self.offset: wp.array = wp.array(offset, dtype=wp.int32, device=device)
        self.cdf = wp.zeros(self.num_bins, dtype=float, device=device)
        # Moving averages of each bin's entries and failures per rollout: their ratio is the bin's
        # failure rate, also where an episode enters in one rollout and fails in the next.
        self.entry_ema = wp.zeros(self.num_bins, dtype=float, device=device)
        self.failure_ema = wp.zeros(self.num_bins, dtype=float, device=device)
        self.entries = wp.zeros(self.num_bins, dtype=float, device=device)
        self.failures = wp.zeros(self.num_bins, dtype=float, device=device)
        self.env_bin = wp.full(num_envs, -1, dtype=wp.int32, device=device)
        dev = torch.device(wp.device_to_torch(device))
        clip = np.repeat(np.arange(self.num_clips), counts)
        local = np.arange(self.num_bins) - offset[clip]
        self._clip = torch.as_tensor(clip, device=dev)
        self._valid = torch.as_tensor(local < starts[clip], device=dev)
        self._has_next = torch.as_tensor(local < counts[clip] - 1, device=dev)
        self._next = torch.as_tensor(np.minimum(np.arange(self.num_bins) + 1, self.num_bins - 1), device=dev)
        self._first = torch.as_tensor(offset[:-1], dtype=torch.long, device=dev)
        self._counts = torch.as_tensor(counts, dtype=torch.long, device=dev)
        self._num_starts = torch.as_tensor(starts, dtype=torch.float64, device=dev)
        # The last start bin of each clip closes its cumulative distribution at 1 (with margin).
        self._closing = torch.as_tensor(local >= starts[clip] - 1, device=dev)
        self._top = max(1, math.ceil(TOP_SHARE * int(starts.sum())))
        self._clip_prob = torch.full((self.num_clips,), 1.0 / self.num_clips, dtype=torch.float64, device=dev)
        self.stats = torch.zeros(2, device=dev)  # entropy (nats), share of starts in the top 10% of bins
        self.refresh()

    @property
    def arrays(self) -> dict[str, wp.array]:
        """The state a rollout changes and a resumed run needs."""
        return {
            "entry_ema": self.entry_ema,
            "failure_ema": self.failure_ema,
            "entries": self.entries,
            "failures": self.failures,
            "env_bin": self.env_bin,
        }

    def set_clip_probabilities(self, probabilities: np.ndarray) -> None:
        self._clip_prob.copy_(torch.as_tensor(probabilities, dtype=torch.float64))
        self.refresh()

    def update(self) -> None:
        """After a rollout: fold the bins' entry and failure counts into their averages, clear the
        counts and redraw the start distribution (device work only, no host sync)."""
        t = wp.to_torch
        a = self.cfg.ema
        for ema, count in ((t(self.entry_ema), t(self.entries)), (t(self.failure_ema), t(self.failures))):
            ema.mul_(1.0 - a).add_(a * count)
            count.zero_()
        self.refresh()

    def failure_rates(self) -> torch.Tensor:
        """Per bin: averaged failures over averaged entries (0 where no episode entered yet), at most
        1 (a failure averaged in a rollout after its entry's can outweigh it for a while)."""
        entries = wp.to_torch(self.entry_ema).double()
        failures = wp.to_torch(self.failure_ema).double()
        return torch.where(entries > 0, failures / entries.clamp_min(1e-12), 0.0).clamp_max(1.0)

    def probabilities(self) -> torch.Tensor:
        """P(bin | its clip) for every bin (float64; zero for bins too late to start in)."""
        rate = self.failure_rates()
        weight = rate + self.cfg.lookback * torch.where(self._has_next, rate[self._next], 0.0)
        weight = torch.where(self._valid, weight, 0.0)
        # Per-clip sums from one cumulative sum (ordered, so the same on every device and run).
        running = torch.cumsum(weight, 0)
        last = self._first + self._counts - 1
        per_clip = running[last] - torch.where(self._first > 0, running[(self._first - 1).clamp_min(0)], 0.0)
        uniform = 1.0 / self._num_starts[self._clip]
        total = per_clip[self._clip]
        failing = torch.where(total > 0, weight / total.clamp_min(1e-300), uniform)
        floor = self.cfg.uniform_floor
        return torch.where(self._valid, floor * uniform + (1.0 - floor) * failing, 0.0)

    def refresh(self) -> None:
        """The sampling kernel's per-clip cumulative distribution and the logged statistics."""
        p = self.probabilities()
        running = torch.cumsum(p, 0)
        before = torch.where(self._first > 0, running[(self._first - 1).clamp_min(0)], 0.0)
        cdf = running - before[self._clip]
        cdf = torch.where(self._closing, 1.0 + 1e-6, cdf)  # u in [0, 1) always lands in a start bin
        wp.to_torch(self.cdf).copy_(cdf.float())
        joint = p * self._clip_prob[self._clip]
        entropy = -(joint * torch.log(joint.clamp_min(1e-300))).sum()
        top = torch.topk(joint, self._top).values.sum()
        self.stats.copy_(torch.stack([entropy, top]).float())

    def after_load(self) -> None:
        """After the arrays were overwritten (a resumed run): the distribution they imply."""
        self.refresh()
