//! The inference fast path: the evaluation forward pass of [`crate::NestModel`] on plain f32
//! buffers, without candle's autograd bookkeeping, with one thread-pool decision per phase
//! instead of one per operation.
//!
//! Paper: the whole *Methodology* pipeline, `F_a = Enc(X)`, `E = Ω(V, α, β)`,
//! `F_i = Pool(F_a, E)`, `F_c = Attn(F_i, F_l, F_l)`, `(Y_k, P_k) = G_k([F_c, F_{a,0}])`, in
//! evaluation mode ([`crate::Sampling::Eval`]: `η` from
//! [`nest_hypergraph::EtaKey::from_name`]`(seed, sample_id)`, no Gumbel noise).
//!
//! [`FastNest`] is a snapshot of a loaded [`crate::NestModel`]'s weights
//! ([`FastNest::from_model`]; [`FastNest::from_checkpoint`] and [`FastNest::from_varmap`]
//! load the model first), read through the layers' accessors, so every weight is named once,
//! in the candle layers' `new(cfg, vb)`. They are **pre-transposed once** to `[in, out]` so
//! every dense layer is one call of the `gemm` crate (the kernels of candle's CPU backend;
//! `gemm.rs`) with the bias pre-filled into the output. The attention input projections are
//! **fused** (`in_proj_weight` as one `d → 3d` product for self-attention). Training stays on
//! candle's autograd; this path only evaluates.
//!
//! Each file is the twin of one layer file, named in its first doc line:
//!
//! | fast | candle |
//! |---|---|
//! | `fast/linear.rs` | [`crate::linear`] |
//! | `fast/norm.rs` | [`crate::norm`] |
//! | `fast/attention.rs` | [`crate::attention`] |
//! | `fast/mlp.rs` | `mlp.rs` (crate-private) |
//! | `fast/encoder.rs` | [`crate::encoder`] |
//! | `fast/forming.rs` | [`crate::forming`] |
//! | `fast/pooling.rs` | [`crate::pooling`] |
//! | `fast/readout.rs` | [`crate::readout`] |
//! | `fast/lane.rs` | [`crate::lane`] |
//! | `fast/fusion.rs` | [`crate::fusion`] |
//! | `fast/predictor.rs` | [`crate::predictor`] |
//! | `fast/model.rs` | [`crate::model`] ([`FastNest`] itself) |
//! | `fast/view.rs` | none: the batch as host buffers, the split into chunks |
//!
//! Work is split in two phases, each one `rayon` fork over the available threads and
//! single-threaded inside (small matrices gain nothing from a parallel `gemm`, whose
//! per-call synchronisation was most of candle's time):
//! 1. **encoder**, over chunks of agents balanced by observed steps. Only the observed steps
//!    of the real agents are encoded: an unobserved step is masked as a key in every layer
//!    and left out of the masked mean, so it cannot change `F_a` (the candle path computes and
//!    discards it);
//! 2. **forming, pooling, lanes, fusion, predictor**, over chunks of samples (every stage is
//!    per sample: block-diagonal hypergraph, per-sample attention), with the dense layers of a
//!    chunk batched into one product each.
//!
//! Equality with the candle path is a tested property (`crates/nest-model/tests/fast.rs`:
//! every shipped checkpoint and a seeded model for every value of every option the fast path
//! reads, relative 1e-5 on `loc`, `scale`, `probs`, the same memberships): the operations are
//! the same in the same order up to the summation order inside a product. The hard incidence
//! `[C ≥ α]` is a comparison, so a score within float rounding of its threshold could in
//! principle flip; the test would show it.
//!
//! Supported: every configuration (both clustering modes, every ablation). Refused with a
//! [`crate::ModelError::Config`] by [`FastNest::from_model`]: the counterfactual hypergraphs of
//! [`crate::HypergraphMode`] (the fast path always uses the learned hypergraph) and weights of
//! another dtype than f32. The anchored clustering's top-k groups compare affinities, so, as
//! with the threshold, a near-tie within float rounding could in principle pick another
//! member.
//!
//! # Shapes
//! A [`nest_data::Batch`] with `agents [B, N, t_h, 8]`, optional `lanes [B, L, P, 4]` →
//! [`FastOutput`]: `loc`, `scale [B, K, t_f, 2]` (target frame, after the kinematic decoding
//! and the CV prior), `logits`, `probs [B, K]`, `F_a [B, N, d]`, `F_i`, `F_c [B, d]`, and per
//! sample the formed hypergraph's `C [N, s]`, `α`, `β [N]` and memberships (row-major flat
//! buffers).

mod attention;
mod encoder;
mod forming;
mod fusion;
mod lane;
mod linear;
mod mlp;
mod model;
mod norm;
mod pooling;
mod predictor;
mod readout;
mod view;

pub use forming::FastHypergraph;
pub use model::{FastNest, FastOutput};
