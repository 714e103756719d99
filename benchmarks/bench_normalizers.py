"""Memory of the observation normalisers' update after each PPO update: a rollout's observations
(horizon x envs rows, the `wide` preset's shapes) merged into the running statistics, with the
float64 sums taken over the whole batch at once (as before 2026-12-24) or a chunk at a time (now).

    python benchmarks/bench_normalizers.py --envs 1024                 # CPU: peak resident memory
    python benchmarks/bench_normalizers.py --device cuda --envs 4096 16384

Each case runs in a process of its own; one JSON line per case: the peak memory above the
rollout's own float32 observations (CPU: the peak resident set, reset before the update;
CUDA: torch's peak allocation), the
seconds per update, and whether the statistics agree with the whole-batch sums (max relative
difference of mean and variance).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import default_device, device_name, emit  # noqa: E402

WHOLE = 2**62  # a chunk larger than any batch: the sums over the whole batch at once


def _status_bytes(field: str) -> int:
    """A memory field of /proc/self/status (VmRSS: resident now; VmHWM: its peak), in bytes."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(field + ":"):
            return int(line.split()[1]) * 1024
    raise RuntimeError(f"/proc/self/status has no {field}")


def case(device: str, envs: int, horizon: int, chunk: int) -> dict:
    import torch

    from farm_warp.policy.layers import RunningNorm

    shapes = {"self": (358,), "targets": (15, 433), "terrain": (256,)}  # the targets share one normaliser
    norms = {k: RunningNorm(s[-1:] if k == "targets" else s).to(device) for k, s in shapes.items()}
    g = torch.Generator(device=device).manual_seed(0)
    obs = {k: torch.randn(horizon, envs, *s, device=device, generator=g) * 2.0 + 0.5 for k, s in shapes.items()}
    gpu = device.startswith("cuda")
    if gpu:
        torch.cuda.synchronize()
        torch.cuda.reset_peak_memory_stats()
        before = torch.cuda.memory_allocated()
    else:
        Path("/proc/self/clear_refs").write_text("5")  # Linux: the peak resident set starts again from now
        before = _status_bytes("VmRSS")
    start = time.perf_counter()
    for k in obs:
        norms[k].update(obs[k], chunk_elements=chunk)
    if gpu:
        torch.cuda.synchronize()
    seconds = time.perf_counter() - start
    peak = torch.cuda.max_memory_allocated() if gpu else _status_bytes("VmHWM")
    reference = {k: v.reshape(-1, *norms[k].mean.shape).double() for k, v in obs.items()}
    diff = 0.0
    for k, rows in reference.items():  # the statistics of a fresh normaliser are the batch's own
        norm = norms[k]
        for got, want in ((norm.mean, rows.mean(0)), (norm.var, rows.var(0, unbiased=False))):
            diff = max(diff, float(((got.double() - want).abs() / want.abs().clamp_min(1e-6)).max()))
        del rows
    return {
        "bench": "normalizers",
        "device": device,
        "device_name": device_name(device),
        "envs": envs,
        "horizon": horizon,
        "sums": "whole batch" if chunk == WHOLE else f"chunks of {chunk} values",
        "observations_gib": round(sum(v.numel() for v in obs.values()) * 4 / 2**30, 3),
        "peak_above_observations_gib": round((peak - before) / 2**30, 3),
        "seconds": round(seconds, 3),
        "max_relative_difference": diff,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--device", default=default_device())
    parser.add_argument("--envs", type=int, nargs="+", default=[1024])
    parser.add_argument("--horizon", type=int, default=32)
    parser.add_argument("--case", nargs=2, type=int, help=argparse.SUPPRESS)  # ENVS CHUNK, in a child process
    args = parser.parse_args()
    if args.case:
        print(json.dumps(case(args.device, args.case[0], args.horizon, args.case[1])))
        return
    import inspect

    from farm_warp.policy.layers import RunningNorm

    default_chunk = inspect.signature(RunningNorm.update).parameters["chunk_elements"].default  # training's
    for envs in args.envs:
        for chunk in (WHOLE, default_chunk):
            child = [sys.executable, __file__, "--device", args.device, "--horizon", str(args.horizon)]
            out = subprocess.run([*child, "--case", str(envs), str(chunk)], capture_output=True, text=True)
            if out.returncode != 0:
                emit({"bench": "normalizers", "envs": envs, "chunk": chunk, "error": out.stderr.strip()[-300:]})
                continue
            emit(json.loads(out.stdout.strip().splitlines()[-1]))


if __name__ == "__main__":
    main()
