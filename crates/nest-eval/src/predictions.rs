//! The predictions file: JSON Lines, one predicted sample per line, and its scoring.
//!
//! Each non-blank line is one JSON object, world coordinates in metres:
//!
//! ```json
//! {"sample_id": "s1", "agent_id": "a7", "class": "car", "dt": 0.5,
//!  "gt": [[1.0, 2.0], null, [3.1, 4.2]],
//!  "modes": [{"prob": 0.7, "xy": [[1.1, 2.0], [2.0, 3.0], [3.0, 4.0]],
//!             "scale": [[0.5, 0.5], [0.7, 0.6], [1.0, 0.9]]},
//!            {"prob": 0.3, "xy": [[0.9, 2.1], [2.2, 2.9], [3.5, 4.4]]}]}
//! ```
//!
//! * `sample_id`, `agent_id`: strings; the pair must be unique in the file.
//! * `class` (optional): agent class for the per-class breakdown.
//! * `dt`: seconds between steps, > 0, the same on every line.
//! * `gt`: `T` ground-truth positions, `null` where the annotation is missing (masked step).
//! * `modes`: at least one; `prob` in `[0, 1]`, summing to 1 within [`PROB_SUM_TOLERANCE`] on
//!   each line (otherwise the line is an error, unless [`ScoreOptions::normalize`] is set: then
//!   every line's probabilities are divided by their sum, as the devkits do, and
//!   [`ScoreReport::normalized`] counts the lines that were off), `xy` exactly `T`
//!   points, `scale` (optional) `T` Laplace scales `[b_x, b_y] > 0`, on every mode of every
//!   sample or on none (then `nll` is `null`).
//! * `history` (optional): past positions at the same `dt`, oldest first, the last one the
//!   present, `null` where missing; not scored, used to run the physics baselines on the same
//!   samples.
//! * `generator` (optional, per mode): the index of the model's generator that produced the
//!   mode; NEST writes its `K` modes in generator order. Not scored.
//! * `agents`, `hyperedges`, `alpha`, `beta` (optional, together; `xtask eval
//!   --with-hypergraph`): the ids of every agent of the sample (the target first), and for
//!   every hyperedge `{"members": [ids], "shortcuts": [ids of members that joined by a
//!   shortcut], "clustering": [C of every agent, in agents order]}`, with each agent's `α` and
//!   `β`. Not scored; [`crate::diagnose`] recomputes the hypergraph statistics from them.
//!
//! Unknown fields are rejected (a typo like `"scales"` must not silently drop the NLL). Any
//! malformed line is an [`EvalError::Line`] naming the file, the 1-based line and what is wrong.
//!
//! A line with fewer modes than a requested `k` is scored with all its modes (the devkits'
//! truncation); [`ScoreReport::fewer_modes_than_k`] counts such lines per `k`, so that a
//! "minADE_50" of 20-mode predictions is visible as such.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::accumulate::{Accumulator, Evaluation, MetricsConfig};
use crate::error::{EvalError, Result};
use crate::hypergraph::{HyperedgeRecord, SampleHypergraph};
use crate::metrics::{Mode, SampleMetrics, validate};

/// One line of a predictions file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PredictionRecord {
    /// Identifier of the scene / sample.
    pub sample_id: String,
    /// Identifier of the predicted agent within the sample.
    pub agent_id: String,
    /// Agent class (optional).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub class: Option<String>,
    /// Seconds between steps.
    pub dt: f64,
    /// Ground-truth future, `None` where masked.
    pub gt: Vec<Option<[f64; 2]>>,
    /// Predicted modes.
    pub modes: Vec<Mode>,
    /// Observed past (optional), oldest first, at `dt`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub history: Option<Vec<Option<[f64; 2]>>>,
    /// Ids of every agent of the sample as in the source data, the target first (optional,
    /// with `hyperedges`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub agents: Option<Vec<String>>,
    /// The sample's hyperedges (optional; requires `agents`, `alpha`, `beta`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hyperedges: Option<Vec<HyperedgeRecord>>,
    /// `α` of every agent, in the order of `agents` (with `hyperedges`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub alpha: Option<Vec<f32>>,
    /// `β` of every agent, in the order of `agents` (with `hyperedges`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub beta: Option<Vec<f32>>,
}

impl PredictionRecord {
    /// Parses and validates one line (the error is the message, without file and line).
    pub fn parse(line: &str) -> std::result::Result<Self, String> {
        let record: Self = serde_json::from_str(line).map_err(|e| {
            if ["NaN", "Infinity", "nan", "inf"]
                .iter()
                .any(|t| line.contains(t))
            {
                format!(
                    "bad JSON ({e}): NaN and infinities are not JSON numbers and not valid values"
                )
            } else {
                format!("bad JSON: {e}")
            }
        })?;
        record.check().map_err(|e| e.to_string())?;
        Ok(record)
    }

    /// Validates the record: `dt > 0`, the [`validate`] checks, a finite history.
    pub fn check(&self) -> Result<()> {
        if !(self.dt.is_finite() && self.dt > 0.0) {
            return Err(EvalError::Invalid(format!(
                "dt must be > 0 seconds, got {}",
                self.dt
            )));
        }
        validate(&self.gt, &self.modes)?;
        if let Some(h) = &self.history
            && let Some(t) = h
                .iter()
                .position(|p| p.is_some_and(|p| !(p[0].is_finite() && p[1].is_finite())))
        {
            return Err(EvalError::Invalid(format!("history[{t}] is not finite")));
        }
        self.hypergraph()?;
        Ok(())
    }

    /// The sample's hypergraph, when the record carries one.
    ///
    /// # Errors
    /// [`EvalError::Invalid`] when `hyperedges` comes without `agents`, `alpha` or `beta`, or
    /// when they disagree ([`SampleHypergraph::from_records`]).
    pub fn hypergraph(&self) -> Result<Option<SampleHypergraph>> {
        let Some(edges) = &self.hyperedges else {
            if self.alpha.is_some() || self.beta.is_some() {
                return Err(EvalError::Invalid(
                    "alpha / beta given without hyperedges".into(),
                ));
            }
            return Ok(None);
        };
        match (&self.agents, &self.alpha, &self.beta) {
            (Some(agents), Some(alpha), Some(beta)) => {
                if agents.first() != Some(&self.agent_id) {
                    return Err(EvalError::Invalid(format!(
                        "agents[0] must be the target {:?}",
                        self.agent_id
                    )));
                }
                SampleHypergraph::from_records(agents, edges, alpha, beta).map(Some)
            }
            _ => Err(EvalError::Invalid(
                "hyperedges need agents, alpha and beta".into(),
            )),
        }
    }

    /// Stores `h` in the record's `agents`, `hyperedges`, `alpha` and `beta`.
    pub fn set_hypergraph(&mut self, h: &SampleHypergraph) {
        self.agents = Some(h.agents.clone());
        self.hyperedges = Some(h.to_records());
        self.alpha = Some(h.alpha.clone());
        self.beta = Some(h.beta.clone());
    }

    /// The record as one JSON line (without the newline).
    pub fn to_line(&self) -> Result<String> {
        Ok(serde_json::to_string(self)?)
    }
}

/// Options of [`score_file`].
#[derive(Debug, Clone, PartialEq)]
pub struct ScoreOptions {
    /// The ks of minADE_k / minFDE_k / MR_k.
    pub ks: Vec<usize>,
    /// Miss threshold, metres.
    pub miss_threshold: f64,
    /// RMSE horizons, seconds.
    pub rmse_seconds: Vec<f64>,
    /// Divide every line's probabilities by their sum instead of rejecting a line whose sum
    /// is off by more than [`PROB_SUM_TOLERANCE`].
    pub normalize: bool,
}

/// The largest `|Σ prob − 1|` of a line accepted without [`ScoreOptions::normalize`] (the
/// common devkit check; softmax outputs in `f32` are well within it).
pub const PROB_SUM_TOLERANCE: f64 = 1e-3;

/// What [`score_file_report`] found: the metrics and what the scoring did to the lines.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ScoreReport {
    /// The metrics.
    pub evaluation: Evaluation,
    /// Lines whose probabilities summed to more than [`PROB_SUM_TOLERANCE`] away from 1 and
    /// were normalised ([`ScoreOptions::normalize`]); 0 without it.
    pub normalized: usize,
    /// `(k, lines)`: for each requested `k`, the lines with fewer than `k` modes (scored with
    /// all of theirs).
    pub fewer_modes_than_k: Vec<(usize, usize)>,
}

impl Default for ScoreOptions {
    /// k = 1, 5, 10; 2 m; RMSE at 1..5 s.
    fn default() -> Self {
        Self {
            ks: vec![1, 5, 10],
            miss_threshold: 2.0,
            rmse_seconds: vec![1.0, 2.0, 3.0, 4.0, 5.0],
            normalize: false,
        }
    }
}

impl ScoreOptions {
    /// The [`MetricsConfig`] of these options at `dt`.
    pub fn config(&self, dt: f64) -> Result<MetricsConfig> {
        MetricsConfig::new(&self.ks, dt)?
            .with_miss_threshold(self.miss_threshold)?
            .with_rmse_seconds(&self.rmse_seconds)
    }
}

/// Lines per parallel work item; results do not depend on it (exact sums).
const CHUNK: usize = 256;

/// What one chunk of lines found besides the metrics.
#[derive(Default)]
struct ChunkInfo {
    first_with_scales: Option<usize>,
    first_without_scales: Option<usize>,
    keys: Vec<(usize, String, String)>,
    normalized: usize,
    /// Per requested k (in order), the lines with fewer modes.
    fewer: Vec<usize>,
}

fn line_error(path: &Path, line: usize, message: impl Into<String>) -> EvalError {
    EvalError::Line {
        path: path.to_path_buf(),
        line,
        message: message.into(),
    }
}

/// Reads every record of a predictions file (validated), with its 1-based line number.
pub fn read_predictions(path: impl AsRef<Path>) -> Result<Vec<(usize, PredictionRecord)>> {
    let path = path.as_ref();
    let text = std::fs::read_to_string(path).map_err(|e| EvalError::io(path, e))?;
    lines(&text)
        .into_par_iter()
        .map(|(n, l)| {
            PredictionRecord::parse(l)
                .map(|r| (n, r))
                .map_err(|m| line_error(path, n, m))
        })
        .collect()
}

fn lines(text: &str) -> Vec<(usize, &str)> {
    text.lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l))
        .filter(|(_, l)| !l.trim().is_empty())
        .collect()
}

/// Scores a predictions file: [`Evaluation`] (summary, per class, per step) of every line.
///
/// Lines are parsed and scored in parallel in fixed chunks and merged in file order; the result
/// is bit-identical for any number of threads. Errors: the first malformed line in file order,
/// a `dt` differing from the first line's (relative tolerance 1e-9), a duplicate
/// `(sample_id, agent_id)`, scales on some samples only, or an empty file.
pub fn score_file(path: impl AsRef<Path>, options: &ScoreOptions) -> Result<Evaluation> {
    score_file_report(path, options).map(|r| r.evaluation)
}

/// [`score_file`], with what the scoring did to the lines ([`ScoreReport`]).
pub fn score_file_report(path: impl AsRef<Path>, options: &ScoreOptions) -> Result<ScoreReport> {
    let path = path.as_ref();
    let text = std::fs::read_to_string(path).map_err(|e| EvalError::io(path, e))?;
    score_text_report(path, &text, options)
}

/// [`score_file`] on the text of a file (`path` only names it in errors).
pub fn score_text(path: &Path, text: &str, options: &ScoreOptions) -> Result<Evaluation> {
    score_text_report(path, text, options).map(|r| r.evaluation)
}

/// [`score_file_report`] on the text of a file (`path` only names it in errors).
pub fn score_text_report(path: &Path, text: &str, options: &ScoreOptions) -> Result<ScoreReport> {
    let lines = lines(text);
    let Some(&(first_line, first)) = lines.first() else {
        return Err(EvalError::File {
            path: path.to_path_buf(),
            message: "no samples in the file (no prediction line)".into(),
        });
    };
    let dt0 = PredictionRecord::parse(first)
        .map_err(|m| line_error(path, first_line, m))?
        .dt;
    let config = options.config(dt0)?;
    let chunks: Vec<Result<(Accumulator, ChunkInfo)>> = lines
        .par_chunks(CHUNK)
        .map(|chunk| score_chunk(path, chunk, &config, options))
        .collect();
    let mut acc = Accumulator::new(config);
    let mut info = ChunkInfo {
        fewer: vec![0; options.ks.len()],
        ..ChunkInfo::default()
    };
    for chunk in chunks {
        let (a, i) = chunk?;
        acc.merge(&a)?;
        info.normalized += i.normalized;
        for (total, n) in info.fewer.iter_mut().zip(&i.fewer) {
            *total += n;
        }
        info.first_with_scales = info.first_with_scales.or(i.first_with_scales);
        info.first_without_scales = info.first_without_scales.or(i.first_without_scales);
        info.keys.extend(i.keys);
    }
    if let (Some(with), Some(without)) = (info.first_with_scales, info.first_without_scales) {
        return Err(EvalError::File {
            path: path.to_path_buf(),
            message: format!(
                "modes carry scales on line {with} but not on line {without}: give scales on \
                 every sample or on none"
            ),
        });
    }
    let mut seen: HashMap<(&str, &str), usize> = HashMap::with_capacity(info.keys.len());
    for (line, sample, agent) in &info.keys {
        if let Some(first) = seen.insert((sample.as_str(), agent.as_str()), *line) {
            return Err(line_error(
                path,
                *line,
                format!(
                    "duplicate (sample_id, agent_id) = ({sample:?}, {agent:?}), first on line {first}"
                ),
            ));
        }
    }
    Ok(ScoreReport {
        evaluation: acc.evaluation(),
        normalized: info.normalized,
        fewer_modes_than_k: options.ks.iter().copied().zip(info.fewer).collect(),
    })
}

fn score_chunk(
    path: &Path,
    chunk: &[(usize, &str)],
    config: &MetricsConfig,
    options: &ScoreOptions,
) -> Result<(Accumulator, ChunkInfo)> {
    let mut acc = Accumulator::new(config.clone());
    let mut info = ChunkInfo {
        fewer: vec![0; options.ks.len()],
        ..ChunkInfo::default()
    };
    for &(n, line) in chunk {
        let mut r = PredictionRecord::parse(line).map_err(|m| line_error(path, n, m))?;
        let sum: f64 = r.modes.iter().map(|m| m.prob).sum();
        let off = (sum - 1.0).abs() > PROB_SUM_TOLERANCE;
        if options.normalize {
            // `validate` has checked a positive sum.
            for m in &mut r.modes {
                m.prob /= sum;
            }
            info.normalized += usize::from(off);
        } else if off {
            return Err(line_error(
                path,
                n,
                format!(
                    "the {} mode probabilities sum to {sum}, not 1 (tolerance {PROB_SUM_TOLERANCE}); \
                     pass --normalize (ScoreOptions::normalize) to normalise them",
                    r.modes.len()
                ),
            ));
        }
        for (count, &k) in info.fewer.iter_mut().zip(&options.ks) {
            *count += usize::from(r.modes.len() < k);
        }
        if (r.dt - config.dt).abs() > 1e-9 * config.dt {
            return Err(line_error(
                path,
                n,
                format!("dt {} differs from the first line's {}", r.dt, config.dt),
            ));
        }
        if r.modes[0].scale.is_some() {
            info.first_with_scales.get_or_insert(n);
        } else {
            info.first_without_scales.get_or_insert(n);
        }
        let sample = SampleMetrics::compute(&r.gt, &r.modes)
            .map_err(|e| line_error(path, n, e.to_string()))?;
        acc.push(r.class.as_deref(), sample.as_ref());
        info.keys.push((n, r.sample_id, r.agent_id));
    }
    Ok((acc, info))
}

/// Writes records as a predictions file (one JSON object per line).
pub fn write_predictions<'a>(
    path: impl AsRef<Path>,
    records: impl IntoIterator<Item = &'a PredictionRecord>,
) -> Result<()> {
    let path: PathBuf = path.as_ref().to_path_buf();
    let mut text = String::new();
    for r in records {
        text.push_str(&r.to_line()?);
        text.push('\n');
    }
    std::fs::write(&path, text).map_err(|e| EvalError::io(path, e))
}

/// The [`Summary`](crate::Summary) of `records` as `cargo xtask eval` reports it: minADE /
/// minFDE / MR at `ks`, RMSE at 1..5 s at the records' step (the first record's `dt`), and
/// with `argoverse` the Argoverse 1 leaderboard metrics; exact sums, so the numbers do not
/// depend on the order of the records' scoring threads.
///
/// # Errors
/// [`EvalError::Config`] for bad `ks`; [`EvalError::Invalid`] naming the first sample that
/// cannot be scored.
pub fn summarise_records(
    records: &[PredictionRecord],
    ks: &[usize],
    argoverse: Option<&crate::accumulate::ArgoverseConfig>,
) -> Result<crate::Summary> {
    let dt = records.first().map_or(1.0, |r| r.dt);
    let mut config = MetricsConfig::new(ks, dt)?;
    if let Some(av) = argoverse {
        config = config.with_argoverse(av.clone());
    }
    let mut acc = Accumulator::new(config);
    for r in records {
        acc.push_sample(r.class.as_deref(), &r.gt, &r.modes)
            .map_err(|e| EvalError::Invalid(format!("scoring sample {}: {e}", r.sample_id)))?;
    }
    Ok(acc.summary())
}
