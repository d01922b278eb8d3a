//! Newman-Watts graphs and small-world statistics against networkx (golden vectors from
//! `scripts/reference.py`) and against Newman, Moore and Watts' mean-field transitivity.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use nest_hypergraph::stats::{
    average_clustering, local_clustering, path_length, small_world_stats, transitivity,
};
use nest_hypergraph::{Graph, HypergraphError, newman_watts};
use serde_json::Value;

fn reference() -> Value {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/golden/reference.json");
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
fn statistics_equal_networkx_on_reference_graphs() {
    let json = reference();
    let graphs = json["graphs"].as_array().unwrap();
    assert!(graphs.len() >= 5);
    for entry in graphs {
        let name = entry["name"].as_str().unwrap();
        let n = entry["n"].as_u64().unwrap() as usize;
        let edges = entry["edges"].as_array().unwrap().iter().map(|e| {
            let e = e.as_array().unwrap();
            (
                e[0].as_u64().unwrap() as usize,
                e[1].as_u64().unwrap() as usize,
            )
        });
        let g = Graph::try_from_edges(n, edges).unwrap();
        let close = |a: f64, b: &Value, what: &str| {
            let b = b.as_f64().unwrap();
            assert!((a - b).abs() < 1e-12, "{name} {what}: {a} vs networkx {b}");
        };
        close(
            average_clustering(&g),
            &entry["avg_clustering"],
            "average clustering",
        );
        close(transitivity(&g), &entry["transitivity"], "transitivity");
        for (v, c) in local_clustering(&g).iter().enumerate() {
            close(*c, &entry["clustering"][v], "local clustering");
        }
        if !entry["path_length"].is_null() {
            let p = path_length(&g);
            close(p.mean, &entry["path_length"], "path length");
            assert_eq!(p.connected_pairs, p.total_pairs);
        }
    }
}

#[test]
fn newman_watts_structure() {
    let (n, k) = (50, 3);
    let lattice = newman_watts(n, k, 0.0, 1).unwrap();
    assert_eq!(lattice.n_edges(), n * k);
    assert!((0..n).all(|v| lattice.degree(v) == 2 * k));
    for p in [0.2, 0.9] {
        let g = newman_watts(n, k, p, 7).unwrap();
        assert!(
            lattice.edges().all(|(u, v)| g.has_edge(u, v)),
            "no lattice edge removed"
        );
        assert!((0..n).all(|v| !g.has_edge(v, v)), "no self loop");
        for v in 0..n {
            let nb = g.neighbors(v);
            assert!(nb.windows(2).all(|w| w[0] < w[1]), "no duplicate edge");
        }
        assert!(g.n_edges() > lattice.n_edges());
        assert!(g.n_edges() <= n * k * 2);
    }
    assert_eq!(
        newman_watts(n, k, 0.3, 5).unwrap(),
        newman_watts(n, k, 0.3, 5).unwrap()
    );
    assert_ne!(
        newman_watts(n, k, 0.3, 5).unwrap(),
        newman_watts(n, k, 0.3, 6).unwrap()
    );
    // A saturated vertex gets no shortcut and the generator still terminates.
    let dense = newman_watts(7, 3, 1.0, 0).unwrap();
    assert_eq!(dense.n_edges(), 21);
}

#[test]
fn newman_watts_rejects_bad_parameters() {
    assert!(matches!(
        newman_watts(10, 0, 0.1, 0),
        Err(HypergraphError::InvalidParameter { name: "k", .. })
    ));
    assert!(matches!(
        newman_watts(10, 5, 0.1, 0),
        Err(HypergraphError::InvalidParameter { name: "k", .. })
    ));
    assert!(matches!(
        newman_watts(10, 2, 1.5, 0),
        Err(HypergraphError::InvalidParameter { name: "p", .. })
    ));
    assert!(newman_watts(10, 2, f64::NAN, 0).is_err());
}

#[test]
fn shortcut_count_is_binomial() {
    // Each of the n k lattice edges spawns a shortcut with probability p (duplicates redrawn).
    let (n, k, p) = (2000, 3, 0.1);
    let mut total = 0usize;
    let seeds = 10;
    for seed in 0..seeds {
        total += newman_watts(n, k, p, seed).unwrap().n_edges() - n * k;
    }
    let mean = total as f64 / seeds as f64;
    let sd = (n as f64 * k as f64 * p * (1.0 - p) / seeds as f64).sqrt();
    assert!(
        (mean - n as f64 * k as f64 * p).abs() < 5.0 * sd,
        "mean shortcuts {mean}"
    );
}

#[test]
fn transitivity_matches_the_mean_field_result() {
    // Newman, Moore & Watts, PRL 84 (2000): C = 3(k-1) / (2(2k-1) + 4kp(p+2)).
    let (n, k, seeds) = (2000, 3usize, 8);
    let mut path = Vec::new();
    for p in [0.01, 0.1, 0.5] {
        let kf = k as f64;
        let expected = 3.0 * (kf - 1.0) / (2.0 * (2.0 * kf - 1.0) + 4.0 * kf * p * (p + 2.0));
        let (mut t, mut l) = (0.0, 0.0);
        for seed in 0..seeds {
            let g = newman_watts(n, k, p, 1000 + seed).unwrap();
            let s = small_world_stats(&g);
            t += s.transitivity;
            l += s.path_length.mean;
        }
        let t = t / seeds as f64;
        assert!(
            ((t - expected) / expected).abs() < 0.03,
            "p={p}: transitivity {t} vs mean-field {expected}"
        );
        path.push(l / seeds as f64);
    }
    assert!(
        path[0] > path[1] && path[1] > path[2],
        "path length must fall as p grows: {path:?}"
    );
}

#[test]
fn newman_watts_agrees_with_networkx_generator() {
    // networkx newman_watts_strogatz_graph(1000, 4, 0.1), 20 seeds, against ours, 20 seeds.
    let json = reference();
    let nx = &json["newman_watts"];
    let (n, k, p) = (1000, 2, 0.1);
    let seeds = nx["seeds"].as_u64().unwrap();
    assert_eq!(nx["n"].as_u64(), Some(n as u64));
    let (mut c, mut l) = (0.0, 0.0);
    for seed in 0..seeds {
        let s = small_world_stats(&newman_watts(n, k, p, seed).unwrap());
        c += s.avg_clustering;
        l += s.path_length.mean;
    }
    let (c, l) = (c / seeds as f64, l / seeds as f64);
    let nx_c = nx["avg_clustering"].as_f64().unwrap();
    let nx_l = nx["path_length"].as_f64().unwrap();
    assert!(
        ((c - nx_c) / nx_c).abs() < 0.03,
        "clustering {c} vs networkx {nx_c}"
    );
    assert!(
        ((l - nx_l) / nx_l).abs() < 0.05,
        "path length {l} vs networkx {nx_l}"
    );
}

#[test]
fn disconnected_graphs_report_connected_pairs() {
    let g = Graph::try_from_edges(5, [(0, 1), (1, 2), (3, 4)]).unwrap();
    let p = path_length(&g);
    // Pairs within {0,1,2}: distances 1,2,1 each way; {3,4}: 1 each way.
    assert_eq!(p.connected_pairs, 8);
    assert_eq!(p.total_pairs, 20);
    assert!((p.mean - 10.0 / 8.0).abs() < 1e-12);
    assert!(matches!(
        Graph::try_from_edges(3, [(0, 0)]),
        Err(HypergraphError::InvalidParameter { .. })
    ));
    assert!(matches!(
        Graph::try_from_edges(3, [(0, 3)]),
        Err(HypergraphError::VertexOutOfRange {
            entry: 0,
            vertex: 3,
            n: 3
        })
    ));
    let empty = Graph::try_from_edges(0, []).unwrap();
    assert_eq!(small_world_stats(&empty).avg_clustering, 0.0);
}

fn sigma_golden() -> Value {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/golden/sigma.json");
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// `G(n, m)` draws are uniform over all graphs with `m` edges: the mean clustering and path
/// length over many seeded draws approach the exact expectation over every such graph
/// (enumerated by scripts/sigma_reference.py with networkx).
#[test]
fn gnm_statistics_match_the_exact_expectation() {
    for entry in sigma_golden()["gnm"].as_array().unwrap() {
        let n = entry["n"].as_u64().unwrap() as usize;
        let m = entry["m"].as_u64().unwrap() as usize;
        let draws = 4000;
        let (mut c, mut l) = (0.0, 0.0);
        for seed in 0..draws {
            let g = nest_hypergraph::gnm(n, m, seed).unwrap();
            assert_eq!((g.n_vertices(), g.n_edges()), (n, m));
            let s = nest_hypergraph::stats::small_world_stats(&g);
            c += s.avg_clustering;
            l += s.path_length.mean;
        }
        let (c, l) = (c / draws as f64, l / draws as f64);
        let (ce, le) = (
            entry["avg_clustering"].as_f64().unwrap(),
            entry["path_length"].as_f64().unwrap(),
        );
        assert!(
            (c - ce).abs() < 0.03 * ce,
            "G({n}, {m}): C {c} vs exact {ce}"
        );
        assert!(
            (l - le).abs() < 0.01 * le,
            "G({n}, {m}): L {l} vs exact {le}"
        );
    }
}

/// σ = (C / C_r) / (L / L_r) against networkx's statistics and the exact reference
/// expectation; the complete graph's σ is exactly 1.
#[test]
fn sigma_matches_networkx_with_exact_references() {
    for entry in sigma_golden()["graphs"].as_array().unwrap() {
        let n = entry["n"].as_u64().unwrap() as usize;
        let edges = entry["edges"].as_array().unwrap().iter().map(|e| {
            (
                e[0].as_u64().unwrap() as usize,
                e[1].as_u64().unwrap() as usize,
            )
        });
        let g = nest_hypergraph::Graph::try_from_edges(n, edges).unwrap();
        let s = nest_hypergraph::stats::small_world_sigma(&g, 4000, 11);
        let name = entry["name"].as_str().unwrap();
        assert!((s.clustering - entry["avg_clustering"].as_f64().unwrap()).abs() < 1e-12);
        assert!((s.path_length - entry["path_length"].as_f64().unwrap()).abs() < 1e-12);
        let expected = entry["sigma"].as_f64().unwrap();
        let got = s.sigma.unwrap();
        assert!(
            (got - expected).abs() < 0.03 * expected.max(0.05),
            "{name}: sigma {got} vs {expected}"
        );
    }
    let k6 = nest_hypergraph::gnm(6, 15, 0).unwrap();
    assert_eq!(
        nest_hypergraph::stats::small_world_sigma(&k6, 3, 0).sigma,
        Some(1.0)
    );
    let empty = nest_hypergraph::gnm(6, 0, 0).unwrap();
    assert_eq!(
        nest_hypergraph::stats::small_world_sigma(&empty, 3, 0).sigma,
        None
    );
}
