//! The nuScenes prediction adapter: a dataroot's tables, the prediction-challenge split and the
//! map expansion into scenes and the challenge's samples.
//!
//! # Dataroot
//! ```text
//! <dataroot>/v1.0-mini/ or v1.0-trainval/   scene, sample, sample_annotation, instance,
//!                                           category (required), log (optional) .json
//! <dataroot>/maps/prediction/prediction_scenes.json   the targets (required)
//! <dataroot>/maps/expansion/<location>.json            lanes (optional, per location)
//! ```
//! The table folder is [`NuscenesOptions::version`], else `v1.0-trainval` if present, else
//! `v1.0-mini`; a path that is itself a table folder is accepted as well.
//!
//! # Scenes
//! One [`Scene`] per nuScenes scene of the split that has targets. Its frames are the
//! keyframes' timestamps in microseconds (`frame_rate` = 10⁶), so the finite-difference
//! velocities and accelerations of [`SceneIndex::build`] use the real time between keyframes.
//! Tracks are instances: positions are the boxes' centres (`translation[:2]`), headings the yaws
//! of their rotation quaternions ([`quaternion_yaw`]), length / width from `size`. Instances of
//! categories other than vehicles, cyclists and pedestrians (`movable_object.*`,
//! `static_object.*`, `animal`) are left out, unless one is a target, and counted.
//!
//! # Samples
//! One sample per target of `prediction_scenes.json` in the split's scenes, in the devkit's
//! order (`get_prediction_challenge_split`): the instance at the target's sample. The
//! `T_h − 1` history steps are the scene's previous keyframes and the `T_f` future steps the
//! following ones; a keyframe at which the instance has no annotation is a masked step, as is a
//! step before the scene's first or after its last keyframe (those steps get the nominal
//! timestamps `1 / rate_hz` apart). The devkit's `PredictHelper` walks the instance's
//! `prev` / `next` annotations instead, taking at most `2 · seconds` of them less than
//! `seconds + 0.15 s` away (2 s of past, 6 s of future). Both select the same annotations
//! whenever the fourth keyframe before the current one is less than 2.15 s back, the fifth is
//! not (it would stand in for a missing annotation), and the twelfth after it is less than
//! 6.15 s ahead (the thirteenth not): keyframes 0.5 s apart, as nuScenes records them. Surrounding agents and lanes
//! come from [`SceneIndex::build`] (agents within `range_m`, lanes in the spec's
//! `lane_extent`).
//!
//! # Lanes
//! The map expansion of the scene's log location ([`super::map`]), lanes and lane connectors
//! discretised at [`NuscenesOptions::lane_resolution`]; a scene keeps the lanes that come
//! within reach of its annotations (the farthest corner of the lane extent, or `range_m`). A
//! missing `log.json` or expansion file leaves the scenes without lanes, listed in
//! [`NuscenesStats::missing_files`] and counted in `skipped`.
//!
//! # Errors
//! [`DataError::Record`] naming the file, the record and the field for malformed records,
//! duplicate tokens, references to records that do not exist and an instance annotated twice at
//! one sample; [`DataError::Io`] for a missing required file. Targets that do not resolve (a
//! sample of another scene, an instance without an annotation there) and split scenes that are
//! not in the tables (the full `prediction_scenes.json` on v1.0-mini) are counted, not errors.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::dataset::Dataset;
use crate::error::{DataError, Result, out_of_range};
use crate::nuscenes::json::{bad, read_bytes};
use crate::nuscenes::map::{MapExpansion, MapLanes};
use crate::nuscenes::schema::{
    AnnotationRecord, CategoryRecord, InstanceRecord, LogRecord, SampleRecord, SceneRecord,
    category_class, parse_table, quaternion_yaw,
};
use crate::nuscenes::splits::{Target, devkit_split, parse_prediction_scenes, split_scenes};
use crate::sample::{Sample, SceneIndex};
use crate::scene::{MapLane, Scene, SceneMeta};
use crate::spec::SampleSpec;
use crate::split::Split;
use crate::track::{AgentClass, Track};

/// Table folders looked for, in this order, when no version is given.
pub const VERSIONS: [&str; 2] = ["v1.0-trainval", "v1.0-mini"];
/// Keyframe rate of nuScenes, Hz.
pub const KEYFRAME_HZ: f64 = 2.0;
/// Microseconds per second: the frame counter of the scenes.
pub const FRAME_RATE: f64 = 1e6;

/// Options of the nuScenes adapter.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NuscenesOptions {
    /// The table folder under the dataroot (`v1.0-mini`, `v1.0-trainval`); `None`: detected.
    pub version: Option<String>,
    /// Spacing of the discretised lane centrelines, metres.
    pub lane_resolution: f64,
}

impl Default for NuscenesOptions {
    fn default() -> Self {
        NuscenesOptions {
            version: None,
            lane_resolution: 1.0,
        }
    }
}

/// The tables of a dataroot, with the folder they came from (for errors).
#[derive(Debug, Clone, Default)]
pub struct Tables {
    /// The table folder (`<dataroot>/v1.0-mini`).
    pub dir: PathBuf,
    /// `scene.json`.
    pub scene: Vec<SceneRecord>,
    /// `sample.json`.
    pub sample: Vec<SampleRecord>,
    /// `sample_annotation.json`.
    pub sample_annotation: Vec<AnnotationRecord>,
    /// `instance.json`.
    pub instance: Vec<InstanceRecord>,
    /// `category.json`.
    pub category: Vec<CategoryRecord>,
    /// `log.json`, when present.
    pub log: Option<Vec<LogRecord>>,
}

impl Tables {
    fn path(&self, table: &str) -> PathBuf {
        self.dir.join(format!("{table}.json"))
    }
}

/// Everything the adapter reads, parsed (from files by [`Nuscenes::load`], or from bytes).
#[derive(Debug, Clone, Default)]
pub struct Parts {
    /// The table folder's name (`v1.0-mini`).
    pub version: String,
    /// The tables.
    pub tables: Tables,
    /// `prediction_scenes.json`: scene name → targets.
    pub prediction: BTreeMap<String, Vec<Target>>,
    /// The map expansions read, by location.
    pub maps: BTreeMap<String, MapExpansion>,
    /// Optional files that were not found.
    pub missing_files: Vec<String>,
    /// Files read.
    pub files: usize,
}

/// Counts of a nuScenes split.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct NuscenesStats {
    /// The table folder (`v1.0-mini`).
    pub version: String,
    /// The devkit's name of the prediction split (`mini_val`, `train_val`, ...).
    pub devkit_split: String,
    /// Scenes with targets.
    pub scenes: usize,
    /// Files read.
    pub files: usize,
    /// Distinct tracks (instances) in the scenes.
    pub agents: usize,
    /// Samples (resolved targets).
    pub samples: usize,
    /// Lanes and lane connectors in the map expansions read.
    pub lanes: usize,
    /// What was left out, by reason (see the [module docs](self)).
    pub skipped: BTreeMap<String, usize>,
    /// Optional files that were not found.
    pub missing_files: Vec<String>,
}

/// A nuScenes prediction split as a dataset of samples.
#[derive(Debug, Clone)]
pub struct Nuscenes {
    scenes: Vec<SceneIndex>,
    /// Keyframe timestamps of each scene.
    times: Vec<Vec<i64>>,
    /// `(scene, target track, keyframe position)`.
    entries: Vec<(usize, usize, usize)>,
    /// The `instance_sample` token of each entry.
    tokens: Vec<String>,
    spec: SampleSpec,
    stats: NuscenesStats,
}

/// The table folder under `dataroot`, and the dataroot (a table folder given as `dataroot`
/// is accepted).
///
/// # Errors
/// [`DataError::InvalidConfig`] when no table folder is found.
pub fn locate(dataroot: &Path, version: Option<&str>) -> Result<(PathBuf, String)> {
    if dataroot.join("scene.json").is_file() {
        if let (Some(name), Some(parent)) = (dataroot.file_name(), dataroot.parent()) {
            let name = name.to_string_lossy().into_owned();
            if version.is_none_or(|v| v == name) {
                return Ok((parent.to_path_buf(), name));
            }
        }
    }
    let found: Vec<&str> = match version {
        Some(v) => vec![v],
        None => VERSIONS.to_vec(),
    };
    for v in &found {
        if dataroot.join(v).join("scene.json").is_file() {
            return Ok((dataroot.to_path_buf(), (*v).to_string()));
        }
    }
    Err(DataError::InvalidConfig {
        what: "nuscenes",
        field: "path",
        reason: format!(
            "no {} with scene.json under {}",
            found.join(" or "),
            dataroot.display()
        ),
    })
}

/// The files [`Nuscenes::load`] reads that exist (for cache keys): the tables, the split file
/// and the map expansions.
///
/// # Errors
/// As [`locate`].
pub fn source_files(dataroot: &Path, options: &NuscenesOptions) -> Result<Vec<PathBuf>> {
    let (root, version) = locate(dataroot, options.version.as_deref())?;
    let mut files: Vec<PathBuf> = [
        "scene",
        "sample",
        "sample_annotation",
        "instance",
        "category",
        "log",
    ]
    .iter()
    .map(|t| root.join(&version).join(format!("{t}.json")))
    .collect();
    files.push(prediction_path(&root));
    if let Ok(entries) = std::fs::read_dir(root.join("maps").join("expansion")) {
        let mut maps: Vec<PathBuf> = entries
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|e| e == "json"))
            .collect();
        maps.sort();
        files.extend(maps);
    }
    files.retain(|f| f.is_file());
    Ok(files)
}

fn prediction_path(root: &Path) -> PathBuf {
    root.join("maps")
        .join("prediction")
        .join("prediction_scenes.json")
}

fn read_table<T: crate::nuscenes::schema::DeserializeRecord>(
    dir: &Path,
    name: &str,
) -> Result<Vec<T>> {
    let path = dir.join(format!("{name}.json"));
    parse_table(&path, &read_bytes(&path)?)
}

impl Nuscenes {
    /// Loads the prediction split `split` of the dataroot.
    ///
    /// # Errors
    /// See the [module docs](self); [`DataError::InvalidConfig`] for an invalid spec or
    /// options, a rate other than 2 Hz, or a split the version does not define.
    pub fn load(
        dataroot: &Path,
        split: Split,
        spec: &SampleSpec,
        options: &NuscenesOptions,
    ) -> Result<Self> {
        let (root, version) = locate(dataroot, options.version.as_deref())?;
        let names = split_scenes(devkit_split(&version, split)?)?;
        let dir = root.join(&version);
        let mut parts = Parts {
            version,
            ..Parts::default()
        };
        parts.tables = Tables {
            scene: read_table(&dir, "scene")?,
            sample: read_table(&dir, "sample")?,
            sample_annotation: read_table(&dir, "sample_annotation")?,
            instance: read_table(&dir, "instance")?,
            category: read_table(&dir, "category")?,
            log: None,
            dir: dir.clone(),
        };
        parts.files = 5;
        let log_path = dir.join("log.json");
        if log_path.is_file() {
            parts.tables.log = Some(read_table(&dir, "log")?);
            parts.files += 1;
        } else {
            parts.missing_files.push(log_path.display().to_string());
        }
        let pred_path = prediction_path(&root);
        parts.prediction = parse_prediction_scenes(&pred_path, &read_bytes(&pred_path)?)?;
        parts.files += 1;
        // The map expansions of the locations of the split's scenes.
        if let Some(logs) = &parts.tables.log {
            let wanted: std::collections::HashSet<&str> =
                names.iter().map(String::as_str).collect();
            let log_of: HashMap<&str, &str> = logs
                .iter()
                .map(|l| (l.token.as_str(), l.location.as_str()))
                .collect();
            let mut locations: Vec<&str> = parts
                .tables
                .scene
                .iter()
                .filter(|s| wanted.contains(s.name.as_str()))
                .filter_map(|s| log_of.get(s.log_token.as_str()).copied())
                .collect();
            locations.sort_unstable();
            locations.dedup();
            let mut maps = BTreeMap::new();
            let mut missing = Vec::new();
            for location in locations {
                let path = root
                    .join("maps")
                    .join("expansion")
                    .join(format!("{location}.json"));
                if path.is_file() {
                    maps.insert(
                        location.to_string(),
                        MapExpansion::parse(&path, &read_bytes(&path)?)?,
                    );
                } else {
                    missing.push(path.display().to_string());
                }
            }
            parts.files += maps.len();
            parts.maps = maps;
            parts.missing_files.extend(missing);
        }
        Self::from_parts(parts, &names, split, spec, options)
    }

    /// Builds the dataset of the scenes named `scene_names` (in that order) from parsed parts.
    ///
    /// # Errors
    /// See [`Nuscenes::load`].
    pub fn from_parts(
        parts: Parts,
        scene_names: &[String],
        split: Split,
        spec: &SampleSpec,
        options: &NuscenesOptions,
    ) -> Result<Self> {
        spec.validate()?;
        let bad_config = |field: &'static str, reason: String| DataError::InvalidConfig {
            what: "nuscenes",
            field,
            reason,
        };
        if (spec.rate_hz - KEYFRAME_HZ).abs() > 1e-9 {
            return Err(bad_config(
                "rate_hz",
                format!(
                    "nuScenes keyframes are {KEYFRAME_HZ} Hz, the spec asks for {} Hz",
                    spec.rate_hz
                ),
            ));
        }
        if !(options.lane_resolution.is_finite() && options.lane_resolution > 0.0) {
            return Err(bad_config(
                "lane_resolution",
                format!("{} is not a positive length", options.lane_resolution),
            ));
        }
        let index = Index::new(&parts.tables)?;
        let t = &parts.tables;
        let mut stats = NuscenesStats {
            version: parts.version.clone(),
            devkit_split: devkit_split(&parts.version, split)
                .unwrap_or("custom")
                .to_string(),
            files: parts.files,
            missing_files: parts.missing_files.clone(),
            ..NuscenesStats::default()
        };
        let mut skipped: BTreeMap<String, usize> = [
            "split_scenes_not_in_tables",
            "targets_unresolved",
            "instances_not_agents",
            "scenes_without_map",
            "lanes_without_arcline_path",
        ]
        .iter()
        .map(|k| (k.to_string(), 0))
        .collect();
        let mut count = |key: &str, n: usize| {
            if let Some(c) = skipped.get_mut(key) {
                *c += n;
            }
        };
        let map_lanes: BTreeMap<&str, MapLanes> = parts
            .maps
            .iter()
            .map(|(loc, m)| (loc.as_str(), m.lanes(options.lane_resolution)))
            .collect();
        for m in map_lanes.values() {
            stats.lanes += m.records;
            count("lanes_without_arcline_path", m.without_arcline_path);
        }
        let reach = match spec.lane_extent {
            Some([x0, x1, y0, y1]) => [x0.abs().max(x1.abs()), y0.abs().max(y1.abs())]
                .iter()
                .fold(0.0, |a: f64, b| a.hypot(*b)),
            None => spec.range_m,
        };
        let annotation_path = t.path("sample_annotation");

        let mut scenes = Vec::new();
        let mut times_of = Vec::new();
        let mut entries = Vec::new();
        let mut tokens = Vec::new();
        for name in scene_names {
            let targets = parts.prediction.get(name).map_or(&[][..], Vec::as_slice);
            let Some(&si) = index.scene_by_name.get(name.as_str()) else {
                if !targets.is_empty() {
                    count("split_scenes_not_in_tables", 1);
                }
                continue;
            };
            if targets.is_empty() {
                continue;
            }
            let scene = &t.scene[si];
            let keyframes = &index.samples_of_scene[si];
            let times: Vec<i64> = keyframes.iter().map(|&k| t.sample[k].timestamp).collect();
            let position: HashMap<&str, usize> = keyframes
                .iter()
                .enumerate()
                .map(|(p, &k)| (t.sample[k].token.as_str(), p))
                .collect();
            // Annotations by instance, in keyframe order.
            let mut rows: BTreeMap<&str, Vec<(usize, usize)>> = BTreeMap::new();
            for (p, &k) in keyframes.iter().enumerate() {
                for &a in index
                    .annotations_of_sample
                    .get(t.sample[k].token.as_str())
                    .into_iter()
                    .flatten()
                {
                    let ann = &t.sample_annotation[a];
                    let r = rows.entry(ann.instance_token.as_str()).or_default();
                    if r.last().is_some_and(|&(q, _)| q == p) {
                        return Err(bad(
                            &annotation_path,
                            a,
                            &ann.token,
                            "instance_token",
                            format!(
                                "instance {} is annotated twice at sample {}",
                                ann.instance_token, ann.sample_token
                            ),
                        ));
                    }
                    r.push((p, a));
                }
            }
            let resolved: Vec<(&Target, usize)> = targets
                .iter()
                .filter_map(|target| {
                    let p = *position.get(target.sample.as_str())?;
                    rows.get(target.instance.as_str())?
                        .iter()
                        .any(|&(q, _)| q == p)
                        .then_some((target, p))
                })
                .collect();
            count("targets_unresolved", targets.len() - resolved.len());
            if resolved.is_empty() {
                continue;
            }
            let is_target: std::collections::HashSet<&str> =
                resolved.iter().map(|(t, _)| t.instance.as_str()).collect();
            let mut tracks = Vec::new();
            let mut track_of: HashMap<&str, usize> = HashMap::new();
            for (instance, r) in &rows {
                let class = index
                    .class_of_instance
                    .get(instance)
                    .copied()
                    .unwrap_or(AgentClass::Other);
                if class == AgentClass::Other && !is_target.contains(instance) {
                    count("instances_not_agents", 1);
                    continue;
                }
                track_of.insert(instance, tracks.len());
                tracks.push(track(instance, class, r, &times, &t.sample_annotation));
            }
            // Lanes within reach of the scene's annotations.
            let location = t.log.as_ref().and_then(|_| index.location_of_scene(scene));
            let lanes = match location.and_then(|loc| map_lanes.get(loc)) {
                Some(m) => lanes_near(&m.lanes, &tracks, reach),
                None => {
                    count("scenes_without_map", 1);
                    Vec::new()
                }
            };
            let scene_index = scenes.len();
            for (target, p) in resolved {
                if let Some(&ti) = track_of.get(target.instance.as_str()) {
                    entries.push((scene_index, ti, p));
                    tokens.push(format!("{}_{}", target.instance, target.sample));
                }
            }
            stats.agents += tracks.len();
            scenes.push(SceneIndex::new(Scene {
                meta: SceneMeta {
                    dataset: "nuscenes".into(),
                    split,
                    scene_id: scene.name.clone(),
                    file: annotation_path.display().to_string(),
                    frame_rate: FRAME_RATE,
                },
                tracks,
                lanes,
            }));
            times_of.push(times);
        }
        stats.scenes = scenes.len();
        stats.samples = entries.len();
        stats.skipped = skipped;
        Ok(Nuscenes {
            scenes,
            times: times_of,
            entries,
            tokens,
            spec: spec.clone(),
            stats,
        })
    }

    /// The split's counts.
    pub fn stats(&self) -> &NuscenesStats {
        &self.stats
    }

    /// The scenes (those with targets).
    pub fn scenes(&self) -> impl Iterator<Item = &Scene> {
        self.scenes.iter().map(|s| &s.scene)
    }

    /// The challenge token `"<instance>_<sample>"` of sample `i`.
    pub fn token(&self, i: usize) -> Option<&str> {
        self.tokens.get(i).map(String::as_str)
    }

    /// The frames (keyframe timestamps, µs) of sample `i`'s `T_h + T_f` steps: the scene's
    /// keyframes around the current one, nominal times beyond the scene's ends.
    fn window(&self, scene: usize, position: usize) -> Vec<i64> {
        let times = &self.times[scene];
        let th = self.spec.history as i64;
        let dt = (FRAME_RATE / self.spec.rate_hz).round() as i64;
        let (first, last) = (times[0], times[times.len() - 1]);
        let n = times.len() as i64;
        (0..th + self.spec.future as i64)
            .map(|k| {
                let j = position as i64 + k - (th - 1);
                if j < 0 {
                    first + j * dt
                } else if j >= n {
                    last + (j - n + 1) * dt
                } else {
                    times[j as usize]
                }
            })
            .collect()
    }
}

impl Dataset for Nuscenes {
    fn len(&self) -> usize {
        self.entries.len()
    }

    fn get(&self, i: usize) -> Result<Sample> {
        let &(si, ti, p) = self
            .entries
            .get(i)
            .ok_or_else(|| out_of_range(i, self.entries.len()))?;
        self.scenes[si].build(ti, &self.window(si, p), &self.spec)
    }
}

/// One instance's track from its annotations `(keyframe position, annotation index)`.
fn track(
    instance: &str,
    class: AgentClass,
    rows: &[(usize, usize)],
    times: &[i64],
    annotations: &[AnnotationRecord],
) -> Track {
    let anns: Vec<&AnnotationRecord> = rows.iter().map(|&(_, a)| &annotations[a]).collect();
    let size = anns.first().map(|a| a.size);
    Track {
        id: instance.to_string(),
        class,
        frames: rows.iter().map(|&(p, _)| times[p]).collect(),
        x: anns.iter().map(|a| a.translation[0]).collect(),
        y: anns.iter().map(|a| a.translation[1]).collect(),
        vx: None,
        vy: None,
        ax: None,
        ay: None,
        heading: Some(anns.iter().map(|a| quaternion_yaw(a.rotation)).collect()),
        length: size.map(|s| s[1]),
        width: size.map(|s| s[0]),
    }
}

/// The lanes with a point within `reach` metres of the box around the tracks' positions.
fn lanes_near(lanes: &[MapLane], tracks: &[Track], reach: f64) -> Vec<MapLane> {
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for t in tracks {
        for (&x, &y) in t.x.iter().zip(&t.y) {
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
    }
    let (x0, x1, y0, y1) = (x0 - reach, x1 + reach, y0 - reach, y1 + reach);
    lanes
        .iter()
        .filter(|l| {
            l.centreline
                .iter()
                .any(|p| p[0] >= x0 && p[0] <= x1 && p[1] >= y0 && p[1] <= y1)
        })
        .cloned()
        .collect()
}

/// Token lookups over the tables, with their references checked.
struct Index<'a> {
    scene_by_name: HashMap<&'a str, usize>,
    /// Sample indices of each scene, by timestamp.
    samples_of_scene: Vec<Vec<usize>>,
    /// Annotation indices of each sample, in table order.
    annotations_of_sample: HashMap<&'a str, Vec<usize>>,
    class_of_instance: HashMap<&'a str, AgentClass>,
    location_of_log: HashMap<&'a str, &'a str>,
}

impl<'a> Index<'a> {
    fn new(t: &'a Tables) -> Result<Self> {
        let category: HashMap<&str, &str> = t
            .category
            .iter()
            .map(|c| (c.token.as_str(), c.name.as_str()))
            .collect();
        let mut class_of_instance = HashMap::with_capacity(t.instance.len());
        for (i, inst) in t.instance.iter().enumerate() {
            let name = category.get(inst.category_token.as_str()).ok_or_else(|| {
                bad(
                    &t.path("instance"),
                    i,
                    &inst.token,
                    "category_token",
                    format!("no category {}", inst.category_token),
                )
            })?;
            class_of_instance.insert(inst.token.as_str(), category_class(name));
        }
        let mut scene_by_name = HashMap::new();
        let mut scene_by_token = HashMap::new();
        let location_of_log: HashMap<&str, &str> = t
            .log
            .iter()
            .flatten()
            .map(|l| (l.token.as_str(), l.location.as_str()))
            .collect();
        for (i, s) in t.scene.iter().enumerate() {
            if scene_by_name.insert(s.name.as_str(), i).is_some() {
                return Err(bad(
                    &t.path("scene"),
                    i,
                    &s.token,
                    "name",
                    "duplicate scene name",
                ));
            }
            if t.log.is_some() && !location_of_log.contains_key(s.log_token.as_str()) {
                return Err(bad(
                    &t.path("scene"),
                    i,
                    &s.token,
                    "log_token",
                    format!("no log {}", s.log_token),
                ));
            }
            scene_by_token.insert(s.token.as_str(), i);
        }
        let mut samples_of_scene: Vec<Vec<usize>> = vec![Vec::new(); t.scene.len()];
        let mut sample_known = std::collections::HashSet::with_capacity(t.sample.len());
        for (i, s) in t.sample.iter().enumerate() {
            let si = scene_by_token.get(s.scene_token.as_str()).ok_or_else(|| {
                bad(
                    &t.path("sample"),
                    i,
                    &s.token,
                    "scene_token",
                    format!("no scene {}", s.scene_token),
                )
            })?;
            samples_of_scene[*si].push(i);
            sample_known.insert(s.token.as_str());
        }
        for list in &mut samples_of_scene {
            list.sort_by_key(|&i| (t.sample[i].timestamp, i));
            for w in list.windows(2) {
                if t.sample[w[0]].timestamp == t.sample[w[1]].timestamp {
                    let s = &t.sample[w[1]];
                    return Err(bad(
                        &t.path("sample"),
                        w[1],
                        &s.token,
                        "timestamp",
                        format!(
                            "same timestamp {} as sample {} of the same scene",
                            s.timestamp, t.sample[w[0]].token
                        ),
                    ));
                }
            }
        }
        let mut annotations_of_sample: HashMap<&str, Vec<usize>> = HashMap::new();
        for (i, a) in t.sample_annotation.iter().enumerate() {
            let path = || t.path("sample_annotation");
            if !sample_known.contains(a.sample_token.as_str()) {
                return Err(bad(
                    &path(),
                    i,
                    &a.token,
                    "sample_token",
                    format!("no sample {}", a.sample_token),
                ));
            }
            if !class_of_instance.contains_key(a.instance_token.as_str()) {
                return Err(bad(
                    &path(),
                    i,
                    &a.token,
                    "instance_token",
                    format!("no instance {}", a.instance_token),
                ));
            }
            annotations_of_sample
                .entry(a.sample_token.as_str())
                .or_default()
                .push(i);
        }
        Ok(Index {
            scene_by_name,
            samples_of_scene,
            annotations_of_sample,
            class_of_instance,
            location_of_log,
        })
    }

    fn location_of_scene(&self, scene: &SceneRecord) -> Option<&'a str> {
        self.location_of_log.get(scene.log_token.as_str()).copied()
    }
}
