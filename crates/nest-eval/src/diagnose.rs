//! Diagnostics of a model's predictions: is the interaction hypergraph a set of groups, and is
//! every generator a trained, physically plausible trajectory?
//!
//! Everything is computed from [`PredictionRecord`]s alone (the modes with their `generator`
//! index, the ground truth, the history, and, for the hypergraph part, the `agents` /
//! `hyperedges` / `alpha` / `beta` fields), so the numbers of `cargo xtask diagnose` can be
//! recomputed from a predictions file written with `xtask eval --with-hypergraph`.
//!
//! # Hypergraph ([`HypergraphReport`], per sample of `n` agents and `s` hyperedges)
//! - agents per sample `n`; hyperedge size as a fraction `|E_j| / n` (over all `s` hyperedges
//!   of all samples, empty ones included);
//! - distinct hyperedges: the number of different non-empty member sets among the `s`;
//! - shortcut share: memberships that came from a shortcut (`η ≤ β`, with `C < α`) over all
//!   memberships;
//! - percentiles of `C` (every agent × hyperedge cell), `α` and `β` (every agent), and the
//!   standard deviation of `α` over all agents and of the per-sample mean `α` across samples;
//! - the clique expansion (agents adjacent when they share a hyperedge): density, average
//!   clustering `C̄` and characteristic path length `L` (networkx conventions,
//!   [`nest_hypergraph::stats`]), beside [`DiagnoseOptions::references`] Erdős-Rényi graphs
//!   `G(n, m)` of the same size and edge count (seeded by [`DiagnoseOptions::seed`] and the
//!   sample id), and the small-world coefficient `σ = (C̄ / C̄_r) / (L / L_r)`
//!   ([`nest_hypergraph::stats::small_world_sigma`]), reported per sample (mean, median over
//!   the samples where it is defined) and as `σ̄` of the means over samples.
//!
//! Percentiles interpolate linearly between order statistics (NumPy's default, `linear`).
//! The report is made twice: over all samples and over samples with at least
//! [`DiagnoseOptions::min_agents`] agents (where groups can be smaller than the scene).
//!
//! # Modes ([`ModeReport`])
//! - per generator (the mode's `generator`, else its position): how often it has the lowest
//!   ADE of the sample (its *ADE win rate*; ties go to the lower generator), the lowest FDE, its
//!   mean probability, its share of implausible modes. A generator that never wins on ADE is
//!   *dead*;
//! - implausible modes ([`limits`]): a mode whose path, continued from the observed present
//!   (and the step before it), has a step faster than the class's speed limit or a change of
//!   velocity between consecutive steps above its acceleration limit; their share of all modes
//!   and the probability mass they carry (mean over samples of the summed probabilities).
//!   With [`DiagnoseOptions::limit_interval_s`] the limits are checked on the path sampled
//!   every `m = round(interval / Δt)` steps counting from the present (the point `m` steps
//!   before it, the present, then the future steps `m, 2m, …`), with step `m Δt`: at 10 Hz
//!   the tracking noise of real data (Argoverse 1: a median 20 m/s² between the last two
//!   observed steps) breaks 10 m/s² on every ground truth, so a check at 0.1 s says nothing
//!   about a mode. The ground truth is checked the same way, and the report records the
//!   interval;
//! - smoothness: mean `‖p_{t+1} − 2 p_t + p_{t−1}‖` (metres) over the path from the present on,
//!   for all modes, for the most probable mode and for the ground truth;
//! - the fastest speed and acceleration of the ground truth (the same computation), which the
//!   limits must exceed;
//! - minADE_K / minFDE_K over all modes and over the plausible modes only (samples without a
//!   plausible mode are counted and left out of the latter);
//! - the mean distance (ADE) of the most probable mode from the constant-velocity
//!   extrapolation of the history ([`crate::baselines::constant_velocity`]).

use std::collections::{BTreeMap, BTreeSet};

use nest_hypergraph::stats::small_world_sigma;
use serde::Serialize;

use crate::accumulate::{Accumulator, MetricsConfig};
use crate::baselines::{History, constant_velocity};
use crate::error::{EvalError, Result};
use crate::hypergraph::SampleHypergraph;
use crate::metrics::{Mode, mode_errors, rank_modes};
use crate::predictions::PredictionRecord;
use crate::predictor::sample_seed;

/// Kinematic limits of a plausible path for one agent class.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Limits {
    /// The class name (as in the predictions file).
    pub class: &'static str,
    /// Fastest plausible speed between consecutive steps, m/s.
    pub max_speed: f64,
    /// Largest plausible change of velocity between consecutive steps, m/s².
    pub max_accel: f64,
}

/// The plausibility limits per agent class. Pedestrians: 5 m/s and 8 m/s² (the fastest
/// ground-truth walker of the bundled ETH/UCY test splits reaches 3.9 m/s and 6.9 m/s² at
/// 0.4 s steps); vehicles: 60 m/s and 10 m/s² (about 1 g). Cyclists (15 m/s, 8 m/s²) and other
/// or unknown classes (the vehicle limits, the most permissive) are this project's choice.
pub const LIMITS: [Limits; 4] = [
    Limits {
        class: "pedestrian",
        max_speed: 5.0,
        max_accel: 8.0,
    },
    Limits {
        class: "cyclist",
        max_speed: 15.0,
        max_accel: 8.0,
    },
    Limits {
        class: "vehicle",
        max_speed: 60.0,
        max_accel: 10.0,
    },
    Limits {
        class: "other",
        max_speed: 60.0,
        max_accel: 10.0,
    },
];

/// The [`LIMITS`] of a class (`other` for an unknown or missing class).
pub fn limits(class: Option<&str>) -> Limits {
    LIMITS
        .iter()
        .copied()
        .find(|l| Some(l.class) == class)
        .unwrap_or(LIMITS[3])
}

/// Speeds, accelerations and second differences along a path with gaps.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct Kinematics {
    /// Fastest step, m/s (0 without two consecutive points).
    pub max_speed: f64,
    /// Largest change of velocity between consecutive steps, m/s².
    pub max_accel: f64,
    /// Sum of `‖p_{t+1} − 2 p_t + p_{t−1}‖` over consecutive triples, metres.
    pub second_difference_sum: f64,
    /// Number of such triples.
    pub triples: usize,
}

impl Kinematics {
    /// The kinematics of `path` (points `dt` seconds apart, `None` = missing): speeds between
    /// consecutive present points, accelerations and second differences over consecutive
    /// present triples.
    pub fn of(path: &[Option<[f64; 2]>], dt: f64) -> Self {
        let mut k = Kinematics::default();
        let velocity = |a: [f64; 2], b: [f64; 2]| [(b[0] - a[0]) / dt, (b[1] - a[1]) / dt];
        for t in 1..path.len() {
            let (Some(a), Some(b)) = (path[t - 1], path[t]) else {
                continue;
            };
            let v = velocity(a, b);
            k.max_speed = k.max_speed.max(v[0].hypot(v[1]));
            if let Some(Some(z)) = t.checked_sub(2).map(|i| path[i]) {
                let u = velocity(z, a);
                k.max_accel = k.max_accel.max((v[0] - u[0]).hypot(v[1] - u[1]) / dt);
                let d = [b[0] - 2.0 * a[0] + z[0], b[1] - 2.0 * a[1] + z[1]];
                k.second_difference_sum += d[0].hypot(d[1]);
                k.triples += 1;
            }
        }
        k
    }

    /// Whether a limit is exceeded.
    pub fn exceeds(&self, limits: &Limits) -> bool {
        self.max_speed > limits.max_speed || self.max_accel > limits.max_accel
    }
}

/// The path a mode or the ground truth continues: the last two history points (the present
/// last), then `future`.
fn continued(
    history: Option<&[Option<[f64; 2]>]>,
    future: impl Iterator<Item = Option<[f64; 2]>>,
) -> Vec<Option<[f64; 2]>> {
    let past = history.unwrap_or(&[]);
    let start = past.len().saturating_sub(2);
    past[start..].iter().copied().chain(future).collect()
}

/// The path of [`continued`] sampled every `m ≥ 1` steps from the present: the history
/// point `m` steps before the present, the present, then the future points `m, 2m, …`
/// (`m = 1`: [`continued`]).
fn continued_every(
    history: Option<&[Option<[f64; 2]>]>,
    future: impl Iterator<Item = Option<[f64; 2]>>,
    m: usize,
) -> Vec<Option<[f64; 2]>> {
    let m = m.max(1);
    let past = history.unwrap_or(&[]);
    let mut path = Vec::new();
    if past.len() > m {
        path.push(past[past.len() - 1 - m]);
    }
    path.extend(past.last().copied());
    path.extend(future.skip(m - 1).step_by(m));
    path
}

/// The steps between the points at which the limits are checked: `round(interval / dt)`, at
/// least 1.
pub fn limit_stride(dt: f64, interval_s: f64) -> usize {
    if dt > 0.0 && interval_s > dt {
        (interval_s / dt).round().max(1.0) as usize
    } else {
        1
    }
}

/// The kinematics of a mode continued from the record's present.
pub fn mode_kinematics(record: &PredictionRecord, mode: &Mode) -> Kinematics {
    mode_kinematics_every(record, mode, 1)
}

/// The kinematics of a mode continued from the record's present, sampled every `m` steps
/// (step `m Δt`; module docs).
pub fn mode_kinematics_every(record: &PredictionRecord, mode: &Mode, m: usize) -> Kinematics {
    let path = continued_every(
        record.history.as_deref(),
        mode.xy.iter().map(|&p| Some(p)),
        m,
    );
    Kinematics::of(&path, record.dt * m.max(1) as f64)
}

/// Whether a mode of `record` breaks its class's [`limits`].
pub fn is_implausible(record: &PredictionRecord, mode: &Mode) -> bool {
    mode_kinematics(record, mode).exceeds(&limits(record.class.as_deref()))
}

/// Options of [`diagnose`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DiagnoseOptions {
    /// The second hypergraph report keeps samples with at least this many agents.
    pub min_agents: usize,
    /// Erdős-Rényi reference graphs per sample for `σ`.
    pub references: usize,
    /// Seed of the reference graphs (mixed with each sample id).
    pub seed: u64,
    /// The interval (seconds) at which the kinematic limits are checked (module docs);
    /// 0 or anything up to a record's step: every step.
    pub limit_interval_s: f64,
}

impl Default for DiagnoseOptions {
    /// At least 6 agents, 16 references, seed 0, limits at every step.
    fn default() -> Self {
        DiagnoseOptions {
            min_agents: 6,
            references: 16,
            seed: 0,
            limit_interval_s: 0.0,
        }
    }
}

/// Mean, standard deviation and percentiles of a set of values.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Distribution {
    /// Number of values.
    pub count: usize,
    /// Mean (0 without values).
    pub mean: f64,
    /// Population standard deviation.
    pub std: f64,
    /// Smallest value.
    pub min: f64,
    /// 5th percentile.
    pub p5: f64,
    /// Median.
    pub p50: f64,
    /// 95th percentile.
    pub p95: f64,
    /// Largest value.
    pub max: f64,
}

impl Distribution {
    /// The distribution of `values` (all zeros when empty).
    pub fn of(mut values: Vec<f64>) -> Self {
        values.sort_by(f64::total_cmp);
        let count = values.len();
        if count == 0 {
            return Distribution {
                count,
                mean: 0.0,
                std: 0.0,
                min: 0.0,
                p5: 0.0,
                p50: 0.0,
                p95: 0.0,
                max: 0.0,
            };
        }
        let mean = values.iter().sum::<f64>() / count as f64;
        let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / count as f64;
        Distribution {
            count,
            mean,
            std: var.sqrt(),
            min: values[0],
            p5: percentile(&values, 5.0),
            p50: percentile(&values, 50.0),
            p95: percentile(&values, 95.0),
            max: values[count - 1],
        }
    }
}

/// The `q`-th percentile of sorted `values` by linear interpolation (NumPy's `linear`).
pub fn percentile(sorted: &[f64], q: f64) -> f64 {
    match sorted.len() {
        0 => 0.0,
        n => {
            let pos = q / 100.0 * (n - 1) as f64;
            let lo = pos.floor() as usize;
            let hi = (lo + 1).min(n - 1);
            sorted[lo] + (pos - lo as f64) * (sorted[hi] - sorted[lo])
        }
    }
}

/// The clique expansion's small-world statistics over samples.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CliqueReport {
    /// Samples with at least 3 agents (the others have no triangle to count).
    pub samples: usize,
    /// Edges over agent pairs.
    pub density: Distribution,
    /// Share of samples whose clique expansion is complete.
    pub complete_share: f64,
    /// Average clustering `C̄`.
    pub clustering: Distribution,
    /// Characteristic path length `L` (connected pairs).
    pub path_length: Distribution,
    /// `C̄_r` of the Erdős-Rényi references.
    pub random_clustering: Distribution,
    /// `L_r` of the Erdős-Rényi references.
    pub random_path_length: Distribution,
    /// Per-sample `σ`, where defined.
    pub sigma: Distribution,
    /// `(mean C̄ / mean C̄_r) / (mean L / mean L_r)` over the samples with a defined `σ`.
    pub sigma_of_means: Option<f64>,
}

/// Hypergraph statistics over a set of samples (see the module docs).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HypergraphReport {
    /// Samples with a hypergraph.
    pub samples: usize,
    /// Agents per sample.
    pub agents: Distribution,
    /// Hyperedges per sample `s` (the largest seen).
    pub hyperedges: usize,
    /// `|E_j| / n` over every hyperedge of every sample.
    pub size_fraction: Distribution,
    /// Share of hyperedges without a member.
    pub empty_share: f64,
    /// Distinct non-empty member sets per sample.
    pub distinct: Distribution,
    /// All memberships.
    pub memberships: u64,
    /// Memberships that came from a shortcut.
    pub shortcut_memberships: u64,
    /// `shortcut_memberships / memberships` (0 without memberships).
    pub shortcut_share: f64,
    /// `C` over every agent × hyperedge cell.
    pub clustering: Distribution,
    /// `α` over every agent.
    pub alpha: Distribution,
    /// The per-sample mean `α`, across samples.
    pub alpha_sample_mean: Distribution,
    /// `β` over every agent.
    pub beta: Distribution,
    /// The clique expansion against Erdős-Rényi graphs.
    pub clique: CliqueReport,
}

/// One generator's statistics.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GeneratorReport {
    /// The generator index.
    pub generator: usize,
    /// Samples where it has the lowest ADE.
    pub ade_wins: u64,
    /// `ade_wins / samples`.
    pub ade_win_rate: f64,
    /// Samples where it has the lowest FDE.
    pub fde_wins: u64,
    /// `fde_wins / samples`.
    pub fde_win_rate: f64,
    /// Mean probability.
    pub mean_prob: f64,
    /// Share of its modes that are implausible.
    pub implausible_share: f64,
    /// Never wins on ADE.
    pub dead: bool,
}

/// Best-of-K metrics over all modes and over the plausible ones.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PlausibleMetrics {
    /// `K` (the most modes of any sample).
    pub k: usize,
    /// minADE_K over all modes.
    pub min_ade: Option<f64>,
    /// minFDE_K over all modes.
    pub min_fde: Option<f64>,
    /// minADE_K over plausible modes.
    pub plausible_min_ade: Option<f64>,
    /// minFDE_K over plausible modes.
    pub plausible_min_fde: Option<f64>,
    /// Samples without a plausible mode (left out of the plausible metrics).
    pub samples_without_plausible: u64,
}

/// Mode statistics (see the module docs).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ModeReport {
    /// Samples with at least one valid ground-truth step.
    pub samples: u64,
    /// Every generator, by index.
    pub generators: Vec<GeneratorReport>,
    /// The dead generators.
    pub dead: Vec<usize>,
    /// All modes.
    pub modes: u64,
    /// Implausible modes.
    pub implausible_modes: u64,
    /// `implausible_modes / modes`.
    pub implausible_share: f64,
    /// Mean over samples of the summed probability of the implausible modes.
    pub implausible_prob_mass: f64,
    /// Mean second difference of all modes, metres.
    pub smoothness_modes: f64,
    /// Mean second difference of the most probable mode, metres.
    pub smoothness_top: f64,
    /// Mean second difference of the ground truth, metres.
    pub smoothness_gt: f64,
    /// Fastest ground-truth step, m/s.
    pub gt_max_speed: f64,
    /// Largest ground-truth acceleration, m/s².
    pub gt_max_accel: f64,
    /// Ground-truth futures that break their class's limits.
    pub gt_implausible: u64,
    /// Mean ADE between the most probable mode and constant velocity, metres.
    pub top_vs_cv: Option<f64>,
    /// Best-of-K over all and over plausible modes.
    pub metrics: PlausibleMetrics,
    /// The limits used.
    pub limits: Vec<Limits>,
    /// The interval at which they were checked, seconds (0: every step).
    pub limit_interval_s: f64,
}

/// The whole diagnosis of a set of records.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Diagnosis {
    /// Records diagnosed.
    pub records: usize,
    /// The hypergraph over all samples (`None` when no record carries one).
    pub hypergraph: Option<HypergraphReport>,
    /// The hypergraph over samples with at least `min_agents` agents.
    pub hypergraph_min_agents: Option<HypergraphReport>,
    /// `min_agents` of the second report.
    pub min_agents: usize,
    /// The modes.
    pub modes: ModeReport,
}

/// Diagnoses `records` (see the module docs).
///
/// # Errors
/// [`EvalError::Invalid`] for a record whose hypergraph fields are inconsistent or whose
/// modes fail validation (the message names the sample); [`EvalError::Config`] for an empty
/// set of records.
pub fn diagnose(records: &[PredictionRecord], options: &DiagnoseOptions) -> Result<Diagnosis> {
    if records.is_empty() {
        return Err(EvalError::Config("no records to diagnose".into()));
    }
    let mut graphs = Vec::new();
    for r in records {
        let named = |e: EvalError| EvalError::Invalid(format!("sample {}: {e}", r.sample_id));
        if let Some(h) = r.hypergraph().map_err(named)? {
            graphs.push((r.sample_id.as_str(), h));
        }
    }
    let report = |min: usize| {
        let kept: Vec<_> = graphs.iter().filter(|(_, h)| h.n_agents() >= min).collect();
        (!kept.is_empty()).then(|| hypergraph_report(&kept, options))
    };
    Ok(Diagnosis {
        records: records.len(),
        hypergraph: report(0),
        hypergraph_min_agents: report(options.min_agents),
        min_agents: options.min_agents,
        modes: mode_report(records, options.limit_interval_s)?,
    })
}

fn hypergraph_report(
    graphs: &[&(&str, SampleHypergraph)],
    options: &DiagnoseOptions,
) -> HypergraphReport {
    let mut agents = Vec::new();
    let mut size_fraction = Vec::new();
    let (mut empty, mut total_edges) = (0usize, 0usize);
    let mut distinct = Vec::new();
    let (mut memberships, mut shortcuts) = (0u64, 0u64);
    let (mut c, mut alpha, mut beta, mut alpha_mean) = (vec![], vec![], vec![], vec![]);
    let mut s_max = 0;
    let mut clique = CliqueParts::default();
    for (id, h) in graphs {
        let n = h.n_agents();
        agents.push(n as f64);
        s_max = s_max.max(h.hyperedges.len());
        let mut sets = BTreeSet::new();
        for e in &h.hyperedges {
            total_edges += 1;
            if e.members.is_empty() {
                empty += 1;
            } else {
                sets.insert(e.members.clone());
            }
            size_fraction.push(if n == 0 {
                0.0
            } else {
                e.members.len() as f64 / n as f64
            });
            memberships += e.members.len() as u64;
            shortcuts += e.shortcut.iter().filter(|&&s| s).count() as u64;
            c.extend(e.clustering.iter().map(|&v| f64::from(v)));
        }
        distinct.push(sets.len() as f64);
        alpha.extend(h.alpha.iter().map(|&v| f64::from(v)));
        beta.extend(h.beta.iter().map(|&v| f64::from(v)));
        if n > 0 {
            alpha_mean.push(h.alpha.iter().map(|&v| f64::from(v)).sum::<f64>() / n as f64);
        }
        if n >= 3
            && let Ok(g) = h.clique_expansion()
        {
            clique.push(&g, options.references, sample_seed(options.seed, id));
        }
    }
    HypergraphReport {
        samples: graphs.len(),
        agents: Distribution::of(agents),
        hyperedges: s_max,
        size_fraction: Distribution::of(size_fraction),
        empty_share: ratio(empty as f64, total_edges as f64),
        distinct: Distribution::of(distinct),
        memberships,
        shortcut_memberships: shortcuts,
        shortcut_share: ratio(shortcuts as f64, memberships as f64),
        clustering: Distribution::of(c),
        alpha: Distribution::of(alpha),
        alpha_sample_mean: Distribution::of(alpha_mean),
        beta: Distribution::of(beta),
        clique: clique.report(),
    }
}

fn ratio(a: f64, b: f64) -> f64 {
    if b > 0.0 { a / b } else { 0.0 }
}

#[derive(Default)]
struct CliqueParts {
    density: Vec<f64>,
    complete: usize,
    c: Vec<f64>,
    l: Vec<f64>,
    c_r: Vec<f64>,
    l_r: Vec<f64>,
    sigma: Vec<f64>,
    defined: [f64; 4],
}

impl CliqueParts {
    fn push(&mut self, g: &nest_hypergraph::Graph, references: usize, seed: u64) {
        let n = g.n_vertices();
        let pairs = n * (n - 1) / 2;
        self.density.push(ratio(g.n_edges() as f64, pairs as f64));
        if g.n_edges() == pairs {
            self.complete += 1;
        }
        let s = small_world_sigma(g, references, seed);
        self.c.push(s.clustering);
        self.l.push(s.path_length);
        self.c_r.push(s.random_clustering);
        self.l_r.push(s.random_path_length);
        if let Some(sigma) = s.sigma {
            self.sigma.push(sigma);
            let d = &mut self.defined;
            d[0] += s.clustering;
            d[1] += s.random_clustering;
            d[2] += s.path_length;
            d[3] += s.random_path_length;
        }
    }

    fn report(self) -> CliqueReport {
        let d = self.defined;
        let samples = self.density.len();
        CliqueReport {
            samples,
            complete_share: ratio(self.complete as f64, samples as f64),
            density: Distribution::of(self.density),
            clustering: Distribution::of(self.c),
            path_length: Distribution::of(self.l),
            random_clustering: Distribution::of(self.c_r),
            random_path_length: Distribution::of(self.l_r),
            sigma_of_means: (!self.sigma.is_empty() && d[1] > 0.0 && d[2] > 0.0 && d[3] > 0.0)
                .then(|| (d[0] / d[1]) / (d[2] / d[3])),
            sigma: Distribution::of(self.sigma),
        }
    }
}

#[derive(Default, Clone)]
struct GeneratorTally {
    ade_wins: u64,
    fde_wins: u64,
    prob: f64,
    modes: u64,
    implausible: u64,
}

fn mode_report(records: &[PredictionRecord], limit_interval_s: f64) -> Result<ModeReport> {
    let k = records.iter().map(|r| r.modes.len()).max().unwrap_or(0);
    let dt = records[0].dt;
    let config = MetricsConfig::new(&[k.max(1)], dt)?;
    let (mut all, mut plausible) = (Accumulator::new(config.clone()), Accumulator::new(config));
    let mut tallies: BTreeMap<usize, GeneratorTally> = BTreeMap::new();
    let (mut samples, mut modes, mut implausible, mut without) = (0u64, 0u64, 0u64, 0u64);
    let mut mass = 0.0;
    let (mut smooth_all, mut smooth_top, mut smooth_gt) = ([0.0, 0.0], [0.0, 0.0], [0.0, 0.0]);
    let (mut gt_speed, mut gt_accel, mut gt_bad) = (0.0f64, 0.0f64, 0u64);
    let (mut cv_sum, mut cv_count) = (0.0, 0u64);
    let add = |acc: &mut [f64; 2], k: &Kinematics| {
        acc[0] += k.second_difference_sum;
        acc[1] += k.triples as f64;
    };
    for r in records {
        let named = |e: EvalError| EvalError::Invalid(format!("sample {}: {e}", r.sample_id));
        all.push_sample(r.class.as_deref(), &r.gt, &r.modes)
            .map_err(named)?;
        let errors: Vec<_> = r.modes.iter().map(|m| mode_errors(&r.gt, &m.xy)).collect();
        if errors.iter().any(Option::is_none) {
            continue; // no valid ground-truth step: no winner, no metric (as the accumulator)
        }
        samples += 1;
        let limits = limits(r.class.as_deref());
        let kin: Vec<Kinematics> = r.modes.iter().map(|m| mode_kinematics(r, m)).collect();
        let stride = limit_stride(r.dt, limit_interval_s);
        let bad: Vec<bool> = if stride == 1 {
            kin.iter().map(|k| k.exceeds(&limits)).collect()
        } else {
            r.modes
                .iter()
                .map(|m| mode_kinematics_every(r, m, stride).exceeds(&limits))
                .collect()
        };
        let generator = |i: usize| r.modes[i].generator.unwrap_or(i);
        let errs: Vec<_> = errors.into_iter().flatten().collect();
        let argmin = |f: &dyn Fn(usize) -> f64| {
            (0..errs.len())
                .min_by(|&a, &b| f(a).total_cmp(&f(b)).then(generator(a).cmp(&generator(b))))
        };
        if let Some(w) = argmin(&|i| errs[i].ade) {
            tallies.entry(generator(w)).or_default().ade_wins += 1;
        }
        if let Some(w) = argmin(&|i| errs[i].fde) {
            tallies.entry(generator(w)).or_default().fde_wins += 1;
        }
        for (i, m) in r.modes.iter().enumerate() {
            let t = tallies.entry(generator(i)).or_default();
            t.prob += m.prob;
            t.modes += 1;
            t.implausible += u64::from(bad[i]);
            add(&mut smooth_all, &kin[i]);
        }
        modes += r.modes.len() as u64;
        implausible += bad.iter().filter(|&&b| b).count() as u64;
        mass += r
            .modes
            .iter()
            .zip(&bad)
            .filter(|(_, b)| **b)
            .map(|(m, _)| m.prob)
            .sum::<f64>();
        let probs: Vec<f64> = r.modes.iter().map(|m| m.prob).collect();
        let top = rank_modes(&probs)[0];
        add(&mut smooth_top, &kin[top]);
        let gt_kin = Kinematics::of(&continued(r.history.as_deref(), r.gt.iter().copied()), r.dt);
        add(&mut smooth_gt, &gt_kin);
        let gt_lim = if stride == 1 {
            gt_kin
        } else {
            Kinematics::of(
                &continued_every(r.history.as_deref(), r.gt.iter().copied(), stride),
                r.dt * stride as f64,
            )
        };
        gt_speed = gt_speed.max(gt_lim.max_speed);
        gt_accel = gt_accel.max(gt_lim.max_accel);
        gt_bad += u64::from(gt_lim.exceeds(&limits));
        let kept: Vec<Mode> = r
            .modes
            .iter()
            .zip(&bad)
            .filter(|(_, b)| !**b)
            .map(|(m, _)| m.clone())
            .collect();
        if kept.is_empty() {
            without += 1;
        } else {
            plausible
                .push_sample(r.class.as_deref(), &r.gt, &kept)
                .map_err(named)?;
        }
        if let Some(h) = &r.history
            && let Ok(history) = History::from_optional(h, r.dt)
            && let Ok(cv) = constant_velocity(&history, r.gt.len())
        {
            let cv_path: Vec<Option<[f64; 2]>> = cv[0].xy.iter().map(|&p| Some(p)).collect();
            if let Some(e) = mode_errors(&cv_path, &r.modes[top].xy) {
                cv_sum += e.ade;
                cv_count += 1;
            }
        }
    }
    let generators: Vec<GeneratorReport> = tallies
        .into_iter()
        .map(|(generator, t)| GeneratorReport {
            generator,
            ade_wins: t.ade_wins,
            ade_win_rate: ratio(t.ade_wins as f64, samples as f64),
            fde_wins: t.fde_wins,
            fde_win_rate: ratio(t.fde_wins as f64, samples as f64),
            mean_prob: ratio(t.prob, t.modes as f64),
            implausible_share: ratio(t.implausible as f64, t.modes as f64),
            dead: t.ade_wins == 0,
        })
        .collect();
    let (a, p) = (all.summary(), plausible.summary());
    let at = |s: &crate::Summary| {
        s.at(k.max(1))
            .map_or((None, None), |x| (x.min_ade, x.min_fde))
    };
    let ((min_ade, min_fde), (plausible_min_ade, plausible_min_fde)) = (at(&a), at(&p));
    Ok(ModeReport {
        samples,
        dead: generators
            .iter()
            .filter(|g| g.dead)
            .map(|g| g.generator)
            .collect(),
        generators,
        modes,
        implausible_modes: implausible,
        implausible_share: ratio(implausible as f64, modes as f64),
        implausible_prob_mass: ratio(mass, samples as f64),
        smoothness_modes: ratio(smooth_all[0], smooth_all[1]),
        smoothness_top: ratio(smooth_top[0], smooth_top[1]),
        smoothness_gt: ratio(smooth_gt[0], smooth_gt[1]),
        gt_max_speed: gt_speed,
        gt_max_accel: gt_accel,
        gt_implausible: gt_bad,
        top_vs_cv: (cv_count > 0).then(|| cv_sum / cv_count as f64),
        metrics: PlausibleMetrics {
            k,
            min_ade,
            min_fde,
            plausible_min_ade,
            plausible_min_fde,
            samples_without_plausible: without,
        },
        limits: LIMITS.to_vec(),
        limit_interval_s,
    })
}

impl Diagnosis {
    /// The plain-text tables `cargo xtask diagnose` prints.
    pub fn to_text(&self) -> String {
        let mut out = String::new();
        let dist = |d: &Distribution, digits: usize| {
            format!(
                "mean {:.d$}  p5 {:.d$}  p50 {:.d$}  p95 {:.d$}  (min {:.d$}, max {:.d$}, std {:.d$})",
                d.mean,
                d.p5,
                d.p50,
                d.p95,
                d.min,
                d.max,
                d.std,
                d = digits
            )
        };
        for (title, report) in [
            ("all samples".to_string(), &self.hypergraph),
            (
                format!("samples with at least {} agents", self.min_agents),
                &self.hypergraph_min_agents,
            ),
        ] {
            out.push_str(&format!("hypergraph, {title}\n"));
            let Some(h) = report else {
                out.push_str("  (no sample carries a hypergraph)\n\n");
                continue;
            };
            let c = &h.clique;
            let lines = [
                ("samples", h.samples.to_string()),
                ("agents per sample", dist(&h.agents, 1)),
                ("hyperedge size / agents", dist(&h.size_fraction, 3)),
                (
                    "empty hyperedges",
                    format!("{:.2} %", 100.0 * h.empty_share),
                ),
                (
                    "distinct hyperedges",
                    format!("{} of {}", dist(&h.distinct, 2), h.hyperedges),
                ),
                (
                    "shortcut memberships",
                    format!(
                        "{:.2} % ({} of {})",
                        100.0 * h.shortcut_share,
                        h.shortcut_memberships,
                        h.memberships
                    ),
                ),
                ("C", dist(&h.clustering, 3)),
                ("alpha", dist(&h.alpha, 3)),
                ("alpha, sample means", dist(&h.alpha_sample_mean, 4)),
                ("beta", dist(&h.beta, 3)),
                (
                    "clique expansion density",
                    format!(
                        "{} ({:.1} % complete, {} samples of >= 3 agents)",
                        dist(&c.density, 3),
                        100.0 * c.complete_share,
                        c.samples
                    ),
                ),
                (
                    "clustering C / C_r",
                    format!("{:.3} / {:.3}", c.clustering.mean, c.random_clustering.mean),
                ),
                (
                    "path length L / L_r",
                    format!(
                        "{:.3} / {:.3}",
                        c.path_length.mean, c.random_path_length.mean
                    ),
                ),
                (
                    "small-world sigma",
                    format!(
                        "per sample {} over {} samples; of the means {}",
                        dist(&c.sigma, 3),
                        c.sigma.count,
                        c.sigma_of_means
                            .map_or("undefined".to_string(), |s| format!("{s:.3}"))
                    ),
                ),
            ];
            for (name, value) in lines {
                out.push_str(&format!("  {name:<26} {value}\n"));
            }
            out.push('\n');
        }
        let m = &self.modes;
        out.push_str(&format!(
            "modes ({} samples, {} modes)\n  generator  ADE wins   FDE wins   mean prob   implausible\n",
            m.samples, m.modes
        ));
        for g in &m.generators {
            out.push_str(&format!(
                "  {:>9}  {:>7.2} %  {:>7.2} %  {:>10.2e}  {:>9.2} %{}\n",
                g.generator,
                100.0 * g.ade_win_rate,
                100.0 * g.fde_win_rate,
                g.mean_prob,
                100.0 * g.implausible_share,
                if g.dead { "  dead" } else { "" }
            ));
        }
        let opt = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.4}"));
        let q = &m.metrics;
        let lines = [
            (
                "dead generators",
                format!("{} of {}: {:?}", m.dead.len(), m.generators.len(), m.dead),
            ),
            (
                "implausible modes",
                format!(
                    "{:.2} % ({} of {}), probability mass {:.2e} per sample",
                    100.0 * m.implausible_share,
                    m.implausible_modes,
                    m.modes,
                    m.implausible_prob_mass
                ),
            ),
            (
                "ground truth",
                format!(
                    "fastest {:.2} m/s, largest acceleration {:.2} m/s^2, {} implausible",
                    m.gt_max_speed, m.gt_max_accel, m.gt_implausible
                ),
            ),
            (
                "smoothness |d2 p| (m)",
                format!(
                    "modes {:.4}, top mode {:.4}, ground truth {:.4}",
                    m.smoothness_modes, m.smoothness_top, m.smoothness_gt
                ),
            ),
            ("top mode vs CV (ADE, m)", opt(m.top_vs_cv)),
            (
                "minADE / minFDE (all)",
                format!("{} / {}  (K = {})", opt(q.min_ade), opt(q.min_fde), q.k),
            ),
            (
                "minADE / minFDE (plausible)",
                format!(
                    "{} / {}  ({} samples without a plausible mode)",
                    opt(q.plausible_min_ade),
                    opt(q.plausible_min_fde),
                    q.samples_without_plausible
                ),
            ),
        ];
        for (name, value) in lines {
            out.push_str(&format!("  {name:<28} {value}\n"));
        }
        let limits: Vec<String> = m
            .limits
            .iter()
            .map(|l| format!("{} {} m/s, {} m/s^2", l.class, l.max_speed, l.max_accel))
            .collect();
        let every = if m.limit_interval_s > 0.0 {
            format!(" (checked every {} s)", m.limit_interval_s)
        } else {
            " (checked at every step)".to_string()
        };
        out.push_str(&format!("  limits: {}{every}\n", limits.join("; ")));
        out
    }
}
