//! Fast twin of [`crate::forming`]: `C`, `α`, `β`, `η` and the hard incidence `E` of each
//! sample on f32 rows (evaluation only: `η` from [`EtaKey::from_name`]`(seed, sample_id)`).
//!
//! The hard incidence `[C ≥ α]` is a comparison, so a score within float rounding of its
//! threshold could in principle flip; the anchored clustering's top-k groups compare
//! affinities, so, as with the threshold, a near-tie within float rounding could in principle
//! pick another member (`crates/nest-model/tests/fast.rs` would show either).
//!
//! # Shapes
//! [`Forming::form`]: the chunk's valid agents `v0 [R, d]` (runs per sample) → per sample a
//! [`FastHypergraph`] (`C [N, s]`, `α`, `β [N]`, incidence `[N, s]`) and its memberships as
//! `(row, hyperedge)` pairs, vertex-major.

use nest_data::Batch;
use nest_hypergraph::EtaKey;

use super::attention::Attention;
use super::linear::Dense;
use super::mlp::Mlp;
use super::view::{View, host};
use crate::config::{AlphaContext, ClusteringScore, NestConfig};
use crate::error::Result;
use crate::forming::{ALPHA_RANKS, ALPHA_SD_EPS, ClusteringWeights, HypergraphForming};

/// One sample's formed hypergraph (fast path): `C [N, s]`, `α`, `β [N]` (zero on padded
/// rows), the incidence `[N, s]` (1 = member) and which members are shortcuts.
#[derive(Debug, Clone, Default)]
pub struct FastHypergraph {
    /// `C [N, s]`, row-major.
    pub clustering: Vec<f32>,
    /// `α [N]`.
    pub alpha: Vec<f32>,
    /// `β [N]`.
    pub beta: Vec<f32>,
    /// `E [N, s]`: 1 where vertex `i` is in hyperedge `j` (definite or shortcut).
    pub incidence: Vec<u8>,
    /// `[N, s]`: 1 where the membership is a small-world shortcut.
    pub shortcut: Vec<u8>,
}

/// Hypergraph forming, as [`HypergraphForming`].
#[derive(Debug, Clone)]
pub(super) struct Forming {
    clustering: FastClustering,
    /// `Π_α`, `Π_β`; `None` without the neuromodulator.
    pi: Option<(Mlp, Mlp)>,
}

/// How `C` is computed ([`crate::Clustering`]).
#[derive(Debug, Clone)]
enum FastClustering {
    Prototypes(Box<Prototypes>),
    Anchored { w_c: Dense, sigma: f64 },
}

#[derive(Debug, Clone)]
struct Prototypes {
    prototypes: Vec<f32>,
    proto_attn: Attention,
    /// The attention's query projection of the (constant) prototypes, `[s, d]`.
    proto_q: Vec<f32>,
    w_q: Dense,
    w_k: Dense,
    score: ClusteringScore,
    /// `1 / T_c` (candle divides by a scalar as a product with its inverse).
    inv_temperature: f32,
}

impl Forming {
    /// The weights of a candle [`HypergraphForming`].
    pub(super) fn new(forming: &HypergraphForming) -> Result<Forming> {
        let clustering = match forming.clustering_layers() {
            ClusteringWeights::Prototypes {
                prototypes,
                proto_attn,
                w_q,
                w_k,
                score,
            } => {
                let prototypes = host(prototypes)?;
                let proto_attn = Attention::new(proto_attn)?;
                let s = prototypes.len() / proto_attn.d;
                let proto_q = proto_attn.q.forward(&prototypes, s);
                FastClustering::Prototypes(Box::new(Prototypes {
                    prototypes,
                    proto_attn,
                    proto_q,
                    w_q: Dense::from_linear(w_q)?,
                    w_k: Dense::from_linear(w_k)?,
                    score: *score,
                    inv_temperature: match *score {
                        ClusteringScore::Cosine { temperature }
                        | ClusteringScore::CentredCosine { temperature } => {
                            (1.0 / temperature) as f32
                        }
                        ClusteringScore::SigmoidDot => 1.0,
                    },
                }))
            }
            ClusteringWeights::Anchored { w_c, sigma } => FastClustering::Anchored {
                w_c: Dense::from_linear(w_c)?,
                sigma: *sigma,
            },
        };
        let pi = forming
            .neuromodulators()
            .map(|(pa, pb)| Ok::<_, crate::ModelError>((Mlp::new(pa)?, Mlp::new(pb)?)))
            .transpose()?;
        Ok(Forming { clustering, pi })
    }

    /// `C`, `α`, `β`, `η` and the hard `E` of each sample of the chunk; returns the per-sample
    /// hypergraphs and, per sample, its memberships as `(row, hyperedge)` in vertex-major order
    /// (`row` indexes the chunk's `[R, d]` rows).
    #[allow(clippy::too_many_arguments, clippy::type_complexity)]
    pub(super) fn form(
        &self,
        cfg: &NestConfig,
        eval_seed: u64,
        view: &View,
        samples: &[usize],
        starts: &[usize],
        members: &[usize],
        v0: &[f32],
        batch: &Batch,
    ) -> Result<(Vec<FastHypergraph>, Vec<Vec<(usize, usize)>>)> {
        let (d, s, n) = (cfg.hidden, cfg.hyperedges, view.n);
        let bc = samples.len();
        let rows = members.len();
        let c = match &self.clustering {
            FastClustering::Prototypes(p) => p.clustering(v0, bc, starts, d, s),
            FastClustering::Anchored { w_c, sigma } => {
                anchored_c(w_c, *sigma, view, samples, starts, members, v0, d, s)
            }
        };
        // α, β [R].
        let small_world = cfg.ablation.uses_small_world();
        let (alpha, beta): (Vec<f32>, Vec<f32>) = match &self.pi {
            Some((pa, pb)) => {
                let input = match cfg.alpha_context {
                    AlphaContext::Row => c.clone(),
                    AlphaContext::Scene | AlphaContext::Ranked => {
                        let ranks = if cfg.alpha_context == AlphaContext::Ranked {
                            ALPHA_RANKS
                        } else {
                            0
                        };
                        let width = crate::forming::alpha_inputs(cfg.alpha_context, s);
                        let mut input = Vec::with_capacity(rows * width);
                        for slot in 0..bc {
                            let (o, len) = (starts[slot], starts[slot + 1] - starts[slot]);
                            let count = (len as f32).max(1.0);
                            let mut mean = vec![0f32; s];
                            for r in o..o + len {
                                for j in 0..s {
                                    mean[j] += c[r * s + j];
                                }
                            }
                            for m in mean.iter_mut() {
                                *m /= count;
                            }
                            let mut sd = vec![0f32; s];
                            for r in o..o + len {
                                for j in 0..s {
                                    let dev = c[r * s + j] - mean[j];
                                    sd[j] += dev * dev;
                                }
                            }
                            for v in sd.iter_mut() {
                                *v = (*v / count + ALPHA_SD_EPS as f32).sqrt();
                            }
                            let ln_n = count.ln();
                            // C_(r),j, rank-major, 0 beyond the sample's agents.
                            let mut top = vec![0f32; ranks * s];
                            let mut col = Vec::with_capacity(len);
                            for j in 0..s {
                                col.clear();
                                col.extend((o..o + len).map(|r| c[r * s + j]));
                                col.sort_unstable_by(|x, y| y.total_cmp(x));
                                for (rank, &v) in col.iter().take(ranks).enumerate() {
                                    top[rank * s + j] = v;
                                }
                            }
                            for r in o..o + len {
                                input.extend_from_slice(&c[r * s..(r + 1) * s]);
                                input.extend_from_slice(&mean);
                                input.extend_from_slice(&sd);
                                input.push(ln_n);
                                input.extend_from_slice(&top);
                            }
                        }
                        input
                    }
                };
                let za = pa.forward(&input, rows);
                let zb = pb.forward(v0, rows);
                let (bmin, bmax) = (cfg.beta_min, cfg.beta_max);
                let beta = zb
                    .iter()
                    .map(|&z| {
                        if !small_world {
                            0.0
                        } else if bmin > 0.0 {
                            sigmoid(z) * (bmax - bmin) as f32 + bmin as f32
                        } else if bmax >= 1.0 {
                            sigmoid(z)
                        } else {
                            sigmoid(z) * bmax as f32
                        }
                    })
                    .collect();
                (za.iter().map(|&z| sigmoid(z)).collect(), beta)
            }
            None => {
                let fb = if small_world {
                    cfg.fixed_beta as f32
                } else {
                    0.0
                };
                (vec![cfg.fixed_alpha as f32; rows], vec![fb; rows])
            }
        };
        // η and the hard incidence, per sample.
        let mut graphs = Vec::with_capacity(bc);
        let mut entries = Vec::with_capacity(bc);
        for (slot, &b) in samples.iter().enumerate() {
            let eta = small_world
                .then(|| EtaKey::from_name(eval_seed, &batch.sample_ids[b]).draws(n * s));
            let mut g = FastHypergraph {
                clustering: vec![0.0; n * s],
                alpha: vec![0.0; n],
                beta: vec![0.0; n],
                incidence: vec![0; n * s],
                shortcut: vec![0; n * s],
            };
            let mut list = Vec::new();
            for r in starts[slot]..starts[slot + 1] {
                let i = members[r];
                g.alpha[i] = alpha[r];
                g.beta[i] = beta[r];
                for j in 0..s {
                    let cij = c[r * s + j];
                    g.clustering[i * s + j] = cij;
                    let definite = cij >= alpha[r];
                    let shortcut =
                        !definite && eta.as_ref().is_some_and(|e| e[i * s + j] <= beta[r]);
                    if definite || shortcut {
                        g.incidence[i * s + j] = 1;
                        g.shortcut[i * s + j] = u8::from(shortcut);
                        list.push((r, j));
                    }
                }
            }
            // Padded rows are not vertices: their `α` is reported as 0 (the candle path
            // evaluates `Π_α` on them too, and never uses the value).
            graphs.push(g);
            entries.push(list);
        }
        Ok((graphs, entries))
    }
}

impl Prototypes {
    /// `C [R, s]` of the prototype clustering (`C_ij = σ(score(W_q F_a,i, W_k P_j))`, with the
    /// scene-adaptive prototypes `P = P0 + Attn(P0, F_a, F_a)` of each sample).
    fn clustering(&self, v0: &[f32], bc: usize, starts: &[usize], d: usize, s: usize) -> Vec<f32> {
        let rows = starts[bc];
        // Scene-adaptive prototypes P = P0 + Attn(P0, F_a, F_a) per sample.
        let kv = self.proto_attn.kv.forward(v0, rows);
        let mut merged = vec![0f32; bc * s * d];
        self.proto_attn.attend_per_run(
            &self.proto_q,
            0,
            s,
            &kv,
            &starts[..=bc],
            &mut merged,
            &mut Vec::new(),
        );
        let attn = self.proto_attn.out.forward(&merged, bc * s);
        let mut pr = vec![0f32; bc * s * d];
        for slot in 0..bc {
            let any = starts[slot + 1] > starts[slot];
            for k in 0..s * d {
                let a = if any { attn[slot * s * d + k] } else { 0.0 };
                pr[slot * s * d + k] = self.prototypes[k] + a;
            }
        }
        let keys = self.w_k.forward(&pr, bc * s); // [Bc·s, d]
        let mut q = self.w_q.forward(v0, rows); // [R, d]
        // C [R, s].
        let mut c = vec![0f32; rows * s];
        let inv_sqrt_d = (1.0 / (d as f64).sqrt()) as f32;
        let mut keys_n = keys.clone();
        if !matches!(self.score, ClusteringScore::SigmoidDot) {
            for row in keys_n.chunks_exact_mut(d) {
                unit(row);
            }
        }
        for slot in 0..bc {
            let (o, len) = (starts[slot], starts[slot + 1] - starts[slot]);
            if matches!(self.score, ClusteringScore::CentredCosine { .. }) && len > 0 {
                let mut mean = vec![0f32; d];
                for r in o..o + len {
                    for (m, v) in mean.iter_mut().zip(&q[r * d..(r + 1) * d]) {
                        *m += v;
                    }
                }
                for m in mean.iter_mut() {
                    *m /= len as f32;
                }
                for r in o..o + len {
                    for (v, m) in q[r * d..(r + 1) * d].iter_mut().zip(&mean) {
                        *v -= m;
                    }
                }
            }
            for r in o..o + len {
                let qr = &mut q[r * d..(r + 1) * d];
                if !matches!(self.score, ClusteringScore::SigmoidDot) {
                    unit(qr);
                }
                for j in 0..s {
                    let kj = &keys_n[(slot * s + j) * d..(slot * s + j + 1) * d];
                    let dot: f32 = qr.iter().zip(kj).map(|(a, b)| a * b).sum();
                    c[r * s + j] = match self.score {
                        ClusteringScore::SigmoidDot => sigmoid(dot * inv_sqrt_d),
                        _ => sigmoid(dot * self.inv_temperature),
                    };
                }
            }
        }
        c
    }
}

/// `C [R, s]` of the anchored clustering, as [`crate::forming`] computes it: the affinity
/// `A_im = (1 + cos(W_c F_a,i, W_c F_a,m)) / 2 · exp(−‖x_i − x_m‖² / (2 σ²))` (`σ` =
/// [`NestConfig::anchor_sigma_m`]) of the sample's agents, hyperedge `j` anchored at its
/// `j`-th agent with the anchor's [`crate::forming::ANCHOR_TOP_K`] agents of highest
/// affinity (ties by index) as the group, and `C_ij` the mean affinity of `i` to the group
/// (0 without an anchor).
#[allow(clippy::too_many_arguments)]
fn anchored_c(
    w_c: &Dense,
    sigma: f64,
    view: &View,
    samples: &[usize],
    starts: &[usize],
    members: &[usize],
    v0: &[f32],
    d: usize,
    s: usize,
) -> Vec<f32> {
    let rows = members.len();
    let mut z = w_c.forward(v0, rows); // [R, d]
    for row in z.chunks_exact_mut(d) {
        unit(row);
    }
    let inv_two_sigma2 = (1.0 / (-2.0 * sigma * sigma)) as f32;
    let mut c = vec![0f32; rows * s];
    let mut anchor_row = Vec::new();
    let mut order = Vec::new();
    for (slot, &b) in samples.iter().enumerate() {
        let (o, len) = (starts[slot], starts[slot + 1] - starts[slot]);
        let pos = |r: usize| {
            let step = view.last_step(b, members[r]);
            (step[0], step[1])
        };
        // A_am of two of the sample's agents (local indices), as the candle path's matrix.
        let affinity = |a: usize, m: usize| {
            let cos: f32 = z[(o + a) * d..(o + a + 1) * d]
                .iter()
                .zip(&z[(o + m) * d..(o + m + 1) * d])
                .map(|(u, v)| u * v)
                .sum();
            let ((xa, ya), (xm, ym)) = (pos(o + a), pos(o + m));
            let (dx, dy) = (xa - xm, ya - ym);
            ((cos + 1.0) * 0.5) * ((dx * dx + dy * dy) * inv_two_sigma2).exp()
        };
        // Only the anchors' rows and the members' columns of A are needed: O(n · s · k),
        // linear in the number of agents (the candle path forms the whole n × n matrix).
        for j in 0..s.min(len) {
            anchor_row.clear();
            anchor_row.extend((0..len).map(|m| affinity(j, m)));
            order.clear();
            order.extend(0..len);
            order.sort_by(|&x: &usize, &y: &usize| {
                anchor_row[y].total_cmp(&anchor_row[x]).then(x.cmp(&y))
            });
            order.truncate(crate::forming::ANCHOR_TOP_K);
            let share = 1.0 / order.len() as f32;
            for i in 0..len {
                let sum: f32 = order.iter().map(|&m| affinity(i, m) * share).sum();
                c[(o + i) * s + j] = sum.clamp(0.0, 1.0);
            }
        }
    }
    c
}

/// `x / ‖x‖` (with `1e-12` under the root) in place.
fn unit(x: &mut [f32]) {
    let norm = (x.iter().map(|v| v * v).sum::<f32>() + 1e-12).sqrt();
    for v in x.iter_mut() {
        *v /= norm;
    }
}

fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}
