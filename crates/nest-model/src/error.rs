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
    /// An input tensor does not have the shape a module expects.
    #[error("{what}: expected shape {expected}, got {got:?}")]
    Shape {
        /// The input, e.g. `"agents"`.
        what: &'static str,
        /// The expected shape, with symbols, e.g. `[B, N, T_h=8, 8]`.
        expected: String,
        /// The shape that was passed.
        got: Vec<usize>,
    },
    /// A checkpoint could not be read or written: I/O, a truncated or corrupt file, a wrong
    /// format version or metadata.
    #[error("checkpoint {path}: {reason}")]
    Checkpoint {
        /// The file (or `<bytes>` for in-memory buffers).
        path: String,
        /// What went wrong.
        reason: String,
    },
    /// Training cannot go on: a non-finite loss or gradient, an empty split, an inconsistent
    /// resume state (the message names the epoch and batch, and where the last good checkpoint
    /// is).
    #[error("training: {0}")]
    Train(String),
    /// The run folder is locked by another training run (see [`crate::run_lock`]).
    #[error("run folder {dir} is in use by another training run: {holder}")]
    RunLocked {
        /// The run folder.
        dir: String,
        /// The holder's line of the lock file: pid, host, start time, command.
        holder: String,
    },
    /// A checkpoint's tensors do not match the model: every problem is counted at once, with
    /// the first `MISMATCH_NAMES_SHOWN` (10) names of each kind.
    #[error(
        "checkpoint does not match the model: {}",
        mismatch_summary(missing, unexpected, mismatched)
    )]
    CheckpointMismatch {
        /// Parameters of the model absent from the file.
        missing: Vec<String>,
        /// Tensors of the file the model has no parameter for.
        unexpected: Vec<String>,
        /// `name: file [..] vs model [..]` for tensors of the wrong shape or dtype.
        mismatched: Vec<String>,
    },
}

/// At most this many names of each list of a [`ModelError::CheckpointMismatch`] are shown.
pub const MISMATCH_NAMES_SHOWN: usize = 10;

fn mismatch_summary(missing: &[String], unexpected: &[String], mismatched: &[String]) -> String {
    let list = |what: &str, names: &[String], sep: &str| -> Option<String> {
        if names.is_empty() {
            return None;
        }
        let shown = &names[..names.len().min(MISMATCH_NAMES_SHOWN)];
        let more = if names.len() > shown.len() {
            format!("{sep}... ({} more)", names.len() - shown.len())
        } else {
            String::new()
        };
        Some(format!(
            "{} {what} [{}{more}]",
            names.len(),
            shown.join(sep)
        ))
    };
    [
        list("missing", missing, ", "),
        list("unexpected", unexpected, ", "),
        list("mismatched", mismatched, "; "),
    ]
    .into_iter()
    .flatten()
    .collect::<Vec<_>>()
    .join("; ")
}

/// `Result` with [`ModelError`].
pub type Result<T, E = ModelError> = std::result::Result<T, E>;
