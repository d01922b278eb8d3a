//! The one error type of nest-model.

/// Everything that can go wrong while building, running or loading the NEST network.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// A tensor operation failed (shape mismatch, device error, missing checkpoint key, ...).
    #[error("tensor operation failed: {0}")]
    Candle(#[from] candle_core::Error),
    /// A hypergraph operation failed.
    #[error("hypergraph operation failed: {0}")]
    Hypergraph(#[from] nest_hypergraph::HypergraphError),
    /// A configuration value is outside its valid range.
    #[error("invalid model configuration: {field}: {reason}")]
    Config {
        /// The offending configuration field.
        field: &'static str,
        /// Why the value is rejected.
        reason: String,
    },
}

/// `Result` with [`ModelError`].
pub type Result<T, E = ModelError> = std::result::Result<T, E>;
