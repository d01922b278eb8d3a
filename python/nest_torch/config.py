"""The model configuration :class:`NestConfig`, the twin of ``nest_model::config``.

Every field, its serde default and the validation of ``NestConfig::validate`` are those of
``crates/nest-model/src/config.rs``. The JSON form is the one stored in the ``config``
metadata of every checkpoint: snake_case enum values, every field present, unknown fields
rejected (``#[serde(deny_unknown_fields)]``), missing fields taking their default
(``#[serde(default)]``).

Symbols are the paper's: ``d = hidden``, ``s = hyperedges``, ``K = modes``,
``H = pooling_iterations``, ``τ = tau``, ``t_h``, ``t_f``.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, fields
from typing import Any, Optional

__all__ = [
    "ABLATIONS",
    "ABLATION_LETTERS",
    "ConfigError",
    "NestConfig",
]

#: Ablation methods in the paper's order A..F (serde snake_case names).
ABLATIONS: tuple[str, ...] = (
    "no_neuromodulator",
    "no_small_world",
    "pairwise_graph",
    "no_context_fusion",
    "single_mode",
    "full",
)
#: The paper's letter of every ablation.
ABLATION_LETTERS: dict[str, str] = dict(zip(ABLATIONS, "ABCDEF"))

_ENUMS: dict[str, tuple[str, ...]] = {
    "ablation": ABLATIONS,
    "clustering": ("prototypes", "anchored"),
    "clustering_score": ("sigmoid_dot", "cosine", "centred_cosine"),
    "readout": ("mean", "target", "target_relative"),
    "vertex_update": ("mlp", "residual"),
    "alpha_context": ("row", "scene", "ranked"),
    "decoder": ("offsets", "kinematic"),
}

_INT_FIELDS = (
    "hidden",
    "heads",
    "encoder_layers",
    "ffn_hidden",
    "lane_layers",
    "hyperedges",
    "modes",
    "pooling_iterations",
    "t_h",
    "t_f",
    "lane_points",
)


class ConfigError(ValueError):
    """An invalid configuration; ``field`` names the offending field (as ``ModelError::Config``)."""

    def __init__(self, field_name: str, reason: str) -> None:
        super().__init__(f"invalid configuration field {field_name}: {reason}")
        self.field = field_name
        self.reason = reason


@dataclass
class NestConfig:
    """Hyper-parameters of the NEST network (field for field ``nest_model::NestConfig``)."""

    hidden: int = 64
    heads: int = 4
    encoder_layers: int = 2
    ffn_hidden: int = 128
    lane_layers: int = 3
    hyperedges: int = 8
    modes: int = 10
    pooling_iterations: int = 2
    tau: float = 0.5
    t_h: int = 5
    t_f: int = 12
    lane_points: int = 20
    min_scale: float = 0.01
    fixed_alpha: float = 0.5
    fixed_beta: float = 0.1
    max_agents: Optional[int] = None
    cv_prior: bool = True
    clustering: str = "prototypes"
    clustering_score: str = "sigmoid_dot"
    clustering_temperature: float = 0.25
    ste_temperature: float = 0.1
    beta_max: float = 1.0
    beta_min: float = 0.0
    readout: str = "mean"
    vertex_update: str = "mlp"
    alpha_context: str = "row"
    decoder: str = "offsets"
    wta_epsilon: float = 0.0
    size_prior_weight: float = 0.0
    size_prior_density: float = 0.3
    size_prior_members: Optional[float] = None
    ablation: str = "full"
    alpha_slope_floor: float = 0.0
    #: Per-feature divisors of the encoder's input (``NestConfig::input_scale``); ``None``:
    #: no scaling, and the field is left out of the JSON as in Rust.
    input_scale: Optional[tuple[float, ...]] = None
    #: ``σ`` (metres) of the anchored ``C``'s spatial kernel (``NestConfig::anchor_sigma``);
    #: ``None``: ``forming.ANCHOR_SIGMA`` (10 m), and the field is left out of the JSON as in Rust.
    anchor_sigma: Optional[float] = None
    #: ``c`` of the balanced winner-takes-all (``NestConfig::wta_capacity``, training only);
    #: ``None``: each sample trains its own best mode, and the field is left out of the JSON.
    wta_capacity: Optional[float] = None
    #: ``λ_cf`` of the counterfactual hinge (``NestConfig::counterfactual_weight``, training
    #: only, not implemented by the twin's training step); ``None``: off, left out of the JSON.
    counterfactual_weight: Optional[float] = None
    #: ``m`` of the counterfactual hinge (``NestConfig::counterfactual_margin``); ``None``:
    #: ``COUNTERFACTUAL_MARGIN`` in Rust, left out of the JSON.
    counterfactual_margin: Optional[float] = None
    #: The relative readout's co-member mask with a straight-through gradient
    #: (``NestConfig::co_member_gradient``; the forward pass is the same); ``False`` is left out
    #: of the JSON, as Rust's ``skip_serializing_if``.
    co_member_gradient: bool = False
    #: ``λ_o`` of the overlap prior (``NestConfig::overlap_prior_weight``, training only, not
    #: implemented by the twin's training step); ``None``: off, left out of the JSON.
    overlap_prior_weight: Optional[float] = None

    # ----------------------------------------------------------------- presets
    # The settings of issue 12 shared by every preset (``NestConfig::groups`` in Rust); the
    # defaults above stay those of the checkpoints shipped before them.
    _GROUPS = dict(
        clustering="anchored",
        alpha_context="ranked",
        clustering_score="centred_cosine",
        clustering_temperature=0.07,
        ste_temperature=0.1,
        beta_max=0.05,
        beta_min=0.01,
        readout="target",
        vertex_update="residual",
        decoder="kinematic",
        size_prior_weight=1.0,
        size_prior_density=0.3,
        size_prior_members=3.0,
    )

    @classmethod
    def eth_ucy(cls) -> "NestConfig":
        """ETH/UCY: ``K = 20``, 8 → 12 steps, 16 agents, anchored ``C``, ranked ``Π_α``,
        ``ε`` 0.1 (``NestConfig::eth_ucy``, ``weights/eth_ucy-groups.json``)."""
        return cls(modes=20, max_agents=16, t_h=8, t_f=12, wta_epsilon=0.1, **cls._GROUPS)

    @classmethod
    def nuscenes(cls) -> "NestConfig":
        """nuScenes: ``K = 10``, 5 → 12 steps, the ETH/UCY settings (``NestConfig::nuscenes``)."""
        return cls(modes=10, t_h=5, t_f=12, wta_epsilon=0.1, **cls._GROUPS)

    @classmethod
    def highway(cls) -> "NestConfig":
        """highD / MoCAD: ``K = 6``, 16 → 25 steps, 16 agents, the ETH/UCY settings with ``ε``
        0.05, the slope floor ``κ`` 0.05 on ``α`` and the relative readout
        (``NestConfig::highway``, ``weights/highway-groups.json``)."""
        groups = dict(cls._GROUPS, readout="target_relative")
        return cls(modes=6, max_agents=16, t_h=16, t_f=25, wta_epsilon=0.05,
                   alpha_slope_floor=0.05, **groups)

    @classmethod
    def argoverse2(cls) -> "NestConfig":
        """Argoverse 2: ``K = 6``, 50 → 60 steps, 32 agents, the ETH/UCY settings with ``ε``
        0.05 (``NestConfig::argoverse2``)."""
        return cls(modes=6, max_agents=32, t_h=50, t_f=60, wta_epsilon=0.05, **cls._GROUPS)

    # --------------------------------------------------------------- switches
    def uses_neuromodulator(self) -> bool:
        """Whether ``α = Π_α(C)`` and ``β = Π_β(F_a)`` are learned (D, E, F)."""
        return self.ablation in ("no_context_fusion", "single_mode", "full")

    def uses_small_world(self) -> bool:
        """Whether uncertain pairs are re-wired with probability ``β`` (not B, C)."""
        return self.ablation not in ("no_small_world", "pairwise_graph")

    def uses_hypergraph(self) -> bool:
        """Whether interactions are pooled on a hypergraph (not C)."""
        return self.ablation != "pairwise_graph"

    def uses_context_fusion(self) -> bool:
        """Whether lanes are encoded and fused into ``F_c`` (not D)."""
        return self.ablation != "no_context_fusion"

    def multi_modal(self) -> bool:
        """Whether the predictor has ``K`` generators (not E)."""
        return self.ablation != "single_mode"

    def predictor_modes(self) -> int:
        """Generators of the predictor: ``K``, or 1 under ablation E."""
        return self.modes if self.multi_modal() else 1

    def head_dim(self) -> int:
        """Width of one attention head, ``d / heads``."""
        return self.hidden // max(self.heads, 1)

    def ablation_letter(self) -> str:
        """The paper's letter ``'A'..'F'``."""
        return ABLATION_LETTERS[self.ablation]

    # ------------------------------------------------------------- validation
    def validate(self) -> "NestConfig":
        """Checks every field's range as ``NestConfig::validate`` does; returns ``self``.

        Raises:
            ConfigError: naming the first offending field (the Rust order of checks).
        """
        for name, choices in _ENUMS.items():
            value = getattr(self, name)
            if value not in choices:
                raise ConfigError(name, f"unknown variant {value!r}, expected one of {choices}")
        for name in _INT_FIELDS:
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise ConfigError(name, f"must be a non-negative integer, got {value!r}")
        for name in _INT_FIELDS:
            if name != "lane_points" and getattr(self, name) == 0:
                raise ConfigError(name, "must be at least 1")
        if self.max_agents is not None and self.max_agents == 0:
            raise ConfigError("max_agents", "must be at least 1 (the target)")
        if self.lane_points == 0:
            raise ConfigError("lane_points", "must be at least 1")
        if self.hidden % 2 != 0:
            raise ConfigError("hidden", f"must be even, got {self.hidden}")
        if self.hidden % self.heads != 0:
            raise ConfigError("heads", f"must divide hidden = {self.hidden}, got {self.heads}")
        if not (math.isfinite(self.tau) and self.tau > 0.0):
            raise ConfigError("tau", f"must be finite and > 0, got {self.tau}")
        if not (math.isfinite(self.min_scale) and self.min_scale > 0.0):
            raise ConfigError("min_scale", f"must be finite and > 0, got {self.min_scale}")
        if not (0.0 <= self.fixed_alpha <= 1.0):
            raise ConfigError("fixed_alpha", f"must lie in [0, 1], got {self.fixed_alpha}")
        tc, ste, eps = self.clustering_temperature, self.ste_temperature, self.wta_epsilon
        bm, w, rho = self.beta_max, self.size_prior_weight, self.size_prior_density
        ranges = (
            ("clustering_temperature", tc, math.isfinite(tc) and tc > 0.0, "finite and > 0"),
            ("ste_temperature", ste, math.isfinite(ste) and ste > 0.0, "finite and > 0"),
            ("beta_max", bm, 0.0 < bm <= 1.0, "in (0, 1]"),
            ("wta_epsilon", eps, 0.0 <= eps < 1.0, "in [0, 1)"),
            ("size_prior_weight", w, math.isfinite(w) and w >= 0.0, "finite and >= 0"),
            ("size_prior_density", rho, 0.0 <= rho <= 1.0, "in [0, 1]"),
            ("alpha_slope_floor", self.alpha_slope_floor, 0.0 <= self.alpha_slope_floor <= 0.25,
             "in [0, 0.25]"),
        )
        for name, value, ok, text in ranges:
            if not ok:
                raise ConfigError(name, f"must be {text}, got {value}")
        if not (self.beta_min >= 0.0 and self.beta_min < self.beta_max):
            raise ConfigError(
                "beta_min", f"must be in [0, beta_max = {self.beta_max}), got {self.beta_min}"
            )
        if self.size_prior_members is not None:
            m = self.size_prior_members
            if not (math.isfinite(m) and m > 0.0):
                raise ConfigError("size_prior_members", f"must be finite and > 0, got {m}")
        if not (0.0 <= self.fixed_beta <= 1.0):
            raise ConfigError("fixed_beta", f"must lie in [0, 1], got {self.fixed_beta}")
        if self.anchor_sigma is not None:
            a = self.anchor_sigma
            if not (math.isfinite(a) and a > 0.0):
                raise ConfigError("anchor_sigma", f"must be finite and > 0, got {a}")
        if self.wta_capacity is not None:
            c = self.wta_capacity
            if not (math.isfinite(c) and c >= 1.0):
                raise ConfigError("wta_capacity", f"must be finite and >= 1, got {c}")
        if self.counterfactual_weight is not None:
            w = self.counterfactual_weight
            if not (math.isfinite(w) and w > 0.0):
                raise ConfigError("counterfactual_weight", f"must be finite and > 0, got {w}")
        if self.overlap_prior_weight is not None:
            w = self.overlap_prior_weight
            if not (math.isfinite(w) and w > 0.0):
                raise ConfigError("overlap_prior_weight", f"must be finite and > 0, got {w}")
        if self.counterfactual_margin is not None:
            m = self.counterfactual_margin
            if not (math.isfinite(m) and m >= 0.0):
                raise ConfigError("counterfactual_margin", f"must be finite and >= 0, got {m}")
        if self.input_scale is not None:
            if len(self.input_scale) != 8:
                raise ConfigError("input_scale", f"must hold 8 divisors, got {len(self.input_scale)}")
            for v in self.input_scale:
                if not (math.isfinite(v) and v > 0.0):
                    raise ConfigError("input_scale", f"every divisor must be finite and > 0, got {v}")
        return self

    # ------------------------------------------------------------------- JSON
    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "NestConfig":
        """A configuration from a parsed JSON object (missing fields default), validated.

        Raises:
            ConfigError: ``field = "json"`` for an unknown field or a value of the wrong type,
                or the field :meth:`validate` rejects.
        """
        if not isinstance(data, dict):
            raise ConfigError("json", f"expected an object, got {type(data).__name__}")
        known = {f.name: f for f in fields(cls)}
        unknown = sorted(set(data) - set(known))
        if unknown:
            raise ConfigError("json", f"unknown field `{unknown[0]}`")
        kwargs: dict[str, Any] = {}
        for name, value in data.items():
            kwargs[name] = _coerce(name, value, cls.__dataclass_fields__[name].default)
        return cls(**kwargs).validate()

    @classmethod
    def from_json(cls, text: str) -> "NestConfig":
        """Parses and validates JSON text (``NestConfig::from_json``)."""
        try:
            data = json.loads(text)
        except json.JSONDecodeError as e:
            raise ConfigError("json", str(e)) from e
        return cls.from_dict(data)

    def to_dict(self) -> dict[str, Any]:
        """Every field in declaration order (the Rust serialisation order); an unset
        ``input_scale``, ``anchor_sigma``, ``wta_capacity``, ``counterfactual_weight`` or
        ``counterfactual_margin``, ``overlap_prior_weight`` and a false ``co_member_gradient``
        are left out, as Rust's
        ``skip_serializing_if``."""
        return {
            f.name: getattr(self, f.name)
            for f in fields(self)
            if not (f.name in _OPTIONAL_OMITTED and getattr(self, f.name) is None)
            and not (f.name == "co_member_gradient" and not self.co_member_gradient)
        }

    def to_json(self, pretty: bool = False) -> str:
        """JSON text: compact as ``serde_json::to_string`` (the checkpoint metadata) or pretty."""
        data = self.to_dict()
        for name in ("tau", "min_scale", "fixed_alpha", "fixed_beta", "clustering_temperature",
                     "ste_temperature", "beta_max", "beta_min", "wta_epsilon",
                     "size_prior_weight", "size_prior_density", "alpha_slope_floor"):
            data[name] = float(data[name])
        if data["size_prior_members"] is not None:
            data["size_prior_members"] = float(data["size_prior_members"])
        if "input_scale" in data:
            data["input_scale"] = [float(v) for v in data["input_scale"]]
        for name in _OPTIONAL_OMITTED[1:]:
            if name in data:
                data[name] = float(data[name])
        if pretty:
            return json.dumps(data, indent=2)
        return json.dumps(data, separators=(",", ":"))

    def replace(self, **changes: Any) -> "NestConfig":
        """A validated copy with ``changes`` applied."""
        return dataclasses.replace(self, **changes).validate()


#: Optional fields that Rust leaves out of the JSON when unset (``skip_serializing_if``).
_OPTIONAL_OMITTED = ("input_scale", "anchor_sigma", "wta_capacity", "counterfactual_weight",
                     "counterfactual_margin", "overlap_prior_weight")


def _coerce(name: str, value: Any, default: Any) -> Any:
    """Checks a JSON value's type against the field's and converts ints to floats."""
    if name in _INT_FIELDS:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError("json", f"{name}: expected an unsigned integer, got {value!r}")
        return value
    if name == "max_agents":
        if value is None:
            return None
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError("json", f"{name}: expected an integer or null, got {value!r}")
        return value
    if name in ("cv_prior", "co_member_gradient"):
        if not isinstance(value, bool):
            raise ConfigError("json", f"{name}: expected a boolean, got {value!r}")
        return value
    if name in _ENUMS:
        if not isinstance(value, str) or value not in _ENUMS[name]:
            raise ConfigError("json", f"{name}: unknown variant {value!r}")
        return value
    if name in ("size_prior_members",) + _OPTIONAL_OMITTED[1:] and value is None:
        return None
    if name == "input_scale":
        if value is None:
            return None
        if not isinstance(value, list) or len(value) != 8 or any(
            isinstance(v, bool) or not isinstance(v, (int, float)) for v in value
        ):
            raise ConfigError("json", f"{name}: expected 8 numbers, got {value!r}")
        return tuple(float(v) for v in value)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError("json", f"{name}: expected a number, got {value!r}")
    return float(value)

