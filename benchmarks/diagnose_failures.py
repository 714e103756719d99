"""Where and why a tracker fails its clips: two diagnostics of one checkpoint, JSON lines.

    python benchmarks/diagnose_failures.py --checkpoint checkpoints/base_fast.pt \\
        --motions embedded ../shared/data/asap_smpl --leads 5 15 30 60 --log-stds -2.0 -2.5 -3.0

1. Restarts before the failure. Every clip is played from its first frame, as the evaluation
   does. Each failed clip is then started again from the reference state ``lead`` frames before
   the frame where it failed, as training's random starts begin episodes. If such restarts pass
   the failing frame (by ``--window`` frames, or to the clip's end) where the full play did not,
   the clip is not beyond the policy: the states its own trajectory reaches are. The pass rate
   against ``lead`` says over how long a run of its own the policy's state drifts out of reach.
2. Exploration noise. Every clip from its first frame with actions sampled from the policy's
   Gaussian at each ``--log-stds`` value (``--repeats`` seeds), against the deterministic mean:
   how much the noise that training's rollouts carry changes the states they visit.
3. Weight perturbation. Every clip from its first frame, deterministically, with the actor's
   weights perturbed by Gaussian noise of ``--weight-scales`` times each tensor's mean absolute
   weight (``--perturb-repeats`` seeds). A clip whose outcome flips under a perturbation far
   below what one PPO step (or the float16 file) changes is a coin toss, not a result: this
   puts an error bar on the success rate and names the clips that decide it.
"""

from __future__ import annotations

import argparse
import copy
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import default_device, device_name, emit  # noqa: E402

from farm_warp.evaluation.rollout import (  # noqa: E402
    ClipEvaluator,
    check_policy,
    check_start_frames,
    clip_frames,
    play_clips,
)
from farm_warp.motion.selection import clip_names  # noqa: E402
from farm_warp.motion.sources import load_motions  # noqa: E402
from farm_warp.policy.files import load_checkpoint, policy_from_checkpoint  # noqa: E402
from farm_warp.training.checkpoint import checkpoint_config  # noqa: E402
from farm_warp.training.monitor import summary_values  # noqa: E402
from farm_warp.utils.cli import Parser, add_physics_flag, non_negative_int, positive_float, positive_int  # noqa: E402


def _shares(results) -> dict[str, float]:
    values = summary_values(results)
    return {"success": values["eval/success"], "survived_share": values["eval/survived_share"]}


def play(evaluator: ClipEvaluator, policy, speed: float, start_frames=None, noise_seed: int | None = None):
    """The evaluator's clips from ``start_frames`` (from the reference state there), with the
    policy's mean actions or, with ``noise_seed``, its sampled exploration noise: the evaluation's
    own rollout (rollout.play_clips) with a diagnostic's starts and noise."""
    env, motions = evaluator.env, evaluator.motions
    n = motions.num_clips
    starts = np.zeros(n, dtype=np.int64) if start_frames is None else start_frames
    starts = check_start_frames(motions, starts, env.dt, speed)
    last = clip_frames(motions, env.dt, speed)
    generator = None if noise_seed is None else torch.Generator(device=env.torch_device).manual_seed(noise_seed)
    check_policy(env, policy)
    policy.eval()
    return play_clips(env, policy, motions, list(range(n)), speed, set(), starts, last, generator)


def main(argv: list[str] | None = None) -> int:
    p = Parser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--checkpoint", required=True, help="a base or FARM checkpoint (a weights-only file will do)")
    p.add_argument("--motions", nargs="+", metavar="SPEC", help="motion specs (default: the checkpoint's)")
    p.add_argument("--clips", nargs="+", metavar="CLIP", help="only these clips (names, or a JSON clip list)")
    p.add_argument("--speed", type=positive_float, default=1.0, help="playback speed (default 1.0)")
    p.add_argument(
        "--leads",
        type=non_negative_int,
        nargs="*",
        default=[5, 15, 30, 60],
        help="restart this many frames before each failure (none: skip the restarts)",
    )
    p.add_argument(
        "--window",
        type=positive_int,
        default=30,
        help="a restart passes when it survives this many frames past the failure (or to the end)",
    )
    p.add_argument(
        "--log-stds",
        type=float,
        nargs="*",
        default=[-2.0, -2.5, -3.0],
        help="exploration noise levels to sample (none: skip)",
    )
    p.add_argument("--repeats", type=positive_int, default=2, help="seeds per noise level")
    p.add_argument(
        "--weight-scales",
        type=positive_float,
        nargs="*",
        default=[1e-5],
        help="relative sizes of the weight perturbations (none: skip)",
    )
    p.add_argument("--perturb-repeats", type=positive_int, default=8, help="seeds per weight scale")
    p.add_argument("--device", default=None)
    add_physics_flag(p, "the checkpoint's")
    args = p.parse_args(argv)
    device = args.device or default_device()
    ckpt = load_checkpoint(args.checkpoint)
    cfg = checkpoint_config(ckpt)
    if args.physics:
        cfg.env.sim.physics = args.physics
    policy = policy_from_checkpoint(ckpt, device)
    motions = load_motions(args.motions or ckpt.get("motion_specs") or None, device=device, progress=False)
    if args.clips:
        motions = motions.select(clip_names(args.clips))
    common = {
        "checkpoint": args.checkpoint,
        "speed": args.speed,
        "device": device_name(device),
        "clips": motions.num_clips,
    }

    evaluator = ClipEvaluator(motions, device, cfg.env)
    common["physics"] = evaluator.env.art.physics
    full = evaluator.run(policy, speed=args.speed)
    failed = [i for i, r in enumerate(full) if not r.success]
    emit({**common, "case": "from_first_frame", "failed": len(failed), **_shares(full)})

    if failed and args.leads:
        sub = motions.subset(failed)
        restarts = ClipEvaluator(sub, device, cfg.env)
        fail_at = np.array([full[i].survived_frames for i in failed])
        for lead in args.leads:
            starts = np.maximum(fail_at - lead, 0)
            out = play(restarts, policy, args.speed, start_frames=starts)
            passed = [
                r.survived_frames >= min(fail_at[j] - starts[j] + args.window, r.frames) for j, r in enumerate(out)
            ]
            emit(
                {
                    **common,
                    "case": "restart_before_failure",
                    "lead_frames": lead,
                    "window_frames": args.window,
                    "failed": len(failed),
                    "passed_the_failure": int(sum(passed)),
                    "succeeded_to_the_end": int(sum(r.success for r in out)),
                    "passed_clips": sorted(sub.clips[j].name for j, ok in enumerate(passed) if ok),
                }
            )

    if args.log_stds:
        configured = policy.log_std.clone()
        for log_std in args.log_stds:
            policy.log_std.fill_(log_std)
            runs = [_shares(play(evaluator, policy, args.speed, noise_seed=seed)) for seed in range(args.repeats)]
            emit(
                {
                    **common,
                    "case": "exploration_noise",
                    "log_std": log_std,
                    "repeats": args.repeats,
                    "trained_log_std": float(configured[0]),
                    "success": float(np.mean([r["success"] for r in runs])),
                    "survived_share": float(np.mean([r["survived_share"] for r in runs])),
                }
            )
        policy.log_std.copy_(configured)

    names = [c.name for c in motions.clips]
    unperturbed = np.array([r.success for r in full])
    for scale in args.weight_scales:
        runs = [
            evaluator.run(perturbed_actor(policy, scale, seed), speed=args.speed)
            for seed in range(args.perturb_repeats)
        ]
        succeeded = np.array([[r.success for r in run] for run in runs])  # repeats x clips
        rates, per_seed = succeeded.mean(axis=0), succeeded.mean(axis=1)
        flipping = [i for i, rate in enumerate(rates) if 0 < rate < 1 or bool(rate) != unperturbed[i]]
        emit(
            {
                **common,
                "case": "weight_perturbation",
                "relative_scale": scale,
                "repeats": args.perturb_repeats,
                "unperturbed_success": float(unperturbed.mean()),
                "success_each": [round(float(x), 4) for x in per_seed],
                "survived_share_each": [round(_shares(run)["survived_share"], 4) for run in runs],
                "success_mean": float(per_seed.mean()),
                "success_sd": float(per_seed.std(ddof=1)) if len(per_seed) > 1 else 0.0,
                "clips_that_flip": len(flipping),
                "flipping_clips": {
                    names[i]: {"unperturbed": bool(unperturbed[i]), "success_rate": float(rates[i])} for i in flipping
                },
            }
        )
    return 0


def perturbed_actor(policy, scale: float, seed: int):
    """A copy of ``policy`` whose actor weights carry Gaussian noise of ``scale`` times each
    tensor's mean absolute value (seeded on the CPU, so every device draws the same noise)."""
    out = copy.deepcopy(policy)
    generator = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for weight in out.actor.parameters():
            noise = torch.randn(weight.shape, generator=generator, dtype=torch.float32)
            weight.add_((noise * scale * weight.abs().mean().item()).to(weight.device, weight.dtype))
    return out


if __name__ == "__main__":
    sys.exit(main())
