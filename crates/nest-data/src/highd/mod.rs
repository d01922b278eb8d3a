//! highD: the file format, the adapter and a generator of highway traffic written in the same
//! format. Files of the inD / rounD / exiD family (their track columns are `xCenter`, `yCenter`,
//! `heading`, ... instead of highD's bounding boxes) are recognised and rejected with an error
//! that says so; they are not read yet.

pub mod format;
pub mod generator;
pub mod reader;

pub use reader::{
    Highd, HighdOptions, HighdStats, Recording, TrafficStats, parse_recording, read_recording,
    split_recordings,
};
