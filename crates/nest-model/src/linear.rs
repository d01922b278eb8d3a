//! `Linear` layers that apply to inputs of any rank by flattening the leading dimensions
//! (fast twin: `fast/linear.rs`).
//!
//! Paper: none (an implementation detail). `candle_nn::Linear` multiplies a 3-D or 4-D input
//! with its weight *broadcast* over the leading dimensions; the backward pass of that
//! broadcast materialises one `[out, in]` gradient per leading index before summing them
//! (e.g. 2 600 copies of a 64 × 64 matrix for one encoder layer of one batch), which made
//! training about eight times slower than the forward pass. This wrapper reshapes
//! `[.., in] → [M, in]`, applies one 2-D matrix product and reshapes back: the same values and
//! the same `weight` / `bias` keys (`torch.nn.Linear`'s), with a backward pass of one
//! `[out, in]` product.
//!
//! # Shapes
//! `[.., in] → [.., out]`; `weight [out, in]`, `bias [out]`.

use candle_core::{Module, Tensor};
use candle_nn::{Init, VarBuilder};

/// `y = x Wᵀ + b` over the last dimension of an input of any rank (see the module docs).
#[derive(Debug, Clone)]
pub struct Linear {
    inner: candle_nn::Linear,
}

impl Linear {
    /// A layer from its weight `[out, in]` and optional bias `[out]`.
    pub fn new(weight: Tensor, bias: Option<Tensor>) -> Self {
        Linear {
            inner: candle_nn::Linear::new(weight, bias),
        }
    }

    /// The weight `[out, in]`.
    pub fn weight(&self) -> &Tensor {
        self.inner.weight()
    }

    /// The bias `[out]`, if any.
    pub fn bias(&self) -> Option<&Tensor> {
        self.inner.bias()
    }
}

impl Linear {
    /// `relu(x Wᵀ + b)`: one fused node inside [`crate::kernels::fused`] (layers with a bias),
    /// else [`Module::forward`] and candle's `relu`.
    ///
    /// # Shapes
    /// `[.., in] → [.., out]`.
    ///
    /// # Errors
    /// A candle error when the shapes disagree.
    pub fn forward_relu(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        if let Some(b) = self.inner.bias()
            && crate::kernels::usable(x)
        {
            let dims = x.dims();
            let (lead, last) = dims.split_at(dims.len().saturating_sub(1));
            let rows: usize = lead.iter().product();
            let x2 = x.reshape((rows, last.first().copied().unwrap_or(1)))?;
            let y = crate::kernels::linear_relu(&x2, self.inner.weight(), b)?;
            let mut out = lead.to_vec();
            out.push(y.dim(1)?);
            return y.reshape(out);
        }
        self.forward(x)?.relu()
    }
}

impl Module for Linear {
    fn forward(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        let dims = x.dims();
        let (lead, last) = dims.split_at(dims.len().saturating_sub(1));
        let in_dim = last.first().copied().unwrap_or(1);
        let rows: usize = lead.iter().product();
        let x = x.reshape((rows, in_dim))?;
        let y = if crate::kernels::usable(&x) {
            crate::kernels::linear(&x, self.inner.weight(), self.inner.bias())?
        } else {
            let y = x.matmul(&self.inner.weight().t()?)?;
            match self.inner.bias() {
                Some(b) => add_row(&y, b)?,
                None => y,
            }
        };
        let mut out = lead.to_vec();
        out.push(y.dim(1)?);
        y.reshape(out)
    }
}

/// `x + 1 vᵀ` for `x [R, d]` and a parameter vector `v [d]`, written as a rank-1 matrix product
/// so that the backward pass sums the gradient over the rows with one matrix product.
///
/// candle's backward of `broadcast_add` reduces over the leading dimension with an integer
/// division per element and reduced dimension; for the `[R, d]` activations of a batch that was
/// the single largest cost of training. Values are identical (one product with 1.0).
///
/// # Shapes
/// `x [R, d]`, `v [d]` → `[R, d]`.
///
/// # Errors
/// A candle error when the shapes disagree.
pub fn add_row(x: &Tensor, v: &Tensor) -> candle_core::Result<Tensor> {
    x + rows_of(v, x.dim(0)?)?
}

/// `x ⊙ 1 vᵀ` (each row multiplied element-wise by `v`), with the same backward trick as
/// [`add_row`].
///
/// # Shapes
/// `x [R, d]`, `v [d]` → `[R, d]`.
///
/// # Errors
/// A candle error when the shapes disagree.
pub fn mul_row(x: &Tensor, v: &Tensor) -> candle_core::Result<Tensor> {
    x * rows_of(v, x.dim(0)?)?
}

/// `1_R vᵀ`: `v [d]` repeated on `R` rows as a matrix product `[R, 1] × [1, d]`.
fn rows_of(v: &Tensor, rows: usize) -> candle_core::Result<Tensor> {
    let d = v.elem_count();
    Tensor::ones((rows, 1), v.dtype(), v.device())?.matmul(&v.reshape((1, d))?)
}

/// A layer with bias, initialised as `torch.nn.Linear` is (Kaiming-uniform with `a = √5`):
/// weight and bias uniform on `±1/sqrt(in)`. (candle's `linear` draws the weight Kaiming-normal
/// with the ReLU gain, about 2.4 times wider, which made the untrained predictor's outputs tens
/// of metres large.)
///
/// # Errors
/// A candle error if the variables cannot be created or loaded.
pub fn linear(in_dim: usize, out_dim: usize, vb: VarBuilder) -> candle_core::Result<Linear> {
    let weight = vb.get_with_hints((out_dim, in_dim), "weight", torch_uniform(in_dim))?;
    let bias = vb.get_with_hints(out_dim, "bias", torch_uniform(in_dim))?;
    Ok(Linear::new(weight, Some(bias)))
}

/// `U(−1/sqrt(fan_in), 1/sqrt(fan_in))`, `torch.nn.Linear`'s initialisation of both tensors.
fn torch_uniform(fan_in: usize) -> Init {
    let bound = 1. / (fan_in.max(1) as f64).sqrt();
    Init::Uniform {
        lo: -bound,
        up: bound,
    }
}

/// A layer without bias (`torch.nn.Linear(.., bias=False)`).
///
/// # Errors
/// A candle error if the variable cannot be created or loaded.
pub fn linear_no_bias(
    in_dim: usize,
    out_dim: usize,
    vb: VarBuilder,
) -> candle_core::Result<Linear> {
    let weight = vb.get_with_hints((out_dim, in_dim), "weight", torch_uniform(in_dim))?;
    Ok(Linear::new(weight, None))
}
