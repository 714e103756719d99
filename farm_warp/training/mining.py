"""Mining: the clips a base policy fails when they are played faster (FARM's data selection)."""

from __future__ import annotations

import json
from pathlib import Path

from farm_warp.evaluation.rollout import FAIL_MPJPE, evaluate_clips
from farm_warp.motion.library import MotionLibrary
from farm_warp.policy.files import policy_from_checkpoint
from farm_warp.training.checkpoint import checkpoint_config
from farm_warp.training.config import MINING_SPEED
from farm_warp.utils.io import write_text_atomic

MINED_FORMAT = "farm_warp.mined_clips/1"


def mine(
    ckpt: dict,
    motions: MotionLibrary,
    device: str,
    out_path: Path,
    speed: float = MINING_SPEED,
    threshold: float = FAIL_MPJPE,
    progress: bool = True,
    physics: str | None = None,
) -> dict:
    """Run the base policy deterministically on every clip at ``speed``; a clip is mined when its
    global MPJPE exceeds ``threshold`` at any frame. Writes and returns the clip list.
    ``physics``: the engine (SimConfig.physics; default the checkpoint's)."""
    cfg = checkpoint_config(ckpt)
    policy = policy_from_checkpoint(ckpt, device)
    if physics:
        cfg.env.sim.physics = physics
    return mine_with_policy(
        policy, cfg.env, motions, device, out_path, speed, threshold, progress, source=ckpt.get("path")
    )


def mine_with_policy(
    policy,
    env_config,
    motions: MotionLibrary,
    device: str,
    out_path: Path,
    speed: float = MINING_SPEED,
    threshold: float = FAIL_MPJPE,
    progress: bool = True,
    source: str | None = None,
) -> dict:
    """:func:`mine` for a policy in hand, evaluated in envs built like ``env_config``."""
    results = evaluate_clips(policy, motions, device, speed=speed, progress=progress, env_config=env_config)
    failed = [r for r in results if r.max_mpjpe_g > threshold]
    report = {
        "format": MINED_FORMAT,
        "checkpoint": source,
        "speed": speed,
        "threshold_m": threshold,
        "clips": [r.name for r in failed],
        "per_clip": [
            {
                "name": r.name,
                "dataset": r.dataset,
                "max_mpjpe_g_m": round(r.max_mpjpe_g, 4),
                "mined": r.max_mpjpe_g > threshold,
            }
            for r in results
        ],
    }
    write_text_atomic(out_path, json.dumps(report, indent=2) + "\n")
    return report
