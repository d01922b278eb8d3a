//! nuScenes (v1.0) for trajectory prediction: the tables ([`schema`]), the prediction-challenge
//! split ([`splits`]), the map expansion ([`map`]) with its arcline paths discretised into lane
//! centrelines ([`arcline`]), and the adapter ([`reader`]) that turns a dataroot into the
//! challenge's samples (2 Hz keyframes, 4 past + current, 12 future, lanes in the map extent
//! around the target).
//!
//! The dataset may not be redistributed: the adapter is tested on a hand-built dataroot in the
//! genuine schema (`tests/fixtures/nuscenes`, written by `scripts/nuscenes_fixture.py`), against
//! values the real nuscenes-devkit computes on it (`scripts/nuscenes_golden.py`). It reads a real
//! v1.0-mini or v1.0-trainval dataroot unchanged.

pub mod arcline;
mod json;
pub mod map;
pub mod reader;
pub mod schema;
pub mod splits;

pub use arcline::{ArclinePath, discretize_lane};
pub use map::{MapExpansion, MapLanes};
pub use reader::{Nuscenes, NuscenesOptions, NuscenesStats, Parts, Tables, locate, source_files};
pub use schema::{category_class, parse_table, quaternion_yaw};
pub use splits::{Target, devkit_split, parse_prediction_scenes, split_scenes};
