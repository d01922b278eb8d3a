//! The map-free nearest-neighbour baseline of the Argoverse paper (Chang et al., "Argoverse: 3D
//! Tracking and Forecasting with Rich Maps", CVPR 2019, "NN"): the futures of the `k` training
//! trajectories whose observed parts look most like the query's.
//!
//! Every trajectory is compared in its own sample's target frame ([`nest_data::Frame2`]: origin
//! at the target's last observed position, x along its heading there), which nest-data's
//! samples already store; so the comparison does not depend on where the scene lies in the
//! world or how it is turned.
//!
//! * **Distance.** `d(q, j) = (1/|S|) Σ_{t∈S} ‖q_t − o_{j,t}‖₂` over the observed steps
//!   `S` valid in both the query `q` and the training trajectory `o_j` (steps aligned at the
//!   current one: both have `T_h` steps). A training trajectory with no step in common with the
//!   query is not a candidate for it (counted in [`Neighbours::incomparable`]). The current
//!   step is valid in every sample and lies at the origin in both, so it always counts (with
//!   an error of 0).
//! * **Training set.** A training sample whose future is masked at some step has no complete
//!   future to return: it is skipped and counted ([`BankReport::masked_future`]).
//! * **Order.** Neighbours by increasing distance, ties by training sample id, then by position
//!   in the training set (deterministic for any thread count).
//! * **Probabilities.** A softmax of `−d / τ` over the `k` returned neighbours,
//!   `p_j = exp(−(d_j − d_0) / τ) / Σ_i exp(−(d_i − d_0) / τ)`, with the temperature `τ`
//!   ([`NearestNeighbourOptions::temperature`], 1 m by default): a neighbour 1 m farther on
//!   average is `e` times less probable. The nearest neighbour has the highest probability, so
//!   it is the `k = 1` mode of both rankings; neighbours at exactly equal distance get equal
//!   probabilities and the metric's own tie rule orders them.
//! * **Cost.** `O(N · T_h)` per query for `N` training trajectories, queries in parallel
//!   (rayon), plus `O(N + k log k)` for the selection.
//!
//! # Shapes
//! Training samples: target observed `[T_h, 2]` (the sample's `features[.., 0..2]` with its
//! mask), future `[T_f, 2]`; a query: `[T_h]` optional local points; the prediction: `k` modes
//! of `T_f` world points.

use nest_data::sample::{FEAT_X, FEAT_Y};
use nest_data::{Batch, Sample};
use rayon::prelude::*;

use crate::error::{EvalError, Result};
use crate::metrics::Mode;
use crate::predictor::Predictor;

/// Options of [`NearestNeighbour`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NearestNeighbourOptions {
    /// Neighbours (modes) per query, `k >= 1` (6, the Argoverse leaderboard's).
    pub k: usize,
    /// Softmax temperature `τ` of the probabilities, metres (finite, > 0; 1 m).
    pub temperature: f64,
}

impl Default for NearestNeighbourOptions {
    fn default() -> Self {
        Self {
            k: 6,
            temperature: 1.0,
        }
    }
}

/// What the training set gave: how many samples were read and why some were skipped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BankReport {
    /// Training samples given.
    pub samples: usize,
    /// Training trajectories kept (searchable).
    pub kept: usize,
    /// Skipped: the future is masked at some step.
    pub masked_future: usize,
}

/// One neighbour of a query.
#[derive(Debug, Clone, PartialEq)]
pub struct Neighbour {
    /// Position of the training trajectory among the kept ones.
    pub index: usize,
    /// Its training sample id.
    pub id: String,
    /// Mean distance over the common valid observed steps, metres.
    pub distance: f64,
}

/// The neighbours of one query.
#[derive(Debug, Clone, PartialEq)]
pub struct Neighbours {
    /// At most `k`, nearest first (ties by id).
    pub nearest: Vec<Neighbour>,
    /// Training trajectories without an observed step valid in both (not candidates).
    pub incomparable: usize,
}

/// The nearest-neighbour predictor over a fixed set of training trajectories (module docs).
#[derive(Debug, Clone)]
pub struct NearestNeighbour {
    options: NearestNeighbourOptions,
    history: usize,
    horizon: usize,
    /// Kept training ids, in training order.
    ids: Vec<String>,
    /// `[N, T_h]` observed local points, `None` where masked.
    observed: Vec<Option<[f64; 2]>>,
    /// `[N, T_f]` local futures.
    futures: Vec<[f64; 2]>,
    report: BankReport,
}

fn finite(p: [f64; 2]) -> bool {
    p[0].is_finite() && p[1].is_finite()
}

impl NearestNeighbour {
    /// The predictor over the targets of `training` (each in its own target frame).
    ///
    /// # Errors
    /// [`EvalError::Config`] for `k = 0` or a temperature that is not finite and > 0, or when
    /// no training trajectory is left (none given, or every future masked);
    /// [`EvalError::Shape`] when the training samples differ in `T_h` or `T_f` or a sample's
    /// mask lengths disagree with its points; [`EvalError::Invalid`] for a non-finite point.
    pub fn new(training: &[Sample], options: NearestNeighbourOptions) -> Result<Self> {
        if options.k == 0 {
            return Err(EvalError::Config(
                "the nearest-neighbour baseline needs k >= 1".into(),
            ));
        }
        if !(options.temperature.is_finite() && options.temperature > 0.0) {
            return Err(EvalError::Config(format!(
                "the nearest-neighbour temperature must be finite and > 0, got {}",
                options.temperature
            )));
        }
        let first = training.first().ok_or_else(|| {
            EvalError::Config("the nearest-neighbour baseline needs training samples".into())
        })?;
        let (history, horizon) = (first.target().features.len(), first.future.len());
        let mut bank = Self {
            options,
            history,
            horizon,
            ids: Vec::new(),
            observed: Vec::new(),
            futures: Vec::new(),
            report: BankReport {
                samples: training.len(),
                kept: 0,
                masked_future: 0,
            },
        };
        for s in training {
            let target = s.target();
            if target.features.len() != history
                || target.mask.len() != history
                || s.future.len() != horizon
                || s.future_mask.len() != horizon
            {
                return Err(EvalError::Shape(format!(
                    "training sample {}: {} observed steps ({} flags) and {} future steps ({} \
                     flags), but the first sample has {history} and {horizon}",
                    s.id,
                    target.features.len(),
                    target.mask.len(),
                    s.future.len(),
                    s.future_mask.len()
                )));
            }
            if s.future_mask.iter().any(|&m| !m) {
                bank.report.masked_future += 1;
                continue;
            }
            let observed: Vec<Option<[f64; 2]>> = target
                .features
                .iter()
                .zip(&target.mask)
                .map(|(f, &m)| m.then(|| [f64::from(f[FEAT_X]), f64::from(f[FEAT_Y])]))
                .collect();
            let future: Vec<[f64; 2]> = s
                .future
                .iter()
                .map(|p| [f64::from(p[0]), f64::from(p[1])])
                .collect();
            if observed
                .iter()
                .flatten()
                .chain(&future)
                .any(|&p| !finite(p))
            {
                return Err(EvalError::Invalid(format!(
                    "training sample {}: a target position is not finite",
                    s.id
                )));
            }
            bank.ids.push(s.id.clone());
            bank.observed.extend(observed);
            bank.futures.extend(future);
        }
        bank.report.kept = bank.ids.len();
        if bank.ids.is_empty() {
            return Err(EvalError::Config(format!(
                "no training trajectory for the nearest-neighbour baseline: all {} training \
                 samples have a masked future step",
                training.len()
            )));
        }
        Ok(bank)
    }

    /// What the training set gave.
    pub fn report(&self) -> BankReport {
        self.report
    }

    /// The options.
    pub fn options(&self) -> NearestNeighbourOptions {
        self.options
    }

    /// `(T_h, T_f)` of the training trajectories.
    pub fn steps(&self) -> (usize, usize) {
        (self.history, self.horizon)
    }

    /// The `k` nearest training trajectories of a query given in its target frame.
    ///
    /// # Shapes
    /// `observed: [T_h]` local points, `None` where masked.
    ///
    /// # Errors
    /// [`EvalError::Shape`] when `observed` does not have `T_h` steps; [`EvalError::History`]
    /// when no step is valid, a point is not finite, or no training trajectory shares a valid
    /// step with it.
    pub fn neighbours(&self, observed: &[Option<[f64; 2]>]) -> Result<Neighbours> {
        if observed.len() != self.history {
            return Err(EvalError::Shape(format!(
                "the query has {} observed steps, the training trajectories {}",
                observed.len(),
                self.history
            )));
        }
        if observed.iter().flatten().any(|&p| !finite(p)) {
            return Err(EvalError::History(
                "an observed position is not finite".into(),
            ));
        }
        if observed.iter().all(Option::is_none) {
            return Err(EvalError::History("no valid observed position".into()));
        }
        let mut candidates: Vec<(f64, usize)> = Vec::with_capacity(self.ids.len());
        let mut incomparable = 0;
        for (j, train) in self.observed.chunks_exact(self.history).enumerate() {
            let (mut sum, mut n) = (0.0, 0usize);
            for (q, o) in observed.iter().zip(train) {
                if let (Some(q), Some(o)) = (q, o) {
                    sum += (q[0] - o[0]).hypot(q[1] - o[1]);
                    n += 1;
                }
            }
            if n == 0 {
                incomparable += 1;
            } else {
                candidates.push((sum / n as f64, j));
            }
        }
        if candidates.is_empty() {
            return Err(EvalError::History(format!(
                "none of the {} training trajectories shares a valid observed step with the query",
                self.ids.len()
            )));
        }
        let order = |a: &(f64, usize), b: &(f64, usize)| {
            a.0.total_cmp(&b.0)
                .then_with(|| self.ids[a.1].cmp(&self.ids[b.1]))
                .then(a.1.cmp(&b.1))
        };
        let k = self.options.k.min(candidates.len());
        if k < candidates.len() {
            candidates.select_nth_unstable_by(k - 1, order);
            candidates.truncate(k);
        }
        candidates.sort_by(order);
        Ok(Neighbours {
            nearest: candidates
                .into_iter()
                .map(|(distance, index)| Neighbour {
                    index,
                    id: self.ids[index].clone(),
                    distance,
                })
                .collect(),
            incomparable,
        })
    }

    /// The modes of a query in its target frame: the neighbours' futures (local), with the
    /// softmax probabilities of the module docs, nearest first.
    ///
    /// # Shapes
    /// `observed: [T_h]` → at most `k` modes of `T_f` local points.
    ///
    /// # Errors
    /// As [`NearestNeighbour::neighbours`].
    pub fn predict_local(&self, observed: &[Option<[f64; 2]>]) -> Result<Vec<Mode>> {
        let n = self.neighbours(observed)?;
        let d0 = n.nearest.first().map_or(0.0, |m| m.distance);
        let weights: Vec<f64> = n
            .nearest
            .iter()
            .map(|m| (-(m.distance - d0) / self.options.temperature).exp())
            .collect();
        let total: f64 = weights.iter().sum();
        Ok(n.nearest
            .iter()
            .zip(&weights)
            .map(|(m, w)| {
                let start = m.index * self.horizon;
                Mode::new(
                    w / total,
                    self.futures[start..start + self.horizon].to_vec(),
                )
            })
            .collect())
    }
}

impl Predictor for NearestNeighbour {
    fn name(&self) -> String {
        "nn".into()
    }

    /// The target's observed positions (agent 0, already in its target frame) are matched
    /// against the training trajectories and the neighbours' futures mapped to world
    /// coordinates by each sample's transform.
    ///
    /// # Errors
    /// [`EvalError::Shape`] when the batch's `T_h` or `T_f` differs from the training set's;
    /// as [`NearestNeighbour::neighbours`] for a sample.
    fn predict(&self, batch: &Batch) -> Result<Vec<Vec<Mode>>> {
        let (b, _, th, _) = batch.agents.dims4()?;
        let horizon = batch.future.dims3()?.1;
        if horizon != self.horizon {
            return Err(EvalError::Shape(format!(
                "the batch predicts {horizon} steps, the training futures have {}",
                self.horizon
            )));
        }
        if th != self.history {
            return Err(EvalError::Shape(format!(
                "the batch has {th} observed steps, the training trajectories {}",
                self.history
            )));
        }
        let (xy, mask) = crate::predictor::target_observed(batch)?;
        (0..b)
            .into_par_iter()
            .map(|i| {
                let observed: Vec<Option<[f64; 2]>> = (0..th)
                    .map(|t| (mask[i][t] > 0.5).then(|| [xy[i][t][0], xy[i][t][1]]))
                    .collect();
                let frame = batch.transforms.get(i).ok_or_else(|| {
                    EvalError::Shape(format!("the batch has no transform for sample {i}"))
                })?;
                Ok(self
                    .predict_local(&observed)?
                    .into_iter()
                    .map(|mode| Mode {
                        xy: mode.xy.iter().map(|&p| frame.to_world(p)).collect(),
                        ..mode
                    })
                    .collect())
            })
            .collect()
    }
}
