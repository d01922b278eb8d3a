//! The assembled [`NestModel`]: shapes and parameter groups of every ablation A–F, padding
//! invariance, evaluation determinism, gradients reaching every parameter, overfitting four
//! straight-line samples (minADE of the winning mode below 10 % of its start in 600 AdamW
//! steps), checkpoint round trip and the [`nest_eval::Predictor`] output.
//!
//! # Shapes
//! Batches of `B ≤ 4` samples built from [`Sample`]s with `N ≤ 4` agents, `t_h = 8`,
//! `t_f = 12`, optional lanes `[B, 2, 5, 4]`.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use candle_core::{DType, Device, Tensor};
use candle_nn::{AdamW, Optimizer, ParamsAdamW, VarBuilder, VarMap};
use common::{Rng, assert_every_var_has_grad, max_abs_diff, param_count, random_scalar, vb};
use nest_data::{AgentClass, AgentHistory, Batch, Frame2, LaneSample, Sample, Split};
use nest_eval::Predictor;
use nest_model::{
    Ablation, NestConfig, NestLoss, NestModel, Prediction, Sampling, SizePrior, SizeTarget,
    checkpoint,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

const DT: f64 = 0.4;

fn small_cfg(ablation: Ablation) -> NestConfig {
    NestConfig {
        hidden: 16,
        heads: 2,
        encoder_layers: 1,
        ffn_hidden: 32,
        lane_layers: 2,
        hyperedges: 4,
        modes: 3,
        pooling_iterations: 2,
        t_h: 8,
        t_f: 12,
        lane_points: 5,
        ablation,
        ..common::v1_default()
    }
}

/// A target walking straight along its local +x at `speed` (the target frame is at `origin`
/// with heading `heading` in the world), with `neighbours` parallel walkers beside it.
fn straight_sample(
    id: &str,
    speed: f32,
    origin: [f64; 2],
    heading: f64,
    neighbours: usize,
    lanes: bool,
    cfg: &NestConfig,
) -> Sample {
    let th = cfg.t_h;
    let agents = (0..=neighbours)
        .map(|a| {
            let (offset, v) = if a == 0 {
                (0.0, speed)
            } else {
                (
                    1.5 * a as f32 * if a % 2 == 0 { -1.0 } else { 1.0 },
                    0.7 * speed,
                )
            };
            let features = (0..th)
                .map(|t| {
                    let tau = (t as f32 - (th - 1) as f32) * DT as f32;
                    [v * tau, offset, v, 0.0, 0.0, 0.0, 0.0, 1.0]
                })
                .collect();
            AgentHistory {
                id: format!("{id}-{a}"),
                class: if a == 0 {
                    AgentClass::Pedestrian
                } else {
                    AgentClass::Cyclist
                },
                features,
                mask: vec![true; th],
            }
        })
        .collect();
    let future = (0..cfg.t_f)
        .map(|j| [speed * (j + 1) as f32 * DT as f32, 0.0])
        .collect();
    let lanes = if lanes {
        vec![
            LaneSample {
                id: "along".into(),
                points: (0..cfg.lane_points)
                    .map(|p| [p as f32 * 2.0 - 2.0, 0.0])
                    .collect(),
            },
            LaneSample {
                id: "across".into(),
                points: (0..cfg.lane_points)
                    .map(|p| [3.0, p as f32 * 2.0 - 4.0])
                    .collect(),
            },
        ]
    } else {
        Vec::new()
    };
    Sample {
        id: id.into(),
        dataset: "synthetic".into(),
        scene_id: "scene".into(),
        file: "none".into(),
        split: Split::Train,
        frame: 0,
        dt: DT,
        frames: (0..th as i64).collect(),
        transform: Frame2::new(origin, heading),
        agents,
        future,
        future_mask: vec![true; cfg.t_f],
        lanes,
        dropped_agents: 0,
        dropped_lanes: 0,
    }
}

/// Three samples with 1, 3 and 2 neighbours (so the batch pads agents).
fn samples(cfg: &NestConfig, lanes: bool) -> Vec<Sample> {
    vec![
        straight_sample("a", 1.0, [3.0, -2.0], 0.4, 1, lanes, cfg),
        straight_sample("b", 1.6, [-10.0, 5.0], -2.0, 3, lanes, cfg),
        straight_sample("c", 0.8, [0.0, 0.0], 1.2, 2, lanes, cfg),
    ]
}

fn collate(samples: &[Sample]) -> Batch {
    Batch::collate(samples, &Device::Cpu).unwrap()
}

/// `batch` with one padded agent appended (garbage features, mask 1, valid 0, class 3).
fn with_padded_agent(batch: &Batch, rng: &mut Rng) -> Batch {
    let (b, _, t, f) = batch.agents.dims4().unwrap();
    let dev = Device::Cpu;
    let junk = (rng.tensor(&[b, 1, t, f]) * 100.0).unwrap();
    let mut out = batch.clone();
    out.agents = Tensor::cat(&[&batch.agents, &junk], 1).unwrap();
    out.agent_mask = Tensor::cat(
        &[
            &batch.agent_mask,
            &Tensor::ones((b, 1, t), DType::F32, &dev).unwrap(),
        ],
        1,
    )
    .unwrap();
    out.agent_valid = Tensor::cat(
        &[
            &batch.agent_valid,
            &Tensor::zeros((b, 1), DType::F32, &dev).unwrap(),
        ],
        1,
    )
    .unwrap();
    out.agent_class = Tensor::cat(
        &[
            &batch.agent_class,
            &Tensor::full(3u32, (b, 1), &dev).unwrap(),
        ],
        1,
    )
    .unwrap();
    out
}

/// `batch` with every float tensor in f64.
fn to_f64(batch: &Batch) -> Batch {
    batch.to_dtype(DType::F64).unwrap()
}

fn eval(model: &NestModel, batch: &Batch) -> Prediction {
    model
        .forward(batch, Sampling::Eval { seed: 7 })
        .unwrap()
        .prediction
}

fn f32s(t: &Tensor) -> Tensor {
    t.to_dtype(DType::F32).unwrap()
}

/// The largest difference of `loc`, `scale` and `logits`, each relative to `max(1, max |a|)`
/// (the untrained model's outputs reach ~100 m, where one f32 ulp is ~1e-5).
fn pred_diff(a: &Prediction, b: &Prediction) -> f32 {
    [
        (&a.loc, &b.loc),
        (&a.scale, &b.scale),
        (&a.logits, &b.logits),
    ]
    .into_iter()
    .map(|(x, y)| {
        let (x, y) = (&f32s(x), &f32s(y));
        let size = x.abs().unwrap().flatten_all().unwrap().max(0).unwrap();
        max_abs_diff(x, y) / size.to_scalar::<f32>().unwrap().max(1.0)
    })
    .fold(0.0, f32::max)
}

fn names(varmap: &VarMap) -> Vec<String> {
    let mut n: Vec<String> = varmap.data().lock().unwrap().keys().cloned().collect();
    n.sort();
    n
}

fn has_prefix(names: &[String], prefix: &str) -> bool {
    names.iter().any(|n| n.starts_with(prefix))
}

#[test]
fn every_ablation_builds_runs_and_has_its_parameter_groups() {
    for ablation in Ablation::ALL {
        let cfg = small_cfg(ablation);
        let varmap = VarMap::new();
        let model = NestModel::new(&cfg, vb(&varmap)).unwrap();
        for lanes in [true, false] {
            let batch = collate(&samples(&cfg, lanes));
            let out = model.forward(&batch, Sampling::Eval { seed: 1 }).unwrap();
            let k = cfg.predictor_modes();
            assert_eq!(model.modes(), k);
            let p = &out.prediction;
            assert_eq!(p.loc.dims(), &[3, k, 12, 2], "{ablation:?}");
            assert_eq!(p.scale.dims(), &[3, k, 12, 2]);
            assert_eq!(p.probs.dims(), &[3, k]);
            assert_eq!(out.agent_features.dims(), &[3, 4, 16]);
            assert_eq!(out.interaction.dims(), &[3, 16]);
            assert_eq!(out.context.dims(), &[3, 16]);
            let sums = p.probs.sum(1).unwrap().to_vec1::<f32>().unwrap();
            assert!(sums.iter().all(|s| (s - 1.0).abs() < 1e-5), "{sums:?}");
            let min_scale = p.scale.flatten_all().unwrap().min(0).unwrap();
            assert!(min_scale.to_scalar::<f32>().unwrap() >= cfg.min_scale as f32 - 1e-6);
            assert_eq!(out.hypergraph.is_some(), ablation.uses_hypergraph());
            let fused = ablation.uses_context_fusion() && lanes;
            let same = max_abs_diff(&out.context, &out.interaction) == 0.0;
            assert_eq!(same, !fused, "{ablation:?} lanes {lanes}: F_c = F_i?");
        }
        let n = names(&varmap);
        assert!(has_prefix(&n, "agent_encoder."));
        assert!(has_prefix(&n, "predictor.generators."));
        assert_eq!(has_prefix(&n, "forming."), ablation.uses_hypergraph());
        assert_eq!(has_prefix(&n, "pooling."), ablation.uses_hypergraph());
        assert_eq!(has_prefix(&n, "pairwise."), !ablation.uses_hypergraph());
        assert_eq!(
            has_prefix(&n, "forming.pi_alpha.") && has_prefix(&n, "forming.pi_beta."),
            ablation.uses_neuromodulator()
        );
        assert_eq!(
            has_prefix(&n, "lane_encoder.") && has_prefix(&n, "context_fusion."),
            ablation.uses_context_fusion()
        );
        assert!(
            n.iter().all(|name| [
                "agent_encoder.",
                "forming.",
                "pooling.",
                "pairwise.",
                "lane_encoder.",
                "context_fusion.",
                "predictor."
            ]
            .iter()
            .any(|p| name.starts_with(p))),
            "{n:?}"
        );
        assert_eq!(
            model.name(),
            if ablation == Ablation::Full {
                "nest".to_string()
            } else {
                format!("nest-{}", ablation.letter())
            }
        );
    }
}

#[test]
fn eth_ucy_parameter_counts_and_forward_time() {
    let mut counts = Vec::new();
    for ablation in Ablation::ALL {
        let cfg = NestConfig {
            ablation,
            ..NestConfig::eth_ucy()
        };
        let varmap = VarMap::new();
        let model = NestModel::new(&cfg, vb(&varmap)).unwrap();
        counts.push((ablation.letter(), param_count(&varmap)));
        if ablation == Ablation::Full {
            let sample = straight_sample("s", 1.2, [1.0, 2.0], 0.3, 11, false, &cfg);
            let batch = collate(&[sample]);
            assert_eq!(batch.agents.dims()[1], 12);
            let _ = eval(&model, &batch);
            let runs = 10;
            let started = std::time::Instant::now();
            for _ in 0..runs {
                let p = eval(&model, &batch);
                assert_eq!(p.loc.dims(), &[1, cfg.modes, cfg.t_f, 2]);
            }
            eprintln!(
                "eth_ucy full model, 1 scene x 12 agents: {:.2} ms per eval forward",
                started.elapsed().as_secs_f64() * 1e3 / runs as f64
            );
        }
    }
    eprintln!("eth_ucy parameter counts: {counts:?}");
    let full = counts[5].1;
    // D drops the lane encoder and fusion, E drops K − 1 generators, A and B the neuromodulators.
    assert!(counts.iter().all(|&(_, c)| c <= full && c > 0));
    assert!(counts[3].1 < full && counts[4].1 < full && counts[0].1 < full);
    assert_eq!(counts[0].1, counts[1].1);
}

#[test]
fn an_extra_padded_agent_changes_no_output() {
    let mut rng = Rng::new(3);
    for ablation in Ablation::ALL {
        let cfg = small_cfg(ablation);
        let varmap = VarMap::new();
        let model = NestModel::new(&cfg, vb(&varmap)).unwrap();
        let batch = collate(&samples(&cfg, true));
        let padded = with_padded_agent(&batch, &mut rng);
        let d = pred_diff(&eval(&model, &batch), &eval(&model, &padded));
        assert!(d < 1e-5, "{ablation:?}: {d}");
    }
}

#[test]
fn evaluation_is_deterministic_and_independent_of_the_batch() {
    for ablation in [
        Ablation::Full,
        Ablation::PairwiseGraph,
        Ablation::NoSmallWorld,
    ] {
        // f64 so that the batched and the single-sample kernels agree far below 1e-5 (in f32
        // the random-weight network amplifies their rounding to ~1e-5 relative now and then).
        let cfg = small_cfg(ablation);
        let varmap = VarMap::new();
        let model = NestModel::new(
            &cfg,
            VarBuilder::from_varmap(&varmap, DType::F64, &Device::Cpu),
        )
        .unwrap();
        let all = samples(&cfg, true);
        let collate = |s: &[Sample]| to_f64(&collate(s));
        let batch = collate(&all);
        let out = model.forward(&batch, Sampling::Eval { seed: 7 }).unwrap();
        let (p1, p2) = (out.prediction.clone(), eval(&model, &batch));
        assert_eq!(pred_diff(&p1, &p2), 0.0, "{ablation:?}: not bit-identical");
        for (i, s) in all.iter().enumerate() {
            let single = model
                .forward(
                    &collate(std::slice::from_ref(s)),
                    Sampling::Eval { seed: 7 },
                )
                .unwrap();
            if let (Some(g_batch), Some(g_alone)) = (&out.hypergraph, &single.hypergraph) {
                let n = s.agents.len();
                let c_batch = g_batch
                    .clustering
                    .narrow(0, i, 1)
                    .unwrap()
                    .narrow(1, 0, n)
                    .unwrap();
                let c_alone = g_alone.clustering.narrow(1, 0, n).unwrap();
                assert!(
                    max_abs_diff(&f32s(&c_batch), &f32s(&c_alone)) < 1e-5,
                    "{ablation:?} C of {i}"
                );
                if g_batch.sample_entries(i) != g_alone.sample_entries(0) {
                    // A C within an ulp of the threshold α flipped: the hard hypergraph is
                    // discontinuous there, so the outputs need not agree.
                    eprintln!("{ablation:?} sample {i}: threshold flip, outputs not compared");
                    continue;
                }
            }
            let alone = single.prediction;
            let in_batch = Prediction {
                loc: p1.loc.narrow(0, i, 1).unwrap(),
                scale: p1.scale.narrow(0, i, 1).unwrap(),
                logits: p1.logits.narrow(0, i, 1).unwrap(),
                probs: p1.probs.narrow(0, i, 1).unwrap(),
            };
            let d = pred_diff(&alone, &in_batch);
            assert!(d < 1e-5, "{ablation:?} sample {i}: {d}");
        }
        let modes = model.predict(&batch).unwrap();
        assert_eq!(modes, model.predict(&batch).unwrap());
    }
}

#[test]
fn gradients_reach_every_parameter() {
    for ablation in [Ablation::Full, Ablation::PairwiseGraph] {
        let cfg = small_cfg(ablation);
        let varmap = VarMap::new();
        let model = NestModel::new(&cfg, vb(&varmap)).unwrap();
        let batch = collate(&samples(&cfg, true));
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let (out, parts) = model
            .loss(&batch, Sampling::Train(&mut rng), &NestLoss::default())
            .unwrap();
        let mut prng = Rng::new(5);
        let p = &out.prediction;
        let objective = (&parts.total
            + random_scalar(&p.loc, &mut prng)
            + random_scalar(&p.scale, &mut prng)
            + random_scalar(&p.logits, &mut prng))
        .unwrap();
        let checked = assert_every_var_has_grad(&varmap, &objective);
        let n = names(&varmap);
        assert_eq!(checked, n.len());
        if ablation == Ablation::Full {
            for group in [
                "forming.pi_alpha.",
                "forming.pi_beta.",
                "pooling.",
                "lane_encoder.",
                "context_fusion.",
            ] {
                assert!(has_prefix(&n, group), "{group}");
            }
        }
    }
}

#[test]
fn full_model_overfits_then_checkpoint_and_predictor_agree() {
    let cfg = NestConfig {
        hidden: 32,
        heads: 2,
        encoder_layers: 1,
        ffn_hidden: 64,
        lane_layers: 2,
        hyperedges: 4,
        modes: 3,
        pooling_iterations: 1,
        t_h: 8,
        t_f: 12,
        lane_points: 5,
        ..common::v1_default()
    };
    let train = vec![
        straight_sample("p", 1.0, [3.0, -2.0], 0.4, 1, true, &cfg),
        straight_sample("q", 1.5, [-10.0, 5.0], -2.0, 2, true, &cfg),
        straight_sample("r", 0.8, [0.0, 0.0], 1.2, 1, true, &cfg),
        straight_sample("s", 2.0, [20.0, 7.0], 3.0, 2, true, &cfg),
    ];
    let batch = collate(&train);
    let varmap = VarMap::new();
    let model = NestModel::new(&cfg, vb(&varmap)).unwrap();
    let criterion = NestLoss::default();
    let mut opt = AdamW::new(
        varmap.all_vars(),
        ParamsAdamW {
            lr: 3e-3,
            weight_decay: 0.0,
            ..ParamsAdamW::default()
        },
    )
    .unwrap();
    let eval_ade = || -> f32 {
        let (_, parts) = model
            .loss(&batch, Sampling::Eval { seed: 0 }, &criterion)
            .unwrap();
        parts
            .min_ade
            .mean_all()
            .unwrap()
            .to_scalar::<f32>()
            .unwrap()
    };
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let started = std::time::Instant::now();
    let ade0 = eval_ade();
    let mut curve = vec![(0, ade0)];
    for i in 1..=600 {
        if i == 401 {
            opt.set_learning_rate(1e-3);
        }
        let (_, parts) = model
            .loss(&batch, Sampling::Train(&mut rng), &criterion)
            .unwrap();
        opt.backward_step(&parts.total).unwrap();
        if i % 50 == 0 {
            curve.push((i, eval_ade()));
        }
    }
    let ade1 = eval_ade();
    eprintln!(
        "params {}; eval minADE curve {curve:?}; {:.2} s",
        param_count(&varmap),
        started.elapsed().as_secs_f32()
    );
    assert!(ade1 < 0.1 * ade0, "minADE {ade0} -> {ade1}");

    // Checkpoint round trip: a fresh model loaded from the file predicts identically.
    let path = std::env::temp_dir().join(format!(
        "nest-model-test-{}.safetensors",
        std::process::id()
    ));
    checkpoint::save(&varmap, &cfg, &path).unwrap();
    let varmap2 = VarMap::new();
    let loaded_cfg = {
        let fresh = NestModel::new(&cfg, vb(&varmap2)).unwrap();
        assert!(pred_diff(&eval(&fresh, &batch), &eval(&model, &batch)) > 0.0);
        checkpoint::load(&varmap2, &path).unwrap()
    };
    std::fs::remove_file(&path).unwrap();
    assert_eq!(loaded_cfg, cfg);
    let model2 = NestModel::new(&loaded_cfg, vb(&varmap2)).unwrap();
    assert_eq!(
        pred_diff(&eval(&model2, &batch), &eval(&model, &batch)),
        0.0
    );

    // Predictor: K world-frame modes; the best one starts near the first future world point.
    let modes = model2.predict(&batch).unwrap();
    assert_eq!(modes.len(), 4);
    let (_, parts) = model2
        .loss(&batch, Sampling::Eval { seed: 0 }, &criterion)
        .unwrap();
    let min_ade = parts.min_ade.to_vec1::<f32>().unwrap();
    for (i, (sample, sample_modes)) in train.iter().zip(&modes).enumerate() {
        assert_eq!(sample_modes.len(), cfg.modes);
        let total: f64 = sample_modes.iter().map(|m| m.prob).sum();
        assert!((total - 1.0).abs() < 1e-5, "{total}");
        for m in sample_modes {
            assert_eq!(m.xy.len(), cfg.t_f);
            let scale = m.scale.as_ref().unwrap();
            assert_eq!(scale.len(), cfg.t_f);
            assert!(scale.iter().all(|s| s[0] > 0.0 && s[1] > 0.0));
        }
        let truth: Vec<[f64; 2]> = sample
            .future_world()
            .into_iter()
            .map(Option::unwrap)
            .collect();
        let ade = |m: &nest_eval::Mode| -> f64 {
            m.xy.iter()
                .zip(&truth)
                .map(|(p, g)| ((p[0] - g[0]).powi(2) + (p[1] - g[1]).powi(2)).sqrt())
                .sum::<f64>()
                / truth.len() as f64
        };
        let best = sample_modes
            .iter()
            .min_by(|a, b| ade(a).total_cmp(&ade(b)))
            .unwrap();
        let first = best.xy[0];
        let dist = ((first[0] - truth[0][0]).powi(2) + (first[1] - truth[0][1]).powi(2)).sqrt();
        assert!(
            dist < 0.5,
            "{}: first point {first:?} vs {:?}",
            sample.id,
            truth[0]
        );
        // A rigid transform keeps distances: the world minADE is the target-frame one.
        assert!(
            (ade(best) - f64::from(min_ade[i])).abs() < 1e-3,
            "{}: world minADE {} vs target frame {}",
            sample.id,
            ade(best),
            min_ade[i]
        );
        assert!(ade(best) < 1.0, "{}: world minADE {}", sample.id, ade(best));
    }
}

#[test]
fn loss_adds_the_weighted_size_prior_and_the_kinematic_model_trains() {
    let cfg = NestConfig {
        clustering: nest_model::Clustering::Prototypes {
            score: nest_model::ClusteringScore::Cosine { temperature: 0.25 },
        },
        beta_max: 0.05,
        readout: nest_model::Readout::Target,
        decoder: nest_model::Decoder::Kinematic,
        wta_epsilon: 0.05,
        size_prior: Some(SizePrior {
            weight: 2.0,
            target: SizeTarget::Fraction(0.3),
        }),
        ..small_cfg(Ablation::Full)
    };
    let varmap = VarMap::new();
    let model = NestModel::new(&cfg, vb(&varmap)).unwrap();
    let batch = collate(&samples(&cfg, true));
    let criterion = NestLoss::for_config(&cfg);
    assert_eq!(criterion.size_prior, cfg.size_prior);
    let (out, parts) = model
        .loss(&batch, Sampling::Eval { seed: 7 }, &criterion)
        .unwrap();
    // The prior of an output's hypergraph, computed here from its memberships.
    let prior_of = |out: &nest_model::ModelOutput, target| {
        let graph = out.hypergraph.as_ref().unwrap();
        nest_model::membership_prior(&graph.membership, &batch.agent_valid, target, None).unwrap()
    };
    let prior = prior_of(&out, SizeTarget::Fraction(0.3));
    let s = |t: &Tensor| t.to_scalar::<f32>().unwrap();
    assert_eq!(s(&parts.prior), s(&prior));
    let want = s(&parts.nll) + s(&parts.ce) + 2.0 * s(&prior);
    assert!(
        (s(&parts.total) - want).abs() < 1e-5,
        "{} {want}",
        s(&parts.total)
    );
    // With a target number of members the loss uses that target.
    let members = NestLoss {
        size_prior: Some(SizePrior {
            weight: 2.0,
            target: SizeTarget::Members(2.0),
        }),
        ..criterion
    };
    let (out_m, parts_m) = model
        .loss(&batch, Sampling::Eval { seed: 7 }, &members)
        .unwrap();
    let prior_m = prior_of(&out_m, SizeTarget::Members(2.0));
    assert_eq!(s(&parts_m.prior), s(&prior_m));
    assert_ne!(s(&prior_m), s(&prior));
    // Without the weight the prior is not computed (0) and the total is NLL + CE.
    let (_, plain) = model
        .loss(&batch, Sampling::Eval { seed: 7 }, &NestLoss::default())
        .unwrap();
    assert_eq!(s(&plain.prior), 0.0);
    // The prior reaches C and α, and the NLL the generators, through the new paths. (Not
    // every parameter: with groups of one member a hyperedge's λ softmax is constant.)
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let (_, parts) = model
        .loss(&batch, Sampling::Train(&mut rng), &criterion)
        .unwrap();
    let grads = parts.total.backward().unwrap();
    let vars = varmap.data().lock().unwrap();
    for name in [
        "forming.prototypes",
        "forming.w_q.weight",
        "forming.pi_alpha.2.weight",
        "predictor.generators.0.head.weight",
        "agent_encoder.input_proj.weight",
    ] {
        let var = vars.get(name).unwrap_or_else(|| panic!("{name}"));
        let g = grads
            .get(var)
            .unwrap_or_else(|| panic!("{name}: no gradient"));
        let s = common::sum_abs(g);
        assert!(s.is_finite() && s > 0.0, "{name}: |g| = {s}");
    }
}
