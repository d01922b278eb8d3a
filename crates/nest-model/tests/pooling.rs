//! `HypergraphPooling` on formed hypergraphs: shapes; gradients from `F_i` reach the
//! clustering parameters, `Π_α`, `Π_β` (through the straight-through weights) and every pooling
//! parameter; evaluation determinism and batch-composition independence of `F_i`; padded
//! agents change nothing; Gumbel noise only in training; measured sizes and timings.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::time::Instant;

use candle_nn::VarMap;
use common::{Rng, Scenes, flat, max_abs_diff, random_scalar, scene_batch, sum_abs, vb};
use nest_model::{
    Ablation, ClusteringMode, Hypergraph, HypergraphForming, HypergraphPooling, NestConfig, Pooled,
    Sampling,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Scenes `(n_valid, seed, id)`, padded to `n` agents with garbage features.
fn batch(specs: &[(usize, u64, &str)], n: usize, d: usize) -> Scenes {
    let specs: Vec<_> = specs
        .iter()
        .map(|&(nv, seed, id)| (nv, 0, seed, id))
        .collect();
    scene_batch(&specs, n, d)
}

fn cfg() -> NestConfig {
    NestConfig {
        hidden: 16,
        heads: 2,
        hyperedges: 4,
        modes: 5,
        ..common::v1_default()
    }
}

struct Model {
    forming_vars: VarMap,
    pooling_vars: VarMap,
    forming: HypergraphForming,
    pooling: HypergraphPooling,
}

fn model(cfg: &NestConfig, mode: ClusteringMode) -> Model {
    let forming_vars = VarMap::new();
    let pooling_vars = VarMap::new();
    let forming =
        HypergraphForming::new(&common::with_clustering(cfg, mode), vb(&forming_vars)).unwrap();
    let pooling = HypergraphPooling::new(cfg, vb(&pooling_vars)).unwrap();
    Model {
        forming_vars,
        pooling_vars,
        forming,
        pooling,
    }
}

fn run(m: &Model, s: &Scenes) -> (Hypergraph, Pooled) {
    let g = m
        .forming
        .forward(&s.fa, &s.valid, &s.pos, &s.ids, Sampling::Eval { seed: 3 })
        .unwrap();
    let p = m.pooling.forward(&s.fa, &s.valid, &g, None).unwrap();
    (g, p)
}

const MODES: [ClusteringMode; 2] = [ClusteringMode::Prototypes, ClusteringMode::Anchored];
const SPECS: [(usize, u64, &str); 3] = [(5, 1, "a"), (8, 2, "b"), (2, 3, "c")];

#[test]
fn shapes_parameter_names_and_finiteness() {
    let cfg = cfg();
    let m = model(&cfg, ClusteringMode::Prototypes);
    assert_eq!(m.pooling.iterations(), cfg.pooling_iterations);
    assert_eq!(m.pooling.intentions(), cfg.modes);
    let names: Vec<String> = m
        .pooling_vars
        .data()
        .lock()
        .unwrap()
        .keys()
        .cloned()
        .collect();
    for key in [
        "layers.0.lambda.0.weight",
        "layers.1.personality.2.bias",
        "layers.1.intention.2.weight",
        "layers.0.willingness.0.weight",
        "layers.1.vertex.0.weight",
    ] {
        assert!(names.iter().any(|n| n == key), "{key} not in {names:?}");
    }
    let s = batch(&SPECS, 9, cfg.hidden);
    let (_g, p) = run(&m, &s);
    assert_eq!(p.interaction.dims(), &[3, 16]);
    assert_eq!(p.vertices.dims(), &[3, 9, 16]);
    assert!(flat(&p.interaction).iter().all(|x| x.is_finite()));
    // Padded vertices are exactly zero.
    let v = flat(&p.vertices);
    let valid = flat(&s.valid);
    for (k, &x) in v.iter().enumerate() {
        if valid[k / 16] == 0.0 {
            assert_eq!(x, 0.0);
        }
    }
}

#[test]
fn gradients_reach_clustering_neuromodulators_and_pooling() {
    let cfg = cfg();
    for mode in MODES {
        let m = model(&cfg, mode);
        let s = batch(&SPECS, 9, cfg.hidden);
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let g = m
            .forming
            .forward(&s.fa, &s.valid, &s.pos, &s.ids, Sampling::Train(&mut rng))
            .unwrap();
        let p = m
            .pooling
            .forward(&s.fa, &s.valid, &g, Some(&mut rng))
            .unwrap();
        let loss = random_scalar(&p.interaction, &mut Rng::new(9));
        let grads = loss.backward().unwrap();
        for (which, vm) in [("forming", &m.forming_vars), ("pooling", &m.pooling_vars)] {
            let vars = vm.data().lock().unwrap();
            let mut names: Vec<_> = vars.keys().cloned().collect();
            names.sort();
            for name in &names {
                let gr = grads
                    .get(vars[name].as_tensor())
                    .unwrap_or_else(|| panic!("{mode:?} {which} {name}: no gradient"));
                let sa = sum_abs(gr);
                assert!(
                    sa.is_finite() && sa > 0.0,
                    "{mode:?} {which} {name}: |g| = {sa}"
                );
            }
            if which == "forming" {
                for key in [
                    "pi_alpha.0.weight",
                    "pi_alpha.2.weight",
                    "pi_beta.0.weight",
                    "pi_beta.2.weight",
                ] {
                    assert!(names.iter().any(|n| n == key), "{key}");
                }
                let c_key = match mode {
                    ClusteringMode::Prototypes => "prototypes",
                    ClusteringMode::Anchored => "w_c.weight",
                };
                assert!(names.iter().any(|n| n == c_key));
            }
        }
    }
}

#[test]
fn eval_is_deterministic_and_independent_of_batch_composition() {
    let cfg = cfg();
    for mode in MODES {
        let m = model(&cfg, mode);
        let s = batch(&SPECS, 9, cfg.hidden);
        let (g1, p1) = run(&m, &s);
        let (g2, p2) = run(&m, &s);
        assert_eq!(g1.incidence, g2.incidence);
        assert_eq!(flat(&p1.interaction), flat(&p2.interaction));
        // Sample "b" alone (8 wide, no padding) vs. second in the batch (9 wide).
        let alone = batch(&SPECS[1..2], 8, cfg.hidden);
        let (ga, pa) = run(&m, &alone);
        assert_eq!(ga.sample_entries(0).unwrap(), g1.sample_entries(1).unwrap());
        let in_batch = p1.interaction.get(1).unwrap();
        let diff = max_abs_diff(&pa.interaction.get(0).unwrap(), &in_batch);
        assert!(diff < 1e-5, "{mode:?}: {diff}");
    }
}

#[test]
fn adding_a_padded_agent_changes_nothing() {
    let cfg = cfg();
    for mode in MODES {
        let m = model(&cfg, mode);
        let s9 = batch(&SPECS, 9, cfg.hidden);
        let s10 = batch(&SPECS, 10, cfg.hidden);
        let (g9, p9) = run(&m, &s9);
        let (g10, p10) = run(&m, &s10);
        for b in 0..3 {
            assert_eq!(
                g9.sample_entries(b).unwrap(),
                g10.sample_entries(b).unwrap()
            );
        }
        let diff = max_abs_diff(&p9.interaction, &p10.interaction);
        assert!(diff < 1e-5, "{mode:?}: {diff}");
    }
}

#[test]
fn gumbel_noise_only_in_training() {
    let cfg = cfg();
    let m = model(&cfg, ClusteringMode::Prototypes);
    let s = batch(&SPECS, 9, cfg.hidden);
    let (g, p_eval) = run(&m, &s);
    let pool = |seed| {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        m.pooling
            .forward(&s.fa, &s.valid, &g, Some(&mut rng))
            .unwrap()
            .interaction
    };
    let (a, b, c) = (pool(1), pool(1), pool(2));
    assert_eq!(flat(&a), flat(&b));
    assert!(max_abs_diff(&a, &c) > 0.0);
    assert!(max_abs_diff(&a, &p_eval.interaction) > 0.0);
}

#[test]
fn ablations_pool_without_neuromodulator_parameters() {
    for ablation in [Ablation::NoNeuromodulator, Ablation::NoSmallWorld] {
        let cfg = NestConfig { ablation, ..cfg() };
        let m = model(&cfg, ClusteringMode::Prototypes);
        let s = batch(&SPECS, 9, cfg.hidden);
        let (_g, p) = run(&m, &s);
        assert!(flat(&p.interaction).iter().all(|x| x.is_finite()));
        let loss = random_scalar(&p.interaction, &mut Rng::new(4));
        let grads = loss.backward().unwrap();
        let vars = m.forming_vars.data().lock().unwrap();
        assert!(vars.keys().all(|k| !k.starts_with("pi_")));
        let proto = grads.get(vars["prototypes"].as_tensor()).unwrap();
        assert!(
            sum_abs(proto) > 0.0,
            "{ablation:?}: C gets gradient through the STE"
        );
    }
}

#[test]
fn empty_scene_gives_zero_interaction() {
    let cfg = cfg();
    let m = model(&cfg, ClusteringMode::Anchored);
    let s = batch(&[(0, 1, "empty"), (4, 2, "four")], 5, cfg.hidden);
    let (g, p) = run(&m, &s);
    assert!(g.sample_entries(0).unwrap().is_empty());
    assert!(
        flat(&p.interaction.get(0).unwrap())
            .iter()
            .all(|&x| x == 0.0)
    );
}

/// Sizes and timings for the report (`cargo test --release --test pooling -- --nocapture`).
#[test]
fn measured_numbers_for_a_twelve_agent_scene() {
    let cfg = common::v1_default(); // d = 64, s = 8, H = 2, K = 10
    for mode in MODES {
        let m = model(&cfg, mode);
        let specs: Vec<(usize, u64, String)> = (0..32)
            .map(|i| (12, 100 + i as u64, format!("scene-{i}")))
            .collect();
        let refs: Vec<(usize, u64, &str)> = specs
            .iter()
            .map(|(n, s, id)| (*n, *s, id.as_str()))
            .collect();
        let s = batch(&refs, 12, cfg.hidden);
        let (g, _) = run(&m, &s);
        let nnz = g.tensor_incidence.nnz() as f64 / 32.0;
        let shortcuts = g.is_shortcut.iter().filter(|&&x| x).count() as f64 / 32.0;
        let reps = 5;
        let t0 = Instant::now();
        for _ in 0..reps {
            let _ = run(&m, &s);
        }
        let fwd = t0.elapsed().as_secs_f64() / reps as f64;
        let t1 = Instant::now();
        let (_, p) = run(&m, &s);
        let _ = p.interaction.sum_all().unwrap().backward().unwrap();
        let fb = t1.elapsed().as_secs_f64();
        println!(
            "{mode:?}: B = 32, N = 12, s = 8, d = 64: nnz/sample {nnz:.2} (of 96), shortcuts/sample {shortcuts:.2}; forming+pooling forward {:.2} ms, forward+backward {:.2} ms",
            fwd * 1e3,
            fb * 1e3
        );
        assert!(nnz > 0.0);
    }
}
