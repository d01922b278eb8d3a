//! Fast twin of [`crate::linear`]: a dense layer `y = x Wᵀ + b` on f32 rows, with `W`
//! **pre-transposed once** to `[in, out]` so that every product is one single-threaded `gemm`
//! call ([`crate::gemm`]) with the bias pre-filled into the output; and the ReLU.
//!
//! # Shapes
//! [`Dense`]: `x [rows, in]` (rows of any stride `≥ in`) → `y [rows, out]`.

use super::view::host;
use crate::error::Result;
use crate::gemm::gemm_strided;
use crate::linear::Linear;

/// A dense layer `y = x Wᵀ + b` with `W` stored transposed, `[in, out]`.
#[derive(Debug, Clone)]
pub(super) struct Dense {
    wt: Vec<f32>,
    bias: Option<Vec<f32>>,
    inp: usize,
    /// The output width.
    pub(super) out: usize,
}

impl Dense {
    /// From a PyTorch-layout weight `[out, in]` and optional bias `[out]`.
    pub(super) fn new(w: &[f32], bias: Option<Vec<f32>>, out: usize, inp: usize) -> Dense {
        let mut wt = vec![0f32; inp * out];
        for o in 0..out {
            for i in 0..inp {
                wt[i * out + o] = w[o * inp + i];
            }
        }
        Dense { wt, bias, inp, out }
    }

    /// The weights of a candle [`Linear`] (`weight [out, in]`, optional `bias [out]`).
    pub(super) fn from_linear(linear: &Linear) -> Result<Dense> {
        let (out, inp) = linear.weight().dims2()?;
        let bias = linear.bias().map(host).transpose()?;
        Ok(Dense::new(&host(linear.weight())?, bias, out, inp))
    }

    /// `y [rows, out]` for `x` rows of stride `x_rs`.
    pub(super) fn apply_strided(&self, x: &[f32], x_rs: usize, rows: usize, y: &mut Vec<f32>) {
        y.clear();
        match &self.bias {
            Some(b) => {
                y.reserve(rows * self.out);
                for _ in 0..rows {
                    y.extend_from_slice(b);
                }
            }
            None => y.resize(rows * self.out, 0.0),
        }
        gemm_strided(
            x,
            x_rs,
            rows,
            self.inp,
            &self.wt,
            self.out,
            y,
            self.bias.is_some(),
        );
    }

    /// `y [rows, out]` for `x [rows, in]`, into a reused buffer.
    pub(super) fn apply(&self, x: &[f32], rows: usize, y: &mut Vec<f32>) {
        self.apply_strided(x, self.inp, rows, y);
    }

    /// `y [rows, out]` for `x [rows, in]`.
    pub(super) fn forward(&self, x: &[f32], rows: usize) -> Vec<f32> {
        let mut y = Vec::new();
        self.apply(x, rows, &mut y);
        y
    }
}

/// `max(x, 0)` in place.
pub(super) fn relu(x: &mut [f32]) {
    for v in x {
        *v = v.max(0.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dense_equals_the_textbook_product() {
        // W [2, 3], b [2]; y = x Wᵀ + b, by hand.
        let w = [1.0, 2.0, 3.0, -1.0, 0.5, 0.0];
        let dense = Dense::new(&w, Some(vec![0.5, -0.5]), 2, 3);
        let x = [1.0, 1.0, 1.0, 2.0, 0.0, -1.0];
        let y = dense.forward(&x, 2);
        assert_eq!(y, vec![6.5, -1.0, -0.5, -2.5]);
    }
}
