"""Correctness of the CUDA path (the tests run on CPU): one JSON line per check, ``ok`` true/false.

    python benchmarks/gpu_check.py [--device cuda]

Checks: PD standing and collapsing; observations and reward against the torch reference;
identical rollouts for a fixed seed; CPU and CUDA reference sampling agree; a few
training iterations and an evaluation run end to end.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import traceback
from pathlib import Path

import torch

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent / "tests"))
sys.path.insert(0, str(HERE.parent))  # farm_warp from this checkout, installed or not (a GPU machine)
import torch_reference as ref  # noqa: E402
from common import emit  # noqa: E402

from farm_warp.articulation import HumanoidWorlds, SimConfig  # noqa: E402
from farm_warp.env import EnvConfig, TrackingEnv  # noqa: E402
from farm_warp.motion.deepmimic import default_library  # noqa: E402
from farm_warp.utils.cli import Parser  # noqa: E402


def check(name):
    def wrap(fn):
        def run(*args):
            try:
                detail = fn(*args)
                emit({"check": name, "ok": bool(detail.pop("ok", True)), **detail})
            except Exception as e:  # report and carry on with the other checks
                emit(
                    {
                        "check": name,
                        "ok": False,
                        "error": f"{type(e).__name__}: {e}",
                        "trace": traceback.format_exc()[-1500:],
                    }
                )

        return run

    return wrap


@check("pd_stand_and_collapse")
def pd(device):
    worlds = HumanoidWorlds(64, device)
    z0 = worlds.root_pos[:, 2].clone()
    for _ in range(90):
        worlds.step()
    drop = float((worlds.root_pos[:, 2] - z0).abs().max())
    limp = HumanoidWorlds(8, device, SimConfig(gain_scale=0.0))
    low = 10.0
    for _ in range(90):
        limp.step()
        low = min(low, float(limp.root_pos[:, 2].min()))
    return {"ok": drop < 0.05 and low < 0.5, "stand_max_change_m": drop, "limp_min_pelvis_m": low}


@check("env_matches_torch_reference")
def env_reference(device, lib):
    env = TrackingEnv(EnvConfig(num_envs=64, seed=3, termination_distance=None), lib, device)
    g = torch.Generator(device="cpu").manual_seed(0)
    for _ in range(8):
        env.step(((torch.rand(64, 69, generator=g) * 2 - 1) * 0.3).to(env.torch_device))
    a = env.art
    pos, quat, lin, ang = a.body_pos.clone(), a.body_quat.clone(), a.body_lin_vel.clone(), a.body_ang_vel.clone()
    t = env.targets.torch
    errors = {
        "self": (env.obs["self"] - ref.self_obs(pos, quat, lin, ang)).abs().max(),
        "targets": (
            env.obs["targets"]
            - ref.target_obs(pos, quat, t["pos"], t["quat"], t["time"], env.now.torch["time"][:, 0], env.info["speed"])
        )
        .abs()
        .max(),
        "terrain": (env.obs["terrain"] - ref.terrain_obs(pos, quat, 16, 0.1)).abs().max(),
    }
    reward, _, _, info = env.measure()
    r = ref.reward(ref.torch_state(env), env.config.reward, info["reward_terms"])
    errors["reward"] = (reward - r[0]).abs().max()
    errors = {k: float(v) for k, v in errors.items()}
    return {"ok": all(v < 1e-3 for v in errors.values()), "max_abs_error": errors}


@check("fixed_seed_rollouts_agree")
def determinism(device, lib):
    """On CPU a fixed seed gives bit-identical rollouts (tests/test_env.py). MuJoCo Warp's GPU
    solver sums with atomics (Warp 1.19 cannot compile its deterministic mode), so on CUDA two
    runs agree to rounding: this records how closely."""
    runs = []
    for _ in range(2):
        env = TrackingEnv(EnvConfig(num_envs=128, seed=5), lib, device)
        g = torch.Generator(device="cpu").manual_seed(1)
        rewards = []
        for _ in range(20):
            _, r, *_ = env.step(((torch.rand(128, 69, generator=g) * 2 - 1) * 0.2).to(env.torch_device))
            rewards.append(r.clone())
        runs.append(torch.stack(rewards))
    diff = float((runs[0] - runs[1]).abs().max())
    return {"ok": diff < 1e-3, "bit_identical": diff == 0.0, "max_reward_difference": diff}


@check("sampling_matches_numpy_reference")
def sampling(device, lib):
    import numpy as np
    import warp as wp
    from test_reference_sampling import numpy_reference

    from farm_warp.motion.reference import ReferenceSampler

    n = 64
    g = torch.Generator().manual_seed(0)
    clip = torch.randint(0, lib.num_clips, (n,), generator=g).int()
    time = torch.rand(n, generator=g) * 2
    speed = 1 + 0.5 * torch.rand(n, generator=g)
    on_device = lib.to(device)
    s = ReferenceSampler(on_device, n, 15, first_offset=1)
    tdev = on_device.frames["body_pos"].device
    s.sample(*(wp.from_torch(x.to(tdev).contiguous()) for x in (clip, time, speed)))
    expected = numpy_reference(lib, clip.numpy(), time.numpy(), speed.numpy(), 15, first=1)
    diff = float(np.abs(s.pos.numpy() - expected["body_pos"]).max())
    return {"ok": diff < 1e-4, "max_abs_position_difference": diff}


@check("train_and_evaluate_end_to_end")
def end_to_end(device, lib):
    from farm_warp.evaluation.rollout import evaluate_clips
    from farm_warp.training.presets import make_config
    from farm_warp.training.runner import Trainer

    with tempfile.TemporaryDirectory() as tmp:
        cfg = make_config("base", "paper", num_envs=1024, iterations=3)
        trainer = Trainer(cfg, lib, device, tmp, progress=False)
        values = trainer.train()
        results = evaluate_clips(trainer.policy, lib, device, speed=1.25, progress=False)
    return {
        "ok": all(torch.isfinite(torch.tensor(list(v for v in values.values()))).tolist()) and len(results) == 15,
        "env_steps_per_s": values["perf/env_steps_per_s"],
        "reward": values["train/reward"],
        "clips_evaluated": len(results),
    }


def main() -> None:
    parser = Parser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--device", default="cuda")
    args = parser.parse_args()
    lib = default_library(device="cpu", progress=False)
    pd(args.device)
    env_reference(args.device, lib)
    determinism(args.device, lib)
    sampling(args.device, lib)
    end_to_end(args.device, lib)


if __name__ == "__main__":
    main()
