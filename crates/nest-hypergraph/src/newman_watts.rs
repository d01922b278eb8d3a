//! The classic Newman-Watts small-world graph (Newman & Watts, "Renormalization group analysis
//! of the small-world network model", Phys. Lett. A 263, 1999), the model NEST's formation `Ω`
//! is inspired by.
//!
//! Construction, for `n` vertices, `k` neighbours on each side and shortcut probability `p`:
//! 1. the ring lattice: every vertex `u` is joined to `u + 1, …, u + k (mod n)`, giving `n k`
//!    edges and degree `2k`;
//! 2. for every lattice edge `(u, u + j)`, with probability `p` a shortcut from its first vertex
//!    `u` to a vertex `w` drawn uniformly among the others is added; a draw that would make a
//!    self loop or repeat an existing edge is redrawn, and the shortcut is skipped when `u` is
//!    already adjacent to every other vertex.
//!
//! Nothing is ever removed (unlike Watts-Strogatz rewiring). This is the procedure of networkx's
//! `newman_watts_strogatz_graph(n, 2k, p)`; note that networkx's `k` counts neighbours on both
//! sides.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::error::{HypergraphError, Result};
use crate::graph::Graph;

/// Generates a Newman-Watts graph; the same `(n, k, p, seed)` gives the same graph everywhere.
///
/// The random source is ChaCha8 seeded from `seed` by `rand`'s `seed_from_u64`.
///
/// # Errors
/// [`HypergraphError::InvalidParameter`] when `k == 0`, `2k ≥ n` (the lattice would not be
/// simple) or `p ∉ [0, 1]`.
///
/// # Complexity
/// `O(n k (1 + p · deg))` expected time: one adjacency check per draw.
///
/// # Example
/// ```
/// use nest_hypergraph::newman_watts;
/// let lattice = newman_watts(10, 2, 0.0, 0)?;
/// assert_eq!(lattice.n_edges(), 20);
/// assert!(lattice.has_edge(9, 1)); // wraps around the ring
/// let g = newman_watts(10, 2, 0.5, 0)?;
/// assert!(lattice.edges().all(|(u, v)| g.has_edge(u, v))); // nothing removed
/// # Ok::<(), nest_hypergraph::HypergraphError>(())
/// ```
pub fn newman_watts(n: usize, k: usize, p: f64, seed: u64) -> Result<Graph> {
    if k == 0 {
        return Err(HypergraphError::InvalidParameter {
            name: "k",
            reason: "need at least one neighbour on each side".into(),
        });
    }
    if 2 * k >= n {
        return Err(HypergraphError::InvalidParameter {
            name: "k",
            reason: format!(
                "2k = {} must be below n = {n} for a simple ring lattice",
                2 * k
            ),
        });
    }
    if !(0.0..=1.0).contains(&p) {
        return Err(HypergraphError::InvalidParameter {
            name: "p",
            reason: format!("{p} is not a probability"),
        });
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut adj: Vec<Vec<usize>> = vec![Vec::with_capacity(2 * k + 2); n];
    let lattice: Vec<(usize, usize)> = (0..n)
        .flat_map(|u| (1..=k).map(move |j| (u, (u + j) % n)))
        .collect();
    for &(u, v) in &lattice {
        adj[u].push(v);
        adj[v].push(u);
    }
    for &(u, _) in &lattice {
        if !rng.random_bool(p) {
            continue;
        }
        if adj[u].len() >= n - 1 {
            continue;
        }
        let w = loop {
            let w = rng.random_range(0..n);
            if w != u && !adj[u].contains(&w) {
                break w;
            }
        };
        adj[u].push(w);
        adj[w].push(u);
    }
    for list in &mut adj {
        list.sort_unstable();
    }
    Ok(Graph::from_adjacency(adj))
}
