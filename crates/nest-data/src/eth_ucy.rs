//! ETH/UCY pedestrians: the standard leave-one-scene-out folds, with Social-GAN windows.
//!
//! # Files
//! Tab-separated `frame ped x y` (metres), no header, 2.5 Hz with a frame step of 10 (a frame
//! counter at 25 per second). The bundled copy (`data/eth_ucy` in this crate, deduplicated from
//! the Social-GAN / Social-STGCNN split folders, see its `PROVENANCE.md`) holds the 22 distinct
//! files; [`fold_files`] says which of them make each fold's train, val and test split:
//! test = the held-out scene's whole recording(s), train / val = the `_train` / `_val` files of
//! the other scenes.
//!
//! # Windows (Social-GAN semantics)
//! In each file, windows of `T_h + T_f` (= 20) consecutive *distinct annotated frames* slide
//! with step 1 over the sorted list of distinct frames (a window may straddle a gap in the frame
//! numbers, exactly as in Social-GAN). A pedestrian is a *target* of a window when it is
//! annotated at every one of the window's frames (Social-GAN keeps only fully observed
//! pedestrians: it requires the first and last annotation to be the window's first and last
//! frames and then copies `T_h + T_f` rows, which a pedestrian with a gap does not have); a
//! window is kept when it has at least two targets, and every target of a kept window is one
//! sample. A pedestrian annotated at the window's first and last frames but missing a frame in
//! between (a deleted row, shifted frame numbers) is not a target but a neighbour with masked
//! steps, counted in [`EthUcyStats::targets_with_gaps`]; on the bundled files there is none.
//! Surrounding agents are all pedestrians annotated at some observed step of the window, with
//! per-step masks (Social-GAN itself drops the partially observed ones; keeping them adds no
//! future information).
//!
//! # Errors
//! Malformed lines are [`DataError::Parse`] naming the file, the 1-based line and the column
//! (`frame`, `ped`, `x`, `y`): wrong field count, unparsable or non-finite numbers, coordinates
//! beyond [`MAX_COORDINATE_M`](crate::track::MAX_COORDINATE_M), non-integral frame or
//! pedestrian ids (the token quoted as written), frames going backwards, duplicate (pedestrian,
//! frame) rows.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::dataset::Dataset;
use crate::error::{DataError, Result, out_of_range};
use crate::sample::{Sample, SceneIndex};
use crate::scene::{Scene, SceneMeta};
use crate::spec::SampleSpec;
use crate::split::Split;
use crate::track::{AgentClass, Track, check_coordinate};

/// Frames per second of the ETH/UCY frame counter (step 10 = 0.4 s).
pub const FRAME_RATE: f64 = 25.0;

/// The five leave-one-out folds, named by their test scene.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Fold {
    /// Test on ETH (biwi_eth).
    Eth,
    /// Test on Hotel (biwi_hotel).
    Hotel,
    /// Test on Univ (students001, students003).
    Univ,
    /// Test on Zara1 (crowds_zara01).
    Zara1,
    /// Test on Zara2 (crowds_zara02).
    Zara2,
}

/// Every recording stem of the benchmark.
const STEMS: [&str; 8] = [
    "biwi_eth",
    "biwi_hotel",
    "crowds_zara01",
    "crowds_zara02",
    "crowds_zara03",
    "students001",
    "students003",
    "uni_examples",
];

impl Fold {
    /// All folds in the conventional order.
    pub const ALL: [Fold; 5] = [Fold::Eth, Fold::Hotel, Fold::Univ, Fold::Zara1, Fold::Zara2];

    /// The fold's name (`"eth"`, `"hotel"`, `"univ"`, `"zara1"`, `"zara2"`).
    pub fn name(self) -> &'static str {
        match self {
            Fold::Eth => "eth",
            Fold::Hotel => "hotel",
            Fold::Univ => "univ",
            Fold::Zara1 => "zara1",
            Fold::Zara2 => "zara2",
        }
    }

    fn test_stems(self) -> &'static [&'static str] {
        match self {
            Fold::Eth => &["biwi_eth"],
            Fold::Hotel => &["biwi_hotel"],
            Fold::Univ => &["students001", "students003"],
            Fold::Zara1 => &["crowds_zara01"],
            Fold::Zara2 => &["crowds_zara02"],
        }
    }
}

impl std::str::FromStr for Fold {
    type Err = DataError;

    fn from_str(s: &str) -> Result<Self> {
        Fold::ALL
            .into_iter()
            .find(|f| f.name() == s)
            .ok_or_else(|| DataError::InvalidConfig {
                what: "eth_ucy",
                field: "fold",
                reason: format!("unknown fold {s:?} (expected eth, hotel, univ, zara1 or zara2)"),
            })
    }
}

/// The bundled copy of the benchmark files.
pub fn bundled_root() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/data/eth_ucy"))
}

/// The file names of a fold's split.
pub fn fold_files(fold: Fold, split: Split) -> Vec<String> {
    let test = fold.test_stems();
    match split {
        Split::Test => test.iter().map(|s| format!("{s}.txt")).collect(),
        Split::Train | Split::Val => STEMS
            .iter()
            .filter(|s| !test.contains(s))
            .map(|s| format!("{s}_{}.txt", split.name()))
            .collect(),
    }
}

/// Parses one ETH/UCY file into a scene (one track per pedestrian).
///
/// # Errors
/// See the [module docs](self).
pub fn parse_file(path: &Path, split: Split) -> Result<Scene> {
    let text = std::fs::read_to_string(path).map_err(|source| DataError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let name = path.file_name().map_or_else(
        || path.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    );
    parse_str(&text, path, &name, split)
}

/// Parses the text of an ETH/UCY file; `path` is only used in errors.
///
/// # Errors
/// See the [module docs](self).
pub fn parse_str(text: &str, path: &Path, scene_id: &str, split: Split) -> Result<Scene> {
    let err = |row: usize, column: &str, message: String| DataError::Parse {
        path: path.to_path_buf(),
        row,
        column: column.to_string(),
        message,
    };
    // Pedestrian id -> (frames, x, y).
    type Columns = (Vec<i64>, Vec<f64>, Vec<f64>);
    let mut peds: BTreeMap<i64, Columns> = BTreeMap::new();
    let mut last_frame = i64::MIN;
    for (i, line) in text.lines().enumerate() {
        let row = i + 1;
        if line.trim().is_empty() {
            continue;
        }
        let fields: Vec<&str> = line.split_whitespace().collect();
        if fields.len() != 4 {
            return Err(err(
                row,
                "line",
                format!("expected 4 fields (frame ped x y), found {}", fields.len()),
            ));
        }
        let number = |k: usize, column: &str| -> Result<f64> {
            let v: f64 = fields[k]
                .parse()
                .map_err(|_| err(row, column, format!("{:?} is not a number", fields[k])))?;
            if v.is_finite() {
                Ok(v)
            } else {
                Err(err(row, column, format!("{v} is not finite")))
            }
        };
        let integer = |k: usize, column: &str| -> Result<i64> {
            let v = number(k, column)?;
            if v.fract() == 0.0 && v.abs() < 9e15 {
                Ok(v as i64)
            } else {
                Err(err(
                    row,
                    column,
                    format!("{:?} is not an integer id", fields[k]),
                ))
            }
        };
        let coordinate = |k: usize, column: &str| -> Result<f64> {
            check_coordinate(number(k, column)?).map_err(|m| err(row, column, m))
        };
        let frame = integer(0, "frame")?;
        let ped = integer(1, "ped")?;
        let (x, y) = (coordinate(2, "x")?, coordinate(3, "y")?);
        if frame < last_frame {
            return Err(err(
                row,
                "frame",
                format!("frame {frame} after frame {last_frame}: time goes backwards"),
            ));
        }
        last_frame = frame;
        let entry = peds.entry(ped).or_default();
        if entry.0.last() == Some(&frame) {
            return Err(err(
                row,
                "frame",
                format!("duplicate row for pedestrian {ped} at frame {frame}"),
            ));
        }
        entry.0.push(frame);
        entry.1.push(x);
        entry.2.push(y);
    }
    let tracks = peds
        .into_iter()
        .map(|(ped, (frames, x, y))| {
            Track::from_positions(ped.to_string(), AgentClass::Pedestrian, frames, x, y)
        })
        .collect();
    Ok(Scene {
        meta: SceneMeta {
            dataset: "eth_ucy".into(),
            split,
            scene_id: scene_id.to_string(),
            file: path.display().to_string(),
            frame_rate: FRAME_RATE,
        },
        tracks,
        lanes: Vec::new(),
    })
}

/// Counts of an ETH/UCY split.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct EthUcyStats {
    /// Files read.
    pub files: usize,
    /// Annotation rows read.
    pub rows: usize,
    /// Distinct pedestrians, summed over files.
    pub agents: usize,
    /// Windows considered (every start position).
    pub windows_considered: usize,
    /// Windows kept (at least two targets).
    pub windows: usize,
    /// Samples (targets of kept windows).
    pub samples: usize,
    /// Windows dropped for having fewer than two targets.
    pub windows_fewer_than_two_targets: usize,
    /// Pedestrians annotated at a window's first and last frames but not at every frame in
    /// between, summed over the windows considered: not targets (a gap is a masked step, and
    /// Social-GAN keeps only fully observed targets), still neighbours with masked steps.
    #[serde(default)]
    pub targets_with_gaps: usize,
    /// Per file: `(file, kept windows, samples)`.
    pub per_file: Vec<(String, usize, usize)>,
}

/// One fold's split as a dataset of Social-GAN windows.
#[derive(Debug, Clone)]
pub struct EthUcy {
    scenes: Vec<SceneIndex>,
    /// `(scene, window start in the distinct-frame list, target track)`.
    entries: Vec<(usize, usize, usize)>,
    frames: Vec<Vec<i64>>,
    spec: SampleSpec,
    stats: EthUcyStats,
}

impl EthUcy {
    /// Loads `fold`'s `split` from `root` (see [`bundled_root`]).
    ///
    /// # Errors
    /// [`DataError::Io`] / [`DataError::Parse`] from the files, [`DataError::InvalidConfig`]
    /// for an invalid spec.
    pub fn load(root: &Path, fold: Fold, split: Split, spec: &SampleSpec) -> Result<Self> {
        let paths: Vec<PathBuf> = fold_files(fold, split)
            .iter()
            .map(|f| root.join(f))
            .collect();
        Self::from_files(&paths, split, spec)
    }

    /// Windows over arbitrary files in the ETH/UCY format.
    ///
    /// # Errors
    /// As [`EthUcy::load`].
    pub fn from_files(paths: &[PathBuf], split: Split, spec: &SampleSpec) -> Result<Self> {
        spec.validate()?;
        let seq = spec.history + spec.future;
        let mut scenes = Vec::new();
        let mut frames_of = Vec::new();
        let mut entries = Vec::new();
        let mut stats = EthUcyStats::default();
        for path in paths {
            let scene = parse_file(path, split)?;
            stats.files += 1;
            stats.rows += scene.tracks.iter().map(Track::len).sum::<usize>();
            stats.agents += scene.tracks.len();
            let index = SceneIndex::new(scene);
            let frames: Vec<i64> = index.frames().collect();
            let si = scenes.len();
            let (mut kept, mut samples) = (0, 0);
            for start in 0..(frames.len() + 1).saturating_sub(seq) {
                stats.windows_considered += 1;
                let window = &frames[start..start + seq];
                let last = window[seq - 1];
                let mut targets = Vec::new();
                for &(ti, row) in index.at(window[0]) {
                    let track = &index.scene.tracks[ti];
                    if track.index_of(last).is_none() {
                        continue;
                    }
                    // Track frames increase, so the window is fully annotated exactly when
                    // the `seq` rows from the first one are the window's frames.
                    if track.frames.get(row..row + seq) == Some(window) {
                        targets.push(ti);
                    } else {
                        stats.targets_with_gaps += 1;
                    }
                }
                targets.sort_unstable();
                if targets.len() < 2 {
                    stats.windows_fewer_than_two_targets += 1;
                    continue;
                }
                kept += 1;
                samples += targets.len();
                entries.extend(targets.into_iter().map(|ti| (si, start, ti)));
            }
            stats.windows += kept;
            stats.samples += samples;
            stats
                .per_file
                .push((index.scene.meta.scene_id.clone(), kept, samples));
            scenes.push(index);
            frames_of.push(frames);
        }
        Ok(EthUcy {
            scenes,
            entries,
            frames: frames_of,
            spec: spec.clone(),
            stats,
        })
    }

    /// The split's counts.
    pub fn stats(&self) -> &EthUcyStats {
        &self.stats
    }

    /// The parsed scenes (one per file).
    pub fn scenes(&self) -> impl Iterator<Item = &Scene> {
        self.scenes.iter().map(|s| &s.scene)
    }
}

impl Dataset for EthUcy {
    fn len(&self) -> usize {
        self.entries.len()
    }

    fn get(&self, i: usize) -> Result<Sample> {
        let &(si, start, ti) = self
            .entries
            .get(i)
            .ok_or_else(|| out_of_range(i, self.entries.len()))?;
        let seq = self.spec.history + self.spec.future;
        self.scenes[si].build(ti, &self.frames[si][start..start + seq], &self.spec)
    }
}
