//! The run directory ([`RunDir`]) and what it records: one [`EpochRecord`] per epoch in
//! `log.jsonl`, the [`TrainState`] in `resume.safetensors`, the [`TrainSummary`] of a run; the
//! writing of a run's files (every one through [`write_atomic`]) and the reading of its resume
//! state. The layout of the folder is in the [`crate::train`] docs.
//!
//! Paper: none (the reference implementation's run format).
//!
//! # Shapes
//! `resume.safetensors` holds each model parameter (`model.<param>`) and optimiser moment
//! (`optim.exp_avg.<param>`, `optim.exp_avg_sq.<param>`) with its parameter's shape.

use std::collections::{BTreeMap, HashMap};
use std::path::PathBuf;

use candle_core::{Device, Tensor};
use candle_nn::VarMap;
use serde::{Deserialize, Serialize};

use super::optim::AdamW;
use super::options::TrainOptions;
use crate::checkpoint;
use crate::config::NestConfig;
use crate::error::{ModelError, Result};
use crate::fsio::{io_err, write_atomic};

/// One epoch's line of `log.jsonl`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpochRecord {
    /// 1-based epoch.
    pub epoch: usize,
    /// Optimiser steps after this epoch.
    pub step: u64,
    /// Mean training loss (`nll + ce`) over the epoch's batches.
    pub train_loss: f64,
    /// Mean Laplace NLL of the winners.
    pub train_nll: f64,
    /// Mean mode cross-entropy.
    pub train_ce: f64,
    /// Mean winner ADE (target frame, metres) over the epoch's batches.
    pub train_min_ade: f64,
    /// Mean global gradient norm before clipping.
    pub grad_norm: f64,
    /// Learning rate of the epoch's last step.
    pub lr: f64,
    /// The `K` of the validation metrics (the model's modes).
    pub val_k: usize,
    /// Validation minADE_K (metres; `null` without validation samples).
    pub val_min_ade: Option<f64>,
    /// Validation minFDE_K.
    pub val_min_fde: Option<f64>,
    /// Validation samples scored.
    pub val_samples: u64,
    /// Whether this epoch produced the best validation minADE so far.
    pub best: bool,
    /// Wall-clock seconds of the epoch (training and validation).
    pub seconds: f64,
}

/// What `resume.safetensors` records besides the tensors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainState {
    /// Epochs completed.
    pub epochs_done: usize,
    /// Optimiser steps taken.
    pub step: u64,
    /// Best validation minADE so far and its epoch.
    pub best: Option<(f64, usize)>,
    /// Every epoch's record so far (the log is rewritten from it on resume).
    pub log: Vec<EpochRecord>,
    /// The options of the run.
    pub options: TrainOptions,
    /// The caller's other run-defining options (for `cargo xtask train`: dataset, path, fold,
    /// split settings, limits, the resolved configuration), also written into `options.json`
    /// under `"run"`; a resume compares what it is given against them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub run: Option<serde_json::Value>,
}

/// How the run ended.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainSummary {
    /// Epochs completed in total (including those before a resume).
    pub epochs_done: usize,
    /// Best validation minADE and its epoch.
    pub best: Option<(f64, usize)>,
    /// The last epoch's record.
    pub last: Option<EpochRecord>,
}

/// The files of a run directory (see the [`crate::train`] docs).
#[derive(Debug, Clone)]
pub struct RunDir(pub PathBuf);

impl RunDir {
    /// `config.json`.
    pub fn config(&self) -> PathBuf {
        self.0.join("config.json")
    }
    /// `options.json`.
    pub fn options(&self) -> PathBuf {
        self.0.join("options.json")
    }
    /// `log.jsonl`.
    pub fn log(&self) -> PathBuf {
        self.0.join("log.jsonl")
    }
    /// `last.safetensors`.
    pub fn last(&self) -> PathBuf {
        self.0.join("last.safetensors")
    }
    /// `best.safetensors`.
    pub fn best(&self) -> PathBuf {
        self.0.join("best.safetensors")
    }
    /// `resume.safetensors`.
    pub fn resume(&self) -> PathBuf {
        self.0.join("resume.safetensors")
    }

    /// Creates the folder and writes `config.json` and `options.json` (the `options`, with
    /// the caller's `run` options under `"run"`).
    ///
    /// # Errors
    /// [`ModelError::Checkpoint`] naming a file that cannot be written.
    pub(super) fn write_setup(
        &self,
        config: &NestConfig,
        options: &TrainOptions,
        run: Option<&serde_json::Value>,
    ) -> Result<()> {
        std::fs::create_dir_all(&self.0).map_err(|e| io_err(&self.0, e))?;
        write_atomic(&self.config(), config.to_json()?.as_bytes())?;
        let mut options_value =
            serde_json::to_value(options).map_err(|e| ModelError::Train(e.to_string()))?;
        if let (Some(run), Some(object)) = (run, options_value.as_object_mut()) {
            object.insert("run".into(), run.clone());
        }
        let options_json = serde_json::to_string_pretty(&options_value)
            .map_err(|e| ModelError::Train(e.to_string()))?;
        write_atomic(&self.options(), options_json.as_bytes())
    }

    /// Writes a finished epoch: `last.safetensors` (and `best.safetensors` when `is_best`)
    /// with the string metadata `meta`, then `resume.safetensors` (model, optimiser moments,
    /// `state`; the commit point of the epoch) and `log.jsonl` (from `state.log`).
    ///
    /// # Errors
    /// Tensor and serialisation errors; [`ModelError::Checkpoint`] naming a file that cannot
    /// be written.
    pub(super) fn write_epoch(
        &self,
        varmap: &VarMap,
        config: &NestConfig,
        optim: &AdamW,
        state: &TrainState,
        meta: BTreeMap<String, String>,
        is_best: bool,
    ) -> Result<()> {
        std::fs::create_dir_all(&self.0).map_err(|e| io_err(&self.0, e))?;
        let last = checkpoint::to_bytes_with(varmap, config, &meta)?;
        write_atomic(&self.last(), &last)?;
        if is_best {
            write_atomic(&self.best(), &last)?;
        }
        let resume = resume_bytes(varmap, config, optim, state, meta)?;
        write_atomic(&self.resume(), &resume)?;
        write_atomic(&self.log(), log_lines(&state.log)?.as_bytes())
    }

    /// Reads `resume.safetensors`.
    ///
    /// # Errors
    /// [`ModelError::Checkpoint`] when the file is unreadable or corrupt, or lacks the train
    /// state or the configuration; an invalid configuration.
    pub(super) fn read_resume(&self, device: &Device) -> Result<ResumeFile> {
        let path = self.resume();
        let bytes = std::fs::read(&path).map_err(|e| io_err(&path, e))?;
        let (tensors, meta) =
            checkpoint::read_tensors(&bytes, device, &path.display().to_string())?;
        let state_json = meta
            .get("train_state")
            .ok_or_else(|| io_err(&path, "metadata has no train_state"))?;
        let state: TrainState = serde_json::from_str(state_json)
            .map_err(|e| io_err(&path, format!("train_state: {e}")))?;
        // The run's configuration, by the file's format version; a resume file without one
        // was written before issue 29, in format 1.
        let name = path.display().to_string();
        let config = match meta.get(checkpoint::META_FORMAT_VERSION) {
            Some(_) => checkpoint::config_of(|key| meta.get(key).map(String::as_str), &name)?,
            None => checkpoint::config_of(
                |key| match key {
                    checkpoint::META_FORMAT_VERSION => Some(checkpoint::FORMAT_VERSION_1),
                    _ => meta.get(key).map(String::as_str),
                },
                &name,
            )?,
        };
        Ok(ResumeFile {
            tensors,
            meta,
            state,
            config,
        })
    }
}

/// The contents of `resume.safetensors`.
pub(super) struct ResumeFile {
    /// `model.<param>` and `optim.<moment>.<param>` tensors.
    pub tensors: BTreeMap<String, Tensor>,
    /// The string metadata (`run.<key>`, `config`, `train_state`, ...).
    pub meta: BTreeMap<String, String>,
    /// The parsed `train_state`.
    pub state: TrainState,
    /// The parsed `config`.
    pub config: NestConfig,
}

impl ResumeFile {
    /// The tensors whose names start with `prefix` (`"model."`, `"optim."`), the prefix
    /// removed.
    pub fn strip(&self, prefix: &str) -> BTreeMap<String, Tensor> {
        self.tensors
            .iter()
            .filter_map(|(k, v)| k.strip_prefix(prefix).map(|k| (k.to_string(), v.clone())))
            .collect()
    }
}

/// `resume.safetensors`: every variable as `model.<name>`, every optimiser moment as
/// `optim.<moment>.<param>`; the metadata `meta` plus the configuration and `state`.
fn resume_bytes(
    varmap: &VarMap,
    config: &NestConfig,
    optim: &AdamW,
    state: &TrainState,
    meta: BTreeMap<String, String>,
) -> Result<Vec<u8>> {
    let mut tensors: BTreeMap<String, Tensor> = BTreeMap::new();
    {
        let vars = varmap
            .data()
            .lock()
            .map_err(|_| ModelError::Train("the VarMap lock is poisoned".into()))?;
        for (name, var) in vars.iter() {
            tensors.insert(format!("model.{name}"), var.as_tensor().clone());
        }
    }
    for (name, t) in optim.state_tensors() {
        tensors.insert(format!("optim.{name}"), t);
    }
    let mut resume_meta: HashMap<String, String> = meta.into_iter().collect();
    resume_meta.insert(checkpoint::META_CONFIG.into(), config.to_json()?);
    resume_meta.insert(
        checkpoint::META_FORMAT_VERSION.into(),
        checkpoint::FORMAT_VERSION.into(),
    );
    resume_meta.insert(
        "train_state".into(),
        serde_json::to_string(state).map_err(|e| ModelError::Train(e.to_string()))?,
    );
    checkpoint::tensors_to_bytes(&tensors, resume_meta)
}

/// `log.jsonl`: one JSON line per record.
fn log_lines(log: &[EpochRecord]) -> Result<String> {
    let mut out = String::new();
    for rec in log {
        out.push_str(&serde_json::to_string(rec).map_err(|e| ModelError::Train(e.to_string()))?);
        out.push('\n');
    }
    Ok(out)
}
