//! The inference fast path (`nest_model::FastNest`) equals the candle model it was taken from,
//! on every shipped checkpoint: the five ETH/UCY folds on 64 evenly spaced test samples of
//! their own fold (bundled data), the four highway models on the 48 real test samples of
//! `tests/golden/batches/highway-test-48.safetensors` (made by `cargo xtask data batch`, see
//! `tests/golden/README.md`).
//!
//! Compared: `loc`, `scale`, `probs`, `F_a`, `F_i`, `F_c` to a relative 1e-5
//! (`|fast − candle| ≤ 1e-5 · max(1, |candle|)`), and the hard incidence entry by entry. Where
//! a tensor differs by more, both f32 paths are measured against the same model in f64: the
//! fast path must then be as close to it as the candle path, within 1.5 times the candle
//! path's own f32 error (the pairwise ablation C of the highway models amplifies f32
//! rounding to about 1.7e-5 relative in `F_a` on either path).

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use candle_core::{DType, Device};
use common::{f64_model, gather, host, load, load_f64, root};
use nest::data::eth_ucy::{EthUcy, Fold, bundled_root};
use nest::data::{Batch, Dataset, SampleSpec, Split};
use nest::model::{FastNest, NestModel, Sampling};

/// The largest `|a − b| / max(1, |b|)`.
fn worst(a: &[f32], b: &[f32]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(&x, &y)| f64::from((x - y).abs()) / f64::from(y.abs()).max(1.0))
        .fold(0.0, f64::max)
}

/// Compares `fast` with the candle `model`; `wide` builds the same model in f64, used only
/// where the two f32 paths differ by more than 1e-5.
fn compare(
    label: &str,
    model: &NestModel,
    wide: impl Fn() -> NestModel,
    fast: &FastNest,
    batch: &Batch,
) {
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
        let fast_dense: Vec<u8> = gather(&got.hypergraphs, |g| &g.incidence);
        let differ = dense
            .iter()
            .zip(&fast_dense)
            .filter(|(a, b)| a != b)
            .count();
        assert_eq!(differ, 0, "{label}: {differ} memberships differ");
        let c = host(&graph.clustering);
        let fast_c: Vec<f32> = gather(&got.hypergraphs, |g| &g.clustering);
        let w = worst(&fast_c, &c);
        assert!(w <= 1e-5, "{label}: C differs by {w:e}");
    } else {
        assert!(
            got.hypergraphs.is_empty(),
            "{label}: no hypergraph expected"
        );
    }
}

#[test]
fn fast_path_equals_candle_on_every_eth_ucy_fold() {
    for fold in Fold::ALL {
        let path = root().join(format!("weights/eth_ucy-{}.safetensors", fold.name()));
        let (model, fast) = load(&path);
        let spec = model.config().sample_spec(&SampleSpec::eth_ucy()).unwrap();
        let data = EthUcy::load(&bundled_root(), fold, Split::Test, &spec).unwrap();
        let n = data.len();
        let samples: Vec<_> = (0..64).map(|i| data.get(i * n / 64).unwrap()).collect();
        for (k, chunk) in samples.chunks(32).enumerate() {
            let batch = Batch::collate(chunk, &Device::Cpu).unwrap();
            compare(
                &format!("{} batch {k}", fold.name()),
                &model,
                || load_f64(&path),
                &fast,
                &batch,
            );
        }
    }
}

#[test]
fn fast_path_equals_candle_on_every_highway_model() {
    let (batch, _) = Batch::read_safetensors(
        &root().join("tests/golden/batches/highway-test-48.safetensors"),
        &Device::Cpu,
    )
    .unwrap();
    assert!(batch.lanes.is_some(), "the highway batch has lanes");
    for name in [
        "highway",
        "highway-ablation-A",
        "highway-ablation-B",
        "highway-ablation-C",
    ] {
        let path = root().join(format!("weights/{name}.safetensors"));
        let (model, fast) = load(&path);
        compare(name, &model, || load_f64(&path), &fast, &batch);
    }
}

#[test]
fn fast_path_is_independent_of_batching_and_threads() {
    let path = root().join("weights/eth_ucy-zara1.safetensors");
    let (_, fast) = load(&path);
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

/// The fast path of freshly initialised models (seeded) with the configuration options that no
/// shipped checkpoint may hold: both clustering variants, every `Π_α` context, the anchored
/// kernel's `σ` and the relative readout, on 64 real zara1 test samples.
#[test]
fn fast_path_equals_candle_for_every_clustering_and_alpha_context() {
    use candle_core::DType;
    use candle_nn::VarMap;
    use nest::model::{AlphaContext, Clustering, ClusteringScore, NestConfig, seeded_var_builder};
    let prototypes = Clustering::Prototypes {
        score: ClusteringScore::CentredCosine { temperature: 0.07 },
    };
    let anchored = |sigma| Clustering::Anchored { sigma };
    let shipped = nest::model::Checkpoint::read(
        root().join("weights/eth_ucy-zara1.safetensors"),
        &Device::Cpu,
    )
    .unwrap()
    .config;
    let spec = shipped.sample_spec(&SampleSpec::eth_ucy()).unwrap();
    let data = EthUcy::load(&bundled_root(), Fold::Zara1, Split::Test, &spec).unwrap();
    let n = data.len();
    let samples: Vec<_> = (0..64).map(|i| data.get(i * n / 64).unwrap()).collect();
    let batch = Batch::collate(&samples, &Device::Cpu).unwrap();
    for (k, (clustering, alpha_context)) in [
        (prototypes, AlphaContext::Row),
        (prototypes, AlphaContext::Scene),
        (prototypes, AlphaContext::Ranked),
        (anchored(10.0), AlphaContext::Scene),
        (anchored(10.0), AlphaContext::Ranked),
        (anchored(10.0), AlphaContext::Ranked),
        (anchored(1.5), AlphaContext::Ranked),
        (anchored(10.0), AlphaContext::Ranked),
    ]
    .into_iter()
    .enumerate()
    {
        // Case 6: the anchored kernel's `σ` of a pedestrian scale.
        // Case 7: the relative readout (`Readout::TargetRelative`).
        let readout = if k == 7 {
            nest::model::Readout::TargetRelative
        } else {
            shipped.readout
        };
        let cfg = NestConfig {
            clustering,
            alpha_context,
            readout,
            ..shipped.clone()
        };
        let varmap = VarMap::new();
        let model = NestModel::new(
            &cfg,
            seeded_var_builder(&varmap, 17 + k as u64, DType::F32, &Device::Cpu),
        )
        .unwrap();
        let fast = FastNest::from_varmap(&cfg, &varmap).unwrap();
        compare(
            &format!("{clustering:?} / {alpha_context:?} / {readout:?}"),
            &model,
            || f64_model(&cfg, &varmap),
            &fast,
            &batch,
        );
    }
}
