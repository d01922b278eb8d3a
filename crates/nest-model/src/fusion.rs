//! Context fusion: `F_c = F_i + Attn(Q = F_i, K = F_l, V = F_l)` with lane masks (fast twin:
//! `fast/fusion.rs`).
//!
//! Paper: *Context Fusion*, `F_c = Attn(Q = F_i, K = F_l, V = F_l)`. Design decision: the
//! query is added back (a residual), so a sample without lanes (`lanes = None`, or every lane
//! padded) gets `F_c = F_i` exactly, the same value whether the batch has a lane tensor or
//! not. Under [`crate::Ablation::NoContextFusion`] the assembled model builds neither the lane
//! encoder nor this module and uses `F_c = F_i`.
//!
//! Parameter names: `attn.in_proj_weight`, `attn.in_proj_bias`, `attn.out_proj.*`.
//!
//! # Shapes
//! `F_i [B, d]`, `F_l [B, L, d]`, `lane_valid [B, L]` → `F_c [B, d]`.

use candle_core::Tensor;
use candle_nn::VarBuilder;

use crate::attention::MultiHeadAttention;
use crate::config::NestConfig;
use crate::error::Result;
use crate::norm::check_shape;

/// The context fusion attention (see the module docs).
#[derive(Debug, Clone)]
pub struct ContextFusion {
    attn: MultiHeadAttention,
}

impl ContextFusion {
    /// Builds the attention under `vb.pp("attn")` (the assembled model passes
    /// `vb.pp("context_fusion")`).
    ///
    /// # Errors
    /// [`crate::ModelError::Config`] for an invalid configuration; [`crate::ModelError::Candle`]
    /// when the variables cannot be created or loaded.
    pub fn new(cfg: &NestConfig, vb: VarBuilder) -> Result<Self> {
        cfg.validate()?;
        Ok(ContextFusion {
            attn: MultiHeadAttention::new(cfg.hidden, cfg.heads, vb.pp("attn"))?,
        })
    }

    /// The context feature `F_c`.
    ///
    /// # Shapes
    /// `interaction [B, d]` (`F_i`), `lanes: Some((F_l [B, L, d], lane_valid [B, L]))` →
    /// `[B, d]`; with `lanes = None` the result is `F_i` itself.
    ///
    /// # Errors
    /// [`crate::ModelError::Shape`] for inputs of the wrong shape; [`crate::ModelError::Candle`]
    /// otherwise.
    pub fn forward(
        &self,
        interaction: &Tensor,
        lanes: Option<(&Tensor, &Tensor)>,
    ) -> Result<Tensor> {
        let d = self.attn.dim();
        check_shape(interaction, "interaction", "[B, d]", &[None, Some(d)])?;
        let Some((lane_features, lane_valid)) = lanes else {
            return Ok(interaction.clone());
        };
        let b = interaction.dim(0)?;
        check_shape(
            lane_features,
            "lane_features",
            "[B, L, d]",
            &[Some(b), None, Some(d)],
        )?;
        let q = interaction.unsqueeze(1)?;
        let fused = self
            .attn
            .forward(&q, lane_features, lane_features, Some(lane_valid))?
            .squeeze(1)?;
        Ok((interaction + fused)?)
    }
}

/// Read access for the fast twin (`fast/fusion.rs`).
impl ContextFusion {
    /// `attn`.
    pub(crate) fn attn(&self) -> &MultiHeadAttention {
        &self.attn
    }
}
