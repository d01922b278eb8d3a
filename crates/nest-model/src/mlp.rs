//! The two-layer perceptron `nn.Sequential(Linear(i, h), ReLU, Linear(h, o))` of forming
//! (`Π_α`, `Π_β`), pooling (`λ`, personality, intention, willingness, vertex update) and the
//! relative readout (its geometry keys) (fast twin: `fast/mlp.rs`).
//!
//! Paper: *Neuromodulator* ("two-layer MLPs"), *Hypergraph Pooling*.
//!
//! Parameters `0.weight [h, i]`, `0.bias [h]`, `2.weight [o, h]`, `2.bias [o]` (absent with
//! [`Mlp2::new_no_output_bias`]), the `state_dict` keys of the PyTorch `nn.Sequential`.
//!
//! # Shapes
//! `[.., i] → [.., o]`.

use candle_core::Tensor;
use candle_nn::{Module, VarBuilder};

use crate::error::Result;
use crate::linear::Linear;

/// `nn.Sequential(Linear(i, h), ReLU, Linear(h, o))`, keys `0.*` and `2.*`.
#[derive(Debug, Clone)]
pub(crate) struct Mlp2 {
    first: Linear,
    second: Linear,
}

impl Mlp2 {
    pub(crate) fn new(i: usize, h: usize, o: usize, vb: VarBuilder) -> Result<Self> {
        Ok(Mlp2 {
            first: crate::linear::linear(i, h, vb.pp("0"))?,
            second: crate::linear::linear(h, o, vb.pp("2"))?,
        })
    }

    /// As [`Mlp2::new`] but the output layer has no bias (`Linear(h, o, bias=False)`), for a
    /// score that feeds a softmax, where a bias is unidentifiable and receives no gradient.
    pub(crate) fn new_no_output_bias(i: usize, h: usize, o: usize, vb: VarBuilder) -> Result<Self> {
        Ok(Mlp2 {
            first: crate::linear::linear(i, h, vb.pp("0"))?,
            second: crate::linear::linear_no_bias(h, o, vb.pp("2"))?,
        })
    }

    pub(crate) fn forward(&self, x: &Tensor) -> Result<Tensor> {
        Ok(self.second.forward(&self.first.forward_relu(x)?)?)
    }

    /// The first layer, `Linear(i, h)` (keys `0.*`).
    pub(crate) fn first(&self) -> &Linear {
        &self.first
    }

    /// The second layer, `Linear(h, o)` (keys `2.*`).
    pub(crate) fn second(&self) -> &Linear {
        &self.second
    }
}
