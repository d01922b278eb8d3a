//! The `Predictor` interface shared by the physics baselines and the NEST model: a batch in,
//! `K` world-frame trajectories with probabilities (and optional Laplace scales) per sample out;
//! and the driver that runs any predictor over a dataset into the JSON Lines records of
//! [`crate::predictions`].
//!
//! # Shapes
//! `predict(batch)` with `batch.agents: [B, N, T_h, 8]` returns `B` lists of modes, each mode
//! `T_f` world points (`T_f` = `batch.future.dims()[1]`).

use nest_data::{Batch, Dataset, Sample};
use rayon::prelude::*;

use crate::baselines::{Baseline, History};
use crate::error::{EvalError, Result};
use crate::hypergraph::SampleHypergraph;
use crate::metrics::Mode;
use crate::predictions::PredictionRecord;

/// Anything that predicts the targets of a batch.
pub trait Predictor: Sync {
    /// A short name for tables (`"cv"`, `"nest"`, ...).
    fn name(&self) -> String;

    /// One list of modes per sample of `batch`, in world coordinates, `T_f` points each.
    ///
    /// # Errors
    /// Whatever the predictor fails with (shapes, tensors).
    fn predict(&self, batch: &Batch) -> Result<Vec<Vec<Mode>>>;

    /// [`Predictor::predict`] with each sample's interaction hypergraph, for predictors that
    /// form one (the default has none).
    ///
    /// # Errors
    /// As [`Predictor::predict`].
    fn predict_detailed(&self, batch: &Batch) -> Result<Vec<Predicted>> {
        Ok(self
            .predict(batch)?
            .into_iter()
            .map(|modes| Predicted {
                modes,
                hypergraph: None,
            })
            .collect())
    }
}

/// One sample's prediction with what the model formed on the way.
#[derive(Debug, Clone, PartialEq)]
pub struct Predicted {
    /// World-frame modes, `T_f` points each (in generator order for a multi-generator model).
    pub modes: Vec<Mode>,
    /// The sample's hypergraph (agents, hyperedges, `C`, `α`, `β`), when the predictor forms
    /// one.
    pub hypergraph: Option<SampleHypergraph>,
}

/// A physics baseline behind the [`Predictor`] interface: it reads the target's observed
/// positions (agent 0) from the batch, extrapolates in the target frame and maps the result
/// back to world coordinates. `mmcv` draws with a per-sample seed (the run seed mixed with the
/// 64-bit FNV-1a hash of the sample id), so results do not depend on batching or threads.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BaselinePredictor {
    /// Which baseline.
    pub baseline: Baseline,
    /// The run seed.
    pub seed: u64,
}

/// The target's observed local positions `[B][T_h][x, y]` and its mask `[B][T_h]` (1 =
/// observed).
pub(crate) type TargetObserved = (Vec<Vec<Vec<f64>>>, Vec<Vec<f32>>);

/// The [`TargetObserved`] of a batch: what the baselines read.
pub(crate) fn target_observed(batch: &Batch) -> Result<TargetObserved> {
    let target = batch.agents.narrow(1, 0, 1)?.squeeze(1)?.narrow(2, 0, 2)?; // [B, T_h, 2]
    let xy = target.to_dtype(candle_core::DType::F64)?.to_vec3::<f64>()?;
    let mask = batch
        .agent_mask
        .narrow(1, 0, 1)?
        .squeeze(1)?
        .to_vec2::<f32>()?; // [B, T_h]
    Ok((xy, mask))
}

impl Predictor for BaselinePredictor {
    fn name(&self) -> String {
        self.baseline.name().to_string()
    }

    fn predict(&self, batch: &Batch) -> Result<Vec<Vec<Mode>>> {
        let (b, _, th, _) = batch.agents.dims4()?;
        let horizon = batch.future.dims3()?.1;
        let (xy, mask) = target_observed(batch)?;
        (0..b)
            .map(|i| {
                let positions: Vec<[f64; 2]> =
                    (0..th).map(|t| [xy[i][t][0], xy[i][t][1]]).collect();
                let valid: Vec<bool> = mask[i].iter().map(|&m| m > 0.5).collect();
                let history = History::new(&positions, &valid, batch.dt)?;
                let seed = sample_seed(self.seed, &batch.sample_ids[i]);
                let frame = &batch.transforms[i];
                Ok(self
                    .baseline
                    .predict(&history, horizon, seed)?
                    .into_iter()
                    .map(|mode| Mode {
                        prob: mode.prob,
                        xy: mode.xy.iter().map(|&p| frame.to_world(p)).collect(),
                        scale: mode.scale,
                        generator: None,
                    })
                    .collect())
            })
            .collect()
    }
}

/// The seed of one sample's draws: the run seed XOR the 64-bit FNV-1a hash of the sample id,
/// so that a sample gets the same draws however the samples are batched, ordered or threaded.
pub fn sample_seed(seed: u64, sample_id: &str) -> u64 {
    seed ^ sample_id.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

/// The record of one sample with its predicted modes (ground truth and history in world
/// coordinates from the sample).
pub fn record(sample: &Sample, modes: Vec<Mode>) -> PredictionRecord {
    let target = sample.target();
    PredictionRecord {
        sample_id: sample.id.clone(),
        agent_id: target.id.clone(),
        class: Some(target.class.name().to_string()),
        dt: sample.dt,
        gt: sample.future_world(),
        modes,
        history: Some(sample.history_world()),
        agents: None,
        hyperedges: None,
        alpha: None,
        beta: None,
    }
}

/// The error of a failed batch, naming the sample that raised it: each sample is predicted
/// alone (a sample's prediction does not depend on the rest of its batch) until one fails.
/// When none fails alone, the batch's ids are named.
fn culprit(
    predictor: &dyn Predictor,
    samples: &[Sample],
    device: &candle_core::Device,
    batch_error: EvalError,
) -> EvalError {
    let failing = |s: &Sample| -> Option<String> {
        let one = match Batch::collate(std::slice::from_ref(s), device) {
            Ok(b) => b,
            Err(e) => return Some(e.to_string()),
        };
        predictor.predict(&one).err().map(|e| e.to_string())
    };
    if let Some((s, message)) = samples.iter().find_map(|s| failing(s).map(|m| (s, m))) {
        return EvalError::Sample {
            predictor: predictor.name(),
            sample: s.id.clone(),
            file: s.file.clone(),
            message,
        };
    }
    let ids: Vec<&str> = samples.iter().take(3).map(|s| s.id.as_str()).collect();
    EvalError::Sample {
        predictor: predictor.name(),
        sample: format!(
            "{}{} (the batch of {}; no sample fails alone)",
            ids.join(", "),
            if samples.len() > ids.len() {
                ", ..."
            } else {
                ""
            },
            samples.len()
        ),
        file: samples.first().map_or(String::new(), |s| s.file.clone()),
        message: batch_error.to_string(),
    }
}

/// Runs `predictor` over every sample of `dataset` in index order, `batch_size` samples at a
/// time (built in parallel), and returns one record per sample.
///
/// # Errors
/// The first sample, collation or prediction error; [`EvalError::Shape`] when the predictor
/// returns the wrong number of mode lists.
pub fn predict_dataset<D: Dataset + ?Sized>(
    predictor: &dyn Predictor,
    dataset: &D,
    batch_size: usize,
) -> Result<Vec<PredictionRecord>> {
    predict_dataset_with(predictor, dataset, batch_size, false)
}

/// [`predict_dataset`]; with `hypergraphs`, through [`Predictor::predict_detailed`], and each
/// record carries its sample's hypergraph ([`PredictionRecord::set_hypergraph`]) when the
/// predictor forms one.
///
/// # Errors
/// As [`predict_dataset`], and [`EvalError::Shape`] when a hypergraph's agents are not the
/// sample's (another count or another target).
pub fn predict_dataset_with<D: Dataset + ?Sized>(
    predictor: &dyn Predictor,
    dataset: &D,
    batch_size: usize,
    hypergraphs: bool,
) -> Result<Vec<PredictionRecord>> {
    if batch_size == 0 {
        return Err(EvalError::Config("batch size must be at least 1".into()));
    }
    let device = candle_core::Device::Cpu;
    let mut records = Vec::with_capacity(dataset.len());
    for start in (0..dataset.len()).step_by(batch_size) {
        let end = (start + batch_size).min(dataset.len());
        let samples: Vec<Sample> = (start..end)
            .into_par_iter()
            .map(|i| dataset.get(i))
            .collect::<std::result::Result<_, _>>()?;
        let batch = Batch::collate(&samples, &device)?;
        let predicted = if hypergraphs {
            predictor.predict_detailed(&batch)
        } else {
            predictor.predict(&batch).map(|modes| {
                modes
                    .into_iter()
                    .map(|modes| Predicted {
                        modes,
                        hypergraph: None,
                    })
                    .collect()
            })
        };
        let predicted: Vec<Predicted> = match predicted {
            Ok(p) => p,
            Err(e) => return Err(culprit(predictor, &samples, &device, e)),
        };
        if predicted.len() != samples.len() {
            return Err(EvalError::Shape(format!(
                "{} returned {} predictions for {} samples",
                predictor.name(),
                predicted.len(),
                samples.len()
            )));
        }
        for (s, p) in samples.iter().zip(predicted) {
            let mut r = record(s, p.modes);
            if let Some(h) = &p.hypergraph {
                let ids: Vec<&str> = s.agents.iter().map(|a| a.id.as_str()).collect();
                if h.agents.iter().map(String::as_str).ne(ids.iter().copied()) {
                    return Err(EvalError::Shape(format!(
                        "sample {}: the hypergraph's agents {:?} are not the sample's {ids:?}",
                        s.id, h.agents
                    )));
                }
                r.set_hypergraph(h);
            }
            records.push(r);
        }
    }
    Ok(records)
}
