//! safetensors checkpoints of a [`VarMap`], named like PyTorch `state_dict` keys.
//!
//! Paper: none (the reference implementation's file format). The format, version `"2"`:
//!
//! - one safetensors file; every tensor is one model parameter, named by its module path
//!   (the `vb.pp(..)` path, e.g. `agent_encoder.layers.0.self_attn.in_proj_weight`), equal to
//!   the key a PyTorch module of the same structure has in its `state_dict`;
//! - tensors are stored in the dtype of the variable (f32 by default, or f64), little-endian,
//!   row-major, with their full shape; loading also accepts f16/bf16 files (e.g. exported from
//!   PyTorch) and converts every tensor to its variable's dtype;
//! - the string metadata holds `"format_version": "2"` and `"config"`: the [`NestConfig`] as
//!   JSON.
//!
//! Version `"1"` (every checkpoint written before issue 29, the shipped ones included) is the
//! same file with the configuration in format 1's flat schema; it loads through
//! [`NestConfig::from_v1_json`], tensors unchanged.
//!
//! Loading checks every name and shape against the model's `VarMap` and reports **all**
//! missing, unexpected and mismatched tensors in one [`ModelError::CheckpointMismatch`]
//! (counted, with the first ten names of each kind); a truncated or corrupt file, and a
//! tensor holding a NaN or an infinity (named, with the element), is a
//! [`ModelError::Checkpoint`], never a panic.
//!
//! # Shapes
//! Each tensor keeps the shape of its variable (`Linear.weight [out, in]`, `bias [out]`, ...).

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use candle_core::{DType, Device, Tensor};
use candle_nn::VarMap;
use safetensors::{Dtype, SafeTensors, tensor::TensorView};

use crate::config::NestConfig;
use crate::error::{ModelError, Result};

/// The format version written into the metadata (version 2: the configuration schema of
/// issue 29, with each variant's parameters inside it).
pub const FORMAT_VERSION: &str = "2";
/// The earlier format version that loading still reads: the configuration in format 1's
/// flat schema ([`NestConfig::from_v1_json`]).
pub const FORMAT_VERSION_1: &str = "1";
/// Metadata key of the format version.
pub const META_FORMAT_VERSION: &str = "format_version";
/// Metadata key of the configuration JSON.
pub const META_CONFIG: &str = "config";

const IN_MEMORY: &str = "<bytes>";

fn corrupt(path: &str, reason: impl std::fmt::Display) -> ModelError {
    ModelError::Checkpoint {
        path: path.to_string(),
        reason: reason.to_string(),
    }
}

fn storage_dtype(dtype: DType) -> Option<Dtype> {
    match dtype {
        DType::F32 => Some(Dtype::F32),
        DType::F64 => Some(Dtype::F64),
        _ => None,
    }
}

fn candle_dtype(dtype: Dtype) -> Option<DType> {
    match dtype {
        Dtype::F32 => Some(DType::F32),
        Dtype::F64 => Some(DType::F64),
        Dtype::BF16 => Some(DType::BF16),
        Dtype::F16 => Some(DType::F16),
        _ => None,
    }
}

/// Little-endian bytes of an f32 or f64 tensor (row-major, on any device).
fn tensor_bytes(name: &str, t: &Tensor) -> Result<Vec<u8>> {
    let flat = t.flatten_all()?.to_device(&Device::Cpu)?;
    match t.dtype() {
        DType::F32 => Ok(flat
            .to_vec1::<f32>()?
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect()),
        DType::F64 => Ok(flat
            .to_vec1::<f64>()?
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect()),
        other => Err(corrupt(
            IN_MEMORY,
            format!("{name}: cannot store dtype {other:?} (f32 and f64 only)"),
        )),
    }
}

/// A checkpoint serialised to bytes: every variable of `varmap` plus the metadata.
///
/// # Errors
/// [`ModelError::Checkpoint`] for an unsupported dtype or a serialisation failure;
/// [`ModelError::Config`] if the configuration cannot be written.
pub fn to_bytes(varmap: &VarMap, config: &NestConfig) -> Result<Vec<u8>> {
    to_bytes_with(varmap, config, &BTreeMap::new())
}

/// As [`to_bytes`], with extra string metadata (for example `run.seed`, `run.command`); the
/// keys `format_version` and `config` are always the checkpoint's own.
///
/// # Errors
/// As [`to_bytes`].
pub fn to_bytes_with(
    varmap: &VarMap,
    config: &NestConfig,
    extra: &BTreeMap<String, String>,
) -> Result<Vec<u8>> {
    let tensors: BTreeMap<String, Tensor> = {
        let vars = varmap
            .data()
            .lock()
            .map_err(|_| corrupt(IN_MEMORY, "the VarMap lock is poisoned"))?;
        vars.iter()
            .map(|(name, var)| (name.clone(), var.as_tensor().clone()))
            .collect()
    };
    let mut metadata: HashMap<String, String> =
        extra.iter().map(|(k, v)| (k.clone(), v.clone())).collect();
    metadata.insert(META_FORMAT_VERSION.to_string(), FORMAT_VERSION.to_string());
    metadata.insert(
        META_CONFIG.to_string(),
        serde_json::to_string(config).map_err(|e| ModelError::Config {
            field: "json",
            reason: e.to_string(),
        })?,
    );
    tensors_to_bytes(&tensors, metadata)
}

/// Any named f32 / f64 tensors and string metadata as safetensors bytes (names sorted).
///
/// # Errors
/// [`ModelError::Checkpoint`] for an unsupported dtype or a serialisation failure.
pub fn tensors_to_bytes(
    tensors: &BTreeMap<String, Tensor>,
    metadata: HashMap<String, String>,
) -> Result<Vec<u8>> {
    let mut stored: BTreeMap<&str, (Dtype, Vec<usize>, Vec<u8>)> = BTreeMap::new();
    for (name, t) in tensors {
        let dtype = storage_dtype(t.dtype()).ok_or_else(|| {
            corrupt(
                IN_MEMORY,
                format!("{name}: cannot store {:?} (f32 and f64 only)", t.dtype()),
            )
        })?;
        stored.insert(name, (dtype, t.dims().to_vec(), tensor_bytes(name, t)?));
    }
    let views = stored
        .iter()
        .map(|(name, (dtype, shape, bytes))| {
            TensorView::new(*dtype, shape.clone(), bytes)
                .map(|v| (name.to_string(), v))
                .map_err(|e| corrupt(IN_MEMORY, format!("{name}: {e}")))
        })
        .collect::<Result<Vec<_>>>()?;
    safetensors::serialize(views, Some(metadata)).map_err(|e| corrupt(IN_MEMORY, e))
}

/// Parses any safetensors bytes into tensors on `device` and the string metadata, without the
/// checkpoint checks (used for training-resume files). `path` names the source in errors.
///
/// # Errors
/// [`ModelError::Checkpoint`] for a truncated or corrupt file or an unsupported dtype.
pub fn read_tensors(
    bytes: &[u8],
    device: &Device,
    path: &str,
) -> Result<(BTreeMap<String, Tensor>, BTreeMap<String, String>)> {
    let (_, header) = SafeTensors::read_metadata(bytes)
        .map_err(|e| corrupt(path, format!("not a valid safetensors file: {e}")))?;
    let meta: BTreeMap<String, String> = header
        .metadata()
        .as_ref()
        .map(|m| m.iter().map(|(k, v)| (k.clone(), v.clone())).collect())
        .unwrap_or_default();
    let st = SafeTensors::deserialize(bytes)
        .map_err(|e| corrupt(path, format!("not a valid safetensors file: {e}")))?;
    let mut tensors = BTreeMap::new();
    for (name, view) in st.tensors() {
        let dtype = candle_dtype(view.dtype()).ok_or_else(|| {
            corrupt(
                path,
                format!("{name}: unsupported dtype {:?}", view.dtype()),
            )
        })?;
        let t = Tensor::from_raw_buffer(view.data(), dtype, view.shape(), device)
            .map_err(|e| corrupt(path, format!("{name}: {e}")))?;
        check_finite(&t, &name, path)?;
        tensors.insert(name, t);
    }
    Ok((tensors, meta))
}

/// [`ModelError::Checkpoint`] naming the tensor and the first element that is NaN or
/// infinite: weights that can only produce non-finite scores are bad input, reported as such
/// when the file is read rather than as a failing sample later.
fn check_finite(t: &Tensor, name: &str, path: &str) -> Result<()> {
    let values = t
        .to_dtype(DType::F64)
        .and_then(|t| t.flatten_all())
        .and_then(|t| t.to_vec1::<f64>())
        .map_err(|e| corrupt(path, format!("{name}: {e}")))?;
    match values.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(i) => Err(corrupt(
            path,
            format!(
                "tensor {name} {:?}: element {i} is {} (non-finite weights)",
                t.dims(),
                values[i]
            ),
        )),
    }
}

/// The configuration a checkpoint's metadata records, read by its format version: format 2
/// with [`NestConfig::from_json`], format 1 (before issue 29) with
/// [`NestConfig::from_v1_json`]. `get` looks a metadata key up; `path` names the file in errors.
///
/// # Errors
/// [`ModelError::Checkpoint`] naming `path` when the version or the configuration is missing,
/// the version is another, or the configuration does not parse or validate.
pub fn config_of<'a>(get: impl Fn(&str) -> Option<&'a str>, path: &str) -> Result<NestConfig> {
    let version =
        get(META_FORMAT_VERSION).ok_or_else(|| corrupt(path, "metadata has no format_version"))?;
    let config_json = get(META_CONFIG).ok_or_else(|| corrupt(path, "metadata has no config"))?;
    match version {
        FORMAT_VERSION => NestConfig::from_json(config_json),
        FORMAT_VERSION_1 => NestConfig::from_v1_json(config_json),
        v => {
            return Err(corrupt(
                path,
                format!(
                    "format_version {v:?}, this build reads {FORMAT_VERSION:?} and \
                     {FORMAT_VERSION_1:?}"
                ),
            ));
        }
    }
    .map_err(|e| corrupt(path, format!("metadata config: {e}")))
}

/// Writes the checkpoint of `varmap` and `config` to `path` (through `<path>.tmp` and a
/// rename, so a crash never leaves a half-written file under `path`; on a failed write the
/// temporary file is removed).
///
/// # Errors
/// As [`to_bytes`], and [`ModelError::Checkpoint`] when the file cannot be written.
pub fn save(varmap: &VarMap, config: &NestConfig, path: impl AsRef<Path>) -> Result<()> {
    crate::fsio::write_atomic(path.as_ref(), &to_bytes(varmap, config)?)
}

/// A parsed checkpoint: its configuration and tensors (on a chosen device).
#[derive(Debug, Clone)]
pub struct Checkpoint {
    /// The configuration the checkpoint was trained with.
    pub config: NestConfig,
    tensors: BTreeMap<String, Tensor>,
    metadata: BTreeMap<String, String>,
}

impl Checkpoint {
    /// Reads and parses the file at `path`.
    ///
    /// # Errors
    /// [`ModelError::Checkpoint`] for an unreadable, truncated or corrupt file, a missing or
    /// different format version, or a configuration that does not parse or validate.
    pub fn read(path: impl AsRef<Path>, device: &Device) -> Result<Self> {
        let path = path.as_ref();
        let name = path.display().to_string();
        let bytes = std::fs::read(path).map_err(|e| corrupt(&name, e))?;
        Self::parse(&bytes, device, &name)
    }

    /// Parses an in-memory checkpoint.
    ///
    /// # Errors
    /// As [`Checkpoint::read`].
    pub fn from_bytes(bytes: &[u8], device: &Device) -> Result<Self> {
        Self::parse(bytes, device, IN_MEMORY)
    }

    fn parse(bytes: &[u8], device: &Device, path: &str) -> Result<Self> {
        let (_, header) = SafeTensors::read_metadata(bytes)
            .map_err(|e| corrupt(path, format!("not a valid safetensors file: {e}")))?;
        let meta = header
            .metadata()
            .as_ref()
            .ok_or_else(|| corrupt(path, "no metadata (format_version, config)"))?;
        let config = config_of(|key| meta.get(key).map(String::as_str), path)?;
        let (tensors, metadata) = read_tensors(bytes, device, path)?;
        Ok(Checkpoint {
            config,
            tensors,
            metadata,
        })
    }

    /// Every string of the file's metadata (`format_version`, `config`, and extras such as
    /// `run.seed`, `run.command`).
    pub fn metadata(&self) -> &BTreeMap<String, String> {
        &self.metadata
    }

    /// Tensor names, sorted.
    pub fn names(&self) -> Vec<&str> {
        self.tensors.keys().map(String::as_str).collect()
    }

    /// One tensor by name.
    pub fn get(&self, name: &str) -> Option<&Tensor> {
        self.tensors.get(name)
    }

    /// Copies every tensor into the variable of the same name, converting the dtype to the
    /// variable's. Nothing is written unless every name and shape matches.
    ///
    /// # Errors
    /// [`ModelError::CheckpointMismatch`] listing every missing, unexpected and
    /// shape-mismatched tensor; [`ModelError::Candle`] if a copy fails.
    pub fn load_into(&self, varmap: &VarMap) -> Result<()> {
        load_tensors_into(&self.tensors, varmap)
    }
}

/// Copies `tensors` into the variables of the same names, converting dtypes; nothing is
/// written unless every name and shape matches.
///
/// # Errors
/// [`ModelError::CheckpointMismatch`] listing every missing, unexpected and shape-mismatched
/// tensor; [`ModelError::Candle`] if a copy fails.
pub fn load_tensors_into(tensors: &BTreeMap<String, Tensor>, varmap: &VarMap) -> Result<()> {
    let vars = varmap
        .data()
        .lock()
        .map_err(|_| corrupt(IN_MEMORY, "the VarMap lock is poisoned"))?;
    let mut missing = Vec::new();
    let mut mismatched = Vec::new();
    for (name, var) in vars.iter() {
        match tensors.get(name) {
            None => missing.push(name.clone()),
            Some(t) if t.dims() != var.dims() => mismatched.push(format!(
                "{name}: file {:?} vs model {:?}",
                t.dims(),
                var.dims()
            )),
            Some(_) => {}
        }
    }
    let mut unexpected: Vec<String> = tensors
        .keys()
        .filter(|n| !vars.contains_key(*n))
        .cloned()
        .collect();
    if !(missing.is_empty() && unexpected.is_empty() && mismatched.is_empty()) {
        missing.sort();
        unexpected.sort();
        mismatched.sort();
        return Err(ModelError::CheckpointMismatch {
            missing,
            unexpected,
            mismatched,
        });
    }
    for (name, var) in vars.iter() {
        if let Some(t) = tensors.get(name) {
            var.set(&t.to_dtype(var.dtype())?.to_device(var.device())?)?;
        }
    }
    Ok(())
}

/// Reads `path` and loads it into `varmap`; returns the stored configuration.
///
/// # Errors
/// As [`Checkpoint::read`] and [`Checkpoint::load_into`].
pub fn load(varmap: &VarMap, path: impl AsRef<Path>) -> Result<NestConfig> {
    let device = {
        let vars = varmap
            .data()
            .lock()
            .map_err(|_| corrupt(IN_MEMORY, "the VarMap lock is poisoned"))?;
        vars.values()
            .next()
            .map_or(Device::Cpu, |v| v.device().clone())
    };
    let ckpt = Checkpoint::read(path, &device)?;
    ckpt.load_into(varmap)?;
    Ok(ckpt.config)
}
