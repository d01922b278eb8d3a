//! Fast twin of [`crate::model`]: [`FastNest`], the evaluation forward pass of a
//! [`NestModel`] on plain f32 buffers, in two phases of one `rayon` fork each, and the
//! location decoding (kinematic, CV prior); ablation C's pairwise interaction.
//!
//! # Shapes
//! A [`Batch`] with `agents [B, N, t_h, 8]`, optional `lanes [B, L, P, 4]` → [`FastOutput`]
//! (see [`crate::fast`]).

use candle_core::{DType, Device};
use candle_nn::{VarBuilder, VarMap};
use nest_data::Batch;
use rayon::prelude::*;

use super::attention::Attention;
use super::encoder::Encoder;
use super::forming::{FastHypergraph, Forming};
use super::fusion::Fusion;
use super::lane::Lanes;
use super::norm::Norm;
use super::pooling::Pooling;
use super::predictor::Predictor;
use super::readout::Relative;
use super::view::{View, balanced, run_means};
use crate::checkpoint::{Checkpoint, load_tensors_into};
use crate::config::{Decoder, NestConfig};
use crate::diagnostics::HypergraphMode;
use crate::error::{ModelError, Result};
use crate::model::NestModel;

/// Everything the fast forward pass computes (flat row-major buffers, see [`crate::fast`]).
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

/// What sits between the encoder and the context fusion.
#[derive(Debug, Clone)]
enum Interaction {
    Hypergraph {
        forming: Box<Forming>,
        pooling: Pooling,
        /// [`crate::config::Readout::TargetRelative`]'s readout.
        relative: Option<Box<Relative>>,
    },
    /// Ablation C's layers, as [`crate::PairwiseInteraction`].
    Pairwise(Vec<(Attention, Norm)>),
}

/// The inference fast path of a NEST model (see [`crate::fast`]).
#[derive(Debug, Clone)]
pub struct FastNest {
    config: NestConfig,
    encoder: Encoder,
    interaction: Interaction,
    lanes: Option<(Lanes, Fusion)>,
    predictor: Predictor,
    eval_seed: u64,
}

impl FastNest {
    /// The fast path of `model`: a snapshot of its weights as they are now, with its
    /// evaluation seed.
    ///
    /// # Errors
    /// [`ModelError::Config`] for what the fast path does not compute: a model evaluating with
    /// a counterfactual hypergraph ([`NestModel::with_hypergraph_mode`]; the fast path always
    /// uses the learned one) or with weights of another dtype than f32 (the fast path computes
    /// in f32 and would round them); [`ModelError::Candle`] when a tensor cannot be read.
    pub fn from_model(model: &NestModel) -> Result<FastNest> {
        if model.hypergraph_mode() != HypergraphMode::Learned {
            return Err(ModelError::Config {
                field: "hypergraph_mode",
                reason: format!(
                    "the fast path evaluates the learned hypergraph only, not {:?}",
                    model.hypergraph_mode()
                ),
            });
        }
        let dtype = model.agent_encoder().input_proj().weight().dtype();
        if dtype != DType::F32 {
            return Err(ModelError::Config {
                field: "dtype",
                reason: format!("the fast path computes in f32, the model's weights are {dtype:?}"),
            });
        }
        let config = model.config().clone();
        let interaction = match (model.hypergraph_layers(), model.pairwise()) {
            (Some((forming, pooling, relative)), _) => Interaction::Hypergraph {
                forming: Box::new(Forming::new(forming)?),
                pooling: Pooling::new(pooling)?,
                relative: relative.map(Relative::new).transpose()?.map(Box::new),
            },
            (None, Some(pairwise)) => Interaction::Pairwise(
                pairwise
                    .layers()
                    .map(|(attn, norm)| Ok((Attention::new(attn)?, Norm::new(norm)?)))
                    .collect::<Result<Vec<_>>>()?,
            ),
            (None, None) => {
                return Err(ModelError::Config {
                    field: "ablation",
                    reason: "the model has neither a hypergraph nor a pairwise interaction".into(),
                });
            }
        };
        let lanes = model
            .context_layers()
            .map(|(lanes, fusion)| Ok::<_, ModelError>((Lanes::new(lanes)?, Fusion::new(fusion)?)))
            .transpose()?;
        Ok(FastNest {
            encoder: Encoder::new(model.agent_encoder())?,
            interaction,
            lanes,
            predictor: Predictor::new(model.predictor())?,
            eval_seed: model.eval_seed(),
            config,
        })
    }

    /// The fast path of the model stored in `ckpt` (loaded as a [`NestModel`] on the CPU,
    /// evaluation seed [`crate::model::DEFAULT_EVAL_SEED`]).
    ///
    /// # Errors
    /// [`ModelError::Config`] for an invalid configuration; [`ModelError::CheckpointMismatch`]
    /// for a missing, unexpected or misshapen tensor.
    pub fn from_checkpoint(ckpt: &Checkpoint) -> Result<FastNest> {
        FastNest::from_model(&cpu_model(&ckpt.config, |varmap| ckpt.load_into(varmap))?)
    }

    /// The fast path of the model whose variables are in `varmap` (for example during
    /// training, to validate quickly), as they are now.
    ///
    /// # Errors
    /// As [`FastNest::from_checkpoint`].
    pub fn from_varmap(config: &NestConfig, varmap: &VarMap) -> Result<FastNest> {
        let tensors = {
            let data = varmap
                .data()
                .lock()
                .map_err(|_| ModelError::Train("the variable map's lock is poisoned".into()))?;
            data.iter()
                .map(|(k, v)| (k.clone(), v.as_tensor().clone()))
                .collect()
        };
        FastNest::from_model(&cpu_model(config, |into| {
            load_tensors_into(&tensors, into)
        })?)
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

    /// The evaluation forward pass (see [`crate::fast`]).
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
            .map(|range| self.encoder.encode(&view, &rows[range.clone()]))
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
                let (graphs, entries) = forming.form(
                    cfg,
                    self.eval_seed,
                    view,
                    &samples,
                    &starts,
                    &members,
                    &v0,
                    batch,
                )?;
                hypergraphs = graphs;
                match relative {
                    None => pooling.pool(cfg, &samples, &starts, &members, v0, &entries),
                    Some(relative) => {
                        let mut fi =
                            pooling.pool(cfg, &samples, &starts, &members, v0.clone(), &entries);
                        relative.apply(view, &samples, &starts, &members, &v0, &entries, &mut fi);
                        fi
                    }
                }
            }
            Interaction::Pairwise(layers) => pairwise(layers, &starts, v0, bc),
        };

        // Context fusion with the lanes of the chunk's samples.
        let context = match (&self.lanes, view.lanes.as_ref()) {
            (Some((encoder, fusion)), Some(lanes)) => {
                let (fl, lane_starts) = encoder.encode(lanes, &samples);
                fusion.fuse(&interaction, &fl, &lane_starts)
            }
            _ => interaction.clone(),
        };

        // Predictor on [F_c, F_{a,0}].
        let mut x = Vec::with_capacity(bc * 2 * d);
        for (slot, &b) in samples.iter().enumerate() {
            x.extend_from_slice(&context[slot * d..(slot + 1) * d]);
            x.extend_from_slice(&fa[b * n * d..(b * n + 1) * d]);
        }
        let raw = self.predictor.raw(&x, bc);
        let loc = self.decode(view, &samples, &raw);
        let (scale, logits, probs) = self.predictor.laplace(&raw, cfg.t_f, cfg.min_scale);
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

    /// `loc [Bc, K, t_f, 2]` of the generators' raw outputs `[Bc, K, 4 t_f + 1]`, as
    /// [`NestModel`] decodes them: integrated twice under [`Decoder::Kinematic`]
    /// ([`crate::decode_locations`]), plus the target's constant-velocity extrapolation with
    /// [`NestConfig::cv_prior`] ([`crate::model::cv_prior`]).
    fn decode(&self, view: &View, samples: &[usize], raw: &[f32]) -> Vec<f32> {
        let cfg = &self.config;
        let (kk, tf) = (cfg.predictor_modes(), cfg.t_f);
        let head_out = 4 * tf + 1;
        let dt2 = view.dt * view.dt;
        let mut loc = vec![0f32; samples.len() * kk * tf * 2];
        for (slot, &b) in samples.iter().enumerate() {
            // The target's last-step velocity for the CV prior.
            let last = view.last_step(b, 0);
            let v = [
                last[nest_data::sample::FEAT_VX],
                last[nest_data::sample::FEAT_VX + 1],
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
            }
        }
        loc
    }
}

/// Ablation C's pairwise attention and mean over the runs `starts` of `v [R, d]`, as
/// [`crate::PairwiseInteraction`]; `F_i [Bc, d]`.
fn pairwise(
    layers: &[(Attention, Norm)],
    starts: &[usize],
    mut v: Vec<f32>,
    bc: usize,
) -> Vec<f32> {
    let rows = starts[bc];
    let d = layers.first().map_or(0, |(attn, _)| attn.d);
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

/// A model for `config` on the CPU in f32, its variables filled by `fill`.
fn cpu_model(config: &NestConfig, fill: impl FnOnce(&VarMap) -> Result<()>) -> Result<NestModel> {
    let varmap = VarMap::new();
    let model = NestModel::new(
        config,
        VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu),
    )?;
    fill(&varmap)?;
    Ok(model)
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

/// World-frame modes of every sample, as [`NestModel`]'s evaluation returns them.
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
