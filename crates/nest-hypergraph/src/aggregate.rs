//! Hypergraph message passing on plain row-major `f32` features, in `O(nnz · d)`.
//!
//! # Shapes
//! - vertex features `X`: `[n, d]` row-major, `x[v * d + k]`
//! - hyperedge features `Y`: `[m, d]` row-major
//!
//! With `H ∈ R^{n × m}` the incidence (entry weights `H_ve`, `1` when unweighted):
//!
//! | operation | [`Aggregation::Sum`] | [`Aggregation::WeightedSum`] | [`Aggregation::Mean`] |
//! |---|---|---|---|
//! | [`vertex_to_edge`] `[n,d] → [m,d]` | `Y_e = Σ_{v∈e} X_v` | `Y_e = Σ_{v∈e} H_ve X_v` | `Y_e = (1/δ(e)) Σ_{v∈e} X_v` |
//! | [`edge_to_vertex`] `[m,d] → [n,d]` | `X_v = Σ_{e∋v} Y_e` | `X_v = Σ_{e∋v} H_ve Y_e` | `X_v = (1/deg(v)) Σ_{e∋v} Y_e` |
//!
//! `Sum` is `Aᵀ X` / `A Y` for the 0/1 pattern `A` of `H`, `WeightedSum` is `Hᵀ X` / `H Y`.
//! An empty hyperedge (or a vertex in no hyperedge) receives zeros under every aggregation.
//! [`hgnn_conv`] is the normalised hypergraph convolution of HGNN (Feng et al., AAAI 2019).
//!
//! Batches of independent scenes go through the same functions on a
//! [`crate::BlockDiagonal`] incidence with the scenes' features concatenated.
//!
//! Every function accumulates in a fixed order (by the sorted member lists), so results are
//! bit-identical from run to run.

#[cfg(doc)]
use crate::HypergraphError;
use crate::error::{Result, check_finite, check_len};
use crate::incidence::Incidence;

/// How messages arriving at one hyperedge (or one vertex) are combined.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "snake_case")]
pub enum Aggregation {
    /// Plain sum over members; entry weights are ignored.
    Sum,
    /// Sum over members, each message scaled by its entry weight `H_ve`.
    #[default]
    WeightedSum,
    /// Mean over members (unweighted); zero when there are no members.
    Mean,
}

/// Vertex-to-hyperedge aggregation `[n, d] → [m, d]`, see the [module docs](self) for the
/// formulas.
///
/// # Errors
/// [`HypergraphError::LengthMismatch`] when `x.len() != n * d`.
///
/// # Complexity
/// `O(m d + nnz d)` time, `O(m d)` memory for the result.
///
/// # Example
/// ```
/// use nest_hypergraph::{Incidence, aggregate::{vertex_to_edge, Aggregation}};
/// let h = Incidence::try_from_pairs(3, 1, [(0, 0), (2, 0)])?;
/// let x = [1.0, 10.0, 2.0, 20.0, 3.0, 30.0]; // [3, 2]
/// assert_eq!(vertex_to_edge(&h, &x, 2, Aggregation::Sum)?, vec![4.0, 40.0]);
/// assert_eq!(vertex_to_edge(&h, &x, 2, Aggregation::Mean)?, vec![2.0, 20.0]);
/// # Ok::<(), nest_hypergraph::HypergraphError>(())
/// ```
pub fn vertex_to_edge(h: &Incidence, x: &[f32], d: usize, agg: Aggregation) -> Result<Vec<f32>> {
    let mut out = vec![0.0; h.n_edges() * d];
    vertex_to_edge_into(h, x, d, agg, &mut out)?;
    Ok(out)
}

/// [`vertex_to_edge`] into a caller-provided buffer `out` of length `m * d` (overwritten).
///
/// # Errors
/// [`HypergraphError::LengthMismatch`] for a wrong `x` or `out` length.
///
/// # Complexity
/// `O(m d + nnz d)`, no allocation.
pub fn vertex_to_edge_into(
    h: &Incidence,
    x: &[f32],
    d: usize,
    agg: Aggregation,
    out: &mut [f32],
) -> Result<()> {
    check_len("vertex features [n, d]", h.n_vertices() * d, x.len())?;
    check_len("hyperedge output [m, d]", h.n_edges() * d, out.len())?;
    for e in 0..h.n_edges() {
        let (members, weights) = h.vertices_of(e);
        combine(members, weights, x, d, agg, &mut out[e * d..(e + 1) * d]);
    }
    Ok(())
}

/// Hyperedge-to-vertex aggregation `[m, d] → [n, d]`, see the [module docs](self).
///
/// # Errors
/// [`HypergraphError::LengthMismatch`] when `y.len() != m * d`.
///
/// # Complexity
/// `O(n d + nnz d)` time, `O(n d)` memory for the result.
pub fn edge_to_vertex(h: &Incidence, y: &[f32], d: usize, agg: Aggregation) -> Result<Vec<f32>> {
    let mut out = vec![0.0; h.n_vertices() * d];
    edge_to_vertex_into(h, y, d, agg, &mut out)?;
    Ok(out)
}

/// [`edge_to_vertex`] into a caller-provided buffer `out` of length `n * d` (overwritten).
///
/// # Errors
/// [`HypergraphError::LengthMismatch`] for a wrong `y` or `out` length.
///
/// # Complexity
/// `O(n d + nnz d)`, no allocation.
pub fn edge_to_vertex_into(
    h: &Incidence,
    y: &[f32],
    d: usize,
    agg: Aggregation,
    out: &mut [f32],
) -> Result<()> {
    check_len("hyperedge features [m, d]", h.n_edges() * d, y.len())?;
    check_len("vertex output [n, d]", h.n_vertices() * d, out.len())?;
    for v in 0..h.n_vertices() {
        let (edges, weights) = h.edges_of(v).unwrap_or((&[], &[]));
        combine(edges, weights, y, d, agg, &mut out[v * d..(v + 1) * d]);
    }
    Ok(())
}

/// `out = combine over (index, weight) of src[index]`; `out` has length `d`.
fn combine(
    index: &[usize],
    weight: &[f32],
    src: &[f32],
    d: usize,
    agg: Aggregation,
    out: &mut [f32],
) {
    out.fill(0.0);
    for (&i, &w) in index.iter().zip(weight) {
        let row = &src[i * d..(i + 1) * d];
        let scale = match agg {
            Aggregation::WeightedSum => w,
            Aggregation::Sum | Aggregation::Mean => 1.0,
        };
        for (o, &s) in out.iter_mut().zip(row) {
            *o += scale * s;
        }
    }
    if agg == Aggregation::Mean && !index.is_empty() {
        let inv = 1.0 / index.len() as f32;
        out.iter_mut().for_each(|o| *o *= inv);
    }
}

/// The HGNN hypergraph convolution (Feng et al., "Hypergraph Neural Networks", AAAI 2019)
/// without its learnable projection `Θ`:
///
/// `X' = D_v^{-1/2} H W D_e^{-1} Hᵀ D_v^{-1/2} X`
///
/// with `H` the (weighted) incidence, `W = diag(w)` the hyperedge weights (all ones when
/// `edge_weights` is `None`), `D_v = diag(Σ_e H_ve w_e)` and `D_e = diag(Σ_v H_ve)`. Zero
/// degrees use the pseudo-inverse (the factor is 0), so isolated vertices map to zero.
///
/// # Errors
/// [`HypergraphError::LengthMismatch`] for a wrong `x` or `edge_weights` length,
/// [`HypergraphError::NonFinite`] for a NaN or infinite hyperedge weight.
///
/// # Complexity
/// `O((n + m + nnz) d)` time, `O((n + m) d)` memory; never forms a dense matrix.
pub fn hgnn_conv(
    h: &Incidence,
    x: &[f32],
    d: usize,
    edge_weights: Option<&[f32]>,
) -> Result<Vec<f32>> {
    let (n, m) = (h.n_vertices(), h.n_edges());
    check_len("vertex features [n, d]", n * d, x.len())?;
    let ones;
    let w = match edge_weights {
        Some(w) => {
            check_len("hyperedge weights [m]", m, w.len())?;
            for (i, &value) in w.iter().enumerate() {
                check_finite("hyperedge weight", i, value)?;
            }
            w
        }
        None => {
            ones = vec![1.0; m];
            &ones
        }
    };
    let [dv_isqrt, de_inv] = hgnn_normalisers(h, w);
    // X_s = D_v^{-1/2} X
    let mut xs = x.to_vec();
    for (v, row) in xs.chunks_mut(d.max(1)).enumerate().take(n) {
        row.iter_mut().for_each(|a| *a *= dv_isqrt[v]);
    }
    // Y = W D_e^{-1} Hᵀ X_s
    let mut y = vertex_to_edge(h, &xs, d, Aggregation::WeightedSum)?;
    for (e, row) in y.chunks_mut(d.max(1)).enumerate().take(m) {
        let f = w[e] * de_inv[e];
        row.iter_mut().for_each(|a| *a *= f);
    }
    // X' = D_v^{-1/2} H Y
    let mut out = edge_to_vertex(h, &y, d, Aggregation::WeightedSum)?;
    for (v, row) in out.chunks_mut(d.max(1)).enumerate().take(n) {
        row.iter_mut().for_each(|a| *a *= dv_isqrt[v]);
    }
    Ok(out)
}

/// `[D_v^{-1/2} diagonal (n), D_e^{-1} diagonal (m)]` of [`hgnn_conv`], pseudo-inverses at 0.
pub(crate) fn hgnn_normalisers(h: &Incidence, edge_weights: &[f32]) -> [Vec<f32>; 2] {
    let mut dv = vec![0.0f32; h.n_vertices()];
    for (v, e, hw) in h.entries() {
        dv[v] += hw * edge_weights[e];
    }
    let dv_isqrt = dv
        .iter()
        .map(|&a| if a > 0.0 { a.sqrt().recip() } else { 0.0 })
        .collect();
    let de_inv = h
        .weighted_edge_sizes()
        .iter()
        .map(|&a| if a != 0.0 { a.recip() } else { 0.0 })
        .collect();
    [dv_isqrt, de_inv]
}
