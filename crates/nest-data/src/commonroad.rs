//! CommonRoad scenarios (the XML format of the CommonRoad benchmark, version 2020a): one file
//! per scenario, read with `roxmltree`.
//!
//! | element | read |
//! |---|---|
//! | root `<commonRoad timeStepSize="0.1" benchmarkID="...">` | `timeStepSize` (seconds per time step, required), `benchmarkID` (scene id; default the file stem) |
//! | `<lanelet id>` with `<leftBound>` / `<rightBound>` `<point><x/><y/></point>` lists | a [`MapLane`] per lanelet |
//! | `<lanelet>` `<successor ref>`, `<laneletType>` | successors, flags |
//! | `<dynamicObstacle id>` | a [`Track`] per obstacle |
//! | `<type>` | [`AgentClass`] (see [`agent_class`]) |
//! | `<shape><rectangle><length/><width/>` | `length`, `width` (other shapes: none) |
//! | `<initialState>`, `<trajectory><state>` | one annotation each |
//! | state `<position><point><x/><y/>` | the shape's centre, metres |
//! | state `<orientation><exact/>` | heading, radians counter-clockwise from +x |
//! | state `<time><exact/>` | the integer time step, the track's frame |
//! | state `<velocity><exact/>` | speed along the orientation, m/s: `vx = v cos θ`, `vy = v sin θ` |
//! | state `<acceleration><exact/>` | along the orientation, m/s²; kept when every state of the obstacle has it |
//! | `<staticObstacle>`, `<planningProblem>`, `<location>`, ... | no (static obstacles counted) |
//!
//! Coordinates are CommonRoad's own right-handed metres, kept as they are (samples are in the
//! target's frame anyway).
//!
//! # Tracks and samples
//! Each dynamic obstacle's states become a [`Track`] whose frames are the time steps, at
//! `1 / timeStepSize` Hz. The samples are the shared windows of the highD / NGSIM adapters:
//! time steps are resampled to the spec's rate by taking every `(1 / timeStepSize) / rate_hz`-th
//! step (an integer, or an error; nothing is interpolated), a vehicle is a target at current
//! step `c` when it is annotated at the `T_h` observed steps up to `c` and at `c + step`,
//! current steps are `stride` spec steps apart, the rest of the future is masked where the
//! track ends. Surrounding agents are the other obstacles of the scenario, lanes its
//! lanelets, each with the midline of its bounds as centreline (the bounds have the same
//! number of points in CommonRoad, pairwise averaged), as the highD reader's lanes.
//!
//! # Splits
//! CommonRoad has no train / validation / test split of ours: a folder of scenarios is a test
//! set. [`CommonRoad::load`] reads every scenario (the registry's split `all`, or `test`), and
//! its scenes and samples carry [`Split::Test`].
//!
//! # Shapes
//! [`MapLane`]s: `centreline`, `left`, `right` are `[P, 2]` polylines in driving order; tracks
//! `[T]` per field (see [`Track`]).
//!
//! # Errors
//! [`DataError::Parse`] with file, line and column (`column` is the 1-based character column
//! followed by the element path) for: text that is not XML, a root that is not
//! `<commonRoad>`, a missing `timeStepSize`, a missing element, a value that is not a number
//! or not finite (or an integer for a time step), duplicate obstacle ids, time steps that do
//! not increase, an unknown obstacle type, and lanelet bounds of different lengths.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use roxmltree::{Document, Node};
use serde::{Deserialize, Serialize};

use crate::error::{DataError, Result};
use crate::scene::{MapLane, Scene, SceneMeta};
use crate::spec::SampleSpec;
use crate::split::Split;
use crate::track::{AgentClass, Track, check_coordinate};
use crate::windows::{Windows, dataset_of_windows};

/// The dataset name.
pub const DATASET: &str = "commonroad";

/// The class of CommonRoad obstacle type `name` (2020a's `ObstacleType`): the road vehicles
/// (`car`, `truck`, `bus`, `motorcycle`, `priorityVehicle`, `parkedVehicle`, `taxi`, `train`)
/// are [`AgentClass::Vehicle`], `bicycle` [`AgentClass::Cyclist`], `pedestrian`
/// [`AgentClass::Pedestrian`], `unknown` and the static kinds (`constructionZone`,
/// `roadBoundary`, `building`, `pillar`, `median`) [`AgentClass::Other`]; any other name is
/// `None` (an error of the reader).
pub fn agent_class(name: &str) -> Option<AgentClass> {
    Some(match name {
        "car" | "truck" | "bus" | "motorcycle" | "priorityVehicle" | "parkedVehicle" | "taxi"
        | "train" => AgentClass::Vehicle,
        "bicycle" => AgentClass::Cyclist,
        "pedestrian" => AgentClass::Pedestrian,
        "unknown" | "constructionZone" | "roadBoundary" | "building" | "pillar" | "median" => {
            AgentClass::Other
        }
        _ => return None,
    })
}

/// Options of the CommonRoad dataset.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct CommonRoadOptions {
    /// Spec steps between consecutive current frames of one obstacle (1 = every resampled
    /// step).
    pub stride: usize,
}

impl Default for CommonRoadOptions {
    fn default() -> Self {
        CommonRoadOptions { stride: 1 }
    }
}

/// One parsed scenario file.
#[derive(Debug, Clone)]
pub struct Scenario {
    /// The file.
    pub path: PathBuf,
    /// Seconds per time step (`timeStepSize`).
    pub time_step_size: f64,
    /// The tracks (one per dynamic obstacle, file order) and lanes (one per lanelet).
    pub scene: Scene,
    /// Dynamic obstacles by CommonRoad type name.
    pub obstacle_types: BTreeMap<String, usize>,
    /// `<staticObstacle>` elements (not tracks: not read).
    pub static_obstacles: usize,
}

/// A parse error at byte `pos` of `text`.
fn error_at(path: &Path, doc: &Document, pos: usize, what: &str, message: String) -> DataError {
    let p = doc.text_pos_at(pos);
    DataError::Parse {
        path: path.to_path_buf(),
        row: p.row as usize,
        column: format!("{} ({what})", p.col),
        message,
    }
}

/// The reading context of one file: its path and document, for errors.
struct Ctx<'a, 'input> {
    path: &'a Path,
    doc: &'a Document<'input>,
}

impl<'input> Ctx<'_, 'input> {
    fn err(&self, node: Node, what: &str, message: String) -> DataError {
        error_at(self.path, self.doc, node.range().start, what, message)
    }

    /// The first child element named `name`.
    fn child<'a>(
        &self,
        node: Node<'a, 'input>,
        name: &str,
        what: &str,
    ) -> Result<Node<'a, 'input>> {
        node.children()
            .find(|c| c.has_tag_name(name))
            .ok_or_else(|| self.err(node, what, format!("missing <{name}>")))
    }

    /// The number in the text of `node`: finite, or an error.
    fn number(&self, node: Node, what: &str) -> Result<f64> {
        let text = node.text().unwrap_or("").trim();
        let v: f64 = text
            .parse()
            .map_err(|_| self.err(node, what, format!("{text:?} is not a number")))?;
        if v.is_finite() {
            Ok(v)
        } else {
            Err(self.err(node, what, format!("{v} is not finite")))
        }
    }

    /// The number of child `name` of `node`'s `<exact>` (`<velocity><exact>1</exact>`).
    fn exact(&self, state: Node<'_, 'input>, name: &str, what: &str) -> Result<f64> {
        let what = format!("{what} > {name}");
        let el = self.child(state, name, &what)?;
        let what = format!("{what} > exact");
        self.number(self.child(el, "exact", &what)?, &what)
    }

    /// The coordinates of a `<point><x/><y/></point>`.
    fn point(&self, point: Node<'_, 'input>, what: &str) -> Result<[f64; 2]> {
        let mut out = [0.0; 2];
        for (o, axis) in out.iter_mut().zip(["x", "y"]) {
            let what = format!("{what} > {axis}");
            let node = self.child(point, axis, &what)?;
            *o = check_coordinate(self.number(node, &what)?)
                .map_err(|m| self.err(node, &what, m))?;
        }
        Ok(out)
    }
}

/// One state of an obstacle.
struct State {
    step: i64,
    position: [f64; 2],
    orientation: f64,
    velocity: f64,
    acceleration: Option<f64>,
}

/// Parses the text of one scenario file; `path` names it in errors and samples.
///
/// # Errors
/// See the [module docs](self).
pub fn parse_scenario(path: &Path, text: &str, split: Split) -> Result<Scenario> {
    let doc = Document::parse(text).map_err(|e| {
        let p = e.pos();
        DataError::Parse {
            path: path.to_path_buf(),
            row: p.row as usize,
            column: format!("{} (xml)", p.col),
            message: format!("not XML: {e}"),
        }
    })?;
    let cx = Ctx { path, doc: &doc };
    let root = doc.root_element();
    if !root.has_tag_name("commonRoad") {
        return Err(cx.err(
            root,
            root.tag_name().name(),
            format!(
                "the root element is <{}>, not <commonRoad>",
                root.tag_name().name()
            ),
        ));
    }
    let dt_attr = root
        .attribute_node("timeStepSize")
        .ok_or_else(|| cx.err(root, "commonRoad", "missing attribute timeStepSize".into()))?;
    let dt_err = |m: String| {
        error_at(
            path,
            &doc,
            dt_attr.range_value().start,
            "commonRoad > timeStepSize",
            m,
        )
    };
    let raw = dt_attr.value().trim();
    let time_step_size: f64 = raw
        .parse()
        .map_err(|_| dt_err(format!("timeStepSize {raw:?} is not a number")))?;
    if !(time_step_size.is_finite() && time_step_size > 0.0) {
        return Err(dt_err(format!(
            "timeStepSize {time_step_size} is not a positive finite number of seconds"
        )));
    }

    let mut lanes = Vec::new();
    let mut tracks = Vec::new();
    let mut obstacle_types: BTreeMap<String, usize> = BTreeMap::new();
    let mut static_obstacles = 0;
    let mut seen_ids: BTreeMap<String, usize> = BTreeMap::new();
    for el in root.children().filter(Node::is_element) {
        match el.tag_name().name() {
            "lanelet" => lanes.push(lanelet(&cx, el)?),
            "staticObstacle" => static_obstacles += 1,
            "dynamicObstacle" => {
                let id = el
                    .attribute("id")
                    .ok_or_else(|| cx.err(el, "dynamicObstacle", "missing attribute id".into()))?
                    .trim()
                    .to_string();
                let line = doc.text_pos_at(el.range().start).row as usize;
                if let Some(first) = seen_ids.insert(id.clone(), line) {
                    return Err(cx.err(
                        el,
                        &format!("dynamicObstacle {id}"),
                        format!("duplicate obstacle id {id} (first on line {first})"),
                    ));
                }
                let (track, kind) = obstacle(&cx, el, &id)?;
                *obstacle_types.entry(kind).or_default() += 1;
                tracks.push(track);
            }
            _ => {}
        }
    }
    let file = path.display().to_string();
    let stem = path
        .file_stem()
        .map_or_else(|| "scenario".into(), |s| s.to_string_lossy().into_owned());
    let name = root
        .attribute("benchmarkID")
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map_or(stem, str::to_string);
    Ok(Scenario {
        path: path.to_path_buf(),
        time_step_size,
        scene: Scene {
            meta: SceneMeta {
                dataset: DATASET.into(),
                split,
                scene_id: format!("{DATASET}/{name}"),
                file,
                frame_rate: 1.0 / time_step_size,
            },
            tracks,
            lanes,
        },
        obstacle_types,
        static_obstacles,
    })
}

/// A `<lanelet>` as a lane: bounds, their pairwise midline, successors, types.
fn lanelet(cx: &Ctx, el: Node) -> Result<MapLane> {
    let id = el
        .attribute("id")
        .ok_or_else(|| cx.err(el, "lanelet", "missing attribute id".into()))?
        .trim()
        .to_string();
    let what = format!("lanelet {id}");
    let bound = |side: &str| -> Result<(Node, Vec<[f64; 2]>)> {
        let what = format!("{what} > {side}");
        let b = cx.child(el, side, &what)?;
        let what = format!("{what} > point");
        let pts = b
            .children()
            .filter(|c| c.has_tag_name("point"))
            .map(|p| cx.point(p, &what))
            .collect::<Result<Vec<_>>>()?;
        if pts.len() < 2 {
            return Err(cx.err(
                b,
                &what,
                format!("{} point(s): a bound needs at least 2", pts.len()),
            ));
        }
        Ok((b, pts))
    };
    let (_, left) = bound("leftBound")?;
    let (right_node, right) = bound("rightBound")?;
    if left.len() != right.len() {
        return Err(cx.err(
            right_node,
            &format!("{what} > rightBound"),
            format!(
                "{} points, the leftBound {}: CommonRoad bounds have the same number of points",
                right.len(),
                left.len()
            ),
        ));
    }
    let centreline = left
        .iter()
        .zip(&right)
        .map(|(l, r)| [(l[0] + r[0]) / 2.0, (l[1] + r[1]) / 2.0])
        .collect();
    let successors = el
        .children()
        .filter(|c| c.has_tag_name("successor"))
        .filter_map(|c| c.attribute("ref").map(|r| r.trim().to_string()))
        .collect();
    let flags = el
        .children()
        .filter(|c| c.has_tag_name("laneletType"))
        .filter_map(|c| c.text().map(|t| t.trim().to_string()))
        .filter(|t| !t.is_empty())
        .collect();
    Ok(MapLane {
        id,
        centreline,
        left: Some(left),
        right: Some(right),
        flags,
        successors,
    })
}

/// A `<dynamicObstacle>` as a track, with its type name.
fn obstacle(cx: &Ctx, el: Node, id: &str) -> Result<(Track, String)> {
    let what = format!("dynamicObstacle {id}");
    let type_node = cx.child(el, "type", &format!("{what} > type"))?;
    let kind = type_node.text().unwrap_or("").trim().to_string();
    let class = agent_class(&kind).ok_or_else(|| {
        cx.err(
            type_node,
            &format!("{what} > type"),
            format!(
                "unknown obstacle type {kind:?} (car, truck, bus, motorcycle, bicycle, \
                 pedestrian, priorityVehicle, parkedVehicle, taxi, train, unknown, ...)"
            ),
        )
    })?;
    let mut size = None;
    if let Some(shape) = el.children().find(|c| c.has_tag_name("shape")) {
        if let Some(rect) = shape.children().find(|c| c.has_tag_name("rectangle")) {
            let w = format!("{what} > shape > rectangle");
            let length = cx.number(cx.child(rect, "length", &w)?, &format!("{w} > length"))?;
            let width = cx.number(cx.child(rect, "width", &w)?, &format!("{w} > width"))?;
            size = Some((length, width));
        }
    }
    let initial = cx.child(el, "initialState", &what)?;
    let mut states = vec![(initial, format!("{what} > initialState"))];
    if let Some(traj) = el.children().find(|c| c.has_tag_name("trajectory")) {
        let w = format!("{what} > trajectory > state");
        states.extend(
            traj.children()
                .filter(|c| c.has_tag_name("state"))
                .map(|s| (s, w.clone())),
        );
    }
    let mut parsed: Vec<State> = Vec::with_capacity(states.len());
    for (node, w) in &states {
        let s = state(cx, *node, w)?;
        if let Some(last) = parsed.last()
            && s.step <= last.step
        {
            let t = cx.child(*node, "time", w)?;
            return Err(cx.err(
                t,
                &format!("{w} > time"),
                format!(
                    "obstacle {id}: time step {} after {}: time steps must increase",
                    s.step, last.step
                ),
            ));
        }
        parsed.push(s);
    }
    let frames = parsed.iter().map(|s| s.step).collect();
    let x = parsed.iter().map(|s| s.position[0]).collect();
    let y = parsed.iter().map(|s| s.position[1]).collect();
    let mut track = Track::from_positions(id, class, frames, x, y);
    track.vx = Some(
        parsed
            .iter()
            .map(|s| s.velocity * s.orientation.cos())
            .collect(),
    );
    track.vy = Some(
        parsed
            .iter()
            .map(|s| s.velocity * s.orientation.sin())
            .collect(),
    );
    track.heading = Some(parsed.iter().map(|s| s.orientation).collect());
    if let Some(acc) = parsed
        .iter()
        .map(|s| s.acceleration)
        .collect::<Option<Vec<f64>>>()
    {
        track.ax = Some(
            acc.iter()
                .zip(&parsed)
                .map(|(a, s)| a * s.orientation.cos())
                .collect(),
        );
        track.ay = Some(
            acc.iter()
                .zip(&parsed)
                .map(|(a, s)| a * s.orientation.sin())
                .collect(),
        );
    }
    if let Some((length, width)) = size {
        track.length = Some(length);
        track.width = Some(width);
    }
    Ok((track, kind))
}

/// One `<initialState>` or `<state>`.
fn state(cx: &Ctx, node: Node, what: &str) -> Result<State> {
    let position = cx.child(node, "position", &format!("{what} > position"))?;
    let point = cx.child(position, "point", &format!("{what} > position"))?;
    let position = cx.point(point, &format!("{what} > position > point"))?;
    let time = cx.child(node, "time", what)?;
    let tw = format!("{what} > time > exact");
    let exact = cx.child(time, "exact", &format!("{what} > time"))?;
    let t = cx.number(exact, &tw)?;
    if t.fract() != 0.0 || t.abs() > 9e15 {
        return Err(cx.err(exact, &tw, format!("{t} is not an integer time step")));
    }
    let acceleration = match node.children().find(|c| c.has_tag_name("acceleration")) {
        Some(_) => Some(cx.exact(node, "acceleration", what)?),
        None => None,
    };
    Ok(State {
        step: t as i64,
        position,
        orientation: cx.exact(node, "orientation", what)?,
        velocity: cx.exact(node, "velocity", what)?,
        acceleration,
    })
}

/// Reads one scenario file.
///
/// # Errors
/// [`DataError::Io`]; [`DataError::Parse`] for text that is not UTF-8, or see
/// [`parse_scenario`].
pub fn read_scenario(path: &Path, split: Split) -> Result<Scenario> {
    let bytes = std::fs::read(path).map_err(|source| DataError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let text = String::from_utf8(bytes).map_err(|e| {
        let upto = &e.as_bytes()[..e.utf8_error().valid_up_to()];
        let row = upto.iter().filter(|&&b| b == b'\n').count() + 1;
        let col = upto.iter().rev().take_while(|&&b| b != b'\n').count() + 1;
        DataError::Parse {
            path: path.to_path_buf(),
            row,
            column: format!("{col} (xml)"),
            message: "not UTF-8 text".into(),
        }
    })?;
    parse_scenario(path, &text, split)
}

/// The scenario files of `path`: the file itself, or the `.xml` files of the folder, sorted
/// by name.
///
/// # Errors
/// [`DataError::Io`] for a path that does not exist or a folder that cannot be read.
pub fn scenario_files(path: &Path) -> Result<Vec<PathBuf>> {
    crate::ngsim::files_of(path, |p| {
        p.extension().is_some_and(|e| e.eq_ignore_ascii_case("xml"))
    })
}

/// Counts of a CommonRoad selection.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct CommonRoadStats {
    /// Scenario files read.
    pub files: usize,
    /// Dynamic obstacles (tracks).
    pub agents: usize,
    /// Lanelets (lanes).
    pub lanes: usize,
    /// Samples.
    pub samples: usize,
    /// Obstacles without a single window (fewer than `T_h` observed steps plus one future).
    pub obstacles_too_short: usize,
    /// `<staticObstacle>` elements, not read.
    pub static_obstacles: usize,
    /// Dynamic obstacles by CommonRoad type.
    pub obstacle_types: BTreeMap<String, usize>,
}

/// CommonRoad scenarios as a dataset of samples (a test set: every scenario).
#[derive(Debug, Clone)]
pub struct CommonRoad {
    windows: Windows,
    stats: CommonRoadStats,
}

impl CommonRoad {
    /// Loads every scenario of `path` (one file or a folder of them, see [`scenario_files`]).
    ///
    /// # Errors
    /// File errors (see [`parse_scenario`]); [`DataError::InvalidConfig`] for no scenario
    /// file, or as [`CommonRoad::from_scenarios`].
    pub fn load(path: &Path, spec: &SampleSpec, options: &CommonRoadOptions) -> Result<Self> {
        let files = scenario_files(path)?;
        if files.is_empty() {
            return Err(DataError::InvalidConfig {
                what: DATASET,
                field: "path",
                reason: format!("no .xml scenario file in {}", path.display()),
            });
        }
        let scenarios = files
            .iter()
            .map(|f| read_scenario(f, Split::Test))
            .collect::<Result<Vec<_>>>()?;
        Self::from_scenarios(scenarios, spec, options)
    }

    /// Builds the samples of parsed scenarios.
    ///
    /// # Errors
    /// [`DataError::InvalidConfig`] for an invalid spec, a zero stride, a scenario rate that is
    /// not an integer multiple of the spec's, or scenarios of different time step sizes.
    pub fn from_scenarios(
        scenarios: Vec<Scenario>,
        spec: &SampleSpec,
        options: &CommonRoadOptions,
    ) -> Result<Self> {
        spec.validate()?;
        let bad = |field: &'static str, reason: String| DataError::InvalidConfig {
            what: DATASET,
            field,
            reason,
        };
        if options.stride == 0 {
            return Err(bad("stride", "must be at least 1".into()));
        }
        let mut step = None;
        let mut windows = Windows::new(1, spec);
        let mut stats = CommonRoadStats::default();
        for sc in scenarios {
            let ratio = 1.0 / (sc.time_step_size * spec.rate_hz);
            let rounded = ratio.round();
            if (ratio - rounded).abs() > 1e-6 || rounded < 1.0 {
                return Err(bad(
                    "rate_hz",
                    format!(
                        "{}: timeStepSize {} s is not a whole number of steps of {} Hz",
                        sc.path.display(),
                        sc.time_step_size,
                        spec.rate_hz
                    ),
                ));
            }
            let s = rounded as i64;
            match step {
                Some(prev) if prev != s => {
                    return Err(bad(
                        "path",
                        format!(
                            "{}: timeStepSize {} s differs from the scenarios before it \
                             ({prev} steps per sample step, this one {s}): read them apart",
                            sc.path.display(),
                            sc.time_step_size
                        ),
                    ));
                }
                _ => step = Some(s),
            }
            windows.step = s;
            stats.files += 1;
            stats.lanes += sc.scene.lanes.len();
            stats.static_obstacles += sc.static_obstacles;
            for (k, n) in sc.obstacle_types {
                *stats.obstacle_types.entry(k).or_default() += n;
            }
            let counts = windows.push_tracks(sc.scene, s * options.stride as i64, |_| true);
            stats.agents += counts.agents;
            stats.obstacles_too_short += counts.too_short;
        }
        stats.samples = windows.entries.len();
        Ok(CommonRoad { windows, stats })
    }

    /// The counts.
    pub fn stats(&self) -> &CommonRoadStats {
        &self.stats
    }

    /// The scenes (one per scenario).
    pub fn scenes(&self) -> impl Iterator<Item = &Scene> {
        self.windows.scenes()
    }
}

dataset_of_windows!(CommonRoad);
