//! Sparse vertex-hyperedge incidence `H ∈ R^{n × m}`.
//!
//! In NEST's notation the vertices are the `n + 1` agents of a scene (vertex 0 the target) and
//! the hyperedges are the `s` interaction groups; `H_ij = E_ij` is the membership produced by the
//! small-world formation `Ω` (see [`crate::omega`]).
//!
//! # Storage
//! The incidence is stored both ways, as two compressed sparse row structures:
//! by vertex (`H`, rows = vertices, sorted hyperedge indices per row) and by hyperedge
//! (`Hᵀ`, rows = hyperedges, sorted vertex indices per row). Each entry has a weight
//! (`1.0` for a plain 0/1 incidence). Memory is `O(n + m + nnz)`.
//!
//! # Entry order
//! "Vertex-major order" means entries sorted by vertex, then by hyperedge. It is the order of
//! [`Incidence::entries`] and of the index tensors in [`crate::tensor`], so per-entry values
//! computed elsewhere (for example attention weights `λ_i`) line up with it.

use crate::error::{HypergraphError, Result, check_finite, check_len};
use crate::graph::Graph;

/// One direction of the incidence: compressed rows of (column, weight).
#[derive(Debug, Clone, PartialEq)]
struct Compressed {
    /// `ptr[r]..ptr[r + 1]` is the slice of row `r`; length `rows + 1`.
    ptr: Vec<usize>,
    /// Column index of each entry, sorted within a row.
    idx: Vec<usize>,
    /// Weight of each entry.
    val: Vec<f32>,
}

impl Compressed {
    fn row(&self, r: usize) -> (&[usize], &[f32]) {
        let (a, b) = (self.ptr[r], self.ptr[r + 1]);
        (&self.idx[a..b], &self.val[a..b])
    }

    fn row_len(&self, r: usize) -> usize {
        self.ptr[r + 1] - self.ptr[r]
    }

    /// Builds the rows from entries already sorted by (row, column).
    fn from_sorted(rows: usize, entries: &[(usize, usize, f32)]) -> Self {
        let mut ptr = vec![0usize; rows + 1];
        for &(r, _, _) in entries {
            ptr[r + 1] += 1;
        }
        for r in 0..rows {
            ptr[r + 1] += ptr[r];
        }
        Compressed {
            ptr,
            idx: entries.iter().map(|e| e.1).collect(),
            val: entries.iter().map(|e| e.2).collect(),
        }
    }

    /// The transposed structure with `cols` rows, by a stable counting sort: `O(rows + cols + nnz)`.
    fn transpose(&self, cols: usize) -> Self {
        let nnz = self.idx.len();
        let mut ptr = vec![0usize; cols + 1];
        for &c in &self.idx {
            ptr[c + 1] += 1;
        }
        for c in 0..cols {
            ptr[c + 1] += ptr[c];
        }
        let mut next = ptr.clone();
        let mut idx = vec![0usize; nnz];
        let mut val = vec![0f32; nnz];
        for r in 0..self.ptr.len() - 1 {
            for k in self.ptr[r]..self.ptr[r + 1] {
                let c = self.idx[k];
                let slot = next[c];
                idx[slot] = r;
                val[slot] = self.val[k];
                next[c] += 1;
            }
        }
        Compressed { ptr, idx, val }
    }
}

/// Sparse vertex-hyperedge incidence of `n` vertices and `m` hyperedges.
///
/// Build it with one of the `try_from_*` constructors; every constructor validates its input
/// and returns a [`HypergraphError`] naming the bad entry. No method panics.
///
/// # Example
/// ```
/// use nest_hypergraph::Incidence;
/// // 4 agents, 2 interaction groups: {0, 1, 2} and {2, 3}.
/// let h = Incidence::try_from_pairs(4, 2, [(0, 0), (1, 0), (2, 0), (2, 1), (3, 1)])?;
/// assert_eq!(h.nnz(), 5);
/// assert_eq!(h.vertex_degrees(), vec![1, 1, 2, 1]);
/// assert_eq!(h.edge_sizes(), vec![3, 2]);
/// assert_eq!(h.vertices_of(1).0, &[2, 3]);
/// # Ok::<(), nest_hypergraph::HypergraphError>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Incidence {
    n: usize,
    m: usize,
    weighted: bool,
    by_vertex: Compressed,
    by_edge: Compressed,
}

impl Incidence {
    /// The incidence with no entries.
    ///
    /// # Complexity
    /// `O(n + m)`.
    pub fn empty(n: usize, m: usize) -> Self {
        Self::from_sorted_entries(n, m, false, &[])
    }

    /// Builds a 0/1 incidence from `(vertex, hyperedge)` pairs, in any order.
    ///
    /// # Errors
    /// [`HypergraphError::VertexOutOfRange`] / [`HypergraphError::EdgeOutOfRange`] for an index
    /// not below `n` / `m`, [`HypergraphError::DuplicateEntry`] for a pair given twice.
    ///
    /// # Complexity
    /// `O(n + m + nnz log nnz)`.
    pub fn try_from_pairs(
        n: usize,
        m: usize,
        pairs: impl IntoIterator<Item = (usize, usize)>,
    ) -> Result<Self> {
        let entries = pairs.into_iter().map(|(v, e)| (v, e, 1.0)).collect();
        Self::from_entries(n, m, false, entries)
    }

    /// Builds a weighted incidence from `(vertex, hyperedge, weight)` triples, in any order.
    ///
    /// A weight of zero is kept as an explicit entry (membership with zero weight).
    ///
    /// # Errors
    /// As [`Incidence::try_from_pairs`], plus [`HypergraphError::NonFinite`] for a NaN or
    /// infinite weight.
    ///
    /// # Complexity
    /// `O(n + m + nnz log nnz)`.
    pub fn try_from_weighted(
        n: usize,
        m: usize,
        triples: impl IntoIterator<Item = (usize, usize, f32)>,
    ) -> Result<Self> {
        let entries: Vec<_> = triples.into_iter().collect();
        for (i, &(_, _, w)) in entries.iter().enumerate() {
            check_finite("weight", i, w)?;
        }
        Self::from_entries(n, m, true, entries)
    }

    /// Builds the incidence from a dense row-major membership matrix `[n, m]`.
    ///
    /// Every non-zero value is an entry. If all non-zero values are `1.0` the result is a plain
    /// 0/1 incidence, otherwise the values become entry weights.
    ///
    /// # Errors
    /// [`HypergraphError::LengthMismatch`] when `dense.len() != n * m`,
    /// [`HypergraphError::NonFinite`] for a NaN or infinite value.
    ///
    /// # Complexity
    /// `O(n m)`.
    pub fn try_from_dense(n: usize, m: usize, dense: &[f32]) -> Result<Self> {
        check_len("dense membership [n, m]", n * m, dense.len())?;
        let mut entries = Vec::new();
        let mut weighted = false;
        for (k, &w) in dense.iter().enumerate() {
            check_finite("dense value", k, w)?;
            if w != 0.0 {
                weighted |= w != 1.0;
                entries.push((k / m, k % m, w));
            }
        }
        // Row-major traversal is already vertex-major order.
        Ok(Self::from_sorted_entries(n, m, weighted, &entries))
    }

    /// Builds the 0/1 incidence `H_ij = 1 ⇔ scores_ij ≥ thresholds_i` from a dense row-major
    /// score matrix `[n, m]` and one threshold per vertex.
    ///
    /// This is the thresholding step of NEST's small-world formation (the "definite"
    /// connections `C_ij ≥ α_i`); [`crate::omega::Omega`] adds the shortcuts.
    ///
    /// # Errors
    /// [`HypergraphError::LengthMismatch`] for wrong buffer lengths, [`HypergraphError::NonFinite`]
    /// for a NaN or infinite score or threshold.
    ///
    /// # Complexity
    /// `O(n m)`.
    pub fn try_from_scores(n: usize, m: usize, scores: &[f32], thresholds: &[f32]) -> Result<Self> {
        check_len("scores [n, m]", n * m, scores.len())?;
        check_len("thresholds [n]", n, thresholds.len())?;
        for (i, &t) in thresholds.iter().enumerate() {
            check_finite("threshold", i, t)?;
        }
        let mut entries = Vec::new();
        for (k, &c) in scores.iter().enumerate() {
            check_finite("score", k, c)?;
            if c >= thresholds[k / m] {
                entries.push((k / m, k % m, 1.0));
            }
        }
        Ok(Self::from_sorted_entries(n, m, false, &entries))
    }

    /// Validates, sorts and builds; the shared path of the list constructors.
    fn from_entries(
        n: usize,
        m: usize,
        weighted: bool,
        entries: Vec<(usize, usize, f32)>,
    ) -> Result<Self> {
        for (i, &(v, e, _)) in entries.iter().enumerate() {
            if v >= n {
                return Err(HypergraphError::VertexOutOfRange {
                    entry: i,
                    vertex: v,
                    n,
                });
            }
            if e >= m {
                return Err(HypergraphError::EdgeOutOfRange {
                    entry: i,
                    edge: e,
                    m,
                });
            }
        }
        // Sort positions, not entries, so that a duplicate can be reported by input position.
        let mut order: Vec<usize> = (0..entries.len()).collect();
        order.sort_by_key(|&i| (entries[i].0, entries[i].1, i));
        for w in order.windows(2) {
            let (a, b) = (entries[w[0]], entries[w[1]]);
            if a.0 == b.0 && a.1 == b.1 {
                return Err(HypergraphError::DuplicateEntry {
                    entry: w[1],
                    vertex: b.0,
                    edge: b.1,
                });
            }
        }
        let sorted: Vec<_> = order.into_iter().map(|i| entries[i]).collect();
        Ok(Self::from_sorted_entries(n, m, weighted, &sorted))
    }

    /// Builds from valid entries sorted in vertex-major order without duplicates.
    pub(crate) fn from_sorted_entries(
        n: usize,
        m: usize,
        weighted: bool,
        entries: &[(usize, usize, f32)],
    ) -> Self {
        let by_vertex = Compressed::from_sorted(n, entries);
        let by_edge = by_vertex.transpose(m);
        Incidence {
            n,
            m,
            weighted,
            by_vertex,
            by_edge,
        }
    }

    /// Number of vertices `n`. `O(1)`.
    pub fn n_vertices(&self) -> usize {
        self.n
    }

    /// Number of hyperedges `m`. `O(1)`.
    pub fn n_edges(&self) -> usize {
        self.m
    }

    /// Number of stored (vertex, hyperedge) entries. `O(1)`.
    pub fn nnz(&self) -> usize {
        self.by_vertex.idx.len()
    }

    /// Whether the entries carry weights other than `1.0`. `O(1)`.
    pub fn is_weighted(&self) -> bool {
        self.weighted
    }

    /// The hyperedges of vertex `v` (sorted) and the weights of those entries, or `None` when
    /// `v >= n`. `O(1)`.
    pub fn edges_of(&self, v: usize) -> Option<(&[usize], &[f32])> {
        (v < self.n).then(|| self.by_vertex.row(v))
    }

    /// The vertices of hyperedge `e` (sorted) and the weights of those entries, or `None` when
    /// `e >= m`. `O(1)`.
    pub fn members(&self, e: usize) -> Option<(&[usize], &[f32])> {
        (e < self.m).then(|| self.by_edge.row(e))
    }

    /// The vertices of hyperedge `e` and their weights; empty slices when `e >= m`. `O(1)`.
    pub fn vertices_of(&self, e: usize) -> (&[usize], &[f32]) {
        self.members(e).unwrap_or((&[], &[]))
    }

    /// The weight of entry `(v, e)`, or `None` when `v` is not a member of `e`.
    ///
    /// # Complexity
    /// `O(log deg(v))`.
    pub fn weight(&self, v: usize, e: usize) -> Option<f32> {
        let (edges, weights) = self.edges_of(v)?;
        edges.binary_search(&e).ok().map(|k| weights[k])
    }

    /// Whether vertex `v` belongs to hyperedge `e`. `O(log deg(v))`.
    pub fn contains(&self, v: usize, e: usize) -> bool {
        self.weight(v, e).is_some()
    }

    /// All entries `(vertex, hyperedge, weight)` in vertex-major order. `O(nnz)` to exhaust.
    pub fn entries(&self) -> impl Iterator<Item = (usize, usize, f32)> + '_ {
        (0..self.n).flat_map(move |v| {
            let (edges, weights) = self.by_vertex.row(v);
            edges.iter().zip(weights).map(move |(&e, &w)| (v, e, w))
        })
    }

    /// Vertex degrees `deg(v) = |{e : v ∈ e}|` (entry counts, weights ignored). `O(n)`.
    pub fn vertex_degrees(&self) -> Vec<usize> {
        (0..self.n).map(|v| self.by_vertex.row_len(v)).collect()
    }

    /// Hyperedge sizes `δ(e) = |{v : v ∈ e}|` (entry counts, weights ignored). `O(m)`.
    pub fn edge_sizes(&self) -> Vec<usize> {
        (0..self.m).map(|e| self.by_edge.row_len(e)).collect()
    }

    /// Weighted vertex degrees `Σ_e H_ve`. `O(nnz)`.
    pub fn weighted_vertex_degrees(&self) -> Vec<f32> {
        (0..self.n)
            .map(|v| self.by_vertex.row(v).1.iter().sum())
            .collect()
    }

    /// Weighted hyperedge sizes `Σ_v H_ve`. `O(nnz)`.
    pub fn weighted_edge_sizes(&self) -> Vec<f32> {
        (0..self.m)
            .map(|e| self.by_edge.row(e).1.iter().sum())
            .collect()
    }

    /// The dual hypergraph `Hᵀ`: hyperedges become vertices and vice versa.
    ///
    /// # Complexity
    /// `O(1)` beyond the clone of the two stored directions, `O(n + m + nnz)`.
    pub fn transpose(&self) -> Self {
        Incidence {
            n: self.m,
            m: self.n,
            weighted: self.weighted,
            by_vertex: self.by_edge.clone(),
            by_edge: self.by_vertex.clone(),
        }
    }

    /// The dense row-major matrix `[n, m]` (weights, `0.0` where there is no entry).
    ///
    /// # Complexity
    /// `O(n m)` time and memory.
    pub fn to_dense(&self) -> Vec<f32> {
        let mut dense = vec![0.0; self.n * self.m];
        for (v, e, w) in self.entries() {
            dense[v * self.m + e] = w;
        }
        dense
    }

    /// The clique expansion: the simple vertex graph in which `u` and `v` (`u ≠ v`) are
    /// adjacent when they share at least one hyperedge. Weights are ignored.
    ///
    /// # Complexity
    /// `O(Σ_e δ(e)² log)`: quadratic in the hyperedge sizes.
    pub fn clique_expansion(&self) -> Graph {
        let mut edges = Vec::new();
        for e in 0..self.m {
            let (members, _) = self.by_edge.row(e);
            for (a, &u) in members.iter().enumerate() {
                for &v in &members[a + 1..] {
                    edges.push((u, v));
                }
            }
        }
        Graph::from_valid_edges(self.n, edges)
    }

    /// The union `H ∪ H'` of two incidences of the same size. An entry present in both keeps
    /// the larger weight (the fuzzy-set union); the result is weighted if either input is.
    ///
    /// # Errors
    /// [`HypergraphError::SizeMismatch`] when the vertex or hyperedge counts differ.
    ///
    /// # Complexity
    /// `O(n + m + nnz + nnz')`.
    pub fn union(&self, other: &Incidence) -> Result<Incidence> {
        if self.n != other.n {
            return Err(HypergraphError::SizeMismatch {
                what: "union: vertex counts",
                left: self.n,
                right: other.n,
            });
        }
        if self.m != other.m {
            return Err(HypergraphError::SizeMismatch {
                what: "union: hyperedge counts",
                left: self.m,
                right: other.m,
            });
        }
        let mut entries = Vec::with_capacity(self.nnz() + other.nnz());
        for v in 0..self.n {
            let (ea, wa) = self.by_vertex.row(v);
            let (eb, wb) = other.by_vertex.row(v);
            let (mut i, mut j) = (0, 0);
            while i < ea.len() || j < eb.len() {
                let next_a = ea.get(i).copied().unwrap_or(usize::MAX);
                let next_b = eb.get(j).copied().unwrap_or(usize::MAX);
                match next_a.cmp(&next_b) {
                    std::cmp::Ordering::Less => {
                        entries.push((v, next_a, wa[i]));
                        i += 1;
                    }
                    std::cmp::Ordering::Greater => {
                        entries.push((v, next_b, wb[j]));
                        j += 1;
                    }
                    std::cmp::Ordering::Equal => {
                        entries.push((v, next_a, wa[i].max(wb[j])));
                        i += 1;
                        j += 1;
                    }
                }
            }
        }
        Ok(Self::from_sorted_entries(
            self.n,
            self.m,
            self.weighted || other.weighted,
            &entries,
        ))
    }

    /// The block-diagonal incidence of independent scenes: vertices and hyperedges of part `p`
    /// are shifted by the totals of the parts before it. Message passing on the result is
    /// message passing on every scene at once, without a dense matrix.
    ///
    /// # Complexity
    /// `O(Σ (n_p + m_p + nnz_p))`.
    pub fn block_diagonal<'a>(parts: impl IntoIterator<Item = &'a Incidence>) -> BlockDiagonal {
        let mut entries = Vec::new();
        let mut vertex_offsets = vec![0usize];
        let mut edge_offsets = vec![0usize];
        let mut weighted = false;
        for part in parts {
            let (v0, e0) = (
                vertex_offsets[vertex_offsets.len() - 1],
                edge_offsets[edge_offsets.len() - 1],
            );
            entries.extend(part.entries().map(|(v, e, w)| (v0 + v, e0 + e, w)));
            vertex_offsets.push(v0 + part.n);
            edge_offsets.push(e0 + part.m);
            weighted |= part.weighted;
        }
        let n = vertex_offsets[vertex_offsets.len() - 1];
        let m = edge_offsets[edge_offsets.len() - 1];
        BlockDiagonal {
            incidence: Self::from_sorted_entries(n, m, weighted, &entries),
            vertex_offsets,
            edge_offsets,
        }
    }
}

/// Several independent hypergraphs laid out as one block-diagonal incidence (a batch of
/// scenes). Scene `p` owns vertices `vertex_offsets[p]..vertex_offsets[p + 1]` and hyperedges
/// `edge_offsets[p]..edge_offsets[p + 1]`.
#[derive(Debug, Clone, PartialEq)]
pub struct BlockDiagonal {
    /// The combined incidence.
    pub incidence: Incidence,
    /// Start of each part's vertices, plus the total at the end (length `parts + 1`).
    pub vertex_offsets: Vec<usize>,
    /// Start of each part's hyperedges, plus the total at the end (length `parts + 1`).
    pub edge_offsets: Vec<usize>,
}

impl BlockDiagonal {
    /// Number of parts (scenes). `O(1)`.
    pub fn n_parts(&self) -> usize {
        self.vertex_offsets.len() - 1
    }
}
