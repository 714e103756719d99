"""Training throughput: env-steps/s including the PPO update, base and FARM policies, fp32 and bf16.

    python benchmarks/bench_train.py                          # GPU: paper and fast presets, 4096 and 8192 envs
    python benchmarks/bench_train.py --device cpu --envs 16 --preset small --iterations 2
    python benchmarks/bench_train.py --distributed --gpus 1 2 4 8 # data-parallel scaling (torchrun)

One JSON line per (preset, envs, update recipe, policy, precision, MoE execution, compile): env-steps/s over whole
PPO iterations
(rollout + update), the share of an iteration spent in physics, env kernels, policy forward
passes during the rollout, and the update; the update's FLOPs (counted by torch from the
matmul and attention shapes) and achieved TFLOP/s; peak GPU memory; the simulator's own
throughput in the same run and the ratio training / simulator. The shares come from timing each part on its own (the
env step is replayed as captured graphs, so its kernels are timed by launching them outside it).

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
from common import add_attention_flag, default_device, device_name, emit, timed, update_flops  # noqa: E402

from farm_warp.motion.sources import load_motions  # noqa: E402
from farm_warp.policy.files import load_checkpoint  # noqa: E402
from farm_warp.training.checkpoint import Start  # noqa: E402
from farm_warp.training.presets import make_config  # noqa: E402
from farm_warp.training.runner import Trainer  # noqa: E402
from farm_warp.utils.cli import Parser, add_physics_flag  # noqa: E402


def trainer_update_flops(trainer: Trainer) -> float:
    """FLOPs of one PPO update: one minibatch's forward and backward on a fresh rollout, counted by
    torch from the matmul and attention shapes, times the steps of an update."""
    ppo, cfg = trainer.ppo, trainer.cfg.ppo
    trainer.rollout()
    batch, _ = ppo.prepare(trainer.storage, trainer.bootstrap_values())
    total = batch["adv"].shape[0]
    size = ppo.minibatch_size(total)
    flops = update_flops(ppo, batch, size, cfg.epochs * (total // size))
    trainer.storage.clear()
    return flops


def profile_update(trainer: Trainer, top: int = 12) -> list[dict]:
    """The CUDA kernels of one PPO update by total GPU time (torch.profiler): where the update's
    time goes, e.g. matmuls against indexing, sorting and copies."""
    from torch.profiler import ProfilerActivity, profile

    trainer.rollout()
    last = trainer.bootstrap_values()
    with profile(activities=[ProfilerActivity.CPU, ProfilerActivity.CUDA]) as prof:
        trainer.ppo.update(trainer.storage, last)
        torch.cuda.synchronize()
    trainer.storage.clear()
    kernels = sorted(
        (e for e in prof.key_averages() if e.device_type.name == "CUDA"),
        key=lambda e: e.self_device_time_total,
        reverse=True,
    )
    total = sum(e.self_device_time_total for e in kernels) or 1.0
    return [
        {
            "kernel": e.key[:90],
            "calls": e.count,
            "ms": round(e.self_device_time_total / 1e3, 2),
            "share": round(e.self_device_time_total / total, 3),
        }
        for e in kernels[:top]
    ]


def measure(trainer: Trainer, device: str, iterations: int) -> dict:
    trainer.train_iteration()  # warm-up: compiles, allocates, fills the caches
    gpu = device.startswith("cuda")
    sync = (lambda: torch.cuda.synchronize()) if gpu else (lambda: None)
    sync()
    if gpu:
        torch.cuda.reset_peak_memory_stats()
    start = time.perf_counter()
    for _ in range(iterations):
        trainer.train_iteration()
    sync()
    per_iter = (time.perf_counter() - start) / iterations
    peak = torch.cuda.max_memory_allocated() / 2**30 if gpu else None
    env, cfg = trainer.env, trainer.cfg
    horizon, n = cfg.ppo.horizon, cfg.env.num_envs
    actions = torch.zeros(n, 69, device=env.torch_device)
    t_step = timed(lambda: env.step(actions), 10, device)

    t_kernels = timed(env.measure_and_observe, 10, device)

    def forward():
        trainer.ppo.act(env.obs)

    t_forward = timed(forward, 10, device)
    t_physics = max(t_step - t_kernels, 0.0)
    rollout = horizon * (t_step + t_forward)
    t_update = max(per_iter - rollout, 0.0)
    total = rollout + t_update
    flops = trainer_update_flops(trainer)
    return {
        "env_steps_per_s": round(horizon * n / per_iter, 1),
        "s_per_iteration": round(per_iter, 4),
        "share_physics": round(horizon * t_physics / total, 3),
        "share_env_kernels": round(horizon * t_kernels / total, 3),
        "share_policy_forward": round(horizon * t_forward / total, 3),
        "share_update": round(t_update / total, 3),
        "update_tflop": round(flops / 1e12, 3),
        "update_tflop_per_s": round(flops / 1e12 / t_update, 2) if t_update > 0 else None,
        "peak_gpu_memory_gib": round(peak, 2) if peak is not None else None,
        "simulator_env_steps_per_s": round(n / t_physics, 1) if t_physics > 0 else None,
        "training_over_simulator": round((horizon * n / per_iter) / (n / t_physics), 3) if t_physics > 0 else None,
    }


def distributed_rank(args, preset: str, envs: int) -> None:
    """One rank of a data-parallel throughput run (inside torchrun)."""
    from farm_warp.utils.distributed import init_from_env, shutdown

    dist, device = init_from_env(args.device)
    try:
        motions = load_motions(args.motions, device=device, progress=False)
        with tempfile.TemporaryDirectory() as tmp:
            cfg = make_config("base", preset, num_envs=envs, bf16="bf16" in (args.precisions or []))
            cfg.evaluation.every = 0  # throughput only
            trainer = Trainer(cfg, motions, device, Path(tmp), progress=False, dist=dist)
            trainer.train_iteration()
            dist.barrier()
            start = time.perf_counter()
            for _ in range(args.iterations):
                trainer.train_iteration()
            dist.barrier()
            per_iter = (time.perf_counter() - start) / args.iterations
        if dist.is_main:
            emit(
                {
                    "bench": "train_distributed",
                    "device_name": device_name(device),
                    "gpus": dist.world_size,
                    "envs_per_gpu": envs,
                    "preset": preset,
                    "s_per_iteration": round(per_iter, 4),
                    "env_steps_per_s": round(cfg.ppo.horizon * envs * dist.world_size / per_iter, 1),
                }
            )
    finally:
        shutdown(dist)


def scaling(args, preset: str, envs: int) -> None:
    """Launch torchrun for each GPU count and report throughput and efficiency against 1 GPU."""
    import json
    import os
    import subprocess

    base = None
    for k in args.gpus:
        cmd = [
            sys.executable,
            "-m",
            "torch.distributed.run",
            "--nproc-per-node",
            str(k),
            __file__,
            "--distributed",
            "--rank-worker",
            "--envs",
            str(envs),
            "--preset",
            preset,
            "--iterations",
            str(args.iterations),
        ]
        if args.device:
            cmd += ["--device", args.device]
        env = {
            **os.environ,
            "NCCL_NVLS_ENABLE": "0",
            "TORCH_SYMM_MEM_DISABLE_MULTICAST": "1",
            "NVSHMEM_DISABLE_NVLS": "1",
        }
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
    parser = Parser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--device", default=default_device())
    parser.add_argument(
        "--envs", type=int, nargs="*", default=None, help="env counts (default: 4096 8192 on GPU, 16 on CPU)"
    )
    parser.add_argument("--preset", nargs="*", default=None, help="presets (default: paper fast on GPU, small on CPU)")
    parser.add_argument("--iterations", type=int, default=3, help="timed PPO iterations per case")
    parser.add_argument("--precisions", nargs="*", default=None, help="fp32 and/or bf16 (bf16 needs CUDA)")
    parser.add_argument(
        "--policies",
        nargs="*",
        default=["base", "farm"],
        choices=["base", "farm"],
        help="the base policy, FARM's (one case per --moe-execution), or both (default)",
    )
    parser.add_argument(
        "--moe-execution",
        nargs="*",
        choices=("gather", "dense", "stacked"),
        default=None,
        help="how FARM's experts run (policy/config.py; default: gather and dense on GPU, gather on CPU)",
    )
    add_attention_flag(parser)
    parser.add_argument(
        "--recipe",
        nargs="*",
        default=["preset"],
        metavar="R",
        help="update recipe: 'preset' (the preset's epochs x minibatches) and/or EPOCHSxMINIBATCHES, "
        "e.g. 5x16 (the update before the training issue)",
    )
    parser.add_argument(
        "--compile",
        nargs="*",
        choices=("eager", "compiled", "compiled+rollout"),
        default=["eager"],
        help="eager; the update's minibatch loss under torch.compile (PPOConfig.compile); or that and "
        "the rollout's policy forward (PPOConfig.compile_rollout)",
    )
    parser.add_argument(
        "--profile",
        action="store_true",
        help="add the update's top CUDA kernels by GPU time (torch.profiler) to each line",
    )
    parser.add_argument("--motions", nargs="*")
    add_physics_flag(parser, "auto")
    parser.add_argument("--distributed", action="store_true", help="data-parallel scaling over --gpus")
    parser.add_argument("--gpus", type=int, nargs="*", default=[1, 2], help="GPU counts for --distributed")
    parser.add_argument("--rank-worker", action="store_true", help=argparse.SUPPRESS)  # one torchrun rank
    args = parser.parse_args(argv)
    gpu = args.device.startswith("cuda")
    env_counts = args.envs or ([4096, 8192] if gpu else [16])
    presets = args.preset or (["paper", "fast"] if gpu else ["small"])
    if args.distributed:
        return (
            distributed_rank(args, presets[0], env_counts[0])
            if args.rank_worker
            else scaling(args, presets[0], env_counts[0])
        )
    precisions = args.precisions or (["fp32", "bf16"] if gpu else ["fp32"])
    args.moe_execution = args.moe_execution or (["gather", "dense"] if gpu else ["gather"])
    recipes = [parse_recipe(r) for r in args.recipe]
    motions = load_motions(args.motions, device=args.device, progress=False)
    for preset in presets:
        for envs in env_counts:
            for recipe in recipes:
                with tempfile.TemporaryDirectory() as tmp:
                    run_cases(args, motions, preset, envs, precisions, recipe, Path(tmp))


def parse_recipe(text: str) -> tuple[int, int] | None:
    """'preset' -> None; 'EPOCHSxMINIBATCHES' -> (epochs, minibatches)."""
    if text == "preset":
        return None
    epochs, sep, minibatches = text.partition("x")
    if not (sep and epochs.isdigit() and minibatches.isdigit() and int(epochs) > 0 and int(minibatches) > 0):
        raise SystemExit(f"--recipe {text!r}: expected 'preset' or EPOCHSxMINIBATCHES such as 5x16")
    return int(epochs), int(minibatches)


def run_cases(
    args, motions, preset: str, envs: int, precisions: list[str], recipe: tuple[int, int] | None, tmp: Path
) -> None:
    """Base and FARM policies of one preset, env count and update recipe, each precision (and
    each MoE execution for FARM): one JSON line each."""
    gpu = args.device.startswith("cuda")
    base_cfg = make_config("base", preset, num_envs=envs)
    base_cfg.evaluation.every = 0
    base_cfg.env.sim.physics = args.physics or "auto"
    base_trainer = Trainer(base_cfg, motions, args.device, tmp / "base", progress=False)
    base_trainer.save()
    base_ckpt = load_checkpoint(tmp / "base")
    del base_trainer
    cases = [("base", None)] if "base" in args.policies else []
    cases += [("farm", execution) for execution in args.moe_execution] if "farm" in args.policies else []
    for precision, how in ((p, c) for p in precisions for c in args.compile):
        compiled, rollout_compiled = how != "eager", how == "compiled+rollout"
        for (stage, execution), attention in ((c, a) for c in cases for a in args.attention):
            if compiled and execution == "gather":
                continue  # new row counts every minibatch: TrainConfig refuses to compile them
            cfg = make_config(stage, preset, num_envs=envs, bf16=precision == "bf16")
            cfg.evaluation.every = 0  # throughput only
            cfg.env.sim.physics = args.physics or "auto"
            cfg.ppo.compile, cfg.ppo.compile_rollout = compiled, rollout_compiled
            if recipe is not None:
                cfg.ppo.epochs, cfg.ppo.minibatches = recipe
            if execution is not None:
                cfg.policy.moe.execution = execution
            cfg.policy.attention = attention
            trainer = Trainer(
                cfg,
                motions,
                args.device,
                tmp / f"{stage}_{precision}_{execution}_{attention}_{how}",
                start=Start.fine_tune(base_ckpt) if stage == "farm" else None,
                progress=False,
            )
            record = {
                "bench": "train",
                "device": args.device,
                "device_name": device_name(args.device),
                "policy": "FC tracker (base)" if stage == "base" else "FARM residual MoE",
                "preset": preset,
                "physics": trainer.env.art.physics,
                "envs": envs,
                "precision": precision,
                "moe_execution": execution,
                "attention": attention,
                "compiled": compiled,
                "compiled_rollout": rollout_compiled,
                "horizon": cfg.ppo.horizon,
                "epochs": cfg.ppo.epochs,
                "minibatches": cfg.ppo.minibatches,
                "minibatch_size": envs * cfg.ppo.horizon // cfg.ppo.minibatches,
            }
            record.update(measure(trainer, args.device, args.iterations))
            if args.profile and gpu:
                record["update_top_kernels"] = profile_update(trainer)
            emit(record)
            del trainer
            gc.collect()
            if gpu:
                torch.cuda.empty_cache()


if __name__ == "__main__":
    main()
