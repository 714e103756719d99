"""Policy files: the checkpoint format, read strictly and written atomically, and the policy
rebuilt from one. Loaded with ``weights_only=True`` (no arbitrary unpickling).

A training checkpoint holds the policy (and normalisers), the optimisers, the counters, every
RNG state, the env's state, the training config and the motion manifest (``Trainer.state_dict``;
``training/checkpoint.py`` says how a run starts from one). A weights-only file keeps what
evaluating, mining and fine-tuning need (``WEIGHTS_KEYS``). With weight averaging ``policy`` is
the average, the weights that were evaluated, and ``policy_train`` the raw weights.
"""

from __future__ import annotations

import functools
import hashlib
import warnings
from pathlib import Path

import torch
from torch import nn

from farm_warp import skeleton as sk
from farm_warp.policy.actor_critic import ActorCritic
from farm_warp.policy.config import PolicyConfig
from farm_warp.utils.configs import from_dict
from farm_warp.utils.io import atomic_path
from farm_warp.utils.names import listed

FORMAT = "farm_warp.checkpoint/1"


class CheckpointError(ValueError):
    def __init__(self, path: str | Path, problem: str):
        super().__init__(f"{path}: {problem}")


class BaseWeightsError(ValueError):
    pass


def check_keys(own: dict[str, torch.Tensor], state: dict[str, torch.Tensor], what: str) -> None:
    """Raise naming every missing, unexpected or mis-shaped key of ``state`` against ``own``."""
    missing = sorted(set(own) - set(state))
    unexpected = sorted(set(state) - set(own))
    shapes = sorted(k for k in set(own) & set(state) if tuple(own[k].shape) != tuple(state[k].shape))
    if not (missing or unexpected or shapes):
        return
    parts = []
    if missing:
        parts.append(f"missing keys [{listed([repr(k) for k in missing])}]")
    if unexpected:
        parts.append(f"unexpected keys [{listed([repr(k) for k in unexpected])}]")
    if shapes:
        parts.append(
            "shape mismatches "
            + ", ".join(f"{k}: {tuple(state[k].shape)} vs {tuple(own[k].shape)}" for k in shapes[:6])
        )
    raise BaseWeightsError(f"{what} does not match the model: " + "; ".join(parts))


def load_strict(module: nn.Module, state: dict[str, torch.Tensor], what: str) -> None:
    """load_state_dict that names every missing, unexpected or mis-shaped key."""
    check_keys(module.state_dict(), state, what)
    module.load_state_dict(state, strict=True)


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
        with warnings.catch_warnings():  # torch's own notes on foreign files; the error below says it
            warnings.simplefilter("ignore")
            ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # truncated file, foreign pickle, not a torch file
        raise CheckpointError(path, _unreadable(path, e)) from None
    if not isinstance(ckpt, dict) or ckpt.get("format") != FORMAT:
        got = ckpt.get("format") if isinstance(ckpt, dict) else type(ckpt).__name__
        raise CheckpointError(path, f"not a farm_warp checkpoint (format {got!r}, expected {FORMAT!r})")
    for key in ("config", "policy", "obs_shapes"):
        if key not in ckpt:
            raise CheckpointError(path, f"incomplete checkpoint: no '{key}'")
    _name_policy_kind(ckpt)
    if "critic_file" in ckpt:
        _join_critic(ckpt, path)
    ckpt["path"] = str(path)
    return ckpt


def _name_policy_kind(ckpt: dict) -> None:
    """A checkpoint written before policy kinds (an ``is_moe`` flag; the shipped base_fast.pt
    among them) names its kind as today's do, in its policy config."""
    legacy = ckpt.pop("is_moe", None)
    policy = ckpt["config"].get("policy") if isinstance(ckpt["config"], dict) else None
    if isinstance(policy, dict) and "kind" not in policy:
        policy["kind"] = "residual_moe" if legacy else "tracker"


def critic_path(path: str | Path) -> Path:
    """Where a weights-only file written with ``critic_apart`` keeps its critic: beside it."""
    path = Path(path)
    return path.with_name(f"{path.stem}_critic{path.suffix}")


def _join_critic(ckpt: dict, path: Path) -> None:
    """The critic a weights-only file keeps apart, back into its policy. Where the critic file is
    absent the checkpoint is the actor alone (``critic_missing`` names the file): enough to
    evaluate, mine, export ONNX and start FARM; what trains this policy on calls
    ``require_critic``. A critic file that is there but is not this actor's is an error, except
    for an actor renamed since its export: it still names its old critic, which may now be
    another export's. Such an actor pairs with the critic under its new name where that one is
    its own, and is otherwise the actor alone (what needs the critic says why)."""
    recorded = path.parent / str(ckpt.pop("critic_file"))
    renamed = recorded.name != critic_path(path).name
    candidates = [recorded, critic_path(path)] if renamed else [recorded]
    found = [_read_critic(c) for c in candidates if c.exists()]
    fingerprint = weights_fingerprint(ckpt["policy"]) if found else None  # hashing the actor: only to pair
    for part in found:
        if part.get("actor_fingerprint") == fingerprint:
            ckpt["policy"].update(part["critic"])
            return
    if not found:
        ckpt["critic_missing"] = recorded.name
        return
    if not renamed:
        raise CheckpointError(
            recorded, f"is the critic of other weights than {path.name}'s (written by another export)"
        )
    ckpt["critic_missing"] = recorded.name
    ckpt["critic_missing_why"] = (
        f"{path.name} was exported beside {recorded.name} and renamed since, and the critic there now is another"
        f" export's; export it again under its new name (python -m farm_warp.export --checkpoint OLD.pt"
        f" --weights {path.name} --critic-apart)"
    )


def _read_critic(cpath: Path) -> dict:
    try:
        part = torch.load(cpath, map_location="cpu", weights_only=True)
    except Exception as e:
        raise CheckpointError(cpath, _unreadable(cpath, e)) from None
    if not isinstance(part, dict) or part.get("format") != CRITIC_FORMAT:
        raise CheckpointError(cpath, f"not a farm_warp critic file (expected format {CRITIC_FORMAT!r})")
    return part


def _unreadable(path: Path, error: Exception) -> str:
    """One line saying what the file is instead, without torch's multi-line text."""
    import zipfile

    expected = "expected a .pt checkpoint written by farm_warp.train or farm_warp.export"
    try:
        with zipfile.ZipFile(path) as z:
            names = z.namelist()
    except (zipfile.BadZipFile, OSError):
        names = None
    if names is not None and names and all(n.endswith(".npy") for n in names):
        return f"is a numpy .npz archive (a motion file?), not a checkpoint; {expected}"
    with open(path, "rb") as f:
        head = f.read(4)
    if head == b"PK\x03\x04" and names is None:
        return f"is truncated or damaged (an incomplete zip archive); {expected}"
    if names is None and head[:1] == b"\x80":
        return f"is a plain pickle, which is never loaded (untrusted code); {expected}"
    if names is None:
        return f"is not a torch file (neither a zip archive nor a pickle); {expected}"
    kind = type(error).__name__
    first = str(error).strip().splitlines()[0][:160] if str(error).strip() else ""
    return f"cannot be read as a checkpoint ({kind}: {first}); {expected}"


def policy_config(ckpt: dict) -> PolicyConfig:
    """The architecture a checkpoint's policy was built with (its config's ``policy`` part)."""
    try:
        return from_dict(PolicyConfig, ckpt["config"]["policy"], where="checkpoint policy config")
    except (KeyError, TypeError, ValueError) as e:
        raise CheckpointError(
            ckpt.get("path", "checkpoint"), f"policy config does not match this farm_warp ({e})"
        ) from None


def policy_kind(ckpt: dict) -> str:
    return policy_config(ckpt).kind


def require_critic(ckpt: dict, needed_by: str) -> None:
    """Refuse an actor-only checkpoint (its critic file absent) where ``needed_by`` trains or
    writes the whole policy."""
    if "critic_missing" in ckpt:
        why = ckpt.get(
            "critic_missing_why", f"keeps its critic apart in {ckpt['critic_missing']}, which is missing beside it"
        )
        raise CheckpointError(
            ckpt.get("path", "checkpoint"),
            f"{why}; {needed_by} needs its critic (evaluating, mining, --onnx and starting FARM need the actor alone)",
        )


def without_critic(state: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    return {k: v for k, v in state.items() if not k.startswith(CRITIC_PREFIX)}


def policy_from_checkpoint(ckpt: dict, device: str | torch.device) -> ActorCritic:
    """Rebuild the ActorCritic the checkpoint was trained with and load its weights strictly. An
    actor-only checkpoint loads every key but the critic's, strictly too; its critic keeps its
    initial weights, which nothing that acts deterministically reads."""
    shapes = {k: tuple(v) for k, v in ckpt["obs_shapes"].items()}
    policy = ActorCritic(policy_config(ckpt), shapes, ckpt.get("action_dim", sk.NUM_DOFS))
    if "critic_missing" in ckpt:
        own = policy.state_dict()
        try:
            check_keys(without_critic(own), ckpt["policy"], "the checkpoint's actor")
        except ValueError as e:
            raise CheckpointError(ckpt.get("path", "checkpoint"), str(e)) from None
        policy.load_state_dict({**own, **ckpt["policy"]}, strict=True)
    else:
        load_policy_weights(policy, ckpt)
    return policy.to(device)


def load_base_weights(
    policy: ActorCritic, state: dict[str, torch.Tensor], what: str = "the base checkpoint", critic: bool = True
) -> None:
    """A base policy's weights as the start of fine-tuning ``policy``, strictly: its actor into
    the kind's ``base_module()``, its critic and normalisers as they are; the kind's own new
    parts (FARM's experts and router) keep their initial weights. ``critic=False``: the base is
    its actor alone and ``policy``'s critic keeps its initial weights. Raises BaseWeightsError
    naming every missing, unexpected or mis-shaped key."""
    module = policy.actor.base_module()
    prefix = next((f"{name}." for name, m in policy.named_modules() if m is module and name), None)
    if prefix is None:
        raise BaseWeightsError(f"{type(policy.actor).__name__}.base_module() is no submodule of the policy")
    base_actor = {prefix + k[len("actor.") :]: v for k, v in state.items() if k.startswith("actor.")}
    rest = {k: v for k, v in state.items() if not k.startswith("actor.")}
    own = policy.state_dict()
    expected = {k: v for k, v in own.items() if k.startswith(prefix) or not k.startswith("actor.")}
    check_keys(expected if critic else without_critic(expected), {**base_actor, **rest}, what)
    own.update(base_actor)
    own.update(rest)
    policy.load_state_dict(own, strict=True)
    policy.actor.after_base_loaded()


def load_policy_weights(policy: ActorCritic, ckpt: dict, hint: str = "") -> None:
    """The checkpoint's policy weights into ``policy``, strictly: a mismatch is a CheckpointError
    naming the file and every missing, unexpected or mis-shaped key (then ``hint``)."""
    try:
        load_strict(policy, ckpt["policy"], "the checkpoint's policy")
    except ValueError as e:
        raise CheckpointError(ckpt.get("path", "checkpoint"), f"{e}{hint}") from None


# What a weights-only file keeps: enough to evaluate, mine, fine-tune from, and report.
WEIGHTS_KEYS = (
    "config",
    "obs_shapes",
    "action_dim",
    "motion_specs",
    "motion_manifest",
    "iteration",
    "env_steps",
    "train_seconds",
    "eval",
    "base_checkpoint",
    "base_fingerprint",
    "averaged_from",
)
NORMALIZER_PREFIXES = ("obs_norm.", "value_norm.")  # kept at full precision in weights-only files


def weights_fingerprint(policy: dict[str, torch.Tensor]) -> str:
    """A short hash of a policy's weights that a float16 weights-only copy shares with its
    float32 original: float weights are hashed as float16, the normalisers (which the copy keeps
    as they are) byte for byte. A FARM run records its base's; evaluate checks the pair."""
    h = hashlib.sha256()
    for k in sorted(policy):
        v = policy[k].detach().cpu()
        if v.is_floating_point() and not k.startswith(NORMALIZER_PREFIXES):
            v = v.half()
        h.update(k.encode())
        h.update(str(tuple(v.shape)).encode())
        h.update(v.contiguous().reshape(-1).view(torch.uint8).numpy().tobytes())
    return h.hexdigest()[:16]


def base_fingerprint(policy: dict[str, torch.Tensor]) -> str:
    """The fingerprint a FARM run records of its base: the actor and normalisers, not the critic,
    so that the base's actor alone (its critic file kept elsewhere) still identifies it."""
    return weights_fingerprint(without_critic(policy))


def check_pair(base: dict, farm: dict) -> str | None:
    """Why ``farm`` was not fine-tuned from ``base`` (None if it was, by the weights it recorded).
    FARM runs before 2026-12-23 hashed the base's critic too: with the critic there, that matches."""
    recorded = farm.get("base_fingerprint")
    where = farm.get("path", "checkpoint")
    if recorded is None:
        return f"{where} does not record which base it was fine-tuned from (trained before base fingerprints)"
    found = base_fingerprint(base["policy"])
    whole = weights_fingerprint(base["policy"]) if "critic_missing" not in base else None
    if recorded not in (found, whole):
        return (
            f"{where} was fine-tuned from a base with weights {recorded}, not from {base.get('path', 'the base')} "
            f"({found}): the comparison is not FARM against its own base"
        )
    return None


def weights_only(ckpt: dict, half: bool = True) -> dict:
    """A checkpoint without optimiser, RNG and env state (not resumable; loadable by evaluate and
    as --base-checkpoint). ``half``: float32 weights stored as float16 (the normalisers' counts
    and statistics stay float32 / float64, where the precision matters)."""
    policy = {}
    for k, v in ckpt["policy"].items():
        keep = not half or v.dtype != torch.float32 or k.startswith(NORMALIZER_PREFIXES)
        policy[k] = v if keep else v.half()
    out = {k: ckpt[k] for k in WEIGHTS_KEYS if k in ckpt}
    out.update({"format": FORMAT, "policy": policy, "weights_only": True})
    return out


CRITIC_FORMAT = "farm_warp.critic/1"
CRITIC_PREFIX = "critic."


def save_weights(ckpt: dict, path: str | Path, half: bool = True, critic_apart: bool = False) -> list[Path]:
    """A weights-only file at ``path``. ``critic_apart``: the critic goes to ``critic_path(path)``
    beside it (the wide critic alone is about 19 MB in float16), paired by a fingerprint of the
    rest; loaders join the two and refuse either one alone. Returns the files written."""
    path = Path(path)
    out = weights_only(ckpt, half)
    parts = [(path, out)]
    if critic_apart:
        critic = {k: v for k, v in out["policy"].items() if k.startswith(CRITIC_PREFIX)}
        if not critic:
            raise CheckpointError(ckpt.get("path", "checkpoint"), "its policy has no critic to keep apart")
        out["policy"] = {k: v for k, v in out["policy"].items() if k not in critic}
        cpath = critic_path(path)
        out["critic_file"] = cpath.name
        part = {"format": CRITIC_FORMAT, "critic": critic, "actor_fingerprint": weights_fingerprint(out["policy"])}
        parts.insert(0, (cpath, part))  # the critic first: the file naming it never exists without it
    for where, payload in parts:
        with atomic_path(where, suffix=".pt") as tmp:
            torch.save(payload, tmp)
    return [where for where, _ in reversed(parts)]


def average_checkpoints(ckpts: list[dict]) -> dict:
    """The mean of several checkpoints' policy weights (checkpoint averaging), as a weights-only
    checkpoint: nearby iterates of one run average out the noise of their last updates.

    Every floating-point tensor (the normalisers' statistics too) is averaged in float64 and kept
    in the widest input dtype; integer tensors must agree. The checkpoints must share the policy
    architecture, the observation shapes and the stage. The config, counters and motion manifest
    are the latest (highest iteration) checkpoint's; its in-training evaluation is dropped, since
    it scored other weights; ``averaged_from`` lists the sources."""
    if not ckpts:
        raise ValueError("average_checkpoints needs at least one checkpoint")
    latest = max(ckpts, key=lambda c: int(c.get("iteration", 0)))
    ref_where = latest.get("path", "checkpoint")
    for c in ckpts:
        where = c.get("path", "checkpoint")
        if policy_kind(c) != policy_kind(latest):
            raise CheckpointError(
                where, f"a {policy_kind(c)} policy cannot be averaged with {ref_where}'s ({policy_kind(latest)})"
            )
        if c["config"].get("policy") != latest["config"].get("policy"):
            raise CheckpointError(
                where,
                f"its policy config differs from {ref_where}'s; only checkpoints of one "
                "policy architecture can be averaged",
            )
        if {k: tuple(v) for k, v in c["obs_shapes"].items()} != {k: tuple(v) for k, v in latest["obs_shapes"].items()}:
            raise CheckpointError(where, f"observation shapes {c['obs_shapes']} differ from {ref_where}'s")
        policy_from_checkpoint(c, "cpu")  # every key and shape, strictly (names the file)
    policy = {}
    for k, ref in latest["policy"].items():
        values = [c["policy"][k] for c in ckpts]
        if ref.is_floating_point():
            dtype = functools.reduce(torch.promote_types, (v.dtype for v in values))
            policy[k] = (sum(v.double() for v in values) / len(values)).to(dtype)
            continue
        for c, v in zip(ckpts, values, strict=True):
            if not torch.equal(v, ref):
                raise CheckpointError(
                    c.get("path", "checkpoint"),
                    f"{k} (not floating point) differs from {ref_where}'s and cannot be averaged",
                )
        policy[k] = ref
    out = weights_only(dict(latest, policy=policy), half=False)
    out.pop("eval", None)
    out["averaged_from"] = [
        {
            "path": str(c.get("path", "")),
            "iteration": int(c.get("iteration", 0)),
            "env_steps": int(c.get("env_steps", 0)),
        }
        for c in ckpts
    ]
    out["path"] = f"mean of {len(ckpts)} checkpoints"
    return out
