//! The Argoverse 2 vector map, `log_map_archive_<id>.json`: lane segments become
//! [`MapLane`]s with a centreline derived from their boundaries, as the devkit derives it.
//!
//! # Centrelines
//! As `ArgoverseStaticMap.get_lane_segment_centerline` with `compute_midpoint_line`
//! (`av2-api`, `src/av2/map/map_api.py`, `src/av2/geometry/interpolate.py`): both boundaries
//! are resampled to [`CENTERLINE_POINTS`] points evenly spaced by arc length (`interp_arc`, on
//! the 3-D points, so that the spacing is the devkit's), and the centreline is the mean of the
//! paired points, of which x and y are kept. A boundary of one point (a cul-de-sac) is
//! the pivot of the other boundary: the centreline is the midpoint of that point and each
//! point of the other boundary, unresampled (`compute_mid_pivot_arc`). Two differences from the
//! devkit, both only where it divides by zero: a zero-length segment is skipped, and a boundary
//! of zero length resamples to copies of its first point (the devkit returns NaN there).
//! A file's own `centerline` key is not read, as the devkit does not read it.
//!
//! # Shapes
//! `MapLane::centreline` is `[P, 2]` with `P` = [`CENTERLINE_POINTS`] (or the other boundary's
//! length for a cul-de-sac); `left` / `right` are the boundaries as given, `[M, 2]` / `[N, 2]`
//! (z dropped), in the devkit's driving direction.
//!
//! # What is kept
//! `id` (as text), the centreline, both boundaries, `successors` (as text, including the ids of
//! lanes outside this scenario's map, which are counted in [`Av2Map::successors_outside`]),
//! flags = the lower-case `lane_type` (`vehicle`, `bike`, `bus`) plus `intersection` when
//! `is_intersection`. **Dropped**: `predecessors`, `left_neighbor_id` / `right_neighbor_id`,
//! the lane mark types and the boundaries' z ([`MapLane`] has no place for them), and the
//! drivable areas and pedestrian crossings (only counted). Lanes are sorted by id.
//!
//! # Errors
//! [`DataError::Parse`] with the file, the line of the JSON text where reading stopped (`row`)
//! and the path of the field inside the document (`column`, e.g.
//! `lane_segments.205119120.left_lane_boundary[2].x`): malformed JSON, a missing
//! `lane_segments`, a missing or mistyped field of a segment, an empty boundary, a coordinate
//! beyond ±[`MAX_COORDINATE`] metres.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use serde::de::{Error as _, IgnoredAny};
use serde::{Deserialize, Deserializer};

use crate::av2::format::CENTERLINE_POINTS;
use crate::error::{DataError, Result};
use crate::scene::MapLane;

/// Largest accepted |coordinate|, metres (the AV2 city frames span a few kilometres).
pub const MAX_COORDINATE: f64 = 1e7;

/// The lanes of one map file and what else it holds.
#[derive(Debug, Clone, PartialEq)]
pub struct Av2Map {
    /// Every lane segment, sorted by id.
    pub lanes: Vec<MapLane>,
    /// Successor ids that name no lane segment of this map (kept in `successors`).
    pub successors_outside: usize,
    /// Entries of `drivable_areas` (not read further).
    pub drivable_areas: usize,
    /// Entries of `pedestrian_crossings` (not read further).
    pub pedestrian_crossings: usize,
}

/// A lane id: an integer in the files, text accepted.
#[derive(Deserialize)]
#[serde(untagged)]
enum Id {
    Int(i64),
    Text(String),
}

impl Id {
    fn text(self) -> String {
        match self {
            Id::Int(i) => i.to_string(),
            Id::Text(s) => s,
        }
    }
}

#[derive(Deserialize)]
struct Point {
    x: f64,
    y: f64,
    #[serde(default)]
    z: f64,
}

/// A boundary: at least one point, every coordinate within ±[`MAX_COORDINATE`].
fn polyline<'de, D: Deserializer<'de>>(d: D) -> std::result::Result<Vec<[f64; 3]>, D::Error> {
    let points = Vec::<Point>::deserialize(d)?;
    if points.is_empty() {
        return Err(D::Error::custom("a lane boundary needs at least one point"));
    }
    points
        .into_iter()
        .map(|p| {
            let q = [p.x, p.y, p.z];
            if q.iter().all(|v| v.abs() <= MAX_COORDINATE) {
                Ok(q)
            } else {
                Err(D::Error::custom(format!(
                    "coordinate ({}, {}, {}) beyond ±{MAX_COORDINATE} m",
                    p.x, p.y, p.z
                )))
            }
        })
        .collect()
}

#[derive(Deserialize)]
struct Segment {
    id: Id,
    lane_type: String,
    is_intersection: bool,
    #[serde(deserialize_with = "polyline")]
    left_lane_boundary: Vec<[f64; 3]>,
    #[serde(deserialize_with = "polyline")]
    right_lane_boundary: Vec<[f64; 3]>,
    successors: Vec<Id>,
}

#[derive(Deserialize)]
struct Archive {
    lane_segments: BTreeMap<String, Segment>,
    #[serde(default)]
    drivable_areas: BTreeMap<String, IgnoredAny>,
    #[serde(default)]
    pedestrian_crossings: BTreeMap<String, IgnoredAny>,
}

/// Parses the bytes of a `log_map_archive_<id>.json`; `path` names it in errors.
///
/// # Errors
/// See the [module docs](self).
pub fn parse_map(path: &Path, bytes: &[u8]) -> Result<Av2Map> {
    let mut de = serde_json::Deserializer::from_slice(bytes);
    let archive: Archive = serde_path_to_error::deserialize(&mut de).map_err(|e| {
        let field = e.path().to_string();
        json_error(path, field, &e.into_inner())
    })?;
    de.end()
        .map_err(|e| json_error(path, "(document)".into(), &e))?;
    let mut lanes: Vec<MapLane> = archive
        .lane_segments
        .into_values()
        .map(|s| MapLane {
            id: s.id.text(),
            centreline: midpoint_line(
                &s.left_lane_boundary,
                &s.right_lane_boundary,
                CENTERLINE_POINTS,
            ),
            left: Some(s.left_lane_boundary.iter().map(|p| [p[0], p[1]]).collect()),
            right: Some(s.right_lane_boundary.iter().map(|p| [p[0], p[1]]).collect()),
            flags: std::iter::once(s.lane_type.to_ascii_lowercase())
                .chain(s.is_intersection.then(|| "intersection".to_string()))
                .collect(),
            successors: s.successors.into_iter().map(Id::text).collect(),
        })
        .collect();
    lanes.sort_by(|a, b| {
        let num = |s: &str| s.parse::<i64>().ok();
        num(&a.id).cmp(&num(&b.id)).then_with(|| a.id.cmp(&b.id))
    });
    let ids: BTreeSet<&str> = lanes.iter().map(|l| l.id.as_str()).collect();
    let successors_outside = lanes
        .iter()
        .flat_map(|l| &l.successors)
        .filter(|s| !ids.contains(s.as_str()))
        .count();
    Ok(Av2Map {
        lanes,
        successors_outside,
        drivable_areas: archive.drivable_areas.len(),
        pedestrian_crossings: archive.pedestrian_crossings.len(),
    })
}

/// A JSON error: the line where reading stopped, the field path, the message with its
/// character position.
fn json_error(path: &Path, field: String, inner: &serde_json::Error) -> DataError {
    let suffix = format!(" at line {} column {}", inner.line(), inner.column());
    let text = inner.to_string();
    DataError::Parse {
        path: path.to_path_buf(),
        row: inner.line(),
        column: if field == "." || field.is_empty() {
            "(document)".into()
        } else {
            field
        },
        message: format!(
            "{} (character {})",
            text.strip_suffix(&suffix).unwrap_or(&text),
            inner.column()
        ),
    }
}

/// Reads and parses a `log_map_archive_<id>.json`.
///
/// # Errors
/// [`DataError::Io`] when the file cannot be read, otherwise as [`parse_map`].
pub fn read_map(path: &Path) -> Result<Av2Map> {
    let bytes = std::fs::read(path).map_err(|source| DataError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_map(path, &bytes)
}

/// The devkit's centreline of a lane segment (see the [module docs](self)), x and y.
///
/// Both boundaries must have at least one point; an empty one gives an empty centreline.
pub fn midpoint_line(left: &[[f64; 3]], right: &[[f64; 3]], n: usize) -> Vec<[f64; 2]> {
    let mid = |a: &[f64; 3], b: &[f64; 3]| [a[0] / 2.0 + b[0] / 2.0, a[1] / 2.0 + b[1] / 2.0];
    match (left, right) {
        ([], _) | (_, []) => Vec::new(),
        ([pivot], arc) | (arc, [pivot]) => arc.iter().map(|p| mid(pivot, p)).collect(),
        _ => {
            let (l, r) = (interp_arc(left, n), interp_arc(right, n));
            l.iter().zip(&r).map(|(a, b)| mid(a, b)).collect()
        }
    }
}

/// `n` points evenly spaced by arc length along a 3-D polyline, its first and last points
/// included (the devkit's `interp_arc`); zero-length segments are skipped. An empty polyline
/// gives no points.
pub fn interp_arc(points: &[[f64; 3]], n: usize) -> Vec<[f64; 3]> {
    let Some(&first) = points.first() else {
        return Vec::new();
    };
    let dist = |a: &[f64; 3], b: &[f64; 3]| {
        let d = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
        (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
    };
    let mut cum = Vec::with_capacity(points.len());
    cum.push(0.0);
    for w in points.windows(2) {
        let last = cum.last().copied().unwrap_or(0.0);
        cum.push(last + dist(&w[0], &w[1]));
    }
    let total = cum.last().copied().unwrap_or(0.0);
    if !(total.is_finite() && total > 0.0) {
        return vec![first; n];
    }
    let mut seg = 0;
    (0..n)
        .map(|i| {
            let s = if n == 1 {
                0.0
            } else {
                total * i as f64 / (n - 1) as f64
            };
            // The segment [cum[seg], cum[seg + 1]] of positive length holding s.
            while seg + 2 < cum.len() && (cum[seg + 1] < s || cum[seg + 1] <= cum[seg]) {
                seg += 1;
            }
            let (a, b) = (points[seg], points[seg + 1]);
            let len = cum[seg + 1] - cum[seg];
            let u = if len > 0.0 {
                ((s - cum[seg]) / len).clamp(0.0, 1.0)
            } else {
                0.0
            };
            [
                a[0] + u * (b[0] - a[0]),
                a[1] + u * (b[1] - a[1]),
                a[2] + u * (b[2] - a[2]),
            ]
        })
        .collect()
}
