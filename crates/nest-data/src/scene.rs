//! Scenes: the tracks of one recording (or window), the lane map where the dataset has one,
//! and the metadata that says where it came from.

use serde::{Deserialize, Serialize};

use crate::split::Split;
use crate::track::Track;

/// A lane of the map: its centreline and, where known, its boundaries, in world metres.
///
/// # Shapes
/// `centreline`, `left` and `right` are polylines `[P, 2]` (points in driving order).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapLane {
    /// The dataset's id of the lane.
    pub id: String,
    /// Centreline points in driving order.
    pub centreline: Vec<[f64; 2]>,
    /// Left boundary, when the map has it.
    pub left: Option<Vec<[f64; 2]>>,
    /// Right boundary, when the map has it.
    pub right: Option<Vec<[f64; 2]>>,
    /// Lane type flags (dataset specific, e.g. `"highway"`, `"intersection"`).
    pub flags: Vec<String>,
    /// Ids of the lanes that follow this one.
    pub successors: Vec<String>,
}

/// Where a scene came from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneMeta {
    /// Dataset name (`"eth_ucy"`, `"highd"`, ...).
    pub dataset: String,
    /// The split the scene belongs to.
    pub split: Split,
    /// Recording, scene or file id (for example `"crowds_zara01.txt"` or `"highd/01/dir2"`).
    pub scene_id: String,
    /// The source file the tracks were read from.
    pub file: String,
    /// Frames per second of the frame counter in [`Track::frames`].
    pub frame_rate: f64,
}

/// The tracks of one recording or window, with optional lanes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scene {
    /// Provenance and timing.
    pub meta: SceneMeta,
    /// Every agent's track.
    pub tracks: Vec<Track>,
    /// The lane map (empty when the dataset has none).
    pub lanes: Vec<MapLane>,
}
