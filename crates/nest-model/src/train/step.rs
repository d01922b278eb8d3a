//! One training step: the loss and gradient of a batch ([`batch_gradients`]) under either
//! [`TrainStep`], the reference (one candle graph over the batch) or the sharded one (the
//! batch split into shards, each on its own thread with the fused kernels, the gradients
//! summed in shard order).
//!
//! Paper: none (how the gradient of the paper's loss is computed, a design decision).
//!
//! # Shapes
//! Samples are collated into [`nest_data::Batch`]es (`agents [B, N, t_h, 8]`,
//! `future [B, t_f, 2]`); the losses are scalars; every gradient has its variable's shape.

use candle_core::backprop::GradStore;
use candle_core::{DType, Device, Tensor, Var};
use nest_data::{Batch, Sample};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::error::{ModelError, Result};
use crate::forming::Sampling;
use crate::loss::{LossNorm, NestLoss};
use crate::model::NestModel;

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
    /// The batch split into [`TrainOptions::shards`](super::TrainOptions::shards) contiguous shards, one graph each with
    /// the fused kernels of [`crate::kernels`], each on its own thread; the gradients summed
    /// in shard order (docs/design/speed.md, *Training speed*).
    #[default]
    Sharded,
}

impl TrainStep {
    /// [`TrainStep::Reference`], the value of runs recorded before the field existed.
    pub fn reference() -> Self {
        TrainStep::Reference
    }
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
    match step {
        TrainStep::Reference => reference_gradients(model, samples, device, criterion, sampling),
        TrainStep::Sharded => {
            sharded_gradients(model, vars, samples, device, criterion, shards, sampling)
        }
    }
}

fn collate(samples: &[Sample], device: &Device) -> Result<Batch> {
    Batch::collate(samples, device).map_err(|e| ModelError::Train(e.to_string()))
}

/// `losses`, or [`ModelError::Train`] when the total is not finite.
fn finite(losses: StepLosses) -> Result<StepLosses> {
    if losses.total.is_finite() {
        Ok(losses)
    } else {
        Err(ModelError::Train(format!(
            "non-finite loss {}",
            losses.total
        )))
    }
}

/// [`TrainStep::Reference`]: one graph over the collated batch.
fn reference_gradients(
    model: &NestModel,
    samples: &[Sample],
    device: &Device,
    criterion: &NestLoss,
    sampling: StepSampling<'_>,
) -> Result<(GradStore, StepLosses)> {
    let batch = collate(samples, device)?;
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
    Ok((parts.total.backward()?, losses))
}

/// [`TrainStep::Sharded`]: the shards' graphs on their own threads, the gradients of `vars`
/// summed in shard order.
fn sharded_gradients(
    model: &NestModel,
    vars: &[Var],
    samples: &[Sample],
    device: &Device,
    criterion: &NestLoss,
    shards: usize,
    sampling: StepSampling<'_>,
) -> Result<(GradStore, StepLosses)> {
    let per = samples.len().div_ceil(shards.max(1));
    let batches = samples
        .chunks(per)
        .map(|s| collate(s, device))
        .collect::<Result<Vec<_>>>()?;
    let hyperedges = model.config().hyperedges;
    let norm = batches.iter().try_fold(LossNorm::default(), |acc, b| {
        Ok::<_, ModelError>(acc + LossNorm::of(b, hyperedges)?)
    })?;
    let (mut rngs, eval_seed) = shard_generators(batches.len(), sampling);
    let shard = |batch: &Batch, rng: Option<&mut ChaCha8Rng>| -> ShardResult {
        crate::kernels::fused(|| {
            let sampling = match rng {
                Some(rng) => Sampling::Train(rng),
                None => Sampling::Eval { seed: eval_seed },
            };
            shard_gradients(model, batch, sampling, criterion, &norm)
        })
    };
    let mut results: Vec<Option<ShardResult>> = batches.iter().map(|_| None).collect();
    rayon::scope(|scope| {
        for ((b, r), out) in batches.iter().zip(rngs.iter_mut()).zip(results.iter_mut()) {
            scope.spawn(move |_| *out = Some(shard(b, r.as_mut())));
        }
    });
    let mut sums = [0f64; 4];
    let mut stores = Vec::with_capacity(results.len());
    for r in results {
        let (g, s) = r.unwrap_or_else(|| Err(ModelError::Train("a shard did not run".into())))?;
        for (acc, v) in sums.iter_mut().zip(s) {
            *acc += v;
        }
        stores.push(g);
    }
    let losses = StepLosses {
        total: sums[0],
        nll: sums[1],
        ce: sums[2],
        min_ade: sums[3] / samples.len() as f64,
    };
    Ok((sum_gradients(vars, &stores)?, finite(losses)?))
}

/// One generator per shard under [`StepSampling::Train`], seeded from the run's in shard
/// order (and the evaluation seed 0); under [`StepSampling::Eval`] none, and its seed.
fn shard_generators(shards: usize, sampling: StepSampling<'_>) -> (Vec<Option<ChaCha8Rng>>, u64) {
    match sampling {
        StepSampling::Train(rng) => (
            (0..shards)
                .map(|_| Some(ChaCha8Rng::seed_from_u64(rng.random())))
                .collect(),
            0,
        ),
        StepSampling::Eval { seed } => ((0..shards).map(|_| None).collect(), seed),
    }
}

/// One shard's backward pass, its loss normalised by the whole batch's `norm`: the gradients
/// and the sums of (total, nll, ce, winning ADE); a non-finite loss before the backward pass.
fn shard_gradients(
    model: &NestModel,
    batch: &Batch,
    sampling: Sampling<'_>,
    criterion: &NestLoss,
    norm: &LossNorm,
) -> ShardResult {
    let (_, parts) = model.loss_normed(batch, sampling, criterion, Some(norm))?;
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
}

/// The gradient of every variable of `vars` summed over `stores` in order (a variable no
/// store holds has none).
fn sum_gradients(vars: &[Var], stores: &[GradStore]) -> Result<GradStore> {
    let mut merged = GradStore::default();
    for var in vars {
        let t = var.as_tensor();
        let mut sum: Option<Tensor> = None;
        for g in stores {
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
    Ok(merged)
}
