//! Reading one JSON file into typed records, with errors that name the file, the record and the
//! field (the path `serde_path_to_error` tracks while deserialising).

use std::path::Path;

use serde::de::DeserializeOwned;
use serde_path_to_error::Segment;

use crate::error::{DataError, Result};

/// Reads a whole file.
pub(crate) fn read_bytes(path: &Path) -> Result<Vec<u8>> {
    std::fs::read(path).map_err(|source| DataError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Deserialises `bytes` as `T`; `path` names the file in errors.
///
/// # Errors
/// [`DataError::Record`]: the record is the JSON path up to the bad field (`record 13` for the
/// 13th element of a top-level array), the field the rest (`translation[2]`); a syntax error
/// names the line and column.
pub(crate) fn parse<T: DeserializeOwned>(path: &Path, bytes: &[u8]) -> Result<T> {
    let mut de = serde_json::Deserializer::from_slice(bytes);
    let value: T = serde_path_to_error::deserialize(&mut de).map_err(|e| error(path, &e))?;
    de.end().map_err(|e| DataError::Record {
        path: path.to_path_buf(),
        record: format!("line {} column {}", e.line(), e.column()),
        field: "-".into(),
        message: e.to_string(),
    })?;
    Ok(value)
}

fn error(path: &Path, e: &serde_path_to_error::Error<serde_json::Error>) -> DataError {
    let inner = e.inner();
    let segments: Vec<&Segment> = e.path().iter().collect();
    // The field starts at the last map key (a struct field); everything before names the record.
    let split = segments
        .iter()
        .rposition(|s| matches!(s, Segment::Map { .. }))
        .unwrap_or(segments.len());
    let mut record = render(&segments[..split], true);
    let mut field = render(&segments[split..], false);
    if field.is_empty() {
        // A missing field is reported at its record; serde names it in the message.
        field = inner
            .to_string()
            .split('`')
            .nth(1)
            .map_or_else(|| "-".to_string(), str::to_string);
    }
    if inner.is_syntax() || inner.is_eof() {
        let at = format!("line {} column {}", inner.line(), inner.column());
        record = if record.is_empty() {
            at
        } else {
            format!("{record} at {at}")
        };
    } else if record.is_empty() {
        record = "top level".into();
    }
    DataError::Record {
        path: path.to_path_buf(),
        record,
        field,
        message: inner.to_string(),
    }
}

/// `record 13`, `arcline_path_3 "tok" [2]` (a record path: later map keys are tokens) or
/// `translation[2]` (a field path).
fn render(segments: &[&Segment], is_record: bool) -> String {
    let mut out = String::new();
    for (i, s) in segments.iter().enumerate() {
        match s {
            Segment::Seq { index } if i == 0 && is_record => {
                out.push_str(&format!("record {}", index + 1));
            }
            Segment::Seq { index } if is_record => out.push_str(&format!(" [{index}]")),
            Segment::Seq { index } => out.push_str(&format!("[{index}]")),
            Segment::Map { key } if i == 0 => out.push_str(key),
            Segment::Map { key } if is_record => out.push_str(&format!(" {key:?}")),
            Segment::Map { key } => out.push_str(&format!(".{key}")),
            Segment::Enum { variant } => out.push_str(&format!("::{variant}")),
            Segment::Unknown => {}
        }
    }
    out
}

/// The error of a record that parsed but whose value is wrong.
pub(crate) fn bad(
    path: &Path,
    index: usize,
    token: &str,
    field: &str,
    message: impl Into<String>,
) -> DataError {
    DataError::Record {
        path: path.to_path_buf(),
        record: format!("record {} (token {token:?})", index + 1),
        field: field.to_string(),
        message: message.into(),
    }
}
