//! The NGSIM-layout `.mat` files of CS-LSTM (nachiket92/conv-social-pooling,
//! `preprocess_data.m` writes them, `utils.py` `ngsimDataset` reads them) and of the models
//! that kept its loader (STDAN, BAT and BAT's MoCAD files): two variables, `traj` and
//! `tracks`, in a MATLAB level-5 file ([`super::mat5`]; v7.3 / HDF5 files are rejected with an
//! error that says so).
//!
//! # `traj`: one row per sample
//! A numeric matrix (`single` in CS-LSTM's files), one row per target vehicle and frame; the
//! layout is told apart by its column count:
//!
//! | columns | layout | fields |
//! |---|---|---|
//! | 47 | [`TrajLayout::CsLstm`] | dataset id, vehicle id, frame, local X, local Y, lane, lateral manoeuvre, longitudinal manoeuvre, 39 grid ids |
//! | 50 | [`TrajLayout::Extended`] (STDAN / BAT / MoCAD) | dataset id, vehicle id, frame, X, Y, velocity, acceleration, lane, class, lateral manoeuvre, longitudinal manoeuvre, 39 grid ids |
//!
//! Dataset ids are 1-based (CS-LSTM: 1-3 the US-101 periods, 4-6 the I-80 ones), vehicle ids
//! are NGSIM's `Vehicle_ID`, frames its `Frame_ID` (10 Hz), positions in feet (X lateral,
//! Y longitudinal), velocity ft/s and acceleration ft/s², manoeuvres 1-based classes
//! (lateral: 1 keep, 2 left, 3 right; longitudinal: 1 normal, 2 braking). The 39 grid ids are
//! the vehicles in the cells of a 13 × 3 grid of 15-ft cells around the target (cells 1-13
//! the left lane, 14-26 its own, 27-39 the right lane, rear to front), 0 for an empty cell.
//! CS-LSTM's preprocessing keeps only rows with 3 s of track before them and at least 0.2 s
//! after.
//!
//! # `tracks`: every vehicle's track
//! A cell array `tracks{dataset id, vehicle id}` (so `[n_datasets, max vehicle id]`), each
//! cell a numeric array with one column per frame and at least the rows `[frame; X; Y]`
//! (CS-LSTM: 3 rows; BAT: 7, `[frame; X; Y; velocity; acceleration; lane; class]`), empty
//! (`[]`) for vehicle ids that do not occur. Frames must increase strictly along a track.
//! Rows after the third are not read. `tracks` is optional: a file without it is reported
//! ([`NgsimMatStats::files_without_tracks`]) and its tracks are rebuilt from the `traj` rows
//! themselves, which in CS-LSTM's files lack each track's first 3 s (those history steps are
//! then masked).
//!
//! # Samples
//! One sample per `traj` row, in row order, as CS-LSTM's dataset does: the target is
//! `tracks{dataset, vehicle}`, the current frame the row's frame, the window every 2nd frame
//! around it (see [`super`] for the frame, the units and the surrounding agents). A row whose
//! `(dataset, vehicle)` has no track, or whose frame is not in its track, cannot be a sample
//! (CS-LSTM's loader fails on it): it is skipped and counted. All NGSIM agents are vehicles:
//! the class column (NGSIM `v_Class`: 1 motorcycle, 2 car, 3 truck) is read but every track is
//! [`AgentClass::Vehicle`]. The velocity and acceleration columns are speeds along the lane,
//! not vectors: kinematics come from the positions (finite differences).
//!
//! # Splits
//! The split is the file: `--path` names one `.mat` file, or a folder whose `.mat` files are
//! taken for a split when their name contains `train`, `val` or `test` (CS-LSTM's
//! `TrainSet.mat`, `ValSet.mat`, `TestSet.mat`; case-insensitive).
//!
//! # Errors
//! A malformed file is a [`DataError::Binary`] (file, byte offset, element); a bad value is a
//! [`DataError::Parse`] whose row is the 1-based `traj` row (or, for `tracks`, the 1-based
//! frame column of the cell) and whose column names the field (`traj column 3 (frame)`,
//! `tracks{2,17} row 1 (frame)`).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::mat5::{self, MatArray, MatVariable, NumericArray, class_name};
use super::{FRAME_RATE, files_of, frame_step, read_bytes, stem, to_world};
use crate::error::{DataError, Result};
use crate::sample::SceneIndex;
use crate::scene::{Scene, SceneMeta};
use crate::spec::SampleSpec;
use crate::split::Split;
use crate::track::{AgentClass, Track};
use crate::windows::{Windows, dataset_of_windows};

/// Cells of CS-LSTM's neighbour grid (13 along the road × 3 lanes).
pub const GRID_CELLS: usize = 39;

/// The fields before the grid in CS-LSTM's 47-column `traj`.
pub const CS_LSTM_FIELDS: [&str; 8] = [
    "dataset id",
    "vehicle id",
    "frame",
    "local x",
    "local y",
    "lane",
    "lateral manoeuvre",
    "longitudinal manoeuvre",
];

/// The fields before the grid in the 50-column `traj` of STDAN / BAT / MoCAD.
pub const EXTENDED_FIELDS: [&str; 11] = [
    "dataset id",
    "vehicle id",
    "frame",
    "local x",
    "local y",
    "velocity",
    "acceleration",
    "lane",
    "class",
    "lateral manoeuvre",
    "longitudinal manoeuvre",
];

/// The column layout of a `traj` matrix, told apart by its column count.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TrajLayout {
    /// CS-LSTM's 47 columns ([`CS_LSTM_FIELDS`] + grid).
    CsLstm,
    /// The 50 columns of STDAN / BAT / MoCAD ([`EXTENDED_FIELDS`] + grid).
    Extended,
}

impl TrajLayout {
    /// The layout of a matrix with `columns` columns.
    pub fn from_columns(columns: usize) -> Option<Self> {
        match columns {
            c if c == CS_LSTM_FIELDS.len() + GRID_CELLS => Some(TrajLayout::CsLstm),
            c if c == EXTENDED_FIELDS.len() + GRID_CELLS => Some(TrajLayout::Extended),
            _ => None,
        }
    }

    /// The fields before the grid.
    pub fn fields(self) -> &'static [&'static str] {
        match self {
            TrajLayout::CsLstm => &CS_LSTM_FIELDS,
            TrajLayout::Extended => &EXTENDED_FIELDS,
        }
    }

    /// Number of columns.
    pub fn columns(self) -> usize {
        self.fields().len() + GRID_CELLS
    }

    /// The name of 0-based column `c` for errors: `traj column 3 (frame)`.
    pub fn column_name(self, c: usize) -> String {
        match self.fields().get(c) {
            Some(f) => format!("traj column {} ({f})", c + 1),
            None => format!(
                "traj column {} (grid cell {})",
                c + 1,
                c + 1 - self.fields().len()
            ),
        }
    }

    /// The layout's name in reports.
    pub fn name(self) -> &'static str {
        match self {
            TrajLayout::CsLstm => "cs_lstm_47",
            TrajLayout::Extended => "extended_50",
        }
    }

    fn index(self, field: &str) -> Option<usize> {
        self.fields().iter().position(|f| *f == field)
    }
}

/// One row of `traj`, in the file's units (feet, ft/s, ft/s²).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrajRow {
    /// 1-based dataset id.
    pub dataset: u32,
    /// Vehicle id.
    pub vehicle: u32,
    /// Frame (10 Hz).
    pub frame: i64,
    /// Lateral position, feet.
    pub x_ft: f64,
    /// Longitudinal position, feet.
    pub y_ft: f64,
    /// Speed, ft/s (50-column layout).
    pub velocity: Option<f64>,
    /// Acceleration, ft/s² (50-column layout).
    pub acceleration: Option<f64>,
    /// Lane id.
    pub lane: i64,
    /// Vehicle class (50-column layout).
    pub class: Option<i64>,
    /// Lateral manoeuvre class (1-based).
    pub lateral: i64,
    /// Longitudinal manoeuvre class (1-based).
    pub longitudinal: i64,
    /// The occupied grid cells: `(1-based cell, vehicle id)`, by cell.
    pub grid: Vec<(u8, u32)>,
}

/// A parsed NGSIM-layout `.mat` file.
#[derive(Debug, Clone)]
pub struct NgsimMatFile {
    /// The file.
    pub path: PathBuf,
    /// The `traj` layout (`None` for an empty `traj`).
    pub layout: Option<TrajLayout>,
    /// The `traj` rows, in file order.
    pub rows: Vec<TrajRow>,
    /// One scene per dataset id, by increasing id, its tracks by vehicle id.
    pub scenes: Vec<Scene>,
    /// The dataset id of each scene.
    pub dataset_ids: Vec<u32>,
    /// Whether the file has a `tracks` cell array (otherwise the tracks come from `traj`).
    pub has_tracks: bool,
}

fn variable_error(
    path: &Path,
    var: Option<&MatVariable>,
    name: &str,
    message: String,
) -> DataError {
    DataError::Binary {
        path: path.to_path_buf(),
        offset: var.map_or(0, |v| v.offset),
        element: format!("variable {name:?}"),
        message,
    }
}

/// A finite number → an integer, or a message.
fn integer(v: f64) -> std::result::Result<i64, String> {
    if v.is_finite() && v.fract() == 0.0 && v.abs() < 9e15 {
        Ok(v as i64)
    } else {
        Err(format!("{v} is not an integer"))
    }
}

fn positive_id(v: f64) -> std::result::Result<u32, String> {
    let i = integer(v)?;
    u32::try_from(i)
        .ok()
        .filter(|&i| i >= 1)
        .ok_or_else(|| format!("{i} is not a positive id"))
}

/// Parses the bytes of an NGSIM-layout `.mat` file; `path` names it in errors and samples.
///
/// # Errors
/// See the [module docs](self).
pub fn parse_mat(path: &Path, bytes: &[u8], split: Split) -> Result<NgsimMatFile> {
    let vars = mat5::parse(path, bytes)?;
    let traj_var = mat5::find(&vars, "traj");
    let Some(traj_var) = traj_var else {
        let names: Vec<&str> = vars.iter().map(|v| v.name.as_str()).collect();
        return Err(variable_error(
            path,
            None,
            "traj",
            format!("missing: an NGSIM-layout file needs a traj matrix (variables: {names:?})"),
        ));
    };
    let (layout, rows) = parse_traj(path, traj_var)?;
    let tracks_var = mat5::find(&vars, "tracks");
    let tracks: BTreeMap<u32, Vec<Track>> = match tracks_var {
        Some(v) => parse_tracks(path, v)?,
        None => tracks_from_rows(path, &rows)?,
    };
    let file = path.display().to_string();
    let stem = stem(path);
    let mut scenes = Vec::with_capacity(tracks.len());
    let mut dataset_ids = Vec::with_capacity(tracks.len());
    for (ds, tracks) in tracks {
        dataset_ids.push(ds);
        scenes.push(Scene {
            meta: SceneMeta {
                dataset: "ngsim-mat".into(),
                split,
                scene_id: format!("ngsim-mat/{stem}/{ds}"),
                file: file.clone(),
                frame_rate: FRAME_RATE,
            },
            tracks,
            lanes: Vec::new(),
        });
    }
    Ok(NgsimMatFile {
        path: path.to_path_buf(),
        layout,
        rows,
        scenes,
        dataset_ids,
        has_tracks: tracks_var.is_some(),
    })
}

fn numeric_2d<'a>(path: &Path, var: &'a MatVariable, name: &str) -> Result<&'a NumericArray> {
    match &var.value {
        MatArray::Numeric(a) if a.dims.len() == 2 && !a.complex => Ok(a),
        MatArray::Numeric(a) if a.complex => Err(variable_error(
            path,
            Some(var),
            name,
            "is complex; expected a real matrix".into(),
        )),
        other => Err(variable_error(
            path,
            Some(var),
            name,
            format!(
                "is a {} array of dimensions {:?}; expected a real 2-D matrix",
                class_name(other.class()),
                other.dims()
            ),
        )),
    }
}

fn parse_traj(path: &Path, var: &MatVariable) -> Result<(Option<TrajLayout>, Vec<TrajRow>)> {
    let a = numeric_2d(path, var, "traj")?;
    let (n, cols) = (a.rows(), a.cols());
    if n == 0 {
        return Ok((TrajLayout::from_columns(cols), Vec::new()));
    }
    let Some(layout) = TrajLayout::from_columns(cols) else {
        return Err(variable_error(
            path,
            Some(var),
            "traj",
            format!(
                "{cols} columns; expected 47 (CS-LSTM: {} + 39 grid ids) or 50 (STDAN / BAT: {} + 39 grid ids)",
                CS_LSTM_FIELDS.join(", "),
                EXTENDED_FIELDS.join(", ")
            ),
        ));
    };
    let err = |row: usize, c: usize, message: String| DataError::Parse {
        path: path.to_path_buf(),
        row: row + 1,
        column: layout.column_name(c),
        message,
    };
    let col = |field: &str| layout.index(field).unwrap_or(0);
    let (lane_c, lat_c, lon_c) = (
        col("lane"),
        col("lateral manoeuvre"),
        col("longitudinal manoeuvre"),
    );
    let grid0 = layout.fields().len();
    let mut rows = Vec::with_capacity(n);
    for r in 0..n {
        let value = |c: usize| -> Result<f64> {
            let v = a
                .get(r, c)
                .ok_or_else(|| err(r, c, "missing value".into()))?;
            if v.is_finite() {
                Ok(v)
            } else {
                Err(err(r, c, format!("{v} is not finite")))
            }
        };
        let int = |c: usize| value(c).and_then(|v| integer(v).map_err(|m| err(r, c, m)));
        let coordinate = |c: usize| {
            value(c).and_then(|v| crate::track::check_coordinate(v).map_err(|m| err(r, c, m)))
        };
        let id = |c: usize| value(c).and_then(|v| positive_id(v).map_err(|m| err(r, c, m)));
        let mut grid = Vec::new();
        for k in 0..GRID_CELLS {
            let g = int(grid0 + k)?;
            if g != 0 {
                let g = u32::try_from(g)
                    .map_err(|_| err(r, grid0 + k, format!("{g} is not a vehicle id")))?;
                grid.push((k as u8 + 1, g));
            }
        }
        let extended = layout == TrajLayout::Extended;
        rows.push(TrajRow {
            dataset: id(0)?,
            vehicle: id(1)?,
            frame: int(2)?,
            x_ft: coordinate(3)?,
            y_ft: coordinate(4)?,
            velocity: if extended { Some(value(5)?) } else { None },
            acceleration: if extended { Some(value(6)?) } else { None },
            lane: int(lane_c)?,
            class: if extended { Some(int(8)?) } else { None },
            lateral: int(lat_c)?,
            longitudinal: int(lon_c)?,
            grid,
        });
    }
    Ok((Some(layout), rows))
}

fn track_from(vehicle: u32, frames: Vec<i64>, xy: Vec<[f64; 2]>) -> Track {
    let (x, y): (Vec<f64>, Vec<f64>) = xy.into_iter().map(|p| (p[0], p[1])).unzip();
    Track::from_positions(vehicle.to_string(), AgentClass::Vehicle, frames, x, y)
}

fn parse_tracks(path: &Path, var: &MatVariable) -> Result<BTreeMap<u32, Vec<Track>>> {
    let cells = match &var.value {
        MatArray::Cell(c) if c.dims.len() == 2 => c,
        // An empty `tracks` (no vehicle at all) may be saved as an empty matrix.
        other if other.is_empty() => return Ok(BTreeMap::new()),
        other => {
            return Err(variable_error(
                path,
                Some(var),
                "tracks",
                format!(
                    "is a {} array of dimensions {:?}; expected a 2-D cell array {{dataset, vehicle}}",
                    class_name(other.class()),
                    other.dims()
                ),
            ));
        }
    };
    let mut out: BTreeMap<u32, Vec<Track>> = BTreeMap::new();
    for v in 0..cells.cols() {
        for k in 0..cells.rows() {
            let Some(cell) = cells.get(k, v) else {
                continue;
            };
            if cell.is_empty() {
                continue;
            }
            let (ds, veh) = ((k + 1) as u32, (v + 1) as u32);
            let name = |field: &str| format!("tracks{{{ds},{veh}}} {field}");
            let bad = |row: usize, field: &str, message: String| DataError::Parse {
                path: path.to_path_buf(),
                row,
                column: name(field),
                message,
            };
            let MatArray::Numeric(a) = cell else {
                return Err(bad(
                    0,
                    "cell",
                    format!(
                        "a {} array; expected a numeric [frame; X; Y; ...] array",
                        class_name(cell.class())
                    ),
                ));
            };
            if a.dims.len() != 2 || a.rows() < 3 || a.complex {
                return Err(bad(
                    0,
                    "cell",
                    format!(
                        "dimensions {:?}; expected a real array with rows [frame; X; Y; ...]",
                        a.dims
                    ),
                ));
            }
            let t = a.cols();
            let mut frames = Vec::with_capacity(t);
            let mut xy = Vec::with_capacity(t);
            for j in 0..t {
                let get = |r: usize, field: &str| -> Result<f64> {
                    let v = a.get(r, j).unwrap_or(f64::NAN);
                    if v.is_finite() {
                        Ok(v)
                    } else {
                        Err(bad(j + 1, field, format!("{v} is not finite")))
                    }
                };
                let f = integer(get(0, "row 1 (frame)")?)
                    .map_err(|m| bad(j + 1, "row 1 (frame)", m))?;
                if let Some(&last) = frames.last() {
                    if f <= last {
                        return Err(bad(
                            j + 1,
                            "row 1 (frame)",
                            format!("frame {f} after {last}: frames must increase"),
                        ));
                    }
                }
                frames.push(f);
                let coordinate = |r: usize, field: &str| -> Result<f64> {
                    crate::track::check_coordinate(get(r, field)?).map_err(|m| bad(j + 1, field, m))
                };
                xy.push(to_world(
                    coordinate(1, "row 2 (X)")?,
                    coordinate(2, "row 3 (Y)")?,
                ));
            }
            out.entry(ds).or_default().push(track_from(veh, frames, xy));
        }
    }
    // Vehicles were visited in increasing id for every dataset: the tracks are in id order.
    Ok(out)
}

/// Tracks rebuilt from the `traj` rows (a file without `tracks`).
fn tracks_from_rows(path: &Path, rows: &[TrajRow]) -> Result<BTreeMap<u32, Vec<Track>>> {
    let mut by: BTreeMap<(u32, u32), Vec<(i64, usize)>> = BTreeMap::new();
    for (i, r) in rows.iter().enumerate() {
        by.entry((r.dataset, r.vehicle))
            .or_default()
            .push((r.frame, i));
    }
    let mut out: BTreeMap<u32, Vec<Track>> = BTreeMap::new();
    for ((ds, veh), mut list) in by {
        list.sort_unstable();
        let mut frames = Vec::with_capacity(list.len());
        let mut xy: Vec<[f64; 2]> = Vec::with_capacity(list.len());
        let mut last: Option<(i64, usize)> = None;
        for (f, i) in list {
            let r = &rows[i];
            let p = to_world(r.x_ft, r.y_ft);
            if let Some((lf, li)) = last {
                if lf == f {
                    if xy.last() == Some(&p) {
                        continue;
                    }
                    return Err(DataError::Parse {
                        path: path.to_path_buf(),
                        row: i + 1,
                        column: "traj column 3 (frame)".into(),
                        message: format!(
                            "dataset {ds}, vehicle {veh} at frame {f} also in row {} at another position (and the file has no tracks to decide)",
                            li + 1
                        ),
                    });
                }
            }
            last = Some((f, i));
            frames.push(f);
            xy.push(p);
        }
        out.entry(ds).or_default().push(track_from(veh, frames, xy));
    }
    Ok(out)
}

/// Reads one NGSIM-layout `.mat` file.
///
/// # Errors
/// [`DataError::Io`], or see [`parse_mat`].
pub fn read_mat(path: &Path, split: Split) -> Result<NgsimMatFile> {
    parse_mat(path, &read_bytes(path)?, split)
}

/// The `.mat` files of a split: `path` itself when it is a file, else the `.mat` files of the
/// folder whose name contains `train`, `val` or `test` (case-insensitive), sorted.
///
/// # Errors
/// [`DataError::Io`] for an unreadable path; [`DataError::InvalidConfig`] when a folder has no
/// file for the split.
pub fn mat_files(path: &Path, split: Split) -> Result<Vec<PathBuf>> {
    let is_mat = |p: &Path| p.extension().is_some_and(|e| e.eq_ignore_ascii_case("mat"));
    let key = split.name();
    let files = files_of(path, |p| {
        is_mat(p) && stem(p).to_ascii_lowercase().contains(key)
    })?;
    if files.is_empty() {
        let all = files_of(path, is_mat)?;
        return Err(DataError::InvalidConfig {
            what: "ngsim-mat",
            field: "path",
            reason: format!(
                "no .mat file whose name contains {key:?} in {} (found {:?})",
                path.display(),
                all.iter().map(|p| stem(p)).collect::<Vec<_>>()
            ),
        });
    }
    Ok(files)
}

/// Counts of an NGSIM-layout `.mat` selection.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct NgsimMatStats {
    /// Files read.
    pub files: usize,
    /// Files per `traj` layout (`cs_lstm_47`, `extended_50`).
    pub layouts: BTreeMap<String, usize>,
    /// Files without a `tracks` cell array (tracks rebuilt from `traj`).
    pub files_without_tracks: usize,
    /// Distinct tracks (dataset id, vehicle id) over the files.
    pub agents: usize,
    /// `traj` rows.
    pub traj_rows: usize,
    /// Samples (`traj` rows that have their target's track at their frame).
    pub samples: usize,
    /// Rows skipped: no track for their `(dataset, vehicle)`.
    pub rows_without_track: usize,
    /// Rows skipped: their frame is not in their vehicle's track.
    pub rows_frame_not_in_track: usize,
}

/// NGSIM-layout `.mat` files as a dataset of samples, one per `traj` row.
#[derive(Debug, Clone)]
pub struct NgsimMat {
    windows: Windows,
    stats: NgsimMatStats,
}

impl NgsimMat {
    /// Loads the files of `split` under `path` (see [`mat_files`]).
    ///
    /// # Errors
    /// See [`mat_files`], [`parse_mat`]; [`DataError::InvalidConfig`] for a spec whose rate
    /// does not divide 10 Hz.
    pub fn load(path: &Path, split: Split, spec: &SampleSpec) -> Result<Self> {
        Self::from_files(&mat_files(path, split)?, split, spec)
    }

    /// Loads exactly these files.
    ///
    /// # Errors
    /// As [`NgsimMat::load`].
    pub fn from_files(files: &[PathBuf], split: Split, spec: &SampleSpec) -> Result<Self> {
        let mut parsed = Vec::with_capacity(files.len());
        for f in files {
            parsed.push(read_mat(f, split)?);
        }
        Self::from_parsed(parsed, spec)
    }

    /// Builds the dataset from parsed files.
    ///
    /// # Errors
    /// [`DataError::InvalidConfig`] for a spec whose rate does not divide 10 Hz.
    pub fn from_parsed(files: Vec<NgsimMatFile>, spec: &SampleSpec) -> Result<Self> {
        let step = frame_step(spec, "ngsim-mat")?;
        let mut stats = NgsimMatStats::default();
        let mut windows = Windows::new(step, spec);
        for file in files {
            stats.files += 1;
            if let Some(layout) = file.layout {
                *stats.layouts.entry(layout.name().into()).or_default() += 1;
            }
            if !file.has_tracks {
                stats.files_without_tracks += 1;
            }
            let first = windows.scenes.len();
            let mut index: BTreeMap<(u32, u32), (usize, usize)> = BTreeMap::new();
            for (k, (scene, &ds)) in file.scenes.iter().zip(&file.dataset_ids).enumerate() {
                for (ti, t) in scene.tracks.iter().enumerate() {
                    if let Ok(veh) = t.id.parse::<u32>() {
                        index.insert((ds, veh), (first + k, ti));
                    }
                }
                stats.agents += scene.tracks.len();
            }
            windows
                .scenes
                .extend(file.scenes.into_iter().map(SceneIndex::new));
            stats.traj_rows += file.rows.len();
            for row in &file.rows {
                let Some(&(si, ti)) = index.get(&(row.dataset, row.vehicle)) else {
                    stats.rows_without_track += 1;
                    continue;
                };
                let has_frame = windows
                    .scenes
                    .get(si)
                    .and_then(|s: &SceneIndex| s.scene.tracks.get(ti))
                    .is_some_and(|t| t.index_of(row.frame).is_some());
                if has_frame {
                    windows.entries.push((si, ti, row.frame));
                } else {
                    stats.rows_frame_not_in_track += 1;
                }
            }
        }
        stats.samples = windows.entries.len();
        Ok(NgsimMat { windows, stats })
    }

    /// The selection's counts.
    pub fn stats(&self) -> &NgsimMatStats {
        &self.stats
    }

    /// The scenes (one per file and dataset id).
    pub fn scenes(&self) -> impl Iterator<Item = &Scene> {
        self.windows.scenes()
    }
}

dataset_of_windows!(NgsimMat);
