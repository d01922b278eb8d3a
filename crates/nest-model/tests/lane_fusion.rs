//! `LaneEncoder` and `ContextFusion`: shapes, names, padded-lane invariance, the no-lane path
//! (`F_c = F_i`), gradients to every parameter.

#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use candle_core::{DType, Device, Tensor};
use candle_nn::VarMap;
use common::{Rng, assert_every_var_has_grad, max_abs_diff, random_scalar, sum_abs, vb};
use nest_model::{ContextFusion, LaneEncoder, NestConfig};

fn cfg() -> NestConfig {
    NestConfig {
        hidden: 16,
        heads: 4,
        lane_layers: 3,
        ..common::v1_default()
    }
}

fn valid(rows: &[&[f32]]) -> Tensor {
    let b = rows.len();
    let l = rows[0].len();
    Tensor::from_vec(rows.concat(), (b, l), &Device::Cpu).unwrap()
}

#[test]
fn lane_encoder_shapes_names_and_padding() {
    let varmap = VarMap::new();
    let enc = LaneEncoder::new(&cfg(), vb(&varmap)).unwrap();
    let mut rng = Rng::new(1);
    let lanes = rng.tensor(&[2, 3, 7, 4]);
    let lv = valid(&[&[1., 1., 0.], &[1., 0., 0.]]);
    let f = enc.forward(&lanes, &lv).unwrap();
    assert_eq!(f.dims(), &[2, 3, 16]);
    assert_eq!(sum_abs(&f.narrow(1, 2, 1).unwrap()), 0.0);
    assert_eq!(sum_abs(&f.get(1).unwrap().narrow(0, 1, 2).unwrap()), 0.0);
    assert!(sum_abs(&f.get(1).unwrap().narrow(0, 0, 1).unwrap()) > 0.0);

    let vars = varmap.data().lock().unwrap();
    let shape = |n: &str| vars.get(n).map(|v| v.dims().to_vec());
    assert_eq!(shape("layers.0.linear.weight"), Some(vec![8, 4]));
    assert_eq!(shape("layers.1.linear.weight"), Some(vec![8, 16]));
    assert_eq!(shape("layers.2.linear.weight"), Some(vec![16, 16]));
    assert_eq!(shape("layers.2.norm.bias"), Some(vec![16]));
    assert_eq!(vars.len(), 12);
}

#[test]
fn a_lane_is_a_set_of_points_and_independent_of_other_lanes() {
    let varmap = VarMap::new();
    let enc = LaneEncoder::new(&cfg(), vb(&varmap)).unwrap();
    let mut rng = Rng::new(2);
    let lanes = rng.tensor(&[1, 2, 5, 4]);
    let lv = valid(&[&[1., 1.]]);
    let f = enc.forward(&lanes, &lv).unwrap();
    // Reversing the point order leaves the max-pooled feature unchanged.
    let rev = Tensor::new(&[4u32, 3, 2, 1, 0], &Device::Cpu).unwrap();
    let f_rev = enc
        .forward(&lanes.index_select(&rev, 2).unwrap(), &lv)
        .unwrap();
    assert!(max_abs_diff(&f, &f_rev) < 1e-6);
    // Lane 0 alone gives the same feature as lane 0 next to lane 1.
    let alone = enc
        .forward(&lanes.narrow(1, 0, 1).unwrap(), &valid(&[&[1.]]))
        .unwrap();
    assert!(max_abs_diff(&alone, &f.narrow(1, 0, 1).unwrap()) < 1e-6);
}

#[test]
fn single_layer_lane_encoder_works() {
    let c = NestConfig {
        lane_layers: 1,
        ..cfg()
    };
    let varmap = VarMap::new();
    let enc = LaneEncoder::new(&c, vb(&varmap)).unwrap();
    let mut rng = Rng::new(3);
    let f = enc
        .forward(&rng.tensor(&[1, 2, 4, 4]), &valid(&[&[1., 1.]]))
        .unwrap();
    assert_eq!(f.dims(), &[1, 2, 16]);
    assert_eq!(varmap.data().lock().unwrap().len(), 4);
}

#[test]
fn fusion_without_lanes_is_the_interaction_feature() {
    let varmap = VarMap::new();
    let fusion = ContextFusion::new(&cfg(), vb(&varmap)).unwrap();
    let mut rng = Rng::new(4);
    let fi = rng.tensor(&[2, 16]);
    let none = fusion.forward(&fi, None).unwrap();
    assert_eq!(max_abs_diff(&none, &fi), 0.0);
    // All lanes of sample 1 padded: sample 1 gets F_i exactly, sample 0 does not.
    let fl = rng.tensor(&[2, 3, 16]);
    let lv = valid(&[&[1., 0., 1.], &[0., 0., 0.]]);
    let fc = fusion.forward(&fi, Some((&fl, &lv))).unwrap();
    assert_eq!(fc.dims(), &[2, 16]);
    assert_eq!(max_abs_diff(&fc.get(1).unwrap(), &fi.get(1).unwrap()), 0.0);
    assert!(max_abs_diff(&fc.get(0).unwrap(), &fi.get(0).unwrap()) > 1e-4);
}

#[test]
fn padded_lanes_change_nothing_end_to_end() {
    let varmap = VarMap::new();
    let enc = LaneEncoder::new(&cfg(), vb(&varmap).pp("lane_encoder")).unwrap();
    let fusion = ContextFusion::new(&cfg(), vb(&varmap).pp("context_fusion")).unwrap();
    let mut rng = Rng::new(5);
    let fi = rng.tensor(&[2, 16]);
    let lanes = rng.tensor(&[2, 2, 6, 4]);
    let lv = valid(&[&[1., 1.], &[1., 0.]]);
    let fc = fusion
        .forward(&fi, Some((&enc.forward(&lanes, &lv).unwrap(), &lv)))
        .unwrap();
    // Append a padded lane full of garbage, and garbage in the already padded lane.
    let junk = (rng.tensor(&[2, 1, 6, 4]) * 1e3).unwrap();
    let mut lanes2 = Tensor::cat(&[&lanes, &junk], 1).unwrap();
    let garbage = (rng.tensor(&[1, 1, 6, 4]) * 50.0).unwrap();
    lanes2 = lanes2
        .slice_assign(&[1..2, 1..2, 0..6, 0..4], &garbage)
        .unwrap();
    let lv2 = valid(&[&[1., 1., 0.], &[1., 0., 0.]]);
    let fc2 = fusion
        .forward(&fi, Some((&enc.forward(&lanes2, &lv2).unwrap(), &lv2)))
        .unwrap();
    assert!(
        max_abs_diff(&fc, &fc2) < 1e-6,
        "{}",
        max_abs_diff(&fc, &fc2)
    );
}

#[test]
fn gradients_reach_every_parameter() {
    let varmap = VarMap::new();
    let enc = LaneEncoder::new(&cfg(), vb(&varmap).pp("lane_encoder")).unwrap();
    let fusion = ContextFusion::new(&cfg(), vb(&varmap).pp("context_fusion")).unwrap();
    let mut rng = Rng::new(6);
    let fi = rng.tensor(&[2, 16]);
    let lanes = rng.tensor(&[2, 3, 6, 4]);
    let lv = valid(&[&[1., 1., 1.], &[1., 1., 0.]]);
    let fc = fusion
        .forward(&fi, Some((&enc.forward(&lanes, &lv).unwrap(), &lv)))
        .unwrap();
    let n = assert_every_var_has_grad(&varmap, &random_scalar(&fc, &mut rng));
    assert_eq!(n, 12 + 4);
    let names: Vec<String> = varmap.data().lock().unwrap().keys().cloned().collect();
    assert!(names.contains(&"context_fusion.attn.in_proj_weight".to_string()));
    assert!(names.contains(&"lane_encoder.layers.0.linear.weight".to_string()));
    let _ = DType::F32;
}
