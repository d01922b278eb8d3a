//! The training loss: winner-takes-all Laplace negative log-likelihood plus the
//! cross-entropy of the mode probabilities towards the winner (or a soft target by distance).
//!
//! Paper: *Multi-modal Predictor* and *Problem Formulation* (Laplace parameters per mode and
//! step, mode probabilities `P_i`); the paper does not state its loss, this is the standard
//! one for such predictors (a design decision).
//!
//! Per sample with future `y [t_f, 2]` and mask `m [t_f]`, `n = Σ_t m_t`:
//! 1. `ADE_k = (1/n) Σ_t m_t ‖μ_{k,t} − y_t‖₂`; the winner `k* = argmin_k ADE_k` (no gradient
//!    flows through the choice; ties go to the lowest index);
//! 2. `NLL = (1/n) Σ_t m_t Σ_{c∈{x,y}} [ln(2 b_{k*,t,c}) + |y_{t,c} − μ_{k*,t,c}| / b_{k*,t,c}]`,
//!    the negative log-likelihood of the two independent Laplace coordinates, averaged over
//!    the valid steps;
//! 3. `CE = −Σ_k q_k log_softmax(logits)_k` (stable: computed from logits, not from `P`)
//!    towards the target distribution `q` of [`NestLoss::mode_target`]: one-hot on `k*`
//!    ([`ModeTarget::Winner`], `CE = −log P_{k*}`), or by distance,
//!    `q_k = softmax_k(−ADE_k / T)` ([`ModeTarget::Distance`], detached like the winner);
//!    with a central mode mass `β > 0` ([`NestLoss::central_mode_mass`]) the target becomes
//!    `(1 − β) q + β e_0`, a fixed share on generator 0, so that with `β ≥ 1/2` the central
//!    mode is the most probable one (`k = 1` reads the regression head).
//!
//! Central mode ([`NestLoss::central_mode_weight`] `w_c > 0`): step 2 adds `w_c · NLL_0`, the
//! NLL of generator 0 on every sample (its weight is then `w_c` plus its winner-takes-all
//! weight): one mode trained as a regression head.
//!
//! Relaxed winner-takes-all ([`NestLoss::wta_epsilon`] `ε > 0`, Rupprecht et al., ICCV 2017):
//! step 2 becomes `NLL = (1 − ε) NLL_{k*} + ε/(K − 1) Σ_{k ≠ k*} NLL_k`, so a generator that
//! never wins is still pulled towards the data instead of staying at its random initial
//! output (`K = 1`: the winner's alone).
//!
//! Batch values are the means over samples that have at least one valid future step (samples
//! without any contribute nothing); `total = NLL + ce_weight · CE` (+ the size prior's
//! `weight ·` [`membership_prior`], added by [`crate::NestModel::loss`], which has the
//! hypergraph).
//!
//! **Hyperedge-size prior** ([`membership_prior`]): for each sample `b` with `n_b ≥ 2` valid
//! agents and each hyperedge `j`, the expected fraction of the sample's agents in the
//! hyperedge `m_bj = (1/n_b) Σ_i p_bij` of the definite memberships `p = [C ≥ α]` (with the
//! straight-through gradient of `σ((C − α)/T)`, [`crate::Hypergraph::membership`]); the size
//! term is the mean of `(m_bj − ρ)²` over those samples and hyperedges: a prior on group size
//! (as NRI's edge prior, but on the size, so single memberships stay 0 or 1), that keeps the
//! `α` threshold from admitting everyone. The coverage term is the mean over the valid agents
//! of those samples of `max(0, 1 − Σ_j p_bij)²`: every agent should belong to at least one
//! group, the target included (whose groups are all the interaction the model sees with
//! [`crate::Readout::Target`]). The prior is the sum of the two terms. With
//! [`SizeTarget::Members`] `m` the target fraction is per sample, `ρ_b = min(m / n_b, 1)`: a
//! group of about `m` agents whatever the crowd (GroupNet's fixed group sizes, as a prior).
//!
//! # Shapes
//! `loc`, `scale [B, K, t_f, 2]`, `logits [B, K]`, `future [B, t_f, 2]`, `future_mask [B, t_f]`
//! → scalars `total`, `nll`, `ce`; `winner [B]` (u32), `min_ade [B]`.

use candle_core::{D, DType, Tensor};

use crate::config::{ModeTarget, NestConfig, SizePrior, SizeTarget};
use crate::error::Result;
use crate::norm::check_shape;
use crate::predictor::Prediction;

/// The loss and its parts.
#[derive(Debug, Clone)]
pub struct LossParts {
    /// Scalar `nll + ce_weight · ce`, the value to backpropagate.
    pub total: Tensor,
    /// Scalar Laplace NLL of the winning modes.
    pub nll: Tensor,
    /// Scalar cross-entropy of `P` towards the target distribution (the winning modes, or
    /// the distance target).
    pub ce: Tensor,
    /// `[B]` u32 index of each sample's winning mode (lowest `ADE`; the cross-entropy's target).
    pub winner: Tensor,
    /// `[B]` ADE of each sample's winning mode (0 for a sample without valid steps).
    pub min_ade: Tensor,
    /// Scalar hyperedge-size prior [`membership_prior`] (unweighted; 0 when it is off or the
    /// model has no hypergraph).
    pub prior: Tensor,
}

/// Winner-takes-all Laplace NLL + mode cross-entropy (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NestLoss {
    /// Weight of the cross-entropy term. Default 1.
    pub ce_weight: f64,
    /// `ε` of the relaxed winner-takes-all, in `[0, 1)`. Default 0 (hard WTA).
    pub wta_epsilon: f64,
    /// The hyperedge-size prior ([`membership_prior`]), added by [`crate::NestModel::loss`].
    /// Default `None` (off).
    pub size_prior: Option<SizePrior>,
    /// The cross-entropy's target over the modes. Default [`ModeTarget::Winner`].
    pub mode_target: ModeTarget,
    /// `w_c`, the weight of generator 0's NLL on every sample (the central mode), `>= 0`.
    /// Default 0 (off).
    pub central_mode_weight: f64,
    /// `β`, the share of the cross-entropy's target on generator 0, in `[0, 1]`. Default 0.
    pub central_mode_mass: f64,
}

impl Default for NestLoss {
    fn default() -> Self {
        NestLoss {
            ce_weight: 1.0,
            wta_epsilon: 0.0,
            size_prior: None,
            mode_target: ModeTarget::Winner,
            central_mode_weight: 0.0,
            central_mode_mass: 0.0,
        }
    }
}

impl NestLoss {
    /// The loss a model of `cfg` is trained with: [`NestConfig::wta_epsilon`],
    /// [`NestConfig::size_prior`], [`NestConfig::mode_target`],
    /// [`NestConfig::central_mode_weight`], [`NestConfig::central_mode_mass`], `ce_weight` 1.
    pub fn for_config(cfg: &NestConfig) -> Self {
        NestLoss {
            ce_weight: 1.0,
            wta_epsilon: cfg.wta_epsilon,
            size_prior: cfg.size_prior,
            mode_target: cfg.mode_target,
            central_mode_weight: cfg.central_mode_weight,
            central_mode_mass: cfg.central_mode_mass,
        }
    }

    /// The loss of `prediction` against the target futures.
    ///
    /// # Shapes
    /// `future [B, t_f, 2]`, `future_mask [B, t_f]` (f32, 1 = annotated); shapes of
    /// `prediction` as [`Prediction`].
    ///
    /// # Errors
    /// [`crate::ModelError::Shape`] when shapes disagree; [`crate::ModelError::Candle`]
    /// otherwise.
    pub fn forward(
        &self,
        prediction: &Prediction,
        future: &Tensor,
        future_mask: &Tensor,
    ) -> Result<LossParts> {
        self.forward_normed(prediction, future, future_mask, None)
    }

    /// [`NestLoss::forward`] with the batch means taken over `norm.samples` samples instead of
    /// this batch's own count: the shard of a batch whose [`LossNorm`] is `norm` then gives
    /// its share of the whole batch's loss, and the shards' losses (and gradients) add up to
    /// the batch's.
    ///
    /// # Shapes
    /// As [`NestLoss::forward`].
    ///
    /// # Errors
    /// As [`NestLoss::forward`].
    pub fn forward_normed(
        &self,
        prediction: &Prediction,
        future: &Tensor,
        future_mask: &Tensor,
        norm: Option<&LossNorm>,
    ) -> Result<LossParts> {
        let (b, k, tf, _) = prediction.loc.dims4()?;
        check_shape(
            &prediction.scale,
            "scale",
            "[B, K, t_f, 2]",
            &[Some(b), Some(k), Some(tf), Some(2)],
        )?;
        check_shape(&prediction.logits, "logits", "[B, K]", &[Some(b), Some(k)])?;
        check_shape(
            future,
            "future",
            "[B, t_f, 2]",
            &[Some(b), Some(tf), Some(2)],
        )?;
        check_shape(future_mask, "future_mask", "[B, t_f]", &[Some(b), Some(tf)])?;

        let mask = future_mask.reshape((b, 1, tf))?; // [B, 1, T]
        let count = future_mask.sum_keepdim(1)?; // [B, 1]
        let has = count.gt(0.0)?.to_dtype(future.dtype())?.squeeze(1)?; // [B]
        let denom = count.clamp(1.0, f64::MAX)?; // [B, 1]
        // Values at masked steps are replaced by 0, so even NaN there changes nothing.
        let keep = future_mask
            .gt(0.5)?
            .unsqueeze(2)?
            .broadcast_as((b, tf, 2))?;
        let future = keep.where_cond(future, &future.zeros_like()?)?;
        let y = future.unsqueeze(1)?; // [B, 1, T, 2]
        let diff = prediction.loc.broadcast_sub(&y)?; // [B, K, T, 2]

        // 1. Winner by ADE (masked steps ignored; the distance is detached from the graph).
        let dist = diff.detach().sqr()?.sum(D::Minus1)?.sqrt()?; // [B, K, T]
        let ade = dist.broadcast_mul(&mask)?.sum(2)?.broadcast_div(&denom)?; // [B, K]
        let winner = ade.argmin_keepdim(1)?; // [B, 1] u32
        let modes = Tensor::arange(0u32, k as u32, future.device())?.reshape((1, k))?;
        let one_hot = modes.broadcast_eq(&winner)?.to_dtype(future.dtype())?; // [B, K]
        let min_ade = (&ade * &one_hot)?.sum(1)?;
        // 2. Laplace NLL per mode, then the winner's.
        let scale = &prediction.scale;
        let per_coord = ((scale * 2.0)?.log()? + diff.abs()?.div(scale)?)?; // [B, K, T, 2]
        let per_step = per_coord.sum(D::Minus1)?.broadcast_mul(&mask)?; // [B, K, T]
        let nll_modes = per_step.sum(2)?.broadcast_div(&denom)?; // [B, K]
        let nll_b = if self.wta_epsilon > 0.0 && k > 1 {
            let eps = self.wta_epsilon;
            let others = one_hot.affine(-1.0, 1.0)?; // [B, K]
            let w = ((&one_hot * (1.0 - eps))? + (others * (eps / (k - 1) as f64))?)?;
            (&nll_modes * w)?.sum(1)?
        } else {
            (&nll_modes * &one_hot)?.sum(1)? // [B]
        };
        let nll_b = if self.central_mode_weight > 0.0 {
            let central = nll_modes.narrow(1, 0, 1)?.squeeze(1)?; // [B]
            (nll_b + (central * self.central_mode_weight)?)?
        } else {
            nll_b
        };

        // 3. Cross-entropy towards the target distribution over the modes.
        let target = match self.mode_target {
            ModeTarget::Winner => one_hot,
            ModeTarget::Distance { temperature } => {
                candle_nn::ops::softmax(&ade.affine(-1.0 / temperature, 0.0)?, D::Minus1)?
            }
        }; // [B, K], rows sum to 1, no gradient (`ade` is detached)
        let beta = self.central_mode_mass;
        let target = if beta > 0.0 {
            let e0 = modes.eq(0u32)?.to_dtype(future.dtype())?; // [1, K]
            (target * (1.0 - beta))?.broadcast_add(&(e0 * beta)?)?
        } else {
            target
        };
        let log_p = candle_nn::ops::log_softmax(&prediction.logits, D::Minus1)?;
        let ce_b = (log_p * &target)?.sum(1)?.neg()?; // [B]

        let (nll, ce) = match norm {
            None => {
                let n_samples = has.sum_all()?.clamp(1.0, f64::MAX)?;
                (
                    (&nll_b * &has)?.sum_all()?.div(&n_samples)?,
                    (ce_b * &has)?.sum_all()?.div(&n_samples)?,
                )
            }
            Some(norm) => {
                let inv = 1.0 / norm.samples.max(1.0);
                (
                    (&nll_b * &has)?.sum_all()?.affine(inv, 0.0)?,
                    (ce_b * &has)?.sum_all()?.affine(inv, 0.0)?,
                )
            }
        };
        let total = (&nll + (&ce * self.ce_weight)?)?;
        Ok(LossParts {
            total,
            nll,
            ce,
            winner: winner.squeeze(1)?.to_dtype(DType::U32)?,
            min_ade,
            prior: Tensor::zeros((), future.dtype(), future.device())?,
        })
    }
}

/// The hyperedge-size prior: the mean over samples with at least two valid agents and over
/// hyperedges of `(m_bj − ρ_b)²`, `m_bj = Σ_i p_bij / n_b` and `ρ_b` the `target`'s fraction
/// of sample `b`'s agents, plus the mean over those samples' valid agents of
/// `max(0, 1 − Σ_j p_bij)²` (see the module docs). With `norm`, the two means are over
/// `norm`'s cells and agents instead of this batch's own (a shard's share of a larger batch,
/// see [`NestLoss::forward_normed`]).
///
/// # Shapes
/// `membership [B, N, s]` (soft memberships, 0 on padded rows), `agent_valid [B, N]` (f32,
/// 1 = real) → scalar (0 when no sample has two valid agents).
///
/// # Errors
/// [`crate::ModelError::Shape`] when shapes disagree; [`crate::ModelError::Candle`] otherwise.
pub fn membership_prior(
    membership: &Tensor,
    agent_valid: &Tensor,
    target: SizeTarget,
    norm: Option<&LossNorm>,
) -> Result<Tensor> {
    let (b, n, s) = membership.dims3()?;
    check_shape(agent_valid, "agent_valid", "[B, N]", &[Some(b), Some(n)])?;
    let valid = agent_valid.to_dtype(membership.dtype())?;
    let count = valid.sum_keepdim(1)?; // [B, 1]
    let eligible = count.ge(2.0)?.to_dtype(membership.dtype())?; // [B, 1]
    let p = membership.broadcast_mul(&valid.unsqueeze(2)?)?; // [B, N, s], 0 on padded rows
    let count1 = count.clamp(1.0, f64::MAX)?;
    let m = p.sum(1)?.broadcast_div(&count1)?; // [B, s]
    let rho = match target {
        SizeTarget::Fraction(rho) => count1.ones_like()?.affine(rho, 0.0)?, // [B, 1]
        SizeTarget::Members(k) => count1.recip()?.affine(k, 0.0)?.clamp(0.0, 1.0)?,
    };
    let sq = m.broadcast_sub(&rho)?.sqr()?.broadcast_mul(&eligible)?; // [B, s]
    let agents = valid.broadcast_mul(&eligible)?; // [B, N]
    let uncovered = p.sum(2)?.affine(-1.0, 1.0)?.relu()?.sqr()?.mul(&agents)?; // [B, N]
    let (size, coverage) = match norm {
        None => {
            let cells = (eligible.sum_all()? * s as f64)?.clamp(1.0, f64::MAX)?;
            (
                sq.sum_all()?.div(&cells)?,
                uncovered
                    .sum_all()?
                    .div(&agents.sum_all()?.clamp(1.0, f64::MAX)?)?,
            )
        }
        Some(norm) => (
            sq.sum_all()?.affine(1.0 / norm.cells.max(1.0), 0.0)?,
            uncovered
                .sum_all()?
                .affine(1.0 / norm.agents.max(1.0), 0.0)?,
        ),
    };
    Ok((size + coverage)?)
}

/// The denominators of a batch's loss: the samples with at least one annotated future step
/// (the NLL and cross-entropy means), and of the samples with at least two valid agents the
/// `(sample, hyperedge)` cells and the valid agents (the two means of the size prior). They
/// add over the shards of a batch (`+`).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LossNorm {
    /// Samples with an annotated future step.
    pub samples: f64,
    /// `(sample, hyperedge)` pairs of the samples with at least two valid agents.
    pub cells: f64,
    /// Valid agents of the samples with at least two valid agents.
    pub agents: f64,
}

impl LossNorm {
    /// The denominators of `batch` for a model with `hyperedges` hyperedges.
    ///
    /// # Shapes
    /// Reads `future_mask [B, t_f]` and `agent_valid [B, N]`.
    ///
    /// # Errors
    /// [`crate::ModelError::Candle`] when the masks cannot be read.
    pub fn of(batch: &nest_data::Batch, hyperedges: usize) -> Result<Self> {
        let future: Vec<Vec<f32>> = batch.future_mask.to_dtype(DType::F32)?.to_vec2()?;
        let valid: Vec<Vec<f32>> = batch.agent_valid.to_dtype(DType::F32)?.to_vec2()?;
        let samples = future
            .iter()
            .filter(|row| row.iter().sum::<f32>() > 0.0)
            .count() as f64;
        let (mut cells, mut agents) = (0.0, 0.0);
        for row in &valid {
            let n = row.iter().sum::<f32>();
            if n >= 2.0 {
                cells += hyperedges as f64;
                agents += f64::from(n);
            }
        }
        Ok(LossNorm {
            samples,
            cells,
            agents,
        })
    }
}

/// The denominators of two shards together.
impl std::ops::Add for LossNorm {
    type Output = LossNorm;

    fn add(self, other: LossNorm) -> LossNorm {
        LossNorm {
            samples: self.samples + other.samples,
            cells: self.cells + other.cells,
            agents: self.agents + other.agents,
        }
    }
}
