//! What the model formed, for diagnosis, and the counterfactual hypergraphs of evaluation.
//!
//! - [`sample_hypergraphs`]: a batch's [`Hypergraph`] as one [`SampleHypergraph`] per sample
//!   (members and shortcut flags from the incidence and [`Hypergraph::is_shortcut`], `C`, `α`,
//!   `β` from the forming tensors), over the sample's real agents only and named by their
//!   dataset ids, as `nest_eval::diagnose` and the predictions file expect them.
//! - [`HypergraphMode`] and [`counterfactual`]: evaluating the trained model with the learned
//!   hypergraph replaced. `Empty` leaves every hyperedge without a member (each vertex pools
//!   over nothing, so the interaction module sees no group); `Random { seed }` keeps every
//!   hyperedge's size and draws its members uniformly among the sample's real agents (without
//!   replacement, from a ChaCha8 stream seeded by the seed and the FNV-1a hash of the sample id,
//!   hyperedges in order), so the groups carry no learned structure but the same amount of
//!   pooling; `DegreePreserving { seed }` randomises the formed hypergraph among the sample's
//!   real agents with nest-hypergraph's bipartite swap chain ([`nest_hypergraph::Rewire`],
//!   `10 · nnz` attempted swaps `(v1, e1), (v2, e2) → (v1, e2), (v2, e1)`, keyed by
//!   `EtaKey::from_name(seed, sample id)`), so every agent keeps its number of memberships and
//!   every hyperedge its size: the groups keep their sizes *and* how many groups each agent
//!   (the target included) reads, and lose only with whom. Padded agents are masked and stay
//!   without memberships. All three keep `C`, `α`, `β` as formed and give the members STE
//!   weight 1 (the forward value of every formed membership). `Empty` and `Random` carry no
//!   shortcut flag; under `DegreePreserving` a membership's shortcut flag moves with its agent
//!   (the swap keeps each agent's memberships as a multiset of flags, as
//!   [`nest_hypergraph::rewire`] keeps weights), so an agent keeps its count of shortcuts.
//!   Flags and weights only label memberships for diagnosis: pooling reads neither. This is
//!   the test of whether the groups carry information: a model whose metrics do not change
//!   under `Empty` does not use them, and one whose metrics do not change under
//!   `DegreePreserving` does not use whom they hold beyond how many.
//!
//! # Shapes
//! A [`Hypergraph`] of `B` samples, `N` padded agents and `s` hyperedges (incidence
//! `[B·N, B·s]`, `C [B, N, s]`, `α`, `β [B, N]`), `agent_valid [B, N]`, `agent_ids [B][n_b]`
//! → `B` [`SampleHypergraph`]s over `n_b` agents.

use std::str::FromStr;

use candle_core::{DType, Device, Tensor};
use nest_eval::hypergraph::{Hyperedge, SampleHypergraph};
use nest_eval::predictor::sample_seed;
use nest_hypergraph::tensor::TensorIncidence;
use nest_hypergraph::{EtaKey, Incidence, Rewire};
use rand::SeedableRng;
use rand::seq::index::sample;
use rand_chacha::ChaCha8Rng;

use crate::error::{ModelError, Result};
use crate::forming::Hypergraph;

/// Which hypergraph the interaction module pools over in evaluation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum HypergraphMode {
    /// The hypergraph the model formed (`E = Ω(C, α, β)`).
    #[default]
    Learned,
    /// No memberships at all.
    Empty,
    /// Each hyperedge's members redrawn uniformly among the sample's real agents, same sizes.
    Random {
        /// Seed of the draws (mixed with each sample id).
        seed: u64,
    },
    /// The formed hypergraph randomised by degree-preserving swaps among the sample's real
    /// agents: every agent keeps its number of memberships, every hyperedge its size.
    DegreePreserving {
        /// Seed of the swaps (with each sample id, the [`nest_hypergraph::EtaKey`] of the
        /// sample's chain).
        seed: u64,
    },
}

impl HypergraphMode {
    /// `"learned"`, `"empty"`, `"random"` or `"degree-preserving"`.
    pub fn name(self) -> &'static str {
        match self {
            HypergraphMode::Learned => "learned",
            HypergraphMode::Empty => "empty",
            HypergraphMode::Random { .. } => "random",
            HypergraphMode::DegreePreserving { .. } => "degree-preserving",
        }
    }

    /// The seed of a randomised mode (`Random`, `DegreePreserving`), `None` otherwise.
    pub fn seed(self) -> Option<u64> {
        match self {
            HypergraphMode::Random { seed } | HypergraphMode::DegreePreserving { seed } => {
                Some(seed)
            }
            HypergraphMode::Learned | HypergraphMode::Empty => None,
        }
    }

    /// The same mode with another seed (a randomised mode; the others are returned as they are).
    pub fn with_seed(self, seed: u64) -> Self {
        match self {
            HypergraphMode::Random { .. } => HypergraphMode::Random { seed },
            HypergraphMode::DegreePreserving { .. } => HypergraphMode::DegreePreserving { seed },
            mode => mode,
        }
    }
}

impl FromStr for HypergraphMode {
    type Err = ModelError;

    /// `learned`, `empty`, `random` (seed 0), `random:SEED`, `degree-preserving` (seed 0) or
    /// `degree-preserving:SEED`.
    fn from_str(s: &str) -> Result<Self> {
        let bad = || ModelError::Config {
            field: "hypergraph",
            reason: format!(
                "{s:?} is not learned, empty, random[:SEED] or degree-preserving[:SEED]"
            ),
        };
        let seeded = |name: &str| -> Option<Result<u64>> {
            match s.strip_prefix(name)? {
                "" => Some(Ok(0)),
                rest => Some(
                    rest.strip_prefix(':')
                        .and_then(|seed| seed.parse().ok())
                        .ok_or_else(bad),
                ),
            }
        };
        match s {
            "learned" => Ok(HypergraphMode::Learned),
            "empty" => Ok(HypergraphMode::Empty),
            _ => {
                if let Some(seed) = seeded("random") {
                    Ok(HypergraphMode::Random { seed: seed? })
                } else if let Some(seed) = seeded("degree-preserving") {
                    Ok(HypergraphMode::DegreePreserving { seed: seed? })
                } else {
                    Err(bad())
                }
            }
        }
    }
}

/// Sample `b`'s entries `(row, hyperedge, is_shortcut)` in local indices, vertex-major.
fn local_entries(graph: &Hypergraph) -> Vec<Vec<(usize, usize, bool)>> {
    let (n, s) = (graph.agents, graph.hyperedges);
    let mut out = vec![Vec::new(); graph.batch];
    for ((v, e, _), &shortcut) in graph.incidence.incidence.entries().zip(&graph.is_shortcut) {
        if let Some(part) = out.get_mut(v / n.max(1)) {
            part.push((v % n, e % s.max(1), shortcut));
        }
    }
    out
}

/// The real rows of every sample, `[B][n_b]`, from `agent_valid [B, N]`.
fn valid_rows(agent_valid: &Tensor) -> Result<Vec<Vec<usize>>> {
    Ok(agent_valid
        .to_dtype(DType::F32)?
        .to_vec2::<f32>()?
        .into_iter()
        .map(|row| (0..row.len()).filter(|&i| row[i] > 0.5).collect())
        .collect())
}

/// One [`SampleHypergraph`] per sample of the batch (see the module docs).
///
/// # Errors
/// [`ModelError::Shape`] when `agent_valid` or `agent_ids` disagree with the hypergraph (a
/// sample whose count of ids is not its count of real agents); [`ModelError::Candle`] on a
/// tensor failure.
pub fn sample_hypergraphs(
    graph: &Hypergraph,
    agent_valid: &Tensor,
    agent_ids: &[Vec<String>],
) -> Result<Vec<SampleHypergraph>> {
    let (b, n, s) = (graph.batch, graph.agents, graph.hyperedges);
    let rows = valid_rows(agent_valid)?;
    if rows.len() != b || agent_ids.len() != b {
        return Err(ModelError::Shape {
            what: "agent_ids",
            expected: format!("[B = {b}] lists of agent ids and agent_valid [B, N]"),
            got: vec![agent_ids.len(), rows.len()],
        });
    }
    let to_cpu = |t: &Tensor| -> Result<Vec<f32>> {
        Ok(t.to_dtype(DType::F32)?.flatten_all()?.to_vec1::<f32>()?)
    };
    let (c, alpha, beta) = (
        to_cpu(&graph.clustering)?,
        to_cpu(&graph.alpha)?,
        to_cpu(&graph.beta)?,
    );
    let entries = local_entries(graph);
    let mut out = Vec::with_capacity(b);
    for bi in 0..b {
        let (rows_b, ids) = (&rows[bi], &agent_ids[bi]);
        if rows_b.len() != ids.len() {
            return Err(ModelError::Shape {
                what: "agent_ids",
                expected: format!(
                    "one id per real agent of sample {bi} ({} real agents)",
                    rows_b.len()
                ),
                got: vec![ids.len()],
            });
        }
        // Row → agent index among the real agents.
        let mut index = vec![usize::MAX; n];
        for (i, &r) in rows_b.iter().enumerate() {
            index[r] = i;
        }
        let mut hyperedges: Vec<Hyperedge> = (0..s)
            .map(|j| Hyperedge {
                members: Vec::new(),
                shortcut: Vec::new(),
                clustering: rows_b.iter().map(|&r| c[(bi * n + r) * s + j]).collect(),
            })
            .collect();
        for &(row, e, shortcut) in &entries[bi] {
            let i = index[row];
            if i != usize::MAX {
                hyperedges[e].members.push(i);
                hyperedges[e].shortcut.push(shortcut);
            }
        }
        out.push(SampleHypergraph {
            agents: ids.clone(),
            hyperedges,
            alpha: rows_b.iter().map(|&r| alpha[bi * n + r]).collect(),
            beta: rows_b.iter().map(|&r| beta[bi * n + r]).collect(),
        });
    }
    Ok(out)
}

/// `graph` with its memberships replaced as `mode` says (see the module docs); `Learned`
/// returns it unchanged.
///
/// # Errors
/// [`ModelError::Shape`] when `agent_valid` or `sample_ids` disagree with the hypergraph;
/// [`ModelError::Candle`] / [`ModelError::Hypergraph`] otherwise.
pub fn counterfactual(
    graph: Hypergraph,
    mode: HypergraphMode,
    agent_valid: &Tensor,
    sample_ids: &[String],
) -> Result<Hypergraph> {
    let (b, n, s) = (graph.batch, graph.agents, graph.hyperedges);
    if mode == HypergraphMode::Learned {
        return Ok(graph);
    }
    let rows = valid_rows(agent_valid)?;
    if rows.len() != b || sample_ids.len() != b {
        return Err(ModelError::Shape {
            what: "sample_ids",
            expected: format!("[B = {b}] sample ids and agent_valid [B, N]"),
            got: vec![sample_ids.len(), rows.len()],
        });
    }
    let entries = local_entries(&graph);
    let mut parts = Vec::with_capacity(b);
    let mut is_shortcut = Vec::new();
    for bi in 0..b {
        let real = &rows[bi];
        let pairs: Vec<(usize, usize)> = match mode {
            HypergraphMode::Learned | HypergraphMode::Empty => Vec::new(),
            HypergraphMode::Random { seed } => {
                let mut sizes = vec![0usize; s];
                for &(_, e, _) in &entries[bi] {
                    sizes[e] += 1;
                }
                let mut rng = ChaCha8Rng::seed_from_u64(sample_seed(seed, &sample_ids[bi]));
                sizes
                    .iter()
                    .enumerate()
                    .flat_map(|(j, &k)| {
                        sample(&mut rng, real.len(), k.min(real.len()))
                            .into_iter()
                            .map(|i| (real[i], j))
                            .collect::<Vec<_>>()
                    })
                    .collect()
            }
            HypergraphMode::DegreePreserving { seed } => {
                let (part, flags) =
                    degree_preserving(&entries[bi], n, s, real, seed, &sample_ids[bi])?;
                is_shortcut.extend(flags);
                parts.push(part);
                continue;
            }
        };
        let part = Incidence::try_from_pairs(n, s, pairs)?;
        is_shortcut.extend(std::iter::repeat_n(false, part.nnz()));
        parts.push(part);
    }
    let incidence = Incidence::block_diagonal(parts.iter());
    let device: &Device = graph.clustering.device();
    let tensor_incidence = TensorIncidence::new(&incidence.incidence, device)?;
    let nnz = incidence.incidence.nnz();
    let weights = Tensor::ones(nnz, graph.weights.dtype(), device)?;
    Ok(Hypergraph {
        is_shortcut,
        incidence,
        tensor_incidence,
        weights,
        ..graph
    })
}

/// One sample's formed memberships `entries` (local `(row, hyperedge, is_shortcut)`) randomised
/// by degree-preserving swaps among its real rows `real`, keyed by `(seed, sample id)`: the
/// sample's `[n, s]` incidence and its shortcut flags in vertex-major order (each flag moved
/// with its agent, see the module docs).
///
/// # Errors
/// [`ModelError::Hypergraph`] for a membership outside `[n, s]`.
fn degree_preserving(
    entries: &[(usize, usize, bool)],
    n: usize,
    s: usize,
    real: &[usize],
    seed: u64,
    sample_id: &str,
) -> Result<(Incidence, Vec<bool>)> {
    let mut sorted = entries.to_vec();
    sorted.sort_unstable_by_key(|&(v, e, _)| (v, e));
    let formed = Incidence::try_from_pairs(n, s, sorted.iter().map(|&(v, e, _)| (v, e)))?;
    let mut valid = vec![false; n];
    for &r in real {
        if let Some(slot) = valid.get_mut(r) {
            *slot = true;
        }
    }
    let rewired = Rewire::new(&formed, EtaKey::from_name(seed, sample_id))
        .valid(&valid)
        .run()?;
    let flags = rewired
        .source
        .iter()
        .map(|&k| sorted.get(k).is_some_and(|entry| entry.2))
        .collect();
    Ok((rewired.incidence, flags))
}
