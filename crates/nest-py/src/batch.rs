//! Batch dicts: [`nest_data::Collated`] buffers as numpy arrays and back, and the batch file
//! (`nest_data::batch_file`) read and written from Python.
//!
//! # Shapes
//! See the [crate docs](crate): `agents [B, N, T_h, 8]`, `agent_mask [B, N, T_h]`,
//! `agent_valid`, `agent_class [B, N]`, `lanes [B, L, P, 4]`, `lane_valid [B, L]`,
//! `future [B, T_f, 2]`, `future_mask [B, T_f]`, `frames [B, 3]`, `future_world [B, T_f, 2]`,
//! `history_world [B, T_h, 2]`.
//!
//! The float buffers move into numpy (`PyArray::from_vec`, then a reshape that is a view):
//! no copy. `agent_class` is widened to i64 (PyTorch's index dtype, as in the batch file).

use std::collections::BTreeMap;
use std::path::PathBuf;

use candle_core::Device;
use nest_data::sample::{AGENT_FEATURES, FEAT_X, FEAT_Y};
use nest_data::{AgentClass, Batch, Collated, Frame2};
use numpy::{PyArray1, PyArrayMethods, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::error::{data_err, value_err};

/// `values` as a numpy array of `shape` (moved, not copied).
pub(crate) fn array<'py, T: numpy::Element>(
    py: Python<'py>,
    values: Vec<T>,
    shape: &[usize],
) -> PyResult<Bound<'py, PyAny>> {
    Ok(PyArray1::from_vec(py, values)
        .reshape(shape.to_vec())?
        .into_any())
}

/// World positions of the local points `xy` (flat `[.., 2]`) under `frame`, NaN where `mask`
/// is 0: what `Sample::future_world` / `history_world` compute (the same f64 operations).
fn world(xy: &[f32], mask: &[f32], stride: usize, frame: &Frame2, out: &mut Vec<f64>) {
    for (t, &m) in mask.iter().enumerate() {
        if m > 0.5 {
            let p = frame.to_world([f64::from(xy[t * stride]), f64::from(xy[t * stride + 1])]);
            out.extend_from_slice(&p);
        } else {
            out.extend_from_slice(&[f64::NAN, f64::NAN]);
        }
    }
}

/// The batch dict of `c` (see the [module docs](self)).
///
/// # Errors
/// A numpy or dict error.
pub fn to_dict(py: Python<'_>, c: Collated) -> PyResult<Bound<'_, PyDict>> {
    let (b, n, th, tf, l, p) = (c.b, c.n, c.th, c.tf, c.l, c.p);
    // The derived fields first, while the buffers are ours.
    let mut future_world = Vec::with_capacity(b * tf * 2);
    let mut history_world = Vec::with_capacity(b * th * 2);
    let mut frames = Vec::with_capacity(b * 3);
    let mut classes = Vec::with_capacity(b);
    for (bi, frame) in c.transforms.iter().enumerate() {
        world(
            &c.future[bi * tf * 2..(bi + 1) * tf * 2],
            &c.future_mask[bi * tf..(bi + 1) * tf],
            2,
            frame,
            &mut future_world,
        );
        let target = bi * n; // agent 0 of sample bi
        let feats = &c.agents[target * th * AGENT_FEATURES..(target + 1) * th * AGENT_FEATURES];
        debug_assert_eq!(FEAT_Y, FEAT_X + 1);
        world(
            &feats[FEAT_X..],
            &c.agent_mask[target * th..(target + 1) * th],
            AGENT_FEATURES,
            frame,
            &mut history_world,
        );
        frames.extend_from_slice(&[frame.origin[0], frame.origin[1], frame.heading]);
        let class = AgentClass::ALL
            .get(c.agent_class[target] as usize)
            .map_or("other", |k| k.name());
        classes.push(class);
    }
    let d = PyDict::new(py);
    d.set_item("agents", array(py, c.agents, &[b, n, th, AGENT_FEATURES])?)?;
    d.set_item("agent_mask", array(py, c.agent_mask, &[b, n, th])?)?;
    d.set_item("agent_valid", array(py, c.agent_valid, &[b, n])?)?;
    let class: Vec<i64> = c.agent_class.iter().map(|&k| i64::from(k)).collect();
    d.set_item("agent_class", array(py, class, &[b, n])?)?;
    if l > 0 && p > 0 {
        d.set_item("lanes", array(py, c.lanes, &[b, l, p, 4])?)?;
        d.set_item("lane_valid", array(py, c.lane_valid, &[b, l])?)?;
    }
    d.set_item("future", array(py, c.future, &[b, tf, 2])?)?;
    d.set_item("future_mask", array(py, c.future_mask, &[b, tf])?)?;
    d.set_item("frames", array(py, frames, &[b, 3])?)?;
    d.set_item("future_world", array(py, future_world, &[b, tf, 2])?)?;
    d.set_item("history_world", array(py, history_world, &[b, th, 2])?)?;
    d.set_item("sample_ids", PyList::new(py, &c.sample_ids)?)?;
    d.set_item("agent_ids", PyList::new(py, &c.agent_ids)?)?;
    d.set_item("classes", PyList::new(py, classes)?)?;
    d.set_item("dt", c.dt)?;
    Ok(d)
}

/// A required item of a batch dict.
fn item<'py>(d: &Bound<'py, PyDict>, key: &str) -> PyResult<Bound<'py, PyAny>> {
    d.get_item(key)?
        .ok_or_else(|| pyo3::exceptions::PyKeyError::new_err(format!("batch has no {key:?}")))
}

/// A float array of the batch with its shape, copied out (it may not be contiguous).
fn floats(d: &Bound<'_, PyDict>, key: &str) -> PyResult<(Vec<f32>, Vec<usize>)> {
    let any = item(d, key)?;
    let arr: PyReadonlyArrayDyn<'_, f32> = any.extract().map_err(|_| {
        value_err(format!(
            "batch[{key:?}] must be a numpy float32 array (use .astype(numpy.float32); a torch \
             tensor: .numpy())"
        ))
    })?;
    let shape = arr.shape().to_vec();
    Ok((arr.as_array().iter().copied().collect(), shape))
}

/// `shape` must equal `want` (with the names of its axes for the message).
fn check_shape(key: &str, shape: &[usize], want: &[usize], axes: &str) -> PyResult<()> {
    if shape != want {
        return Err(value_err(format!(
            "batch[{key:?}] has shape {shape:?}, expected {want:?} ({axes})"
        )));
    }
    Ok(())
}

/// The [`Collated`] buffers of a batch dict (arrays of the batch-file fields, `frames`,
/// `sample_ids`, `dt`; `agent_ids` optional).
///
/// # Errors
/// `KeyError` for a missing field, `ValueError` for a wrong dtype, shape or class index.
pub fn from_dict(d: &Bound<'_, PyDict>) -> PyResult<Collated> {
    let (agents, shape) = floats(d, "agents")?;
    let [b, n, th, _] = shape[..] else {
        return Err(value_err(format!(
            "batch[\"agents\"] must have 4 axes [B, N, T_h, 8], has shape {shape:?}"
        )));
    };
    check_shape(
        "agents",
        &shape,
        &[b, n, th, AGENT_FEATURES],
        "B, N, T_h, 8",
    )?;
    let (agent_mask, s) = floats(d, "agent_mask")?;
    check_shape("agent_mask", &s, &[b, n, th], "B, N, T_h")?;
    let (agent_valid, s) = floats(d, "agent_valid")?;
    check_shape("agent_valid", &s, &[b, n], "B, N")?;
    let class_any = item(d, "agent_class")?;
    let class: PyReadonlyArrayDyn<'_, i64> = class_any
        .extract()
        .map_err(|_| value_err("batch[\"agent_class\"] must be a numpy int64 array"))?;
    check_shape("agent_class", class.shape(), &[b, n], "B, N")?;
    let agent_class = class
        .as_array()
        .iter()
        .map(|&k| {
            u32::try_from(k)
                .ok()
                .filter(|&k| (k as usize) < AgentClass::ALL.len())
                .ok_or_else(|| value_err(format!("batch[\"agent_class\"] holds {k}, not 0..4")))
        })
        .collect::<PyResult<Vec<u32>>>()?;
    let (future, s) = floats(d, "future")?;
    let tf = s.get(1).copied().unwrap_or(0);
    check_shape("future", &s, &[b, tf, 2], "B, T_f, 2")?;
    let (future_mask, s) = floats(d, "future_mask")?;
    check_shape("future_mask", &s, &[b, tf], "B, T_f")?;
    let (lanes, lane_valid, l, p) = match (d.get_item("lanes")?, d.get_item("lane_valid")?) {
        (Some(_), Some(_)) => {
            let (lanes, s) = floats(d, "lanes")?;
            let (l, p) = (
                s.get(1).copied().unwrap_or(0),
                s.get(2).copied().unwrap_or(0),
            );
            check_shape("lanes", &s, &[b, l, p, 4], "B, L, P, 4")?;
            let (lane_valid, s) = floats(d, "lane_valid")?;
            check_shape("lane_valid", &s, &[b, l], "B, L")?;
            (lanes, lane_valid, l, p)
        }
        (None, None) => (Vec::new(), Vec::new(), 0, 0),
        _ => {
            return Err(value_err(
                "batch has one of lanes / lane_valid without the other",
            ));
        }
    };
    let frames_any = item(d, "frames")?;
    let frames: PyReadonlyArrayDyn<'_, f64> = frames_any
        .extract()
        .map_err(|_| value_err("batch[\"frames\"] must be a numpy float64 array [B, 3]"))?;
    check_shape(
        "frames",
        frames.shape(),
        &[b, 3],
        "B, origin_x origin_y heading",
    )?;
    let fr: Vec<f64> = frames.as_array().iter().copied().collect();
    let transforms = fr
        .chunks_exact(3)
        .map(|c| Frame2::new([c[0], c[1]], c[2]))
        .collect();
    let sample_ids: Vec<String> = item(d, "sample_ids")?.extract()?;
    if sample_ids.len() != b {
        return Err(value_err(format!(
            "batch[\"sample_ids\"] has {} ids for B = {b} samples",
            sample_ids.len()
        )));
    }
    let agent_ids: Vec<Vec<String>> = match d.get_item("agent_ids")? {
        Some(ids) => ids.extract()?,
        None => vec![Vec::new(); b],
    };
    let dt: f64 = item(d, "dt")?.extract()?;
    Ok(Collated {
        b,
        n,
        th,
        tf,
        l,
        p,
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
        transforms,
        dt,
    })
}

/// Reads a batch file (`cargo xtask data batch`, `nest_torch.io`) as a batch dict; its extra
/// metadata entries (the command that wrote it, ...) under `"metadata"`.
///
/// Raises `nest_rs.DataError` for an unreadable or malformed file.
#[pyfunction]
pub fn read_batch(py: Python<'_>, path: PathBuf) -> PyResult<Bound<'_, PyDict>> {
    let (batch, meta) = py
        .detach(|| Batch::read_safetensors(&path, &Device::Cpu))
        .map_err(data_err)?;
    let d = to_dict(py, Collated::from_batch(&batch).map_err(data_err)?)?;
    let extra: BTreeMap<&String, &String> = meta
        .iter()
        .filter(|(k, _)| {
            !["format", "sample_ids", "agent_ids", "frames", "dt"].contains(&k.as_str())
        })
        .collect();
    d.set_item("metadata", extra.into_pyobject(py)?)?;
    Ok(d)
}

/// Writes a batch dict as a batch file, with `extra` string metadata.
///
/// Raises `ValueError` for a malformed batch, `nest_rs.DataError` when writing fails or
/// `extra` uses a reserved key.
#[pyfunction]
#[pyo3(signature = (batch, path, extra = None))]
pub fn write_batch(
    py: Python<'_>,
    batch: &Bound<'_, PyDict>,
    path: PathBuf,
    extra: Option<BTreeMap<String, String>>,
) -> PyResult<()> {
    let c = from_dict(batch)?;
    py.detach(|| -> nest_data::Result<()> {
        c.into_batch(&Device::Cpu)?
            .write_safetensors(&path, &extra.unwrap_or_default())
    })
    .map_err(data_err)
}
