//! Argoverse 1.1 motion forecasting (Chang et al., CVPR 2019): folders of sequence CSV files
//! (see [`format`](mod@format)) into scenes and a dataset of agent-centric samples under the
//! official protocol. No HD map is read: this is the map-free setting.
//!
//! # Where the data comes from
//! The official archives (`forecasting_{train,val,test}_v1.1.tar.gz`, argoverse.org, licence
//! CC BY-NC-SA 4.0), or the 3,900 public sequences `data/<n>.csv` of the GitHub repository
//! `Paulliant/argoverse-forecaster` (the same format and licence). Neither is
//! redistributable here: the files are fetched, never committed; the tests use fixtures
//! written by `scripts/argoverse1_fixtures.py` in the same layout.
//!
//! # Layouts and splits
//! [`sequence_files`] finds the files of a split under `path`:
//! - **the released layout**: `path/train/data/*.csv`, `path/val/data/*.csv`,
//!   `path/test_obs/data/*.csv` (or the same folders without `data/`): the split's folder;
//! - **a numbered folder** (`path/*.csv`, every stem a sequence number, as the 3,900 public
//!   sequences): the project's fixed split by sequence number, [`numbered_split`]: numbers
//!   `≤ 2800` train, `2801..=3200` validation, `> 3200` test (2,730 / 394 / 776 of the 3,900
//!   files: 70.0 / 10.1 / 19.9 %). Blocks of consecutive numbers, not a hash, so that
//!   sequences recorded close together stay in one part. It was fixed before any training;
//!   `data/argoverse1/SHA256SUMS` lists every file of each part with its SHA-256.
//!
//! # Samples
//! The protocol: the focal `AGENT` is the target; 20 observed steps (the current step is the
//! 20th, frame 19) and 30 to predict; the surrounding agents are every other track as
//! observed up to the current step (only their histories enter a sample). With
//! [`Argoverse1Options::extra_targets`] every other track observed at all 50 steps (the `AV`
//! included) that travels at least [`EXTRA_TARGET_MIN_TRAVEL_M`] from its first to its last
//! step is a target too: for training only, since the leaderboard scores the `AGENT`. The
//! focal agents are chosen moving (every one of the 3,900 public ones travels more than
//! 5 m), while 60 % of the fully tracked other objects are parked or waiting; those are
//! counted in [`Argoverse1Stats::extra_targets_still`], not made targets. A test sequence
//! (20 steps) gives its target an all-masked future.
//!
//! # Shapes
//! Per sample, with [`SampleSpec::argoverse1`](crate::spec::SampleSpec::argoverse1): agents
//! `[N ≤ 32, 20, 8]`, future `[30, 2]` with mask `[30]`, no lanes.

pub mod format;
pub mod sequence;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::{DataError, Result};
use crate::sample::SceneIndex;
use crate::scene::{Scene, SceneMeta};
use crate::spec::SampleSpec;
use crate::split::Split;
use crate::windows::{Windows, dataset_of_windows};

pub use format::ObjectType;
pub use sequence::{Sequence, parse_sequence, read_sequence};

/// The distance (metres) from its first to its last position that a fully tracked track
/// must travel to be an extra target.
pub const EXTRA_TARGET_MIN_TRAVEL_M: f64 = 5.0;

/// The largest sequence number of the training part of [`numbered_split`].
pub const TRAIN_LAST: u64 = 2800;
/// The largest sequence number of the validation part of [`numbered_split`].
pub const VAL_LAST: u64 = 3200;

/// The part of the project's fixed split that sequence number `n` belongs to: train for
/// `n ≤ 2800`, val for `2801..=3200`, test above.
pub fn numbered_split(n: u64) -> Split {
    if n <= TRAIN_LAST {
        Split::Train
    } else if n <= VAL_LAST {
        Split::Val
    } else {
        Split::Test
    }
}

/// The folder name of a split in the released layout.
pub fn released_folder(split: Split) -> &'static str {
    match split {
        Split::Train => "train",
        Split::Val => "val",
        Split::Test => "test_obs",
    }
}

/// How [`sequence_files`] found the split.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Layout {
    /// The released `train/`, `val/`, `test_obs/` folders.
    Released,
    /// One folder of numbered files, split by [`numbered_split`].
    Numbered,
}

/// The sequence files of `split` under `path`, sorted by sequence number (by name where a
/// stem is not a number), and the layout they were found in.
///
/// # Errors
/// [`DataError::Io`] for an unreadable folder; [`DataError::InvalidConfig`] when `path` has
/// neither layout, or a numbered folder holds a `.csv` whose stem is not a number.
pub fn sequence_files(path: &Path, split: Split) -> Result<(Vec<PathBuf>, Layout)> {
    let folder = path.join(released_folder(split));
    if folder.is_dir() {
        let data = folder.join("data");
        let dir = if data.is_dir() { data } else { folder };
        let mut files = csv_files(&dir)?;
        files.sort_by_key(|p| (sequence_number(p).unwrap_or(u64::MAX), p.clone()));
        return Ok((files, Layout::Released));
    }
    let dir = if path.join("data").is_dir() && csv_files(path)?.is_empty() {
        path.join("data")
    } else {
        path.to_path_buf()
    };
    let files = csv_files(&dir)?;
    if files.is_empty() {
        return Err(DataError::InvalidConfig {
            what: "argoverse1",
            field: "path",
            reason: format!(
                "no {}/ folder and no *.csv in {} (give the folder holding train/, val/, \
                 test_obs/, or a folder of numbered sequence files)",
                released_folder(split),
                dir.display()
            ),
        });
    }
    let mut numbered = Vec::with_capacity(files.len());
    for f in files {
        let n = sequence_number(&f).ok_or_else(|| DataError::InvalidConfig {
            what: "argoverse1",
            field: "path",
            reason: format!(
                "{} is not named by a sequence number; a folder without train/, val/, \
                 test_obs/ is split by number",
                f.display()
            ),
        })?;
        if numbered_split(n) == split {
            numbered.push((n, f));
        }
    }
    numbered.sort();
    Ok((
        numbered.into_iter().map(|(_, f)| f).collect(),
        Layout::Numbered,
    ))
}

fn sequence_number(path: &Path) -> Option<u64> {
    path.file_stem()?.to_str()?.parse().ok()
}

fn csv_files(dir: &Path) -> Result<Vec<PathBuf>> {
    let entries = std::fs::read_dir(dir).map_err(|source| DataError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let mut files = Vec::new();
    for e in entries {
        let e = e.map_err(|source| DataError::Io {
            path: dir.to_path_buf(),
            source,
        })?;
        let p = e.path();
        if p.is_file() && p.extension().is_some_and(|x| x == "csv") {
            files.push(p);
        }
    }
    files.sort();
    Ok(files)
}

/// Options of the Argoverse 1 dataset.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Argoverse1Options {
    /// Also make every other track observed at all 50 steps a target (training only: the
    /// protocol scores the `AGENT`).
    pub extra_targets: bool,
}

/// Counts of an Argoverse 1 selection.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Argoverse1Stats {
    /// Sequences (files) read.
    pub sequences: usize,
    /// Data rows, summed over the sequences.
    pub rows: usize,
    /// Tracks, summed over the sequences.
    pub agents: usize,
    /// Samples (targets).
    pub samples: usize,
    /// Of them, targets other than the `AGENT` ([`Argoverse1Options::extra_targets`]).
    pub extra_targets: usize,
    /// Tracks observed at all 50 steps that travel less than [`EXTRA_TARGET_MIN_TRAVEL_M`]
    /// (not made extra targets, with the option; still surrounding agents).
    pub extra_targets_still: usize,
    /// Tracks other than the `AGENT` not observed at all 50 steps (not made extra targets,
    /// with the option; still surrounding agents).
    pub tracks_not_full: usize,
    /// Samples whose future is entirely masked (test sequences).
    pub samples_without_future: usize,
    /// Sequences whose mean step exceeds [`format::OFF_RATE_MEAN_STEP_S`] (dropped sweeps;
    /// read on the step grid like every sequence, as the devkit does).
    pub sequences_off_rate: usize,
    /// Sequences per `CITY_NAME`.
    pub cities: BTreeMap<String, usize>,
}

/// An Argoverse 1 selection as a dataset of samples.
#[derive(Debug, Clone)]
pub struct Argoverse1 {
    windows: Windows,
    stats: Argoverse1Stats,
    layout: Layout,
}

impl Argoverse1 {
    /// Loads the sequences of `split` under `path` (see [`sequence_files`]).
    ///
    /// # Errors
    /// As [`sequence_files`] and [`Argoverse1::from_files`].
    pub fn load(
        path: &Path,
        split: Split,
        spec: &SampleSpec,
        options: &Argoverse1Options,
    ) -> Result<Self> {
        let (files, layout) = sequence_files(path, split)?;
        let mut out = Self::from_files(&files, split, spec, options)?;
        out.layout = layout;
        Ok(out)
    }

    /// Loads the given sequence files as `split` (read in parallel, kept in the given order).
    ///
    /// # Errors
    /// [`DataError::InvalidConfig`] for an invalid spec, one whose rate is not 10 Hz or whose
    /// history is longer than the 20 observed steps or future longer than 30; the first file
    /// error in file order otherwise.
    pub fn from_files(
        files: &[PathBuf],
        split: Split,
        spec: &SampleSpec,
        options: &Argoverse1Options,
    ) -> Result<Self> {
        check_spec(spec)?;
        let sequences: Vec<Result<Sequence>> = files.par_iter().map(|f| read_sequence(f)).collect();
        let sequences = sequences.into_iter().collect::<Result<Vec<_>>>()?;
        Self::from_sequences(files.iter().cloned().zip(sequences), split, spec, options)
    }

    /// Builds the dataset from parsed sequences, each with the file it was read from (the
    /// samples name it).
    ///
    /// # Errors
    /// As [`Argoverse1::from_files`] for the spec.
    pub fn from_sequences(
        sequences: impl IntoIterator<Item = (PathBuf, Sequence)>,
        split: Split,
        spec: &SampleSpec,
        options: &Argoverse1Options,
    ) -> Result<Self> {
        check_spec(spec)?;
        let mut out = Argoverse1 {
            windows: Windows::new(1, spec),
            stats: Argoverse1Stats::default(),
            layout: Layout::Numbered,
        };
        for (file, seq) in sequences {
            let s = &mut out.stats;
            s.sequences += 1;
            s.rows += seq.rows;
            s.agents += seq.tracks.len();
            *s.cities.entry(seq.city.clone()).or_default() += 1;
            if seq.mean_step_s > format::OFF_RATE_MEAN_STEP_S {
                s.sequences_off_rate += 1;
            }
            let current = seq.current_step();
            let si = out.windows.scenes.len();
            out.windows.entries.push((si, seq.agent, current));
            if !seq.has_future() {
                s.samples_without_future += 1;
            }
            let all = seq.steps;
            for (ti, t) in seq.tracks.iter().enumerate() {
                if ti == seq.agent {
                    continue;
                }
                if t.len() == all && seq.has_future() {
                    let travel = match (t.x.first(), t.y.first(), t.x.last(), t.y.last()) {
                        (Some(x0), Some(y0), Some(x1), Some(y1)) => (x1 - x0).hypot(y1 - y0),
                        _ => 0.0,
                    };
                    if travel < EXTRA_TARGET_MIN_TRAVEL_M {
                        s.extra_targets_still += 1;
                    } else if options.extra_targets {
                        out.windows.entries.push((si, ti, current));
                        s.extra_targets += 1;
                    }
                } else {
                    s.tracks_not_full += 1;
                }
            }
            out.windows.scenes.push(SceneIndex::new(Scene {
                meta: SceneMeta {
                    dataset: "argoverse1".into(),
                    split,
                    scene_id: seq.id.clone(),
                    file: file.display().to_string(),
                    frame_rate: format::FRAME_RATE,
                },
                tracks: seq.tracks,
                lanes: Vec::new(),
            }));
        }
        out.stats.samples = out.windows.entries.len();
        Ok(out)
    }

    /// The selection's counts.
    pub fn stats(&self) -> &Argoverse1Stats {
        &self.stats
    }

    /// The layout the files were found in.
    pub fn layout(&self) -> Layout {
        self.layout
    }

    /// The scenes, one per sequence.
    pub fn scenes(&self) -> impl Iterator<Item = &Scene> {
        self.windows.scenes()
    }
}

/// The spec checks of [`Argoverse1::from_files`].
fn check_spec(spec: &SampleSpec) -> Result<()> {
    spec.validate()?;
    let bad = |field: &'static str, reason: String| DataError::InvalidConfig {
        what: "argoverse1",
        field,
        reason,
    };
    if (spec.rate_hz - format::FRAME_RATE).abs() > 1e-9 {
        return Err(bad(
            "rate_hz",
            format!(
                "Argoverse 1 sequences are sampled at {} Hz, not {} Hz",
                format::FRAME_RATE,
                spec.rate_hz
            ),
        ));
    }
    if spec.history > format::OBSERVED_STEPS || spec.future > format::FUTURE_STEPS {
        return Err(bad(
            "history",
            format!(
                "a sequence has {} observed and {} future steps; the spec asks for {} and {}",
                format::OBSERVED_STEPS,
                format::FUTURE_STEPS,
                spec.history,
                spec.future
            ),
        ));
    }
    Ok(())
}

dataset_of_windows!(Argoverse1);
