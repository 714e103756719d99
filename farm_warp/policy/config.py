"""Policy sizes and FARM's mixture-of-experts options. Sizes are config, not code: each preset's
values are in training/presets.py; the defaults here are the paper's."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal, get_args

# FARM's ablations (Table 3) as one switch:
#   res_moe   residual MoE + speed-aware router (SAR) + dynamic expert assignment (DEA): FARM
#   fa_only   no MoE: the base policy fine-tuned on accelerated motions
#   no_sar    Res-MoE without the router's speed supervision
#   top1      hard top-1 routing over {base only, expert 1, ..., expert E}
#   top2      hard top-2 routing over the experts
#   full_moe  FARM with the base transformer and encoders trained too
MoEVariant = Literal["res_moe", "fa_only", "no_sar", "top1", "top2", "full_moe"]
# How the experts run (the same actions and gradients either way, tests/test_policy.py):
#   dense   every expert on every row, inactive rows weighted 0: static shapes, no host syncs
#           (CUDA graphs, ONNX); the default, the faster on a GPU (docs/benchmarks.md)
#   stacked as dense, with the experts side by side in the same kernels: one GEMM per weight of
#           a layer for all experts (batched over them), one attention call, one layer norm;
#           slower than dense on one H200 (the weights stacked in every forward)
#   gather  each expert on the rows assigned to it: the least arithmetic, but a host sync per
#           expert per forward and a new row count every minibatch
MoEExecution = Literal["gather", "dense", "stacked"]
# How the transformer's attention runs (the same result to rounding, tests/test_policy.py):
#   fused   PyTorch's fused kernel (scaled_dot_product_attention: cuDNN or flash on a GPU)
#   matmul  the scores (batch, heads, T, T) in two matmuls and a softmax, in float32: the tracker
#           has 17 tokens, where the fused kernels' tiles of 64 or 128 tokens sit mostly empty;
#           measured slower on one H100 all the same (the rollout's forward +34%, FARM's
#           update +7%, docs/benchmarks.md), so fused is the default
AttentionKind = Literal["fused", "matmul"]

# The policy kinds PolicyConfig.kind names: an Actor subclass (policy/kinds.py) or "module:Class".
POLICY_KINDS: dict[str, object] = {}


def register_policy_kind(name: str, target: object) -> None:
    """Make ``name`` a value of ``PolicyConfig.kind``: ``target`` is the Actor subclass or "module:Class"."""
    if not name.isidentifier():
        raise ValueError(f"policy kind {name!r} must be an identifier")
    POLICY_KINDS[name] = target


register_policy_kind("tracker", "farm_warp.policy.tracker:FCTracker")
register_policy_kind("residual_moe", "farm_warp.policy.moe:ResidualMoETracker")


@dataclass
class MoEConfig:
    """The residual_moe kind's options (and the variant a FARM run trains, fa_only included)."""

    variant: MoEVariant = "res_moe"
    num_experts: int = 2
    router_hidden: int = 256
    lambda_speed: float = 1.0  # weight of the router's cross-entropy on speed tertiles
    execution: MoEExecution = "dense"

    @property
    def uses_sar(self) -> bool:
        return self.variant in ("res_moe", "top1", "top2", "full_moe")

    @property
    def freezes_base(self) -> bool:
        return self.variant in ("res_moe", "no_sar", "top1", "top2")


@dataclass
class PolicyConfig:
    """The policy: its kind (policy/kinds.py: "tracker", the MaskedMimic FC tracker, tokens ->
    transformer encoder -> token 0 -> output MLP; "residual_moe", FARM's experts on top of it,
    set by ``moe``) and the tracker's sizes, which every kind here builds on."""

    kind: str = "tracker"
    token_dim: int = 512
    encoder_hidden: tuple[int, ...] = (256, 256)  # self and target MLPs: obs -> 256 -> 256 -> token
    terrain_hidden: tuple[int, ...] = (256, 256)  # FARM: two hidden layers of 256
    layers: int = 4
    heads: int = 4
    feedforward: int = 1024
    output_hidden: tuple[int, ...] = (1024, 1024, 1024)
    log_std: float = -2.9  # fixed exploration noise
    # Scales the output layer's initial weights (and zeroes its bias): near 0 the untrained
    # policy outputs a ~ 0, the reference replay with residual targets; 1 is torch's default.
    head_init_scale: float = 1.0
    critic_hidden: tuple[int, ...] = (1024, 1024, 1024, 1024)
    attention: AttentionKind = "fused"
    moe: MoEConfig = field(default_factory=MoEConfig)

    def validate(self) -> None:
        if self.kind not in POLICY_KINDS:
            raise ValueError(f"PolicyConfig.kind must be one of {', '.join(POLICY_KINDS)}, got {self.kind!r}")
        if self.token_dim % self.heads:
            raise ValueError(f"token_dim {self.token_dim} must be divisible by heads {self.heads}")
        if self.head_init_scale < 0:
            raise ValueError(f"PolicyConfig.head_init_scale must be >= 0, got {self.head_init_scale}")
        if self.attention not in get_args(AttentionKind):
            raise ValueError(f"PolicyConfig.attention must be one of {get_args(AttentionKind)}, got {self.attention!r}")
        if self.moe.num_experts < 1:
            raise ValueError("MoEConfig.num_experts must be >= 1")
        if self.moe.execution not in get_args(MoEExecution):
            raise ValueError(f"MoEConfig.execution must be one of {get_args(MoEExecution)}, got {self.moe.execution!r}")
