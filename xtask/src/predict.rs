//! `cargo xtask predict`: one sample of a dataset split through a checkpoint, drawn like the
//! paper's qualitative figure (PNG or SVG, chosen by the extension of `--out`).
//!
//! ```text
//! cargo xtask predict --checkpoint runs/eth_ucy-zara1/best.safetensors --dataset eth_ucy \
//!     --fold zara1 --split test --sample crowds_zara01.txt/2230/148 --out zara1.png
//! cargo xtask predict --checkpoint best.safetensors --dataset eth_ucy --fold zara1 --sample 17 --out s17.svg
//! ```
//!
//! The checkpoint's configuration decides the sample spec (`NestConfig::sample_spec` of the
//! dataset's protocol spec, as `cargo xtask train` builds it), `--sample` is a sample id
//! (`<scene id>/<current frame>/<target id>`) or an index into the split, and the model runs
//! once with `Sampling::Eval { seed: model.eval_seed() }`. The figure shows, in world
//! coordinates (or the target frame with `--frame target`), metres, equal axis scale:
//!
//! - lanes (grey polylines) when the sample has any;
//! - every agent's observed history (thin grey; the target thick black, its current position a
//!   filled dot), masked steps left out (no interpolation across a gap);
//! - the target's ground-truth future (green, dashed);
//! - the `K` predicted modes (opacity and line width grow with the mode's probability; the five
//!   most probable in their own colours, with their probabilities in the legend; the mode of
//!   lowest ADE is marked in the legend);
//! - every hyperedge that contains the target (from `ModelOutput.hypergraph`, sample 0): a
//!   translucent convex hull over its members' current positions and a coloured ring around
//!   each member (one ring radius per hyperedge, so overlapping groups stay visible); members
//!   that joined through a small-world shortcut get a dashed ring. Under ablation C (no
//!   hypergraph) there are no groups.
//!
//! The title names the dataset, the split, the sample and its minADE_K / minFDE_K over all `K`
//! modes (nest-eval's [`SampleMetrics`], nuscenes-devkit semantics).
//!
//! # Shapes
//! The batch holds one sample: `agents [1, N, t_h, 8]`; the prediction `loc [1, K, t_f, 2]`
//! (target frame), `probs [1, K]`; the hypergraph's incidence `[N, s]` for sample 0.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use anyhow::{Context, bail};
use candle_core::{DType, IndexOp};
use candle_nn::{VarBuilder, VarMap};
use nest_data::sample::{FEAT_X, FEAT_Y};
use nest_data::{Batch, Frame2, Sample, Split};
use nest_eval::metrics::SampleMetrics;
use nest_eval::{Mode, rank_modes};
use nest_model::{Checkpoint, Hypergraph, ModelOutput, NestModel, Sampling};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::{FontStyle, register_font};

use crate::train::{DatasetArgs, device};

/// Arguments of `cargo xtask predict`.
#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    data: DatasetArgs,
    /// The checkpoint (safetensors, nest-model format "1").
    #[arg(long)]
    checkpoint: PathBuf,
    /// train, val or test.
    #[arg(long, default_value = "test")]
    split: String,
    /// A sample id (`<scene id>/<current frame>/<target id>`) or an index into the split.
    #[arg(long)]
    sample: String,
    /// The figure: `.png` or `.svg`.
    #[arg(long)]
    out: PathBuf,
    /// Coordinates of the figure: world or target (the target-centric frame).
    #[arg(long, default_value = "world")]
    frame: String,
    /// Evaluation seed of the hypergraph's draws (default: the model's, 0).
    #[arg(long)]
    eval_seed: Option<u64>,
    /// cpu or cuda.
    #[arg(long, default_value = "cpu")]
    device: String,
}

/// Figure size in pixels.
pub const FIGURE_SIZE: (u32, u32) = (1200, 900);
/// Width of the legend column in pixels.
const LEGEND_WIDTH: u32 = 340;
/// Modes drawn in their own colour and listed one by one in the legend.
const LABELLED_MODES: usize = 5;

/// The bundled DejaVu Sans of nest-eval (the same font its plots use; no system fonts).
static FONT: &[u8] = include_bytes!("../../crates/nest-eval/assets/DejaVuSans.ttf");

fn ensure_font() -> anyhow::Result<()> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    if *REGISTERED.get_or_init(|| register_font("sans-serif", FontStyle::Normal, FONT).is_ok()) {
        Ok(())
    } else {
        bail!("the bundled DejaVuSans.ttf could not be loaded")
    }
}

/// One hyperedge that contains the target.
#[derive(Debug, Clone, PartialEq)]
pub struct Group {
    /// The hyperedge's index `j < s` within the sample.
    pub edge: usize,
    /// Member agents (sample-local indices, 0 = the target), increasing.
    pub members: Vec<usize>,
    /// Whether each member joined through a small-world shortcut (same order as `members`).
    pub shortcut: Vec<bool>,
    /// The target's clustering coefficient `C_0j` for this hyperedge.
    pub c_target: f64,
}

/// The hyperedges of sample `b` that contain its target (vertex 0), by hyperedge index.
///
/// # Errors
/// A candle error when `C` cannot be read back.
pub fn target_groups(h: &Hypergraph, b: usize) -> anyhow::Result<Vec<Group>> {
    if b >= h.batch {
        bail!("sample {b} of a hypergraph of {} samples", h.batch);
    }
    let (v0, e0) = (b * h.agents, b * h.hyperedges);
    let local: Vec<(usize, usize, bool)> = h
        .incidence
        .incidence
        .entries()
        .enumerate()
        .filter(|(_, (v, _, _))| (v0..v0 + h.agents).contains(v))
        .map(|(i, (v, e, _))| {
            (
                v - v0,
                e - e0,
                h.is_shortcut.get(i).copied().unwrap_or(false),
            )
        })
        .collect();
    let c_target: Vec<f32> = h
        .clustering
        .i((b, 0))?
        .to_dtype(DType::F32)?
        .to_vec1::<f32>()?;
    let mut edges: Vec<usize> = local
        .iter()
        .filter(|&&(v, _, _)| v == 0)
        .map(|&(_, e, _)| e)
        .collect();
    edges.sort_unstable();
    edges.dedup();
    Ok(edges
        .into_iter()
        .map(|edge| {
            let mut members: Vec<(usize, bool)> = local
                .iter()
                .filter(|&&(_, e, _)| e == edge)
                .map(|&(v, _, s)| (v, s))
                .collect();
            members.sort_unstable();
            Group {
                edge,
                members: members.iter().map(|m| m.0).collect(),
                shortcut: members.iter().map(|m| m.1).collect(),
                c_target: c_target.get(edge).copied().map_or(f64::NAN, f64::from),
            }
        })
        .collect())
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
        let mut parts: Vec<String> = Vec::new();
        let mut i = 0;
        while let Some(&first) = self.edges.get(i) {
            let mut j = i;
            while self.edges.get(j + 1) == Some(&(self.edges[j] + 1)) {
                j += 1;
            }
            let last = self.edges[j];
            parts.push(if last == first {
                first.to_string()
            } else {
                format!("{first}-{last}")
            });
            i = j + 1;
        }
        let plural = if self.edges.len() == 1 { "" } else { "s" };
        format!("hyperedge{plural} {}", parts.join(", "))
    }

    /// `"C = 0.71"` or `"C = 0.62..0.98"`.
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

/// The convex hull of `points` (Andrew's monotone chain), counter-clockwise, without
/// collinear points; fewer than three distinct points come back as they are (deduplicated).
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
            while hull.len() >= start + 2
                && cross(hull[hull.len() - 2], hull[hull.len() - 1], q) <= 0.0
            {
                hull.pop();
            }
            hull.push(q);
        }
        hull.pop();
    }
    hull
}

/// Everything the figure shows, in the figure's coordinates (metres).
#[derive(Debug, Clone)]
pub struct SceneFigure {
    /// The title line.
    pub title: String,
    /// Axis labels (x, y).
    pub axes: (String, String),
    /// Lane polylines.
    pub lanes: Vec<Vec<[f64; 2]>>,
    /// Per agent (0 = target): the observed steps, `None` where masked.
    pub histories: Vec<Vec<Option<[f64; 2]>>>,
    /// Each agent's last observed position.
    pub current: Vec<Option<[f64; 2]>>,
    /// The target's ground-truth future, `None` where masked.
    pub gt: Vec<Option<[f64; 2]>>,
    /// The predicted modes (probability, points).
    pub modes: Vec<(f64, Vec<[f64; 2]>)>,
    /// Index of the mode of lowest ADE, when the sample has ground truth.
    pub best_mode: Option<usize>,
    /// The hyperedges containing the target, identical ones merged.
    pub groups: Vec<MergedGroup>,
}

/// A prediction's figure data for sample 0 of `batch`: `sample` is that sample, `output` the
/// model's output for the batch, `world` picks world (true) or target-frame coordinates.
///
/// # Errors
/// Tensor read-back failures; a sample whose metrics nest-eval rejects (non-finite output).
pub fn scene_figure(
    sample: &Sample,
    output: &ModelOutput,
    world: bool,
    label: &str,
) -> anyhow::Result<SceneFigure> {
    let frame: Frame2 = sample.transform;
    let map = |p: [f64; 2]| if world { frame.to_world(p) } else { p };
    let loc = output
        .prediction
        .loc
        .i(0)?
        .to_dtype(DType::F64)?
        .to_vec3::<f64>()?;
    let probs = output
        .prediction
        .probs
        .i(0)?
        .to_dtype(DType::F64)?
        .to_vec1::<f64>()?;
    let modes: Vec<(f64, Vec<[f64; 2]>)> = loc
        .iter()
        .zip(&probs)
        .map(|(pts, &p)| (p, pts.iter().map(|q| map([q[0], q[1]])).collect()))
        .collect();
    let gt: Vec<Option<[f64; 2]>> = sample
        .future
        .iter()
        .zip(&sample.future_mask)
        .map(|(p, &m)| m.then(|| map([f64::from(p[0]), f64::from(p[1])])))
        .collect();
    // Metrics in world coordinates (the same distances in any rigid frame).
    let world_modes: Vec<Mode> = loc
        .iter()
        .zip(&probs)
        .map(|(pts, &p)| {
            Mode::new(
                p,
                pts.iter().map(|q| frame.to_world([q[0], q[1]])).collect(),
            )
        })
        .collect();
    let metrics = SampleMetrics::compute(&sample.future_world(), &world_modes)?;
    let k = modes.len();
    let best_mode = metrics.as_ref().and_then(|m| {
        m.errors
            .iter()
            .enumerate()
            .min_by(|a, b| a.1.ade.total_cmp(&b.1.ade))
            .map(|(r, _)| m.order[r])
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
                .map(|(f, &m)| m.then(|| map([f64::from(f[FEAT_X]), f64::from(f[FEAT_Y])])))
                .collect()
        })
        .collect();
    let current = histories
        .iter()
        .map(|h| h.iter().rev().find_map(|p| *p))
        .collect();
    let groups = match &output.hypergraph {
        Some(h) => merge_groups(&target_groups(h, 0)?),
        None => Vec::new(),
    };
    let axes = if world {
        ("x (m, world)".to_string(), "y (m, world)".to_string())
    } else {
        (
            "x along the target's heading (m)".to_string(),
            "y (m, target frame)".to_string(),
        )
    };
    Ok(SceneFigure {
        title: format!("{label} · {} · {score}", sample.id),
        axes,
        lanes: sample
            .lanes
            .iter()
            .map(|l| {
                l.points
                    .iter()
                    .map(|p| map([f64::from(p[0]), f64::from(p[1])]))
                    .collect()
            })
            .collect(),
        histories,
        current,
        gt,
        modes,
        best_mode,
        groups,
    })
}

fn plot_err<E: std::fmt::Debug>(e: E) -> anyhow::Error {
    anyhow::anyhow!("plot: {e:?}")
}

/// Colours of the labelled modes (most probable first).
const MODE_COLOURS: [RGBColor; LABELLED_MODES] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
];
/// Colour of the other modes.
const OTHER_MODES: RGBColor = RGBColor(90, 140, 210);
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
    pts.extend(fig.modes.iter().flat_map(|m| m.1.iter()));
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

/// A legend entry: a line sample (solid or dashed), or a filled swatch.
enum Key {
    Line(RGBAColor, u32, bool),
    Swatch(RGBAColor),
}

fn draw_figure<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    fig: &SceneFigure,
) -> anyhow::Result<()> {
    root.fill(&WHITE).map_err(plot_err)?;
    let body = root
        .titled(&fig.title, ("sans-serif", 20))
        .map_err(plot_err)?;
    let (w, _) = body.dim_in_pixel();
    let (plot, legend) = body.split_horizontally(w.saturating_sub(LEGEND_WIDTH));
    let build = |x: (f64, f64), y: (f64, f64)| {
        ChartBuilder::on(&plot)
            .margin(14)
            .x_label_area_size(44)
            .y_label_area_size(58)
            .build_cartesian_2d(x.0..x.1, y.0..y.1)
            .map_err(plot_err)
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
        .map_err(plot_err)?;
    let mut keys: Vec<(Key, String)> = Vec::new();

    // Lanes.
    let lane = RGBColor(185, 185, 185).to_rgba();
    for l in &fig.lanes {
        chart
            .draw_series(LineSeries::new(
                l.iter().map(|p| (p[0], p[1])),
                lane.stroke_width(2),
            ))
            .map_err(plot_err)?;
    }
    if !fig.lanes.is_empty() {
        keys.push((
            Key::Line(lane, 2, false),
            format!("lanes ({})", fig.lanes.len()),
        ));
    }

    // Hyperedges: hulls first (under everything else).
    let member_pos = |a: usize| fig.current.get(a).copied().flatten();
    for (gi, g) in fig.groups.iter().enumerate() {
        let colour = GROUP_COLOURS[gi % GROUP_COLOURS.len()];
        let pts: Vec<[f64; 2]> = g.members.iter().filter_map(|&a| member_pos(a)).collect();
        let hull = convex_hull(&pts);
        if hull.len() >= 3 {
            chart
                .draw_series(std::iter::once(Polygon::new(
                    hull.iter().map(|p| (p[0], p[1])).collect::<Vec<_>>(),
                    colour.mix(0.14).filled(),
                )))
                .map_err(plot_err)?;
        }
        if hull.len() >= 2 {
            let mut outline: Vec<(f64, f64)> = hull.iter().map(|p| (p[0], p[1])).collect();
            if hull.len() >= 3 {
                outline.push((hull[0][0], hull[0][1]));
            }
            chart
                .draw_series(LineSeries::new(outline, colour.mix(0.6).stroke_width(1)))
                .map_err(plot_err)?;
        }
        let shortcuts = g.shortcut.iter().filter(|&&s| s).count();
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

    // Other agents' histories, then the target's.
    let other = RGBColor(120, 120, 120).to_rgba();
    for h in fig.histories.iter().skip(1) {
        for run in runs(h) {
            chart
                .draw_series(LineSeries::new(run, other.stroke_width(1)))
                .map_err(plot_err)?;
        }
    }
    for p in fig.current.iter().skip(1).flatten() {
        chart
            .draw_series(std::iter::once(Circle::new(
                (p[0], p[1]),
                3,
                other.filled(),
            )))
            .map_err(plot_err)?;
    }
    if fig.histories.len() > 1 {
        keys.push((
            Key::Line(other, 1, false),
            format!("other agents' histories ({})", fig.histories.len() - 1),
        ));
    }

    // Rings around the hyperedges' members.
    for (gi, g) in fig.groups.iter().enumerate() {
        let colour = GROUP_COLOURS[gi % GROUP_COLOURS.len()];
        let radius = 7 + 3 * gi as i32;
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
                chart.draw_series(arcs).map_err(plot_err)?;
            } else {
                chart
                    .draw_series(std::iter::once(Circle::new(
                        (p[0], p[1]),
                        radius,
                        colour.stroke_width(2),
                    )))
                    .map_err(plot_err)?;
            }
        }
    }

    // Ground truth.
    for run in runs(&fig.gt) {
        chart
            .draw_series(DashedLineSeries::new(run, 8, 5, GT_COLOUR.stroke_width(3)))
            .map_err(plot_err)?;
    }
    keys.push((
        Key::Line(GT_COLOUR.to_rgba(), 3, true),
        "ground-truth future".into(),
    ));

    // Predicted modes, least probable first so that the likely ones lie on top.
    let probs: Vec<f64> = fig.modes.iter().map(|m| m.0).collect();
    let order = rank_modes(&probs);
    let p_max = probs.iter().copied().fold(0.0f64, f64::max).max(1e-12);
    let mut other_mass = 0.0;
    for (rank, &m) in order.iter().enumerate().rev() {
        let Some((p, pts)) = fig.modes.get(m) else {
            continue;
        };
        let rel = (p / p_max).clamp(0.0, 1.0);
        let width = 1 + (4.0 * rel).round() as u32;
        let base = MODE_COLOURS.get(rank).copied().unwrap_or(OTHER_MODES);
        // The unlabelled (improbable) modes stay faint so that they do not hide the scene.
        let alpha = if rank < LABELLED_MODES {
            0.25 + 0.75 * rel
        } else {
            0.12 + 0.5 * rel
        };
        let colour = base.mix(alpha);
        // The target's current position joins the mode to the history.
        let start = fig.current.first().copied().flatten();
        let line: Vec<(f64, f64)> = start
            .into_iter()
            .chain(pts.iter().copied())
            .map(|q| (q[0], q[1]))
            .collect();
        chart
            .draw_series(LineSeries::new(line, colour.stroke_width(width)))
            .map_err(plot_err)?;
        if let Some(end) = pts.last() {
            chart
                .draw_series(std::iter::once(Circle::new(
                    (end[0], end[1]),
                    2 + width as i32 / 2,
                    colour.filled(),
                )))
                .map_err(plot_err)?;
        }
        if rank >= LABELLED_MODES {
            other_mass += p;
        }
    }
    for (rank, &m) in order.iter().enumerate().take(LABELLED_MODES) {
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
                false,
            ),
            format!("mode {m}: p = {p:.3}{best}"),
        ));
    }
    if order.len() > LABELLED_MODES {
        let best = match fig.best_mode {
            Some(b)
                if order
                    .iter()
                    .position(|&m| m == b)
                    .is_some_and(|r| r >= LABELLED_MODES) =>
            {
                format!(", lowest ADE: mode {b}")
            }
            _ => String::new(),
        };
        keys.push((
            Key::Line(OTHER_MODES.mix(0.5), 1, false),
            format!(
                "{} other modes: Σp = {other_mass:.3}{best}",
                order.len() - LABELLED_MODES
            ),
        ));
    }

    // The target on top.
    let target = BLACK.to_rgba();
    if let Some(h) = fig.histories.first() {
        for run in runs(h) {
            chart
                .draw_series(LineSeries::new(run, target.stroke_width(3)))
                .map_err(plot_err)?;
        }
    }
    if let Some(p) = fig.current.first().copied().flatten() {
        chart
            .draw_series(std::iter::once(Circle::new(
                (p[0], p[1]),
                5,
                target.filled(),
            )))
            .map_err(plot_err)?;
    }
    keys.insert(0, (Key::Line(target, 3, false), "target history".into()));

    draw_legend(&legend, &keys)?;
    root.present().map_err(plot_err)?;
    Ok(())
}

fn draw_legend<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    keys: &[(Key, String)],
) -> anyhow::Result<()> {
    let font = ("sans-serif", 14).into_font().color(&BLACK);
    let (x, mut y) = (8i32, 40i32);
    for (key, label) in keys {
        match key {
            Key::Line(colour, width, dashed) => {
                if *dashed {
                    for s in 0..3 {
                        area.draw(&PathElement::new(
                            vec![(x + s * 11, y), (x + s * 11 + 7, y)],
                            colour.stroke_width(*width),
                        ))
                        .map_err(plot_err)?;
                    }
                } else {
                    area.draw(&PathElement::new(
                        vec![(x, y), (x + 30, y)],
                        colour.stroke_width(*width),
                    ))
                    .map_err(plot_err)?;
                }
            }
            Key::Swatch(colour) => {
                area.draw(&Rectangle::new(
                    [(x + 4, y - 7), (x + 26, y + 7)],
                    colour.mix(0.35).filled(),
                ))
                .map_err(plot_err)?;
                area.draw(&Circle::new((x + 15, y), 6, colour.stroke_width(2)))
                    .map_err(plot_err)?;
            }
        }
        area.draw(&Text::new(label.as_str(), (x + 38, y - 8), font.clone()))
            .map_err(plot_err)?;
        y += 24;
    }
    Ok(())
}

/// Draws `fig` into `out`: PNG or SVG by the extension.
///
/// # Errors
/// Another extension; plotting or file errors.
pub fn write_figure(fig: &SceneFigure, out: &Path) -> anyhow::Result<()> {
    ensure_font()?;
    let ext = out
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    match ext.as_deref() {
        Some("png") => {
            let root = BitMapBackend::new(out, FIGURE_SIZE).into_drawing_area();
            draw_figure(&root, fig)
        }
        Some("svg") => {
            let root = SVGBackend::new(out, FIGURE_SIZE).into_drawing_area();
            draw_figure(&root, fig)
        }
        _ => bail!(
            "--out {}: the figure must end in .png or .svg",
            out.display()
        ),
    }
    .with_context(|| format!("drawing {}", out.display()))
}

/// The sample named by `key`: an exact id, else an index into `samples`.
///
/// # Errors
/// Neither an id nor an index in range: the message names `key` and lists a few valid ids.
pub fn find_sample<'a>(samples: &'a [Sample], key: &str, what: &str) -> anyhow::Result<&'a Sample> {
    if let Some(s) = samples.iter().find(|s| s.id == key) {
        return Ok(s);
    }
    if let Ok(i) = key.parse::<usize>() {
        if let Some(s) = samples.get(i) {
            return Ok(s);
        }
        bail!(
            "sample index {i} is out of range: {what} has {} samples (0..{})",
            samples.len(),
            samples.len().saturating_sub(1)
        );
    }
    let n = samples.len();
    let examples: Vec<&str> = (0..5)
        .filter_map(|j| samples.get(j * n / 5).map(|s| s.id.as_str()))
        .collect();
    bail!(
        "no sample {key:?} in {what} ({n} samples); ids look like {}, or pass an index 0..{}",
        examples.join(", "),
        n.saturating_sub(1)
    )
}

/// Runs the task.
pub fn run(args: &Args) -> anyhow::Result<()> {
    let world = match args.frame.as_str() {
        "world" => true,
        "target" => false,
        other => bail!("--frame {other:?}: expected world or target"),
    };
    let ext_ok = args
        .out
        .extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("png") || e.eq_ignore_ascii_case("svg"));
    if !ext_ok {
        bail!(
            "--out {}: the figure must end in .png or .svg",
            args.out.display()
        );
    }
    let device = device(&args.device)?;
    let ckpt = Checkpoint::read(&args.checkpoint, &device)
        .with_context(|| format!("reading {}", args.checkpoint.display()))?;
    let config = ckpt.config.clone();
    let varmap = VarMap::new();
    let mut model = NestModel::new(
        &config,
        VarBuilder::from_varmap(&varmap, DType::F32, &device),
    )?;
    ckpt.load_into(&varmap)
        .with_context(|| format!("loading {}", args.checkpoint.display()))?;
    if let Some(seed) = args.eval_seed {
        model = model.with_eval_seed(seed);
    }
    let split: Split = args.split.parse()?;
    let samples = args.data.samples(split, &config)?;
    let what = format!("the {split} split of {}", args.data.run_name());
    let sample = find_sample(&samples, &args.sample, &what)?;
    let batch = Batch::collate(std::slice::from_ref(sample), &device)?;
    let output = model.forward(
        &batch,
        Sampling::Eval {
            seed: model.eval_seed(),
        },
    )?;
    let label = format!(
        "{} {split}{}",
        args.data.run_name(),
        match config.ablation {
            nest_model::Ablation::Full => String::new(),
            a => format!(" (ablation {})", a.letter()),
        }
    );
    let fig = scene_figure(sample, &output, world, &label)?;
    write_figure(&fig, &args.out)?;
    println!("{}", fig.title);
    for g in &fig.groups {
        let ids: Vec<String> = g
            .members
            .iter()
            .zip(&g.shortcut)
            .map(|(&a, &s)| {
                let id = sample.agents.get(a).map_or("?", |h| h.id.as_str());
                if s { format!("{id}*") } else { id.to_string() }
            })
            .collect();
        println!("{} ({}): {}", g.name(), g.c_range(), ids.join(" "));
    }
    if output.hypergraph.is_none() {
        println!("ablation C: no hypergraph, no groups drawn");
    }
    println!("wrote {}", args.out.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use nest_model::{Ablation, NestConfig, checkpoint, seeded_var_builder};

    fn small(ablation: Ablation) -> NestConfig {
        NestConfig {
            hidden: 16,
            heads: 2,
            encoder_layers: 1,
            ffn_hidden: 32,
            hyperedges: 4,
            modes: 6,
            ablation,
            ..NestConfig::eth_ucy()
        }
    }

    fn save_seeded(config: &NestConfig, path: &Path) {
        let varmap = VarMap::new();
        let vb = seeded_var_builder(&varmap, 7, DType::F32, &candle_core::Device::Cpu);
        NestModel::new(config, vb).unwrap();
        checkpoint::save(&varmap, config, path).unwrap();
    }

    fn args(ckpt: &Path, sample: &str, out: PathBuf) -> Args {
        Args {
            data: DatasetArgs {
                dataset: "eth_ucy".into(),
                path: None,
                fold: Some("zara1".into()),
                stride: 1,
            },
            checkpoint: ckpt.to_path_buf(),
            split: "test".into(),
            sample: sample.into(),
            out,
            frame: "world".into(),
            eval_seed: None,
            device: "cpu".into(),
        }
    }

    /// A seeded random checkpoint draws a PNG and an SVG of a real zara1 test sample (by index
    /// and by id); an unknown id is an error naming it, with example ids.
    #[test]
    fn draws_png_and_svg_and_names_unknown_ids() {
        let dir = std::env::temp_dir().join(format!("nest-xtask-predict-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let ckpt = dir.join("full.safetensors");
        save_seeded(&small(Ablation::Full), &ckpt);

        let png = dir.join("scene.png");
        run(&args(&ckpt, "40", png.clone())).unwrap();
        let bytes = std::fs::read(&png).unwrap();
        assert_eq!(&bytes[1..4], b"PNG");
        assert!(bytes.len() > 20_000, "PNG of {} bytes", bytes.len());

        // The same sample by id, as SVG, in the target frame.
        let config = small(Ablation::Full);
        let samples = args(&ckpt, "0", png.clone())
            .data
            .samples(Split::Test, &config)
            .unwrap();
        let id = samples[40].id.clone();
        let svg = dir.join("scene.svg");
        let mut a = args(&ckpt, &id, svg.clone());
        a.frame = "target".into();
        run(&a).unwrap();
        let text = std::fs::read_to_string(&svg).unwrap();
        assert!(text.starts_with("<svg"), "{}", &text[..40.min(text.len())]);
        assert!(text.contains(&id), "the title names the sample");
        assert!(text.contains("minADE_6"), "the title has the metrics");
        assert!(
            text.contains("hyperedge"),
            "the legend lists the target's hyperedges"
        );
        assert!(text.matches("<polyline").count() >= 10, "lines drawn");
        assert!(text.len() > 10_000);

        let e = run(&args(&ckpt, "no/such/sample", dir.join("x.png")))
            .unwrap_err()
            .to_string();
        assert!(e.contains("\"no/such/sample\""), "{e}");
        assert!(e.contains(&samples[0].id), "{e}");
        let e = run(&args(&ckpt, "999999", dir.join("x.png")))
            .unwrap_err()
            .to_string();
        assert!(e.contains("999999") && e.contains("out of range"), "{e}");
        let e = run(&args(&ckpt, "0", dir.join("x.pdf")))
            .unwrap_err()
            .to_string();
        assert!(e.contains(".png or .svg"), "{e}");
        std::fs::remove_dir_all(&dir).ok();
    }

    /// Ablation C has no hypergraph: the figure is drawn without groups.
    #[test]
    fn ablation_c_draws_without_groups() {
        let dir = std::env::temp_dir().join(format!("nest-xtask-predict-c-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let ckpt = dir.join("c.safetensors");
        save_seeded(&small(Ablation::PairwiseGraph), &ckpt);
        let svg = dir.join("c.svg");
        run(&args(&ckpt, "3", svg.clone())).unwrap();
        let text = std::fs::read_to_string(&svg).unwrap();
        assert!(text.contains("ablation C"));
        assert!(!text.contains("hyperedge"));
        std::fs::remove_dir_all(&dir).ok();
    }

    /// The groups of a formed hypergraph are exactly the hyperedges of sample 0 that hold
    /// vertex 0, each listing every vertex of that hyperedge (checked against the incidence
    /// read independently through `sample_entries`).
    #[test]
    fn target_groups_match_the_incidence() {
        let config = small(Ablation::Full);
        let varmap = VarMap::new();
        let vb = seeded_var_builder(&varmap, 3, DType::F32, &candle_core::Device::Cpu);
        let model = NestModel::new(&config, vb).unwrap();
        let d = DatasetArgs {
            dataset: "eth_ucy".into(),
            path: None,
            fold: Some("zara1".into()),
            stride: 1,
        };
        let samples = d.samples(Split::Test, &config).unwrap();
        let pick: Vec<Sample> = samples.iter().take(3).cloned().collect();
        let batch = Batch::collate(&pick, &candle_core::Device::Cpu).unwrap();
        let out = model.forward(&batch, Sampling::Eval { seed: 0 }).unwrap();
        let h = out.hypergraph.unwrap();
        for (b, sample) in pick.iter().enumerate() {
            let entries = h.sample_entries(b).unwrap();
            let groups = target_groups(&h, b).unwrap();
            let with_target: Vec<usize> = {
                let mut e: Vec<usize> = entries.iter().filter(|p| p.0 == 0).map(|p| p.1).collect();
                e.sort_unstable();
                e
            };
            assert_eq!(
                groups.iter().map(|g| g.edge).collect::<Vec<_>>(),
                with_target
            );
            for g in &groups {
                let mut members: Vec<usize> = entries
                    .iter()
                    .filter(|p| p.1 == g.edge)
                    .map(|p| p.0)
                    .collect();
                members.sort_unstable();
                assert_eq!(g.members, members);
                assert!(g.members.contains(&0));
                assert!(g.members.iter().all(|&a| a < sample.agents.len()));
            }
        }
        assert!(target_groups(&h, 3).is_err());
    }

    #[test]
    fn identical_hyperedges_merge() {
        let g = |edge, members: &[usize], shortcut: &[bool], c| Group {
            edge,
            members: members.to_vec(),
            shortcut: shortcut.to_vec(),
            c_target: c,
        };
        let groups = [
            g(0, &[0, 2], &[false, false], 0.9),
            g(1, &[0, 2], &[false, false], 0.7),
            g(2, &[0, 2], &[false, true], 0.8),
            g(3, &[0, 1, 2], &[false, false, false], 0.6),
            g(5, &[0, 2], &[false, false], 0.95),
        ];
        let merged = merge_groups(&groups);
        assert_eq!(merged.len(), 3);
        assert_eq!(merged[0].edges, [0, 1, 5]);
        assert_eq!(merged[0].name(), "hyperedges 0-1, 5");
        assert_eq!(merged[0].c_range(), "C = 0.70..0.95");
        assert_eq!(merged[1].name(), "hyperedge 2");
        assert_eq!(merged[1].c_range(), "C = 0.80");
        assert_eq!(merged[2].members, [0, 1, 2]);
    }

    #[test]
    fn convex_hull_of_a_square_with_inner_and_edge_points() {
        let pts = [
            [0.0, 0.0],
            [2.0, 0.0],
            [1.0, 0.0], // on an edge: dropped
            [2.0, 2.0],
            [0.0, 2.0],
            [1.0, 1.0], // inside
            [2.0, 2.0], // duplicate
        ];
        assert_eq!(
            convex_hull(&pts),
            vec![[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]]
        );
        assert_eq!(convex_hull(&[[1.0, 1.0], [1.0, 1.0]]), vec![[1.0, 1.0]]);
    }
}
