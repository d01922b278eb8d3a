//! Frames, batches, the loader and the cache: transform round trips (proptest), padded shapes
//! and masks, seeded shuffling, parallel building in order, and cache hits that skip building.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use candle_core::Device;
use nest_data::cache::CacheOutcome;
use nest_data::eth_ucy::{EthUcy, Fold, bundled_root};
use nest_data::sample::{FEAT_COS, FEAT_SIN, FEAT_VX, FEAT_VY, FEAT_X, FEAT_Y};
use nest_data::{Batch, Dataset, Frame2, Loader, SampleCache, SampleSpec, Split};
use proptest::prelude::*;

proptest! {
    #[test]
    fn frame_round_trip(ox in -1e3f64..1e3, oy in -1e3f64..1e3, h in -7.0f64..7.0, px in -1e3f64..1e3, py in -1e3f64..1e3) {
        let f = Frame2::new([ox, oy], h);
        let back = f.to_world(f.to_local([px, py]));
        prop_assert!((back[0] - px).abs() < 1e-8 && (back[1] - py).abs() < 1e-8);
        // The heading direction maps to local +x, lengths are preserved.
        let ahead = f.to_local([ox + h.cos(), oy + h.sin()]);
        prop_assert!((ahead[0] - 1.0).abs() < 1e-9 && ahead[1].abs() < 1e-9);
        let v = f.vec_to_local([px, py]);
        prop_assert!((v[0].hypot(v[1]) - px.hypot(py)).abs() < 1e-8);
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    /// The rotation augmentation changes the local frame only: the world coordinates of the
    /// history and the future stay put, speeds and distances are preserved, the heading
    /// feature turns by the angle, and rotating back restores the sample.
    #[test]
    fn rotation_keeps_world_coordinates(i in 0usize..2253, angle in -3.2f64..3.2) {
        let s = zara1_sample(i);
        let r = s.rotated(angle);
        let close = |a: &[Option<[f64; 2]>], b: &[Option<[f64; 2]>]| {
            a.len() == b.len()
                && a.iter().zip(b).all(|(p, q)| match (p, q) {
                    (Some(p), Some(q)) => (p[0] - q[0]).abs() < 1e-4 && (p[1] - q[1]).abs() < 1e-4,
                    (None, None) => true,
                    _ => false,
                })
        };
        prop_assert!(close(&s.future_world(), &r.future_world()));
        prop_assert!(close(&s.history_world(), &r.history_world()));
        for (a, b) in s.agents.iter().zip(&r.agents) {
            prop_assert_eq!(&a.mask, &b.mask);
            for (f, g) in a.features.iter().zip(&b.features) {
                for (x, y) in [(FEAT_X, FEAT_Y), (FEAT_VX, FEAT_VY)] {
                    let n0 = f[x].hypot(f[y]);
                    prop_assert!((n0 - g[x].hypot(g[y])).abs() < 1e-4);
                }
                if f[FEAT_COS] != 0.0 || f[FEAT_SIN] != 0.0 {
                    let h0 = f64::from(f[FEAT_SIN]).atan2(f64::from(f[FEAT_COS]));
                    let h1 = f64::from(g[FEAT_SIN]).atan2(f64::from(g[FEAT_COS]));
                    prop_assert!((h1 - h0 - angle).sin().abs() < 1e-4);
                }
            }
        }
        let back = r.rotated(-angle);
        for (a, b) in s.agents.iter().zip(&back.agents) {
            for (f, g) in a.features.iter().zip(&b.features) {
                prop_assert!(f.iter().zip(g).all(|(x, y)| (x - y).abs() < 1e-4));
            }
        }
    }
}

fn zara1_sample(i: usize) -> nest_data::Sample {
    use std::sync::OnceLock;
    static DATA: OnceLock<EthUcy> = OnceLock::new();
    let d = DATA.get_or_init(zara1);
    d.get(i % d.len()).unwrap()
}

fn zara1() -> EthUcy {
    EthUcy::load(
        &bundled_root(),
        Fold::Zara1,
        Split::Test,
        &SampleSpec::eth_ucy(),
    )
    .unwrap()
}

#[test]
fn collate_pads_agents_and_keeps_values() {
    let ds = zara1();
    let samples: Vec<_> = (0..5).map(|i| ds.get(i * 37).unwrap()).collect();
    let batch = Batch::collate(&samples, &Device::Cpu).unwrap();
    let n = samples.iter().map(|s| s.agents.len()).max().unwrap();
    assert_eq!(batch.agents.dims(), &[5, n, 8, 8]);
    assert_eq!(batch.agent_mask.dims(), &[5, n, 8]);
    assert_eq!(batch.future.dims(), &[5, 12, 2]);
    assert!(
        batch.lanes.is_none() && batch.lane_valid.is_none(),
        "ETH/UCY has no map"
    );
    let valid = batch.agent_valid.to_vec2::<f32>().unwrap();
    let flat = batch
        .agents
        .flatten_all()
        .unwrap()
        .to_vec1::<f32>()
        .unwrap();
    for (b, s) in samples.iter().enumerate() {
        assert_eq!(
            valid[b].iter().filter(|&&v| v == 1.0).count(),
            s.agents.len()
        );
        for (a, agent) in s.agents.iter().enumerate() {
            for t in 0..8 {
                let o = ((b * n + a) * 8 + t) * 8;
                assert_eq!(&flat[o..o + 8], &agent.features[t]);
            }
        }
        // Padding is zero.
        for a in s.agents.len()..n {
            let o = (b * n + a) * 64;
            assert!(flat[o..o + 64].iter().all(|&v| v == 0.0));
        }
    }
    assert!(Batch::collate(&[], &Device::Cpu).is_err());

    // In f64 every float tensor holds the same values (f32 -> f64 is exact), the classes and
    // ids are kept.
    let wide = batch.to_dtype(candle_core::DType::F64).unwrap();
    assert_eq!(wide.agents.dtype(), candle_core::DType::F64);
    let wide_flat = wide.agents.flatten_all().unwrap().to_vec1::<f64>().unwrap();
    assert!(
        wide_flat
            .iter()
            .zip(&flat)
            .all(|(&w, &v)| w == f64::from(v))
    );
    for t in [
        &wide.agent_mask,
        &wide.agent_valid,
        &wide.future,
        &wide.future_mask,
    ] {
        assert_eq!(t.dtype(), candle_core::DType::F64);
    }
    assert_eq!(wide.agent_class.dtype(), batch.agent_class.dtype());
    assert_eq!(wide.sample_ids, batch.sample_ids);
}

#[test]
fn keep_target_only_leaves_the_target_and_counts_the_rest() {
    let ds = zara1();
    let full = (0..ds.len())
        .map(|i| ds.get(i).unwrap())
        .find(|s| s.agents.len() >= 3)
        .expect("a zara1 sample with neighbours");
    let mut alone = full.clone();
    alone.keep_target_only();
    assert_eq!(alone.agents.len(), 1);
    assert_eq!(alone.agents[0].id, full.agents[0].id);
    assert_eq!(alone.agents[0].features, full.agents[0].features);
    assert_eq!(
        alone.dropped_agents,
        full.dropped_agents + full.agents.len() - 1
    );
    assert_eq!(alone.future, full.future);
    // Idempotent.
    let again = {
        let mut a = alone.clone();
        a.keep_target_only();
        a
    };
    assert_eq!(again.dropped_agents, alone.dropped_agents);
}

#[test]
fn loader_shuffles_by_seed_and_covers_every_sample_once() {
    let ds = zara1();
    let loader = Loader::new(&ds, 64).unwrap().shuffle(7);
    let a = loader.order(0);
    assert_eq!(a, loader.order(0), "same seed and epoch, same order");
    assert_ne!(a, loader.order(1), "another epoch, another order");
    let mut sorted = a.clone();
    sorted.sort_unstable();
    assert_eq!(sorted, (0..ds.len()).collect::<Vec<_>>());
    let in_order = Loader::new(&ds, 64).unwrap();
    assert_eq!(in_order.order(3), (0..ds.len()).collect::<Vec<_>>());
    // Batches hold the samples of the order, in order, built in parallel.
    let batches: Vec<Batch> = loader.epoch(0).take(2).collect::<Result<_, _>>().unwrap();
    let ids: Vec<String> = batches.iter().flat_map(|b| b.sample_ids.clone()).collect();
    let expected: Vec<String> = a[..128].iter().map(|&i| ds.get(i).unwrap().id).collect();
    assert_eq!(ids, expected);
    assert_eq!(loader.n_batches(), ds.len().div_ceil(64));
    assert_eq!(
        Loader::new(&ds, 64).unwrap().drop_last(true).n_batches(),
        ds.len() / 64
    );
    let last = loader.epoch(0).last().unwrap().unwrap();
    assert_eq!(last.len(), ds.len() - 64 * (loader.n_batches() - 1));
    assert!(Loader::new(&ds, 0).is_err());
}

#[test]
fn cache_skips_building_on_the_second_run() {
    let dir = std::env::temp_dir().join(format!("nest-cache-{}", std::process::id()));
    std::fs::remove_dir_all(&dir).ok();
    let cache = SampleCache::new(&dir);
    let spec = SampleSpec::eth_ucy();
    let file = bundled_root().join("crowds_zara01.txt");
    let key = cache
        .key("eth_ucy", "zara1/test", &spec, std::slice::from_ref(&file))
        .unwrap();
    let ds = zara1();
    let build = || nest_data::dataset::build_all(&ds);
    let (first, outcome) = cache.load_or_build("eth_ucy", key, build).unwrap();
    assert_eq!(outcome, CacheOutcome::Miss);
    let (second, outcome) = cache
        .load_or_build("eth_ucy", key, || panic!("a hit must not build"))
        .unwrap();
    assert_eq!(outcome, CacheOutcome::Hit);
    assert!(first == second, "cached samples differ from the built ones");
    // Another spec is another key.
    let mut other = spec.clone();
    other.range_m = 5.0;
    assert_ne!(
        key,
        cache
            .key("eth_ucy", "zara1/test", &other, std::slice::from_ref(&file))
            .unwrap()
    );
    // A corrupt entry is an error naming the file, not a panic.
    let entry = std::fs::read_dir(&dir)
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path();
    std::fs::write(&entry, [0xff, 0xff, 0xff, 0x07, 1, 2]).unwrap();
    assert!(matches!(
        cache.load_or_build("eth_ucy", key, || Ok(Vec::new())),
        Err(nest_data::DataError::Parse { .. })
    ));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn spec_presets_follow_the_protocols() {
    let h = SampleSpec::highd();
    assert_eq!((h.history, h.future, h.rate_hz), (16, 25, 5.0));
    assert_eq!(
        (h.history - 1) as f64 / h.rate_hz,
        3.0,
        "3 s of history before the current step"
    );
    assert_eq!(h.future as f64 / h.rate_hz, 5.0);
    let n = SampleSpec::nuscenes();
    assert_eq!((n.history, n.future, n.rate_hz), (5, 12, 2.0));
    let e = SampleSpec::eth_ucy();
    assert_eq!((e.history, e.future, e.rate_hz), (8, 12, 2.5));
    let a = SampleSpec::av2();
    assert_eq!((a.history, a.future, a.rate_hz), (50, 60, 10.0));
    assert!(SampleSpec::preset("ngsim").unwrap() == h);
    assert!(SampleSpec::preset("kitti").is_err());
    let mut bad = h.clone();
    bad.rate_hz = 0.0;
    assert!(bad.validate().is_err());
}

#[test]
fn collated_buffers_round_trip_through_a_tensor_batch() {
    // zara1 test has no lanes; the round trip must keep the buffers and the ids exactly.
    let ds = zara1();
    let samples: Vec<_> = (0..5).map(|i| ds.get(i * 7).unwrap()).collect();
    let c = nest_data::Collated::new(&samples).unwrap();
    let batch = c.clone().into_batch(&candle_core::Device::Cpu).unwrap();
    assert_eq!(nest_data::Collated::from_batch(&batch).unwrap(), c);
    assert_eq!(c.agents.len(), c.b * c.n * c.th * 8);
    assert!(!c.has_lanes() && c.lanes.is_empty());
}
