"""The PPO update and the rollout's policy forward on their own, on PyTorch alone (no Warp or
Newton needed): base and FARM policies, fp32 and bf16, per update recipe and minibatch size.

    python benchmarks/bench_update.py                                   # GPU: paper preset, 4096 envs
    python benchmarks/bench_update.py --recipe preset 5x16 --envs 4096 8192
    python benchmarks/bench_update.py --device cpu --preset small --envs 16 --sweep 64 128

The update is 77-93% of a training iteration (bench_train.py), and it is pure PyTorch, so it can
be measured where the simulator cannot run. The rollout storage is filled with synthetic
observations (standard normal, fixed seed) and the policy's own sampled actions, log-probs and
values, then ``PPO.update`` runs exactly as in training: the same shapes, losses, clipping and
optimiser steps. Only the numbers differ, and an update's cost does not depend on them (the
default dense MoE runs every expert on every row; ``--moe-execution gather`` does depend on the
router's choices, here those of an untrained router).

One JSON line per case ("bench": "update"): seconds per update, per gradient step, the update's
FLOPs (counted by torch from the shapes) and achieved TFLOP/s, peak GPU memory; the rollout's
policy forward per env step, eager and replayed as a CUDA graph; and, from a simulator rate
(``--sim-env-steps-per-s``; on CUDA by default the 204k that bench_env.py measured on one H100,
flat ground), the training throughput these parts add up to: an upper-bound estimate, labelled
as one (it leaves out the rollout's bookkeeping, the bootstrap forward and the normalisers). ``--sweep`` adds one
line per minibatch size ("bench": "update_step"): time and peak memory of one gradient step.
"""

from __future__ import annotations

import argparse
import contextlib
import gc
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import add_attention_flag, default_device, device_name, emit, timed, update_flops  # noqa: E402

from farm_warp import skeleton as sk  # noqa: E402
from farm_warp.policy.actor_critic import ActorCritic  # noqa: E402
from farm_warp.ppo import PPO, RolloutStorage  # noqa: E402
from farm_warp.training.config import TrainConfig  # noqa: E402
from farm_warp.training.presets import PRESETS, make_config  # noqa: E402
from farm_warp.utils.cli import Parser  # noqa: E402

H100_SIM_ENV_STEPS_PER_S = 204_000.0  # bench_env.py, full env step, 4096 envs, one H100 (docs/benchmarks.md)


def build(cfg: TrainConfig, device: torch.device, seed: int) -> tuple[ActorCritic, PPO, RolloutStorage]:
    """Policy, PPO and rollout storage as the Trainer builds them (random weights)."""
    torch.manual_seed(seed)
    shapes = cfg.env.observation_shapes()
    policy = ActorCritic(cfg.policy, shapes, sk.NUM_DOFS).to(device)
    generator = torch.Generator(device=device).manual_seed(seed)
    ppo = PPO(policy, cfg.ppo, generator)
    storage = RolloutStorage(cfg.ppo.horizon, cfg.env.num_envs, shapes, sk.NUM_DOFS, device)
    return policy, ppo, storage


def synthetic_observation(storage: RolloutStorage, generator: torch.Generator) -> dict[str, torch.Tensor]:
    n, device = storage.actions.shape[1], storage.actions.device
    return {k: torch.randn((n, *v.shape[2:]), device=device, generator=generator) for k, v in storage.obs.items()}


def fill_rollout(policy: ActorCritic, ppo: PPO, storage: RolloutStorage, generator: torch.Generator) -> torch.Tensor:
    """One horizon of synthetic transitions acted on by the policy; returns the bootstrap values."""
    storage.clear()
    n, device = storage.actions.shape[1], storage.actions.device
    for _ in range(storage.horizon):
        obs = synthetic_observation(storage, generator)
        policy.update_normalizers(obs)
        speed = torch.rand(n, device=device, generator=generator) * 3.0  # m/s, the router's label input
        storage.add_observation(obs, speed)
        with ppo.autocast():
            actions, log_prob, value_n, _ = policy.act(obs, generator=generator)
        reward = torch.rand(n, device=device, generator=generator)
        terminated = torch.rand(n, device=device, generator=generator) < 0.02  # ~50-step episodes
        truncated = torch.zeros(n, dtype=torch.bool, device=device)
        storage.add_transition(actions, log_prob, policy.value_norm.denormalize(value_n), reward, terminated, truncated)
    with torch.no_grad():  # as Trainer.bootstrap_values
        last = policy.value(policy.normalize(synthetic_observation(storage, generator))).float()
    return policy.value_norm.denormalize(last)


def forward_seconds(
    policy: ActorCritic, ppo: PPO, storage: RolloutStorage, generator: torch.Generator, device: torch.device
) -> tuple[float, float | None]:
    """The rollout's policy forward (``act``, sampling included) per env step: eager, and replayed
    as one CUDA graph (static shapes; the noise from the default CUDA generator, which graphs
    support). The graph time says what capturing the forward with the env step would save."""
    obs = synthetic_observation(storage, generator)

    def eager():
        with ppo.autocast():
            policy.act(obs, generator=generator)

    t_eager = timed(eager, 20, str(device), warmup=3)
    if device.type != "cuda":
        return t_eager, None
    # Autocast's weight cache would keep casts made during capture: graphs need it off.
    cast = (
        (lambda: torch.autocast("cuda", dtype=torch.bfloat16, cache_enabled=False))
        if ppo.cfg.bf16
        else (contextlib.nullcontext)
    )
    stream = torch.cuda.Stream(device)
    stream.wait_stream(torch.cuda.current_stream(device))
    with torch.cuda.stream(stream):  # warm-up on a side stream, as graph capture requires
        for _ in range(3):
            with cast():
                policy.act(obs)
    torch.cuda.current_stream(device).wait_stream(stream)
    graph = torch.cuda.CUDAGraph()
    with torch.cuda.graph(graph), cast():
        policy.act(obs)
    return t_eager, timed(graph.replay, 20, str(device), warmup=3)


def peak_memory_gib(device: torch.device) -> float | None:
    return round(torch.cuda.max_memory_allocated(device) / 2**30, 2) if device.type == "cuda" else None


def reset_peak(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.reset_peak_memory_stats(device)


def measure_update(cfg: TrainConfig, device: torch.device, args) -> dict:
    policy, ppo, storage = build(cfg, device, args.seed)
    generator = torch.Generator(device=device).manual_seed(args.seed + 1)
    last = fill_rollout(policy, ppo, storage, generator)
    t_forward, t_graph = forward_seconds(policy, ppo, storage, generator, device)
    batch, _ = ppo.prepare(storage, last)
    total = batch["adv"].shape[0]
    size = ppo.minibatch_size(total)
    steps = cfg.ppo.epochs * (total // size)
    for start in range(0, min(2, total // size) * size, size):  # warm-up: allocator, cuDNN plans, compile
        ppo.step(batch, torch.arange(start, start + size, device=device))
    reset_peak(device)
    t_update = timed(lambda: ppo.update(storage, last), args.repeats, str(device), warmup=0)
    peak = peak_memory_gib(device)  # before the FLOP count's eager step, which has its own peak
    flops = update_flops(ppo, batch, size, steps)
    record = {
        "minibatch_size": size,
        "update_s": round(t_update, 4),
        "update_steps": steps,
        "step_ms": round(1e3 * t_update / steps, 3),
        "update_tflop": round(flops / 1e12, 3),
        "update_tflop_per_s": round(flops / 1e12 / t_update, 2),
        "peak_gpu_memory_gib": peak,
        "forward_ms_per_env_step": round(1e3 * t_forward, 3),
        "forward_graph_ms_per_env_step": round(1e3 * t_graph, 3) if t_graph is not None else None,
    }
    sim_rate = args.sim_env_steps_per_s or (H100_SIM_ENV_STEPS_PER_S if device.type == "cuda" else None)
    if sim_rate:
        # An upper bound: it leaves out the rollout's bookkeeping and storage copies, the
        # bootstrap forward and the normaliser updates, and the terrain's effect on physics.
        n, horizon = cfg.env.num_envs, cfg.ppo.horizon
        iteration = horizon * n / sim_rate + horizon * t_forward + t_update
        record.update(
            {
                "estimate_sim_env_steps_per_s": sim_rate,
                "estimate_training_env_steps_per_s": round(horizon * n / iteration, 1),
                "estimate_share_update": round(t_update / iteration, 3),
            }
        )
    return record


def measure_step_sizes(cfg: TrainConfig, device: torch.device, args) -> list[dict]:
    """One gradient step per minibatch size: time and peak memory (the memory question of a
    larger minibatch, without the whole update)."""
    policy, ppo, storage = build(cfg, device, args.seed)
    generator = torch.Generator(device=device).manual_seed(args.seed + 1)
    batch, _ = ppo.prepare(storage, fill_rollout(policy, ppo, storage, generator))
    total = batch["adv"].shape[0]
    lines = []
    for size in args.sweep:
        if size > total:
            lines.append({"minibatch_size": size, "skipped": f"larger than the rollout's {total} samples"})
            continue
        idx = torch.arange(size, device=device)
        failure = None
        try:
            ppo.step(batch, idx)
            reset_peak(device)
            t = timed(lambda: ppo.step(batch, idx), 3, str(device), warmup=1)  # noqa: B023
        except torch.OutOfMemoryError:
            failure = {"out_of_memory": True}
        except RuntimeError as error:  # e.g. cuDNN's attention failing to allocate after an OOM
            if device.type != "cuda":
                raise
            failure = {"error": str(error).splitlines()[0][:200]}
        if failure is not None:
            release(device)  # outside the handler: its traceback no longer holds the activations
            lines.append({"minibatch_size": size, **failure})
            continue
        lines.append(
            {
                "minibatch_size": size,
                "step_ms": round(1e3 * t, 3),
                "samples_per_s": round(size / t, 1),
                "peak_gpu_memory_gib": peak_memory_gib(device),
            }
        )
    return lines


def parse_recipe(text: str) -> tuple[int, int] | None:
    if text == "preset":
        return None
    try:
        epochs, minibatches = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise SystemExit(f"--recipe {text!r}: expected 'preset' or EPOCHSxMINIBATCHES such as 5x16") from None
    if epochs < 1 or minibatches < 1:
        raise SystemExit(f"--recipe {text!r}: epochs and minibatches must be >= 1")
    return epochs, minibatches


def case_config(
    preset: str, envs: int, stage: str, execution: str | None, precision: str, recipe, compiled: bool
) -> TrainConfig:
    cfg = make_config(stage, preset, num_envs=envs, bf16=precision == "bf16")
    if execution is not None:
        cfg.policy.moe.execution = execution
    cfg.ppo.compile = compiled
    if recipe is not None:
        cfg.ppo.epochs, cfg.ppo.minibatches = recipe
    cfg.validate()
    return cfg


def main(argv: list[str] | None = None) -> None:
    parser = Parser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--device", default=None, help="cuda or cpu (default: cuda where available)")
    parser.add_argument("--preset", nargs="*", default=["paper"], choices=PRESETS)
    parser.add_argument("--envs", nargs="*", type=int, default=[4096])
    parser.add_argument(
        "--recipe",
        nargs="*",
        default=["preset"],
        metavar="R",
        help="'preset' (the preset's epochs x minibatches) and/or EPOCHSxMINIBATCHES, e.g. 5x16; "
        "none at all (a bare --recipe): only the --sweep lines",
    )
    parser.add_argument("--policies", nargs="*", default=["base", "farm"], choices=["base", "farm"])
    parser.add_argument(
        "--precisions",
        nargs="*",
        default=None,
        choices=["fp32", "bf16"],
        help="default: fp32 and bf16 on CUDA, fp32 on the CPU (bf16 autocasts on CUDA only)",
    )
    parser.add_argument("--compile", nargs="*", default=["eager"], choices=["eager", "compiled"])
    parser.add_argument(
        "--moe-execution",
        nargs="+",
        default=["dense"],
        choices=["dense", "stacked", "gather"],
        help="how FARM's experts run (policy/config.py), one FARM case each (default: dense)",
    )
    add_attention_flag(parser)
    parser.add_argument(
        "--repeats", type=int, default=1, help="timed updates per case (after a warm-up of up to two gradient steps)"
    )
    parser.add_argument(
        "--sweep",
        nargs="*",
        type=int,
        default=[],
        help="minibatch sizes for one-step lines (time, peak memory), per policy and precision",
    )
    parser.add_argument(
        "--sim-env-steps-per-s",
        type=float,
        default=None,
        help="the simulator's rate that the training estimate adds (bench_env.py on the same "
        "device); default on CUDA: the 204k of one H100, on the CPU: no estimate",
    )
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    if args.repeats < 1:
        raise SystemExit("--repeats must be >= 1")
    if not (args.recipe or args.sweep):
        raise SystemExit("nothing to measure: give --recipe R or --sweep SIZES")
    device = torch.device(args.device or default_device())
    if args.precisions is None:
        args.precisions = ["fp32", "bf16"] if device.type == "cuda" else ["fp32"]
    if "bf16" in args.precisions and device.type != "cuda":
        raise SystemExit("--precisions bf16: PPOConfig.bf16 autocasts on CUDA only; on the CPU use fp32")
    recipes = [(text, parse_recipe(text)) for text in args.recipe]
    common = {
        "bench": "update",
        "device": str(device),
        "device_name": device_name(str(device)),
        "torch": torch.__version__,
        "repeats": args.repeats,
    }
    cases = [("base", None)] if "base" in args.policies else []
    cases += [("farm", execution) for execution in args.moe_execution] if "farm" in args.policies else []
    for preset in args.preset:
        for envs in args.envs:
            for (recipe_text, recipe), compiled in ((r, c == "compiled") for r in recipes for c in args.compile):
                for (stage, execution), attention in ((c, a) for c in cases for a in args.attention):
                    for precision in args.precisions:
                        cfg = case_config(preset, envs, stage, execution, precision, recipe, compiled)
                        cfg.policy.attention = attention
                        record = {
                            **common,
                            "preset": preset,
                            "envs": envs,
                            "policy": stage,
                            "moe_execution": execution,
                            "attention": attention,
                            "precision": precision,
                            "compiled": compiled,
                            "recipe": recipe_text,
                            "epochs": cfg.ppo.epochs,
                            "minibatches": cfg.ppo.minibatches,
                        }
                        record.update(measure_update(cfg, device, args))
                        emit(record)
                        release(device)
            if args.sweep:
                for stage, execution in cases:
                    for precision in args.precisions:
                        cfg = case_config(preset, envs, stage, execution, precision, None, False)
                        for line in measure_step_sizes(cfg, device, args):
                            emit(
                                {
                                    **common,
                                    "bench": "update_step",
                                    "preset": preset,
                                    "envs": envs,
                                    "policy": stage,
                                    "moe_execution": execution,
                                    "precision": precision,
                                    **line,
                                }
                            )
                        release(device)


def release(device: torch.device) -> None:
    gc.collect()
    if device.type == "cuda":
        torch.cuda.empty_cache()


if __name__ == "__main__":
    main()
