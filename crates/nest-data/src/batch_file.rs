//! Collated batches as safetensors files: the exchange format of a batch between the Rust
//! model, the PyTorch twin (`python/nest_torch`) and the golden vectors under `tests/golden/`.
//!
//! A file holds the tensors of a [`Batch`] under their field names, every float as f32 and
//! `agent_class` as i64 (PyTorch's index dtype), plus the string metadata:
//!
//! | key | value |
//! |---|---|
//! | `format` | [`BATCH_FORMAT`] |
//! | `sample_ids` | JSON list of the `B` sample ids |
//! | `agent_ids` | JSON list of `B` lists of agent ids (real agents only) |
//! | `frames` | JSON list of `B` `[origin_x, origin_y, heading]` (world frame of each target) |
//! | `dt` | seconds between steps, Rust's shortest round-trip decimal of the f64 |
//!
//! and any extra entries the writer passes (for example the command that made the file).
//!
//! # Shapes
//! `agents [B, N, T_h, 8]`, `agent_mask [B, N, T_h]`, `agent_valid [B, N]`,
//! `agent_class [B, N]` (i64 on disk, u32 in the [`Batch`]), optional `lanes [B, L, P, 4]` and
//! `lane_valid [B, L]`, `future [B, T_f, 2]`, `future_mask [B, T_f]`.

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use candle_core::{DType, Device, Tensor};
use safetensors::tensor::TensorView;
use safetensors::{Dtype, SafeTensors};

use crate::batch::Batch;
use crate::error::{DataError, Result};
use crate::frame::Frame2;

/// The value of the `format` metadata key of a batch file.
pub const BATCH_FORMAT: &str = "nest-batch-1";

fn bad(path: &Path, what: impl Into<String>) -> DataError {
    DataError::Record {
        path: path.to_path_buf(),
        record: "batch file".into(),
        field: "header".into(),
        message: what.into(),
    }
}

fn record(path: &Path, field: &str, message: impl Into<String>) -> DataError {
    DataError::Record {
        path: path.to_path_buf(),
        record: "batch file".into(),
        field: field.into(),
        message: message.into(),
    }
}

/// One stored tensor: name, dtype, shape, little-endian bytes.
type Stored = (&'static str, Dtype, Vec<usize>, Vec<u8>);

/// The batch's tensors as stored, in [`Batch`] field order (`lanes`, `lane_valid` only when
/// the batch has both).
fn stored(batch: &Batch) -> Result<Vec<Stored>> {
    let lanes = match (&batch.lanes, &batch.lane_valid) {
        (Some(l), Some(v)) => Some((l, v)),
        _ => None,
    };
    let tensors = [
        ("agents", Some(&batch.agents)),
        ("agent_mask", Some(&batch.agent_mask)),
        ("agent_valid", Some(&batch.agent_valid)),
        ("agent_class", Some(&batch.agent_class)),
        ("lanes", lanes.map(|(l, _)| l)),
        ("lane_valid", lanes.map(|(_, v)| v)),
        ("future", Some(&batch.future)),
        ("future_mask", Some(&batch.future_mask)),
    ];
    let mut out = Vec::with_capacity(tensors.len());
    for (name, t) in tensors {
        let Some(t) = t else { continue };
        let flat = t.flatten_all()?;
        let (dtype, bytes): (Dtype, Vec<u8>) = if name == "agent_class" {
            let values = flat.to_dtype(DType::I64)?.to_vec1::<i64>()?;
            (
                Dtype::I64,
                values.iter().flat_map(|v| v.to_le_bytes()).collect(),
            )
        } else {
            let values = flat.to_dtype(DType::F32)?.to_vec1::<f32>()?;
            (
                Dtype::F32,
                values.iter().flat_map(|v| v.to_le_bytes()).collect(),
            )
        };
        out.push((name, dtype, t.dims().to_vec(), bytes));
    }
    Ok(out)
}

impl Batch {
    /// The batch as safetensors bytes (see the module docs), with `extra` metadata entries
    /// (which must not use the reserved keys).
    ///
    /// # Errors
    /// [`DataError::Tensor`] when a tensor cannot be read; [`DataError::InvalidConfig`] when
    /// `extra` uses a reserved key or serialisation fails.
    pub fn to_safetensors(&self, extra: &BTreeMap<String, String>) -> Result<Vec<u8>> {
        let reserved = ["format", "sample_ids", "agent_ids", "frames", "dt"];
        if let Some(k) = extra.keys().find(|k| reserved.contains(&k.as_str())) {
            return Err(DataError::InvalidConfig {
                what: "batch file",
                field: "metadata",
                reason: format!("`{k}` is written by the batch itself"),
            });
        }
        let json = |v: serde_json::Result<String>| {
            v.map_err(|e| DataError::InvalidConfig {
                what: "batch file",
                field: "metadata",
                reason: e.to_string(),
            })
        };
        let mut meta: HashMap<String, String> = extra.clone().into_iter().collect();
        meta.insert("format".into(), BATCH_FORMAT.into());
        meta.insert(
            "sample_ids".into(),
            json(serde_json::to_string(&self.sample_ids))?,
        );
        meta.insert(
            "agent_ids".into(),
            json(serde_json::to_string(&self.agent_ids))?,
        );
        let frames: Vec<[f64; 3]> = self
            .transforms
            .iter()
            .map(|f| [f.origin[0], f.origin[1], f.heading])
            .collect();
        meta.insert("frames".into(), json(serde_json::to_string(&frames))?);
        meta.insert("dt".into(), format!("{}", self.dt));
        let tensors = stored(self)?;
        let views = tensors
            .iter()
            .map(|(name, dtype, shape, bytes)| {
                TensorView::new(*dtype, shape.clone(), bytes)
                    .map(|v| (name.to_string(), v))
                    .map_err(|e| DataError::InvalidConfig {
                        what: "batch file",
                        field: "tensors",
                        reason: format!("{name}: {e}"),
                    })
            })
            .collect::<Result<Vec<_>>>()?;
        safetensors::serialize(views, Some(meta)).map_err(|e| DataError::InvalidConfig {
            what: "batch file",
            field: "tensors",
            reason: e.to_string(),
        })
    }

    /// Writes [`Batch::to_safetensors`] to `path`.
    ///
    /// # Errors
    /// As [`Batch::to_safetensors`], and [`DataError::Io`] when the file cannot be written.
    pub fn write_safetensors(&self, path: &Path, extra: &BTreeMap<String, String>) -> Result<()> {
        let bytes = self.to_safetensors(extra)?;
        std::fs::write(path, bytes).map_err(|source| DataError::Io {
            path: path.to_path_buf(),
            source,
        })
    }

    /// Reads a batch file onto `device`; returns the batch and the file's whole metadata.
    ///
    /// # Errors
    /// [`DataError::Io`] when the file cannot be read; [`DataError::Record`] naming the file
    /// and the tensor or metadata key for anything missing, of the wrong dtype or shape.
    pub fn read_safetensors(
        path: &Path,
        device: &Device,
    ) -> Result<(Batch, BTreeMap<String, String>)> {
        let bytes = std::fs::read(path).map_err(|source| DataError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Batch::from_safetensors(&bytes, path, device)
    }

    /// Parses batch-file bytes (`path` names the source in errors).
    ///
    /// # Errors
    /// As [`Batch::read_safetensors`].
    pub fn from_safetensors(
        bytes: &[u8],
        path: &Path,
        device: &Device,
    ) -> Result<(Batch, BTreeMap<String, String>)> {
        let (_, header) = SafeTensors::read_metadata(bytes)
            .map_err(|e| bad(path, format!("not a safetensors file: {e}")))?;
        let meta: BTreeMap<String, String> = header
            .metadata()
            .as_ref()
            .map(|m| m.iter().map(|(k, v)| (k.clone(), v.clone())).collect())
            .unwrap_or_default();
        match meta.get("format").map(String::as_str) {
            Some(BATCH_FORMAT) => {}
            other => {
                return Err(record(
                    path,
                    "format",
                    format!("expected {BATCH_FORMAT:?}, found {other:?}"),
                ));
            }
        }
        let st = SafeTensors::deserialize(bytes)
            .map_err(|e| bad(path, format!("not a safetensors file: {e}")))?;
        let get = |name: &str, dtype: Dtype, rank: usize| -> Result<Option<Tensor>> {
            let view = match st.tensor(name) {
                Ok(v) => v,
                Err(_) => return Ok(None),
            };
            if view.dtype() != dtype || view.shape().len() != rank {
                return Err(record(
                    path,
                    name,
                    format!(
                        "expected {dtype:?} of rank {rank}, found {:?} {:?}",
                        view.dtype(),
                        view.shape()
                    ),
                ));
            }
            let candle = match dtype {
                Dtype::I64 => DType::I64,
                _ => DType::F32,
            };
            Ok(Some(Tensor::from_raw_buffer(
                view.data(),
                candle,
                view.shape(),
                device,
            )?))
        };
        let need = |name: &str, dtype: Dtype, rank: usize| -> Result<Tensor> {
            get(name, dtype, rank)?.ok_or_else(|| record(path, name, "tensor missing"))
        };
        let agents = need("agents", Dtype::F32, 4)?;
        let agent_mask = need("agent_mask", Dtype::F32, 3)?;
        let agent_valid = need("agent_valid", Dtype::F32, 2)?;
        let agent_class = need("agent_class", Dtype::I64, 2)?.to_dtype(DType::U32)?;
        let future = need("future", Dtype::F32, 3)?;
        let future_mask = need("future_mask", Dtype::F32, 2)?;
        let lanes = get("lanes", Dtype::F32, 4)?;
        let lane_valid = get("lane_valid", Dtype::F32, 2)?;
        if lanes.is_some() != lane_valid.is_some() {
            return Err(record(
                path,
                "lanes",
                "`lanes` and `lane_valid` must come together",
            ));
        }
        let (b, n, th, _) = agents.dims4()?;
        let shapes: [(&str, &Tensor, Vec<usize>); 5] = [
            ("agent_mask", &agent_mask, vec![b, n, th]),
            ("agent_valid", &agent_valid, vec![b, n]),
            ("agent_class", &agent_class, vec![b, n]),
            ("future", &future, vec![b, future.dim(1)?, 2]),
            ("future_mask", &future_mask, vec![b, future.dim(1)?]),
        ];
        for (name, t, want) in shapes {
            if t.dims() != want.as_slice() {
                return Err(record(
                    path,
                    name,
                    format!("shape {:?}, expected {want:?}", t.dims()),
                ));
            }
        }
        let text = |key: &str| -> Result<&String> {
            meta.get(key)
                .ok_or_else(|| record(path, key, "metadata key missing"))
        };
        let parse = |key: &str, e: serde_json::Error| record(path, key, e.to_string());
        let sample_ids: Vec<String> =
            serde_json::from_str(text("sample_ids")?).map_err(|e| parse("sample_ids", e))?;
        let agent_ids: Vec<Vec<String>> =
            serde_json::from_str(text("agent_ids")?).map_err(|e| parse("agent_ids", e))?;
        let frames: Vec<[f64; 3]> =
            serde_json::from_str(text("frames")?).map_err(|e| parse("frames", e))?;
        let dt: f64 = text("dt")?
            .parse()
            .map_err(|e| record(path, "dt", format!("{e}")))?;
        for (key, len) in [
            ("sample_ids", sample_ids.len()),
            ("agent_ids", agent_ids.len()),
            ("frames", frames.len()),
        ] {
            if len != b {
                return Err(record(
                    path,
                    key,
                    format!("{len} entries for a batch of {b}"),
                ));
            }
        }
        let batch = Batch {
            agents,
            agent_mask,
            agent_valid,
            agent_class,
            lanes,
            lane_valid,
            future,
            future_mask,
            sample_ids,
            agent_ids,
            transforms: frames
                .iter()
                .map(|f| Frame2::new([f[0], f[1]], f[2]))
                .collect(),
            dt,
        };
        Ok((batch, meta))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synthetic;

    #[test]
    fn round_trip_keeps_every_field() {
        let samples = synthetic::crowd_samples(5, 0..3, 8, 12, 7).unwrap();
        let batch = Batch::collate(&samples, &Device::Cpu).unwrap();
        let mut extra = BTreeMap::new();
        extra.insert("command".to_string(), "test".to_string());
        let bytes = batch.to_safetensors(&extra).unwrap();
        let (back, meta) = Batch::from_safetensors(&bytes, Path::new("mem"), &Device::Cpu).unwrap();
        assert_eq!(meta["command"], "test");
        assert_eq!(back.sample_ids, batch.sample_ids);
        assert_eq!(back.agent_ids, batch.agent_ids);
        assert_eq!(back.dt, batch.dt);
        for (a, b) in back.transforms.iter().zip(&batch.transforms) {
            assert_eq!(a.origin, b.origin);
            assert_eq!(a.heading, b.heading);
        }
        let same = |x: &Tensor, y: &Tensor| {
            assert_eq!(x.dims(), y.dims());
            let x = x.to_dtype(DType::F64).unwrap().flatten_all().unwrap();
            let y = y.to_dtype(DType::F64).unwrap().flatten_all().unwrap();
            assert_eq!(x.to_vec1::<f64>().unwrap(), y.to_vec1::<f64>().unwrap());
        };
        same(&back.agents, &batch.agents);
        same(&back.agent_mask, &batch.agent_mask);
        same(&back.agent_valid, &batch.agent_valid);
        same(&back.agent_class, &batch.agent_class);
        same(&back.future, &batch.future);
        same(&back.future_mask, &batch.future_mask);
        assert_eq!(back.agent_class.dtype(), DType::U32);
    }

    #[test]
    fn reserved_keys_and_foreign_files_are_refused() {
        let samples = synthetic::crowd_samples(3, 0..1, 8, 12, 1).unwrap();
        let batch = Batch::collate(&samples, &Device::Cpu).unwrap();
        let mut extra = BTreeMap::new();
        extra.insert("dt".to_string(), "0.1".to_string());
        assert!(batch.to_safetensors(&extra).is_err());
        let views: Vec<(String, TensorView)> = Vec::new();
        let foreign = safetensors::serialize(views, None).unwrap();
        let err = Batch::from_safetensors(&foreign, Path::new("x.safetensors"), &Device::Cpu)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("x.safetensors") && err.contains("format"),
            "{err}"
        );
    }
}
