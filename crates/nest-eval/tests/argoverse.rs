//! The Argoverse 1 leaderboard metrics against golden vectors from an independent NumPy
//! implementation of argoverse-api's `eval_forecasting.py` (`scripts/argoverse_reference.py`):
//! hand-designed cases (ties in probability and in FDE, a mode of best ADE but not best FDE, k
//! above the number of modes, unnormalised probabilities, an FDE of exactly 2 m, a winning
//! zero-probability mode, masked ground truth) and seeded random ones, per sample and through
//! the [`Accumulator`].

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::PathBuf;

use nest_eval::accumulate::{Accumulator, ArgoverseConfig, MetricsConfig, Summary};
use nest_eval::metrics::{Mode, SampleMetrics};
use serde::Deserialize;

const TOL: f64 = 1e-12;

#[derive(Deserialize)]
struct Case {
    name: String,
    gt: Vec<Option<[f64; 2]>>,
    modes: Vec<Mode>,
    ks: Vec<usize>,
    mode: Vec<usize>,
    prob: Vec<f64>,
    #[serde(rename = "minADE")]
    min_ade: Vec<f64>,
    #[serde(rename = "minFDE")]
    min_fde: Vec<f64>,
    miss: Vec<bool>,
    #[serde(rename = "brier_minFDE")]
    brier: Vec<f64>,
}

#[derive(Deserialize)]
struct Golden {
    miss_threshold: f64,
    cases: Vec<Case>,
    summary: serde_json::Map<String, serde_json::Value>,
}

fn golden() -> Golden {
    let path =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/golden/argoverse1_metrics.json");
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn close(ours: f64, theirs: f64, what: &str) {
    assert!(
        (ours - theirs).abs() <= TOL * theirs.abs().max(1.0),
        "{what}: ours {ours} vs argoverse-api's {theirs}"
    );
}

#[test]
fn per_sample_metrics_match_argoverse_api() {
    let g = golden();
    assert_eq!(g.miss_threshold, 2.0);
    assert!(g.cases.len() >= 20);
    for c in &g.cases {
        let s = SampleMetrics::compute(&c.gt, &c.modes).unwrap().unwrap();
        for (i, &k) in c.ks.iter().enumerate() {
            let what = format!("{} k={k}", c.name);
            let choice = s.argoverse_choice(k);
            assert_eq!(choice.mode, c.mode[i], "{what}: chosen mode");
            close(choice.prob, c.prob[i], &format!("{what}: renormalised p"));
            close(
                s.argoverse_min_ade(k),
                c.min_ade[i],
                &format!("{what}: minADE"),
            );
            close(
                s.argoverse_min_fde(k),
                c.min_fde[i],
                &format!("{what}: minFDE"),
            );
            assert_eq!(
                s.argoverse_miss(k, g.miss_threshold),
                c.miss[i],
                "{what}: miss"
            );
            close(
                s.argoverse_brier_min_fde(k),
                c.brier[i],
                &format!("{what}: brier-minFDE"),
            );
        }
    }
}

/// The cases exercise what they are named for (so the golden file keeps testing them).
#[test]
fn the_hand_designed_cases_differ_from_the_devkit_where_designed() {
    let g = golden();
    let case = |name: &str| g.cases.iter().find(|c| c.name == name).unwrap();
    let metrics = |c: &Case| SampleMetrics::compute(&c.gt, &c.modes).unwrap().unwrap();
    // Best ADE is not best FDE: Argoverse's minADE_2 is above the devkit's.
    let c = case("best_ade_is_not_best_fde");
    let s = metrics(c);
    assert!(s.argoverse_min_ade(2) > s.min_ade(2) + 1.0);
    assert_eq!(c.min_ade[1], 2.125);
    // A tie in probability: Argoverse keeps mode 0 at k = 1, the devkit mode 1.
    let c = case("tie_in_probability");
    assert_eq!(c.mode[0], 0);
    assert_eq!(metrics(c).order[0], 1);
    // A tie in FDE: the earlier-ranked mode (2) wins, not the one of lower ADE (1).
    let c = case("tie_in_fde");
    assert_eq!(c.mode[2], 2);
    assert_eq!(c.min_ade[2], 1.75);
    // An FDE of exactly 2 m is no miss for Argoverse, a miss for the devkit (max error >= 2).
    let s = metrics(case("fde_of_exactly_2m_is_not_a_miss"));
    assert!(!s.argoverse_miss(1, 2.0));
    assert!(s.miss(1, 2.0));
    // Unnormalised probabilities (sum 0.45) renormalised over the kept modes.
    let c = case("unnormalised_probabilities");
    close(c.prob[3], 0.05 / 0.45, "renormalised over all four");
}

#[test]
fn the_accumulator_matches_the_reference_means() {
    let g = golden();
    let config = MetricsConfig::new(&[1, 6], 0.1)
        .unwrap()
        .with_argoverse(ArgoverseConfig::leaderboard());
    let mut acc = Accumulator::new(config.clone());
    // Two halves merged, as the threaded drivers do.
    let mut other = Accumulator::new(config);
    for (i, c) in g.cases.iter().enumerate() {
        let target = if i % 2 == 0 { &mut acc } else { &mut other };
        target
            .push_sample(Some("vehicle"), &c.gt, &c.modes)
            .unwrap();
    }
    acc.merge(&other).unwrap();
    let summary = acc.summary();
    let av = summary.argoverse.as_ref().unwrap();
    assert_eq!(av.miss_threshold, 2.0);
    for k in [1, 6] {
        let a = av.at(k).unwrap();
        let want = |key: &str| g.summary[&format!("{key}_{k}")].as_f64().unwrap();
        close(a.min_ade.unwrap(), want("minADE"), &format!("minADE_{k}"));
        close(a.min_fde.unwrap(), want("minFDE"), &format!("minFDE_{k}"));
        close(a.miss_rate.unwrap(), want("MR"), &format!("MR_{k}"));
        close(
            a.brier_min_fde.unwrap(),
            want("brier-minFDE"),
            &format!("brier-minFDE_{k}"),
        );
    }
    // The per-class breakdown carries them too, and the JSON round trip keeps them.
    let classes = acc.class_summaries();
    assert_eq!(classes[0].summary.argoverse, summary.argoverse);
    let text = serde_json::to_string(&summary).unwrap();
    assert!(text.contains("\"argoverse1\":{\"miss_threshold\":2.0,\"minADE_1\""));
    let back: Summary = serde_json::from_str(&text).unwrap();
    assert_eq!(back, summary);
}

#[test]
fn without_argoverse_the_summary_json_has_no_argoverse_key() {
    let mut acc = Accumulator::new(MetricsConfig::new(&[1], 0.1).unwrap());
    acc.push_sample(
        None,
        &[Some([0.0, 0.0])],
        &[Mode::new(1.0, vec![[1.0, 0.0]])],
    )
    .unwrap();
    let summary = acc.summary();
    assert!(summary.argoverse.is_none());
    let text = serde_json::to_string(&summary).unwrap();
    assert!(!text.contains("argoverse"), "{text}");
}

#[test]
fn argoverse_config_rejects_bad_values() {
    assert!(ArgoverseConfig::new(&[], 2.0).is_err());
    assert!(ArgoverseConfig::new(&[0, 6], 2.0).is_err());
    assert!(ArgoverseConfig::new(&[6], 0.0).is_err());
    assert!(ArgoverseConfig::new(&[6], f64::NAN).is_err());
    let c = ArgoverseConfig::new(&[6, 1, 6], 3.0).unwrap();
    assert_eq!(c.ks, [1, 6]);
}

/// The Argoverse table: minADE / minFDE / MR per k, brier-minFDE for k > 1 only, the same
/// numbers as the summary, `-` / `null` for a row without them.
#[test]
fn the_argoverse_table_shows_the_summary() {
    use nest_eval::report::{ReportRow, argoverse_json, argoverse_markdown};
    let g = golden();
    let config = MetricsConfig::new(&[1], 0.1)
        .unwrap()
        .with_argoverse(ArgoverseConfig::leaderboard());
    let mut acc = Accumulator::new(config);
    for c in &g.cases {
        acc.push_sample(None, &c.gt, &c.modes).unwrap();
    }
    let mut plain = Accumulator::new(MetricsConfig::new(&[1], 0.1).unwrap());
    plain
        .push_sample(None, &g.cases[0].gt, &g.cases[0].modes)
        .unwrap();
    let rows = [
        ReportRow::new("model", acc.summary()),
        ReportRow::new("other", plain.summary()),
    ];
    let md = argoverse_markdown(&rows);
    let header = md.lines().next().unwrap();
    assert_eq!(
        header,
        "| Model | samples | minADE_1 | minFDE_1 | MR_1 | minADE_6 | minFDE_6 | MR_6 | brier-minFDE_6 |"
    );
    let want = |key: &str| g.summary[key].as_f64().unwrap();
    let line = md.lines().nth(2).unwrap();
    assert!(
        line.contains(&format!("{:.3}", want("brier-minFDE_6"))),
        "{line}"
    );
    assert!(
        md.lines()
            .nth(3)
            .unwrap()
            .ends_with("| - | - | - | - | - | - | - |")
    );
    let json = argoverse_json(&rows);
    let row = &json["rows"][0];
    close(
        row["minADE_6"].as_f64().unwrap(),
        want("minADE_6"),
        "json minADE_6",
    );
    close(row["MR_1"].as_f64().unwrap(), want("MR_1"), "json MR_1");
    assert_eq!(row["miss_threshold"], 2.0);
    assert!(json["rows"][1]["minADE_6"].is_null());
}
