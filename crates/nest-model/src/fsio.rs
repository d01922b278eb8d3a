//! Atomic file writes shared by [`crate::checkpoint`] and [`crate::train`]: a file is written
//! to a temporary name beside it and renamed, so a killed or failed write leaves the previous
//! complete file.
//!
//! Paper: none (file handling of the reference implementation). A low module: it imports
//! nothing of the crate but the error type, so both checkpoints and training runs can use it
//! without importing each other.

use std::path::{Path, PathBuf};

use crate::error::{ModelError, Result};

/// A [`ModelError::Checkpoint`] naming `path`, with `e` as the reason.
pub(crate) fn io_err(path: &Path, e: impl std::fmt::Display) -> ModelError {
    ModelError::Checkpoint {
        path: path.display().to_string(),
        reason: e.to_string(),
    }
}

/// Writes `bytes` to `path` through a temporary file `<path>.tmp` in the same directory and a
/// rename. When the write or the rename fails (a full disk), the temporary file is removed:
/// nothing is left behind but the previous complete file.
///
/// # Errors
/// [`ModelError::Checkpoint`] naming the file on an I/O error.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = PathBuf::from(tmp);
    let written = std::fs::write(&tmp, bytes)
        .map_err(|e| io_err(&tmp, e))
        .and_then(|()| std::fs::rename(&tmp, path).map_err(|e| io_err(path, e)));
    if written.is_err() {
        std::fs::remove_file(&tmp).ok();
    }
    written
}
