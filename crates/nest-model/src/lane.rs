//! The lane encoder: a VectorNet-style polyline subgraph producing the lane features `F_l`
//! (fast twin: `fast/lane.rs`).
//!
//! Paper: *Context Fusion* ("A Lane Encoder first processes HD maps to generate lane features
//! `F_l`"); the architecture follows VectorNet's polyline subgraph (a design decision, the
//! paper gives none).
//!
//! Each lane is a polyline of `P` points `[x, y, dx, dy]`. Subgraph layer `i < L - 1`:
//! `g = relu(norm(linear(x)))` per point (width `d / 2`), then `x = [g, maxpool_P(g)]`
//! (width `d`). The last layer projects every point to width `d` the same way and the lane
//! feature is the max over its points. Padded lanes (`lane_valid = 0`) are exactly zero.
//! All points of a real lane are valid (the data resamples every lane to `P` points), so there
//! is no per-point mask.
//!
//! Parameter names: `layers.{i}.linear.{weight,bias}`, `layers.{i}.norm.{weight,bias}`.
//!
//! # Shapes
//! `lanes [B, L, P, 4]`, `lane_valid [B, L]` → `F_l [B, L, d]`.

use candle_core::{D, Tensor};
use candle_nn::{Module, VarBuilder};

use crate::linear::Linear;
use nest_data::batch::LANE_FEATURES;

use crate::config::NestConfig;
use crate::error::Result;
use crate::norm::{LayerNorm, check_shape};

#[derive(Debug, Clone)]
struct SubgraphLayer {
    linear: Linear,
    norm: LayerNorm,
}

impl SubgraphLayer {
    fn new(input: usize, output: usize, vb: VarBuilder) -> Result<Self> {
        Ok(SubgraphLayer {
            linear: crate::linear::linear(input, output, vb.pp("linear"))?,
            norm: LayerNorm::new(output, vb.pp("norm"))?,
        })
    }

    /// `[S, P, in]` → `[S, P, out]`.
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        Ok(self.norm.forward(&self.linear.forward(x)?)?.relu()?)
    }
}

/// The polyline subgraph lane encoder (see the module docs).
#[derive(Debug, Clone)]
pub struct LaneEncoder {
    layers: Vec<SubgraphLayer>,
    hidden: usize,
}

impl LaneEncoder {
    /// Builds `cfg.lane_layers` subgraph layers under `vb` (the assembled model passes
    /// `vb.pp("lane_encoder")`).
    ///
    /// # Errors
    /// [`crate::ModelError::Config`] for an invalid configuration; [`crate::ModelError::Candle`]
    /// when the variables cannot be created or loaded.
    pub fn new(cfg: &NestConfig, vb: VarBuilder) -> Result<Self> {
        cfg.validate()?;
        let d = cfg.hidden;
        let last = cfg.lane_layers - 1;
        let layers = (0..cfg.lane_layers)
            .map(|i| {
                let input = if i == 0 { LANE_FEATURES } else { d };
                let output = if i == last { d } else { d / 2 };
                SubgraphLayer::new(input, output, vb.pp("layers").pp(i))
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(LaneEncoder { layers, hidden: d })
    }

    /// Lane features `F_l`.
    ///
    /// # Shapes
    /// `lanes [B, L, P, 4]`, `lane_valid [B, L]` (f32, 1 = real lane) → `[B, L, d]`; rows of
    /// padded lanes are exactly 0.
    ///
    /// # Errors
    /// [`crate::ModelError::Shape`] for inputs of the wrong shape; [`crate::ModelError::Candle`]
    /// otherwise.
    pub fn forward(&self, lanes: &Tensor, lane_valid: &Tensor) -> Result<Tensor> {
        check_shape(
            lanes,
            "lanes",
            "[B, L, P, 4]",
            &[None, None, None, Some(LANE_FEATURES)],
        )?;
        let (b, l, p, _) = lanes.dims4()?;
        check_shape(lane_valid, "lane_valid", "[B, L]", &[Some(b), Some(l)])?;
        let s = b * l;
        let mut x = lanes.reshape((s, p, LANE_FEATURES))?;
        let last = self.layers.len() - 1;
        for (i, layer) in self.layers.iter().enumerate() {
            let g = layer.forward(&x)?;
            x = if i == last {
                g
            } else {
                let pooled = g.max_keepdim(1)?.broadcast_as(g.shape())?;
                Tensor::cat(&[&g, &pooled], D::Minus1)?
            };
        }
        let pooled = x.max(1)?; // [S, d]
        let valid = lane_valid.reshape((s, 1))?;
        Ok(pooled.broadcast_mul(&valid)?.reshape((b, l, self.hidden))?)
    }
}

/// Read access for the fast twin (`fast/lane.rs`).
impl LaneEncoder {
    /// Each subgraph layer's `linear` and `norm`.
    pub(crate) fn layers(&self) -> impl Iterator<Item = (&Linear, &LayerNorm)> {
        self.layers.iter().map(|l| (&l.linear, &l.norm))
    }
}
