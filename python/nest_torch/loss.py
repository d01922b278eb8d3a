"""The training loss (twin of ``loss.rs`` and ``NestModel::loss``).

Per sample with future ``y [t_f, 2]``, mask ``m [t_f]``, ``n = Σ_t m_t``:

1. ``ADE_k = (1/n) Σ_t m_t ‖μ_{k,t} − y_t‖``, winner ``k* = argmin_k ADE_k`` (detached, ties to
   the lowest index);
2. ``NLL_k = (1/n) Σ_t m_t Σ_c [ln(2 b) + |y − μ| / b]``; relaxed WTA:
   ``(1 − ε) NLL_{k*} + ε/(K − 1) Σ_{k ≠ k*} NLL_k`` (``ε = 0`` or ``K = 1``: the winner's);
3. ``CE = −Σ_k q_k log_softmax(logits)_k``, ``q`` one-hot on ``k*`` (``mode_target``
   ``"winner"``) or ``softmax(−ADE / T)`` (``{"distance": {"temperature": T}}``, detached);
   a central mode weight ``w_c > 0`` adds ``w_c · NLL_0`` to step 2 on every sample.

Batch values are means over the samples with a valid step; ``total = NLL + ce_weight · CE``
(+ the size prior's ``weight ·`` :func:`membership_prior` of the hypergraph's memberships).
With a :class:`LossNorm` (``norm=``, ``NestLoss::forward_normed``) the means are sums over this
batch divided by ``norm``'s counts instead of the batch's own: a shard's (a DDP rank's) share
of a larger batch's loss, so that the shards' losses and gradients add up to the whole batch's.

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
from .config import NestConfig, SizePrior
from .model import NestModel, NestOutput

__all__ = ["LossNorm", "LossParts", "NestLoss", "membership_prior", "model_loss"]


@dataclass
class LossParts:
    """The loss and its parts (``total``, ``nll``, ``ce``, ``prior`` scalars; ``winner``,
    ``min_ade [B]``)."""

    total: Tensor
    nll: Tensor
    ce: Tensor
    winner: Tensor
    min_ade: Tensor
    prior: Tensor


@dataclass(frozen=True)
class LossNorm:
    """The denominators of a batch's loss (``nest_model::loss::LossNorm``): ``samples`` with an
    annotated future step (the NLL and CE means) and, of the samples with at least two valid
    agents, the ``(sample, hyperedge)`` ``cells`` and the valid ``agents`` (the size prior's
    two means). They add over the shards of a batch (``+``)."""

    samples: float = 0.0
    cells: float = 0.0
    agents: float = 0.0

    @classmethod
    def of(cls, batch: Batch, hyperedges: int) -> "LossNorm":
        """The counts of ``batch`` for a model with ``hyperedges`` hyperedges."""
        has = (batch.future_mask.to(torch.float32).sum(1) > 0.0).sum()
        n = batch.agent_valid.to(torch.float32).sum(1)
        eligible = n >= 2.0
        return cls(
            samples=float(has),
            cells=float(eligible.sum()) * hyperedges,
            agents=float(n[eligible].to(torch.float64).sum()),
        )

    def __add__(self, other: "LossNorm") -> "LossNorm":
        return LossNorm(
            self.samples + other.samples, self.cells + other.cells, self.agents + other.agents
        )

    def to_list(self) -> list[float]:
        """``[samples, cells, agents]`` (what a DDP all-reduce sums)."""
        return [self.samples, self.cells, self.agents]


@dataclass
class NestLoss:
    """Winner-takes-all Laplace NLL + mode cross-entropy (+ the size prior)."""

    ce_weight: float = 1.0
    wta_epsilon: float = 0.0
    #: The hyperedge-size prior (``None``: off).
    size_prior: Optional[SizePrior] = None
    #: ``None``: the winner's one-hot; a float ``T``: the distance target ``softmax(−ADE / T)``.
    distance_temperature: Optional[float] = None
    #: ``w_c``: generator 0's NLL on every sample.
    central_mode_weight: float = 0.0
    #: ``β``: the target's share moved onto generator 0, ``(1 − β) q + β e_0``.
    central_mode_mass: float = 0.0

    @classmethod
    def for_config(cls, cfg: NestConfig) -> "NestLoss":
        """The loss a model of ``cfg`` is trained with (``NestLoss::for_config``)."""
        target = cfg.mode_target
        return cls(
            ce_weight=1.0,
            wta_epsilon=cfg.wta_epsilon,
            size_prior=cfg.size_prior,
            distance_temperature=(None if target == "winner"
                                  else float(target["distance"]["temperature"])),
            central_mode_weight=cfg.central_mode_weight,
            central_mode_mass=cfg.central_mode_mass,
        )

    def __call__(
        self,
        loc: Tensor,
        scale: Tensor,
        logits: Tensor,
        future: Tensor,
        future_mask: Tensor,
        norm: Optional[LossNorm] = None,
    ) -> LossParts:
        """The loss of a prediction against the target futures (see the module docs); with
        ``norm`` the means are over its ``samples`` instead of this batch's."""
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
        per_coord = torch.log(scale * 2.0) + diff.abs() / scale
        nll_modes = ((per_coord.sum(-1) * mask).sum(2)) / denom  # [B, K]
        if self.wta_epsilon > 0.0 and k > 1:
            eps = self.wta_epsilon
            w = one_hot * (1.0 - eps) + (1.0 - one_hot) * (eps / (k - 1))
            nll_b = (nll_modes * w).sum(1)
        else:
            nll_b = (nll_modes * one_hot).sum(1)
        if self.central_mode_weight > 0.0:
            nll_b = nll_b + nll_modes[:, 0] * self.central_mode_weight
        if self.distance_temperature is None:
            target = one_hot
        else:
            target = torch.softmax(-ade / self.distance_temperature, dim=-1)
        if self.central_mode_mass > 0.0:
            beta = self.central_mode_mass
            e0 = torch.zeros_like(target)
            e0[:, 0] = 1.0
            target = target * (1.0 - beta) + e0 * beta
        log_p = torch.log_softmax(logits, dim=-1)
        ce_b = -(log_p * target).sum(1)
        if norm is None:
            n_samples = has.sum().clamp(min=1.0)
            nll = (nll_b * has).sum() / n_samples
            ce = (ce_b * has).sum() / n_samples
        else:
            inv = 1.0 / max(norm.samples, 1.0)
            nll = (nll_b * has).sum() * inv
            ce = (ce_b * has).sum() * inv
        total = nll + ce * self.ce_weight
        return LossParts(total, nll, ce, winner, min_ade, loc.new_zeros(()))


def membership_prior(
    membership: Tensor,
    agent_valid: Tensor,
    density: float = 0.3,
    members: Optional[float] = None,
    norm: Optional[LossNorm] = None,
) -> Tensor:
    """The hyperedge-size prior plus the coverage term (``loss.rs``'s ``prior``).

    ``membership [B, N, s]`` (soft, 0 on padded rows), ``agent_valid [B, N]`` → scalar. With
    ``members = m`` the target fraction is ``ρ_b = min(m / n_b, 1)``, else ``density``. With
    ``norm`` the two means are over its ``cells`` and ``agents`` instead of this batch's.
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
    agents = valid * eligible
    uncovered = (1.0 - p.sum(2)).relu().square() * agents
    if norm is None:
        cells = (eligible.sum() * s).clamp(min=1.0)
        size = sq.sum() / cells
        coverage = uncovered.sum() / agents.sum().clamp(min=1.0)
    else:
        size = sq.sum() * (1.0 / max(norm.cells, 1.0))
        coverage = uncovered.sum() * (1.0 / max(norm.agents, 1.0))
    return size + coverage


def model_loss(
    model: NestModel,
    batch: Batch,
    criterion: Optional[NestLoss] = None,
    sampling: str = "train",
    generator: Optional[torch.Generator] = None,
    seed: Optional[int] = None,
    norm: Optional[LossNorm] = None,
) -> tuple[NestOutput, LossParts]:
    """``NestModel::loss``: the forward pass, the loss, and the weighted size prior of the
    hypergraph's memberships when ``criterion.size_prior`` is set (and there is a hypergraph).

    ``norm``: the means over these counts (``NestModel::loss_normed``), see :class:`LossNorm`.
    ``generator`` may be a ``torch.Generator`` or a :class:`~nest_torch.draws.KeyedDraws`."""
    criterion = criterion or NestLoss.for_config(model.config)
    out = model(batch, sampling=sampling, seed=seed, generator=generator)
    parts = criterion(out.loc, out.scale, out.logits, batch.future, batch.future_mask, norm)
    size = criterion.size_prior
    if size is not None and out.hypergraph is not None:
        prior = membership_prior(
            out.hypergraph.membership,
            batch.agent_valid,
            0.3 if size.fraction is None else size.fraction,
            size.members,
            norm,
        )
        parts.total = parts.total + prior * size.weight
        parts.prior = prior
    return out, parts
