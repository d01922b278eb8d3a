//! The one error type of nest-hypergraph.

/// Everything a hypergraph operation can reject.
///
/// Every variant names the offending index or length so that the caller can find the bad
/// entry in its own data.
#[derive(Debug, thiserror::Error)]
pub enum HypergraphError {
    /// A vertex index is not below the number of vertices.
    #[error("entry {entry}: vertex {vertex} out of range for {n} vertices")]
    VertexOutOfRange {
        /// Position of the entry in the input.
        entry: usize,
        /// The offending vertex index.
        vertex: usize,
        /// The number of vertices.
        n: usize,
    },
    /// A hyperedge index is not below the number of hyperedges.
    #[error("entry {entry}: hyperedge {edge} out of range for {m} hyperedges")]
    EdgeOutOfRange {
        /// Position of the entry in the input.
        entry: usize,
        /// The offending hyperedge index.
        edge: usize,
        /// The number of hyperedges.
        m: usize,
    },
    /// The same (vertex, hyperedge) pair appears twice.
    #[error("entry {entry}: duplicate membership of vertex {vertex} in hyperedge {edge}")]
    DuplicateEntry {
        /// Position of the second occurrence in the input.
        entry: usize,
        /// The vertex.
        vertex: usize,
        /// The hyperedge.
        edge: usize,
    },
    /// A weight, score, threshold or probability is NaN or infinite.
    #[error("{what} at index {index} is not finite ({value})")]
    NonFinite {
        /// Which input holds the value (`"weight"`, `"score"`, `"alpha"`, ...).
        what: &'static str,
        /// Index of the value in that input.
        index: usize,
        /// The value itself.
        value: f32,
    },
    /// A probability lies outside `[0, 1]`.
    #[error("{what} at index {index} is {value}, outside [0, 1]")]
    ProbabilityOutOfRange {
        /// Which input holds the value.
        what: &'static str,
        /// Index of the value in that input.
        index: usize,
        /// The value itself.
        value: f64,
    },
    /// A buffer does not have the length its shape requires.
    #[error("{what}: expected length {expected}, got {actual}")]
    LengthMismatch {
        /// Which buffer is wrong.
        what: &'static str,
        /// The length the shape implies.
        expected: usize,
        /// The length received.
        actual: usize,
    },
    /// Two structures that must agree in size do not.
    #[error("{what}: {left} vs {right}")]
    SizeMismatch {
        /// What is being compared.
        what: &'static str,
        /// Size of the first operand.
        left: usize,
        /// Size of the second operand.
        right: usize,
    },
    /// A parameter of a generator or algorithm is outside its domain.
    #[error("invalid parameter {name}: {reason}")]
    InvalidParameter {
        /// The parameter name.
        name: &'static str,
        /// Why it is rejected.
        reason: String,
    },
    /// A candle tensor operation failed (shape, dtype or device).
    #[cfg(feature = "candle")]
    #[error("tensor operation failed: {0}")]
    Candle(#[from] candle_core::Error),
}

/// `Result` with [`HypergraphError`].
pub type Result<T, E = HypergraphError> = std::result::Result<T, E>;

/// Checks that `value` is finite, naming it in the error otherwise.
pub(crate) fn check_finite(what: &'static str, index: usize, value: f32) -> Result<()> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(HypergraphError::NonFinite { what, index, value })
    }
}

/// Checks that a buffer has the length its shape requires.
pub(crate) fn check_len(what: &'static str, expected: usize, actual: usize) -> Result<()> {
    if expected == actual {
        Ok(())
    } else {
        Err(HypergraphError::LengthMismatch {
            what,
            expected,
            actual,
        })
    }
}
