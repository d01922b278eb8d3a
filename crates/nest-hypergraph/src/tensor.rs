//! Differentiable hypergraph aggregations on candle tensors (feature `candle`, on by default).
//!
//! The same operations as [`crate::aggregate`], built from `index_select` (gather the
//! members' rows) and `index_add` (scatter-add them into their hyperedge or vertex), both of
//! which candle differentiates. Cost is `O(nnz · d)`: no dense `[n, m]` matrix is formed.
//!
//! # Shapes
//! - vertex features `X`: `[n, d]`
//! - hyperedge features `Y`: `[m, d]`
//! - per-entry weights (for example attention weights `λ_i`, or a relaxed membership `E_ij`
//!   that must receive gradient): `[nnz]`, in vertex-major entry order (the order of
//!   [`Incidence::entries`], of [`TensorIncidence::vertex_index`] and of
//!   [`TensorIncidence::edge_index`])
//!
//! A batch of scenes is one [`TensorIncidence`] built from [`Incidence::block_diagonal`] with
//! the scenes' vertex features stacked along dimension 0.
//!
//! # Example
//! ```
//! use candle_core::{Device, Tensor};
//! use nest_hypergraph::{Aggregation, Incidence, tensor::TensorIncidence};
//! let h = Incidence::try_from_pairs(3, 2, [(0, 0), (1, 0), (1, 1), (2, 1)])?;
//! let th = TensorIncidence::new(&h, &Device::Cpu)?;
//! let x = Tensor::new(&[[1f32, 0.], [2., 0.], [4., 1.]], &Device::Cpu)?;
//! let y = th.vertex_to_edge(&x, Aggregation::Sum)?;
//! assert_eq!(y.to_vec2::<f32>()?, vec![vec![3., 0.], vec![6., 1.]]);
//! # Ok::<(), nest_hypergraph::HypergraphError>(())
//! ```

use candle_core::{DType, Device, Tensor};

use crate::aggregate::Aggregation;
use crate::error::{HypergraphError, Result};
use crate::incidence::Incidence;

/// An [`Incidence`] uploaded to a device as index and weight tensors.
#[derive(Debug, Clone)]
pub struct TensorIncidence {
    n: usize,
    m: usize,
    nnz: usize,
    vertex_index: Tensor,
    edge_index: Tensor,
    weights: Tensor,
    inv_edge_size: Tensor,
    inv_vertex_degree: Tensor,
}

impl TensorIncidence {
    /// Uploads `h` to `device`.
    ///
    /// # Errors
    /// [`HypergraphError::Candle`] when the device rejects the allocation;
    /// [`HypergraphError::InvalidParameter`] when an index does not fit in `u32`.
    ///
    /// # Complexity
    /// `O(n + m + nnz)`.
    pub fn new(h: &Incidence, device: &Device) -> Result<Self> {
        let (n, m, nnz) = (h.n_vertices(), h.n_edges(), h.nnz());
        if u32::try_from(n.max(m)).is_err() {
            return Err(HypergraphError::InvalidParameter {
                name: "incidence",
                reason: format!("{n} vertices / {m} hyperedges exceed u32 tensor indices"),
            });
        }
        let mut vi = Vec::with_capacity(nnz);
        let mut ei = Vec::with_capacity(nnz);
        let mut w = Vec::with_capacity(nnz);
        for (v, e, weight) in h.entries() {
            vi.push(v as u32);
            ei.push(e as u32);
            w.push(weight);
        }
        let inv = |counts: Vec<usize>| -> Vec<f32> {
            counts
                .into_iter()
                .map(|c| if c == 0 { 0.0 } else { 1.0 / c as f32 })
                .collect()
        };
        Ok(TensorIncidence {
            n,
            m,
            nnz,
            vertex_index: Tensor::from_vec(vi, nnz, device)?,
            edge_index: Tensor::from_vec(ei, nnz, device)?,
            weights: Tensor::from_vec(w, nnz, device)?,
            inv_edge_size: Tensor::from_vec(inv(h.edge_sizes()), (m, 1), device)?,
            inv_vertex_degree: Tensor::from_vec(inv(h.vertex_degrees()), (n, 1), device)?,
        })
    }

    /// Number of vertices `n`.
    pub fn n_vertices(&self) -> usize {
        self.n
    }

    /// Number of hyperedges `m`.
    pub fn n_edges(&self) -> usize {
        self.m
    }

    /// Number of entries.
    pub fn nnz(&self) -> usize {
        self.nnz
    }

    /// Vertex of every entry, `u32 [nnz]`, vertex-major order.
    pub fn vertex_index(&self) -> &Tensor {
        &self.vertex_index
    }

    /// Hyperedge of every entry, `u32 [nnz]`, vertex-major order.
    pub fn edge_index(&self) -> &Tensor {
        &self.edge_index
    }

    /// The stored entry weights `H_ve`, `f32 [nnz]`.
    pub fn weights(&self) -> &Tensor {
        &self.weights
    }

    /// Vertex-to-hyperedge aggregation `[n, d] → [m, d]` (formulas in [`crate::aggregate`]).
    ///
    /// # Errors
    /// [`HypergraphError::SizeMismatch`] when `x` is not `[n, d]`; candle errors otherwise.
    ///
    /// # Complexity
    /// `O((m + nnz) d)`.
    pub fn vertex_to_edge(&self, x: &Tensor, agg: Aggregation) -> Result<Tensor> {
        let y = match agg {
            Aggregation::WeightedSum => self.vertex_to_edge_with(x, &self.weights)?,
            Aggregation::Sum | Aggregation::Mean => self.scatter(
                x,
                self.n,
                &self.vertex_index,
                &self.edge_index,
                self.m,
                None,
            )?,
        };
        Ok(match agg {
            Aggregation::Mean => y.broadcast_mul(&self.inv_edge_size.to_dtype(y.dtype())?)?,
            _ => y,
        })
    }

    /// Hyperedge-to-vertex aggregation `[m, d] → [n, d]` (formulas in [`crate::aggregate`]).
    ///
    /// # Errors
    /// [`HypergraphError::SizeMismatch`] when `y` is not `[m, d]`; candle errors otherwise.
    ///
    /// # Complexity
    /// `O((n + nnz) d)`.
    pub fn edge_to_vertex(&self, y: &Tensor, agg: Aggregation) -> Result<Tensor> {
        let x = match agg {
            Aggregation::WeightedSum => self.edge_to_vertex_with(y, &self.weights)?,
            Aggregation::Sum | Aggregation::Mean => self.scatter(
                y,
                self.m,
                &self.edge_index,
                &self.vertex_index,
                self.n,
                None,
            )?,
        };
        Ok(match agg {
            Aggregation::Mean => x.broadcast_mul(&self.inv_vertex_degree.to_dtype(x.dtype())?)?,
            _ => x,
        })
    }

    /// `Y_e = Σ_{v ∈ e} w_k X_v` with caller-supplied entry weights `w: [nnz]` that receive
    /// gradient (for example the learnable `λ_i` of NEST's vertex-to-hyperedge pooling, or a
    /// straight-through membership).
    ///
    /// # Errors
    /// [`HypergraphError::SizeMismatch`] for a wrong `x` or `w` shape.
    ///
    /// # Complexity
    /// `O((m + nnz) d)`.
    pub fn vertex_to_edge_with(&self, x: &Tensor, w: &Tensor) -> Result<Tensor> {
        self.scatter(
            x,
            self.n,
            &self.vertex_index,
            &self.edge_index,
            self.m,
            Some(w),
        )
    }

    /// `X_v = Σ_{e ∋ v} w_k Y_e` with caller-supplied entry weights `w: [nnz]`.
    ///
    /// # Errors
    /// [`HypergraphError::SizeMismatch`] for a wrong `y` or `w` shape.
    ///
    /// # Complexity
    /// `O((n + nnz) d)`.
    pub fn edge_to_vertex_with(&self, y: &Tensor, w: &Tensor) -> Result<Tensor> {
        self.scatter(
            y,
            self.m,
            &self.edge_index,
            &self.vertex_index,
            self.n,
            Some(w),
        )
    }

    /// The HGNN convolution `D_v^{-1/2} H W D_e^{-1} Hᵀ D_v^{-1/2} X` of
    /// [`crate::aggregate::hgnn_conv`], differentiable in `X` and in the hyperedge weights
    /// `edge_weights: [m]` (all ones when `None`).
    ///
    /// # Errors
    /// [`HypergraphError::SizeMismatch`] for a wrong `x` or `edge_weights` shape.
    ///
    /// # Complexity
    /// `O((n + m + nnz) d)`.
    pub fn hgnn_conv(&self, x: &Tensor, edge_weights: Option<&Tensor>) -> Result<Tensor> {
        let dtype = x.dtype();
        let device = x.device();
        let h = self.weights.to_dtype(dtype)?;
        let w_e = match edge_weights {
            Some(w) => {
                check_dims("hyperedge weights [m]", w, &[self.m])?;
                w.to_dtype(dtype)?
            }
            None => Tensor::ones(self.m, dtype, device)?,
        };
        // d_v = Σ_e H_ve w_e, d_e = Σ_v H_ve.
        let (dv, de) = if self.nnz == 0 {
            (
                Tensor::zeros(self.n, dtype, device)?,
                Tensor::zeros(self.m, dtype, device)?,
            )
        } else {
            let hw = h.mul(&w_e.index_select(&self.edge_index, 0)?)?;
            (
                Tensor::zeros(self.n, dtype, device)?.index_add(&self.vertex_index, &hw, 0)?,
                Tensor::zeros(self.m, dtype, device)?.index_add(&self.edge_index, &h, 0)?,
            )
        };
        let dv_isqrt = pseudo_inverse(&dv, true)?.unsqueeze(1)?;
        let edge_scale = w_e.mul(&pseudo_inverse(&de, false)?)?.unsqueeze(1)?;
        let xs = x.broadcast_mul(&dv_isqrt)?;
        let y = self
            .vertex_to_edge_with(&xs, &h)?
            .broadcast_mul(&edge_scale)?;
        Ok(self.edge_to_vertex_with(&y, &h)?.broadcast_mul(&dv_isqrt)?)
    }

    /// `out[dst[k]] += w[k] · src[src_idx[k]]` over all entries `k`; `src: [rows, d]`.
    fn scatter(
        &self,
        src: &Tensor,
        rows: usize,
        src_idx: &Tensor,
        dst_idx: &Tensor,
        out_rows: usize,
        w: Option<&Tensor>,
    ) -> Result<Tensor> {
        let d = feature_dim(src, rows)?;
        let out = Tensor::zeros((out_rows, d), src.dtype(), src.device())?;
        if let Some(w) = w {
            check_dims("entry weights [nnz]", w, &[self.nnz])?;
        }
        if self.nnz == 0 {
            return Ok(out);
        }
        let mut gathered = src.index_select(src_idx, 0)?;
        if let Some(w) = w {
            gathered = gathered.broadcast_mul(&w.to_dtype(src.dtype())?.unsqueeze(1)?)?;
        }
        Ok(out.index_add(dst_idx, &gathered, 0)?)
    }
}

/// `1/a` (or `1/√a` when `sqrt`) where `a > 0`, else 0; differentiable where `a > 0`.
fn pseudo_inverse(a: &Tensor, sqrt: bool) -> Result<Tensor> {
    let positive = a.gt(0.0)?;
    let safe = positive.where_cond(a, &a.ones_like()?)?;
    let inv = if sqrt {
        safe.sqrt()?.recip()?
    } else {
        safe.recip()?
    };
    Ok(positive.where_cond(&inv, &a.zeros_like()?)?)
}

fn feature_dim(t: &Tensor, rows: usize) -> Result<usize> {
    match t.dims() {
        &[r, d] if r == rows => Ok(d),
        &[r, _] => Err(HypergraphError::SizeMismatch {
            what: "feature rows vs incidence size",
            left: r,
            right: rows,
        }),
        dims => Err(HypergraphError::SizeMismatch {
            what: "feature tensor rank (expected [rows, d])",
            left: dims.len(),
            right: 2,
        }),
    }
}

fn check_dims(what: &'static str, t: &Tensor, expected: &[usize]) -> Result<()> {
    if t.dims() == expected {
        Ok(())
    } else {
        Err(HypergraphError::LengthMismatch {
            what,
            expected: expected.iter().product(),
            actual: t.elem_count(),
        })
    }
}

/// The dense incidence `[n, m]` as a tensor, for tests and small reference computations.
///
/// # Complexity
/// `O(n m)` memory.
pub fn dense_tensor(h: &Incidence, device: &Device) -> Result<Tensor> {
    Ok(
        Tensor::from_vec(h.to_dense(), (h.n_vertices(), h.n_edges()), device)?
            .to_dtype(DType::F32)?,
    )
}
