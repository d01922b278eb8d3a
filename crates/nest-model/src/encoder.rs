//! The transformer-based agent encoder producing the vertex features `V = F_a ∈ R^{(n+1) × d}`
//! (fast twin: `fast/encoder.rs`).
//!
//! Paper: *Hypergraph Forming* ("the agent features `F_a` are obtained through a
//! transformer-based encoder"). Architecture (a design decision; the paper gives none):
//!
//! 1. per step, `input_proj` (`Linear(8, d)`) of `[x, y, vx, vy, ax, ay, sin h, cos h]`, plus a
//!    learned positional embedding `pos_embedding [t_h, d]` and an agent-class embedding
//!    `class_embedding [4, d]` (the classes of `nest_data::AgentClass`);
//! 2. `encoder_layers` layers shaped like `torch.nn.TransformerEncoderLayer(d, heads,
//!    ffn_hidden, dropout = 0, activation = relu, batch_first = True, norm_first = False)`:
//!    **post-norm** (PyTorch's default), `x = norm1(x + self_attn(x)); x = norm2(x +
//!    linear2(relu(linear1(x))))`, each agent's history one sequence, unobserved steps masked as
//!    key padding;
//! 3. a **masked mean** over the observed steps (robust to histories that end early or start
//!    late; an agent with no observed step gets zeros), times `agent_valid`, so padded agents
//!    are exactly zero.
//!
//! Parameter names equal a PyTorch module with attributes `input_proj`, `pos_embedding`,
//! `class_embedding` and `layers` (`nn.ModuleList` of encoder layers), e.g.
//! `layers.0.self_attn.in_proj_weight`, `layers.1.norm2.bias`.
//!
//! # Shapes
//! `agents [B, N, t_h, 8]`, `agent_mask [B, N, t_h]`, `agent_valid [B, N]` (f32),
//! `agent_class [B, N]` (u32) → `F_a [B, N, d]`, agent 0 the target.

use candle_core::{DType, Tensor};
use candle_nn::{Embedding, Module, VarBuilder};

use crate::linear::Linear;
use nest_data::AgentClass;
use nest_data::Batch;

use crate::attention::MultiHeadAttention;
use crate::config::NestConfig;
use crate::error::Result;
use crate::norm::{LayerNorm, check_shape};

/// Features per agent step, `nest_data`'s `[x, y, vx, vy, ax, ay, sin h, cos h]`.
pub const AGENT_FEATURES: usize = nest_data::sample::AGENT_FEATURES;

/// One `torch.nn.TransformerEncoderLayer` (post-norm, ReLU, no dropout).
#[derive(Debug, Clone)]
pub struct TransformerEncoderLayer {
    self_attn: MultiHeadAttention,
    linear1: Linear,
    linear2: Linear,
    norm1: LayerNorm,
    norm2: LayerNorm,
}

impl TransformerEncoderLayer {
    /// Parameters `self_attn.*`, `linear1.*` (`[ffn_hidden, d]`), `linear2.*` (`[d, ffn_hidden]`),
    /// `norm1.*`, `norm2.*` under `vb`.
    ///
    /// # Errors
    /// [`crate::ModelError::Config`] for an invalid head count; [`crate::ModelError::Candle`]
    /// when the variables cannot be created or loaded.
    pub fn new(cfg: &NestConfig, vb: VarBuilder) -> Result<Self> {
        let d = cfg.hidden;
        Ok(TransformerEncoderLayer {
            self_attn: MultiHeadAttention::new(d, cfg.heads, vb.pp("self_attn"))?,
            linear1: crate::linear::linear(d, cfg.ffn_hidden, vb.pp("linear1"))?,
            linear2: crate::linear::linear(cfg.ffn_hidden, d, vb.pp("linear2"))?,
            norm1: LayerNorm::new(d, vb.pp("norm1"))?,
            norm2: LayerNorm::new(d, vb.pp("norm2"))?,
        })
    }

    /// One layer.
    ///
    /// # Shapes
    /// `x [S, T, d]`, `key_valid [S, T]` → `[S, T, d]`.
    ///
    /// # Errors
    /// [`crate::ModelError::Shape`] / [`crate::ModelError::Candle`] on bad inputs.
    pub fn forward(&self, x: &Tensor, key_valid: Option<&Tensor>) -> Result<Tensor> {
        let attn = self.self_attn.forward(x, x, x, key_valid)?;
        let x = self.norm1.forward(&(x + attn)?)?;
        let ff = self.linear2.forward(&self.linear1.forward_relu(&x)?)?;
        Ok(self.norm2.forward(&(x + ff)?)?)
    }
}

/// The agent encoder (see the module docs).
#[derive(Debug, Clone)]
pub struct AgentEncoder {
    input_proj: Linear,
    pos_embedding: Embedding,
    class_embedding: Embedding,
    layers: Vec<TransformerEncoderLayer>,
    hidden: usize,
    t_h: usize,
}

impl AgentEncoder {
    /// Builds the encoder under `vb` (the assembled model passes `vb.pp("agent_encoder")`).
    ///
    /// # Errors
    /// [`crate::ModelError::Config`] for an invalid configuration; [`crate::ModelError::Candle`]
    /// when the variables cannot be created or loaded.
    pub fn new(cfg: &NestConfig, vb: VarBuilder) -> Result<Self> {
        cfg.validate()?;
        let d = cfg.hidden;
        let layers = (0..cfg.encoder_layers)
            .map(|i| TransformerEncoderLayer::new(cfg, vb.pp("layers").pp(i)))
            .collect::<Result<Vec<_>>>()?;
        Ok(AgentEncoder {
            input_proj: crate::linear::linear(AGENT_FEATURES, d, vb.pp("input_proj"))?,
            pos_embedding: candle_nn::embedding(cfg.t_h, d, vb.pp("pos_embedding"))?,
            class_embedding: candle_nn::embedding(
                AgentClass::ALL.len(),
                d,
                vb.pp("class_embedding"),
            )?,
            layers,
            hidden: d,
            t_h: cfg.t_h,
        })
    }

    /// `F_a` for a collated batch.
    ///
    /// # Shapes
    /// See [`AgentEncoder::forward`].
    ///
    /// # Errors
    /// As [`AgentEncoder::forward`].
    pub fn forward_batch(&self, batch: &Batch) -> Result<Tensor> {
        self.forward(
            &batch.agents,
            &batch.agent_mask,
            &batch.agent_valid,
            &batch.agent_class,
        )
    }

    /// Agent features `F_a`.
    ///
    /// # Shapes
    /// `agents [B, N, t_h, 8]`, `agent_mask [B, N, t_h]`, `agent_valid [B, N]` (f32, 1 = real
    /// agent), `agent_class [B, N]` (u32) → `[B, N, d]`; rows of padded agents are exactly 0.
    ///
    /// # Errors
    /// [`crate::ModelError::Shape`] when a shape disagrees with the configuration;
    /// [`crate::ModelError::Candle`] on a tensor failure (e.g. a class index ≥ 4).
    pub fn forward(
        &self,
        agents: &Tensor,
        agent_mask: &Tensor,
        agent_valid: &Tensor,
        agent_class: &Tensor,
    ) -> Result<Tensor> {
        let th = self.t_h;
        let d = self.hidden;
        check_shape(
            agents,
            "agents",
            &format!("[B, N, t_h={th}, {AGENT_FEATURES}]"),
            &[None, None, Some(th), Some(AGENT_FEATURES)],
        )?;
        let (b, n, _, _) = agents.dims4()?;
        check_shape(
            agent_mask,
            "agent_mask",
            &format!("[B, N, t_h={th}]"),
            &[Some(b), Some(n), Some(th)],
        )?;
        check_shape(agent_valid, "agent_valid", "[B, N]", &[Some(b), Some(n)])?;
        check_shape(agent_class, "agent_class", "[B, N]", &[Some(b), Some(n)])?;
        let s = b * n;
        // Only the real agents are encoded (padding is most of a batch of crowded and sparse
        // scenes): their rows are gathered into `[M, T, ..]`, encoded, and scattered back
        // into zeros. Sequences are independent in the transformer, so this equals encoding
        // every row and zeroing the padded ones.
        let valid_rows: Vec<u32> = agent_valid
            .to_dtype(DType::F32)?
            .reshape(s)?
            .to_vec1::<f32>()?
            .iter()
            .enumerate()
            .filter(|(_, v)| **v > 0.5)
            .map(|(i, _)| i as u32)
            .collect();
        let dtype = agents.dtype();
        let device = agents.device();
        if valid_rows.is_empty() {
            return Ok(Tensor::zeros((b, n, d), dtype, device)?);
        }
        let m = valid_rows.len();
        let rows = Tensor::from_vec(valid_rows, m, device)?;
        // A step counts only where annotated; its values are ignored (NaN-safe) elsewhere.
        let mask = agent_mask.reshape((s, th))?.index_select(&rows, 0)?; // [M, T]
        let keep = mask
            .gt(0.5)?
            .unsqueeze(2)?
            .broadcast_as((m, th, AGENT_FEATURES))?;
        let x = agents
            .reshape((s, th, AGENT_FEATURES))?
            .index_select(&rows, 0)?; // [M, T, F]
        let x = keep.where_cond(&x, &x.zeros_like()?)?;

        // Position and class embeddings looked up per token (`[M·T]` ids): their backward is
        // an index-add into the small tables instead of a strided reduction over `[M, T, d]`.
        let positions = Tensor::arange(0u32, th as u32, device)?
            .unsqueeze(0)?
            .broadcast_as((m, th))?
            .flatten_all()?;
        let pos = self
            .pos_embedding
            .forward(&positions)?
            .reshape((m, th, d))?; // [M, T, d]
        let class_ids = agent_class
            .to_dtype(DType::U32)?
            .reshape(s)?
            .index_select(&rows, 0)?
            .unsqueeze(1)?
            .broadcast_as((m, th))?
            .flatten_all()?;
        let class = self
            .class_embedding
            .forward(&class_ids)?
            .reshape((m, th, d))?; // [M, T, d]
        let mut h = ((self.input_proj.forward(&x)? + pos)? + class)?;
        for layer in &self.layers {
            h = layer.forward(&h, Some(&mask))?;
        }
        // Masked mean over the observed steps.
        let w = mask.unsqueeze(2)?; // [M, T, 1]
        let sum = h.broadcast_mul(&w)?.sum(1)?; // [M, d]
        let count = mask.sum_keepdim(1)?.clamp(1.0, f64::MAX)?; // [M, 1]
        let mean = sum.broadcast_div(&count)?;
        let out = Tensor::zeros((s, d), mean.dtype(), device)?.index_add(&rows, &mean, 0)?;
        Ok(out.reshape((b, n, d))?)
    }

    /// Hidden width `d`.
    pub fn hidden(&self) -> usize {
        self.hidden
    }
}

/// Row 0 of `F_a`, the target agent's feature `F_{a,0}`.
///
/// # Shapes
/// `[B, N, d]` → `[B, d]`.
///
/// # Errors
/// [`crate::ModelError::Candle`] when `features` is not 3-D.
pub fn target_feature(features: &Tensor) -> Result<Tensor> {
    Ok(features.narrow(1, 0, 1)?.squeeze(1)?)
}

/// Read access for the fast twin (`fast/encoder.rs`).
impl TransformerEncoderLayer {
    /// `self_attn`.
    pub(crate) fn self_attn(&self) -> &MultiHeadAttention {
        &self.self_attn
    }

    /// `linear1`, `Linear(d, ffn_hidden)`, and `linear2`, `Linear(ffn_hidden, d)`.
    pub(crate) fn feed_forward(&self) -> (&Linear, &Linear) {
        (&self.linear1, &self.linear2)
    }

    /// `norm1` (after the attention) and `norm2` (after the feed-forward block).
    pub(crate) fn norms(&self) -> (&LayerNorm, &LayerNorm) {
        (&self.norm1, &self.norm2)
    }
}

/// Read access for the fast twin (`fast/encoder.rs`).
impl AgentEncoder {
    /// `input_proj`, `Linear(8, d)`.
    pub(crate) fn input_proj(&self) -> &Linear {
        &self.input_proj
    }

    /// `pos_embedding [t_h, d]`.
    pub(crate) fn pos_embedding(&self) -> &Tensor {
        self.pos_embedding.embeddings()
    }

    /// `class_embedding [4, d]`.
    pub(crate) fn class_embedding(&self) -> &Tensor {
        self.class_embedding.embeddings()
    }

    /// The transformer layers.
    pub(crate) fn layers(&self) -> &[TransformerEncoderLayer] {
        &self.layers
    }
}
