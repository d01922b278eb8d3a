//! Generated highD-format recordings load back through the highD adapter: the traffic
//! statistics the adapter reads from the files equal the generator's own summary, samples
//! build, and light and dense traffic differ the way traffic does.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use nest_data::highd::generator::{GeneratorConfig, generate};
use nest_data::highd::{Highd, HighdOptions, read_recording};
use nest_data::sample::FEAT_VX;
use nest_data::{Dataset, SampleSpec, Split};

fn generated(
    name: &str,
    config: &GeneratorConfig,
) -> (
    std::path::PathBuf,
    Vec<nest_data::highd::generator::RecordingSummary>,
) {
    let dir = std::env::temp_dir().join(format!("nest-roundtrip-{name}-{}", std::process::id()));
    std::fs::remove_dir_all(&dir).ok();
    let summaries = generate(config, &dir, 2, 11).unwrap();
    (dir, summaries)
}

#[test]
fn light_and_dense_recordings_load_with_the_generators_statistics() {
    let mut light_speed = 0.0;
    for (name, density) in [("light", 8.0), ("dense", 35.0)] {
        let config = GeneratorConfig {
            duration: 60.0,
            density,
            ..GeneratorConfig::default()
        };
        let (dir, summaries) = generated(name, &config);
        for s in &summaries {
            let rec = read_recording(&dir, s.id, Split::Train).unwrap();
            let t = &rec.traffic;
            assert_eq!(t.vehicles, s.vehicles, "{name} {}: vehicles", s.id);
            assert_eq!(t.rows, s.rows, "{name} {}: rows", s.id);
            assert_eq!(
                t.lane_changes, s.lane_changes,
                "{name} {}: lane changes",
                s.id
            );
            // The files round speeds to 0.01 m/s and headways to 0.001 s.
            assert!(
                (t.mean_speed - s.mean_speed).abs() < 0.01,
                "{name}: {} vs {}",
                t.mean_speed,
                s.mean_speed
            );
            assert!((t.mean_time_headway - s.mean_time_headway).abs() < 0.01);
            assert_eq!(rec.scenes[0].lanes.len(), config.lanes);
            assert_eq!(rec.scenes[1].lanes.len(), config.lanes);
        }
        let spec = SampleSpec::highd();
        let ds = Highd::load(
            &dir,
            Split::Test,
            &spec,
            &HighdOptions {
                stride: 5,
                recordings: None,
            },
        )
        .unwrap();
        assert_eq!(ds.stats().recordings, vec![2]);
        assert!(ds.len() > 100, "{name}: {} samples", ds.len());
        let speed = ds.stats().traffic.mean_speed;
        match name {
            "light" => {
                assert!((20.0..40.0).contains(&speed), "light traffic speed {speed}");
                light_speed = speed;
            }
            _ => {
                assert!(
                    speed < light_speed - 5.0,
                    "dense {speed} vs light {light_speed}"
                );
                let thw = ds.stats().traffic.mean_time_headway;
                assert!((1.0..3.0).contains(&thw), "dense headway {thw}");
            }
        }
        for i in (0..ds.len()).step_by(97) {
            let s = ds.get(i).unwrap();
            let t = s.target();
            assert!(t.mask.iter().all(|&m| m), "full history");
            assert!(
                t.features.iter().all(|f| f[FEAT_VX] > 0.0),
                "driving forward in its own frame"
            );
            // Positions advance by the recorded speed over each 0.2 s step (within 0.5 m).
            for w in t.features.windows(2) {
                let dx = w[1][0] - w[0][0];
                let v = 0.5 * (w[0][FEAT_VX] + w[1][FEAT_VX]);
                assert!((dx - 0.2 * v).abs() < 0.5, "dx {dx} vs v {v}");
            }
            assert!(!s.lanes.is_empty());
        }
        std::fs::remove_dir_all(&dir).ok();
    }
}
