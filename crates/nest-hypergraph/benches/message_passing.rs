//! v2e + e2v (one round of hypergraph pooling, `H (Hᵀ X)`) for n ∈ {16, 128, 1024, 8192}
//! vertices, s = 16 hyperedges, d = 64 features, membership density 0.25:
//! - `slice_sparse`: [`nest_hypergraph::aggregate`] on `&[f32]`, `O(nnz d)`;
//! - `candle_sparse`: [`nest_hypergraph::tensor`] (index_select + index_add), `O(nnz d)`;
//! - `candle_dense`: two dense candle matmuls on the `[n, s]` matrix, `O(n s d)`.
//!
//! Run: `cargo bench -p nest-hypergraph --bench message_passing`; results in the crate README.

#![allow(missing_docs)]

use candle_core::{Device, Tensor};
use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use nest_hypergraph::aggregate::{edge_to_vertex_into, vertex_to_edge_into};
use nest_hypergraph::tensor::{TensorIncidence, dense_tensor};
use nest_hypergraph::{Aggregation, Incidence};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;
use std::time::Duration;

const S: usize = 16;
const D: usize = 64;
const DENSITY: f64 = 0.25;

fn random_incidence(n: usize, rng: &mut ChaCha8Rng) -> Incidence {
    let pairs: Vec<_> = (0..n)
        .flat_map(|v| (0..S).map(move |e| (v, e)))
        .filter(|_| rng.random_bool(DENSITY))
        .collect();
    Incidence::try_from_pairs(n, S, pairs).unwrap_or_else(|_| Incidence::empty(n, S))
}

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("v2e_e2v");
    group
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2))
        .sample_size(20);
    let dev = Device::Cpu;
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    for n in [16usize, 128, 1024, 8192] {
        let h = random_incidence(n, &mut rng);
        let x: Vec<f32> = (0..n * D).map(|_| rng.random_range(-1.0..1.0)).collect();
        group.throughput(Throughput::Elements(n as u64));

        let mut y = vec![0.0; S * D];
        let mut out = vec![0.0; n * D];
        group.bench_with_input(BenchmarkId::new("slice_sparse", n), &n, |b, _| {
            b.iter(|| {
                vertex_to_edge_into(&h, black_box(&x), D, Aggregation::WeightedSum, &mut y).ok();
                edge_to_vertex_into(&h, &y, D, Aggregation::WeightedSum, &mut out).ok();
                black_box(&out);
            })
        });

        let (Ok(th), Ok(xt), Ok(hd)) = (
            TensorIncidence::new(&h, &dev),
            Tensor::from_vec(x.clone(), (n, D), &dev),
            dense_tensor(&h, &dev),
        ) else {
            continue;
        };
        let Ok(hdt) = hd.t().and_then(|t| t.contiguous()) else {
            continue;
        };
        group.bench_with_input(BenchmarkId::new("candle_sparse", n), &n, |b, _| {
            b.iter(|| {
                let y = th.vertex_to_edge(black_box(&xt), Aggregation::WeightedSum);
                black_box(
                    y.and_then(|y| th.edge_to_vertex(&y, Aggregation::WeightedSum))
                        .ok(),
                )
            })
        });
        group.bench_with_input(BenchmarkId::new("candle_dense", n), &n, |b, _| {
            b.iter(|| {
                let y = hdt.matmul(black_box(&xt));
                black_box(y.and_then(|y| hd.matmul(&y)).ok())
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
