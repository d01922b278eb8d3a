//! Data throughput: highD parsing (rows/s) and sample building (samples/s), on a generated
//! dense highD-format recording (120 s, 3 lanes per direction, seed 7), and ETH/UCY sample
//! building on the bundled zara1 test file. Results in the crate README.
//!
//! Run: `cargo bench -p nest-data --bench data`.

#![allow(missing_docs)]

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use nest_data::eth_ucy::{EthUcy, Fold, bundled_root};
use nest_data::highd::generator::{GeneratorConfig, generate};
use nest_data::highd::{Highd, HighdOptions, read_recording};
use nest_data::{Dataset, SampleSpec, Split};

const SAMPLES: usize = 2000;

fn bench(c: &mut Criterion) {
    let dir = std::env::temp_dir().join(format!("nest-bench-highd-{}", std::process::id()));
    let config = GeneratorConfig {
        duration: 120.0,
        ..GeneratorConfig::dense()
    };
    let Ok(summaries) = generate(&config, &dir, 1, 7) else {
        return;
    };
    let rows = summaries.first().map_or(0, |s| s.rows as u64);

    let mut group = c.benchmark_group("highd");
    group
        .sample_size(10)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(5));
    group.throughput(Throughput::Elements(rows));
    group.bench_function("parse_recording_rows", |b| {
        b.iter(|| black_box(read_recording(&dir, 1, Split::Test).ok()))
    });
    let spec = SampleSpec::highd();
    let options = HighdOptions {
        stride: 1,
        recordings: Some(vec![1]),
    };
    if let Ok(ds) = Highd::load(&dir, Split::Test, &spec, &options) {
        let n = SAMPLES.min(ds.len());
        let step = (ds.len() / n.max(1)).max(1);
        group.throughput(Throughput::Elements(n as u64));
        group.bench_function("build_samples", |b| {
            b.iter(|| {
                for i in (0..ds.len()).step_by(step).take(n) {
                    black_box(ds.get(i).ok());
                }
            })
        });
    }
    group.finish();

    let mut group = c.benchmark_group("eth_ucy");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(3));
    if let Ok(ds) = EthUcy::load(
        &bundled_root(),
        Fold::Zara1,
        Split::Test,
        &SampleSpec::eth_ucy(),
    ) {
        group.throughput(Throughput::Elements(ds.len() as u64));
        group.bench_function("build_samples_zara1_test", |b| {
            b.iter(|| {
                for i in 0..ds.len() {
                    black_box(ds.get(i).ok());
                }
            })
        });
    }
    group.finish();
    std::fs::remove_dir_all(&dir).ok();
}

criterion_group!(benches, bench);
criterion_main!(benches);
