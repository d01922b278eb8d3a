//! The model configuration [`NestConfig`] and the ablation variants of the paper.
//!
//! Paper: *Methodology* (symbols `d`, `s`, `K`, `H`, `τ`, `t_h`, `t_f`) and *Ablation Studies*
//! (the table "Ablation setting of nuScenes", methods A–F). The paper gives no hidden sizes,
//! no `s`, `K`, `H` or `τ`: every default below is a design decision, documented per field.
//!
//! # Shapes
//! The configuration fixes the sizes every module is built with: agent histories
//! `[B, N, t_h, 8]`, lanes `[B, L, lane_points, 4]`, features `[.., d]` with `d = hidden`, and
//! predictions `[B, K, t_f, 2]`.
//!
//! The configuration travels as JSON (every field has a default, `#[serde(default)]`; unknown
//! fields are an error), and is stored in the metadata of every checkpoint (see
//! [`crate::checkpoint`]). It holds only the options that a shipped checkpoint, a preset or a
//! tested user choice needs, and a parameter that only one variant reads lives inside that
//! variant ([`Clustering`], [`SizePrior`]); `config/v1.rs` reads the flat schema of checkpoint
//! format 1 ([`NestConfig::from_v1_json`]).

use serde::{Deserialize, Serialize};

use crate::error::{ModelError, Result};

mod v1;

/// Keys that only the format-1 schema has ([`NestConfig::from_v1_json`]): a text holding one
/// of them is a format-1 configuration.
const V1_ONLY: [&str; 6] = [
    "clustering_score",
    "clustering_temperature",
    "anchor_sigma",
    "size_prior_weight",
    "size_prior_density",
    "size_prior_members",
];

/// Whether `text` is a JSON object with a key that only format 1 has.
fn looks_like_v1(text: &str) -> bool {
    serde_json::from_str::<serde_json::Map<String, serde_json::Value>>(text)
        .map(|map| V1_ONLY.iter().any(|k| map.contains_key(*k)))
        .unwrap_or(false)
}

/// One ablation method of the paper's table "Ablation setting of nuScenes".
///
/// | method | neuromodulator | small-world | hypergraph | context fusion | multi-modal |
/// |---|---|---|---|---|---|
/// | A [`Ablation::NoNeuromodulator`] | ✗ | ✓ | ✓ | ✓ | ✓ |
/// | B [`Ablation::NoSmallWorld`] | ✗ | ✗ | ✓ | ✓ | ✓ |
/// | C [`Ablation::PairwiseGraph`] | ✗ | ✗ | ✗ | ✓ | ✓ |
/// | D [`Ablation::NoContextFusion`] | ✓ | ✓ | ✓ | ✗ | ✓ |
/// | E [`Ablation::SingleMode`] | ✓ | ✓ | ✓ | ✓ | ✗ |
/// | F [`Ablation::Full`] | ✓ | ✓ | ✓ | ✓ | ✓ |
///
/// Later modules read the switches through the `uses_*` methods, never by matching letters.
/// Without the neuromodulator, `α` and `β` are the constants [`NestConfig::fixed_alpha`] and
/// [`NestConfig::fixed_beta`]; without the small-world network, `E = C` (no random
/// re-wiring, i.e. `β = 0`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Ablation {
    /// A: fixed `α` and `β` instead of the neuromodulators `Π_α`, `Π_β`.
    NoNeuromodulator,
    /// B: no neuromodulator and no small-world re-wiring: hyperedges are `C ≥ α` only.
    NoSmallWorld,
    /// C: pairwise graph attention among agents instead of hypergraph learning.
    PairwiseGraph,
    /// D: no lane encoder and no context fusion: `F_c = F_i`.
    NoContextFusion,
    /// E: a single-mode decoder (`K = 1` generator).
    SingleMode,
    /// F: the complete NEST model.
    #[default]
    Full,
}

impl Ablation {
    /// All methods in the paper's order A..F.
    pub const ALL: [Ablation; 6] = [
        Ablation::NoNeuromodulator,
        Ablation::NoSmallWorld,
        Ablation::PairwiseGraph,
        Ablation::NoContextFusion,
        Ablation::SingleMode,
        Ablation::Full,
    ];

    /// The paper's letter, `'A'..='F'`.
    pub fn letter(self) -> char {
        match self {
            Ablation::NoNeuromodulator => 'A',
            Ablation::NoSmallWorld => 'B',
            Ablation::PairwiseGraph => 'C',
            Ablation::NoContextFusion => 'D',
            Ablation::SingleMode => 'E',
            Ablation::Full => 'F',
        }
    }

    /// The method for a letter (either case), `None` for anything else.
    pub fn from_letter(letter: char) -> Option<Ablation> {
        Ablation::ALL
            .into_iter()
            .find(|a| a.letter() == letter.to_ascii_uppercase())
    }

    /// Whether `α = Π_α(C)` and `β = Π_β(F_a)` are learned (false: fixed values).
    pub fn uses_neuromodulator(self) -> bool {
        matches!(
            self,
            Ablation::NoContextFusion | Ablation::SingleMode | Ablation::Full
        )
    }

    /// Whether uncertain vertex–hyperedge pairs are re-wired with probability `β` (`Ω`).
    pub fn uses_small_world(self) -> bool {
        !matches!(self, Ablation::NoSmallWorld | Ablation::PairwiseGraph)
    }

    /// Whether interactions are pooled on a hypergraph (false: pairwise graph attention).
    pub fn uses_hypergraph(self) -> bool {
        self != Ablation::PairwiseGraph
    }

    /// Whether lanes are encoded and fused into `F_c` (false: `F_c = F_i`).
    pub fn uses_context_fusion(self) -> bool {
        self != Ablation::NoContextFusion
    }

    /// Whether the predictor has `K` generators (false: one).
    pub fn multi_modal(self) -> bool {
        self != Ablation::SingleMode
    }
}

/// The kind of the clustering-coefficient matrix `C`, without its parameters (the
/// `--clustering` choice of `xtask train`; [`Clustering::mode`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ClusteringMode {
    /// Scene-adaptive learned prototypes ([`Clustering::Prototypes`]).
    Prototypes,
    /// GroupNet-like groups anchored at the agents ([`Clustering::Anchored`]).
    Anchored,
}

/// `σ` (metres) of the anchored `C`'s spatial kernel in every shipped checkpoint but zara1's.
pub const ANCHOR_SIGMA: f64 = 10.0;

/// `T_c` of the prototype scores that normalise their similarity: the value of the shipped
/// settings files, which apply when a run switches back to the prototypes (`xtask train
/// --clustering prototypes`).
pub const CLUSTERING_TEMPERATURE: f64 = 0.07;

/// How the clustering-coefficient matrix `C` is computed (see [`crate::forming`]), with the
/// parameters that only that variant reads.
///
/// JSON: `{"anchored": {"sigma": 10.0}}` or `{"prototypes": {"score": ..}}`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Clustering {
    /// Scene-adaptive learned prototypes: `C_ij` a score of `⟨W_q F_a,i, W_k P_j⟩`.
    Prototypes {
        /// How the prototype scores become `C ∈ [0, 1]`.
        score: ClusteringScore,
    },
    /// GroupNet-like: hyperedge `j` anchored at agent `j`, its group the anchor's top-k agents
    /// by feature-cosine × spatial-kernel affinity; `C_ij` = mean affinity to the group.
    Anchored {
        /// `σ` (metres) of the spatial kernel `exp(−‖x_i − x_m‖² / (2σ²))`: the distance at
        /// which two agents stop counting as close ([`ANCHOR_SIGMA`] in the shipped settings
        /// but zara1's 5 m). Finite and > 0.
        sigma: f64,
    },
}

impl Clustering {
    /// The kind of this variant.
    pub fn mode(&self) -> ClusteringMode {
        match self {
            Clustering::Prototypes { .. } => ClusteringMode::Prototypes,
            Clustering::Anchored { .. } => ClusteringMode::Anchored,
        }
    }

    /// The shipped settings' variant of `mode`: anchored with `σ` = [`ANCHOR_SIGMA`], or the
    /// prototypes scored by [`ClusteringScore::CentredCosine`] at [`CLUSTERING_TEMPERATURE`].
    pub fn of_mode(mode: ClusteringMode) -> Self {
        match mode {
            ClusteringMode::Anchored => Clustering::Anchored {
                sigma: ANCHOR_SIGMA,
            },
            ClusteringMode::Prototypes => Clustering::Prototypes {
                score: ClusteringScore::CentredCosine {
                    temperature: CLUSTERING_TEMPERATURE,
                },
            },
        }
    }
}

/// How the scores of the prototype variant of `C` are turned into `C ∈ [0, 1]` (see
/// [`crate::forming`]).
///
/// JSON: `"sigmoid_dot"`, `{"cosine": {"temperature": 0.25}}` or
/// `{"centred_cosine": {"temperature": 0.07}}`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum ClusteringScore {
    /// `C_ij = sigmoid(⟨W_q F_a,i, W_k P_j⟩ / √d)`: unbounded logits, saturates at 1 once the
    /// features grow (the checkpoints before issue 12 had `C` = 1.000 almost everywhere).
    SigmoidDot,
    /// `C_ij = sigmoid(cos(W_q F_a,i, W_k P_j) / T_c)`: a normalised similarity with a
    /// temperature, which the growth of the features' norms cannot saturate
    /// (`C ∈ [σ(−1/T_c), σ(1/T_c)]`).
    Cosine {
        /// `T_c`, finite and > 0.
        temperature: f64,
    },
    /// `C_ij = sigmoid(cos(W_q F_a,i − q̄, W_k P_j) / T_c)`, `q̄` the mean query over the
    /// sample's valid agents: the similarity of what sets an agent apart from its scene. A plain
    /// cosine collapses to one value for every agent once `F_a` shares a large common
    /// direction (measured: `C` 5-95 % range 0.01 after 1,750 steps, docs/design); centred
    /// queries sum to zero over the agents, so every hyperedge's `C` column spreads across the
    /// scene. A sample with one agent gets `C = σ(0) = 0.5`.
    CentredCosine {
        /// `T_c`, finite and > 0.
        temperature: f64,
    },
}

/// The hyperedge-size prior of training ([`crate::loss::membership_prior`]): weight and target.
///
/// JSON: `{"weight": 1.0, "target": {"members": 3.0}}`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SizePrior {
    /// Weight of the prior in the loss; finite and > 0.
    pub weight: f64,
    /// The size each hyperedge is pulled towards.
    pub target: SizeTarget,
}

/// The size target of the hyperedge-size prior.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum SizeTarget {
    /// `ρ`: a fixed fraction of every sample's agents, in `[0, 1]`.
    Fraction(f64),
    /// `m`: about `m` agents per hyperedge, the fraction `ρ_b = min(m / n_b, 1)` of each
    /// sample's `n_b` agents; finite and > 0 (the shipped settings: 3).
    Members(f64),
}

/// What the mode probabilities `P` are trained towards ([`crate::loss`], step 3): the
/// cross-entropy's target distribution over the `K` modes.
///
/// JSON: `"winner"` or `{"distance": {"temperature": 0.5}}`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum ModeTarget {
    /// One-hot on the winner `k* = argmin_k ADE_k`: `P_k` learns how often mode `k` is the
    /// closest, which with many similar modes (20 on pedestrians) is nearly uniform and does
    /// not rank them. Every checkpoint before issue 32 was trained with it.
    #[default]
    Winner,
    /// A soft target by distance to the truth, `q_k = softmax_k(−ADE_k / T)` (the distance-
    /// based soft assignment of mixture predictors): `P_k` learns `E[q_k | x]`, which for
    /// larger `T` ranks the modes by their expected error, so the most probable mode is the
    /// one expected closest. `T` in metres, finite and > 0; `T → 0` is [`ModeTarget::Winner`].
    Distance {
        /// `T`, metres.
        temperature: f64,
    },
}

/// Which vertices the interaction feature `F_i` is read from (see [`crate::pooling`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Readout {
    /// `F_i` = the mean of all valid refined vertices (the target's own groups are diluted).
    Mean,
    /// `F_i` = the target's refined vertex `V_0 = M_v([V_0, Σ_{E_j ∋ 0} F_g,j])`: the scene
    /// reaches the prediction only through the target's hyperedges.
    Target,
    /// `F_i = V_0 + MHA(V_0, K, K, co)` with `K_j = F_a,j + G(r_j)`, `r_j` agent `j`'s
    /// current position and velocity relative to the target's and `G` a two-layer MLP, over the
    /// agents that share a hyperedge with the target (`co`, the target included): the groups
    /// decide whom the target reads, the relative geometry which of them matters
    /// ([`crate::readout`]; parameters `relative.*`). Candle path, fast path and twin.
    TargetRelative,
}

/// How hypergraph pooling's hyperedge-to-vertex step updates a vertex (see [`crate::pooling`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum VertexUpdate {
    /// The paper's `V_i ← M_v([V_i, Σ_{E_j ∋ i} F_g,j])` (the checkpoints shipped before issue
    /// 12). Nothing keeps its ReLU units alive: trained for 4,370 steps, a model's outputs were
    /// bit-identical with the learned, the empty and the random hypergraph
    /// (docs/design/groups-that-form.md, "Second session").
    Mlp,
    /// `V_i ← LN(V_i + M_v([V_i, Σ_{E_j ∋ i} F_g,j]))`, post-norm residual as in a transformer
    /// layer (`layers.{h}.norm.*`, `torch.nn.LayerNorm`): the vertex keeps its own feature,
    /// the update cannot collapse to a constant, and the gradient reaches the groups.
    Residual,
}

/// What the neuromodulator `Π_α` sees of `C` (see [`crate::forming`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AlphaContext {
    /// `α_i = σ(Π_α(C_i))` on agent `i`'s row alone (`pi_alpha.0.weight [d, s]`; the
    /// checkpoints shipped before this option). With a centred `C` every sample's rows look
    /// alike, and the learned `α` is one constant per model (sample-mean s.d. 0.001-0.005).
    Row,
    /// `α_i = σ(Π_α([C_i, C̄, sd(C), ln n]))`: the row and, per hyperedge, the mean and
    /// standard deviation of `C` over the sample's `n` valid agents, and `ln n`, the log of the
    /// number of rows of `C` (`pi_alpha.0.weight [d, 3 s + 1]`). Still a function of `C`
    /// alone, as in the paper, but the threshold can follow the scene: with the row only, `α`
    /// cannot tell a crowd from a pair, nor a sample whose agents all score high from one
    /// where a few do.
    Scene,
    /// `α_i = σ(Π_α([C_i, C̄, sd(C), ln n, C_(1), …, C_(R)]))`: [`AlphaContext::Scene`]'s
    /// input and, per hyperedge, the `R` = [`crate::forming::ALPHA_RANKS`] largest values of its
    /// column of `C` over the sample's valid agents (0 where the sample has fewer than `r`
    /// agents; `pi_alpha.0.weight [d, (3 + R) s + 1]`). Still a function of `C` alone. The
    /// threshold that gives a hyperedge `m` members is the `m`-th largest value of its column;
    /// with the mean and standard deviation only, `Π_α` cannot see that tail, and on samples that
    /// all hold the same number of agents (univ's test split, every sample capped at 16) it
    /// learned one constant (sample-mean s.d. 0.003) although the columns' third-largest values
    /// vary across samples with s.d. 0.023.
    Ranked,
}

/// What the generators' location outputs mean (see [`crate::model::decode_locations`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Decoder {
    /// Free offsets per step (metres in the target frame).
    Offsets,
    /// Accelerations per step (m/s², target frame), integrated twice from the target's
    /// current velocity: `μ_t = Σ_{u ≤ t} Σ_{w ≤ u} a_w Δt²` (plus the constant-velocity prior
    /// when [`NestConfig::cv_prior`] is on), so every mode is a smooth trajectory.
    Kinematic,
}

/// Hyper-parameters of the NEST network. Symbols are the paper's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NestConfig {
    /// `d`: hidden dimension of every feature (`F_a`, `F_l`, `F_i`, `F_c`). Must be even (the
    /// lane subgraph concatenates two `d / 2` halves) and divisible by `heads`. Default 64.
    pub hidden: usize,
    /// Attention heads of every multi-head attention. Default 4.
    pub heads: usize,
    /// Transformer layers of the agent encoder. Default 2.
    pub encoder_layers: usize,
    /// Width of the transformer feed-forward block (`dim_feedforward`). Default 128 (`2 d`).
    pub ffn_hidden: usize,
    /// Polyline subgraph layers of the lane encoder (VectorNet uses 3). Default 3.
    pub lane_layers: usize,
    /// `s`: the predefined number of hyperedges (columns of `C ∈ R^{(n+1) × s}`). Default 8.
    pub hyperedges: usize,
    /// `K`: intention modes, the number of generators of the multi-modal predictor (and of
    /// intention types in hypergraph pooling). Default 10.
    pub modes: usize,
    /// `H`: hypergraph pooling iterations (vertex → hyperedge → vertex). Default 2.
    pub pooling_iterations: usize,
    /// `τ`: Gumbel-softmax temperature of the intention encoder (GroupNet uses 0.5).
    pub tau: f64,
    /// `t_h`: observed history steps (length of the learned positional embedding).
    pub t_h: usize,
    /// `t_f`: predicted future steps.
    pub t_f: usize,
    /// Points per lane polyline `P` (the lane encoder pools over any `P`; the data pipeline
    /// resamples lanes to this many points). Default 20.
    pub lane_points: usize,
    /// Floor of the Laplace scales `b_x`, `b_y` (metres): `b = softplus(raw) + min_scale`.
    /// Default 0.01.
    pub min_scale: f64,
    /// The fixed threshold `α` used when the neuromodulator is ablated (A, B, C). Default 0.5.
    pub fixed_alpha: f64,
    /// The fixed connection probability `β` used when the neuromodulator is ablated but the
    /// small-world network is kept (A). Default 0.1.
    pub fixed_beta: f64,
    /// `n + 1`: the most agents (target included) a sample may have; the data pipeline keeps
    /// the target and its nearest neighbours ([`NestConfig::sample_spec`] lowers the dataset
    /// spec's `max_agents` to this). `None`: the dataset protocol's own limit. A design
    /// decision for speed: the agent encoder's cost grows linearly with `n`. Default `None`.
    pub max_agents: Option<usize>,
    /// Whether the generators predict offsets from the target's constant-velocity
    /// extrapolation: `μ_{k,t} = g_k(..)_t + v₀ · t · Δt`, `v₀` the target's current velocity
    /// in its own frame (features `vx`, `vy` of agent 0 at the last observed step). The paper
    /// does not say what the generators' outputs are relative to; anchoring them to the
    /// physics prior is a design decision (no parameters; an untrained model then predicts
    /// constant velocity). Default `true`.
    pub cv_prior: bool,
    /// How the clustering-coefficient matrix `C` is computed, with its variant's parameters
    /// (the paper does not say; see [`crate::forming`] and docs/design). Default anchored at
    /// the agents with `σ` = [`ANCHOR_SIGMA`].
    pub clustering: Clustering,
    /// `T` of the straight-through relaxation `σ((C − α)/T)` of the definite memberships
    /// ([`crate::forming`]). Default 0.1.
    pub ste_temperature: f64,
    /// `β_max`: `β = β_min + (β_max − β_min) · σ(Π_β(F_a))`, bounding the shortcut probability
    /// to the Newman-Watts regime. Default 0.05.
    pub beta_max: f64,
    /// `β_min`: the floor of `β`, which keeps the Newman-Watts shortcuts (trained without it,
    /// `Π_β` drives `β` towards 0: 0.008 after one epoch, 0.001 after three on zara2).
    /// Default 0.01. Must lie in `[0, β_max)`.
    pub beta_min: f64,
    /// Which vertices `F_i` is read from. Default [`Readout::Target`].
    pub readout: Readout,
    /// The hyperedge-to-vertex update. Default [`VertexUpdate::Residual`].
    pub vertex_update: VertexUpdate,
    /// What `Π_α` sees of `C`. Default [`AlphaContext::Ranked`].
    pub alpha_context: AlphaContext,
    /// What the generators' location outputs mean. Default [`Decoder::Kinematic`].
    pub decoder: Decoder,
    /// `ε` of the relaxed winner-takes-all (Rupprecht et al., ICCV 2017): the winner's NLL
    /// has weight `1 − ε`, every other mode's `ε / (K − 1)`. Default 0.1; 0 is the hard WTA.
    /// A training-only setting, kept here so that a checkpoint records how it was trained.
    pub wta_epsilon: f64,
    /// The hyperedge-size prior of training ([`crate::loss::membership_prior`]), `None`: off.
    /// Default weight 1 with 3 members per hyperedge. Training only.
    pub size_prior: Option<SizePrior>,
    /// Which ablation method of the paper this model is. Default [`Ablation::Full`].
    pub ablation: Ablation,
    /// `κ`: the least slope of `α = σ(z)` in the backward pass, `∂α/∂z = max(α (1 − α), κ)`
    /// ([`crate::forming::alpha_with_slope_floor`]); the forward value is `σ(z)` whatever `κ`.
    /// Without it a threshold driven towards 0 stays there (at `α` ≈ 1e-4 the slope is 1e-4,
    /// so no loss term can lift it: highway, docs/design). Default 0 (the plain sigmoid; the
    /// highway preset uses 0.05). Training only; must lie in `[0, 0.25]`.
    pub alpha_slope_floor: f64,
    /// What the mode probabilities are trained towards ([`crate::loss`]). Default
    /// [`ModeTarget::Winner`] (every checkpoint before issue 32). Training only.
    pub mode_target: ModeTarget,
    /// `w_c`: the weight of a *central mode*, generator 0's Laplace NLL added on every sample
    /// whether it wins or not ([`crate::loss`], step 2): one generator trained as a regression
    /// head towards the conditional median, beside the `K − 1` others that specialise by
    /// winner-takes-all. Default 0 (off, every checkpoint before issue 32). Training only;
    /// finite and `>= 0`.
    pub central_mode_weight: f64,
    /// `β`: the share of the mode probabilities' target put on generator 0, the central mode
    /// ([`crate::loss`], step 3: `q ← (1 − β) q + β e_0`). With `β ≥ 1/2` generator 0 is the
    /// most probable mode on every sample the model has learned its target for, so that `k = 1`
    /// reads the regression head while the other modes keep their ranking by distance.
    /// Meaningful with [`NestConfig::central_mode_weight`] `> 0`. Default 0 (off, every
    /// checkpoint before it). Training only; in `[0, 1]`.
    pub central_mode_mass: f64,
    /// Where the agents' velocity and acceleration features come from
    /// ([`nest_data::Kinematics`]); [`NestConfig::sample_spec`] puts it into the spec, so the
    /// model reads them the same way in training, evaluation and inference. Default
    /// [`nest_data::Kinematics::Recorded`] (every checkpoint before issue 32).
    pub kinematics: nest_data::Kinematics,
}

/// The settings every shipped checkpoint shares (issue 12's groups), at the default sizes;
/// the presets add each dataset's lengths, `K` and, for highway, `ε`, `κ` and the readout.
/// Why each setting, with its measured effect: docs/design, "Groups that form".
impl Default for NestConfig {
    fn default() -> Self {
        NestConfig {
            hidden: 64,
            heads: 4,
            encoder_layers: 2,
            ffn_hidden: 128,
            lane_layers: 3,
            hyperedges: 8,
            modes: 10,
            pooling_iterations: 2,
            tau: 0.5,
            t_h: 5,
            t_f: 12,
            lane_points: 20,
            min_scale: 0.01,
            fixed_alpha: 0.5,
            fixed_beta: 0.1,
            max_agents: None,
            cv_prior: true,
            clustering: Clustering::Anchored {
                sigma: ANCHOR_SIGMA,
            },
            ste_temperature: 0.1,
            beta_max: 0.05,
            beta_min: 0.01,
            readout: Readout::Target,
            vertex_update: VertexUpdate::Residual,
            alpha_context: AlphaContext::Ranked,
            decoder: Decoder::Kinematic,
            wta_epsilon: 0.1,
            size_prior: Some(SizePrior {
                weight: 1.0,
                target: SizeTarget::Members(3.0),
            }),
            ablation: Ablation::Full,
            alpha_slope_floor: 0.0,
            mode_target: ModeTarget::Winner,
            central_mode_weight: 0.0,
            central_mode_mass: 0.0,
            kinematics: nest_data::Kinematics::Recorded,
        }
    }
}

impl NestConfig {
    /// ETH/UCY pedestrians: best-of-20 (`K = 20`), 8 observed and 12 predicted steps at 2.5 Hz.
    /// The recordings have no HD maps, so the lane branch is skipped by the data (`lanes` is
    /// `None`) while the configuration stays the full model. Each sample keeps the target and
    /// its 15 nearest pedestrians (`max_agents = 16`; the protocol's windows and targets are
    /// unchanged, only far neighbours are left out, and counted in `dropped_agents`).
    ///
    /// The settings of the shipped ETH/UCY folds (`weights/eth_ucy-groups.json`, equal to this
    /// preset; zara1's `weights/eth_ucy-zara1.json` differs in `σ` and the readout).
    pub fn eth_ucy() -> Self {
        NestConfig {
            modes: 20,
            max_agents: Some(16),
            t_h: 8,
            t_f: 12,
            ..NestConfig::default()
        }
    }

    /// nuScenes prediction: ten modes (the paper's figure), 4 past keyframes + current
    /// (`t_h = 5`) and 6 s at 2 Hz (`t_f = 12`): the default sizes. No shipped nuScenes model
    /// was trained with it.
    pub fn nuscenes() -> Self {
        NestConfig::default()
    }

    /// highD / MoCAD highway protocol: 3 s history and 5 s future at 5 Hz (`t_h = 16`,
    /// `t_f = 25`), six modes; no HD maps (lanes come from the recordings' lane markings). The
    /// target and its 15 nearest vehicles (`max_agents = 16`).
    ///
    /// The settings of the shipped highway models (`weights/highway-groups.json`, equal to this
    /// preset): the default settings with `ε` 0.05 for `K = 6`, the slope floor `κ` 0.05 on
    /// `α` ([`NestConfig::alpha_slope_floor`]), without which `α` saturated at 0 on two of
    /// three training seeds, and the relative readout ([`Readout::TargetRelative`]), with
    /// which the hyperedges carry the highway interaction (docs/design).
    /// `weights/highway-target.json` is the same with [`Readout::Target`].
    pub fn highway() -> Self {
        NestConfig {
            modes: 6,
            max_agents: Some(16),
            t_h: 16,
            t_f: 25,
            wta_epsilon: 0.05,
            alpha_slope_floor: 0.05,
            readout: Readout::TargetRelative,
            ..NestConfig::default()
        }
    }

    /// Argoverse 1.1 motion forecasting, map-free: six modes (the leaderboard's K), 2 s of
    /// history and 3 s of future at 10 Hz (`t_h = 20`, `t_f = 30`), the target and its 15
    /// nearest agents (`max_agents = 16`), with the highway preset's settings (`ε` 0.05, the
    /// slope floor `κ` 0.05 on `α`, the relative readout) and issue 32's mode loss (the central
    /// mode, weight 1, and the distance target `softmax(−ADE / 1 m)`):
    /// `weights/argoverse1.json`, the settings of `weights/argoverse1.safetensors` (its seed
    /// study, at the winner target, used `weights/argoverse1-study.json`).
    pub fn argoverse1() -> Self {
        NestConfig {
            t_h: 20,
            t_f: 30,
            mode_target: ModeTarget::Distance { temperature: 1.0 },
            central_mode_weight: 1.0,
            ..NestConfig::highway()
        }
    }

    /// Argoverse 2 motion forecasting: six modes (the benchmark's K), 5 s history and 6 s
    /// future at 10 Hz (`t_h = 50`, `t_f = 60`), lanes from the scenario's map. The target
    /// and its 31 nearest agents (`max_agents = 32`).
    ///
    /// The default settings with the highway preset's `ε` 0.05 for `K = 6` (no shipped
    /// Argoverse 2 model was trained with them).
    pub fn argoverse2() -> Self {
        NestConfig {
            modes: 6,
            max_agents: Some(32),
            t_h: 50,
            t_f: 60,
            wta_epsilon: 0.05,
            ..NestConfig::default()
        }
    }

    /// The dataset spec this model reads: `base` with `max_agents` lowered to
    /// [`NestConfig::max_agents`] when that is set and the model's
    /// [`NestConfig::kinematics`].
    ///
    /// # Errors
    /// [`ModelError::Config`] when the spec's history or future length differs from `t_h` /
    /// `t_f`.
    pub fn sample_spec(&self, base: &nest_data::SampleSpec) -> Result<nest_data::SampleSpec> {
        if base.history != self.t_h || base.future != self.t_f {
            return Err(ModelError::Config {
                field: "t_h",
                reason: format!(
                    "the model reads t_h = {} and predicts t_f = {} steps, the dataset protocol has {} and {}",
                    self.t_h, self.t_f, base.history, base.future
                ),
            });
        }
        let mut spec = base.clone();
        spec.kinematics = self.kinematics;
        if let Some(n) = self.max_agents {
            spec.max_agents = spec.max_agents.min(n);
        }
        Ok(spec)
    }

    /// Generators of the predictor: `K`, or 1 under [`Ablation::SingleMode`].
    pub fn predictor_modes(&self) -> usize {
        if self.ablation.multi_modal() {
            self.modes
        } else {
            1
        }
    }

    /// Width of one attention head, `d / heads`.
    pub fn head_dim(&self) -> usize {
        self.hidden / self.heads.max(1)
    }

    /// Parses a configuration from JSON (this build's schema, checkpoint format 2) and
    /// validates it.
    ///
    /// # Errors
    /// [`ModelError::Config`] with field `json` when the text is not a configuration (a file
    /// of the format-1 schema, with `clustering_score` or `size_prior_weight`, is named as such:
    /// read it with [`NestConfig::from_v1_json`]), or the field that [`NestConfig::validate`]
    /// rejects.
    pub fn from_json(text: &str) -> Result<Self> {
        let cfg: NestConfig = serde_json::from_str(text).map_err(|e| {
            let mut reason = e.to_string();
            if looks_like_v1(text) {
                reason.push_str(
                    " (this is a configuration of checkpoint format 1, before issue 29: \
                     read it with NestConfig::from_v1_json)",
                );
            }
            ModelError::Config {
                field: "json",
                reason,
            }
        })?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// The configuration as pretty JSON.
    ///
    /// # Errors
    /// [`ModelError::Config`] if serialisation fails (it cannot for this struct; non-finite
    /// floats are written as `null`).
    pub fn to_json(&self) -> Result<String> {
        serde_json::to_string_pretty(self).map_err(|e| ModelError::Config {
            field: "json",
            reason: e.to_string(),
        })
    }

    /// Checks every field's range.
    ///
    /// # Errors
    /// [`ModelError::Config`] naming the first offending field.
    pub fn validate(&self) -> Result<()> {
        let fail = |field: &'static str, reason: String| Err(ModelError::Config { field, reason });
        let positive: [(&'static str, usize); 10] = [
            ("hidden", self.hidden),
            ("heads", self.heads),
            ("encoder_layers", self.encoder_layers),
            ("ffn_hidden", self.ffn_hidden),
            ("lane_layers", self.lane_layers),
            ("hyperedges", self.hyperedges),
            ("modes", self.modes),
            ("pooling_iterations", self.pooling_iterations),
            ("t_h", self.t_h),
            ("t_f", self.t_f),
        ];
        for (field, value) in positive {
            if value == 0 {
                return fail(field, "must be at least 1".into());
            }
        }
        if self.max_agents == Some(0) {
            return fail("max_agents", "must be at least 1 (the target)".into());
        }
        if self.lane_points == 0 {
            return fail("lane_points", "must be at least 1".into());
        }
        if self.hidden % 2 != 0 {
            return fail("hidden", format!("must be even, got {}", self.hidden));
        }
        if self.hidden % self.heads != 0 {
            return fail(
                "heads",
                format!("must divide hidden = {}, got {}", self.hidden, self.heads),
            );
        }
        if !(self.tau.is_finite() && self.tau > 0.0) {
            return fail("tau", format!("must be finite and > 0, got {}", self.tau));
        }
        if !(self.min_scale.is_finite() && self.min_scale > 0.0) {
            return fail(
                "min_scale",
                format!("must be finite and > 0, got {}", self.min_scale),
            );
        }
        if !(0.0..=1.0).contains(&self.fixed_alpha) {
            return fail(
                "fixed_alpha",
                format!("must lie in [0, 1], got {}", self.fixed_alpha),
            );
        }
        let (ste, eps, bm) = (self.ste_temperature, self.wta_epsilon, self.beta_max);
        let kappa = self.alpha_slope_floor;
        let ranges: [(&'static str, f64, bool, &str); 4] = [
            (
                "ste_temperature",
                ste,
                ste.is_finite() && ste > 0.0,
                "finite and > 0",
            ),
            ("beta_max", bm, bm > 0.0 && bm <= 1.0, "in (0, 1]"),
            ("wta_epsilon", eps, (0.0..1.0).contains(&eps), "in [0, 1)"),
            (
                "alpha_slope_floor",
                kappa,
                (0.0..=0.25).contains(&kappa),
                "in [0, 0.25]",
            ),
        ];
        for (field, value, ok, range) in ranges {
            if !ok {
                return fail(field, format!("must be {range}, got {value}"));
            }
        }
        let positive = |v: f64| v.is_finite() && v > 0.0;
        match self.clustering {
            Clustering::Anchored { sigma } if !positive(sigma) => {
                return fail(
                    "clustering",
                    format!("the anchored kernel's sigma must be finite and > 0, got {sigma}"),
                );
            }
            Clustering::Prototypes {
                score:
                    ClusteringScore::Cosine { temperature }
                    | ClusteringScore::CentredCosine { temperature },
            } if !positive(temperature) => {
                return fail(
                    "clustering",
                    format!(
                        "the cosine score's temperature must be finite and > 0, got {temperature}"
                    ),
                );
            }
            _ => {}
        }
        if let Some(prior) = self.size_prior {
            if !positive(prior.weight) {
                return fail(
                    "size_prior",
                    format!("the weight must be finite and > 0, got {}", prior.weight),
                );
            }
            match prior.target {
                SizeTarget::Fraction(rho) if !(0.0..=1.0).contains(&rho) => {
                    return fail(
                        "size_prior",
                        format!("the target fraction must be in [0, 1], got {rho}"),
                    );
                }
                SizeTarget::Members(m) if !positive(m) => {
                    return fail(
                        "size_prior",
                        format!("the target members must be finite and > 0, got {m}"),
                    );
                }
                _ => {}
            }
        }
        if let ModeTarget::Distance { temperature } = self.mode_target
            && !positive(temperature)
        {
            return fail(
                "mode_target",
                format!(
                    "the distance target's temperature must be finite and > 0, got {temperature}"
                ),
            );
        }
        if let nest_data::Kinematics::Smoothed { window_s } = self.kinematics
            && !positive(window_s)
        {
            return fail(
                "kinematics",
                format!("the smoothing window must be finite and > 0 s, got {window_s}"),
            );
        }
        let wc = self.central_mode_weight;
        if !(wc.is_finite() && wc >= 0.0) {
            return fail(
                "central_mode_weight",
                format!("must be finite and >= 0, got {wc}"),
            );
        }
        let beta = self.central_mode_mass;
        if !(0.0..=1.0).contains(&beta) {
            return fail(
                "central_mode_mass",
                format!("must lie in [0, 1], got {beta}"),
            );
        }
        if !(self.beta_min >= 0.0 && self.beta_min < self.beta_max) {
            return fail(
                "beta_min",
                format!(
                    "must be in [0, beta_max = {}), got {}",
                    self.beta_max, self.beta_min
                ),
            );
        }
        if !(0.0..=1.0).contains(&self.fixed_beta) {
            return fail(
                "fixed_beta",
                format!("must lie in [0, 1], got {}", self.fixed_beta),
            );
        }
        Ok(())
    }
}
