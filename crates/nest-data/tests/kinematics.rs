//! Finite-difference kinematics and the target frame against closed forms: a track under
//! constant acceleration along a known heading, without recorded velocities.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use nest_data::sample::{FEAT_AX, FEAT_AY, FEAT_COS, FEAT_SIN, FEAT_VX, FEAT_VY, FEAT_X, FEAT_Y};
use nest_data::{AgentClass, SampleSpec, Scene, SceneIndex, SceneMeta, Split, Track};

#[test]
fn constant_acceleration_along_a_heading() {
    // x(t) = o + u (v0 t + a t² / 2) along the unit vector u at 30 degrees; 10 Hz frames,
    // sampled every 2 frames (5 Hz) by the window below.
    let (v0, a, heading) = (3.0, 0.5, 30f64.to_radians());
    let u = [heading.cos(), heading.sin()];
    let frames: Vec<i64> = (0..40).collect();
    let s = |t: f64| v0 * t + 0.5 * a * t * t;
    let x = frames
        .iter()
        .map(|&f| 10.0 + u[0] * s(f as f64 / 10.0))
        .collect();
    let y = frames
        .iter()
        .map(|&f| -4.0 + u[1] * s(f as f64 / 10.0))
        .collect();
    let scene = Scene {
        meta: SceneMeta {
            dataset: "synthetic".into(),
            split: Split::Test,
            scene_id: "ca".into(),
            file: "none".into(),
            frame_rate: 10.0,
        },
        tracks: vec![Track::from_positions(
            "1",
            AgentClass::Vehicle,
            frames,
            x,
            y,
        )],
        lanes: Vec::new(),
    };
    let spec = SampleSpec {
        history: 6,
        future: 4,
        rate_hz: 5.0,
        range_m: 50.0,
        max_agents: 4,
        max_lanes: 0,
        lane_points: 0,
        lane_extent: None,
    };
    let window: Vec<i64> = (0..10).map(|k| 2 * k as i64).collect();
    let sample = SceneIndex::new(scene).build(0, &window, &spec).unwrap();
    let dt = 0.2;
    let t_cur = 1.0; // frame 10
    // The local x axis is the velocity direction at the current step, which is u.
    assert!((sample.transform.heading - heading).abs() < 1e-9);
    for (k, f) in sample.target().features.iter().enumerate() {
        let t = k as f64 * dt;
        // Position along u relative to the current one.
        assert!(
            (f64::from(f[FEAT_X]) - (s(t) - s(t_cur))).abs() < 1e-5,
            "x at step {k}"
        );
        assert!(f64::from(f[FEAT_Y]).abs() < 1e-5);
        // Backward difference of a quadratic: the speed at the midpoint, v0 + a (t − dt/2);
        // the first step uses the forward difference, the speed at t + dt/2.
        let mid = if k == 0 { t + dt / 2.0 } else { t - dt / 2.0 };
        assert!(
            (f64::from(f[FEAT_VX]) - (v0 + a * mid)).abs() < 1e-5,
            "vx at step {k}: {}",
            f[FEAT_VX]
        );
        assert!(f64::from(f[FEAT_VY]).abs() < 1e-5);
        // The difference of those speeds is exactly a (the first two steps share dt-spaced midpoints).
        if k >= 2 {
            assert!(
                (f64::from(f[FEAT_AX]) - a).abs() < 1e-4,
                "ax at step {k}: {}",
                f[FEAT_AX]
            );
        }
        assert!(f64::from(f[FEAT_AY]).abs() < 1e-4);
        assert!(f[FEAT_SIN].abs() < 1e-6 && (f[FEAT_COS] - 1.0).abs() < 1e-6);
    }
    for (k, p) in sample.future.iter().enumerate() {
        let t = t_cur + (k + 1) as f64 * dt;
        assert!((f64::from(p[0]) - (s(t) - s(t_cur))).abs() < 1e-4 && p[1].abs() < 1e-4);
    }
}
