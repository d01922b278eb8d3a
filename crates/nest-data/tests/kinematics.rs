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
        kinematics: nest_data::Kinematics::Recorded,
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

/// A one-track scene at 10 Hz with the given positions (x only, y = 0) and wrong recorded
/// velocity and acceleration columns (the smoothed kinematics must not read them).
fn scene_with(frames: Vec<i64>, x: Vec<f64>) -> Scene {
    let n = frames.len();
    let mut track = Track::from_positions("1", AgentClass::Vehicle, frames, x, vec![0.0; n]);
    track.vx = Some(vec![99.0; n]);
    track.vy = Some(vec![99.0; n]);
    track.ax = Some(vec![99.0; n]);
    track.ay = Some(vec![99.0; n]);
    Scene {
        meta: SceneMeta {
            dataset: "synthetic".into(),
            split: Split::Test,
            scene_id: "smooth".into(),
            file: "none".into(),
            frame_rate: 10.0,
        },
        tracks: vec![track],
        lanes: Vec::new(),
    }
}

fn smoothed_spec(window_s: f64) -> SampleSpec {
    SampleSpec {
        history: 3,
        future: 2,
        rate_hz: 5.0,
        range_m: 50.0,
        max_agents: 4,
        max_lanes: 0,
        lane_points: 0,
        lane_extent: None,
        kinematics: nest_data::Kinematics::Smoothed { window_s },
    }
}

#[test]
fn smoothed_kinematics_recover_a_constant_acceleration_exactly() {
    // x(t) = 2 + 5 t − 0.75 t² (decelerating at 1.5 m/s², still moving forwards).
    let (v0, a) = (5.0, -1.5);
    let frames: Vec<i64> = (0..30).collect();
    let x = frames
        .iter()
        .map(|&f| {
            let t = f as f64 / 10.0;
            2.0 + v0 * t + 0.5 * a * t * t
        })
        .collect();
    let scene = scene_with(frames, x);
    // Steps at frames 10, 12, 14 (current), then 16, 18.
    let window: Vec<i64> = (5..10).map(|k| 2 * k).collect();
    let sample = SceneIndex::new(scene)
        .build(0, &window, &smoothed_spec(0.8))
        .unwrap();
    for (k, f) in sample.target().features.iter().enumerate() {
        let t = window[k] as f64 / 10.0;
        assert!(
            (f64::from(f[FEAT_VX]) - (v0 + a * t)).abs() < 1e-4,
            "vx at step {k}: {}",
            f[FEAT_VX]
        );
        assert!((f64::from(f[FEAT_AX]) - a).abs() < 1e-3, "ax at step {k}");
        assert!(f64::from(f[FEAT_VY]).abs() < 1e-6 && f64::from(f[FEAT_AY]).abs() < 1e-6);
    }
}

#[test]
fn smoothed_kinematics_are_the_causal_least_squares_quadratic() {
    // The current step (frame 8) has the window [4, 8] (0.4 s): positions 0, 0.5, 0.7, 1.6,
    // 2.0 at t = −0.4 .. 0 s. The least-squares quadratic (numpy.linalg.lstsq on [1, t, t²])
    // has slope 6.528571428571424 and second derivative 7.142857142857123 at t = 0.
    let frames: Vec<i64> = (0..12).collect();
    let mut x = vec![0.0; 12];
    x[4..9].copy_from_slice(&[0.0, 0.5, 0.7, 1.6, 2.0]);
    // After the current frame the track jumps: a causal fit never sees it.
    x[9..12].copy_from_slice(&[50.0, -50.0, 70.0]);
    let scene = scene_with(frames, x);
    let window: Vec<i64> = vec![4, 6, 8, 10, 11];
    let sample = SceneIndex::new(scene)
        .build(0, &window, &smoothed_spec(0.4))
        .unwrap();
    let current = sample.target().features[2];
    // The target frame's x axis is the (smoothed) velocity's direction, world +x here.
    assert!(sample.transform.heading.abs() < 1e-12);
    assert!((f64::from(current[FEAT_VX]) - 6.528571428571424).abs() < 1e-4);
    assert!((f64::from(current[FEAT_AX]) - 7.142857142857123).abs() < 1e-3);
    // The first step (frame 4) has the window [0, 4]: five zeros, so zero velocity.
    let first = sample.target().features[0];
    assert!(f64::from(first[FEAT_VX]).abs() < 1e-6);
}

#[test]
fn a_window_of_two_positions_falls_back_to_finite_differences() {
    // A 0.1 s window holds two positions: the fit needs three, so the features are the finite
    // differences over the sampled steps (0.2 s apart), as without smoothing.
    let frames: Vec<i64> = (0..12).collect();
    let x: Vec<f64> = frames.iter().map(|&f| (f as f64 / 10.0).powi(2)).collect();
    let scene = scene_with(frames, x.clone());
    let window: Vec<i64> = vec![4, 6, 8, 10, 11];
    let sample = SceneIndex::new(scene)
        .build(0, &window, &smoothed_spec(0.1))
        .unwrap();
    let vx = f64::from(sample.target().features[2][FEAT_VX]);
    assert!((vx - (x[8] - x[6]) / 0.2).abs() < 1e-5, "{vx}");
}

#[test]
fn a_bad_smoothing_window_is_refused() {
    for w in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        let err = smoothed_spec(w).validate().unwrap_err().to_string();
        assert!(err.contains("kinematics"), "{err}");
    }
}

#[test]
fn differenced_kinematics_ignore_the_recorded_columns() {
    // x = t² at 10 Hz, sampled at 5 Hz: backward differences over 0.2 s, whatever the
    // recorded (wrong) columns say.
    let frames: Vec<i64> = (0..12).collect();
    let x: Vec<f64> = frames.iter().map(|&f| (f as f64 / 10.0).powi(2)).collect();
    let scene = scene_with(frames, x.clone());
    let window: Vec<i64> = vec![4, 6, 8, 10, 11];
    let spec = SampleSpec {
        kinematics: nest_data::Kinematics::Differenced,
        ..smoothed_spec(1.0)
    };
    let sample = SceneIndex::new(scene).build(0, &window, &spec).unwrap();
    let f = sample.target().features[2];
    let v = |a: usize, b: usize| (x[b] - x[a]) / 0.2;
    assert!((f64::from(f[FEAT_VX]) - v(6, 8)).abs() < 1e-5);
    assert!((f64::from(f[FEAT_AX]) - (v(6, 8) - v(4, 6)) / 0.2).abs() < 1e-3);
    // Recorded: the (wrong) columns, rotated into the target frame.
    let recorded = SampleSpec {
        kinematics: nest_data::Kinematics::Recorded,
        ..spec
    };
    let scene = scene_with((0..12).collect(), x);
    let sample = SceneIndex::new(scene).build(0, &window, &recorded).unwrap();
    let f = sample.target().features[2];
    assert!((f64::from(f[FEAT_VX]).hypot(f64::from(f[FEAT_VY])) - 99.0 * 2f64.sqrt()).abs() < 1e-3);
}
