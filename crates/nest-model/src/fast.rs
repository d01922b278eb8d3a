//! The inference fast path: the evaluation forward pass of [`crate::NestModel`] on plain f32
//! buffers, without candle's autograd bookkeeping, with one thread-pool decision per phase
//! instead of one per operation.
//!
//! Paper: the whole *Methodology* pipeline, `F_a = Enc(X)`, `E = Ω(V, α, β)`,
//! `F_i = Pool(F_a, E)`, `F_c = Attn(F_i, F_l, F_l)`, `(Y_k, P_k) = G_k([F_c, F_{a,0}])`, in
//! evaluation mode ([`crate::Sampling::Eval`]: `η` from [`EtaKey::from_name`]`(seed,
//! sample_id)`, no Gumbel noise).
//!
//! [`FastNest`] is a snapshot of a model's weights (taken with [`FastNest::from_checkpoint`]
//! or [`FastNest::from_varmap`]), **pre-transposed once** to `[in, out]` so every dense layer
//! is one `gemm` call (the crate candle's CPU backend uses) with the bias pre-filled into the
//! output. The attention input projections are **fused** (`in_proj_weight` as one `d → 3d`
//! product for self-attention). Training stays on candle's autograd; this path only evaluates.
//!
//! Work is split in two phases, each one `rayon` fork over the available threads and
//! single-threaded inside (small matrices gain nothing from a parallel `gemm`, whose
//! per-call synchronisation was most of candle's time):
//! 1. **encoder**, over chunks of agents balanced by observed steps. Only the observed steps
//!    of the real agents are encoded: an unobserved step is masked as a key in every layer
//!    and left out of the masked mean, so it cannot change `F_a` (the candle path computes and
//!    discards it);
//! 2. **forming, pooling, lanes, fusion, predictor**, over chunks of samples (every stage is
//!    per sample: block-diagonal hypergraph, per-sample attention), with the dense layers of a
//!    chunk batched into one product each.
//!
//! Equality with the candle path is a tested property (`tests/fast.rs`, every shipped
//! checkpoint, relative 1e-5 on `loc`, `scale`, `probs`): the operations are the same in the
//! same order up to the summation order inside a product. The hard incidence `[C ≥ α]` is a
//! comparison, so a score within float rounding of its threshold could in principle flip;
//! the test would show it.
//!
//! Supported: every configuration (both clustering modes, every ablation), but not the
//! counterfactual hypergraphs of [`crate::HypergraphMode`] (the fast path always uses the
//! learned hypergraph). The anchored clustering's top-k groups compare affinities, so, as with
//! the threshold, a near-tie within float rounding could in principle pick another member.
//!
//! # Shapes
//! A [`Batch`] with `agents [B, N, t_h, 8]`, optional `lanes [B, L, P, 4]` → [`FastOutput`]:
//! `loc`, `scale [B, K, t_f, 2]` (target frame, after the kinematic decoding and the CV
//! prior), `logits`, `probs [B, K]`, `F_a [B, N, d]`, `F_i`, `F_c [B, d]`, and per sample the
//! formed hypergraph's `C [N, s]`, `α`, `β [N]` and memberships (row-major flat buffers).

use candle_core::{DType, Tensor};
use candle_nn::VarMap;
use gemm::Parallelism;
use nest_data::Batch;
use nest_hypergraph::EtaKey;
use rayon::prelude::*;

use crate::config::{
    AlphaContext, Clustering, ClusteringScore, Decoder, NestConfig, Readout, VertexUpdate,
};
use crate::error::{ModelError, Result};
use crate::forming::{ALPHA_RANKS, ALPHA_SD_EPS};
use crate::model::PAIRWISE_LAYERS;
use crate::norm::LayerNorm;

/// A strided matrix operand of [`gemm_view`]: element `(i, j)` is `data[i · rs + j · cs]`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Operand<'a> {
    /// The elements.
    pub data: &'a [f32],
    /// Row stride.
    pub rs: usize,
    /// Column stride.
    pub cs: usize,
}

impl<'a> Operand<'a> {
    /// A row-major matrix of `cols` columns.
    pub fn rows(data: &'a [f32], cols: usize) -> Self {
        Operand {
            data,
            rs: cols,
            cs: 1,
        }
    }

    /// The transpose of a row-major matrix of `cols` columns.
    pub fn transposed(data: &'a [f32], cols: usize) -> Self {
        Operand {
            data,
            rs: 1,
            cs: cols,
        }
    }

    /// Whether every element of an `r × c` matrix lies inside `data`.
    fn holds(&self, r: usize, c: usize) -> bool {
        r == 0 || c == 0 || (r - 1) * self.rs + (c - 1) * self.cs < self.data.len()
    }
}

/// `y [m, n] (+)= a [m, k] · b [k, n]`, `y` row-major, `a` and `b` strided, single-threaded.
/// The workspace's only `unsafe` code: the call of the `gemm` kernel, after an assertion
/// that bounds every index it touches.
#[allow(unsafe_code)]
pub(crate) fn gemm_view(
    m: usize,
    n: usize,
    k: usize,
    a: Operand,
    b: Operand,
    y: &mut [f32],
    acc: bool,
) {
    if m == 0 || n == 0 {
        return;
    }
    assert!(a.holds(m, k) && b.holds(k, n) && y.len() >= m * n);
    if k == 0 {
        if !acc {
            y[..m * n].fill(0.0);
        }
        return;
    }
    // SAFETY: the assertion above bounds every index the product reads and writes: `a` holds
    // an `m × k` matrix of strides `(a.rs, a.cs)`, `b` a `k × n` one, `y` is `[m, n]`
    // row-major, and `y` is a distinct mutable borrow, so it overlaps neither input.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            y.as_mut_ptr(),
            1,
            n as isize,
            acc,
            a.data.as_ptr(),
            a.cs as isize,
            a.rs as isize,
            b.data.as_ptr(),
            b.cs as isize,
            b.rs as isize,
            1.0,
            1.0,
            false,
            false,
            false,
            Parallelism::None,
        );
    }
}

/// `y [rows, n] (+)= x [rows, k] · w [k, n]`, row-major, with a row stride `x_rs ≥ k` for `x`.
#[allow(clippy::too_many_arguments)]
fn gemm_strided(
    x: &[f32],
    x_rs: usize,
    rows: usize,
    k: usize,
    w: &[f32],
    n: usize,
    y: &mut [f32],
    acc: bool,
) {
    gemm_view(
        rows,
        n,
        k,
        Operand {
            data: x,
            rs: x_rs,
            cs: 1,
        },
        Operand::rows(w, n),
        y,
        acc,
    );
}

/// A dense layer `y = x Wᵀ + b` with `W` stored transposed, `[in, out]`.
#[derive(Debug, Clone)]
struct Dense {
    wt: Vec<f32>,
    bias: Option<Vec<f32>>,
    inp: usize,
    out: usize,
}

impl Dense {
    /// From a PyTorch-layout weight `[out, in]` and optional bias `[out]`.
    fn new(w: &[f32], bias: Option<Vec<f32>>, out: usize, inp: usize) -> Dense {
        let mut wt = vec![0f32; inp * out];
        for o in 0..out {
            for i in 0..inp {
                wt[i * out + o] = w[o * inp + i];
            }
        }
        Dense { wt, bias, inp, out }
    }

    /// `y [rows, out]` for `x` rows of stride `x_rs`.
    fn apply_strided(&self, x: &[f32], x_rs: usize, rows: usize, y: &mut Vec<f32>) {
        y.clear();
        match &self.bias {
            Some(b) => {
                y.reserve(rows * self.out);
                for _ in 0..rows {
                    y.extend_from_slice(b);
                }
            }
            None => y.resize(rows * self.out, 0.0),
        }
        gemm_strided(
            x,
            x_rs,
            rows,
            self.inp,
            &self.wt,
            self.out,
            y,
            self.bias.is_some(),
        );
    }

    fn apply(&self, x: &[f32], rows: usize, y: &mut Vec<f32>) {
        self.apply_strided(x, self.inp, rows, y);
    }

    fn forward(&self, x: &[f32], rows: usize) -> Vec<f32> {
        let mut y = Vec::new();
        self.apply(x, rows, &mut y);
        y
    }
}

/// `Σ f(x_i)` with 16 partial sums (one AVX-512 register; a single running sum would not
/// vectorise).
fn lane_sum(x: &[f32], f: impl Fn(f32) -> f32) -> f32 {
    let mut acc = [0f32; 16];
    let chunks = x.chunks_exact(16);
    let tail = chunks.remainder();
    for c in chunks {
        for (a, &v) in acc.iter_mut().zip(c) {
            *a += f(v);
        }
    }
    let mut total = acc.iter().sum::<f32>();
    for &v in tail {
        total += f(v);
    }
    total
}

fn relu(x: &mut [f32]) {
    for v in x {
        *v = v.max(0.0);
    }
}

fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

/// `nn.Sequential(Linear, ReLU, Linear)`.
#[derive(Debug, Clone)]
struct Mlp {
    first: Dense,
    second: Dense,
}

impl Mlp {
    fn forward(&self, x: &[f32], rows: usize) -> Vec<f32> {
        let mut h = self.first.forward(x, rows);
        relu(&mut h);
        self.second.forward(&h, rows)
    }
}

/// `torch.nn.LayerNorm` over rows of width `weight.len()`, in place, as [`LayerNorm`].
#[derive(Debug, Clone)]
struct Norm {
    weight: Vec<f32>,
    bias: Vec<f32>,
}

impl Norm {
    fn apply(&self, x: &mut [f32]) {
        let d = self.weight.len();
        // `x · (1/d)` as candle's `tensor / d` (an affine product), for the same rounding.
        let inv_d = (1.0 / d as f64) as f32;
        let eps = LayerNorm::EPS as f32;
        for row in x.chunks_exact_mut(d) {
            let mean = lane_sum(row, |v| v) * inv_d;
            for v in row.iter_mut() {
                *v -= mean;
            }
            let denom = (lane_sum(row, |v| v * v) * inv_d + eps).sqrt();
            for ((v, w), b) in row.iter_mut().zip(&self.weight).zip(&self.bias) {
                *v = (*v / denom) * w + b;
            }
        }
    }
}

/// `torch.nn.MultiheadAttention` with the masking of [`crate::MultiHeadAttention`].
#[derive(Debug, Clone)]
struct Attention {
    /// Fused `d → 3d` (`q | k | v`) for self-attention.
    qkv: Dense,
    /// `d → d` for the query of cross-attention.
    q: Dense,
    /// `d → 2d` (`k | v`) for the keys of cross-attention.
    kv: Dense,
    out: Dense,
    d: usize,
    heads: usize,
}

impl Attention {
    /// Scaled dot-product attention of `lq` queries over `lk` keys, all keys valid (callers
    /// pass only the valid ones), heads merged into `merged [lq, d]` (before `out_proj`).
    /// `q`, `k`, `v` are rows with strides `qs`, `ks`, `vs` (so fused buffers need no copy).
    #[allow(clippy::too_many_arguments)]
    fn attend(
        &self,
        q: &[f32],
        qs: usize,
        lq: usize,
        k: &[f32],
        v: &[f32],
        kvs: usize,
        lk: usize,
        merged: &mut [f32],
        scores: &mut Vec<f32>,
    ) {
        let d = self.d;
        let dh = d / self.heads;
        let scale = (1.0 / (dh as f64).sqrt()) as f32;
        // Per head, the keys transposed to `[d_h, L_k]` so that a query's scores accumulate
        // over `c` with all keys in one vector (the same order per score as a plain dot).
        scores.clear();
        scores.resize(lk * (dh + 1) + dh, 0.0);
        let (kt, rest) = scores.split_at_mut(dh * lk);
        let (row, qs_buf) = rest.split_at_mut(lk);
        for h in 0..self.heads {
            let c0 = h * dh;
            for j in 0..lk {
                for c in 0..dh {
                    kt[c * lk + j] = k[j * kvs + c0 + c];
                }
            }
            for i in 0..lq {
                for (qv, &x) in qs_buf.iter_mut().zip(&q[i * qs + c0..i * qs + c0 + dh]) {
                    *qv = x * scale;
                }
                row.fill(0.0);
                for (c, &qc) in qs_buf.iter().enumerate() {
                    for (s, &kv) in row.iter_mut().zip(&kt[c * lk..(c + 1) * lk]) {
                        *s += qc * kv;
                    }
                }
                let max = row.iter().copied().fold(f32::NEG_INFINITY, f32::max);
                let mut sum = 0f32;
                for s in row.iter_mut() {
                    *s = (*s - max).exp();
                    sum += *s;
                }
                let out = &mut merged[i * d + c0..i * d + c0 + dh];
                out.fill(0.0);
                for (j, s) in row.iter().enumerate() {
                    let w = s / sum;
                    let vj = &v[j * kvs + c0..j * kvs + c0 + dh];
                    for (o, x) in out.iter_mut().zip(vj) {
                        *o += w * x;
                    }
                }
            }
        }
    }
}

impl Attention {
    /// Self-attention within each run `starts[k]..starts[k + 1]` of rows of the fused
    /// projection `qkv [R, 3d]` (each run one sequence, every key valid), heads merged into
    /// `merged [R, d]`; empty runs are left as they are.
    fn attend_runs(
        &self,
        qkv: &[f32],
        starts: &[usize],
        merged: &mut [f32],
        scores: &mut Vec<f32>,
    ) {
        let d = self.d;
        for w in starts.windows(2) {
            let (o, len) = (w[0], w[1] - w[0]);
            if len == 0 {
                continue;
            }
            let q = &qkv[o * 3 * d..];
            self.attend(
                q,
                3 * d,
                len,
                &q[d..],
                &q[2 * d..],
                3 * d,
                len,
                &mut merged[o * d..(o + len) * d],
                scores,
            );
        }
    }
}

/// The mean of each run `starts[k]..starts[k + 1]` of the rows of `v [R, d]`, `[runs, d]`
/// (zeros for an empty run).
fn run_means(v: &[f32], starts: &[usize], d: usize) -> Vec<f32> {
    let runs = starts.len().saturating_sub(1);
    let mut out = vec![0f32; runs * d];
    for (k, w) in starts.windows(2).enumerate() {
        let (o, len) = (w[0], w[1] - w[0]);
        let dst = &mut out[k * d..(k + 1) * d];
        for r in o..o + len {
            for (acc, x) in dst.iter_mut().zip(&v[r * d..(r + 1) * d]) {
                *acc += x;
            }
        }
        let count = (len as f32).max(1.0);
        for acc in dst.iter_mut() {
            *acc /= count;
        }
    }
    out
}

/// One `torch.nn.TransformerEncoderLayer` (post-norm, ReLU).
#[derive(Debug, Clone)]
struct EncoderLayer {
    attn: Attention,
    linear1: Dense,
    linear2: Dense,
    norm1: Norm,
    norm2: Norm,
}

#[derive(Debug, Clone)]
struct Encoder {
    input_proj: Dense,
    pos: Vec<f32>,
    class: Vec<f32>,
    layers: Vec<EncoderLayer>,
}

#[derive(Debug, Clone)]
struct Forming {
    clustering: FastClustering,
    pi: Option<(Mlp, Mlp)>,
}

/// How `C` is computed ([`ClusteringMode`]).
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

#[derive(Debug, Clone)]
struct PoolLayer {
    lambda: Mlp,
    personality: Mlp,
    intention: Mlp,
    willingness: Mlp,
    vertex: Mlp,
    norm: Option<Norm>,
}

#[derive(Debug, Clone)]
enum Interaction {
    Hypergraph {
        forming: Box<Forming>,
        pooling: Vec<PoolLayer>,
        /// [`Readout::TargetRelative`]'s `relative.attn` and `relative.geometry`.
        relative: Option<Box<(Attention, Mlp)>>,
    },
    Pairwise(Vec<(Attention, Norm)>),
}

#[derive(Debug, Clone)]
struct LaneLayer {
    linear: Dense,
    norm: Norm,
}

#[derive(Debug, Clone)]
struct Predictor {
    /// Every generator's `fc1` side by side: `2d → K·d`.
    fc1: Dense,
    fc2: Vec<Dense>,
    head: Vec<Dense>,
}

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

/// Everything the fast forward pass computes (flat row-major buffers, see the module docs).
#[derive(Debug, Clone)]
pub struct FastOutput {
    /// `B`.
    pub batch: usize,
    /// `K`.
    pub modes: usize,
    /// `t_f`.
    pub horizon: usize,
    /// `loc [B, K, t_f, 2]`, target frame.
    pub loc: Vec<f32>,
    /// `scale [B, K, t_f, 2]`, target frame.
    pub scale: Vec<f32>,
    /// `logits [B, K]`.
    pub logits: Vec<f32>,
    /// `probs [B, K]`.
    pub probs: Vec<f32>,
    /// `F_a [B, N, d]`.
    pub agent_features: Vec<f32>,
    /// `F_i [B, d]`.
    pub interaction: Vec<f32>,
    /// `F_c [B, d]`.
    pub context: Vec<f32>,
    /// One per sample; empty under ablation C.
    pub hypergraphs: Vec<FastHypergraph>,
}

/// The inference fast path of a NEST model (see the module docs).
#[derive(Debug, Clone)]
pub struct FastNest {
    config: NestConfig,
    encoder: Encoder,
    interaction: Interaction,
    lanes: Option<(Vec<LaneLayer>, Attention)>,
    predictor: Predictor,
    eval_seed: u64,
}

/// Reads named tensors as f32 vectors of a given shape.
struct Weights<'a> {
    get: &'a dyn Fn(&str) -> Option<Tensor>,
}

impl Weights<'_> {
    fn vec(&self, name: &str, shape: &[usize]) -> Result<Vec<f32>> {
        let t = (self.get)(name).ok_or_else(|| ModelError::CheckpointMismatch {
            missing: vec![name.to_string()],
            unexpected: Vec::new(),
            mismatched: Vec::new(),
        })?;
        if t.dims() != shape {
            return Err(ModelError::CheckpointMismatch {
                missing: Vec::new(),
                unexpected: Vec::new(),
                mismatched: vec![format!("{name}: {:?}, expected {shape:?}", t.dims())],
            });
        }
        Ok(t.to_dtype(DType::F32)?.flatten_all()?.to_vec1::<f32>()?)
    }

    fn dense(&self, prefix: &str, inp: usize, out: usize, bias: bool) -> Result<Dense> {
        let w = self.vec(&format!("{prefix}.weight"), &[out, inp])?;
        let b = if bias {
            Some(self.vec(&format!("{prefix}.bias"), &[out])?)
        } else {
            None
        };
        Ok(Dense::new(&w, b, out, inp))
    }

    fn mlp(&self, prefix: &str, i: usize, h: usize, o: usize, out_bias: bool) -> Result<Mlp> {
        Ok(Mlp {
            first: self.dense(&format!("{prefix}.0"), i, h, true)?,
            second: self.dense(&format!("{prefix}.2"), h, o, out_bias)?,
        })
    }

    fn norm(&self, prefix: &str, d: usize) -> Result<Norm> {
        Ok(Norm {
            weight: self.vec(&format!("{prefix}.weight"), &[d])?,
            bias: self.vec(&format!("{prefix}.bias"), &[d])?,
        })
    }

    fn attention(&self, prefix: &str, d: usize, heads: usize) -> Result<Attention> {
        let w = self.vec(&format!("{prefix}.in_proj_weight"), &[3 * d, d])?;
        let b = self.vec(&format!("{prefix}.in_proj_bias"), &[3 * d])?;
        Ok(Attention {
            qkv: Dense::new(&w, Some(b.clone()), 3 * d, d),
            q: Dense::new(&w[..d * d], Some(b[..d].to_vec()), d, d),
            kv: Dense::new(&w[d * d..], Some(b[d..].to_vec()), 2 * d, d),
            out: self.dense(&format!("{prefix}.out_proj"), d, d, true)?,
            d,
            heads,
        })
    }
}

impl FastNest {
    /// The fast path of the model stored in `ckpt`.
    ///
    /// # Errors
    /// [`ModelError::Config`] for an invalid configuration; [`ModelError::CheckpointMismatch`]
    /// for a missing or misshapen tensor.
    pub fn from_checkpoint(ckpt: &crate::Checkpoint) -> Result<FastNest> {
        FastNest::from_fn(&ckpt.config, &|name| ckpt.get(name).cloned())
    }

    /// The fast path of the model whose variables are in `varmap` (for example during
    /// training, to validate quickly), as they are now.
    ///
    /// # Errors
    /// As [`FastNest::from_checkpoint`].
    pub fn from_varmap(config: &NestConfig, varmap: &VarMap) -> Result<FastNest> {
        let data = varmap
            .data()
            .lock()
            .map_err(|_| ModelError::Train("the variable map's lock is poisoned".into()))?;
        let tensors: std::collections::HashMap<String, Tensor> = data
            .iter()
            .map(|(k, v)| (k.clone(), v.as_tensor().clone()))
            .collect();
        drop(data);
        FastNest::from_fn(config, &|name| tensors.get(name).cloned())
    }

    /// The fast path from any lookup of the model's tensors by their `state_dict` names.
    ///
    /// # Errors
    /// As [`FastNest::from_checkpoint`].
    pub fn from_fn(config: &NestConfig, get: &dyn Fn(&str) -> Option<Tensor>) -> Result<FastNest> {
        config.validate()?;
        let w = Weights { get };
        let (d, heads, s) = (config.hidden, config.heads, config.hyperedges);
        let feats = crate::encoder::AGENT_FEATURES;
        let classes = nest_data::AgentClass::ALL.len();
        let encoder = Encoder {
            input_proj: w.dense("agent_encoder.input_proj", feats, d, true)?,
            pos: w.vec("agent_encoder.pos_embedding.weight", &[config.t_h, d])?,
            class: w.vec("agent_encoder.class_embedding.weight", &[classes, d])?,
            layers: (0..config.encoder_layers)
                .map(|i| {
                    let p = format!("agent_encoder.layers.{i}");
                    Ok(EncoderLayer {
                        attn: w.attention(&format!("{p}.self_attn"), d, heads)?,
                        linear1: w.dense(&format!("{p}.linear1"), d, config.ffn_hidden, true)?,
                        linear2: w.dense(&format!("{p}.linear2"), config.ffn_hidden, d, true)?,
                        norm1: w.norm(&format!("{p}.norm1"), d)?,
                        norm2: w.norm(&format!("{p}.norm2"), d)?,
                    })
                })
                .collect::<Result<Vec<_>>>()?,
        };
        let interaction = if config.ablation.uses_hypergraph() {
            let clustering = match config.clustering {
                Clustering::Prototypes { score } => {
                    let prototypes = w.vec("forming.prototypes", &[s, d])?;
                    let proto_attn = w.attention("forming.proto_attn", d, heads)?;
                    let proto_q = proto_attn.q.forward(&prototypes, s);
                    FastClustering::Prototypes(Box::new(Prototypes {
                        prototypes,
                        proto_attn,
                        proto_q,
                        w_q: w.dense("forming.w_q", d, d, true)?,
                        w_k: w.dense("forming.w_k", d, d, true)?,
                        score,
                        inv_temperature: match score {
                            ClusteringScore::Cosine { temperature }
                            | ClusteringScore::CentredCosine { temperature } => {
                                (1.0 / temperature) as f32
                            }
                            ClusteringScore::SigmoidDot => 1.0,
                        },
                    }))
                }
                Clustering::Anchored { sigma } => FastClustering::Anchored {
                    w_c: w.dense("forming.w_c", d, d, true)?,
                    sigma,
                },
            };
            let alpha_in = crate::forming::alpha_inputs(config.alpha_context, s);
            let pi = if config.ablation.uses_neuromodulator() {
                Some((
                    w.mlp("forming.pi_alpha", alpha_in, d, 1, true)?,
                    w.mlp("forming.pi_beta", d, d, 1, true)?,
                ))
            } else {
                None
            };
            let k = config.modes;
            let pooling = (0..config.pooling_iterations)
                .map(|h| {
                    let p = format!("pooling.layers.{h}");
                    Ok(PoolLayer {
                        lambda: w.mlp(&format!("{p}.lambda"), d, d, 1, false)?,
                        personality: w.mlp(&format!("{p}.personality"), d, d, d, true)?,
                        intention: w.mlp(&format!("{p}.intention"), d, d, k, true)?,
                        willingness: w.mlp(&format!("{p}.willingness"), d, d, k, true)?,
                        vertex: w.mlp(&format!("{p}.vertex"), 2 * d, d, d, true)?,
                        norm: match config.vertex_update {
                            VertexUpdate::Mlp => None,
                            VertexUpdate::Residual => Some(w.norm(&format!("{p}.norm"), d)?),
                        },
                    })
                })
                .collect::<Result<Vec<_>>>()?;
            let relative = if config.readout == Readout::TargetRelative {
                Some(Box::new((
                    w.attention("relative.attn", d, heads)?,
                    w.mlp("relative.geometry", 4, d, d, true)?,
                )))
            } else {
                None
            };
            Interaction::Hypergraph {
                forming: Box::new(Forming { clustering, pi }),
                pooling,
                relative,
            }
        } else {
            Interaction::Pairwise(
                (0..PAIRWISE_LAYERS)
                    .map(|i| {
                        let p = format!("pairwise.layers.{i}");
                        Ok((
                            w.attention(&format!("{p}.attn"), d, heads)?,
                            w.norm(&format!("{p}.norm"), d)?,
                        ))
                    })
                    .collect::<Result<Vec<_>>>()?,
            )
        };
        let lanes = if config.ablation.uses_context_fusion() {
            let last = config.lane_layers - 1;
            let layers = (0..config.lane_layers)
                .map(|i| {
                    let inp = if i == 0 {
                        nest_data::batch::LANE_FEATURES
                    } else {
                        d
                    };
                    let out = if i == last { d } else { d / 2 };
                    Ok(LaneLayer {
                        linear: w.dense(
                            &format!("lane_encoder.layers.{i}.linear"),
                            inp,
                            out,
                            true,
                        )?,
                        norm: w.norm(&format!("lane_encoder.layers.{i}.norm"), out)?,
                    })
                })
                .collect::<Result<Vec<_>>>()?;
            Some((layers, w.attention("context_fusion.attn", d, heads)?))
        } else {
            None
        };
        let kk = config.predictor_modes();
        let head_out = 4 * config.t_f + 1;
        let mut fc1_w = Vec::with_capacity(kk * d * 2 * d);
        let mut fc1_b = Vec::with_capacity(kk * d);
        let mut fc2 = Vec::with_capacity(kk);
        let mut head = Vec::with_capacity(kk);
        for g in 0..kk {
            let p = format!("predictor.generators.{g}");
            fc1_w.extend(w.vec(&format!("{p}.fc1.weight"), &[d, 2 * d])?);
            fc1_b.extend(w.vec(&format!("{p}.fc1.bias"), &[d])?);
            fc2.push(w.dense(&format!("{p}.fc2"), d, d, true)?);
            head.push(w.dense(&format!("{p}.head"), d, head_out, true)?);
        }
        Ok(FastNest {
            config: config.clone(),
            encoder,
            interaction,
            lanes,
            predictor: Predictor {
                fc1: Dense::new(&fc1_w, Some(fc1_b), kk * d, 2 * d),
                fc2,
                head,
            },
            eval_seed: crate::model::DEFAULT_EVAL_SEED,
        })
    }

    /// The same fast path with another evaluation seed (the `η` draws).
    pub fn with_eval_seed(mut self, seed: u64) -> Self {
        self.eval_seed = seed;
        self
    }

    /// The configuration.
    pub fn config(&self) -> &NestConfig {
        &self.config
    }

    /// Predicted modes `K`.
    pub fn modes(&self) -> usize {
        self.config.predictor_modes()
    }

    /// The evaluation forward pass (see the module docs).
    ///
    /// # Shapes
    /// `batch.agents [B, N, t_h, 8]` → [`FastOutput`].
    ///
    /// # Errors
    /// [`ModelError::Shape`] when the batch disagrees with the configuration;
    /// [`ModelError::Candle`] when its tensors cannot be read.
    pub fn forward(&self, batch: &Batch) -> Result<FastOutput> {
        let view = View::new(batch, &self.config)?;
        let d = self.config.hidden;
        let threads = rayon::current_num_threads().max(1);

        // Phase 1: the encoder over chunks of agents balanced by observed steps.
        let rows: Vec<usize> = (0..view.b * view.n).filter(|&r| view.valid[r]).collect();
        let weight: Vec<usize> = rows.iter().map(|&r| view.observed(r).max(1)).collect();
        // At least one chunk per thread, and none much above 1024 tokens (its `[T, 3d]`
        // activations then stay in a core's L2 cache).
        let total: usize = weight.iter().sum();
        let parts = threads.max(total.div_ceil(1024));
        let chunks = balanced(&weight, parts, 64);
        let encoded: Vec<Vec<f32>> = chunks
            .par_iter()
            .map(|range| self.encode(&view, &rows[range.clone()]))
            .collect();
        let mut fa = vec![0f32; view.b * view.n * d];
        for (range, out) in chunks.iter().zip(&encoded) {
            for (slot, &r) in rows[range.clone()].iter().enumerate() {
                fa[r * d..(r + 1) * d].copy_from_slice(&out[slot * d..(slot + 1) * d]);
            }
        }

        // Phase 2: everything after the encoder, over chunks of samples.
        let weight: Vec<usize> = (0..view.b).map(|b| view.count(b).max(1)).collect();
        let chunks = balanced(&weight, threads, 16);
        let parts: Vec<Chunk> = chunks
            .par_iter()
            .map(|range| self.samples(&view, &fa, range.clone(), batch))
            .collect::<Result<Vec<_>>>()?;
        let mut out = FastOutput {
            batch: view.b,
            modes: self.modes(),
            horizon: self.config.t_f,
            loc: Vec::new(),
            scale: Vec::new(),
            logits: Vec::new(),
            probs: Vec::new(),
            agent_features: fa,
            interaction: Vec::new(),
            context: Vec::new(),
            hypergraphs: Vec::new(),
        };
        for p in parts {
            out.loc.extend(p.loc);
            out.scale.extend(p.scale);
            out.logits.extend(p.logits);
            out.probs.extend(p.probs);
            out.interaction.extend(p.interaction);
            out.context.extend(p.context);
            out.hypergraphs.extend(p.hypergraphs);
        }
        Ok(out)
    }

    /// `F_a` rows of the agent rows `rows` (global `b·N + i`), `[rows, d]`.
    fn encode(&self, view: &View, rows: &[usize]) -> Vec<f32> {
        let (d, th, f) = (self.config.hidden, view.th, crate::encoder::AGENT_FEATURES);
        let enc = &self.encoder;
        ENCODER_BUFFERS.with(|cell| {
            let mut guard = cell.borrow_mut();
            let EncoderBuffers {
                starts,
                x,
                steps,
                classes,
                h,
                qkv,
                merged,
                a,
                ff,
                ff2,
                scores,
            } = &mut *guard;
            // Observed tokens only, each agent's a contiguous run.
            starts.clear();
            x.clear();
            steps.clear();
            classes.clear();
            for &r in rows {
                starts.push(steps.len());
                for t in 0..th {
                    if view.mask[r * th + t] > 0.5 {
                        let step = &view.agents[(r * th + t) * f..(r * th + t + 1) * f];
                        x.extend_from_slice(step);
                        steps.push(t);
                        classes.push(view.class[r] as usize);
                    }
                }
            }
            starts.push(steps.len());
            let tokens = steps.len();
            enc.input_proj.apply(x, tokens, h);
            for (tok, row) in h.chunks_exact_mut(d).enumerate() {
                let pos = &enc.pos[steps[tok] * d..(steps[tok] + 1) * d];
                let class = &enc.class[classes[tok] * d..(classes[tok] + 1) * d];
                for ((v, p), c) in row.iter_mut().zip(pos).zip(class) {
                    *v = (*v + p) + c;
                }
            }
            merged.clear();
            merged.resize(tokens * d, 0.0);
            for layer in &enc.layers {
                layer.attn.qkv.apply(h, tokens, qkv);
                layer.attn.attend_runs(qkv, starts, merged, scores);
                layer.attn.out.apply(merged, tokens, a);
                for (v, x) in h.iter_mut().zip(a.iter()) {
                    *v += x;
                }
                layer.norm1.apply(h);
                layer.linear1.apply(h, tokens, ff);
                relu(ff);
                layer.linear2.apply(ff, tokens, ff2);
                for (v, x) in h.iter_mut().zip(ff2.iter()) {
                    *v += x;
                }
                layer.norm2.apply(h);
            }
            // Masked mean over the observed steps (zeros for an agent without one).
            run_means(h, starts, d)
        })
    }

    /// Phase 2 for the samples `range` of the batch.
    fn samples(
        &self,
        view: &View,
        fa: &[f32],
        range: std::ops::Range<usize>,
        batch: &Batch,
    ) -> Result<Chunk> {
        let cfg = &self.config;
        let (d, n) = (cfg.hidden, view.n);
        let samples: Vec<usize> = range.collect();
        let bc = samples.len();
        // The valid agents of the chunk's samples, `[R, d]`, and each sample's run of them.
        let mut starts = Vec::with_capacity(bc + 1);
        let mut members = Vec::new(); // padded index i of each row
        let mut v0 = Vec::new();
        for &b in &samples {
            starts.push(members.len());
            for i in 0..n {
                if view.valid[b * n + i] {
                    members.push(i);
                    v0.extend_from_slice(&fa[(b * n + i) * d..(b * n + i + 1) * d]);
                }
            }
        }
        starts.push(members.len());

        let mut hypergraphs = Vec::new();
        let interaction: Vec<f32> = match &self.interaction {
            Interaction::Hypergraph {
                forming,
                pooling,
                relative,
            } => {
                let (graphs, entries) =
                    self.form(forming, view, &samples, &starts, &members, &v0, batch)?;
                hypergraphs = graphs;
                match relative {
                    None => self.pool(pooling, &samples, &starts, &members, v0, &entries),
                    Some(rel) => {
                        let (attn, geometry) = &**rel;
                        let mut fi =
                            self.pool(pooling, &samples, &starts, &members, v0.clone(), &entries);
                        Self::relative(
                            attn, geometry, view, &samples, &starts, &members, &v0, &entries,
                            &mut fi,
                        );
                        fi
                    }
                }
            }
            Interaction::Pairwise(layers) => self.pairwise(layers, &starts, v0, bc),
        };

        // Context fusion with the lanes of the chunk's samples.
        let context = match (&self.lanes, view.lanes.as_ref()) {
            (Some((layers, attn)), Some(lanes)) => {
                self.fuse(layers, attn, lanes, &samples, &interaction)
            }
            _ => interaction.clone(),
        };

        // Predictor on [F_c, F_{a,0}].
        let mut x = Vec::with_capacity(bc * 2 * d);
        for (slot, &b) in samples.iter().enumerate() {
            x.extend_from_slice(&context[slot * d..(slot + 1) * d]);
            x.extend_from_slice(&fa[b * n * d..(b * n + 1) * d]);
        }
        let kk = cfg.predictor_modes();
        let tf = cfg.t_f;
        let head_out = 4 * tf + 1;
        let mut h1 = self.predictor.fc1.forward(&x, bc);
        relu(&mut h1);
        let mut raw = vec![0f32; bc * kk * head_out]; // [Bc, K, 4 t_f + 1]
        let (mut h2, mut o) = (Vec::new(), Vec::new());
        for g in 0..kk {
            self.predictor.fc2[g].apply_strided(&h1[g * d..], kk * d, bc, &mut h2);
            relu(&mut h2);
            self.predictor.head[g].apply(&h2, bc, &mut o);
            for slot in 0..bc {
                raw[(slot * kk + g) * head_out..(slot * kk + g + 1) * head_out]
                    .copy_from_slice(&o[slot * head_out..(slot + 1) * head_out]);
            }
        }
        let min_scale = cfg.min_scale as f32;
        let dt2 = view.dt * view.dt;
        let mut loc = vec![0f32; bc * kk * tf * 2];
        let mut scale = vec![0f32; bc * kk * tf * 2];
        let mut logits = vec![0f32; bc * kk];
        let mut probs = vec![0f32; bc * kk];
        for (slot, &b) in samples.iter().enumerate() {
            // The target's last-step velocity for the CV prior.
            let base =
                (b * n * view.th + view.th.saturating_sub(1)) * crate::encoder::AGENT_FEATURES;
            let v = [
                view.agents[base + nest_data::sample::FEAT_VX],
                view.agents[base + nest_data::sample::FEAT_VX + 1],
            ];
            for g in 0..kk {
                let out = &raw[(slot * kk + g) * head_out..(slot * kk + g + 1) * head_out];
                let l = &mut loc[(slot * kk + g) * tf * 2..(slot * kk + g + 1) * tf * 2];
                match cfg.decoder {
                    Decoder::Kinematic => {
                        for t in 0..tf {
                            for c in 0..2 {
                                let mut acc = 0f32;
                                for w in 0..=t {
                                    let m = ((t - w + 1) as f64 * dt2) as f32;
                                    acc += m * out[w * 2 + c];
                                }
                                l[t * 2 + c] = acc;
                            }
                        }
                    }
                    Decoder::Offsets => l.copy_from_slice(&out[..2 * tf]),
                }
                if cfg.cv_prior {
                    for t in 0..tf {
                        let step = ((t + 1) as f64 * view.dt) as f32;
                        l[t * 2] += v[0] * step;
                        l[t * 2 + 1] += v[1] * step;
                    }
                }
                let sc = &mut scale[(slot * kk + g) * tf * 2..(slot * kk + g + 1) * tf * 2];
                for (s, &r) in sc.iter_mut().zip(&out[2 * tf..4 * tf]) {
                    *s = (r.max(0.0) + ((-r.abs()).exp() + 1.0).ln()) + min_scale;
                }
                logits[slot * kk + g] = out[4 * tf];
            }
            let lg = &logits[slot * kk..(slot + 1) * kk];
            let max = lg.iter().copied().fold(f32::NEG_INFINITY, f32::max);
            let pr = &mut probs[slot * kk..(slot + 1) * kk];
            let mut sum = 0f32;
            for (p, &z) in pr.iter_mut().zip(lg) {
                *p = (z - max).exp();
                sum += *p;
            }
            for p in pr.iter_mut() {
                *p /= sum;
            }
        }
        Ok(Chunk {
            loc,
            scale,
            logits,
            probs,
            interaction,
            context,
            hypergraphs,
        })
    }

    /// `C`, `α`, `β`, `η` and the hard `E` of each sample of the chunk; returns the per-sample
    /// hypergraphs and, per sample, its memberships as `(row, hyperedge)` in vertex-major order
    /// (`row` indexes the chunk's `[R, d]` rows).
    #[allow(clippy::too_many_arguments, clippy::type_complexity)]
    fn form(
        &self,
        f: &Forming,
        view: &View,
        samples: &[usize],
        starts: &[usize],
        members: &[usize],
        v0: &[f32],
        batch: &Batch,
    ) -> Result<(Vec<FastHypergraph>, Vec<Vec<(usize, usize)>>)> {
        let cfg = &self.config;
        let (d, s, n) = (cfg.hidden, cfg.hyperedges, view.n);
        let bc = samples.len();
        let rows = members.len();
        let c = match &f.clustering {
            FastClustering::Prototypes(p) => Self::prototype_c(p, v0, bc, starts, d, s),
            FastClustering::Anchored { w_c, sigma } => {
                Self::anchored_c(w_c, *sigma, view, samples, starts, members, v0, d, s)
            }
        };
        // α, β [R].
        let small_world = cfg.ablation.uses_small_world();
        let (alpha, beta): (Vec<f32>, Vec<f32>) = match &f.pi {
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
                .then(|| EtaKey::from_name(self.eval_seed, &batch.sample_ids[b]).draws(n * s));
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

    /// `C [R, s]` of the prototype clustering (`C_ij = σ(score(W_q F_a,i, W_k P_j))`, with the
    /// scene-adaptive prototypes `P = P0 + Attn(P0, F_a, F_a)` of each sample).
    fn prototype_c(
        p: &Prototypes,
        v0: &[f32],
        bc: usize,
        starts: &[usize],
        d: usize,
        s: usize,
    ) -> Vec<f32> {
        let rows = starts[bc];
        // Scene-adaptive prototypes P = P0 + Attn(P0, F_a, F_a) per sample.
        let kv = p.proto_attn.kv.forward(v0, rows);
        let mut merged = vec![0f32; bc * s * d];
        let mut scores = Vec::new();
        for slot in 0..bc {
            let (o, len) = (starts[slot], starts[slot + 1] - starts[slot]);
            if len == 0 {
                continue;
            }
            p.proto_attn.attend(
                &p.proto_q,
                d,
                s,
                &kv[o * 2 * d..],
                &kv[o * 2 * d + d..],
                2 * d,
                len,
                &mut merged[slot * s * d..(slot + 1) * s * d],
                &mut scores,
            );
        }
        let attn = p.proto_attn.out.forward(&merged, bc * s);
        let mut pr = vec![0f32; bc * s * d];
        for slot in 0..bc {
            let any = starts[slot + 1] > starts[slot];
            for k in 0..s * d {
                let a = if any { attn[slot * s * d + k] } else { 0.0 };
                pr[slot * s * d + k] = p.prototypes[k] + a;
            }
        }
        let keys = p.w_k.forward(&pr, bc * s); // [Bc·s, d]
        let mut q = p.w_q.forward(v0, rows); // [R, d]
        // C [R, s].
        let mut c = vec![0f32; rows * s];
        let unit = |x: &mut [f32]| {
            let norm = (x.iter().map(|v| v * v).sum::<f32>() + 1e-12).sqrt();
            for v in x.iter_mut() {
                *v /= norm;
            }
        };
        let inv_sqrt_d = (1.0 / (d as f64).sqrt()) as f32;
        let mut keys_n = keys.clone();
        if !matches!(p.score, ClusteringScore::SigmoidDot) {
            for row in keys_n.chunks_exact_mut(d) {
                unit(row);
            }
        }
        for slot in 0..bc {
            let (o, len) = (starts[slot], starts[slot + 1] - starts[slot]);
            if matches!(p.score, ClusteringScore::CentredCosine { .. }) && len > 0 {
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
                if !matches!(p.score, ClusteringScore::SigmoidDot) {
                    unit(qr);
                }
                for j in 0..s {
                    let kj = &keys_n[(slot * s + j) * d..(slot * s + j + 1) * d];
                    let dot: f32 = qr.iter().zip(kj).map(|(a, b)| a * b).sum();
                    c[r * s + j] = match p.score {
                        ClusteringScore::SigmoidDot => sigmoid(dot * inv_sqrt_d),
                        _ => sigmoid(dot * p.inv_temperature),
                    };
                }
            }
        }
        c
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
        let (n, th) = (view.n, view.th);
        let mut z = w_c.forward(v0, rows); // [R, d]
        for row in z.chunks_exact_mut(d) {
            let norm = (row.iter().map(|v| v * v).sum::<f32>() + 1e-12).sqrt();
            for v in row.iter_mut() {
                *v /= norm;
            }
        }
        let inv_two_sigma2 = (1.0 / (-2.0 * sigma * sigma)) as f32;
        let mut c = vec![0f32; rows * s];
        let mut anchor_row = Vec::new();
        let mut order = Vec::new();
        for (slot, &b) in samples.iter().enumerate() {
            let (o, len) = (starts[slot], starts[slot + 1] - starts[slot]);
            let pos = |r: usize| {
                let base = ((b * n + members[r]) * th + th - 1) * crate::encoder::AGENT_FEATURES;
                (view.agents[base], view.agents[base + 1])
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

    /// Hypergraph pooling of the chunk; returns `F_i [Bc, d]`.
    fn pool(
        &self,
        layers: &[PoolLayer],
        samples: &[usize],
        starts: &[usize],
        members: &[usize],
        mut v: Vec<f32>,
        entries: &[Vec<(usize, usize)>],
    ) -> Vec<f32> {
        let cfg = &self.config;
        let (d, s, kk) = (cfg.hidden, cfg.hyperedges, cfg.modes);
        let bc = samples.len();
        let rows = members.len();
        let inv_tau = (1.0 / cfg.tau) as f32;
        let mut ia = vec![0f32; bc * s * d];
        let mut agg = vec![0f32; rows * d];
        let mut cat = vec![0f32; rows * 2 * d];
        for layer in layers {
            let score = layer.lambda.forward(&v, rows); // [R, 1]
            ia.fill(0.0);
            for (slot, list) in entries.iter().enumerate() {
                let mut max = vec![f32::NEG_INFINITY; s];
                for &(r, j) in list {
                    max[j] = max[j].max(score[r]);
                }
                let mut denom = vec![0f32; s];
                for &(r, j) in list {
                    denom[j] += (score[r] - max[j]).exp();
                }
                for &(r, j) in list {
                    let lambda = (score[r] - max[j]).exp() / denom[j];
                    let dst = &mut ia[(slot * s + j) * d..(slot * s + j + 1) * d];
                    for (a, x) in dst.iter_mut().zip(&v[r * d..(r + 1) * d]) {
                        *a += lambda * x;
                    }
                }
            }
            let m = bc * s;
            let ip = layer.personality.forward(&ia, m);
            let il = layer.intention.forward(&ia, m);
            let iw = layer.willingness.forward(&ia, m);
            let mut fg = ip;
            for e in 0..m {
                let logits = &il[e * kk..(e + 1) * kk];
                let max = logits
                    .iter()
                    .map(|z| z * inv_tau)
                    .fold(f32::NEG_INFINITY, f32::max);
                let mut sum = 0f32;
                let ex: Vec<f32> = logits
                    .iter()
                    .map(|z| {
                        let x = (z * inv_tau - max).exp();
                        sum += x;
                        x
                    })
                    .collect();
                let g: f32 = ex
                    .iter()
                    .zip(&iw[e * kk..(e + 1) * kk])
                    .map(|(x, w)| (x / sum) * w)
                    .sum();
                for x in &mut fg[e * d..(e + 1) * d] {
                    *x *= g;
                }
            }
            agg.fill(0.0);
            for (slot, list) in entries.iter().enumerate() {
                for &(r, j) in list {
                    let src = &fg[(slot * s + j) * d..(slot * s + j + 1) * d];
                    for (a, x) in agg[r * d..(r + 1) * d].iter_mut().zip(src) {
                        *a += x;
                    }
                }
            }
            for r in 0..rows {
                cat[r * 2 * d..r * 2 * d + d].copy_from_slice(&v[r * d..(r + 1) * d]);
                cat[r * 2 * d + d..(r + 1) * 2 * d].copy_from_slice(&agg[r * d..(r + 1) * d]);
            }
            let update = layer.vertex.forward(&cat, rows);
            match &layer.norm {
                None => v = update,
                Some(norm) => {
                    for (x, u) in v.iter_mut().zip(&update) {
                        *x += u;
                    }
                    norm.apply(&mut v);
                }
            }
        }
        match cfg.readout {
            Readout::Mean => run_means(&v, &starts[..=bc], d),
            Readout::Target | Readout::TargetRelative => {
                let mut fi = vec![0f32; bc * d];
                for slot in 0..bc {
                    let o = starts[slot];
                    if starts[slot + 1] > o && members[o] == 0 {
                        fi[slot * d..(slot + 1) * d].copy_from_slice(&v[o * d..(o + 1) * d]);
                    }
                }
                fi
            }
        }
    }

    /// [`Readout::TargetRelative`] on the chunk, in place: `F_i ← V_0 + MHA(V_0, K, K)` over
    /// the target's co-members (rows in agent order), `K_j = F_a,j + G(r_j)`, as
    /// [`crate::readout::RelativeReadout`] computes it. `fi [Bc, d]` holds `V_0` on entry (zeros
    /// for a sample without its target, which is left as it is).
    #[allow(clippy::too_many_arguments)]
    fn relative(
        attn: &Attention,
        geometry: &Mlp,
        view: &View,
        samples: &[usize],
        starts: &[usize],
        members: &[usize],
        v0: &[f32],
        entries: &[Vec<(usize, usize)>],
        fi: &mut [f32],
    ) {
        let d = attn.d;
        let (n, th) = (view.n, view.th);
        let feats = crate::encoder::AGENT_FEATURES;
        let scale = crate::readout::RELATIVE_SCALE;
        let mut scores = Vec::new();
        let mut merged = vec![0f32; d];
        for (slot, &b) in samples.iter().enumerate() {
            let o = starts[slot];
            if starts[slot + 1] == o || members[o] != 0 {
                continue;
            }
            let mine: Vec<usize> = entries[slot]
                .iter()
                .filter(|&&(r, _)| r == o)
                .map(|&(_, j)| j)
                .collect();
            let mut co = vec![o];
            for &(r, j) in &entries[slot] {
                if r != o && mine.contains(&j) && !co.contains(&r) {
                    co.push(r);
                }
            }
            co.sort_unstable();
            let cur = |r: usize| {
                let base = ((b * n + members[r]) * th + th - 1) * feats;
                &view.agents[base..base + 4]
            };
            let target = cur(o);
            let mut rel = Vec::with_capacity(co.len() * 4);
            for &r in &co {
                for ((x, t), s) in cur(r).iter().zip(target).zip(&scale) {
                    rel.push((x - t) / s);
                }
            }
            let mut keys = geometry.forward(&rel, co.len());
            for (k, &r) in co.iter().enumerate() {
                for (x, f) in keys[k * d..(k + 1) * d]
                    .iter_mut()
                    .zip(&v0[r * d..(r + 1) * d])
                {
                    *x += f;
                }
            }
            let q = attn.q.forward(&fi[slot * d..(slot + 1) * d], 1);
            let kv = attn.kv.forward(&keys, co.len());
            attn.attend(
                &q,
                d,
                1,
                &kv,
                &kv[d..],
                2 * d,
                co.len(),
                &mut merged,
                &mut scores,
            );
            let read = attn.out.forward(&merged, 1);
            for (x, r) in fi[slot * d..(slot + 1) * d].iter_mut().zip(&read) {
                *x += r;
            }
        }
    }

    /// Ablation C's pairwise attention and mean; `F_i [Bc, d]`.
    fn pairwise(
        &self,
        layers: &[(Attention, Norm)],
        starts: &[usize],
        mut v: Vec<f32>,
        bc: usize,
    ) -> Vec<f32> {
        let d = self.config.hidden;
        let rows = starts[bc];
        let (mut qkv, mut a, mut scores) = (Vec::new(), Vec::new(), Vec::new());
        let mut merged = vec![0f32; rows * d];
        for (attn, norm) in layers {
            attn.qkv.apply(&v, rows, &mut qkv);
            attn.attend_runs(&qkv, starts, &mut merged, &mut scores);
            attn.out.apply(&merged, rows, &mut a);
            for (x, y) in v.iter_mut().zip(&a) {
                *x += y;
            }
            norm.apply(&mut v);
        }
        run_means(&v, &starts[..=bc], d)
    }

    /// Lane encoder and context fusion; `F_c [Bc, d]`.
    fn fuse(
        &self,
        layers: &[LaneLayer],
        attn: &Attention,
        lanes: &LaneView,
        samples: &[usize],
        fi: &[f32],
    ) -> Vec<f32> {
        let d = self.config.hidden;
        let (l, p) = (lanes.l, lanes.p);
        let lf = nest_data::batch::LANE_FEATURES;
        let bc = samples.len();
        let mut starts = Vec::with_capacity(bc + 1);
        let mut x = Vec::new();
        let mut count = 0;
        for &b in samples {
            starts.push(count);
            for li in 0..l {
                if lanes.valid[b * l + li] {
                    let o = (b * l + li) * p * lf;
                    x.extend_from_slice(&lanes.points[o..o + p * lf]);
                    count += 1;
                }
            }
        }
        starts.push(count);
        let lane_rows = count * p;
        let last = layers.len() - 1;
        let mut width = lf;
        for (i, layer) in layers.iter().enumerate() {
            let mut g = layer.linear.forward(&x[..lane_rows * width], lane_rows);
            layer.norm.apply(&mut g);
            relu(&mut g);
            let w = layer.linear.out;
            if i == last {
                x = g;
                width = w;
            } else {
                let mut next = vec![0f32; lane_rows * 2 * w];
                for lane in 0..count {
                    let mut max = vec![f32::NEG_INFINITY; w];
                    for pt in 0..p {
                        for (m, v) in max
                            .iter_mut()
                            .zip(&g[(lane * p + pt) * w..(lane * p + pt + 1) * w])
                        {
                            *m = m.max(*v);
                        }
                    }
                    for pt in 0..p {
                        let r = lane * p + pt;
                        next[r * 2 * w..r * 2 * w + w].copy_from_slice(&g[r * w..(r + 1) * w]);
                        next[r * 2 * w + w..(r + 1) * 2 * w].copy_from_slice(&max);
                    }
                }
                x = next;
                width = 2 * w;
            }
        }
        // F_l [lanes, d]: max over points.
        let mut fl = vec![f32::NEG_INFINITY; count * d];
        for lane in 0..count {
            for pt in 0..p {
                for (m, v) in fl[lane * d..(lane + 1) * d]
                    .iter_mut()
                    .zip(&x[(lane * p + pt) * width..(lane * p + pt + 1) * width])
                {
                    *m = m.max(*v);
                }
            }
        }
        let q = attn.q.forward(fi, bc);
        let kv = attn.kv.forward(&fl, count);
        let mut merged = vec![0f32; bc * d];
        let mut scores = Vec::new();
        for slot in 0..bc {
            let (o, len) = (starts[slot], starts[slot + 1] - starts[slot]);
            if len == 0 {
                continue;
            }
            attn.attend(
                &q[slot * d..],
                d,
                1,
                &kv[o * 2 * d..],
                &kv[o * 2 * d + d..],
                2 * d,
                len,
                &mut merged[slot * d..(slot + 1) * d],
                &mut scores,
            );
        }
        let fused = attn.out.forward(&merged, bc);
        let mut fc = fi.to_vec();
        for slot in 0..bc {
            if starts[slot + 1] > starts[slot] {
                for (c, x) in fc[slot * d..(slot + 1) * d]
                    .iter_mut()
                    .zip(&fused[slot * d..(slot + 1) * d])
                {
                    *c += x;
                }
            }
        }
        fc
    }
}

/// The encoder's working buffers, kept per thread across calls (no allocation, no page
/// faults once warm).
#[derive(Default)]
struct EncoderBuffers {
    starts: Vec<usize>,
    x: Vec<f32>,
    steps: Vec<usize>,
    classes: Vec<usize>,
    h: Vec<f32>,
    qkv: Vec<f32>,
    merged: Vec<f32>,
    a: Vec<f32>,
    ff: Vec<f32>,
    ff2: Vec<f32>,
    scores: Vec<f32>,
}

thread_local! {
    static ENCODER_BUFFERS: std::cell::RefCell<EncoderBuffers> =
        std::cell::RefCell::new(EncoderBuffers::default());
}

/// What one chunk of samples produces.
struct Chunk {
    loc: Vec<f32>,
    scale: Vec<f32>,
    logits: Vec<f32>,
    probs: Vec<f32>,
    interaction: Vec<f32>,
    context: Vec<f32>,
    hypergraphs: Vec<FastHypergraph>,
}

/// The batch's tensors as host buffers.
struct View {
    b: usize,
    n: usize,
    th: usize,
    agents: Vec<f32>,
    mask: Vec<f32>,
    valid: Vec<bool>,
    class: Vec<u32>,
    lanes: Option<LaneView>,
    dt: f64,
}

struct LaneView {
    l: usize,
    p: usize,
    points: Vec<f32>,
    valid: Vec<bool>,
}

fn host(t: &Tensor) -> Result<Vec<f32>> {
    Ok(t.to_dtype(DType::F32)?.flatten_all()?.to_vec1::<f32>()?)
}

impl View {
    fn new(batch: &Batch, cfg: &NestConfig) -> Result<View> {
        let f = crate::encoder::AGENT_FEATURES;
        let (b, n, th, feats) = batch.agents.dims4()?;
        if th != cfg.t_h || feats != f {
            return Err(ModelError::Shape {
                what: "agents",
                expected: format!("[B, N, t_h={}, {f}]", cfg.t_h),
                got: batch.agents.dims().to_vec(),
            });
        }
        if batch.sample_ids.len() != b {
            return Err(ModelError::Shape {
                what: "sample_ids",
                expected: format!("[B = {b}]"),
                got: vec![batch.sample_ids.len()],
            });
        }
        let class = batch
            .agent_class
            .to_dtype(DType::U32)?
            .flatten_all()?
            .to_vec1::<u32>()?;
        let classes = nest_data::AgentClass::ALL.len() as u32;
        if let Some(bad) = class.iter().find(|&&c| c >= classes) {
            return Err(ModelError::Shape {
                what: "agent_class",
                expected: format!("class indices below {classes}"),
                got: vec![*bad as usize],
            });
        }
        let lanes = match (&batch.lanes, &batch.lane_valid) {
            (Some(lanes), Some(valid)) => {
                let (lb, l, p, lf) = lanes.dims4()?;
                if lb != b || lf != nest_data::batch::LANE_FEATURES {
                    return Err(ModelError::Shape {
                        what: "lanes",
                        expected: "[B, L, P, 4]".into(),
                        got: lanes.dims().to_vec(),
                    });
                }
                Some(LaneView {
                    l,
                    p,
                    points: host(lanes)?,
                    valid: host(valid)?.iter().map(|&v| v > 0.5).collect(),
                })
            }
            _ => None,
        };
        Ok(View {
            b,
            n,
            th,
            agents: host(&batch.agents)?,
            mask: host(&batch.agent_mask)?,
            valid: host(&batch.agent_valid)?.iter().map(|&v| v > 0.5).collect(),
            class,
            lanes,
            dt: batch.dt,
        })
    }

    fn observed(&self, row: usize) -> usize {
        self.mask[row * self.th..(row + 1) * self.th]
            .iter()
            .filter(|&&m| m > 0.5)
            .count()
    }

    fn count(&self, b: usize) -> usize {
        self.valid[b * self.n..(b + 1) * self.n]
            .iter()
            .filter(|&&v| v)
            .count()
    }
}

/// Splits `0..weights.len()` into at most `parts` contiguous ranges of about equal total
/// weight, none lighter than `min_weight` unless it is the only one.
fn balanced(weights: &[usize], parts: usize, min_weight: usize) -> Vec<std::ops::Range<usize>> {
    let total: usize = weights.iter().sum();
    let parts = parts.min(total / min_weight.max(1)).max(1);
    if weights.is_empty() {
        return Vec::new();
    }
    let mut out = Vec::with_capacity(parts);
    let (mut start, mut acc) = (0, 0);
    for (i, &w) in weights.iter().enumerate() {
        acc += w;
        let target = total * (out.len() + 1) / parts;
        if acc >= target && out.len() + 1 < parts {
            out.push(start..i + 1);
            start = i + 1;
        }
    }
    out.push(start..weights.len());
    out.retain(|r| !r.is_empty());
    out
}

/// World-frame modes of every sample, as [`crate::NestModel`]'s evaluation returns them.
impl nest_eval::Predictor for FastNest {
    fn name(&self) -> String {
        crate::model::predictor_name(self.config.ablation)
    }

    fn predict(&self, batch: &Batch) -> nest_eval::Result<Vec<Vec<nest_eval::Mode>>> {
        crate::model::check_horizon(batch, self.config.t_f)?;
        let out = self
            .forward(batch)
            .map_err(|e| nest_eval::EvalError::Invalid(format!("nest: {e}")))?;
        let wide = |v: &[f32]| -> Vec<f64> { v.iter().map(|&x| f64::from(x)).collect() };
        Ok(crate::model::world_modes(
            &wide(&out.loc),
            &wide(&out.scale),
            &wide(&out.probs),
            &batch.transforms,
            out.modes,
            out.horizon,
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn balanced_ranges_cover_everything_in_order() {
        let w = [5, 1, 1, 1, 5, 1, 1, 1];
        let r = balanced(&w, 2, 1);
        assert_eq!(r, vec![0..4, 4..8]);
        assert_eq!(balanced(&w, 2, 100), vec![0..8]);
        assert_eq!(balanced(&[3], 4, 1), vec![0..1]);
        let r = balanced(&[1; 10], 3, 1);
        assert_eq!(r.first().map(|r| r.start), Some(0));
        assert_eq!(r.last().map(|r| r.end), Some(10));
        assert!(r.windows(2).all(|p| p[0].end == p[1].start));
    }

    #[test]
    fn dense_equals_the_textbook_product() {
        // W [2, 3], b [2]; y = x Wᵀ + b, by hand.
        let w = [1.0, 2.0, 3.0, -1.0, 0.5, 0.0];
        let dense = Dense::new(&w, Some(vec![0.5, -0.5]), 2, 3);
        let x = [1.0, 1.0, 1.0, 2.0, 0.0, -1.0];
        let y = dense.forward(&x, 2);
        assert_eq!(y, vec![6.5, -1.0, -0.5, -2.5]);
    }

    #[test]
    fn attention_of_one_key_is_its_value() {
        let d = 4;
        let eye: Vec<f32> = (0..3 * d * d)
            .map(|k| if (k / d) % d == k % d { 1.0 } else { 0.0 })
            .collect();
        let attn = Attention {
            qkv: Dense::new(&eye, None, 3 * d, d),
            q: Dense::new(&eye[..d * d], None, d, d),
            kv: Dense::new(&eye[d * d..], None, 2 * d, d),
            out: Dense::new(&eye[..d * d], None, d, d),
            d,
            heads: 2,
        };
        let (q, k, v) = ([1.0, 2.0, 3.0, 4.0], [0.5; 4], [7.0, -1.0, 2.0, 3.0]);
        let mut merged = vec![0f32; d];
        let mut kv = k.to_vec();
        kv.extend_from_slice(&v);
        attn.attend(
            &q,
            d,
            1,
            &kv,
            &kv[d..],
            2 * d,
            1,
            &mut merged,
            &mut Vec::new(),
        );
        assert_eq!(merged, v.to_vec());
    }
}
