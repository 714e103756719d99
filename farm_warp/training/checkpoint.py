"""Checkpoints: written atomically, loaded with ``weights_only=True`` (no arbitrary unpickling).

A checkpoint holds the policy (and normalisers), the optimisers, the iteration and env-step
counts, every RNG state, the env's state, the training config and the motion manifest, so
``--resume`` continues a run exactly and ``evaluate`` rebuilds the policy from it alone.
"""

from __future__ import annotations

from pathlib import Path

import torch

from farm_warp.policy.actor_critic import ActorCritic
from farm_warp.training.config import TrainConfig
from farm_warp.utils.configs import from_dict
from farm_warp.utils.io import atomic_path

FORMAT = "farm_warp.checkpoint/1"


class CheckpointError(ValueError):
    def __init__(self, path: str | Path, problem: str):
        super().__init__(f"{path}: {problem}")


def save_checkpoint(path: str | Path, payload: dict) -> Path:
    path = Path(path)
    with atomic_path(path, suffix=".pt") as tmp:
        torch.save({"format": FORMAT, **payload}, tmp)
    return path


def load_checkpoint(path: str | Path) -> dict:
    path = Path(path)
    if path.is_dir():
        path = path / "checkpoints" / "latest.pt"
    if not path.exists():
        raise CheckpointError(path, "no such checkpoint")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # truncated file, foreign pickle, not a torch file
        raise CheckpointError(path, f"cannot be read as a farm_warp checkpoint ({type(e).__name__}: {e})") from None
    if not isinstance(ckpt, dict) or ckpt.get("format") != FORMAT:
        got = ckpt.get("format") if isinstance(ckpt, dict) else type(ckpt).__name__
        raise CheckpointError(path, f"not a farm_warp checkpoint (format {got!r}, expected {FORMAT!r})")
    for key in ("config", "policy", "obs_shapes", "is_moe"):
        if key not in ckpt:
            raise CheckpointError(path, f"incomplete checkpoint: no '{key}'")
    ckpt["path"] = str(path)
    return ckpt


def checkpoint_config(ckpt: dict) -> TrainConfig:
    try:
        return from_dict(TrainConfig, ckpt["config"], where="checkpoint config")
    except (TypeError, ValueError) as e:
        raise CheckpointError(ckpt.get("path", "checkpoint"), f"config does not match this farm_warp ({e})") from None


def policy_from_checkpoint(ckpt: dict, device: str | torch.device) -> ActorCritic:
    """Rebuild the ActorCritic the checkpoint was trained with and load its weights strictly."""
    cfg = checkpoint_config(ckpt)
    shapes = {k: tuple(v) for k, v in ckpt["obs_shapes"].items()}
    policy = ActorCritic(cfg.policy, shapes, ckpt.get("action_dim", 69), moe=bool(ckpt["is_moe"]))
    from farm_warp.policy.moe import load_strict

    try:
        load_strict(policy, ckpt["policy"], "the checkpoint's policy")
    except ValueError as e:
        raise CheckpointError(ckpt.get("path", "checkpoint"), str(e)) from None
    return policy.to(device)
