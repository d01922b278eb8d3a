//! The configuration schema of checkpoint format 1 (every checkpoint written before issue 29,
//! the shipped ones included), read and folded into [`NestConfig`].
//!
//! Format 1 stored every option flat: the parameters of one `C` variant beside the switch
//! that picks it (`clustering_score` and `clustering_temperature` were written, and ignored,
//! under the anchored `C`; `size_prior_density` under `size_prior_members`), and a field left
//! out took the value of the model before issue 12 (prototype `C`, mean readout, MLP vertex
//! update, offsets decoder, no size prior). [`parse`] reads that schema with those defaults
//! and folds it: [`Clustering`] holds only its own variant's parameters and [`SizePrior`] its
//! one target. The six experiment options deleted in issue 29 (in no shipped checkpoint) are
//! refused when set, naming the commit where they last existed.

use serde::Deserialize;

use super::{
    Ablation, AlphaContext, Clustering, ClusteringMode, ClusteringScore, Decoder, NestConfig,
    Readout, SizePrior, SizeTarget, VertexUpdate,
};
use crate::error::{ModelError, Result};

/// The experiment options of format 1 that issue 29 deleted (they last existed at commit
/// 4cad1b4; their design notes are in docs/design).
const REMOVED: [&str; 6] = [
    "input_scale",
    "wta_capacity",
    "counterfactual_weight",
    "counterfactual_margin",
    "co_member_gradient",
    "overlap_prior_weight",
];

/// `clustering_score` of format 1.
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(rename_all = "snake_case")]
enum Score {
    SigmoidDot,
    Cosine,
    CentredCosine,
}

/// Format 1, field for field, with its defaults.
#[derive(Debug, Deserialize)]
#[serde(default, deny_unknown_fields)]
struct V1 {
    hidden: usize,
    heads: usize,
    encoder_layers: usize,
    ffn_hidden: usize,
    lane_layers: usize,
    hyperedges: usize,
    modes: usize,
    pooling_iterations: usize,
    tau: f64,
    t_h: usize,
    t_f: usize,
    lane_points: usize,
    min_scale: f64,
    fixed_alpha: f64,
    fixed_beta: f64,
    max_agents: Option<usize>,
    cv_prior: bool,
    clustering: ClusteringMode,
    clustering_score: Score,
    clustering_temperature: f64,
    ste_temperature: f64,
    beta_max: f64,
    beta_min: f64,
    readout: Readout,
    vertex_update: VertexUpdate,
    alpha_context: AlphaContext,
    decoder: Decoder,
    wta_epsilon: f64,
    size_prior_weight: f64,
    size_prior_density: f64,
    size_prior_members: Option<f64>,
    ablation: Ablation,
    alpha_slope_floor: f64,
    anchor_sigma: Option<f64>,
    input_scale: Option<serde_json::Value>,
    wta_capacity: Option<serde_json::Value>,
    counterfactual_weight: Option<serde_json::Value>,
    counterfactual_margin: Option<serde_json::Value>,
    co_member_gradient: Option<serde_json::Value>,
    overlap_prior_weight: Option<serde_json::Value>,
}

impl Default for V1 {
    /// The defaults of format 1: the model before issue 12.
    fn default() -> Self {
        V1 {
            hidden: 64,
            heads: 4,
            encoder_layers: 2,
            ffn_hidden: 128,
            lane_layers: 3,
            hyperedges: 8,
            modes: 10,
            pooling_iterations: 2,
            tau: 0.5,
            t_h: 5,
            t_f: 12,
            lane_points: 20,
            min_scale: 0.01,
            fixed_alpha: 0.5,
            fixed_beta: 0.1,
            max_agents: None,
            cv_prior: true,
            clustering: ClusteringMode::Prototypes,
            clustering_score: Score::SigmoidDot,
            clustering_temperature: 0.25,
            ste_temperature: 0.1,
            beta_max: 1.0,
            beta_min: 0.0,
            readout: Readout::Mean,
            vertex_update: VertexUpdate::Mlp,
            alpha_context: AlphaContext::Row,
            decoder: Decoder::Offsets,
            wta_epsilon: 0.0,
            size_prior_weight: 0.0,
            size_prior_density: 0.3,
            size_prior_members: None,
            ablation: Ablation::Full,
            alpha_slope_floor: 0.0,
            anchor_sigma: None,
            input_scale: None,
            wta_capacity: None,
            counterfactual_weight: None,
            counterfactual_margin: None,
            co_member_gradient: None,
            overlap_prior_weight: None,
        }
    }
}

impl NestConfig {
    /// Parses a configuration of checkpoint format 1 (every checkpoint written before issue
    /// 29: flat `clustering_score`, `clustering_temperature`, `anchor_sigma`,
    /// `size_prior_weight`, `size_prior_density`, `size_prior_members`; a field left out takes
    /// the format-1 default, the pre-groups model) and folds it into this schema. Options that
    /// had no effect under another option are dropped with it (`clustering_score` under the
    /// anchored `C`, `size_prior_density` under `size_prior_members`).
    ///
    /// # Errors
    /// [`ModelError::Config`]: field `json` for text that is not a format-1 configuration; the
    /// removed experiment's field when one of the options deleted in issue 29 is set
    /// (`input_scale`, `wta_capacity`, `counterfactual_weight`, `counterfactual_margin`,
    /// `co_member_gradient`, `overlap_prior_weight`: no shipped checkpoint used them; they last
    /// existed at commit 4cad1b4); or the field that [`NestConfig::validate`] rejects.
    pub fn from_v1_json(text: &str) -> Result<Self> {
        let cfg = parse(text)?;
        cfg.validate()?;
        Ok(cfg)
    }
}

/// Parses format-1 JSON and folds it into [`NestConfig`] (not yet validated).
///
/// # Errors
/// [`ModelError::Config`]: `json` for text that is not format 1; the removed option's name
/// when one is set (a `false` `co_member_gradient` or a `null` counts as unset); the folded
/// field (`clustering`, `size_prior`) when a format-1 value of a dropped parameter is out of
/// the range format 1 accepted.
fn parse(text: &str) -> Result<NestConfig> {
    let v: V1 = serde_json::from_str(text).map_err(|e| ModelError::Config {
        field: "json",
        reason: format!("not a format-1 configuration: {e}"),
    })?;
    let removed = [
        &v.input_scale,
        &v.wta_capacity,
        &v.counterfactual_weight,
        &v.counterfactual_margin,
        &v.co_member_gradient,
        &v.overlap_prior_weight,
    ];
    for (field, value) in REMOVED.iter().zip(removed) {
        let set = match value {
            None | Some(serde_json::Value::Null) | Some(serde_json::Value::Bool(false)) => false,
            Some(_) => true,
        };
        if set {
            return Err(ModelError::Config {
                field,
                reason: "an experiment option removed in issue 29 (in no shipped checkpoint; it \
                         last existed at commit 4cad1b4, see docs/design)"
                    .into(),
            });
        }
    }
    let tc = v.clustering_temperature;
    if !(tc.is_finite() && tc > 0.0) {
        return Err(ModelError::Config {
            field: "clustering",
            reason: format!("format 1's clustering_temperature must be finite and > 0, got {tc}"),
        });
    }
    let clustering = match v.clustering {
        ClusteringMode::Anchored => Clustering::Anchored {
            sigma: v.anchor_sigma.unwrap_or(super::ANCHOR_SIGMA),
        },
        ClusteringMode::Prototypes => Clustering::Prototypes {
            score: match v.clustering_score {
                Score::SigmoidDot => ClusteringScore::SigmoidDot,
                Score::Cosine => ClusteringScore::Cosine { temperature: tc },
                Score::CentredCosine => ClusteringScore::CentredCosine { temperature: tc },
            },
        },
    };
    let (w, rho) = (v.size_prior_weight, v.size_prior_density);
    if !(w.is_finite() && w >= 0.0 && (0.0..=1.0).contains(&rho)) {
        return Err(ModelError::Config {
            field: "size_prior",
            reason: format!(
                "format 1's size_prior_weight must be finite and >= 0 and size_prior_density in \
                 [0, 1], got {w} and {rho}"
            ),
        });
    }
    let size_prior = (w > 0.0).then_some(SizePrior {
        weight: w,
        target: match v.size_prior_members {
            Some(m) => SizeTarget::Members(m),
            None => SizeTarget::Fraction(rho),
        },
    });
    Ok(NestConfig {
        hidden: v.hidden,
        heads: v.heads,
        encoder_layers: v.encoder_layers,
        ffn_hidden: v.ffn_hidden,
        lane_layers: v.lane_layers,
        hyperedges: v.hyperedges,
        modes: v.modes,
        pooling_iterations: v.pooling_iterations,
        tau: v.tau,
        t_h: v.t_h,
        t_f: v.t_f,
        lane_points: v.lane_points,
        min_scale: v.min_scale,
        fixed_alpha: v.fixed_alpha,
        fixed_beta: v.fixed_beta,
        max_agents: v.max_agents,
        cv_prior: v.cv_prior,
        clustering,
        ste_temperature: v.ste_temperature,
        beta_max: v.beta_max,
        beta_min: v.beta_min,
        readout: v.readout,
        vertex_update: v.vertex_update,
        alpha_context: v.alpha_context,
        decoder: v.decoder,
        wta_epsilon: v.wta_epsilon,
        size_prior,
        ablation: v.ablation,
        alpha_slope_floor: v.alpha_slope_floor,
    })
}
