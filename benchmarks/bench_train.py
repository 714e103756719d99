"""Training throughput: env-steps/s including the PPO update, base and FARM policies, fp32 and bf16.

    python benchmarks/bench_train.py                          # GPU: 4096 envs, paper preset
    python benchmarks/bench_train.py --device cpu --envs 16 --preset small --iterations 2
    python benchmarks/bench_train.py --distributed --gpus 1 2 4 8 # data-parallel scaling (torchrun)

One JSON line per (policy, precision): env-steps/s over whole PPO iterations (rollout +
update), and the share of an iteration spent in physics, env kernels, policy forward passes
during the rollout, and the update. The shares come from timing each part on its own (the
env step is one graph replay, so its kernels are timed by launching them outside it).

``--distributed --gpus 1 2 ...`` starts ``torchrun --nproc-per-node k`` for each k (fixed envs
per GPU, base policy) and prints one line per k with the total env-steps/s and the scaling
efficiency against k = 1. NCCL_NVLS_ENABLE=0 (NVLink multicast off) is set for every run.
"""

from __future__ import annotations

import argparse
import gc
import sys
import tempfile
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import default_device, device_name, emit, timed  # noqa: E402

from farm_warp.motion.sources import load_motions  # noqa: E402
from farm_warp.training.checkpoint import load_checkpoint  # noqa: E402
from farm_warp.training.config import make_config  # noqa: E402
from farm_warp.training.runner import Trainer  # noqa: E402


def measure(trainer: Trainer, device: str, iterations: int) -> dict:
    trainer.train_iteration()  # warm-up: compiles, allocates, fills the caches
    sync = (lambda: torch.cuda.synchronize()) if device.startswith("cuda") else (lambda: None)
    sync()
    start = time.perf_counter()
    for _ in range(iterations):
        trainer.train_iteration()
    sync()
    per_iter = (time.perf_counter() - start) / iterations
    env, policy, cfg = trainer.env, trainer.policy, trainer.cfg
    horizon, n = cfg.ppo.horizon, cfg.env.num_envs
    actions = torch.zeros(n, 69, device=env.torch_device)
    t_step = timed(lambda: env.step(actions), 10, device)

    def kernels():
        env._score(env._measure_params)
        env._reset_kernels(random_starts=False)
        env._observe()

    t_kernels = timed(kernels, 10, device)

    def forward():
        with trainer.ppo.autocast():
            policy.act(env.obs, generator=trainer.generator)

    t_forward = timed(forward, 10, device)
    t_physics = max(t_step - t_kernels, 0.0)
    rollout = horizon * (t_step + t_forward)
    t_update = max(per_iter - rollout, 0.0)
    total = rollout + t_update
    return {
        "env_steps_per_s": round(horizon * n / per_iter, 1),
        "s_per_iteration": round(per_iter, 4),
        "share_physics": round(horizon * t_physics / total, 3),
        "share_env_kernels": round(horizon * t_kernels / total, 3),
        "share_policy_forward": round(horizon * t_forward / total, 3),
        "share_update": round(t_update / total, 3),
    }


def distributed_rank(args, preset: str, envs: int) -> None:
    """One rank of a data-parallel throughput run (inside torchrun)."""
    from farm_warp.utils.distributed import init_from_env, shutdown

    dist, device = init_from_env(args.device)
    try:
        motions = load_motions(args.motions, device=device, progress=False)
        with tempfile.TemporaryDirectory() as tmp:
            cfg = make_config("base", preset, num_envs=envs, bf16="bf16" in (args.precisions or []))
            trainer = Trainer(cfg, motions, device, Path(tmp), progress=False, dist=dist)
            trainer.train_iteration()
            dist.barrier()
            start = time.perf_counter()
            for _ in range(args.iterations):
                trainer.train_iteration()
            dist.barrier()
            per_iter = (time.perf_counter() - start) / args.iterations
        if dist.is_main:
            emit({"bench": "train_distributed", "device_name": device_name(device), "gpus": dist.world_size,
                  "envs_per_gpu": envs, "preset": preset, "s_per_iteration": round(per_iter, 4),
                  "env_steps_per_s": round(cfg.ppo.horizon * envs * dist.world_size / per_iter, 1)})  # fmt: skip
    finally:
        shutdown(dist)


def scaling(args, preset: str, envs: int) -> None:
    """Launch torchrun for each GPU count and report throughput and efficiency against 1 GPU."""
    import json
    import os
    import subprocess

    base = None
    for k in args.gpus:
        cmd = [sys.executable, "-m", "torch.distributed.run", "--nproc-per-node", str(k), __file__, "--distributed",
               "--rank-worker", "--envs", str(envs), "--preset", preset, "--iterations", str(args.iterations)]  # fmt: skip
        if args.device:
            cmd += ["--device", args.device]
        env = {**os.environ, "NCCL_NVLS_ENABLE": "0", "TORCH_SYMM_MEM_DISABLE_MULTICAST": "1",
               "NVSHMEM_DISABLE_NVLS": "1"}  # fmt: skip
        run = subprocess.run(cmd, capture_output=True, text=True, env=env)
        lines = [line for line in run.stdout.splitlines() if line.startswith("{")]
        if run.returncode != 0 or not lines:
            emit({"bench": "train_distributed", "gpus": k, "error": run.stderr[-800:]})
            continue
        record = json.loads(lines[-1])
        base = base or (record["env_steps_per_s"] if k == 1 else None)
        if base:
            record["scaling_efficiency"] = round(record["env_steps_per_s"] / (k * base), 3)
        emit(record)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--device", default=default_device())
    parser.add_argument("--envs", type=int, default=None, help="default: 4096 on GPU, 16 on CPU")
    parser.add_argument("--preset", default=None, help="default: paper on GPU, small on CPU")
    parser.add_argument("--iterations", type=int, default=3, help="timed PPO iterations per case")
    parser.add_argument("--precisions", nargs="*", default=None, help="fp32 and/or bf16 (bf16 needs CUDA)")
    parser.add_argument("--motions", nargs="*")
    parser.add_argument("--distributed", action="store_true", help="data-parallel scaling over --gpus")
    parser.add_argument("--gpus", type=int, nargs="*", default=[1, 2], help="GPU counts for --distributed")
    parser.add_argument("--rank-worker", action="store_true", help=argparse.SUPPRESS)  # one torchrun rank
    args = parser.parse_args(argv)
    gpu = args.device.startswith("cuda")
    envs = args.envs or (4096 if gpu else 16)
    preset = args.preset or ("paper" if gpu else "small")
    if args.distributed:
        return distributed_rank(args, preset, envs) if args.rank_worker else scaling(args, preset, envs)
    precisions = args.precisions or (["fp32", "bf16"] if gpu else ["fp32"])
    motions = load_motions(args.motions, device=args.device, progress=False)
    with tempfile.TemporaryDirectory() as tmp:
        base_cfg = make_config("base", preset, num_envs=envs)
        base_trainer = Trainer(base_cfg, motions, args.device, Path(tmp) / "base", progress=False)
        base_trainer.save()
        base_ckpt = load_checkpoint(Path(tmp) / "base")
        del base_trainer
        for precision in precisions:
            for stage in ("base", "farm"):
                cfg = make_config(stage, preset, num_envs=envs, bf16=precision == "bf16")
                trainer = Trainer(cfg, motions, args.device, Path(tmp) / f"{stage}_{precision}",
                                  base_checkpoint=base_ckpt if stage == "farm" else None, progress=False)  # fmt: skip
                record = {"bench": "train", "device": args.device, "device_name": device_name(args.device),
                          "policy": "FC tracker (base)" if stage == "base" else "FARM residual MoE",
                          "preset": preset, "envs": envs, "precision": precision, "horizon": cfg.ppo.horizon}  # fmt: skip
                emit({**record, **measure(trainer, args.device, args.iterations)})
                del trainer
                gc.collect()
                if gpu:
                    torch.cuda.empty_cache()


if __name__ == "__main__":
    main()
