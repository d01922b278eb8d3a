//! `HypergraphForming`: shapes and ranges of `C`, `α`, `β`; the straight-through forward equals
//! `nest_hypergraph::Omega` exactly; padded agents never join; evaluation determinism and
//! independence of batch composition; ablations A (fixed `α`, `β`) and B (no shortcuts); the
//! anchored clustering variant.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use candle_core::{DType, Device, Tensor};
use candle_nn::VarMap;
use common::{Rng, Scenes, flat, max_abs_diff, scene_batch, vb};
use nest_hypergraph::{Beta, Omega, Shortcuts};
use nest_model::{Ablation, ClusteringMode, Hypergraph, HypergraphForming, NestConfig, Sampling};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// A batch of scenes, each `(n_valid, n_pad, seed, id)`, padded to the largest `N`.
fn batch(specs: &[(usize, usize, u64, &str)], d: usize) -> Scenes {
    scene_batch(specs, 0, d)
}

fn cfg() -> NestConfig {
    NestConfig {
        hidden: 16,
        heads: 2,
        hyperedges: 4,
        ..common::v1_default()
    }
}

fn build(cfg: &NestConfig, mode: ClusteringMode) -> (VarMap, HypergraphForming) {
    let varmap = VarMap::new();
    let f = HypergraphForming::new(&common::with_clustering(cfg, mode), vb(&varmap)).unwrap();
    (varmap, f)
}

fn eval(f: &HypergraphForming, s: &Scenes) -> Hypergraph {
    f.forward(&s.fa, &s.valid, &s.pos, &s.ids, Sampling::Eval { seed: 7 })
        .unwrap()
}

const MODES: [ClusteringMode; 2] = [ClusteringMode::Prototypes, ClusteringMode::Anchored];

fn specs() -> Vec<(usize, usize, u64, &'static str)> {
    vec![
        (5, 2, 1, "scene-a"),
        (9, 0, 2, "scene-b"),
        (3, 1, 3, "scene-c"),
    ]
}

#[test]
fn shapes_and_ranges() {
    let cfg = cfg();
    for mode in MODES {
        let (_vm, f) = build(&cfg, mode);
        assert_eq!(f.mode(), mode);
        let s = batch(&specs(), cfg.hidden);
        let g = eval(&f, &s);
        assert_eq!(g.clustering.dims(), &[3, 9, 4]);
        assert_eq!(g.alpha.dims(), &[3, 9]);
        assert_eq!(g.beta.dims(), &[3, 9]);
        assert_eq!(g.eta.as_ref().unwrap().dims(), &[3, 9, 4]);
        assert_eq!(g.tensor_incidence.n_vertices(), 27);
        assert_eq!(g.tensor_incidence.n_edges(), 12);
        assert_eq!(g.weights.dims(), &[g.tensor_incidence.nnz()]);
        assert_eq!(g.is_shortcut.len(), g.tensor_incidence.nnz());
        assert!(g.tensor_incidence.nnz() > 0);
        assert!(
            flat(&g.clustering)
                .iter()
                .all(|&c| (0.0..=1.0).contains(&c))
        );
        assert!(flat(&g.alpha).iter().all(|&a| a > 0.0 && a < 1.0));
        let v = flat(&s.valid);
        for (b, valid) in flat(&g.beta).into_iter().zip(&v) {
            if *valid > 0.5 {
                assert!(b > 0.0 && b < 1.0, "β = {b}");
            } else {
                assert_eq!(b, 0.0);
            }
        }
        assert!(
            flat(g.eta.as_ref().unwrap())
                .iter()
                .all(|&e| e > 0.0 && e <= 1.0)
        );
        // The STE forward value is exactly 1.
        assert!(flat(&g.weights).iter().all(|&w| w == 1.0));
        // Padded rows of C are zero.
        let c = flat(&g.clustering);
        for (k, &x) in c.iter().enumerate() {
            if v[k / 4] == 0.0 {
                assert_eq!(x, 0.0);
            }
        }
    }
}

/// Recomputes `Ω` sample by sample from the returned `C`, `α`, `β`, `η`.
fn assert_matches_omega(g: &Hypergraph, valid: &Tensor, small_world: bool) {
    let (b, n, s) = (g.batch, g.agents, g.hyperedges);
    let c = flat(&g.clustering);
    let alpha = flat(&g.alpha);
    let beta = flat(&g.beta);
    let eta = g.eta.as_ref().map(flat);
    assert_eq!(eta.is_some(), small_world);
    let valid: Vec<bool> = flat(valid).into_iter().map(|v| v > 0.5).collect();
    let mut shortcuts = Vec::new();
    for bi in 0..b {
        let cells = bi * n * s..(bi + 1) * n * s;
        let rows = bi * n..(bi + 1) * n;
        let sc = match &eta {
            Some(e) => Shortcuts::Given(&e[cells.clone()]),
            None => Shortcuts::Off,
        };
        let want = Omega::new(
            &c[cells],
            n,
            s,
            &alpha[rows.clone()],
            Beta::PerVertex(&beta[rows.clone()]),
        )
        .shortcuts(sc)
        .valid(&valid[rows.clone()])
        .form()
        .unwrap();
        let want_entries: Vec<(usize, usize)> =
            want.hyperedges.entries().map(|(v, e, _)| (v, e)).collect();
        let got = g.sample_entries(bi).unwrap();
        assert_eq!(got, want_entries, "sample {bi}");
        for &(v, _) in &got {
            assert!(
                valid[bi * n + v],
                "padded agent {v} of sample {bi} joined a hyperedge"
            );
        }
        shortcuts.extend(want.is_shortcut);
    }
    assert_eq!(g.is_shortcut, shortcuts);
}

#[test]
fn ste_forward_equals_omega_and_padded_agents_never_join() {
    let cfg = cfg();
    for mode in MODES {
        let (_vm, f) = build(&cfg, mode);
        let s = batch(&specs(), cfg.hidden);
        let g = eval(&f, &s);
        assert_matches_omega(&g, &s.valid, true);
        // Training draws too.
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let t = f
            .forward(&s.fa, &s.valid, &s.pos, &s.ids, Sampling::Train(&mut rng))
            .unwrap();
        assert_matches_omega(&t, &s.valid, true);
    }
}

#[test]
fn eval_is_deterministic_and_independent_of_batch_composition() {
    let cfg = cfg();
    for mode in MODES {
        let (_vm, f) = build(&cfg, mode);
        let s = batch(&specs(), cfg.hidden);
        let (g1, g2) = (eval(&f, &s), eval(&f, &s));
        assert_eq!(g1.incidence, g2.incidence);
        assert_eq!(flat(&g1.clustering), flat(&g2.clustering));
        assert_eq!(flat(&g1.alpha), flat(&g2.alpha));
        assert_eq!(flat(&g1.beta), flat(&g2.beta));
        // Sample "scene-a" (7 agents wide) alone vs. inside the batch (9 wide, position 0).
        let alone = batch(&specs()[..1], cfg.hidden);
        let ga = eval(&f, &alone);
        assert_eq!(ga.sample_entries(0).unwrap(), g1.sample_entries(0).unwrap());
        let c_batch = g1.clustering.get(0).unwrap().narrow(0, 0, 7).unwrap();
        assert!(max_abs_diff(&ga.clustering.get(0).unwrap(), &c_batch) < 1e-5);
        // And at another position of a batch.
        let mut reordered = specs();
        reordered.swap(0, 2);
        let gr = eval(&f, &batch(&reordered, cfg.hidden));
        assert_eq!(gr.sample_entries(2).unwrap(), g1.sample_entries(0).unwrap());
    }
}

#[test]
fn training_draws_follow_the_callers_rng() {
    let cfg = cfg();
    let (_vm, f) = build(&cfg, ClusteringMode::Prototypes);
    let s = batch(&specs(), cfg.hidden);
    let run = |seed| {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        f.forward(&s.fa, &s.valid, &s.pos, &s.ids, Sampling::Train(&mut rng))
            .unwrap()
    };
    let (a, b, c) = (run(1), run(1), run(2));
    assert_eq!(flat(a.eta.as_ref().unwrap()), flat(b.eta.as_ref().unwrap()));
    assert_eq!(a.incidence, b.incidence);
    assert_ne!(flat(a.eta.as_ref().unwrap()), flat(c.eta.as_ref().unwrap()));
}

#[test]
fn ablation_a_uses_fixed_alpha_and_beta() {
    let cfg = NestConfig {
        ablation: Ablation::NoNeuromodulator,
        fixed_alpha: 0.6,
        fixed_beta: 0.2,
        ..cfg()
    };
    for mode in MODES {
        let (vm, f) = build(&cfg, mode);
        let names: Vec<String> = vm.data().lock().unwrap().keys().cloned().collect();
        assert!(names.iter().all(|k| !k.starts_with("pi_")), "{names:?}");
        let s = batch(&specs(), cfg.hidden);
        let g = eval(&f, &s);
        assert!(flat(&g.alpha).iter().all(|&a| a == 0.6));
        assert!(flat(&g.beta).iter().all(|&b| b == 0.2));
        assert!(
            g.is_shortcut.iter().any(|&x| x),
            "β = 0.2 should add shortcuts"
        );
        assert_matches_omega(&g, &s.valid, true);
    }
}

#[test]
fn ablation_b_has_no_shortcuts() {
    let cfg = NestConfig {
        ablation: Ablation::NoSmallWorld,
        ..cfg()
    };
    for mode in MODES {
        let (vm, f) = build(&cfg, mode);
        assert!(
            vm.data()
                .lock()
                .unwrap()
                .keys()
                .all(|k| !k.starts_with("pi_"))
        );
        let s = batch(&specs(), cfg.hidden);
        let g = eval(&f, &s);
        assert!(g.eta.is_none());
        assert!(g.is_shortcut.iter().all(|&x| !x));
        assert!(flat(&g.beta).iter().all(|&b| b == 0.0));
        assert!(flat(&g.alpha).iter().all(|&a| a == 0.5));
        assert_matches_omega(&g, &s.valid, false);
        // Exactly the thresholded set: C ≥ α on valid agents.
        let c = flat(&g.clustering);
        let v = flat(&s.valid);
        let want: usize = c
            .iter()
            .enumerate()
            .filter(|&(k, &x)| v[k / 4] > 0.5 && x >= 0.5)
            .count();
        assert_eq!(g.tensor_incidence.nnz(), want);
    }
}

#[test]
fn anchored_hyperedges_without_anchor_are_empty_of_scores() {
    let cfg = cfg(); // s = 4
    let (_vm, f) = build(&cfg, ClusteringMode::Anchored);
    // 3 valid agents: hyperedge 3 has no anchor.
    let s = batch(&[(3, 2, 5, "small")], cfg.hidden);
    let g = eval(&f, &s);
    let c = flat(&g.clustering); // [1, 5, 4]
    for i in 0..5 {
        assert_eq!(c[i * 4 + 3], 0.0, "agent {i}");
    }
    // Each anchor belongs to its own group with positive affinity.
    for j in 0..3 {
        assert!(c[j * 4 + j] > 0.0);
    }
}

#[test]
fn shape_errors_are_reported() {
    let cfg = cfg();
    let (_vm, f) = build(&cfg, ClusteringMode::Prototypes);
    let s = batch(&specs(), cfg.hidden);
    let err = f
        .forward(
            &s.fa,
            &s.valid,
            &s.pos,
            &s.ids[..2],
            Sampling::Eval { seed: 0 },
        )
        .unwrap_err();
    assert!(err.to_string().contains("sample_ids"), "{err}");
    let bad = Tensor::zeros((3, 9, 3), DType::F32, &Device::Cpu).unwrap();
    assert!(
        f.forward(&s.fa, &s.valid, &bad, &s.ids, Sampling::Eval { seed: 0 })
            .is_err()
    );
}

#[test]
fn forward_batch_reads_positions_validity_and_ids_from_the_batch() {
    let cfg = cfg();
    let (_vm, f) = build(&cfg, ClusteringMode::Anchored);
    let s = batch(&specs(), cfg.hidden);
    let (b, n) = s.valid.dims2().unwrap();
    // History of 3 steps; the current (last) step holds the positions at features 0, 1.
    let mut rng = Rng::new(77);
    let older = rng.tensor(&[b, n, 2, 8]);
    let rest = rng.tensor(&[b, n, 1, 6]);
    let last = Tensor::cat(&[&s.pos.unsqueeze(2).unwrap(), &rest], 3).unwrap();
    let agents = Tensor::cat(&[&older, &last], 2).unwrap();
    let zeros = |shape: &[usize]| Tensor::zeros(shape, DType::F32, &Device::Cpu).unwrap();
    let data = nest_data::Batch {
        agents,
        agent_mask: zeros(&[b, n, 3]),
        agent_valid: s.valid.clone(),
        agent_class: Tensor::zeros((b, n), DType::U32, &Device::Cpu).unwrap(),
        lanes: None,
        lane_valid: None,
        future: zeros(&[b, 12, 2]),
        future_mask: zeros(&[b, 12]),
        sample_ids: s.ids.clone(),
        agent_ids: Vec::new(),
        transforms: Vec::new(),
        dt: 0.5,
    };
    let via_batch = f
        .forward_batch(&s.fa, &data, Sampling::Eval { seed: 7 })
        .unwrap();
    let direct = eval(&f, &s);
    assert_eq!(via_batch.incidence, direct.incidence);
    assert_eq!(flat(&via_batch.clustering), flat(&direct.clustering));
}

/// The anchored `C` against its formula, computed here from the positions alone: with
/// `W_c = 0` every cosine is 0, so `A_im = exp(−‖x_i − x_m‖² / (2σ²)) / 2`, anchor `j`'s group
/// is itself and its two nearest agents, and `C_ij` is the mean of `A_im` over that group.
/// `σ` is the anchored variant's `sigma` (10 m in the presets).
#[test]
fn anchored_c_follows_the_kernel_of_its_sigma() {
    let pos = [(0.0f32, 0.0f32), (1.0, 0.0), (0.0, 3.0), (6.0, 0.0)];
    let n = pos.len();
    for (sigma, want_sigma) in [(nest_model::ANCHOR_SIGMA, 10.0f64), (2.0, 2.0), (0.7, 0.7)] {
        let cfg = NestConfig {
            clustering: nest_model::Clustering::Anchored { sigma },
            ..cfg()
        };
        let (mut vm, f) = build(&cfg, ClusteringMode::Anchored);
        let d = cfg.hidden;
        vm.set_one(
            "w_c.weight",
            Tensor::zeros((d, d), DType::F32, &Device::Cpu).unwrap(),
        )
        .unwrap();
        vm.set_one(
            "w_c.bias",
            Tensor::zeros(d, DType::F32, &Device::Cpu).unwrap(),
        )
        .unwrap();
        let mut rng = Rng::new(5);
        let s = Scenes {
            fa: rng.tensor(&[1, n, d]),
            valid: Tensor::ones((1, n), DType::F32, &Device::Cpu).unwrap(),
            pos: Tensor::from_vec(
                pos.iter().flat_map(|&(x, y)| [x, y]).collect::<Vec<_>>(),
                (1, n, 2),
                &Device::Cpu,
            )
            .unwrap(),
            ids: vec!["hand".into()],
        };
        let g = eval(&f, &s);
        let c = flat(&g.clustering); // [1, 4, 4]
        let a = |i: usize, m: usize| {
            let (dx, dy) = (
                f64::from(pos[i].0 - pos[m].0),
                f64::from(pos[i].1 - pos[m].1),
            );
            0.5 * (-(dx * dx + dy * dy) / (2.0 * want_sigma * want_sigma)).exp()
        };
        // The two nearest agents of each anchor (itself first), by the distances above.
        let groups = [[0, 1, 2], [1, 0, 2], [2, 0, 1], [3, 1, 0]];
        for (j, group) in groups.iter().enumerate() {
            for i in 0..n {
                let want = group.iter().map(|&m| a(i, m)).sum::<f64>() / 3.0;
                let got = f64::from(c[i * 4 + j]);
                assert!(
                    (got - want).abs() < 1e-6,
                    "σ {want_sigma}: C[{i}, {j}] = {got}, want {want}"
                );
            }
        }
    }
}

#[test]
fn the_anchored_sigma_must_be_positive_and_round_trips_through_the_json() {
    for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        let cfg = NestConfig {
            clustering: nest_model::Clustering::Anchored { sigma: bad },
            ..cfg()
        };
        let err = cfg.validate().unwrap_err().to_string();
        assert!(err.contains("clustering") && err.contains("sigma"), "{err}");
    }
    let set = NestConfig {
        clustering: nest_model::Clustering::Anchored { sigma: 2.0 },
        ..cfg()
    };
    let json = serde_json::to_string(&set).unwrap();
    assert!(
        json.contains(r#""clustering":{"anchored":{"sigma":2.0}}"#),
        "{json}"
    );
    let back: NestConfig = serde_json::from_str(&json).unwrap();
    assert_eq!(back.clustering, set.clustering);
}
