//! The nuScenes v1.0 tables the prediction adapter reads, field by field, as the devkit and the
//! dataset's schema documentation define them (nuscenes-devkit `docs/schema_nuscenes.md`;
//! `nuscenes/nuscenes.py` loads every table as a JSON array of records keyed by `token`).
//!
//! Each table is `<dataroot>/<version>/<table>.json`. Tokens are 32 hex digits; an empty string
//! means "none" in `prev` / `next` fields. Units: metres, microseconds, global (map) frame with z
//! up.
//!
//! | table | fields read | other fields of the format (ignored) |
//! |---|---|---|
//! | `scene` | `token`, `name` (`scene-0061`), `log_token` | `nbr_samples`, `first_sample_token`, `last_sample_token`, `description` |
//! | `sample` | `token`, `timestamp` (µs, integer), `scene_token` | `prev`, `next` |
//! | `sample_annotation` | `token`, `sample_token`, `instance_token`, `translation` `[x, y, z]` (box centre), `size` `[w, l, h]`, `rotation` `[w, x, y, z]` | `prev`, `next`, `attribute_tokens`, `visibility_token`, `num_lidar_pts`, `num_radar_pts` |
//! | `instance` | `token`, `category_token` | `nbr_annotations`, `first_annotation_token`, `last_annotation_token` |
//! | `category` | `token`, `name` (`vehicle.car`, `human.pedestrian.adult`, ...) | `description`, `index` (lidarseg) |
//! | `log` | `token`, `location` (the map name: `singapore-onenorth`, `boston-seaport`, ...) | `logfile`, `vehicle`, `date_captured` |
//!
//! The `map` table (raster masks of the drivable area, by log) and the sensor tables
//! (`sensor`, `calibrated_sensor`, `ego_pose`, `sample_data`) are not needed for prediction and
//! are not read; neither are `attribute` and `visibility`.
//!
//! # Headings
//! The yaw of a box is the direction of its rotated x axis projected on the ground plane
//! (the devkit's `quaternion_yaw`): for `q = [w, x, y, z]`,
//! `yaw = atan2(2 (w z + x y), w² + x² − y² − z²)`, which does not depend on the norm of `q`.

use std::path::Path;

use serde::Deserialize;

use crate::error::Result;
use crate::nuscenes::json::{bad, parse};
use crate::track::AgentClass;

/// A `scene` record: 20 s of driving, one log.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct SceneRecord {
    /// Token.
    pub token: String,
    /// The scene's name, `scene-NNNN` (the key of the split lists and of
    /// `prediction_scenes.json`).
    pub name: String,
    /// The log it was recorded in.
    pub log_token: String,
}

/// A `sample` record: one keyframe (2 Hz).
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct SampleRecord {
    /// Token.
    pub token: String,
    /// Time of the keyframe, microseconds (Unix epoch).
    pub timestamp: i64,
    /// The scene it belongs to.
    pub scene_token: String,
}

/// A `sample_annotation` record: one object's box at one sample.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct AnnotationRecord {
    /// Token.
    pub token: String,
    /// The sample (keyframe).
    pub sample_token: String,
    /// The object (track).
    pub instance_token: String,
    /// Box centre `[x, y, z]`, metres, global frame.
    pub translation: [f64; 3],
    /// Box size `[width, length, height]`, metres.
    pub size: [f64; 3],
    /// Box orientation, quaternion `[w, x, y, z]`.
    pub rotation: [f64; 4],
}

/// An `instance` record: one object tracked over a scene.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct InstanceRecord {
    /// Token.
    pub token: String,
    /// Its category.
    pub category_token: String,
}

/// A `category` record.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct CategoryRecord {
    /// Token.
    pub token: String,
    /// Dotted name, `vehicle.car`, `human.pedestrian.adult`, `movable_object.barrier`, ...
    pub name: String,
}

/// A `log` record.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct LogRecord {
    /// Token.
    pub token: String,
    /// The map location, which names the map expansion file `maps/expansion/<location>.json`.
    pub location: String,
}

/// Parses a table (a JSON array of records) and checks that tokens are unique.
///
/// # Errors
/// [`crate::DataError::Record`] naming the file, the 1-based record and the field.
pub fn parse_table<T: DeserializeRecord>(path: &Path, bytes: &[u8]) -> Result<Vec<T>> {
    let records: Vec<T> = parse(path, bytes)?;
    let mut seen = std::collections::HashSet::with_capacity(records.len());
    for (i, r) in records.iter().enumerate() {
        r.validate(path, i)?;
        if !seen.insert(r.token()) {
            return Err(bad(path, i, r.token(), "token", "duplicate token"));
        }
    }
    Ok(records)
}

/// A table record: it has a token and can check its own values.
pub trait DeserializeRecord: serde::de::DeserializeOwned {
    /// The record's token.
    fn token(&self) -> &str;

    /// Checks the values (finite numbers, ...); `index` is the 0-based record index.
    ///
    /// # Errors
    /// [`crate::DataError::Record`] naming the field.
    fn validate(&self, _path: &Path, _index: usize) -> Result<()> {
        Ok(())
    }
}

macro_rules! record_token {
    ($($t:ty),*) => {
        $(impl DeserializeRecord for $t {
            fn token(&self) -> &str {
                &self.token
            }
        })*
    };
}
record_token!(SceneRecord, InstanceRecord, CategoryRecord);

/// Latest timestamp accepted, µs (2^53: exact in f64, about the year 2255).
pub const MAX_TIMESTAMP: i64 = 1 << 53;

impl DeserializeRecord for SampleRecord {
    fn token(&self) -> &str {
        &self.token
    }

    fn validate(&self, path: &Path, index: usize) -> Result<()> {
        if (0..=MAX_TIMESTAMP).contains(&self.timestamp) {
            Ok(())
        } else {
            Err(bad(
                path,
                index,
                &self.token,
                "timestamp",
                format!("{} µs is not a time between 1970 and 2255", self.timestamp),
            ))
        }
    }
}

impl DeserializeRecord for LogRecord {
    fn token(&self) -> &str {
        &self.token
    }

    /// The location names a file: letters, digits, `-` and `_` only.
    fn validate(&self, path: &Path, index: usize) -> Result<()> {
        let ok = !self.location.is_empty()
            && self
                .location
                .bytes()
                .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_');
        if ok {
            Ok(())
        } else {
            Err(bad(
                path,
                index,
                &self.token,
                "location",
                format!("{:?} is not a map name", self.location),
            ))
        }
    }
}

impl DeserializeRecord for AnnotationRecord {
    fn token(&self) -> &str {
        &self.token
    }

    fn validate(&self, path: &Path, index: usize) -> Result<()> {
        let fail =
            |field: &str, message: String| Err(bad(path, index, &self.token, field, message));
        for (name, values) in [
            ("translation", &self.translation[..]),
            ("size", &self.size[..]),
            ("rotation", &self.rotation[..]),
        ] {
            if let Some(v) = values.iter().find(|v| !v.is_finite()) {
                return fail(name, format!("{v} is not finite"));
            }
        }
        for &v in &self.translation {
            if let Err(m) = crate::track::check_coordinate(v) {
                return fail("translation", m);
            }
        }
        if self.size.iter().any(|&s| s < 0.0) {
            return fail("size", format!("{:?} has a negative extent", self.size));
        }
        let [w, x, y, z] = self.rotation;
        let norm2 = w * w + x * x + y * y + z * z;
        if !(norm2.is_finite() && norm2 > 1e-12) {
            return fail(
                "rotation",
                format!("{:?} is not a rotation quaternion (norm 0)", self.rotation),
            );
        }
        Ok(())
    }
}

/// The yaw of a box rotation `q = [w, x, y, z]` (see the [module docs](self)).
pub fn quaternion_yaw(q: [f64; 4]) -> f64 {
    let [w, x, y, z] = q;
    (2.0 * (w * z + x * y)).atan2(w * w + x * x - y * y - z * z)
}

/// The agent class of a nuScenes category name: `vehicle.bicycle` is a cyclist, other
/// `vehicle.*` (cars, trucks, buses, trailers, construction and emergency vehicles,
/// motorcycles) vehicles, `human.pedestrian.*` pedestrians, everything else (`animal`,
/// `movable_object.*`, `static_object.*`) other.
pub fn category_class(name: &str) -> AgentClass {
    if name == "vehicle.bicycle" {
        AgentClass::Cyclist
    } else if name.starts_with("vehicle.") {
        AgentClass::Vehicle
    } else if name.starts_with("human.pedestrian.") {
        AgentClass::Pedestrian
    } else {
        AgentClass::Other
    }
}
