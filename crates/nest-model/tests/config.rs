//! `NestConfig`: JSON round trip, defaults, presets, validation naming the field, format 1
//! (the checkpoints before issue 29) folded into this schema with its removed options refused,
//! and the ablation switches of the paper's table.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use nest_data::SampleSpec;
use nest_model::{
    Ablation, Clustering, ClusteringScore, ModelError, NestConfig, SizePrior, SizeTarget,
};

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
            clustering: Clustering::Prototypes {
                score: ClusteringScore::CentredCosine { temperature: 0.07 },
            },
            size_prior: Some(SizePrior {
                weight: 0.5,
                target: SizeTarget::Fraction(0.3),
            }),
            ..NestConfig::highway()
        },
        NestConfig {
            clustering: Clustering::Prototypes {
                score: ClusteringScore::SigmoidDot,
            },
            size_prior: None,
            ..NestConfig::eth_ucy()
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
}

/// The JSON of the folded fields, as the settings files in `weights/` write it.
#[test]
fn folded_fields_have_the_documented_json() {
    let json = serde_json::to_value(NestConfig::eth_ucy()).unwrap();
    assert_eq!(
        json["clustering"],
        serde_json::json!({"anchored": {"sigma": 10.0}})
    );
    assert_eq!(
        json["size_prior"],
        serde_json::json!({"weight": 1.0, "target": {"members": 3.0}})
    );
    let cosine = NestConfig {
        clustering: Clustering::Prototypes {
            score: ClusteringScore::Cosine { temperature: 0.25 },
        },
        size_prior: None,
        ..NestConfig::default()
    };
    let json = serde_json::to_value(&cosine).unwrap();
    assert_eq!(
        json["clustering"],
        serde_json::json!({"prototypes": {"score": {"cosine": {"temperature": 0.25}}}})
    );
    assert!(json["size_prior"].is_null());
    // A parameter of another variant is refused, not ignored.
    for text in [
        r#"{"clustering": {"anchored": {"sigma": 5.0, "score": "sigmoid_dot"}}}"#,
        r#"{"clustering": {"prototypes": {"score": "sigmoid_dot", "sigma": 5.0}}}"#,
        r#"{"clustering": {"prototypes": {"score": {"sigmoid_dot": {"temperature": 1.0}}}}}"#,
        r#"{"size_prior": {"weight": 1.0, "target": {"members": 3.0, "fraction": 0.3}}}"#,
    ] {
        match NestConfig::from_json(text) {
            Err(ModelError::Config { field: "json", .. }) => {}
            other => panic!("{text}: {other:?}"),
        }
    }
}

/// Format 1 folds into this schema by hand-worked cases: each variant's own parameters are
/// kept, those of the other variant and `size_prior_density` under `size_prior_members` are
/// dropped, an absent field takes format 1's default, and a zero size-prior weight is no prior.
#[test]
fn format_1_folds_into_the_variants() {
    let v1 = |text: &str| NestConfig::from_v1_json(text).unwrap();
    let anchored = v1(
        r#"{"clustering": "anchored", "clustering_score": "centred_cosine",
        "clustering_temperature": 0.07, "anchor_sigma": 5.0, "size_prior_weight": 1.0,
        "size_prior_density": 0.3, "size_prior_members": 3.0}"#,
    );
    assert_eq!(anchored.clustering, Clustering::Anchored { sigma: 5.0 });
    assert_eq!(
        anchored.size_prior,
        Some(SizePrior {
            weight: 1.0,
            target: SizeTarget::Members(3.0)
        })
    );
    assert_eq!(
        v1(r#"{"clustering": "anchored"}"#).clustering,
        Clustering::Anchored { sigma: 10.0 }
    );
    let cosine = v1(r#"{"clustering_score": "cosine", "anchor_sigma": 5.0,
        "size_prior_weight": 2.0, "size_prior_density": 0.4}"#);
    assert_eq!(
        cosine.clustering,
        Clustering::Prototypes {
            score: ClusteringScore::Cosine { temperature: 0.25 }
        }
    );
    assert_eq!(
        cosine.size_prior,
        Some(SizePrior {
            weight: 2.0,
            target: SizeTarget::Fraction(0.4)
        })
    );
    let plain = v1("{}");
    assert_eq!(
        plain.clustering,
        Clustering::Prototypes {
            score: ClusteringScore::SigmoidDot
        }
    );
    assert_eq!(plain.size_prior, None);
    assert_eq!(v1(r#"{"size_prior_members": 3.0}"#).size_prior, None);
    // A format-1 text folds to what this schema writes back, and reads again unchanged.
    let again = NestConfig::from_json(&anchored.to_json().unwrap()).unwrap();
    assert_eq!(again, anchored);
}

/// The experiment options that issue 29 removed are refused by name when a format-1 file sets
/// them; their unset values (`null`, a `false` `co_member_gradient`) read as before.
#[test]
fn format_1_refuses_the_removed_options_by_name() {
    for (text, field) in [
        (
            r#"{"input_scale": [1, 1, 1, 1, 1, 1, 1, 1]}"#,
            "input_scale",
        ),
        (r#"{"wta_capacity": 1.5}"#, "wta_capacity"),
        (r#"{"counterfactual_weight": 1.0}"#, "counterfactual_weight"),
        (
            r#"{"counterfactual_margin": 0.02}"#,
            "counterfactual_margin",
        ),
        (r#"{"co_member_gradient": true}"#, "co_member_gradient"),
        (r#"{"overlap_prior_weight": 1.0}"#, "overlap_prior_weight"),
    ] {
        match NestConfig::from_v1_json(text) {
            Err(ModelError::Config { field: f, reason }) => {
                assert_eq!(f, field, "{text}");
                assert!(reason.contains("4cad1b4"), "{reason}");
            }
            other => panic!("{text}: {other:?}"),
        }
    }
    for text in [
        r#"{"co_member_gradient": false}"#,
        r#"{"wta_capacity": null, "overlap_prior_weight": null}"#,
    ] {
        assert_eq!(
            NestConfig::from_v1_json(text).unwrap(),
            NestConfig::from_v1_json("{}").unwrap()
        );
    }
    // This schema does not know them at all.
    assert!(NestConfig::from_json(r#"{"wta_capacity": 1.5}"#).is_err());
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
                clustering: Clustering::Anchored { sigma: f64::NAN },
                ..base.clone()
            },
            "clustering",
        ),
        (
            NestConfig {
                size_prior: Some(SizePrior {
                    weight: 0.0,
                    target: SizeTarget::Members(3.0),
                }),
                ..base.clone()
            },
            "size_prior",
        ),
        (
            NestConfig {
                mode_target: nest_model::ModeTarget::Distance { temperature: 0.0 },
                ..base.clone()
            },
            "mode_target",
        ),
        (
            NestConfig {
                central_mode_weight: -0.5,
                ..base.clone()
            },
            "central_mode_weight",
        ),
        (
            NestConfig {
                central_mode_weight: f64::INFINITY,
                ..base.clone()
            },
            "central_mode_weight",
        ),
        (
            NestConfig {
                central_mode_mass: 1.5,
                ..base.clone()
            },
            "central_mode_mass",
        ),
        (
            NestConfig {
                central_mode_mass: f64::NAN,
                ..base.clone()
            },
            "central_mode_mass",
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

#[test]
fn the_mode_target_reads_from_json_and_defaults_to_the_winner() {
    let cfg = NestConfig::from_json(
        r#"{"modes": 20, "mode_target": {"distance": {"temperature": 0.5}}, "central_mode_weight": 1.0, "central_mode_mass": 0.5}"#,
    )
    .unwrap();
    assert_eq!(
        cfg.mode_target,
        nest_model::ModeTarget::Distance { temperature: 0.5 }
    );
    assert_eq!(cfg.central_mode_weight, 1.0);
    assert_eq!(cfg.central_mode_mass, 0.5);
    // A configuration without them (every checkpoint before issue 32) trains as before.
    let old = NestConfig::from_json(r#"{"modes": 20}"#).unwrap();
    assert_eq!(old.mode_target, nest_model::ModeTarget::Winner);
    assert_eq!(old.central_mode_weight, 0.0);
    assert_eq!(old.central_mode_mass, 0.0);
    let back = NestConfig::from_json(&cfg.to_json().unwrap()).unwrap();
    assert_eq!(back, cfg);
}
