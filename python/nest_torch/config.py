"""The model configuration :class:`NestConfig`, the twin of ``nest_model::config``.

Every field, its serde default and the validation of ``NestConfig::validate`` are those of
``crates/nest-model/src/config.rs``. The JSON form is the one stored in the ``config``
metadata of every checkpoint of format 2: snake_case enum values, every field present, unknown
fields rejected (``#[serde(deny_unknown_fields)]``), missing fields taking their default
(``#[serde(default)]``). The variant-specific parameters sit inside their variant
(``{"clustering": {"anchored": {"sigma": 10.0}}}``, ``{"size_prior": {"weight": 1.0,
"target": {"members": 3.0}}}``). :meth:`NestConfig.from_v1_dict` reads format 1 (the flat
schema of every checkpoint written before issue 29, the shipped ones included) and folds it,
as ``NestConfig::from_v1_json``.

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
    "ANCHOR_SIGMA",
    "Clustering",
    "ConfigError",
    "NestConfig",
    "SizePrior",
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

#: ``σ`` (metres) of the anchored ``C`` in every shipped checkpoint but zara1's
#: (``nest_model::config::ANCHOR_SIGMA``).
ANCHOR_SIGMA: float = 10.0

_ENUMS: dict[str, tuple[str, ...]] = {
    "ablation": ABLATIONS,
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


@dataclass(frozen=True)
class Clustering:
    """How ``C`` is computed, with its variant's parameters (``nest_model::Clustering``).

    ``kind`` is ``"anchored"`` (``sigma`` set, metres) or ``"prototypes"`` (``score`` one of
    ``"sigmoid_dot"``, ``"cosine"``, ``"centred_cosine"``; ``temperature`` set for the two
    cosine scores). The other attributes are ``None``.
    """

    kind: str = "anchored"
    sigma: Optional[float] = ANCHOR_SIGMA
    score: Optional[str] = None
    temperature: Optional[float] = None

    def validate(self) -> "Clustering":
        if self.kind == "anchored":
            if self.score is not None or self.temperature is not None:
                raise ConfigError("json", "clustering: the anchored variant has only sigma")
            sig = self.sigma
            if sig is None or not (math.isfinite(sig) and sig > 0.0):
                raise ConfigError(
                    "clustering", f"the anchored kernel's sigma must be finite and > 0, got {sig}"
                )
        elif self.kind == "prototypes":
            if self.sigma is not None:
                raise ConfigError("json", "clustering: the prototypes variant has no sigma")
            if self.score == "sigmoid_dot":
                if self.temperature is not None:
                    raise ConfigError("json", "clustering: sigmoid_dot has no temperature")
            elif self.score in ("cosine", "centred_cosine"):
                t = self.temperature
                if t is None or not (math.isfinite(t) and t > 0.0):
                    raise ConfigError(
                        "clustering",
                        f"the cosine score's temperature must be finite and > 0, got {t}",
                    )
            else:
                raise ConfigError("json", f"clustering: unknown score {self.score!r}")
        else:
            raise ConfigError("json", f"clustering: unknown variant {self.kind!r}")
        return self

    def to_json_value(self) -> Any:
        if self.kind == "anchored":
            return {"anchored": {"sigma": float(self.sigma)}}
        if self.score == "sigmoid_dot":
            return {"prototypes": {"score": "sigmoid_dot"}}
        return {"prototypes": {"score": {self.score: {"temperature": float(self.temperature)}}}}

    @classmethod
    def from_json_value(cls, value: Any) -> "Clustering":
        def fields_of(obj: Any, keys: tuple[str, ...], what: str) -> dict[str, Any]:
            if not isinstance(obj, dict) or set(obj) - set(keys) or set(keys) - set(obj):
                raise ConfigError("json", f"clustering: {what} must hold exactly {keys}, got {obj!r}")
            return obj

        if not isinstance(value, dict) or len(value) != 1:
            raise ConfigError("json", f"clustering: expected one variant, got {value!r}")
        (kind, body), = value.items()
        if kind == "anchored":
            sigma = fields_of(body, ("sigma",), "anchored")["sigma"]
            return cls("anchored", sigma=_number("clustering", sigma))
        if kind == "prototypes":
            score = fields_of(body, ("score",), "prototypes")["score"]
            if score == "sigmoid_dot":
                return cls("prototypes", sigma=None, score="sigmoid_dot")
            if isinstance(score, dict) and len(score) == 1:
                (name, inner), = score.items()
                if name in ("cosine", "centred_cosine"):
                    t = fields_of(inner, ("temperature",), name)["temperature"]
                    return cls("prototypes", sigma=None, score=name,
                               temperature=_number("clustering", t))
            raise ConfigError("json", f"clustering: unknown score {score!r}")
        raise ConfigError("json", f"clustering: unknown variant {kind!r}")


@dataclass(frozen=True)
class SizePrior:
    """The hyperedge-size prior of training (``nest_model::SizePrior``): ``weight`` and the
    target, ``members`` agents per hyperedge or a ``fraction`` of each sample's agents (the
    other ``None``)."""

    weight: float = 1.0
    members: Optional[float] = 3.0
    fraction: Optional[float] = None

    def validate(self) -> "SizePrior":
        if not (math.isfinite(self.weight) and self.weight > 0.0):
            raise ConfigError("size_prior", f"the weight must be finite and > 0, got {self.weight}")
        if (self.members is None) == (self.fraction is None):
            raise ConfigError("json", "size_prior: exactly one of members and fraction")
        if self.fraction is not None and not (0.0 <= self.fraction <= 1.0):
            raise ConfigError(
                "size_prior", f"the target fraction must be in [0, 1], got {self.fraction}"
            )
        if self.members is not None and not (math.isfinite(self.members) and self.members > 0.0):
            raise ConfigError(
                "size_prior", f"the target members must be finite and > 0, got {self.members}"
            )
        return self

    def to_json_value(self) -> Any:
        target = ({"members": float(self.members)} if self.members is not None
                  else {"fraction": float(self.fraction)})
        return {"weight": float(self.weight), "target": target}

    @classmethod
    def from_json_value(cls, value: Any) -> Optional["SizePrior"]:
        if value is None:
            return None
        if not isinstance(value, dict) or set(value) != {"weight", "target"}:
            raise ConfigError("json", f"size_prior: expected weight and target, got {value!r}")
        target = value["target"]
        if not isinstance(target, dict) or len(target) != 1:
            raise ConfigError("json", f"size_prior: unknown target {target!r}")
        (name, v), = target.items()
        weight = _number("size_prior", value["weight"])
        if name == "members":
            return cls(weight, members=_number("size_prior", v), fraction=None)
        if name == "fraction":
            return cls(weight, members=None, fraction=_number("size_prior", v))
        raise ConfigError("json", f"size_prior: unknown target {target!r}")


def _number(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError("json", f"{name}: expected a number, got {value!r}")
    return float(value)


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
    clustering: Clustering = Clustering()
    ste_temperature: float = 0.1
    beta_max: float = 0.05
    beta_min: float = 0.01
    readout: str = "target"
    vertex_update: str = "residual"
    alpha_context: str = "ranked"
    decoder: str = "kinematic"
    wta_epsilon: float = 0.1
    size_prior: Optional[SizePrior] = SizePrior()
    ablation: str = "full"
    alpha_slope_floor: float = 0.0
    #: ``ModeTarget``: ``"winner"`` or ``{"distance": {"temperature": T}}`` (training only).
    mode_target: Any = "winner"
    #: ``w_c``, the weight of generator 0's NLL on every sample (training only).
    central_mode_weight: float = 0.0
    #: ``β``, the share of the mode probabilities' target on generator 0 (training only).
    central_mode_mass: float = 0.0
    #: ``nest_data::Kinematics``: ``"recorded"`` or ``{"smoothed": {"window_s": W}}`` (the
    #: data pipeline's; the twin reads batches, so it only records it).
    kinematics: Any = "recorded"

    # ----------------------------------------------------------------- presets
    # The defaults above are the settings every shipped checkpoint shares (``NestConfig::default``).

    @classmethod
    def eth_ucy(cls) -> "NestConfig":
        """ETH/UCY: ``K = 20``, 8 → 12 steps, 16 agents (``NestConfig::eth_ucy``,
        ``weights/eth_ucy-groups.json``)."""
        return cls(modes=20, max_agents=16, t_h=8, t_f=12)

    @classmethod
    def nuscenes(cls) -> "NestConfig":
        """nuScenes: ``K = 10``, 5 → 12 steps, the defaults (``NestConfig::nuscenes``)."""
        return cls()

    @classmethod
    def highway(cls) -> "NestConfig":
        """highD / MoCAD: ``K = 6``, 16 → 25 steps, 16 agents, ``ε`` 0.05, the slope floor ``κ``
        0.05 on ``α`` and the relative readout (``NestConfig::highway``,
        ``weights/highway-groups.json``)."""
        return cls(modes=6, max_agents=16, t_h=16, t_f=25, wta_epsilon=0.05,
                   alpha_slope_floor=0.05, readout="target_relative")

    @classmethod
    def argoverse1(cls) -> "NestConfig":
        """Argoverse 1.1, map-free: the highway settings with 20 → 30 steps and the central
        mode (weight 1) with the distance target (``T`` = 1 m) (``NestConfig::argoverse1``,
        ``weights/argoverse1.json``)."""
        return cls(modes=6, max_agents=16, t_h=20, t_f=30, wta_epsilon=0.05,
                   alpha_slope_floor=0.05, readout="target_relative",
                   mode_target={"distance": {"temperature": 1.0}}, central_mode_weight=1.0)

    @classmethod
    def argoverse2(cls) -> "NestConfig":
        """Argoverse 2: ``K = 6``, 50 → 60 steps, 32 agents, ``ε`` 0.05
        (``NestConfig::argoverse2``)."""
        return cls(modes=6, max_agents=32, t_h=50, t_f=60, wta_epsilon=0.05)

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
        ste, eps, bm = self.ste_temperature, self.wta_epsilon, self.beta_max
        ranges = (
            ("ste_temperature", ste, math.isfinite(ste) and ste > 0.0, "finite and > 0"),
            ("beta_max", bm, 0.0 < bm <= 1.0, "in (0, 1]"),
            ("wta_epsilon", eps, 0.0 <= eps < 1.0, "in [0, 1)"),
            ("alpha_slope_floor", self.alpha_slope_floor, 0.0 <= self.alpha_slope_floor <= 0.25,
             "in [0, 0.25]"),
        )
        for name, value, ok, text in ranges:
            if not ok:
                raise ConfigError(name, f"must be {text}, got {value}")
        _tagged("mode_target", self.mode_target, "winner", "distance", "temperature")
        _tagged("kinematics", self.kinematics, ("recorded", "differenced"), "smoothed", "window_s")
        wc = self.central_mode_weight
        if not (math.isfinite(wc) and wc >= 0.0):
            raise ConfigError("central_mode_weight", f"must be finite and >= 0, got {wc}")
        beta = self.central_mode_mass
        if not 0.0 <= beta <= 1.0:
            raise ConfigError("central_mode_mass", f"must lie in [0, 1], got {beta}")
        self.clustering.validate()
        if self.size_prior is not None:
            self.size_prior.validate()
        if not (self.beta_min >= 0.0 and self.beta_min < self.beta_max):
            raise ConfigError(
                "beta_min", f"must be in [0, beta_max = {self.beta_max}), got {self.beta_min}"
            )
        if not (0.0 <= self.fixed_beta <= 1.0):
            raise ConfigError("fixed_beta", f"must lie in [0, 1], got {self.fixed_beta}")
        return self

    # ------------------------------------------------------------------- JSON
    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "NestConfig":
        """A configuration from a parsed JSON object of format 2 (missing fields default),
        validated.

        Raises:
            ConfigError: ``field = "json"`` for an unknown field or a value of the wrong type,
                or the field :meth:`validate` rejects.
        """
        if not isinstance(data, dict):
            raise ConfigError("json", f"expected an object, got {type(data).__name__}")
        known = {f.name: f for f in fields(cls)}
        unknown = sorted(set(data) - set(known))
        if unknown:
            hint = (" (a configuration of checkpoint format 1: read it with from_v1_dict)"
                    if set(unknown) & set(_V1_ONLY) else "")
            raise ConfigError("json", f"unknown field `{unknown[0]}`{hint}")
        kwargs: dict[str, Any] = {}
        for name, value in data.items():
            if name == "clustering":
                kwargs[name] = Clustering.from_json_value(value)
            elif name == "size_prior":
                kwargs[name] = SizePrior.from_json_value(value)
            elif name in ("mode_target", "kinematics"):
                kwargs[name] = value
            else:
                kwargs[name] = _coerce(name, value)
        return cls(**kwargs).validate()

    @classmethod
    def from_json(cls, text: str) -> "NestConfig":
        """Parses and validates JSON text of format 2 (``NestConfig::from_json``)."""
        return cls.from_dict(_parse(text))

    @classmethod
    def from_v1_dict(cls, data: dict[str, Any]) -> "NestConfig":
        """A format-1 configuration (checkpoints before issue 29), folded into this schema as
        ``NestConfig::from_v1_json`` folds it: missing fields take format 1's defaults (the
        model before issue 12), each ``C`` variant keeps only its own parameters, the size prior
        its one target, and the options removed in issue 29 are refused when set.

        Raises:
            ConfigError: as ``NestConfig::from_v1_json``.
        """
        if not isinstance(data, dict):
            raise ConfigError("json", f"expected an object, got {type(data).__name__}")
        v1 = dict(_V1_DEFAULTS)
        unknown = sorted(set(data) - set(v1) - set(_REMOVED))
        if unknown:
            raise ConfigError("json", f"not a format-1 configuration: unknown field `{unknown[0]}`")
        for name in _REMOVED:
            value = data.get(name)
            if value is not None and value is not False:
                raise ConfigError(
                    name,
                    "an experiment option removed in issue 29 (in no shipped checkpoint; it last "
                    "existed at commit 4cad1b4, see docs/design)",
                )
        v1.update({k: v for k, v in data.items() if k not in _REMOVED})
        tc = _number("clustering_temperature", v1["clustering_temperature"])
        if not (math.isfinite(tc) and tc > 0.0):
            raise ConfigError(
                "clustering",
                f"format 1's clustering_temperature must be finite and > 0, got {tc}",
            )
        if v1["clustering"] == "anchored":
            sigma = v1["anchor_sigma"]
            clustering = Clustering(
                "anchored", sigma=ANCHOR_SIGMA if sigma is None else _number("anchor_sigma", sigma)
            )
        elif v1["clustering"] == "prototypes":
            score = v1["clustering_score"]
            if score not in ("sigmoid_dot", "cosine", "centred_cosine"):
                raise ConfigError("json", f"clustering_score: unknown variant {score!r}")
            clustering = Clustering("prototypes", sigma=None, score=score,
                                    temperature=None if score == "sigmoid_dot" else tc)
        else:
            raise ConfigError("json", f"clustering: unknown variant {v1['clustering']!r}")
        w = _number("size_prior_weight", v1["size_prior_weight"])
        rho = _number("size_prior_density", v1["size_prior_density"])
        if not (math.isfinite(w) and w >= 0.0 and 0.0 <= rho <= 1.0):
            raise ConfigError(
                "size_prior",
                "format 1's size_prior_weight must be finite and >= 0 and size_prior_density in "
                f"[0, 1], got {w} and {rho}",
            )
        members = v1["size_prior_members"]
        size_prior = None
        if w > 0.0:
            size_prior = (SizePrior(w, members=_number("size_prior_members", members), fraction=None)
                          if members is not None else SizePrior(w, members=None, fraction=rho))
        kwargs = {k: _coerce(k, v) for k, v in v1.items() if k not in _V1_ONLY + ("clustering",)}
        return cls(clustering=clustering, size_prior=size_prior, **kwargs).validate()

    @classmethod
    def from_v1_json(cls, text: str) -> "NestConfig":
        """Parses and folds format-1 JSON text (``NestConfig::from_v1_json``)."""
        return cls.from_v1_dict(_parse(text))

    def to_dict(self) -> dict[str, Any]:
        """Every field in declaration order (the Rust serialisation order), in the JSON form."""
        out: dict[str, Any] = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "clustering":
                value = value.to_json_value()
            elif f.name == "size_prior":
                value = None if value is None else value.to_json_value()
            elif f.name in _FLOAT_FIELDS:
                value = float(value)
            out[f.name] = value
        return out

    def to_json(self, pretty: bool = False) -> str:
        """JSON text: compact as ``serde_json::to_string`` (the checkpoint metadata) or pretty."""
        data = self.to_dict()
        if pretty:
            return json.dumps(data, indent=2)
        return json.dumps(data, separators=(",", ":"))

    def replace(self, **changes: Any) -> "NestConfig":
        """A validated copy with ``changes`` applied."""
        return dataclasses.replace(self, **changes).validate()


_FLOAT_FIELDS = ("tau", "min_scale", "fixed_alpha", "fixed_beta", "ste_temperature", "beta_max",
                 "beta_min", "wta_epsilon", "alpha_slope_floor", "central_mode_weight",
                 "central_mode_mass")


def _tagged(field: str, value: Any, unit: Any, variant: str, key: str) -> None:
    """Checks a serde enum of unit variants and one variant with one positive number:
    ``"unit"`` (or any of a tuple of units) or ``{"variant": {"key": x}}`` with ``x`` finite
    and > 0."""
    if value == unit or (isinstance(unit, tuple) and value in unit):
        return
    ok = (isinstance(value, dict) and list(value) == [variant] and isinstance(value[variant], dict)
          and list(value[variant]) == [key])
    if not ok:
        raise ConfigError("json", f"{field}: expected {unit!r} or {{{variant!r}: {{{key!r}: x}}}}, "
                                  f"got {value!r}")
    x = value[variant][key]
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not (math.isfinite(x) and x > 0):
        raise ConfigError(field, f"the {variant} {key} must be finite and > 0, got {x!r}")

#: Keys that only format 1 has.
_V1_ONLY = ("clustering_score", "clustering_temperature", "anchor_sigma", "size_prior_weight",
            "size_prior_density", "size_prior_members")

#: The experiment options of format 1 removed in issue 29 (last at commit 4cad1b4).
_REMOVED = ("input_scale", "wta_capacity", "counterfactual_weight", "counterfactual_margin",
            "co_member_gradient", "overlap_prior_weight")

#: Format 1's fields and defaults (the model before issue 12).
_V1_DEFAULTS: dict[str, Any] = dict(
    hidden=64, heads=4, encoder_layers=2, ffn_hidden=128, lane_layers=3, hyperedges=8, modes=10,
    pooling_iterations=2, tau=0.5, t_h=5, t_f=12, lane_points=20, min_scale=0.01,
    fixed_alpha=0.5, fixed_beta=0.1, max_agents=None, cv_prior=True, clustering="prototypes",
    clustering_score="sigmoid_dot", clustering_temperature=0.25, ste_temperature=0.1,
    beta_max=1.0, beta_min=0.0, readout="mean", vertex_update="mlp", alpha_context="row",
    decoder="offsets", wta_epsilon=0.0, size_prior_weight=0.0, size_prior_density=0.3,
    size_prior_members=None, ablation="full", alpha_slope_floor=0.0, anchor_sigma=None,
)


def _parse(text: str) -> Any:
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise ConfigError("json", str(e)) from e


def _coerce(name: str, value: Any) -> Any:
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
    if name == "cv_prior":
        if not isinstance(value, bool):
            raise ConfigError("json", f"{name}: expected a boolean, got {value!r}")
        return value
    if name in _ENUMS:
        if not isinstance(value, str) or value not in _ENUMS[name]:
            raise ConfigError("json", f"{name}: unknown variant {value!r}")
        return value
    return _number(name, value)
