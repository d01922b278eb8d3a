//! Fast twin of [`crate::predictor`]: the `K` generators on `[F_c, F_{a,0}]`, their first
//! layers side by side as one product, then the Laplace scales (`softplus + min_scale`) and the
//! mode probabilities (softmax of the logits). The location decoding (kinematic, CV prior) is
//! the model's, in `fast/model.rs`.
//!
//! # Shapes
//! [`Predictor::raw`]: `x [Bc, 2d]` → `[Bc, K, 4 t_f + 1]` (per mode `2 t_f` locations,
//! `2 t_f` raw scales, one logit). [`Predictor::laplace`]: → `scale [Bc, K, t_f, 2]`,
//! `logits`, `probs [Bc, K]`.

use super::linear::{Dense, relu};
use super::view::host;
use crate::error::Result;
use crate::predictor::MultiModalPredictor;

/// The multi-modal predictor, as [`MultiModalPredictor`].
#[derive(Debug, Clone)]
pub(super) struct Predictor {
    /// Every generator's `fc1` side by side: `2d → K·d`.
    fc1: Dense,
    fc2: Vec<Dense>,
    head: Vec<Dense>,
}

impl Predictor {
    /// The weights of a candle [`MultiModalPredictor`].
    pub(super) fn new(predictor: &MultiModalPredictor) -> Result<Predictor> {
        let (mut fc1_w, mut fc1_b) = (Vec::new(), Vec::new());
        let (mut fc2, mut head) = (Vec::new(), Vec::new());
        let mut shape = (0, 0);
        for (first, second, out) in predictor.generators() {
            let (d, inp) = first.weight().dims2()?;
            shape = (shape.0 + d, inp);
            fc1_w.extend(host(first.weight())?);
            if let Some(b) = first.bias() {
                fc1_b.extend(host(b)?);
            }
            fc2.push(Dense::from_linear(second)?);
            head.push(Dense::from_linear(out)?);
        }
        Ok(Predictor {
            fc1: Dense::new(&fc1_w, Some(fc1_b), shape.0, shape.1),
            fc2,
            head,
        })
    }

    /// Predicted modes `K`.
    fn modes(&self) -> usize {
        self.head.len()
    }

    /// The generators' raw outputs `[Bc, K, 4 t_f + 1]` for `x [Bc, 2d]`.
    pub(super) fn raw(&self, x: &[f32], bc: usize) -> Vec<f32> {
        let kk = self.modes();
        let d = self.fc1.out / kk.max(1);
        let head_out = self.head.first().map_or(0, |h| h.out);
        let mut h1 = self.fc1.forward(x, bc);
        relu(&mut h1);
        let mut raw = vec![0f32; bc * kk * head_out]; // [Bc, K, 4 t_f + 1]
        let (mut h2, mut o) = (Vec::new(), Vec::new());
        for g in 0..kk {
            self.fc2[g].apply_strided(&h1[g * d..], kk * d, bc, &mut h2);
            relu(&mut h2);
            self.head[g].apply(&h2, bc, &mut o);
            for slot in 0..bc {
                raw[(slot * kk + g) * head_out..(slot * kk + g + 1) * head_out]
                    .copy_from_slice(&o[slot * head_out..(slot + 1) * head_out]);
            }
        }
        raw
    }

    /// `scale [Bc, K, t_f, 2]`, `logits` and `probs [Bc, K]` of the raw outputs
    /// `[Bc, K, 4 t_f + 1]`.
    pub(super) fn laplace(
        &self,
        raw: &[f32],
        tf: usize,
        min_scale: f64,
    ) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
        let kk = self.modes();
        let head_out = 4 * tf + 1;
        let bc = raw.len() / (kk * head_out).max(1);
        let min_scale = min_scale as f32;
        let mut scale = vec![0f32; bc * kk * tf * 2];
        let mut logits = vec![0f32; bc * kk];
        let mut probs = vec![0f32; bc * kk];
        for slot in 0..bc {
            for g in 0..kk {
                let out = &raw[(slot * kk + g) * head_out..(slot * kk + g + 1) * head_out];
                let sc = &mut scale[(slot * kk + g) * tf * 2..(slot * kk + g + 1) * tf * 2];
                for (s, &r) in sc.iter_mut().zip(&out[2 * tf..4 * tf]) {
                    *s = (r.max(0.0) + ((-r.abs()).exp() + 1.0).ln()) + min_scale;
                }
                logits[slot * kk + g] = out[4 * tf];
            }
            let lg = &logits[slot * kk..(slot + 1) * kk];
            let max = lg.iter().copied().fold(f32::NEG_INFINITY, f32::max);
            let pr = &mut probs[slot * kk..(slot + 1) * kk];
            let mut sum = 0f32;
            for (p, &z) in pr.iter_mut().zip(lg) {
                *p = (z - max).exp();
                sum += *p;
            }
            for p in pr.iter_mut() {
                *p /= sum;
            }
        }
        (scale, logits, probs)
    }
}
