//! Golden vectors from the reference implementations (`scripts/golden.py`):
//! nuscenes-devkit's MinADEK / MinFDEK / MissRateTopK per sample (ties, masks, a miss at
//! exactly 2 m), SciPy's Laplace-mixture NLL and a NumPy brier-minFDE per sample, and the
//! score of a whole predictions file against the devkit + RowMean, a NumPy transcription of the
//! CS-LSTM RMSE evaluation and SciPy, overall and per class.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::PathBuf;

use nest_eval::accumulate::Summary;
use nest_eval::metrics::{Mode, SampleMetrics, rank_modes};
use nest_eval::predictions::{ScoreOptions, score_file};
use serde::Deserialize;
use serde_json::Value;

const TOL: f64 = 1e-6;

fn golden(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/golden")
        .join(name)
}

#[derive(Deserialize)]
struct Case {
    name: String,
    gt: Vec<Option<[f64; 2]>>,
    modes: Vec<Mode>,
    ks: Vec<usize>,
    order: Vec<usize>,
    #[serde(rename = "minADE")]
    min_ade: Vec<f64>,
    #[serde(rename = "minFDE")]
    min_fde: Vec<f64>,
    /// The devkit's per-sample miss flags (booleans).
    miss: Vec<bool>,
    #[serde(rename = "brier_minFDE")]
    brier: f64,
    nll: Option<f64>,
}

#[derive(Deserialize)]
struct Golden {
    tolerance: f64,
    cases: Vec<Case>,
}

/// Largest deviation seen, printed with `--nocapture`.
fn dev(max: &mut f64, ours: f64, theirs: f64, what: &str) {
    let d = (ours - theirs).abs();
    assert!(
        d <= TOL,
        "{what}: ours {ours} vs reference {theirs} (|d| = {d:e})"
    );
    *max = max.max(d);
}

#[test]
fn per_sample_metrics_match_nuscenes_devkit() {
    let g: Golden =
        serde_json::from_str(&std::fs::read_to_string(golden("nuscenes.json")).unwrap()).unwrap();
    assert_eq!(g.tolerance, 2.0);
    assert!(g.cases.len() >= 10);
    let mut max = 0.0f64;
    let mut tie_cases = 0;
    for c in &g.cases {
        let probs: Vec<f64> = c.modes.iter().map(|m| m.prob).collect();
        if c.modes.len() <= 16 {
            // The devkit's order (portable numpy) is ours, ties included.
            assert_eq!(rank_modes(&probs), c.order, "{}: rank order", c.name);
        }
        let mut sorted = probs.clone();
        sorted.sort_by(f64::total_cmp);
        if sorted.windows(2).any(|w| w[0] == w[1]) {
            tie_cases += 1;
        }
        let s = SampleMetrics::compute(&c.gt, &c.modes).unwrap().unwrap();
        for (i, &k) in c.ks.iter().enumerate() {
            let what = format!("{} k={k}", c.name);
            dev(
                &mut max,
                s.min_ade(k),
                c.min_ade[i],
                &format!("{what} minADE"),
            );
            dev(
                &mut max,
                s.min_fde(k),
                c.min_fde[i],
                &format!("{what} minFDE"),
            );
            assert_eq!(s.miss(k, g.tolerance), c.miss[i], "{what} miss");
        }
        dev(
            &mut max,
            s.brier_min_fde(),
            c.brier,
            &format!("{} brier", c.name),
        );
        match (s.nll, c.nll) {
            (Some(ours), Some(theirs)) => dev(&mut max, ours, theirs, &format!("{} nll", c.name)),
            (None, None) => {}
            (ours, theirs) => panic!("{}: nll {ours:?} vs {theirs:?}", c.name),
        }
    }
    assert!(tie_cases >= 5, "the golden file must exercise ties");
    println!("per-sample golden: max |deviation| = {max:e}");
}

#[test]
fn the_tie_cases_depend_on_the_tie_order() {
    // Guard against vacuous tie cases: ranking ties the other way (index ascending) must change
    // at least one devkit number, otherwise the tie test above could not fail.
    let g: Golden =
        serde_json::from_str(&std::fs::read_to_string(golden("nuscenes.json")).unwrap()).unwrap();
    let mut changed = 0;
    for c in g.cases.iter().filter(|c| c.modes.len() <= 16) {
        let mut other = c.modes.clone();
        other.reverse(); // reversing the modes flips the order among ties only
        let s = SampleMetrics::compute(&c.gt, &other).unwrap().unwrap();
        for (i, &k) in c.ks.iter().enumerate() {
            if (s.min_ade(k) - c.min_ade[i]).abs() > TOL {
                changed += 1;
            }
        }
    }
    assert!(changed > 0);
}

fn assert_summary(ours: &Value, theirs: &Value, what: &str, max: &mut f64) {
    let (o, t) = (ours.as_object().unwrap(), theirs.as_object().unwrap());
    let keys = |m: &serde_json::Map<String, Value>| m.keys().cloned().collect::<Vec<_>>();
    assert_eq!(keys(o), keys(t), "{what}: the summary keys, in order");
    for (key, tv) in t {
        let ov = &o[key];
        match (ov, tv) {
            (Value::Object(_), Value::Object(_)) => {
                assert_summary(ov, tv, &format!("{what}.{key}"), max)
            }
            (Value::Null, Value::Null) => {}
            (Value::Number(a), Value::Number(b)) => dev(
                max,
                a.as_f64().unwrap(),
                b.as_f64().unwrap(),
                &format!("{what}.{key}"),
            ),
            _ => panic!("{what}.{key}: ours {ov} vs reference {tv}"),
        }
    }
}

#[test]
fn scoring_a_file_matches_devkit_cslstm_and_scipy() {
    let expected: Value =
        serde_json::from_str(&std::fs::read_to_string(golden("summary.json")).unwrap()).unwrap();
    let ks: Vec<usize> = serde_json::from_value(expected["ks"].clone()).unwrap();
    let seconds: Vec<f64> = serde_json::from_value(expected["rmse_seconds"].clone()).unwrap();
    let options = ScoreOptions {
        ks,
        miss_threshold: 2.0,
        rmse_seconds: seconds,
        normalize: false,
    };
    let eval = score_file(golden("predictions.jsonl"), &options).unwrap();
    let mut max = 0.0f64;
    let ours = serde_json::to_value(&eval.summary).unwrap();
    assert_summary(&ours, &expected["overall"], "overall", &mut max);
    let classes = expected["by_class"].as_object().unwrap();
    assert_eq!(eval.by_class.len(), classes.len());
    for c in &eval.by_class {
        let ours = serde_json::to_value(&c.summary).unwrap();
        assert_summary(&ours, &classes[&c.class], &c.class, &mut max);
    }
    // The fixture exercises exclusion, the horizon beyond the data and the NLL.
    assert!(eval.summary.excluded > 0);
    assert_eq!(eval.summary.rmse_at_s.last().unwrap().rmse, None);
    assert!(eval.summary.nll.is_some());
    // The summary reads back.
    let back: Summary = serde_json::from_value(ours).unwrap();
    assert_eq!(back.samples, eval.summary.samples);
    println!("file golden: max |deviation| = {max:e}");
}
