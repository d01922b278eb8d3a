//! Construction, accessors and structural operations of `Incidence`.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use nest_hypergraph::{HypergraphError, Incidence};
use proptest::prelude::*;

fn example() -> Incidence {
    // 5 vertices, 3 hyperedges: {0, 1, 2}, {2, 3}, {} ; vertex 4 isolated.
    Incidence::try_from_pairs(5, 3, [(2, 1), (0, 0), (3, 1), (1, 0), (2, 0)]).unwrap()
}

#[test]
fn accessors_follow_the_definition() {
    let h = example();
    assert_eq!((h.n_vertices(), h.n_edges(), h.nnz()), (5, 3, 5));
    assert!(!h.is_weighted());
    assert_eq!(h.vertex_degrees(), vec![1, 1, 2, 1, 0]);
    assert_eq!(h.edge_sizes(), vec![3, 2, 0]);
    assert_eq!(h.edges_of(2).unwrap().0, &[0, 1]);
    assert_eq!(h.vertices_of(0).0, &[0, 1, 2]);
    assert_eq!(h.vertices_of(2).0, &[] as &[usize]);
    assert!(h.edges_of(5).is_none() && h.members(3).is_none());
    assert!(h.contains(3, 1) && !h.contains(3, 0) && !h.contains(9, 0));
    let entries: Vec<_> = h.entries().map(|(v, e, _)| (v, e)).collect();
    assert_eq!(entries, vec![(0, 0), (1, 0), (2, 0), (2, 1), (3, 1)]);
}

#[test]
fn broken_input_is_reported_with_its_position() {
    assert!(matches!(
        Incidence::try_from_pairs(3, 2, [(0, 0), (3, 1)]),
        Err(HypergraphError::VertexOutOfRange {
            entry: 1,
            vertex: 3,
            n: 3
        })
    ));
    assert!(matches!(
        Incidence::try_from_pairs(3, 2, [(0, 2)]),
        Err(HypergraphError::EdgeOutOfRange {
            entry: 0,
            edge: 2,
            m: 2
        })
    ));
    assert!(matches!(
        Incidence::try_from_pairs(3, 2, [(1, 1), (0, 0), (1, 1)]),
        Err(HypergraphError::DuplicateEntry {
            entry: 2,
            vertex: 1,
            edge: 1
        })
    ));
    assert!(matches!(
        Incidence::try_from_weighted(3, 2, [(0, 0, 1.0), (1, 1, f32::NAN)]),
        Err(HypergraphError::NonFinite {
            what: "weight",
            index: 1,
            ..
        })
    ));
    assert!(matches!(
        Incidence::try_from_dense(2, 2, &[1.0, 0.0, 1.0]),
        Err(HypergraphError::LengthMismatch {
            expected: 4,
            actual: 3,
            ..
        })
    ));
    assert!(matches!(
        Incidence::try_from_scores(2, 1, &[0.5, 0.5], &[0.1, f32::INFINITY]),
        Err(HypergraphError::NonFinite {
            what: "threshold",
            index: 1,
            ..
        })
    ));
}

#[test]
fn dense_and_scores_constructors() {
    let dense = [0.0, 2.5, 1.0, 0.0, 0.0, 0.0];
    let h = Incidence::try_from_dense(3, 2, &dense).unwrap();
    assert!(h.is_weighted());
    assert_eq!(h.weight(0, 1), Some(2.5));
    assert_eq!(h.weight(1, 0), Some(1.0));
    assert_eq!(h.to_dense(), dense.to_vec());
    let plain = Incidence::try_from_dense(2, 2, &[1.0, 0.0, 0.0, 1.0]).unwrap();
    assert!(!plain.is_weighted());

    // C_ij >= alpha_i, ties included.
    let scores = [0.5, 0.4, 0.9, 0.1];
    let h = Incidence::try_from_scores(2, 2, &scores, &[0.5, 0.95]).unwrap();
    assert_eq!(h.to_dense(), vec![1.0, 0.0, 0.0, 0.0]);
}

#[test]
fn transpose_union_and_clique_expansion() {
    let h = example();
    let t = h.transpose();
    assert_eq!((t.n_vertices(), t.n_edges()), (3, 5));
    assert_eq!(t.vertex_degrees(), h.edge_sizes());
    assert_eq!(t.transpose(), h);

    let other = Incidence::try_from_weighted(5, 3, [(4, 2, 0.5), (2, 1, 3.0)]).unwrap();
    let u = h.union(&other).unwrap();
    assert_eq!(u.nnz(), 6);
    assert_eq!(u.weight(2, 1), Some(3.0)); // max of 1.0 and 3.0
    assert_eq!(u.weight(4, 2), Some(0.5));
    assert!(u.is_weighted());
    assert!(matches!(
        h.union(&Incidence::empty(4, 3)),
        Err(HypergraphError::SizeMismatch { .. })
    ));

    let g = h.clique_expansion();
    let edges: Vec<_> = g.edges().collect();
    assert_eq!(edges, vec![(0, 1), (0, 2), (1, 2), (2, 3)]);
    assert_eq!(g.degree(4), 0);
}

#[test]
fn block_diagonal_shifts_every_part() {
    let a = example();
    let b = Incidence::try_from_pairs(2, 1, [(0, 0), (1, 0)]).unwrap();
    let bd = Incidence::block_diagonal([&a, &b, &a]);
    assert_eq!(bd.n_parts(), 3);
    assert_eq!(bd.vertex_offsets, vec![0, 5, 7, 12]);
    assert_eq!(bd.edge_offsets, vec![0, 3, 4, 7]);
    let h = &bd.incidence;
    assert_eq!(h.nnz(), 2 * a.nnz() + b.nnz());
    assert!(h.contains(5, 3) && h.contains(6, 3));
    assert!(h.contains(7 + 3, 4 + 1));
    // No entry crosses blocks.
    for (v, e, _) in h.entries() {
        let part_v = bd.vertex_offsets.iter().rposition(|&o| o <= v).unwrap();
        let part_e = bd.edge_offsets.iter().rposition(|&o| o <= e).unwrap();
        assert_eq!(part_v, part_e);
    }
}

/// A random dense membership `[n, m]` with weights in {0} ∪ [0.25, 2).
fn arb_dense() -> impl Strategy<Value = (usize, usize, Vec<f32>)> {
    (1usize..9, 1usize..7).prop_flat_map(|(n, m)| {
        let cell = prop_oneof![2 => Just(0.0f32), 1 => 0.25f32..2.0];
        (Just(n), Just(m), proptest::collection::vec(cell, n * m))
    })
}

proptest! {
    #[test]
    fn degree_sums_equal_nnz((n, m, dense) in arb_dense()) {
        let h = Incidence::try_from_dense(n, m, &dense).unwrap();
        let nnz = dense.iter().filter(|&&w| w != 0.0).count();
        prop_assert_eq!(h.nnz(), nnz);
        prop_assert_eq!(h.vertex_degrees().iter().sum::<usize>(), nnz);
        prop_assert_eq!(h.edge_sizes().iter().sum::<usize>(), nnz);
        let total: f32 = dense.iter().sum();
        let by_v: f32 = h.weighted_vertex_degrees().iter().sum();
        let by_e: f32 = h.weighted_edge_sizes().iter().sum();
        prop_assert!((by_v - total).abs() < 1e-4 && (by_e - total).abs() < 1e-4);
    }

    #[test]
    fn dense_round_trip_and_both_directions_agree((n, m, dense) in arb_dense()) {
        let h = Incidence::try_from_dense(n, m, &dense).unwrap();
        prop_assert_eq!(h.to_dense(), dense.clone());
        for e in 0..m {
            let (members, weights) = h.vertices_of(e);
            for (&v, &w) in members.iter().zip(weights) {
                prop_assert_eq!(dense[v * m + e], w);
                prop_assert_eq!(h.weight(v, e), Some(w));
            }
        }
        let pairs: Vec<_> = h.entries().collect();
        let rebuilt = Incidence::try_from_weighted(n, m, pairs.into_iter().rev()).unwrap();
        prop_assert_eq!(rebuilt.to_dense(), dense);
    }

    #[test]
    fn union_is_the_elementwise_max((n, m, a) in arb_dense(), seed in any::<u64>()) {
        let b: Vec<f32> = a.iter().enumerate()
            .map(|(i, &w)| if (seed >> (i % 64)) & 1 == 1 { 1.5 - w * 0.5 } else { 0.0 })
            .collect();
        let ha = Incidence::try_from_dense(n, m, &a).unwrap();
        let hb = Incidence::try_from_dense(n, m, &b).unwrap();
        let expected: Vec<f32> = a.iter().zip(&b).map(|(x, y)| x.max(*y)).collect();
        prop_assert_eq!(ha.union(&hb).unwrap().to_dense(), expected);
    }

    #[test]
    fn clique_expansion_matches_shared_membership((n, m, dense) in arb_dense()) {
        let h = Incidence::try_from_dense(n, m, &dense).unwrap();
        let g = h.clique_expansion();
        for u in 0..n {
            for v in 0..n {
                let shared = u != v && (0..m).any(|e| dense[u * m + e] != 0.0 && dense[v * m + e] != 0.0);
                prop_assert_eq!(g.has_edge(u, v), shared);
            }
        }
    }
}
