//! `cargo xtask metrics`: score a predictions file (JSON Lines, see nest-eval's README).
//!
//! ```text
//! cargo xtask metrics --predictions preds.jsonl --k 1,5,10 --json summary.json
//! cargo xtask metrics --predictions preds.jsonl --baselines cv,ca,ctrv,mmcv --report out/
//! ```
//! prints the metrics table, the per-horizon RMSE table and the per-class breakdown, and writes
//! the summary `{"samples", "excluded", "minADE_k", "minFDE_k", "MR_k", ..., "rmse_at_s", "nll",
//! "brier_minFDE"}` with `--json`. `--baselines` also scores physics baselines on the same
//! samples (every line then needs a `history`); `--report DIR` writes `metrics.md`,
//! `metrics.json`, `rmse_horizon.md`, `rmse_horizon.json`, `rmse_horizon.png`,
//! `rmse_horizon.svg` and `evaluation.json` (every row with its class and step breakdowns).
//!
//! A line whose probabilities do not sum to 1 (within nest-eval's `PROB_SUM_TOLERANCE`) is an
//! error naming it, unless `--normalize` is given: then probabilities are normalised and the
//! report says how many lines needed it. For every `k` above some line's mode count the report
//! says how many lines were scored with fewer than `k` modes. Both are printed as notes and
//! written to `scoring.json` with `--report` (the `--json` summary keeps the devkit keys).

use std::path::{Path, PathBuf};

use anyhow::Context;
use nest_eval::baselines::{Baseline, History};
use nest_eval::plot::{HorizonSeries, plot_horizon};
use nest_eval::predictions::{
    PROB_SUM_TOLERANCE, ScoreOptions, ScoreReport, read_predictions, score_file_report,
};
use nest_eval::predictor::sample_seed;
use nest_eval::report::{
    ReportRow, horizon_json, horizon_markdown, metrics_json, metrics_markdown,
};
use nest_eval::{Accumulator, Evaluation};

/// Arguments of `cargo xtask metrics`.
#[derive(clap::Args)]
pub struct Args {
    /// The predictions file (JSON Lines).
    #[arg(long)]
    predictions: PathBuf,
    /// The k of minADE_k / minFDE_k / MR_k, comma separated.
    #[arg(long, value_delimiter = ',', default_value = "1,5,10")]
    k: Vec<usize>,
    /// Miss threshold in metres.
    #[arg(long, default_value_t = 2.0)]
    miss_threshold: f64,
    /// Horizons of the RMSE, seconds, comma separated.
    #[arg(long, value_delimiter = ',', default_value = "1,2,3,4,5")]
    rmse_seconds: Vec<f64>,
    /// Row label of the predictions (default: the file stem).
    #[arg(long)]
    name: Option<String>,
    /// Physics baselines to score on the same samples: cv, ca, ctrv, mmcv (needs `history`).
    #[arg(long, value_delimiter = ',')]
    baselines: Vec<String>,
    /// Seed of the sampling baselines (per sample: seed XOR the FNV-1a hash of its id, as in
    /// `cargo xtask baseline`).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Where to write the summary of the predictions file as JSON.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Directory for the Markdown / JSON tables and the per-horizon plot.
    #[arg(long)]
    report: Option<PathBuf>,
    /// Normalise each line's probabilities to sum to 1 (as the devkits do) instead of
    /// rejecting lines whose sum is off.
    #[arg(long)]
    normalize: bool,
}

impl Args {
    fn options(&self) -> ScoreOptions {
        ScoreOptions {
            ks: self.k.clone(),
            miss_threshold: self.miss_threshold,
            rmse_seconds: self.rmse_seconds.clone(),
            normalize: self.normalize,
        }
    }
}

/// The lines saying what the scoring did: normalised probabilities, `k` beyond mode counts.
fn scoring_notes(report: &ScoreReport) -> Vec<String> {
    let mut notes = Vec::new();
    if report.normalized > 0 {
        notes.push(format!(
            "--normalize: {} lines had probabilities summing to more than {PROB_SUM_TOLERANCE} \
             away from 1 and were normalised",
            report.normalized
        ));
    }
    let samples = report.evaluation.summary.samples + report.evaluation.summary.excluded;
    for &(k, fewer) in &report.fewer_modes_than_k {
        if fewer > 0 {
            notes.push(format!(
                "k = {k}: {fewer} of {samples} lines have fewer than {k} modes (scored with all \
                 of theirs): minADE_{k} / minFDE_{k} / MR_{k} of those lines are not best-of-{k}"
            ));
        }
    }
    notes
}

/// Scores `baseline` on every line of `path`, from each line's `history`.
fn score_baseline(
    path: &Path,
    baseline: Baseline,
    options: &ScoreOptions,
    seed: u64,
) -> anyhow::Result<Evaluation> {
    let records = read_predictions(path)?;
    let dt = records
        .first()
        .map(|(_, r)| r.dt)
        .context("no predictions")?;
    let mut acc = Accumulator::new(options.config(dt)?);
    for (line, r) in &records {
        let history = r.history.as_ref().with_context(|| {
            format!(
                "{}:{line}: --baselines needs a \"history\" on every line",
                path.display()
            )
        })?;
        let h = History::from_optional(history, r.dt)
            .with_context(|| format!("{}:{line}", path.display()))?;
        let modes = baseline
            .predict(&h, r.gt.len(), sample_seed(seed, &r.sample_id))
            .with_context(|| format!("{}:{line}: {}", path.display(), baseline.name()))?;
        acc.push_sample(r.class.as_deref(), &r.gt, &modes)?;
    }
    Ok(acc.evaluation())
}

fn write(path: &Path, text: &str) -> anyhow::Result<()> {
    std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))?;
    println!("wrote {}", path.display());
    Ok(())
}

/// Runs the task.
pub fn run(args: &Args) -> anyhow::Result<()> {
    let options = args.options();
    let scored = score_file_report(&args.predictions, &options)?;
    let notes = scoring_notes(&scored);
    let model = scored.evaluation.clone();
    let name = args.name.clone().unwrap_or_else(|| {
        args.predictions
            .file_stem()
            .map_or("predictions".into(), |s| s.to_string_lossy().into_owned())
    });
    let mut evaluations = vec![(name, model)];
    for b in &args.baselines {
        let baseline = Baseline::parse(b)?;
        let eval = score_baseline(&args.predictions, baseline, &options, args.seed)?;
        evaluations.push((baseline.name().to_string(), eval));
    }
    let rows: Vec<ReportRow> = evaluations
        .iter()
        .map(|(n, e)| ReportRow::new(n.clone(), e.summary.clone()))
        .collect();
    let (model_name, model) = &evaluations[0];
    println!(
        "{}: {} samples scored, {} excluded (no valid ground truth)\n",
        args.predictions.display(),
        model.summary.samples,
        model.summary.excluded
    );
    for note in &notes {
        println!("note: {note}");
    }
    if !notes.is_empty() {
        println!();
    }
    println!("{}", metrics_markdown(&rows));
    println!("RMSE (m) of the most probable mode\n");
    println!("{}", horizon_markdown(&rows, &args.rmse_seconds));
    if !model.by_class.is_empty() {
        let by_class: Vec<ReportRow> = model
            .by_class
            .iter()
            .map(|c| ReportRow::new(format!("{model_name} / {}", c.class), c.summary.clone()))
            .collect();
        println!("Per class\n\n{}", metrics_markdown(&by_class));
    }
    if let Some(path) = &args.json {
        write(
            path,
            &(serde_json::to_string_pretty(&model.summary)? + "\n"),
        )?;
    }
    if let Some(dir) = &args.report {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        write(&dir.join("metrics.md"), &metrics_markdown(&rows))?;
        write(
            &dir.join("metrics.json"),
            &(serde_json::to_string_pretty(&metrics_json(&rows))? + "\n"),
        )?;
        write(
            &dir.join("rmse_horizon.md"),
            &horizon_markdown(&rows, &args.rmse_seconds),
        )?;
        write(
            &dir.join("rmse_horizon.json"),
            &(serde_json::to_string_pretty(&horizon_json(&rows, &args.rmse_seconds))? + "\n"),
        )?;
        let all: serde_json::Map<String, serde_json::Value> = evaluations
            .iter()
            .map(|(n, e)| Ok((n.clone(), serde_json::to_value(e)?)))
            .collect::<Result<_, serde_json::Error>>()?;
        let scoring = serde_json::json!({
            "normalized": scored.normalized,
            "fewer_modes_than_k": scored.fewer_modes_than_k,
            "notes": notes,
        });
        write(
            &dir.join("scoring.json"),
            &(serde_json::to_string_pretty(&scoring)? + "\n"),
        )?;
        write(
            &dir.join("evaluation.json"),
            &(serde_json::to_string_pretty(&all)? + "\n"),
        )?;
        let series: Vec<HorizonSeries> = evaluations
            .iter()
            .map(|(n, e)| HorizonSeries::rmse(n.clone(), &e.per_step))
            .collect();
        let (png, svg) = (dir.join("rmse_horizon.png"), dir.join("rmse_horizon.svg"));
        plot_horizon(
            &series,
            "RMSE of the most probable mode",
            "RMSE (m)",
            Some(&png),
            Some(&svg),
        )?;
        println!("wrote {}\nwrote {}", png.display(), svg.display());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn golden() -> PathBuf {
        PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("../crates/nest-eval/tests/golden/predictions.jsonl")
    }

    fn args(predictions: PathBuf, json: Option<PathBuf>, report: Option<PathBuf>) -> Args {
        Args {
            predictions,
            k: vec![1, 3, 5, 10],
            miss_threshold: 2.0,
            rmse_seconds: vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0],
            name: None,
            baselines: vec![],
            seed: 0,
            json,
            report,
            normalize: false,
        }
    }

    /// The written JSON is the golden expectation of nest-eval's reference script (the devkit,
    /// the CS-LSTM transcription and SciPy), to 1e-6.
    #[test]
    fn writes_the_reference_summary() {
        let dir = std::env::temp_dir().join(format!("nest-xtask-metrics-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let out = dir.join("summary.json");
        run(&args(golden(), Some(out.clone()), Some(dir.join("report")))).unwrap();
        let ours: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
        let expected_path = golden().with_file_name("summary.json");
        let expected: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(expected_path).unwrap()).unwrap();
        let expected = &expected["overall"];
        let keys =
            |v: &serde_json::Value| v.as_object().unwrap().keys().cloned().collect::<Vec<_>>();
        assert_eq!(keys(&ours), keys(expected));
        for key in ["minADE_1", "minFDE_5", "MR_10", "nll", "brier_minFDE"] {
            let (a, b) = (ours[key].as_f64().unwrap(), expected[key].as_f64().unwrap());
            assert!((a - b).abs() < 1e-6, "{key}: {a} vs {b}");
        }
        assert!(ours["rmse_at_s"]["6"].is_null());
        for f in [
            "metrics.md",
            "metrics.json",
            "rmse_horizon.md",
            "rmse_horizon.png",
            "rmse_horizon.svg",
            "evaluation.json",
        ] {
            assert!(dir.join("report").join(f).exists(), "{f}");
        }
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn baselines_run_on_the_history_field() {
        let dir = std::env::temp_dir().join(format!("nest-xtask-metrics-b-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("p.jsonl");
        // A straight walk at 1 m/s along x: constant velocity is exact.
        let line = |i: usize, with_history: bool| {
            let hist: Vec<[f64; 2]> = (0..4).map(|t| [t as f64 * 0.5 + i as f64, 0.0]).collect();
            let gt: Vec<[f64; 2]> = (1..=6)
                .map(|t| [1.5 + t as f64 * 0.5 + i as f64, 0.0])
                .collect();
            let mut v = serde_json::json!({"sample_id": format!("s{i}"), "agent_id": "a",
                "dt": 0.5, "gt": gt, "modes": [{"prob": 1.0, "xy": gt}]});
            if with_history {
                v["history"] = serde_json::json!(hist);
            }
            v.to_string()
        };
        std::fs::write(&path, format!("{}\n{}\n", line(0, true), line(1, true))).unwrap();
        let mut a = args(path.clone(), None, None);
        a.baselines = vec!["cv".into(), "mmcv".into()];
        let eval = score_baseline(&path, Baseline::ConstantVelocity, &a.options(), 0).unwrap();
        assert!(eval.summary.at(1).unwrap().min_ade.unwrap() < 1e-12);
        run(&a).unwrap();
        std::fs::write(&path, format!("{}\n{}\n", line(0, true), line(1, false))).unwrap();
        let e = run(&a).unwrap_err().to_string();
        assert!(e.contains(":2: --baselines needs a \"history\""), "{e}");
        std::fs::remove_dir_all(&dir).ok();
    }

    /// Probabilities summing to 20 are refused naming the line unless --normalize is given;
    /// then the report says how many lines were normalised, and --k 50 on 20 modes says that
    /// every line has fewer than 50 modes.
    #[test]
    fn questionable_probabilities_and_k_are_reported() {
        let dir = std::env::temp_dir().join(format!("nest-xtask-metrics-q-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("p.jsonl");
        let modes: Vec<serde_json::Value> = (0..20)
            .map(|m| serde_json::json!({"prob": 1.0, "xy": [[0.0, m], [1.0, m]]}))
            .collect();
        let line = serde_json::json!({"sample_id": "s0", "agent_id": "a", "dt": 0.4,
            "gt": [[0.0, 0.0], [1.0, 0.0]], "modes": modes});
        std::fs::write(&path, format!("{line}\n")).unwrap();
        let mut a = args(path.clone(), None, Some(dir.join("report")));
        a.k = vec![1, 50];
        let e = run(&a).unwrap_err().to_string();
        assert!(
            e.contains("p.jsonl:1: the 20 mode probabilities sum to 20"),
            "{e}"
        );
        a.normalize = true;
        run(&a).unwrap();
        let scoring: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(dir.join("report").join("scoring.json")).unwrap(),
        )
        .unwrap();
        assert_eq!(scoring["normalized"], 1);
        assert_eq!(
            scoring["fewer_modes_than_k"],
            serde_json::json!([[1, 0], [50, 1]])
        );
        let notes = scoring["notes"].to_string();
        assert!(
            notes.contains("k = 50: 1 of 1 lines have fewer than 50 modes"),
            "{notes}"
        );
        std::fs::remove_dir_all(&dir).ok();
    }
}
