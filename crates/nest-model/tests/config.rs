//! `NestConfig`: JSON round trip, defaults, presets, validation naming the field, and the
//! ablation switches of the paper's table.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use nest_data::SampleSpec;
use nest_model::{Ablation, ModelError, NestConfig};

#[test]
fn json_round_trip_is_identity() {
    for cfg in [
        NestConfig::default(),
        NestConfig::eth_ucy(),
        NestConfig::nuscenes(),
        NestConfig::argoverse2(),
        NestConfig {
            ablation: Ablation::PairwiseGraph,
            tau: 0.25,
            ..NestConfig::highway()
        },
        NestConfig {
            input_scale: Some([10.0, 10.0, 10.0, 10.0, 1.0, 1.0, 1.0, 1.0]),
            ..NestConfig::highway()
        },
    ] {
        let json = cfg.to_json().unwrap();
        assert_eq!(NestConfig::from_json(&json).unwrap(), cfg, "{json}");
    }
}

#[test]
fn missing_fields_take_their_defaults() {
    let cfg = NestConfig::from_json(r#"{"modes": 6, "ablation": "single_mode"}"#).unwrap();
    assert_eq!(cfg.modes, 6);
    assert_eq!(cfg.ablation, Ablation::SingleMode);
    assert_eq!(cfg.hidden, NestConfig::default().hidden);
    assert_eq!(NestConfig::from_json("{}").unwrap(), NestConfig::default());
    // An unset `input_scale` is not written, so older readers (and the files of checkpoints
    // made before the field) see the same JSON.
    assert!(
        !NestConfig::highway()
            .to_json()
            .unwrap()
            .contains("input_scale")
    );
}

#[test]
fn unknown_fields_and_bad_json_are_config_errors() {
    for text in [r#"{"hiden": 3}"#, "not json", r#"{"ablation": "G"}"#] {
        match NestConfig::from_json(text) {
            Err(ModelError::Config { field: "json", .. }) => {}
            other => panic!("{text}: {other:?}"),
        }
    }
}

#[test]
fn presets_match_the_protocols() {
    let e = NestConfig::eth_ucy();
    assert_eq!((e.modes, e.t_h, e.t_f), (20, 8, 12));
    let n = NestConfig::nuscenes();
    assert_eq!((n.modes, n.t_h, n.t_f), (10, 5, 12));
    let h = NestConfig::highway();
    assert_eq!((h.modes, h.t_h, h.t_f), (6, 16, 25));
    let a = NestConfig::argoverse2();
    assert_eq!((a.modes, a.t_h, a.t_f), (6, 50, 60));
    // Each preset reads its dataset protocol's windows (nest-data's specs, written from the
    // protocols independently of these presets).
    for (cfg, spec) in [
        (&e, SampleSpec::eth_ucy()),
        (&n, SampleSpec::nuscenes()),
        (&h, SampleSpec::highd()),
        (&h, SampleSpec::ngsim()),
        (&a, SampleSpec::av2()),
    ] {
        let s = cfg.sample_spec(&spec).unwrap();
        assert_eq!((s.history, s.future), (spec.history, spec.future));
        assert!(s.max_agents <= spec.max_agents);
    }
    assert!(e.sample_spec(&SampleSpec::highd()).is_err());
    for cfg in [e, n, h, a, NestConfig::default()] {
        cfg.validate().unwrap();
    }
}

#[test]
fn validate_names_the_offending_field() {
    let base = NestConfig::default();
    let cases: Vec<(NestConfig, &str)> = vec![
        (
            NestConfig {
                hidden: 0,
                ..base.clone()
            },
            "hidden",
        ),
        (
            NestConfig {
                hidden: 63,
                heads: 1,
                ..base.clone()
            },
            "hidden",
        ),
        (
            NestConfig {
                heads: 3,
                ..base.clone()
            },
            "heads",
        ),
        (
            NestConfig {
                heads: 0,
                ..base.clone()
            },
            "heads",
        ),
        (
            NestConfig {
                encoder_layers: 0,
                ..base.clone()
            },
            "encoder_layers",
        ),
        (
            NestConfig {
                modes: 0,
                ..base.clone()
            },
            "modes",
        ),
        (
            NestConfig {
                hyperedges: 0,
                ..base.clone()
            },
            "hyperedges",
        ),
        (
            NestConfig {
                pooling_iterations: 0,
                ..base.clone()
            },
            "pooling_iterations",
        ),
        (
            NestConfig {
                t_h: 0,
                ..base.clone()
            },
            "t_h",
        ),
        (
            NestConfig {
                t_f: 0,
                ..base.clone()
            },
            "t_f",
        ),
        (
            NestConfig {
                lane_points: 0,
                ..base.clone()
            },
            "lane_points",
        ),
        (
            NestConfig {
                tau: 0.0,
                ..base.clone()
            },
            "tau",
        ),
        (
            NestConfig {
                tau: f64::NAN,
                ..base.clone()
            },
            "tau",
        ),
        (
            NestConfig {
                min_scale: -1.0,
                ..base.clone()
            },
            "min_scale",
        ),
        (
            NestConfig {
                fixed_alpha: 1.5,
                ..base.clone()
            },
            "fixed_alpha",
        ),
        (
            NestConfig {
                fixed_beta: -0.1,
                ..base.clone()
            },
            "fixed_beta",
        ),
        (
            NestConfig {
                alpha_slope_floor: 0.3,
                ..base.clone()
            },
            "alpha_slope_floor",
        ),
        (
            NestConfig {
                alpha_slope_floor: -0.01,
                ..base.clone()
            },
            "alpha_slope_floor",
        ),
        (
            NestConfig {
                input_scale: Some([10.0, 10.0, 10.0, 10.0, 1.0, 0.0, 1.0, 1.0]),
                ..base.clone()
            },
            "input_scale",
        ),
        (
            NestConfig {
                input_scale: Some([10.0, f64::NAN, 10.0, 10.0, 1.0, 1.0, 1.0, 1.0]),
                ..base.clone()
            },
            "input_scale",
        ),
    ];
    for (cfg, expected) in cases {
        match cfg.validate() {
            Err(ModelError::Config { field, reason }) => {
                assert_eq!(field, expected, "{reason}");
                let msg = ModelError::Config { field, reason }.to_string();
                assert!(msg.contains(expected), "{msg}");
            }
            other => panic!("{expected}: {other:?}"),
        }
    }
}

#[test]
fn ablation_switches_follow_the_paper_table() {
    // Rows of the table: neuromodulator, small-world, hypergraph, context fusion, multi-modal.
    let table = [
        ('A', [false, true, true, true, true]),
        ('B', [false, false, true, true, true]),
        ('C', [false, false, false, true, true]),
        ('D', [true, true, true, false, true]),
        ('E', [true, true, true, true, false]),
        ('F', [true, true, true, true, true]),
    ];
    for (letter, row) in table {
        let a = Ablation::from_letter(letter).unwrap();
        assert_eq!(a.letter(), letter);
        assert_eq!(Ablation::from_letter(letter.to_ascii_lowercase()), Some(a));
        let got = [
            a.uses_neuromodulator(),
            a.uses_small_world(),
            a.uses_hypergraph(),
            a.uses_context_fusion(),
            a.multi_modal(),
        ];
        assert_eq!(got, row, "method {letter}");
    }
    assert_eq!(Ablation::from_letter('G'), None);
    assert_eq!(Ablation::default(), Ablation::Full);
    let single = NestConfig {
        ablation: Ablation::SingleMode,
        ..NestConfig::eth_ucy()
    };
    assert_eq!(single.predictor_modes(), 1);
    assert_eq!(NestConfig::eth_ucy().predictor_modes(), 20);
}
