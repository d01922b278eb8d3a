//! The optimiser side of training: [`AdamW`] and its [`OptimConfig`], the warm-up + cosine
//! [`Schedule`], and the clipping factor of the global gradient norm (formulas in the
//! [`crate::train`] docs).
//!
//! Paper: none (the usual choices for transformer trajectory predictors, design decisions).
//!
//! # Shapes
//! Each optimiser state tensor has its parameter's shape; norms and rates are scalars.

use std::collections::BTreeMap;
use std::f64::consts::PI;

use candle_core::backprop::GradStore;
use candle_core::{DType, Tensor, Var};
use candle_nn::VarMap;
use serde::{Deserialize, Serialize};

use crate::error::{ModelError, Result};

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

/// The factor `min(1, c / (‖g‖ + 1e-6))` that clips gradients of global norm `norm` to at most
/// `clip_norm` (as `torch.nn.utils.clip_grad_norm_`); the `grad_scale` of [`AdamW::step`].
pub(super) fn clip_scale(clip_norm: f64, norm: f64) -> f64 {
    (clip_norm / (norm + 1e-6)).min(1.0)
}
