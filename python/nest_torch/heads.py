"""The lane encoder ``F_l``, the context fusion ``F_c`` and the multi-modal Laplace predictor
(twins of ``lane.rs``, ``fusion.rs`` and ``predictor.rs``).

Shapes: ``lanes [B, L, P, 4]``, ``lane_valid [B, L]`` → ``F_l [B, L, d]``;
``F_i [B, d]``, ``F_l`` → ``F_c [B, d]``; ``[F_c, F_{a,0}] [B, 2d]`` → ``loc``, ``scale
[B, K, t_f, 2]``, ``logits``, ``probs [B, K]``.
"""

from __future__ import annotations

from typing import Optional

import torch
from torch import Tensor, nn

from .config import NestConfig
from .layers import MultiHeadAttention, softplus

__all__ = ["ContextFusion", "Generator", "LANE_FEATURES", "LaneEncoder", "MultiModalPredictor"]

#: Features per lane point ``[x, y, dx, dy]``.
LANE_FEATURES: int = 4


class SubgraphLayer(nn.Module):
    """``relu(norm(linear(x)))`` per point; keys ``linear.*``, ``norm.*``."""

    def __init__(self, i: int, o: int) -> None:
        super().__init__()
        self.linear = nn.Linear(i, o)
        self.norm = nn.LayerNorm(o, eps=1e-5)

    def forward(self, x: Tensor) -> Tensor:
        return self.norm(self.linear(x)).relu()


class LaneEncoder(nn.Module):
    """VectorNet polyline subgraph: ``x = [g, maxpool_P(g)]`` per layer, the lane feature the
    max over the points of the last layer; padded lanes exactly zero."""

    def __init__(self, cfg: NestConfig) -> None:
        super().__init__()
        d = cfg.hidden
        self.hidden = d
        last = cfg.lane_layers - 1
        self.layers = nn.ModuleList(
            SubgraphLayer(LANE_FEATURES if i == 0 else d, d if i == last else d // 2)
            for i in range(cfg.lane_layers)
        )

    def forward(self, lanes: Tensor, lane_valid: Tensor) -> Tensor:
        """``lanes [B, L, P, 4]``, ``lane_valid [B, L]`` → ``F_l [B, L, d]``."""
        b, l, p, _ = lanes.shape
        x = lanes.reshape(b * l, p, LANE_FEATURES)
        last = len(self.layers) - 1
        for i, layer in enumerate(self.layers):
            g = layer(x)
            x = g if i == last else torch.cat([g, g.amax(1, keepdim=True).expand_as(g)], dim=-1)
        pooled = x.amax(1)  # [B·L, d]
        return (pooled * lane_valid.reshape(b * l, 1).to(pooled.dtype)).reshape(b, l, self.hidden)


class ContextFusion(nn.Module):
    """``F_c = F_i + Attn(Q = F_i, K = F_l, V = F_l)`` (key ``attn.*``)."""

    def __init__(self, cfg: NestConfig) -> None:
        super().__init__()
        self.attn = MultiHeadAttention(cfg.hidden, cfg.heads)

    def forward(
        self, interaction: Tensor, lanes: Optional[tuple[Tensor, Tensor]] = None
    ) -> Tensor:
        """``F_i [B, d]`` and ``(F_l [B, L, d], lane_valid [B, L])`` → ``F_c [B, d]``."""
        if lanes is None:
            return interaction
        fl, lane_valid = lanes
        q = interaction.unsqueeze(1)
        return interaction + self.attn(q, fl, fl, lane_valid).squeeze(1)


class Generator(nn.Module):
    """One generator ``fc1: Linear(2d, d) → relu → fc2: Linear(d, d) → relu → head``."""

    def __init__(self, d: int, t_f: int) -> None:
        super().__init__()
        self.fc1 = nn.Linear(2 * d, d)
        self.fc2 = nn.Linear(d, d)
        self.head = nn.Linear(d, 4 * t_f + 1)


class MultiModalPredictor(nn.Module):
    """``K`` independent Laplace generators (keys ``generators.{k}.{fc1,fc2,head}.*``),
    evaluated together as batched matrix products."""

    def __init__(self, cfg: NestConfig) -> None:
        super().__init__()
        self.t_f = cfg.t_f
        self.min_scale = cfg.min_scale
        self.generators = nn.ModuleList(
            Generator(cfg.hidden, cfg.t_f) for _ in range(cfg.predictor_modes())
        )

    def forward(self, context: Tensor, target: Tensor) -> dict[str, Tensor]:
        """``F_c [B, d]``, ``F_{a,0} [B, d]`` → ``loc``, ``scale [B, K, t_f, 2]``, ``logits``,
        ``probs [B, K]`` (``loc`` the raw location outputs)."""
        gens = list(self.generators)
        x = torch.cat([context, target], dim=-1)  # [B, 2d]
        b = x.shape[0]
        k, tf = len(gens), self.t_f

        def stack(layer: str) -> tuple[Tensor, Tensor]:
            mods = [getattr(g, layer) for g in gens]
            w = torch.stack([m.weight for m in mods])  # [K, out, in]
            bias = torch.stack([m.bias for m in mods])  # [K, out]
            return w.transpose(1, 2), bias.unsqueeze(1)  # [K, in, out], [K, 1, out]

        w1, b1 = stack("fc1")
        w2, b2 = stack("fc2")
        w3, b3 = stack("head")
        h = torch.baddbmm(b1, x.unsqueeze(0).expand(k, b, x.shape[1]), w1).relu()  # [K, B, d]
        h = torch.baddbmm(b2, h, w2).relu()
        out = torch.baddbmm(b3, h, w3).transpose(0, 1)  # [B, K, 4 t_f + 1]
        loc = out[..., : 2 * tf].reshape(b, k, tf, 2)
        raw = out[..., 2 * tf : 4 * tf].reshape(b, k, tf, 2)
        scale = softplus(raw) + self.min_scale
        logits = out[..., 4 * tf].contiguous()
        probs = torch.softmax(logits, dim=-1)
        return {"loc": loc, "scale": scale, "logits": logits, "probs": probs}
