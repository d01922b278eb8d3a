//! `nest_rs.metrics` and `nest_rs.evaluate`: nest-eval's accumulator (exact sums) on numpy
//! arrays and on a whole dataset, giving the numbers and the table of `cargo xtask eval`.
//!
//! # Shapes
//! `metrics(modes [B, K, T_f, 2] f64 (world), probs [B, K], gt [B, T_f, 2] f64 (world, NaN
//! where unannotated), scales [B, K, T_f, 2] optional)` → a dict: the row of `xtask eval
//! --json`'s `rows` (`samples`, `minADE_k`, `minFDE_k`, `MR_k`, `rmse_at_s`, `nll`,
//! `brier_minFDE`, per class ...) and `markdown`, the row as `xtask eval` prints it.

use nest_eval::report::{
    ReportRow, argoverse_json, argoverse_markdown, metrics_json, metrics_markdown,
};
use nest_eval::{ArgoverseConfig, Mode, PredictionRecord, Summary};
use numpy::{PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::dataset::{Dataset, to_python};
use crate::error::{eval_err, value_err};
use crate::predictor::Predictor;

/// The dict of one summary row (see the [module docs](self)).
fn summary_dict<'py>(
    py: Python<'py>,
    name: &str,
    summary: Summary,
    argoverse: bool,
) -> PyResult<Bound<'py, PyDict>> {
    let rows = [ReportRow::new(name, summary)];
    let json = metrics_json(&rows);
    let row = first_row(&json);
    let d = to_python(py, &row)?.cast_into::<PyDict>()?;
    d.set_item("markdown", metrics_markdown(&rows))?;
    if argoverse {
        d.set_item(
            "argoverse1",
            to_python(py, &first_row(&argoverse_json(&rows)))?,
        )?;
        d.set_item("argoverse1_markdown", argoverse_markdown(&rows))?;
    }
    Ok(d)
}

/// The one row of a `{"columns", "rows"}` table (an empty object if there is none).
fn first_row(table: &serde_json::Value) -> serde_json::Value {
    table
        .get("rows")
        .and_then(|r| r.as_array())
        .and_then(|a| a.first())
        .cloned()
        .unwrap_or_else(|| serde_json::json!({}))
}

/// The Argoverse 1 configuration of the arguments (`None` when off).
fn argoverse_config(
    argoverse: bool,
    argoverse_ks: &[usize],
    miss_threshold: f64,
) -> PyResult<Option<ArgoverseConfig>> {
    if !argoverse {
        return Ok(None);
    }
    ArgoverseConfig::new(argoverse_ks, miss_threshold)
        .map(Some)
        .map_err(eval_err)
}

fn f64_array<'py>(
    value: &'py Bound<'py, PyAny>,
    name: &str,
) -> PyResult<PyReadonlyArrayDyn<'py, f64>> {
    value.extract().map_err(|_| {
        value_err(format!(
            "{name} must be a numpy float64 array (use .astype(numpy.float64))"
        ))
    })
}

/// Scores world-frame predictions against world-frame ground truth, exactly as
/// `cargo xtask eval` scores (see the [module docs](self)). `ks`: the k of minADE_k / minFDE_k
/// / MR_k (the k most probable modes); `dt`: seconds per step (RMSE at 1..5 s); `classes`:
/// each sample's target class (per-class breakdown); `argoverse`: add the Argoverse 1
/// leaderboard metrics at `argoverse_ks` with the miss threshold (m).
///
/// Raises `ValueError` for arrays of the wrong dtype or shape, `nest_rs.EvalError` for values
/// that cannot be scored (probabilities outside [0, 1], non-finite positions ...).
#[pyfunction]
#[pyo3(signature = (modes, probs, gt, *, ks, dt, scales = None, classes = None, name = "model",
    argoverse = false, argoverse_ks = vec![1, 6], miss_threshold = 2.0))]
#[allow(clippy::too_many_arguments)]
pub fn metrics<'py>(
    py: Python<'py>,
    modes: &Bound<'py, PyAny>,
    probs: &Bound<'py, PyAny>,
    gt: &Bound<'py, PyAny>,
    ks: Vec<usize>,
    dt: f64,
    scales: Option<&Bound<'py, PyAny>>,
    classes: Option<Vec<String>>,
    name: &str,
    argoverse: bool,
    argoverse_ks: Vec<usize>,
    miss_threshold: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let m = f64_array(modes, "modes")?;
    let [b, k, tf, two] = m.shape()[..] else {
        return Err(value_err(format!(
            "modes must be [B, K, T_f, 2], has shape {:?}",
            m.shape()
        )));
    };
    if two != 2 {
        return Err(value_err(format!(
            "modes must be [B, K, T_f, 2], has shape {:?}",
            m.shape()
        )));
    }
    let p = f64_array(probs, "probs")?;
    if p.shape() != [b, k] {
        return Err(value_err(format!(
            "probs must be [B, K] = [{b}, {k}], has shape {:?}",
            p.shape()
        )));
    }
    let g = f64_array(gt, "gt")?;
    if g.shape() != [b, tf, 2] {
        return Err(value_err(format!(
            "gt must be [B, T_f, 2] = [{b}, {tf}, 2], has shape {:?}",
            g.shape()
        )));
    }
    let sc = match scales {
        Some(s) => {
            let s = f64_array(s, "scales")?;
            if s.shape() != [b, k, tf, 2] {
                return Err(value_err(format!(
                    "scales must be [B, K, T_f, 2], has shape {:?}",
                    s.shape()
                )));
            }
            Some(s.as_array().iter().copied().collect::<Vec<f64>>())
        }
        None => None,
    };
    if let Some(c) = &classes {
        if c.len() != b {
            return Err(value_err(format!(
                "classes has {} entries for B = {b}",
                c.len()
            )));
        }
    }
    let mv: Vec<f64> = m.as_array().iter().copied().collect();
    let pv: Vec<f64> = p.as_array().iter().copied().collect();
    let gv: Vec<f64> = g.as_array().iter().copied().collect();
    let av = argoverse_config(argoverse, &argoverse_ks, miss_threshold)?;
    let summary = py
        .detach(|| {
            let records: Vec<PredictionRecord> = (0..b)
                .map(|bi| {
                    let gt = (0..tf)
                        .map(|t| {
                            let (x, y) = (gv[(bi * tf + t) * 2], gv[(bi * tf + t) * 2 + 1]);
                            (!x.is_nan() && !y.is_nan()).then_some([x, y])
                        })
                        .collect();
                    let modes = (0..k)
                        .map(|ki| {
                            let o = (bi * k + ki) * tf * 2;
                            Mode {
                                prob: pv[bi * k + ki],
                                xy: (0..tf)
                                    .map(|t| [mv[o + 2 * t], mv[o + 2 * t + 1]])
                                    .collect(),
                                scale: sc.as_ref().map(|s| {
                                    (0..tf).map(|t| [s[o + 2 * t], s[o + 2 * t + 1]]).collect()
                                }),
                                generator: None,
                            }
                        })
                        .collect();
                    PredictionRecord {
                        sample_id: format!("{bi}"),
                        agent_id: String::new(),
                        class: classes.as_ref().map(|c| c[bi].clone()),
                        dt,
                        gt,
                        modes,
                        history: None,
                        agents: None,
                        hyperedges: None,
                        alpha: None,
                        beta: None,
                    }
                })
                .collect();
            nest_eval::summarise_records(&records, &ks, av.as_ref())
        })
        .map_err(eval_err)?;
    summary_dict(py, name, summary, argoverse)
}

/// Predicts every sample of `dataset` with `predictor` (`batch_size` at a time, in index
/// order) and scores it as `cargo xtask eval --checkpoint` does: minADE / minFDE / MR at
/// k = 1, 5 and K, RMSE at 1..5 s, NLL, brier-minFDE, and with `argoverse` the Argoverse 1
/// metrics. Returns the dict of [`metrics`].
///
/// Raises `nest_rs.EvalError` naming the sample that fails.
#[pyfunction]
#[pyo3(signature = (predictor, dataset, *, batch_size = 256, argoverse = false,
    argoverse_ks = vec![1, 6], miss_threshold = 2.0))]
pub fn evaluate<'py>(
    py: Python<'py>,
    predictor: &Predictor,
    dataset: &Dataset,
    batch_size: usize,
    argoverse: bool,
    argoverse_ks: Vec<usize>,
    miss_threshold: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let k = predictor.fast.modes();
    let mut ks = vec![1, 5.min(k), k];
    ks.dedup();
    let av = argoverse_config(argoverse, &argoverse_ks, miss_threshold)?;
    let samples = dataset.samples();
    let summary = py
        .detach(|| -> nest_eval::Result<Summary> {
            let records = nest_eval::predictor::predict_dataset_with(
                &predictor.fast,
                samples,
                batch_size,
                false,
            )?;
            nest_eval::summarise_records(&records, &ks, av.as_ref())
        })
        .map_err(eval_err)?;
    let name = nest_eval::Predictor::name(&predictor.fast);
    summary_dict(py, &name, summary, argoverse)
}
