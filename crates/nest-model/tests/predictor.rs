//! `MultiModalPredictor`: shapes, one generator per mode with PyTorch-style names, positive
//! scales above the floor, normalised probabilities, the single-mode ablation, gradients.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use candle_nn::VarMap;
use common::{Rng, assert_every_var_has_grad, max_abs_diff, random_scalar, vb};
use nest_model::{Ablation, ModelError, MultiModalPredictor, NestConfig};

fn cfg() -> NestConfig {
    NestConfig {
        hidden: 16,
        heads: 2,
        modes: 3,
        t_f: 5,
        min_scale: 0.05,
        ..common::v1_default()
    }
}

#[test]
fn shapes_names_scales_and_probabilities() {
    let varmap = VarMap::new();
    let pred = MultiModalPredictor::new(&cfg(), vb(&varmap)).unwrap();
    assert_eq!(pred.modes(), 3);
    let mut rng = Rng::new(1);
    let fc = (rng.tensor(&[4, 16]) * 20.0).unwrap();
    let fa = (rng.tensor(&[4, 16]) * 20.0).unwrap();
    let p = pred.forward(&fc, &fa).unwrap();
    assert_eq!(p.loc.dims(), &[4, 3, 5, 2]);
    assert_eq!(p.scale.dims(), &[4, 3, 5, 2]);
    assert_eq!(p.logits.dims(), &[4, 3]);
    assert_eq!(p.probs.dims(), &[4, 3]);
    let scales = p.scale.flatten_all().unwrap().to_vec1::<f32>().unwrap();
    assert!(
        scales.iter().all(|b| b.is_finite() && *b >= 0.05),
        "{scales:?}"
    );
    for row in p.probs.to_vec2::<f32>().unwrap() {
        assert!((row.iter().sum::<f32>() - 1.0).abs() < 1e-6);
        assert!(row.iter().all(|x| *x > 0.0));
    }
    let softmax = candle_nn::ops::softmax_last_dim(&p.logits).unwrap();
    assert!(max_abs_diff(&softmax, &p.probs) < 1e-6);

    let vars = varmap.data().lock().unwrap();
    assert_eq!(vars.len(), 3 * 6);
    for k in 0..3 {
        let shape = |s: &str| vars[&format!("generators.{k}.{s}")].dims().to_vec();
        assert_eq!(shape("fc1.weight"), vec![16, 32]);
        assert_eq!(shape("fc2.weight"), vec![16, 16]);
        assert_eq!(shape("head.weight"), vec![4 * 5 + 1, 16]);
        assert_eq!(shape("head.bias"), vec![4 * 5 + 1]);
    }
}

#[test]
fn modes_are_independent_generators() {
    // Different generators give different trajectories for the same input.
    let varmap = VarMap::new();
    let pred = MultiModalPredictor::new(&cfg(), vb(&varmap)).unwrap();
    let mut rng = Rng::new(2);
    let p = pred
        .forward(&rng.tensor(&[1, 16]), &rng.tensor(&[1, 16]))
        .unwrap();
    let m0 = p.loc.narrow(1, 0, 1).unwrap();
    let m1 = p.loc.narrow(1, 1, 1).unwrap();
    assert!(max_abs_diff(&m0, &m1) > 1e-3);
}

#[test]
fn the_single_mode_ablation_has_one_generator() {
    let c = NestConfig {
        ablation: Ablation::SingleMode,
        ..cfg()
    };
    let varmap = VarMap::new();
    let pred = MultiModalPredictor::new(&c, vb(&varmap)).unwrap();
    let mut rng = Rng::new(3);
    let p = pred
        .forward(&rng.tensor(&[2, 16]), &rng.tensor(&[2, 16]))
        .unwrap();
    assert_eq!(p.loc.dims(), &[2, 1, 5, 2]);
    assert_eq!(
        p.probs.to_vec2::<f32>().unwrap(),
        vec![vec![1.0], vec![1.0]]
    );
}

#[test]
fn gradients_reach_every_parameter() {
    let varmap = VarMap::new();
    let pred = MultiModalPredictor::new(&cfg(), vb(&varmap)).unwrap();
    let mut rng = Rng::new(4);
    let p = pred
        .forward(&rng.tensor(&[3, 16]), &rng.tensor(&[3, 16]))
        .unwrap();
    let s = (random_scalar(&p.loc, &mut rng)
        + random_scalar(&p.scale, &mut rng)
        + random_scalar(&p.probs, &mut rng))
    .unwrap();
    assert_eq!(assert_every_var_has_grad(&varmap, &s), 18);
}

#[test]
fn mismatched_inputs_are_shape_errors() {
    let varmap = VarMap::new();
    let pred = MultiModalPredictor::new(&cfg(), vb(&varmap)).unwrap();
    let mut rng = Rng::new(5);
    match pred.forward(&rng.tensor(&[2, 16]), &rng.tensor(&[3, 16])) {
        Err(ModelError::Shape { what: "target", .. }) => {}
        other => panic!("{other:?}"),
    }
}

#[test]
fn nuscenes_preset_parameter_count() {
    // Per generator: fc1 128·64 + 64, fc2 64·64 + 64, head 64·49 + 49 (t_f = 12).
    let varmap = VarMap::new();
    let pred = MultiModalPredictor::new(&NestConfig::nuscenes(), vb(&varmap)).unwrap();
    assert_eq!(pred.modes(), 10);
    let per = (128 * 64 + 64) + (64 * 64 + 64) + (64 * 49 + 49);
    assert_eq!(common::param_count(&varmap), 10 * per);
}
