//! Opening a dataset by name: the adapters behind one enum, with their counts, so that every
//! task (inspect, export, train, eval) selects data the same way.
//!
//! # Selections
//! A [`Source`] reads a [`Selection`]: one part of the dataset's split, or
//! [`Selection::All`], every recording, scene or file at once (read as test data: its samples
//! carry [`Split::Test`]). `all` is available where a folder of recordings makes sense as one
//! test set: `highd` (every recording of the folder), `ngsim-csv` (every file, every vehicle a
//! target) and `commonroad` (a test set only: `all` or `test`, both every scenario). The
//! datasets with a fixed protocol split (`eth_ucy`, `av2` (see its `every_scenario` option),
//! `nuscenes`, `ngsim-mat`, `argoverse1`) refuse it with an error that says so.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::argoverse1::{Argoverse1, Argoverse1Options};
use crate::av2::{Av2, Av2Options};
use crate::cache::{CacheOutcome, SampleCache};
use crate::commonroad::{CommonRoad, CommonRoadOptions};
use crate::dataset::{Dataset, build_all};
use crate::error::{DataError, Result};
use crate::eth_ucy::{EthUcy, Fold, bundled_root};
use crate::highd::{Highd, HighdOptions};
use crate::ngsim::{CsvOptions, NgsimCsv, NgsimMat};
use crate::nuscenes::{Nuscenes, NuscenesOptions};
use crate::sample::Sample;
use crate::spec::SampleSpec;
use crate::split::{Selection, Split};

/// What to open.
#[derive(Debug, Clone)]
pub struct Source {
    /// `eth_ucy`, `highd`, `av2`, `nuscenes`, `ngsim-mat`, `ngsim-csv`, `argoverse1` or
    /// `commonroad`.
    pub dataset: String,
    /// The data directory; `None` means the bundled copy (ETH/UCY; for `av2` the bundled
    /// scenario folder of the split). For `av2` the dataset root with `train/`, `val/`,
    /// `test/` (the split's folder is read), or one scenario folder or a folder of them; for
    /// `nuscenes` the dataroot; for NGSIM one file or a folder of them; for `argoverse1` the
    /// folder holding `train/`, `val/`, `test_obs/` or a folder of numbered sequences; for
    /// `commonroad` one scenario `.xml` file or a folder of them.
    pub path: Option<PathBuf>,
    /// ETH/UCY fold.
    pub fold: Option<Fold>,
    /// The split, or every recording (see the [module docs](self)).
    pub split: Selection,
    /// highD options.
    pub highd: HighdOptions,
    /// Argoverse 2 options.
    pub av2: Av2Options,
    /// nuScenes options.
    pub nuscenes: NuscenesOptions,
    /// NGSIM CSV options (stride in 10 Hz frames, split rule).
    pub ngsim: CsvOptions,
    /// Argoverse 1 options.
    pub argoverse1: Argoverse1Options,
    /// CommonRoad options (stride in spec steps).
    pub commonroad: CommonRoadOptions,
}

/// An opened dataset.
#[derive(Debug, Clone)]
pub enum Opened {
    /// ETH/UCY windows.
    EthUcy(EthUcy),
    /// highD samples.
    Highd(Highd),
    /// Argoverse 2 samples.
    Av2(Av2),
    /// nuScenes prediction-challenge samples.
    Nuscenes(Nuscenes),
    /// NGSIM-layout `.mat` samples (one per `traj` row).
    NgsimMat(NgsimMat),
    /// Raw NGSIM trajectory-file samples.
    NgsimCsv(NgsimCsv),
    /// Argoverse 1 sequences.
    Argoverse1(Argoverse1),
    /// CommonRoad scenarios.
    CommonRoad(CommonRoad),
}

/// The reading options a user chooses (the command line's `--stride`, `--extra-targets`,
/// `--every-scenario`; the Python module's keyword arguments), mapped onto each adapter's
/// options by [`Source::with_options`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SourceOptions {
    /// highd, ngsim-csv, commonroad: spec steps between consecutive current frames of a
    /// vehicle (NGSIM CSV, whose option counts 10 Hz frames, gets `stride × 10 Hz / rate`).
    pub stride: usize,
    /// argoverse1: in the *train* split, every other track observed at all 50 steps is a
    /// target too (validation and test keep the protocol's AGENT only).
    pub extra_targets: bool,
    /// av2: every scenario under the path, whatever its split folder.
    pub every_scenario: bool,
}

impl Default for SourceOptions {
    fn default() -> Self {
        SourceOptions {
            stride: 1,
            extra_targets: false,
            every_scenario: false,
        }
    }
}

impl Source {
    /// The source of `dataset` at `path` (`None`: the bundled copy where there is one), ETH/UCY
    /// `fold` by name, one `split` (or all), with the user's `options`.
    ///
    /// # Errors
    /// [`DataError::InvalidConfig`] for an unknown fold name or a zero stride.
    pub fn with_options(
        dataset: &str,
        path: Option<PathBuf>,
        fold: Option<&str>,
        split: Selection,
        options: SourceOptions,
    ) -> Result<Source> {
        if options.stride == 0 {
            return Err(missing("stride", "the stride must be at least 1"));
        }
        Ok(Source {
            dataset: dataset.to_string(),
            path,
            fold: fold.map(str::parse::<Fold>).transpose()?,
            split,
            highd: HighdOptions {
                stride: options.stride,
                recordings: None,
            },
            av2: Av2Options {
                scored_targets: false,
                every_scenario: options.every_scenario,
            },
            nuscenes: NuscenesOptions::default(),
            ngsim: CsvOptions {
                stride: options.stride * crate::ngsim::frames_per_step(&SampleSpec::ngsim())?,
                ..CsvOptions::default()
            },
            argoverse1: Argoverse1Options {
                extra_targets: options.extra_targets && split == Selection::Split(Split::Train),
            },
            commonroad: CommonRoadOptions {
                stride: options.stride,
            },
        })
    }
}

impl Source {
    /// The protocol's spec for this dataset.
    ///
    /// # Errors
    /// [`DataError::InvalidConfig`] for an unknown dataset.
    pub fn default_spec(&self) -> Result<SampleSpec> {
        match self.dataset.as_str() {
            "ngsim-mat" | "ngsim-csv" | "commonroad" => Ok(SampleSpec::ngsim()),
            other => SampleSpec::preset(other),
        }
    }

    /// Opens the dataset with `spec`.
    ///
    /// # Errors
    /// [`DataError::InvalidConfig`] for an unknown dataset or a missing fold / path; the
    /// adapters' errors otherwise.
    pub fn open(&self, spec: &SampleSpec) -> Result<Opened> {
        match self.dataset.as_str() {
            "eth_ucy" => {
                let fold = self.fold.ok_or_else(|| {
                    missing("fold", "eth_ucy needs --fold eth|hotel|univ|zara1|zara2")
                })?;
                let root = self.path.clone().unwrap_or_else(bundled_root);
                Ok(Opened::EthUcy(EthUcy::load(
                    &root,
                    fold,
                    self.part()?,
                    spec,
                )?))
            }
            "highd" => {
                let path = self
                    .path
                    .as_deref()
                    .ok_or_else(|| missing("path", "highd needs --path DIR"))?;
                Ok(Opened::Highd(Highd::load(
                    path,
                    self.split.label(),
                    spec,
                    &self.highd_options(path)?,
                )?))
            }
            "av2" => Ok(Opened::Av2(Av2::from_scenarios(
                &self.av2_scenarios()?,
                self.part()?,
                spec,
                &self.av2,
            )?)),
            "nuscenes" => {
                let path = self
                    .path
                    .as_deref()
                    .ok_or_else(|| missing("path", "nuscenes needs --path DATAROOT"))?;
                Ok(Opened::Nuscenes(Nuscenes::load(
                    path,
                    self.part()?,
                    spec,
                    &self.nuscenes,
                )?))
            }
            "ngsim-mat" => {
                let path = self
                    .path
                    .as_deref()
                    .ok_or_else(|| missing("path", "ngsim-mat needs --path FILE.mat|DIR"))?;
                Ok(Opened::NgsimMat(NgsimMat::load(path, self.part()?, spec)?))
            }
            "ngsim-csv" => {
                let path = self
                    .path
                    .as_deref()
                    .ok_or_else(|| missing("path", "ngsim-csv needs --path FILE|DIR"))?;
                Ok(Opened::NgsimCsv(match self.split {
                    Selection::All => NgsimCsv::load_all(path, spec, &self.ngsim)?,
                    Selection::Split(split) => NgsimCsv::load(path, split, spec, &self.ngsim)?,
                }))
            }
            "argoverse1" => Ok(Opened::Argoverse1(Argoverse1::load(
                self.argoverse1_path()?,
                self.part()?,
                spec,
                &self.argoverse1,
            )?)),
            "commonroad" => Ok(Opened::CommonRoad(CommonRoad::load(
                self.commonroad_path()?,
                spec,
                &self.commonroad,
            )?)),
            other => Err(unknown(other)),
        }
    }

    /// The one part of a dataset with a fixed split protocol: [`Selection::All`] is refused.
    fn part(&self) -> Result<Split> {
        self.split.split().ok_or_else(|| DataError::InvalidConfig {
            what: "dataset",
            field: "split",
            reason: format!(
                "split all (every recording) is not available for {}: its train / val / test \
                 split is the protocol's{}; all is for highd, ngsim-csv and commonroad",
                self.dataset,
                if self.dataset == "av2" {
                    " (for every scenario whatever the split, use --every-scenario)"
                } else {
                    ""
                }
            ),
        })
    }

    /// The highD options of the selection: for [`Selection::All`] every recording of `dir`
    /// (unless the options name them).
    fn highd_options(&self, dir: &Path) -> Result<HighdOptions> {
        let mut options = self.highd.clone();
        if self.split == Selection::All && options.recordings.is_none() {
            options.recordings = Some(crate::highd::reader::recording_ids(dir)?);
        }
        Ok(options)
    }

    /// The CommonRoad path, for the selections of a test set (`all`, `test`).
    fn commonroad_path(&self) -> Result<&Path> {
        if let Selection::Split(s @ (Split::Train | Split::Val)) = self.split {
            return Err(DataError::InvalidConfig {
                what: "dataset",
                field: "split",
                reason: format!(
                    "commonroad has no {s} split: its scenarios are a test set only \
                     (--split all, or test: every scenario)"
                ),
            });
        }
        self.path.as_deref().ok_or_else(|| {
            missing(
                "path",
                "commonroad needs --path FILE.xml|DIR (the bundled US-101 scenarios: \
                 crates/nest-data/data/commonroad/us101)",
            )
        })
    }
}

impl Source {
    /// The files the selection reads (for cache keys).
    ///
    /// # Errors
    /// As [`Source::open`] for a missing fold or path; [`DataError::Io`] for an unreadable
    /// highD directory.
    pub fn source_files(&self) -> Result<Vec<PathBuf>> {
        match self.dataset.as_str() {
            "eth_ucy" => {
                let fold = self
                    .fold
                    .ok_or_else(|| missing("fold", "eth_ucy needs --fold"))?;
                let root = self.path.clone().unwrap_or_else(bundled_root);
                Ok(crate::eth_ucy::fold_files(fold, self.part()?)
                    .iter()
                    .map(|f| root.join(f))
                    .collect())
            }
            "highd" => {
                let dir = self
                    .path
                    .as_deref()
                    .ok_or_else(|| missing("path", "highd needs --path DIR"))?;
                let ids = match (&self.highd_options(dir)?.recordings, self.split) {
                    (Some(ids), _) => ids.clone(),
                    (None, split) => crate::highd::split_recordings(
                        &crate::highd::reader::recording_ids(dir)?,
                        split.label(),
                    ),
                };
                Ok(ids
                    .into_iter()
                    .flat_map(|id| crate::highd::format::file_names(id).map(|n| dir.join(n)))
                    .collect())
            }
            "av2" => Ok(self
                .av2_scenarios()?
                .into_iter()
                .flat_map(|s| std::iter::once(s.parquet).chain(s.map))
                .collect()),
            "nuscenes" => {
                let dir = self
                    .path
                    .as_deref()
                    .ok_or_else(|| missing("path", "nuscenes needs --path DATAROOT"))?;
                crate::nuscenes::source_files(dir, &self.nuscenes)
            }
            "ngsim-mat" => {
                let path = self
                    .path
                    .as_deref()
                    .ok_or_else(|| missing("path", "ngsim-mat needs --path FILE.mat|DIR"))?;
                crate::ngsim::mat::mat_files(path, self.part()?)
            }
            "ngsim-csv" => {
                let path = self
                    .path
                    .as_deref()
                    .ok_or_else(|| missing("path", "ngsim-csv needs --path FILE|DIR"))?;
                let files = crate::ngsim::csv::csv_files(path)?;
                Ok(match self.split {
                    Selection::All => files,
                    Selection::Split(split) => {
                        crate::ngsim::csv::select_files(&files, split, self.ngsim.split_by)
                    }
                })
            }
            "argoverse1" => {
                Ok(crate::argoverse1::sequence_files(self.argoverse1_path()?, self.part()?)?.0)
            }
            "commonroad" => crate::commonroad::scenario_files(self.commonroad_path()?),
            other => Err(unknown(other)),
        }
    }

    /// The Argoverse 1 folder (`--path` is required: the data is not redistributable).
    fn argoverse1_path(&self) -> Result<&Path> {
        self.path.as_deref().ok_or_else(|| {
            missing(
                "path",
                "argoverse1 needs --path DIR (the released train/ val/ test_obs/ folders, or \
                 a folder of numbered sequences; see nest-data's README for where to get them)",
            )
        })
    }

    /// The Argoverse 2 folder of the split: the bundled one, or `path/<split>` when `path`
    /// holds the dataset's `train/`, `val/`, `test/` layout, else `path` itself (one scenario
    /// folder or a folder of them, read as the requested split).
    /// With [`Av2Options::every_scenario`]: the path itself (default: the bundled root).
    fn av2_path(&self) -> PathBuf {
        match &self.path {
            None if self.av2.every_scenario => crate::av2::bundled_root(),
            Some(p) if self.av2.every_scenario => p.clone(),
            None => crate::av2::bundled_root().join(self.split.label().name()),
            Some(p) if p.join(self.split.label().name()).is_dir() => {
                p.join(self.split.label().name())
            }
            Some(p) => p.clone(),
        }
    }

    /// The Argoverse 2 scenarios of the selection: those of [`Source::av2_path`], or with
    /// [`Av2Options::every_scenario`] every one under it.
    fn av2_scenarios(&self) -> Result<Vec<crate::av2::ScenarioPaths>> {
        if self.av2.every_scenario {
            crate::av2::every_scenario_dirs(&self.av2_path())
        } else {
            crate::av2::scenario_dirs(&self.av2_path())
        }
    }

    /// Every sample of the selection, read from `cache` when an entry for the same source
    /// files, options and spec exists, otherwise built (in parallel) and written to it.
    ///
    /// # Errors
    /// As [`Source::open`], or a cache read / write error.
    pub fn samples(
        &self,
        spec: &SampleSpec,
        cache: Option<&SampleCache>,
    ) -> Result<(Vec<Sample>, Option<CacheOutcome>)> {
        let Some(cache) = cache else {
            return Ok((build_all(&self.open(spec)?)?, None));
        };
        let mut options = format!(
            "fold={:?} split={} stride={} recordings={:?} nuscenes={:?} ngsim={:?}",
            self.fold,
            self.split,
            self.highd.stride,
            self.highd.recordings,
            self.nuscenes,
            self.ngsim
        );
        if self.dataset == "av2" {
            options += &format!(
                " scored_targets={} every_scenario={}",
                self.av2.scored_targets, self.av2.every_scenario
            );
        }
        if self.dataset == "argoverse1" {
            options += &format!(" extra_targets={}", self.argoverse1.extra_targets);
        }
        if self.dataset == "commonroad" {
            options += &format!(" commonroad_stride={}", self.commonroad.stride);
        }
        let key = cache.key(&self.dataset, &options, spec, &self.source_files()?)?;
        let (samples, outcome) =
            cache.load_or_build(&self.dataset, key, || build_all(&self.open(spec)?))?;
        Ok((samples, Some(outcome)))
    }
}

fn unknown(dataset: &str) -> DataError {
    DataError::InvalidConfig {
        what: "dataset",
        field: "dataset",
        reason: format!(
            "unknown dataset {dataset:?} (expected eth_ucy, highd, av2, nuscenes, ngsim-mat, ngsim-csv, argoverse1 or commonroad)"
        ),
    }
}

fn missing(field: &'static str, reason: &str) -> DataError {
    DataError::InvalidConfig {
        what: "dataset",
        field,
        reason: reason.to_string(),
    }
}

impl Dataset for Opened {
    fn len(&self) -> usize {
        match self {
            Opened::EthUcy(d) => d.len(),
            Opened::Highd(d) => d.len(),
            Opened::Av2(d) => d.len(),
            Opened::Nuscenes(d) => d.len(),
            Opened::NgsimMat(d) => d.len(),
            Opened::NgsimCsv(d) => d.len(),
            Opened::Argoverse1(d) => d.len(),
            Opened::CommonRoad(d) => d.len(),
        }
    }

    fn get(&self, i: usize) -> Result<Sample> {
        match self {
            Opened::EthUcy(d) => d.get(i),
            Opened::Highd(d) => d.get(i),
            Opened::Av2(d) => d.get(i),
            Opened::Nuscenes(d) => d.get(i),
            Opened::NgsimMat(d) => d.get(i),
            Opened::NgsimCsv(d) => d.get(i),
            Opened::Argoverse1(d) => d.get(i),
            Opened::CommonRoad(d) => d.get(i),
        }
    }
}

/// The summary printed by `cargo xtask data inspect`.
#[derive(Debug, Clone, Serialize)]
pub struct Inspection {
    /// Dataset name.
    pub dataset: String,
    /// Split name.
    pub split: String,
    /// Files read.
    pub files: usize,
    /// Distinct agents (tracks; for Argoverse 2 summed over the scenarios).
    pub agents: usize,
    /// Lanes in the maps read (datasets with maps: Argoverse 2 lane segments; nuScenes lanes
    /// and lane connectors).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lanes: Option<usize>,
    /// Windows kept (ETH/UCY), or target windows (highD, NGSIM: equal to `samples`;
    /// Argoverse 2: the scenarios).
    pub windows: usize,
    /// Samples (targets).
    pub samples: usize,
    /// Mean number of agents per sample (target included).
    pub mean_agents_per_sample: f64,
    /// Most agents in one sample.
    pub max_agents_per_sample: usize,
    /// Samples whose future is entirely masked (Argoverse 2 test split: observed steps only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub samples_without_future: Option<usize>,
    /// What a filter skipped, by reason.
    pub skipped: BTreeMap<String, usize>,
    /// Traffic statistics (highD, NGSIM CSV).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub traffic: Option<crate::highd::TrafficStats>,
    /// Optional files that were not found (their data is absent from the samples).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub missing_files: Vec<String>,
    /// Dataset-specific counts of what was read, not skipped (Argoverse 1: off-rate
    /// sequences, tracks not observed at every step, extra targets, sequences per city).
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub counts: BTreeMap<String, usize>,
}

impl Opened {
    /// Builds every sample (in parallel) and summarises the split.
    ///
    /// # Errors
    /// The first sample that fails to build.
    pub fn inspect(&self, dataset: &str, split: impl Into<Selection>) -> Result<Inspection> {
        let samples = build_all(self)?;
        Ok(self.summarise(dataset, split, &samples))
    }

    /// The summary of [`Opened::inspect`] for `samples`, every sample of this dataset already
    /// built (in index order): for a caller that keeps the samples (the Python module).
    pub fn summarise(
        &self,
        dataset: &str,
        split: impl Into<Selection>,
        samples: &[Sample],
    ) -> Inspection {
        let split = split.into();
        let agents_per: Vec<usize> = samples.iter().map(|s| s.agents.len()).collect();
        let mut skipped = BTreeMap::new();
        skipped.insert(
            "agents_beyond_max_agents".to_string(),
            samples.iter().map(|s| s.dropped_agents).sum(),
        );
        skipped.insert(
            "lanes_beyond_max_lanes".to_string(),
            samples.iter().map(|s| s.dropped_lanes).sum(),
        );
        let (mut lanes, mut without_future, mut missing_files) = (None, None, Vec::new());
        let mut counts = BTreeMap::new();
        let (files, agents, windows, traffic) = match self {
            Opened::EthUcy(d) => {
                let s = d.stats();
                skipped.insert(
                    "windows_fewer_than_two_targets".into(),
                    s.windows_fewer_than_two_targets,
                );
                skipped.insert("targets_with_gaps".into(), s.targets_with_gaps);
                (s.files, s.agents, s.windows, None)
            }
            Opened::Highd(d) => {
                let s = d.stats();
                skipped.insert("vehicles_too_short".into(), s.vehicles_too_short);
                // Read, not skipped: creeping against the direction under the tolerance.
                counts.insert("rows_backward_creep".into(), s.backward_creep_rows);
                (s.files, s.agents, s.samples, Some(s.traffic.clone()))
            }
            Opened::Av2(d) => {
                let s = d.stats();
                skipped.insert("scenarios_without_map".into(), s.scenarios_without_map);
                skipped.insert(
                    "scenarios_without_focal_track".into(),
                    s.scenarios_without_focal_track,
                );
                skipped.insert(
                    "targets_not_at_current_step".into(),
                    s.targets_not_at_current_step,
                );
                lanes = Some(s.lanes);
                without_future = Some(s.samples_without_future);
                (s.files, s.agents, s.scenarios, None)
            }
            Opened::Nuscenes(d) => {
                let s = d.stats();
                skipped.extend(s.skipped.clone());
                lanes = Some(s.lanes);
                missing_files.clone_from(&s.missing_files);
                (s.files, s.agents, s.samples, None)
            }
            Opened::NgsimMat(d) => {
                let s = d.stats();
                skipped.insert("traj_rows_without_track".into(), s.rows_without_track);
                skipped.insert(
                    "traj_rows_frame_not_in_track".into(),
                    s.rows_frame_not_in_track,
                );
                // Reported, not fatal: the tracks were rebuilt from `traj`.
                skipped.insert("files_without_tracks_table".into(), s.files_without_tracks);
                (s.files, s.agents, s.samples, None)
            }
            Opened::NgsimCsv(d) => {
                let s = d.stats();
                skipped.insert("vehicles_too_short".into(), s.vehicles_too_short);
                skipped.insert("duplicate_rows".into(), s.duplicate_rows);
                (s.files, s.agents, s.samples, Some(s.traffic.clone()))
            }
            Opened::Argoverse1(d) => {
                let s = d.stats();
                // Read, not skipped: off-rate sequences are read on the step grid as the
                // devkit reads them; tracks not observed at every step stay neighbours.
                counts.insert("sequences_off_rate".into(), s.sequences_off_rate);
                counts.insert("tracks_not_full".into(), s.tracks_not_full);
                counts.insert("extra_targets".into(), s.extra_targets);
                counts.insert("extra_targets_still".into(), s.extra_targets_still);
                for (city, n) in &s.cities {
                    counts.insert(format!("sequences_{city}"), *n);
                }
                without_future = Some(s.samples_without_future);
                (s.sequences, s.agents, s.sequences, None)
            }
            Opened::CommonRoad(d) => {
                let s = d.stats();
                skipped.insert("obstacles_too_short".into(), s.obstacles_too_short);
                skipped.insert("static_obstacles".into(), s.static_obstacles);
                lanes = Some(s.lanes);
                for (kind, n) in &s.obstacle_types {
                    counts.insert(format!("obstacles_{kind}"), *n);
                }
                (s.files, s.agents, s.samples, None)
            }
        };
        Inspection {
            dataset: dataset.to_string(),
            split: split.name().to_string(),
            files,
            agents,
            lanes,
            windows,
            samples: samples.len(),
            mean_agents_per_sample: if samples.is_empty() {
                0.0
            } else {
                agents_per.iter().sum::<usize>() as f64 / samples.len() as f64
            },
            max_agents_per_sample: agents_per.iter().copied().max().unwrap_or(0),
            samples_without_future: without_future,
            skipped,
            traffic,
            missing_files,
            counts,
        }
    }
}

/// One line of `cargo xtask data export`: a sample in world coordinates (`null` where masked).
#[derive(Debug, Clone, Serialize)]
pub struct ExportedSample {
    /// The sample id.
    pub sample_id: String,
    /// The source file.
    pub file: String,
    /// The current frame.
    pub frame: i64,
    /// The target's id.
    pub agent_id: String,
    /// `[T_h]` observed positions, world metres.
    pub history: Vec<Option<[f64; 2]>>,
    /// `[T_f]` future positions, world metres.
    pub future: Vec<Option<[f64; 2]>>,
}

impl From<&Sample> for ExportedSample {
    fn from(s: &Sample) -> Self {
        ExportedSample {
            sample_id: s.id.clone(),
            file: Path::new(&s.file)
                .file_name()
                .map_or_else(|| s.file.clone(), |n| n.to_string_lossy().into_owned()),
            frame: s.frame,
            agent_id: s.target().id.clone(),
            history: s.history_world(),
            future: s.future_world(),
        }
    }
}
