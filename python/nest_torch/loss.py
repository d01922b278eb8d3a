"""The training loss (twin of ``loss.rs`` and ``NestModel::loss``).

Per sample with future ``y [t_f, 2]``, mask ``m [t_f]``, ``n = Σ_t m_t``:

1. ``ADE_k = (1/n) Σ_t m_t ‖μ_{k,t} − y_t‖``, winner ``k* = argmin_k ADE_k`` (detached, ties to
   the lowest index);
2. ``NLL_k = (1/n) Σ_t m_t Σ_c [ln(2 b) + |y − μ| / b]``; relaxed WTA:
   ``(1 − ε) NLL_{k*} + ε/(K − 1) Σ_{k ≠ k*} NLL_k`` (``ε = 0`` or ``K = 1``: the winner's);
3. ``CE = −log_softmax(logits)_{k*}``.

Balanced WTA (``wta_capacity`` ``c``, :func:`capped_assignment`): the mode whose NLL a sample
trains in step 2 is assigned under a capacity of ``⌈c · n / K⌉`` samples per mode among the
``n`` samples with a valid step; step 3 and ``min_ade`` keep the own best mode.

Batch values are means over the samples with a valid step; ``total = NLL + ce_weight · CE``
(+ ``size_prior_weight ·`` :func:`membership_prior` of the hypergraph's memberships).

Shapes: ``loc``, ``scale [B, K, t_f, 2]``, ``logits [B, K]``, ``future [B, t_f, 2]``,
``future_mask [B, t_f]`` → scalars; ``winner``, ``min_ade [B]``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import torch
from torch import Tensor

from .batch import Batch
from .config import NestConfig
from .model import NestModel, NestOutput

__all__ = ["LossParts", "NestLoss", "capped_assignment", "membership_prior", "model_loss"]


@dataclass
class LossParts:
    """The loss and its parts (``total``, ``nll``, ``ce``, ``prior`` scalars; ``winner``,
    ``min_ade``, ``assigned [B]``)."""

    total: Tensor
    nll: Tensor
    ce: Tensor
    winner: Tensor
    min_ade: Tensor
    prior: Tensor
    #: The mode whose NLL each sample trains (``winner`` unless ``wta_capacity`` is set).
    assigned: Optional[Tensor] = None


def capped_assignment(ade: list[list[float]], valid: list[bool], c: float) -> list[int]:
    """The balanced winner-takes-all assignment (``loss::capped_assignment``): the pairs
    ``(b, k)`` in increasing ``ade[b][k]`` (ties: lower ``b``, then lower ``k``), each valid
    sample taking the first mode with room under ``cap = max(1, ⌈max(c, 1) · n / K⌉)``; a
    sample that is not valid takes its own best mode and no room. NaN sorts last, as Rust's
    ``total_cmp``."""

    def order(v: float) -> tuple[bool, float]:
        return (math.isnan(v), 0.0 if math.isnan(v) else v)

    def own(row: list[float]) -> int:
        return min(range(len(row)), key=lambda m: (*order(row[m]), m))

    k = max((len(r) for r in ade), default=0)
    n = sum(1 for r, v in zip(ade, valid) if v and r)
    picks: list[Optional[int]] = [None] * len(ade)
    if k > 0 and n > 0:
        cap = max(1, math.ceil(max(c, 1.0) * n / k))
        load = [0] * k
        pairs = sorted((*order(v), b, m) for b, row in enumerate(ade) if valid[b]
                       for m, v in enumerate(row))
        for _, _, b, m in pairs:
            if picks[b] is None and load[m] < cap:
                picks[b] = m
                load[m] += 1
    return [own(r) if p is None else p for r, p in zip(ade, picks)]


@dataclass
class NestLoss:
    """Winner-takes-all Laplace NLL + mode cross-entropy (+ the size prior)."""

    ce_weight: float = 1.0
    wta_epsilon: float = 0.0
    size_prior_weight: float = 0.0
    size_prior_density: float = 0.3
    size_prior_members: Optional[float] = None
    wta_capacity: Optional[float] = None

    @classmethod
    def for_config(cls, cfg: NestConfig) -> "NestLoss":
        """The loss a model of ``cfg`` is trained with (``NestLoss::for_config``)."""
        return cls(
            ce_weight=1.0,
            wta_epsilon=cfg.wta_epsilon,
            size_prior_weight=cfg.size_prior_weight,
            size_prior_density=cfg.size_prior_density,
            size_prior_members=cfg.size_prior_members,
            wta_capacity=cfg.wta_capacity,
        )

    def __call__(
        self, loc: Tensor, scale: Tensor, logits: Tensor, future: Tensor, future_mask: Tensor
    ) -> LossParts:
        """The loss of a prediction against the target futures (see the module docs)."""
        b, k, tf, _ = loc.shape
        mask = future_mask.reshape(b, 1, tf)
        count = future_mask.sum(1, keepdim=True)  # [B, 1]
        has = (count > 0.0).to(future.dtype).squeeze(1)  # [B]
        denom = count.clamp(min=1.0)
        future = torch.where((future_mask > 0.5).unsqueeze(2), future, torch.zeros_like(future))
        diff = loc - future.unsqueeze(1)  # [B, K, T, 2]
        dist = diff.detach().square().sum(-1).sqrt()  # [B, K, T]
        ade = (dist * mask).sum(2) / denom  # [B, K]
        winner = ade.argmin(dim=1)  # [B]
        one_hot = torch.nn.functional.one_hot(winner, k).to(future.dtype)
        min_ade = (ade * one_hot).sum(1)
        assigned, train_hot = winner, one_hot
        if self.wta_capacity is not None and k > 1:
            picks = capped_assignment(ade.float().tolist(), (has > 0.5).tolist(),
                                      self.wta_capacity)
            assigned = torch.tensor(picks, dtype=winner.dtype, device=winner.device)
            train_hot = torch.nn.functional.one_hot(assigned, k).to(future.dtype)
        per_coord = torch.log(scale * 2.0) + diff.abs() / scale
        nll_modes = ((per_coord.sum(-1) * mask).sum(2)) / denom  # [B, K]
        if self.wta_epsilon > 0.0 and k > 1:
            eps = self.wta_epsilon
            w = train_hot * (1.0 - eps) + (1.0 - train_hot) * (eps / (k - 1))
            nll_b = (nll_modes * w).sum(1)
        else:
            nll_b = (nll_modes * train_hot).sum(1)
        log_p = torch.log_softmax(logits, dim=-1)
        ce_b = -(log_p * one_hot).sum(1)
        n_samples = has.sum().clamp(min=1.0)
        nll = (nll_b * has).sum() / n_samples
        ce = (ce_b * has).sum() / n_samples
        total = nll + ce * self.ce_weight
        return LossParts(total, nll, ce, winner, min_ade, loc.new_zeros(()), assigned)


def membership_prior(
    membership: Tensor,
    agent_valid: Tensor,
    density: float = 0.3,
    members: Optional[float] = None,
) -> Tensor:
    """The hyperedge-size prior plus the coverage term (``loss.rs``'s ``prior``).

    ``membership [B, N, s]`` (soft, 0 on padded rows), ``agent_valid [B, N]`` → scalar. With
    ``members = m`` the target fraction is ``ρ_b = min(m / n_b, 1)``, else ``density``.
    """
    b, n, s = membership.shape
    valid = agent_valid.to(membership.dtype)
    count = valid.sum(1, keepdim=True)  # [B, 1]
    eligible = (count >= 2.0).to(membership.dtype)
    p = membership * valid.unsqueeze(2)
    count1 = count.clamp(min=1.0)
    m = p.sum(1) / count1  # [B, s]
    if members is None:
        rho = torch.ones_like(count1) * density
    else:
        rho = (count1.reciprocal() * members).clamp(0.0, 1.0)
    sq = (m - rho).square() * eligible
    cells = (eligible.sum() * s).clamp(min=1.0)
    size = sq.sum() / cells
    agents = valid * eligible
    uncovered = (1.0 - p.sum(2)).relu().square() * agents
    coverage = uncovered.sum() / agents.sum().clamp(min=1.0)
    return size + coverage


def model_loss(
    model: NestModel,
    batch: Batch,
    criterion: Optional[NestLoss] = None,
    sampling: str = "train",
    generator: Optional[torch.Generator] = None,
    seed: Optional[int] = None,
) -> tuple[NestOutput, LossParts]:
    """``NestModel::loss``: the forward pass, the loss, and the weighted size prior of the
    hypergraph's memberships when ``size_prior_weight > 0`` (and there is a hypergraph)."""
    criterion = criterion or NestLoss.for_config(model.config)
    cfg = model.config
    if sampling == "train" and (
        cfg.counterfactual_weight is not None
        or cfg.co_member_gradient
        or cfg.overlap_prior_weight is not None
    ):
        # Rather an error than a training step that silently differs from Rust's.
        raise NotImplementedError(
            "the twin does not train with counterfactual_weight, co_member_gradient or "
            "overlap_prior_weight (Rust-only training options; inference is unaffected)"
        )
    out = model(batch, sampling=sampling, seed=seed, generator=generator)
    parts = criterion(out.loc, out.scale, out.logits, batch.future, batch.future_mask)
    if criterion.size_prior_weight > 0.0 and out.hypergraph is not None:
        prior = membership_prior(
            out.hypergraph.membership,
            batch.agent_valid,
            criterion.size_prior_density,
            criterion.size_prior_members,
        )
        parts.total = parts.total + prior * criterion.size_prior_weight
        parts.prior = prior
    return out, parts
