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
//!
//! # Layout
//! One file per concept, each importing only those before it:
//! `optim` ([`AdamW`], [`OptimConfig`], [`Schedule`], the clipping factor) → `step` (the
//! training step: [`TrainStep`], [`batch_gradients`], reference and sharded) → `options`
//! ([`TrainOptions`]) → `run` (the run folder [`RunDir`], [`EpochRecord`], [`TrainState`],
//! [`TrainSummary`]) → `trainer` (the loop: [`Trainer`], [`Observer`], [`validate`],
//! [`epoch_rng`]). Every item is re-exported here: the paths are `nest_model::train::X`
//! ([`write_atomic`] too, which lives in [`crate::fsio`] so that [`crate::checkpoint`] need not
//! import training).

mod optim;
mod options;
mod run;
mod step;
mod trainer;

pub use crate::fsio::write_atomic;
pub use optim::{AdamW, OptimConfig, Schedule};
pub use options::TrainOptions;
pub use run::{EpochRecord, RunDir, TrainState, TrainSummary};
pub use step::{StepLosses, StepSampling, TrainStep, batch_gradients};
pub use trainer::{Observer, Silent, Trainer, epoch_rng, validate};
