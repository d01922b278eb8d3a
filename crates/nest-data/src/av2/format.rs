//! The Argoverse 2 motion-forecasting file format: the columns of `scenario_<id>.parquet`, the
//! object types and track categories, as the dataset's devkit defines them
//! (`argoverse/av2-api`, `src/av2/datasets/motion_forecasting/data_schema.py` and
//! `scenario_serialization.py`; the map in `src/av2/map/map_api.py`, `lane_segment.py`).
//!
//! A scenario folder holds `scenario_<id>.parquet` and `log_map_archive_<id>.json`.
//!
//! # `scenario_<id>.parquet`
//! One row per track and time step (only the steps at which the track was observed), columns
//! (any order; extra columns such as `map_id` and `slice_id` of older files are ignored):
//!
//! | column | type | meaning |
//! |---|---|---|
//! | `observed` | bool | the step lies in the observed part of the scenario (steps 0..=49) |
//! | `track_id` | string | track id, unique within the scenario |
//! | `object_type` | string | one of [`OBJECT_TYPES`] |
//! | `object_category` | int | [`TrackCategory`]: 0 fragment, 1 unscored, 2 scored, 3 focal |
//! | `timestep` | int | step index `0..num_timestamps`, 10 Hz |
//! | `position_x`, `position_y` | double | box centre, metres, city frame |
//! | `heading` | double | yaw, radians, counter-clockwise from the city frame's +x |
//! | `velocity_x`, `velocity_y` | double | instantaneous velocity, m/s |
//! | `scenario_id`, `focal_track_id`, `city` | string | scenario metadata, the same in every row |
//! | `start_timestamp`, `end_timestamp` | int or double | nanoseconds (not read) |
//! | `num_timestamps` | int | steps of the full scenario (110, also in the test split) |
//!
//! Train and val scenarios have 110 steps: 50 observed (5 s) and 60 to predict (6 s). The test
//! split has only the 50 observed steps. The adapter also accepts integer `track_id`s, a
//! `track_category` column in place of `object_category`, and category names
//! (`"FOCAL_TRACK"`) in place of numbers.
//!
//! # `log_map_archive_<id>.json`
//! `{"lane_segments": {id: segment}, "drivable_areas": {...}, "pedestrian_crossings": {...}}`;
//! a lane segment has `id` (int), `lane_type` (`VEHICLE`, `BIKE`, `BUS`), `is_intersection`,
//! `left_lane_boundary` / `right_lane_boundary` (polylines of `{"x", "y", "z"}` points in
//! metres, city frame, in driving direction), `successors` / `predecessors` (lane ids, possibly
//! of lanes outside this scenario's map), `left_neighbor_id` / `right_neighbor_id` and the lane
//! mark types. Some files also carry a `centerline`; the devkit ignores it and derives the
//! centreline from the boundaries, and so does [`super::map`].

use serde::{Deserialize, Serialize};

use crate::track::AgentClass;

/// The per-state columns every scenario file must have.
pub const STATE_COLUMNS: [&str; 10] = [
    "observed",
    "track_id",
    "object_type",
    "object_category",
    "timestep",
    "position_x",
    "position_y",
    "heading",
    "velocity_x",
    "velocity_y",
];

/// Scenario metadata columns, read when present (the same value in every row).
pub const META_COLUMNS: [&str; 4] = ["scenario_id", "focal_track_id", "city", "num_timestamps"];

/// Accepted in place of `object_category` (some converted copies use the devkit's class name).
pub const CATEGORY_ALIAS: &str = "track_category";

/// The devkit's `ObjectType` values, in its order.
pub const OBJECT_TYPES: [&str; 10] = [
    "vehicle",
    "pedestrian",
    "motorcyclist",
    "cyclist",
    "bus",
    "static",
    "background",
    "construction",
    "riderless_bicycle",
    "unknown",
];

/// Steps per second of the scenarios.
pub const FRAME_RATE: f64 = 10.0;

/// Points of a derived lane centreline: the devkit's `NUM_CENTERLINE_INTERP_PTS`
/// (`av2/geometry/interpolate.py`).
pub const CENTERLINE_POINTS: usize = 10;

/// The class of an `object_type`: vehicles, buses and motorcyclists are vehicles (as
/// [`AgentClass::Vehicle`] documents), cyclists cyclists, pedestrians pedestrians, and the
/// static, background, construction, riderless-bicycle and unknown objects [`AgentClass::Other`].
/// `None` for a string that is not one of [`OBJECT_TYPES`].
pub fn agent_class(object_type: &str) -> Option<AgentClass> {
    Some(match object_type {
        "vehicle" | "bus" | "motorcyclist" => AgentClass::Vehicle,
        "pedestrian" => AgentClass::Pedestrian,
        "cyclist" => AgentClass::Cyclist,
        "static" | "background" | "construction" | "riderless_bicycle" | "unknown" => {
            AgentClass::Other
        }
        _ => return None,
    })
}

/// The devkit's `TrackCategory`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TrackCategory {
    /// 0: a low-quality track that may have only a few observations.
    TrackFragment,
    /// 1: a track of reasonable quality, not scored (context only).
    UnscoredTrack,
    /// 2: a high-quality track scored in the multi-agent challenge.
    ScoredTrack,
    /// 3: the track the scenario was made for, scored in the single-agent challenge.
    FocalTrack,
}

impl TrackCategory {
    /// The category of the number used in the files.
    pub fn from_code(code: i64) -> Option<Self> {
        Some(match code {
            0 => TrackCategory::TrackFragment,
            1 => TrackCategory::UnscoredTrack,
            2 => TrackCategory::ScoredTrack,
            3 => TrackCategory::FocalTrack,
            _ => return None,
        })
    }

    /// The category of a devkit name (`"FOCAL_TRACK"`, case-insensitive) or a number as text.
    pub fn from_name(name: &str) -> Option<Self> {
        if let Ok(code) = name.trim().parse::<i64>() {
            return Self::from_code(code);
        }
        Some(match name.trim().to_ascii_uppercase().as_str() {
            "TRACK_FRAGMENT" => TrackCategory::TrackFragment,
            "UNSCORED_TRACK" => TrackCategory::UnscoredTrack,
            "SCORED_TRACK" => TrackCategory::ScoredTrack,
            "FOCAL_TRACK" => TrackCategory::FocalTrack,
            _ => return None,
        })
    }

    /// The number used in the files.
    pub fn code(self) -> i64 {
        self as i64
    }
}
