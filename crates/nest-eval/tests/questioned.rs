//! Scoring that questions its input: probabilities that do not sum to 1 are an error naming
//! the line unless normalisation is asked for (then counted), a `k` above a line's mode count
//! is counted per `k`, and an error raised inside a predictor names the sample.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;

use nest_data::eth_ucy::{EthUcy, Fold, bundled_root};
use nest_data::{Batch, SampleSpec, Split};
use nest_eval::metrics::Mode;
use nest_eval::predictions::{PROB_SUM_TOLERANCE, ScoreOptions, score_text_report};
use nest_eval::predictor::{Predictor, predict_dataset};
use nest_eval::{EvalError, Result};

/// A line with `modes` modes of probability `p` each.
fn line(id: usize, modes: usize, p: f64) -> String {
    let modes: Vec<serde_json::Value> = (0..modes)
        .map(|m| serde_json::json!({"prob": p, "xy": [[0.0, m as f64], [1.0, m as f64]]}))
        .collect();
    serde_json::json!({"sample_id": format!("s{id}"), "agent_id": "a", "dt": 0.4,
        "gt": [[0.0, 0.0], [1.0, 0.0]], "modes": modes})
    .to_string()
}

fn options(ks: &[usize], normalize: bool) -> ScoreOptions {
    ScoreOptions {
        ks: ks.to_vec(),
        normalize,
        ..ScoreOptions::default()
    }
}

#[test]
fn probabilities_summing_to_20_are_an_error_naming_the_line() {
    let text = [line(0, 20, 0.05), line(1, 20, 1.0)].join("\n");
    let err = score_text_report(Path::new("p.jsonl"), &text, &options(&[1], false)).unwrap_err();
    let msg = err.to_string();
    assert!(msg.starts_with("p.jsonl:2: "), "{msg}");
    assert!(msg.contains("sum to 20"), "{msg}");
    assert!(msg.contains("--normalize"), "{msg}");
    // Within the tolerance is accepted as it is.
    let close = line(0, 2, 0.5 + PROB_SUM_TOLERANCE / 4.0);
    let r = score_text_report(Path::new("p.jsonl"), &close, &options(&[1], false)).unwrap();
    assert_eq!(r.normalized, 0);
}

#[test]
fn normalize_divides_by_the_sum_and_counts_the_lines_that_needed_it() {
    let text = [line(0, 20, 0.05), line(1, 20, 1.0), line(2, 4, 0.5)].join("\n");
    let r = score_text_report(Path::new("p.jsonl"), &text, &options(&[1, 5], true)).unwrap();
    assert_eq!(r.normalized, 2);
    // The same metrics as the file with normalised probabilities.
    let fixed = [line(0, 20, 0.05), line(1, 20, 0.05), line(2, 4, 0.25)].join("\n");
    let reference =
        score_text_report(Path::new("q.jsonl"), &fixed, &options(&[1, 5], false)).unwrap();
    // (Σ of twenty 0.05 is 1 only to rounding: compare to 1e-12.)
    close(
        &serde_json::to_value(&r.evaluation).unwrap(),
        &serde_json::to_value(&reference.evaluation).unwrap(),
        "evaluation",
    );
}

fn close(a: &serde_json::Value, b: &serde_json::Value, at: &str) {
    use serde_json::Value;
    match (a, b) {
        (Value::Number(x), Value::Number(y)) => {
            let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
            assert!((x - y).abs() < 1e-12, "{at}: {x} vs {y}");
        }
        (Value::Array(x), Value::Array(y)) => {
            assert_eq!(x.len(), y.len(), "{at}");
            for (i, (x, y)) in x.iter().zip(y).enumerate() {
                close(x, y, &format!("{at}[{i}]"));
            }
        }
        (Value::Object(x), Value::Object(y)) => {
            assert_eq!(x.len(), y.len(), "{at}");
            for (k, v) in x {
                close(v, &y[k], &format!("{at}.{k}"));
            }
        }
        _ => assert_eq!(a, b, "{at}"),
    }
}

#[test]
fn k_above_the_mode_count_is_counted_per_k() {
    let text = [line(0, 20, 0.05), line(1, 20, 0.05), line(2, 6, 1.0 / 6.0)].join("\n");
    let r = score_text_report(
        Path::new("p.jsonl"),
        &text,
        &options(&[1, 6, 20, 50], false),
    )
    .unwrap();
    assert_eq!(r.fewer_modes_than_k, vec![(1, 0), (6, 0), (20, 1), (50, 3)]);
}

/// Fails on every batch holding the sample `bad`.
struct FailsOn {
    bad: String,
}

impl Predictor for FailsOn {
    fn name(&self) -> String {
        "fails-on".into()
    }

    fn predict(&self, batch: &Batch) -> Result<Vec<Vec<Mode>>> {
        if batch.sample_ids.contains(&self.bad) {
            return Err(EvalError::Invalid(
                "score at index 0 is not finite (NaN)".into(),
            ));
        }
        Ok(batch
            .sample_ids
            .iter()
            .map(|_| {
                vec![Mode {
                    prob: 1.0,
                    xy: vec![[0.0, 0.0]; 12],
                    scale: None,
                    generator: None,
                }]
            })
            .collect())
    }
}

#[test]
fn an_error_inside_the_predictor_names_the_sample() {
    let ds = EthUcy::load(
        &bundled_root(),
        Fold::Zara1,
        Split::Test,
        &SampleSpec::eth_ucy(),
    )
    .unwrap();
    let bad = nest_data::Dataset::get(&ds, 70).unwrap().id;
    let err = predict_dataset(&FailsOn { bad: bad.clone() }, &ds, 64).unwrap_err();
    match &err {
        EvalError::Sample { sample, file, .. } => {
            assert_eq!(sample, &bad);
            assert!(file.ends_with("crowds_zara01.txt"), "{file}");
        }
        other => panic!("expected a sample error, got {other:?}"),
    }
    let msg = err.to_string();
    assert!(msg.contains(&format!("sample {bad}")), "{msg}");
    assert!(msg.contains("score at index 0 is not finite"), "{msg}");
}
