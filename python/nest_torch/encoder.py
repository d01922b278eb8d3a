"""The transformer agent encoder ``F_a = Enc(X)`` (twin of ``encoder.rs``).

Per step ``input_proj(x) + pos_embedding[t] + class_embedding[class]``, ``encoder_layers``
post-norm ``TransformerEncoderLayer``s (ReLU, no dropout) over each agent's history with the
unobserved steps masked as keys, then the masked mean over the observed steps. Only the
valid agents are encoded (gathered into ``[M, t_h, ..]``); padded rows are exactly zero.

Shapes: ``agents [B, N, t_h, 8]``, ``agent_mask [B, N, t_h]``, ``agent_valid [B, N]``,
``agent_class [B, N]`` → ``F_a [B, N, d]``.
"""

from __future__ import annotations

import math
from typing import Optional

import torch
from torch import Tensor, nn

from .config import NestConfig
from .layers import MASK_PENALTY, MultiHeadAttention

__all__ = ["AGENT_CLASSES", "AGENT_FEATURES", "AgentEncoder", "TransformerEncoderLayer"]

#: Features per agent step.
AGENT_FEATURES: int = 8
#: Agent classes (``nest_data::AgentClass::ALL``: vehicle, pedestrian, cyclist, other).
AGENT_CLASSES: int = 4


class TransformerEncoderLayer(nn.Module):
    """``torch.nn.TransformerEncoderLayer(d, heads, ffn, dropout=0, batch_first=True)``, post-norm,
    with the validity-mask attention of :class:`MultiHeadAttention`.

    Shapes: ``x [S, T, d]``, ``key_valid [S, T]`` → ``[S, T, d]``.
    """

    def __init__(self, cfg: NestConfig) -> None:
        super().__init__()
        d = cfg.hidden
        self.self_attn = MultiHeadAttention(d, cfg.heads)
        self.linear1 = nn.Linear(d, cfg.ffn_hidden)
        self.linear2 = nn.Linear(cfg.ffn_hidden, d)
        self.norm1 = nn.LayerNorm(d, eps=1e-5)
        self.norm2 = nn.LayerNorm(d, eps=1e-5)

    def forward(self, x: Tensor, key_valid: Optional[Tensor]) -> Tensor:
        """The dense layer: ``x [S, T, d]``, ``key_valid [S, T]`` → ``[S, T, d]``."""
        x = self.norm1(x + self.self_attn(x, x, x, key_valid))
        return self.norm2(x + self.linear2(self.linear1(x).relu()))

    def forward_packed(self, h: Tensor, tokens: Tensor, additive: Tensor) -> Tensor:
        """The layer on the observed tokens only.

        ``h [n_tok, d]`` are the observed steps of a 0/1 mask ``[M, T]`` in row-major order,
        ``tokens [n_tok]`` their flat indices ``m · T + t``, ``additive [M, 1, 1, T]`` the
        attention mask ``(mask − 1) · 10^30``. Only attention needs the padded
        ``[M, T, ..]`` layout (unobserved steps are masked keys there); every position-wise
        product runs on the ``n_tok`` rows. An unobserved step is a key of weight 0 in every
        layer and absent from the masked mean, so leaving it out changes nothing (the dense
        path computes and discards it).
        """
        attn = self.self_attn
        m, t = additive.shape[0], additive.shape[3]
        d = attn.dim
        heads = attn.heads
        qkv = torch.nn.functional.linear(h, attn.in_proj_weight, attn.in_proj_bias)
        padded = h.new_zeros(m * t, 3 * d).index_copy_(0, tokens, qkv)
        padded = padded.view(m, t, 3, heads, d // heads).permute(2, 0, 3, 1, 4)
        q = padded[0] * (1.0 / math.sqrt(d // heads))
        o = torch.nn.functional.scaled_dot_product_attention(
            q, padded[1], padded[2], attn_mask=additive, scale=1.0
        )
        o = o.transpose(1, 2).reshape(m * t, d).index_select(0, tokens)
        # Every agent with a token has a valid key: the "no valid key" zeroing is a no-op.
        h = self.norm1(h + attn.out_proj(o))
        return self.norm2(h + self.linear2(self.linear1(h).relu()))


class AgentEncoder(nn.Module):
    """The agent encoder (see the module docs); keys ``input_proj``, ``pos_embedding``,
    ``class_embedding``, ``layers.{i}.*``."""

    def __init__(self, cfg: NestConfig) -> None:
        super().__init__()
        d = cfg.hidden
        self.hidden = d
        self.t_h = cfg.t_h
        self.input_proj = nn.Linear(AGENT_FEATURES, d)
        self.pos_embedding = nn.Embedding(cfg.t_h, d)
        self.class_embedding = nn.Embedding(AGENT_CLASSES, d)
        self.layers = nn.ModuleList(TransformerEncoderLayer(cfg) for _ in range(cfg.encoder_layers))
        #: Encode the observed steps only (exact for 0/1 masks; ``False``: the dense path).
        self.packed = True

    def forward(
        self, agents: Tensor, agent_mask: Tensor, agent_valid: Tensor, agent_class: Tensor
    ) -> Tensor:
        """``F_a [B, N, d]``; rows of padded agents are exactly 0."""
        b, n, th, nf = agents.shape
        if th != self.t_h or nf != AGENT_FEATURES:
            raise ValueError(
                f"agents must be [B, N, t_h={self.t_h}, {AGENT_FEATURES}], got {list(agents.shape)}"
            )
        d = self.hidden
        s = b * n
        rows = (agent_valid.reshape(s) > 0.5).nonzero().squeeze(1)  # [M]
        out = agents.new_zeros(s, d)
        if rows.numel() == 0:
            return out.reshape(b, n, d)
        mask = agent_mask.reshape(s, th).index_select(0, rows).to(agents.dtype)  # [M, T]
        observed = mask > 0.5
        tokens = observed.reshape(-1).nonzero().squeeze(1)  # [n_tok], m · T + t
        if self.packed and bool(((mask == 0.0) | (mask == 1.0)).all()):
            return self._encode_packed(agents, agent_class, rows, mask, tokens, out, (b, n))
        x = agents.reshape(s, th, nf).index_select(0, rows)  # [M, T, F]
        x = torch.where(observed.unsqueeze(2), x, torch.zeros_like(x))
        cls = agent_class.reshape(s).index_select(0, rows).long()  # [M]
        h = self.input_proj(x) + self.pos_embedding.weight.unsqueeze(0)
        h = h + self.class_embedding(cls).unsqueeze(1)  # [M, T, d]
        for layer in self.layers:
            h = layer(h, mask)
        w = mask.unsqueeze(2)  # [M, T, 1]
        mean = (h * w).sum(1) / mask.sum(1, keepdim=True).clamp(min=1.0)  # [M, d]
        return out.index_copy(0, rows, mean).reshape(b, n, d)

    def _encode_packed(
        self,
        agents: Tensor,
        agent_class: Tensor,
        rows: Tensor,
        mask: Tensor,
        tokens: Tensor,
        out: Tensor,
        bn: tuple[int, int],
    ) -> Tensor:
        """The encoder on the observed steps only (``mask`` 0/1, see
        :meth:`TransformerEncoderLayer.forward_packed`)."""
        b, n = bn
        th, d = self.t_h, self.hidden
        s = b * n
        m = rows.numel()
        if tokens.numel() == 0:
            return out.reshape(b, n, d)
        agent = tokens // th  # [n_tok] row in 0..M
        step = tokens % th
        flat = rows.index_select(0, agent) * th + step  # [n_tok] into [B·N·T]
        x = agents.reshape(s * th, AGENT_FEATURES).index_select(0, flat)  # [n_tok, F]
        cls = agent_class.reshape(s).index_select(0, rows).long().index_select(0, agent)
        h = self.input_proj(x) + self.pos_embedding.weight.index_select(0, step)
        h = h + self.class_embedding(cls)  # [n_tok, d]
        additive = ((mask - 1.0) * MASK_PENALTY).view(m, 1, 1, th)
        for layer in self.layers:
            h = layer.forward_packed(h, tokens, additive)
        total = h.new_zeros(m, d).index_add(0, agent, h)  # Σ over the observed steps
        mean = total / mask.sum(1, keepdim=True).clamp(min=1.0)
        return out.index_copy(0, rows, mean).reshape(b, n, d)
