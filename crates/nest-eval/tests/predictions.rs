//! The predictions file: malformed lines are named, inconsistent files rejected, scoring is
//! bit-identical for any thread count, and the summary has exactly the documented keys.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};

use nest_eval::accumulate::{Accumulator, MetricsConfig, Summary};
use nest_eval::metrics::{Mode, SampleMetrics};
use nest_eval::predictions::{
    PredictionRecord, ScoreOptions, read_predictions, score_file, score_text, write_predictions,
};
use proptest::prelude::*;

fn golden() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/golden/predictions.jsonl")
}

const GOOD: &str = r#"{"sample_id": "s", "agent_id": "a", "dt": 0.5, "gt": [[0, 0], [1, 0]], "modes": [{"prob": 1.0, "xy": [[0, 0], [1, 1]]}]}"#;

fn error_of(text: &str) -> String {
    score_text(Path::new("preds.jsonl"), text, &ScoreOptions::default())
        .unwrap_err()
        .to_string()
}

#[test]
fn malformed_lines_are_named_with_what_is_wrong() {
    let cases = [
        ("{not json", "bad JSON"),
        (
            r#"{"sample_id": "s", "agent_id": "b", "dt": 0.5, "gt": [[0, 0], [1, 0]], "modes": [{"prob": 1.0, "xy": [[0, NaN], [1, 1]]}]}"#,
            "NaN",
        ),
        (
            r#"{"sample_id": "s", "agent_id": "b", "dt": 0.5, "gt": [[0, 0], [1, 0]], "modes": [{"prob": 1.0, "xy": [[0, 0]]}]}"#,
            "mode 0 has 1 points but gt has 2 steps",
        ),
        (
            r#"{"sample_id": "s", "agent_id": "b", "dt": 0.5, "gt": [[0, 0], [1, 0]], "modes": [{"prob": -0.5, "xy": [[0, 0], [1, 1]]}]}"#,
            "prob -0.5 is negative",
        ),
        (
            r#"{"sample_id": "s", "agent_id": "b", "dt": 0.5, "gt": [[0, 0], [1, 0]], "modes": []}"#,
            "no modes",
        ),
        (
            r#"{"sample_id": "s", "agent_id": "b", "dt": 0.5, "gt": [[0, 0], [1, 0]], "modes": [{"prob": 1.0, "xy": [[0, 0], [1, 1]], "scales": [[1, 1], [1, 1]]}]}"#,
            "unknown field `scales`",
        ),
        (
            r#"{"sample_id": "s", "agent_id": "b", "gt": [[0, 0], [1, 0]], "modes": [{"prob": 1.0, "xy": [[0, 0], [1, 1]]}]}"#,
            "missing field `dt`",
        ),
        (
            r#"{"sample_id": "s", "agent_id": "b", "dt": 0.5, "gt": [[0, 0], [1, 0]], "modes": [{"prob": 1.0, "xy": [[0, 0], [1, 1]], "scale": [[1, 1], [1, -1]]}]}"#,
            "scale[1]",
        ),
    ];
    for (line, message) in cases {
        let text = format!("{GOOD}\n\n{line}\n");
        let e = error_of(&text);
        assert!(e.starts_with("preds.jsonl:3: "), "{e}");
        assert!(e.contains(message), "{e} should mention {message:?}");
    }
}

#[test]
fn inconsistent_files_are_rejected() {
    let other_dt = GOOD.replace("\"a\", \"dt\": 0.5", "\"b\", \"dt\": 0.4");
    assert!(error_of(&format!("{GOOD}\n{other_dt}")).contains("preds.jsonl:2: dt 0.4 differs"));
    let e = error_of(&format!("{GOOD}\n{GOOD}"));
    assert!(
        e.contains("preds.jsonl:2: duplicate") && e.contains("first on line 1"),
        "{e}"
    );
    let scaled = GOOD
        .replace("\"a\"", "\"b\"")
        .replace("[1, 1]]}", "[1, 1]], \"scale\": [[1, 1], [1, 1]]}");
    let e = error_of(&format!("{GOOD}\n{scaled}"));
    assert!(e.contains("scales on line 2 but not on line 1"), "{e}");
    assert!(error_of("\n\n").contains("no samples in the file"));
    let missing = score_file("/nonexistent/preds.jsonl", &ScoreOptions::default()).unwrap_err();
    assert!(missing.to_string().contains("/nonexistent/preds.jsonl"));
}

#[test]
fn the_summary_has_exactly_the_documented_keys() {
    let eval = score_text(Path::new("p"), GOOD, &ScoreOptions::default()).unwrap();
    let json = serde_json::to_string(&eval.summary).unwrap();
    // One sample, gt (0,0),(1,0), prediction (0,0),(1,1): ADE 0.5, FDE 1, max 1 (< 2 m).
    assert_eq!(
        json,
        r#"{"samples":1,"excluded":0,"minADE_1":0.5,"minFDE_1":1.0,"MR_1":0.0,"minADE_5":0.5,"minFDE_5":1.0,"MR_5":0.0,"minADE_10":0.5,"minFDE_10":1.0,"MR_10":0.0,"rmse_at_s":{"1":1.0,"2":null,"3":null,"4":null,"5":null},"nll":null,"brier_minFDE":1.0}"#
    );
    let back: Summary = serde_json::from_str(&json).unwrap();
    assert_eq!(back, eval.summary);
}

#[test]
fn samples_without_valid_ground_truth_are_excluded_and_counted() {
    let none = GOOD
        .replace("\"a\"", "\"b\"")
        .replace("\"gt\": [[0, 0], [1, 0]]", "\"gt\": [null, null]");
    let eval = score_text(
        Path::new("p"),
        &format!("{GOOD}\n{none}"),
        &ScoreOptions::default(),
    )
    .unwrap();
    assert_eq!((eval.summary.samples, eval.summary.excluded), (1, 1));
    assert_eq!(eval.summary.at(1).unwrap().min_ade, Some(0.5));
}

#[test]
fn scoring_is_bit_identical_for_any_thread_count() {
    let options = ScoreOptions::default();
    let reference = serde_json::to_string(&score_file(golden(), &options).unwrap()).unwrap();
    for threads in [1, 2, 3, 8] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        for _ in 0..2 {
            let eval = pool.install(|| score_file(golden(), &options)).unwrap();
            assert_eq!(
                serde_json::to_string(&eval).unwrap(),
                reference,
                "{threads} threads"
            );
        }
    }
}

#[test]
fn records_round_trip_through_the_writer() {
    let records: Vec<PredictionRecord> = read_predictions(golden())
        .unwrap()
        .into_iter()
        .map(|(_, r)| r)
        .take(20)
        .collect();
    let dir = std::env::temp_dir().join(format!("nest-eval-rt-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("p.jsonl");
    write_predictions(&path, &records).unwrap();
    let back: Vec<PredictionRecord> = read_predictions(&path)
        .unwrap()
        .into_iter()
        .map(|(_, r)| r)
        .collect();
    assert_eq!(back, records);
    std::fs::remove_dir_all(&dir).unwrap();
}

fn sample_strategy() -> impl Strategy<Value = (Vec<Option<[f64; 2]>>, Vec<Mode>)> {
    (1usize..6, 1usize..5).prop_flat_map(|(t, m)| {
        (
            prop::collection::vec(
                prop::option::weighted(0.8, prop::array::uniform2(-50.0..50.0)),
                t,
            ),
            prop::collection::vec(
                (
                    0.0f64..1.0,
                    prop::collection::vec(prop::array::uniform2(-50.0..50.0), t),
                ),
                m,
            ),
        )
            .prop_map(|(gt, modes)| {
                let modes = modes
                    .into_iter()
                    .map(|(p, xy)| Mode::new(p.max(1e-3), xy))
                    .collect();
                (gt, modes)
            })
    })
}

proptest! {
    #[test]
    fn merging_shards_in_any_order_gives_the_same_bits(
        samples in prop::collection::vec(sample_strategy(), 1..40),
        split in 0usize..40,
    ) {
        let config = MetricsConfig::new(&[1, 2, 6], 0.5).unwrap();
        let mut whole = Accumulator::new(config.clone());
        let (mut a, mut b) = (Accumulator::new(config.clone()), Accumulator::new(config.clone()));
        for (i, (gt, modes)) in samples.iter().enumerate() {
            let class = ["car", "ped"][i % 2];
            whole.push_sample(Some(class), gt, modes).unwrap();
            let shard = if i < split { &mut a } else { &mut b };
            shard.push_sample(Some(class), gt, modes).unwrap();
        }
        let mut ab = a.clone();
        ab.merge(&b).unwrap();
        let mut ba = b.clone();
        ba.merge(&a).unwrap();
        let bits = |acc: &Accumulator| serde_json::to_string(&acc.evaluation()).unwrap();
        prop_assert_eq!(bits(&ab), bits(&whole));
        prop_assert_eq!(bits(&ba), bits(&whole));
    }

    #[test]
    fn more_modes_never_hurt(sample in sample_strategy()) {
        let (gt, modes) = sample;
        if let Some(s) = SampleMetrics::compute(&gt, &modes).unwrap() {
            for k in 1..modes.len() {
                prop_assert!(s.min_ade(k + 1) <= s.min_ade(k));
                prop_assert!(s.min_fde(k + 1) <= s.min_fde(k));
                // A miss with k + 1 modes is a miss with k.
                prop_assert!(!s.miss(k + 1, 2.0) || s.miss(k, 2.0));
            }
            prop_assert!(s.min_fde(modes.len()) <= s.brier_min_fde());
        }
    }
}
