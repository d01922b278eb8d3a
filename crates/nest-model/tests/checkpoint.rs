//! safetensors checkpoints: save → load gives identical outputs, metadata holds the format
//! version and the configuration, corrupt or truncated files and mismatched models give
//! errors naming the problem (never a panic).

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::collections::HashMap;

use candle_core::{Device, Tensor};
use candle_nn::VarMap;
use common::{Rng, max_abs_diff, random_agents, vb};
use nest_model::checkpoint::{self, Checkpoint};
use nest_model::{AgentEncoder, ModelError, MultiModalPredictor, NestConfig, target_feature};

fn cfg() -> NestConfig {
    NestConfig {
        hidden: 16,
        heads: 2,
        encoder_layers: 1,
        ffn_hidden: 32,
        modes: 2,
        t_h: 4,
        t_f: 3,
        ..common::v1_default()
    }
}

struct Model {
    encoder: AgentEncoder,
    predictor: MultiModalPredictor,
}

fn build(cfg: &NestConfig, varmap: &VarMap) -> Model {
    Model {
        encoder: AgentEncoder::new(cfg, vb(varmap).pp("agent_encoder")).unwrap(),
        predictor: MultiModalPredictor::new(cfg, vb(varmap).pp("predictor")).unwrap(),
    }
}

fn outputs(model: &Model) -> Vec<Tensor> {
    let mut rng = Rng::new(11);
    let x = random_agents(&mut rng, 2, 3, 4, 1);
    let fa = model
        .encoder
        .forward(&x.agents, &x.mask, &x.valid, &x.class)
        .unwrap();
    let f0 = target_feature(&fa).unwrap();
    let p = model.predictor.forward(&f0, &f0).unwrap();
    vec![fa, p.loc, p.scale, p.probs]
}

fn temp_path(name: &str) -> std::path::PathBuf {
    std::env::temp_dir().join(format!(
        "nest-model-{}-{name}.safetensors",
        std::process::id()
    ))
}

#[test]
fn save_then_load_gives_identical_outputs_and_metadata() {
    let c = cfg();
    let saved = VarMap::new();
    let model = build(&c, &saved);
    let path = temp_path("roundtrip");
    checkpoint::save(&saved, &c, &path).unwrap();

    let loaded = VarMap::new();
    let fresh = build(&c, &loaded);
    // A fresh model differs before loading ...
    assert!(max_abs_diff(&outputs(&model)[1], &outputs(&fresh)[1]) > 1e-4);
    let config = checkpoint::load(&loaded, &path).unwrap();
    assert_eq!(config, c);
    // ... and is identical after.
    for (a, b) in outputs(&model).iter().zip(outputs(&fresh).iter()) {
        assert_eq!(max_abs_diff(a, b), 0.0);
    }

    // The file is plain safetensors: names are module paths, metadata as documented.
    let bytes = std::fs::read(&path).unwrap();
    let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    let mut names = st.names();
    names.sort();
    assert!(names.contains(&"agent_encoder.layers.0.self_attn.in_proj_weight"));
    assert!(names.contains(&"predictor.generators.1.head.bias"));
    assert_eq!(names.len(), saved.data().lock().unwrap().len());
    let (_, header) = safetensors::SafeTensors::read_metadata(&bytes).unwrap();
    let meta = header.metadata().as_ref().unwrap();
    assert_eq!(meta["format_version"], "2");
    assert_eq!(NestConfig::from_json(&meta["config"]).unwrap(), c);
    let ckpt = Checkpoint::read(&path, &Device::Cpu).unwrap();
    assert_eq!(
        ckpt.get("agent_encoder.input_proj.weight").unwrap().dims(),
        &[16, 8]
    );
    std::fs::remove_file(&path).unwrap();
}

#[test]
fn truncated_and_random_bytes_are_errors_not_panics() {
    let c = cfg();
    let varmap = VarMap::new();
    let _ = build(&c, &varmap);
    let bytes = checkpoint::to_bytes(&varmap, &c).unwrap();
    assert!(Checkpoint::from_bytes(&bytes, &Device::Cpu).is_ok());
    let header_len = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let mut cuts: Vec<usize> = vec![0, 1, 7, 8, 9, 8 + header_len / 2, 8 + header_len];
    cuts.extend((1..20).map(|i| bytes.len() * i / 20));
    cuts.push(bytes.len() - 1);
    for cut in cuts {
        match Checkpoint::from_bytes(&bytes[..cut], &Device::Cpu) {
            Err(ModelError::Checkpoint { reason, .. }) => assert!(!reason.is_empty()),
            other => panic!("cut at {cut}: {other:?}"),
        }
    }
    let mut rng = Rng::new(3);
    for len in [0usize, 5, 64, 4096] {
        let noise: Vec<u8> = (0..len).map(|_| rng.next_u64() as u8).collect();
        assert!(matches!(
            Checkpoint::from_bytes(&noise, &Device::Cpu),
            Err(ModelError::Checkpoint { .. })
        ));
    }
    // Flipping bytes of the header gives an error, never a panic.
    for i in (8..8 + header_len).step_by(7) {
        let mut broken = bytes.clone();
        broken[i] ^= 0x5a;
        let _ = Checkpoint::from_bytes(&broken, &Device::Cpu);
    }
    // A missing file names the path.
    let missing = temp_path("does-not-exist");
    match checkpoint::load(&varmap, &missing) {
        Err(e @ ModelError::Checkpoint { .. }) => {
            assert!(e.to_string().contains("does-not-exist"), "{e}")
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn a_mismatched_model_lists_every_problem_and_loads_nothing() {
    let saved = VarMap::new();
    let _ = build(&cfg(), &saved);
    let bytes = checkpoint::to_bytes(&saved, &cfg()).unwrap();
    let ckpt = Checkpoint::from_bytes(&bytes, &Device::Cpu).unwrap();

    // Two encoder layers (missing layer 1), wider feed-forward (shape mismatch), three modes
    // (missing generator 2).
    let other_cfg = NestConfig {
        encoder_layers: 2,
        ffn_hidden: 24,
        modes: 3,
        ..cfg()
    };
    let other = VarMap::new();
    let model = build(&other_cfg, &other);
    let before = outputs(&model);
    match ckpt.load_into(&other) {
        Err(ModelError::CheckpointMismatch {
            missing,
            unexpected,
            mismatched,
        }) => {
            assert!(missing.contains(&"agent_encoder.layers.1.linear1.weight".to_string()));
            assert!(missing.contains(&"predictor.generators.2.fc1.weight".to_string()));
            // 12 tensors of encoder layer 1 + 6 of generator 2.
            assert_eq!(missing.len(), 18, "{missing:?}");
            assert!(unexpected.is_empty(), "{unexpected:?}");
            // linear1.{weight,bias}, linear2.weight of layer 0.
            assert_eq!(mismatched.len(), 3, "{mismatched:?}");
            assert!(
                mismatched.iter().any(|m| m.starts_with(
                    "agent_encoder.layers.0.linear1.weight: file [32, 16] vs model [24, 16]"
                )),
                "{mismatched:?}"
            );
        }
        other => panic!("{other:?}"),
    }
    // Nothing was written.
    for (a, b) in before.iter().zip(outputs(&model).iter()) {
        assert_eq!(max_abs_diff(a, b), 0.0);
    }

    // A smaller model: the extra tensors are unexpected, and the message names them.
    let small = VarMap::new();
    let _ = AgentEncoder::new(&cfg(), vb(&small).pp("agent_encoder")).unwrap();
    let err = ckpt.load_into(&small).unwrap_err();
    let msg = err.to_string();
    assert!(
        msg.contains("unexpected [predictor.generators.0.fc1.bias"),
        "{msg}"
    );
    assert!(!msg.contains("missing"), "{msg}");
}

#[test]
fn wrong_format_version_or_config_metadata_is_rejected() {
    let varmap = VarMap::new();
    let _ = build(&cfg(), &varmap);
    let tensors: HashMap<String, Tensor> = varmap
        .data()
        .lock()
        .unwrap()
        .iter()
        .map(|(n, v)| (n.clone(), v.as_tensor().clone()))
        .collect();
    let write = |meta: Option<HashMap<String, String>>| -> Vec<u8> {
        safetensors::serialize(tensors.iter().map(|(n, t)| (n.clone(), t)), meta).unwrap()
    };
    let config = cfg().to_json().unwrap();
    let cases = [
        (None, "no metadata"),
        (
            Some(HashMap::from([("config".to_string(), config.clone())])),
            "no format_version",
        ),
        (
            Some(HashMap::from([
                ("format_version".to_string(), "3".to_string()),
                ("config".to_string(), config.clone()),
            ])),
            "format_version \"3\"",
        ),
        (
            // A format-2 configuration under format 1's version is not read as format 1.
            Some(HashMap::from([
                ("format_version".to_string(), "1".to_string()),
                ("config".to_string(), config.clone()),
            ])),
            "format-1",
        ),
        (
            Some(HashMap::from([(
                "format_version".to_string(),
                "1".to_string(),
            )])),
            "no config",
        ),
        (
            Some(HashMap::from([
                ("format_version".to_string(), "2".to_string()),
                ("config".to_string(), r#"{"hidden": 3}"#.to_string()),
            ])),
            "hidden",
        ),
        (
            Some(HashMap::from([
                ("format_version".to_string(), "1".to_string()),
                ("config".to_string(), r#"{"hidden": 3}"#.to_string()),
            ])),
            "hidden",
        ),
    ];
    for (meta, expected) in cases {
        match Checkpoint::from_bytes(&write(meta), &Device::Cpu) {
            Err(ModelError::Checkpoint { reason, .. }) => {
                assert!(
                    reason.contains(expected),
                    "{reason} should mention {expected}"
                )
            }
            other => panic!("{expected}: {other:?}"),
        }
    }
}

#[test]
fn a_huge_mismatch_is_counted_with_the_first_ten_names() {
    let saved = VarMap::new();
    let _ = build(&cfg(), &saved);
    let ckpt = Checkpoint::from_bytes(&checkpoint::to_bytes(&saved, &cfg()).unwrap(), &Device::Cpu)
        .unwrap();
    // 60 modes instead of 2: 58 generators of 6 tensors each are missing.
    let other_cfg = NestConfig { modes: 60, ..cfg() };
    let other = VarMap::new();
    let _ = build(&other_cfg, &other);
    let msg = ckpt.load_into(&other).unwrap_err().to_string();
    assert!(msg.contains("348 missing ["), "{msg}");
    assert!(msg.contains("... (338 more)]"), "{msg}");
    assert_eq!(msg.matches("predictor.generators.").count(), 10, "{msg}");
    assert!(msg.len() < 1000, "{} bytes: {msg}", msg.len());
}

#[test]
fn non_finite_weights_are_rejected_naming_the_tensor() {
    for (value, shown) in [(f32::NAN, "NaN"), (f32::INFINITY, "inf")] {
        let varmap = VarMap::new();
        let _ = build(&cfg(), &varmap);
        {
            let vars = varmap.data().lock().unwrap();
            let var = &vars["predictor.generators.1.head.bias"];
            let mut values = vec![0.5f32; var.elem_count()];
            values[3] = value;
            var.set(&Tensor::from_vec(values, var.dims(), &Device::Cpu).unwrap())
                .unwrap();
        }
        let bytes = checkpoint::to_bytes(&varmap, &cfg()).unwrap();
        match Checkpoint::from_bytes(&bytes, &Device::Cpu) {
            Err(ModelError::Checkpoint { reason, .. }) => {
                assert!(
                    reason.starts_with("tensor predictor.generators.1.head.bias ["),
                    "{reason}"
                );
                assert!(
                    reason.contains(&format!("element 3 is {shown}")),
                    "{reason}"
                );
            }
            other => panic!("expected a checkpoint error, got {other:?}"),
        }
    }
}

#[test]
fn a_failed_write_leaves_no_temporary_file() {
    let dir = std::env::temp_dir().join(format!("nest-model-failed-write-{}", std::process::id()));
    std::fs::remove_dir_all(&dir).ok();
    // The target name is a non-empty directory: the rename fails after the temporary file
    // was written (as a full disk fails the write itself).
    let path = dir.join("last.safetensors");
    std::fs::create_dir_all(path.join("occupied")).unwrap();
    let varmap = VarMap::new();
    let _ = build(&cfg(), &varmap);
    let err = checkpoint::save(&varmap, &cfg(), &path).unwrap_err();
    assert!(matches!(err, ModelError::Checkpoint { .. }), "{err}");
    assert!(!dir.join("last.safetensors.tmp").exists());
    assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 1);
    std::fs::remove_dir_all(&dir).ok();
}
