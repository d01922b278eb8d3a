//! The nuScenes map expansion (v1.3 and later): `maps/expansion/<location>.json`, one file per
//! map location, read by the devkit's `map_expansion/map_api.py` (`NuScenesMap`).
//!
//! The file is one JSON object of layers. The adapter reads
//! - `lane`: records `{token, polygon_token, lane_type, from_edge_line_token,
//!   to_edge_line_token, left_lane_divider_segments, right_lane_divider_segments}` (only
//!   `token` and `lane_type` are used);
//! - `lane_connector`: records `{token, polygon_token}` (lanes through intersections);
//! - `arcline_path_3`: an object from lane / lane connector token to its centreline, a list of
//!   arcline paths (see [`super::arcline`]);
//! - `connectivity` (optional): token → `{incoming: [tokens], outgoing: [tokens]}`;
//! - `version` (optional, informative).
//!
//! The geometric layers (`polygon`, `line`, `node`) and the other layers (`drivable_area`,
//! `road_segment`, `road_block`, `ped_crossing`, `walkway`, `stop_line`, `carpark_area`,
//! `road_divider`, `lane_divider`, `traffic_light`) are skipped. Files older than v1.3 have no
//! `arcline_path_3`, which is then an error (as in the devkit, which refuses them).
//!
//! Lanes and lane connectors become [`MapLane`]s: id = token, centreline = the arcline paths
//! discretised at the resolution (1 m by default), flags `["lane", lane_type]` or
//! `["lane_connector"]`, successors = `connectivity[token].outgoing`. A record without an
//! arcline path (the devkit discretises it to nothing) is skipped and counted.
//!
//! # Shapes
//! `MapLane::centreline` is `[P, 2]` (the `x, y` of the discretised poses).

use std::collections::BTreeMap;
use std::path::Path;

use serde::Deserialize;

use crate::error::{DataError, Result};
use crate::nuscenes::arcline::{ArclinePath, discretize_lane};
use crate::nuscenes::json::parse;
use crate::scene::MapLane;

/// A `lane` record.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct LaneRecord {
    /// Token.
    pub token: String,
    /// `CAR` (or `BIKE`), where given.
    #[serde(default)]
    pub lane_type: Option<String>,
}

/// A `lane_connector` record.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct LaneConnectorRecord {
    /// Token.
    pub token: String,
}

/// A `connectivity` entry.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
pub struct Connectivity {
    /// Lanes that end where this one starts.
    #[serde(default)]
    pub incoming: Vec<String>,
    /// Lanes that start where this one ends.
    #[serde(default)]
    pub outgoing: Vec<String>,
}

/// The layers of a map expansion file that the adapter reads.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct MapExpansion {
    /// Map version (`"1.3"`).
    #[serde(default)]
    pub version: Option<String>,
    /// Lanes.
    pub lane: Vec<LaneRecord>,
    /// Lane connectors.
    pub lane_connector: Vec<LaneConnectorRecord>,
    /// Centrelines by lane / connector token.
    pub arcline_path_3: BTreeMap<String, Vec<ArclinePath>>,
    /// Successors and predecessors by token.
    #[serde(default)]
    pub connectivity: BTreeMap<String, Connectivity>,
}

/// Lanes made from a map expansion.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MapLanes {
    /// Every lane and lane connector with an arcline path, lanes first, in file order.
    pub lanes: Vec<MapLane>,
    /// Records of the `lane` and `lane_connector` layers.
    pub records: usize,
    /// Records without an `arcline_path_3` entry (skipped).
    pub without_arcline_path: usize,
}

impl MapExpansion {
    /// Parses a map expansion file and checks its arcline paths.
    ///
    /// # Errors
    /// [`DataError::Record`] naming the layer, the record and the field.
    pub fn parse(path: &Path, bytes: &[u8]) -> Result<Self> {
        let map: MapExpansion = parse(path, bytes)?;
        for (token, paths) in &map.arcline_path_3 {
            for (i, p) in paths.iter().enumerate() {
                p.check().map_err(|(field, message)| DataError::Record {
                    path: path.to_path_buf(),
                    record: format!("arcline_path_3 {token:?} [{i}]"),
                    field: field.to_string(),
                    message,
                })?;
            }
        }
        Ok(map)
    }

    /// Discretises every lane and lane connector at `resolution` metres.
    pub fn lanes(&self, resolution: f64) -> MapLanes {
        let mut out = MapLanes {
            records: self.lane.len() + self.lane_connector.len(),
            ..MapLanes::default()
        };
        let lanes = self.lane.iter().map(|l| {
            let mut flags = vec!["lane".to_string()];
            flags.extend(l.lane_type.clone());
            (&l.token, flags)
        });
        let connectors = self
            .lane_connector
            .iter()
            .map(|c| (&c.token, vec!["lane_connector".to_string()]));
        for (token, flags) in lanes.chain(connectors) {
            let Some(paths) = self.arcline_path_3.get(token).filter(|p| !p.is_empty()) else {
                out.without_arcline_path += 1;
                continue;
            };
            out.lanes.push(MapLane {
                id: token.clone(),
                centreline: discretize_lane(paths, resolution)
                    .into_iter()
                    .map(|p| [p[0], p[1]])
                    .collect(),
                left: None,
                right: None,
                flags,
                successors: self
                    .connectivity
                    .get(token)
                    .map(|c| c.outgoing.clone())
                    .unwrap_or_default(),
            });
        }
        out
    }
}
