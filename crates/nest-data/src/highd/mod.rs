//! highD (and inD / rounD / exiD where the columns agree): the file format, the adapter and a
//! generator of highway traffic written in the same format.

pub mod format;
pub mod generator;
pub mod reader;

pub use reader::{
    Highd, HighdOptions, HighdStats, Recording, TrafficStats, read_recording, split_recordings,
};
