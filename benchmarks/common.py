"""Shared helpers for the benchmarks: device defaults, timing, one JSON line per case."""

from __future__ import annotations

import json
import platform
import sys
import time
from typing import Callable

import warp as wp

from farm_warp import quiet_warp

quiet_warp()


def default_device() -> str:
    return "cuda" if wp.is_cuda_available() else "cpu"


def device_name(device: str) -> str:
    if device.startswith("cuda"):
        import torch

        return torch.cuda.get_device_name(torch.device(device))
    return f"cpu ({platform.processor() or platform.machine()})"


def timed(fn: Callable[[], None], repeats: int, device: str, warmup: int = 1) -> float:
    """Seconds per call of fn, synchronising the device around the timed loop."""
    for _ in range(warmup):
        fn()
    wp.synchronize_device(device)
    start = time.perf_counter()
    for _ in range(repeats):
        fn()
    wp.synchronize_device(device)
    return (time.perf_counter() - start) / repeats


def emit(record: dict) -> None:
    print(json.dumps(record), flush=True)
    sys.stdout.flush()
