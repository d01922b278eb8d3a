//! The configuration schema of checkpoint format 1 (every checkpoint written before issue 29,
//! the shipped ones included), read and folded into [`NestConfig`].
//!
//! Format 1 stored every option flat: the parameters of one `C` variant beside the switch
//! that picks it (`clustering_score` and `clustering_temperature` were written, and ignored,
//! under the anchored `C`; `size_prior_density` under `size_prior_members`), and a field left
//! out took the value of the model before issue 12 (prototype `C`, `Π_α` on `C`'s row,
//! unbounded `β`, mean readout, MLP vertex update, offsets decoder, hard winner-takes-all, no
//! size prior). [`NestConfig::from_v1_json`] reads that schema with those defaults and folds
//! it: [`Clustering`] holds only its own variant's parameters and [`SizePrior`] its one
//! target. Every other field has the same name, type and default in both formats and is read
//! by this format's own deserialiser, so an unknown field is still refused by name. The six
//! experiment options deleted in issue 29 (in no shipped checkpoint) are refused when set,
//! naming the commit where they last existed.

use serde_json::{Map, Value, json};

use super::{Clustering, ClusteringScore, NestConfig, SizePrior, SizeTarget};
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

/// The fields that both formats have but whose format-1 default differs from this format's:
/// the model before issue 12.
fn differing_defaults() -> [(&'static str, Value); 7] {
    [
        ("beta_max", json!(1.0)),
        ("beta_min", json!(0.0)),
        ("readout", json!("mean")),
        ("vertex_update", json!("mlp")),
        ("alpha_context", json!("row")),
        ("decoder", json!("offsets")),
        ("wta_epsilon", json!(0.0)),
    ]
}

fn bad(field: &'static str, reason: String) -> ModelError {
    ModelError::Config { field, reason }
}

/// `v`, the value of format 1's `key`, as a number.
fn as_number(key: &str, v: &Value) -> Result<f64> {
    v.as_f64().ok_or_else(|| {
        bad(
            "json",
            format!("not a format-1 configuration: {key} must be a number, got {v}"),
        )
    })
}

/// Format 1's number `key` (removed from `map`), or `default` when the field is absent.
fn number(map: &mut Map<String, Value>, key: &str, default: f64) -> Result<f64> {
    map.remove(key).map_or(Ok(default), |v| as_number(key, &v))
}

/// Format 1's optional number `key` (removed from `map`): `None` when absent or `null`.
fn optional_number(map: &mut Map<String, Value>, key: &str) -> Result<Option<f64>> {
    match map.remove(key) {
        None | Some(Value::Null) => Ok(None),
        Some(v) => as_number(key, &v).map(Some),
    }
}

/// A string of format 1, or `default` when the field is absent.
fn string(map: &mut Map<String, Value>, key: &str, default: &str) -> Result<String> {
    match map.remove(key) {
        None => Ok(default.to_string()),
        Some(Value::String(s)) => Ok(s),
        Some(v) => Err(bad(
            "json",
            format!("not a format-1 configuration: {key} must be a string, got {v}"),
        )),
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
    /// existed at commit 4cad1b4); `clustering` or `size_prior` when a format-1 parameter that
    /// folding drops is out of the range format 1 accepted; or the field that
    /// [`NestConfig::validate`] rejects.
    pub fn from_v1_json(text: &str) -> Result<Self> {
        let mut map: Map<String, Value> = serde_json::from_str(text)
            .map_err(|e| bad("json", format!("not a format-1 configuration: {e}")))?;
        for field in REMOVED {
            match map.remove(field) {
                None | Some(Value::Null) | Some(Value::Bool(false)) => {}
                Some(_) => {
                    return Err(bad(
                        field,
                        "an experiment option removed in issue 29 (in no shipped checkpoint; \
                         it last existed at commit 4cad1b4, see docs/design)"
                            .into(),
                    ));
                }
            }
        }
        let clustering = fold_clustering(&mut map)?;
        let size_prior = fold_size_prior(&mut map)?;
        for (key, value) in differing_defaults() {
            map.entry(key).or_insert(value);
        }
        map.insert(
            "clustering".into(),
            serde_json::to_value(clustering).map_err(json_err)?,
        );
        map.insert(
            "size_prior".into(),
            serde_json::to_value(size_prior).map_err(json_err)?,
        );
        let cfg: NestConfig = serde_json::from_value(Value::Object(map))
            .map_err(|e| bad("json", format!("not a format-1 configuration: {e}")))?;
        cfg.validate()?;
        Ok(cfg)
    }
}

fn json_err(e: serde_json::Error) -> ModelError {
    bad("json", e.to_string())
}

/// `clustering`, `clustering_score`, `clustering_temperature` and `anchor_sigma` of format 1
/// (removed from `map`) as one [`Clustering`].
fn fold_clustering(map: &mut Map<String, Value>) -> Result<Clustering> {
    let kind = string(map, "clustering", "prototypes")?;
    let score = string(map, "clustering_score", "sigmoid_dot")?;
    let tc = number(map, "clustering_temperature", 0.25)?;
    let sigma = optional_number(map, "anchor_sigma")?.unwrap_or(super::ANCHOR_SIGMA);
    if !(tc.is_finite() && tc > 0.0) {
        return Err(bad(
            "clustering",
            format!("format 1's clustering_temperature must be finite and > 0, got {tc}"),
        ));
    }
    let score = match score.as_str() {
        "sigmoid_dot" => ClusteringScore::SigmoidDot,
        "cosine" => ClusteringScore::Cosine { temperature: tc },
        "centred_cosine" => ClusteringScore::CentredCosine { temperature: tc },
        other => {
            return Err(bad(
                "json",
                format!("not a format-1 configuration: unknown clustering_score {other:?}"),
            ));
        }
    };
    match kind.as_str() {
        "anchored" => Ok(Clustering::Anchored { sigma }),
        "prototypes" => Ok(Clustering::Prototypes { score }),
        other => Err(bad(
            "json",
            format!("not a format-1 configuration: unknown clustering {other:?}"),
        )),
    }
}

/// `size_prior_weight`, `size_prior_density` and `size_prior_members` of format 1 (removed
/// from `map`) as one optional [`SizePrior`]: a weight of 0 is no prior.
fn fold_size_prior(map: &mut Map<String, Value>) -> Result<Option<SizePrior>> {
    let w = number(map, "size_prior_weight", 0.0)?;
    let rho = number(map, "size_prior_density", 0.3)?;
    let members = optional_number(map, "size_prior_members")?;
    if !(w.is_finite() && w >= 0.0 && (0.0..=1.0).contains(&rho)) {
        return Err(bad(
            "size_prior",
            format!(
                "format 1's size_prior_weight must be finite and >= 0 and size_prior_density \
                 in [0, 1], got {w} and {rho}"
            ),
        ));
    }
    Ok((w > 0.0).then_some(SizePrior {
        weight: w,
        target: match members {
            Some(m) => SizeTarget::Members(m),
            None => SizeTarget::Fraction(rho),
        },
    }))
}
