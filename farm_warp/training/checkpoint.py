"""How a training run starts from a checkpoint: ``--resume`` continues that run exactly,
``--init-from`` starts a new run from its policy, FARM fine-tunes a base. The file format and
the policy's loading live in ``policy/files.py``; what a resume restores, in
``Trainer.state_dict``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from farm_warp.policy.files import CheckpointError, policy_kind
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
        refuse_weights_only(ckpt)
        return cls("resume", ckpt)

    @classmethod
    def init_from(cls, ckpt: dict) -> Start:
        return cls("init", ckpt)

    @classmethod
    def fine_tune(cls, base: dict) -> Start:
        return cls("fine_tune", base)


def resumed(start: Start | None) -> dict | None:
    """The checkpoint that ``start`` resumes exactly, or None for a new run (fresh, init, FARM)."""
    return start.checkpoint if start is not None and start.mode == "resume" else None


def checkpoint_config(ckpt: dict) -> TrainConfig:
    try:
        config = upgrade_config(ckpt["config"])
        return from_dict(TrainConfig, config, where="checkpoint config")
    except (TypeError, ValueError) as e:
        raise CheckpointError(ckpt.get("path", "checkpoint"), f"config does not match this farm_warp ({e})") from None


def reward_note(cfg: TrainConfig, where: str) -> str | None:
    """One header line when a checkpoint's reward table lacks terms registered since (they load
    at weight 0, the reward it was trained with), else None."""
    missing = cfg.env.reward.missing
    if not missing:
        return None
    names = ", ".join(missing)
    return (
        f"reward: {where} was trained without {names}: at weight 0, as it was trained "
        f"(--set env.reward.{missing[0]}.weight=W turns it on)"
    )


def upgrade_config(config: dict) -> dict:
    """A config written before the reward table took every term's form (flat ``w_<term>`` and
    ``k_<term>`` keys, the shipped base_fast.pt among them; then ``power_coef`` and
    ``power_free_steps`` beside the table) as today's: each term a Term."""
    reward = config.get("env", {}).get("reward", {})
    old = [k for k in reward if k.startswith(("w_", "k_")) or k in ("power_coef", "power_free_steps")]
    if not old:
        return config
    table = {k: v for k, v in reward.items() if k not in old}
    for k in old:
        if k.startswith("w_"):
            if "k_" + k[2:] not in reward:
                raise ValueError(f"reward weight {k} has no scale k_{k[2:]}")
            table[k[2:]] = {"weight": reward[k], "scale": reward["k_" + k[2:]]}
    if "power_coef" in reward:
        table["power"] = {
            "weight": reward["power_coef"],
            "scale": None,
            "free_steps": reward.get("power_free_steps", 0),
        }
    return {**config, "env": {**config["env"], "reward": table}}


# What a run checks of a checkpoint before it takes anything from it; the Trainer then loads what
# it needs itself (Trainer.load_state_dict, Trainer's init and FARM starts).
def refuse_weights_only(ckpt: dict) -> None:
    """Resuming continues a run exactly: it needs the optimiser and env state a weights file lacks."""
    if ckpt.get("weights_only"):
        raise CheckpointError(
            ckpt.get("path", "checkpoint"),
            "holds weights only (no optimiser or env state): evaluate it, or start a new "
            "run from its policy (--init-from); resuming needs a training checkpoint",
        )


def check_resumable(ckpt: dict, manifest: list[dict]) -> None:
    """A checkpoint that ``--resume`` can continue exactly on the motions of ``manifest``."""
    where = ckpt.get("path", "checkpoint")
    refuse_weights_only(ckpt)
    saved = [(m["name"], m["sha256_16"]) for m in ckpt.get("motion_manifest", [])]
    if saved != [(m["name"], m["sha256_16"]) for m in manifest]:
        raise CheckpointError(
            where,
            "was trained on other motions than the ones given now (the motion manifests "
            "differ); resume with the same motions",
        )


def check_stage(ckpt: dict, kind: str) -> None:
    """A policy a new run can start from with --init-from: one of the run's policy kind."""
    theirs = policy_kind(ckpt)
    if theirs != kind:
        hint = " (fine-tune it with --stage farm --base-checkpoint instead)" if kind != "tracker" else ""
        raise CheckpointError(
            ckpt.get("path", "checkpoint"), f"holds a {theirs} policy, and this run trains a {kind} policy{hint}"
        )


def check_base(base: dict, shapes: dict[str, tuple[int, ...]], base_kind: str | None) -> None:
    """A base policy the run's policy kind can fine-tune (``base_kind``: the kind it starts from),
    in an env with these observation shapes."""
    where = base.get("path", "base checkpoint")
    theirs = policy_kind(base)
    if base_kind is None:
        raise CheckpointError(where, "this run's policy kind is not fine-tuned from a base policy")
    if theirs != base_kind:
        raise CheckpointError(
            where, f"holds a {theirs} policy; FARM fine-tunes a {base_kind} policy (a checkpoint of --stage base)"
        )
    base_shapes = {k: tuple(v) for k, v in base["obs_shapes"].items()}
    if base_shapes != shapes:
        raise CheckpointError(where, f"observation shapes {base_shapes} differ from this env's {shapes}")
