//! `nest_rs.Predictor`: a checkpoint's inference fast path (`nest_model::FastNest`, CPU),
//! evaluated as `cargo xtask eval` evaluates it (η keyed by each sample's id, no noise).
//!
//! # Shapes
//! `predict(batch)` with `agents [B, N, T_h, 8]` → `loc`, `scale [B, K, T_f, 2]` f32 (target
//! frame), `logits`, `probs [B, K]` f32, `world [B, K, T_f, 2]` f64 (world frame: each mode
//! mapped with its sample's frame, the positions `xtask eval` scores); with `hypergraph=True`
//! also `hypergraphs`: per sample `clustering [N, s]`, `incidence [N, s]`,
//! `shortcut [N, s]` (u8), `alpha`, `beta [N]`, the agents' ids.

use std::path::PathBuf;

use candle_core::Device;
use nest_data::Batch;
use nest_model::{Checkpoint, FastNest, world_modes};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::batch::{array, from_dict};
use crate::dataset::to_python;
use crate::error::{data_err, model_err};

/// A loaded checkpoint's fast path (see the [module docs](self)).
#[pyclass(module = "nest_rs", frozen)]
pub struct Predictor {
    pub(crate) fast: FastNest,
    path: PathBuf,
}

#[pymethods]
impl Predictor {
    /// Reads the checkpoint at `path` (safetensors, the project's format: its configuration in
    /// the metadata). `eval_seed`: the evaluation seed of η's draws (0, as `xtask eval`).
    ///
    /// Raises `nest_rs.ModelError` for a file that does not read or a model the fast path
    /// does not compute.
    #[new]
    #[pyo3(signature = (path, *, eval_seed = 0))]
    fn new(py: Python<'_>, path: PathBuf, eval_seed: u64) -> PyResult<Self> {
        let fast = py
            .detach(|| -> nest_model::Result<FastNest> {
                let ckpt = Checkpoint::read(&path, &Device::Cpu)?;
                Ok(FastNest::from_checkpoint(&ckpt)?.with_eval_seed(eval_seed))
            })
            .map_err(model_err)?;
        Ok(Predictor { fast, path })
    }

    fn __repr__(&self) -> String {
        format!(
            "nest_rs.Predictor({}, K = {}, t_h = {}, t_f = {})",
            self.path.display(),
            self.fast.modes(),
            self.fast.config().t_h,
            self.fast.config().t_f
        )
    }

    /// `K`, the number of modes.
    #[getter]
    fn modes(&self) -> usize {
        self.fast.modes()
    }

    /// The model's name in tables (`nest`, ...).
    #[getter]
    fn name(&self) -> String {
        nest_eval::Predictor::name(&self.fast)
    }

    /// The model's configuration (`NestConfig` as a dict).
    #[getter]
    fn config<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_python(py, self.fast.config())
    }

    /// Predicts a batch dict (see the [module docs](self)); the GIL is released while the
    /// model runs on rayon's threads.
    ///
    /// Raises `KeyError` / `ValueError` for a malformed batch, `nest_rs.ModelError` for one the
    /// model cannot take (another history length, too many agents ...).
    #[pyo3(signature = (batch, *, hypergraph = false))]
    fn predict<'py>(
        &self,
        py: Python<'py>,
        batch: &Bound<'py, PyDict>,
        hypergraph: bool,
    ) -> PyResult<Bound<'py, PyDict>> {
        let collated = from_dict(batch)?;
        let batch: Batch = collated.into_batch(&Device::Cpu).map_err(data_err)?;
        let t_f = self.fast.config().t_f;
        let horizon = batch.future.dim(1).map_err(|e| model_err(e.into()))?;
        if horizon != t_f {
            return Err(model_err(nest_model::ModelError::Shape {
                what: "future",
                expected: format!("[B, T_f={t_f}, 2] (the model predicts t_f = {t_f} steps)"),
                got: vec![batch.len(), horizon, 2],
            }));
        }
        let out = py.detach(|| self.fast.forward(&batch)).map_err(model_err)?;
        let (b, k, tf) = (out.batch, out.modes, out.horizon);
        let wide = |v: &[f32]| -> Vec<f64> { v.iter().map(|&x| f64::from(x)).collect() };
        let modes = world_modes(
            &wide(&out.loc),
            &wide(&out.scale),
            &wide(&out.probs),
            &batch.transforms,
            k,
            tf,
        );
        let mut world = Vec::with_capacity(b * k * tf * 2);
        for sample in &modes {
            for mode in sample {
                for p in &mode.xy {
                    world.extend_from_slice(p);
                }
            }
        }
        let d = PyDict::new(py);
        if hypergraph {
            let n = batch.agents.dim(1).map_err(|e| model_err(e.into()))?;
            let list = PyList::empty(py);
            for (bi, h) in out.hypergraphs.into_iter().enumerate() {
                let s = h.clustering.len().checked_div(n).unwrap_or(0);
                let g = PyDict::new(py);
                g.set_item(
                    "agent_ids",
                    batch.agent_ids.get(bi).cloned().unwrap_or_default(),
                )?;
                g.set_item("clustering", array(py, h.clustering, &[n, s])?)?;
                g.set_item("incidence", array(py, h.incidence, &[n, s])?)?;
                g.set_item("shortcut", array(py, h.shortcut, &[n, s])?)?;
                g.set_item("alpha", array(py, h.alpha, &[n])?)?;
                g.set_item("beta", array(py, h.beta, &[n])?)?;
                list.append(g)?;
            }
            d.set_item("hypergraphs", list)?;
        }
        d.set_item("loc", array(py, out.loc, &[b, k, tf, 2])?)?;
        d.set_item("scale", array(py, out.scale, &[b, k, tf, 2])?)?;
        d.set_item("logits", array(py, out.logits, &[b, k])?)?;
        d.set_item("probs", array(py, out.probs, &[b, k])?)?;
        d.set_item("world", array(py, world, &[b, k, tf, 2])?)?;
        Ok(d)
    }
}
