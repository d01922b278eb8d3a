//! Small-world statistics of a simple graph: local and average clustering, transitivity and
//! characteristic path length, with the conventions of networkx (so numbers are comparable).
//!
//! For a vertex `v` of degree `k_v` with `T_v` edges among its neighbours:
//! - local clustering `c_v = 2 T_v / (k_v (k_v − 1))`, and `c_v = 0` when `k_v < 2`
//!   (networkx `clustering`);
//! - average clustering `C̄ = (1/n) Σ_v c_v` over all vertices (networkx `average_clustering`);
//! - transitivity `T = 3 × triangles / connected triples = Σ_v T_v / Σ_v k_v (k_v − 1)/2`
//!   (networkx `transitivity`), the quantity of Newman, Moore and Watts' mean-field result
//!   `3(k−1) / (2(2k−1) + 4kp(p+2))`;
//! - characteristic path length: the mean BFS distance over ordered pairs `(u, v)`, `u ≠ v`,
//!   that are connected (networkx `average_shortest_path_length` on a connected graph; here a
//!   disconnected graph is allowed and the number of connected pairs is reported).
//!
//! Apply them to a hypergraph through its [`crate::Incidence::clique_expansion`].

use rayon::prelude::*;

use crate::graph::Graph;

/// Triangles through every vertex, `T_v`, by sorted-list intersection.
///
/// # Complexity
/// `O(Σ_v Σ_{u ∈ N(v)} (k_u + k_v))`, parallel over vertices.
pub fn triangles(g: &Graph) -> Vec<u64> {
    (0..g.n_vertices())
        .into_par_iter()
        .map(|v| {
            let nv = g.neighbors(v);
            let twice: u64 = nv
                .iter()
                .map(|&u| sorted_intersection_len(nv, g.neighbors(u)))
                .sum();
            twice / 2
        })
        .collect()
}

fn sorted_intersection_len(a: &[usize], b: &[usize]) -> u64 {
    let (mut i, mut j, mut count) = (0, 0, 0);
    while i < a.len() && j < b.len() {
        match a[i].cmp(&b[j]) {
            std::cmp::Ordering::Less => i += 1,
            std::cmp::Ordering::Greater => j += 1,
            std::cmp::Ordering::Equal => {
                count += 1;
                i += 1;
                j += 1;
            }
        }
    }
    count
}

/// Local clustering coefficient `c_v` of every vertex (0 for degree below 2).
///
/// # Complexity
/// As [`triangles`].
pub fn local_clustering(g: &Graph) -> Vec<f64> {
    triangles(g)
        .into_iter()
        .enumerate()
        .map(|(v, t)| {
            let k = g.degree(v) as f64;
            if k < 2.0 {
                0.0
            } else {
                2.0 * t as f64 / (k * (k - 1.0))
            }
        })
        .collect()
}

/// Average local clustering `C̄` over all vertices; 0 for the empty graph.
///
/// # Complexity
/// As [`triangles`].
pub fn average_clustering(g: &Graph) -> f64 {
    clustering_summary(g, &triangles(g)).0
}

/// Transitivity (global clustering) `3 × triangles / connected triples`; 0 without triples.
///
/// # Complexity
/// As [`triangles`].
pub fn transitivity(g: &Graph) -> f64 {
    clustering_summary(g, &triangles(g)).1
}

/// `(average clustering, transitivity)` from the per-vertex triangle counts.
fn clustering_summary(g: &Graph, tri: &[u64]) -> (f64, f64) {
    let mut local_sum = 0.0;
    let (mut t_sum, mut triples) = (0u64, 0u64);
    for (v, &t) in tri.iter().enumerate() {
        let k = g.degree(v) as u64;
        if k >= 2 {
            local_sum += 2.0 * t as f64 / (k * (k - 1)) as f64;
        }
        t_sum += t;
        triples += k * k.saturating_sub(1) / 2;
    }
    let n = tri.len();
    (
        if n == 0 { 0.0 } else { local_sum / n as f64 },
        if triples == 0 {
            0.0
        } else {
            t_sum as f64 / triples as f64
        },
    )
}

/// The characteristic path length and how many pairs it averages over.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PathLength {
    /// Mean shortest-path length over connected ordered pairs (0 when there are none).
    pub mean: f64,
    /// Number of ordered pairs `(u, v)`, `u ≠ v`, joined by a path.
    pub connected_pairs: u64,
    /// Number of ordered pairs `(u, v)`, `u ≠ v`: `n (n − 1)`.
    pub total_pairs: u64,
}

/// Characteristic path length by an unweighted BFS from every vertex.
///
/// # Complexity
/// `O(n (n + |E|))` time, parallel over sources; `O(n)` memory per thread. Sums are integers,
/// so the result does not depend on the thread count.
pub fn path_length(g: &Graph) -> PathLength {
    let n = g.n_vertices();
    let (sum, pairs) = (0..n)
        .into_par_iter()
        .map_init(
            || (vec![u32::MAX; n], Vec::with_capacity(n)),
            |(dist, queue), source| bfs_sum(g, source, dist, queue),
        )
        .reduce(|| (0u64, 0u64), |a, b| (a.0 + b.0, a.1 + b.1));
    PathLength {
        mean: if pairs == 0 {
            0.0
        } else {
            sum as f64 / pairs as f64
        },
        connected_pairs: pairs,
        total_pairs: (n as u64) * (n as u64).saturating_sub(1),
    }
}

/// BFS from `source`: (sum of distances, number of reached vertices other than `source`).
fn bfs_sum(g: &Graph, source: usize, dist: &mut [u32], queue: &mut Vec<usize>) -> (u64, u64) {
    dist.fill(u32::MAX);
    queue.clear();
    dist[source] = 0;
    queue.push(source);
    let mut head = 0;
    let (mut sum, mut reached) = (0u64, 0u64);
    while head < queue.len() {
        let u = queue[head];
        head += 1;
        let du = dist[u];
        for &w in g.neighbors(u) {
            if dist[w] == u32::MAX {
                dist[w] = du + 1;
                sum += u64::from(du + 1);
                reached += 1;
                queue.push(w);
            }
        }
    }
    (sum, reached)
}

/// All small-world statistics of a graph at once.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SmallWorldStats {
    /// Number of vertices.
    pub vertices: usize,
    /// Number of undirected edges.
    pub edges: usize,
    /// Average local clustering `C̄`.
    pub avg_clustering: f64,
    /// Transitivity (global clustering).
    pub transitivity: f64,
    /// Characteristic path length.
    pub path_length: PathLength,
}

/// Computes [`SmallWorldStats`].
///
/// # Complexity
/// Dominated by [`path_length`], `O(n (n + |E|))`.
pub fn small_world_stats(g: &Graph) -> SmallWorldStats {
    let (avg_clustering, transitivity) = clustering_summary(g, &triangles(g));
    SmallWorldStats {
        vertices: g.n_vertices(),
        edges: g.n_edges(),
        avg_clustering,
        transitivity,
        path_length: path_length(g),
    }
}

/// The small-world coefficient of a graph against Erdős-Rényi graphs of equal density.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SmallWorldSigma {
    /// Average clustering `C̄` of the graph.
    pub clustering: f64,
    /// Characteristic path length `L` of the graph (connected pairs).
    pub path_length: f64,
    /// Mean average clustering `C̄_r` of the reference graphs.
    pub random_clustering: f64,
    /// Mean characteristic path length `L_r` of the reference graphs (connected pairs).
    pub random_path_length: f64,
    /// `σ = (C̄ / C̄_r) / (L / L_r)`; `None` when a denominator is 0 (no edge, or references
    /// without a triangle).
    pub sigma: Option<f64>,
}

/// The small-world coefficient `σ = (C̄ / C̄_r) / (L / L_r)` (Humphries & Gurney 2008; the
/// formula of networkx's `sigma`), with `C̄_r`, `L_r` the means over `references` graphs
/// `G(n, m)` ([`crate::gnm`]) of the graph's own `n` and edge count `m`: reference `r` is drawn
/// with seed `seed + r` (wrapping). `σ > 1` means more clustering than chance at a comparable
/// path length. Unlike networkx's `sigma`, which rewires the graph keeping its degrees, the
/// reference here is the Erdős-Rényi graph of equal density; every statistic follows
/// [`average_clustering`] and [`path_length`] (connected pairs).
///
/// A complete graph is its own only reference, so its `σ` is exactly 1.
///
/// # Complexity
/// `(references + 1)` times [`small_world_stats`].
pub fn small_world_sigma(g: &Graph, references: usize, seed: u64) -> SmallWorldSigma {
    let (n, m) = (g.n_vertices(), g.n_edges());
    let own = small_world_stats(g);
    let (mut c_sum, mut l_sum) = (0.0, 0.0);
    for r in 0..references {
        // `m` is the edge count of a simple graph on `n` vertices, so `gnm` cannot fail.
        if let Ok(reference) = crate::erdos_renyi::gnm(n, m, seed.wrapping_add(r as u64)) {
            let s = small_world_stats(&reference);
            c_sum += s.avg_clustering;
            l_sum += s.path_length.mean;
        }
    }
    let count = references.max(1) as f64;
    let (c_r, l_r) = (c_sum / count, l_sum / count);
    let (c, l) = (own.avg_clustering, own.path_length.mean);
    let sigma =
        (references > 0 && c_r > 0.0 && l > 0.0 && l_r > 0.0).then(|| (c / c_r) / (l / l_r));
    SmallWorldSigma {
        clustering: c,
        path_length: l,
        random_clustering: c_r,
        random_path_length: l_r,
        sigma,
    }
}
