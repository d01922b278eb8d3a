//! # nest-hypergraph
//!
//! Sparse hypergraphs for interaction modelling, the structural core of NEST
//! (Neuromodulated Small-world Hypergraph trajectory prediction, AAAI-25), usable on its own:
//!
//! - [`Incidence`]: sparse vertex-hyperedge incidence `H ∈ R^{n × m}`, stored by vertex and by
//!   hyperedge, optionally weighted; degrees, sizes, transpose, dense export, clique expansion,
//!   union and block-diagonal batching.
//! - [`aggregate`]: message passing on row-major `&[f32]` features in `O(nnz · d)`:
//!   vertex-to-hyperedge and hyperedge-to-vertex by sum, mean and weighted sum, and the HGNN
//!   normalised convolution.
//! - [`tensor`] (feature `candle`, default): the same aggregations on candle tensors,
//!   differentiable.
//! - [`omega`]: NEST's small-world hyperedge formation `E = Ω(C, α, β)`, with seeded
//!   counter-based draws from [`eta`] so that a scene gives the same hypergraph on every
//!   machine and thread count.
//! - [`rewire`]: degree-preserving randomisation ([`Rewire`]): the bipartite swap chain keeps
//!   every vertex's membership count and every hyperedge's size, seeded like [`eta`].
//! - [`newman_watts()`] and [`stats`]: the classic Newman-Watts graph and small-world statistics
//!   (average clustering, transitivity, characteristic path length) on a [`Graph`] or a
//!   hypergraph's clique expansion; [`gnm()`] (Erdős-Rényi `G(n, m)`) and
//!   [`stats::small_world_sigma`], the small-world coefficient `σ` against random graphs of
//!   equal density.
//!
//! ## Guide
//! ```
//! use nest_hypergraph::{aggregate, Aggregation, Beta, EtaKey, Omega, Shortcuts};
//!
//! // Scores C [n = 4 agents, s = 2 hyperedges], thresholds α, connection probability β.
//! let c = [0.9, 0.2,
//!          0.7, 0.1,
//!          0.3, 0.8,
//!          0.1, 0.6];
//! let alpha = [0.5; 4];
//! let formation = Omega::new(&c, 4, 2, &alpha, Beta::Shared(0.1))
//!     .shortcuts(Shortcuts::Seeded(EtaKey::new(2024, 7))) // seed, scene id
//!     .form()?;
//! let h = &formation.hyperedges;
//! assert!(h.contains(0, 0) && h.contains(1, 0) && h.contains(2, 1) && h.contains(3, 1));
//!
//! // One round of hypergraph pooling on features X [4, 3]: mean into the groups, then sum back.
//! let x: Vec<f32> = (0..12).map(|v| v as f32).collect();
//! let groups = aggregate::vertex_to_edge(h, &x, 3, Aggregation::Mean)?; // [2, 3]
//! let back = aggregate::edge_to_vertex(h, &groups, 3, Aggregation::Sum)?; // [4, 3]
//! assert_eq!(back.len(), 12);
//!
//! // Small-world statistics of the Newman-Watts model.
//! let g = nest_hypergraph::newman_watts(200, 2, 0.1, 0)?;
//! let s = nest_hypergraph::stats::small_world_stats(&g);
//! assert!(s.avg_clustering > 0.3 && s.path_length.mean < 10.0);
//! # Ok::<(), nest_hypergraph::HypergraphError>(())
//! ```
//!
//! ## Panic policy
//! No public function panics on its inputs. Constructors are `try_*` and return a
//! [`HypergraphError`] that names the offending entry (index out of range, duplicate pair,
//! NaN weight, probability outside `[0, 1]`); operations check buffer lengths and return
//! [`HypergraphError::LengthMismatch`]. Accessors that take an index return `Option` or an
//! empty slice. Internal indexing relies only on invariants the constructors establish.
//!
//! ## Determinism
//! Every random choice is seeded: [`newman_watts()`] takes a seed, [`omega`]'s draws are a pure
//! function of `(seed, scene id, entry index)`, [`rewire`]'s of `(seed, scene id)`.
//! Aggregations sum in a fixed order, so results are bit-identical from run to run and
//! independent of the thread count.

pub mod aggregate;
pub mod erdos_renyi;
mod error;
pub mod eta;
pub mod graph;
pub mod incidence;
pub mod newman_watts;
pub mod omega;
pub mod rewire;
pub mod stats;
#[cfg(feature = "candle")]
pub mod tensor;

pub use aggregate::Aggregation;
pub use erdos_renyi::gnm;
pub use error::{HypergraphError, Result};
pub use eta::EtaKey;
pub use graph::Graph;
pub use incidence::{BlockDiagonal, Incidence};
pub use newman_watts::newman_watts;
pub use omega::{Beta, Formation, Omega, Shortcuts};
pub use rewire::{Rewire, Rewired};
pub use stats::{SmallWorldSigma, SmallWorldStats};
