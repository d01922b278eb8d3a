//! Training: AdamW with decoupled weight decay, linear warm-up and cosine decay, global
//! gradient-norm clipping, the rotation augmentation, validation every epoch, and resumable run
//! directories with atomic writes.
//!
//! Paper: none (the paper gives no optimiser); these are the usual choices for transformer
//! trajectory predictors, documented as design decisions.
//!
//! # The optimiser ([`AdamW`])
//! Loshchilov & Hutter's AdamW, as `torch.optim.AdamW` computes it: for a parameter `p` with
//! gradient `g` (after clipping), step `t ≥ 1`, learning rate `η_t`:
//! `m ← β₁ m + (1 − β₁) g`, `v ← β₂ v + (1 − β₂) g²`, `p ← p − η_t λ p` (decay: only for
//! matrices, i.e. parameters of rank ≥ 2 — biases, norms and the learned vectors are not
//! decayed), `p ← p − η_t (m / (1 − β₁ᵗ)) / (sqrt(v / (1 − β₂ᵗ)) + ε)`. A parameter without a
//! gradient in a step is skipped, like PyTorch's `grad is None`. Its state is stored under the
//! PyTorch names `exp_avg.<param>` and `exp_avg_sq.<param>`.
//!
//! # The schedule ([`Schedule`])
//! `η_t = η · (t + 1) / W` for `t < W` warm-up steps, then
//! `η_min + ½ (η − η_min)(1 + cos(π (t − W) / (T − W)))` until `T` total steps (`η_min` after).
//!
//! # Clipping
//! The global L2 norm `‖g‖ = sqrt(Σ_p Σ g²)` over every parameter; gradients are scaled by
//! `min(1, c / (‖g‖ + 1e-6))` (as `torch.nn.utils.clip_grad_norm_`).
//!
//! # Randomness
//! Everything random in training is keyed by the run seed: the initial weights
//! ([`crate::init`]), the shuffling of each epoch ([`nest_data::Loader::shuffle`]), and one
//! ChaCha8 stream per epoch ([`epoch_rng`]) for the rotation angles, the shortcut draws `η` and
//! the Gumbel noise. The state at the start of an epoch is therefore a function of the seed and
//! the epoch: resuming at an epoch boundary continues exactly the run that was interrupted.
//!
//! # Run directory ([`RunDir`])
//! `config.json`, `options.json` (the [`TrainOptions`], and under `"run"` the caller's other
//! run-defining options, [`TrainState::run`]), `log.jsonl` (one [`EpochRecord`] per line), `last.safetensors`
//! and `best.safetensors` (model checkpoints, [`crate::checkpoint`] format), and
//! `resume.safetensors` (model `model.<param>`, optimiser `optim.exp_avg.<param>`, ...,
//! and the [`TrainState`] JSON in the metadata). Every file is written to a temporary name and
//! renamed: a killed run leaves the previous complete file. `resume.safetensors` is written
//! last and is the commit point of an epoch.
//!
//! # Shapes
//! Batches as [`nest_data::Batch`] (`agents [B, N, t_h, 8]`, `future [B, t_f, 2]`); the loss is
//! a scalar; optimiser state tensors have their parameter's shape.

use std::collections::{BTreeMap, HashMap};
use std::f64::consts::PI;
use std::path::{Path, PathBuf};
use std::time::Instant;

use candle_core::backprop::GradStore;
use candle_core::{DType, Device, Tensor, Var};
use candle_nn::VarMap;
use nest_data::{Batch, Loader, Sample};
use nest_eval::predictor::record;
use nest_eval::{Accumulator, MetricsConfig, Predictor};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::checkpoint;
use crate::config::NestConfig;
use crate::error::{ModelError, Result};
use crate::forming::Sampling;
use crate::init::{parameter_seed, seeded_var_builder};
use crate::loss::{LossNorm, NestLoss};
use crate::model::NestModel;

/// AdamW hyper-parameters (PyTorch's defaults, but weight decay 0.01).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OptimConfig {
    /// `β₁`. Default 0.9.
    pub beta1: f64,
    /// `β₂`. Default 0.999.
    pub beta2: f64,
    /// `ε`. Default 1e-8.
    pub eps: f64,
    /// `λ`, decoupled weight decay of matrices. Default 0.01.
    pub weight_decay: f64,
}

impl Default for OptimConfig {
    fn default() -> Self {
        OptimConfig {
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            weight_decay: 0.01,
        }
    }
}

/// One optimised parameter and its moments.
#[derive(Debug)]
struct Slot {
    name: String,
    var: Var,
    exp_avg: Tensor,
    exp_avg_sq: Tensor,
    decay: bool,
}

/// AdamW over every variable of a [`VarMap`], in name order (see the module docs).
#[derive(Debug)]
pub struct AdamW {
    config: OptimConfig,
    slots: Vec<Slot>,
    step: u64,
}

impl AdamW {
    /// An optimiser over every variable of `varmap`, moments zero, step 0.
    ///
    /// # Errors
    /// [`ModelError::Candle`] if the zero moments cannot be created.
    pub fn new(varmap: &VarMap, config: OptimConfig) -> Result<Self> {
        let vars = varmap
            .data()
            .lock()
            .map_err(|_| ModelError::Train("the VarMap lock is poisoned".into()))?;
        let mut named: Vec<(String, Var)> =
            vars.iter().map(|(n, v)| (n.clone(), v.clone())).collect();
        drop(vars);
        named.sort_by(|a, b| a.0.cmp(&b.0));
        let slots = named
            .into_iter()
            .map(|(name, var)| {
                let zeros = var.as_tensor().zeros_like()?;
                Ok(Slot {
                    decay: var.rank() >= 2,
                    exp_avg: zeros.clone(),
                    exp_avg_sq: zeros,
                    name,
                    var,
                })
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(AdamW {
            config,
            slots,
            step: 0,
        })
    }

    /// Steps taken so far.
    pub fn steps(&self) -> u64 {
        self.step
    }

    /// The global L2 norm of the gradients in `grads`.
    ///
    /// # Errors
    /// [`ModelError::Candle`] if a reduction fails.
    pub fn grad_norm(&self, grads: &GradStore) -> Result<f64> {
        let mut sum = 0f64;
        for slot in &self.slots {
            if let Some(g) = grads.get(slot.var.as_tensor()) {
                sum += g
                    .to_dtype(DType::F64)?
                    .sqr()?
                    .sum_all()?
                    .to_scalar::<f64>()?;
            }
        }
        Ok(sum.sqrt())
    }

    /// One AdamW step with learning rate `lr`, every gradient multiplied by `grad_scale` first
    /// (the clipping factor).
    ///
    /// # Errors
    /// [`ModelError::Candle`] if a tensor operation fails.
    pub fn step(&mut self, grads: &GradStore, lr: f64, grad_scale: f64) -> Result<()> {
        self.step += 1;
        let OptimConfig {
            beta1,
            beta2,
            eps,
            weight_decay,
        } = self.config;
        let t = self.step as i32;
        let bias1 = 1.0 - beta1.powi(t);
        let bias2 = 1.0 - beta2.powi(t);
        for slot in &mut self.slots {
            let Some(g) = grads.get(slot.var.as_tensor()) else {
                continue;
            };
            let g = (g * grad_scale)?;
            slot.exp_avg = ((&slot.exp_avg * beta1)? + (&g * (1.0 - beta1))?)?;
            slot.exp_avg_sq = ((&slot.exp_avg_sq * beta2)? + (g.sqr()? * (1.0 - beta2))?)?;
            let p = slot.var.as_tensor();
            let p = if slot.decay && weight_decay > 0.0 {
                (p * (1.0 - lr * weight_decay))?
            } else {
                p.clone()
            };
            let denom = ((&slot.exp_avg_sq / bias2)?.sqrt()? + eps)?;
            let update = ((&slot.exp_avg / bias1)? / denom)?;
            slot.var.set(&(p - (update * lr)?)?)?;
        }
        Ok(())
    }

    /// The moments under PyTorch's names: `exp_avg.<param>`, `exp_avg_sq.<param>`.
    pub fn state_tensors(&self) -> BTreeMap<String, Tensor> {
        let mut out = BTreeMap::new();
        for slot in &self.slots {
            out.insert(format!("exp_avg.{}", slot.name), slot.exp_avg.clone());
            out.insert(format!("exp_avg_sq.{}", slot.name), slot.exp_avg_sq.clone());
        }
        out
    }

    /// Restores the moments (as written by [`AdamW::state_tensors`]) and the step count.
    ///
    /// # Errors
    /// [`ModelError::Train`] naming the first missing or mis-shaped moment.
    pub fn load_state(&mut self, tensors: &BTreeMap<String, Tensor>, step: u64) -> Result<()> {
        for slot in &mut self.slots {
            for (key, target) in [
                (format!("exp_avg.{}", slot.name), &mut slot.exp_avg),
                (format!("exp_avg_sq.{}", slot.name), &mut slot.exp_avg_sq),
            ] {
                let t = tensors
                    .get(&key)
                    .ok_or_else(|| ModelError::Train(format!("optimiser state lacks {key}")))?;
                if t.dims() != slot.var.dims() {
                    return Err(ModelError::Train(format!(
                        "optimiser state {key}: shape {:?}, parameter {:?}",
                        t.dims(),
                        slot.var.dims()
                    )));
                }
                *target = t.to_dtype(slot.var.dtype())?.to_device(slot.var.device())?;
            }
        }
        self.step = step;
        Ok(())
    }
}

/// Linear warm-up then cosine decay (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Schedule {
    /// Peak learning rate `η`.
    pub base_lr: f64,
    /// Final learning rate `η_min`.
    pub min_lr: f64,
    /// Warm-up steps `W`.
    pub warmup: u64,
    /// Total steps `T`.
    pub total: u64,
}

impl Schedule {
    /// The learning rate of step `t` (0-based).
    pub fn lr(&self, t: u64) -> f64 {
        if t < self.warmup {
            return self.base_lr * (t + 1) as f64 / self.warmup as f64;
        }
        let span = self.total.saturating_sub(self.warmup).max(1) as f64;
        let progress = ((t - self.warmup) as f64 / span).min(1.0);
        self.min_lr + 0.5 * (self.base_lr - self.min_lr) * (1.0 + (PI * progress).cos())
    }
}

/// Options of a training run (serialised into `options.json` and the resume state).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainOptions {
    /// Epochs. Default 20.
    pub epochs: usize,
    /// Samples per step. Default 64.
    pub batch_size: usize,
    /// Peak learning rate. Default 1e-3.
    pub lr: f64,
    /// `η_min / η`. Default 0.01.
    pub min_lr_ratio: f64,
    /// Warm-up as a fraction of all steps. Default 0.05.
    pub warmup_fraction: f64,
    /// Maximum global gradient norm `c`. Default 1.0.
    pub clip_norm: f64,
    /// AdamW.
    pub optim: OptimConfig,
    /// Rotation augmentation: each training sample's local frame is rotated by an angle drawn
    /// uniformly from `[−r, r]` degrees (0: off). Default 0.
    pub rotation_deg: f64,
    /// The run seed (weights, shuffling, augmentation, sampling). Default 0.
    pub seed: u64,
    /// Samples per validation batch. Default 128.
    pub val_batch_size: usize,
    /// Validate on at most this many samples (evenly spaced; 0 = all). Default 0.
    pub val_limit: usize,
    /// How a step computes the batch's gradient ([`TrainStep`]). Default
    /// [`TrainStep::Sharded`]; a run whose `options.json` predates the field used
    /// [`TrainStep::Reference`].
    #[serde(default = "TrainStep::reference")]
    pub step: TrainStep,
    /// Shards of a batch under [`TrainStep::Sharded`], each on its own thread. A fixed part of
    /// the run (not the machine's thread count), so the numbers repeat on any machine.
    /// Default 2.
    pub shards: usize,
}

/// How a training step computes the gradient of a batch.
///
/// Both compute the same gradient: the sharded step's shard losses are normalised by the
/// whole batch's counts ([`LossNorm`]) and their gradients summed, so they differ from the
/// reference step only in rounding (and in the draws of `η` and the Gumbel noise, which the
/// sharded step takes from one generator per shard, seeded from the run's).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TrainStep {
    /// One candle graph over the whole batch from candle's primitive ops (its thread pool
    /// splits each op): the step of the checkpoints shipped before issue 12's fourth session
    /// (every file shipped now was trained with [`TrainStep::Sharded`]); the reference the
    /// sharded step is tested against.
    Reference,
    /// The batch split into [`TrainOptions::shards`] contiguous shards, one graph each with
    /// the fused kernels of [`crate::kernels`], each on its own thread; the gradients summed
    /// in shard order (crates/nest-model/README.md, *Training speed*).
    #[default]
    Sharded,
}

impl TrainStep {
    /// [`TrainStep::Reference`], the value of runs recorded before the field existed.
    pub fn reference() -> Self {
        TrainStep::Reference
    }
}

impl Default for TrainOptions {
    fn default() -> Self {
        TrainOptions {
            epochs: 20,
            batch_size: 64,
            lr: 1e-3,
            min_lr_ratio: 0.01,
            warmup_fraction: 0.05,
            clip_norm: 1.0,
            optim: OptimConfig::default(),
            rotation_deg: 0.0,
            seed: 0,
            val_batch_size: 128,
            val_limit: 0,
            step: TrainStep::Sharded,
            shards: 2,
        }
    }
}

impl TrainOptions {
    /// Checks every field.
    ///
    /// # Errors
    /// [`ModelError::Config`] naming the first invalid field.
    pub fn validate(&self) -> Result<()> {
        let fail = |field: &'static str, reason: String| Err(ModelError::Config { field, reason });
        if self.epochs == 0 {
            return fail("epochs", "must be at least 1".into());
        }
        if self.batch_size == 0 || self.val_batch_size == 0 {
            return fail("batch_size", "must be at least 1".into());
        }
        if !(self.lr.is_finite() && self.lr > 0.0) {
            return fail("lr", format!("must be finite and > 0, got {}", self.lr));
        }
        if !(0.0..=1.0).contains(&self.min_lr_ratio) {
            return fail(
                "min_lr_ratio",
                format!("must lie in [0, 1], got {}", self.min_lr_ratio),
            );
        }
        if !(0.0..1.0).contains(&self.warmup_fraction) {
            return fail(
                "warmup_fraction",
                format!("must lie in [0, 1), got {}", self.warmup_fraction),
            );
        }
        if !(self.clip_norm.is_finite() && self.clip_norm > 0.0) {
            return fail(
                "clip_norm",
                format!("must be finite and > 0, got {}", self.clip_norm),
            );
        }
        if self.shards == 0 {
            return fail("shards", "must be at least 1".into());
        }
        if !(self.rotation_deg.is_finite() && self.rotation_deg >= 0.0) {
            return fail(
                "rotation_deg",
                format!("must be finite and >= 0, got {}", self.rotation_deg),
            );
        }
        Ok(())
    }
}

/// One epoch's line of `log.jsonl`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpochRecord {
    /// 1-based epoch.
    pub epoch: usize,
    /// Optimiser steps after this epoch.
    pub step: u64,
    /// Mean training loss (`nll + ce`) over the epoch's batches.
    pub train_loss: f64,
    /// Mean Laplace NLL of the winners.
    pub train_nll: f64,
    /// Mean mode cross-entropy.
    pub train_ce: f64,
    /// Mean winner ADE (target frame, metres) over the epoch's batches.
    pub train_min_ade: f64,
    /// Mean global gradient norm before clipping.
    pub grad_norm: f64,
    /// Learning rate of the epoch's last step.
    pub lr: f64,
    /// The `K` of the validation metrics (the model's modes).
    pub val_k: usize,
    /// Validation minADE_K (metres; `null` without validation samples).
    pub val_min_ade: Option<f64>,
    /// Validation minFDE_K.
    pub val_min_fde: Option<f64>,
    /// Validation samples scored.
    pub val_samples: u64,
    /// Whether this epoch produced the best validation minADE so far.
    pub best: bool,
    /// Wall-clock seconds of the epoch (training and validation).
    pub seconds: f64,
}

/// What `resume.safetensors` records besides the tensors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainState {
    /// Epochs completed.
    pub epochs_done: usize,
    /// Optimiser steps taken.
    pub step: u64,
    /// Best validation minADE so far and its epoch.
    pub best: Option<(f64, usize)>,
    /// Every epoch's record so far (the log is rewritten from it on resume).
    pub log: Vec<EpochRecord>,
    /// The options of the run.
    pub options: TrainOptions,
    /// The caller's other run-defining options (for `cargo xtask train`: dataset, path, fold,
    /// split settings, limits, the resolved configuration), also written into `options.json`
    /// under `"run"`; a resume compares what it is given against them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub run: Option<serde_json::Value>,
}

/// How the run ended.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainSummary {
    /// Epochs completed in total (including those before a resume).
    pub epochs_done: usize,
    /// Best validation minADE and its epoch.
    pub best: Option<(f64, usize)>,
    /// The last epoch's record.
    pub last: Option<EpochRecord>,
}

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

/// The files of a run directory (see the module docs).
#[derive(Debug, Clone)]
pub struct RunDir(pub PathBuf);

impl RunDir {
    /// `config.json`.
    pub fn config(&self) -> PathBuf {
        self.0.join("config.json")
    }
    /// `options.json`.
    pub fn options(&self) -> PathBuf {
        self.0.join("options.json")
    }
    /// `log.jsonl`.
    pub fn log(&self) -> PathBuf {
        self.0.join("log.jsonl")
    }
    /// `last.safetensors`.
    pub fn last(&self) -> PathBuf {
        self.0.join("last.safetensors")
    }
    /// `best.safetensors`.
    pub fn best(&self) -> PathBuf {
        self.0.join("best.safetensors")
    }
    /// `resume.safetensors`.
    pub fn resume(&self) -> PathBuf {
        self.0.join("resume.safetensors")
    }
}

fn io_err(path: &Path, e: impl std::fmt::Display) -> ModelError {
    ModelError::Checkpoint {
        path: path.display().to_string(),
        reason: e.to_string(),
    }
}

/// Writes `bytes` to `path` through a temporary file `<path>.tmp` in the same directory and a
/// rename. When the write or the rename fails (a full disk), the temporary file is removed:
/// nothing is left behind but the previous complete file.
///
/// # Errors
/// [`ModelError::Checkpoint`] naming the file on an I/O error.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = PathBuf::from(tmp);
    let written = std::fs::write(&tmp, bytes)
        .map_err(|e| io_err(&tmp, e))
        .and_then(|()| std::fs::rename(&tmp, path).map_err(|e| io_err(path, e)));
    if written.is_err() {
        std::fs::remove_file(&tmp).ok();
    }
    written
}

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

/// The scalar losses of one training step (means over the batch, as [`crate::LossParts`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepLosses {
    /// The backpropagated loss.
    pub total: f64,
    /// Laplace NLL of the winning modes.
    pub nll: f64,
    /// Cross-entropy towards the winning modes.
    pub ce: f64,
    /// The batch's mean winning-mode ADE (0 for samples without annotated future).
    pub min_ade: f64,
}

/// Where a step's random draws come from.
#[derive(Debug)]
pub enum StepSampling<'a> {
    /// Training: `η` and the Gumbel noise from the run's generator (under
    /// [`TrainStep::Sharded`], one generator per shard seeded from it).
    Train(&'a mut ChaCha8Rng),
    /// Evaluation draws keyed by sample id ([`Sampling::Eval`]): the same for any split of the
    /// batch, which is how the tests compare the two steps.
    Eval {
        /// The evaluation seed.
        seed: u64,
    },
}

/// A shard's gradients and its sums of (total, nll, ce) and of the winning ADEs.
type ShardResult = Result<(GradStore, [f64; 4])>;

fn scalar(t: &Tensor) -> Result<f64> {
    Ok(f64::from(t.to_dtype(DType::F32)?.to_scalar::<f32>()?))
}

/// The loss and gradient of one batch of `samples` under `step`.
///
/// [`TrainStep::Reference`] collates the batch and backpropagates one graph.
/// [`TrainStep::Sharded`] splits the samples into `shards` contiguous near-equal shards, runs
/// each shard's forward (fused kernels, [`crate::kernels::fused`]) and backward pass on its
/// own thread with the loss normalised by the whole batch's [`LossNorm`], and sums the
/// gradients of `vars` in shard order. Returns the gradients (the reference step's store holds
/// every tensor of the graph; the sharded one only `vars`) and the losses; a non-finite loss is
/// reported before any backward pass.
///
/// # Errors
/// [`ModelError::Train`] for an empty batch or a non-finite loss; tensor errors.
#[allow(clippy::too_many_arguments)]
pub fn batch_gradients(
    model: &NestModel,
    vars: &[Var],
    samples: &[Sample],
    device: &Device,
    criterion: &NestLoss,
    step: TrainStep,
    shards: usize,
    sampling: StepSampling<'_>,
) -> Result<(GradStore, StepLosses)> {
    if samples.is_empty() {
        return Err(ModelError::Train("a training step needs samples".into()));
    }
    let collate =
        |s: &[Sample]| Batch::collate(s, device).map_err(|e| ModelError::Train(e.to_string()));
    let finite = |losses: StepLosses| {
        if losses.total.is_finite() {
            Ok(losses)
        } else {
            Err(ModelError::Train(format!(
                "non-finite loss {}",
                losses.total
            )))
        }
    };
    if step == TrainStep::Reference {
        let batch = collate(samples)?;
        let sampling = match sampling {
            StepSampling::Train(rng) => Sampling::Train(rng),
            StepSampling::Eval { seed } => Sampling::Eval { seed },
        };
        let (_, parts) = model.loss(&batch, sampling, criterion)?;
        let losses = finite(StepLosses {
            total: scalar(&parts.total)?,
            nll: scalar(&parts.nll)?,
            ce: scalar(&parts.ce)?,
            min_ade: scalar(&parts.min_ade.to_dtype(DType::F32)?.mean_all()?)?,
        })?;
        return Ok((parts.total.backward()?, losses));
    }
    let per = samples.len().div_ceil(shards.max(1));
    let batches = samples
        .chunks(per)
        .map(collate)
        .collect::<Result<Vec<_>>>()?;
    let hyperedges = model.config().hyperedges;
    let norm = batches.iter().try_fold(LossNorm::default(), |acc, b| {
        Ok::<_, ModelError>(acc + LossNorm::of(b, hyperedges)?)
    })?;
    // One generator per shard, seeded from the run's in shard order.
    let (mut rngs, eval_seed): (Vec<Option<ChaCha8Rng>>, u64) = match sampling {
        StepSampling::Train(rng) => (
            batches
                .iter()
                .map(|_| Some(ChaCha8Rng::seed_from_u64(rng.random())))
                .collect(),
            0,
        ),
        StepSampling::Eval { seed } => (batches.iter().map(|_| None).collect(), seed),
    };
    let shard = |batch: &Batch, rng: Option<&mut ChaCha8Rng>| -> ShardResult {
        crate::kernels::fused(|| {
            let sampling = match rng {
                Some(rng) => Sampling::Train(rng),
                None => Sampling::Eval { seed: eval_seed },
            };
            let (_, parts) = model.loss_normed(batch, sampling, criterion, Some(&norm))?;
            let sums = [
                scalar(&parts.total)?,
                scalar(&parts.nll)?,
                scalar(&parts.ce)?,
                scalar(&parts.min_ade.to_dtype(DType::F32)?.sum_all()?)?,
            ];
            if !sums[0].is_finite() {
                return Err(ModelError::Train(format!("non-finite loss {}", sums[0])));
            }
            Ok((parts.total.backward()?, sums))
        })
    };
    let mut results: Vec<Option<ShardResult>> = batches.iter().map(|_| None).collect();
    rayon::scope(|scope| {
        for ((b, r), out) in batches.iter().zip(rngs.iter_mut()).zip(results.iter_mut()) {
            scope.spawn(move |_| *out = Some(shard(b, r.as_mut())));
        }
    });
    let results: Vec<ShardResult> = results
        .into_iter()
        .map(|r| r.unwrap_or_else(|| Err(ModelError::Train("a shard did not run".into()))))
        .collect();
    let mut sums = [0f64; 4];
    let mut stores = Vec::with_capacity(results.len());
    for r in results {
        let (g, s) = r?;
        for (acc, v) in sums.iter_mut().zip(s) {
            *acc += v;
        }
        stores.push(g);
    }
    let mut merged = GradStore::default();
    for var in vars {
        let t = var.as_tensor();
        let mut sum: Option<Tensor> = None;
        for g in &stores {
            if let Some(grad) = g.get(t) {
                sum = Some(match sum {
                    None => grad.clone(),
                    Some(acc) => (acc + grad)?,
                });
            }
        }
        if let Some(sum) = sum {
            merged.insert(t, sum);
        }
    }
    let losses = StepLosses {
        total: sums[0],
        nll: sums[1],
        ce: sums[2],
        min_ade: sums[3] / samples.len() as f64,
    };
    Ok((merged, finite(losses)?))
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
        let path = run.resume();
        let bytes = std::fs::read(&path).map_err(|e| io_err(&path, e))?;
        let (tensors, meta) =
            checkpoint::read_tensors(&bytes, device, &path.display().to_string())?;
        let state_json = meta
            .get("train_state")
            .ok_or_else(|| io_err(&path, "metadata has no train_state"))?;
        let mut state: TrainState = serde_json::from_str(state_json)
            .map_err(|e| io_err(&path, format!("train_state: {e}")))?;
        let config_json = meta
            .get(checkpoint::META_CONFIG)
            .ok_or_else(|| io_err(&path, "metadata has no config"))?;
        let config = NestConfig::from_json(config_json)?;
        if let Some(epochs) = epochs {
            state.options.epochs = epochs;
        }
        let mut trainer = Trainer::new(&config, &state.options, run.0.clone(), device)?;
        let strip = |prefix: &str| -> BTreeMap<String, Tensor> {
            tensors
                .iter()
                .filter_map(|(k, v)| k.strip_prefix(prefix).map(|k| (k.to_string(), v.clone())))
                .collect()
        };
        let model_tensors = strip("model.");
        checkpoint::load_tensors_into(&model_tensors, &trainer.varmap)?;
        trainer.optim.load_state(&strip("optim."), state.step)?;
        trainer.extra_metadata = meta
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

    fn write_epoch(&self, is_best: bool) -> Result<()> {
        std::fs::create_dir_all(&self.run.0).map_err(|e| io_err(&self.run.0, e))?;
        let config = self.model.config();
        let meta = self.metadata();
        let last = checkpoint::to_bytes_with(&self.varmap, config, &meta)?;
        write_atomic(&self.run.last(), &last)?;
        if is_best {
            write_atomic(&self.run.best(), &last)?;
        }
        let mut tensors: BTreeMap<String, Tensor> = BTreeMap::new();
        {
            let vars = self
                .varmap
                .data()
                .lock()
                .map_err(|_| ModelError::Train("the VarMap lock is poisoned".into()))?;
            for (name, var) in vars.iter() {
                tensors.insert(format!("model.{name}"), var.as_tensor().clone());
            }
        }
        for (name, t) in self.optim.state_tensors() {
            tensors.insert(format!("optim.{name}"), t);
        }
        let mut resume_meta: HashMap<String, String> = meta.into_iter().collect();
        resume_meta.insert(checkpoint::META_CONFIG.into(), config.to_json()?);
        resume_meta.insert(
            "train_state".into(),
            serde_json::to_string(&self.state).map_err(|e| ModelError::Train(e.to_string()))?,
        );
        let bytes = checkpoint::tensors_to_bytes(&tensors, resume_meta)?;
        write_atomic(&self.run.resume(), &bytes)?;
        let mut log = String::new();
        for rec in &self.state.log {
            log.push_str(
                &serde_json::to_string(rec).map_err(|e| ModelError::Train(e.to_string()))?,
            );
            log.push('\n');
        }
        write_atomic(&self.run.log(), log.as_bytes())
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
        std::fs::create_dir_all(&self.run.0).map_err(|e| io_err(&self.run.0, e))?;
        write_atomic(
            &self.run.config(),
            self.model.config().to_json()?.as_bytes(),
        )?;
        let mut options_value =
            serde_json::to_value(&self.options).map_err(|e| ModelError::Train(e.to_string()))?;
        if let (Some(run), Some(object)) = (&self.state.run, options_value.as_object_mut()) {
            object.insert("run".into(), run.clone());
        }
        let options_json = serde_json::to_string_pretty(&options_value)
            .map_err(|e| ModelError::Train(e.to_string()))?;
        write_atomic(&self.run.options(), options_json.as_bytes())?;
        let val_idx = spaced(val.len(), self.options.val_limit);
        let val: Vec<Sample> = val_idx
            .iter()
            .filter_map(|&i| val.get(i).cloned())
            .collect();
        let data: Vec<Sample> = train.to_vec();
        let loader = Loader::new(&data, self.options.batch_size)
            .map_err(|e| ModelError::Train(e.to_string()))?
            .shuffle(self.options.seed)
            .drop_last(data.len() >= self.options.batch_size)
            .device(self.device.clone());
        let per_epoch = loader.n_batches() as u64;
        let total = per_epoch * self.options.epochs as u64;
        let schedule = Schedule {
            base_lr: self.options.lr,
            min_lr: self.options.lr * self.options.min_lr_ratio,
            warmup: ((total as f64 * self.options.warmup_fraction).round() as u64).max(1),
            total,
        };
        if self.state.epochs_done > 0 {
            observer.message(&format!(
                "resumed after epoch {} (step {})",
                self.state.epochs_done, self.state.step
            ));
        }
        let criterion = NestLoss::for_config(self.model.config());
        let max_angle = self.options.rotation_deg.to_radians();
        while self.state.epochs_done < stop_at {
            let epoch = self.state.epochs_done + 1;
            let started = Instant::now();
            let mut rng = epoch_rng(self.options.seed, epoch);
            let order = loader.order(epoch as u64);
            let bs = self.options.batch_size;
            let n_batches = per_epoch as usize;
            let (mut sum_loss, mut sum_nll, mut sum_ce, mut sum_ade, mut sum_norm) =
                (0f64, 0f64, 0f64, 0f64, 0f64);
            let mut lr = schedule.lr(self.state.step);
            for bi in 0..n_batches {
                let idx = order
                    .get(bi * bs..((bi + 1) * bs).min(order.len()))
                    .unwrap_or(&[]);
                let samples: Vec<Sample> = idx
                    .iter()
                    .filter_map(|&i| data.as_slice().get(i))
                    .map(|s| {
                        if max_angle > 0.0 {
                            s.rotated(rng.random_range(-max_angle..=max_angle))
                        } else {
                            s.clone()
                        }
                    })
                    .collect();
                let vars = self.varmap.all_vars();
                let (grads, losses) = batch_gradients(
                    &self.model,
                    &vars,
                    &samples,
                    &self.device,
                    &criterion,
                    self.options.step,
                    self.options.shards,
                    StepSampling::Train(&mut rng),
                )
                .map_err(|e| {
                    let ids: Vec<&str> = samples.iter().map(|s| s.id.as_str()).collect();
                    ModelError::Train(format!(
                        "epoch {epoch}, batch {}/{n_batches} (step {}), samples {}: {e}; the last \
                         complete epoch ({}) is kept in {}",
                        bi + 1,
                        self.state.step,
                        ids.join(", "),
                        self.state.epochs_done,
                        self.run.0.display()
                    ))
                })?;
                let loss = losses.total;
                let norm = self.optim.grad_norm(&grads)?;
                if !norm.is_finite() {
                    return Err(ModelError::Train(format!(
                        "non-finite gradient norm at epoch {epoch}, batch {}/{n_batches}; \
                         the last complete epoch ({}) is kept in {}",
                        bi + 1,
                        self.state.epochs_done,
                        self.run.0.display()
                    )));
                }
                let scale = (self.options.clip_norm / (norm + 1e-6)).min(1.0);
                lr = schedule.lr(self.state.step);
                self.optim.step(&grads, lr, scale)?;
                self.state.step += 1;
                sum_loss += loss;
                sum_nll += losses.nll;
                sum_ce += losses.ce;
                sum_ade += losses.min_ade;
                sum_norm += norm;
                observer.batch(epoch, bi + 1, n_batches, sum_loss / (bi + 1) as f64);
            }
            let (val_ade, val_fde, val_n) = if val.is_empty() {
                (None, None, 0)
            } else {
                validate(&self.model, &val, self.options.val_batch_size, &self.device)?
            };
            let is_best = match (val_ade, self.state.best) {
                (Some(v), Some((b, _))) => v < b,
                (Some(_), None) => true,
                (None, _) => true,
            };
            if is_best {
                self.state.best = val_ade.map(|v| (v, epoch));
            }
            let nb = n_batches.max(1) as f64;
            let rec = EpochRecord {
                epoch,
                step: self.state.step,
                train_loss: sum_loss / nb,
                train_nll: sum_nll / nb,
                train_ce: sum_ce / nb,
                train_min_ade: sum_ade / nb,
                grad_norm: sum_norm / nb,
                lr,
                val_k: self.model.modes(),
                val_min_ade: val_ade,
                val_min_fde: val_fde,
                val_samples: val_n,
                best: is_best,
                seconds: started.elapsed().as_secs_f64(),
            };
            self.state.epochs_done = epoch;
            self.state.log.push(rec.clone());
            self.write_epoch(is_best)?;
            observer.epoch(&rec);
        }
        Ok(TrainSummary {
            epochs_done: self.state.epochs_done,
            best: self.state.best,
            last: self.state.log.last().cloned(),
        })
    }
}
