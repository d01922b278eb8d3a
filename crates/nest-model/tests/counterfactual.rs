//! The counterfactual hypergraph `HypergraphMode::DegreePreserving` of evaluation on a seeded
//! model: per sample it keeps every agent's number of memberships (and of shortcut ones) and
//! every hyperedge's size of the learned hypergraph, changes some sample's members, does not
//! depend on the rest of the batch, and changes the predictions.
//!
//! # Shapes
//! 64 real zara1 test samples (`N ≤ 16` agents, `t_h = 8`), the shipped zara1 configuration
//! (`s = 8` anchored hyperedges) with seeded weights.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;

use candle_core::{DType, Device};
use candle_nn::VarMap;
use nest_data::eth_ucy::{EthUcy, Fold, bundled_root};
use nest_data::{Batch, Dataset, Sample, SampleSpec, Split};
use nest_eval::hypergraph::SampleHypergraph;
use nest_model::diagnostics::sample_hypergraphs;
use nest_model::{Checkpoint, HypergraphMode, NestConfig, NestModel, Sampling, seeded_var_builder};

/// 64 zara1 test samples spread over the split, and the shipped zara1 configuration.
fn zara1_samples() -> (Vec<Sample>, NestConfig) {
    let path =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../weights/eth_ucy-zara1.safetensors");
    let config = Checkpoint::read(&path, &Device::Cpu).unwrap().config;
    let spec = config.sample_spec(&SampleSpec::eth_ucy()).unwrap();
    let data = EthUcy::load(&bundled_root(), Fold::Zara1, Split::Test, &spec).unwrap();
    let n = data.len();
    let samples = (0..64).map(|i| data.get(i * n / 64).unwrap()).collect();
    (samples, config)
}

fn seeded(config: &NestConfig) -> NestModel {
    let varmap = VarMap::new();
    NestModel::new(
        config,
        seeded_var_builder(&varmap, 11, DType::F32, &Device::Cpu),
    )
    .unwrap()
}

/// The per-sample hypergraphs `model` pools over on `samples` (one batch).
fn hypergraphs(model: &NestModel, samples: &[Sample]) -> Vec<SampleHypergraph> {
    let batch = Batch::collate(samples, &Device::Cpu).unwrap();
    let out = model.forward(&batch, Sampling::Eval { seed: 0 }).unwrap();
    sample_hypergraphs(
        out.hypergraph.as_ref().unwrap(),
        &batch.agent_valid,
        &batch.agent_ids,
    )
    .unwrap()
}

/// Per agent: (memberships, shortcut memberships); per hyperedge: its size.
fn degrees(h: &SampleHypergraph) -> (Vec<(usize, usize)>, Vec<usize>) {
    let mut agents = vec![(0, 0); h.agents.len()];
    for e in &h.hyperedges {
        for (&i, &shortcut) in e.members.iter().zip(&e.shortcut) {
            agents[i].0 += 1;
            agents[i].1 += usize::from(shortcut);
        }
    }
    (
        agents,
        h.hyperedges.iter().map(|e| e.members.len()).collect(),
    )
}

/// The sorted members of every hyperedge.
fn members(h: &SampleHypergraph) -> Vec<Vec<usize>> {
    h.hyperedges
        .iter()
        .map(|e| {
            let mut m = e.members.clone();
            m.sort_unstable();
            m
        })
        .collect()
}

#[test]
fn degree_preserving_keeps_every_agents_memberships_and_every_size() {
    let (samples, config) = zara1_samples();
    let model = seeded(&config);
    let learned = hypergraphs(&model, &samples);
    let rewired = hypergraphs(
        &model
            .clone()
            .with_hypergraph_mode(HypergraphMode::DegreePreserving { seed: 5 }),
        &samples,
    );
    assert_eq!(learned.len(), rewired.len());
    let mut changed = 0;
    let mut memberships = 0;
    for (l, r) in learned.iter().zip(&rewired) {
        assert_eq!(l.agents, r.agents);
        assert_eq!(degrees(l), degrees(r), "sample of agents {:?}", l.agents);
        // C, α and β stay as formed.
        assert_eq!((&l.alpha, &l.beta), (&r.alpha, &r.beta));
        for (a, b) in l.hyperedges.iter().zip(&r.hyperedges) {
            assert_eq!(a.clustering, b.clustering);
            let mut m = b.members.clone();
            m.dedup();
            assert_eq!(m.len(), b.members.len(), "no duplicate member");
            assert!(
                b.members.iter().all(|&i| i < r.agents.len()),
                "real agents only"
            );
        }
        changed += usize::from(members(l) != members(r));
        memberships += degrees(l).1.iter().sum::<usize>();
    }
    assert!(memberships > 0, "the seeded model forms some memberships");
    assert!(
        changed > 0,
        "some sample's members change ({memberships} memberships)"
    );
    // Another seed draws other members.
    let other = hypergraphs(
        &model.with_hypergraph_mode(HypergraphMode::DegreePreserving { seed: 6 }),
        &samples,
    );
    assert!(
        rewired
            .iter()
            .zip(&other)
            .any(|(a, b)| members(a) != members(b))
    );
}

#[test]
fn degree_preserving_does_not_depend_on_the_batch() {
    let (samples, config) = zara1_samples();
    let model = seeded(&config).with_hypergraph_mode(HypergraphMode::DegreePreserving { seed: 2 });
    let whole = hypergraphs(&model, &samples);
    // Other batches: the samples alone, in reverse order, and in odd-sized chunks (other padding).
    for (i, sample) in samples.iter().enumerate().step_by(9) {
        let alone = hypergraphs(&model, std::slice::from_ref(sample));
        assert_eq!(members(&alone[0]), members(&whole[i]), "sample {i} alone");
        assert_eq!(degrees(&alone[0]), degrees(&whole[i]));
    }
    let reversed: Vec<Sample> = samples.iter().rev().cloned().collect();
    let back = hypergraphs(&model, &reversed);
    for (i, h) in back.iter().rev().enumerate() {
        assert_eq!(
            members(h),
            members(&whole[i]),
            "sample {i} in the reversed batch"
        );
    }
    for (c, chunk) in samples.chunks(7).enumerate() {
        for (j, h) in hypergraphs(&model, chunk).iter().enumerate() {
            assert_eq!(members(h), members(&whole[c * 7 + j]));
        }
    }
}

#[test]
fn degree_preserving_changes_the_predictions() {
    let (samples, config) = zara1_samples();
    let model = seeded(&config);
    let batch = Batch::collate(&samples, &Device::Cpu).unwrap();
    let predict = |m: &NestModel| {
        m.forward(&batch, Sampling::Eval { seed: 0 })
            .unwrap()
            .prediction
            .loc
            .flatten_all()
            .unwrap()
            .to_vec1::<f32>()
            .unwrap()
    };
    let learned = predict(&model);
    let rewired = predict(
        &model
            .clone()
            .with_hypergraph_mode(HypergraphMode::DegreePreserving { seed: 5 }),
    );
    let worst = learned
        .iter()
        .zip(&rewired)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    assert!(worst > 1e-4, "largest change of a location {worst}");
    // The same mode again predicts the same (seeded, no other randomness).
    assert_eq!(
        rewired,
        predict(&model.with_hypergraph_mode(HypergraphMode::DegreePreserving { seed: 5 }))
    );
}

#[test]
fn hypergraph_modes_parse_by_name() {
    for (text, mode) in [
        ("learned", HypergraphMode::Learned),
        ("empty", HypergraphMode::Empty),
        ("random", HypergraphMode::Random { seed: 0 }),
        ("random:7", HypergraphMode::Random { seed: 7 }),
        (
            "degree-preserving",
            HypergraphMode::DegreePreserving { seed: 0 },
        ),
        (
            "degree-preserving:42",
            HypergraphMode::DegreePreserving { seed: 42 },
        ),
    ] {
        assert_eq!(text.parse::<HypergraphMode>().unwrap(), mode, "{text}");
        assert_eq!(text.split(':').next(), Some(mode.name()));
    }
    for bad in [
        "",
        "degree",
        "random:",
        "random:x",
        "degree-preserving:",
        "degree-preservingx",
        "randomx:1",
        "random:-1",
    ] {
        assert!(bad.parse::<HypergraphMode>().is_err(), "{bad:?} is refused");
    }
    assert_eq!(
        HypergraphMode::DegreePreserving { seed: 1 }.with_seed(9),
        HypergraphMode::DegreePreserving { seed: 9 }
    );
    assert_eq!(HypergraphMode::Empty.with_seed(9), HypergraphMode::Empty);
    assert_eq!(HypergraphMode::Random { seed: 3 }.seed(), Some(3));
    assert_eq!(HypergraphMode::Learned.seed(), None);
}
