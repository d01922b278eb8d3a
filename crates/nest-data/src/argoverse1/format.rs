//! The Argoverse 1.1 motion-forecasting file format (argoverse-api,
//! `argoverse/data_loading/argoverse_forecasting_loader.py`; the dataset's paper, Chang et al.,
//! CVPR 2019, section 4): one CSV file per sequence, `<sequence id>.csv`, in the folders
//! `train/data/`, `val/data/` and `test_obs/data/` of the released archives
//! (`forecasting_{train,val,test}_v1.1.tar.gz`).
//!
//! # Columns
//! A header row, then one row per track and time stamp, sorted by time stamp:
//!
//! | column | type | meaning |
//! |---|---|---|
//! | `TIMESTAMP` | float | seconds (the LiDAR sweep's time stamp) |
//! | `TRACK_ID` | string | track id, a UUID, unique within the sequence |
//! | `OBJECT_TYPE` | string | one of [`OBJECT_TYPES`]: the ego vehicle, the focal agent, any other tracked object |
//! | `X`, `Y` | float | centroid, metres, city frame |
//! | `CITY_NAME` | string | `PIT` or `MIA`, the same in every row |
//!
//! Columns are matched by name (any order; extra columns are ignored).
//!
//! # Steps
//! A sequence is 5 s at 10 Hz: 50 distinct time stamps, the first 20 observed (2 s) and the
//! last 30 to predict (3 s); a test sequence has the 20 observed ones only. The devkit and
//! the leaderboard index a sequence's steps by the order of its distinct time stamps
//! (`seq_df["TIMESTAMP"].unique()`), not by the values, and so does this adapter: step `k` is
//! the `k`-th distinct time stamp.
//!
//! The values are nevertheless checked, because a file in milliseconds, nanoseconds or
//! resampled to another rate would otherwise be read as 10 Hz. In the 3,900 public sequences
//! the mean step over a sequence ranges from 0.098 s to 0.31 s (dropped sweeps: 16 % of them
//! have a mean step above 0.12 s, counted in `sequences_off_rate`); a sequence whose mean step
//! lies outside [`MIN_MEAN_STEP_S`]`..=`[`MAX_MEAN_STEP_S`] is refused as not a 10 Hz log.

use crate::track::AgentClass;

/// The columns every sequence file must have.
pub const COLUMNS: [&str; 6] = [
    "TIMESTAMP",
    "TRACK_ID",
    "OBJECT_TYPE",
    "X",
    "Y",
    "CITY_NAME",
];

/// The object types: the ego vehicle (`AV`), the focal agent to predict (`AGENT`), and every
/// other tracked object (`OTHERS`).
pub const OBJECT_TYPES: [&str; 3] = ["AV", "AGENT", "OTHERS"];

/// Sampling rate, Hz.
pub const FRAME_RATE: f64 = 10.0;

/// Observed steps of a sequence, including the current (last observed) one.
pub const OBSERVED_STEPS: usize = 20;

/// Steps to predict after the current one.
pub const FUTURE_STEPS: usize = 30;

/// Smallest mean step of a sequence accepted as a 10 Hz log, seconds.
pub const MIN_MEAN_STEP_S: f64 = 0.05;

/// Largest mean step of a sequence accepted as a 10 Hz log with dropped sweeps, seconds
/// (the public sequences reach 0.31 s).
pub const MAX_MEAN_STEP_S: f64 = 0.4;

/// A mean step above this (seconds) counts the sequence as off-rate in the statistics.
pub const OFF_RATE_MEAN_STEP_S: f64 = 0.12;

/// The role of a track, from `OBJECT_TYPE`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum ObjectType {
    /// The autonomous (ego) vehicle.
    Av,
    /// The focal agent, the target of the protocol.
    Agent,
    /// Any other tracked object.
    Others,
}

impl ObjectType {
    /// Parses the column's text.
    pub fn parse(text: &str) -> Option<Self> {
        match text {
            "AV" => Some(ObjectType::Av),
            "AGENT" => Some(ObjectType::Agent),
            "OTHERS" => Some(ObjectType::Others),
            _ => None,
        }
    }

    /// The class given to the track. Argoverse 1 does not say what an `OTHERS` object is;
    /// the tracker follows vehicles above all (the dataset paper), and the focal agents are
    /// vehicles by selection, so every track is a vehicle.
    pub fn class(self) -> AgentClass {
        AgentClass::Vehicle
    }
}
