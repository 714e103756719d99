"""FARM's residual mixture of experts on top of a frozen FC tracker.

Each expert is a copy (architecture and weights) of the base transformer followed by a
zero-initialised Linear(D, D), so a fresh MoE policy acts exactly like its base. The
router reads [token 0, token 1] of the input tokens (self and first target) and outputs
p over E + 1 choices. Dynamic expert assignment (DEA): k = argmax p; experts 1..k run
and z = z_base + sum_{i <= k} w_i Expert_i(z_in), with w_i = sum_{j >= i} p_j. The
speed-aware router (SAR) is trained with cross-entropy against per-minibatch speed
tertiles (see :func:`speed_labels`).
"""

from __future__ import annotations

import copy
from collections.abc import Iterable, Sequence
from functools import partial
from typing import cast

import torch
import torch.nn.functional as F
from torch import nn

from farm_warp.policy.config import MoEConfig, MoEExecution, PolicyConfig
from farm_warp.policy.kinds import Actor, ObsShapes
from farm_warp.policy.layers import mlp
from farm_warp.policy.tracker import EncoderLayer, FCTracker, encoder_layer


def dea_assignment(p: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Dynamic expert assignment. p (B, E + 1) -> active (B, E) bool, weights (B, E).

    Expert i (1-based) runs where argmax p >= i, weighted by w_i = sum_{j >= i} p_j."""
    k = p.argmax(dim=-1)
    e = p.shape[-1] - 1
    index = torch.arange(1, e + 1, device=p.device)
    active = k[:, None] >= index[None]
    tail = torch.flip(torch.cumsum(torch.flip(p, dims=[-1]), dim=-1), dims=[-1])  # tail[:, i] = sum_{j >= i} p_j
    return active, tail[:, 1:]


def top1_assignment(p: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Hard top-1 over {base only, expert 1..E}: only the argmax expert runs, weighted by its p."""
    k = p.argmax(dim=-1)
    index = torch.arange(1, p.shape[-1], device=p.device)
    return k[:, None] == index[None], p[:, 1:]


def top2_assignment(p: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Hard top-2 over the experts: the two most probable experts run, weighted by their p."""
    experts = p[:, 1:]
    k = min(2, experts.shape[-1])
    top = experts.topk(k, dim=-1).indices
    active = torch.zeros_like(experts, dtype=torch.bool).scatter(1, top, True)
    return active, experts


ASSIGNMENTS = {
    "res_moe": dea_assignment,
    "no_sar": dea_assignment,
    "full_moe": dea_assignment,
    "top1": top1_assignment,
    "top2": top2_assignment,
}


def router_loss(logits: torch.Tensor, labels: torch.Tensor) -> torch.Tensor:
    """Speed-aware router: cross-entropy of the router's logits against the speed labels."""
    return F.cross_entropy(logits.float(), labels)


def speed_labels(speed: torch.Tensor, num_classes: int) -> torch.Tensor:
    """SAR labels: sort the minibatch by reference speed and split it into equal groups 0..C-1."""
    n = speed.shape[0]
    rank = torch.empty_like(speed, dtype=torch.long)
    rank[speed.argsort(stable=True)] = torch.arange(n, device=speed.device)
    return torch.div(rank * num_classes, n, rounding_mode="floor").clamp(max=num_classes - 1)


class Expert(nn.Module):
    def __init__(self, base: FCTracker, dim: int):
        super().__init__()
        self.transformer = copy.deepcopy(base.transformer)
        self.proj = nn.Linear(dim, dim)
        nn.init.zeros_(self.proj.weight)
        nn.init.zeros_(self.proj.bias)

    def forward(self, tokens: torch.Tensor) -> torch.Tensor:
        return self.proj(self.transformer(tokens)[:, 0])


def _stacked_linear(linears: Sequence[nn.Linear], x: torch.Tensor) -> torch.Tensor:
    """Expert e's Linear on x[e], for every e at once: x (E, ..., in) -> (E, ..., out).

    Where every expert reads the same input (x expanded over E, the first layer), one GEMM with
    the weights side by side; else one batched GEMM."""
    weight = torch.stack([linear.weight for linear in linears])  # (E, out, in)
    bias = torch.stack([cast(torch.Tensor, linear.bias) for linear in linears])  # (E, out)
    e, out = bias.shape
    if x.stride(0) == 0:
        y = F.linear(x[0], weight.reshape(e * out, -1), bias.reshape(-1)).unflatten(-1, (e, out))
        return y.movedim(y.dim() - 2, 0)  # a non-negative axis: ONNX's Transpose takes no -2
    y = torch.baddbmm(bias[:, None], x.reshape(e, -1, x.shape[-1]), weight.transpose(1, 2))
    return y.reshape(*x.shape[:-1], out)


def _stacked_norm(norms: Sequence[nn.LayerNorm], x: torch.Tensor) -> torch.Tensor:
    """Expert e's LayerNorm on x[e] (E, B, T, D): one normalisation, then each expert's affine
    in one kernel."""
    weight = torch.stack([norm.weight for norm in norms])[:, None, None]
    bias = torch.stack([norm.bias for norm in norms])[:, None, None]
    return torch.addcmul(bias, F.layer_norm(x, norms[0].normalized_shape, eps=norms[0].eps), weight)


def _stacked_layer(layers: Sequence[EncoderLayer], x: torch.Tensor) -> torch.Tensor:
    """EncoderLayer.forward of expert e on x[e] (E, B, T, D), all experts in the same kernels."""
    ff0 = [cast(nn.Linear, layer.ff[0]) for layer in layers]
    ff2 = [cast(nn.Linear, layer.ff[2]) for layer in layers]
    return encoder_layer(
        x,
        layers[0].heads,
        layers[0].attention,
        qkv=partial(_stacked_linear, [layer.qkv for layer in layers]),
        out=partial(_stacked_linear, [layer.out for layer in layers]),
        ff=lambda h: _stacked_linear(ff2, F.relu(_stacked_linear(ff0, h))),
        norm1=partial(_stacked_norm, [layer.norm1 for layer in layers]),
        norm2=partial(_stacked_norm, [layer.norm2 for layer in layers]),
    )


def stacked_experts(experts: Iterable[nn.Module], tokens: torch.Tensor) -> torch.Tensor:
    """Every expert on every row, as batched GEMMs over the experts (MoEConfig.execution
    "stacked"): tokens (B, T, D) -> each expert's output (E, B, D), as ``Expert.forward`` gives it."""
    chosen = [cast(Expert, expert) for expert in experts]
    x = tokens.unsqueeze(0).expand(len(chosen), *tokens.shape)
    stacks = (cast(list[EncoderLayer], list(expert.transformer.layers)) for expert in chosen)
    for layers in zip(*stacks, strict=True):
        x = _stacked_layer(layers, x)
    return _stacked_linear([expert.proj for expert in chosen], x[:, :, 0])


class ResidualMoETracker(Actor):
    """FARM's policy (kind "residual_moe"), fine-tuned from a base tracker: the base's
    tokenizer and transformer stay frozen where the variant says so (MoEConfig.freezes_base)."""

    outputs = ("actions", "active_experts")
    aux_stats = ("router_loss", "router_accuracy")
    base_kind = "tracker"
    label_source = "ref_body_speed"  # the router learns speed tertiles of the reference's mean body speed
    route_name = "moe/experts"  # logged as moe/experts_<k>: the share of rows with k active experts

    def __init__(self, cfg: PolicyConfig, obs_shapes: ObsShapes, action_dim: int):
        super().__init__()
        moe: MoEConfig = cfg.moe
        if moe.variant not in ASSIGNMENTS:
            raise ValueError(
                f"MoE variant {moe.variant!r} has no experts: it fine-tunes the base tracker itself "
                "(PolicyConfig.kind 'tracker')"
            )
        self.variant = moe.variant
        self.num_experts = moe.num_experts
        self.routes = moe.num_experts + 1  # 0, 1, ..., E active experts
        self.lambda_speed = moe.lambda_speed if moe.uses_sar else 0.0
        self.base = base = FCTracker(cfg, obs_shapes, action_dim)
        self.experts = nn.ModuleList(Expert(base, cfg.token_dim) for _ in range(moe.num_experts))
        self.router = mlp(2 * cfg.token_dim, (moe.router_hidden,), moe.num_experts + 1)
        self.assign = ASSIGNMENTS[moe.variant]
        self.execution = moe.execution
        self.freezes_base = moe.freezes_base
        if moe.freezes_base:  # the base's input MLPs and transformer stay; its output MLP learns
            for module in (base.tokenizer, base.transformer):
                for p in module.parameters():
                    p.requires_grad_(False)

    @classmethod
    def dynamic_shapes(cls, cfg: PolicyConfig) -> str | None:
        if cfg.moe.execution == "gather":
            return "gathered experts run on new row counts every minibatch: use policy.moe.execution=dense (or stacked)"
        return None

    def base_module(self) -> nn.Module:
        return self.base

    def after_base_loaded(self) -> None:
        self.refresh_experts()

    def refresh_experts(self) -> None:
        """Copy the base transformer into every expert (after loading base weights)."""
        for expert in self.experts:
            cast(Expert, expert).transformer.load_state_dict(self.base.transformer.state_dict(), strict=True)

    def frozen_features(self, obs: dict[str, torch.Tensor]) -> dict[str, torch.Tensor] | None:
        """With the base's tokenizer and transformer frozen, their outputs: the input tokens (the
        experts' and the router's input) and the base's token 0."""
        if not self.freezes_base:
            return None
        tokens, z = self.base.encode(obs)
        return {"tokens": tokens, "z": z}

    def forward(
        self, obs: dict[str, torch.Tensor], frozen: dict | None = None, execution: MoEExecution | None = None
    ) -> tuple[torch.Tensor, dict]:
        """``execution`` (default ``MoEConfig.execution``, policy/config.py): how the experts run;
        every one gives the same actions. ``frozen``: ``frozen_features(obs)``, computed earlier."""
        execution = execution or self.execution
        tokens, z = (frozen["tokens"], frozen["z"]) if frozen else self.base.encode(obs)
        logits = self.router(torch.cat([tokens[:, 0], tokens[:, 1]], dim=-1))
        p = torch.softmax(logits.float(), dim=-1)
        active, weights = self.assign(p)
        gates = (weights * active.to(weights.dtype)).to(z.dtype)  # (B, E): 0 where an expert is inactive
        if execution == "stacked":
            # in z's precision, as the dense sum: under autocast an einsum would round the gates to bf16
            delta = (stacked_experts(self.experts, tokens) * gates.T[:, :, None]).sum(0)
        else:
            delta = torch.zeros_like(z)
            for i, expert in enumerate(self.experts):
                if execution == "dense":
                    delta = delta + expert(tokens) * gates[:, i, None]
                    continue
                rows = active[:, i].nonzero().flatten()
                if rows.numel() == 0:
                    continue  # no sample needs this expert: skip its transformer entirely
                delta = delta.index_add(0, rows, expert(tokens[rows]) * gates[rows, i, None])
        mean, aux = self.base.decode(z + delta)
        return mean, {**aux, "router_logits": logits, "active_experts": active.sum(-1)}

    def auxiliary_loss(self, aux: dict, labels: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The speed-aware router's cross-entropy against the minibatch's speed tertiles, weighted
        by lambda_speed (0 for variants without SAR, whose router learns from the actor loss alone)."""
        logits = aux["router_logits"]
        classes = speed_labels(labels, logits.shape[-1])  # labels: the references' mean body speeds
        loss = router_loss(logits, classes)
        accuracy = (logits.argmax(-1) == classes).float().mean()
        return self.lambda_speed * loss, torch.stack([loss, accuracy]).detach()

    def route(self, aux: dict) -> torch.Tensor:
        return aux["active_experts"].long()

    def deployed(self, obs: dict[str, torch.Tensor]) -> tuple[torch.Tensor, ...]:
        mean, aux = self(obs, execution="dense" if self.execution == "gather" else self.execution)
        return mean, aux["active_experts"].long()
