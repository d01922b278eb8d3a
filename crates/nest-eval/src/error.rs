//! The one error type of nest-eval.

/// Everything that can go wrong while scoring predictions.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// Predictions and ground truth disagree in shape.
    #[error("shape mismatch: {0}")]
    Shape(String),
    /// Reading the samples to score failed.
    #[error(transparent)]
    Data(#[from] nest_data::DataError),
}

/// `Result` with [`EvalError`].
pub type Result<T, E = EvalError> = std::result::Result<T, E>;
