//! Multi-head attention with the parameters and semantics of `torch.nn.MultiheadAttention`
//! (fast twin: `fast/attention.rs`).
//!
//! Paper: the attention of the transformer agent encoder (*Hypergraph Forming*, `F_a`) and of
//! the context fusion `F_c = Attn(Q = F_i, K = F_l, V = F_l)` (*Context Fusion*).
//!
//! Parameters (`batch_first = True`, `bias = True`, `kdim = vdim = d`):
//! `in_proj_weight [3d, d]` (rows `q | k | v`), `in_proj_bias [3d]`, `out_proj.weight [d, d]`,
//! `out_proj.bias [d]`. A checkpoint of this layer loads into PyTorch's module unchanged.
//!
//! `Attn(Q, K, V) = concat_h(softmax(Q_h K_hᵀ / √d_h) V_h) W_o + b_o`.
//!
//! **Key padding mask.** The mask is a validity mask (`1` = attend, `0` = padding), the
//! complement of PyTorch's boolean `key_padding_mask` (where `True` = ignore). Masked keys get
//! exactly zero weight. Where PyTorch returns NaN for a query whose keys are all masked, this
//! layer returns exactly zero (the output bias is not added either), so padded agents and
//! lane-less samples stay finite and contribute nothing.
//!
//! # Shapes
//! `query [B, L_q, d]`, `key`/`value [B, L_k, d]`, `key_valid [B, L_k]` → `[B, L_q, d]`;
//! attention weights `[B, heads, L_q, L_k]`.

use candle_core::{D, DType, Tensor};
use candle_nn::{Init, Module, VarBuilder};

use crate::linear::Linear;

use crate::error::{ModelError, Result};
use crate::norm::check_shape;

/// Subtracted from the score of a masked key. Large enough that `exp` underflows to exactly
/// zero, small enough to stay finite in f32.
const MASK_PENALTY: f64 = 1e30;

/// `torch.nn.MultiheadAttention(d, heads, batch_first = True)` with a validity key mask.
#[derive(Debug, Clone)]
pub struct MultiHeadAttention {
    in_proj_weight: Tensor,
    in_proj_bias: Tensor,
    out_proj: Linear,
    dim: usize,
    heads: usize,
}

impl MultiHeadAttention {
    /// Builds the layer under `vb` with PyTorch's initialisation (Xavier-uniform `in_proj_weight`,
    /// zero biases).
    ///
    /// # Errors
    /// [`ModelError::Config`] when `heads` is 0 or does not divide `dim`;
    /// [`ModelError::Candle`] when the variables cannot be created or loaded.
    pub fn new(dim: usize, heads: usize, vb: VarBuilder) -> Result<Self> {
        if heads == 0 || dim % heads != 0 {
            return Err(ModelError::Config {
                field: "heads",
                reason: format!("must be positive and divide the width {dim}, got {heads}"),
            });
        }
        let bound = (6.0 / (dim + 3 * dim) as f64).sqrt();
        let in_proj_weight = vb.get_with_hints(
            (3 * dim, dim),
            "in_proj_weight",
            Init::Uniform {
                lo: -bound,
                up: bound,
            },
        )?;
        let in_proj_bias = vb.get_with_hints(3 * dim, "in_proj_bias", Init::Const(0.0))?;
        let out = vb.pp("out_proj");
        let out_w = out.get_with_hints(
            (dim, dim),
            "weight",
            candle_nn::init::DEFAULT_KAIMING_UNIFORM,
        )?;
        let out_b = out.get_with_hints(dim, "bias", Init::Const(0.0))?;
        Ok(MultiHeadAttention {
            in_proj_weight,
            in_proj_bias,
            out_proj: Linear::new(out_w, Some(out_b)),
            dim,
            heads,
        })
    }

    /// Model width `d`.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Number of heads.
    pub fn heads(&self) -> usize {
        self.heads
    }

    /// Attention output.
    ///
    /// # Shapes
    /// `query [B, L_q, d]`, `key`, `value [B, L_k, d]`, `key_valid [B, L_k]` (f32, 1 = valid)
    /// → `[B, L_q, d]`.
    ///
    /// # Errors
    /// [`ModelError::Shape`] for inputs of the wrong shape; [`ModelError::Candle`] otherwise.
    pub fn forward(
        &self,
        query: &Tensor,
        key: &Tensor,
        value: &Tensor,
        key_valid: Option<&Tensor>,
    ) -> Result<Tensor> {
        if let Some(mask) = key_valid
            && crate::kernels::usable(query)
            && query.id() == key.id()
            && key.id() == value.id()
            && query.rank() == 3
        {
            return self.fused_self_attention(query, mask);
        }
        Ok(self.forward_with_weights(query, key, value, key_valid)?.0)
    }

    /// Self-attention through [`crate::kernels::self_attention`] (inside
    /// [`crate::kernels::fused`] only): the same function as [`MultiHeadAttention::forward`]
    /// with `query = key = value = x`, one node for the projections and one for the attention.
    fn fused_self_attention(&self, x: &Tensor, key_valid: &Tensor) -> Result<Tensor> {
        let d = self.dim;
        check_shape(x, "query", "[B, L, d]", &[None, None, Some(d)])?;
        let (b, l, _) = x.dims3()?;
        check_shape(key_valid, "key_valid", "[B, L_k]", &[Some(b), Some(l)])?;
        let qkv = crate::kernels::linear(
            &x.reshape((b * l, d))?,
            &self.in_proj_weight,
            Some(&self.in_proj_bias),
        )?;
        let merged = crate::kernels::self_attention(&qkv, key_valid, self.heads)?;
        let out = self.out_proj.forward(&merged)?.reshape((b, l, d))?;
        // 1 where the query has at least one valid key, else 0, as the composed path; skipped
        // (the same values) when every sequence has one.
        let any = key_valid.to_dtype(DType::F32)?.max_keepdim(1)?; // [B, 1]
        if any.min_all()?.to_scalar::<f32>()? > 0.5 {
            return Ok(out);
        }
        Ok(out.broadcast_mul(&any.reshape((b, 1, 1))?.to_dtype(out.dtype())?)?)
    }

    /// Attention output and the per-head attention weights.
    ///
    /// # Shapes
    /// As [`MultiHeadAttention::forward`]; weights `[B, heads, L_q, L_k]` (PyTorch's
    /// `average_attn_weights = False`), each row summing to 1 over valid keys or all zero.
    ///
    /// # Errors
    /// [`ModelError::Shape`] for inputs of the wrong shape; [`ModelError::Candle`] otherwise.
    pub fn forward_with_weights(
        &self,
        query: &Tensor,
        key: &Tensor,
        value: &Tensor,
        key_valid: Option<&Tensor>,
    ) -> Result<(Tensor, Tensor)> {
        self.attend(query, key, value, key_valid)
    }

    fn attend(
        &self,
        query: &Tensor,
        key: &Tensor,
        value: &Tensor,
        key_valid: Option<&Tensor>,
    ) -> Result<(Tensor, Tensor)> {
        let d = self.dim;
        check_shape(query, "query", "[B, L_q, d]", &[None, None, Some(d)])?;
        let (b, lq, _) = query.dims3()?;
        check_shape(key, "key", "[B, L_k, d]", &[Some(b), None, Some(d)])?;
        let lk = key.dim(1)?;
        check_shape(value, "value", "[B, L_k, d]", &[Some(b), Some(lk), Some(d)])?;
        if let Some(mask) = key_valid {
            check_shape(mask, "key_valid", "[B, L_k]", &[Some(b), Some(lk)])?;
        }
        let h = self.heads;
        let dh = d / h;
        let project = |x: &Tensor, part: usize| -> Result<Tensor> {
            let w = self.in_proj_weight.narrow(0, part * d, d)?;
            let bias = self.in_proj_bias.narrow(0, part * d, d)?;
            let len = x.dim(1)?;
            // One 2-D product over the flattened rows: a broadcast matmul's backward would
            // materialise one weight gradient per batch row (see `crate::linear`).
            let x = x.reshape((b * len, d))?;
            let y = if crate::kernels::usable(&x) {
                crate::kernels::linear(&x, &w, Some(&bias))?
            } else {
                crate::linear::add_row(&x.matmul(&w.t()?)?, &bias)?
            };
            Ok(y.reshape((b, len, h, dh))?.transpose(1, 2)?.contiguous()?)
        };
        let q = (project(query, 0)? * (1.0 / (dh as f64).sqrt()))?;
        let k = project(key, 1)?;
        let v = project(value, 2)?;
        let mut scores = q.matmul(&k.t()?.contiguous()?)?; // [B, H, L_q, L_k]
        let mask = match key_valid {
            Some(m) => Some(m.reshape((b, 1, 1, lk))?),
            None => None,
        };
        if let Some(m) = &mask {
            scores = scores.broadcast_add(&((m - 1.0)? * MASK_PENALTY)?)?;
        }
        let mut weights = candle_nn::ops::softmax(&scores, D::Minus1)?;
        if let Some(m) = &mask {
            weights = weights.broadcast_mul(m)?;
        }
        let heads_out = weights.matmul(&v)?; // [B, H, L_q, d_h]
        let merged = heads_out.transpose(1, 2)?.reshape((b, lq, d))?;
        let mut out = self.out_proj.forward(&merged)?;
        if let Some(m) = key_valid {
            // 1 where the query has at least one valid key, else 0 (no bias, no NaN).
            let any = m.max_keepdim(1)?.reshape((b, 1, 1))?;
            out = out.broadcast_mul(&any)?;
        }
        Ok((out, weights))
    }
}

/// Read access for the fast twin (`fast/attention.rs`).
impl MultiHeadAttention {
    /// `in_proj_weight [3d, d]`, rows `q | k | v`.
    pub(crate) fn in_proj_weight(&self) -> &Tensor {
        &self.in_proj_weight
    }

    /// `in_proj_bias [3d]`.
    pub(crate) fn in_proj_bias(&self) -> &Tensor {
        &self.in_proj_bias
    }

    /// `out_proj`, `Linear(d, d)`.
    pub(crate) fn out_proj(&self) -> &Linear {
        &self.out_proj
    }
}
