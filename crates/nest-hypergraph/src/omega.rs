//! The small-world hyperedge formation `Ω` of NEST (the paper's "Small-world Network").
//!
//! Given the clustering-coefficient matrix `C ∈ [0,1]^{(n+1) × s}` (scores of every agent for
//! every one of the `s` predefined hyperedges), the per-agent thresholds `α_i` from the
//! threshold neuromodulator `Π_α` and the connection probabilities `β` from `Π_β`:
//!
//! ```text
//! C̃_ij = 1  if C_ij ≥ α_i, else 0                          (definite connections)
//! E_ij  = 1  if C̃_ij = 1  or  (C̃_ij = 0 and η_ij ≤ β_i)   (plus Newman-Watts shortcuts)
//! ```
//!
//! The regular part `C̃` plays the role of the Newman-Watts ring lattice and the draws `η`
//! add shortcuts without removing anything. The draws come from [`EtaKey`] (seeded,
//! counter-based, keyed by the scene), or are supplied by the caller, or are switched off for
//! the ablation without shortcuts.
//!
//! # Shapes
//! - `scores`: `C`, `[n, s]` row-major
//! - `alpha`: `α`, `[n]`
//! - `beta`: `β`, one value or `[n]`
//! - `eta` (when given): `[n, s]` row-major
//! - `valid` (optional): `[n]`, `false` for padded agents, which never join a hyperedge

use crate::error::{HypergraphError, Result, check_finite, check_len};
use crate::eta::EtaKey;
use crate::incidence::Incidence;

/// The connection probability `β`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Beta<'a> {
    /// One probability for every vertex.
    Shared(f32),
    /// One probability per vertex, `[n]`.
    PerVertex(&'a [f32]),
}

/// Where the draws `η_ij` come from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shortcuts<'a> {
    /// No shortcuts: `E = C̃`, the thresholded set (the ablation without small-world links).
    Off,
    /// Draws from the seeded counter-based generator: `η_ij = key.eta(i * s + j)`.
    Seeded(EtaKey),
    /// Caller-supplied draws `[n, s]` in `(0, 1]` (for example shared with a relaxed
    /// Bernoulli during training).
    Given(&'a [f32]),
}

/// The inputs of `Ω`; build with [`Omega::new`], adjust with the builder methods, run with
/// [`Omega::form`].
///
/// # Example
/// ```
/// use nest_hypergraph::{Beta, EtaKey, Omega, Shortcuts};
/// // 3 agents, 2 hyperedges.
/// let c = [0.9, 0.1,
///          0.2, 0.8,
///          0.6, 0.4];
/// let alpha = [0.5, 0.5, 0.5];
/// let f = Omega::new(&c, 3, 2, &alpha, Beta::Shared(0.0)).form()?;
/// assert_eq!(f.hyperedges.to_dense(), vec![1.0, 0.0, 0.0, 1.0, 1.0, 0.0]);
/// // With shortcuts: everything definite stays, shortcuts are added on top.
/// let g = Omega::new(&c, 3, 2, &alpha, Beta::Shared(0.3))
///     .shortcuts(Shortcuts::Seeded(EtaKey::new(0, 17)))
///     .form()?;
/// assert!(f.hyperedges.entries().all(|(v, e, _)| g.hyperedges.contains(v, e)));
/// # Ok::<(), nest_hypergraph::HypergraphError>(())
/// ```
#[derive(Debug, Clone, Copy)]
pub struct Omega<'a> {
    scores: &'a [f32],
    n: usize,
    s: usize,
    alpha: &'a [f32],
    beta: Beta<'a>,
    shortcuts: Shortcuts<'a>,
    valid: Option<&'a [bool]>,
}

/// The hypergraph `E` produced by `Ω`.
#[derive(Debug, Clone, PartialEq)]
pub struct Formation {
    /// `E`, `[n, s]`, a 0/1 incidence.
    pub hyperedges: Incidence,
    /// For each entry of `hyperedges` in vertex-major order: `true` when it is a shortcut
    /// (`C_ij < α_i` and `η_ij ≤ β_i`), `false` when it is definite (`C_ij ≥ α_i`).
    pub is_shortcut: Vec<bool>,
}

impl Formation {
    /// Number of shortcut entries. `O(nnz)`.
    pub fn n_shortcuts(&self) -> usize {
        self.is_shortcut.iter().filter(|&&s| s).count()
    }
}

impl<'a> Omega<'a> {
    /// `Ω` on scores `C` (`[n, s]`), thresholds `α` (`[n]`) and probabilities `β`, with
    /// shortcuts [`Shortcuts::Off`] and every vertex valid until set otherwise.
    pub fn new(scores: &'a [f32], n: usize, s: usize, alpha: &'a [f32], beta: Beta<'a>) -> Self {
        Omega {
            scores,
            n,
            s,
            alpha,
            beta,
            shortcuts: Shortcuts::Off,
            valid: None,
        }
    }

    /// Sets the source of the draws `η`.
    pub fn shortcuts(mut self, shortcuts: Shortcuts<'a>) -> Self {
        self.shortcuts = shortcuts;
        self
    }

    /// Marks padded vertices (`false`): they get no entry at all, definite or shortcut.
    pub fn valid(mut self, valid: &'a [bool]) -> Self {
        self.valid = Some(valid);
        self
    }

    /// Runs the formation.
    ///
    /// # Errors
    /// [`HypergraphError::LengthMismatch`] for a buffer whose length disagrees with `n`, `s`;
    /// [`HypergraphError::NonFinite`] for a NaN score or threshold;
    /// [`HypergraphError::ProbabilityOutOfRange`] for `β` (or a given `η`) outside `[0, 1]`.
    ///
    /// # Complexity
    /// `O(n s)` time; `O(n s)` memory for the draws when seeded.
    pub fn form(&self) -> Result<Formation> {
        let (n, s) = (self.n, self.s);
        check_len("scores C [n, s]", n * s, self.scores.len())?;
        check_len("alpha [n]", n, self.alpha.len())?;
        for (i, &a) in self.alpha.iter().enumerate() {
            check_finite("alpha", i, a)?;
        }
        let beta = |i: usize| match self.beta {
            Beta::Shared(b) => b,
            Beta::PerVertex(b) => b[i],
        };
        match self.beta {
            Beta::Shared(b) => check_probability("beta", 0, b)?,
            Beta::PerVertex(b) => {
                check_len("beta [n]", n, b.len())?;
                for (i, &p) in b.iter().enumerate() {
                    check_probability("beta", i, p)?;
                }
            }
        }
        if let Some(valid) = self.valid {
            check_len("valid [n]", n, valid.len())?;
        }
        let seeded;
        let eta: Option<&[f32]> = match self.shortcuts {
            Shortcuts::Off => None,
            Shortcuts::Seeded(key) => {
                seeded = key.draws(n * s);
                Some(&seeded)
            }
            Shortcuts::Given(eta) => {
                check_len("eta [n, s]", n * s, eta.len())?;
                for (k, &e) in eta.iter().enumerate() {
                    check_probability("eta", k, e)?;
                }
                Some(eta)
            }
        };
        let mut entries = Vec::new();
        let mut is_shortcut = Vec::new();
        for (k, &c) in self.scores.iter().enumerate() {
            check_finite("score", k, c)?;
            let i = k / s;
            if self.valid.is_some_and(|valid| !valid[i]) {
                continue;
            }
            let definite = c >= self.alpha[i];
            let shortcut = !definite && eta.is_some_and(|eta| eta[k] <= beta(i));
            if definite || shortcut {
                entries.push((i, k % s, 1.0));
                is_shortcut.push(shortcut);
            }
        }
        Ok(Formation {
            hyperedges: Incidence::from_sorted_entries(n, s, false, &entries),
            is_shortcut,
        })
    }
}

fn check_probability(what: &'static str, index: usize, p: f32) -> Result<()> {
    if (0.0..=1.0).contains(&p) {
        Ok(())
    } else {
        Err(HypergraphError::ProbabilityOutOfRange {
            what,
            index,
            value: f64::from(p),
        })
    }
}
