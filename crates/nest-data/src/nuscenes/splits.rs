//! The prediction-challenge splits.
//!
//! `maps/prediction/prediction_scenes.json` maps a scene name to the challenge's targets in it,
//! `"<instance token>_<sample token>"` strings (the agent to predict and the keyframe of its
//! current position). Which scene is in which split is fixed by the devkit
//! (`nuscenes/utils/splits.py`, `create_splits_scenes`), cut for prediction by
//! `nuscenes/eval/prediction/splits.py` (`get_prediction_challenge_split`):
//!
//! | devkit split | scenes | nest split |
//! |---|---|---|
//! | `train` | `train[200:]` of v1.0-trainval (500 scenes) | [`Split::Train`] |
//! | `train_val` | `train[:200]` (200 scenes) | [`Split::Val`] |
//! | `val` | the official `val` (150 scenes; the challenge's test set is hidden) | [`Split::Test`] |
//! | `mini_train` | 8 scenes of v1.0-mini | [`Split::Train`] on v1.0-mini |
//! | `mini_val` | 2 scenes of v1.0-mini | [`Split::Test`] on v1.0-mini |
//!
//! v1.0-mini has no validation split; asking for one is an error. The scene lists are bundled
//! (`data/nuscenes/splits.json`, written from the devkit by `scripts/nuscenes_splits.py`), in
//! the devkit's order, which is also the order of the targets.

use std::collections::BTreeMap;
use std::path::Path;

use serde::Deserialize;

use crate::error::{DataError, Result};
use crate::nuscenes::json::parse;
use crate::split::Split;

/// The bundled scene lists.
const SPLITS_JSON: &str = include_str!("../../data/nuscenes/splits.json");

#[derive(Deserialize)]
struct Bundled {
    num_in_train_val: usize,
    train: Vec<String>,
    val: Vec<String>,
    mini_train: Vec<String>,
    mini_val: Vec<String>,
}

/// The devkit's name of the prediction split that `split` means for table folder `version`
/// (`v1.0-trainval`, `v1.0-mini`, or any name ending in `trainval` / `mini`).
///
/// # Errors
/// [`DataError::InvalidConfig`] for another version, or the validation split of v1.0-mini.
pub fn devkit_split(version: &str, split: Split) -> Result<&'static str> {
    let bad = |reason: String| DataError::InvalidConfig {
        what: "nuscenes",
        field: "split",
        reason,
    };
    if version.ends_with("trainval") {
        Ok(match split {
            Split::Train => "train",
            Split::Val => "train_val",
            Split::Test => "val",
        })
    } else if version.ends_with("mini") {
        match split {
            Split::Train => Ok("mini_train"),
            Split::Test => Ok("mini_val"),
            Split::Val => Err(bad(format!(
                "{version} has only mini_train (--split train) and mini_val (--split test)"
            ))),
        }
    } else {
        Err(bad(format!(
            "no prediction split is defined for version {version:?} (expected v1.0-trainval or v1.0-mini)"
        )))
    }
}

/// The scene names of a devkit prediction split (`train`, `train_val`, `val`, `mini_train`,
/// `mini_val`), in the devkit's order.
///
/// # Errors
/// [`DataError::InvalidConfig`] for an unknown name.
pub fn split_scenes(devkit_split: &str) -> Result<Vec<String>> {
    let b: Bundled = serde_json::from_str(SPLITS_JSON).map_err(|e| DataError::InvalidConfig {
        what: "nuscenes",
        field: "splits.json",
        reason: e.to_string(),
    })?;
    let cut = b.num_in_train_val.min(b.train.len());
    Ok(match devkit_split {
        "train" => b.train[cut..].to_vec(),
        "train_val" => b.train[..cut].to_vec(),
        "val" => b.val,
        "mini_train" => b.mini_train,
        "mini_val" => b.mini_val,
        other => {
            return Err(DataError::InvalidConfig {
                what: "nuscenes",
                field: "split",
                reason: format!("unknown prediction split {other:?}"),
            });
        }
    })
}

/// One target of the challenge: an instance at a sample.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Target {
    /// The instance token.
    pub instance: String,
    /// The sample token.
    pub sample: String,
}

/// Parses `prediction_scenes.json`: scene name → targets in file order.
///
/// # Errors
/// [`DataError::Record`] for a malformed file or a string that is not
/// `<instance>_<sample>`.
pub fn parse_prediction_scenes(path: &Path, bytes: &[u8]) -> Result<BTreeMap<String, Vec<Target>>> {
    let raw: BTreeMap<String, Vec<String>> = parse(path, bytes)?;
    raw.into_iter()
        .map(|(scene, tokens)| {
            let targets = tokens
                .iter()
                .enumerate()
                .map(|(i, t)| match t.split_once('_') {
                    Some((instance, sample))
                        if !instance.is_empty() && !sample.is_empty() && !sample.contains('_') =>
                    {
                        Ok(Target {
                            instance: instance.to_string(),
                            sample: sample.to_string(),
                        })
                    }
                    _ => Err(DataError::Record {
                        path: path.to_path_buf(),
                        record: format!("{scene} [{i}]"),
                        field: "instance_sample".into(),
                        message: format!("{t:?} is not \"<instance token>_<sample token>\""),
                    }),
                })
                .collect::<Result<Vec<_>>>()?;
            Ok((scene, targets))
        })
        .collect()
}
