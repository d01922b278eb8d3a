//! Physics baselines reproduce the motions they assume exactly, bridge masked history steps,
//! fall back with short histories and are deterministic per seed.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use nest_eval::baselines::{
    Baseline, History, MultiModalCv, constant_acceleration, constant_velocity, ctrv, multimodal_cv,
};
use nest_eval::metrics::{Mode, SampleMetrics};

const DT: f64 = 0.4;

fn history(f: impl Fn(f64) -> [f64; 2], steps: usize) -> History {
    let xy: Vec<[f64; 2]> = (0..steps).map(|i| f(i as f64 * DT)).collect();
    History::new(&xy, &vec![true; steps], DT).unwrap()
}

/// The future of `f` after a history of `steps` (present at `(steps - 1) * DT`).
fn future(f: impl Fn(f64) -> [f64; 2], steps: usize, horizon: usize) -> Vec<[f64; 2]> {
    (1..=horizon)
        .map(|j| f((steps - 1 + j) as f64 * DT))
        .collect()
}

fn max_err(a: &[[f64; 2]], b: &[[f64; 2]]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(p, q)| ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt())
        .fold(0.0, f64::max)
}

#[test]
fn each_model_is_exact_on_its_own_motion() {
    let line = |t: f64| [1.0 + 3.0 * t, -2.0 + 0.5 * t];
    let parabola = |t: f64| [1.0 + 3.0 * t + 0.8 * t * t, -2.0 - 0.3 * t * t];
    let (r, omega) = (20.0, 0.15);
    let circle = move |t: f64| {
        let a = omega * t + 0.3;
        [r * a.cos(), r * a.sin()]
    };
    let cv = constant_velocity(&history(line, 8), 12).unwrap();
    assert_eq!(cv.len(), 1);
    assert!(max_err(&cv[0].xy, &future(line, 8, 12)) < 1e-9);
    let ca = constant_acceleration(&history(parabola, 8), 12).unwrap();
    assert!(max_err(&ca[0].xy, &future(parabola, 8, 12)) < 1e-9);
    let turn = ctrv(&history(circle, 8), 12).unwrap();
    assert!(max_err(&turn[0].xy, &future(circle, 8, 12)) < 1e-6);
    // And CV is not exact on the parabola or the circle (the checks above can fail).
    let cv_on_circle = constant_velocity(&history(circle, 8), 12).unwrap();
    assert!(max_err(&cv_on_circle[0].xy, &future(circle, 8, 12)) > 1.0);
    // CTRV on a straight line is constant velocity.
    let straight = ctrv(&history(line, 8), 12).unwrap();
    assert!(max_err(&straight[0].xy, &future(line, 8, 12)) < 1e-9);
}

#[test]
fn masked_history_steps_are_bridged() {
    let parabola = |t: f64| [2.0 * t + 0.5 * t * t, 1.0 - t];
    let xy: Vec<[f64; 2]> = (0..8).map(|i| parabola(i as f64 * DT)).collect();
    let mut valid = vec![true; 8];
    valid[4] = false;
    valid[6] = false;
    // The present (index 7) stays valid; a masked present extrapolates from the last valid.
    let h = History::new(&xy, &valid, DT).unwrap();
    let ca = constant_acceleration(&h, 6).unwrap();
    assert!(max_err(&ca[0].xy, &future(parabola, 8, 6)) < 1e-9);
    let mut valid = vec![true; 8];
    valid[7] = false;
    let line = |t: f64| [t, 2.0 * t];
    let xy: Vec<[f64; 2]> = (0..8).map(|i| line(i as f64 * DT)).collect();
    let cv = constant_velocity(&History::new(&xy, &valid, DT).unwrap(), 5).unwrap();
    assert!(max_err(&cv[0].xy, &future(line, 8, 5)) < 1e-12);
}

#[test]
fn short_histories_fall_back_and_empty_ones_fail() {
    let one = History::from_optional(&[None, Some([3.0, 4.0]), None], DT).unwrap();
    for b in ["cv", "ca", "ctrv", "mmcv"] {
        let modes = Baseline::parse(b).unwrap().predict(&one, 4, 0).unwrap();
        assert!(
            modes.iter().all(|m| m.xy.iter().all(|&p| p == [3.0, 4.0])),
            "{b}"
        );
    }
    let two = History::from_optional(&[Some([0.0, 0.0]), Some([1.0, 0.0])], DT).unwrap();
    assert_eq!(ctrv(&two, 3).unwrap(), constant_velocity(&two, 3).unwrap());
    let none = History::from_optional(&[None, None], DT).unwrap();
    assert!(
        constant_velocity(&none, 3)
            .unwrap_err()
            .to_string()
            .contains("no valid")
    );
    assert!(History::new(&[[0.0, f64::NAN]], &[true], DT).is_err());
    assert!(History::new(&[[0.0, 0.0]], &[true, true], DT).is_err());
    assert!(Baseline::parse("kalman").is_err());
}

#[test]
fn multimodal_cv_is_seeded_and_helps_best_of_k() {
    // A pedestrian walking straight, then turning: best-of-20 beats the deterministic CV.
    let xy: Vec<[f64; 2]> = (0..8).map(|i| [i as f64 * 0.5, 0.0]).collect();
    let h = History::new(&xy, &[true; 8], DT).unwrap();
    let gt: Vec<Option<[f64; 2]>> = (1..=12)
        .map(|j| {
            let a = 0.35 * j as f64 / 12.0;
            Some([
                3.5 + 1.25 * j as f64 * DT * a.cos(),
                1.25 * j as f64 * DT * a.sin(),
            ])
        })
        .collect();
    let params = MultiModalCv::default();
    let a = multimodal_cv(&h, 12, &params, 42).unwrap();
    assert_eq!(a, multimodal_cv(&h, 12, &params, 42).unwrap());
    assert_ne!(a, multimodal_cv(&h, 12, &params, 43).unwrap());
    assert_eq!(a.len(), 20);
    assert!(a.iter().all(|m| (m.prob - 0.05).abs() < 1e-15));
    let best = SampleMetrics::compute(&gt, &a).unwrap().unwrap();
    let cv = SampleMetrics::compute(&gt, &constant_velocity(&h, 12).unwrap())
        .unwrap()
        .unwrap();
    assert!(best.min_ade(20) < cv.min_ade(1));
    // Headings only: every mode keeps the observed speed; with speed noise they differ.
    let speed = |m: &Mode| (m.xy[0][0] - 3.5).hypot(m.xy[0][1]) / DT;
    assert!(a.iter().all(|m| (speed(m) - 1.25).abs() < 1e-9));
    let noisy = MultiModalCv {
        speed_std: 0.2,
        ..params
    };
    let b = multimodal_cv(&h, 12, &noisy, 42).unwrap();
    assert!(b.iter().any(|m| (speed(m) - 1.25).abs() > 1e-3));
    // No perturbation at all: K copies of CV.
    let none = MultiModalCv {
        heading_std_deg: 0.0,
        ..params
    };
    let c = multimodal_cv(&h, 12, &none, 42).unwrap();
    let cv_xy = &constant_velocity(&h, 12).unwrap()[0].xy;
    assert!(c.iter().all(|m| max_err(&m.xy, cv_xy) < 1e-12));
}
