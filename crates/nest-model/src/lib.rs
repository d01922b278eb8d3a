//! # nest-model
//!
//! The NEST network (Neuromodulated Small-world Hypergraph, AAAI-25) as candle layers: the
//! transformer agent encoder producing `F_a ∈ R^{(n+1) × d}`, hypergraph forming (the
//! clustering-coefficient matrix `C`, the neuromodulators `Π_α` and `Π_β`, the small-world
//! formation `Ω` from [`nest_hypergraph`]), hypergraph pooling, lane encoding and context fusion,
//! the multi-modal Laplace predictor, the loss and safetensors checkpoints.
//!
//! The layers are filled in by the model issue; this crate currently provides its error type
//! so that the rest of the workspace can depend on it. CPU is the default device; the `cuda`
//! feature passes down to `candle-core/cuda` and `candle-nn/cuda`.

mod error;

pub use error::{ModelError, Result};
