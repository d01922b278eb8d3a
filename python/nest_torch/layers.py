"""Shared layers: masked multi-head attention, the two-layer MLP, numerics helpers.

Twins of ``crates/nest-model/src/attention.rs``, ``norm.rs`` and ``forming.rs``'s ``Mlp2``.

:class:`MultiHeadAttention` has the parameters of ``torch.nn.MultiheadAttention(d, heads,
batch_first=True)`` (``in_proj_weight [3d, d]``, ``in_proj_bias [3d]``, ``out_proj.weight``,
``out_proj.bias``), but the **Rust masking semantics**: the mask is a *validity* mask (1 =
attend), a masked key gets exactly zero weight, and a query whose keys are all masked gets
exactly zero output (no output bias, no NaN).
"""

from __future__ import annotations

import math
from typing import Optional

import torch
import torch.nn.functional as F
from torch import Tensor, nn

__all__ = ["MASK_PENALTY", "Mlp2", "MultiHeadAttention", "softplus", "unit_rows"]

#: Subtracted from the score of a masked key (``attention.rs``): ``exp`` underflows to 0.
MASK_PENALTY: float = 1e30


class MultiHeadAttention(nn.Module):
    """``Attn(Q, K, V) = concat_h(softmax(Q_h K_hᵀ / √d_h) V_h) W_o + b_o`` with a validity mask.

    Shapes: ``query [B, L_q, d]``, ``key``/``value [B, L_k, d]``, ``key_valid [B, L_k]``
    → ``[B, L_q, d]``.
    """

    def __init__(self, dim: int, heads: int) -> None:
        super().__init__()
        if heads == 0 or dim % heads != 0:
            raise ValueError(f"heads must be positive and divide the width {dim}, got {heads}")
        self.dim = dim
        self.heads = heads
        self.in_proj_weight = nn.Parameter(torch.empty(3 * dim, dim))
        self.in_proj_bias = nn.Parameter(torch.zeros(3 * dim))
        self.out_proj = nn.Linear(dim, dim)
        bound = math.sqrt(6.0 / (dim + 3 * dim))
        nn.init.uniform_(self.in_proj_weight, -bound, bound)
        nn.init.zeros_(self.out_proj.bias)

    def _project(self, x: Tensor, part: int) -> Tensor:
        """``[B, L, d]`` → ``[B, H, L, d_h]`` with rows ``part · d .. (part + 1) · d``."""
        d, h = self.dim, self.heads
        w = self.in_proj_weight[part * d : (part + 1) * d]
        b = self.in_proj_bias[part * d : (part + 1) * d]
        bsz, length, _ = x.shape
        return F.linear(x, w, b).view(bsz, length, h, d // h).transpose(1, 2)

    def _qkv(self, query: Tensor, key: Tensor, value: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """``q``, ``k``, ``v [B, H, L, d_h]`` with one fused projection where inputs coincide."""
        d, h = self.dim, self.heads
        bsz, lq, _ = query.shape
        lk = key.shape[1]
        if query is key and key is value:
            qkv = F.linear(query, self.in_proj_weight, self.in_proj_bias)
            qkv = qkv.view(bsz, lq, 3, h, d // h).permute(2, 0, 3, 1, 4)
            return qkv[0], qkv[1], qkv[2]
        q = self._project(query, 0)
        if key is value:
            kv = F.linear(key, self.in_proj_weight[d:], self.in_proj_bias[d:])
            kv = kv.view(bsz, lk, 2, h, d // h).permute(2, 0, 3, 1, 4)
            return q, kv[0], kv[1]
        return q, self._project(key, 1), self._project(value, 2)

    def forward(
        self,
        query: Tensor,
        key: Tensor,
        value: Tensor,
        key_valid: Optional[Tensor] = None,
    ) -> Tensor:
        """Attention output ``[B, L_q, d]`` (see the class docs).

        The same function as :meth:`forward_with_weights` through
        ``F.scaled_dot_product_attention`` with the additive mask ``(m − 1) · 10^30``: a
        masked key's weight underflows to exactly 0, and a query without a valid key (uniform
        weights there) is zeroed after the output projection, as in Rust.
        """
        bsz, lq, d = query.shape
        lk = key.shape[1]
        dh = d // self.heads
        q, k, v = self._qkv(query, key, value)
        q = q * (1.0 / math.sqrt(dh))
        mask: Optional[Tensor] = None
        if key_valid is not None:
            mask = ((key_valid.to(q.dtype) - 1.0) * MASK_PENALTY).reshape(bsz, 1, 1, lk)
        heads = F.scaled_dot_product_attention(q, k, v, attn_mask=mask, scale=1.0)
        out = self.out_proj(heads.transpose(1, 2).reshape(bsz, lq, d))
        if key_valid is not None:
            out = out * key_valid.to(out.dtype).amax(dim=1).reshape(bsz, 1, 1)
        return out

    def forward_with_weights(
        self,
        query: Tensor,
        key: Tensor,
        value: Tensor,
        key_valid: Optional[Tensor] = None,
    ) -> tuple[Tensor, Tensor]:
        """Output ``[B, L_q, d]`` and per-head weights ``[B, H, L_q, L_k]``."""
        bsz, lq, d = query.shape
        lk = key.shape[1]
        dh = d // self.heads
        q = self._project(query, 0) * (1.0 / math.sqrt(dh))
        k = self._project(key, 1)
        v = self._project(value, 2)
        scores = q @ k.transpose(-1, -2)  # [B, H, L_q, L_k]
        m: Optional[Tensor] = None
        if key_valid is not None:
            m = key_valid.to(scores.dtype).reshape(bsz, 1, 1, lk)
            scores = scores + (m - 1.0) * MASK_PENALTY
        weights = torch.softmax(scores, dim=-1)
        if m is not None:
            weights = weights * m
        merged = (weights @ v).transpose(1, 2).reshape(bsz, lq, d)
        out = self.out_proj(merged)
        if key_valid is not None:
            # 1 where the query has at least one valid key, else 0 (no bias, no NaN).
            anyv = key_valid.to(out.dtype).amax(dim=1).reshape(bsz, 1, 1)
            out = out * anyv
        return out, weights


class Mlp2(nn.Sequential):
    """``nn.Sequential(Linear(i, h), ReLU, Linear(h, o))``: keys ``0.*`` and ``2.*``."""

    def __init__(self, i: int, h: int, o: int, output_bias: bool = True) -> None:
        super().__init__(nn.Linear(i, h), nn.ReLU(), nn.Linear(h, o, bias=output_bias))


def softplus(x: Tensor) -> Tensor:
    """``max(x, 0) + ln(1 + e^{-|x|})``, the formula of ``norm.rs`` (no threshold)."""
    return x.relu() + torch.log(torch.exp(-x.abs()) + 1.0)


def unit_rows(x: Tensor) -> Tensor:
    """``x / sqrt(‖x‖² + 1e-12)`` along the last axis (``forming.rs``'s ``unit_rows``)."""
    return x / torch.sqrt(x.square().sum(dim=-1, keepdim=True) + 1e-12)
