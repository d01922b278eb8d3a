//! Agent tracks: one agent's states over the frames of a recording, in world coordinates.
//!
//! # Shapes
//! Every per-frame field has the length of `frames` (`[T]`); optional fields are present only
//! when the dataset records them (highD has velocities, accelerations and sizes; ETH/UCY only
//! positions). Nothing is interpolated: a frame without an annotation is simply absent.

use serde::{Deserialize, Serialize};

/// The largest absolute world coordinate (metres, or the file's unit before conversion) a
/// reader accepts: 10^6 m, a thousand kilometres from the dataset's origin. No recording of a
/// supported dataset comes near it (ETH/UCY scenes span tens of metres, highD sections 420 m,
/// city frames of nuScenes and Argoverse 2 a few kilometres), and below it squared distances
/// stay far from the `f32` range, so a value beyond it is a corrupt file, reported with its
/// file, line and column instead of failing later as a non-finite score.
pub const MAX_COORDINATE_M: f64 = 1.0e6;

/// `Err(message)` when the coordinate `v` exceeds [`MAX_COORDINATE_M`] in magnitude (or is
/// not finite); the readers wrap the message into their error with file, line and column.
///
/// # Errors
/// The message saying which bound `v` breaks.
pub fn check_coordinate(v: f64) -> std::result::Result<f64, String> {
    if !v.is_finite() {
        Err(format!("{v} is not finite"))
    } else if v.abs() > MAX_COORDINATE_M {
        Err(format!(
            "{v} is beyond the physical bound of {MAX_COORDINATE_M:e} m (|coordinate| <= MAX_COORDINATE_M)"
        ))
    } else {
        Ok(v)
    }
}

/// The class of a traffic agent.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AgentClass {
    /// Cars, trucks, buses, motorcycles.
    Vehicle,
    /// Pedestrians.
    Pedestrian,
    /// Cyclists.
    Cyclist,
    /// Anything else (animals, unknown, static objects).
    Other,
}

impl AgentClass {
    /// Every class, in the order of [`AgentClass::index`].
    pub const ALL: [AgentClass; 4] = [
        AgentClass::Vehicle,
        AgentClass::Pedestrian,
        AgentClass::Cyclist,
        AgentClass::Other,
    ];

    /// A dense index in `0..4` for embeddings.
    pub fn index(self) -> usize {
        self as usize
    }

    /// The lower-case name used in files and reports.
    pub fn name(self) -> &'static str {
        match self {
            AgentClass::Vehicle => "vehicle",
            AgentClass::Pedestrian => "pedestrian",
            AgentClass::Cyclist => "cyclist",
            AgentClass::Other => "other",
        }
    }
}

/// One agent's track in world coordinates (metres, seconds, radians).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Track {
    /// The dataset's id of the agent, as text (`"12"`, a nuScenes instance token, ...).
    pub id: String,
    /// The agent class.
    pub class: AgentClass,
    /// Frame numbers of the annotations, strictly increasing, in the recording's frame counter.
    pub frames: Vec<i64>,
    /// x position of the agent's centre, `[T]`.
    pub x: Vec<f64>,
    /// y position of the agent's centre, `[T]`.
    pub y: Vec<f64>,
    /// Velocity along x, `[T]`, when recorded.
    pub vx: Option<Vec<f64>>,
    /// Velocity along y, `[T]`, when recorded.
    pub vy: Option<Vec<f64>>,
    /// Acceleration along x, `[T]`, when recorded.
    pub ax: Option<Vec<f64>>,
    /// Acceleration along y, `[T]`, when recorded.
    pub ay: Option<Vec<f64>>,
    /// Heading (yaw, counter-clockwise from +x), `[T]`, when recorded.
    pub heading: Option<Vec<f64>>,
    /// Length along the heading, metres.
    pub length: Option<f64>,
    /// Width across the heading, metres.
    pub width: Option<f64>,
}

impl Track {
    /// A position-only track (the other fields absent).
    pub fn from_positions(
        id: impl Into<String>,
        class: AgentClass,
        frames: Vec<i64>,
        x: Vec<f64>,
        y: Vec<f64>,
    ) -> Self {
        Track {
            id: id.into(),
            class,
            frames,
            x,
            y,
            vx: None,
            vy: None,
            ax: None,
            ay: None,
            heading: None,
            length: None,
            width: None,
        }
    }

    /// Number of annotated frames.
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    /// Whether the track has no annotation.
    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// Index of `frame` in the track, if annotated. `O(log T)`.
    pub fn index_of(&self, frame: i64) -> Option<usize> {
        self.frames.binary_search(&frame).ok()
    }

    /// First and last annotated frame.
    pub fn span(&self) -> Option<(i64, i64)> {
        Some((*self.frames.first()?, *self.frames.last()?))
    }
}
