//! Result tables: models and baselines as rows, metrics as columns, in Markdown and JSON.
//!
//! * [`metrics_markdown`] / [`metrics_json`]: one row per model, columns `minADE_k`,
//!   `minFDE_k`, `MR_k` for every k any row has, then `NLL` and `brier-minFDE`.
//! * [`argoverse_markdown`] / [`argoverse_json`]: the Argoverse 1 leaderboard columns
//!   (argoverse-api semantics, [`crate::metrics`]) of rows whose summaries carry them:
//!   `minADE_k`, `minFDE_k`, `MR_k` for every k, and `brier-minFDE_k` for every k > 1 (at k = 1
//!   the renormalised probability is 1, so it equals `minFDE_1`).
//! * [`horizon_markdown`] / [`horizon_json`]: the RMSE (m) of the most probable mode at
//!   1, 2, 3, 4, 5 s, laid out like the MoCAD / highD tables of the NEST paper (rows models,
//!   columns horizons, the best value of each column in bold).
//!
//! Missing values print as `-` (Markdown) and `null` (JSON); numbers with 3 decimals (2 for the
//! RMSE, as in the paper).

use serde_json::{Map, Value, json};

use crate::accumulate::Summary;

/// One row: a model or baseline and its summary.
#[derive(Debug, Clone, PartialEq)]
pub struct ReportRow {
    /// Row label.
    pub name: String,
    /// Its metrics.
    pub summary: Summary,
}

impl ReportRow {
    /// A row.
    pub fn new(name: impl Into<String>, summary: Summary) -> Self {
        Self {
            name: name.into(),
            summary,
        }
    }
}

/// Reads one metric of a summary.
type Getter = Box<dyn Fn(&Summary) -> Option<f64>>;

/// The metric columns of `rows`: `(label, getter)` in table order.
fn columns(rows: &[ReportRow]) -> Vec<(String, Getter)> {
    let mut ks: Vec<usize> = rows
        .iter()
        .flat_map(|r| r.summary.at_k.iter().map(|a| a.k))
        .collect();
    ks.sort_unstable();
    ks.dedup();
    let mut cols: Vec<(String, Getter)> = Vec::new();
    for &k in &ks {
        cols.push((
            format!("minADE_{k}"),
            Box::new(move |s: &Summary| s.at(k).and_then(|a| a.min_ade)),
        ));
        cols.push((
            format!("minFDE_{k}"),
            Box::new(move |s: &Summary| s.at(k).and_then(|a| a.min_fde)),
        ));
        cols.push((
            format!("MR_{k}"),
            Box::new(move |s: &Summary| s.at(k).and_then(|a| a.miss_rate)),
        ));
    }
    cols.push(("NLL".into(), Box::new(|s: &Summary| s.nll)));
    cols.push((
        "brier-minFDE".into(),
        Box::new(|s: &Summary| s.brier_min_fde),
    ));
    cols
}

/// The Argoverse 1 columns of `rows` (module docs), in table order.
fn argoverse_columns(rows: &[ReportRow]) -> Vec<(String, Getter)> {
    let mut ks: Vec<usize> = rows
        .iter()
        .filter_map(|r| r.summary.argoverse.as_ref())
        .flat_map(|a| a.at_k.iter().map(|a| a.k))
        .collect();
    ks.sort_unstable();
    ks.dedup();
    let at = |s: &Summary, k: usize| s.argoverse.as_ref().and_then(|a| a.at(k)).copied();
    let mut cols: Vec<(String, Getter)> = Vec::new();
    for &k in &ks {
        cols.push((
            format!("minADE_{k}"),
            Box::new(move |s: &Summary| at(s, k).and_then(|a| a.min_ade)),
        ));
        cols.push((
            format!("minFDE_{k}"),
            Box::new(move |s: &Summary| at(s, k).and_then(|a| a.min_fde)),
        ));
        cols.push((
            format!("MR_{k}"),
            Box::new(move |s: &Summary| at(s, k).and_then(|a| a.miss_rate)),
        ));
    }
    for &k in ks.iter().filter(|&&k| k > 1) {
        cols.push((
            format!("brier-minFDE_{k}"),
            Box::new(move |s: &Summary| at(s, k).and_then(|a| a.brier_min_fde)),
        ));
    }
    cols
}

fn cell(v: Option<f64>, decimals: usize) -> String {
    v.map_or_else(|| "-".into(), |v| format!("{v:.decimals$}"))
}

fn markdown(header: &[String], body: &[Vec<String>]) -> String {
    let mut out = format!("| {} |\n", header.join(" | "));
    out.push_str(&format!(
        "|{}\n",
        header
            .iter()
            .enumerate()
            .map(|(i, _)| if i == 0 { " --- |" } else { " ---: |" })
            .collect::<String>()
    ));
    for row in body {
        out.push_str(&format!("| {} |\n", row.join(" | ")));
    }
    out
}

/// The metrics table in Markdown (first columns: model, samples).
pub fn metrics_markdown(rows: &[ReportRow]) -> String {
    table_markdown(rows, &columns(rows))
}

fn table_markdown(rows: &[ReportRow], cols: &[(String, Getter)]) -> String {
    let mut header = vec!["Model".to_string(), "samples".to_string()];
    header.extend(cols.iter().map(|(l, _)| l.clone()));
    let body: Vec<Vec<String>> = rows
        .iter()
        .map(|r| {
            let mut line = vec![r.name.clone(), r.summary.samples.to_string()];
            line.extend(cols.iter().map(|(_, f)| cell(f(&r.summary), 3)));
            line
        })
        .collect();
    markdown(&header, &body)
}

/// The Argoverse 1 table in Markdown (first columns: model, samples; the columns of the
/// module docs; `-` for a row without them).
pub fn argoverse_markdown(rows: &[ReportRow]) -> String {
    table_markdown(rows, &argoverse_columns(rows))
}

/// The Argoverse 1 table as JSON, in [`metrics_json`]'s layout, plus `"miss_threshold"` per
/// row (`null` for a row without the Argoverse metrics).
pub fn argoverse_json(rows: &[ReportRow]) -> Value {
    let mut value = table_json(rows, &argoverse_columns(rows));
    if let Some(Value::Array(body)) = value.get_mut("rows") {
        for (row, r) in body.iter_mut().zip(rows) {
            if let Value::Object(m) = row {
                m.insert(
                    "miss_threshold".into(),
                    json!(r.summary.argoverse.as_ref().map(|a| a.miss_threshold)),
                );
            }
        }
    }
    value
}

/// The metrics table as JSON: `{"columns": [..], "rows": [{"name", "samples", "excluded",
/// <column>: value or null}]}`.
pub fn metrics_json(rows: &[ReportRow]) -> Value {
    table_json(rows, &columns(rows))
}

fn table_json(rows: &[ReportRow], cols: &[(String, Getter)]) -> Value {
    let body: Vec<Value> = rows
        .iter()
        .map(|r| {
            let mut m = Map::new();
            m.insert("name".into(), json!(r.name));
            m.insert("samples".into(), json!(r.summary.samples));
            m.insert("excluded".into(), json!(r.summary.excluded));
            for (label, f) in cols {
                m.insert(label.clone(), json!(f(&r.summary)));
            }
            Value::Object(m)
        })
        .collect();
    json!({
        "columns": cols.iter().map(|(l, _)| l.clone()).collect::<Vec<_>>(),
        "rows": body,
    })
}

fn rmse_at(s: &Summary, seconds: f64) -> Option<f64> {
    s.rmse_at_s
        .iter()
        .find(|r| (r.seconds - seconds).abs() < 1e-9)
        .and_then(|r| r.rmse)
}

/// The per-horizon RMSE table in Markdown: rows models, columns `seconds` ("1 s" ...), the
/// lowest RMSE of each column in bold.
pub fn horizon_markdown(rows: &[ReportRow], seconds: &[f64]) -> String {
    let mut header = vec!["Model".to_string()];
    header.extend(seconds.iter().map(|s| format!("{s} s")));
    let best: Vec<Option<f64>> = seconds
        .iter()
        .map(|&s| {
            rows.iter()
                .filter_map(|r| rmse_at(&r.summary, s))
                .fold(None, |b: Option<f64>, v| Some(b.map_or(v, |b| b.min(v))))
        })
        .collect();
    let body: Vec<Vec<String>> = rows
        .iter()
        .map(|r| {
            let mut line = vec![r.name.clone()];
            for (i, &s) in seconds.iter().enumerate() {
                let v = rmse_at(&r.summary, s);
                let text = cell(v, 2);
                line.push(if v.is_some() && v == best[i] {
                    format!("**{text}**")
                } else {
                    text
                });
            }
            line
        })
        .collect();
    markdown(&header, &body)
}

/// The per-horizon RMSE table as JSON: `{"seconds": [..], "rows": [{"name", "rmse": [..]}]}`.
pub fn horizon_json(rows: &[ReportRow], seconds: &[f64]) -> Value {
    json!({
        "seconds": seconds,
        "rows": rows.iter().map(|r| json!({
            "name": r.name,
            "rmse": seconds.iter().map(|&s| rmse_at(&r.summary, s)).collect::<Vec<_>>(),
        })).collect::<Vec<_>>(),
    })
}
