//! Per-sample metrics with nuscenes-devkit semantics.
//!
//! A sample is a ground-truth future `gt` of `T` steps (each `Some([x, y])`, or `None` where the
//! annotation is missing) and `M` predicted [`Mode`]s of exactly `T` points each, in metres.
//! Only the *valid* steps `V = {t : gt[t] is Some}` count; a sample with `V` empty has no metric
//! and is excluded by the accumulators (and counted as excluded).
//!
//! With `e_m(t) = ‖xy_m(t) − gt(t)‖₂` the L2 error of mode `m` at step `t`:
//!
//! * `ADE_m = (1/|V|) Σ_{t∈V} e_m(t)`, the mean over valid steps;
//! * `FDE_m = e_m(t_last)`, `t_last = max V`, the error at the *last valid* step (not at `T − 1`
//!   when that step is masked);
//! * `MAX_m = max_{t∈V} e_m(t)`, and mode `m` *misses* when `MAX_m ≥ threshold` (2 m; the devkit
//!   uses `>=`, so an error of exactly 2 m is a miss).
//!
//! With full ground truth these are exactly the devkit's `mean_distances`, `final_distances`
//! and `max_distances`; with a mask they equal the devkit run on the valid steps only.
//!
//! Modes are ranked by [`rank_modes`] (probability descending, the devkit's
//! `np.flip(p.argsort())`; ties: the mode with the higher index first). `metric@k` is the minimum
//! over the first `min(k, M)` ranked modes.

use serde::{Deserialize, Serialize};

use crate::error::{EvalError, Result};

/// One predicted mode: a probability, `T` positions and optionally `T` Laplace scales.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Mode {
    /// Probability of the mode, in `[0, 1]`.
    pub prob: f64,
    /// Predicted positions, one per ground-truth step, metres.
    pub xy: Vec<[f64; 2]>,
    /// Laplace scales `[b_x, b_y]` per step (> 0), for the NLL; optional.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scale: Option<Vec<[f64; 2]>>,
    /// Index of the generator (decoder head) that produced the mode, for models with `K`
    /// generators; not scored (win rates per generator: [`crate::diagnose`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub generator: Option<usize>,
}

impl Mode {
    /// A mode without scales.
    pub fn new(prob: f64, xy: Vec<[f64; 2]>) -> Self {
        Self {
            prob,
            xy,
            scale: None,
            generator: None,
        }
    }
}

/// Mode indices ranked as the nuscenes-devkit ranks them: by probability descending, ties by
/// index descending.
///
/// The devkit computes `np.flip(probs.argsort())`. With numpy's portable sort (insertion sort
/// for up to 16 elements, hence stable) that is a stable ascending sort reversed, which puts
/// the *later* of two equally probable modes first; this function does exactly that. (numpy's
/// AVX-512 argsort and its introsort for more than 16 elements are not stable; see the README.)
/// Probabilities must not be NaN (validated by [`validate`]); `-0.0` and `0.0` tie, as in numpy.
pub fn rank_modes(probs: &[f64]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..probs.len()).collect();
    order.sort_by(|&a, &b| {
        probs[a]
            .partial_cmp(&probs[b])
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    order.reverse();
    order
}

fn finite_point(p: [f64; 2]) -> bool {
    p[0].is_finite() && p[1].is_finite()
}

/// Checks a sample: at least one mode, every mode of `gt.len()` finite points, probabilities
/// finite in `[0, 1]` with a positive sum, scales (all modes or none) finite and `> 0`.
pub fn validate(gt: &[Option<[f64; 2]>], modes: &[Mode]) -> Result<()> {
    if modes.is_empty() {
        return Err(EvalError::Invalid("no modes".into()));
    }
    if let Some(t) = gt.iter().position(|p| p.is_some_and(|p| !finite_point(p))) {
        return Err(EvalError::Invalid(format!("gt[{t}] is not finite")));
    }
    let with_scales = modes.iter().filter(|m| m.scale.is_some()).count();
    if with_scales != 0 && with_scales != modes.len() {
        return Err(EvalError::Invalid(format!(
            "{with_scales} of {} modes have scales: give them on all modes or none",
            modes.len()
        )));
    }
    let mut total = 0.0;
    for (m, mode) in modes.iter().enumerate() {
        if !mode.prob.is_finite() {
            return Err(EvalError::Invalid(format!(
                "mode {m}: prob {} is not finite",
                mode.prob
            )));
        }
        if mode.prob < 0.0 {
            return Err(EvalError::Invalid(format!(
                "mode {m}: prob {} is negative",
                mode.prob
            )));
        }
        if mode.prob > 1.0 {
            return Err(EvalError::Invalid(format!(
                "mode {m}: prob {} is above 1",
                mode.prob
            )));
        }
        total += mode.prob;
        if mode.xy.len() != gt.len() {
            return Err(EvalError::Shape(format!(
                "mode {m} has {} points but gt has {} steps",
                mode.xy.len(),
                gt.len()
            )));
        }
        if let Some(t) = mode.xy.iter().position(|&p| !finite_point(p)) {
            return Err(EvalError::Invalid(format!(
                "mode {m}: xy[{t}] is not finite"
            )));
        }
        if let Some(scale) = &mode.scale {
            if scale.len() != gt.len() {
                return Err(EvalError::Shape(format!(
                    "mode {m} has {} scales but gt has {} steps",
                    scale.len(),
                    gt.len()
                )));
            }
            if let Some(t) = scale
                .iter()
                .position(|&b| !finite_point(b) || b[0] <= 0.0 || b[1] <= 0.0)
            {
                return Err(EvalError::Invalid(format!(
                    "mode {m}: scale[{t}] = {:?} must be finite and > 0",
                    scale[t]
                )));
            }
        }
    }
    if total <= 0.0 {
        return Err(EvalError::Invalid("the probabilities sum to 0".into()));
    }
    Ok(())
}

/// Displacement errors of one mode over the valid steps.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ModeErrors {
    /// `ADE = (1/|V|) Σ_{t∈V} ‖xy(t) − gt(t)‖₂`.
    pub ade: f64,
    /// `FDE = ‖xy(t_last) − gt(t_last)‖₂`, `t_last` the last valid step.
    pub fde: f64,
    /// `MAX = max_{t∈V} ‖xy(t) − gt(t)‖₂` (a miss when `>=` the threshold).
    pub max: f64,
}

/// [`ModeErrors`] of `xy` against `gt`; `None` when no step is valid. `xy.len()` must equal
/// `gt.len()` (extra points are ignored, missing ones end the comparison).
pub fn mode_errors(gt: &[Option<[f64; 2]>], xy: &[[f64; 2]]) -> Option<ModeErrors> {
    let (mut sum, mut count, mut last, mut max) = (0.0, 0usize, 0.0, f64::NEG_INFINITY);
    for (g, p) in gt.iter().zip(xy) {
        if let Some(g) = g {
            let e = l2(*p, *g);
            sum += e;
            count += 1;
            last = e;
            max = max.max(e);
        }
    }
    (count > 0).then(|| ModeErrors {
        ade: sum / count as f64,
        fde: last,
        max,
    })
}

/// `‖a − b‖₂` computed as numpy's `linalg.norm` does for 2-vectors: `sqrt(dx² + dy²)`.
fn l2(a: [f64; 2], b: [f64; 2]) -> f64 {
    sq(a, b).sqrt()
}

fn sq(a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (a[0] - b[0], a[1] - b[1]);
    dx * dx + dy * dy
}

/// Negative log-likelihood of the ground truth under a Laplace mixture.
///
/// Mode `m` models every valid step `t` and both coordinates independently with Laplace
/// densities `f(v | μ, b) = exp(−|v − μ| / b) / (2b)`; the mixture weights are the probabilities
/// normalised to sum 1, `w_m = p_m / Σ_j p_j`:
///
/// `NLL = −log Σ_m w_m Π_{t∈V} f(x_t | μx_m(t), bx_m(t)) f(y_t | μy_m(t), by_m(t))`
///
/// evaluated with logsumexp (modes with `p_m = 0` drop out). `None` when the modes carry no
/// scales or no step is valid. Call [`validate`] first.
pub fn laplace_mixture_nll(gt: &[Option<[f64; 2]>], modes: &[Mode]) -> Option<f64> {
    let total: f64 = modes.iter().map(|m| m.prob).sum();
    let mut terms = Vec::with_capacity(modes.len());
    let mut any_valid = false;
    for mode in modes {
        let scale = mode.scale.as_ref()?;
        if mode.prob <= 0.0 {
            continue;
        }
        let mut ll = (mode.prob / total).ln();
        for ((g, p), b) in gt.iter().zip(&mode.xy).zip(scale) {
            if let Some(g) = g {
                any_valid = true;
                for d in 0..2 {
                    ll -= (2.0 * b[d]).ln() + (g[d] - p[d]).abs() / b[d];
                }
            }
        }
        terms.push(ll);
    }
    if !any_valid {
        return None;
    }
    let max = terms.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if !max.is_finite() {
        return Some(-max);
    }
    let sum: f64 = terms.iter().map(|&l| (l - max).exp()).sum();
    Some(-(max + sum.ln()))
}

/// Everything the accumulators need from one sample, with the modes in ranked order.
#[derive(Debug, Clone, PartialEq)]
pub struct SampleMetrics {
    /// `order[r]` is the index of the mode of rank `r` ([`rank_modes`]).
    pub order: Vec<usize>,
    /// Errors of the mode of rank `r`, `errors[r]`.
    pub errors: Vec<ModeErrors>,
    /// Probability of the mode of rank `r`.
    pub probs: Vec<f64>,
    /// Squared L2 error of the rank-0 (most probable) mode at every horizon step, `None` where
    /// the ground truth is masked (the RMSE numerator).
    pub top1_sq: Vec<Option<f64>>,
    /// [`laplace_mixture_nll`], when the modes carry scales.
    pub nll: Option<f64>,
}

impl SampleMetrics {
    /// Validates the sample and computes its metrics; `Ok(None)` when no ground-truth step is
    /// valid (the sample is excluded).
    pub fn compute(gt: &[Option<[f64; 2]>], modes: &[Mode]) -> Result<Option<Self>> {
        validate(gt, modes)?;
        let probs: Vec<f64> = modes.iter().map(|m| m.prob).collect();
        let order = rank_modes(&probs);
        let mut errors = Vec::with_capacity(modes.len());
        for &m in &order {
            match mode_errors(gt, &modes[m].xy) {
                Some(e) => errors.push(e),
                None => return Ok(None),
            }
        }
        let top = &modes[order[0]].xy;
        let top1_sq = gt
            .iter()
            .zip(top)
            .map(|(g, p)| g.map(|g| sq(*p, g)))
            .collect();
        Ok(Some(Self {
            probs: order.iter().map(|&m| probs[m]).collect(),
            order,
            errors,
            top1_sq,
            nll: laplace_mixture_nll(gt, modes),
        }))
    }

    /// Number of modes.
    pub fn modes(&self) -> usize {
        self.errors.len()
    }

    fn first(&self, k: usize) -> &[ModeErrors] {
        &self.errors[..k.clamp(1, self.errors.len())]
    }

    /// `minADE_k = min_{r < min(k, M)} ADE_r` over the ranked modes (`k = 0` acts as 1).
    pub fn min_ade(&self, k: usize) -> f64 {
        self.first(k)
            .iter()
            .map(|e| e.ade)
            .fold(f64::INFINITY, f64::min)
    }

    /// `minFDE_k = min_{r < min(k, M)} FDE_r` over the ranked modes (`k = 0` acts as 1).
    pub fn min_fde(&self, k: usize) -> f64 {
        self.first(k)
            .iter()
            .map(|e| e.fde)
            .fold(f64::INFINITY, f64::min)
    }

    /// Miss at k: every one of the first `min(k, M)` ranked modes has `MAX_r >= threshold`.
    pub fn miss(&self, k: usize, threshold: f64) -> bool {
        self.first(k).iter().all(|e| e.max >= threshold)
    }

    /// `brier-minFDE = FDE_b + (1 − p_b)²` over all `M` modes, `b` the mode of lowest FDE (the
    /// first in rank order among equal FDEs), `p_b` its probability as given (not renormalised,
    /// Argoverse 2's `compute_brier_fde(..., normalize=False)`).
    pub fn brier_min_fde(&self) -> f64 {
        let mut best = 0;
        for (r, e) in self.errors.iter().enumerate() {
            if e.fde < self.errors[best].fde {
                best = r;
            }
        }
        let p = self.probs[best];
        self.errors[best].fde + (1.0 - p) * (1.0 - p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ties_rank_the_later_mode_first() {
        assert_eq!(rank_modes(&[0.5, 0.5]), [1, 0]);
        assert_eq!(rank_modes(&[0.25, 0.5, 0.25]), [1, 2, 0]);
        assert_eq!(rank_modes(&[0.1, 0.6, 0.3]), [1, 2, 0]);
        assert_eq!(rank_modes(&[0.0, -0.0, 0.2]), [2, 1, 0]);
    }

    #[test]
    fn masked_steps_do_not_count() {
        let gt = [Some([0.0, 0.0]), None, Some([1.0, 0.0]), None];
        let xy = [[0.0, 3.0], [100.0, 100.0], [1.0, 1.0], [50.0, 0.0]];
        let e = mode_errors(&gt, &xy).unwrap();
        assert_eq!(e.ade, 2.0);
        assert_eq!(e.fde, 1.0);
        assert_eq!(e.max, 3.0);
        assert!(mode_errors(&[None, None], &xy[..2]).is_none());
    }

    #[test]
    fn miss_threshold_is_inclusive() {
        let gt = [Some([0.0, 0.0])];
        let s = SampleMetrics::compute(&gt, &[Mode::new(1.0, vec![[2.0, 0.0]])])
            .unwrap()
            .unwrap();
        assert!(s.miss(1, 2.0));
        assert!(!s.miss(1, 2.0 + 1e-12));
    }

    #[test]
    fn invalid_samples_are_rejected() {
        let gt = [Some([0.0, 0.0]), Some([1.0, 0.0])];
        let ok = vec![[0.0, 0.0], [1.0, 0.0]];
        let bad = |modes: &[Mode]| SampleMetrics::compute(&gt, modes).unwrap_err().to_string();
        assert!(bad(&[]).contains("no modes"));
        assert!(bad(&[Mode::new(-0.1, ok.clone())]).contains("negative"));
        assert!(bad(&[Mode::new(f64::NAN, ok.clone())]).contains("not finite"));
        assert!(bad(&[Mode::new(0.5, vec![[0.0, 0.0]])]).contains("1 points but gt has 2"));
        assert!(bad(&[Mode::new(0.5, vec![[0.0, f64::NAN], [0.0, 0.0]])]).contains("xy[0]"));
        assert!(bad(&[Mode::new(0.0, ok.clone())]).contains("sum to 0"));
        let mut scaled = Mode::new(0.5, ok.clone());
        scaled.scale = Some(vec![[1.0, 1.0], [0.0, 1.0]]);
        assert!(bad(&[scaled.clone()]).contains("scale[1]"));
        scaled.scale = Some(vec![[1.0, 1.0]; 2]);
        assert!(bad(&[scaled, Mode::new(0.5, ok)]).contains("1 of 2 modes have scales"));
    }

    #[test]
    fn single_laplace_nll_is_the_closed_form() {
        let gt = [Some([1.0, -2.0])];
        let mode = Mode {
            prob: 1.0,
            xy: vec![[0.0, 0.0]],
            scale: Some(vec![[0.5, 2.0]]),
            generator: None,
        };
        let nll = laplace_mixture_nll(&gt, &[mode]).unwrap();
        let expected = (2.0f64 * 0.5).ln() + 1.0 / 0.5 + (2.0f64 * 2.0).ln() + 2.0 / 2.0;
        assert!((nll - expected).abs() < 1e-12);
    }
}
