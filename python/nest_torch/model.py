"""The assembled NEST network (twin of ``crates/nest-model/src/model.rs``).

``F_a = Enc(X)`` → ``E = Ω(V, α, β)`` → ``F_i = Pool(F_a, E)`` → ``F_c = F_i + Attn(F_i, F_l,
F_l)`` → ``(Y_k, P_k) = G_k([F_c, F_{a,0}])``, then the kinematic decode and the
constant-velocity prior. Sub-modules and their ``state_dict`` prefixes are the Rust
``vb.pp(..)`` names: ``agent_encoder``, ``forming``, ``pooling`` (or ``pairwise`` under
ablation C), ``lane_encoder`` and ``context_fusion`` (not under D), ``predictor``, and
``relative`` with ``readout = "target_relative"`` (:class:`RelativeReadout`).

Sampling: ``"eval"`` (``η`` keyed by the seed and each sample id, bit for bit Rust's; no
Gumbel noise) or ``"train"`` (``η`` and Gumbel noise from a ``torch.Generator``, the STE
weights carrying the gradient of the relaxed memberships).

Shapes: a :class:`~nest_torch.batch.Batch` ``agents [B, N, t_h, 8]`` → :class:`NestOutput`
``loc``, ``scale [B, K, t_f, 2]`` (target frame), ``logits``, ``probs [B, K]``, ``fa [B, N,
d]``, ``interaction``, ``context [B, d]`` and the hypergraph tensors ``[B, N, s]``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import torch
from torch import Tensor, nn

from .batch import FEAT_VX, Batch
from .config import NestConfig
from .encoder import AgentEncoder
from .forming import Hypergraph, HypergraphForming
from .heads import ContextFusion, LaneEncoder, MultiModalPredictor
from .layers import Mlp2, MultiHeadAttention
from .pooling import HypergraphPooling

__all__ = [
    "DEFAULT_EVAL_SEED",
    "NestModel",
    "NestOutput",
    "PAIRWISE_LAYERS",
    "PairwiseInteraction",
    "RelativeReadout",
    "cv_prior",
    "decode_locations",
]

#: Attention layers of ablation C's pairwise interaction.
PAIRWISE_LAYERS: int = 2
#: The evaluation seed of a fresh model.
DEFAULT_EVAL_SEED: int = 0


class PairwiseLayer(nn.Module):
    """``V ← LN(V + MHA(V, V, V, agent_valid))``; keys ``attn.*``, ``norm.*``."""

    def __init__(self, cfg: NestConfig) -> None:
        super().__init__()
        self.attn = MultiHeadAttention(cfg.hidden, cfg.heads)
        self.norm = nn.LayerNorm(cfg.hidden, eps=1e-5)


class PairwiseInteraction(nn.Module):
    """Ablation C: graph attention on the complete graph of valid agents, then the mean.

    Shapes: ``fa [B, N, d]``, ``agent_valid [B, N]`` → ``F_i [B, d]``.
    """

    def __init__(self, cfg: NestConfig) -> None:
        super().__init__()
        self.layers = nn.ModuleList(PairwiseLayer(cfg) for _ in range(PAIRWISE_LAYERS))

    def forward(self, fa: Tensor, agent_valid: Tensor) -> Tensor:
        valid = agent_valid.to(fa.dtype)
        row_mask = valid.unsqueeze(2)
        v = fa * row_mask
        for layer in self.layers:
            v = layer.norm(v + layer.attn(v, v, v, valid)) * row_mask
        return v.sum(1) / valid.sum(1, keepdim=True).clamp(min=1.0)


#: Divisors of ``r = (dx, dy, dvx, dvy)`` before ``G`` (Rust ``readout::RELATIVE_SCALE``).
RELATIVE_SCALE: tuple[float, float, float, float] = (20.0, 4.0, 5.0, 1.0)


class RelativeReadout(nn.Module):
    """``readout = "target_relative"`` (twin of ``crates/nest-model/src/readout.rs``):
    ``F_i = V_0 + MHA(V_0, K, K, co)``, ``K_j = F_a,j + G(r_j)``, ``r_j`` agent ``j``'s current
    position and velocity minus the target's over ``RELATIVE_SCALE``, ``co`` the target and
    the agents sharing a hyperedge with it. Keys ``attn.*``, ``geometry.{0,2}.*``.

    Shapes: ``v0 [B, d]``, ``fa [B, N, d]``, ``agents [B, N, t_h, 8]``, ``incidence [B, N, s]``
    → ``[B, d]``.
    """

    def __init__(self, cfg: NestConfig) -> None:
        super().__init__()
        self.attn = MultiHeadAttention(cfg.hidden, cfg.heads)
        self.geometry = Mlp2(4, cfg.hidden, cfg.hidden)

    def forward(self, v0: Tensor, fa: Tensor, agents: Tensor, incidence: Tensor) -> Tensor:
        cur = agents[:, :, -1, 0:4].to(fa.dtype)  # [B, N, 4]
        scale = torch.tensor(RELATIVE_SCALE, dtype=fa.dtype, device=fa.device)
        rel = (cur - cur[:, 0:1]) / scale
        keys = fa + self.geometry(rel)
        with torch.no_grad():
            hard = incidence > 0.5  # [B, N, s]
            co = (hard & hard[:, 0:1]).any(-1)  # [B, N]
            co[:, 0] = True
        read = self.attn(v0.unsqueeze(1), keys, keys, co.to(fa.dtype)).squeeze(1)
        return v0 + read


@dataclass
class NestOutput:
    """Everything one forward pass computes (hypergraph fields ``None`` under ablation C).

    Attributes:
        loc: ``[B, K, t_f, 2]`` Laplace locations (metres, target frame).
        scale: ``[B, K, t_f, 2]`` Laplace scales ``b ≥ min_scale``.
        logits: ``[B, K]`` mode scores.
        probs: ``[B, K]`` mode probabilities ``P``.
        fa: ``F_a [B, N, d]``.
        interaction: ``F_i [B, d]``.
        context: ``F_c [B, d]``.
        clustering: ``C [B, N, s]``.
        alpha: ``α [B, N]``.
        beta: ``β [B, N]``.
        eta: ``η [B, N, s]`` (``None`` without the small-world network).
        incidence: hard ``E [B, N, s]`` (0/1, shortcuts included).
        shortcut: ``[B, N, s]`` (0/1).
        hypergraph: the full :class:`~nest_torch.forming.Hypergraph` (entries, STE weights).
    """

    loc: Tensor
    scale: Tensor
    logits: Tensor
    probs: Tensor
    fa: Tensor
    interaction: Tensor
    context: Tensor
    clustering: Optional[Tensor] = None
    alpha: Optional[Tensor] = None
    beta: Optional[Tensor] = None
    eta: Optional[Tensor] = None
    incidence: Optional[Tensor] = None
    shortcut: Optional[Tensor] = None
    hypergraph: Optional[Hypergraph] = None

    #: Names of the tensors written to golden files, in order.
    FIELDS = (
        "fa",
        "clustering",
        "alpha",
        "beta",
        "eta",
        "incidence",
        "shortcut",
        "interaction",
        "context",
        "loc",
        "scale",
        "logits",
        "probs",
    )

    def tensors(self) -> dict[str, Tensor]:
        """The named outputs that exist (see :attr:`FIELDS`)."""
        out = {name: getattr(self, name) for name in self.FIELDS}
        return {k: v for k, v in out.items() if v is not None}

    def __getitem__(self, name: str) -> Tensor:
        return getattr(self, name)


def cv_prior(batch: Batch, t_f: int) -> Tensor:
    """``v₀ · t · Δt`` for ``t = 1..t_f``: ``agents [B, N, t_h, 8]`` → ``[B, 1, t_f, 2]``."""
    b, _, th, _ = batch.agents.shape
    v = batch.agents[:, 0, max(th - 1, 0), FEAT_VX : FEAT_VX + 2].reshape(b, 1, 1, 2)
    steps = torch.tensor(
        [t * batch.dt for t in range(1, t_f + 1)], dtype=torch.float64
    ).to(torch.float32)
    return v * steps.to(v.device, v.dtype).reshape(1, 1, t_f, 1)


def decode_locations(a: Tensor, dt: float) -> Tensor:
    """Kinematic decode ``μ_t = Σ_{w ≤ t} (t − w + 1) a_w Δt²``: ``[B, K, t_f, 2]`` → same."""
    tf = a.shape[2]
    t = torch.arange(tf, dtype=torch.float64)
    lag = t.view(tf, 1) - t.view(1, tf)
    m = torch.where(lag >= 0, (lag + 1.0) * (dt * dt), torch.zeros_like(lag)).to(torch.float32)
    return m.to(a.device, a.dtype) @ a


class NestModel(nn.Module):
    """The NEST network for a :class:`NestConfig` (its ablation decides which modules exist)."""

    def __init__(self, cfg: NestConfig, eval_seed: int = DEFAULT_EVAL_SEED) -> None:
        super().__init__()
        cfg.validate()
        self.config = cfg
        self.eval_seed = eval_seed
        self.agent_encoder = AgentEncoder(cfg)
        if cfg.uses_hypergraph():
            self.forming: Optional[HypergraphForming] = HypergraphForming(cfg)
            self.pooling: Optional[HypergraphPooling] = HypergraphPooling(cfg)
            self.relative: Optional[RelativeReadout] = (
                RelativeReadout(cfg) if cfg.readout == "target_relative" else None
            )
            self.pairwise: Optional[PairwiseInteraction] = None
        else:
            self.forming = None
            self.pooling = None
            self.relative = None
            self.pairwise = PairwiseInteraction(cfg)
        if cfg.uses_context_fusion():
            self.lane_encoder: Optional[LaneEncoder] = LaneEncoder(cfg)
            self.context_fusion: Optional[ContextFusion] = ContextFusion(cfg)
        else:
            self.lane_encoder = None
            self.context_fusion = None
        self.predictor = MultiModalPredictor(cfg)

    @property
    def modes(self) -> int:
        """Predicted modes ``K`` (1 under ablation E)."""
        return len(self.predictor.generators)

    def forward(
        self,
        batch: Batch,
        sampling: str = "eval",
        seed: Optional[int] = None,
        generator: Optional[torch.Generator] = None,
    ) -> NestOutput:
        """The full forward pass.

        Args:
            batch: the collated inputs.
            sampling: ``"eval"`` (deterministic, ``η`` from ``seed`` and the sample ids) or
                ``"train"`` (``η`` and Gumbel noise from ``generator``).
            seed: the evaluation seed (default :attr:`eval_seed`).
            generator: the training generator (``None``: torch's default generator), or a
                :class:`~nest_torch.draws.KeyedDraws` (each sample's draws from its own key).
        """
        if sampling not in ("eval", "train"):
            raise ValueError(f"sampling must be 'eval' or 'train', got {sampling!r}")
        cfg = self.config
        seed = self.eval_seed if seed is None else seed
        fa = self.agent_encoder(
            batch.agents, batch.agent_mask, batch.agent_valid, batch.agent_class
        )
        graph: Optional[Hypergraph] = None
        if self.forming is not None and self.pooling is not None:
            th = batch.agents.shape[2]
            positions = batch.agents[:, :, max(th - 1, 0), 0:2]
            graph = self.forming(
                fa, batch.agent_valid, positions, batch.sample_ids, sampling, seed, generator
            )
            interaction, _ = self.pooling(
                fa, batch.agent_valid, graph, gumbel=generator, noise=sampling == "train"
            )
            if self.relative is not None:
                interaction = self.relative(interaction, fa, batch.agents, graph.incidence)
        else:
            assert self.pairwise is not None
            interaction = self.pairwise(fa, batch.agent_valid)
        if (
            self.lane_encoder is not None
            and self.context_fusion is not None
            and batch.lanes is not None
            and batch.lane_valid is not None
        ):
            fl = self.lane_encoder(batch.lanes, batch.lane_valid)
            context = self.context_fusion(interaction, (fl, batch.lane_valid))
        else:
            context = interaction
        pred = self.predictor(context, fa[:, 0])
        loc = pred["loc"]
        if cfg.decoder == "kinematic":
            loc = decode_locations(loc, batch.dt)
        if cfg.cv_prior:
            loc = loc + cv_prior(batch, cfg.t_f)
        return NestOutput(
            loc=loc,
            scale=pred["scale"],
            logits=pred["logits"],
            probs=pred["probs"],
            fa=fa,
            interaction=interaction,
            context=context,
            clustering=None if graph is None else graph.clustering,
            alpha=None if graph is None else graph.alpha,
            beta=None if graph is None else graph.beta,
            eta=None if graph is None else graph.eta,
            incidence=None if graph is None else graph.incidence,
            shortcut=None if graph is None else graph.shortcut,
            hypergraph=graph,
        )

    @torch.inference_mode()
    def predict(self, batch: Batch, seed: Optional[int] = None) -> NestOutput:
        """:meth:`forward` with ``sampling="eval"`` under ``torch.inference_mode()``."""
        was_training = self.training
        self.eval()
        try:
            return self.forward(batch, "eval", seed)
        finally:
            self.train(was_training)
