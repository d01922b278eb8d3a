//! The degree-preserving randomisation `Rewire` (the bipartite swap chain).

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::{BTreeMap, BTreeSet};

use nest_hypergraph::rewire::ATTEMPTS_PER_ENTRY;
use nest_hypergraph::{EtaKey, HypergraphError, Incidence, Rewire};
use proptest::prelude::*;

/// A random weighted or 0/1 incidence of up to 12 vertices and 6 hyperedges.
fn arb_incidence() -> impl Strategy<Value = Incidence> {
    (1usize..12, 1usize..7, any::<bool>()).prop_flat_map(|(n, m, weighted)| {
        proptest::collection::vec((any::<bool>(), 0.0f32..4.0), n * m).prop_map(move |cells| {
            let triples = cells
                .iter()
                .enumerate()
                .filter(|(_, (member, _))| *member)
                .map(|(k, &(_, w))| (k / m, k % m, if weighted { w } else { 1.0 }));
            if weighted {
                Incidence::try_from_weighted(n, m, triples).unwrap()
            } else {
                Incidence::try_from_pairs(n, m, triples.map(|(v, e, _)| (v, e))).unwrap()
            }
        })
    })
}

/// Each vertex's weights as sorted bit patterns (the multiset a vertex keeps).
fn vertex_weights(h: &Incidence) -> Vec<Vec<u32>> {
    (0..h.n_vertices())
        .map(|v| {
            let mut w: Vec<u32> = h
                .edges_of(v)
                .unwrap()
                .1
                .iter()
                .map(|x| x.to_bits())
                .collect();
            w.sort_unstable();
            w
        })
        .collect()
}

/// `k` groups of `size` vertices, one hyperedge each, every vertex in exactly one.
fn groups(k: usize, size: usize) -> Incidence {
    Incidence::try_from_pairs(k * size, k, (0..k * size).map(|v| (v, v / size))).unwrap()
}

proptest! {
    #[test]
    fn degrees_sizes_and_weights_are_kept_without_duplicates(
        h in arb_incidence(), seed in any::<u64>(), stream in any::<u64>()
    ) {
        let r = Rewire::new(&h, EtaKey::new(seed, stream)).run().unwrap();
        let g = &r.incidence;
        prop_assert_eq!((g.n_vertices(), g.n_edges()), (h.n_vertices(), h.n_edges()));
        prop_assert_eq!(g.vertex_degrees(), h.vertex_degrees());
        prop_assert_eq!(g.edge_sizes(), h.edge_sizes());
        prop_assert_eq!(g.nnz(), h.nnz());
        prop_assert_eq!(g.is_weighted(), h.is_weighted());
        let distinct: BTreeSet<(usize, usize)> = g.entries().map(|(v, e, _)| (v, e)).collect();
        prop_assert_eq!(distinct.len(), g.nnz());
        // Rebuilding from the entries accepts them (no duplicate, every index in range).
        prop_assert_eq!(
            &Incidence::try_from_weighted(g.n_vertices(), g.n_edges(), g.entries()).unwrap().to_dense(),
            &g.to_dense()
        );
        prop_assert_eq!(vertex_weights(g), vertex_weights(&h));
        // `source` is a permutation naming an input entry of the same vertex and weight.
        let input: Vec<_> = h.entries().collect();
        let mut seen = r.source.clone();
        seen.sort_unstable();
        prop_assert_eq!(seen, (0..h.nnz()).collect::<Vec<_>>());
        for ((v, _, w), &k) in g.entries().zip(&r.source) {
            prop_assert_eq!(input[k].0, v);
            prop_assert_eq!(input[k].2.to_bits(), w.to_bits());
        }
        prop_assert_eq!(r.attempts, ATTEMPTS_PER_ENTRY * h.nnz());
        prop_assert!(r.accepted <= r.attempts);
    }

    #[test]
    fn the_same_key_reproduces(h in arb_incidence(), seed in any::<u64>(), stream in any::<u64>()) {
        let run = || Rewire::new(&h, EtaKey::new(seed, stream)).run().unwrap();
        prop_assert_eq!(run(), run());
    }

    /// 20 vertices in 5 groups of 4: `20! / (4!)^5 ≈ 3.1e11` realisations, so two keys agree
    /// with a probability of about 3e-12 once the chain has mixed.
    #[test]
    fn different_seeds_or_streams_differ(a in any::<u64>(), b in any::<u64>(), stream in any::<u64>()) {
        prop_assume!(a != b);
        let h = groups(5, 4);
        let run = |key| Rewire::new(&h, key).run().unwrap().incidence;
        prop_assert_ne!(run(EtaKey::new(a, stream)), run(EtaKey::new(b, stream)));
        prop_assert_ne!(run(EtaKey::new(a, stream)), run(EtaKey::new(a, stream.wrapping_add(1))));
        prop_assert_ne!(run(EtaKey::new(a, stream)), h.clone());
    }

    /// A Ferrers (staircase) incidence, vertex `i` in hyperedges `0 .. d_i` with `d` not
    /// increasing, is the only realisation of its degrees and sizes (Gale-Ryser's equality
    /// case), as are the complete and the empty incidence: every swap is rejected.
    #[test]
    fn a_unique_realisation_is_unchanged(
        mut degrees in proptest::collection::vec(0usize..6, 1..10),
        m in 1usize..6,
        seed in any::<u64>(),
    ) {
        degrees.sort_unstable_by(|a, b| b.cmp(a));
        let n = degrees.len();
        let ferrers = Incidence::try_from_pairs(
            n, m, degrees.iter().enumerate().flat_map(|(v, &d)| (0..d.min(m)).map(move |e| (v, e))),
        ).unwrap();
        let complete = Incidence::try_from_pairs(n, m, (0..n * m).map(|k| (k / m, k % m))).unwrap();
        for h in [ferrers, complete, Incidence::empty(n, m)] {
            let r = Rewire::new(&h, EtaKey::new(seed, 3)).run().unwrap();
            prop_assert_eq!(r.accepted, 0);
            prop_assert_eq!(&r.incidence, &h);
            prop_assert_eq!(r.source, (0..h.nnz()).collect::<Vec<_>>());
        }
    }

    /// Invalid vertices keep exactly their memberships; the valid ones keep their degrees and,
    /// among them, every hyperedge its size.
    #[test]
    fn a_masked_vertex_keeps_its_memberships(
        h in arb_incidence(), mask in proptest::collection::vec(any::<bool>(), 12), seed in any::<u64>()
    ) {
        let valid = &mask[..h.n_vertices()];
        let r = Rewire::new(&h, EtaKey::new(seed, 0)).valid(valid).run().unwrap();
        for v in (0..h.n_vertices()).filter(|&v| !valid[v]) {
            prop_assert_eq!(r.incidence.edges_of(v), h.edges_of(v));
        }
        prop_assert_eq!(r.incidence.vertex_degrees(), h.vertex_degrees());
        prop_assert_eq!(r.incidence.edge_sizes(), h.edge_sizes());
        let swappable = h.entries().filter(|&(v, _, _)| valid[v]).count();
        prop_assert_eq!(r.attempts, ATTEMPTS_PER_ENTRY * swappable);
    }

    /// No input panics: a mask of the wrong length is an error naming it, any attempt count runs.
    #[test]
    fn no_input_panics(
        h in arb_incidence(),
        mask in proptest::collection::vec(any::<bool>(), 0..16),
        attempts in 0usize..2000,
        seed in any::<u64>(),
    ) {
        let out = Rewire::new(&h, EtaKey::new(seed, 1)).valid(&mask).attempts(attempts).run();
        if mask.len() == h.n_vertices() {
            let r = out.unwrap();
            prop_assert_eq!(r.attempts, attempts);
            prop_assert_eq!(r.incidence.edge_sizes(), h.edge_sizes());
        } else {
            let is_length_error = matches!(
                out,
                Err(HypergraphError::LengthMismatch { what: "valid [n]", .. })
            );
            prop_assert!(is_length_error);
        }
    }
}

/// The chain samples uniformly: the 3 × 3 incidences with every degree and size 1 are the 6
/// permutation matrices; 6,000 keys give each `1000 ± 5 s.d.` times (s.d. `√(6000·⅙·⅚) ≈ 29`).
#[test]
fn the_chain_is_uniform_over_the_realisations() {
    let h = Incidence::try_from_pairs(3, 3, [(0, 0), (1, 1), (2, 2)]).unwrap();
    let mut counts: BTreeMap<Vec<(usize, usize)>, usize> = BTreeMap::new();
    for seed in 0..6000u64 {
        let r = Rewire::new(&h, EtaKey::new(seed, 9)).run().unwrap();
        *counts
            .entry(r.incidence.entries().map(|(v, e, _)| (v, e)).collect())
            .or_insert(0) += 1;
    }
    assert_eq!(counts.len(), 6, "{counts:?}");
    for (entries, &c) in &counts {
        assert!((855..=1145).contains(&c), "{entries:?}: {c} of 6000");
    }
}

/// A membership's weight moves with its vertex: the vertex keeps its weighted degree, the
/// hyperedge does not keep its weighted size.
#[test]
fn weights_stay_with_their_vertex() {
    // Vertex 0 (weight 0.5) and vertex 1 (weight 2.0) swap hyperedges or not; their weights stay.
    let h = Incidence::try_from_weighted(2, 2, [(0, 0, 0.5), (1, 1, 2.0)]).unwrap();
    let mut swapped = false;
    for seed in 0..32 {
        let r = Rewire::new(&h, EtaKey::new(seed, 0)).run().unwrap();
        assert_eq!(r.incidence.weighted_vertex_degrees(), vec![0.5, 2.0]);
        swapped |= r.incidence.contains(0, 1);
        if r.incidence.contains(0, 1) {
            assert_eq!(r.incidence.weight(0, 1), Some(0.5));
            assert_eq!(r.incidence.weighted_edge_sizes(), vec![2.0, 0.5]);
        }
    }
    assert!(swapped, "some seed swaps the two memberships");
}
