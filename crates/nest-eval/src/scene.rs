//! One sample's scene figure, like the paper's qualitative figure: lanes, every agent's
//! history, the target's ground truth, the `K` predicted modes and the target's hyperedges,
//! drawn as PNG or SVG (the bundled font of [`crate::plot`], no system fonts).
//!
//! The figure is built from plain data: the [`Sample`] (histories, lanes, target frame), the
//! sample's [`PredictionRecord`] (world-frame modes in generator order, ground truth, history
//! and, when [`PredictionRecord::set_hypergraph`] filled them, the hypergraph fields) and the
//! generators that [`crate::diagnose`] found dead over a set of records. A crate user draws a
//! sample with
//!
//! ```no_run
//! # fn draw(sample: &nest_data::Sample, record: &nest_eval::PredictionRecord,
//! #         records: &[nest_eval::PredictionRecord]) -> nest_eval::Result<()> {
//! use nest_eval::diagnose::{DiagnoseOptions, diagnose};
//! use nest_eval::scene::{SceneFigure, SceneOptions, write_figure};
//!
//! let dead = diagnose(records, &DiagnoseOptions::default())?.modes.dead;
//! let options = SceneOptions {
//!     label: "eth_ucy-zara1 test".into(),
//!     dead_generators: dead,
//!     ..SceneOptions::default()
//! };
//! let fig = SceneFigure::new(sample, record, &options)?;
//! write_figure(&fig, std::path::Path::new("scene.png"))?;
//! # Ok(()) }
//! ```
//!
//! In world coordinates (or the target frame, [`SceneFrame::Target`]), metres, one metre the
//! same length on both axes, the figure shows:
//!
//! - lanes (grey polylines) when the sample has any;
//! - every agent's observed history (thin grey; the target thick black, its current position a
//!   filled dot), masked steps left out (no interpolation across a gap);
//! - the target's ground-truth future (green, dashed);
//! - the `K` predicted modes: opacity and line width grow with the mode's probability, the five
//!   most probable regular modes in their own colours with their probabilities in the legend,
//!   the mode of lowest ADE marked in the legend;
//! - modes of *dead* generators (generators that never have the lowest ADE of a sample in the
//!   diagnosed records, [`crate::diagnose::ModeReport::dead`]) thin, dotted, grey, with one
//!   legend entry "n modes never selected (dead generators)";
//! - *implausible* modes ([`crate::diagnose::is_implausible`]: faster or accelerating harder
//!   than the class's limits) red and dashed, with one legend entry "n implausible modes
//!   (speed/accel limits)"; a mode that is both is red and dotted, counted in both entries;
//! - every hyperedge that contains the target (agent 0), identical ones merged: a translucent
//!   convex hull over its members' current positions and a coloured ring around each member
//!   (one ring radius per group, so overlapping groups stay visible); members that joined
//!   through a small-world shortcut (`C_ij < α_i`, `η_ij ≤ β_i`) get a dashed ring. The legend
//!   gives each group's size, its shortcut count and the target's clustering coefficient
//!   `C_0j`. A record without a hypergraph (ablation C) has no groups.
//!
//! The title names the label, the sample and its minADE_K / minFDE_K over all `K` modes
//! ([`SampleMetrics`], nuscenes-devkit semantics).
//!
//! # Shapes
//! `n` agents (the target first), `T_h` history steps, `T_f` future steps, `K` modes, `s`
//! hyperedges: [`SceneFigure::histories`] `[n][T_h]`, [`SceneFigure::current`] `[n]`,
//! [`SceneFigure::gt`] `[T_f]`, [`SceneFigure::modes`] `[K]` of `T_f` points each, in the
//! record's (generator) order; the record's hypergraph has `agents [n]` (the sample's agent ids
//! in order), `hyperedges [s]` each with `clustering [n]`, `α [n]`, `β [n]`.

use std::collections::BTreeSet;
use std::path::Path;

use nest_data::sample::{FEAT_X, FEAT_Y};
use nest_data::{Frame2, Sample};
use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use crate::diagnose::is_implausible;
use crate::error::{EvalError, Result};
use crate::hypergraph::SampleHypergraph;
use crate::metrics::{SampleMetrics, rank_modes};
use crate::plot::{ensure_font, err};
use crate::predictions::PredictionRecord;

/// Figure size in pixels.
pub const FIGURE_SIZE: (u32, u32) = (1200, 900);
/// Width of the legend column in pixels.
const LEGEND_WIDTH: u32 = 340;
/// Regular modes drawn in their own colour and listed one by one in the legend.
pub const LABELLED_MODES: usize = 5;

/// The coordinates of a figure.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum SceneFrame {
    /// World coordinates, as in the source data.
    #[default]
    World,
    /// The target-centric frame of the sample (x along the target's heading).
    Target,
}

impl std::str::FromStr for SceneFrame {
    type Err = EvalError;

    /// `"world"` or `"target"`.
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "world" => Ok(Self::World),
            "target" => Ok(Self::Target),
            other => Err(EvalError::Config(format!(
                "frame {other:?}: expected world or target"
            ))),
        }
    }
}

/// Options of [`SceneFigure::new`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SceneOptions {
    /// World or target-frame coordinates.
    pub frame: SceneFrame,
    /// The start of the title (dataset, split, model variant).
    pub label: String,
    /// Generators that are dead over the diagnosed records
    /// ([`crate::diagnose::ModeReport::dead`]); their modes are drawn as dead.
    pub dead_generators: Vec<usize>,
}

/// One hyperedge that contains the target.
#[derive(Debug, Clone, PartialEq)]
pub struct Group {
    /// The hyperedge's index `j < s` within the sample.
    pub edge: usize,
    /// Member agents (indices into the sample's agents, 0 = the target), increasing.
    pub members: Vec<usize>,
    /// Whether each member joined through a small-world shortcut (same order as `members`).
    pub shortcut: Vec<bool>,
    /// The target's clustering coefficient `C_0j` for this hyperedge.
    pub c_target: f64,
}

/// The hyperedges of `h` that contain the target (agent 0), by hyperedge index.
pub fn target_groups(h: &SampleHypergraph) -> Vec<Group> {
    h.hyperedges
        .iter()
        .enumerate()
        .filter(|(_, e)| e.members.contains(&0))
        .map(|(edge, e)| Group {
            edge,
            members: e.members.clone(),
            shortcut: e.shortcut.clone(),
            c_target: e.clustering.first().copied().map_or(f64::NAN, f64::from),
        })
        .collect()
}

/// Hyperedges of the target with the same members (and the same shortcut flags), drawn as one
/// group.
#[derive(Debug, Clone, PartialEq)]
pub struct MergedGroup {
    /// The hyperedges, increasing.
    pub edges: Vec<usize>,
    /// Member agents, as in [`Group::members`].
    pub members: Vec<usize>,
    /// Shortcut flags, as in [`Group::shortcut`].
    pub shortcut: Vec<bool>,
    /// `C_0j` of each hyperedge, in the order of `edges`.
    pub c_target: Vec<f64>,
}

impl MergedGroup {
    /// `"hyperedge 3"`, `"hyperedges 0-2, 5"` (runs of consecutive indices as ranges).
    pub fn name(&self) -> String {
        let mut runs: Vec<(usize, usize)> = Vec::new();
        for &e in &self.edges {
            match runs.last_mut() {
                Some(run) if run.1 + 1 == e => run.1 = e,
                _ => runs.push((e, e)),
            }
        }
        let parts: Vec<String> = runs
            .iter()
            .map(|&(first, last)| {
                if first == last {
                    first.to_string()
                } else {
                    format!("{first}-{last}")
                }
            })
            .collect();
        let plural = if self.edges.len() == 1 { "" } else { "s" };
        format!("hyperedge{plural} {}", parts.join(", "))
    }

    /// `"C = 0.71"` or `"C = 0.62..0.98"` (the target's `C_0j` over the merged hyperedges).
    pub fn c_range(&self) -> String {
        let lo = self.c_target.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = self
            .c_target
            .iter()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max);
        if (hi - lo).abs() < 5e-3 {
            format!("C = {lo:.2}")
        } else {
            format!("C = {lo:.2}..{hi:.2}")
        }
    }

    /// Members that joined by a shortcut.
    pub fn shortcuts(&self) -> usize {
        self.shortcut.iter().filter(|&&s| s).count()
    }
}

/// Merges the hyperedges of `groups` that have exactly the same members and shortcut flags
/// (in order of their first hyperedge): a group formed `s` times is drawn once.
pub fn merge_groups(groups: &[Group]) -> Vec<MergedGroup> {
    let mut out: Vec<MergedGroup> = Vec::new();
    for g in groups {
        match out
            .iter_mut()
            .find(|m| m.members == g.members && m.shortcut == g.shortcut)
        {
            Some(m) => {
                m.edges.push(g.edge);
                m.c_target.push(g.c_target);
            }
            None => out.push(MergedGroup {
                edges: vec![g.edge],
                members: g.members.clone(),
                shortcut: g.shortcut.clone(),
                c_target: vec![g.c_target],
            }),
        }
    }
    out
}

/// The convex hull of `points` (Andrew's monotone chain), counter-clockwise from the
/// lowest-leftmost point, without collinear points; fewer than three distinct points come back
/// as they are (sorted, deduplicated).
pub fn convex_hull(points: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let mut p: Vec<[f64; 2]> = points.to_vec();
    p.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    p.dedup();
    if p.len() < 3 {
        return p;
    }
    let cross = |o: [f64; 2], a: [f64; 2], b: [f64; 2]| {
        (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
    };
    let mut hull: Vec<[f64; 2]> = Vec::with_capacity(2 * p.len());
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &[f64; 2]>> = if pass == 0 {
            Box::new(p.iter())
        } else {
            Box::new(p.iter().rev())
        };
        for &q in iter {
            while let [.., a, b] = hull[start..] {
                if cross(a, b, q) > 0.0 {
                    break;
                }
                hull.pop();
            }
            hull.push(q);
        }
        hull.pop();
    }
    hull
}

/// One predicted mode of the figure.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneMode {
    /// The mode's probability.
    pub prob: f64,
    /// `[T_f]` points in the figure's coordinates.
    pub points: Vec<[f64; 2]>,
    /// The generator that produced it (the mode's `generator`, else its position).
    pub generator: usize,
    /// Its generator is dead over the diagnosed records.
    pub dead: bool,
    /// It breaks its class's speed or acceleration limit
    /// ([`crate::diagnose::is_implausible`]).
    pub implausible: bool,
}

impl SceneMode {
    /// Neither dead nor implausible: drawn with the probability encoding.
    pub fn is_regular(&self) -> bool {
        !(self.dead || self.implausible)
    }
}

/// Everything the figure shows, in the figure's coordinates (metres).
#[derive(Debug, Clone, PartialEq)]
pub struct SceneFigure {
    /// The title line.
    pub title: String,
    /// Axis labels (x, y).
    pub axes: (String, String),
    /// Lane polylines.
    pub lanes: Vec<Vec<[f64; 2]>>,
    /// The sample's agent ids (the target first).
    pub agent_ids: Vec<String>,
    /// Per agent (0 = target): the observed steps, `None` where masked.
    pub histories: Vec<Vec<Option<[f64; 2]>>>,
    /// Each agent's last observed position.
    pub current: Vec<Option<[f64; 2]>>,
    /// The target's ground-truth future, `None` where masked.
    pub gt: Vec<Option<[f64; 2]>>,
    /// The predicted modes, in the record's order.
    pub modes: Vec<SceneMode>,
    /// Index of the mode of lowest ADE, when the sample has ground truth.
    pub best_mode: Option<usize>,
    /// Whether the record carries a hypergraph (not under ablation C).
    pub has_hypergraph: bool,
    /// The hyperedges containing the target, identical ones merged.
    pub groups: Vec<MergedGroup>,
}

impl SceneFigure {
    /// The figure of `sample` predicted as `record` (see the module docs).
    ///
    /// # Errors
    /// [`EvalError::Invalid`] when the record is not the sample's (another sample id or
    /// target), when its hypergraph fields are inconsistent or name other agents than the
    /// sample's, or when its modes fail [`crate::metrics::validate`].
    pub fn new(sample: &Sample, record: &PredictionRecord, options: &SceneOptions) -> Result<Self> {
        if record.sample_id != sample.id || record.agent_id != sample.target().id {
            return Err(EvalError::Invalid(format!(
                "the record of sample {} / agent {} is not the figure's sample {} / agent {}",
                record.sample_id,
                record.agent_id,
                sample.id,
                sample.target().id
            )));
        }
        let agent_ids: Vec<String> = sample.agents.iter().map(|a| a.id.clone()).collect();
        let hypergraph = record.hypergraph()?;
        if let Some(h) = &hypergraph
            && h.agents != agent_ids
        {
            return Err(EvalError::Invalid(format!(
                "sample {}: the hypergraph's agents {:?} are not the sample's {agent_ids:?}",
                sample.id, h.agents
            )));
        }
        let metrics = SampleMetrics::compute(&record.gt, &record.modes)?;

        let frame: Frame2 = sample.transform;
        let world = options.frame == SceneFrame::World;
        // Sample data is in the target frame, record data in world coordinates.
        let from_local = |p: [f64; 2]| if world { frame.to_world(p) } else { p };
        let from_world = |p: [f64; 2]| if world { p } else { frame.to_local(p) };
        let dead: BTreeSet<usize> = options.dead_generators.iter().copied().collect();
        let modes: Vec<SceneMode> = record
            .modes
            .iter()
            .enumerate()
            .map(|(i, m)| {
                let generator = m.generator.unwrap_or(i);
                SceneMode {
                    prob: m.prob,
                    points: m.xy.iter().map(|&p| from_world(p)).collect(),
                    generator,
                    dead: dead.contains(&generator),
                    implausible: is_implausible(record, m),
                }
            })
            .collect();
        let k = modes.len();
        let best_mode = metrics.as_ref().and_then(|m| {
            m.errors
                .iter()
                .zip(&m.order)
                .min_by(|a, b| a.0.ade.total_cmp(&b.0.ade))
                .map(|(_, &i)| i)
        });
        let score = match &metrics {
            Some(m) => format!(
                "minADE_{k} {:.2} m, minFDE_{k} {:.2} m",
                m.min_ade(k),
                m.min_fde(k)
            ),
            None => "no ground truth".to_string(),
        };
        let histories: Vec<Vec<Option<[f64; 2]>>> = sample
            .agents
            .iter()
            .map(|a| {
                a.features
                    .iter()
                    .zip(&a.mask)
                    .map(|(f, &m)| {
                        m.then(|| from_local([f64::from(f[FEAT_X]), f64::from(f[FEAT_Y])]))
                    })
                    .collect()
            })
            .collect();
        let current = histories
            .iter()
            .map(|h| h.iter().rev().find_map(|p| *p))
            .collect();
        let groups = hypergraph
            .as_ref()
            .map(|h| merge_groups(&target_groups(h)))
            .unwrap_or_default();
        let axes = if world {
            ("x (m, world)".to_string(), "y (m, world)".to_string())
        } else {
            (
                "x along the target's heading (m)".to_string(),
                "y (m, target frame)".to_string(),
            )
        };
        Ok(SceneFigure {
            title: format!("{} · {} · {score}", options.label, sample.id),
            axes,
            lanes: sample
                .lanes
                .iter()
                .map(|l| {
                    l.points
                        .iter()
                        .map(|p| from_local([f64::from(p[0]), f64::from(p[1])]))
                        .collect()
                })
                .collect(),
            agent_ids,
            histories,
            current,
            gt: record.gt.iter().map(|p| p.map(from_world)).collect(),
            modes,
            best_mode,
            has_hypergraph: hypergraph.is_some(),
            groups,
        })
    }

    /// Indices of the modes of dead generators.
    pub fn dead_modes(&self) -> Vec<usize> {
        self.modes_where(|m| m.dead)
    }

    /// Indices of the implausible modes.
    pub fn implausible_modes(&self) -> Vec<usize> {
        self.modes_where(|m| m.implausible)
    }

    fn modes_where(&self, keep: impl Fn(&SceneMode) -> bool) -> Vec<usize> {
        self.modes
            .iter()
            .enumerate()
            .filter(|(_, m)| keep(m))
            .map(|(i, _)| i)
            .collect()
    }

    /// The members of `group` as agent ids, `*` after each that joined by a shortcut
    /// (`"7 3 9*"`).
    pub fn member_ids(&self, group: &MergedGroup) -> String {
        let ids: Vec<String> = group
            .members
            .iter()
            .zip(&group.shortcut)
            .map(|(&a, &s)| {
                let id = self.agent_ids.get(a).map_or("?", String::as_str);
                if s { format!("{id}*") } else { id.to_string() }
            })
            .collect();
        ids.join(" ")
    }
}

/// The file formats [`write_figure`] draws.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FigureFormat {
    /// A bitmap.
    Png,
    /// A vector drawing.
    Svg,
}

impl FigureFormat {
    /// The format of `path` by its extension (`.png` or `.svg`, any case).
    ///
    /// # Errors
    /// [`EvalError::Config`] for any other extension.
    pub fn of(path: &Path) -> Result<Self> {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase);
        match ext.as_deref() {
            Some("png") => Ok(Self::Png),
            Some("svg") => Ok(Self::Svg),
            _ => Err(EvalError::Config(format!(
                "{}: the figure must end in .png or .svg",
                path.display()
            ))),
        }
    }
}

/// Draws `fig` into `path`: PNG or SVG by the extension ([`FigureFormat::of`]),
/// [`FIGURE_SIZE`] pixels.
///
/// # Errors
/// [`EvalError::Config`] for another extension; [`EvalError::Plot`] (naming the file) when
/// drawing or writing fails.
pub fn write_figure(fig: &SceneFigure, path: &Path) -> Result<()> {
    let format = FigureFormat::of(path)?;
    ensure_font()?;
    match format {
        FigureFormat::Png => draw_figure(
            &BitMapBackend::new(path, FIGURE_SIZE).into_drawing_area(),
            fig,
        ),
        FigureFormat::Svg => {
            draw_figure(&SVGBackend::new(path, FIGURE_SIZE).into_drawing_area(), fig)
        }
    }
    .map_err(|e| match e {
        EvalError::Plot(m) => EvalError::Plot(format!("{}: {m}", path.display())),
        other => other,
    })
}

/// Colours of the labelled modes (most probable first).
const MODE_COLOURS: [RGBColor; LABELLED_MODES] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
];
/// Colour of the other regular modes.
const OTHER_MODES: RGBColor = RGBColor(90, 140, 210);
/// Colour of dead generators' modes.
const DEAD_COLOUR: RGBColor = RGBColor(130, 130, 130);
/// Colour of implausible modes.
const IMPLAUSIBLE_COLOUR: RGBColor = RGBColor(220, 20, 20);
/// Colours of the hyperedges.
const GROUP_COLOURS: [RGBColor; 8] = [
    RGBColor(230, 171, 2),
    RGBColor(102, 166, 30),
    RGBColor(231, 41, 138),
    RGBColor(117, 112, 179),
    RGBColor(217, 95, 2),
    RGBColor(27, 158, 119),
    RGBColor(166, 118, 29),
    RGBColor(102, 102, 102),
];
const GT_COLOUR: RGBColor = RGBColor(0, 150, 60);

/// Consecutive observed runs of a masked polyline.
fn runs(points: &[Option<[f64; 2]>]) -> Vec<Vec<(f64, f64)>> {
    let mut out = Vec::new();
    let mut cur: Vec<(f64, f64)> = Vec::new();
    for p in points {
        match p {
            Some(p) => cur.push((p[0], p[1])),
            None => {
                if !cur.is_empty() {
                    out.push(std::mem::take(&mut cur));
                }
            }
        }
    }
    if !cur.is_empty() {
        out.push(cur);
    }
    out
}

/// The axis ranges: every drawn point with a 10 % (at least 1 m) margin, widened so that one
/// metre has the same length on both axes in a plotting area of `w × h` pixels.
fn equal_ranges(fig: &SceneFigure, w: u32, h: u32) -> ((f64, f64), (f64, f64)) {
    let mut pts: Vec<[f64; 2]> = Vec::new();
    pts.extend(fig.lanes.iter().flatten());
    pts.extend(fig.histories.iter().flatten().flatten());
    pts.extend(fig.gt.iter().flatten());
    pts.extend(fig.modes.iter().flat_map(|m| m.points.iter()));
    let pts: Vec<[f64; 2]> = pts
        .into_iter()
        .filter(|p| p[0].is_finite() && p[1].is_finite())
        .collect();
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for p in &pts {
        x0 = x0.min(p[0]);
        x1 = x1.max(p[0]);
        y0 = y0.min(p[1]);
        y1 = y1.max(p[1]);
    }
    if pts.is_empty() {
        (x0, x1, y0, y1) = (-1.0, 1.0, -1.0, 1.0);
    }
    let pad = (0.1 * (x1 - x0).max(y1 - y0)).max(1.0);
    let (mut x0, mut x1, mut y0, mut y1) = (x0 - pad, x1 + pad, y0 - pad, y1 + pad);
    let aspect = f64::from(w.max(1)) / f64::from(h.max(1));
    let (sx, sy) = (x1 - x0, y1 - y0);
    if sx / sy < aspect {
        let grow = (sy * aspect - sx) / 2.0;
        x0 -= grow;
        x1 += grow;
    } else {
        let grow = (sx / aspect - sy) / 2.0;
        y0 -= grow;
        y1 += grow;
    }
    ((x0, x1), (y0, y1))
}

/// How a line is stroked.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Stroke {
    Solid,
    Dashed,
    Dotted,
}

/// A legend entry: a line sample, or a filled swatch with a ring; its label may have several
/// lines.
enum Key {
    Line(RGBAColor, u32, Stroke),
    Swatch(RGBAColor),
}

/// Draws `points` with `stroke`.
fn draw_line<DB: DrawingBackend>(
    chart: &mut ChartContext<'_, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    points: Vec<(f64, f64)>,
    style: ShapeStyle,
    stroke: Stroke,
) -> Result<()> {
    match stroke {
        Stroke::Solid => chart.draw_series(LineSeries::new(points, style)),
        Stroke::Dashed => chart.draw_series(DashedLineSeries::new(points, 8, 5, style)),
        Stroke::Dotted => chart.draw_series(DashedLineSeries::new(points, 2, 4, style)),
    }
    .map_err(err)?;
    Ok(())
}

fn draw_figure<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, fig: &SceneFigure) -> Result<()> {
    root.fill(&WHITE).map_err(err)?;
    let body = root.titled(&fig.title, ("sans-serif", 20)).map_err(err)?;
    let (w, _) = body.dim_in_pixel();
    let (plot, legend) = body.split_horizontally(w.saturating_sub(LEGEND_WIDTH));
    let build = |x: (f64, f64), y: (f64, f64)| {
        ChartBuilder::on(&plot)
            .margin(14)
            .x_label_area_size(44)
            .y_label_area_size(58)
            .build_cartesian_2d(x.0..x.1, y.0..y.1)
            .map_err(err)
    };
    let (pw, ph) = build((0.0, 1.0), (0.0, 1.0))?
        .plotting_area()
        .dim_in_pixel();
    let (xr, yr) = equal_ranges(fig, pw, ph);
    let mut chart = build(xr, yr)?;
    chart
        .configure_mesh()
        .x_desc(fig.axes.0.as_str())
        .y_desc(fig.axes.1.as_str())
        .label_style(("sans-serif", 14))
        .axis_desc_style(("sans-serif", 16))
        .light_line_style(RGBColor(238, 238, 238))
        .bold_line_style(RGBColor(215, 215, 215))
        .draw()
        .map_err(err)?;
    let mut keys: Vec<(Key, String)> = Vec::new();

    // Lanes.
    let lane = RGBColor(185, 185, 185).to_rgba();
    for l in &fig.lanes {
        let points = l.iter().map(|p| (p[0], p[1])).collect();
        draw_line(&mut chart, points, lane.stroke_width(2), Stroke::Solid)?;
    }
    if !fig.lanes.is_empty() {
        keys.push((
            Key::Line(lane, 2, Stroke::Solid),
            format!("lanes ({})", fig.lanes.len()),
        ));
    }

    // Hyperedges: hulls first (under everything else).
    let member_pos = |a: usize| fig.current.get(a).copied().flatten();
    for (gi, g) in fig.groups.iter().enumerate() {
        let colour = GROUP_COLOURS[gi % GROUP_COLOURS.len()];
        let pts: Vec<[f64; 2]> = g.members.iter().filter_map(|&a| member_pos(a)).collect();
        let hull: Vec<(f64, f64)> = convex_hull(&pts).iter().map(|p| (p[0], p[1])).collect();
        if hull.len() >= 3 {
            chart
                .draw_series(std::iter::once(Polygon::new(
                    hull.clone(),
                    colour.mix(0.14).filled(),
                )))
                .map_err(err)?;
        }
        if hull.len() >= 2 {
            let mut outline = hull.clone();
            if let (true, Some(&first)) = (hull.len() >= 3, hull.first()) {
                outline.push(first);
            }
            draw_line(
                &mut chart,
                outline,
                colour.mix(0.6).stroke_width(1),
                Stroke::Solid,
            )?;
        }
        let shortcuts = g.shortcuts();
        keys.push((
            Key::Swatch(colour.mix(0.7)),
            format!(
                "{}: {} agents{}, {}",
                g.name(),
                g.members.len(),
                if shortcuts > 0 {
                    format!(" ({shortcuts} by shortcut)")
                } else {
                    String::new()
                },
                g.c_range()
            ),
        ));
    }

    // Other agents' histories.
    let other = RGBColor(120, 120, 120).to_rgba();
    for h in fig.histories.iter().skip(1) {
        for run in runs(h) {
            draw_line(&mut chart, run, other.stroke_width(1), Stroke::Solid)?;
        }
    }
    for p in fig.current.iter().skip(1).flatten() {
        chart
            .draw_series(std::iter::once(Circle::new(
                (p[0], p[1]),
                3,
                other.filled(),
            )))
            .map_err(err)?;
    }
    if fig.histories.len() > 1 {
        keys.push((
            Key::Line(other, 1, Stroke::Solid),
            format!("other agents' histories ({})", fig.histories.len() - 1),
        ));
    }

    // Rings around the hyperedges' members.
    for (gi, g) in fig.groups.iter().enumerate() {
        let colour = GROUP_COLOURS[gi % GROUP_COLOURS.len()];
        let radius = 7 + 3 * i32::try_from(gi).unwrap_or(i32::MAX / 8).min(20);
        for (&a, &shortcut) in g.members.iter().zip(&g.shortcut) {
            let Some(p) = member_pos(a) else { continue };
            if shortcut {
                // A dashed ring: every other arc of 16.
                let arcs = (0..16).step_by(2).map(|s| {
                    let pts: Vec<(i32, i32)> = (0..=4)
                        .map(|t| {
                            let ang =
                                (f64::from(s) + f64::from(t) / 4.0) / 16.0 * std::f64::consts::TAU;
                            (
                                (f64::from(radius) * ang.cos()).round() as i32,
                                (f64::from(radius) * ang.sin()).round() as i32,
                            )
                        })
                        .collect();
                    EmptyElement::at((p[0], p[1])) + PathElement::new(pts, colour.stroke_width(2))
                });
                chart.draw_series(arcs).map_err(err)?;
            } else {
                chart
                    .draw_series(std::iter::once(Circle::new(
                        (p[0], p[1]),
                        radius,
                        colour.stroke_width(2),
                    )))
                    .map_err(err)?;
            }
        }
    }

    // Ground truth.
    for run in runs(&fig.gt) {
        draw_line(&mut chart, run, GT_COLOUR.stroke_width(3), Stroke::Dashed)?;
    }
    keys.push((
        Key::Line(GT_COLOUR.to_rgba(), 3, Stroke::Dashed),
        "ground-truth future".into(),
    ));

    // Predicted modes, least probable first so that the likely ones lie on top; the regular
    // modes ranked among themselves for their colours.
    let probs: Vec<f64> = fig.modes.iter().map(|m| m.prob).collect();
    let order = rank_modes(&probs);
    let regular: Vec<usize> = order
        .iter()
        .copied()
        .filter(|&m| fig.modes.get(m).is_some_and(SceneMode::is_regular))
        .collect();
    let p_max = probs.iter().copied().fold(0.0f64, f64::max).max(1e-12);
    let start = fig.current.first().copied().flatten();
    for &m in order.iter().rev() {
        let Some(mode) = fig.modes.get(m) else {
            continue;
        };
        let rel = (mode.prob / p_max).clamp(0.0, 1.0);
        let (colour, width, stroke) = if mode.is_regular() {
            let rank = regular.iter().position(|&r| r == m).unwrap_or(usize::MAX);
            let base = MODE_COLOURS.get(rank).copied().unwrap_or(OTHER_MODES);
            // The unlabelled (improbable) modes stay faint so that they do not hide the scene.
            let alpha = if rank < LABELLED_MODES {
                0.25 + 0.75 * rel
            } else {
                0.12 + 0.5 * rel
            };
            (
                base.mix(alpha),
                1 + (4.0 * rel).round() as u32,
                Stroke::Solid,
            )
        } else if mode.implausible {
            let stroke = if mode.dead {
                Stroke::Dotted
            } else {
                Stroke::Dashed
            };
            // Faint when improbable (as the unlabelled regular modes), so that a bundle of
            // broken modes does not hide the scene.
            let width = 1 + (2.0 * rel).round() as u32;
            (IMPLAUSIBLE_COLOUR.mix(0.2 + 0.7 * rel), width, stroke)
        } else {
            (DEAD_COLOUR.mix(0.3 + 0.5 * rel), 1, Stroke::Dotted)
        };
        // The target's current position joins the mode to the history.
        let line: Vec<(f64, f64)> = start
            .into_iter()
            .chain(mode.points.iter().copied())
            .map(|q| (q[0], q[1]))
            .collect();
        draw_line(&mut chart, line, colour.stroke_width(width), stroke)?;
        if let Some(end) = mode.points.last() {
            chart
                .draw_series(std::iter::once(Circle::new(
                    (end[0], end[1]),
                    2 + width as i32 / 2,
                    colour.filled(),
                )))
                .map_err(err)?;
        }
    }
    for (rank, &m) in regular.iter().enumerate().take(LABELLED_MODES) {
        let p = probs.get(m).copied().unwrap_or(0.0);
        let rel = (p / p_max).clamp(0.0, 1.0);
        let best = if fig.best_mode == Some(m) {
            "  (lowest ADE)"
        } else {
            ""
        };
        keys.push((
            Key::Line(
                MODE_COLOURS[rank].mix(0.25 + 0.75 * rel),
                1 + (4.0 * rel).round() as u32,
                Stroke::Solid,
            ),
            format!("mode {m}: p = {p:.3}{best}"),
        ));
    }
    let best_among = |modes: &[usize]| match fig.best_mode {
        Some(b) if modes.contains(&b) => format!(", lowest ADE: mode {b}"),
        _ => String::new(),
    };
    let mass = |modes: &[usize]| -> f64 { modes.iter().filter_map(|&m| probs.get(m)).sum() };
    if let Some(rest) = regular.get(LABELLED_MODES..).filter(|r| !r.is_empty()) {
        keys.push((
            Key::Line(OTHER_MODES.mix(0.5), 1, Stroke::Solid),
            format!(
                "{} other modes: Σp = {:.3}{}",
                rest.len(),
                mass(rest),
                best_among(rest)
            ),
        ));
    }
    let dead = fig.dead_modes();
    if !dead.is_empty() {
        let both = fig.modes.iter().filter(|m| m.dead && m.implausible).count();
        keys.push((
            Key::Line(DEAD_COLOUR.mix(0.7), 1, Stroke::Dotted),
            format!(
                "{} mode{} never selected (dead generators)\nΣp = {:.3}{}{}",
                dead.len(),
                if dead.len() == 1 { "" } else { "s" },
                mass(&dead),
                best_among(&dead),
                if both > 0 {
                    format!(", {both} also implausible (red dotted)")
                } else {
                    String::new()
                }
            ),
        ));
    }
    let implausible = fig.implausible_modes();
    if !implausible.is_empty() {
        keys.push((
            Key::Line(IMPLAUSIBLE_COLOUR.mix(0.7), 2, Stroke::Dashed),
            format!(
                "{} implausible mode{} (speed/accel limits)\nΣp = {:.3}{}",
                implausible.len(),
                if implausible.len() == 1 { "" } else { "s" },
                mass(&implausible),
                best_among(&implausible)
            ),
        ));
    }

    // The target on top.
    let target = BLACK.to_rgba();
    if let Some(h) = fig.histories.first() {
        for run in runs(h) {
            draw_line(&mut chart, run, target.stroke_width(3), Stroke::Solid)?;
        }
    }
    if let Some(p) = start {
        chart
            .draw_series(std::iter::once(Circle::new(
                (p[0], p[1]),
                5,
                target.filled(),
            )))
            .map_err(err)?;
    }
    keys.insert(
        0,
        (Key::Line(target, 3, Stroke::Solid), "target history".into()),
    );

    draw_legend(&legend, &keys)?;
    root.present().map_err(err)?;
    Ok(())
}

/// Characters of a legend line that fit beside its key (DejaVu Sans at 14 px).
const LEGEND_CHARS: usize = 46;

/// `line` broken after a `", "` so that each piece has at most [`LEGEND_CHARS`] characters
/// where it can be.
fn wrap(line: &str) -> Vec<&str> {
    let mut out = Vec::new();
    let mut rest = line;
    while rest.chars().count() > LEGEND_CHARS {
        let limit = rest
            .char_indices()
            .nth(LEGEND_CHARS)
            .map_or(rest.len(), |(i, _)| i);
        let Some(cut) = rest.get(..limit).and_then(|head| head.rfind(", ")) else {
            break;
        };
        let (head, tail) = rest.split_at(cut + 1);
        out.push(head);
        rest = tail.trim_start();
    }
    out.push(rest);
    out
}

fn draw_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    keys: &[(Key, String)],
) -> Result<()> {
    let font = ("sans-serif", 14).into_font().color(&BLACK);
    let (x, mut y) = (8i32, 40i32);
    for (key, label) in keys {
        match key {
            Key::Line(colour, width, stroke) => {
                let (dash, gap) = match stroke {
                    Stroke::Solid => (30, 0),
                    Stroke::Dashed => (7, 4),
                    Stroke::Dotted => (2, 4),
                };
                let mut s = 0;
                while s < 30 {
                    area.draw(&PathElement::new(
                        vec![(x + s, y), (x + (s + dash).min(30), y)],
                        colour.stroke_width(*width),
                    ))
                    .map_err(err)?;
                    s += dash + gap;
                }
            }
            Key::Swatch(colour) => {
                area.draw(&Rectangle::new(
                    [(x + 4, y - 7), (x + 26, y + 7)],
                    colour.mix(0.35).filled(),
                ))
                .map_err(err)?;
                area.draw(&Circle::new((x + 15, y), 6, colour.stroke_width(2)))
                    .map_err(err)?;
            }
        }
        // A label of several lines (split at '\n', and wrapped) takes 17 more pixels per
        // extra line.
        for (i, line) in label.split('\n').flat_map(wrap).enumerate() {
            if i > 0 {
                y += 17;
            }
            area.draw(&Text::new(line, (x + 38, y - 8), font.clone()))
                .map_err(err)?;
        }
        y += 24;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn group(edge: usize, members: &[usize], shortcut: &[bool], c: f64) -> Group {
        Group {
            edge,
            members: members.to_vec(),
            shortcut: shortcut.to_vec(),
            c_target: c,
        }
    }

    #[test]
    fn identical_hyperedges_merge_and_name_their_runs() {
        let groups = [
            group(0, &[0, 2], &[false, false], 0.9),
            group(1, &[0, 2], &[false, false], 0.7),
            group(2, &[0, 2], &[false, true], 0.8),
            group(3, &[0, 1, 2], &[false, false, false], 0.6),
            group(5, &[0, 2], &[false, false], 0.95),
            group(6, &[0, 2], &[false, false], 0.95),
            group(7, &[0, 2], &[false, false], 0.95),
        ];
        let merged = merge_groups(&groups);
        assert_eq!(merged.len(), 3);
        assert_eq!(merged[0].edges, [0, 1, 5, 6, 7]);
        assert_eq!(merged[0].name(), "hyperedges 0-1, 5-7");
        assert_eq!(merged[0].c_range(), "C = 0.70..0.95");
        assert_eq!(merged[1].name(), "hyperedge 2");
        assert_eq!(merged[1].c_range(), "C = 0.80");
        assert_eq!(merged[1].shortcuts(), 1);
        assert_eq!(merged[2].members, [0, 1, 2]);
    }

    #[test]
    fn long_legend_lines_wrap_after_a_comma() {
        let line = "hyperedge 1: 10 agents (4 by shortcut), C = 0.97";
        assert_eq!(
            wrap(line),
            ["hyperedge 1: 10 agents (4 by shortcut),", "C = 0.97"]
        );
        assert_eq!(wrap("mode 2: p = 0.416"), ["mode 2: p = 0.416"]);
        let unbreakable = "x".repeat(60);
        assert_eq!(wrap(&unbreakable), [unbreakable.as_str()]);
    }

    #[test]
    fn frames_parse() {
        assert_eq!("world".parse::<SceneFrame>().ok(), Some(SceneFrame::World));
        assert_eq!(
            "target".parse::<SceneFrame>().ok(),
            Some(SceneFrame::Target)
        );
        assert!("map".parse::<SceneFrame>().is_err());
    }
}
