"""Hypergraph pooling: ``H`` iterations of vertex→hyperedge→vertex message passing and the
interaction feature ``F_i`` (twin of ``pooling.rs``).

Per iteration ``h`` (keys ``layers.{h}.{lambda, personality, intention, willingness, vertex}``,
``layers.{h}.norm`` for the residual update):

- ``λ``: segment softmax over each hyperedge's members of ``lambda(V_i)`` (a detached
  per-hyperedge maximum subtracted, ``scatter_reduce(amax)``), times the STE weights;
- ``I_a = Σ_{V_i ∈ E_j} λ_i V_i``, ``I_p = M_p(I_a)``, ``I_i = softmax((M_i(I_a) + ξ)/τ)``
  (Gumbel ``ξ`` in training only), ``I_w = M_w(I_a)``, ``F_g = I_p Σ_k I_i,k I_w,k``;
- ``V_i ← M_v([V_i, Σ_{E_j ∋ i} w F_g,j])`` (``mlp``) or ``LN(V_i + M_v(..))`` (``residual``),
  padded vertices reset to zero.

Readout: ``mean`` of the valid vertices or the ``target`` vertex ``V_0``.

Shapes: ``F_a [B, N, d]``, ``agent_valid [B, N]`` → ``F_i [B, d]``; internally ``V [B·N, d]``,
hyperedge features ``[B·s, d]``, intentions ``[B·s, K]``.
"""

from __future__ import annotations

from typing import Optional

import torch
from torch import Tensor, nn

from .config import NestConfig
from .forming import Hypergraph, unit_draws
from .layers import Mlp2

__all__ = ["HypergraphPooling", "PoolingLayer"]


class PoolingLayer(nn.Module):
    """The MLPs of one pooling iteration."""

    def __init__(self, d: int, k: int, update: str) -> None:
        super().__init__()
        # ``lambda`` is a Python keyword: registered under that state_dict name explicitly.
        self.add_module("lambda", Mlp2(d, d, 1, output_bias=False))
        self.personality = Mlp2(d, d, d)
        self.intention = Mlp2(d, d, k)
        self.willingness = Mlp2(d, d, k)
        self.vertex = Mlp2(2 * d, d, d)
        self.norm = nn.LayerNorm(d, eps=1e-5) if update == "residual" else None

    @property
    def score(self) -> Mlp2:
        """The ``λ`` score MLP ``Sequential(Linear(d, d), ReLU, Linear(d, 1, bias=False))``."""
        return self._modules["lambda"]  # type: ignore[return-value]


class HypergraphPooling(nn.Module):
    """Hypergraph pooling (see the module docs)."""

    def __init__(self, cfg: NestConfig) -> None:
        super().__init__()
        self.hidden = cfg.hidden
        self.intentions = cfg.modes
        self.tau = cfg.tau
        self.readout = cfg.readout
        self.layers = nn.ModuleList(
            PoolingLayer(cfg.hidden, cfg.modes, cfg.vertex_update)
            for _ in range(cfg.pooling_iterations)
        )

    def forward(
        self,
        fa: Tensor,
        agent_valid: Tensor,
        graph: Hypergraph,
        gumbel: Optional[torch.Generator] = None,
        noise: bool = False,
    ) -> tuple[Tensor, Tensor]:
        """``(F_i [B, d], refined vertices [B, N, d])``; ``noise``: add Gumbel noise drawn
        from ``gumbel`` (training)."""
        b, n, d = fa.shape
        m = b * graph.hyperedges
        vi, ei, w = graph.vertex_index, graph.edge_index, graph.weights.to(fa.dtype)
        nnz = vi.numel()
        valid = agent_valid.to(fa.dtype)
        vmask = valid.reshape(b * n, 1)
        v = fa.reshape(b * n, d) * vmask
        for h, layer in enumerate(self.layers):
            if nnz == 0:
                agg = torch.zeros_like(v)
            else:
                se = layer.score(v).squeeze(1).index_select(0, vi)  # [nnz]
                with torch.no_grad():
                    top = torch.full((m,), float("-inf"), dtype=se.dtype, device=se.device)
                    top = top.scatter_reduce(0, ei, se.detach(), reduce="amax", include_self=True)
                ex = torch.exp(se - top.index_select(0, ei))
                denom = se.new_zeros(m).index_add(0, ei, ex)
                coef = ex / denom.index_select(0, ei) * w  # λ · STE weight
                ia = v.new_zeros(m, d).index_add(0, ei, v.index_select(0, vi) * coef.unsqueeze(1))
                ip = layer.personality(ia)
                logits = layer.intention(ia)  # [m, K]
                if noise:
                    if hasattr(gumbel, "unit"):  # KeyedDraws: [B, s, K] per sample
                        u = gumbel.unit(f"gumbel/{h}", (graph.hyperedges, self.intentions))
                        u = u.reshape(m, self.intentions).to(logits.device)
                    else:
                        u = unit_draws((m, self.intentions), gumbel).to(logits.device)
                    u = u.clamp(max=1.0 - torch.finfo(torch.float32).eps)
                    logits = logits + (-torch.log(-torch.log(u))).to(logits.dtype)
                ii = torch.softmax(logits * (1.0 / self.tau), dim=-1)
                iw = layer.willingness(ia)  # [m, K]
                fg = ip * (ii * iw).sum(-1, keepdim=True)  # [m, d]
                agg = v.new_zeros(b * n, d).index_add(
                    0, vi, fg.index_select(0, ei) * w.unsqueeze(1)
                )
            update = layer.vertex(torch.cat([v, agg], dim=1))
            refined = update if layer.norm is None else layer.norm(v + update)
            v = refined * vmask
        vertices = v.reshape(b, n, d)
        if self.readout == "mean":  # "target" and "target_relative" read V_0
            interaction = vertices.sum(1) / valid.sum(1, keepdim=True).clamp(min=1.0)
        else:
            interaction = vertices[:, 0]
        return interaction, vertices
