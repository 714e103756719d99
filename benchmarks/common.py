"""Shared helpers for the benchmarks: device defaults, timing, one JSON line per case."""

from __future__ import annotations

import json
import platform
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import get_args

# farm_warp from this checkout, installed or not (a GPU machine carries the tree, not a venv)
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from farm_warp.policy.config import AttentionKind  # noqa: E402

try:
    import warp as wp
except ModuleNotFoundError:  # bench_update.py runs on PyTorch alone
    wp = None
else:
    from farm_warp import quiet_warp

    quiet_warp()


def default_device() -> str:
    if wp is None:
        import torch

        return "cuda" if torch.cuda.is_available() else "cpu"
    return "cuda" if wp.is_cuda_available() else "cpu"


def device_name(device: str) -> str:
    if device.startswith("cuda"):
        import torch

        return torch.cuda.get_device_name(torch.device(device))
    return f"cpu ({platform.processor() or platform.machine()})"


def synchronize(device: str) -> None:
    """Wait for all work on the device (Warp's and torch's streams alike)."""
    if wp is not None:
        wp.synchronize_device(device)
    elif device.startswith("cuda"):
        import torch

        torch.cuda.synchronize(device)


def timed(fn: Callable[[], None], repeats: int, device: str, warmup: int = 1) -> float:
    """Seconds per call of fn, synchronising the device around the timed loop."""
    for _ in range(warmup):
        fn()
    synchronize(device)
    start = time.perf_counter()
    for _ in range(repeats):
        fn()
    synchronize(device)
    return (time.perf_counter() - start) / repeats


def add_attention_flag(parser) -> None:
    """--attention: one case per way the transformers attend (PolicyConfig.attention)."""
    parser.add_argument(
        "--attention",
        nargs="+",
        default=["fused"],
        choices=get_args(AttentionKind),
        help="how the transformers attend (PolicyConfig.attention), one case each (default: fused)",
    )


def emit(record: dict) -> None:
    print(json.dumps(record), flush=True)
    sys.stdout.flush()


def minibatch_flops(ppo, batch: dict, size: int) -> float:
    """FLOPs of one gradient step's forward and backward on ``size`` samples of a prepared batch,
    counted by torch from the matmul and attention shapes (eager; Adam adds few)."""
    import torch
    from torch.utils.flop_counter import FlopCounterMode

    minibatch = ppo.minibatch(batch, torch.arange(size, device=batch["adv"].device))
    with FlopCounterMode(display=False) as counter:
        loss, _ = ppo.minibatch_loss(*minibatch)
        loss.backward()
    ppo.actor_opt.zero_grad(set_to_none=True)
    ppo.critic_opt.zero_grad(set_to_none=True)
    return float(counter.get_total_flops())


def update_flops(ppo, batch: dict, size: int, steps: int) -> float:
    """FLOPs of one PPO update of ``steps`` gradient steps on minibatches of ``size``: each step's
    forward and backward, plus the actor's frozen part, which runs once per update (PPO.prepare)."""
    from torch.utils.flop_counter import FlopCounterMode

    from farm_warp.ppo.storage import split_obs

    with FlopCounterMode(display=False) as counter:
        ppo.frozen_features(split_obs(batch["obs_flat"], ppo.policy.obs_shapes))
    return minibatch_flops(ppo, batch, size) * steps + float(counter.get_total_flops())
