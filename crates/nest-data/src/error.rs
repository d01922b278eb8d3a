//! The one error type of nest-data.

use std::path::PathBuf;

/// Everything that can go wrong while reading a dataset or building samples from it.
#[derive(Debug, thiserror::Error)]
pub enum DataError {
    /// A file could not be opened or read.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file that failed.
        path: PathBuf,
        /// The underlying I/O error.
        #[source]
        source: std::io::Error,
    },
    /// A record of a dataset file is malformed.
    #[error("{}:{row}: column {column}: {message}", path.display())]
    Parse {
        /// The file holding the record.
        path: PathBuf,
        /// The 1-based row (line) of the record.
        row: usize,
        /// The column (name or 1-based index) of the bad field.
        column: String,
        /// What is wrong with the field.
        message: String,
    },
    /// A record of a JSON dataset file (a nuScenes table, a map expansion layer) is malformed or
    /// refers to a record that does not exist.
    #[error("{}: {record}: field {field}: {message}", path.display())]
    Record {
        /// The file holding the record.
        path: PathBuf,
        /// Which record: `record 13 (token "…")`, `arcline_path_3 "…" [2]`, or the JSON line and
        /// column of a syntax error.
        record: String,
        /// The bad field (`translation[2]`, `instance_token`, ...).
        field: String,
        /// What is wrong with it.
        message: String,
    },
    /// A binary file (a MATLAB MAT-file) is malformed or of a kind that is not read.
    #[error("{}: byte {offset}: {element}: {message}", path.display())]
    Binary {
        /// The file.
        path: PathBuf,
        /// Byte offset of the (top-level) element at fault.
        offset: u64,
        /// The element path (`variable "traj" > dimensions`, ...).
        element: String,
        /// What is wrong.
        message: String,
    },
    /// A sample could not be built from its scene (a window that does not fit the scene).
    #[error("{file}: sample {sample}: {message}")]
    Sample {
        /// The source file of the scene.
        file: String,
        /// The sample id (`<scene id>/<current frame>/<target id>`), as far as it is known.
        sample: String,
        /// What is wrong.
        message: String,
    },
    /// A tensor could not be created on the device.
    #[error("tensor operation failed: {0}")]
    Tensor(#[from] candle_core::Error),
    /// A configuration or specification value is outside its valid range.
    #[error("invalid {what}: {field}: {reason}")]
    InvalidConfig {
        /// What is being configured (`"generator"`, `"sample spec"`, ...).
        what: &'static str,
        /// The offending field.
        field: &'static str,
        /// Why the value is rejected.
        reason: String,
    },
}

/// The error for a sample index past the end.
pub(crate) fn out_of_range(i: usize, len: usize) -> DataError {
    DataError::InvalidConfig {
        what: "dataset",
        field: "index",
        reason: format!("sample {i} out of range for {len} samples"),
    }
}

/// `Result` with [`DataError`].
pub type Result<T, E = DataError> = std::result::Result<T, E>;
