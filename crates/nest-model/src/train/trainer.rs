//! The training loop: a [`Trainer`] (model, variables, optimiser, state) trains epoch after
//! epoch into a [`RunDir`], validating after each ([`validate`]), reporting to an
//! [`Observer`], and resumes from the folder's `resume.safetensors`.
//!
//! Paper: none (the usual loop; randomness as the [`crate::train`] docs describe).
//!
//! # Shapes
//! Samples as [`nest_data::Sample`], batched by the step ([`batch_gradients`]); the losses,
//! norms and metrics are scalars.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Instant;

use candle_core::{DType, Device};
use candle_nn::VarMap;
use nest_data::{Batch, Loader, Sample};
use nest_eval::predictor::record;
use nest_eval::{Accumulator, MetricsConfig, Predictor};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::optim::{AdamW, Schedule, clip_scale};
use super::options::TrainOptions;
use super::run::{EpochRecord, RunDir, TrainState, TrainSummary};
use super::step::{StepLosses, StepSampling, batch_gradients};
use crate::checkpoint;
use crate::config::NestConfig;
use crate::error::{ModelError, Result};
use crate::init::{parameter_seed, seeded_var_builder};
use crate::loss::NestLoss;
use crate::model::NestModel;

/// Receives progress from [`Trainer::run`].
pub trait Observer {
    /// After every training batch: epoch (1-based), batches done, batches in the epoch, loss.
    fn batch(&mut self, _epoch: usize, _done: usize, _total: usize, _loss: f64) {}
    /// After every epoch.
    fn epoch(&mut self, _record: &EpochRecord) {}
    /// A notice (resumed, skipped, ...).
    fn message(&mut self, _text: &str) {}
}

/// An [`Observer`] that ignores everything.
#[derive(Debug, Clone, Copy, Default)]
pub struct Silent;

impl Observer for Silent {}

/// The random stream of one epoch (1-based): ChaCha8 seeded from the run seed and the epoch.
pub fn epoch_rng(seed: u64, epoch: usize) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(parameter_seed(seed, &format!("train/epoch/{epoch}")))
}

/// Picks at most `limit` evenly spaced indices of `0..n` (`limit = 0`: all).
fn spaced(n: usize, limit: usize) -> Vec<usize> {
    if limit == 0 || limit >= n {
        return (0..n).collect();
    }
    (0..limit).map(|i| i * n / limit).collect()
}

/// Validation minADE_K / minFDE_K of `model` over `samples` (world coordinates, through the
/// [`Predictor`] interface, exactly as `cargo xtask eval` scores).
///
/// # Errors
/// [`ModelError::Train`] wrapping a prediction or scoring error.
pub fn validate(
    model: &NestModel,
    samples: &[Sample],
    batch_size: usize,
    device: &Device,
) -> Result<(Option<f64>, Option<f64>, u64)> {
    let k = model.modes();
    let dt = samples.first().map_or(1.0, |s| s.dt);
    let config = MetricsConfig::new(&[k], dt).map_err(|e| ModelError::Train(e.to_string()))?;
    let mut acc = Accumulator::new(config);
    for chunk in samples.chunks(batch_size.max(1)) {
        let batch = Batch::collate(chunk, device).map_err(|e| ModelError::Train(e.to_string()))?;
        let modes = model
            .predict(&batch)
            .map_err(|e| ModelError::Train(e.to_string()))?;
        for (sample, modes) in chunk.iter().zip(modes) {
            let rec = record(sample, modes);
            acc.push_sample(None, &rec.gt, &rec.modes)
                .map_err(|e| ModelError::Train(format!("sample {}: {e}", sample.id)))?;
        }
    }
    let summary = acc.summary();
    let at = summary.at(k).copied();
    Ok((
        at.and_then(|a| a.min_ade),
        at.and_then(|a| a.min_fde),
        summary.samples,
    ))
}

/// Running sums over an epoch's batches (their means go into the [`EpochRecord`]).
#[derive(Debug, Default)]
struct EpochSums {
    loss: f64,
    nll: f64,
    ce: f64,
    min_ade: f64,
    grad_norm: f64,
    /// Learning rate of the last step.
    lr: f64,
}

impl EpochSums {
    fn add(&mut self, losses: &StepLosses, grad_norm: f64) {
        self.loss += losses.total;
        self.nll += losses.nll;
        self.ce += losses.ce;
        self.min_ade += losses.min_ade;
        self.grad_norm += grad_norm;
    }
}

/// What every epoch of a [`Trainer::run_for`] call shares: the training samples in their
/// loader, the validation subset, the schedule and the loss.
struct Plan<'a> {
    data: &'a [Sample],
    loader: Loader<'a, Vec<Sample>>,
    val: Vec<Sample>,
    schedule: Schedule,
    criterion: NestLoss,
}

/// A model with its variables and optimiser, training into a run directory.
pub struct Trainer {
    /// The network.
    pub model: NestModel,
    /// Its variables.
    pub varmap: VarMap,
    optim: AdamW,
    options: TrainOptions,
    state: TrainState,
    run: RunDir,
    device: Device,
    extra_metadata: BTreeMap<String, String>,
}

impl std::fmt::Debug for Trainer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Trainer")
            .field("run", &self.run)
            .field("options", &self.options)
            .field("epochs_done", &self.state.epochs_done)
            .finish_non_exhaustive()
    }
}

impl Trainer {
    /// A fresh run: weights from `options.seed` ([`crate::init`]), nothing written yet.
    ///
    /// # Errors
    /// Invalid configuration or options; tensor errors.
    pub fn new(
        config: &NestConfig,
        options: &TrainOptions,
        run: impl Into<PathBuf>,
        device: &Device,
    ) -> Result<Self> {
        options.validate()?;
        let varmap = VarMap::new();
        let vb = seeded_var_builder(&varmap, options.seed, DType::F32, device);
        let model = NestModel::new(config, vb)?;
        let optim = AdamW::new(&varmap, options.optim)?;
        Ok(Trainer {
            model,
            varmap,
            optim,
            options: options.clone(),
            state: TrainState {
                epochs_done: 0,
                step: 0,
                best: None,
                log: Vec::new(),
                options: options.clone(),
                run: None,
            },
            run: RunDir(run.into()),
            device: device.clone(),
            extra_metadata: BTreeMap::new(),
        })
    }

    /// Continues the run in `run` from its `resume.safetensors`: the configuration, options,
    /// weights, optimiser moments, step and log are restored. `epochs` (if given) replaces the
    /// planned number of epochs (the schedule is stretched accordingly).
    ///
    /// # Errors
    /// [`ModelError::Checkpoint`] / [`ModelError::Train`] when the state is missing or
    /// inconsistent.
    pub fn resume(run: impl Into<PathBuf>, epochs: Option<usize>, device: &Device) -> Result<Self> {
        let run = RunDir(run.into());
        let file = run.read_resume(device)?;
        let mut state = file.state.clone();
        if let Some(epochs) = epochs {
            state.options.epochs = epochs;
        }
        let mut trainer = Trainer::new(&file.config, &state.options, run.0.clone(), device)?;
        checkpoint::load_tensors_into(&file.strip("model."), &trainer.varmap)?;
        trainer
            .optim
            .load_state(&file.strip("optim."), state.step)?;
        trainer.extra_metadata = file
            .meta
            .iter()
            .filter(|(k, _)| k.starts_with("run."))
            .map(|(k, v)| (k.clone(), v.clone()))
            .collect();
        trainer.state = state;
        trainer.options = trainer.state.options.clone();
        Ok(trainer)
    }

    /// Extra string metadata written into every checkpoint of the run, under `run.<key>`
    /// (e.g. the command line and the dataset).
    pub fn set_metadata(&mut self, key: &str, value: &str) {
        self.extra_metadata
            .insert(format!("run.{key}"), value.to_string());
    }

    /// Records the caller's run-defining options (see [`TrainState::run`]); they are written
    /// into `options.json` and `resume.safetensors` and restored by [`Trainer::resume`].
    pub fn set_run_options(&mut self, run: serde_json::Value) {
        self.state.run = Some(run);
    }

    /// The caller's run-defining options, as recorded by [`Trainer::set_run_options`] (for a
    /// resumed run: as stored in its `resume.safetensors`).
    pub fn run_options(&self) -> Option<&serde_json::Value> {
        self.state.run.as_ref()
    }

    /// The options.
    pub fn options(&self) -> &TrainOptions {
        &self.options
    }

    /// The state so far.
    pub fn state(&self) -> &TrainState {
        &self.state
    }

    fn metadata(&self) -> BTreeMap<String, String> {
        let mut meta = self.extra_metadata.clone();
        meta.insert("run.seed".into(), self.options.seed.to_string());
        meta.insert("run.epochs_done".into(), self.state.epochs_done.to_string());
        meta
    }

    /// Trains the remaining epochs on `train`, validating on `val` after each, writing the run
    /// directory after each. A non-finite loss or gradient stops with [`ModelError::Train`]
    /// (nothing of that epoch is written; the last complete epoch stays on disk).
    ///
    /// # Errors
    /// Data, tensor and I/O errors; [`ModelError::Train`] for a non-finite loss.
    pub fn run(
        &mut self,
        train: &[Sample],
        val: &[Sample],
        observer: &mut dyn Observer,
    ) -> Result<TrainSummary> {
        self.run_for(train, val, usize::MAX, observer)
    }

    /// As [`Trainer::run`], but stops after at most `epochs` more epochs (the schedule still
    /// spans all planned epochs): what a run killed at an epoch boundary has done, so that
    /// [`Trainer::resume`] can continue it.
    ///
    /// # Errors
    /// As [`Trainer::run`].
    pub fn run_for(
        &mut self,
        train: &[Sample],
        val: &[Sample],
        epochs: usize,
        observer: &mut dyn Observer,
    ) -> Result<TrainSummary> {
        let stop_at = self
            .state
            .epochs_done
            .saturating_add(epochs)
            .min(self.options.epochs);
        if train.is_empty() {
            return Err(ModelError::Train("the training split has no sample".into()));
        }
        self.run
            .write_setup(self.model.config(), &self.options, self.state.run.as_ref())?;
        let data: Vec<Sample> = train.to_vec();
        let plan = self.plan(&data, val)?;
        if self.state.epochs_done > 0 {
            observer.message(&format!(
                "resumed after epoch {} (step {})",
                self.state.epochs_done, self.state.step
            ));
        }
        while self.state.epochs_done < stop_at {
            let record = self.epoch(&plan, observer)?;
            observer.epoch(&record);
        }
        Ok(TrainSummary {
            epochs_done: self.state.epochs_done,
            best: self.state.best,
            last: self.state.log.last().cloned(),
        })
    }

    /// The loader over `data`, the validation subset of `val` (`val_limit` evenly spaced
    /// samples), the schedule over all planned epochs and the loss.
    fn plan<'a>(&self, data: &'a Vec<Sample>, val: &[Sample]) -> Result<Plan<'a>> {
        let val: Vec<Sample> = spaced(val.len(), self.options.val_limit)
            .iter()
            .filter_map(|&i| val.get(i).cloned())
            .collect();
        let loader = Loader::new(data, self.options.batch_size)
            .map_err(|e| ModelError::Train(e.to_string()))?
            .shuffle(self.options.seed)
            .drop_last(data.len() >= self.options.batch_size)
            .device(self.device.clone());
        let schedule = self.options.schedule(loader.n_batches() as u64);
        Ok(Plan {
            data,
            loader,
            val,
            schedule,
            criterion: NestLoss::for_config(self.model.config()),
        })
    }

    /// Trains, validates and writes the next epoch; its record.
    fn epoch(&mut self, plan: &Plan<'_>, observer: &mut dyn Observer) -> Result<EpochRecord> {
        let epoch = self.state.epochs_done + 1;
        let started = Instant::now();
        let sums = self.train_epoch(epoch, plan, observer)?;
        let (val_ade, val_fde, val_n) = if plan.val.is_empty() {
            (None, None, 0)
        } else {
            validate(
                &self.model,
                &plan.val,
                self.options.val_batch_size,
                &self.device,
            )?
        };
        let is_best = match (val_ade, self.state.best) {
            (Some(v), Some((b, _))) => v < b,
            (Some(_), None) => true,
            (None, _) => true,
        };
        if is_best {
            self.state.best = val_ade.map(|v| (v, epoch));
        }
        let nb = plan.loader.n_batches().max(1) as f64;
        let rec = EpochRecord {
            epoch,
            step: self.state.step,
            train_loss: sums.loss / nb,
            train_nll: sums.nll / nb,
            train_ce: sums.ce / nb,
            train_min_ade: sums.min_ade / nb,
            grad_norm: sums.grad_norm / nb,
            lr: sums.lr,
            val_k: self.model.modes(),
            val_min_ade: val_ade,
            val_min_fde: val_fde,
            val_samples: val_n,
            best: is_best,
            seconds: started.elapsed().as_secs_f64(),
        };
        self.state.epochs_done = epoch;
        self.state.log.push(rec.clone());
        self.run.write_epoch(
            &self.varmap,
            self.model.config(),
            &self.optim,
            &self.state,
            self.metadata(),
            is_best,
        )?;
        Ok(rec)
    }

    /// The optimiser steps of `epoch` (1-based), one per batch of its shuffled order (the
    /// samples rotated by the augmentation); the sums of their losses and norms.
    fn train_epoch(
        &mut self,
        epoch: usize,
        plan: &Plan<'_>,
        observer: &mut dyn Observer,
    ) -> Result<EpochSums> {
        let mut rng = epoch_rng(self.options.seed, epoch);
        let order = plan.loader.order(epoch as u64);
        let bs = self.options.batch_size;
        let n_batches = plan.loader.n_batches();
        let max_angle = self.options.rotation_deg.to_radians();
        let mut sums = EpochSums {
            lr: plan.schedule.lr(self.state.step),
            ..EpochSums::default()
        };
        for bi in 0..n_batches {
            let idx = order
                .get(bi * bs..((bi + 1) * bs).min(order.len()))
                .unwrap_or(&[]);
            let samples = augmented(plan.data, idx, max_angle, &mut rng);
            let at = BatchAt {
                epoch,
                batch: bi + 1,
                of: n_batches,
            };
            let (losses, norm, lr) = self.train_batch(&samples, plan, &mut rng, at)?;
            sums.add(&losses, norm);
            sums.lr = lr;
            observer.batch(epoch, bi + 1, n_batches, sums.loss / (bi + 1) as f64);
        }
        Ok(sums)
    }

    /// One optimiser step on `samples`, the batch `at`: its losses, the global gradient norm
    /// before clipping, and the learning rate of the step.
    fn train_batch(
        &mut self,
        samples: &[Sample],
        plan: &Plan<'_>,
        rng: &mut ChaCha8Rng,
        at: BatchAt,
    ) -> Result<(StepLosses, f64, f64)> {
        let vars = self.varmap.all_vars();
        let (grads, losses) = batch_gradients(
            &self.model,
            &vars,
            samples,
            &self.device,
            &plan.criterion,
            self.options.step,
            self.options.shards,
            StepSampling::Train(rng),
        )
        .map_err(|e| {
            let ids: Vec<&str> = samples.iter().map(|s| s.id.as_str()).collect();
            ModelError::Train(format!(
                "epoch {}, batch {}/{} (step {}), samples {}: {e}; the last complete epoch \
                 ({}) is kept in {}",
                at.epoch,
                at.batch,
                at.of,
                self.state.step,
                ids.join(", "),
                self.state.epochs_done,
                self.run.0.display()
            ))
        })?;
        let norm = self.optim.grad_norm(&grads)?;
        if !norm.is_finite() {
            return Err(ModelError::Train(format!(
                "non-finite gradient norm at epoch {}, batch {}/{}; the last complete epoch \
                 ({}) is kept in {}",
                at.epoch,
                at.batch,
                at.of,
                self.state.epochs_done,
                self.run.0.display()
            )));
        }
        let lr = plan.schedule.lr(self.state.step);
        self.optim
            .step(&grads, lr, clip_scale(self.options.clip_norm, norm))?;
        self.state.step += 1;
        Ok((losses, norm, lr))
    }
}

/// Where a batch lies in the run: `batch` (1-based) of `of` in `epoch` (1-based).
#[derive(Debug, Clone, Copy)]
struct BatchAt {
    epoch: usize,
    batch: usize,
    of: usize,
}

/// The samples `idx` of `data`, each rotated by an angle drawn uniformly from
/// `[−max_angle, max_angle]` (radians; `max_angle = 0`: unrotated copies, nothing drawn).
fn augmented(data: &[Sample], idx: &[usize], max_angle: f64, rng: &mut ChaCha8Rng) -> Vec<Sample> {
    idx.iter()
        .filter_map(|&i| data.get(i))
        .map(|s| {
            if max_angle > 0.0 {
                s.rotated(rng.random_range(-max_angle..=max_angle))
            } else {
                s.clone()
            }
        })
        .collect()
}
