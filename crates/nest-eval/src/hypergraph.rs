//! One sample's interaction hypergraph as plain data: which agents each hyperedge holds, which
//! of them joined by a small-world shortcut, and the quantities it was formed from (NEST's
//! clustering coefficients `C`, thresholds `α` and connection probabilities `β`).
//!
//! A model fills a [`SampleHypergraph`] per sample ([`crate::Predicted::hypergraph`]); the
//! predictions file carries it with agent ids instead of indices ([`HyperedgeRecord`], the
//! `agents`, `hyperedges`, `alpha`, `beta` fields of [`crate::PredictionRecord`]), and
//! [`crate::diagnose`] computes its statistics from either.
//!
//! # Shapes
//! `n` = the sample's real (unpadded) agents, the target first, `s` = hyperedges:
//! `agents [n]`, `alpha [n]`, `beta [n]`, `hyperedges [s]`, each with `clustering [n]`
//! (`C_ij` for every agent `i` of hyperedge `j`) and its members (indices into `agents`,
//! increasing) with a shortcut flag each.

use std::collections::HashMap;

use nest_hypergraph::{Graph, Incidence};
use serde::{Deserialize, Serialize};

use crate::error::{EvalError, Result};

/// One hyperedge of a [`SampleHypergraph`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Hyperedge {
    /// Member agents, indices into [`SampleHypergraph::agents`], strictly increasing.
    pub members: Vec<usize>,
    /// `[members.len()]`: `true` where the member joined by a shortcut (`η ≤ β`, with
    /// `C < α`), `false` where it joined definitely (`C ≥ α`).
    pub shortcut: Vec<bool>,
    /// `C_·j [n]`: every agent's clustering coefficient for this hyperedge.
    pub clustering: Vec<f32>,
}

/// A sample's hypergraph (see the module docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SampleHypergraph {
    /// `[n]` agent ids as in the source data, the target first.
    pub agents: Vec<String>,
    /// `[s]` hyperedges.
    pub hyperedges: Vec<Hyperedge>,
    /// `α [n]`: each agent's membership threshold.
    pub alpha: Vec<f32>,
    /// `β [n]`: each agent's shortcut probability.
    pub beta: Vec<f32>,
}

/// A hyperedge in the predictions file: ids instead of indices.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HyperedgeRecord {
    /// Member agent ids, in the order of the record's `agents`.
    pub members: Vec<String>,
    /// The members that joined by a shortcut (a subset of `members`, same order).
    pub shortcuts: Vec<String>,
    /// `C_·j`: every agent's clustering coefficient, in the order of the record's `agents`.
    pub clustering: Vec<f32>,
}

impl SampleHypergraph {
    /// Number of agents `n`.
    pub fn n_agents(&self) -> usize {
        self.agents.len()
    }

    /// Checks the invariants of the module docs: unique ids, `α`, `β`, every `clustering` of
    /// length `n`, finite values, members in range and strictly increasing, one shortcut flag
    /// per member.
    ///
    /// # Errors
    /// [`EvalError::Invalid`] naming the first broken field.
    pub fn validate(&self) -> Result<()> {
        let n = self.agents.len();
        let mut seen = HashMap::with_capacity(n);
        for (i, id) in self.agents.iter().enumerate() {
            if let Some(first) = seen.insert(id.as_str(), i) {
                return invalid(format!("agents[{i}] = {id:?} repeats agents[{first}]"));
            }
        }
        for (name, values) in [("alpha", &self.alpha), ("beta", &self.beta)] {
            check_values(name, values, n)?;
        }
        for (j, e) in self.hyperedges.iter().enumerate() {
            check_values(&format!("hyperedges[{j}].clustering"), &e.clustering, n)?;
            if e.shortcut.len() != e.members.len() {
                return invalid(format!(
                    "hyperedges[{j}]: {} shortcut flags for {} members",
                    e.shortcut.len(),
                    e.members.len()
                ));
            }
            if let Some(&m) = e.members.iter().find(|&&m| m >= n) {
                return invalid(format!(
                    "hyperedges[{j}]: member {m} is not one of the {n} agents"
                ));
            }
            if e.members.windows(2).any(|w| w[0] >= w[1]) {
                return invalid(format!(
                    "hyperedges[{j}]: members are not strictly increasing"
                ));
            }
        }
        Ok(())
    }

    /// The incidence `[n, s]` (unweighted).
    ///
    /// # Errors
    /// [`EvalError::Invalid`] when a member is out of range (see [`Self::validate`]).
    pub fn incidence(&self) -> Result<Incidence> {
        let pairs = self
            .hyperedges
            .iter()
            .enumerate()
            .flat_map(|(j, e)| e.members.iter().map(move |&i| (i, j)));
        Incidence::try_from_pairs(self.agents.len(), self.hyperedges.len(), pairs)
            .map_err(|e| EvalError::Invalid(format!("hypergraph: {e}")))
    }

    /// The clique expansion: agents `u ≠ v` are adjacent when some hyperedge holds both.
    ///
    /// # Errors
    /// As [`Self::incidence`].
    pub fn clique_expansion(&self) -> Result<Graph> {
        Ok(self.incidence()?.clique_expansion())
    }

    /// The hyperedges with agent ids, as the predictions file stores them.
    pub fn to_records(&self) -> Vec<HyperedgeRecord> {
        self.hyperedges
            .iter()
            .map(|e| HyperedgeRecord {
                members: e.members.iter().map(|&i| self.agents[i].clone()).collect(),
                shortcuts: e
                    .members
                    .iter()
                    .zip(&e.shortcut)
                    .filter(|&(_, &s)| s)
                    .map(|(&i, _)| self.agents[i].clone())
                    .collect(),
                clustering: e.clustering.clone(),
            })
            .collect()
    }

    /// Rebuilds a hypergraph from the predictions file's fields (ids mapped back to indices).
    ///
    /// # Errors
    /// [`EvalError::Invalid`] for an unknown or repeated member id, a shortcut that is not a
    /// member, or any broken invariant of [`Self::validate`].
    pub fn from_records(
        agents: &[String],
        hyperedges: &[HyperedgeRecord],
        alpha: &[f32],
        beta: &[f32],
    ) -> Result<Self> {
        let index: HashMap<&str, usize> = agents
            .iter()
            .enumerate()
            .map(|(i, id)| (id.as_str(), i))
            .collect();
        let lookup = |j: usize, id: &String| -> Result<usize> {
            index.get(id.as_str()).copied().ok_or_else(|| {
                EvalError::Invalid(format!("hyperedges[{j}]: member {id:?} is not in agents"))
            })
        };
        let mut edges = Vec::with_capacity(hyperedges.len());
        for (j, r) in hyperedges.iter().enumerate() {
            let mut members: Vec<(usize, bool)> = Vec::with_capacity(r.members.len());
            for id in &r.members {
                members.push((lookup(j, id)?, false));
            }
            members.sort_unstable();
            for id in &r.shortcuts {
                let i = lookup(j, id)?;
                match members.binary_search(&(i, false)) {
                    Ok(p) => members[p].1 = true,
                    Err(_) => {
                        return invalid(format!(
                            "hyperedges[{j}]: shortcut {id:?} is not a member (or listed twice)"
                        ));
                    }
                }
            }
            edges.push(Hyperedge {
                members: members.iter().map(|m| m.0).collect(),
                shortcut: members.iter().map(|m| m.1).collect(),
                clustering: r.clustering.clone(),
            });
        }
        let h = SampleHypergraph {
            agents: agents.to_vec(),
            hyperedges: edges,
            alpha: alpha.to_vec(),
            beta: beta.to_vec(),
        };
        h.validate()?;
        Ok(h)
    }
}

fn invalid<T>(message: String) -> Result<T> {
    Err(EvalError::Invalid(message))
}

fn check_values(name: &str, values: &[f32], n: usize) -> Result<()> {
    if values.len() != n {
        return invalid(format!("{name} has {} values for {n} agents", values.len()));
    }
    if let Some(i) = values.iter().position(|v| !v.is_finite()) {
        return invalid(format!("{name}[{i}] is not finite"));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> SampleHypergraph {
        SampleHypergraph {
            agents: vec!["7".into(), "3".into(), "9".into()],
            hyperedges: vec![
                Hyperedge {
                    members: vec![0, 2],
                    shortcut: vec![false, true],
                    clustering: vec![0.9, 0.1, 0.2],
                },
                Hyperedge {
                    members: vec![],
                    shortcut: vec![],
                    clustering: vec![0.1, 0.2, 0.3],
                },
            ],
            alpha: vec![0.5; 3],
            beta: vec![0.05; 3],
        }
    }

    #[test]
    fn records_round_trip() {
        let h = sample();
        let records = h.to_records();
        assert_eq!(records[0].members, ["7", "9"]);
        assert_eq!(records[0].shortcuts, ["9"]);
        let back = SampleHypergraph::from_records(&h.agents, &records, &h.alpha, &h.beta).unwrap();
        assert_eq!(back, h);
    }

    #[test]
    fn broken_records_are_named() {
        let h = sample();
        let mut records = h.to_records();
        records[0].shortcuts = vec!["3".into()];
        let e = SampleHypergraph::from_records(&h.agents, &records, &h.alpha, &h.beta);
        assert!(
            e.unwrap_err()
                .to_string()
                .contains("shortcut \"3\" is not a member")
        );
        let mut records = h.to_records();
        records[1].members = vec!["42".into()];
        let e = SampleHypergraph::from_records(&h.agents, &records, &h.alpha, &h.beta);
        assert!(
            e.unwrap_err()
                .to_string()
                .contains("\"42\" is not in agents")
        );
        let e = SampleHypergraph::from_records(&h.agents, &h.to_records(), &[0.5], &h.beta);
        assert!(e.unwrap_err().to_string().contains("alpha has 1 values"));
    }

    #[test]
    fn clique_expansion_joins_co_members() {
        let g = sample().clique_expansion().unwrap();
        assert_eq!(g.n_edges(), 1);
        assert!(g.has_edge(0, 2));
    }
}
