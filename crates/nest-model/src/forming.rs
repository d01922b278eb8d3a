//! Hypergraph forming: the clustering-coefficient matrix `C`, the neuromodulators `Π_α`, `Π_β`
//! and the small-world formation `E = Ω(V, α, β)` with a straight-through estimator (fast twin:
//! `fast/forming.rs`).
//!
//! Paper: *Hypergraph Forming*, *Small-world Network* (`C̃_ij = [C_ij ≥ α]`,
//! `E_ij = [C̃_ij = 1 ∨ (C̃_ij = 0 ∧ η ≤ β)]`, Eq. 7 `E = Ω(V, α, β)`) and *Neuromodulator*
//! (`α = Π_α(C)`, `β = Π_β(F_a)`, both two-layer MLPs followed by a sigmoid).
//!
//! **`C` (not specified by the paper)** — two variants, chosen with [`Clustering`]:
//! - [`Clustering::Prototypes`]: `s` learned prototypes `prototypes [s, d]` attend
//!   over the scene's valid agents (`proto_attn`, Q = prototypes, K = V = `F_a`), with a
//!   residual, giving scene-adaptive prototypes `P`; with [`ClusteringScore::SigmoidDot`]
//!   `C_ij = sigmoid(⟨W_q F_a,i, W_k P_j⟩ / √d)`, with [`ClusteringScore::Cosine`]
//!   `C_ij = sigmoid(cos(W_q F_a,i, W_k P_j) / T_c)` (the variant's `temperature`),
//!   a normalised similarity with a temperature that the growth of the features' norms cannot
//!   saturate, and with [`ClusteringScore::CentredCosine`] the same cosine of the centred
//!   query `W_q F_a,i − q̄` (`q̄` the mean over the sample's valid agents), which cannot
//!   collapse to one value for the whole scene.
//! - [`Clustering::Anchored`] (GroupNet-like, the shipped checkpoints'): hyperedge `j` is
//!   anchored at the `j`-th valid agent for `j < min(s, n_valid)` (agents are sorted by
//!   distance to the target, agent 0 is the target). The affinity of agents `i`, `m` is
//!   `A_im = (1 + cos(W_c F_a,i, W_c F_a,m)) / 2 · exp(−‖x_i − x_m‖² / (2 σ²))` with `σ` the
//!   variant's `sigma` (metres; [`crate::config::ANCHOR_SIGMA`] in the presets) and `x` the
//!   current position; the group of anchor `a` is its [`ANCHOR_TOP_K`] valid agents of
//!   highest affinity (ties by index); `C_ij` is the mean affinity of `i` to the group's
//!   members. Hyperedges without an anchor have `C = 0`.
//!
//! Padded agents get `C = 0` and never join a hyperedge.
//!
//! **Neuromodulators**: `pi_alpha = Sequential(Linear(s, d), ReLU, Linear(d, 1))` on each row
//! of `C` ([`AlphaContext::Row`]), or `Linear(3 s + 1, d)` on the row with the sample's
//! per-hyperedge mean and standard deviation of `C` and the log of its number of rows
//! ([`AlphaContext::Scene`], [`alpha_input`]), or `Linear((3 + R) s + 1, d)` with, besides,
//! the `R` largest values of each column of `C` ([`AlphaContext::Ranked`]), `pi_beta = Sequential(Linear(d, d), ReLU, Linear(d, 1))` on `F_a`, then sigmoid
//! (for `α` with the backward slope at least [`NestConfig::alpha_slope_floor`] `κ`,
//! [`alpha_with_slope_floor`], so that a threshold driven to 0 can come back);
//! `β = β_max · σ(Π_β(F_a))` with [`NestConfig::beta_max`] (1 by default; a few per cent keeps
//! the shortcuts in the Newman-Watts regime), or `β = β_min + (β_max − β_min) · σ(Π_β(F_a))`
//! with a floor [`NestConfig::beta_min`] > 0 ([`floored_beta`]), so training cannot switch the
//! shortcuts off.
//! Under ablations without the neuromodulator (A, B, C) they are not built: `α` and `β` are
//! [`NestConfig::fixed_alpha`] and [`NestConfig::fixed_beta`]; without the small-world network
//! (B, C) there are no shortcuts (`β = 0`).
//!
//! **Straight-through estimator**: the forward value is the hard `E` of
//! [`nest_hypergraph::Omega`] (with `Shortcuts::Given(η)`) on the CPU values of `C`, `α`, `β`;
//! the backward pass goes through the relaxation
//! `E_soft = σ((C − α)/T) + (1 − σ((C − α)/T)) · σ((logit β − logit η)/T_b)`
//! (`T` = [`NestConfig::ste_temperature`], default [`STE_TEMPERATURE`]; [`SHORTCUT_TEMPERATURE`]
//! `T_b`; only the first term without the
//! small-world network), and the per-entry weight is `E_hard + (E_soft − detach(E_soft))`,
//! exactly 1 in the forward pass. Gradients reach `C`, `α` and `β` through the entries of
//! `E_hard` (absent pairs get no message, hence no gradient). The definite memberships
//! `[C ≥ α]` of the valid agents are returned too ([`Hypergraph::membership`]), with the same
//! straight-through gradient of `σ((C − α)/T)`, for the size prior of
//! [`crate::loss::membership_prior`].
//!
//! **Draws `η`**: evaluation uses [`EtaKey::from_name`]`(seed, sample_id)` with `η_ij` at index
//! `i · s + j`, so a sample's hypergraph does not depend on the batch it is in, nor on the
//! padded width `N`; training draws from the caller's seeded [`ChaCha8Rng`] with the same
//! mapping to `(0, 1]`.
//!
//! # Shapes
//! `F_a [B, N, d]`, `agent_valid [B, N]` (f32, 1 = real), `positions [B, N, 2]`,
//! `sample_ids [B]` → [`Hypergraph`]: `C [B, N, s]`, `α`, `β [B, N]`, `η [B, N, s]`, the soft
//! memberships `[B, N, s]`, a
//! block-diagonal incidence `[B·N, B·s]` (vertex `b·N + i`, hyperedge `b·s + j`) and the STE
//! weights `[nnz]` in its vertex-major entry order.

use candle_core::{D, DType, IndexOp, Tensor};
use candle_nn::{Init, Module, VarBuilder};

use crate::linear::Linear;
use crate::mlp::Mlp2;
use nest_data::Batch;
use nest_hypergraph::tensor::TensorIncidence;
use nest_hypergraph::{Beta, BlockDiagonal, EtaKey, Incidence, Omega, Shortcuts};
use rand::RngCore;
use rand_chacha::ChaCha8Rng;

use crate::attention::MultiHeadAttention;
use crate::config::{AlphaContext, NestConfig};
use crate::error::{ModelError, Result};
use crate::norm::check_shape;

/// `T`: temperature of the soft threshold `σ((C − α)/T)` of the straight-through estimator.
pub const STE_TEMPERATURE: f64 = 0.1;
/// `T_b`: temperature of the relaxed Bernoulli `σ((logit β − logit η)/T_b)` of the shortcuts.
pub const SHORTCUT_TEMPERATURE: f64 = 0.5;
/// Group size `k` of [`Clustering::Anchored`]: the anchor's `k` most similar valid agents
/// (the anchor itself included).
pub const ANCHOR_TOP_K: usize = 3;
/// `β` and `η` are clamped to `[ε, 1 − ε]` before their logits are taken (soft part only).
const LOGIT_EPS: f32 = 1e-6;

pub use crate::config::{Clustering, ClusteringMode, ClusteringScore};

/// Where the random numbers (`η` here, Gumbel noise in pooling) come from.
#[derive(Debug)]
pub enum Sampling<'a> {
    /// Evaluation: `η` from [`EtaKey::from_name`]`(seed, sample_id)`, deterministic per sample.
    Eval {
        /// The evaluation seed.
        seed: u64,
    },
    /// Training: draws from the caller's seeded generator.
    Train(&'a mut ChaCha8Rng),
}

/// A uniform draw in `(0, 1]` with 24 bits, the mapping of [`nest_hypergraph::eta`].
pub(crate) fn unit_draw(rng: &mut ChaCha8Rng) -> f32 {
    ((rng.next_u32() >> 8) + 1) as f32 * (1.0 / 16_777_216.0)
}

/// The parameters of the configured [`Clustering`] variant.
#[derive(Debug, Clone)]
pub(crate) enum ClusteringWeights {
    Prototypes {
        prototypes: Tensor,
        proto_attn: MultiHeadAttention,
        w_q: Linear,
        w_k: Linear,
        score: ClusteringScore,
    },
    Anchored {
        w_c: Linear,
        /// `σ` of the spatial kernel (metres).
        sigma: f64,
    },
}

/// The formed interaction hypergraph of a batch and the quantities it was formed from.
#[derive(Debug, Clone)]
pub struct Hypergraph {
    /// The block-diagonal 0/1 incidence `[B·N, B·s]`: sample `b` owns vertices
    /// `b·N .. (b+1)·N` and hyperedges `b·s .. (b+1)·s`.
    pub incidence: BlockDiagonal,
    /// The same incidence as index tensors for differentiable message passing.
    pub tensor_incidence: TensorIncidence,
    /// STE membership weights `[nnz]` in vertex-major entry order: exactly 1 in the forward
    /// pass, gradient of `E_soft` in the backward pass.
    pub weights: Tensor,
    /// For every entry (vertex-major order): `true` for a small-world shortcut.
    pub is_shortcut: Vec<bool>,
    /// `C [B, N, s]` in `[0, 1]` (0 for padded agents).
    pub clustering: Tensor,
    /// `α [B, N]`.
    pub alpha: Tensor,
    /// `β [B, N]` (0 for padded agents and without the small-world network).
    pub beta: Tensor,
    /// `η [B, N, s]` in `(0, 1]`, `None` without the small-world network.
    pub eta: Option<Tensor>,
    /// Definite memberships `[C ≥ α]` `[B, N, s]` (0 for padded agents): the hard values in
    /// the forward pass, the gradient of `σ((C − α)/T)` in the backward pass (straight-through);
    /// what [`crate::loss::membership_prior`] regularises.
    pub membership: Tensor,
    /// `E_soft [B, N, s]`, the relaxation of every (vertex, hyperedge) pair (with gradient;
    /// 0 for padded agents): `σ((C − α)/T)`, plus the shortcuts' relaxed Bernoulli with the
    /// small-world network. The STE `weights` are its values at the entries.
    pub soft: Tensor,
    /// `B`.
    pub batch: usize,
    /// `N` (padded agents per sample).
    pub agents: usize,
    /// `s`.
    pub hyperedges: usize,
}

impl Hypergraph {
    /// Checks that `fa` is `[B, N, d]` for this hypergraph's `B` and `N`; returns `(B, N)`.
    ///
    /// # Errors
    /// [`ModelError::Shape`] naming `fa` when it is not.
    pub fn check_features(&self, fa: &Tensor, d: usize) -> Result<(usize, usize)> {
        check_shape(
            fa,
            "fa",
            "[B, N, d] of the hypergraph",
            &[Some(self.batch), Some(self.agents), Some(d)],
        )?;
        Ok((self.batch, self.agents))
    }

    /// Entries of sample `b` (its hypergraph alone, local indices `[N, s]`), or `None` when
    /// `b ≥ B`.
    pub fn sample_entries(&self, b: usize) -> Option<Vec<(usize, usize)>> {
        if b >= self.batch {
            return None;
        }
        let (v0, e0) = (b * self.agents, b * self.hyperedges);
        Some(
            self.incidence
                .incidence
                .entries()
                .filter(|&(v, _, _)| v >= v0 && v < v0 + self.agents)
                .map(|(v, e, _)| (v - v0, e - e0))
                .collect(),
        )
    }
}

/// Hypergraph forming: `C`, `Π_α`, `Π_β` and `Ω` (see the module docs).
#[derive(Debug, Clone)]
pub struct HypergraphForming {
    /// Boxed: the prototype variant's tensors would make every model enum holding a
    /// `HypergraphForming` large.
    clustering: Box<ClusteringWeights>,
    pi_alpha: Option<Mlp2>,
    pi_beta: Option<Mlp2>,
    hidden: usize,
    s: usize,
    fixed_alpha: f32,
    fixed_beta: f32,
    beta_max: f64,
    beta_min: f64,
    ste_temperature: f64,
    alpha_slope_floor: f64,
    alpha_context: AlphaContext,
    neuromodulator: bool,
    small_world: bool,
}

/// Width of `Π_α`'s input: `s` for [`AlphaContext::Row`], `3 s + 1` for [`AlphaContext::Scene`],
/// `(3 + R) s + 1` for [`AlphaContext::Ranked`] (`R` = [`ALPHA_RANKS`]).
pub fn alpha_inputs(context: AlphaContext, s: usize) -> usize {
    match context {
        AlphaContext::Row => s,
        AlphaContext::Scene => 3 * s + 1,
        AlphaContext::Ranked => (3 + ALPHA_RANKS) * s + 1,
    }
}

/// `R`: how many of the largest values of each column of `C` [`AlphaContext::Ranked`] gives
/// `Π_α` (the thresholds of hyperedges of 1 to `R` members; the size prior's target is 3).
pub const ALPHA_RANKS: usize = 4;

/// Floor added to the variance before the square root of [`AlphaContext::Scene`]'s `sd(C)`,
/// so the gradient stays finite in a sample where every agent scores the same.
pub const ALPHA_SD_EPS: f64 = 1e-6;

/// What `Π_α` reads (see [`AlphaContext`]).
///
/// # Shapes
/// `c [B, N, s]` (zero on padded rows), `valid [B, N]` (1 = real agent) → `[B, N, s]` for
/// [`AlphaContext::Row`], `[B, N, 3 s + 1]` = `[C_i, C̄, sd(C), ln n]` for
/// [`AlphaContext::Scene`], with `n = max(Σ_i v_i, 1)` the number of rows of the sample's `C`,
/// `C̄_j = Σ_i v_i C_ij / n` and `sd_j = sqrt(Σ_i v_i (C_ij − C̄_j)² / n + ALPHA_SD_EPS)`
/// (population standard deviation over the sample's valid agents); `[B, N, (3 + R) s + 1]` =
/// `[C_i, C̄, sd(C), ln n, C_(1), …, C_(R)]` for [`AlphaContext::Ranked`], where `C_(r),j` is the
/// `r`-th largest value of column `j` over the valid agents (rank-major: the `s` values of
/// rank 1, then those of rank 2, ...; 0 when the sample has fewer than `r` agents), the same
/// for every row of the sample. The gradient of `C_(r),j` goes to the entry that holds it.
///
/// # Errors
/// [`ModelError::Candle`] on a tensor error.
pub fn alpha_input(context: AlphaContext, c: &Tensor, valid: &Tensor) -> Result<Tensor> {
    match context {
        AlphaContext::Row => Ok(c.clone()),
        AlphaContext::Ranked => {
            let scene = alpha_input(AlphaContext::Scene, c, valid)?;
            let (b, n, s) = c.dims3()?;
            // Padded rows hold 0 and valid ones a value in [0, 1], so the padded rows sort
            // after every valid one (ties hold equal values). Pad to R rows when N < R.
            let vm = valid.to_dtype(c.dtype())?.unsqueeze(2)?;
            let mut cols = c.broadcast_mul(&vm)?.transpose(1, 2)?.contiguous()?; // [B, s, N]
            if n < ALPHA_RANKS {
                let pad = Tensor::zeros((b, s, ALPHA_RANKS - n), c.dtype(), c.device())?;
                cols = Tensor::cat(&[&cols, &pad], 2)?;
            }
            let order = cols.arg_sort_last_dim(false)?.narrow(2, 0, ALPHA_RANKS)?; // [B, s, R]
            let top = cols
                .gather(&order.contiguous()?, 2)?
                .transpose(1, 2)? // [B, R, s]
                .reshape((b, 1, ALPHA_RANKS * s))?
                .broadcast_as((b, n, ALPHA_RANKS * s))?;
            Ok(Tensor::cat(&[&scene, &top], 2)?)
        }
        AlphaContext::Scene => {
            let (_, n, _) = c.dims3()?;
            let v = valid.to_dtype(c.dtype())?.unsqueeze(2)?; // [B, N, 1]
            let count = v.sum_keepdim(1)?.clamp(1.0, f64::MAX)?; // [B, 1, 1]
            let mean = c.broadcast_mul(&v)?.sum_keepdim(1)?.broadcast_div(&count)?; // [B, 1, s]
            let dev = c.broadcast_sub(&mean)?.broadcast_mul(&v)?; // [B, N, s]
            let sd = (dev.sqr()?.sum_keepdim(1)?.broadcast_div(&count)? + ALPHA_SD_EPS)?.sqrt()?;
            let (b, _, s) = mean.dims3()?;
            let mean = mean.broadcast_as((b, n, s))?;
            let sd = sd.broadcast_as((b, n, s))?;
            let log_n = count.log()?.broadcast_as((b, n, 1))?;
            Ok(Tensor::cat(&[c, &mean, &sd, &log_n], 2)?)
        }
    }
}

impl HypergraphForming {
    /// Builds the module with the configuration's [`NestConfig::clustering`] variant.
    /// Parameters: `prototypes [s, d]`, `proto_attn.*`, `w_q.*`, `w_k.*` (prototypes) or
    /// `w_c.*` (anchored); `pi_alpha.{0,2}.*`, `pi_beta.{0,2}.*` when the ablation uses the
    /// neuromodulator.
    ///
    /// # Errors
    /// [`ModelError::Config`] for an invalid configuration; [`ModelError::Candle`] when the
    /// variables cannot be created or loaded.
    pub fn new(cfg: &NestConfig, vb: VarBuilder) -> Result<Self> {
        cfg.validate()?;
        let (d, s) = (cfg.hidden, cfg.hyperedges);
        let clustering = match cfg.clustering {
            Clustering::Prototypes { score } => ClusteringWeights::Prototypes {
                prototypes: vb.get_with_hints(
                    (s, d),
                    "prototypes",
                    Init::Randn {
                        mean: 0.0,
                        stdev: 1.0,
                    },
                )?,
                proto_attn: MultiHeadAttention::new(d, cfg.heads, vb.pp("proto_attn"))?,
                w_q: crate::linear::linear(d, d, vb.pp("w_q"))?,
                w_k: crate::linear::linear(d, d, vb.pp("w_k"))?,
                score,
            },
            Clustering::Anchored { sigma } => ClusteringWeights::Anchored {
                w_c: crate::linear::linear(d, d, vb.pp("w_c"))?,
                sigma,
            },
        };
        let neuromodulator = cfg.ablation.uses_neuromodulator();
        let (pi_alpha, pi_beta) = if neuromodulator {
            (
                Some(Mlp2::new(
                    alpha_inputs(cfg.alpha_context, s),
                    d,
                    1,
                    vb.pp("pi_alpha"),
                )?),
                Some(Mlp2::new(d, d, 1, vb.pp("pi_beta"))?),
            )
        } else {
            (None, None)
        };
        Ok(HypergraphForming {
            clustering: Box::new(clustering),
            pi_alpha,
            pi_beta,
            hidden: d,
            s,
            fixed_alpha: cfg.fixed_alpha as f32,
            fixed_beta: cfg.fixed_beta as f32,
            beta_max: cfg.beta_max,
            beta_min: cfg.beta_min,
            ste_temperature: cfg.ste_temperature,
            alpha_slope_floor: cfg.alpha_slope_floor,
            alpha_context: cfg.alpha_context,
            neuromodulator,
            small_world: cfg.ablation.uses_small_world(),
        })
    }

    /// The clustering mode.
    pub fn mode(&self) -> ClusteringMode {
        match *self.clustering {
            ClusteringWeights::Prototypes { .. } => ClusteringMode::Prototypes,
            ClusteringWeights::Anchored { .. } => ClusteringMode::Anchored,
        }
    }

    /// [`HypergraphForming::forward`] with the positions (features 0, 1 of the last history
    /// step), validity and sample ids of `batch`.
    ///
    /// # Errors
    /// As [`HypergraphForming::forward`].
    pub fn forward_batch(
        &self,
        fa: &Tensor,
        batch: &Batch,
        sampling: Sampling<'_>,
    ) -> Result<Hypergraph> {
        let t_h = batch.agents.dim(2)?;
        let positions = batch
            .agents
            .i((.., .., t_h.saturating_sub(1), 0..2))?
            .contiguous()?;
        self.forward(
            fa,
            &batch.agent_valid,
            &positions,
            &batch.sample_ids,
            sampling,
        )
    }

    /// Forms the batch's hypergraph.
    ///
    /// # Shapes
    /// `fa [B, N, d]`, `agent_valid [B, N]`, `positions [B, N, 2]` (used by
    /// [`ClusteringMode::Anchored`] only), `sample_ids [B]`.
    ///
    /// # Errors
    /// [`ModelError::Shape`] for inputs of the wrong shape; [`ModelError::Hypergraph`] when `Ω`
    /// rejects a value (a NaN score); [`ModelError::Candle`] otherwise.
    pub fn forward(
        &self,
        fa: &Tensor,
        agent_valid: &Tensor,
        positions: &Tensor,
        sample_ids: &[String],
        sampling: Sampling<'_>,
    ) -> Result<Hypergraph> {
        let (d, s) = (self.hidden, self.s);
        check_shape(fa, "fa", "[B, N, d]", &[None, None, Some(d)])?;
        let (b, n, _) = fa.dims3()?;
        check_shape(agent_valid, "agent_valid", "[B, N]", &[Some(b), Some(n)])?;
        check_shape(
            positions,
            "positions",
            "[B, N, 2]",
            &[Some(b), Some(n), Some(2)],
        )?;
        if sample_ids.len() != b {
            return Err(ModelError::Shape {
                what: "sample_ids",
                expected: format!("[B = {b}]"),
                got: vec![sample_ids.len()],
            });
        }
        let device = fa.device();
        let valid = agent_valid.to_dtype(fa.dtype())?;
        let valid_cpu: Vec<bool> = valid
            .to_dtype(DType::F32)?
            .flatten_all()?
            .to_vec1::<f32>()?
            .into_iter()
            .map(|v| v > 0.5)
            .collect();

        // C [B, N, s], zero on padded rows.
        let c = self
            .clustering(fa, &valid, positions, &valid_cpu, b, n)?
            .broadcast_mul(&valid.unsqueeze(2)?)?;

        // α, β [B, N] and logit β (the pre-sigmoid value when learned).
        let (alpha, beta, logit_beta) = match (&self.pi_alpha, &self.pi_beta) {
            (Some(pa), Some(pb)) if self.neuromodulator => {
                let za = pa
                    .forward(&alpha_input(self.alpha_context, &c, &valid)?)?
                    .squeeze(2)?;
                let zb = pb.forward(fa)?.squeeze(2)?;
                let (beta, logit_beta) = if !self.small_world {
                    (zb.zeros_like()?, zb)
                } else if self.beta_min > 0.0 {
                    let (beta, logit_beta) = floored_beta(&zb, self.beta_min, self.beta_max)?;
                    (beta.mul(&valid)?, logit_beta)
                } else if self.beta_max >= 1.0 {
                    (candle_nn::ops::sigmoid(&zb)?.mul(&valid)?, zb)
                } else {
                    let (beta, logit_beta) = bounded_beta(&zb, self.beta_max)?;
                    (beta.mul(&valid)?, logit_beta)
                };
                (
                    alpha_with_slope_floor(&za, self.alpha_slope_floor)?,
                    beta,
                    logit_beta,
                )
            }
            _ => {
                let fb = if self.small_world {
                    self.fixed_beta
                } else {
                    0.0
                };
                let alpha = Tensor::full(self.fixed_alpha, (b, n), device)?.to_dtype(fa.dtype())?;
                let beta = Tensor::full(fb, (b, n), device)?.to_dtype(fa.dtype())?;
                let lb = Tensor::full(logit(fb), (b, n), device)?.to_dtype(fa.dtype())?;
                (alpha, beta, lb)
            }
        };

        // η [B, N, s].
        let eta: Option<Vec<f32>> = self.small_world.then(|| match sampling {
            Sampling::Eval { seed } => sample_ids
                .iter()
                .flat_map(|id| EtaKey::from_name(seed, id).draws(n * s))
                .collect(),
            Sampling::Train(rng) => (0..b * n * s).map(|_| unit_draw(rng)).collect(),
        });

        // Hard E with Ω on the CPU values.
        let to_cpu = |t: &Tensor| -> Result<Vec<f32>> {
            Ok(t.to_dtype(DType::F32)?.flatten_all()?.to_vec1::<f32>()?)
        };
        let (c_cpu, alpha_cpu, beta_cpu) = (to_cpu(&c)?, to_cpu(&alpha)?, to_cpu(&beta)?);
        let mut parts = Vec::with_capacity(b);
        let mut is_shortcut = Vec::new();
        for bi in 0..b {
            let rows = bi * n..(bi + 1) * n;
            let cells = bi * n * s..(bi + 1) * n * s;
            let shortcuts = match &eta {
                Some(eta) => Shortcuts::Given(&eta[cells.clone()]),
                None => Shortcuts::Off,
            };
            let formation = Omega::new(
                &c_cpu[cells],
                n,
                s,
                &alpha_cpu[rows.clone()],
                Beta::PerVertex(&beta_cpu[rows.clone()]),
            )
            .shortcuts(shortcuts)
            .valid(&valid_cpu[rows])
            .form()?;
            is_shortcut.extend_from_slice(&formation.is_shortcut);
            parts.push(formation.hyperedges);
        }
        let incidence = Incidence::block_diagonal(parts.iter());
        let tensor_incidence = TensorIncidence::new(&incidence.incidence, device)?;

        // Soft relaxation and the STE weights at the entries.
        let definite = candle_nn::ops::sigmoid(
            &(c.broadcast_sub(&alpha.unsqueeze(2)?)? / self.ste_temperature)?,
        )?;
        let vmask3 = valid.unsqueeze(2)?;
        let hard = c
            .broadcast_ge(&alpha.unsqueeze(2)?)?
            .to_dtype(fa.dtype())?
            .broadcast_mul(&vmask3)?;
        let membership = (hard + (&definite - definite.detach())?.broadcast_mul(&vmask3)?)?;
        let eta_t = match &eta {
            Some(eta) => Some(Tensor::from_vec(eta.clone(), (b, n, s), device)?),
            None => None,
        };
        let soft = match &eta {
            Some(eta) => {
                let logit_eta: Vec<f32> = eta.iter().map(|&e| logit(e)).collect();
                let logit_eta =
                    Tensor::from_vec(logit_eta, (b, n, s), device)?.to_dtype(fa.dtype())?;
                let shortcut = candle_nn::ops::sigmoid(
                    &(logit_beta.unsqueeze(2)?.broadcast_sub(&logit_eta)? / SHORTCUT_TEMPERATURE)?,
                )?;
                (&definite + definite.affine(-1.0, 1.0)?.mul(&shortcut)?)?
            }
            None => definite,
        };
        let flat: Vec<u32> = incidence
            .incidence
            .entries()
            .map(|(v, e, _)| (v * s + e % s) as u32)
            .collect();
        let nnz = flat.len();
        let weights = if nnz == 0 {
            Tensor::zeros(0, fa.dtype(), device)?
        } else {
            let idx = Tensor::from_vec(flat, nnz, device)?;
            let g = soft.flatten_all()?.index_select(&idx, 0)?;
            ((&g - g.detach())? + 1.0)?
        };
        Ok(Hypergraph {
            incidence,
            tensor_incidence,
            weights,
            is_shortcut,
            clustering: c,
            alpha,
            beta,
            eta: eta_t,
            membership,
            soft: soft.broadcast_mul(&vmask3)?,
            batch: b,
            agents: n,
            hyperedges: s,
        })
    }

    /// `C [B, N, s]` before masking.
    fn clustering(
        &self,
        fa: &Tensor,
        valid: &Tensor,
        positions: &Tensor,
        valid_cpu: &[bool],
        b: usize,
        n: usize,
    ) -> Result<Tensor> {
        let (d, s) = (self.hidden, self.s);
        match self.clustering.as_ref() {
            ClusteringWeights::Prototypes {
                prototypes,
                proto_attn,
                w_q,
                w_k,
                score,
            } => {
                let p = prototypes
                    .to_dtype(fa.dtype())?
                    .unsqueeze(0)?
                    .broadcast_as((b, s, d))?
                    .contiguous()?;
                let p = (&p + proto_attn.forward(&p, fa, fa, Some(valid))?)?;
                let q = w_q.forward(fa)?;
                let k = w_k.forward(&p)?;
                match score {
                    ClusteringScore::SigmoidDot => {
                        let scores = (q.matmul(&k.t()?.contiguous()?)? / (d as f64).sqrt())?;
                        Ok(candle_nn::ops::sigmoid(&scores)?)
                    }
                    ClusteringScore::Cosine { temperature } => {
                        let cos = unit_rows(&q)?.matmul(&unit_rows(&k)?.t()?.contiguous()?)?;
                        Ok(candle_nn::ops::sigmoid(&(cos / *temperature)?)?)
                    }
                    ClusteringScore::CentredCosine { temperature } => {
                        // q̄ over the valid agents of each sample; padded rows end at 0.
                        let vm = valid.to_dtype(q.dtype())?.unsqueeze(2)?; // [B, N, 1]
                        let count = vm.sum_keepdim(1)?.clamp(1.0, f64::INFINITY)?; // [B, 1, 1]
                        let mean = q
                            .broadcast_mul(&vm)?
                            .sum_keepdim(1)?
                            .broadcast_div(&count)?;
                        let centred = q.broadcast_sub(&mean)?.broadcast_mul(&vm)?;
                        let cos =
                            unit_rows(&centred)?.matmul(&unit_rows(&k)?.t()?.contiguous()?)?;
                        Ok(candle_nn::ops::sigmoid(&(cos / *temperature)?)?)
                    }
                }
            }
            ClusteringWeights::Anchored { w_c, sigma } => {
                let zn = unit_rows(&w_c.forward(fa)?)?;
                let cos = zn.matmul(&zn.t()?.contiguous()?)?; // [B, N, N]
                let pos = positions.to_dtype(fa.dtype())?;
                let diff = pos.unsqueeze(2)?.broadcast_sub(&pos.unsqueeze(1)?)?;
                let dist2 = diff.sqr()?.sum(D::Minus1)?;
                let kernel = (dist2 / (-2.0 * sigma * sigma))?.exp()?;
                let affinity = ((cos + 1.0)? * 0.5)?.mul(&kernel)?; // [B, N, N] in [0, 1]
                let a_cpu = affinity
                    .to_dtype(DType::F32)?
                    .flatten_all()?
                    .to_vec1::<f32>()?;
                // Group matrix Gᵀ [B, N, s]: column j holds 1/k on the members of group j.
                let mut groups = vec![0f32; b * n * s];
                for bi in 0..b {
                    let valid_idx: Vec<usize> = (0..n).filter(|&i| valid_cpu[bi * n + i]).collect();
                    for (j, &anchor) in valid_idx.iter().take(s).enumerate() {
                        let row = &a_cpu[(bi * n + anchor) * n..(bi * n + anchor + 1) * n];
                        let mut members = valid_idx.clone();
                        members.sort_by(|&x, &y| row[y].total_cmp(&row[x]).then(x.cmp(&y)));
                        members.truncate(ANCHOR_TOP_K);
                        let share = 1.0 / members.len() as f32;
                        for m in members {
                            groups[(bi * n + m) * s + j] = share;
                        }
                    }
                }
                let groups =
                    Tensor::from_vec(groups, (b, n, s), fa.device())?.to_dtype(fa.dtype())?;
                Ok(affinity.matmul(&groups)?.clamp(0.0, 1.0)?)
            }
        }
    }
}

/// `α = σ(z)` whose backward slope is at least `κ`: `∂α/∂z = max(α (1 − α), κ)`
/// ([`NestConfig::alpha_slope_floor`]). The value is `σ(z)` exactly (the extra term
/// `(z − detach(z)) · detach(max(0, κ − α (1 − α)))` is zero); `κ = 0` is the plain sigmoid.
///
/// # Shapes
/// `z` any shape → `α` of the same shape.
///
/// # Errors
/// [`ModelError::Candle`] on a tensor failure.
pub fn alpha_with_slope_floor(z: &Tensor, kappa: f64) -> Result<Tensor> {
    let alpha = candle_nn::ops::sigmoid(z)?;
    if kappa <= 0.0 {
        return Ok(alpha);
    }
    let slope = alpha.affine(-1.0, 1.0)?.mul(&alpha)?;
    let extra = slope.affine(-1.0, kappa)?.relu()?.detach();
    Ok((&alpha + (z - z.detach())?.mul(&extra)?)?)
}

/// `β = β_max · σ(z)` and its logit `ln β − ln(1 − β)`, computed as `ln β_max − softplus(−z)
/// − ln(1 − β)` (stable for any `z`; `1 − β ≥ 1 − β_max > 0` for `β_max < 1`).
///
/// # Shapes
/// `z` any shape → `(β, logit β)` of the same shape.
///
/// # Errors
/// [`ModelError::Candle`] on a tensor failure.
pub fn bounded_beta(z: &Tensor, beta_max: f64) -> Result<(Tensor, Tensor)> {
    let ln_beta = (crate::norm::softplus(&z.neg()?)?.neg()? + beta_max.ln())?;
    let beta = (candle_nn::ops::sigmoid(z)? * beta_max)?;
    let ln_one_minus = beta.affine(-1.0, 1.0)?.log()?;
    Ok((beta, (ln_beta - ln_one_minus)?))
}

/// `β = β_min + (β_max − β_min) · σ(z)` and its logit `ln β − ln(1 − β)`: a shortcut
/// probability that stays in the Newman-Watts regime `[β_min, β_max]` (`0 < β_min < β_max ≤ 1`;
/// with `β_max = 1` the logit is clamped at `1 − β ≥ 1e-7`).
///
/// # Shapes
/// `z` any shape → `(β, logit β)` of the same shape.
///
/// # Errors
/// [`ModelError::Candle`] on a tensor failure.
pub fn floored_beta(z: &Tensor, beta_min: f64, beta_max: f64) -> Result<(Tensor, Tensor)> {
    let beta = candle_nn::ops::sigmoid(z)?.affine(beta_max - beta_min, beta_min)?;
    let logit_beta = (beta.log()? - beta.affine(-1.0, 1.0)?.clamp(1e-7, 1.0)?.log()?)?;
    Ok((beta, logit_beta))
}

/// `x / ‖x‖₂` along the last axis (`‖x‖` floored at 1e-6).
fn unit_rows(x: &Tensor) -> Result<Tensor> {
    let norm = (x.sqr()?.sum_keepdim(D::Minus1)? + 1e-12)?.sqrt()?;
    Ok(x.broadcast_div(&norm)?)
}

/// `ln(p / (1 − p))` with `p` clamped to `[ε, 1 − ε]`.
fn logit(p: f32) -> f32 {
    let p = p.clamp(LOGIT_EPS, 1.0 - LOGIT_EPS);
    (p / (1.0 - p)).ln()
}

/// Read access for the fast twin (`fast/forming.rs`).
impl HypergraphForming {
    /// How `C` is computed, with its parameters.
    pub(crate) fn clustering_layers(&self) -> &ClusteringWeights {
        &self.clustering
    }

    /// `Π_α` and `Π_β`; `None` without the neuromodulator (ablations A, B, C).
    pub(crate) fn neuromodulators(&self) -> Option<(&Mlp2, &Mlp2)> {
        self.pi_alpha.as_ref().zip(self.pi_beta.as_ref())
    }
}
