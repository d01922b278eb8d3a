//! One Argoverse 1 sequence file (see [`super::format`]) into tracks on the step grid.
//!
//! # Errors
//! [`DataError::Parse`] with the file, the 1-based line and the column for: a missing column,
//! an empty file, a malformed or non-finite number, a coordinate beyond
//! [`MAX_COORDINATE_M`](crate::track::MAX_COORDINATE_M), an unknown `OBJECT_TYPE`, an empty
//! `TRACK_ID`, a track whose `OBJECT_TYPE` changes, a `CITY_NAME` that differs from the first
//! row's, a second row of the same track and time stamp (a duplicated row, naming the first),
//! a number of distinct time stamps other than 50 (20 for a test sequence), a mean step
//! outside the accepted 10 Hz range, no `AGENT` track or two of them, and an `AGENT` not
//! observed at the last observed step.

use std::collections::HashMap;
use std::path::Path;

use super::format::{
    COLUMNS, FUTURE_STEPS, MAX_MEAN_STEP_S, MIN_MEAN_STEP_S, OBSERVED_STEPS, ObjectType,
};
use crate::error::{DataError, Result};
use crate::track::{Track, check_coordinate};

/// A parsed sequence.
#[derive(Debug, Clone, PartialEq)]
pub struct Sequence {
    /// The file stem (`"1234"` for `1234.csv`).
    pub id: String,
    /// `CITY_NAME`.
    pub city: String,
    /// Tracks in order of first appearance; frames are step indices `0..steps`.
    pub tracks: Vec<Track>,
    /// Each track's object type, parallel to `tracks`.
    pub types: Vec<ObjectType>,
    /// Index of the `AGENT` track in `tracks`.
    pub agent: usize,
    /// Distinct time stamps: 50, or 20 for a test sequence.
    pub steps: usize,
    /// Mean seconds between consecutive distinct time stamps.
    pub mean_step_s: f64,
    /// Data rows read.
    pub rows: usize,
}

impl Sequence {
    /// The current (last observed) step, 19.
    pub fn current_step(&self) -> i64 {
        OBSERVED_STEPS as i64 - 1
    }

    /// Whether the sequence has its future (train and val), not only the observed steps.
    pub fn has_future(&self) -> bool {
        self.steps == OBSERVED_STEPS + FUTURE_STEPS
    }
}

/// Reads and parses one sequence file.
///
/// # Errors
/// [`DataError::Io`] for an unreadable file; the parse errors of [`parse_sequence`].
pub fn read_sequence(path: &Path) -> Result<Sequence> {
    let bytes = std::fs::read(path).map_err(|source| DataError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_sequence(&bytes, path)
}

struct Row {
    line: usize,
    t: f64,
    track: usize,
    x: f64,
    y: f64,
}

/// Parses a sequence from its bytes; `path` names the file in errors and gives the id.
///
/// # Errors
/// See the module documentation.
pub fn parse_sequence(bytes: &[u8], path: &Path) -> Result<Sequence> {
    let err = |line: usize, column: &str, message: String| DataError::Parse {
        path: path.to_path_buf(),
        row: line,
        column: column.to_string(),
        message,
    };
    let id = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(true)
        .flexible(false)
        .from_reader(bytes);
    let header = reader
        .byte_headers()
        .map_err(|e| err(1, "header", format!("unreadable header: {e}")))?
        .clone();
    if header.is_empty() {
        return Err(err(1, "header", "empty file (no header row)".into()));
    }
    let mut col = [0usize; 6];
    for (slot, name) in col.iter_mut().zip(COLUMNS) {
        *slot = header
            .iter()
            .position(|h| h == name.as_bytes())
            .ok_or_else(|| err(1, name, format!("missing column {name}")))?;
    }
    let [c_t, c_id, c_type, c_x, c_y, c_city] = col;

    let mut ids: Vec<String> = Vec::new();
    let mut types: Vec<(ObjectType, usize)> = Vec::new();
    let mut by_id: HashMap<Vec<u8>, usize> = HashMap::new();
    let mut city: Option<String> = None;
    let mut rows: Vec<Row> = Vec::new();
    let mut record = csv::ByteRecord::new();
    loop {
        let more = reader.read_byte_record(&mut record).map_err(|e| {
            let line = e.position().map_or(0, |p| p.line() as usize);
            err(line, "record", format!("malformed CSV record: {e}"))
        })?;
        if !more {
            break;
        }
        let line = record.position().map_or(0, |p| p.line() as usize);
        let field = |c: usize| record.get(c).unwrap_or_default();
        let text = |c: usize, name: &str| {
            std::str::from_utf8(field(c)).map_err(|_| err(line, name, "not UTF-8".into()))
        };
        let number = |c: usize, name: &str| -> Result<f64> {
            let s = text(c, name)?;
            let v: f64 = s
                .trim()
                .parse()
                .map_err(|_| err(line, name, format!("not a number: {s:?}")))?;
            if !v.is_finite() {
                return Err(err(line, name, format!("not finite: {s:?}")));
            }
            Ok(v)
        };
        let t = number(c_t, "TIMESTAMP")?;
        let x = number(c_x, "X")?;
        let y = number(c_y, "Y")?;
        check_coordinate(x).map_err(|m| err(line, "X", m))?;
        check_coordinate(y).map_err(|m| err(line, "Y", m))?;
        let type_text = text(c_type, "OBJECT_TYPE")?;
        let ty = ObjectType::parse(type_text).ok_or_else(|| {
            err(
                line,
                "OBJECT_TYPE",
                format!("unknown object type {type_text:?} (expected AV, AGENT or OTHERS)"),
            )
        })?;
        let this_city = text(c_city, "CITY_NAME")?;
        match &city {
            None => city = Some(this_city.to_string()),
            Some(c) if c != this_city => {
                return Err(err(
                    line,
                    "CITY_NAME",
                    format!("city {this_city:?} differs from the first row's {c:?}"),
                ));
            }
            Some(_) => {}
        }
        let raw_id = field(c_id);
        if raw_id.is_empty() {
            return Err(err(line, "TRACK_ID", "empty track id".into()));
        }
        let track = match by_id.get(raw_id) {
            Some(&i) => {
                let (first_ty, first_line) = types[i];
                if first_ty != ty {
                    return Err(err(
                        line,
                        "OBJECT_TYPE",
                        format!(
                            "track {} is {type_text} here but {first_ty:?} on line {first_line}",
                            ids[i]
                        ),
                    ));
                }
                i
            }
            None => {
                let i = ids.len();
                ids.push(text(c_id, "TRACK_ID")?.to_string());
                types.push((ty, line));
                by_id.insert(raw_id.to_vec(), i);
                i
            }
        };
        rows.push(Row {
            line,
            t,
            track,
            x,
            y,
        });
    }
    if rows.is_empty() {
        return Err(err(2, "record", "no data rows".into()));
    }

    // Steps: the distinct time stamps in increasing order.
    let mut stamps: Vec<f64> = rows.iter().map(|r| r.t).collect();
    stamps.sort_by(f64::total_cmp);
    stamps.dedup();
    let steps = stamps.len();
    let last_line = rows.iter().map(|r| r.line).max().unwrap_or(2);
    if steps != OBSERVED_STEPS + FUTURE_STEPS && steps != OBSERVED_STEPS {
        return Err(err(
            last_line,
            "TIMESTAMP",
            format!(
                "{steps} distinct time stamps; a sequence has {} ({OBSERVED_STEPS} observed + \
                 {FUTURE_STEPS} to predict), a test sequence {OBSERVED_STEPS}",
                OBSERVED_STEPS + FUTURE_STEPS
            ),
        ));
    }
    let mean_step_s = (stamps[steps - 1] - stamps[0]) / (steps - 1) as f64;
    if !(MIN_MEAN_STEP_S..=MAX_MEAN_STEP_S).contains(&mean_step_s) {
        return Err(err(
            last_line,
            "TIMESTAMP",
            format!(
                "not a 10 Hz sequence: the {steps} time stamps span {:.6} s, a mean step of \
                 {mean_step_s:.6} s (accepted: {MIN_MEAN_STEP_S} to {MAX_MEAN_STEP_S} s; \
                 are the time stamps in seconds?)",
                stamps[steps - 1] - stamps[0]
            ),
        ));
    }

    // Tracks on the step grid; a second row of a track at one time stamp is a duplicate.
    let mut per_track: Vec<Vec<(i64, usize)>> = vec![Vec::new(); ids.len()];
    for (ri, r) in rows.iter().enumerate() {
        let step = stamps.partition_point(|&s| s < r.t) as i64;
        per_track[r.track].push((step, ri));
    }
    let mut tracks = Vec::with_capacity(ids.len());
    for (ti, mut entries) in per_track.into_iter().enumerate() {
        entries.sort_unstable();
        for w in entries.windows(2) {
            if w[0].0 == w[1].0 {
                let (a, b) = (&rows[w[0].1], &rows[w[1].1]);
                let (first, second) = if a.line < b.line { (a, b) } else { (b, a) };
                return Err(err(
                    second.line,
                    "TIMESTAMP",
                    format!(
                        "duplicated row: track {} at time stamp {} already on line {}",
                        ids[ti], second.t, first.line
                    ),
                ));
            }
        }
        let frames = entries.iter().map(|e| e.0).collect();
        let x = entries.iter().map(|e| rows[e.1].x).collect();
        let y = entries.iter().map(|e| rows[e.1].y).collect();
        tracks.push(Track::from_positions(
            ids[ti].clone(),
            types[ti].0.class(),
            frames,
            x,
            y,
        ));
    }

    let agents: Vec<usize> = (0..ids.len())
        .filter(|&i| types[i].0 == ObjectType::Agent)
        .collect();
    let agent = match agents.as_slice() {
        [a] => *a,
        [] => {
            return Err(err(
                last_line,
                "OBJECT_TYPE",
                "no AGENT track (the focal agent of the protocol)".into(),
            ));
        }
        [a, b, ..] => {
            return Err(err(
                types[*b].1,
                "OBJECT_TYPE",
                format!(
                    "a second AGENT track {} (the first, {}, is on line {})",
                    ids[*b], ids[*a], types[*a].1
                ),
            ));
        }
    };
    let current = OBSERVED_STEPS as i64 - 1;
    if tracks[agent].index_of(current).is_none() {
        return Err(err(
            types[agent].1,
            "TIMESTAMP",
            format!(
                "the AGENT {} is not observed at the last observed step ({} of {steps})",
                ids[agent],
                current + 1
            ),
        ));
    }
    Ok(Sequence {
        id,
        city: city.unwrap_or_default(),
        tracks,
        types: types.into_iter().map(|t| t.0).collect(),
        agent,
        steps,
        mean_step_s,
        rows: rows.len(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn csv_of(rows: &[(f64, &str, &str, f64, f64)]) -> Vec<u8> {
        let mut s = String::from("TIMESTAMP,TRACK_ID,OBJECT_TYPE,X,Y,CITY_NAME\n");
        for (t, id, ty, x, y) in rows {
            s += &format!("{t},{id},{ty},{x},{y},PIT\n");
        }
        s.into_bytes()
    }

    fn full(id: &str, ty: &str, steps: usize, v: f64) -> Vec<(f64, String, String, f64, f64)> {
        (0..steps)
            .map(|k| {
                (
                    100.0 + 0.1 * k as f64,
                    id.to_string(),
                    ty.to_string(),
                    v * 0.1 * k as f64,
                    1.0,
                )
            })
            .collect()
    }

    fn bytes(rows: &[(f64, String, String, f64, f64)]) -> Vec<u8> {
        let r: Vec<(f64, &str, &str, f64, f64)> = rows
            .iter()
            .map(|(t, i, ty, x, y)| (*t, i.as_str(), ty.as_str(), *x, *y))
            .collect();
        csv_of(&r)
    }

    #[test]
    fn steps_are_distinct_time_stamps_in_order() -> Result<()> {
        let mut rows = full("a", "AGENT", 50, 10.0);
        rows.extend(full("b", "OTHERS", 50, 5.0).into_iter().skip(10));
        // Rows out of time order are put in order.
        rows.reverse();
        let s = parse_sequence(&bytes(&rows), Path::new("7.csv"))?;
        assert_eq!(s.id, "7");
        assert_eq!(s.steps, 50);
        assert!(s.has_future());
        let b = &s.tracks[1 - s.agent];
        assert_eq!(b.frames.first(), Some(&10));
        assert_eq!(b.frames.last(), Some(&49));
        assert!((s.tracks[s.agent].x[3] - 3.0).abs() < 1e-12);
        assert!((s.mean_step_s - 0.1).abs() < 1e-9);
        Ok(())
    }
}
