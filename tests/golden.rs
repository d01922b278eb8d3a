//! Parity with the PyTorch twin (`python/nest_torch`) through golden vectors, in both
//! directions, without PyTorch at test time.
//!
//! `tests/golden/<checkpoint>.safetensors` was written by `python/scripts/make_golden.py`: a
//! batch of real test samples (readable as a `nest-batch-1` batch file) with everything the
//! PyTorch module computed on it from a shipped checkpoint (`F_a`, `C`, `α`, `β`, `η`, the
//! hard incidence and its shortcuts, `F_i`, `F_c`, `loc`, `scale`, `logits`, `probs`). The Rust
//! model (the candle path and the inference fast path) must give the same values to a relative
//! 1e-5 (`|rust − torch| ≤ 1e-5 · max(1, |torch|)`) and the same memberships exactly.
//!
//! `tests/golden/torch-step.safetensors` is a checkpoint **saved by PyTorch** after one AdamW
//! step from `weights/eth_ucy-zara1.safetensors`; `torch-step-outputs.safetensors` holds what
//! PyTorch computes with it. Rust must load it strictly and reproduce those outputs.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::collections::BTreeMap;
use std::path::Path;

use candle_core::Device;
use common::{gather, host, load, root};
use nest::data::Batch;
use nest::model::{Checkpoint, Sampling};
use safetensors::{Dtype, SafeTensors};

/// Every f32 tensor of a golden file, flattened, and its metadata.
fn golden(path: &Path) -> (BTreeMap<String, Vec<f32>>, BTreeMap<String, String>) {
    let bytes = std::fs::read(path).unwrap();
    let (_, header) = SafeTensors::read_metadata(&bytes).unwrap();
    let meta = header
        .metadata()
        .as_ref()
        .map(|m| m.iter().map(|(k, v)| (k.clone(), v.clone())).collect())
        .unwrap_or_default();
    let st = SafeTensors::deserialize(&bytes).unwrap();
    let tensors = st
        .tensors()
        .into_iter()
        .filter(|(_, v)| v.dtype() == Dtype::F32)
        .map(|(name, v)| {
            let values = v
                .data()
                .chunks_exact(4)
                .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                .collect();
            (name, values)
        })
        .collect();
    (tensors, meta)
}

/// Asserts `|got − want| ≤ 1e-5 · max(1, |want|)` everywhere (where `keep` is true).
fn close(label: &str, what: &str, got: &[f32], want: &[f32], keep: Option<&[bool]>) {
    assert_eq!(got.len(), want.len(), "{label}: {what}: lengths");
    for (i, (&g, &w)) in got.iter().zip(want).enumerate() {
        if keep.is_some_and(|k| !k[i]) {
            continue;
        }
        let tol = 1e-5 * f64::from(w.abs()).max(1.0);
        assert!(
            f64::from((g - w).abs()) <= tol,
            "{label}: {what}[{i}] rust {g} vs torch {w}"
        );
    }
}

/// Checks the candle path and the fast path of `ckpt` against the golden file `file`.
fn check(label: &str, ckpt: &Path, file: &Path) {
    let (want, _) = golden(file);
    let (batch, _) = Batch::read_safetensors(file, &Device::Cpu).unwrap();
    let (model, fast) = load(ckpt);
    let out = model.forward(&batch, Sampling::Eval { seed: 0 }).unwrap();
    let got = fast.forward(&batch).unwrap();
    let outputs = [
        ("loc", host(&out.prediction.loc), &got.loc),
        ("scale", host(&out.prediction.scale), &got.scale),
        ("logits", host(&out.prediction.logits), &got.logits),
        ("probs", host(&out.prediction.probs), &got.probs),
        ("fa", host(&out.agent_features), &got.agent_features),
        ("interaction", host(&out.interaction), &got.interaction),
        ("context", host(&out.context), &got.context),
    ];
    for (name, candle, fast_values) in &outputs {
        let torch = &want[*name];
        close(label, &format!("{name} (candle)"), candle, torch, None);
        close(label, &format!("{name} (fast)"), fast_values, torch, None);
    }
    match &out.hypergraph {
        Some(graph) => {
            let (n, s) = (graph.agents, graph.hyperedges);
            let valid: Vec<bool> = host(&batch.agent_valid).iter().map(|&v| v > 0.5).collect();
            let valid_cells: Vec<bool> = valid
                .iter()
                .flat_map(|&v| std::iter::repeat_n(v, s))
                .collect();
            let mut incidence = vec![0f32; graph.batch * n * s];
            let mut shortcut = vec![0f32; graph.batch * n * s];
            for ((v, e, _), &sc) in graph.incidence.incidence.entries().zip(&graph.is_shortcut) {
                incidence[v * s + e % s] = 1.0;
                shortcut[v * s + e % s] = if sc { 1.0 } else { 0.0 };
            }
            assert_eq!(incidence, want["incidence"], "{label}: incidence (candle)");
            assert_eq!(shortcut, want["shortcut"], "{label}: shortcuts (candle)");
            let fast_inc: Vec<f32> = gather(&got.hypergraphs, |g| &g.incidence)
                .into_iter()
                .map(f32::from)
                .collect();
            assert_eq!(fast_inc, want["incidence"], "{label}: incidence (fast)");
            if let Some(eta) = &graph.eta {
                assert_eq!(host(eta), want["eta"], "{label}: eta bit for bit");
            }
            close(
                label,
                "C (candle)",
                &host(&graph.clustering),
                &want["clustering"],
                None,
            );
            close(
                label,
                "alpha (candle)",
                &host(&graph.alpha),
                &want["alpha"],
                Some(&valid),
            );
            close(
                label,
                "beta (candle)",
                &host(&graph.beta),
                &want["beta"],
                Some(&valid),
            );
            let fast_c: Vec<f32> = gather(&got.hypergraphs, |g| &g.clustering);
            close(
                label,
                "C (fast)",
                &fast_c,
                &want["clustering"],
                Some(&valid_cells),
            );
            let fast_alpha: Vec<f32> = gather(&got.hypergraphs, |g| &g.alpha);
            close(
                label,
                "alpha (fast)",
                &fast_alpha,
                &want["alpha"],
                Some(&valid),
            );
        }
        None => assert!(
            !want.contains_key("incidence"),
            "{label}: the golden file has a hypergraph, the model none"
        ),
    }
}

#[test]
fn rust_matches_pytorch_on_every_golden_checkpoint() {
    let names = [
        "eth_ucy-eth",
        "eth_ucy-zara1",
        "highway",
        "highway-ablation-A",
        "highway-ablation-B",
        "highway-ablation-C",
    ];
    for name in names {
        let file = root().join(format!("tests/golden/{name}.safetensors"));
        let (_, meta) = golden(&file);
        assert_eq!(meta["checkpoint"], format!("weights/{name}.safetensors"));
        check(name, &root().join(&meta["checkpoint"]), &file);
    }
}

#[test]
fn a_checkpoint_saved_by_pytorch_after_one_step_loads_and_predicts_alike() {
    let step = root().join("tests/golden/torch-step.safetensors");
    let file = root().join("tests/golden/torch-step-outputs.safetensors");
    // Loads strictly (every key, every shape) through the ordinary checkpoint path.
    check("torch-step", &step, &file);
    // And it is a different model from the one it started from: the step moved the weights.
    let before = Checkpoint::read(
        root().join("weights/eth_ucy-zara1.safetensors"),
        &Device::Cpu,
    )
    .unwrap();
    let after = Checkpoint::read(&step, &Device::Cpu).unwrap();
    assert_eq!(before.config, after.config);
    let moved = before
        .names()
        .iter()
        .filter(|name| {
            let a = host(before.get(name).unwrap());
            let b = host(after.get(name).unwrap());
            a != b
        })
        .count();
    assert!(
        moved > before.names().len() / 2,
        "only {moved} tensors moved"
    );
}
