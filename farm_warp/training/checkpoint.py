"""How a training run starts from a checkpoint: ``--resume`` continues that run exactly,
``--init-from`` starts a new run from its policy, FARM fine-tunes a base. The file format and
the policy's loading live in ``policy/files.py``; what a resume restores, in
``Trainer.state_dict``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from farm_warp.policy.files import CheckpointError
from farm_warp.training.config import TrainConfig
from farm_warp.utils.configs import from_dict

StartMode = Literal["resume", "init", "fine_tune"]


@dataclass
class Start:
    """How a run uses a checkpoint: ``resume`` continues that run exactly (its config, optimiser,
    RNGs and env state); ``init`` starts a new run from its policy (fresh optimiser and episodes,
    the counters go on); ``fine_tune`` starts a FARM run on a base policy (FARM's stage)."""

    mode: StartMode
    checkpoint: dict

    @classmethod
    def resume(cls, ckpt: dict) -> Start:
        return cls("resume", ckpt)

    @classmethod
    def init_from(cls, ckpt: dict) -> Start:
        return cls("init", ckpt)

    @classmethod
    def fine_tune(cls, base: dict) -> Start:
        return cls("fine_tune", base)


def checkpoint_config(ckpt: dict) -> TrainConfig:
    try:
        return from_dict(TrainConfig, upgrade_config(ckpt["config"]), where="checkpoint config")
    except (TypeError, ValueError) as e:
        raise CheckpointError(ckpt.get("path", "checkpoint"), f"config does not match this farm_warp ({e})") from None


def upgrade_config(config: dict) -> dict:
    """A config written before the reward table (flat ``w_<term>`` and ``k_<term>`` keys, the
    shipped base_fast.pt among them) as today's, each shaped term a weight and a scale."""
    reward = config.get("env", {}).get("reward", {})
    flat = [k for k in reward if k.startswith(("w_", "k_"))]
    if not flat:
        return config
    table = {k: v for k, v in reward.items() if k not in flat}
    for k in flat:
        if k.startswith("w_"):
            table[k[2:]] = {"weight": reward[k], "scale": reward.get("k_" + k[2:])}
    return {**config, "env": {**config["env"], "reward": table}}


# What a run checks of a checkpoint before it takes anything from it; the Trainer then loads what
# it needs itself (Trainer.load_state_dict, Trainer's init and FARM starts).
def check_resumable(ckpt: dict, manifest: list[dict]) -> None:
    """A checkpoint that ``--resume`` can continue exactly on the motions of ``manifest``."""
    where = ckpt.get("path", "checkpoint")
    if ckpt.get("weights_only"):
        raise CheckpointError(
            where,
            "holds weights only (no optimiser or env state): evaluate it, or start a new "
            "run from its policy; resuming needs a training checkpoint",
        )
    saved = [(m["name"], m["sha256_16"]) for m in ckpt.get("motion_manifest", [])]
    if saved != [(m["name"], m["sha256_16"]) for m in manifest]:
        raise CheckpointError(
            where,
            "was trained on other motions than the ones given now (the motion manifests "
            "differ); resume with the same motions",
        )


def check_stage(ckpt: dict, trains_moe: bool) -> None:
    """A policy a new run of this stage can start from (--init-from: the same kind of policy)."""
    if bool(ckpt.get("is_moe")) != trains_moe:
        raise CheckpointError(
            ckpt.get("path", "checkpoint"),
            "is a MoE (FARM) checkpoint"
            if ckpt.get("is_moe")
            else "is a base checkpoint, and this run trains a MoE (fine-tune it instead)",
        )


def check_base(base: dict, shapes: dict[str, tuple[int, ...]]) -> None:
    """A base policy FARM can fine-tune in an env with these observation shapes."""
    where = base.get("path", "base checkpoint")
    if base.get("is_moe"):
        raise CheckpointError(where, "is a MoE (FARM) checkpoint; FARM fine-tunes a base-stage checkpoint")
    base_shapes = {k: tuple(v) for k, v in base["obs_shapes"].items()}
    if base_shapes != shapes:
        raise CheckpointError(where, f"observation shapes {base_shapes} differ from this env's {shapes}")
