//! The multi-modal Laplace predictor: `K` generators from `[F_c, F_{a,0}]` to Laplace
//! trajectories `Y_i` and mode probabilities `P_i` (fast twin: `fast/predictor.rs`).
//!
//! Paper: *Multi-modal Predictor* ("We employ `K` generators, each combining the context
//! feature `F_c` with the agent feature `F_a` to predict a trajectory `Y_i`, characterized by a
//! Laplace distribution and its associated probability `P_i`") and *Problem Formulation*
//! (`Y_i^t = [x_i^t, y_i^t, b_{i,x}^t, b_{i,y}^t]`).
//!
//! Design decisions: "K generators" is read literally, **one independent MLP per mode**
//! (`generators.{k}`, no shared trunk), each `fc1: Linear(2d, d) → relu → fc2: Linear(d, d) →
//! relu → head: Linear(d, 4 t_f + 1)`. The head's outputs are `2 t_f` locations `(μ_x, μ_y)`
//! per step (absolute, in the target frame), `2 t_f` raw scales and one logit of `P_i`. With
//! [`crate::Decoder::Kinematic`] the assembled model reads the location outputs as
//! accelerations and integrates them ([`crate::model::decode_locations`]).
//! Scales are `b = softplus(raw) + min_scale > 0`; `P = softmax(logits)` over the modes.
//! Under [`crate::Ablation::SingleMode`] there is one generator (`P = 1`).
//!
//! # Shapes
//! `F_c [B, d]`, `F_{a,0} [B, d]` → [`Prediction`]: `loc`, `scale [B, K, t_f, 2]`,
//! `logits`, `probs [B, K]`.

use candle_core::{D, Tensor};
use candle_nn::{Module, VarBuilder};

use crate::linear::Linear;

use crate::config::NestConfig;
use crate::error::Result;
use crate::norm::{check_shape, softplus};

/// The predictor's output for one batch.
#[derive(Debug, Clone)]
pub struct Prediction {
    /// `[B, K, t_f, 2]` Laplace locations `(μ_x, μ_y)`, metres in the target frame.
    pub loc: Tensor,
    /// `[B, K, t_f, 2]` Laplace scales `(b_x, b_y)`, each `≥ min_scale`.
    pub scale: Tensor,
    /// `[B, K]` unnormalised mode scores.
    pub logits: Tensor,
    /// `[B, K]` mode probabilities `P`, `softmax(logits)`.
    pub probs: Tensor,
}

#[derive(Debug, Clone)]
struct Generator {
    fc1: Linear,
    fc2: Linear,
    head: Linear,
}

impl Generator {
    fn new(d: usize, t_f: usize, vb: VarBuilder) -> Result<Self> {
        Ok(Generator {
            fc1: crate::linear::linear(2 * d, d, vb.pp("fc1"))?,
            fc2: crate::linear::linear(d, d, vb.pp("fc2"))?,
            head: crate::linear::linear(d, 4 * t_f + 1, vb.pp("head"))?,
        })
    }

    /// `[B, 2d]` → `[B, 4 t_f + 1]`.
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let h = self.fc1.forward_relu(x)?;
        let h = self.fc2.forward_relu(&h)?;
        Ok(self.head.forward(&h)?)
    }
}

/// `K` Laplace trajectory generators (see the module docs).
#[derive(Debug, Clone)]
pub struct MultiModalPredictor {
    generators: Vec<Generator>,
    hidden: usize,
    t_f: usize,
    min_scale: f64,
}

impl MultiModalPredictor {
    /// Builds [`NestConfig::predictor_modes`] generators under `vb.pp("generators")` (the
    /// assembled model passes `vb.pp("predictor")`).
    ///
    /// # Errors
    /// [`crate::ModelError::Config`] for an invalid configuration; [`crate::ModelError::Candle`]
    /// when the variables cannot be created or loaded.
    pub fn new(cfg: &NestConfig, vb: VarBuilder) -> Result<Self> {
        cfg.validate()?;
        let generators = (0..cfg.predictor_modes())
            .map(|k| Generator::new(cfg.hidden, cfg.t_f, vb.pp("generators").pp(k)))
            .collect::<Result<Vec<_>>>()?;
        Ok(MultiModalPredictor {
            generators,
            hidden: cfg.hidden,
            t_f: cfg.t_f,
            min_scale: cfg.min_scale,
        })
    }

    /// Number of generators `K`.
    pub fn modes(&self) -> usize {
        self.generators.len()
    }

    /// Predicts `K` Laplace trajectories and their probabilities.
    ///
    /// # Shapes
    /// `context [B, d]` (`F_c`), `target [B, d]` (`F_{a,0}`) → [`Prediction`] with `loc`,
    /// `scale [B, K, t_f, 2]`, `logits`, `probs [B, K]`.
    ///
    /// # Errors
    /// [`crate::ModelError::Shape`] for inputs of the wrong shape; [`crate::ModelError::Candle`]
    /// otherwise.
    pub fn forward(&self, context: &Tensor, target: &Tensor) -> Result<Prediction> {
        let d = self.hidden;
        check_shape(context, "context", "[B, d]", &[None, Some(d)])?;
        let b = context.dim(0)?;
        check_shape(target, "target", "[B, d]", &[Some(b), Some(d)])?;
        let x = Tensor::cat(&[context, target], D::Minus1)?;
        let outs = self
            .generators
            .iter()
            .map(|g| g.forward(&x))
            .collect::<Result<Vec<_>>>()?;
        let out = Tensor::stack(&outs, 1)?; // [B, K, 4 t_f + 1]
        let (k, tf) = (self.generators.len(), self.t_f);
        let loc = out.narrow(2, 0, 2 * tf)?.reshape((b, k, tf, 2))?;
        let raw = out.narrow(2, 2 * tf, 2 * tf)?.reshape((b, k, tf, 2))?;
        let scale = (softplus(&raw)? + self.min_scale)?;
        let logits = out.narrow(2, 4 * tf, 1)?.squeeze(2)?.contiguous()?;
        let probs = candle_nn::ops::softmax(&logits, D::Minus1)?;
        Ok(Prediction {
            loc,
            scale,
            logits,
            probs,
        })
    }
}

/// Read access for the fast twin (`fast/predictor.rs`).
impl MultiModalPredictor {
    /// Each generator's `fc1` (`Linear(2d, d)`), `fc2` (`Linear(d, d)`) and `head`
    /// (`Linear(d, 4 t_f + 1)`).
    pub(crate) fn generators(&self) -> impl Iterator<Item = (&Linear, &Linear, &Linear)> {
        self.generators.iter().map(|g| (&g.fc1, &g.fc2, &g.head))
    }
}
