//! The synthetic crowd used by the benchmarks: the documented density, speeds and turns, full
//! annotation, determinism, and samples with every pedestrian as a neighbour.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use nest_data::synthetic::{CROWD_DENSITY, crowd_samples, crowd_scene};

#[test]
fn the_crowd_walks_as_documented() {
    for n in [1, 12, 256] {
        let scene = crowd_scene(n, 20, 7);
        assert_eq!(scene.tracks.len(), n);
        let half = 0.5 * (n as f64 / CROWD_DENSITY).sqrt();
        for t in &scene.tracks {
            assert_eq!(t.frames.len(), 20);
            assert!(t.frames.windows(2).all(|w| w[1] - w[0] == 10));
            assert!(t.x[0].abs() <= half && t.y[0].abs() <= half);
            let steps: Vec<(f64, f64)> = (1..20)
                .map(|i| (t.x[i] - t.x[i - 1], t.y[i] - t.y[i - 1]))
                .collect();
            for (dx, dy) in &steps {
                let speed = dx.hypot(*dy) / 0.4;
                assert!((0.8 - 1e-9..1.6 + 1e-9).contains(&speed), "{speed}");
            }
            for w in steps.windows(2) {
                let turn = (w[1].1.atan2(w[1].0) - w[0].1.atan2(w[0].0)).sin().asin();
                assert!(turn.abs() <= 0.1 + 1e-9, "{turn}");
            }
        }
        assert_eq!((scene.tracks[0].x[0], scene.tracks[0].y[0]), (0.0, 0.0));
    }
    assert_eq!(crowd_scene(12, 20, 7).tracks, crowd_scene(12, 20, 7).tracks);
    assert_ne!(crowd_scene(12, 20, 7).tracks, crowd_scene(12, 20, 8).tracks);
}

#[test]
fn samples_hold_every_pedestrian() {
    let samples = crowd_samples(64, 0..3, 8, 12, 1).unwrap();
    assert_eq!(samples.len(), 3);
    for s in &samples {
        assert_eq!(s.agents.len(), 64);
        assert_eq!(s.future.len(), 12);
        assert!(s.agents.iter().all(|a| a.mask.iter().all(|&m| m)));
    }
    assert!(crowd_samples(4, 4..5, 8, 12, 1).is_err());
}
