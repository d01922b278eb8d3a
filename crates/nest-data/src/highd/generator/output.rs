//! Generated tracks, their highD meta rows, and the CSV writer of one recording.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::fs::File;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::config::{FRAME_RATE, GeneratorConfig};
use crate::highd::format;
use crate::{DataError, Result};

/// Vehicle class, written as highD's `Car` / `Truck`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Class {
    /// A passenger car.
    Car,
    /// A truck (or bus).
    Truck,
}

impl Class {
    /// The class string of `tracksMeta.csv`.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Car => "Car",
            Self::Truck => "Truck",
        }
    }
}

/// One row of `NN_tracks.csv` (one vehicle in one frame), in the columns' units and frame.
#[derive(Debug, Clone, PartialEq)]
#[allow(missing_docs)] // field-for-field the columns of `format::TRACKS`, documented there
pub struct TrackRow {
    pub frame: u32,
    pub x: f64,
    pub y: f64,
    pub x_velocity: f64,
    pub y_velocity: f64,
    pub x_acceleration: f64,
    pub y_acceleration: f64,
    pub front_sight_distance: f64,
    pub back_sight_distance: f64,
    pub dhw: f64,
    pub thw: f64,
    pub ttc: f64,
    pub preceding_x_velocity: f64,
    pub preceding_id: u32,
    pub following_id: u32,
    pub left_preceding_id: u32,
    pub left_alongside_id: u32,
    pub left_following_id: u32,
    pub right_preceding_id: u32,
    pub right_alongside_id: u32,
    pub right_following_id: u32,
    pub lane_id: u32,
}

/// The observed track of one vehicle: contiguous frames while its box is inside the section.
#[derive(Debug, Clone, PartialEq)]
pub struct Track {
    /// Track id, 1.. in order of first appearance.
    pub id: u32,
    /// Vehicle class.
    pub class: Class,
    /// 1 (upper lanes, towards −x) or 2 (lower lanes, towards +x).
    pub driving_direction: u8,
    /// Vehicle length (m), the box's extent along x (`width` in highD).
    pub length: f64,
    /// Vehicle width (m), the box's extent along y (`height` in highD).
    pub width: f64,
    /// One row per frame, frames ascending and contiguous.
    pub rows: Vec<TrackRow>,
}

/// One row of `NN_tracksMeta.csv`. Velocities are speeds in the driving direction (`|xVelocity|`);
/// `min_dhw`, `min_thw`, `min_ttc` are over the frames where they are defined (non-zero) and
/// `-1` when they never are, as in the released data.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[allow(missing_docs)] // field-for-field the columns of `format::TRACKS_META`, documented there
pub struct TrackMeta {
    pub id: u32,
    pub width: f64,
    pub height: f64,
    pub initial_frame: u32,
    pub final_frame: u32,
    pub num_frames: u32,
    pub class: Class,
    pub driving_direction: u8,
    pub traveled_distance: f64,
    pub min_x_velocity: f64,
    pub max_x_velocity: f64,
    pub mean_x_velocity: f64,
    pub min_dhw: f64,
    pub min_thw: f64,
    pub min_ttc: f64,
    pub num_lane_changes: u32,
}

fn min_defined(values: impl Iterator<Item = f64>) -> f64 {
    values
        .filter(|v| *v > 0.0)
        .fold(None, |m: Option<f64>, v| Some(m.map_or(v, |m| m.min(v))))
        .unwrap_or(-1.0)
}

impl Track {
    /// The number of `laneId` changes between consecutive rows.
    pub fn lane_changes(&self) -> u32 {
        self.rows
            .windows(2)
            .filter(|w| w[0].lane_id != w[1].lane_id)
            .count() as u32
    }

    /// The track's meta row.
    pub fn meta(&self) -> TrackMeta {
        let speeds = || self.rows.iter().map(|r| r.x_velocity.abs());
        let n = self.rows.len().max(1) as f64;
        let (first, last) = (self.rows.first(), self.rows.last());
        TrackMeta {
            id: self.id,
            width: self.length,
            height: self.width,
            initial_frame: first.map_or(0, |r| r.frame),
            final_frame: last.map_or(0, |r| r.frame),
            num_frames: self.rows.len() as u32,
            class: self.class,
            driving_direction: self.driving_direction,
            traveled_distance: match (first, last) {
                (Some(a), Some(b)) => (b.x - a.x).abs(),
                _ => 0.0,
            },
            min_x_velocity: if self.rows.is_empty() {
                0.0
            } else {
                speeds().fold(f64::INFINITY, f64::min)
            },
            max_x_velocity: speeds().fold(0.0, f64::max),
            mean_x_velocity: speeds().sum::<f64>() / n,
            min_dhw: min_defined(
                self.rows
                    .iter()
                    .filter(|r| r.preceding_id != 0)
                    .map(|r| r.dhw),
            ),
            min_thw: min_defined(self.rows.iter().map(|r| r.thw)),
            min_ttc: min_defined(self.rows.iter().map(|r| r.ttc)),
            num_lane_changes: self.lane_changes(),
        }
    }
}

/// What one generated recording holds, for the CLI to print.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RecordingSummary {
    /// Recording id (file prefix `NN_`).
    pub id: u32,
    /// Frames at 25 Hz.
    pub frames: u32,
    /// Recorded duration (s), `frames / 25`.
    pub duration: f64,
    /// Tracks (vehicles) in the recording.
    pub vehicles: usize,
    /// Tracks of class `Car`.
    pub cars: usize,
    /// Tracks of class `Truck`.
    pub trucks: usize,
    /// Rows of `tracks.csv`.
    pub rows: usize,
    /// Sum of `numLaneChanges`.
    pub lane_changes: usize,
    /// Mean `|xVelocity|` over all rows (m/s).
    pub mean_speed: f64,
    /// Mean `thw` over the rows where it is defined (s), 0 if none.
    pub mean_time_headway: f64,
    /// Observed density: rows per frame per km of section and per lane (vehicles/km/lane).
    pub mean_density: f64,
    /// `totalDrivenDistance` (m).
    pub total_driven_distance: f64,
    /// `totalDrivenTime` (s).
    pub total_driven_time: f64,
}

/// Running totals over the tracks of one recording.
#[derive(Debug, Default)]
pub(crate) struct Totals {
    metas: Vec<TrackMeta>,
    rows: usize,
    speed_sum: f64,
    thw_sum: f64,
    thw_count: usize,
}

impl Totals {
    pub(crate) fn add(&mut self, track: &Track) {
        self.rows += track.rows.len();
        for row in &track.rows {
            self.speed_sum += row.x_velocity.abs();
            if row.thw > 0.0 {
                self.thw_sum += row.thw;
                self.thw_count += 1;
            }
        }
        self.metas.push(track.meta());
    }

    pub(crate) fn summary(&self, cfg: &GeneratorConfig, id: u32) -> RecordingSummary {
        let frames = cfg.frames();
        let lane_km = cfg.section_length / 1000.0 * 2.0 * cfg.lanes as f64;
        let count = |class| self.metas.iter().filter(|m| m.class == class).count();
        RecordingSummary {
            id,
            frames,
            duration: f64::from(frames) / FRAME_RATE,
            vehicles: self.metas.len(),
            cars: count(Class::Car),
            trucks: count(Class::Truck),
            rows: self.rows,
            lane_changes: self.metas.iter().map(|m| m.num_lane_changes as usize).sum(),
            mean_speed: if self.rows > 0 {
                self.speed_sum / self.rows as f64
            } else {
                0.0
            },
            mean_time_headway: if self.thw_count > 0 {
                self.thw_sum / self.thw_count as f64
            } else {
                0.0
            },
            mean_density: self.rows as f64 / f64::from(frames) / lane_km,
            total_driven_distance: self.metas.iter().map(|m| m.traveled_distance).sum(),
            total_driven_time: self
                .metas
                .iter()
                .map(|m| f64::from(m.num_frames))
                .sum::<f64>()
                / FRAME_RATE,
        }
    }
}

fn csv_error(path: &Path, error: csv::Error) -> DataError {
    let source = match error.into_kind() {
        csv::ErrorKind::Io(source) => source,
        other => std::io::Error::other(format!("{other:?}")),
    };
    DataError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Formats `value` with `decimals` decimals, never as `-0.00`.
fn fixed(buf: &mut String, value: f64, decimals: usize) {
    let value = if value.abs() < 0.5 * 10f64.powi(-(decimals as i32)) {
        0.0
    } else {
        value
    };
    let _ = write!(buf, "{value:.decimals$}");
}

/// A CSV file written record by record from reused field buffers.
struct Sheet {
    path: PathBuf,
    writer: csv::Writer<File>,
    fields: Vec<String>,
}

impl Sheet {
    fn create(path: PathBuf, header: &[&str]) -> Result<Self> {
        let mut writer = csv::Writer::from_path(&path).map_err(|e| csv_error(&path, e))?;
        writer
            .write_record(header)
            .map_err(|e| csv_error(&path, e))?;
        Ok(Self {
            path,
            writer,
            fields: vec![String::new(); header.len()],
        })
    }

    fn field(&mut self, k: usize) -> &mut String {
        &mut self.fields[k]
    }

    fn int(&mut self, k: usize, value: impl std::fmt::Display) {
        let _ = write!(self.fields[k], "{value}");
    }

    fn float(&mut self, k: usize, value: f64, decimals: usize) {
        fixed(&mut self.fields[k], value, decimals);
    }

    fn emit(&mut self) -> Result<()> {
        self.writer
            .write_record(&self.fields)
            .map_err(|e| csv_error(&self.path, e))?;
        for field in &mut self.fields {
            field.clear();
        }
        Ok(())
    }

    fn finish(mut self) -> Result<()> {
        self.writer.flush().map_err(|source| DataError::Io {
            path: self.path.clone(),
            source,
        })
    }
}

/// Streams the tracks of one recording into `NN_tracks.csv` in id order (tracks finishing out
/// of order wait in a buffer), then writes the two meta files.
pub(crate) struct RecordingWriter {
    dir: PathBuf,
    id: u32,
    tracks: Sheet,
    pending: BTreeMap<u32, Track>,
    next_id: u32,
    totals: Totals,
}

impl RecordingWriter {
    pub(crate) fn create(dir: &Path, id: u32) -> Result<Self> {
        let [_, _, tracks] = format::file_names(id);
        Ok(Self {
            dir: dir.to_path_buf(),
            id,
            tracks: Sheet::create(dir.join(tracks), &format::TRACKS)?,
            pending: BTreeMap::new(),
            next_id: 1,
            totals: Totals::default(),
        })
    }

    pub(crate) fn push(&mut self, track: Track) -> Result<()> {
        self.pending.insert(track.id, track);
        while let Some(track) = self.pending.remove(&self.next_id) {
            self.write_track(&track)?;
            self.totals.add(&track);
            self.next_id += 1;
        }
        Ok(())
    }

    fn write_track(&mut self, track: &Track) -> Result<()> {
        let sheet = &mut self.tracks;
        for r in &track.rows {
            sheet.int(0, r.frame);
            sheet.int(1, track.id);
            sheet.float(2, r.x, 2);
            sheet.float(3, r.y, 2);
            sheet.float(4, track.length, 2);
            sheet.float(5, track.width, 2);
            sheet.float(6, r.x_velocity, 2);
            sheet.float(7, r.y_velocity, 2);
            sheet.float(8, r.x_acceleration, 3);
            sheet.float(9, r.y_acceleration, 3);
            sheet.float(10, r.front_sight_distance, 2);
            sheet.float(11, r.back_sight_distance, 2);
            sheet.float(12, r.dhw, 2);
            sheet.float(13, r.thw, 3);
            sheet.float(14, r.ttc, 3);
            sheet.float(15, r.preceding_x_velocity, 2);
            let ids = [
                r.preceding_id,
                r.following_id,
                r.left_preceding_id,
                r.left_alongside_id,
                r.left_following_id,
                r.right_preceding_id,
                r.right_alongside_id,
                r.right_following_id,
                r.lane_id,
            ];
            for (k, value) in ids.into_iter().enumerate() {
                sheet.int(16 + k, value);
            }
            sheet.emit()?;
        }
        Ok(())
    }

    pub(crate) fn finish(self, cfg: &GeneratorConfig) -> Result<RecordingSummary> {
        if let Some((&id, _)) = self.pending.iter().next() {
            return Err(DataError::Io {
                path: self.tracks.path.clone(),
                source: std::io::Error::other(format!(
                    "track {} never finished ({id} did)",
                    self.next_id
                )),
            });
        }
        self.tracks.finish()?;
        let [recording, tracks_meta, _] = format::file_names(self.id);
        let mut sheet = Sheet::create(self.dir.join(tracks_meta), &format::TRACKS_META)?;
        for m in &self.totals.metas {
            sheet.int(0, m.id);
            sheet.float(1, m.width, 2);
            sheet.float(2, m.height, 2);
            sheet.int(3, m.initial_frame);
            sheet.int(4, m.final_frame);
            sheet.int(5, m.num_frames);
            sheet.field(6).push_str(m.class.as_str());
            sheet.int(7, m.driving_direction);
            sheet.float(8, m.traveled_distance, 2);
            sheet.float(9, m.min_x_velocity, 2);
            sheet.float(10, m.max_x_velocity, 2);
            sheet.float(11, m.mean_x_velocity, 2);
            sheet.float(12, m.min_dhw, 2);
            sheet.float(13, m.min_thw, 3);
            sheet.float(14, m.min_ttc, 3);
            sheet.int(15, m.num_lane_changes);
            sheet.emit()?;
        }
        sheet.finish()?;
        let summary = self.totals.summary(cfg, self.id);
        let mut sheet = Sheet::create(self.dir.join(recording), &format::RECORDING_META)?;
        sheet.int(0, self.id);
        sheet.int(1, FRAME_RATE as u32);
        sheet.int(2, cfg.location_id);
        sheet.float(3, cfg.speed_limit.unwrap_or(-1.0), 2);
        sheet.field(4).push_str(&cfg.month);
        sheet.field(5).push_str(&cfg.week_day);
        sheet.field(6).push_str(&cfg.start_time);
        sheet.float(7, summary.duration, 2);
        sheet.float(8, summary.total_driven_distance, 2);
        sheet.float(9, summary.total_driven_time, 2);
        sheet.int(10, summary.vehicles);
        sheet.int(11, summary.cars);
        sheet.int(12, summary.trucks);
        let join = |marks: Vec<f64>| {
            let mut text = String::new();
            for (k, m) in marks.into_iter().enumerate() {
                if k > 0 {
                    text.push(';');
                }
                fixed(&mut text, m, 2);
            }
            text
        };
        *sheet.field(13) = join(cfg.upper_lane_markings());
        *sheet.field(14) = join(cfg.lower_lane_markings());
        sheet.emit()?;
        sheet.finish()?;
        Ok(summary)
    }
}
