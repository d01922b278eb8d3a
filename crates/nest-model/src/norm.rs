//! Layer normalisation with a backward pass, and the small tensor helpers the layers share
//! (fast twin: `fast/norm.rs`).
//!
//! Paper: no section of its own; used by the transformer agent encoder (*Hypergraph Forming*)
//! and the lane encoder (*Context Fusion*).
//!
//! `candle_nn::LayerNorm` dispatches contiguous inputs to a fused kernel that has no backward
//! pass, so a model trained through it would silently leave its norms (and everything before
//! them) without gradients. [`LayerNorm`] here computes the same function from differentiable
//! primitives and names its parameters like `torch.nn.LayerNorm` (`weight`, `bias`).
//!
//! # Shapes
//! [`LayerNorm::forward`]: `[.., d]` → `[.., d]`, normalised over the last dimension.

use candle_core::{D, Tensor};
use candle_nn::{Init, Module, VarBuilder};

use crate::error::{ModelError, Result};

/// `torch.nn.LayerNorm(d, eps = 1e-5)` over the last dimension.
#[derive(Debug, Clone)]
pub struct LayerNorm {
    weight: Tensor,
    bias: Tensor,
    eps: f64,
}

impl LayerNorm {
    /// PyTorch's default epsilon.
    pub const EPS: f64 = 1e-5;

    /// Parameters `weight [d]` (ones) and `bias [d]` (zeros) under `vb`.
    ///
    /// # Errors
    /// [`ModelError::Candle`] when the variables cannot be created or loaded.
    pub fn new(dim: usize, vb: VarBuilder) -> Result<Self> {
        let weight = vb.get_with_hints(dim, "weight", Init::Const(1.0))?;
        let bias = vb.get_with_hints(dim, "bias", Init::Const(0.0))?;
        Ok(LayerNorm {
            weight,
            bias,
            eps: Self::EPS,
        })
    }
}

impl Module for LayerNorm {
    fn forward(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        let dims = x.dims().to_vec();
        let width = x.dim(D::Minus1)?;
        let d = width as f64;
        // Rows flattened to `[R, d]`, the affine part through `crate::linear`'s row products
        // (a fast backward for `weight` and `bias`).
        let x = x.reshape(((), width))?;
        if crate::kernels::usable(&x) {
            return crate::kernels::layer_norm(&x, &self.weight, &self.bias, self.eps)?
                .reshape(dims);
        }
        let centred = x.broadcast_sub(&(x.sum_keepdim(D::Minus1)? / d)?)?;
        let var = (centred.sqr()?.sum_keepdim(D::Minus1)? / d)?;
        let normed = centred.broadcast_div(&(var + self.eps)?.sqrt()?)?;
        crate::linear::add_row(&crate::linear::mul_row(&normed, &self.weight)?, &self.bias)?
            .reshape(dims)
    }
}

/// Numerically stable `softplus(x) = ln(1 + e^x) = max(x, 0) + ln(1 + e^{-|x|})`.
///
/// # Errors
/// [`ModelError::Candle`] on a tensor failure.
pub fn softplus(x: &Tensor) -> Result<Tensor> {
    let tail = (x.abs()?.neg()?.exp()? + 1.0)?.log()?;
    Ok((x.relu()? + tail)?)
}

/// Checks that `t` has `expected.len()` dimensions and the given sizes where `Some`.
///
/// # Errors
/// [`ModelError::Shape`] naming `what` and the symbolic shape `symbols`.
pub(crate) fn check_shape(
    t: &Tensor,
    what: &'static str,
    symbols: &str,
    expected: &[Option<usize>],
) -> Result<()> {
    let dims = t.dims();
    let ok = dims.len() == expected.len()
        && dims
            .iter()
            .zip(expected)
            .all(|(d, e)| e.is_none_or(|e| e == *d));
    if ok {
        Ok(())
    } else {
        Err(ModelError::Shape {
            what,
            expected: symbols.to_string(),
            got: dims.to_vec(),
        })
    }
}

/// Read access for the fast twin (`fast/norm.rs`).
impl LayerNorm {
    /// The scale `weight [d]`.
    pub(crate) fn weight(&self) -> &Tensor {
        &self.weight
    }

    /// The shift `bias [d]`.
    pub(crate) fn bias(&self) -> &Tensor {
        &self.bias
    }
}
