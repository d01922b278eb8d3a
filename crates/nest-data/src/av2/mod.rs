//! Argoverse 2 motion forecasting: scenario folders (`scenario_<id>.parquet` and
//! `log_map_archive_<id>.json`, see [`format`](mod@format)) into scenes with lanes, and a dataset of
//! agent-centric samples at the protocol's current step.
//!
//! # Scenarios
//! [`scenario_dirs`] finds the scenarios of a path: the folder itself when it holds a
//! `scenario_*.parquet`, else its immediate sub-folders that do, sorted by name (the released
//! layout: `train/<id>/`, `val/<id>/`, `test/<id>/`). Each scenario becomes one [`Scene`]
//! (tracks from [`scenario`], lanes from [`map`]); scene id = the scenario id, frames = the
//! time steps at 10 Hz. A scenario without its map loads with no lanes and is counted in
//! [`Av2Stats::scenarios_without_map`] (the protocol runs without lanes); a map that is there
//! but broken is an error.
//!
//! # Samples
//! The current step is the scenario's last observed step (the largest `timestep` with
//! `observed`, 49 in the released data: 50 observed steps, `T_h` = 50 with
//! [`SampleSpec::av2`]); a sample covers the steps `current − (T_h − 1) ..= current + T_f`.
//! Targets are the focal track (category 3) and, with [`Av2Options::scored_targets`], the
//! scored tracks (category 2) too, when annotated at the current step (others are counted in
//! [`Av2Stats::targets_not_at_current_step`]). A test-split scenario has rows for the observed
//! steps only: its targets load with an all-masked future ([`Av2Stats::samples_without_future`]).
//! Surrounding agents are every track of the scenario, as [`SceneIndex::build`] selects them.
//!
//! # Shapes
//! Per sample, with [`SampleSpec::av2`]: agents `[N ≤ 64, 50, 8]`, future `[60, 2]` with mask
//! `[60]`, lanes `[L ≤ 128, 20, 2]` (centrelines of the lane segments within range).

pub mod format;
pub mod map;
pub mod scenario;

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{DataError, Result};
use crate::sample::SceneIndex;
use crate::scene::{Scene, SceneMeta};
use crate::spec::SampleSpec;
use crate::split::Split;
use crate::windows::{Windows, dataset_of_windows};

pub use format::TrackCategory;
pub use map::{Av2Map, parse_map, read_map};
pub use scenario::{Scenario, parse_scenario, read_scenario};

/// The bundled copy of four real scenarios (`data/av2` in this crate: `train/`, `val/`,
/// `test/` and `av2-api_fixture/`, one scenario each; see its `PROVENANCE.md`).
pub fn bundled_root() -> PathBuf {
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/data/av2"))
}

/// The files of one scenario.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ScenarioPaths {
    /// The id in the file name `scenario_<id>.parquet`.
    pub id: String,
    /// The tracks.
    pub parquet: PathBuf,
    /// `log_map_archive_<id>.json` beside it (or the folder's only `log_map_archive_*.json`),
    /// when there is one.
    pub map: Option<PathBuf>,
}

/// The scenarios of `path`: the folder itself when it holds `scenario_*.parquet` files, else
/// its immediate sub-folders that do, sorted by folder and file name.
///
/// # Errors
/// [`DataError::Io`] for an unreadable folder; [`DataError::InvalidConfig`] when no scenario
/// is found.
pub fn scenario_dirs(path: &Path) -> Result<Vec<ScenarioPaths>> {
    let own = scenarios_in(path)?;
    if !own.is_empty() {
        return Ok(own);
    }
    let mut found = Vec::new();
    for dir in sorted_entries(path)? {
        if dir.is_dir() {
            found.extend(scenarios_in(&dir)?);
        }
    }
    if found.is_empty() {
        return Err(no_scenario(
            path,
            "its sub-folders (give one scenario folder or a folder of them)",
        ));
    }
    Ok(found)
}

/// The error of a path without scenarios (searched in `path` and `beyond`).
fn no_scenario(path: &Path, beyond: &str) -> DataError {
    DataError::InvalidConfig {
        what: "av2",
        field: "path",
        reason: format!("no scenario_*.parquet in {} or {beyond}", path.display()),
    }
}

/// Every scenario folder under `path`, up to two levels down (`path`, `path/*`, `path/*/*`:
/// one scenario folder, a folder of them, or the released root with `train/`, `val/`,
/// `test/`), sorted by path; [`Av2Options::every_scenario`].
///
/// # Errors
/// As [`scenario_dirs`].
pub fn every_scenario_dirs(path: &Path) -> Result<Vec<ScenarioPaths>> {
    let mut found = scenarios_in(path)?;
    for dir in sorted_entries(path)? {
        if dir.is_dir() {
            found.extend(scenarios_in(&dir)?);
            for sub in sorted_entries(&dir)? {
                if sub.is_dir() {
                    found.extend(scenarios_in(&sub)?);
                }
            }
        }
    }
    if found.is_empty() {
        return Err(no_scenario(path, "two levels of its sub-folders"));
    }
    found.sort_by(|a, b| a.parquet.cmp(&b.parquet));
    found.dedup_by(|a, b| a.parquet == b.parquet);
    Ok(found)
}

fn sorted_entries(dir: &Path) -> Result<Vec<PathBuf>> {
    let entries = std::fs::read_dir(dir).map_err(|source| DataError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let mut paths: Vec<PathBuf> = entries.filter_map(|e| e.ok().map(|e| e.path())).collect();
    paths.sort();
    Ok(paths)
}

fn scenarios_in(dir: &Path) -> Result<Vec<ScenarioPaths>> {
    let entries = sorted_entries(dir)?;
    let name = |p: &Path| p.file_name().and_then(|n| n.to_str()).map(str::to_string);
    let maps: Vec<&PathBuf> = entries
        .iter()
        .filter(|p| {
            p.is_file()
                && name(p)
                    .is_some_and(|n| n.starts_with("log_map_archive_") && n.ends_with(".json"))
        })
        .collect();
    let parquets: Vec<(String, &PathBuf)> = entries
        .iter()
        .filter(|p| p.is_file())
        .filter_map(|p| Some((scenario::id_from_file_name(p)?, p)))
        .collect();
    let single = parquets.len() == 1 && maps.len() == 1;
    Ok(parquets
        .iter()
        .map(|(id, p)| {
            let own = dir.join(format!("log_map_archive_{id}.json"));
            let map = if own.is_file() {
                Some(own)
            } else if single {
                maps.first().map(|m| (*m).clone())
            } else {
                None
            };
            ScenarioPaths {
                id: id.clone(),
                parquet: (*p).clone(),
                map,
            }
        })
        .collect())
}

/// Options of the Argoverse 2 dataset.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Av2Options {
    /// Also make every scored track (category 2) a target, besides the focal track.
    pub scored_targets: bool,
    /// Read every scenario under the path ([`every_scenario_dirs`]: the released root's
    /// `train/`, `val/`, `test/` together), whatever the requested split: for a model trained
    /// on other data (Argoverse 1), every Argoverse 2 scenario is held out.
    #[serde(default)]
    pub every_scenario: bool,
}

/// What one scenario held.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScenarioSummary {
    /// Scenario id.
    pub id: String,
    /// City, when the file names it.
    pub city: Option<String>,
    /// Distinct tracks.
    pub tracks: usize,
    /// Rows of the table.
    pub rows: usize,
    /// The focal track's id, when there is one.
    pub focal_track_id: Option<String>,
    /// The scored tracks' ids (category 2), sorted.
    pub scored_track_ids: Vec<String>,
    /// Lane segments of its map (0 without a map).
    pub lanes: usize,
    /// Whether its map was found.
    pub has_map: bool,
    /// The current (last observed) step.
    pub current_step: Option<i64>,
    /// The last time step of any row (49 in the test split, 109 otherwise).
    pub last_step: Option<i64>,
}

/// Counts of an Argoverse 2 selection.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Av2Stats {
    /// Scenarios read.
    pub scenarios: usize,
    /// Files read (parquet tables and maps).
    pub files: usize,
    /// Distinct tracks, summed over the scenarios.
    pub agents: usize,
    /// Rows, summed over the scenarios.
    pub rows: usize,
    /// Lane segments of the maps read.
    pub lanes: usize,
    /// Samples (targets).
    pub samples: usize,
    /// Samples whose future is entirely masked (test-split scenarios).
    pub samples_without_future: usize,
    /// Scenarios whose folder had no map (loaded without lanes).
    pub scenarios_without_map: usize,
    /// Scenarios with no focal track, or with no observed step (no target taken).
    pub scenarios_without_focal_track: usize,
    /// Focal or scored tracks not annotated at the current step (not made targets).
    pub targets_not_at_current_step: usize,
    /// Successor ids naming no lane segment of their map (kept in `MapLane::successors`).
    pub successors_outside_map: usize,
}

/// An Argoverse 2 selection as a dataset of samples.
#[derive(Debug, Clone)]
pub struct Av2 {
    /// Scenes and `(scene, target track, current step)` entries (one step per 10 Hz frame).
    windows: Windows,
    stats: Av2Stats,
    summaries: Vec<ScenarioSummary>,
}

/// Reads one scenario (tracks and, when present, map) into a scene.
///
/// # Errors
/// The table's or the map's errors (see [`scenario`], [`map`]).
pub fn read_scene(
    paths: &ScenarioPaths,
    split: Split,
) -> Result<(Scene, Scenario, Option<Av2Map>)> {
    let scenario = read_scenario(&paths.parquet)?;
    let map = paths.map.as_deref().map(read_map).transpose()?;
    let scene = Scene {
        meta: SceneMeta {
            dataset: "av2".into(),
            split,
            scene_id: scenario.id.clone(),
            file: paths.parquet.display().to_string(),
            frame_rate: format::FRAME_RATE,
        },
        tracks: scenario.tracks.clone(),
        lanes: map.as_ref().map(|m| m.lanes.clone()).unwrap_or_default(),
    };
    Ok((scene, scenario, map))
}

impl Av2 {
    /// Loads the scenarios of `path` (one scenario folder or a folder of them, see
    /// [`scenario_dirs`]) as `split`.
    ///
    /// # Errors
    /// As [`scenario_dirs`] and [`Av2::from_scenarios`].
    pub fn load(
        path: &Path,
        split: Split,
        spec: &SampleSpec,
        options: &Av2Options,
    ) -> Result<Self> {
        Self::from_scenarios(&scenario_dirs(path)?, split, spec, options)
    }

    /// Loads the given scenarios as `split`.
    ///
    /// # Errors
    /// [`DataError::InvalidConfig`] for an invalid spec or one whose rate is not 10 Hz; the
    /// files' errors otherwise.
    pub fn from_scenarios(
        paths: &[ScenarioPaths],
        split: Split,
        spec: &SampleSpec,
        options: &Av2Options,
    ) -> Result<Self> {
        spec.validate()?;
        if (spec.rate_hz - format::FRAME_RATE).abs() > 1e-9 {
            return Err(DataError::InvalidConfig {
                what: "av2",
                field: "rate_hz",
                reason: format!(
                    "Argoverse 2 scenarios are sampled at {} Hz, not {} Hz",
                    format::FRAME_RATE,
                    spec.rate_hz
                ),
            });
        }
        let mut out = Av2 {
            windows: Windows::new(1, spec),
            stats: Av2Stats::default(),
            summaries: Vec::with_capacity(paths.len()),
        };
        let s = &mut out.stats;
        for p in paths {
            let (scene, scenario, map) = read_scene(p, split)?;
            let si = out.windows.scenes.len();
            s.scenarios += 1;
            s.files += 1 + usize::from(map.is_some());
            s.agents += scenario.tracks.len();
            s.rows += scenario.rows;
            s.lanes += scene.lanes.len();
            s.successors_outside_map += map.as_ref().map_or(0, |m| m.successors_outside);
            if map.is_none() {
                s.scenarios_without_map += 1;
            }
            let focal = scenario
                .focal_track_id
                .as_deref()
                .and_then(|id| scenario.tracks.iter().position(|t| t.id == id));
            let mut targets: Vec<usize> = focal.into_iter().collect();
            if options.scored_targets {
                targets.extend(
                    scenario
                        .categories
                        .iter()
                        .enumerate()
                        .filter(|&(i, c)| *c == TrackCategory::ScoredTrack && Some(i) != focal)
                        .map(|(i, _)| i),
                );
            }
            match (focal, scenario.last_observed) {
                (Some(_), Some(current)) => {
                    for ti in targets {
                        if scenario.tracks[ti].index_of(current).is_none() {
                            s.targets_not_at_current_step += 1;
                            continue;
                        }
                        let last = scenario.tracks[ti].span().map_or(current, |(_, l)| l);
                        if last <= current {
                            s.samples_without_future += 1;
                        }
                        out.windows.entries.push((si, ti, current));
                    }
                }
                _ => s.scenarios_without_focal_track += 1,
            }
            out.summaries.push(ScenarioSummary {
                id: scenario.id.clone(),
                city: scenario.city.clone(),
                tracks: scenario.tracks.len(),
                rows: scenario.rows,
                focal_track_id: scenario.focal_track_id.clone(),
                scored_track_ids: scenario
                    .tracks
                    .iter()
                    .zip(&scenario.categories)
                    .filter(|(_, c)| **c == TrackCategory::ScoredTrack)
                    .map(|(t, _)| t.id.clone())
                    .collect(),
                lanes: scene.lanes.len(),
                has_map: map.is_some(),
                current_step: scenario.last_observed,
                last_step: scenario
                    .tracks
                    .iter()
                    .filter_map(|t| t.span())
                    .map(|(_, l)| l)
                    .max(),
            });
            out.windows.scenes.push(SceneIndex::new(scene));
        }
        out.stats.samples = out.windows.entries.len();
        Ok(out)
    }

    /// The selection's counts.
    pub fn stats(&self) -> &Av2Stats {
        &self.stats
    }

    /// What each scenario held, in load order.
    pub fn scenarios(&self) -> &[ScenarioSummary] {
        &self.summaries
    }

    /// The scenes, one per scenario.
    pub fn scenes(&self) -> impl Iterator<Item = &Scene> {
        self.windows.scenes()
    }
}

dataset_of_windows!(Av2);
