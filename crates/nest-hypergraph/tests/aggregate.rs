//! Message passing on slices against dense references: naive `Hᵀ X` / `H Y` loops and the
//! NumPy golden vectors of `scripts/reference.py`.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use approx::assert_abs_diff_eq;
use nest_hypergraph::aggregate::{
    edge_to_vertex, edge_to_vertex_into, hgnn_conv, vertex_to_edge, vertex_to_edge_into,
};
use nest_hypergraph::{Aggregation, HypergraphError, Incidence};
use proptest::prelude::*;

mod common;
use common::{dense_h_y, dense_ht_x, golden};

fn assert_close(a: &[f32], b: &[f32], tol: f32) {
    assert_eq!(a.len(), b.len());
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        assert!(
            (x - y).abs() <= tol * (1.0 + y.abs()),
            "index {i}: {x} vs {y}"
        );
    }
}

#[test]
fn hand_computed_sum_mean_weighted() {
    // Hyperedge 0 = {0 (w 2), 1 (w 1)}, hyperedge 1 = {1 (w 0.5)}, vertex 2 alone.
    let h = Incidence::try_from_weighted(3, 2, [(0, 0, 2.0), (1, 0, 1.0), (1, 1, 0.5)]).unwrap();
    let x = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]; // [3, 2]
    assert_eq!(
        vertex_to_edge(&h, &x, 2, Aggregation::Sum).unwrap(),
        vec![4.0, 6.0, 3.0, 4.0]
    );
    assert_eq!(
        vertex_to_edge(&h, &x, 2, Aggregation::Mean).unwrap(),
        vec![2.0, 3.0, 3.0, 4.0]
    );
    assert_eq!(
        vertex_to_edge(&h, &x, 2, Aggregation::WeightedSum).unwrap(),
        vec![5.0, 8.0, 1.5, 2.0]
    );
    let y = [10.0, 20.0]; // [2, 1]
    assert_eq!(
        edge_to_vertex(&h, &y, 1, Aggregation::Sum).unwrap(),
        vec![10.0, 30.0, 0.0]
    );
    assert_eq!(
        edge_to_vertex(&h, &y, 1, Aggregation::Mean).unwrap(),
        vec![10.0, 15.0, 0.0]
    );
    assert_eq!(
        edge_to_vertex(&h, &y, 1, Aggregation::WeightedSum).unwrap(),
        vec![20.0, 20.0, 0.0]
    );
}

#[test]
fn wrong_lengths_are_errors_not_panics() {
    let h = Incidence::try_from_pairs(3, 2, [(0, 0)]).unwrap();
    assert!(matches!(
        vertex_to_edge(&h, &[1.0; 5], 2, Aggregation::Sum),
        Err(HypergraphError::LengthMismatch {
            expected: 6,
            actual: 5,
            ..
        })
    ));
    let mut out = [0.0; 3];
    assert!(vertex_to_edge_into(&h, &[1.0; 6], 2, Aggregation::Sum, &mut out).is_err());
    assert!(edge_to_vertex(&h, &[1.0; 3], 2, Aggregation::Sum).is_err());
    assert!(edge_to_vertex_into(&h, &[1.0; 4], 2, Aggregation::Sum, &mut [0.0; 5]).is_err());
    assert!(hgnn_conv(&h, &[1.0; 6], 2, Some(&[1.0])).is_err());
    assert!(matches!(
        hgnn_conv(&h, &[1.0; 6], 2, Some(&[1.0, f32::NAN])),
        Err(HypergraphError::NonFinite { .. })
    ));
}

#[test]
fn hgnn_conv_matches_numpy() {
    let g = golden();
    let h = Incidence::try_from_dense(g.n, g.m, &g.h).unwrap();
    let out = hgnn_conv(&h, &g.x, g.d, Some(&g.edge_weights)).unwrap();
    assert_close(&out, &g.hgnn_conv, 1e-5);
    assert_close(
        &vertex_to_edge(&h, &g.x, g.d, Aggregation::WeightedSum).unwrap(),
        &g.ht_x,
        1e-5,
    );
    assert_close(
        &edge_to_vertex(&h, &g.y, g.d, Aggregation::WeightedSum).unwrap(),
        &g.h_y,
        1e-5,
    );
    // The isolated vertex 6 maps to zero.
    assert!(out[6 * g.d..7 * g.d].iter().all(|&v| v == 0.0));
}

#[test]
fn hgnn_conv_default_weights_are_ones() {
    let g = golden();
    let h = Incidence::try_from_dense(g.n, g.m, &g.h).unwrap();
    let a = hgnn_conv(&h, &g.x, g.d, None).unwrap();
    let b = hgnn_conv(&h, &g.x, g.d, Some(&vec![1.0; g.m])).unwrap();
    assert_eq!(a, b);
}

fn arb_case() -> impl Strategy<Value = (usize, usize, usize, Vec<f32>, Vec<f32>)> {
    (1usize..8, 1usize..6, 1usize..4).prop_flat_map(|(n, m, d)| {
        let cell = prop_oneof![Just(0.0f32), Just(1.0f32), 0.1f32..3.0];
        (
            Just(n),
            Just(m),
            Just(d),
            proptest::collection::vec(cell, n * m),
            proptest::collection::vec(-5.0f32..5.0, n * d),
        )
    })
}

proptest! {
    #[test]
    fn v2e_then_e2v_equals_h_ht_x((n, m, d, hd, x) in arb_case()) {
        let h = Incidence::try_from_dense(n, m, &hd).unwrap();
        let y = vertex_to_edge(&h, &x, d, Aggregation::WeightedSum).unwrap();
        let back = edge_to_vertex(&h, &y, d, Aggregation::WeightedSum).unwrap();
        let reference = dense_h_y(&hd, &dense_ht_x(&hd, &x, n, m, d), n, m, d);
        for (a, b) in back.iter().zip(&reference) {
            prop_assert!((a - b).abs() <= 1e-4 * (1.0 + b.abs()), "{} vs {}", a, b);
        }
        // Sum uses the 0/1 pattern of H.
        let pattern: Vec<f32> = hd.iter().map(|&w| if w != 0.0 { 1.0 } else { 0.0 }).collect();
        let ys = vertex_to_edge(&h, &x, d, Aggregation::Sum).unwrap();
        let sums = edge_to_vertex(&h, &ys, d, Aggregation::Sum).unwrap();
        let reference = dense_h_y(&pattern, &dense_ht_x(&pattern, &x, n, m, d), n, m, d);
        for (a, b) in sums.iter().zip(&reference) {
            prop_assert!((a - b).abs() <= 1e-4 * (1.0 + b.abs()));
        }
    }

    #[test]
    fn mean_is_sum_over_size((n, m, d, hd, x) in arb_case()) {
        let h = Incidence::try_from_dense(n, m, &hd).unwrap();
        let sum = vertex_to_edge(&h, &x, d, Aggregation::Sum).unwrap();
        let mean = vertex_to_edge(&h, &x, d, Aggregation::Mean).unwrap();
        let sizes = h.edge_sizes();
        for e in 0..m {
            for k in 0..d {
                let expected = if sizes[e] == 0 { 0.0 } else { sum[e * d + k] / sizes[e] as f32 };
                assert_abs_diff_eq!(mean[e * d + k], expected, epsilon = 1e-5);
            }
        }
    }

    #[test]
    fn block_diagonal_equals_per_scene((n, m, d, hd, x) in arb_case(), (n2, m2, d2, hd2, x2) in arb_case()) {
        prop_assume!(d == d2);
        let a = Incidence::try_from_dense(n, m, &hd).unwrap();
        let b = Incidence::try_from_dense(n2, m2, &hd2).unwrap();
        let bd = Incidence::block_diagonal([&a, &b]);
        let xs: Vec<f32> = x.iter().chain(&x2).copied().collect();
        let joint = hgnn_conv(&bd.incidence, &xs, d, None).unwrap();
        let mut separate = hgnn_conv(&a, &x, d, None).unwrap();
        separate.extend(hgnn_conv(&b, &x2, d, None).unwrap());
        prop_assert_eq!(joint, separate);
    }
}
