//! Degree-preserving randomisation of an [`Incidence`]: the bipartite swap chain.
//!
//! A hypergraph is a bipartite graph between vertices and hyperedges, one edge per membership.
//! [`Rewire`] randomises it while keeping every vertex's number of memberships `deg(v)` and every
//! hyperedge's size `δ(e)` exactly: it repeats the *double-edge swap* (a Ryser interchange)
//!
//! ```text
//! (v1, e1), (v2, e2)  →  (v1, e2), (v2, e1)
//! ```
//!
//! on two memberships drawn uniformly, and accepts it only when neither new membership exists
//! already (otherwise it would create a duplicate), and when `v1 ≠ v2`, `e1 ≠ e2`. A rejected
//! attempt leaves the incidence as it was.
//!
//! # The chain and its length
//! - Any two 0/1 matrices with the same row and column sums are connected by such interchanges
//!   (Ryser, *Combinatorial properties of matrices of zeros and ones*, Canad. J. Math. 1957).
//!   Drawing the ordered pair of memberships uniformly makes the proposal symmetric, so the
//!   chain with rejections is the swap Markov chain of Kannan, Tetali and Vempala (*Simple
//!   Markov-chain algorithms for generating bipartite graphs and tournaments*, Random Struct.
//!   Algorithms 1999), whose stationary distribution is uniform over every incidence with these
//!   degrees and sizes (the "switching chain"; rapid mixing is proved for broad classes of
//!   bipartite degree sequences, e.g. Erdős, Mezei, Miklós and Soltész, PLoS ONE 2018).
//! - It runs [`ATTEMPTS_PER_ENTRY`] `= 10` attempts per swappable membership (`10 · nnz`), the
//!   usual fixed multiple of the edge count used to stop switching chains in practice (Milo et
//!   al., *On the uniform generation of random graphs with prescribed degree sequences*, 2003;
//!   Gionis et al., *Assessing data mining results via swap randomization*, TKDD 2007). It is
//!   a heuristic, not a proven mixing time; [`Rewire::attempts`] sets another count. Curveball
//!   (Strona et al., Nat. Commun. 2014; Carstens, Phys. Rev. E 2015) mixes faster per step and
//!   is not implemented: the hypergraphs of NEST have at most a few hundred memberships.
//! - An incidence whose degrees and sizes have a single realisation (for example the complete
//!   one, or the empty one) is returned unchanged: every swap is rejected.
//!
//! # Validity mask
//! With [`Rewire::valid`], the memberships of invalid vertices (padded agents) are frozen and
//! never swapped, so an invalid vertex neither gains nor loses a membership, and a valid vertex
//! never moves into a hyperedge slot held by an invalid one. (Degree preservation alone already
//! keeps a vertex without memberships without any.) The chain then runs on the valid vertices'
//! memberships, with each hyperedge's size among them preserved.
//!
//! # Weights and per-entry data
//! Each membership keeps its weight *with its vertex*: the swap above turns
//! `(v1, e1, w1), (v2, e2, w2)` into `(v1, e2, w1), (v2, e1, w2)`. So every vertex keeps the
//! multiset of its weights (its weighted degree `Σ_e H_ve` up to the order of the f32 sum),
//! while weighted hyperedge sizes may change; a 0/1 incidence stays 0/1. [`Rewired::source`]
//! names, for every output entry, the input entry it came from, so a caller can carry any
//! other per-entry data (shortcut flags, attention weights) the same way.
//!
//! # Seeding
//! Every draw is a pure function of the [`EtaKey`] `(seed, stream)`: ChaCha8 keyed by the seed
//! (little-endian in key bytes 0..8, as [`crate::eta`]) with [`REWIRE_TAG`] in key bytes 8..16
//! (so no rewiring draw is one of `η`'s, whose key has zeros there), ChaCha stream `stream`,
//! from word position 0; each attempt draws two indices with rand's `random_range` over the
//! swappable memberships in vertex-major order. The result does not depend on the thread count,
//! the machine or anything drawn before.
//!
//! # Example
//! ```
//! use nest_hypergraph::{EtaKey, Incidence, Rewire};
//! // Two groups {0, 1} and {2, 3}: swaps can mix them.
//! let h = Incidence::try_from_pairs(4, 2, [(0, 0), (1, 0), (2, 1), (3, 1)])?;
//! let r = Rewire::new(&h, EtaKey::new(7, 42)).run()?;
//! assert_eq!(r.incidence.vertex_degrees(), h.vertex_degrees());
//! assert_eq!(r.incidence.edge_sizes(), h.edge_sizes());
//! assert_eq!(r.attempts, 10 * h.nnz());
//! # Ok::<(), nest_hypergraph::HypergraphError>(())
//! ```

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::error::{Result, check_len};
use crate::eta::EtaKey;
use crate::incidence::Incidence;

/// Swap attempts per swappable membership (the default length `10 · nnz` of the chain).
pub const ATTEMPTS_PER_ENTRY: usize = 10;

/// Key bytes 8..16 of the rewiring's ChaCha8 key (`b"rewire\0\0"`), separating its draws from
/// those of [`EtaKey`]'s `η` under the same seed and stream.
pub const REWIRE_TAG: [u8; 8] = *b"rewire\0\0";

/// A degree-preserving randomisation of an incidence (see the module docs), built like
/// [`crate::Omega`]: `Rewire::new(&h, key)`, optionally `.valid(mask)` and `.attempts(k)`,
/// then [`Rewire::run`].
#[derive(Debug, Clone, Copy)]
pub struct Rewire<'a> {
    incidence: &'a Incidence,
    key: EtaKey,
    valid: Option<&'a [bool]>,
    attempts: Option<usize>,
}

/// The randomised incidence and what the chain did.
#[derive(Debug, Clone, PartialEq)]
pub struct Rewired {
    /// The incidence after the swaps: the same `n`, `m`, degrees, sizes, nnz and weightedness.
    pub incidence: Incidence,
    /// For each entry of `incidence` (vertex-major order), the index of the input entry (in the
    /// input's vertex-major order) whose vertex and weight it keeps. `[nnz]`, a permutation.
    pub source: Vec<usize>,
    /// Swap attempts made.
    pub attempts: usize,
    /// Swaps accepted (at most `attempts`).
    pub accepted: usize,
}

impl<'a> Rewire<'a> {
    /// The randomisation of `incidence` with the draws of `key`, every vertex valid and
    /// [`ATTEMPTS_PER_ENTRY`] attempts per membership until set otherwise.
    pub fn new(incidence: &'a Incidence, key: EtaKey) -> Self {
        Rewire {
            incidence,
            key,
            valid: None,
            attempts: None,
        }
    }

    /// Freezes the memberships of the vertices with `valid[v] == false` (`[n]`, checked by
    /// [`Rewire::run`]).
    pub fn valid(mut self, valid: &'a [bool]) -> Self {
        self.valid = Some(valid);
        self
    }

    /// Makes exactly `attempts` swap attempts instead of `10 ·` the swappable memberships.
    pub fn attempts(mut self, attempts: usize) -> Self {
        self.attempts = Some(attempts);
        self
    }

    /// Runs the chain.
    ///
    /// # Shapes
    /// `incidence [n, m]` with `nnz` entries, `valid [n]` → an incidence `[n, m]` with `nnz`
    /// entries and `source [nnz]`.
    ///
    /// # Errors
    /// [`crate::HypergraphError::LengthMismatch`] when the mask's length is not `n`.
    ///
    /// # Complexity
    /// `O(n + m + nnz log nnz + attempts · Δ)`, `Δ` the largest vertex degree.
    pub fn run(&self) -> Result<Rewired> {
        let h = self.incidence;
        let n = h.n_vertices();
        if let Some(valid) = self.valid {
            check_len("valid [n]", n, valid.len())?;
        }
        let is_valid = |v: usize| self.valid.is_none_or(|valid| valid[v]);
        let entries: Vec<(usize, usize, f32)> = h.entries().collect();
        // Swappable memberships (position in `entries`, current hyperedge); the vertex is fixed.
        let mut stubs: Vec<(usize, usize)> = Vec::new();
        let mut frozen: Vec<usize> = Vec::new();
        for (k, &(v, e, _)) in entries.iter().enumerate() {
            if is_valid(v) {
                stubs.push((k, e));
            } else {
                frozen.push(k);
            }
        }
        // Each vertex's current hyperedges, sorted (the duplicate check).
        let mut adj: Vec<Vec<usize>> = (0..n)
            .map(|v| {
                h.edges_of(v)
                    .map_or_else(Vec::new, |(edges, _)| edges.to_vec())
            })
            .collect();
        let attempts = self
            .attempts
            .unwrap_or_else(|| stubs.len().saturating_mul(ATTEMPTS_PER_ENTRY));
        let mut accepted = 0;
        if stubs.len() >= 2 {
            let mut rng = self.rng();
            for _ in 0..attempts {
                let i = rng.random_range(0..stubs.len());
                let j = rng.random_range(0..stubs.len());
                let ((ki, e1), (kj, e2)) = (stubs[i], stubs[j]);
                let (v1, v2) = (entries[ki].0, entries[kj].0);
                if v1 == v2 || e1 == e2 {
                    continue;
                }
                if adj[v1].binary_search(&e2).is_ok() || adj[v2].binary_search(&e1).is_ok() {
                    continue;
                }
                replace_sorted(&mut adj[v1], e1, e2);
                replace_sorted(&mut adj[v2], e2, e1);
                stubs[i].1 = e2;
                stubs[j].1 = e1;
                accepted += 1;
            }
        }
        // (vertex, hyperedge, source) of every output entry, in vertex-major order.
        let mut out: Vec<(usize, usize, usize)> = stubs
            .iter()
            .map(|&(k, e)| (entries[k].0, e, k))
            .chain(frozen.iter().map(|&k| (entries[k].0, entries[k].1, k)))
            .collect();
        out.sort_unstable_by_key(|&(v, e, _)| (v, e));
        let triples: Vec<(usize, usize, f32)> =
            out.iter().map(|&(v, e, k)| (v, e, entries[k].2)).collect();
        Ok(Rewired {
            incidence: Incidence::from_sorted_entries(n, h.n_edges(), h.is_weighted(), &triples),
            source: out.iter().map(|&(_, _, k)| k).collect(),
            attempts,
            accepted,
        })
    }

    /// The generator of the draws (see the module docs, "Seeding").
    fn rng(&self) -> ChaCha8Rng {
        let mut key = [0u8; 32];
        key[..8].copy_from_slice(&self.key.seed.to_le_bytes());
        key[8..16].copy_from_slice(&REWIRE_TAG);
        let mut rng = ChaCha8Rng::from_seed(key);
        rng.set_stream(self.key.stream);
        rng
    }
}

/// Replaces `old` by `new` in the sorted list `list` (which holds `old`, not `new`), keeping it
/// sorted. `O(len)`.
fn replace_sorted(list: &mut Vec<usize>, old: usize, new: usize) {
    if let Ok(at) = list.binary_search(&old) {
        list.remove(at);
    }
    let at = list.binary_search(&new).unwrap_or_else(|at| at);
    list.insert(at, new);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn replace_sorted_keeps_the_order() {
        let mut list = vec![1, 4, 7];
        replace_sorted(&mut list, 4, 9);
        assert_eq!(list, [1, 7, 9]);
        replace_sorted(&mut list, 9, 0);
        assert_eq!(list, [0, 1, 7]);
    }
}
