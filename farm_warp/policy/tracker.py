"""The MaskedMimic "FC" (fully constrained) tracker: a token-based transformer policy.

Tokens: the self observation (one token), each of the K target frames (shared MLP, one
token each) and the terrain map (one token), plus a learned position embedding per
token. A transformer encoder mixes them; token 0 of its output, z, goes through the
output MLP to 69 action means squashed by tanh. Exploration noise is a fixed log-std.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
import torch.nn.functional as F
from torch import nn

from farm_warp.policy.config import AttentionKind, PolicyConfig
from farm_warp.policy.kinds import Actor, ObsShapes
from farm_warp.policy.layers import mlp


class Tokenizer(nn.Module):
    def __init__(self, cfg: PolicyConfig, self_dim: int, target_dim: int, num_targets: int, terrain_dim: int):
        super().__init__()
        d = cfg.token_dim
        self.self_encoder = mlp(self_dim, cfg.encoder_hidden, d)
        self.target_encoder = mlp(target_dim, cfg.encoder_hidden, d)
        self.terrain_encoder = mlp(terrain_dim, cfg.terrain_hidden, d)
        self.position = nn.Parameter(torch.randn(num_targets + 2, d) * 0.02)

    def forward(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        """Normalised observations -> tokens (B, 1 + K + 1, D): self, targets, terrain."""
        tokens = torch.cat(
            [
                self.self_encoder(obs["self"])[:, None],
                self.target_encoder(obs["targets"]),
                self.terrain_encoder(obs["terrain"])[:, None],
            ],
            dim=1,
        )
        return tokens + self.position


# PyTorch's fused attention kernels have failed on batches of 2^16 rows and more (pytorch issue
# 146704; PRs 180718 and 181235 for cuDNN), a size that a minibatch of 32768 rows through two
# stacked experts reaches: ``attention`` keeps every call under it.
ATTENTION_MAX_BATCH = 65535


def attention(q: torch.Tensor, k: torch.Tensor, v: torch.Tensor, how: AttentionKind = "fused") -> torch.Tensor:
    """Scaled dot-product attention over (batch, heads, tokens, dim), ``how`` PolicyConfig.attention
    says: fused, in calls of at most ATTENTION_MAX_BATCH rows (each row's attention is its own:
    the same result in pieces); or as two matmuls and a softmax in float32, which the fused
    kernels also accumulate in, cast back to q's precision."""
    if how == "matmul":
        wide = torch.promote_types(q.dtype, torch.float32)  # float64 stays float64
        with torch.autocast(q.device.type, enabled=False):
            scores = (q.to(wide) * q.shape[-1] ** -0.5) @ k.to(wide).transpose(-2, -1)
            return (torch.softmax(scores, dim=-1) @ v.to(wide)).to(q.dtype)
    if q.shape[0] <= ATTENTION_MAX_BATCH:
        return F.scaled_dot_product_attention(q, k, v)
    parts = (z.split(ATTENTION_MAX_BATCH) for z in (q, k, v))
    return torch.cat([F.scaled_dot_product_attention(*qkv) for qkv in zip(*parts, strict=True)])


Fn = Callable[[torch.Tensor], torch.Tensor]


def encoder_layer(
    x: torch.Tensor, heads: int, how: AttentionKind, qkv: Fn, out: Fn, ff: Fn, norm1: Fn, norm2: Fn
) -> torch.Tensor:
    """A post-norm encoder layer on x (..., T, D), from its parts as functions: one layer's own
    modules (EncoderLayer), or every expert's side by side (moe.stacked_experts)."""
    t, d = x.shape[-2:]
    q, k, v = qkv(x).reshape(-1, t, 3, heads, d // heads).permute(2, 0, 3, 1, 4)
    a = attention(q, k, v, how).transpose(1, 2).reshape(x.shape)
    x = norm1(x + out(a))
    return norm2(x + ff(x))


class EncoderLayer(nn.Module):
    """Post-norm transformer encoder layer (as torch's default), written out so that no
    inference fast path changes numerics between a trainable and a frozen copy."""

    def __init__(self, dim: int, heads: int, feedforward: int, attention: AttentionKind = "fused"):
        super().__init__()
        self.heads = heads
        self.attention = attention
        self.qkv = nn.Linear(dim, 3 * dim)
        self.out = nn.Linear(dim, dim)
        self.ff = nn.Sequential(nn.Linear(dim, feedforward), nn.ReLU(), nn.Linear(feedforward, dim))
        self.norm1 = nn.LayerNorm(dim)
        self.norm2 = nn.LayerNorm(dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return encoder_layer(x, self.heads, self.attention, self.qkv, self.out, self.ff, self.norm1, self.norm2)


class Transformer(nn.Module):
    def __init__(self, cfg: PolicyConfig):
        super().__init__()
        self.layers = nn.ModuleList(
            EncoderLayer(cfg.token_dim, cfg.heads, cfg.feedforward, cfg.attention) for _ in range(cfg.layers)
        )

    def forward(self, tokens: torch.Tensor) -> torch.Tensor:
        for layer in self.layers:
            tokens = layer(tokens)
        return tokens


class FCTracker(Actor):
    """The base policy (kind "tracker"): obs -> action means in [-1, 1]. Fine-tuned from a base of
    its own kind (FARM's fa_only ablation)."""

    base_kind = "tracker"

    def __init__(self, cfg: PolicyConfig, obs_shapes: ObsShapes, action_dim: int):
        super().__init__()
        num_targets, target_dim = obs_shapes["targets"]
        self.tokenizer = Tokenizer(cfg, obs_shapes["self"][0], target_dim, num_targets, obs_shapes["terrain"][0])
        self.transformer = Transformer(cfg)
        self.head = mlp(cfg.token_dim, cfg.output_hidden, action_dim)
        if cfg.head_init_scale != 1.0:
            last = self.head[-1]
            assert isinstance(last, nn.Linear)  # mlp ends in a Linear
            with torch.no_grad():
                last.weight.mul_(cfg.head_init_scale)
                last.bias.zero_()

    def encode(self, obs: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
        """Input tokens z_in and the transformer's token 0, z."""
        tokens = self.tokenizer(obs)
        return tokens, self.transformer(tokens)[:, 0]

    def decode(self, z: torch.Tensor) -> tuple[torch.Tensor, dict]:
        """Action means tanh(head(z)), and the pre-tanh values (for the bounds loss)."""
        pre = self.head(z)
        return torch.tanh(pre), {"pre_tanh": pre}

    def forward(self, obs: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict]:
        _, z = self.encode(obs)
        return self.decode(z)

    def base_module(self) -> nn.Module:
        return self
