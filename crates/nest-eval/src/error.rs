//! The one error type of nest-eval.

use std::path::PathBuf;

/// Everything that can go wrong while scoring predictions.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// Predictions and ground truth disagree in shape.
    #[error("shape mismatch: {0}")]
    Shape(String),
    /// A value is out of its domain: a NaN coordinate, a negative probability, a scale <= 0, ...
    #[error("invalid input: {0}")]
    Invalid(String),
    /// A metric or scoring option is unusable (k = 0, dt <= 0, ...).
    #[error("invalid configuration: {0}")]
    Config(String),
    /// A target history too short or malformed for a physics baseline.
    #[error("history: {0}")]
    History(String),
    /// One line of a predictions file is malformed.
    #[error("{}:{line}: {message}", path.display())]
    Line {
        /// The predictions file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong with the line.
        message: String,
    },
    /// A predictions file is inconsistent across lines (mixed dt, scales on only some samples).
    #[error("{}: {message}", path.display())]
    File {
        /// The predictions file.
        path: PathBuf,
        /// What is inconsistent.
        message: String,
    },
    /// Reading or writing a file failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A summary or report could not be (de)serialised.
    #[error("json: {0}")]
    Json(#[from] serde_json::Error),
    /// Drawing a plot failed.
    #[error("plot: {0}")]
    Plot(String),
    /// Reading the samples to score failed.
    #[error(transparent)]
    Data(#[from] nest_data::DataError),
    /// A predictor failed on one sample (the error raised inside the model, with the sample).
    #[error("{predictor} on sample {sample} ({file}): {message}")]
    Sample {
        /// The predictor's name.
        predictor: String,
        /// The sample id.
        sample: String,
        /// The sample's source file.
        file: String,
        /// The predictor's error.
        message: String,
    },
    /// Reading a batch's tensors failed.
    #[error("tensor operation failed: {0}")]
    Tensor(#[from] candle_core::Error),
}

impl EvalError {
    /// An [`EvalError::Io`] for `path`.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Self::Io {
            path: path.into(),
            source,
        }
    }
}

/// `Result` with [`EvalError`].
pub type Result<T, E = EvalError> = std::result::Result<T, E>;
