"""Hypergraph forming: ``C``, the neuromodulators ``Π_α``, ``Π_β`` and the small-world
formation ``E = Ω(V, α, β)`` with the straight-through estimator (twin of ``forming.rs`` and
``nest_hypergraph::omega``).

- ``C`` (``[B, N, s]``, 0 on padded rows): ``prototypes`` (scene-adaptive prototypes from
  ``proto_attn``, scores ``sigmoid_dot``, ``cosine`` or ``centred_cosine``) or ``anchored``
  (GroupNet-like top-``k`` groups around the first ``s`` valid agents).
- ``α = σ(Π_α(C_i))`` (``alpha_context = row``), ``σ(Π_α([C_i, C̄, sd(C), ln n]))``
  (``scene``) or the same with the ``R`` largest values of each column of ``C`` (``ranked``); ``β = β_max σ(Π_β(F_a))`` or ``β_min + (β_max − β_min) σ(·)``; fixed
  values under ablations A–C (no shortcuts under B, C).
- Hard ``Ω``: ``E_ij = [C_ij ≥ α_i] ∨ ([C_ij < α_i] ∧ η_ij ≤ β_i)`` on valid agents; the
  entries in vertex-major order ``(b, i, j)``, vertex ``b·N + i``, hyperedge ``b·s + j``.
- STE weights ``E_hard + (E_soft − detach(E_soft))`` with
  ``E_soft = σ((C − α)/T) + (1 − σ((C − α)/T)) σ((logit β − logit η)/T_b)``.

``η``: evaluation from :func:`nest_torch.eta.eta_matrix` (bit for bit Rust's), training from
a ``torch.Generator`` with the same 24-bit mapping to ``(0, 1]``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Sequence

import torch
from torch import Tensor, nn

from .config import NestConfig
from .eta import eta_matrix
from .layers import Mlp2, MultiHeadAttention, softplus, unit_rows

__all__ = [
    "ALPHA_RANKS",
    "ALPHA_SD_EPS",
    "ANCHOR_TOP_K",
    "Hypergraph",
    "HypergraphForming",
    "LOGIT_EPS",
    "SHORTCUT_TEMPERATURE",
    "alpha_input",
    "alpha_with_slope_floor",
    "bounded_beta",
    "floored_beta",
    "unit_draws",
]

#: ``T_b`` of the relaxed Bernoulli of the shortcuts.
SHORTCUT_TEMPERATURE: float = 0.5
#: Group size ``k`` of the anchored clustering.
ANCHOR_TOP_K: int = 3
#: ``β``, ``η`` are clamped to ``[ε, 1 − ε]`` before their logits.
LOGIT_EPS: float = 1e-6
#: Floor added to the variance of ``alpha_context = scene``'s ``sd(C)``.
ALPHA_SD_EPS: float = 1e-6
#: ``R``: the largest values of each column of ``C`` that ``alpha_context = ranked`` reads.
ALPHA_RANKS: int = 4


def alpha_width(context: str, s: int) -> int:
    """Width of ``Π_α``'s input: ``s``, ``3 s + 1`` or ``(3 + R) s + 1``."""
    return {"row": s, "scene": 3 * s + 1, "ranked": (3 + ALPHA_RANKS) * s + 1}[context]


def unit_draws(shape: Sequence[int], generator: Optional[torch.Generator]) -> Tensor:
    """Uniform ``f32`` draws in ``(0, 1]`` with 24 bits, ``((u >> 8) + 1) / 2^24``."""
    u = torch.randint(0, 1 << 24, tuple(shape), generator=generator, dtype=torch.int64)
    return (u + 1).to(torch.float32) * (1.0 / 16777216.0)


def _logit(p: Tensor) -> Tensor:
    """``ln(p / (1 − p))`` with ``p`` clamped to ``[ε, 1 − ε]`` (in f32 as Rust)."""
    p = p.clamp(LOGIT_EPS, 1.0 - LOGIT_EPS)
    return torch.log(p / (1.0 - p))


def alpha_input(context: str, c: Tensor, valid: Tensor) -> Tensor:
    """What ``Π_α`` reads: ``C [B, N, s]`` (row), ``[C_i, C̄, sd(C), ln n]`` ``[B, N, 3s+1]``
    (scene), or that with ``C_(1..R)`` ``[B, N, (3+R)s+1]`` (ranked: the ``R`` largest values
    of each column over the valid agents, rank-major, 0 beyond the sample's agents)."""
    if context == "row":
        return c
    b, n, s = c.shape
    if context == "ranked":
        cols = (c * valid.to(c.dtype).unsqueeze(2)).transpose(1, 2)  # [B, s, N]
        if n < ALPHA_RANKS:
            cols = torch.cat([cols, cols.new_zeros(b, s, ALPHA_RANKS - n)], dim=2)
        top = torch.sort(cols, dim=2, descending=True).values[:, :, :ALPHA_RANKS]  # [B, s, R]
        top = top.transpose(1, 2).reshape(b, 1, ALPHA_RANKS * s).expand(b, n, ALPHA_RANKS * s)
        return torch.cat([alpha_input("scene", c, valid), top], dim=2)
    v = valid.to(c.dtype).unsqueeze(2)  # [B, N, 1]
    count = v.sum(1, keepdim=True).clamp(min=1.0)  # [B, 1, 1]
    mean = (c * v).sum(1, keepdim=True) / count  # [B, 1, s]
    dev = (c - mean) * v
    sd = torch.sqrt(dev.square().sum(1, keepdim=True) / count + ALPHA_SD_EPS)
    log_n = count.log().expand(b, n, 1)
    return torch.cat([c, mean.expand(b, n, s), sd.expand(b, n, s), log_n], dim=2)


def bounded_beta(z: Tensor, beta_max: float) -> tuple[Tensor, Tensor]:
    """``β = β_max σ(z)`` and ``logit β = ln β_max − softplus(−z) − ln(1 − β)``."""
    ln_beta = -softplus(-z) + math.log(beta_max)
    beta = torch.sigmoid(z) * beta_max
    return beta, ln_beta - torch.log(1.0 - beta)


def floored_beta(z: Tensor, beta_min: float, beta_max: float) -> tuple[Tensor, Tensor]:
    """``β = β_min + (β_max − β_min) σ(z)`` and its logit (``1 − β`` clamped at ``1e-7``)."""
    beta = torch.sigmoid(z) * (beta_max - beta_min) + beta_min
    logit_beta = torch.log(beta) - torch.log((1.0 - beta).clamp(1e-7, 1.0))
    return beta, logit_beta


def alpha_with_slope_floor(z: Tensor, kappa: float) -> Tensor:
    """``α = σ(z)`` whose backward slope is ``max(α (1 − α), κ)``; the value is ``σ(z)``
    (``forming::alpha_with_slope_floor``; ``κ = 0`` is the plain sigmoid)."""
    alpha = torch.sigmoid(z)
    if kappa <= 0.0:
        return alpha
    extra = (kappa - alpha * (1.0 - alpha)).clamp(min=0.0).detach()
    return alpha + (z - z.detach()) * extra


@dataclass
class Hypergraph:
    """The formed hypergraph of a batch and what it was formed from.

    Attributes:
        clustering: ``C [B, N, s]`` (0 on padded rows).
        alpha: ``α [B, N]``.
        beta: ``β [B, N]`` (0 for padded agents and without the small-world network).
        eta: ``η [B, N, s]`` in ``(0, 1]``, ``None`` without the small-world network.
        membership: definite memberships ``[C ≥ α]`` ``[B, N, s]`` with the STE gradient of
            ``σ((C − α)/T)`` (for the size prior).
        incidence: dense hard ``E [B, N, s]`` (0/1, shortcuts included).
        shortcut: ``[B, N, s]`` 1 where an entry is a small-world shortcut.
        vertex_index: ``[nnz]`` global vertex ``b·N + i`` of each entry (vertex-major order).
        edge_index: ``[nnz]`` global hyperedge ``b·s + j`` of each entry.
        weights: ``[nnz]`` STE weights (exactly 1 in the forward pass).
    """

    clustering: Tensor
    alpha: Tensor
    beta: Tensor
    eta: Optional[Tensor]
    membership: Tensor
    incidence: Tensor
    shortcut: Tensor
    vertex_index: Tensor
    edge_index: Tensor
    weights: Tensor

    @property
    def batch(self) -> int:
        """``B``."""
        return self.clustering.shape[0]

    @property
    def agents(self) -> int:
        """``N``."""
        return self.clustering.shape[1]

    @property
    def hyperedges(self) -> int:
        """``s``."""
        return self.clustering.shape[2]


class HypergraphForming(nn.Module):
    """``C``, ``Π_α``, ``Π_β`` and ``Ω`` (see the module docs). Keys: ``prototypes``,
    ``proto_attn.*``, ``w_q.*``, ``w_k.*`` (prototypes) or ``w_c.*`` (anchored);
    ``pi_alpha.{0,2}.*``, ``pi_beta.{0,2}.*`` with the neuromodulator."""

    def __init__(self, cfg: NestConfig) -> None:
        super().__init__()
        d, s = cfg.hidden, cfg.hyperedges
        self.hidden, self.s = d, s
        self.mode = cfg.clustering.kind
        self.score = cfg.clustering.score
        self.temperature = cfg.clustering.temperature
        if self.mode == "prototypes":
            self.prototypes = nn.Parameter(torch.randn(s, d))
            self.proto_attn = MultiHeadAttention(d, cfg.heads)
            self.w_q = nn.Linear(d, d)
            self.w_k = nn.Linear(d, d)
        else:
            self.w_c = nn.Linear(d, d)
        self.neuromodulator = cfg.uses_neuromodulator()
        self.small_world = cfg.uses_small_world()
        self.alpha_context = cfg.alpha_context
        if self.neuromodulator:
            width = alpha_width(cfg.alpha_context, s)
            self.pi_alpha = Mlp2(width, d, 1)
            self.pi_beta = Mlp2(d, d, 1)
        self.fixed_alpha = cfg.fixed_alpha
        self.fixed_beta = cfg.fixed_beta
        self.beta_max = cfg.beta_max
        self.beta_min = cfg.beta_min
        self.ste_temperature = cfg.ste_temperature
        self.alpha_slope_floor = cfg.alpha_slope_floor
        self.anchor_sigma = cfg.clustering.sigma

    # ------------------------------------------------------------------ C
    def clustering(self, fa: Tensor, valid: Tensor, positions: Tensor) -> Tensor:
        """``C [B, N, s]`` before the padded-row mask."""
        b, n, d = fa.shape
        s = self.s
        if self.mode == "prototypes":
            p = self.prototypes.to(fa.dtype).unsqueeze(0).expand(b, s, d)
            p = p + self.proto_attn(p, fa, fa, valid)
            q = self.w_q(fa)
            k = self.w_k(p)
            if self.score == "sigmoid_dot":
                return torch.sigmoid((q @ k.transpose(1, 2)) * (1.0 / math.sqrt(d)))
            if self.score == "cosine":
                cos = unit_rows(q) @ unit_rows(k).transpose(1, 2)
                return torch.sigmoid(cos * (1.0 / self.temperature))
            vm = valid.to(q.dtype).unsqueeze(2)  # [B, N, 1]
            count = vm.sum(1, keepdim=True).clamp(min=1.0)
            mean = (q * vm).sum(1, keepdim=True) / count
            centred = (q - mean) * vm
            cos = unit_rows(centred) @ unit_rows(k).transpose(1, 2)
            return torch.sigmoid(cos * (1.0 / self.temperature))
        return self._anchored(fa, valid, positions)

    def _anchored(self, fa: Tensor, valid: Tensor, positions: Tensor) -> Tensor:
        """GroupNet-like ``C``: mean affinity to the top-``k`` group of each anchor."""
        b, n, _ = fa.shape
        s = self.s
        zn = unit_rows(self.w_c(fa))
        cos = zn @ zn.transpose(1, 2)  # [B, N, N]
        pos = positions.to(fa.dtype)
        dist2 = (pos.unsqueeze(2) - pos.unsqueeze(1)).square().sum(-1)
        sigma = self.anchor_sigma
        kernel = torch.exp(dist2 * (1.0 / (-2.0 * sigma * sigma)))
        affinity = ((cos + 1.0) * 0.5) * kernel  # [B, N, N]
        with torch.no_grad():
            vb = valid > 0.5  # [B, N]
            n_valid = vb.sum(1)  # [B]
            # The j-th valid agent anchors hyperedge j (j < min(s, n_valid)).
            order = torch.sort((~vb).to(torch.int8), dim=1, stable=True).indices  # valid first
            j = torch.arange(s, device=fa.device)
            has_anchor = j.unsqueeze(0) < n_valid.unsqueeze(1)  # [B, s]
            anchor = order.gather(1, j.clamp(max=n - 1).expand(b, s).contiguous())  # [B, s]
            rows = affinity.detach().gather(1, anchor.unsqueeze(2).expand(b, s, n))  # [B, s, N]
            rows = rows.masked_fill(~vb.unsqueeze(1), float("-inf"))
            ranked = torch.sort(rows, dim=2, descending=True, stable=True).indices
            top = min(ANCHOR_TOP_K, n)
            members = ranked[:, :, :top]  # [B, s, k]
            rank_ok = torch.arange(top, device=fa.device).view(1, 1, top) < n_valid.view(b, 1, 1)
            size = n_valid.clamp(max=ANCHOR_TOP_K).clamp(min=1).to(fa.dtype)  # [B]
            share = (1.0 / size).view(b, 1, 1) * (rank_ok & has_anchor.unsqueeze(2)).to(fa.dtype)
            groups_t = fa.new_zeros(b, s, n).scatter_add_(2, members, share.expand(b, s, top))
            groups = groups_t.transpose(1, 2)  # [B, N, s]
        return (affinity @ groups).clamp(0.0, 1.0)

    # ------------------------------------------------------------- forward
    def forward(
        self,
        fa: Tensor,
        agent_valid: Tensor,
        positions: Tensor,
        sample_ids: Sequence[str],
        sampling: str = "eval",
        seed: int = 0,
        generator: Optional[torch.Generator] = None,
    ) -> Hypergraph:
        """Forms the batch's hypergraph.

        Shapes: ``fa [B, N, d]``, ``agent_valid [B, N]``, ``positions [B, N, 2]`` (anchored
        only), ``sample_ids [B]``.
        """
        b, n, _ = fa.shape
        s = self.s
        dtype, device = fa.dtype, fa.device
        valid = agent_valid.to(dtype)
        vbool = valid > 0.5
        c = self.clustering(fa, valid, positions) * valid.unsqueeze(2)  # [B, N, s]

        if self.neuromodulator:
            za = self.pi_alpha(alpha_input(self.alpha_context, c, valid)).squeeze(2)
            zb = self.pi_beta(fa).squeeze(2)
            if not self.small_world:
                beta, logit_beta = torch.zeros_like(zb), zb
            elif self.beta_min > 0.0:
                beta, logit_beta = floored_beta(zb, self.beta_min, self.beta_max)
                beta = beta * valid
            elif self.beta_max >= 1.0:
                beta, logit_beta = torch.sigmoid(zb) * valid, zb
            else:
                beta, logit_beta = bounded_beta(zb, self.beta_max)
                beta = beta * valid
            alpha = alpha_with_slope_floor(za, self.alpha_slope_floor)
        else:
            fb = self.fixed_beta if self.small_world else 0.0
            alpha = torch.full((b, n), self.fixed_alpha, dtype=torch.float32, device=device)
            beta = torch.full((b, n), fb, dtype=torch.float32, device=device)
            logit_beta = _logit(torch.full((b, n), fb, dtype=torch.float32, device=device))
            alpha, beta, logit_beta = alpha.to(dtype), beta.to(dtype), logit_beta.to(dtype)

        eta: Optional[Tensor] = None
        if self.small_world:
            if sampling == "eval":
                eta = torch.from_numpy(eta_matrix(seed, list(sample_ids), n, s)).to(device)
            elif hasattr(generator, "unit"):  # KeyedDraws: per-sample keyed draws
                eta = generator.unit("eta", (n, s)).to(device)  # type: ignore[union-attr]
            else:
                eta = unit_draws((b, n, s), generator).to(device)

        # Hard Ω on the values of C, α, β (vertex-major entries).
        with torch.no_grad():
            if torch.isnan(c).any() or torch.isnan(alpha).any():
                raise ValueError("Ω: a NaN score or threshold")
            definite_h = (c >= alpha.unsqueeze(2)) & vbool.unsqueeze(2)
            if eta is not None:
                below = eta <= beta.unsqueeze(2).to(eta.dtype)
                short_h = (~definite_h) & vbool.unsqueeze(2) & below
            else:
                short_h = torch.zeros_like(definite_h)
            e_hard = definite_h | short_h
            flat = e_hard.reshape(-1).nonzero().squeeze(1)  # [nnz], (b, i, j) row-major
            vertex_index = flat // s
            edge_index = (flat // (n * s)) * s + flat % s

        # Soft relaxation, memberships and STE weights.
        vmask3 = valid.unsqueeze(2)
        need_grad = torch.is_grad_enabled() and not torch.is_inference_mode_enabled()
        definite = torch.sigmoid((c - alpha.unsqueeze(2)) * (1.0 / self.ste_temperature))
        hard = (c >= alpha.unsqueeze(2)).to(dtype) * vmask3
        if need_grad:
            membership = hard + (definite - definite.detach()) * vmask3
            if eta is not None:
                shortcut_soft = torch.sigmoid(
                    (logit_beta.unsqueeze(2) - _logit(eta).to(dtype)) * (1.0 / SHORTCUT_TEMPERATURE)
                )
                soft = definite + (1.0 - definite) * shortcut_soft
            else:
                soft = definite
            g = soft.reshape(-1).index_select(0, flat)
            weights = (g - g.detach()) + 1.0
        else:
            membership = hard
            weights = torch.ones(flat.numel(), dtype=dtype, device=device)
        return Hypergraph(
            clustering=c,
            alpha=alpha,
            beta=beta,
            eta=eta,
            membership=membership,
            incidence=e_hard.to(dtype),
            shortcut=short_h.to(dtype),
            vertex_index=vertex_index,
            edge_index=edge_index,
            weights=weights,
        )
