//! The Erdős-Rényi graph `G(n, m)`: `m` edges drawn uniformly without replacement among the
//! `n (n − 1) / 2` vertex pairs, the reference ("random graph of equal density") of the
//! small-world coefficient `σ` ([`crate::stats::small_world_sigma`]).
//!
//! Every graph with `n` vertices and `m` edges is equally likely, as with networkx's
//! `gnm_random_graph(n, m)` (the two use different random streams, so the same seed gives
//! different graphs; their statistics agree in distribution, which `tests/small_world.rs`
//! checks against the exact expectation over all graphs computed by `scripts/reference.py`).

use rand::SeedableRng;
use rand::seq::index::sample;
use rand_chacha::ChaCha8Rng;

use crate::error::{HypergraphError, Result};
use crate::graph::Graph;

/// Draws `G(n, m)`; the same `(n, m, seed)` gives the same graph everywhere.
///
/// The random source is ChaCha8 seeded from `seed` by `rand`'s `seed_from_u64`; the `m` pair
/// indices are drawn with `rand::seq::index::sample` and mapped to pairs `(u, v)`, `u < v`, in
/// row-major order of the upper triangle.
///
/// # Errors
/// [`HypergraphError::InvalidParameter`] when `m > n (n − 1) / 2`.
///
/// # Complexity
/// `O(m + n)` expected time and memory (plus `O(m log m)` to sort the adjacency lists).
///
/// # Example
/// ```
/// use nest_hypergraph::gnm;
/// let g = gnm(10, 12, 3)?;
/// assert_eq!((g.n_vertices(), g.n_edges()), (10, 12));
/// assert_eq!(gnm(4, 6, 0)?.n_edges(), 6); // the complete graph K4 is the only G(4, 6)
/// # Ok::<(), nest_hypergraph::HypergraphError>(())
/// ```
pub fn gnm(n: usize, m: usize, seed: u64) -> Result<Graph> {
    let pairs = n * n.saturating_sub(1) / 2;
    if m > pairs {
        return Err(HypergraphError::InvalidParameter {
            name: "m",
            reason: format!("{m} edges exceed the {pairs} vertex pairs of {n} vertices"),
        });
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let edges = sample(&mut rng, pairs, m).into_iter().map(|i| pair(n, i));
    Graph::try_from_edges(n, edges)
}

/// The `i`-th pair `(u, v)`, `u < v`, of the upper triangle of an `n × n` matrix in row-major
/// order (row `u` holds `n − 1 − u` pairs).
fn pair(n: usize, mut i: usize) -> (usize, usize) {
    let mut u = 0;
    while i >= n - 1 - u {
        i -= n - 1 - u;
        u += 1;
    }
    (u, u + 1 + i)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pairs_enumerate_the_upper_triangle() {
        let n = 6;
        let all: Vec<_> = (0..n * (n - 1) / 2).map(|i| pair(n, i)).collect();
        let expected: Vec<_> = (0..n)
            .flat_map(|u| (u + 1..n).map(move |v| (u, v)))
            .collect();
        assert_eq!(all, expected);
    }

    #[test]
    fn too_many_edges_is_an_error() {
        assert!(gnm(4, 7, 0).is_err());
        assert_eq!(gnm(0, 0, 0).map(|g| g.n_vertices()).ok(), Some(0));
    }
}
