//! Hypergraph pooling: `H` iterations of vertex-to-hyperedge and hyperedge-to-vertex message
//! passing on the formed hypergraph, then the interaction feature `F_i` (fast twin:
//! `fast/pooling.rs`).
//!
//! Paper: *Hypergraph Pooling*, *Vertex-to-Hyperedge* (`I_a = Σ_{V_i ∈ E_j} λ_i V_i`,
//! `I_p = M_p(I_a)`, `I_i = softmax((M_i(I_a) + ξ)/τ)`, `I_w = M_w(I_a)`,
//! `F_g = I_p Σ_j I_i,j I_w,j`) and *Hyperedge-to-Vertex* (`V_i ← M_v([V_i, Σ_{E_j ∋ i} F_g,j])`,
//! `F_i` = mean of the refined vertex features).
//!
//! Design decisions (the paper is silent):
//! - `λ_i` is a **segment softmax** over each hyperedge's members of a score MLP
//!   `lambda = Sequential(Linear(d, d), ReLU, Linear(d, 1, bias=False))` of `V_i` (a bias
//!   before the per-hyperedge softmax would cancel out and never learn), times the STE
//!   membership weight of the entry ([`crate::forming::Hypergraph::weights`]). For stability a
//!   detached **per-hyperedge** maximum is subtracted (softmax is shift-invariant, so this is
//!   exact, and it keeps a sample's result independent of the rest of the batch).
//! - `M_p: d → d → d`, `M_i: d → d → K_int`, `M_w: d → d → K_int` (the willingness is **one
//!   scalar per intention**, `[m, K_int]`), `M_v: 2d → d → d`, each a two-layer ReLU MLP with
//!   PyTorch `Sequential` keys `0.*`, `2.*`. `K_int` = [`NestConfig::modes`].
//! - Each of the `H` iterations has its own weights, `layers.{h}.{lambda, personality,
//!   intention, willingness, vertex}.*`.
//! - Gumbel noise `ξ = −ln(−ln u)` is added only in training (the caller's seeded
//!   [`ChaCha8Rng`]); evaluation is deterministic.
//! - The hyperedge-to-vertex sum is weighted by the STE weights, so `Π_α`, `Π_β` and `C` get
//!   gradients through both directions.
//! - The vertex update ([`NestConfig::vertex_update`]): [`VertexUpdate::Mlp`] (default) is
//!   the paper's `V ← M_v([V, Σ F_g])`; [`VertexUpdate::Residual`] is
//!   `V ← LN(V + M_v([V, Σ F_g]))` (`layers.{h}.norm.*`), which cannot collapse to a
//!   constant when `M_v`'s ReLUs die.
//! - Padded vertices have no entry and are reset to zero after every iteration. The readout
//!   ([`NestConfig::readout`]): [`Readout::Mean`] (default) `F_i` = the mean over the valid
//!   vertices (zeros for a sample without one); [`Readout::Target`] `F_i = V_0`, the target's
//!   refined vertex, so the scene reaches the prediction only through the target's own
//!   hyperedges (and, for `H ≥ 2`, through what those hyperedges' members received).
//!
//! # Shapes
//! `F_a [B, N, d]`, `agent_valid [B, N]`, a [`Hypergraph`] of the same `B`, `N` → [`Pooled`]:
//! `interaction F_i [B, d]`, `vertices [B, N, d]`. Internally `V [B·N, d]`, group features
//! `[B·s, d]`, intentions and willingness `[B·s, K_int]`.

use candle_core::{D, DType, Tensor};
use candle_nn::{Module, VarBuilder};
use rand_chacha::ChaCha8Rng;

use crate::config::{NestConfig, Readout, VertexUpdate};
use crate::error::Result;
use crate::forming::{Hypergraph, unit_draw};
use crate::mlp::Mlp2;
use crate::norm::{LayerNorm, check_shape};

/// The output of [`HypergraphPooling::forward`].
#[derive(Debug, Clone)]
pub struct Pooled {
    /// `F_i [B, d]`: the mean of the refined features of the valid vertices
    /// ([`Readout::Mean`]) or the target's refined vertex ([`Readout::Target`]).
    pub interaction: Tensor,
    /// `[B, N, d]`: the refined vertex features (zero for padded agents).
    pub vertices: Tensor,
}

#[derive(Debug, Clone)]
pub(crate) struct PoolingLayer {
    lambda: Mlp2,
    personality: Mlp2,
    intention: Mlp2,
    willingness: Mlp2,
    vertex: Mlp2,
    /// Post-norm of [`VertexUpdate::Residual`].
    norm: Option<LayerNorm>,
}

impl PoolingLayer {
    fn new(d: usize, k: usize, update: VertexUpdate, vb: VarBuilder) -> Result<Self> {
        let norm = match update {
            VertexUpdate::Mlp => None,
            VertexUpdate::Residual => Some(LayerNorm::new(d, vb.pp("norm"))?),
        };
        Ok(PoolingLayer {
            norm,
            lambda: Mlp2::new_no_output_bias(d, d, 1, vb.pp("lambda"))?,
            personality: Mlp2::new(d, d, d, vb.pp("personality"))?,
            intention: Mlp2::new(d, d, k, vb.pp("intention"))?,
            willingness: Mlp2::new(d, d, k, vb.pp("willingness"))?,
            vertex: Mlp2::new(2 * d, d, d, vb.pp("vertex"))?,
        })
    }
}

/// Hypergraph pooling (see the module docs).
#[derive(Debug, Clone)]
pub struct HypergraphPooling {
    layers: Vec<PoolingLayer>,
    hidden: usize,
    intentions: usize,
    tau: f64,
    readout: Readout,
}

impl HypergraphPooling {
    /// Builds `H = cfg.pooling_iterations` iterations under `vb.pp("layers")`, with
    /// `K_int = cfg.modes` intentions and temperature `cfg.tau`.
    ///
    /// # Errors
    /// [`crate::ModelError::Config`] for an invalid configuration; [`crate::ModelError::Candle`] when the
    /// variables cannot be created or loaded.
    pub fn new(cfg: &NestConfig, vb: VarBuilder) -> Result<Self> {
        cfg.validate()?;
        let (d, k) = (cfg.hidden, cfg.modes);
        let layers = (0..cfg.pooling_iterations)
            .map(|h| PoolingLayer::new(d, k, cfg.vertex_update, vb.pp("layers").pp(h)))
            .collect::<Result<Vec<_>>>()?;
        Ok(HypergraphPooling {
            layers,
            hidden: d,
            intentions: k,
            tau: cfg.tau,
            readout: cfg.readout,
        })
    }

    /// Number of iterations `H`.
    pub fn iterations(&self) -> usize {
        self.layers.len()
    }

    /// Number of intentions `K_int`.
    pub fn intentions(&self) -> usize {
        self.intentions
    }

    /// Runs the `H` iterations and averages the valid vertices.
    ///
    /// # Shapes
    /// `fa [B, N, d]`, `agent_valid [B, N]`, `graph` formed for the same `B`, `N` → [`Pooled`].
    /// `gumbel`: `Some(rng)` in training (Gumbel noise on the intention logits), `None` in
    /// evaluation.
    ///
    /// # Errors
    /// [`crate::ModelError::Shape`] when the inputs disagree with each other or with `graph`;
    /// [`crate::ModelError::Candle`] / [`crate::ModelError::Hypergraph`] otherwise.
    pub fn forward(
        &self,
        fa: &Tensor,
        agent_valid: &Tensor,
        graph: &Hypergraph,
        mut gumbel: Option<&mut ChaCha8Rng>,
    ) -> Result<Pooled> {
        let d = self.hidden;
        let (b, n) = graph.check_features(fa, d)?;
        check_shape(agent_valid, "agent_valid", "[B, N]", &[Some(b), Some(n)])?;
        let ti = &graph.tensor_incidence;
        let (nnz, m) = (ti.nnz(), ti.n_edges());
        let device = fa.device();
        let dtype = fa.dtype();
        let valid = agent_valid.to_dtype(dtype)?;
        let vmask = valid.reshape((b * n, 1))?;
        let mut v = fa.reshape((b * n, d))?.broadcast_mul(&vmask)?;
        let edge_cpu: Vec<u32> = if nnz == 0 {
            Vec::new()
        } else {
            ti.edge_index().to_vec1::<u32>()?
        };
        for layer in &self.layers {
            let agg = if nnz == 0 {
                v.zeros_like()?
            } else {
                // λ: segment softmax of the vertex scores over each hyperedge's members.
                let score = layer.lambda.forward(&v)?.squeeze(1)?;
                let se = score.index_select(ti.vertex_index(), 0)?; // [nnz]
                let se_cpu = se.to_dtype(DType::F32)?.to_vec1::<f32>()?;
                let mut max = vec![f32::NEG_INFINITY; m];
                for (&e, &x) in edge_cpu.iter().zip(&se_cpu) {
                    let slot = &mut max[e as usize];
                    *slot = slot.max(x);
                }
                let shift: Vec<f32> = edge_cpu.iter().map(|&e| max[e as usize]).collect();
                let shift = Tensor::from_vec(shift, nnz, device)?.to_dtype(dtype)?;
                let ex = (se - shift)?.exp()?;
                let denom = Tensor::zeros(m, dtype, device)?.index_add(ti.edge_index(), &ex, 0)?;
                let lambda = ex.div(&denom.index_select(ti.edge_index(), 0)?)?;
                let coef = lambda.mul(&graph.weights.to_dtype(dtype)?)?;
                // Vertex-to-hyperedge.
                let ia = ti.vertex_to_edge_with(&v, &coef)?; // [m, d]
                let ip = layer.personality.forward(&ia)?;
                let mut logits = layer.intention.forward(&ia)?; // [m, K]
                if let Some(rng) = gumbel.as_deref_mut() {
                    let xi: Vec<f32> = (0..m * self.intentions)
                        .map(|_| {
                            let u = unit_draw(rng).min(1.0 - f32::EPSILON);
                            -(-u.ln()).ln()
                        })
                        .collect();
                    let xi = Tensor::from_vec(xi, (m, self.intentions), device)?.to_dtype(dtype)?;
                    logits = (logits + xi)?;
                }
                let ii = candle_nn::ops::softmax(&(logits / self.tau)?, D::Minus1)?;
                let iw = layer.willingness.forward(&ia)?; // [m, K]
                let g = ii.mul(&iw)?.sum_keepdim(D::Minus1)?; // [m, 1]
                let fg = ip.broadcast_mul(&g)?; // [m, d]
                // Hyperedge-to-vertex.
                ti.edge_to_vertex_with(&fg, &graph.weights.to_dtype(dtype)?)?
            };
            let update = layer.vertex.forward(&Tensor::cat(&[&v, &agg], 1)?)?;
            let refined = match &layer.norm {
                None => update,
                Some(norm) => norm.forward(&(&v + update)?)?,
            };
            v = refined.broadcast_mul(&vmask)?;
        }
        let vertices = v.reshape((b, n, d))?;
        let interaction = match self.readout {
            Readout::Mean => {
                let count = valid.sum_keepdim(1)?.clamp(1.0, f64::INFINITY)?; // [B, 1]
                vertices.sum(1)?.broadcast_div(&count)?
            }
            Readout::Target | Readout::TargetRelative => {
                vertices.narrow(1, 0, 1)?.squeeze(1)?.contiguous()?
            }
        };
        Ok(Pooled {
            interaction,
            vertices,
        })
    }
}

/// Read access for the fast twin (`fast/pooling.rs`).
impl HypergraphPooling {
    /// The `H` iterations.
    pub(crate) fn layers(&self) -> &[PoolingLayer] {
        &self.layers
    }
}

/// Read access for the fast twin (`fast/pooling.rs`).
impl PoolingLayer {
    /// `lambda`, `personality`, `intention`, `willingness` and `vertex`, in this order.
    pub(crate) fn mlps(&self) -> [&Mlp2; 5] {
        [
            &self.lambda,
            &self.personality,
            &self.intention,
            &self.willingness,
            &self.vertex,
        ]
    }

    /// `norm` of the residual vertex update ([`VertexUpdate::Residual`]).
    pub(crate) fn norm(&self) -> Option<&LayerNorm> {
        self.norm.as_ref()
    }
}
