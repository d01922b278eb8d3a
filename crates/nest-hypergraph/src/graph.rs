//! A simple undirected graph: the vertex graph of the Newman-Watts model and of a hypergraph's
//! clique expansion, on which the small-world statistics are computed.

use crate::error::{HypergraphError, Result};

/// A simple undirected graph on vertices `0..n`: no self loops, no parallel edges, sorted
/// adjacency lists. Memory `O(n + |E|)`.
///
/// # Example
/// ```
/// use nest_hypergraph::Graph;
/// let triangle = Graph::try_from_edges(3, [(0, 1), (1, 2), (2, 0)])?;
/// assert_eq!(triangle.n_edges(), 3);
/// assert!(triangle.has_edge(2, 1));
/// # Ok::<(), nest_hypergraph::HypergraphError>(())
/// ```
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Graph {
    adj: Vec<Vec<usize>>,
    n_edges: usize,
}

impl Graph {
    /// Builds a graph from an undirected edge list.
    ///
    /// An edge listed twice (in either direction) is one edge: this is a simple graph, the
    /// same semantics as networkx's `Graph.add_edges_from`.
    ///
    /// # Errors
    /// [`HypergraphError::VertexOutOfRange`] for an endpoint not below `n` and
    /// [`HypergraphError::InvalidParameter`] for a self loop, both naming the edge's position.
    ///
    /// # Complexity
    /// `O(n + |E| log |E|)`.
    pub fn try_from_edges(
        n: usize,
        edges: impl IntoIterator<Item = (usize, usize)>,
    ) -> Result<Self> {
        let edges: Vec<_> = edges.into_iter().collect();
        for (i, &(u, v)) in edges.iter().enumerate() {
            for x in [u, v] {
                if x >= n {
                    return Err(HypergraphError::VertexOutOfRange {
                        entry: i,
                        vertex: x,
                        n,
                    });
                }
            }
            if u == v {
                return Err(HypergraphError::InvalidParameter {
                    name: "edges",
                    reason: format!("edge {i} is a self loop on vertex {u}"),
                });
            }
        }
        Ok(Self::from_valid_edges(n, edges))
    }

    /// Builds from edges already known to be in range and loop-free; merges duplicates.
    pub(crate) fn from_valid_edges(n: usize, edges: Vec<(usize, usize)>) -> Self {
        let mut adj = vec![Vec::new(); n];
        for (u, v) in edges {
            adj[u].push(v);
            adj[v].push(u);
        }
        let mut twice = 0;
        for list in &mut adj {
            list.sort_unstable();
            list.dedup();
            twice += list.len();
        }
        Graph {
            adj,
            n_edges: twice / 2,
        }
    }

    /// Builds from adjacency lists that are already symmetric, sorted, deduplicated and
    /// loop-free (the generators' output).
    pub(crate) fn from_adjacency(adj: Vec<Vec<usize>>) -> Self {
        let n_edges = adj.iter().map(Vec::len).sum::<usize>() / 2;
        Graph { adj, n_edges }
    }

    /// Number of vertices. `O(1)`.
    pub fn n_vertices(&self) -> usize {
        self.adj.len()
    }

    /// Number of undirected edges. `O(1)`.
    pub fn n_edges(&self) -> usize {
        self.n_edges
    }

    /// The sorted neighbours of `v`; empty when `v` is out of range. `O(1)`.
    pub fn neighbors(&self, v: usize) -> &[usize] {
        self.adj.get(v).map_or(&[], Vec::as_slice)
    }

    /// The degree of `v` (0 when out of range). `O(1)`.
    pub fn degree(&self, v: usize) -> usize {
        self.neighbors(v).len()
    }

    /// Whether `u` and `v` are adjacent. `O(log deg(u))`.
    pub fn has_edge(&self, u: usize, v: usize) -> bool {
        self.neighbors(u).binary_search(&v).is_ok()
    }

    /// Every edge once, as `(u, v)` with `u < v`, in increasing order of `u` then `v`.
    pub fn edges(&self) -> impl Iterator<Item = (usize, usize)> + '_ {
        self.adj
            .iter()
            .enumerate()
            .flat_map(|(u, list)| list.iter().filter(move |&&v| v > u).map(move |&v| (u, v)))
    }
}
