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
//!
//! # Argoverse 1
//! Beside the devkit's metrics, [`SampleMetrics`] computes the Argoverse 1 leaderboard's
//! (argoverse-api, `argoverse/evaluation/eval_forecasting.py`,
//! `get_displacement_errors_and_miss_rate`, read at commit
//! `f886ac54fba9f06f8a7d109eb663c7f501b3aa8e`), which differ in every step:
//!
//! 1. modes are ranked by [`argoverse_rank_modes`]: probability descending, ties by index
//!    *ascending* (numpy's stable argsort of `−p`, the same on every platform);
//! 2. the first `min(k, M)` ranked modes are kept and their probabilities divided by their sum;
//! 3. among them the mode `b` of lowest FDE is chosen (a strict `<` scan in rank order: among
//!    equal FDEs the earlier-ranked mode);
//! 4. `minADE_k = ADE_b` (that mode's ADE, *not* the minimum ADE over the modes),
//!    `minFDE_k = FDE_b`;
//! 5. `b` misses when `FDE_b > threshold` (strict, the final step only; 2 m);
//! 6. `brier-minFDE_k = FDE_b + (1 − p̂_b)²`, `p̂_b` the renormalised probability, not clipped
//!    (argoverse-api's `LOW_PROB_THRESHOLD_FOR_METRICS = 0.05` only clips `−log p` in its
//!    p-minADE / p-minFDE, which are not computed here).
//!
//! Argoverse's ground truth has no mask; here ADE and FDE are over the valid steps as above,
//! which is argoverse-api run on the valid steps only (`scripts/argoverse_reference.py`).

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

/// Mode indices ranked as argoverse-api ranks them: by probability descending, ties by index
/// *ascending* (`np.argsort([-p for p in probs], kind="stable")`: a stable sort, so the earlier
/// of two equally probable modes comes first, unlike [`rank_modes`]). Probabilities must not be
/// NaN (validated by [`validate`]); `-0.0` and `0.0` tie.
pub fn argoverse_rank_modes(probs: &[f64]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..probs.len()).collect();
    // `sort_by` is stable: equal probabilities keep their index order.
    order.sort_by(|&a, &b| {
        probs[b]
            .partial_cmp(&probs[a])
            .unwrap_or(std::cmp::Ordering::Equal)
    });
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
    /// The Argoverse ranking ([`argoverse_rank_modes`]) in terms of the ranks above:
    /// `argoverse_order[r]` is the index into `errors` / `probs` of the mode of Argoverse rank
    /// `r`.
    pub argoverse_order: Vec<usize>,
}

/// The mode that argoverse-api scores at one k ([`SampleMetrics::argoverse_choice`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArgoverseChoice {
    /// The mode's index in the input list of modes.
    pub mode: usize,
    /// Its errors.
    pub errors: ModeErrors,
    /// Its probability after the kept probabilities are divided by their sum (0 when they sum
    /// to 0, which [`validate`] rules out).
    pub prob: f64,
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
        let mut rank_of = vec![0; order.len()];
        for (r, &m) in order.iter().enumerate() {
            rank_of[m] = r;
        }
        let argoverse_order = argoverse_rank_modes(&probs)
            .into_iter()
            .map(|m| rank_of[m])
            .collect();
        Ok(Some(Self {
            probs: order.iter().map(|&m| probs[m]).collect(),
            order,
            argoverse_order,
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

    /// The mode argoverse-api scores at `k` (module docs, "Argoverse 1"): of the first
    /// `min(k, M)` modes in [`argoverse_rank_modes`] order (`k = 0` acts as 1), the first of
    /// lowest FDE, with its probability renormalised over those modes.
    pub fn argoverse_choice(&self, k: usize) -> ArgoverseChoice {
        let kept = &self.argoverse_order[..k.clamp(1, self.argoverse_order.len())];
        let total: f64 = kept.iter().map(|&r| self.probs[r]).sum();
        let mut best = kept[0];
        for &r in kept {
            if self.errors[r].fde < self.errors[best].fde {
                best = r;
            }
        }
        ArgoverseChoice {
            mode: self.order[best],
            errors: self.errors[best],
            prob: if total > 0.0 {
                self.probs[best] / total
            } else {
                0.0
            },
        }
    }

    /// Argoverse 1 `minADE_k`: the ADE of the lowest-FDE mode among the `k` most probable
    /// ([`SampleMetrics::argoverse_choice`]), not the minimum ADE.
    pub fn argoverse_min_ade(&self, k: usize) -> f64 {
        self.argoverse_choice(k).errors.ade
    }

    /// Argoverse 1 `minFDE_k`: the lowest FDE among the `k` most probable modes.
    pub fn argoverse_min_fde(&self, k: usize) -> f64 {
        self.argoverse_choice(k).errors.fde
    }

    /// Argoverse 1 miss at `k`: `minFDE_k > threshold` (strict; the final step only).
    pub fn argoverse_miss(&self, k: usize, threshold: f64) -> bool {
        self.argoverse_min_fde(k) > threshold
    }

    /// Argoverse 1 `brier-minFDE_k = FDE_b + (1 − p̂_b)²`, `b` the chosen mode and `p̂_b` its
    /// probability renormalised over the `k` most probable modes (no clipping).
    pub fn argoverse_brier_min_fde(&self, k: usize) -> f64 {
        let c = self.argoverse_choice(k);
        c.errors.fde + (1.0 - c.prob) * (1.0 - c.prob)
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
    fn argoverse_ties_rank_the_earlier_mode_first() {
        assert_eq!(argoverse_rank_modes(&[0.5, 0.5]), [0, 1]);
        assert_eq!(argoverse_rank_modes(&[0.25, 0.5, 0.25]), [1, 0, 2]);
        assert_eq!(argoverse_rank_modes(&[0.1, 0.6, 0.3]), [1, 2, 0]);
        assert_eq!(argoverse_rank_modes(&[0.0, -0.0, 0.2]), [2, 0, 1]);
    }

    /// By hand: gt (1, 0), (2, 0). Mode 0 (p 0.2): errors 0, 3 (ADE 1.5, FDE 3); mode 1
    /// (p 0.6): errors 1, 1 (ADE 1, FDE 1); mode 2 (p 0.2): errors 0.5, 0.5. Argoverse order
    /// 1, 0, 2 (the tie 0 / 2 by index). k = 1: mode 1, p̂ = 1, brier = 1. k = 2: modes 1, 0;
    /// mode 1 (FDE 1 < 3), p̂ = 0.6 / 0.8 = 0.75, brier = 1 + 0.0625. k = 3: mode 2 (FDE 0.5),
    /// p̂ = 0.2, minADE 0.5. (The devkit ranks mode 2 before mode 0, the later of the tie.)
    #[test]
    fn argoverse_metrics_by_hand() {
        let gt = [Some([1.0, 0.0]), Some([2.0, 0.0])];
        let modes = [
            Mode::new(0.2, vec![[1.0, 0.0], [2.0, 3.0]]),
            Mode::new(0.6, vec![[1.0, 1.0], [2.0, 1.0]]),
            Mode::new(0.2, vec![[1.0, 0.5], [2.0, -0.5]]),
        ];
        let s = SampleMetrics::compute(&gt, &modes).unwrap().unwrap();
        let c1 = s.argoverse_choice(1);
        assert_eq!((c1.mode, c1.prob), (1, 1.0));
        assert_eq!(s.argoverse_brier_min_fde(1), 1.0);
        let c2 = s.argoverse_choice(2);
        assert_eq!(c2.mode, 1);
        assert!((c2.prob - 0.75).abs() < 1e-15);
        assert_eq!(s.argoverse_min_ade(2), 1.0);
        assert!((s.argoverse_brier_min_fde(2) - 1.0625).abs() < 1e-15);
        assert_eq!(s.min_ade(2), 0.5, "the devkit's top 2 are modes 1 and 2");
        let c3 = s.argoverse_choice(3);
        assert_eq!(c3.mode, 2);
        assert!((c3.prob - 0.2).abs() < 1e-15);
        assert_eq!(s.argoverse_min_ade(3), 0.5);
        assert_eq!(s.argoverse_min_fde(3), 0.5);
        assert_eq!(s.argoverse_choice(0), c1, "k = 0 acts as 1");
        assert_eq!(s.argoverse_choice(10), c3, "k is capped at M");
        // Strict miss: an FDE of 1 misses at a threshold below 1 only.
        assert!(!s.argoverse_miss(1, 1.0));
        assert!(s.argoverse_miss(1, 1.0 - 1e-12));
    }

    /// minADE_k is the chosen mode's ADE: a mode of better ADE but worse FDE is not used.
    #[test]
    fn argoverse_min_ade_is_the_lowest_fde_modes_ade() {
        let gt = [Some([1.0, 0.0]), Some([2.0, 0.0])];
        let modes = [
            Mode::new(0.5, vec![[1.0, 0.0], [2.0, 1.0]]), // ADE 0.5, FDE 1
            Mode::new(0.5, vec![[1.0, 3.0], [2.0, 0.5]]), // ADE 1.75, FDE 0.5
        ];
        let s = SampleMetrics::compute(&gt, &modes).unwrap().unwrap();
        assert_eq!(s.argoverse_min_ade(2), 1.75);
        assert_eq!(
            s.min_ade(2),
            0.5,
            "the devkit's minADE is the minimum over modes"
        );
        // Equal probabilities: Argoverse keeps mode 0 at k = 1, the devkit mode 1.
        assert_eq!(s.argoverse_min_fde(1), 1.0);
        assert_eq!(s.min_fde(1), 0.5);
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
