//! Differentiable candle aggregations: values and gradients against the dense `Hᵀ X` / `H Y`
//! matmul reference, and the NumPy golden HGNN convolution.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use candle_core::{D, DType, Device, Tensor, Var};
use nest_hypergraph::tensor::{TensorIncidence, dense_tensor};
use nest_hypergraph::{Aggregation, HypergraphError, Incidence};
use proptest::prelude::*;

mod common;

fn flat(t: &Tensor) -> Vec<f32> {
    t.flatten_all().unwrap().to_vec1::<f32>().unwrap()
}

fn assert_close(a: &Tensor, b: &Tensor, tol: f32) {
    let (a, b) = (flat(a), flat(b));
    assert_eq!(a.len(), b.len());
    for (i, (x, y)) in a.iter().zip(&b).enumerate() {
        assert!(
            (x - y).abs() <= tol * (1.0 + y.abs()),
            "index {i}: {x} vs {y}"
        );
    }
}

/// Checks values and gradients (w.r.t. features and entry weights) of both directions.
fn check_against_dense(n: usize, m: usize, d: usize, dense: &[f32], seed: u64) {
    let dev = Device::Cpu;
    let h = Incidence::try_from_dense(n, m, dense).unwrap();
    let th = TensorIncidence::new(&h, &dev).unwrap();
    let noise = |len: usize, salt: u64| -> Vec<f32> {
        (0..len)
            .map(|i| ((((i as u64 + 1) * 2654435761) ^ (seed + salt)) % 1000) as f32 / 250.0 - 2.0)
            .collect()
    };
    let x = Var::from_vec(noise(n * d, 1), (n, d), &dev).unwrap();
    let y = Var::from_vec(noise(m * d, 2), (m, d), &dev).unwrap();
    let r_e = Tensor::from_vec(noise(m * d, 3), (m, d), &dev).unwrap();
    let r_v = Tensor::from_vec(noise(n * d, 4), (n, d), &dev).unwrap();
    let w_sparse = Var::from_tensor(th.weights()).unwrap();
    let h_dense = Var::from_vec(dense.to_vec(), (n, m), &dev).unwrap();
    if h.nnz() == 0 {
        // Nothing depends on the inputs: the outputs are zeros and there is no gradient.
        let out = th
            .vertex_to_edge_with(x.as_tensor(), w_sparse.as_tensor())
            .unwrap();
        assert!(flat(&out).iter().all(|&v| v == 0.0));
        return;
    }

    // Vertex to hyperedge: Hᵀ X.
    let sparse = th
        .vertex_to_edge_with(x.as_tensor(), w_sparse.as_tensor())
        .unwrap();
    let reference = h_dense
        .as_tensor()
        .t()
        .unwrap()
        .matmul(x.as_tensor())
        .unwrap();
    check_pair(&h, &sparse, &reference, &r_e, &x, &w_sparse, &h_dense);

    // Hyperedge to vertex: H Y.
    let sparse = th
        .edge_to_vertex_with(y.as_tensor(), w_sparse.as_tensor())
        .unwrap();
    let reference = h_dense.as_tensor().matmul(y.as_tensor()).unwrap();
    check_pair(&h, &sparse, &reference, &r_v, &y, &w_sparse, &h_dense);

    // The fixed-weight aggregations equal the same products.
    let ws = th
        .vertex_to_edge(x.as_tensor(), Aggregation::WeightedSum)
        .unwrap();
    assert_close(
        &ws,
        &h_dense
            .as_tensor()
            .t()
            .unwrap()
            .matmul(x.as_tensor())
            .unwrap(),
        1e-5,
    );
    let pattern = dense_tensor(&h, &dev)
        .unwrap()
        .ne(0f32)
        .unwrap()
        .to_dtype(DType::F32)
        .unwrap();
    let sum = th.edge_to_vertex(y.as_tensor(), Aggregation::Sum).unwrap();
    assert_close(&sum, &pattern.matmul(y.as_tensor()).unwrap(), 1e-5);
    let mean = th.vertex_to_edge(x.as_tensor(), Aggregation::Mean).unwrap();
    let sizes = pattern
        .sum(0)
        .unwrap()
        .clamp(1f32, f32::MAX)
        .unwrap()
        .unsqueeze(1)
        .unwrap();
    let dense_mean = pattern
        .t()
        .unwrap()
        .matmul(x.as_tensor())
        .unwrap()
        .broadcast_div(&sizes)
        .unwrap();
    assert_close(&mean, &dense_mean, 1e-5);
    let mean_v = th.edge_to_vertex(y.as_tensor(), Aggregation::Mean).unwrap();
    let degrees = pattern
        .sum(D::Minus1)
        .unwrap()
        .clamp(1f32, f32::MAX)
        .unwrap()
        .unsqueeze(1)
        .unwrap();
    let dense_mean_v = pattern
        .matmul(y.as_tensor())
        .unwrap()
        .broadcast_div(&degrees)
        .unwrap();
    assert_close(&mean_v, &dense_mean_v, 1e-5);
}

/// Gradients of the scalar `sum(out ⊙ r)`.
fn grads(out: &Tensor, r: &Tensor) -> candle_core::backprop::GradStore {
    out.mul(r).unwrap().sum_all().unwrap().backward().unwrap()
}

/// Values, input gradients and entry-weight gradients of a sparse result against its dense
/// reference.
fn check_pair(
    h: &Incidence,
    sparse: &Tensor,
    reference: &Tensor,
    r: &Tensor,
    input: &Var,
    w_sparse: &Var,
    h_dense: &Var,
) {
    assert_close(sparse, reference, 1e-5);
    let (gs, gd) = (grads(sparse, r), grads(reference, r));
    assert_close(gs.get(input).unwrap(), gd.get(input).unwrap(), 1e-5);
    check_entry_grads(h, gs.get(w_sparse).unwrap(), gd.get(h_dense).unwrap());
}

/// The gradient of each sparse entry weight equals the dense gradient at that position.
fn check_entry_grads(h: &Incidence, sparse: &Tensor, dense: &Tensor) {
    let sparse = flat(sparse);
    let dense = flat(dense);
    for (k, (v, e, _)) in h.entries().enumerate() {
        let expected = dense[v * h.n_edges() + e];
        assert!((sparse[k] - expected).abs() <= 1e-5 * (1.0 + expected.abs()));
    }
}

#[test]
fn values_and_gradients_match_dense_on_a_fixed_case() {
    let dense = [1.0, 0.0, 0.5, 0.0, 2.0, 1.0, 0.0, 0.0, 0.0, 1.0, 1.0, 0.0];
    check_against_dense(4, 3, 5, &dense, 11);
}

#[test]
fn empty_incidence_gives_zeros() {
    let dev = Device::Cpu;
    let th = TensorIncidence::new(&Incidence::empty(3, 2), &dev).unwrap();
    let x = Tensor::ones((3, 4), DType::F32, &dev).unwrap();
    let y = th.vertex_to_edge(&x, Aggregation::Mean).unwrap();
    assert_eq!(y.dims(), &[2, 4]);
    assert!(flat(&y).iter().all(|&v| v == 0.0));
    assert!(
        flat(&th.hgnn_conv(&x, None).unwrap())
            .iter()
            .all(|&v| v == 0.0)
    );
}

#[test]
fn shape_errors_are_reported() {
    let dev = Device::Cpu;
    let h = Incidence::try_from_pairs(3, 2, [(0, 0), (1, 1)]).unwrap();
    let th = TensorIncidence::new(&h, &dev).unwrap();
    let wrong_rows = Tensor::ones((4, 2), DType::F32, &dev).unwrap();
    assert!(matches!(
        th.vertex_to_edge(&wrong_rows, Aggregation::Sum),
        Err(HypergraphError::SizeMismatch {
            left: 4,
            right: 3,
            ..
        })
    ));
    let rank3 = Tensor::ones((3, 2, 1), DType::F32, &dev).unwrap();
    assert!(th.edge_to_vertex(&rank3, Aggregation::Sum).is_err());
    let x = Tensor::ones((3, 2), DType::F32, &dev).unwrap();
    let bad_w = Tensor::ones(5, DType::F32, &dev).unwrap();
    assert!(matches!(
        th.vertex_to_edge_with(&x, &bad_w),
        Err(HypergraphError::LengthMismatch {
            expected: 2,
            actual: 5,
            ..
        })
    ));
}

#[test]
fn hgnn_conv_matches_numpy_and_the_slice_version() {
    let g = common::golden();
    let dev = Device::Cpu;
    let h = Incidence::try_from_dense(g.n, g.m, &g.h).unwrap();
    let th = TensorIncidence::new(&h, &dev).unwrap();
    let x = Tensor::from_vec(g.x.clone(), (g.n, g.d), &dev).unwrap();
    let w = Tensor::from_vec(g.edge_weights.clone(), g.m, &dev).unwrap();
    let out = th.hgnn_conv(&x, Some(&w)).unwrap();
    let golden = Tensor::from_vec(g.hgnn_conv.clone(), (g.n, g.d), &dev).unwrap();
    assert_close(&out, &golden, 1e-5);
    let slice =
        nest_hypergraph::aggregate::hgnn_conv(&h, &g.x, g.d, Some(&g.edge_weights)).unwrap();
    assert_close(
        &out,
        &Tensor::from_vec(slice, (g.n, g.d), &dev).unwrap(),
        1e-6,
    );
}

#[test]
fn hgnn_conv_gradient_matches_dense_formula() {
    // d/dX and d/dw of sum(R ⊙ conv(X, w)) against the dense matrix expression.
    let g = common::golden();
    let dev = Device::Cpu;
    let h = Incidence::try_from_dense(g.n, g.m, &g.h).unwrap();
    let th = TensorIncidence::new(&h, &dev).unwrap();
    let x = Var::from_vec(g.x.clone(), (g.n, g.d), &dev).unwrap();
    let w = Var::from_vec(g.edge_weights.clone(), g.m, &dev).unwrap();
    let r = Tensor::from_vec(
        g.y.iter().cycle().take(g.n * g.d).copied().collect(),
        (g.n, g.d),
        &dev,
    )
    .unwrap();

    let sparse = th.hgnn_conv(x.as_tensor(), Some(w.as_tensor())).unwrap();
    let gs = sparse
        .mul(&r)
        .unwrap()
        .sum_all()
        .unwrap()
        .backward()
        .unwrap();

    let hd = Tensor::from_vec(g.h.clone(), (g.n, g.m), &dev).unwrap();
    let dv = hd.matmul(&w.as_tensor().unsqueeze(1).unwrap()).unwrap(); // [n, 1]
    let positive = dv.gt(0f32).unwrap();
    let dv_isqrt = positive
        .where_cond(
            &dv.clamp(1e-12f32, f32::MAX)
                .unwrap()
                .sqrt()
                .unwrap()
                .recip()
                .unwrap(),
            &dv.zeros_like().unwrap(),
        )
        .unwrap();
    let de = hd.sum(0).unwrap();
    let de_pos = de.gt(0f32).unwrap();
    let de_inv = de_pos
        .where_cond(
            &de.clamp(1e-12f32, f32::MAX).unwrap().recip().unwrap(),
            &de.zeros_like().unwrap(),
        )
        .unwrap();
    let scale = w.as_tensor().mul(&de_inv).unwrap().unsqueeze(0).unwrap(); // [1, m]
    let xs = x.as_tensor().broadcast_mul(&dv_isqrt).unwrap();
    let dense = hd
        .broadcast_mul(&scale)
        .unwrap()
        .matmul(&hd.t().unwrap().matmul(&xs).unwrap())
        .unwrap()
        .broadcast_mul(&dv_isqrt)
        .unwrap();
    assert_close(&sparse, &dense, 1e-5);
    let gd = grads(&dense, &r);
    assert_close(gs.get(&x).unwrap(), gd.get(&x).unwrap(), 1e-5);
    assert_close(gs.get(&w).unwrap(), gd.get(&w).unwrap(), 1e-5);
}

fn arb_case() -> impl Strategy<Value = (usize, usize, usize, Vec<f32>, u64)> {
    (1usize..7, 1usize..6, 1usize..5).prop_flat_map(|(n, m, d)| {
        let cell = prop_oneof![2 => Just(0.0f32), 1 => Just(1.0f32), 1 => 0.1f32..2.0];
        (
            Just(n),
            Just(m),
            Just(d),
            proptest::collection::vec(cell, n * m),
            any::<u64>(),
        )
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    #[test]
    fn random_cases_match_dense((n, m, d, dense, seed) in arb_case()) {
        check_against_dense(n, m, d, &dense, seed);
    }
}
