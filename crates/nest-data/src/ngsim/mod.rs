//! NGSIM (US-101, I-80): the two forms the trajectory-prediction literature reads it in.
//!
//! - [`mat`]: the **NGSIM-layout `.mat`** files of CS-LSTM's `preprocess_data.m`
//!   (`TrainSet.mat`, `ValSet.mat`, `TestSet.mat`, with a `traj` matrix and a `tracks` cell
//!   array) and of the models built on its loader (STDAN, BAT, and BAT's MoCAD files), read
//!   with a small MATLAB level-5 reader ([`mat5`]);
//! - [`csv`]: the **raw public NGSIM trajectory files**, the per-period US-101 / I-80 files
//!   (`Vehicle_ID, Frame_ID, ..., Time_Headway`), comma-separated with a header or
//!   whitespace-separated without one.
//!
//! # Units and coordinates
//! NGSIM records at 10 Hz, in feet: `Local_X` is the lateral position of the *front centre*
//! of the vehicle from the left edge of the section (in the direction of travel), `Local_Y`
//! its longitudinal position along the section. Both adapters keep the front-centre reference
//! point (as CS-LSTM and its descendants do) and map to one right-handed world frame in
//! metres in which traffic drives towards +x and the left edge (the median) is towards +y:
//! `x = 0.3048 · Local_Y`, `y = −0.3048 · Local_X` ([`to_world`]). This is the highD
//! adapter's convention, so the two highway datasets look alike to the model.
//!
//! # Samples
//! [`SampleSpec::ngsim`] (5 Hz, 16 observed steps including the current one = 3 s, 25 future
//! steps = 5 s), i.e. CS-LSTM's `t_h = 30`, `t_f = 50`, `d_s = 2`: every 2nd frame. Nothing is
//! interpolated: a step whose frame is not annotated is masked. Surrounding agents are every
//! vehicle of the same scene (NGSIM dataset id / file) annotated at some observed step within
//! `range_m` of the target, nearest first up to `max_agents` (the shared rule of
//! [`SceneIndex::build`](crate::sample::SceneIndex::build)), not only the vehicles of CS-LSTM's
//! 13 × 3 grid (at most 90 ft ahead or behind, in the target's and the adjacent lanes, at the
//! current frame). The grid's vehicles that have a track are in this set unless the
//! `max_agents` cap drops them (the drops are counted in `dropped_agents`; the tests check the
//! grid against it). NGSIM files carry no lane geometry, so samples have no lanes.

pub mod csv;
pub mod mat;
pub mod mat5;

pub use self::csv::{CsvOptions, CsvSplit, NgsimCsv, NgsimCsvStats, NgsimRecording, parse_csv};
pub use self::mat::{NgsimMat, NgsimMatFile, NgsimMatStats, TrajLayout, TrajRow, parse_mat};

use crate::error::{DataError, Result};
use crate::spec::SampleSpec;

/// Metres per foot.
pub const FOOT: f64 = 0.3048;
/// NGSIM's frame rate, Hz.
pub const FRAME_RATE: f64 = 10.0;

/// NGSIM `(Local_X, Local_Y)` in feet to world metres (traffic towards +x, left edge towards
/// +y).
pub fn to_world(local_x_ft: f64, local_y_ft: f64) -> [f64; 2] {
    [FOOT * local_y_ft, -FOOT * local_x_ft]
}

/// Frames between two steps of `spec` at NGSIM's 10 Hz.
///
/// # Errors
/// [`DataError::InvalidConfig`] for an invalid spec or a rate that does not divide 10 Hz.
pub(crate) fn frame_step(spec: &SampleSpec, what: &'static str) -> Result<i64> {
    spec.validate()?;
    let ratio = FRAME_RATE / spec.rate_hz;
    if (ratio - ratio.round()).abs() > 1e-9 || ratio < 1.0 {
        return Err(DataError::InvalidConfig {
            what,
            field: "rate_hz",
            reason: format!("{FRAME_RATE} Hz is not a multiple of {} Hz", spec.rate_hz),
        });
    }
    Ok(ratio.round() as i64)
}

/// 10 Hz NGSIM frames per step of `spec` (2 for [`SampleSpec::ngsim`]'s 5 Hz).
///
/// # Errors
/// As the adapters: an invalid spec or a rate that does not divide 10 Hz.
pub fn frames_per_step(spec: &SampleSpec) -> Result<usize> {
    Ok(frame_step(spec, "ngsim")? as usize)
}

/// The files of `path`: the file itself, or the files of the folder that `keep` accepts,
/// sorted by name.
pub(crate) fn files_of(
    path: &std::path::Path,
    keep: impl Fn(&std::path::Path) -> bool,
) -> Result<Vec<std::path::PathBuf>> {
    if !path.is_dir() {
        if !path.exists() {
            return Err(DataError::Io {
                path: path.to_path_buf(),
                source: std::io::Error::new(std::io::ErrorKind::NotFound, "no such file or folder"),
            });
        }
        return Ok(vec![path.to_path_buf()]);
    }
    let entries = std::fs::read_dir(path).map_err(|source| DataError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let mut files: Vec<std::path::PathBuf> = entries
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| p.is_file() && keep(p))
        .collect();
    files.sort();
    Ok(files)
}

/// Reads a whole file.
pub(crate) fn read_bytes(path: &std::path::Path) -> Result<Vec<u8>> {
    std::fs::read(path).map_err(|source| DataError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// The file stem as text (for scene ids).
pub(crate) fn stem(path: &std::path::Path) -> String {
    path.file_stem()
        .map_or_else(|| "file".into(), |s| s.to_string_lossy().into_owned())
}
