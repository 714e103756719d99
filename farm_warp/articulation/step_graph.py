"""A step as segments: runs of Warp launches replayed as captured graphs, host calls between them."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import warp as wp


@dataclass(frozen=True)
class Segment:
    """Part of a step: Warp launches (which a graph can capture), or a call on the host."""

    run: Callable[[], None]
    host: bool = False


class StepGraph:
    """A step made of segments: each run of Warp launches between host calls is replayed as one
    captured graph (CUDA, or Warp's CPU graph), and the host calls (MuJoCo's C rollouts) run
    between the graphs. ``capture`` False runs the launches as they are. Capturing takes one
    warm-up step, which compiles the kernels and lets the solver allocate outside the capture:
    the owner undoes it."""

    def __init__(self, segments: list[Segment], device: wp.Device, capture: bool = True):
        runs: list[Segment] = []
        for s in segments:  # adjacent launches become one run, one graph
            if runs and not s.host and not runs[-1].host:
                runs[-1] = Segment(_chain(runs[-1].run, s.run))
            else:
                runs.append(s)
        self.graphs = 0
        self._calls = [s.run for s in runs]
        if capture:
            for call in self._calls:
                call()
            self._calls = [s.run if s.host else self._captured(s.run, device) for s in runs]

    def _captured(self, launches: Callable[[], None], device: wp.Device) -> Callable[[], None]:
        with wp.ScopedCapture(device=device) as capture:
            launches()
        self.graphs += 1
        graph = capture.graph
        return lambda: wp.capture_launch(graph)

    def __call__(self) -> None:
        for call in self._calls:
            call()


def _chain(*calls: Callable[[], None]) -> Callable[[], None]:
    def run() -> None:
        for call in calls:
            call()

    return run
