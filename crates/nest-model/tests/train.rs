//! Training machinery: AdamW against its closed-form first steps, the schedule against its
//! formula, seeded initialisation (same seed, same weights, independent of build order, the
//! documented distribution), resume equal to an uninterrupted run, and a non-finite loss that
//! stops training while keeping the last good epoch.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use candle_core::{DType, Device, Tensor, Var};
use candle_nn::{VarBuilder, VarMap};
use nest_data::eth_ucy::{EthUcy, Fold, bundled_root};
use nest_data::{Dataset, Sample, SampleSpec, Split};
use nest_model::init::{SeededInit, parameter_seed, seeded_var_builder};
use nest_model::train::{AdamW, OptimConfig, Schedule, Silent, TrainOptions, Trainer};
use nest_model::{ModelError, NestConfig, NestModel};

fn small_config() -> NestConfig {
    NestConfig {
        hidden: 16,
        heads: 2,
        encoder_layers: 1,
        ffn_hidden: 32,
        hyperedges: 4,
        modes: 3,
        max_agents: Some(6),
        ..NestConfig::eth_ucy()
    }
}

/// Real zara1 test windows, the first `n` samples, as `small_config` reads them.
fn samples(n: usize) -> Vec<Sample> {
    let cfg = small_config();
    let spec = cfg.sample_spec(&SampleSpec::eth_ucy()).unwrap();
    let data = EthUcy::load(&bundled_root(), Fold::Zara1, Split::Test, &spec).unwrap();
    (0..n).map(|i| data.get(i).unwrap()).collect()
}

fn options(epochs: usize) -> TrainOptions {
    TrainOptions {
        epochs,
        batch_size: 16,
        lr: 3e-3,
        seed: 5,
        rotation_deg: 10.0,
        val_batch_size: 32,
        ..TrainOptions::default()
    }
}

fn weights(varmap: &VarMap) -> Vec<(String, Vec<f32>)> {
    let data = varmap.data().lock().unwrap();
    let mut out: Vec<(String, Vec<f32>)> = data
        .iter()
        .map(|(k, v)| {
            (
                k.clone(),
                v.flatten_all().unwrap().to_vec1::<f32>().unwrap(),
            )
        })
        .collect();
    out.sort_by(|a, b| a.0.cmp(&b.0));
    out
}

#[test]
fn adamw_first_steps_follow_the_closed_form() {
    // One matrix parameter p (decayed) and one vector q (not decayed), loss = Σ c ⊙ p + Σ e ⊙ q.
    // With a constant gradient g, m_t = (1 − β₁ᵗ) g and v_t = (1 − β₂ᵗ) g², so the bias-corrected
    // step is exactly g / (|g| + ε): p_t = p_{t−1} (1 − η λ) − η g / (|g| + ε).
    let varmap = VarMap::new();
    let p = Var::from_tensor(&Tensor::new(&[[1.0f32, -2.0], [0.5, 3.0]], &Device::Cpu).unwrap())
        .unwrap();
    let q = Var::from_tensor(&Tensor::new(&[0.25f32, -0.75], &Device::Cpu).unwrap()).unwrap();
    varmap.data().lock().unwrap().insert("p".into(), p.clone());
    varmap.data().lock().unwrap().insert("q".into(), q.clone());
    let c = Tensor::new(&[[0.3f32, -1.2], [2.0, -0.01]], &Device::Cpu).unwrap();
    let e = Tensor::new(&[-4.0f32, 0.6], &Device::Cpu).unwrap();
    let cfg = OptimConfig {
        weight_decay: 0.1,
        eps: 1e-8,
        ..OptimConfig::default()
    };
    let mut opt = AdamW::new(&varmap, cfg).unwrap();
    let lr = 0.01f64;
    let mut expect_p: Vec<f64> = vec![1.0, -2.0, 0.5, 3.0];
    let mut expect_q: Vec<f64> = vec![0.25, -0.75];
    let gp: Vec<f64> = vec![0.3, -1.2, 2.0, -0.01];
    let gq: Vec<f64> = vec![-4.0, 0.6];
    for _ in 0..3 {
        let loss = ((p.as_tensor() * &c).unwrap().sum_all().unwrap()
            + (q.as_tensor() * &e).unwrap().sum_all().unwrap())
        .unwrap();
        let grads = loss.backward().unwrap();
        let norm = opt.grad_norm(&grads).unwrap();
        let expected_norm = gp.iter().chain(&gq).map(|g| g * g).sum::<f64>().sqrt();
        assert!(
            (norm - expected_norm).abs() < 1e-5,
            "{norm} vs {expected_norm}"
        );
        opt.step(&grads, lr, 1.0).unwrap();
        for (x, g) in expect_p.iter_mut().zip(&gp) {
            *x = *x * (1.0 - lr * 0.1) - lr * g / (g.abs() + 1e-8);
        }
        for (x, g) in expect_q.iter_mut().zip(&gq) {
            *x -= lr * g / (g.abs() + 1e-8);
        }
    }
    let got_p = p.flatten_all().unwrap().to_vec1::<f32>().unwrap();
    let got_q = q.to_vec1::<f32>().unwrap();
    for (a, b) in got_p
        .iter()
        .zip(&expect_p)
        .chain(got_q.iter().zip(&expect_q))
    {
        assert!((f64::from(*a) - b).abs() < 1e-5, "{a} vs {b}");
    }
    assert_eq!(opt.steps(), 3);
}

#[test]
fn schedule_warms_up_linearly_then_follows_the_cosine() {
    let s = Schedule {
        base_lr: 1e-3,
        min_lr: 1e-5,
        warmup: 10,
        total: 110,
    };
    assert!((s.lr(0) - 1e-4).abs() < 1e-15);
    assert!((s.lr(9) - 1e-3).abs() < 1e-15);
    assert!((s.lr(10) - 1e-3).abs() < 1e-15);
    // Half way through the decay: η_min + (η − η_min) / 2.
    assert!((s.lr(60) - (1e-5 + 0.5 * (1e-3 - 1e-5))).abs() < 1e-15);
    assert!((s.lr(110) - 1e-5).abs() < 1e-15);
    assert!((s.lr(500) - 1e-5).abs() < 1e-15);
}

#[test]
fn seeded_initialisation_is_reproducible_and_order_independent() {
    let cfg = small_config();
    let build = |seed: u64| {
        let varmap = VarMap::new();
        NestModel::new(
            &cfg,
            seeded_var_builder(&varmap, seed, DType::F32, &Device::Cpu),
        )
        .unwrap();
        weights(&varmap)
    };
    assert_eq!(build(3), build(3));
    assert_ne!(build(3), build(4));
    // A parameter's value depends on its name, not on what was built before it.
    let varmap = VarMap::new();
    let vb = seeded_var_builder(&varmap, 3, DType::F32, &Device::Cpu);
    let _other = vb
        .pp("somewhere_else")
        .get_with_hints((7, 7), "weight", candle_nn::init::ZERO)
        .unwrap();
    NestModel::new(&cfg, vb).unwrap();
    let with_extra: Vec<_> = weights(&varmap)
        .into_iter()
        .filter(|(k, _)| !k.starts_with("somewhere_else"))
        .collect();
    assert_eq!(with_extra, build(3));
    // Distribution: torch.nn.Linear's U(−1/√in, 1/√in), mean near 0 for a large matrix.
    let t = SeededInit::initial_value(
        1,
        "x.weight",
        &candle_core::Shape::from((256, 64)),
        candle_nn::Init::Uniform {
            lo: -0.125,
            up: 0.125,
        },
        DType::F64,
        &Device::Cpu,
    )
    .unwrap()
    .flatten_all()
    .unwrap()
    .to_vec1::<f64>()
    .unwrap();
    assert!(t.iter().all(|v| (-0.125..0.125).contains(v)));
    let mean = t.iter().sum::<f64>() / t.len() as f64;
    let var = t.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / t.len() as f64;
    assert!(mean.abs() < 0.005, "{mean}");
    // Variance of U(−a, a) is a²/3.
    assert!((var - 0.125f64.powi(2) / 3.0).abs() < 2e-4, "{var}");
    assert_ne!(parameter_seed(1, "a"), parameter_seed(1, "b"));
}

#[test]
fn resuming_equals_an_uninterrupted_run() {
    let train = samples(48);
    let val = samples(64).split_off(48);
    let cfg = small_config();
    let dir = std::env::temp_dir().join(format!("nest-train-resume-{}", std::process::id()));
    let (a, b) = (dir.join("straight"), dir.join("resumed"));
    let _ = std::fs::remove_dir_all(&dir);

    let mut straight = Trainer::new(&cfg, &options(3), &a, &Device::Cpu).unwrap();
    let sa = straight.run(&train, &val, &mut Silent).unwrap();
    assert_eq!(sa.epochs_done, 3);

    // The same run, stopped after its first epoch (as a kill at the epoch boundary leaves it),
    // then resumed from disk in a new trainer.
    let mut first = Trainer::new(&cfg, &options(3), &b, &Device::Cpu).unwrap();
    first.run_for(&train, &val, 1, &mut Silent).unwrap();
    drop(first);
    let mut resumed = Trainer::resume(&b, None, &Device::Cpu).unwrap();
    assert_eq!(resumed.state().epochs_done, 1);
    let sb = resumed.run(&train, &val, &mut Silent).unwrap();
    assert_eq!(sb.epochs_done, 3);

    assert_eq!(weights(&resumed.varmap), weights(&straight.varmap));
    assert_eq!(sa.best, sb.best);
    assert_eq!(
        std::fs::read_to_string(a.join("log.jsonl"))
            .unwrap()
            .lines()
            .count(),
        3
    );
    let strip = |path: std::path::PathBuf| -> Vec<serde_json::Value> {
        std::fs::read_to_string(path)
            .unwrap()
            .lines()
            .map(|l| {
                let mut v: serde_json::Value = serde_json::from_str(l).unwrap();
                v.as_object_mut().unwrap().remove("seconds");
                v
            })
            .collect()
    };
    assert_eq!(strip(a.join("log.jsonl")), strip(b.join("log.jsonl")));
    assert!(b.join("best.safetensors").exists());
    let ckpt = nest_model::Checkpoint::read(b.join("last.safetensors"), &Device::Cpu).unwrap();
    assert_eq!(
        ckpt.metadata().get("run.seed").map(String::as_str),
        Some("5")
    );
    assert_eq!(
        ckpt.metadata().get("run.epochs_done").map(String::as_str),
        Some("3")
    );
    // The last checkpoint loads into a fresh model and equals the trainer's weights.
    let varmap = VarMap::new();
    NestModel::new(
        &cfg,
        VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu),
    )
    .unwrap();
    nest_model::checkpoint::load(&varmap, b.join("last.safetensors")).unwrap();
    assert_eq!(weights(&varmap), weights(&resumed.varmap));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn uninterrupted_runs_are_bit_identical() {
    let train = samples(32);
    let cfg = small_config();
    let dir = std::env::temp_dir().join(format!("nest-train-repeat-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let run = |name: &str| {
        let mut t = Trainer::new(&cfg, &options(2), dir.join(name), &Device::Cpu).unwrap();
        t.run(&train, &[], &mut Silent).unwrap();
        weights(&t.varmap)
    };
    let (a, b) = (run("a"), run("b"));
    assert_eq!(a, b);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_non_finite_loss_stops_training_and_keeps_the_last_epoch() {
    let good = samples(32);
    let cfg = small_config();
    let dir = std::env::temp_dir().join(format!("nest-train-nan-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let mut t = Trainer::new(&cfg, &options(1), &dir, &Device::Cpu).unwrap();
    t.run(&good, &[], &mut Silent).unwrap();
    let before = std::fs::read(dir.join("resume.safetensors")).unwrap();
    let mut bad = good.clone();
    for s in &mut bad {
        s.future[0][0] = f32::NAN;
    }
    let mut resumed = Trainer::resume(&dir, Some(2), &Device::Cpu).unwrap();
    let err = resumed.run(&bad, &[], &mut Silent).unwrap_err();
    assert!(matches!(err, ModelError::Train(_)), "{err}");
    let msg = err.to_string();
    assert!(
        msg.contains("non-finite") && msg.contains("epoch 2"),
        "{msg}"
    );
    assert_eq!(
        std::fs::read(dir.join("resume.safetensors")).unwrap(),
        before
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// A run folder written before issue 29 resumes: its resume file has no `format_version` and
/// its configuration in format 1's flat schema (made here from a run of this build by
/// rewriting that metadata alone, as the earlier build wrote it), and the resumed run equals
/// the one resumed from this build's own file.
#[test]
fn a_run_folder_of_format_1_resumes() {
    let train = samples(32);
    let val = samples(48).split_off(32);
    let cfg = small_config();
    let dir = std::env::temp_dir().join(format!("nest-train-v1-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let (new, old) = (dir.join("new"), dir.join("old"));
    let mut first = Trainer::new(&cfg, &options(2), &new, &Device::Cpu).unwrap();
    first.run_for(&train, &val, 1, &mut Silent).unwrap();
    drop(first);
    copy_dir(&new, &old);
    // The format-1 text of `small_config()`: the ETH/UCY settings, flat.
    let v1 = r#"{"hidden": 16, "heads": 2, "encoder_layers": 1, "ffn_hidden": 32,
        "hyperedges": 4, "modes": 20, "max_agents": 6, "t_h": 8, "t_f": 12,
        "clustering": "anchored", "clustering_score": "centred_cosine",
        "clustering_temperature": 0.07, "alpha_context": "ranked", "beta_max": 0.05,
        "beta_min": 0.01, "readout": "target", "vertex_update": "residual",
        "decoder": "kinematic", "wta_epsilon": 0.1, "size_prior_weight": 1.0,
        "size_prior_density": 0.3, "size_prior_members": 3.0}"#;
    let v1 = v1.replace("\"modes\": 20", &format!("\"modes\": {}", cfg.modes));
    assert_eq!(NestConfig::from_v1_json(&v1).unwrap(), cfg);
    let path = old.join("resume.safetensors");
    let bytes = std::fs::read(&path).unwrap();
    let (_, header) = safetensors::SafeTensors::read_metadata(&bytes).unwrap();
    let mut meta = header.metadata().clone().unwrap();
    assert_eq!(meta.remove("format_version").as_deref(), Some("2"));
    meta.insert("config".into(), v1);
    let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    let rewritten = safetensors::serialize(st.tensors(), Some(meta)).unwrap();
    std::fs::write(&path, rewritten).unwrap();

    let mut a = Trainer::resume(&new, None, &Device::Cpu).unwrap();
    let mut b = Trainer::resume(&old, None, &Device::Cpu).unwrap();
    assert_eq!(b.model.config(), &cfg);
    a.run(&train, &val, &mut Silent).unwrap();
    b.run(&train, &val, &mut Silent).unwrap();
    assert_eq!(weights(&a.varmap), weights(&b.varmap));
    std::fs::remove_dir_all(&dir).unwrap();
}

fn copy_dir(from: &std::path::Path, to: &std::path::Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        if entry.file_name() != "lock" {
            std::fs::copy(entry.path(), to.join(entry.file_name())).unwrap();
        }
    }
}
