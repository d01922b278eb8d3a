//! The assembled NEST network: agent encoder → hypergraph forming → hypergraph pooling →
//! (lane encoder → context fusion) → multi-modal predictor, and its loss (fast twin:
//! `fast/model.rs`).
//!
//! Paper: *Methodology* (Fig. 2): `F_a = Enc(X)`, `E = Ω(V, α, β)`, `F_i = Pool(F_a, E)`,
//! `F_c = Attn(F_i, F_l, F_l)`, `(Y_k, P_k) = G_k([F_c, F_{a,0}])`.
//!
//! Sub-modules and their parameter prefixes (PyTorch `state_dict` style):
//! `agent_encoder` ([`AgentEncoder`]), `forming` ([`HypergraphForming`]), `pooling`
//! ([`HypergraphPooling`]), `lane_encoder` ([`LaneEncoder`]), `context_fusion`
//! ([`ContextFusion`]), `predictor` ([`MultiModalPredictor`]), `pairwise`
//! ([`PairwiseInteraction`]) under ablation C, and `relative`
//! ([`crate::readout::RelativeReadout`], which turns pooling's `V_0` into `F_i`) with
//! [`crate::config::Readout::TargetRelative`].
//!
//! Ablations ([`Ablation`], read through the `uses_*` switches):
//! - A, B: forming uses fixed `α`, `β` (B, C: no shortcuts) — handled inside
//!   [`HypergraphForming`];
//! - C: **no hypergraph**. `forming` and `pooling` are not built; [`PairwiseInteraction`]
//!   (design decision, the paper only says "pairwise graph"): [`PAIRWISE_LAYERS`] post-norm
//!   residual layers `V ← LN(V + MHA(V, V, V, agent_valid))`, padded rows reset to zero after
//!   each, then `F_i` = the mean over valid agents. This is graph attention on the complete
//!   graph of valid agents (every pair is an edge);
//! - D: no lane encoder and no context fusion (neither is built): `F_c = F_i`;
//! - E: one generator (handled by [`MultiModalPredictor`]);
//! - F: everything.
//!
//! When the batch has no lanes (`batch.lanes = None`, e.g. ETH/UCY), the lane encoder and
//! fusion are skipped and `F_c = F_i` (the fusion is residual, so this equals a batch whose
//! lanes are all padded).
//!
//! With [`Decoder::Kinematic`] the generators' location outputs are accelerations, integrated
//! twice ([`decode_locations`]); with [`NestConfig::cv_prior`] (default) the predicted
//! locations are offsets from the target's constant-velocity extrapolation ([`cv_prior`]).
//!
//! Randomness comes from a [`Sampling`]: [`Sampling::Eval`] (the hypergraph's `η` from the
//! seed and the sample id, no Gumbel noise: deterministic, independent of batching and
//! padding) or [`Sampling::Train`] (`η` and Gumbel noise from the caller's generator).
//!
//! # Shapes
//! A [`Batch`] with `agents [B, N, t_h, 8]`, optional `lanes [B, L, P, 4]` → [`ModelOutput`]:
//! `F_a [B, N, d]`, `F_i`, `F_c [B, d]`, [`Prediction`] `loc`, `scale [B, K, t_f, 2]` (target
//! frame), `logits`, `probs [B, K]`, and the [`Hypergraph`] (`None` under ablation C).

use candle_core::Tensor;
use candle_nn::{Module, VarBuilder};
use nest_data::Batch;

use crate::attention::MultiHeadAttention;
use crate::config::{Ablation, Decoder, NestConfig};
use crate::diagnostics::{HypergraphMode, counterfactual, sample_hypergraphs};
use crate::encoder::{AgentEncoder, target_feature};
use crate::error::Result;
use crate::forming::{Hypergraph, HypergraphForming, Sampling};
use crate::fusion::ContextFusion;
use crate::lane::LaneEncoder;
use crate::loss::{LossParts, NestLoss};
use crate::norm::{LayerNorm, check_shape};
use crate::pooling::HypergraphPooling;
use crate::predictor::{MultiModalPredictor, Prediction};
use crate::readout::RelativeReadout;

/// Attention layers of the pairwise interaction module (ablation C).
pub const PAIRWISE_LAYERS: usize = 2;

/// The evaluation seed of a freshly built [`NestModel`] (see [`NestModel::with_eval_seed`]).
pub const DEFAULT_EVAL_SEED: u64 = 0;

/// One post-norm residual self-attention layer over agents: keys `attn.*`, `norm.*`.
#[derive(Debug, Clone)]
struct PairwiseLayer {
    attn: MultiHeadAttention,
    norm: LayerNorm,
}

/// Ablation C's interaction module: pairwise graph attention among all valid agents, then
/// their mean (see the module docs). Parameters `layers.{i}.attn.*`, `layers.{i}.norm.*`.
#[derive(Debug, Clone)]
pub struct PairwiseInteraction {
    layers: Vec<PairwiseLayer>,
    hidden: usize,
}

impl PairwiseInteraction {
    /// Builds [`PAIRWISE_LAYERS`] layers under `vb` (the model passes `vb.pp("pairwise")`).
    ///
    /// # Errors
    /// [`crate::ModelError::Config`] for an invalid configuration; [`crate::ModelError::Candle`]
    /// when the variables cannot be created or loaded.
    pub fn new(cfg: &NestConfig, vb: VarBuilder) -> Result<Self> {
        cfg.validate()?;
        let layers = (0..PAIRWISE_LAYERS)
            .map(|i| {
                let vb = vb.pp("layers").pp(i);
                Ok(PairwiseLayer {
                    attn: MultiHeadAttention::new(cfg.hidden, cfg.heads, vb.pp("attn"))?,
                    norm: LayerNorm::new(cfg.hidden, vb.pp("norm"))?,
                })
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(PairwiseInteraction {
            layers,
            hidden: cfg.hidden,
        })
    }

    /// The interaction feature `F_i`.
    ///
    /// # Shapes
    /// `fa [B, N, d]`, `agent_valid [B, N]` (f32, 1 = real) → `[B, d]` (zeros for a sample
    /// without a valid agent).
    ///
    /// # Errors
    /// [`crate::ModelError::Shape`] for inputs of the wrong shape; [`crate::ModelError::Candle`]
    /// otherwise.
    pub fn forward(&self, fa: &Tensor, agent_valid: &Tensor) -> Result<Tensor> {
        check_shape(fa, "fa", "[B, N, d]", &[None, None, Some(self.hidden)])?;
        let (b, n, _) = fa.dims3()?;
        check_shape(agent_valid, "agent_valid", "[B, N]", &[Some(b), Some(n)])?;
        let valid = agent_valid.to_dtype(fa.dtype())?;
        let row_mask = valid.unsqueeze(2)?; // [B, N, 1]
        let mut v = fa.broadcast_mul(&row_mask)?;
        for layer in &self.layers {
            let attended = layer.attn.forward(&v, &v, &v, Some(&valid))?;
            v = layer
                .norm
                .forward(&(v + attended)?)?
                .broadcast_mul(&row_mask)?;
        }
        let count = valid.sum_keepdim(1)?.maximum(1.0)?; // [B, 1]
        Ok(v.sum(1)?.broadcast_div(&count)?)
    }
}

#[derive(Debug, Clone)]
enum Interaction {
    Hypergraph {
        forming: HypergraphForming,
        pooling: HypergraphPooling,
        relative: Option<Box<RelativeReadout>>,
    },
    Pairwise(PairwiseInteraction),
}

/// Everything one forward pass computes.
#[derive(Debug, Clone)]
pub struct ModelOutput {
    /// The predictor's output (target frame).
    pub prediction: Prediction,
    /// The formed hypergraph (for plots); `None` under ablation C.
    pub hypergraph: Option<Hypergraph>,
    /// `F_a [B, N, d]`.
    pub agent_features: Tensor,
    /// `F_i [B, d]`.
    pub interaction: Tensor,
    /// `F_c [B, d]`.
    pub context: Tensor,
}

/// The assembled NEST network (see the module docs).
#[derive(Debug, Clone)]
pub struct NestModel {
    config: NestConfig,
    agent_encoder: AgentEncoder,
    interaction: Interaction,
    context: Option<(LaneEncoder, ContextFusion)>,
    predictor: MultiModalPredictor,
    eval_seed: u64,
    hypergraph_mode: HypergraphMode,
}

impl NestModel {
    /// Builds the model for `cfg` (its ablation decides which sub-modules exist) under `vb`,
    /// with the evaluation seed [`DEFAULT_EVAL_SEED`].
    ///
    /// # Errors
    /// [`crate::ModelError::Config`] for an invalid configuration; [`crate::ModelError::Candle`]
    /// when the variables cannot be created or loaded.
    pub fn new(cfg: &NestConfig, vb: VarBuilder) -> Result<Self> {
        cfg.validate()?;
        let agent_encoder = AgentEncoder::new(cfg, vb.pp("agent_encoder"))?;
        let interaction = if cfg.ablation.uses_hypergraph() {
            Interaction::Hypergraph {
                forming: HypergraphForming::new(cfg, vb.pp("forming"))?,
                pooling: HypergraphPooling::new(cfg, vb.pp("pooling"))?,
                relative: if cfg.readout == crate::config::Readout::TargetRelative {
                    Some(Box::new(RelativeReadout::new(cfg, vb.pp("relative"))?))
                } else {
                    None
                },
            }
        } else {
            Interaction::Pairwise(PairwiseInteraction::new(cfg, vb.pp("pairwise"))?)
        };
        let context = if cfg.ablation.uses_context_fusion() {
            Some((
                LaneEncoder::new(cfg, vb.pp("lane_encoder"))?,
                ContextFusion::new(cfg, vb.pp("context_fusion"))?,
            ))
        } else {
            None
        };
        Ok(NestModel {
            config: cfg.clone(),
            agent_encoder,
            interaction,
            context,
            predictor: MultiModalPredictor::new(cfg, vb.pp("predictor"))?,
            eval_seed: DEFAULT_EVAL_SEED,
            hypergraph_mode: HypergraphMode::Learned,
        })
    }

    /// The same model with another evaluation seed (used by [`nest_eval::Predictor`]).
    pub fn with_eval_seed(mut self, seed: u64) -> Self {
        self.eval_seed = seed;
        self
    }

    /// The evaluation seed.
    pub fn eval_seed(&self) -> u64 {
        self.eval_seed
    }

    /// The same model evaluating with the learned hypergraph replaced as `mode` says
    /// ([`crate::diagnostics::counterfactual`]); applies to [`Sampling::Eval`] only, training
    /// always uses the formed hypergraph. No effect under ablation C (no hypergraph).
    pub fn with_hypergraph_mode(mut self, mode: HypergraphMode) -> Self {
        self.hypergraph_mode = mode;
        self
    }

    /// The hypergraph used in evaluation.
    pub fn hypergraph_mode(&self) -> HypergraphMode {
        self.hypergraph_mode
    }

    /// The configuration the model was built with.
    pub fn config(&self) -> &NestConfig {
        &self.config
    }

    /// The ablation method.
    pub fn ablation(&self) -> Ablation {
        self.config.ablation
    }

    /// Number of predicted modes `K` (1 under ablation E).
    pub fn modes(&self) -> usize {
        self.predictor.modes()
    }

    /// The full forward pass.
    ///
    /// # Shapes
    /// See the module docs.
    ///
    /// # Errors
    /// [`crate::ModelError::Shape`] when the batch disagrees with the configuration (e.g.
    /// `t_h`); [`crate::ModelError::Candle`] / [`crate::ModelError::Hypergraph`] otherwise.
    pub fn forward(&self, batch: &Batch, sampling: Sampling<'_>) -> Result<ModelOutput> {
        let fa = self.agent_encoder.forward_batch(batch)?;
        let (interaction, hypergraph) = match &self.interaction {
            Interaction::Hypergraph { forming, .. } => {
                let (graph, gumbel) = match sampling {
                    Sampling::Eval { seed } => (
                        counterfactual(
                            forming.forward_batch(&fa, batch, Sampling::Eval { seed })?,
                            self.hypergraph_mode,
                            &batch.agent_valid,
                            &batch.sample_ids,
                        )?,
                        None,
                    ),
                    Sampling::Train(rng) => (
                        forming.forward_batch(&fa, batch, Sampling::Train(&mut *rng))?,
                        Some(rng),
                    ),
                };
                let fi = self.pool_over(&fa, batch, &graph, gumbel)?;
                (fi, Some(graph))
            }
            Interaction::Pairwise(pairwise) => (pairwise.forward(&fa, &batch.agent_valid)?, None),
        };
        let (context, prediction) = self.decode(&fa, &interaction, batch)?;
        Ok(ModelOutput {
            prediction,
            hypergraph,
            agent_features: fa,
            interaction,
            context,
        })
    }

    /// `F_i`: hypergraph pooling of `F_a [B, N, d]` over `graph`, then the readout (`[B, d]`);
    /// `gumbel` is pooling's noise in training (`None` in evaluation). Under ablation C (no
    /// hypergraph) an error.
    fn pool_over(
        &self,
        fa: &Tensor,
        batch: &Batch,
        graph: &Hypergraph,
        gumbel: Option<&mut rand_chacha::ChaCha8Rng>,
    ) -> Result<Tensor> {
        let Interaction::Hypergraph {
            pooling, relative, ..
        } = &self.interaction
        else {
            return Err(crate::ModelError::Config {
                field: "ablation",
                reason: "ablation C has no hypergraph to pool over".into(),
            });
        };
        let pooled = pooling.forward(fa, &batch.agent_valid, graph, gumbel)?;
        match relative {
            Some(r) => r.forward(&pooled.interaction, fa, batch, graph),
            None => Ok(pooled.interaction),
        }
    }

    /// `F_c` and the prediction from `F_i [B, d]` (lanes fused when the batch has them; the
    /// kinematic decoder and the constant-velocity prior applied as configured).
    fn decode(
        &self,
        fa: &Tensor,
        interaction: &Tensor,
        batch: &Batch,
    ) -> Result<(Tensor, Prediction)> {
        let context = match (&self.context, &batch.lanes, &batch.lane_valid) {
            (Some((lane_encoder, fusion)), Some(lanes), Some(lane_valid)) => {
                let fl = lane_encoder.forward(lanes, lane_valid)?;
                fusion.forward(interaction, Some((&fl, lane_valid)))?
            }
            _ => interaction.clone(),
        };
        let mut prediction = self.predictor.forward(&context, &target_feature(fa)?)?;
        if self.config.decoder == Decoder::Kinematic {
            prediction.loc = decode_locations(&prediction.loc, batch.dt)?;
        }
        if self.config.cv_prior {
            prediction.loc = prediction
                .loc
                .broadcast_add(&cv_prior(batch, self.config.t_f)?)?;
        }
        Ok((context, prediction))
    }

    /// The forward pass and the loss against `batch.future`, plus `weight ·`
    /// [`crate::loss::membership_prior`] of the hypergraph's soft memberships when
    /// `criterion.size_prior` is set (and the model has a hypergraph).
    ///
    /// # Errors
    /// As [`NestModel::forward`] and [`NestLoss::forward`].
    pub fn loss(
        &self,
        batch: &Batch,
        sampling: Sampling<'_>,
        criterion: &NestLoss,
    ) -> Result<(ModelOutput, LossParts)> {
        self.loss_normed(batch, sampling, criterion, None)
    }

    /// [`NestModel::loss`] with the batch means over `norm`'s counts (a shard's share of a
    /// larger batch's loss, [`NestLoss::forward_normed`]); `None` is [`NestModel::loss`].
    ///
    /// # Errors
    /// As [`NestModel::loss`].
    pub fn loss_normed(
        &self,
        batch: &Batch,
        sampling: Sampling<'_>,
        criterion: &NestLoss,
        norm: Option<&crate::loss::LossNorm>,
    ) -> Result<(ModelOutput, LossParts)> {
        let output = self.forward(batch, sampling)?;
        let mut parts = criterion.forward_normed(
            &output.prediction,
            &batch.future,
            &batch.future_mask,
            norm,
        )?;
        if let (Some(size), Some(graph)) = (criterion.size_prior, &output.hypergraph) {
            let prior = crate::loss::membership_prior(
                &graph.membership,
                &batch.agent_valid,
                size.target,
                norm,
            )?;
            parts.total = (&parts.total + (&prior * size.weight)?)?;
            parts.prior = prior;
        }
        Ok((output, parts))
    }
}

/// Evaluation with [`Sampling::Eval`] and the model's [`NestModel::eval_seed`]: deterministic,
/// one mode per generator. Locations are mapped to world coordinates with
/// `batch.transforms[b].to_world`; **scales are reported as predicted, in the target frame**
/// (`b_x` along the target's heading, `b_y` across it): the two independent Laplace
/// coordinates have no axis-aligned equivalent after a rotation, so world-frame NLLs computed
/// from them are only exact for a target heading of 0 (or a multiple of π/2).
impl nest_eval::Predictor for NestModel {
    fn name(&self) -> String {
        predictor_name(self.config.ablation)
    }

    fn predict(&self, batch: &Batch) -> nest_eval::Result<Vec<Vec<nest_eval::Mode>>> {
        Ok(self.evaluate(batch, false)?.0)
    }

    fn predict_detailed(&self, batch: &Batch) -> nest_eval::Result<Vec<nest_eval::Predicted>> {
        let (modes, graphs) = self.evaluate(batch, true)?;
        let mut graphs = graphs.map(Vec::into_iter);
        Ok(modes
            .into_iter()
            .map(|modes| nest_eval::Predicted {
                modes,
                hypergraph: graphs.as_mut().and_then(Iterator::next),
            })
            .collect())
    }
}

impl NestModel {
    /// The world-frame modes of every sample (in generator order, `generator` set) and, with
    /// `hypergraphs`, each sample's hypergraph (`None` under ablation C).
    #[allow(clippy::type_complexity)]
    fn evaluate(
        &self,
        batch: &Batch,
        hypergraphs: bool,
    ) -> nest_eval::Result<(
        Vec<Vec<nest_eval::Mode>>,
        Option<Vec<nest_eval::SampleHypergraph>>,
    )> {
        let to_eval = |e: crate::ModelError| nest_eval::EvalError::Invalid(format!("nest: {e}"));
        let horizon = check_horizon(batch, self.config.t_f)?;
        let out = self
            .forward(
                batch,
                Sampling::Eval {
                    seed: self.eval_seed,
                },
            )
            .map_err(to_eval)?;
        let graphs = match (&out.hypergraph, hypergraphs) {
            (Some(graph), true) => Some(
                sample_hypergraphs(graph, &batch.agent_valid, &batch.agent_ids).map_err(to_eval)?,
            ),
            _ => None,
        };
        let pred = &out.prediction;
        let flat = |t: &Tensor| -> candle_core::Result<Vec<f64>> {
            t.to_dtype(candle_core::DType::F64)?
                .flatten_all()?
                .to_vec1::<f64>()
        };
        let modes = world_modes(
            &flat(&pred.loc)?,
            &flat(&pred.scale)?,
            &flat(&pred.probs)?,
            &batch.transforms,
            self.modes(),
            horizon,
        );
        Ok((modes, graphs))
    }
}

/// The `nest_eval::Predictor` name of a model: `nest`, or `nest-A` .. `nest-E` for an ablation.
pub(crate) fn predictor_name(ablation: Ablation) -> String {
    match ablation {
        Ablation::Full => "nest".to_string(),
        other => format!("nest-{}", other.letter()),
    }
}

/// `t_f` of `batch`, which must be the model's.
///
/// # Errors
/// [`nest_eval::EvalError::Shape`] when the batch has another number of future steps.
pub(crate) fn check_horizon(batch: &Batch, t_f: usize) -> nest_eval::Result<usize> {
    let horizon = batch.future.dims3()?.1;
    if horizon != t_f {
        return Err(nest_eval::EvalError::Shape(format!(
            "batch has {horizon} future steps, the model predicts t_f = {t_f}"
        )));
    }
    Ok(horizon)
}

/// Every sample's modes in world coordinates, in generator order: locations mapped with the
/// sample's `Frame2::to_world`, scales as predicted (target frame; see the `Predictor`
/// implementation of [`NestModel`]).
///
/// # Shapes
/// `loc`, `scale [B, K, t_f, 2]`, `probs [B, K]` (flat, row-major), `transforms [B]` →
/// `B` lists of `K` modes.
pub fn world_modes(
    loc: &[f64],
    scale: &[f64],
    probs: &[f64],
    transforms: &[nest_data::Frame2],
    modes: usize,
    horizon: usize,
) -> Vec<Vec<nest_eval::Mode>> {
    transforms
        .iter()
        .enumerate()
        .map(|(b, frame)| {
            (0..modes)
                .map(|g| {
                    let o = (b * modes + g) * horizon * 2;
                    nest_eval::Mode {
                        prob: probs[b * modes + g],
                        generator: Some(g),
                        xy: (0..horizon)
                            .map(|t| frame.to_world([loc[o + 2 * t], loc[o + 2 * t + 1]]))
                            .collect(),
                        scale: Some(
                            (0..horizon)
                                .map(|t| [scale[o + 2 * t], scale[o + 2 * t + 1]])
                                .collect(),
                        ),
                    }
                })
                .collect()
        })
        .collect()
}

/// The constant-velocity extrapolation of each target in its own frame, `v₀ · t · Δt` for
/// `t = 1..t_f` ([`NestConfig::cv_prior`]).
///
/// # Shapes
/// `batch.agents [B, N, t_h, 8]` → `[B, 1, t_f, 2]`.
///
/// # Errors
/// [`crate::ModelError::Candle`] on a tensor failure.
pub fn cv_prior(batch: &Batch, t_f: usize) -> Result<Tensor> {
    let (b, _, th, _) = batch.agents.dims4()?;
    let v = batch
        .agents
        .narrow(1, 0, 1)?
        .narrow(2, th.saturating_sub(1), 1)?
        .narrow(3, nest_data::sample::FEAT_VX, 2)?
        .reshape((b, 1, 1, 2))?; // [B, 1, 1, 2]
    let steps: Vec<f32> = (1..=t_f).map(|t| (t as f64 * batch.dt) as f32).collect();
    let steps = Tensor::from_vec(steps, (1, 1, t_f, 1), batch.agents.device())?
        .to_dtype(batch.agents.dtype())?;
    Ok(v.broadcast_mul(&steps)?)
}

/// [`Decoder::Kinematic`]: per-step accelerations `a [B, K, t_f, 2]` (m/s²) to offsets from the
/// constant-velocity extrapolation, `μ_t = Σ_{w ≤ t} (t − w + 1) a_w Δt²` (steps from 0): the
/// velocity after step `t` is `v₀ + Σ_{w ≤ t} a_w Δt` and every step moves by it.
///
/// # Shapes
/// `a [B, K, t_f, 2]` → `[B, K, t_f, 2]`.
///
/// # Errors
/// [`crate::ModelError::Candle`] on a tensor failure.
pub fn decode_locations(a: &Tensor, dt: f64) -> Result<Tensor> {
    let (b, k, tf, c) = a.dims4()?;
    let dt2 = dt * dt;
    let m: Vec<f32> = (0..tf)
        .flat_map(|t| {
            (0..tf).map(move |w| {
                if w <= t {
                    ((t - w + 1) as f64 * dt2) as f32
                } else {
                    0.0
                }
            })
        })
        .collect();
    let m = Tensor::from_vec(m, (1, tf, tf), a.device())?.to_dtype(a.dtype())?;
    let flat = a.reshape((b * k, tf, c))?;
    Ok(m.broadcast_matmul(&flat)?.reshape((b, k, tf, c))?)
}

/// Read access for the fast twin (`fast/model.rs`).
impl PairwiseInteraction {
    /// Each layer's `attn` and `norm`.
    pub(crate) fn layers(&self) -> impl Iterator<Item = (&MultiHeadAttention, &LayerNorm)> {
        self.layers.iter().map(|l| (&l.attn, &l.norm))
    }
}

/// Read access for the fast twin (`fast/model.rs`).
impl NestModel {
    /// `agent_encoder`.
    pub(crate) fn agent_encoder(&self) -> &AgentEncoder {
        &self.agent_encoder
    }

    /// `forming`, `pooling` and `relative` (the last only with
    /// [`crate::config::Readout::TargetRelative`]); `None` under ablation C.
    pub(crate) fn hypergraph_layers(
        &self,
    ) -> Option<(
        &HypergraphForming,
        &HypergraphPooling,
        Option<&RelativeReadout>,
    )> {
        match &self.interaction {
            Interaction::Hypergraph {
                forming,
                pooling,
                relative,
            } => Some((forming, pooling, relative.as_deref())),
            Interaction::Pairwise(_) => None,
        }
    }

    /// `pairwise`, only under ablation C.
    pub(crate) fn pairwise(&self) -> Option<&PairwiseInteraction> {
        match &self.interaction {
            Interaction::Pairwise(p) => Some(p),
            Interaction::Hypergraph { .. } => None,
        }
    }

    /// `lane_encoder` and `context_fusion`; `None` under ablation D.
    pub(crate) fn context_layers(&self) -> Option<(&LaneEncoder, &ContextFusion)> {
        self.context.as_ref().map(|(l, f)| (l, f))
    }

    /// `predictor`.
    pub(crate) fn predictor(&self) -> &MultiModalPredictor {
        &self.predictor
    }
}
