//! Fast twin of [`crate::norm`]: `torch.nn.LayerNorm` over f32 rows, in place, with the
//! rounding of [`LayerNorm`]'s candle operations (`x · (1/d)` for the means).
//!
//! # Shapes
//! [`Norm::apply`]: `x [R, d]` → `[R, d]`, normalised over each row.

use super::view::host;
use crate::error::Result;
use crate::norm::LayerNorm;

/// `torch.nn.LayerNorm` over rows of width `weight.len()`, in place, as [`LayerNorm`].
#[derive(Debug, Clone)]
pub(super) struct Norm {
    weight: Vec<f32>,
    bias: Vec<f32>,
}

impl Norm {
    /// The weights of a candle [`LayerNorm`].
    pub(super) fn new(norm: &LayerNorm) -> Result<Norm> {
        Ok(Norm {
            weight: host(norm.weight())?,
            bias: host(norm.bias())?,
        })
    }

    /// Normalises every row of `x` in place.
    pub(super) fn apply(&self, x: &mut [f32]) {
        let d = self.weight.len();
        // `x · (1/d)` as candle's `tensor / d` (an affine product), for the same rounding.
        let inv_d = (1.0 / d as f64) as f32;
        let eps = LayerNorm::EPS as f32;
        for row in x.chunks_exact_mut(d) {
            let mean = lane_sum(row, |v| v) * inv_d;
            for v in row.iter_mut() {
                *v -= mean;
            }
            let denom = (lane_sum(row, |v| v * v) * inv_d + eps).sqrt();
            for ((v, w), b) in row.iter_mut().zip(&self.weight).zip(&self.bias) {
                *v = (*v / denom) * w + b;
            }
        }
    }
}

/// `Σ f(x_i)` with 16 partial sums (one AVX-512 register; a single running sum would not
/// vectorise).
fn lane_sum(x: &[f32], f: impl Fn(f32) -> f32) -> f32 {
    let mut acc = [0f32; 16];
    let chunks = x.chunks_exact(16);
    let tail = chunks.remainder();
    for c in chunks {
        for (a, &v) in acc.iter_mut().zip(c) {
            *a += f(v);
        }
    }
    let mut total = acc.iter().sum::<f32>();
    for &v in tail {
        total += f(v);
    }
    total
}
