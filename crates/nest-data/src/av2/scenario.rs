//! Reading `scenario_<id>.parquet` (columns in [`super::format`]) into tracks, with the
//! `parquet` crate's record API.
//!
//! Both writer variants of the released files are read: pyarrow's (dictionary-encoded pages)
//! and fastparquet's (plain pages, extra `map_id` / `slice_id` columns); only the columns the
//! adapter uses are decoded (a projection of the file's schema), so extra columns of any type
//! are ignored. Numbers are accepted in any integer or floating-point physical type, ids as
//! strings or integers.
//!
//! # Tracks
//! Rows are grouped by `track_id` (tracks sorted by id) and ordered by `timestep`; a track's
//! [`Track::frames`] are its time steps (10 Hz), with the recorded positions, velocities and
//! headings (no accelerations: samples take finite differences of the velocities). Nothing is
//! filled in: a step without a row is absent.
//!
//! # Errors
//! [`DataError::Parse`] naming the file, the 1-based row of the table (0 for the file as a
//! whole) and the column: not a Parquet file or a broken one, a missing column, a null or
//! mistyped value, a non-finite number, a negative time step or one at or past
//! `num_timestamps`, an unknown `object_type` or category, a track whose type or category
//! changes, a duplicate (track, time step) row, metadata that differs between rows, and a
//! `focal_track_id` that disagrees with the tracks of category 3.
//!
//! The parquet crate (59) panics on some malformed files instead of returning an error (the
//! `av2_scenario` fuzz target found asserts on negative column-chunk offsets, on definition
//! levels, and a dictionary page that is missing); [`parse_scenario`] runs the decoder under
//! `catch_unwind` and returns such a panic as a [`DataError::Parse`] on column `(file)`. Under
//! `panic = "abort"` it would abort instead.

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;

use parquet::file::reader::{FileReader, SerializedFileReader};
use parquet::record::Field;
use parquet::schema::types::Type;

use crate::av2::format::{self, TrackCategory};
use crate::error::{DataError, Result};
use crate::track::{AgentClass, Track};

/// One scenario's tracks and metadata.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// `scenario_id` (the file name's id when the column is absent).
    pub id: String,
    /// `city`, when present.
    pub city: Option<String>,
    /// The focal track's id: `focal_track_id`, else the track of category 3, if any.
    pub focal_track_id: Option<String>,
    /// `num_timestamps`, when present.
    pub num_timestamps: Option<i64>,
    /// The tracks, sorted by id.
    pub tracks: Vec<Track>,
    /// `object_category` of each track, `[tracks]`.
    pub categories: Vec<TrackCategory>,
    /// `object_type` of each track, `[tracks]`.
    pub object_types: Vec<String>,
    /// The last time step with `observed` true in any row (49 in the released data).
    pub last_observed: Option<i64>,
    /// Rows of the table.
    pub rows: usize,
}

/// One row's state of a track.
struct State {
    row: usize,
    step: i64,
    x: f64,
    y: f64,
    heading: f64,
    vx: f64,
    vy: f64,
}

/// A track's rows while reading.
struct Rows {
    object_type: String,
    category: TrackCategory,
    states: Vec<State>,
}

fn parse_error(path: &Path, row: usize, column: &str, message: String) -> DataError {
    DataError::Parse {
        path: path.to_path_buf(),
        row,
        column: column.to_string(),
        message,
    }
}

/// A value of a row, with what names it in errors.
struct Cell<'a> {
    path: &'a Path,
    row: usize,
    column: &'a str,
    field: &'a Field,
}

impl Cell<'_> {
    fn error(&self, message: String) -> DataError {
        parse_error(self.path, self.row, self.column, message)
    }

    fn mistyped(&self, expected: &str) -> DataError {
        match self.field {
            Field::Null => self.error(format!("null where {expected} is required")),
            other => self.error(format!("expected {expected}, found {other}")),
        }
    }

    fn integer(&self) -> Result<i64> {
        let v = match *self.field {
            Field::Byte(v) => i64::from(v),
            Field::Short(v) => i64::from(v),
            Field::Int(v) => i64::from(v),
            Field::Long(v) => v,
            Field::UByte(v) => i64::from(v),
            Field::UShort(v) => i64::from(v),
            Field::UInt(v) => i64::from(v),
            Field::ULong(v) => {
                i64::try_from(v).map_err(|_| self.error(format!("{v} is out of range")))?
            }
            Field::Double(v) if v.fract() == 0.0 && v.abs() < 9e15 => v as i64,
            Field::Float(v) if v.fract() == 0.0 && v.abs() < 1e7 => v as i64,
            _ => return Err(self.mistyped("an integer")),
        };
        Ok(v)
    }

    fn number(&self) -> Result<f64> {
        let v = match *self.field {
            Field::Double(v) => v,
            Field::Float(v) => f64::from(v),
            Field::Float16(v) => f64::from(v),
            Field::Byte(_)
            | Field::Short(_)
            | Field::Int(_)
            | Field::Long(_)
            | Field::UByte(_)
            | Field::UShort(_)
            | Field::UInt(_)
            | Field::ULong(_) => self.integer()? as f64,
            _ => return Err(self.mistyped("a number")),
        };
        if v.is_finite() {
            Ok(v)
        } else {
            Err(self.error(format!("{v} is not finite")))
        }
    }

    /// A position: a finite number within [`crate::track::MAX_COORDINATE_M`].
    fn coordinate(&self) -> Result<f64> {
        crate::track::check_coordinate(self.number()?).map_err(|m| self.error(m))
    }

    fn text(&self) -> Result<String> {
        match self.field {
            Field::Str(s) => Ok(s.clone()),
            Field::Bytes(b) => std::str::from_utf8(b.data())
                .map(str::to_string)
                .map_err(|_| self.error("bytes that are not UTF-8 text".into())),
            Field::Byte(_)
            | Field::Short(_)
            | Field::Int(_)
            | Field::Long(_)
            | Field::UByte(_)
            | Field::UShort(_)
            | Field::UInt(_)
            | Field::ULong(_) => Ok(self.integer()?.to_string()),
            _ => Err(self.mistyped("text")),
        }
    }

    fn boolean(&self) -> Result<bool> {
        match *self.field {
            Field::Bool(b) => Ok(b),
            Field::Byte(_) | Field::Short(_) | Field::Int(_) | Field::Long(_) => {
                match self.integer()? {
                    0 => Ok(false),
                    1 => Ok(true),
                    v => Err(self.error(format!("{v} is not a boolean"))),
                }
            }
            _ => Err(self.mistyped("a boolean")),
        }
    }

    fn category(&self) -> Result<TrackCategory> {
        let category = match self.field {
            Field::Str(s) => TrackCategory::from_name(s),
            _ => TrackCategory::from_code(self.integer()?),
        };
        category.ok_or_else(|| {
            self.error(format!(
                "{} is not a track category (0..=3 or a TrackCategory name)",
                self.field
            ))
        })
    }
}

/// The scenario id in a file name `scenario_<id>.parquet`.
pub fn id_from_file_name(path: &Path) -> Option<String> {
    let name = path.file_name()?.to_str()?;
    Some(
        name.strip_prefix("scenario_")?
            .strip_suffix(".parquet")?
            .to_string(),
    )
}

/// Reads and parses a `scenario_<id>.parquet`.
///
/// # Errors
/// [`DataError::Io`] when the file cannot be read, otherwise as [`parse_scenario`].
pub fn read_scenario(path: &Path) -> Result<Scenario> {
    let bytes = std::fs::read(path).map_err(|source| DataError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_scenario(path, bytes)
}

/// The decoded table: the projected column names, the category column's name, the rows.
struct Table {
    names: Vec<String>,
    category_column: &'static str,
    rows: Vec<Vec<(String, Field)>>,
}

/// Decodes the columns the adapter uses. Runs the parquet crate, which can panic on some
/// malformed pages (a dictionary-encoded page without a dictionary, found by the `av2_scenario`
/// fuzz target; apache/arrow-rs#9434 lists others): [`parse_scenario`] contains such a panic.
fn decode(path: &Path, bytes: Vec<u8>) -> Result<Table> {
    let file_error = |e: parquet::errors::ParquetError| {
        parse_error(
            path,
            0,
            "(file)",
            format!("not a readable Parquet file: {e}"),
        )
    };
    let reader = SerializedFileReader::new(bytes::Bytes::from(bytes)).map_err(file_error)?;
    let schema = reader.metadata().file_metadata().schema();
    let top: Vec<&str> = schema.get_fields().iter().map(|f| f.name()).collect();
    let has = |name: &str| top.contains(&name);
    let category_column = if has("object_category") || !has(format::CATEGORY_ALIAS) {
        "object_category"
    } else {
        format::CATEGORY_ALIAS
    };
    let mut wanted: Vec<&str> = format::STATE_COLUMNS
        .iter()
        .map(|&c| {
            if c == "object_category" {
                category_column
            } else {
                c
            }
        })
        .collect();
    for c in wanted.iter().copied() {
        if !has(c) {
            return Err(parse_error(path, 0, c, "missing column".into()));
        }
    }
    wanted.extend(format::META_COLUMNS.iter().copied().filter(|c| has(c)));
    // The projection keeps the file's column order.
    let fields: Vec<Arc<Type>> = schema
        .get_fields()
        .iter()
        .filter(|f| wanted.contains(&f.name()))
        .cloned()
        .collect();
    let names: Vec<String> = fields.iter().map(|f| f.name().to_string()).collect();
    if let Some(f) = fields.iter().find(|f| f.is_group()) {
        return Err(parse_error(
            path,
            0,
            f.name(),
            "a nested column where a value is expected".into(),
        ));
    }
    let projection = Type::group_type_builder(schema.name())
        .with_fields(fields)
        .build()
        .map_err(file_error)?;
    let rows = reader
        .get_row_iter(Some(projection))
        .map_err(file_error)?
        .enumerate()
        .map(|(i, record)| {
            record.map(parquet::record::Row::into_columns).map_err(|e| {
                parse_error(
                    path,
                    i + 1,
                    "(record)",
                    format!("cannot decode the row: {e}"),
                )
            })
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(Table {
        names,
        category_column,
        rows,
    })
}

/// Parses the bytes of a `scenario_<id>.parquet`; `path` names it in errors (and gives the
/// scenario id when the file has no `scenario_id` column).
///
/// A panic of the parquet decoder on a malformed file is caught and returned as a
/// [`DataError::Parse`] (the panic hook still prints its message).
///
/// # Errors
/// See the [module docs](self).
pub fn parse_scenario(path: &Path, bytes: Vec<u8>) -> Result<Scenario> {
    // Unwind safety: nothing the closure touches is observed after a panic but `path`.
    let decoded = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| decode(path, bytes)));
    let table = decoded.unwrap_or_else(|payload| {
        let what = payload
            .downcast_ref::<&str>()
            .map(|s| (*s).to_string())
            .or_else(|| payload.downcast_ref::<String>().cloned())
            .unwrap_or_default();
        Err(parse_error(
            path,
            0,
            "(file)",
            format!("the Parquet decoder failed on a malformed file: {what}"),
        ))
    })?;
    let Table {
        names,
        category_column,
        rows: records,
    } = table;
    let position = |name: &str| names.iter().position(|n| n == name);
    let index = |name: &str| {
        position(name).ok_or_else(|| parse_error(path, 0, name, "missing column".into()))
    };
    let [
        observed_c,
        track_c,
        type_c,
        cat_c,
        step_c,
        x_c,
        y_c,
        h_c,
        vx_c,
        vy_c,
    ] = [
        "observed",
        "track_id",
        "object_type",
        category_column,
        "timestep",
        "position_x",
        "position_y",
        "heading",
        "velocity_x",
        "velocity_y",
    ]
    .map(index);
    let (observed_c, track_c, type_c, cat_c, step_c) =
        (observed_c?, track_c?, type_c?, cat_c?, step_c?);
    let (x_c, y_c, h_c, vx_c, vy_c) = (x_c?, y_c?, h_c?, vx_c?, vy_c?);
    let meta_c: Vec<(usize, &str)> = format::META_COLUMNS
        .iter()
        .filter_map(|&c| Some((position(c)?, c)))
        .collect();

    let mut tracks: BTreeMap<String, Rows> = BTreeMap::new();
    let mut meta: BTreeMap<&str, (usize, String)> = BTreeMap::new();
    let mut last_observed: Option<i64> = None;
    let mut rows = 0usize;
    for (i, columns) in records.iter().enumerate() {
        let row = i + 1;
        let cell = |idx: usize| -> Result<Cell<'_>> {
            let (name, field) = columns.get(idx).ok_or_else(|| {
                parse_error(path, row, "(record)", "the row is missing columns".into())
            })?;
            Ok(Cell {
                path,
                row,
                column: name,
                field,
            })
        };
        for &(idx, name) in &meta_c {
            let c = cell(idx)?;
            let value = if name == "num_timestamps" {
                c.integer()?.to_string()
            } else {
                c.text()?
            };
            match meta.get(name) {
                Some((first, v)) if *v != value => {
                    return Err(c.error(format!(
                        "{value:?} differs from {v:?} in row {first}: scenario metadata must be the same in every row"
                    )));
                }
                Some(_) => {}
                None => {
                    meta.insert(name, (row, value));
                }
            }
        }
        let step_cell = cell(step_c)?;
        let step = step_cell.integer()?;
        if !(0..=i64::from(i32::MAX)).contains(&step) {
            return Err(step_cell.error(format!("{step} is not a time step (0 or more)")));
        }
        if let Some((_, n)) = meta.get("num_timestamps") {
            if n.parse::<i64>().is_ok_and(|n| step >= n) {
                return Err(step_cell.error(format!("{step} is not below num_timestamps {n}")));
            }
        }
        if cell(observed_c)?.boolean()? {
            last_observed = Some(last_observed.map_or(step, |l| l.max(step)));
        }
        let type_cell = cell(type_c)?;
        let object_type = type_cell.text()?;
        if format::agent_class(&object_type).is_none() {
            return Err(type_cell.error(format!(
                "unknown object_type {object_type:?} (expected one of {:?})",
                format::OBJECT_TYPES
            )));
        }
        let cat_cell = cell(cat_c)?;
        let category = cat_cell.category()?;
        let id = cell(track_c)?.text()?;
        let state = State {
            row,
            step,
            x: cell(x_c)?.coordinate()?,
            y: cell(y_c)?.coordinate()?,
            heading: cell(h_c)?.number()?,
            vx: cell(vx_c)?.number()?,
            vy: cell(vy_c)?.number()?,
        };
        let entry = tracks.entry(id.clone()).or_insert_with(|| Rows {
            object_type: object_type.clone(),
            category,
            states: Vec::new(),
        });
        if entry.object_type != object_type {
            return Err(type_cell.error(format!(
                "track {id} was {:?} in an earlier row",
                entry.object_type
            )));
        }
        if entry.category != category {
            return Err(cat_cell.error(format!(
                "track {id} was {:?} in an earlier row",
                entry.category
            )));
        }
        entry.states.push(state);
        rows += 1;
    }

    let meta_text = |name: &str| meta.get(name).map(|(_, v)| v.clone());
    let mut out = Scenario {
        id: meta_text("scenario_id")
            .or_else(|| id_from_file_name(path))
            .unwrap_or_default(),
        city: meta_text("city"),
        focal_track_id: meta_text("focal_track_id"),
        num_timestamps: meta_text("num_timestamps").and_then(|v| v.parse().ok()),
        tracks: Vec::with_capacity(tracks.len()),
        categories: Vec::with_capacity(tracks.len()),
        object_types: Vec::with_capacity(tracks.len()),
        last_observed,
        rows,
    };
    for (id, mut r) in tracks {
        r.states.sort_by_key(|s| (s.step, s.row));
        if let Some(w) = r.states.windows(2).find(|w| w[0].step == w[1].step) {
            return Err(parse_error(
                path,
                w[1].row,
                "timestep",
                format!(
                    "track {id} has a second row at time step {} (first in row {})",
                    w[1].step, w[0].row
                ),
            ));
        }
        let column = |f: fn(&State) -> f64| r.states.iter().map(f).collect::<Vec<f64>>();
        out.tracks.push(Track {
            id,
            class: format::agent_class(&r.object_type).unwrap_or(AgentClass::Other),
            frames: r.states.iter().map(|s| s.step).collect(),
            x: column(|s| s.x),
            y: column(|s| s.y),
            vx: Some(column(|s| s.vx)),
            vy: Some(column(|s| s.vy)),
            ax: None,
            ay: None,
            heading: Some(column(|s| s.heading)),
            length: None,
            width: None,
        });
        out.categories.push(r.category);
        out.object_types.push(r.object_type);
    }
    let focal: Vec<&str> = out
        .tracks
        .iter()
        .zip(&out.categories)
        .filter(|(_, c)| **c == TrackCategory::FocalTrack)
        .map(|(t, _)| t.id.as_str())
        .collect();
    match (&out.focal_track_id, focal.as_slice()) {
        (Some(named), _) if focal.iter().any(|f| f != named) => {
            let row = meta.get("focal_track_id").map_or(0, |(r, _)| *r);
            return Err(parse_error(
                path,
                row,
                "focal_track_id",
                format!("names track {named}, but the tracks of category 3 are {focal:?}"),
            ));
        }
        (None, [one]) => out.focal_track_id = Some((*one).to_string()),
        (None, [_, _, ..]) => {
            return Err(parse_error(
                path,
                0,
                category_column,
                format!("more than one focal track (category 3): {focal:?}"),
            ));
        }
        _ => {}
    }
    Ok(out)
}
