//! # nest-model
//!
//! The NEST network (Neuromodulated Small-world Hypergraph, AAAI-25) as candle layers.
//!
//! This crate provides the standalone building blocks, including hypergraph forming
//! ([`HypergraphForming`]: the clustering-coefficient matrix `C`, the neuromodulators `Π_α`,
//! `Π_β`, the small-world formation `Ω` from [`nest_hypergraph`]) and hypergraph pooling
//! ([`HypergraphPooling`], `F_a → F_i`), which sit between [`AgentEncoder`] (`F_a`) and
//! [`ContextFusion`] (`F_i → F_c`), all assembled in [`NestModel`].
//!
//! | module | paper | maps |
//! |---|---|---|
//! | [`config`] | symbols, ablation table | [`NestConfig`], [`Ablation`] |
//! | [`attention`] | attention everywhere | `[B, L_q, d] × [B, L_k, d] → [B, L_q, d]` |
//! | [`encoder`] | Hypergraph Forming (`F_a`) | `[B, N, t_h, 8] → [B, N, d]` |
//! | [`lane`] | Context Fusion (lane encoder) | `[B, L, P, 4] → [B, L, d]` |
//! | [`forming`] | Hypergraph Forming (`C`, `Π_α`, `Π_β`, `Ω`) | `[B, N, d] → C [B, N, s]`, incidence `[B·N, B·s]` |
//! | [`pooling`] | Hypergraph Pooling | `[B, N, d] × hypergraph → F_i [B, d]` |
//! | [`fusion`] | Context Fusion (`F_c`) | `[B, d] × [B, L, d] → [B, d]` |
//! | [`predictor`] | Multi-modal Predictor | `[B, d] × [B, d] → [B, K, t_f, 2] ×2, [B, K]` |
//! | [`loss`] | WTA Laplace NLL + CE | scalars |
//! | [`model`] | the whole network, ablations A–F | [`nest_data::Batch`] → [`Prediction`] (+ [`nest_eval::Predictor`]) |
//! | [`checkpoint`] | safetensors format `"1"` | `VarMap` ↔ file |
//! | [`fsio`] | atomic writes of checkpoints and run files | bytes → file |
//! | [`linear`] | every `Linear` | `[.., in] → [.., out]` |
//! | `mlp` | every two-layer MLP (`Π_α`, `Π_β`, pooling, readout) | `[.., i] → [.., o]` |
//! | `gemm` | the strided `gemm` products of `kernels` and `fast` (the only `unsafe` block) | `[m, k] × [k, n] → [m, n]` |
//! | [`kernels`] | fused CPU kernels of the sharded training step | layer norm, dense, self-attention, each one node with its backward |
//! | [`fast`] | the inference fast path, one twin file per layer file | [`nest_data::Batch`] → [`FastOutput`] |
//! | [`init`] | seeded initial weights | `(seed, name)` → tensor |
//! | [`train`] | AdamW, schedule, the reference and sharded training steps, resumable training loop | samples → run directory |
//!
//! Every layer is built as `Layer::new(&cfg, vb)` from a [`candle_nn::VarBuilder`]; the
//! `vb.pp(..)` paths equal the `state_dict` keys of a PyTorch module of the same structure
//! (`torch.nn.MultiheadAttention`, `torch.nn.TransformerEncoderLayer`, `torch.nn.Linear`, ...).
//! CPU f32 is the default; the `cuda` feature passes down to `candle-core/cuda` and
//! `candle-nn/cuda`.

pub mod attention;
pub mod checkpoint;
pub mod config;
pub mod diagnostics;
pub mod encoder;
mod error;
pub mod fast;
pub mod forming;
pub mod fsio;
pub mod fusion;
mod gemm;
pub mod init;
pub mod kernels;
pub mod lane;
pub mod linear;
pub mod loss;
mod mlp;
pub mod model;
pub mod norm;
pub mod pooling;
pub mod predictor;
pub mod readout;
pub mod run_lock;
pub mod train;

pub use attention::MultiHeadAttention;
pub use checkpoint::Checkpoint;
pub use config::{
    ANCHOR_SIGMA, Ablation, AlphaContext, Clustering, ClusteringMode, ClusteringScore, Decoder,
    ModeTarget, NestConfig, Readout, SizePrior, SizeTarget, VertexUpdate,
};
pub use diagnostics::HypergraphMode;
pub use encoder::{AgentEncoder, TransformerEncoderLayer, target_feature};
pub use error::{ModelError, Result};
pub use fast::{FastHypergraph, FastNest, FastOutput};
pub use forming::{
    ALPHA_RANKS, ALPHA_SD_EPS, Hypergraph, HypergraphForming, Sampling, alpha_input, alpha_inputs,
    alpha_with_slope_floor, bounded_beta, floored_beta,
};
pub use fusion::ContextFusion;
pub use init::{SeededInit, seeded_var_builder};
pub use lane::LaneEncoder;
pub use loss::{LossNorm, LossParts, NestLoss, membership_prior};
pub use model::{ModelOutput, NestModel, PairwiseInteraction, decode_locations, world_modes};
pub use norm::LayerNorm;
pub use pooling::{HypergraphPooling, Pooled};
pub use predictor::{MultiModalPredictor, Prediction};
pub use readout::RelativeReadout;
pub use run_lock::RunLock;
pub use train::{
    AdamW, EpochRecord, Observer, Schedule, StepLosses, StepSampling, TrainOptions, TrainStep,
    Trainer, batch_gradients,
};
