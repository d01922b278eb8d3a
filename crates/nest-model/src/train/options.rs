//! The options of a training run ([`TrainOptions`]): epochs, batch sizes, the learning-rate
//! schedule, clipping, the optimiser, augmentation, seed, validation and the training step.
//!
//! Paper: none (the paper gives no training recipe; the defaults are design decisions).
//!
//! # Shapes
//! None: plain numbers, serialised into `options.json` and the resume state.

use serde::{Deserialize, Serialize};

use super::optim::{OptimConfig, Schedule};
use super::step::TrainStep;
use crate::error::{ModelError, Result};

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

    /// The [`Schedule`] of a run of `per_epoch` optimiser steps per epoch: warm-up over
    /// `warmup_fraction` of all steps (rounded, at least one), decay to `lr · min_lr_ratio`.
    pub(super) fn schedule(&self, per_epoch: u64) -> Schedule {
        let total = per_epoch * self.epochs as u64;
        Schedule {
            base_lr: self.lr,
            min_lr: self.lr * self.min_lr_ratio,
            warmup: ((total as f64 * self.warmup_fraction).round() as u64).max(1),
            total,
        }
    }
}
