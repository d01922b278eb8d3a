//! Reports: the Markdown / JSON tables and the per-horizon plot (PNG and SVG, bundled font).

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::PathBuf;

use nest_eval::baselines::{Baseline, History};
use nest_eval::plot::{HorizonSeries, plot_horizon};
use nest_eval::predictions::{ScoreOptions, read_predictions, score_file};
use nest_eval::report::{
    ReportRow, horizon_json, horizon_markdown, metrics_json, metrics_markdown,
};
use nest_eval::{Accumulator, Evaluation};

fn golden() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/golden/predictions.jsonl")
}

/// The golden file's model, and constant velocity run on a synthetic history ending at each
/// sample's first ground-truth point (the fixture has no history field).
fn evaluations() -> Vec<(String, Evaluation)> {
    let options = ScoreOptions::default();
    let model = score_file(golden(), &options).unwrap();
    let mut cv = Accumulator::new(options.config(0.5).unwrap());
    for (_, r) in read_predictions(golden()).unwrap() {
        let Some(first) = r.gt.iter().flatten().next() else {
            continue;
        };
        let h = History::new(&[[first[0] - 1.0, first[1]], *first], &[true, true], r.dt).unwrap();
        let modes = Baseline::ConstantVelocity
            .predict(&h, r.gt.len(), 0)
            .unwrap();
        cv.push_sample(r.class.as_deref(), &r.gt, &modes).unwrap();
    }
    vec![("model".into(), model), ("cv".into(), cv.evaluation())]
}

#[test]
fn tables_have_a_row_per_model_and_a_column_per_metric() {
    let rows: Vec<ReportRow> = evaluations()
        .into_iter()
        .map(|(n, e)| ReportRow::new(n, e.summary))
        .collect();
    let md = metrics_markdown(&rows);
    let lines: Vec<&str> = md.lines().collect();
    assert_eq!(lines.len(), 4);
    assert!(lines[0].starts_with("| Model | samples | minADE_1 | minFDE_1 | MR_1 | minADE_5"));
    assert!(lines[0].ends_with("| NLL | brier-minFDE |"));
    assert!(lines[2].starts_with("| model | "));
    assert!(
        lines[3].starts_with("| cv | ") && lines[3].contains(" - |"),
        "{md}"
    );
    let json = metrics_json(&rows);
    assert_eq!(json["rows"][0]["name"], "model");
    assert!(json["rows"][1]["NLL"].is_null());
    let m = rows[0].summary.at(1).unwrap().min_ade.unwrap();
    assert!((json["rows"][0]["minADE_1"].as_f64().unwrap() - m).abs() < 1e-15);

    let seconds = [1.0, 2.0, 3.0, 4.0, 5.0];
    let h = horizon_markdown(&rows, &seconds);
    assert!(
        h.starts_with("| Model | 1 s | 2 s | 3 s | 4 s | 5 s |\n"),
        "{h}"
    );
    // The model beats the crude CV at every horizon: its row holds the bold cells.
    assert_eq!(h.lines().nth(2).unwrap().matches("**").count(), 10, "{h}");
    let hj = horizon_json(&rows, &seconds);
    assert_eq!(hj["rows"][1]["rmse"].as_array().unwrap().len(), 5);
}

#[test]
fn the_horizon_plot_renders_png_and_svg() {
    let dir = std::env::temp_dir().join(format!("nest-eval-plot-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let series: Vec<HorizonSeries> = evaluations()
        .iter()
        .map(|(n, e)| HorizonSeries::rmse(n.clone(), &e.per_step))
        .collect();
    assert_eq!(series[0].points.len(), 10);
    let (png, svg) = (dir.join("rmse.png"), dir.join("rmse.svg"));
    plot_horizon(
        &series,
        "RMSE per horizon",
        "RMSE (m)",
        Some(&png),
        Some(&svg),
    )
    .unwrap();
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[1..4], b"PNG");
    assert!(bytes.len() > 10_000);
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(text.contains("RMSE per horizon") && text.contains("prediction horizon (s)"));
    if let Ok(keep) = std::env::var("NEST_EVAL_PLOT_DIR") {
        std::fs::copy(&png, PathBuf::from(&keep).join("rmse.png")).unwrap();
        std::fs::copy(&svg, PathBuf::from(&keep).join("rmse.svg")).unwrap();
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
