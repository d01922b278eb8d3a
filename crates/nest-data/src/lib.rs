//! # nest-data
//!
//! Dataset adapters that read the trajectory datasets' genuine on-disk formats, turn them into
//! agent-centric samples in the target's frame, and collate them into padded batches.
//!
//! - Core types: [`Track`], [`MapLane`], [`Scene`], [`SampleSpec`] (with the protocol presets),
//!   [`Sample`], [`Batch`] (`[B, N, T_h, F]` agents, `[B, L, P, F_l]` lanes, `[B, T_f, 2]`
//!   futures), the [`Dataset`] trait and the seeded parallel [`Loader`], the on-disk
//!   [`SampleCache`].
//! - Adapters: [`eth_ucy`] (leave-one-out folds, Social-GAN windows, bundled data),
//!   [`highd`] (highD / inD / rounD / exiD CSV triples, plus a generator of highD-format
//!   traffic), [`av2`] (Argoverse 2 motion-forecasting Parquet scenarios with their JSON
//!   vector maps, four real scenarios bundled), [`nuscenes`] (v1.0 tables,
//!   prediction-challenge split, map-expansion lanes) and [`ngsim`] (the NGSIM-layout `.mat`
//!   files of CS-LSTM / STDAN / BAT, read with a MATLAB level-5 reader, and the raw US-101 /
//!   I-80 trajectory files), [`argoverse1`] (Argoverse 1.1 forecasting sequence CSVs, the
//!   released layout or a numbered folder with the project's fixed split), [`commonroad`]
//!   (CommonRoad 2020a scenario XML: obstacles' trajectories and lanelets; nine real NGSIM
//!   US-101 scenarios bundled as a test set).
//!
//! Splits are by recording, scene or file, never by random window. Every random choice is
//! seeded. Bad input is a [`DataError`] naming the file, the row and the column.

pub mod argoverse1;
pub mod av2;
pub mod batch;
pub mod batch_file;
pub mod cache;
pub mod commonroad;
pub mod dataset;
mod error;
pub mod eth_ucy;
pub mod frame;
pub mod highd;
pub mod ngsim;
pub mod nuscenes;
pub mod registry;
pub mod sample;
pub mod scene;
pub mod spec;
pub mod split;
pub mod synthetic;
pub mod track;
mod windows;

pub use batch::{Batch, Collated};
pub use cache::SampleCache;
pub use dataset::{Dataset, Loader};
pub use error::{DataError, Result};
pub use frame::Frame2;
pub use sample::{AgentHistory, LaneSample, Sample, SceneIndex};
pub use scene::{MapLane, Scene, SceneMeta};
pub use spec::{Kinematics, SampleSpec};
pub use split::{Selection, Split};
pub use track::{AgentClass, Track};
