//! # nest
//!
//! NEST, the Neuromodulated Small-world Hypergraph trajectory predictor (AAAI-25), in Rust.
//! This umbrella crate re-exports the workspace's crates so that a user can depend on all of
//! them at once; each is also usable alone.
//!
//! | module | crate | what it holds |
//! |---|---|---|
//! | [`hypergraph`] | `nest-hypergraph` | sparse incidence, message passing, small-world formation `Ω`, Newman-Watts, statistics |
//! | [`model`] | `nest-model` | the NEST network as candle layers, loss, checkpoints |
//! | [`data`] | `nest-data` | dataset adapters, agent-centric samples, batching |
//! | [`eval`] | `nest-eval` | metrics, physics baselines, reports |

pub use nest_data as data;
pub use nest_eval as eval;
pub use nest_hypergraph as hypergraph;
pub use nest_model as model;
