//! Fast twin of [`crate::mlp`]: `nn.Sequential(Linear, ReLU, Linear)` on f32 rows.
//!
//! # Shapes
//! [`Mlp::forward`]: `x [rows, i]` → `[rows, o]`.

use super::linear::{Dense, relu};
use crate::error::Result;
use crate::mlp::Mlp2;

/// `nn.Sequential(Linear, ReLU, Linear)`, as [`Mlp2`].
#[derive(Debug, Clone)]
pub(super) struct Mlp {
    first: Dense,
    second: Dense,
}

impl Mlp {
    /// The weights of a candle [`Mlp2`].
    pub(super) fn new(mlp: &Mlp2) -> Result<Mlp> {
        Ok(Mlp {
            first: Dense::from_linear(mlp.first())?,
            second: Dense::from_linear(mlp.second())?,
        })
    }

    /// `[rows, o]` for `x [rows, i]`.
    pub(super) fn forward(&self, x: &[f32], rows: usize) -> Vec<f32> {
        let mut h = self.first.forward(x, rows);
        relu(&mut h);
        self.second.forward(&h, rows)
    }
}
