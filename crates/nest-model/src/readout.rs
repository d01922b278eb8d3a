//! The relative readout ([`crate::config::Readout::TargetRelative`]): the target's refined
//! vertex attends over the agents that share a hyperedge with it, with keys that carry where
//! each of them is and how fast it moves relative to the target (fast twin: `fast/readout.rs`).
//!
//! `F_i = V_0 + MHA(V_0, K, K, co)`, `K_j = F_a,j + G(r_j)`:
//! - `V_0` is the target's refined vertex after the `H` pooling iterations
//!   ([`crate::pooling`], the query);
//! - `F_a,j` is agent `j`'s encoder row (what the agent did, in the target frame);
//! - `r_j = (x_j − x_0, y_j − y_0, vx_j − vx_0, vy_j − vy_0) / RELATIVE_SCALE` at the current
//!   step, and `G = Sequential(Linear(4, d), ReLU, Linear(d, d))` (`relative.geometry.{0,2}.*`);
//! - `co_j = 1` for the target and every agent in one of the target's hyperedges (shortcuts
//!   included), 0 elsewhere: the hypergraph decides whom the target reads, the attention
//!   (`relative.attn.*`, `torch.nn.MultiheadAttention(d, heads)`) which of them matters.
//!
//! Design decision (the paper's readout is silent on it; issue 12, eighth session,
//! docs/design/highway-interaction.md): the hyperedge messages of [`crate::pooling`] are λ-weighted
//! means of their members, so which member a message came from is lost (a leader 20 m ahead
//! and a car 40 m behind enter alike). Without hyperedges, `co` holds the target alone and the
//! readout sees no neighbour.
//!
//! # Shapes
//! `V_0 [B, d]`, `F_a [B, N, d]`, the batch's `agents [B, N, t_h, 8]` (current step `t_h − 1`,
//! features `x, y, vx, vy` first), a [`Hypergraph`] of the same `B`, `N` → `F_i [B, d]`;
//! internally `r [B·N, 4]`, `K [B, N, d]`, `co [B, N]`.

use candle_core::Tensor;
use candle_nn::VarBuilder;
use nest_data::Batch;

use crate::attention::MultiHeadAttention;
use crate::config::NestConfig;
use crate::error::Result;
use crate::forming::Hypergraph;
use crate::mlp::Mlp2;
use crate::norm::check_shape;

/// Divisors of `r = (Δx, Δy, Δvx, Δvy)` (metres, m/s) before `G`: the scales of a road (20 m
/// along it, a lane of about 4 m across, speed differences of a few m/s along and about 1 m/s
/// across), so that `G`'s input is of order one.
pub const RELATIVE_SCALE: [f32; 4] = [20.0, 4.0, 5.0, 1.0];

/// The relative readout (see the module docs).
#[derive(Debug, Clone)]
pub struct RelativeReadout {
    attn: MultiHeadAttention,
    geometry: Mlp2,
    hidden: usize,
}

impl RelativeReadout {
    /// Builds `relative.attn.*` and `relative.geometry.{0,2}.*` under `vb` (the model passes
    /// `vb.pp("relative")`).
    ///
    /// # Errors
    /// [`crate::ModelError::Config`] for an invalid configuration; [`crate::ModelError::Candle`]
    /// when the variables cannot be created or loaded.
    pub fn new(cfg: &NestConfig, vb: VarBuilder) -> Result<Self> {
        cfg.validate()?;
        Ok(RelativeReadout {
            attn: MultiHeadAttention::new(cfg.hidden, cfg.heads, vb.pp("attn"))?,
            geometry: Mlp2::new(4, cfg.hidden, cfg.hidden, vb.pp("geometry"))?,
            hidden: cfg.hidden,
        })
    }

    /// `F_i`.
    ///
    /// # Shapes
    /// `v0 [B, d]`, `fa [B, N, d]`, `batch.agents [B, N, t_h, 8]`, `graph` of the same `B`, `N`
    /// → `[B, d]`.
    ///
    /// # Errors
    /// [`crate::ModelError::Shape`] when the inputs disagree; [`crate::ModelError::Candle`]
    /// otherwise.
    pub fn forward(
        &self,
        v0: &Tensor,
        fa: &Tensor,
        batch: &Batch,
        graph: &Hypergraph,
    ) -> Result<Tensor> {
        let d = self.hidden;
        let (b, n) = graph.check_features(fa, d)?;
        check_shape(v0, "v0", "[B, d]", &[Some(b), Some(d)])?;
        check_shape(
            &batch.agents,
            "agents",
            "[B, N, t_h, 8]",
            &[Some(b), Some(n), None, None],
        )?;
        let (device, dtype) = (fa.device(), fa.dtype());
        let th = batch.agents.dim(2)?;
        let cur = batch
            .agents
            .narrow(2, th - 1, 1)?
            .squeeze(2)?
            .narrow(2, 0, 4)?
            .to_dtype(dtype)?; // [B, N, 4]
        let rel = cur.broadcast_sub(&cur.narrow(1, 0, 1)?)?;
        let scale =
            Tensor::from_vec(RELATIVE_SCALE.to_vec(), (1, 1, 4), device)?.to_dtype(dtype)?;
        let rel = rel.broadcast_div(&scale)?.reshape((b * n, 4))?;
        let g = self.geometry.forward(&rel)?.reshape((b, n, d))?;
        let keys = (fa + g)?;
        let co = Tensor::from_vec(co_members(graph), (b, n), device)?.to_dtype(dtype)?;
        let q = v0.unsqueeze(1)?;
        let read = self.attn.forward(&q, &keys, &keys, Some(&co))?.squeeze(1)?;
        Ok((v0 + read)?)
    }
}

/// `co [B · N]` (row-major `[B, N]`): 1 for each sample's target (agent 0) and for every agent
/// that shares a hyperedge with it (shortcut memberships included), 0 elsewhere.
pub fn co_members(graph: &Hypergraph) -> Vec<f32> {
    let (b, n) = (graph.batch, graph.agents);
    let mut co = vec![0f32; b * n];
    for bi in 0..b {
        co[bi * n] = 1.0;
        let entries = graph.sample_entries(bi).unwrap_or_default();
        let mine: Vec<usize> = entries
            .iter()
            .filter(|(v, _)| *v == 0)
            .map(|(_, e)| *e)
            .collect();
        for (v, e) in &entries {
            if mine.contains(e) {
                co[bi * n + v] = 1.0;
            }
        }
    }
    co
}

/// Read access for the fast twin (`fast/readout.rs`).
impl RelativeReadout {
    /// `attn`, the target's attention over its co-members.
    pub(crate) fn attn(&self) -> &MultiHeadAttention {
        &self.attn
    }

    /// `geometry`, `Mlp2(4, d, d)` of the relative position and velocity.
    pub(crate) fn geometry(&self) -> &Mlp2 {
        &self.geometry
    }
}
