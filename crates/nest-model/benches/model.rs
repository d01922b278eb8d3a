//! The assembled model (`NestConfig::eth_ucy()`, seeded initialisation, evaluation mode):
//!
//! - `scene12`: every agent of a 12-agent scene predicted, the paper's inference protocol: the
//!   12 agent-centric samples of one zara1 test window with exactly 12 targets (of those, the
//!   window whose samples have the fewest agents) in one batch;
//! - `throughput`: 64 evenly spaced zara1 test samples in one batch (criterion reports
//!   samples/s);
//! - `scene12_fast`, `throughput_b64_fast`, `forward_vs_agents/fast/n`: the same on the
//!   inference fast path (`FastNest`, same weights);
//! - `forward_vs_agents/{full,pairwise}/n`: one sample with `n` agents (target + `n − 1`
//!   neighbours) from a synthetic pedestrian scene, `n ∈ {12, 64, 256, 1024}`, `s = 8` fixed,
//!   for the full model and ablation C (pairwise attention);
//! - `interaction_vs_agents/{hypergraph,pairwise}/n`: the interaction module alone on the same
//!   `F_a` (hypergraph forming + pooling vs the pairwise attention layers).
//!
//! Measurement times are short (10 samples, 3 s) so that the whole bench takes a few minutes
//! on 2 cores: `cargo bench -p nest-model --bench model`. `cargo xtask bench` measures the same
//! things with medians and 95th percentiles and writes JSON.
//!
//! # Shapes
//! `scene12`: `agents [12, N, 8, 8]`; `throughput`: `[64, N, 8, 8]`; the `n` groups:
//! `[1, n, 8, 8]`.

// criterion's macros generate undocumented public items.
#![allow(missing_docs)]

use std::error::Error;
use std::time::Duration;

use candle_core::{DType, Device};
use candle_nn::VarMap;
use criterion::{
    BenchmarkId, Criterion, SamplingMode, Throughput, criterion_group, criterion_main,
};
use nest_data::eth_ucy::{EthUcy, Fold, bundled_root};
use nest_data::{Batch, Dataset, Sample, SampleSpec, Split};
use nest_model::{
    Ablation, FastNest, HypergraphForming, HypergraphPooling, NestConfig, NestModel,
    PairwiseInteraction, Sampling, seeded_var_builder,
};

type Res<T> = Result<T, Box<dyn Error>>;

const AGENTS: [usize; 4] = [12, 64, 256, 1024];

/// The sample of track 0 of nest-data's synthetic crowd of `n` pedestrians (the scene
/// `cargo xtask bench` uses for the same seed), every agent a neighbour.
fn synthetic_sample(n: usize, cfg: &NestConfig) -> Res<Sample> {
    let mut samples = nest_data::synthetic::crowd_samples(n, 0..1, cfg.t_h, cfg.t_f, 0)?;
    Ok(samples.remove(0))
}

/// The zara1 test samples and, among its windows with exactly 12 targets, the one whose samples
/// have the fewest agents.
fn zara1(cfg: &NestConfig) -> Res<(Vec<Sample>, Vec<Sample>)> {
    let spec = cfg.sample_spec(&SampleSpec::eth_ucy())?;
    let data = EthUcy::load(&bundled_root(), Fold::Zara1, Split::Test, &spec)?;
    let samples: Vec<Sample> = (0..data.len())
        .map(|i| data.get(i))
        .collect::<nest_data::Result<_>>()?;
    let mut best: Option<(usize, &[Sample])> = None;
    // Samples of one window are consecutive (one entry per target of the window).
    for group in samples.chunk_by(|a, b| a.scene_id == b.scene_id && a.frame == b.frame) {
        let most = group.iter().map(|s| s.agents.len()).max().unwrap_or(0);
        if group.len() == 12 && best.is_none_or(|b| most < b.0) {
            best = Some((most, group));
        }
    }
    let scene = best
        .ok_or("zara1 test has no window with 12 targets")?
        .1
        .to_vec();
    let n = samples.len();
    let spaced = (0..64)
        .filter_map(|i| samples.as_slice().get(i * n / 64).cloned())
        .collect();
    Ok((scene, spaced))
}

fn run(c: &mut Criterion) -> Res<()> {
    let dev = Device::Cpu;
    let cfg = NestConfig::eth_ucy();
    let pair_cfg = NestConfig {
        ablation: Ablation::PairwiseGraph,
        ..cfg.clone()
    };
    let full_map = VarMap::new();
    let vb = seeded_var_builder(&full_map, 0, DType::F32, &dev);
    let full = NestModel::new(&cfg, vb.clone())?;
    let fast = FastNest::from_varmap(&cfg, &full_map)?;
    let forming = HypergraphForming::new(&cfg, vb.pp("forming"))?;
    let pooling = HypergraphPooling::new(&cfg, vb.pp("pooling"))?;
    let pair_map = VarMap::new();
    let pair_vb = seeded_var_builder(&pair_map, 0, DType::F32, &dev);
    let pairwise = NestModel::new(&pair_cfg, pair_vb.clone())?;
    let attention = PairwiseInteraction::new(&pair_cfg, pair_vb.pp("pairwise"))?;
    let eval = || Sampling::Eval { seed: 0 };

    let (scene, spaced) = zara1(&cfg)?;
    let scene = Batch::collate(&scene, &dev)?;
    let spaced = Batch::collate(&spaced, &dev)?;

    let mut g = c.benchmark_group("model");
    g.sample_size(10)
        .measurement_time(Duration::from_secs(3))
        .warm_up_time(Duration::from_secs(1));
    g.throughput(Throughput::Elements(12));
    g.bench_function("scene12", |b| b.iter(|| full.forward(&scene, eval())));
    g.throughput(Throughput::Elements(64));
    g.bench_function("throughput_b64", |b| {
        b.iter(|| full.forward(&spaced, eval()))
    });
    g.throughput(Throughput::Elements(12));
    g.bench_function("scene12_fast", |b| b.iter(|| fast.forward(&scene)));
    g.throughput(Throughput::Elements(64));
    g.bench_function("throughput_b64_fast", |b| b.iter(|| fast.forward(&spaced)));
    g.finish();

    let mut g = c.benchmark_group("forward_vs_agents");
    g.sample_size(10)
        .measurement_time(Duration::from_secs(3))
        .warm_up_time(Duration::from_secs(1))
        .sampling_mode(SamplingMode::Flat);
    let mut batches = Vec::new();
    for n in AGENTS {
        let batch = Batch::collate(&[synthetic_sample(n, &cfg)?], &dev)?;
        g.bench_with_input(BenchmarkId::new("full", n), &batch, |b, batch| {
            b.iter(|| full.forward(batch, eval()))
        });
        g.bench_with_input(BenchmarkId::new("pairwise", n), &batch, |b, batch| {
            b.iter(|| pairwise.forward(batch, eval()))
        });
        g.bench_with_input(BenchmarkId::new("fast", n), &batch, |b, batch| {
            b.iter(|| fast.forward(batch))
        });
        batches.push((n, batch));
    }
    g.finish();

    let mut g = c.benchmark_group("interaction_vs_agents");
    g.sample_size(10)
        .measurement_time(Duration::from_secs(3))
        .warm_up_time(Duration::from_secs(1))
        .sampling_mode(SamplingMode::Flat);
    for (n, batch) in &batches {
        let fa = full.forward(batch, eval())?.agent_features;
        g.bench_with_input(BenchmarkId::new("hypergraph", n), batch, |b, batch| {
            b.iter(|| -> nest_model::Result<_> {
                let graph = forming.forward_batch(&fa, batch, eval())?;
                pooling.forward(&fa, &batch.agent_valid, &graph, None)
            })
        });
        let fa = pairwise.forward(batch, eval())?.agent_features;
        g.bench_with_input(BenchmarkId::new("pairwise", n), batch, |b, batch| {
            b.iter(|| attention.forward(&fa, &batch.agent_valid))
        });
    }
    g.finish();
    Ok(())
}

fn bench(c: &mut Criterion) {
    if let Err(e) = run(c) {
        eprintln!("model bench: setup failed: {e}");
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
