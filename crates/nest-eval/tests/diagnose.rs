//! `diagnose` against an independent NumPy / networkx computation on hand-designed records
//! (`scripts/diagnose_reference.py` → `tests/golden/diagnose_*.{jsonl,json}`), and the
//! kinematic checks on hand-computed paths.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use nest_eval::diagnose::{DiagnoseOptions, HypergraphReport, Kinematics, diagnose, limits};
use nest_eval::predictions::read_predictions;
use serde_json::Value;

fn golden() -> (Vec<nest_eval::PredictionRecord>, Value) {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/golden/");
    let records = read_predictions(format!("{dir}diagnose_records.jsonl"))
        .unwrap()
        .into_iter()
        .map(|(_, r)| r)
        .collect();
    let reference = serde_json::from_str(
        &std::fs::read_to_string(format!("{dir}diagnose_reference.json")).unwrap(),
    )
    .unwrap();
    (records, reference)
}

fn close(got: f64, expected: &Value, what: &str) {
    let e = expected.as_f64().unwrap();
    assert!(
        (got - e).abs() <= 1e-9 * e.abs().max(1.0),
        "{what}: {got} vs {e}"
    );
}

fn check_hypergraph(h: &HypergraphReport, r: &Value) {
    assert_eq!(h.samples as u64, r["samples"].as_u64().unwrap());
    close(
        h.size_fraction.mean,
        &r["size_fraction_mean"],
        "size fraction mean",
    );
    for (got, i) in [
        (h.size_fraction.p5, 0),
        (h.size_fraction.p50, 1),
        (h.size_fraction.p95, 2),
    ] {
        close(got, &r["size_fraction_pct"][i], "size fraction percentile");
    }
    close(h.distinct.mean, &r["distinct_mean"], "distinct hyperedges");
    assert_eq!(h.memberships, r["memberships"].as_u64().unwrap());
    assert_eq!(
        h.shortcut_memberships,
        r["shortcut_memberships"].as_u64().unwrap()
    );
    close(h.clustering.mean, &r["c_mean"], "C mean");
    for (d, key) in [
        (&h.clustering, "c_pct"),
        (&h.alpha, "alpha_pct"),
        (&h.beta, "beta_pct"),
    ] {
        close(d.p5, &r[key][0], key);
        close(d.p50, &r[key][1], key);
        close(d.p95, &r[key][2], key);
    }
    close(h.alpha.std, &r["alpha_std"], "alpha std");
    close(
        h.alpha_sample_mean.std,
        &r["alpha_sample_mean_std"],
        "alpha sample-mean std",
    );
    assert_eq!(
        h.clique.samples as u64,
        r["clique_samples"].as_u64().unwrap()
    );
    close(h.clique.density.mean, &r["density_mean"], "clique density");
    close(
        h.clique.clustering.mean,
        &r["clustering_mean"],
        "clique clustering",
    );
    close(
        h.clique.path_length.mean,
        &r["path_length_mean"],
        "clique path length",
    );
}

#[test]
fn hypergraph_statistics_equal_numpy_and_networkx() {
    let (records, reference) = golden();
    let d = diagnose(&records, &DiagnoseOptions::default()).unwrap();
    check_hypergraph(d.hypergraph.as_ref().unwrap(), &reference["hypergraph"]);
    check_hypergraph(
        d.hypergraph_min_agents.as_ref().unwrap(),
        &reference["hypergraph_min_agents_6"],
    );
}

#[test]
fn mode_statistics_equal_numpy() {
    let (records, reference) = golden();
    let r = &reference["modes"];
    let m = diagnose(&records, &DiagnoseOptions::default())
        .unwrap()
        .modes;
    let wins: Vec<u64> = m.generators.iter().map(|g| g.ade_wins).collect();
    let expected: Vec<u64> = r["ade_wins"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap())
        .collect();
    assert_eq!(wins, expected);
    let fde: Vec<u64> = m.generators.iter().map(|g| g.fde_wins).collect();
    let expected: Vec<u64> = r["fde_wins"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap())
        .collect();
    assert_eq!(fde, expected);
    // Generator 3 zig-zags: dead and every mode implausible.
    assert!(m.dead.contains(&3));
    assert_eq!(m.generators[3].implausible_share, 1.0);
    assert_eq!(
        m.implausible_modes,
        r["implausible_modes"].as_u64().unwrap()
    );
    assert_eq!(m.modes, r["modes"].as_u64().unwrap());
    close(
        m.implausible_prob_mass,
        &r["implausible_prob_mass"],
        "implausible mass",
    );
    close(
        m.smoothness_modes,
        &r["smoothness_modes"],
        "smoothness of modes",
    );
    close(
        m.smoothness_top,
        &r["smoothness_top"],
        "smoothness of the top mode",
    );
    close(
        m.smoothness_gt,
        &r["smoothness_gt"],
        "smoothness of the ground truth",
    );
    close(m.metrics.min_ade.unwrap(), &r["min_ade"], "minADE");
    close(m.metrics.min_fde.unwrap(), &r["min_fde"], "minFDE");
    close(
        m.metrics.plausible_min_ade.unwrap(),
        &r["plausible_min_ade"],
        "plausible minADE",
    );
    close(
        m.metrics.plausible_min_fde.unwrap(),
        &r["plausible_min_fde"],
        "plausible minFDE",
    );
}

#[test]
fn kinematics_of_hand_computed_paths() {
    // 1 m per 0.5 s along x, then a step of (1, 1): speeds 2, 2, sqrt(2)/0.5.
    let path = [
        Some([0.0, 0.0]),
        Some([1.0, 0.0]),
        Some([2.0, 0.0]),
        Some([3.0, 1.0]),
    ];
    let k = Kinematics::of(&path, 0.5);
    assert!((k.max_speed - 2f64.sqrt() / 0.5).abs() < 1e-12);
    // Δv = (2, 2) - (2, 0) = (0, 2) m/s over 0.5 s.
    assert!((k.max_accel - 4.0).abs() < 1e-12);
    // Second differences: 0 and ‖(0, 1)‖ = 1.
    assert_eq!(k.triples, 2);
    assert!((k.second_difference_sum - 1.0).abs() < 1e-12);
    // A gap breaks the chain: no step across it.
    let gap = [Some([0.0, 0.0]), None, Some([10.0, 0.0]), Some([10.5, 0.0])];
    let k = Kinematics::of(&gap, 0.5);
    assert_eq!((k.max_speed, k.triples), (1.0, 0));
    let walker = limits(Some("pedestrian"));
    assert_eq!((walker.max_speed, walker.max_accel), (5.0, 8.0));
    assert_eq!(limits(Some("vehicle")).max_speed, 60.0);
    assert_eq!(limits(None).class, "other");
}

#[test]
fn empty_input_is_an_error() {
    assert!(diagnose(&[], &DiagnoseOptions::default()).is_err());
}

/// A 10 Hz vehicle at 10 m/s along x whose tracked positions carry an alternating 6 cm
/// lateral noise (as real tracks do): at every step that noise alone is a change of velocity
/// of 2.4 m/s in 0.1 s, 24 m/s², so the ground truth breaks the 10 m/s² limit; checked every
/// 0.5 s (5 steps, noise ±0.24 m/s) it is 0.96 m/s². The noise-free mode is implausible at
/// every step (its first step from the noisy present) and plausible at 0.5 s; a mode
/// turning at a constant lateral 15 m/s² is implausible at both.
#[test]
fn the_limit_interval_sees_through_tracking_noise() {
    let noisy = |t: i64| Some([t as f64, if t % 2 == 0 { 0.06 } else { -0.06 }]);
    let history: Vec<_> = (-19..=0).map(noisy).collect();
    let gt: Vec<_> = (1..=30).map(noisy).collect();
    let clean = nest_eval::Mode::new(0.5, (1..=30).map(|t| [t as f64, 0.0]).collect());
    let turning = nest_eval::Mode::new(
        0.5,
        (1..=30)
            .map(|t| {
                let s = t as f64 * 0.1;
                [t as f64, 0.06 + 0.5 * 15.0 * s * s]
            })
            .collect(),
    );
    let record = nest_eval::PredictionRecord {
        sample_id: "s".into(),
        agent_id: "a".into(),
        class: Some("vehicle".into()),
        dt: 0.1,
        gt,
        modes: vec![clean, turning],
        history: Some(history),
        agents: None,
        hyperedges: None,
        alpha: None,
        beta: None,
    };
    let every_step = diagnose(std::slice::from_ref(&record), &DiagnoseOptions::default())
        .unwrap()
        .modes;
    assert_eq!(
        (every_step.gt_implausible, every_step.implausible_modes),
        (1, 2)
    );
    assert!(
        (every_step.gt_max_accel - 24.0).abs() < 1e-9,
        "{}",
        every_step.gt_max_accel
    );
    assert_eq!(every_step.limit_interval_s, 0.0);
    let options = DiagnoseOptions {
        limit_interval_s: 0.5,
        ..DiagnoseOptions::default()
    };
    let coarse = diagnose(&[record], &options).unwrap().modes;
    assert_eq!((coarse.gt_implausible, coarse.implausible_modes), (0, 1));
    assert!(
        (coarse.gt_max_accel - 0.96).abs() < 1e-9,
        "{}",
        coarse.gt_max_accel
    );
    assert_eq!(coarse.generators[0].implausible_share, 0.0);
    assert_eq!(coarse.generators[1].implausible_share, 1.0);
    // Smoothness stays at full resolution.
    assert_eq!(coarse.smoothness_gt, every_step.smoothness_gt);
    assert_eq!(nest_eval::diagnose::limit_stride(0.1, 0.5), 5);
    assert_eq!(nest_eval::diagnose::limit_stride(0.4, 0.5), 1);
    assert_eq!(nest_eval::diagnose::limit_stride(0.4, 0.0), 1);
}
