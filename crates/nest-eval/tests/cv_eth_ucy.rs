//! The acceptance check of the evaluation issue: the constant-velocity baseline, run through
//! the `Predictor` interface on the bundled ETH/UCY zara1 test split and scored by nest-eval,
//! gives the ADE / FDE that `scripts/cv_eth_ucy.py` computes from the raw file alone
//! (`tests/golden/cv_zara1.json`).

#![allow(clippy::unwrap_used, clippy::expect_used)]

use nest_data::eth_ucy::{EthUcy, Fold, bundled_root};
use nest_data::{SampleSpec, Split};
use nest_eval::predictions::{score_text, write_predictions};
use nest_eval::predictor::predict_dataset;
use nest_eval::{Baseline, BaselinePredictor, ScoreOptions};

#[test]
fn constant_velocity_on_zara1_matches_the_independent_script() {
    let golden: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/golden/cv_zara1.json"
        ))
        .unwrap(),
    )
    .unwrap();
    let ds = EthUcy::load(
        &bundled_root(),
        Fold::Zara1,
        Split::Test,
        &SampleSpec::eth_ucy(),
    )
    .unwrap();
    let cv = BaselinePredictor {
        baseline: Baseline::ConstantVelocity,
        seed: 0,
    };
    let records = predict_dataset(&cv, &ds, 100).unwrap();
    assert_eq!(records.len() as u64, golden["samples"].as_u64().unwrap());

    // Through the file format, as `cargo xtask metrics` does.
    let path = std::env::temp_dir().join(format!("nest-cv-zara1-{}.jsonl", std::process::id()));
    write_predictions(&path, &records).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    let options = ScoreOptions {
        ks: vec![1],
        ..ScoreOptions::default()
    };
    let evaluation = score_text(&path, &text, &options).unwrap();
    let summary = serde_json::to_value(&evaluation.summary).unwrap();
    std::fs::remove_file(&path).ok();
    assert_eq!(summary["samples"].as_u64(), golden["samples"].as_u64());
    assert_eq!(summary["excluded"].as_u64(), Some(0));
    for key in ["minADE_1", "minFDE_1"] {
        let (ours, reference) = (
            summary[key].as_f64().unwrap(),
            golden[key].as_f64().unwrap(),
        );
        // Samples store target-frame coordinates as f32: about 1e-6 m per point.
        assert!(
            (ours - reference).abs() < 1e-5,
            "{key}: {ours} vs independent {reference}"
        );
    }
}
