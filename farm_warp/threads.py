"""How many CPU threads farm_warp's parts use: one policy, chosen once at start-up.

Three parts run threads on a CPU: torch's intra-op pool (the policy and the PPO update), MuJoCo's
rollout pool (the C engine's worlds) and, one each, Warp's CPU kernels. All of them use
``cpu_threads()``: FARM_WARP_THREADS (or a command's ``--threads``) where given, else the cores
this process may use (``os.sched_getaffinity``: a taskset or a container's cpuset counts).

OpenMP's idle threads wait passively (``OMP_WAIT_POLICY=PASSIVE``, set by farm_warp/__init__.py
unless the environment sets it): spinning threads are what made training fall to a third of its
speed or less beside one busy process on two cores; passive ones cost nothing measurable alone
(docs/benchmarks.md, "Sharing the CPU").

Importers and retargeters work on arrays of a few thousand frames: there torch's threads gain
little, so they run on one (``one_torch_thread``), which also gives the same floating-point
results whatever the machine's core count.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator

THREADS_ENV = "FARM_WARP_THREADS"


def cpu_cores() -> int:
    """The cores this process may run on."""
    if hasattr(os, "sched_getaffinity"):
        return max(len(os.sched_getaffinity(0)), 1)
    return max(os.cpu_count() or 1, 1)


def cpu_threads() -> int:
    """The threads each threaded part uses: FARM_WARP_THREADS, else the cores this process may use."""
    value = os.environ.get(THREADS_ENV, "").strip()
    if not value:
        return cpu_cores()
    if not value.isdigit() or int(value) < 1:
        raise ValueError(f"{THREADS_ENV}={value!r}: expected a whole number of threads >= 1")
    return int(value)


def apply_thread_policy(threads: int | None = None) -> str:
    """Set torch's intra-op threads (and, through FARM_WARP_THREADS, MuJoCo's) to ``threads`` or
    ``cpu_threads()``; returns the policy in words for a command's header."""
    import torch

    if threads is not None:
        os.environ[THREADS_ENV] = str(threads)  # MuJoCo's pool and child processes follow
    n = cpu_threads()
    torch.set_num_threads(n)
    source = THREADS_ENV if os.environ.get(THREADS_ENV) else f"the {cpu_cores()} cores it may use"
    waits = os.environ.get("OMP_WAIT_POLICY", "actively").lower()
    return f"{n} CPU thread{'s' if n != 1 else ''} ({source}; OpenMP waits {waits})"


@contextlib.contextmanager
def one_torch_thread() -> Iterator[None]:
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(before)
