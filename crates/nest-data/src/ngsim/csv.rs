//! The raw public NGSIM trajectory files of US-101 and I-80 (FHWA, *Next Generation
//! Simulation (NGSIM) Vehicle Trajectories and Supporting Data*, with its data dictionary), one
//! file per location and 15-minute period, one row per vehicle and frame:
//!
//! | column | unit | read |
//! |---|---|---|
//! | `Vehicle_ID` | id, ascending by entry time | yes |
//! | `Frame_ID` | 1/10 s | yes |
//! | `Total_Frames`, `Global_Time` (ms since 1970) | | no |
//! | `Local_X` | feet, lateral position of the front centre from the left edge of the section | yes |
//! | `Local_Y` | feet, longitudinal position of the front centre | yes |
//! | `Global_X`, `Global_Y` | feet, state plane | no |
//! | `v_length`, `v_Width` | feet | yes |
//! | `v_Class` | 1 motorcycle, 2 car, 3 truck | yes (checked; all are vehicles) |
//! | `v_Vel`, `v_Acc` | ft/s, ft/s² | `v_Vel` for the traffic statistics |
//! | `Lane_ID` | 1 = leftmost lane | yes (lane changes) |
//! | `Preceding`, `Following` | vehicle ids, 0 = none | no |
//! | `Space_Headway`, `Time_Headway` | feet, seconds | `Time_Headway` when present |
//!
//! Two spellings of the same table are read: **comma-separated with a header row** (the
//! public CSV export; column names matched case-insensitively, extra columns such as `O_Zone`
//! ignored, a `Location` column splits the rows into one scene per location), and the
//! original **whitespace-separated `.txt` files without a header** (what CS-LSTM's
//! `preprocess_data.m` loads), whose columns are the 18 above in order. A file whose first
//! field is a number has no header.
//!
//! # Tracks and samples
//! Positions become metres in the frame of [`super`] (traffic towards +x). A track is one
//! `Vehicle_ID` of one file (and location), its rows sorted by frame; an exact duplicate row is
//! dropped and counted, a second row of the same vehicle and frame with another position is an
//! error (vehicle ids repeat across the periods of the combined all-locations export: give
//! each period its own file).
//!
//! A vehicle is a target at current frame `c` when it is annotated at the 16 observed frames
//! `c − 30, c − 28, ..., c` and at `c + 2` (CS-LSTM's filter, 3 s of history and a future);
//! current frames advance by `stride` frames (1 = every row, as CS-LSTM's `traj`). The rest
//! of the future is masked where the track ends.
//!
//! # Splits
//! [`CsvSplit::VehicleId`] (the default) is CS-LSTM's: within each file (and location), with
//! `m` the largest vehicle id, vehicles with id `≤ round(0.7 m)` are train, `≤ round(0.8 m)`
//! val, the rest test (`round` half away from zero, as MATLAB's). Only the split's vehicles
//! are targets; every vehicle of the file is a possible surrounding agent (only histories of
//! surrounding agents enter a sample). [`CsvSplit::File`] splits by file instead (names
//! sorted; the last ⌈20 %⌉ test, the ⌈10 %⌉ before them val, as for highD).
//! [`NgsimCsv::load_all`] (the registry's split `all`) reads every file with every vehicle a
//! target, as test data.
//!
//! # Errors
//! [`DataError::Parse`] with file, line and column for a missing column, a malformed or
//! non-finite number, an unknown `v_Class`, and conflicting rows of one vehicle and frame.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::{FOOT, FRAME_RATE, files_of, frame_step, read_bytes, stem, to_world};
use crate::error::{DataError, Result};
use crate::highd::TrafficStats;
use crate::highd::reader::TrafficTotals;
use crate::scene::{Scene, SceneMeta};
use crate::spec::SampleSpec;
use crate::split::Split;
use crate::track::{AgentClass, Track};
use crate::windows::{Windows, dataset_of_windows};

/// The 18 columns of the US-101 / I-80 trajectory files, in file order.
pub const COLUMNS: [&str; 18] = [
    "Vehicle_ID",
    "Frame_ID",
    "Total_Frames",
    "Global_Time",
    "Local_X",
    "Local_Y",
    "Global_X",
    "Global_Y",
    "v_length",
    "v_Width",
    "v_Class",
    "v_Vel",
    "v_Acc",
    "Lane_ID",
    "Preceding",
    "Following",
    "Space_Headway",
    "Time_Headway",
];

/// The columns the adapter needs.
const REQUIRED: [&str; 9] = [
    "Vehicle_ID",
    "Frame_ID",
    "Local_X",
    "Local_Y",
    "v_length",
    "v_Width",
    "v_Class",
    "v_Vel",
    "Lane_ID",
];

/// How the CSV adapter splits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CsvSplit {
    /// CS-LSTM's split by vehicle id within each file (70 / 10 / 20 %).
    #[default]
    VehicleId,
    /// By file (as highD's recordings).
    File,
}

impl std::str::FromStr for CsvSplit {
    type Err = DataError;

    fn from_str(s: &str) -> Result<Self> {
        match s {
            "vehicle" | "vehicle_id" => Ok(CsvSplit::VehicleId),
            "file" => Ok(CsvSplit::File),
            other => Err(DataError::InvalidConfig {
                what: "ngsim-csv",
                field: "split_by",
                reason: format!("unknown split rule {other:?} (expected vehicle or file)"),
            }),
        }
    }
}

/// Options of the NGSIM CSV dataset.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CsvOptions {
    /// Frames (10 Hz rows) between consecutive current frames of one vehicle; 1 = every row.
    pub stride: usize,
    /// The split rule.
    pub split_by: CsvSplit,
}

impl Default for CsvOptions {
    fn default() -> Self {
        CsvOptions {
            stride: 1,
            split_by: CsvSplit::VehicleId,
        }
    }
}

/// One parsed trajectory file.
#[derive(Debug, Clone)]
pub struct NgsimRecording {
    /// The file.
    pub path: PathBuf,
    /// One scene per location (one scene when there is no `Location` column), tracks by
    /// vehicle id.
    pub scenes: Vec<Scene>,
    /// Statistics over the rows kept: vehicles, rows, mean `v_Vel` (m/s), mean `Time_Headway`
    /// over the rows with `0 < Time_Headway < 9999` (0 without the column), lane changes.
    pub traffic: TrafficStats,
    /// Exact duplicate rows dropped.
    pub duplicate_rows: usize,
}

/// Column name (lower case) → index.
struct Columns {
    index: BTreeMap<String, usize>,
}

impl Columns {
    fn get(&self, name: &str) -> Option<usize> {
        self.index.get(&name.to_ascii_lowercase()).copied()
    }

    fn from_names<'a>(names: impl Iterator<Item = &'a str>) -> Self {
        Columns {
            index: names
                .enumerate()
                .map(|(i, n)| {
                    (
                        n.trim().trim_start_matches('\u{feff}').to_ascii_lowercase(),
                        i,
                    )
                })
                .collect(),
        }
    }
}

fn parse_error(path: &Path, line: usize, column: &str, message: String) -> DataError {
    DataError::Parse {
        path: path.to_path_buf(),
        row: line,
        column: column.to_string(),
        message,
    }
}

/// Calls `visit(line, record)` for every data row; returns the column map.
fn read_records(
    path: &Path,
    bytes: &[u8],
    mut visit: impl FnMut(&Columns, usize, &::csv::StringRecord) -> Result<()>,
) -> Result<()> {
    let trim = |l: &[u8]| -> String {
        String::from_utf8_lossy(l)
            .trim()
            .trim_start_matches('\u{feff}')
            .to_string()
    };
    let Some(first) = bytes
        .split(|&b| b == b'\n')
        .map(trim)
        .find(|l| !l.is_empty())
    else {
        return Ok(()); // an empty file has no rows
    };
    let comma = first.contains(',');
    let first_field = if comma {
        first.split(',').next().unwrap_or("")
    } else {
        first.split_whitespace().next().unwrap_or("")
    };
    let headerless = first_field.trim().trim_matches('"').parse::<f64>().is_ok();
    let positional = || Columns::from_names(COLUMNS.iter().copied());
    let check = |columns: &Columns| -> Result<()> {
        for name in REQUIRED {
            if columns.get(name).is_none() {
                return Err(parse_error(path, 1, name, "missing column".into()));
            }
        }
        Ok(())
    };
    if comma {
        let mut reader = ::csv::ReaderBuilder::new()
            .has_headers(!headerless)
            .trim(::csv::Trim::All)
            .flexible(true)
            .from_reader(bytes);
        let columns = if headerless {
            positional()
        } else {
            let header = reader.headers().map_err(|e| csv_error(path, &e))?;
            Columns::from_names(header.iter())
        };
        check(&columns)?;
        let mut record = ::csv::StringRecord::new();
        while reader
            .read_record(&mut record)
            .map_err(|e| csv_error(path, &e))?
        {
            if record.iter().all(str::is_empty) {
                continue;
            }
            let line = record.position().map_or(0, |p| p.line() as usize);
            visit(&columns, line, &record)?;
        }
    } else {
        let mut columns = None;
        for (i, raw) in bytes.split(|&b| b == b'\n').enumerate() {
            let text = std::str::from_utf8(raw)
                .map_err(|_| parse_error(path, i + 1, "record", "not UTF-8 text".into()))?;
            let text = text.trim().trim_start_matches('\u{feff}');
            if text.is_empty() {
                continue;
            }
            let fields: Vec<&str> = text.split_whitespace().collect();
            if columns.is_none() {
                let c = if headerless {
                    positional()
                } else {
                    Columns::from_names(fields.iter().copied())
                };
                check(&c)?;
                columns = Some(c);
                if !headerless {
                    continue; // the header row
                }
            }
            if let Some(c) = &columns {
                visit(c, i + 1, &::csv::StringRecord::from(fields))?;
            }
        }
    }
    Ok(())
}

fn csv_error(path: &Path, e: &::csv::Error) -> DataError {
    DataError::Parse {
        path: path.to_path_buf(),
        row: e.position().map_or(0, |p| p.line() as usize),
        column: "record".into(),
        message: e.to_string(),
    }
}

/// One row of a vehicle, in the file's units.
struct Row {
    frame: i64,
    x_ft: f64,
    y_ft: f64,
    lane: i64,
    speed_ft: f64,
    thw: Option<f64>,
    line: usize,
}

#[derive(Default)]
struct Vehicle {
    rows: Vec<Row>,
    length_ft: f64,
    width_ft: f64,
}

/// Parses the bytes of one trajectory file; `path` names it in errors and samples.
///
/// # Errors
/// See the [module docs](self).
pub fn parse_csv(path: &Path, bytes: &[u8], split: Split) -> Result<NgsimRecording> {
    let mut by_location: BTreeMap<String, BTreeMap<i64, Vehicle>> = BTreeMap::new();
    read_records(path, bytes, |cols, line, record| {
        let field = |name: &str| -> Result<&str> {
            let idx = cols
                .get(name)
                .ok_or_else(|| parse_error(path, line, name, "missing column".into()))?;
            record
                .get(idx)
                .ok_or_else(|| parse_error(path, line, name, "field missing in this row".into()))
        };
        let number = |name: &str| -> Result<f64> {
            let text = field(name)?;
            let v: f64 = text
                .trim_matches('"')
                .parse()
                .map_err(|_| parse_error(path, line, name, format!("{text:?} is not a number")))?;
            if v.is_finite() {
                Ok(v)
            } else {
                Err(parse_error(path, line, name, format!("{v} is not finite")))
            }
        };
        let coordinate = |name: &str| -> Result<f64> {
            crate::track::check_coordinate(number(name)?)
                .map_err(|m| parse_error(path, line, name, m))
        };
        let integer = |name: &str| -> Result<i64> {
            let v = number(name)?;
            if v.fract() == 0.0 && v.abs() < 9e15 {
                Ok(v as i64)
            } else {
                Err(parse_error(
                    path,
                    line,
                    name,
                    format!("{v} is not an integer"),
                ))
            }
        };
        let id = integer("Vehicle_ID")?;
        let class = integer("v_Class")?;
        if !(1..=3).contains(&class) {
            return Err(parse_error(
                path,
                line,
                "v_Class",
                format!("unknown class {class} (1 motorcycle, 2 car, 3 truck)"),
            ));
        }
        let row = Row {
            frame: integer("Frame_ID")?,
            x_ft: coordinate("Local_X")?,
            y_ft: coordinate("Local_Y")?,
            lane: integer("Lane_ID")?,
            speed_ft: number("v_Vel")?,
            thw: match cols.get("Time_Headway") {
                Some(_) => Some(number("Time_Headway")?),
                None => None,
            },
            line,
        };
        let (length, width) = (number("v_length")?, number("v_Width")?);
        let location = match cols.get("Location") {
            Some(_) => field("Location")?.trim_matches('"').to_string(),
            None => String::new(),
        };
        let v = by_location
            .entry(location)
            .or_default()
            .entry(id)
            .or_default();
        if v.rows.is_empty() {
            v.length_ft = length;
            v.width_ft = width;
        }
        v.rows.push(row);
        Ok(())
    })?;

    let mut traffic = TrafficStats::default();
    let (mut speed_sum, mut thw_sum, mut thw_n) = (0.0, 0.0, 0usize);
    let mut duplicate_rows = 0;
    let file = path.display().to_string();
    let stem = stem(path);
    let mut scenes = Vec::with_capacity(by_location.len());
    for (location, vehicles) in by_location {
        let mut tracks = Vec::with_capacity(vehicles.len());
        for (id, mut v) in vehicles {
            v.rows.sort_by_key(|r| (r.frame, r.line));
            let mut kept: Vec<Row> = Vec::with_capacity(v.rows.len());
            for r in v.rows {
                if let Some(last) = kept.last() {
                    if last.frame == r.frame {
                        if last.x_ft == r.x_ft && last.y_ft == r.y_ft {
                            duplicate_rows += 1;
                            continue;
                        }
                        return Err(parse_error(
                            path,
                            r.line,
                            "Frame_ID",
                            format!(
                                "vehicle {id} at frame {} also on line {} at another position",
                                r.frame, last.line
                            ),
                        ));
                    }
                }
                kept.push(r);
            }
            traffic.vehicles += 1;
            traffic.rows += kept.len();
            traffic.lane_changes += kept.windows(2).filter(|w| w[0].lane != w[1].lane).count();
            for r in &kept {
                speed_sum += r.speed_ft * FOOT;
                if let Some(t) = r.thw.filter(|&t| t > 0.0 && t < 9999.0) {
                    thw_sum += t;
                    thw_n += 1;
                }
            }
            let frames = kept.iter().map(|r| r.frame).collect();
            let (x, y): (Vec<f64>, Vec<f64>) = kept
                .iter()
                .map(|r| {
                    let p = to_world(r.x_ft, r.y_ft);
                    (p[0], p[1])
                })
                .unzip();
            let mut track =
                Track::from_positions(id.to_string(), AgentClass::Vehicle, frames, x, y);
            track.length = Some(v.length_ft * FOOT);
            track.width = Some(v.width_ft * FOOT);
            tracks.push(track);
        }
        let scene_id = if location.is_empty() {
            format!("ngsim-csv/{stem}")
        } else {
            format!("ngsim-csv/{stem}/{location}")
        };
        scenes.push(Scene {
            meta: SceneMeta {
                dataset: "ngsim-csv".into(),
                split,
                scene_id,
                file: file.clone(),
                frame_rate: FRAME_RATE,
            },
            tracks,
            lanes: Vec::new(),
        });
    }
    if traffic.rows > 0 {
        traffic.mean_speed = speed_sum / traffic.rows as f64;
    }
    if thw_n > 0 {
        traffic.mean_time_headway = thw_sum / thw_n as f64;
    }
    Ok(NgsimRecording {
        path: path.to_path_buf(),
        scenes,
        traffic,
        duplicate_rows,
    })
}

/// Reads one trajectory file.
///
/// # Errors
/// [`DataError::Io`], or see [`parse_csv`].
pub fn read_csv(path: &Path, split: Split) -> Result<NgsimRecording> {
    parse_csv(path, &read_bytes(path)?, split)
}

/// The trajectory files of `path`: the file itself, or the `.csv` and `.txt` files of the
/// folder, sorted by name.
///
/// # Errors
/// [`DataError::Io`] for an unreadable path.
pub fn csv_files(path: &Path) -> Result<Vec<PathBuf>> {
    files_of(path, |p| {
        p.extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("csv") || e.eq_ignore_ascii_case("txt"))
    })
}

/// CS-LSTM's vehicle-id bounds for a file whose largest vehicle id is `max_id`:
/// `(round(0.7 m), round(0.8 m))`, rounding half away from zero.
pub fn vehicle_id_bounds(max_id: i64) -> (i64, i64) {
    let m = max_id as f64;
    ((0.7 * m).round() as i64, (0.8 * m).round() as i64)
}

/// Whether vehicle `id` of a file whose largest id is `max_id` is in `split` (CS-LSTM's rule).
pub fn vehicle_in_split(id: i64, max_id: i64, split: Split) -> bool {
    let (ul1, ul2) = vehicle_id_bounds(max_id);
    match split {
        Split::Train => id <= ul1,
        Split::Val => id > ul1 && id <= ul2,
        Split::Test => id > ul2,
    }
}

/// Counts of an NGSIM CSV split.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct NgsimCsvStats {
    /// Files read.
    pub files: usize,
    /// Distinct tracks of the split (its vehicles under [`CsvSplit::VehicleId`], every track
    /// of its files under [`CsvSplit::File`]).
    pub agents: usize,
    /// Samples.
    pub samples: usize,
    /// The split's vehicles without a single window (under 3 s of history plus a future).
    pub vehicles_too_short: usize,
    /// Exact duplicate rows dropped.
    pub duplicate_rows: usize,
    /// Traffic over every read file (all vehicles; rows-weighted means).
    pub traffic: TrafficStats,
}

/// Raw NGSIM trajectory files as a dataset of samples.
#[derive(Debug, Clone)]
pub struct NgsimCsv {
    windows: Windows,
    stats: NgsimCsvStats,
}

impl NgsimCsv {
    /// Loads the split from `path` (one file or a folder of them, see [`csv_files`]).
    ///
    /// # Errors
    /// File errors (see [`parse_csv`]); [`DataError::InvalidConfig`] for a zero stride, a spec
    /// whose rate does not divide 10 Hz, or no file for the split.
    pub fn load(
        path: &Path,
        split: Split,
        spec: &SampleSpec,
        options: &CsvOptions,
    ) -> Result<Self> {
        let files = select_files(&csv_files(path)?, split, options.split_by);
        if files.is_empty() {
            return Err(DataError::InvalidConfig {
                what: "ngsim-csv",
                field: "path",
                reason: format!("no trajectory file for split {split} in {}", path.display()),
            });
        }
        let mut recs = Vec::with_capacity(files.len());
        for f in &files {
            recs.push(read_csv(f, split)?);
        }
        Self::from_recordings(recs, split, spec, options)
    }

    /// Builds the split from parsed files (all of them already the split's under
    /// [`CsvSplit::File`]).
    ///
    /// # Errors
    /// [`DataError::InvalidConfig`] for a zero stride or a spec whose rate does not divide
    /// 10 Hz.
    pub fn from_recordings(
        recordings: Vec<NgsimRecording>,
        split: Split,
        spec: &SampleSpec,
        options: &CsvOptions,
    ) -> Result<Self> {
        Self::build(recordings, Some(split), spec, options)
    }

    /// Loads every file of `path` with every vehicle a target, whatever
    /// [`CsvOptions::split_by`] (the split `all`: the data as a test set; scenes carry
    /// [`Split::Test`]).
    ///
    /// # Errors
    /// As [`NgsimCsv::load`].
    pub fn load_all(path: &Path, spec: &SampleSpec, options: &CsvOptions) -> Result<Self> {
        let files = csv_files(path)?;
        if files.is_empty() {
            return Err(DataError::InvalidConfig {
                what: "ngsim-csv",
                field: "path",
                reason: format!("no trajectory file in {}", path.display()),
            });
        }
        let recs = files
            .iter()
            .map(|f| read_csv(f, Split::Test))
            .collect::<Result<Vec<_>>>()?;
        Self::build(recs, None, spec, options)
    }

    /// The samples of `recordings`: under [`CsvSplit::VehicleId`] the targets are the
    /// vehicles of `split` (every vehicle for `None`).
    fn build(
        recordings: Vec<NgsimRecording>,
        split: Option<Split>,
        spec: &SampleSpec,
        options: &CsvOptions,
    ) -> Result<Self> {
        let step = frame_step(spec, "ngsim-csv")?;
        if options.stride == 0 {
            return Err(DataError::InvalidConfig {
                what: "ngsim-csv",
                field: "stride",
                reason: "must be at least 1".into(),
            });
        }
        let mut stats = NgsimCsvStats::default();
        let mut traffic = TrafficTotals::default();
        let mut windows = Windows::new(step, spec);
        for rec in recordings {
            stats.files += 1;
            stats.duplicate_rows += rec.duplicate_rows;
            traffic.add(&rec.traffic);
            for scene in rec.scenes {
                let max_id = scene
                    .tracks
                    .iter()
                    .filter_map(|t| t.id.parse::<i64>().ok())
                    .max()
                    .unwrap_or(0);
                let in_split = |track: &Track| {
                    let id = track.id.parse::<i64>().unwrap_or(0);
                    options.split_by != CsvSplit::VehicleId
                        || split.is_none_or(|split| vehicle_in_split(id, max_id, split))
                };
                // Current frames every `stride` 10 Hz frames.
                let counts = windows.push_tracks(scene, options.stride as i64, in_split);
                stats.agents += counts.agents;
                stats.vehicles_too_short += counts.too_short;
            }
        }
        stats.traffic = traffic.total();
        stats.samples = windows.entries.len();
        Ok(NgsimCsv { windows, stats })
    }

    /// The split's counts and traffic statistics.
    pub fn stats(&self) -> &NgsimCsvStats {
        &self.stats
    }

    /// The scenes (one per file and location).
    pub fn scenes(&self) -> impl Iterator<Item = &Scene> {
        self.windows.scenes()
    }
}

/// The files a split reads: all of them under [`CsvSplit::VehicleId`], the split's share of
/// the sorted names under [`CsvSplit::File`].
pub fn select_files(files: &[PathBuf], split: Split, split_by: CsvSplit) -> Vec<PathBuf> {
    match split_by {
        CsvSplit::VehicleId => files.to_vec(),
        CsvSplit::File => {
            let mut files = files.to_vec();
            files.sort();
            let idx: Vec<u32> = (0..files.len() as u32).collect();
            crate::highd::split_recordings(&idx, split)
                .into_iter()
                .filter_map(|i| files.get(i as usize).cloned())
                .collect()
        }
    }
}

dataset_of_windows!(NgsimCsv);
