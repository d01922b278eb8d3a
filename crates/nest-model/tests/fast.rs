//! The inference fast path (`nest_model::FastNest`) equals the candle model it was taken from:
//!
//! - on every shipped checkpoint: the five ETH/UCY folds on 64 evenly spaced test samples of
//!   their own fold (bundled data), the four highway models on the 48 real test samples of
//!   `tests/golden/batches/highway-test-48.safetensors` (made by `cargo xtask data batch`, see
//!   `tests/golden/README.md`);
//! - on a seeded model (`seeded_var_builder`) for every value of every option the fast path
//!   reads (`Clustering` of both kinds with the anchored `σ`, `ClusteringScore`, `Readout`,
//!   `VertexUpdate`, `AlphaContext`, `Decoder`, `cv_prior`) on 64 real zara1 test samples, and
//!   for every ablation A–F on the highway batch (which has lanes, so D differs from F).
//!
//! Compared: `loc`, `scale`, `probs`, `F_a`, `F_i`, `F_c` to a relative 1e-5
//! (`|fast − candle| ≤ 1e-5 · max(1, |candle|)`), `C` to the same, and the hard incidence entry
//! by entry. Where a tensor differs by more, both f32 paths are measured against the same
//! model in f64: the fast path must then be as close to it as the candle path, within 1.5
//! times the candle path's own f32 error (the pairwise ablation C of the highway models
//! amplifies f32 rounding to about 1.7e-5 relative in `F_a` on either path).
//!
//! What the fast path does not compute is refused with a `ModelError::Config`, not
//! approximated: a counterfactual hypergraph and weights of another dtype than f32.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use candle_core::{DType, Device, Tensor};
use candle_nn::{VarBuilder, VarMap};
use common::flat as host;
use nest_data::eth_ucy::{EthUcy, Fold, bundled_root};
use nest_data::{Batch, Dataset, SampleSpec, Split};
use nest_model::checkpoint::load_tensors_into;
use nest_model::{
    ANCHOR_SIGMA, Ablation, AlphaContext, Checkpoint, Clustering, ClusteringMode, ClusteringScore,
    Decoder, FastNest, HypergraphMode, ModelError, NestConfig, NestModel, Readout, Sampling,
    VertexUpdate, seeded_var_builder,
};

/// The workspace root.
fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// A model for `config` with its variables in `dtype`, filled by `fill`.
fn model_in(config: &NestConfig, dtype: DType, fill: impl FnOnce(&VarMap)) -> NestModel {
    let varmap = VarMap::new();
    let model = NestModel::new(
        config,
        VarBuilder::from_varmap(&varmap, dtype, &Device::Cpu),
    )
    .unwrap();
    fill(&varmap);
    model
}

/// The checkpoint at `path` as the candle model in `dtype`.
fn load_in(path: &Path, dtype: DType) -> NestModel {
    let ckpt = Checkpoint::read(path, &Device::Cpu).unwrap();
    model_in(&ckpt.config, dtype, |v| ckpt.load_into(v).unwrap())
}

/// The same network as `varmap` holds, in f64 (every variable converted): the reference that
/// both f32 paths are measured against.
fn f64_model(config: &NestConfig, varmap: &VarMap) -> NestModel {
    let tensors: BTreeMap<String, Tensor> = varmap
        .data()
        .lock()
        .unwrap()
        .iter()
        .map(|(k, v)| (k.clone(), v.as_tensor().clone()))
        .collect();
    model_in(config, DType::F64, |wide| {
        load_tensors_into(&tensors, wide).unwrap()
    })
}

/// A seeded model of `config` (f32) and its variables.
fn seeded(config: &NestConfig, seed: u64) -> (NestModel, VarMap) {
    let varmap = VarMap::new();
    let model = NestModel::new(
        config,
        seeded_var_builder(&varmap, seed, DType::F32, &Device::Cpu),
    )
    .unwrap();
    (model, varmap)
}

/// The largest `|a − b| / max(1, |b|)`.
fn worst(a: &[f32], b: &[f32]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(&x, &y)| f64::from((x - y).abs()) / f64::from(y.abs()).max(1.0))
        .fold(0.0, f64::max)
}

/// Compares the fast path of `model` with `model`; `wide` builds the same model in f64, used
/// only where the two f32 paths differ by more than 1e-5.
fn compare(label: &str, model: &NestModel, wide: impl Fn() -> NestModel, batch: &Batch) {
    let fast = FastNest::from_model(model).unwrap();
    let want = model.forward(batch, Sampling::Eval { seed: 0 }).unwrap();
    let got = fast.forward(batch).unwrap();
    let mut reference = None;
    let checks = [
        ("loc", host(&want.prediction.loc), &got.loc),
        ("scale", host(&want.prediction.scale), &got.scale),
        ("probs", host(&want.prediction.probs), &got.probs),
        ("F_a", host(&want.agent_features), &got.agent_features),
        ("F_i", host(&want.interaction), &got.interaction),
        ("F_c", host(&want.context), &got.context),
    ];
    for (k, (what, candle, fast)) in checks.iter().enumerate() {
        let w = worst(fast, candle);
        eprintln!("{label}: {what} worst relative difference {w:.2e}");
        if w <= 1e-5 {
            continue;
        }
        let exact: &Vec<Vec<f32>> = reference.get_or_insert_with(|| {
            let out = wide()
                .forward(
                    &batch.to_dtype(DType::F64).unwrap(),
                    Sampling::Eval { seed: 0 },
                )
                .unwrap();
            [
                &out.prediction.loc,
                &out.prediction.scale,
                &out.prediction.probs,
                &out.agent_features,
                &out.interaction,
                &out.context,
            ]
            .map(host)
            .to_vec()
        });
        let (fast_err, candle_err) = (worst(fast, &exact[k]), worst(candle, &exact[k]));
        eprintln!("{label}: {what} against f64: fast {fast_err:.2e}, candle {candle_err:.2e}");
        assert!(
            fast_err <= 1.5 * candle_err,
            "{label}: {what} differs from candle by {w:e} (relative) and from f64 by \
             {fast_err:e}, candle's f32 error being {candle_err:e}"
        );
    }
    if let Some(graph) = &want.hypergraph {
        let (n, s) = (graph.agents, graph.hyperedges);
        let mut dense = vec![0u8; graph.batch * n * s];
        for (v, e, _) in graph.incidence.incidence.entries() {
            dense[v * s + e % s] = 1;
        }
        let fast_dense: Vec<u8> = got
            .hypergraphs
            .iter()
            .flat_map(|g| g.incidence.clone())
            .collect();
        let differ = dense
            .iter()
            .zip(&fast_dense)
            .filter(|(a, b)| a != b)
            .count();
        assert_eq!(differ, 0, "{label}: {differ} memberships differ");
        let c = host(&graph.clustering);
        let fast_c: Vec<f32> = got
            .hypergraphs
            .iter()
            .flat_map(|g| g.clustering.clone())
            .collect();
        let w = worst(&fast_c, &c);
        assert!(w <= 1e-5, "{label}: C differs by {w:e}");
    } else {
        assert!(
            got.hypergraphs.is_empty(),
            "{label}: no hypergraph expected"
        );
    }
}

/// The shipped checkpoint of `name` (`weights/{name}.safetensors`).
fn shipped(name: &str) -> PathBuf {
    root().join(format!("weights/{name}.safetensors"))
}

/// 64 evenly spaced zara1 test samples, one batch, and the shipped zara1 configuration.
fn zara1_batch() -> (Batch, NestConfig) {
    let config = Checkpoint::read(shipped("eth_ucy-zara1"), &Device::Cpu)
        .unwrap()
        .config;
    let spec = config.sample_spec(&SampleSpec::eth_ucy()).unwrap();
    let data = EthUcy::load(&bundled_root(), Fold::Zara1, Split::Test, &spec).unwrap();
    let n = data.len();
    let samples: Vec<_> = (0..64).map(|i| data.get(i * n / 64).unwrap()).collect();
    (Batch::collate(&samples, &Device::Cpu).unwrap(), config)
}

/// The 48 real highway test samples (with lanes).
fn highway_batch() -> Batch {
    let (batch, _) = Batch::read_safetensors(
        &root().join("tests/golden/batches/highway-test-48.safetensors"),
        &Device::Cpu,
    )
    .unwrap();
    assert!(batch.lanes.is_some(), "the highway batch has lanes");
    batch
}

#[test]
fn fast_path_equals_candle_on_every_eth_ucy_fold() {
    for fold in Fold::ALL {
        let path = shipped(&format!("eth_ucy-{}", fold.name()));
        let model = load_in(&path, DType::F32);
        let spec = model.config().sample_spec(&SampleSpec::eth_ucy()).unwrap();
        let data = EthUcy::load(&bundled_root(), fold, Split::Test, &spec).unwrap();
        let n = data.len();
        let samples: Vec<_> = (0..64).map(|i| data.get(i * n / 64).unwrap()).collect();
        for (k, chunk) in samples.chunks(32).enumerate() {
            let batch = Batch::collate(chunk, &Device::Cpu).unwrap();
            compare(
                &format!("{} batch {k}", fold.name()),
                &model,
                || load_in(&path, DType::F64),
                &batch,
            );
        }
    }
}

#[test]
fn fast_path_equals_candle_on_every_highway_model() {
    let batch = highway_batch();
    for name in [
        "highway",
        "highway-ablation-A",
        "highway-ablation-B",
        "highway-ablation-C",
    ] {
        let path = shipped(name);
        let model = load_in(&path, DType::F32);
        compare(name, &model, || load_in(&path, DType::F64), &batch);
    }
}

/// The shipped Argoverse 1 model (20 -> 30 steps at 10 Hz, no lanes) on the samples of the
/// generated fixture sequences (`crates/nest-data/scripts/argoverse1_fixtures.py`; the real
/// sequences are not redistributable), every target of both layouts.
#[test]
fn fast_path_equals_candle_on_the_argoverse1_model() {
    let path = shipped("argoverse1");
    let model = load_in(&path, DType::F32);
    let spec = model
        .config()
        .sample_spec(&SampleSpec::argoverse1())
        .unwrap();
    let fixtures = root().join("crates/nest-data/tests/fixtures/argoverse1");
    let mut samples = Vec::new();
    for (dir, split) in [
        ("released", Split::Train),
        ("released", Split::Val),
        ("numbered", Split::Train),
        ("numbered", Split::Test),
    ] {
        let options = nest_data::argoverse1::Argoverse1Options {
            extra_targets: true,
        };
        let data =
            nest_data::argoverse1::Argoverse1::load(&fixtures.join(dir), split, &spec, &options)
                .unwrap();
        samples.extend((0..data.len()).map(|i| data.get(i).unwrap()));
    }
    assert!(samples.len() >= 4, "{} samples", samples.len());
    let batch = Batch::collate(&samples, &Device::Cpu).unwrap();
    compare("argoverse1", &model, || load_in(&path, DType::F64), &batch);
}

#[test]
fn fast_path_of_a_checkpoint_equals_that_of_its_model() {
    let path = shipped("eth_ucy-zara1");
    let ckpt = Checkpoint::read(&path, &Device::Cpu).unwrap();
    let (batch, _) = zara1_batch();
    let of_ckpt = FastNest::from_checkpoint(&ckpt).unwrap().forward(&batch);
    let model = load_in(&path, DType::F32);
    let of_model = FastNest::from_model(&model).unwrap().forward(&batch);
    let (a, b) = (of_ckpt.unwrap(), of_model.unwrap());
    assert_eq!(a.loc, b.loc);
    assert_eq!(a.scale, b.scale);
    assert_eq!(a.probs, b.probs);
}

#[test]
fn fast_path_is_independent_of_batching_and_threads() {
    let ckpt = Checkpoint::read(shipped("eth_ucy-zara1"), &Device::Cpu).unwrap();
    let fast = FastNest::from_checkpoint(&ckpt).unwrap();
    let (batch, _) = Batch::read_safetensors(
        &root().join("tests/golden/batches/eth_ucy-zara1-test.safetensors"),
        &Device::Cpu,
    )
    .unwrap();
    let whole = fast.forward(&batch).unwrap();
    let one_thread = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap()
        .install(|| fast.forward(&batch).unwrap());
    assert_eq!(whole.loc, one_thread.loc);
    assert_eq!(whole.probs, one_thread.probs);
}

/// The configurations of [`fast_path_equals_candle_for_every_option`]: the shipped zara1
/// configuration with one option changed, every value of every option the fast path reads.
fn option_cases(base: &NestConfig) -> Vec<(String, NestConfig)> {
    let mut cases = Vec::new();
    let mut case = |label: String, cfg: NestConfig| cases.push((label, cfg));
    // The two kinds of `C`: the prototypes with the shipped settings' score, and the base's own
    // anchored variant (zara1: `σ` 5 m).
    let kinds = [
        Clustering::of_mode(ClusteringMode::Prototypes),
        base.clustering,
    ];
    for clustering in kinds {
        for alpha_context in [AlphaContext::Row, AlphaContext::Scene, AlphaContext::Ranked] {
            case(
                format!("{clustering:?} / {alpha_context:?}"),
                NestConfig {
                    clustering,
                    alpha_context,
                    ..base.clone()
                },
            );
        }
    }
    for score in [
        ClusteringScore::SigmoidDot,
        ClusteringScore::Cosine { temperature: 0.25 },
        ClusteringScore::CentredCosine { temperature: 0.07 },
    ] {
        case(
            format!("Prototypes / {score:?}"),
            NestConfig {
                clustering: Clustering::Prototypes { score },
                ..base.clone()
            },
        );
    }
    for readout in [Readout::Mean, Readout::Target, Readout::TargetRelative] {
        for clustering in kinds {
            case(
                format!("{clustering:?} / {readout:?}"),
                NestConfig {
                    clustering,
                    readout,
                    ..base.clone()
                },
            );
        }
    }
    for vertex_update in [VertexUpdate::Mlp, VertexUpdate::Residual] {
        case(
            format!("{vertex_update:?}"),
            NestConfig {
                vertex_update,
                ..base.clone()
            },
        );
    }
    for decoder in [Decoder::Offsets, Decoder::Kinematic] {
        for cv_prior in [false, true] {
            case(
                format!("{decoder:?} / cv_prior {cv_prior}"),
                NestConfig {
                    decoder,
                    cv_prior,
                    ..base.clone()
                },
            );
        }
    }
    // The anchored kernel's `σ`: the presets' 10 m and a pedestrian scale.
    for sigma in [ANCHOR_SIGMA, 1.5] {
        case(
            format!("Anchored / sigma {sigma}"),
            NestConfig {
                clustering: Clustering::Anchored { sigma },
                ..base.clone()
            },
        );
    }
    cases
}

/// The fast path of seeded models with every value of every option the fast path reads, on
/// 64 real zara1 test samples.
#[test]
fn fast_path_equals_candle_for_every_option() {
    let (batch, shipped) = zara1_batch();
    for (k, (label, cfg)) in option_cases(&shipped).into_iter().enumerate() {
        let (model, varmap) = seeded(&cfg, 17 + k as u64);
        compare(&label, &model, || f64_model(&cfg, &varmap), &batch);
    }
}

/// The fast path of seeded models of every ablation A–F of the shipped highway configuration,
/// on the highway batch (lanes: D drops the context fusion, E keeps one generator).
#[test]
fn fast_path_equals_candle_for_every_ablation() {
    let batch = highway_batch();
    let base = Checkpoint::read(shipped("highway"), &Device::Cpu)
        .unwrap()
        .config;
    for (k, ablation) in Ablation::ALL.into_iter().enumerate() {
        let cfg = NestConfig {
            ablation,
            ..base.clone()
        };
        let (model, varmap) = seeded(&cfg, 41 + k as u64);
        compare(
            &format!("ablation {}", ablation.letter()),
            &model,
            || f64_model(&cfg, &varmap),
            &batch,
        );
    }
}

/// Asserts that `result` is a refusal naming `field`.
fn assert_refused(result: nest_model::Result<FastNest>, field: &str) {
    match result {
        Err(ModelError::Config { field: f, reason }) => {
            assert_eq!(f, field, "refused for {f}: {reason}");
        }
        Err(e) => panic!("expected a refusal for {field}, got {e}"),
        Ok(_) => panic!("expected a refusal for {field}, got a fast path"),
    }
}

#[test]
fn fast_path_refuses_a_counterfactual_hypergraph() {
    let (_, cfg) = zara1_batch();
    for mode in [
        HypergraphMode::Empty,
        HypergraphMode::Random { seed: 3 },
        HypergraphMode::DegreePreserving { seed: 3 },
    ] {
        let (model, _) = seeded(&cfg, 5);
        let model = model.with_hypergraph_mode(mode);
        assert_refused(FastNest::from_model(&model), "hypergraph_mode");
    }
}

#[test]
fn fast_path_refuses_f64_weights() {
    let (_, cfg) = zara1_batch();
    let varmap = VarMap::new();
    let model = NestModel::new(
        &cfg,
        seeded_var_builder(&varmap, 5, DType::F64, &Device::Cpu),
    )
    .unwrap();
    assert_refused(FastNest::from_model(&model), "dtype");
}

#[test]
fn fast_path_of_a_variable_map_needs_every_tensor() {
    let (_, cfg) = zara1_batch();
    let (_, full) = seeded(&cfg, 5);
    assert!(FastNest::from_varmap(&cfg, &full).is_ok());
    // Ablation C's variables lack `forming.*` and `pooling.*` of the full model.
    let pairwise = NestConfig {
        ablation: Ablation::PairwiseGraph,
        ..cfg.clone()
    };
    let (_, partial) = seeded(&pairwise, 5);
    match FastNest::from_varmap(&cfg, &partial) {
        Err(ModelError::CheckpointMismatch { missing, .. }) => {
            assert!(missing.iter().any(|m| m.starts_with("forming.")));
        }
        other => panic!(
            "expected a checkpoint mismatch, got {:?}",
            other.map(|_| ())
        ),
    }
}
