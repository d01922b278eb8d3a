//! The highD adapter: one recording's `NN_recordingMeta.csv`, `NN_tracksMeta.csv` and
//! `NN_tracks.csv` (column names of [`super::format`]) into two scenes, one per driving
//! direction, and a dataset of agent-centric samples resampled to the spec's rate.
//!
//! # Coordinates
//! The files use image coordinates (y down) and give the upper-left corner of each bounding
//! box. The adapter takes the box centre and maps both driving directions to one right-handed
//! frame in which traffic drives towards +x and the median is on the left (+y):
//! direction 2 (lower lanes): `(x, y) → (x, −y)`; direction 1 (upper lanes):
//! `(x, y) → (−x, y)`. Velocities and accelerations get the same linear map.
//!
//! # Lanes
//! The lane markings of `upperLaneMarkings` / `lowerLaneMarkings` bound the lanes of each
//! direction; each lane becomes a [`MapLane`] whose centreline is the midline between its two
//! markings, sampled every [`LANE_POINT_SPACING`] metres (at most [`MAX_LANE_POINTS`] points) over the x extent of the recording's
//! vehicles, with the markings as left / right boundaries, id = the `laneId` of the format.
//!
//! # Samples
//! 25 Hz is resampled to the spec's rate by taking every `frameRate / rate_hz`-th frame (which
//! must be an integer): nothing is interpolated. A vehicle is a target at a current frame `c`
//! when it is annotated at the `T_h` observed steps up to `c` and at least at `c + step`;
//! current frames advance by `stride` steps. Surrounding agents are vehicles of the same
//! driving direction. Splits are by recording (see [`split_recordings`]).
//!
//! # Errors
//! [`DataError::Parse`] with file, line and column for a missing column, a malformed or
//! non-finite number, a position beyond [`MAX_COORDINATE_M`],
//! an unknown class or driving direction, time going backwards or a duplicate (id, frame) row,
//! and a track row whose vehicle is not in `tracksMeta`. The metadata is checked against the
//! tracks: a `tracksMeta` row whose `drivingDirection` contradicts the sign of the vehicle's
//! `xVelocity` (direction 1 drives towards −x, 2 towards +x; a row moving against its
//! direction slower than [`DIRECTION_TOLERANCE`] is no contradiction: it is counted in
//! [`Recording::backward_creep_rows`] and read as it is), or whose `initialFrame`, `finalFrame` or `numFrames`
//! (when the columns are present) disagree with the vehicle's rows, is a [`DataError::Parse`]
//! naming the `tracksMeta` file, its line, the field and the vehicle id.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{DataError, Result};
use crate::highd::format;
use crate::scene::{MapLane, Scene, SceneMeta};
use crate::spec::SampleSpec;
use crate::split::Split;
use crate::track::{AgentClass, MAX_COORDINATE_M, Track, check_coordinate};
use crate::windows::{Windows, dataset_of_windows};

/// The speed (m/s) against its `drivingDirection` below which a track row does not
/// contradict the direction: 1 m/s.
///
/// Vehicles in stop-and-go traffic creep, and the tracker's velocity estimate of a standing
/// vehicle jitters around zero: real highD recordings have cars at |xVelocity| of 0.5-1 m/s
/// against their direction for a few frames, and rejecting the whole recording for them
/// loses hours of valid traffic. At 1 m/s or more against the direction the row is a real
/// contradiction (a wrong `drivingDirection`, or a mirrored track), an error. Rows in the band
/// `0 < |xVelocity| < DIRECTION_TOLERANCE` against the direction are counted
/// ([`Recording::backward_creep_rows`], [`HighdStats::backward_creep_rows`]).
pub const DIRECTION_TOLERANCE: f64 = 1.0;

/// Spacing of the lane centreline points, metres.
pub const LANE_POINT_SPACING: f64 = 5.0;
/// Upper bound on the points of one lane centreline (the spacing grows beyond it).
pub const MAX_LANE_POINTS: usize = 10_000;

/// One recording's metadata.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RecordingMeta {
    /// Recording id.
    pub id: u32,
    /// Frames per second (25 in highD).
    pub frame_rate: f64,
    /// y of the upper lane markings (image coordinates), top to bottom.
    pub upper_markings: Vec<f64>,
    /// y of the lower lane markings (image coordinates), top to bottom.
    pub lower_markings: Vec<f64>,
}

/// Traffic statistics of a recording, read from the files.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TrafficStats {
    /// Vehicles.
    pub vehicles: usize,
    /// Track rows.
    pub rows: usize,
    /// Mean |xVelocity| over all rows, m/s.
    pub mean_speed: f64,
    /// Mean `thw` over the rows that have a preceding vehicle (`thw > 0`), seconds.
    pub mean_time_headway: f64,
    /// Number of `laneId` changes summed over all vehicles.
    pub lane_changes: usize,
}

/// The traffic statistics of several recordings: counts summed, means weighted by rows.
#[derive(Debug, Default)]
pub(crate) struct TrafficTotals {
    sums: TrafficStats,
    speed_rows: f64,
    headway_rows: f64,
}

impl TrafficTotals {
    /// Adds one recording's statistics.
    pub(crate) fn add(&mut self, t: &TrafficStats) {
        self.sums.vehicles += t.vehicles;
        self.sums.rows += t.rows;
        self.sums.lane_changes += t.lane_changes;
        self.speed_rows += t.mean_speed * t.rows as f64;
        self.headway_rows += t.mean_time_headway * t.rows as f64;
    }

    /// The statistics of all recordings added (means 0 without rows).
    pub(crate) fn total(self) -> TrafficStats {
        let mut t = self.sums;
        if t.rows > 0 {
            t.mean_speed = self.speed_rows / t.rows as f64;
            t.mean_time_headway = self.headway_rows / t.rows as f64;
        }
        t
    }
}

/// A parsed recording: two scenes (driving directions 1 and 2) and its statistics.
#[derive(Debug, Clone)]
pub struct Recording {
    /// The metadata.
    pub meta: RecordingMeta,
    /// `[direction 1, direction 2]` scenes.
    pub scenes: [Scene; 2],
    /// Statistics over all rows.
    pub traffic: TrafficStats,
    /// Track rows moving against their vehicle's `drivingDirection` slower than
    /// [`DIRECTION_TOLERANCE`] (read, not an error).
    pub backward_creep_rows: usize,
}

/// A CSV file with its header map, for column lookups by name.
struct Csv<'a> {
    path: PathBuf,
    columns: BTreeMap<String, usize>,
    reader: csv::Reader<&'a [u8]>,
}

impl<'a> Csv<'a> {
    fn open(path: &Path, bytes: &'a [u8]) -> Result<Self> {
        // Headers are trimmed here, fields where they are read ([`field`]): trimming every
        // record in the reader copies it (a tenth of a 40 MB tracks file's parse).
        let mut reader = csv::ReaderBuilder::new()
            .trim(csv::Trim::Headers)
            .from_reader(bytes);
        let header = reader.headers().map_err(|e| csv_error(path, &e))?;
        let columns = header
            .iter()
            .enumerate()
            .map(|(i, h)| (h.to_string(), i))
            .collect();
        Ok(Csv {
            path: path.to_path_buf(),
            columns,
            reader,
        })
    }

    fn column(&self, name: &str) -> Result<usize> {
        self.columns.get(name).copied().ok_or_else(|| DataError::Parse {
            path: self.path.clone(),
            row: 1,
            column: name.to_string(),
            message: if self.columns.contains_key("xCenter") {
                "missing column: this is an inD/rounD/exiD-layout file (xCenter/yCenter), whose track columns differ from highD's".into()
            } else {
                "missing column".into()
            },
        })
    }

    fn error(&self, line: usize, column: &str, message: String) -> DataError {
        DataError::Parse {
            path: self.path.clone(),
            row: line,
            column: column.to_string(),
            message,
        }
    }
}

fn csv_error(path: &Path, e: &csv::Error) -> DataError {
    DataError::Parse {
        path: path.to_path_buf(),
        row: e.position().map_or(0, |p| p.line() as usize),
        column: "record".into(),
        message: e.to_string(),
    }
}

/// Field `idx` of `record` without surrounding white space.
fn field(record: &csv::StringRecord, idx: usize) -> Option<&str> {
    record.get(idx).map(str::trim)
}

/// Reads field `idx` of `record` as a finite number.
fn number(
    csv: &Csv,
    record: &csv::StringRecord,
    line: usize,
    idx: usize,
    name: &str,
) -> Result<f64> {
    let text = field(record, idx)
        .ok_or_else(|| csv.error(line, name, "field missing in this row".into()))?;
    let v: f64 = text
        .parse()
        .map_err(|_| csv.error(line, name, format!("{text:?} is not a number")))?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(csv.error(line, name, format!("{v} is not finite")))
    }
}

fn integer(
    csv: &Csv,
    record: &csv::StringRecord,
    line: usize,
    idx: usize,
    name: &str,
) -> Result<i64> {
    let v = number(csv, record, line, idx, name)?;
    if v.fract() == 0.0 && v.abs() < 9e15 {
        Ok(v as i64)
    } else {
        let text = field(record, idx).unwrap_or("");
        Err(csv.error(line, name, format!("{text:?} is not an integer")))
    }
}

fn line_of(record: &csv::StringRecord) -> usize {
    record.position().map_or(0, |p| p.line() as usize)
}

fn markings(csv: &Csv, record: &csv::StringRecord, line: usize, name: &str) -> Result<Vec<f64>> {
    let idx = csv.column(name)?;
    let text = field(record, idx).unwrap_or("");
    let values = text
        .split(';')
        .filter(|s| !s.trim().is_empty())
        .map(|s| {
            let v: f64 = s
                .trim()
                .parse()
                .map_err(|_| csv.error(line, name, format!("{s:?} is not a number")))?;
            if v.is_finite() {
                Ok(v)
            } else {
                Err(csv.error(line, name, format!("{v} is not finite")))
            }
        })
        .collect::<Result<Vec<f64>>>()?;
    if values.windows(2).any(|w| w[1] <= w[0]) {
        return Err(csv.error(
            line,
            name,
            "lane markings must increase from top to bottom".into(),
        ));
    }
    Ok(values)
}

/// Reads a whole file.
fn read_bytes(path: &Path) -> Result<Vec<u8>> {
    std::fs::read(path).map_err(|source| DataError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Parses the bytes of `NN_recordingMeta.csv`; `path` names it in errors.
///
/// # Errors
/// See the [module docs](self).
pub fn parse_recording_meta(path: &Path, bytes: &[u8]) -> Result<RecordingMeta> {
    let mut csv = Csv::open(path, bytes)?;
    let mut record = csv::StringRecord::new();
    let has = csv
        .reader
        .read_record(&mut record)
        .map_err(|e| csv_error(path, &e))?;
    if !has {
        return Err(csv.error(2, "id", "no recording row".into()));
    }
    let line = line_of(&record);
    let id = integer(&csv, &record, line, csv.column("id")?, "id")?;
    let frame_rate = number(&csv, &record, line, csv.column("frameRate")?, "frameRate")?;
    if frame_rate <= 0.0 {
        return Err(csv.error(line, "frameRate", format!("{frame_rate} is not positive")));
    }
    Ok(RecordingMeta {
        id: u32::try_from(id)
            .map_err(|_| csv.error(line, "id", format!("{id} is not a recording id")))?,
        frame_rate,
        upper_markings: markings(&csv, &record, line, "upperLaneMarkings")?,
        lower_markings: markings(&csv, &record, line, "lowerLaneMarkings")?,
    })
}

/// Per-vehicle metadata the adapter uses, and what is checked against the tracks.
#[derive(Debug, Clone, Copy)]
struct VehicleMeta {
    class: AgentClass,
    direction: u8,
    /// The vehicle's line in `tracksMeta`.
    line: usize,
    /// `initialFrame`, `finalFrame`, `numFrames` where the columns are present.
    initial_frame: Option<i64>,
    final_frame: Option<i64>,
    num_frames: Option<i64>,
}

fn parse_tracks_meta(path: &Path, bytes: &[u8]) -> Result<BTreeMap<i64, VehicleMeta>> {
    let mut csv = Csv::open(path, bytes)?;
    let (id_c, class_c, dir_c) = (
        csv.column("id")?,
        csv.column("class")?,
        csv.column("drivingDirection")?,
    );
    let optional = |name: &str| csv.columns.get(name).copied();
    let frame_cols = [
        ("initialFrame", optional("initialFrame")),
        ("finalFrame", optional("finalFrame")),
        ("numFrames", optional("numFrames")),
    ];
    let mut out = BTreeMap::new();
    let mut record = csv::StringRecord::new();
    while csv
        .reader
        .read_record(&mut record)
        .map_err(|e| csv_error(path, &e))?
    {
        let line = line_of(&record);
        let id = integer(&csv, &record, line, id_c, "id")?;
        let mut frames = [None; 3];
        for (slot, (name, col)) in frames.iter_mut().zip(frame_cols) {
            if let Some(c) = col {
                *slot = Some(integer(&csv, &record, line, c, name)?);
            }
        }
        let [initial_frame, final_frame, num_frames] = frames;
        let class = match field(&record, class_c).unwrap_or("") {
            "Car" | "Truck" | "Bus" | "Motorcycle" | "car" | "truck" | "bus" | "truck_bus"
            | "van" | "motorcycle" => AgentClass::Vehicle,
            "Pedestrian" | "pedestrian" => AgentClass::Pedestrian,
            "Bicycle" | "bicycle" => AgentClass::Cyclist,
            other => return Err(csv.error(line, "class", format!("unknown class {other:?}"))),
        };
        let direction = integer(&csv, &record, line, dir_c, "drivingDirection")?;
        if !(direction == 1 || direction == 2) {
            return Err(csv.error(
                line,
                "drivingDirection",
                format!("{direction} is neither 1 nor 2"),
            ));
        }
        if out
            .insert(
                id,
                VehicleMeta {
                    class,
                    direction: direction as u8,
                    line,
                    initial_frame,
                    final_frame,
                    num_frames,
                },
            )
            .is_some()
        {
            return Err(csv.error(line, "id", format!("vehicle {id} listed twice")));
        }
    }
    Ok(out)
}

/// Rows of one vehicle while reading `tracks.csv`.
#[derive(Default)]
struct Rows {
    frames: Vec<i64>,
    x: Vec<f64>,
    y: Vec<f64>,
    vx: Vec<f64>,
    vy: Vec<f64>,
    ax: Vec<f64>,
    ay: Vec<f64>,
    lane: Vec<i64>,
    length: f64,
    width: f64,
    /// The first row whose `xVelocity` contradicts the vehicle's `drivingDirection`.
    direction_line: Option<(usize, f64)>,
}

/// Reads the three files of recording `id` in `dir`.
///
/// # Errors
/// See the [module docs](self).
pub fn read_recording(dir: &Path, id: u32, split: Split) -> Result<Recording> {
    let paths = format::file_names(id).map(|name| dir.join(name));
    let bytes = [
        read_bytes(&paths[0])?,
        read_bytes(&paths[1])?,
        read_bytes(&paths[2])?,
    ];
    parse_recording(
        [
            (&paths[0], &bytes[0]),
            (&paths[1], &bytes[1]),
            (&paths[2], &bytes[2]),
        ],
        split,
    )
}

/// Parses a recording from the bytes of its `recordingMeta`, `tracksMeta` and `tracks`
/// files (in that order, each with the path that names it in errors).
///
/// # Errors
/// See the [module docs](self).
pub fn parse_recording(files: [(&Path, &[u8]); 3], split: Split) -> Result<Recording> {
    let [
        (meta_path, meta_bytes),
        (tm_path, tm_bytes),
        (tracks_path, tracks_bytes),
    ] = files;
    let meta = parse_recording_meta(meta_path, meta_bytes)?;
    let vehicles = parse_tracks_meta(tm_path, tm_bytes)?;
    let tracks_path = tracks_path.to_path_buf();
    let mut csv = Csv::open(&tracks_path, tracks_bytes)?;
    let col = |c: &Csv, n: &str| c.column(n);
    let cols = [
        "frame",
        "id",
        "x",
        "y",
        "width",
        "height",
        "xVelocity",
        "yVelocity",
        "xAcceleration",
        "yAcceleration",
        "laneId",
        "thw",
    ]
    .map(|n| col(&csv, n));
    let [
        frame_c,
        id_c,
        x_c,
        y_c,
        w_c,
        h_c,
        vx_c,
        vy_c,
        ax_c,
        ay_c,
        lane_c,
        thw_c,
    ] = {
        let mut out = [0usize; 12];
        for (o, c) in out.iter_mut().zip(cols) {
            *o = c?;
        }
        out
    };
    let mut rows: BTreeMap<i64, Rows> = BTreeMap::new();
    let mut traffic = TrafficStats::default();
    let (mut speed_sum, mut thw_sum, mut thw_n) = (0.0, 0.0, 0usize);
    let mut backward_creep_rows = 0usize;
    let mut record = csv::StringRecord::new();
    while csv
        .reader
        .read_record(&mut record)
        .map_err(|e| csv_error(&tracks_path, &e))?
    {
        let line = line_of(&record);
        let num = |idx: usize, name: &str| number(&csv, &record, line, idx, name);
        let frame = integer(&csv, &record, line, frame_c, "frame")?;
        let id = integer(&csv, &record, line, id_c, "id")?;
        if !vehicles.contains_key(&id) {
            return Err(csv.error(
                line,
                "id",
                format!("vehicle {id} is not in the tracksMeta file"),
            ));
        }
        let r = rows.entry(id).or_default();
        if let Some(&last) = r.frames.last() {
            if frame == last {
                return Err(csv.error(
                    line,
                    "frame",
                    format!("duplicate row for vehicle {id} at frame {frame}"),
                ));
            }
            if frame < last {
                return Err(csv.error(
                    line,
                    "frame",
                    format!("vehicle {id}: frame {frame} after {last}: time goes backwards"),
                ));
            }
        }
        let (w, h) = (num(w_c, "width")?, num(h_c, "height")?);
        let coordinate = |idx: usize, name: &str, half: f64| -> Result<f64> {
            check_coordinate(num(idx, name)? + half / 2.0).map_err(|m| csv.error(line, name, m))
        };
        for (v, name) in [(w, "width"), (h, "height")] {
            if !(0.0..=MAX_COORDINATE_M).contains(&v) {
                return Err(csv.error(line, name, format!("{v} is not a vehicle size")));
            }
        }
        r.frames.push(frame);
        r.x.push(coordinate(x_c, "x", w)?);
        r.y.push(coordinate(y_c, "y", h)?);
        let vx = num(vx_c, "xVelocity")?;
        let d = vehicles.get(&id).map_or(0, |v| v.direction);
        let against = if d == 1 { vx > 0.0 } else { vx < 0.0 };
        if against {
            if vx.abs() < DIRECTION_TOLERANCE {
                backward_creep_rows += 1;
            } else if r.direction_line.is_none() {
                r.direction_line = Some((line, vx));
            }
        }
        r.vx.push(vx);
        r.vy.push(num(vy_c, "yVelocity")?);
        r.ax.push(num(ax_c, "xAcceleration")?);
        r.ay.push(num(ay_c, "yAcceleration")?);
        r.lane.push(integer(&csv, &record, line, lane_c, "laneId")?);
        r.length = w;
        r.width = h;
        let thw = num(thw_c, "thw")?;
        speed_sum += vx.abs();
        if thw > 0.0 {
            thw_sum += thw;
            thw_n += 1;
        }
        traffic.rows += 1;
    }
    traffic.vehicles = rows.len();
    traffic.mean_speed = if traffic.rows > 0 {
        speed_sum / traffic.rows as f64
    } else {
        0.0
    };
    traffic.mean_time_headway = if thw_n > 0 {
        thw_sum / thw_n as f64
    } else {
        0.0
    };

    check_tracks_meta(tm_path, &vehicles, &rows, &tracks_path)?;

    let mut x_min = f64::INFINITY;
    let mut x_max = f64::NEG_INFINITY;
    let mut by_dir: [Vec<Track>; 2] = [Vec::new(), Vec::new()];
    for (id, r) in rows {
        traffic.lane_changes += r.lane.windows(2).filter(|w| w[0] != w[1]).count();
        for &x in &r.x {
            x_min = x_min.min(x - r.length / 2.0);
            x_max = x_max.max(x + r.length / 2.0);
        }
        let Some(v) = vehicles.get(&id) else { continue };
        let (sx, sy) = if v.direction == 1 {
            (-1.0, 1.0)
        } else {
            (1.0, -1.0)
        };
        let scale = |xs: Vec<f64>, s: f64| xs.into_iter().map(|a| a * s).collect::<Vec<_>>();
        by_dir[usize::from(v.direction - 1)].push(Track {
            id: id.to_string(),
            class: v.class,
            frames: r.frames,
            x: scale(r.x, sx),
            y: scale(r.y, sy),
            vx: Some(scale(r.vx, sx)),
            vy: Some(scale(r.vy, sy)),
            ax: Some(scale(r.ax, sx)),
            ay: Some(scale(r.ay, sy)),
            heading: None,
            length: Some(r.length),
            width: Some(r.width),
        });
    }
    let [dir1, dir2] = by_dir;
    let extent = (x_min.is_finite() && x_max > x_min).then_some((x_min, x_max));
    let u = meta.upper_markings.len() as i64;
    let scene = |direction: u8, tracks: Vec<Track>| {
        let lanes = match (direction, extent) {
            (1, Some(ext)) => lanes_of(&meta.upper_markings, 2, ext, 1),
            (2, Some(ext)) => lanes_of(&meta.lower_markings, u + 2, ext, 2),
            _ => Vec::new(),
        };
        Scene {
            meta: SceneMeta {
                dataset: "highd".into(),
                split,
                scene_id: format!("highd/{:02}/dir{direction}", meta.id),
                file: tracks_path.display().to_string(),
                frame_rate: meta.frame_rate,
            },
            tracks,
            lanes,
        }
    };
    let scenes = [scene(1, dir1), scene(2, dir2)];
    Ok(Recording {
        meta,
        scenes,
        traffic,
        backward_creep_rows,
    })
}

/// Checks every vehicle's `tracksMeta` row against its track rows (see the module docs).
fn check_tracks_meta(
    path: &Path,
    vehicles: &BTreeMap<i64, VehicleMeta>,
    rows: &BTreeMap<i64, Rows>,
    tracks_path: &Path,
) -> Result<()> {
    let err = |v: &VehicleMeta, column: &str, message: String| DataError::Parse {
        path: path.to_path_buf(),
        row: v.line,
        column: column.to_string(),
        message,
    };
    for (id, v) in vehicles {
        let r = rows.get(id);
        if let Some(&(line, vx)) = r.and_then(|r| r.direction_line.as_ref()) {
            let towards = if v.direction == 1 { "-x" } else { "+x" };
            return Err(err(
                v,
                "drivingDirection",
                format!(
                    "vehicle {id}: drivingDirection {} (towards {towards}) contradicts xVelocity {vx} at {}:{line}",
                    v.direction,
                    tracks_path.display()
                ),
            ));
        }
        let frames = r.map_or(&[][..], |r| &r.frames[..]);
        let checks = [
            ("initialFrame", v.initial_frame, frames.first().copied()),
            ("finalFrame", v.final_frame, frames.last().copied()),
            ("numFrames", v.num_frames, Some(frames.len() as i64)),
        ];
        for (name, claimed, actual) in checks {
            if let Some(claimed) = claimed
                && Some(claimed) != actual
            {
                let actual = actual.map_or("no rows".to_string(), |a| a.to_string());
                return Err(err(
                    v,
                    name,
                    format!(
                        "vehicle {id}: {name} {claimed} disagrees with its rows in {} ({actual})",
                        tracks_path.display()
                    ),
                ));
            }
        }
    }
    Ok(())
}

/// The lanes between consecutive markings of one direction, in that direction's frame.
fn lanes_of(markings: &[f64], first_id: i64, (x0, x1): (f64, f64), direction: u8) -> Vec<MapLane> {
    // At most MAX_LANE_POINTS points, however long the section claims to be.
    let n = ((x1 - x0) / LANE_POINT_SPACING)
        .ceil()
        .clamp(1.0, MAX_LANE_POINTS as f64) as usize
        + 1;
    let xs: Vec<f64> = (0..n)
        .map(|i| x0 + (x1 - x0) * i as f64 / (n - 1) as f64)
        .collect();
    let line = |y: f64| -> Vec<[f64; 2]> {
        let mut pts: Vec<[f64; 2]> = xs
            .iter()
            .map(|&x| if direction == 1 { [-x, y] } else { [x, -y] })
            .collect();
        if direction == 1 {
            pts.reverse(); // driving order: increasing mapped x
        }
        pts
    };
    markings
        .windows(2)
        .enumerate()
        .map(|(k, w)| {
            let (top, bottom) = (line(w[0]), line(w[1]));
            // Left is towards the median: below the upper lanes, above the lower lanes.
            let (left, right) = if direction == 1 {
                (bottom, top)
            } else {
                (top, bottom)
            };
            MapLane {
                id: (first_id + k as i64).to_string(),
                centreline: line((w[0] + w[1]) / 2.0),
                left: Some(left),
                right: Some(right),
                flags: vec!["highway".into()],
                successors: Vec::new(),
            }
        })
        .collect()
}

/// The recording ids of `dir` (from its `NN_recordingMeta.csv` files), sorted.
///
/// # Errors
/// [`DataError::Io`] when the directory cannot be read.
pub fn recording_ids(dir: &Path) -> Result<Vec<u32>> {
    let entries = std::fs::read_dir(dir).map_err(|source| DataError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let mut ids: Vec<u32> = entries
        .filter_map(|e| e.ok())
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            name.strip_suffix("_recordingMeta.csv")?.parse().ok()
        })
        .collect();
    ids.sort_unstable();
    Ok(ids)
}

/// The deterministic split by recording: ids sorted; the last `⌈0.2 n⌉` are test (when
/// `n ≥ 2`), the `⌈0.1 n⌉` before them val (when `n ≥ 3`), the rest train.
pub fn split_recordings(ids: &[u32], split: Split) -> Vec<u32> {
    let mut ids = ids.to_vec();
    ids.sort_unstable();
    let n = ids.len();
    let n_test = if n >= 2 {
        (n as f64 * 0.2).ceil() as usize
    } else {
        0
    };
    let n_val = if n >= 3 {
        (n as f64 * 0.1).ceil() as usize
    } else {
        0
    };
    let train_end = n - n_test - n_val;
    match split {
        Split::Train => ids[..train_end].to_vec(),
        Split::Val => ids[train_end..n - n_test].to_vec(),
        Split::Test => ids[n - n_test..].to_vec(),
    }
}

/// Options of the highD dataset.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HighdOptions {
    /// Steps between consecutive current frames of one vehicle (1 = every resampled step).
    pub stride: usize,
    /// Use exactly these recordings instead of [`split_recordings`].
    pub recordings: Option<Vec<u32>>,
}

impl Default for HighdOptions {
    fn default() -> Self {
        HighdOptions {
            stride: 1,
            recordings: None,
        }
    }
}

/// Counts of a highD split.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct HighdStats {
    /// Recordings read.
    pub recordings: Vec<u32>,
    /// Files read (three per recording).
    pub files: usize,
    /// Vehicles.
    pub agents: usize,
    /// Samples.
    pub samples: usize,
    /// Vehicles too short for one window (fewer than `T_h` observed steps plus one future).
    pub vehicles_too_short: usize,
    /// Traffic over all read recordings (rows-weighted means).
    pub traffic: TrafficStats,
    /// Track rows moving against their direction slower than [`DIRECTION_TOLERANCE`], read
    /// as they are (summed over the recordings).
    pub backward_creep_rows: usize,
}

/// A highD split as a dataset of samples.
#[derive(Debug, Clone)]
pub struct Highd {
    /// Scenes and `(scene, target track, current frame)` entries, `step` 25 Hz frames apart.
    windows: Windows,
    stats: HighdStats,
}

impl Highd {
    /// Loads the recordings of `split` from `dir`.
    ///
    /// # Errors
    /// File errors (see the [module docs](self)); [`DataError::InvalidConfig`] for an invalid
    /// spec, a frame rate that is not a multiple of the spec's rate, a zero stride, or an empty
    /// selection.
    pub fn load(
        dir: &Path,
        split: Split,
        spec: &SampleSpec,
        options: &HighdOptions,
    ) -> Result<Self> {
        spec.validate()?;
        let bad = |field: &'static str, reason: String| DataError::InvalidConfig {
            what: "highd",
            field,
            reason,
        };
        if options.stride == 0 {
            return Err(bad("stride", "must be at least 1".into()));
        }
        let all = recording_ids(dir)?;
        let ids = match &options.recordings {
            Some(ids) => ids.clone(),
            None => split_recordings(&all, split),
        };
        if ids.is_empty() {
            return Err(bad(
                "split",
                format!(
                    "no recording for split {split} in {} ({} recordings found)",
                    dir.display(),
                    all.len()
                ),
            ));
        }
        let mut windows = Windows::new(0, spec);
        let mut stats = HighdStats::default();
        let mut traffic = TrafficTotals::default();
        for &id in &ids {
            let rec = read_recording(dir, id, split)?;
            let ratio = rec.meta.frame_rate / spec.rate_hz;
            if (ratio - ratio.round()).abs() > 1e-9 || ratio < 1.0 {
                return Err(bad(
                    "rate_hz",
                    format!(
                        "recording {id}: {} Hz is not a multiple of {} Hz",
                        rec.meta.frame_rate, spec.rate_hz
                    ),
                ));
            }
            windows.step = ratio.round() as i64;
            stats.recordings.push(id);
            stats.files += 3;
            traffic.add(&rec.traffic);
            stats.backward_creep_rows += rec.backward_creep_rows;
            let every = windows.step * options.stride as i64;
            for scene in rec.scenes {
                let counts = windows.push_tracks(scene, every, |_| true);
                stats.agents += counts.agents;
                stats.vehicles_too_short += counts.too_short;
            }
        }
        stats.traffic = traffic.total();
        stats.samples = windows.entries.len();
        Ok(Highd { windows, stats })
    }

    /// The split's counts and traffic statistics.
    pub fn stats(&self) -> &HighdStats {
        &self.stats
    }

    /// The scenes (two per recording).
    pub fn scenes(&self) -> impl Iterator<Item = &Scene> {
        self.windows.scenes()
    }
}

dataset_of_windows!(Highd);
