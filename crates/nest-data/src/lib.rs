//! # nest-data
//!
//! Dataset adapters that read the trajectory datasets' genuine on-disk formats (ETH/UCY, highD
//! and its siblings, nuScenes, NGSIM, Argoverse 2), turn them into agent-centric samples in the
//! target's frame, and collate them into padded batches (`[B, N, T_h, F]` agents, `[B, L, P, F_l]`
//! lanes, `[B, T_f, 2]` futures). Splits are by recording, scene or file, never by random window.
//!
//! The adapters are filled in by the data issues; this crate currently provides its error type
//! so that the rest of the workspace can depend on it.

mod error;

pub use error::{DataError, Result};
