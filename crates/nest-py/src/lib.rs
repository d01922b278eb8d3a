//! `nest_rs`: nest's data pipeline, inference fast path and metrics as a Python module.
//!
//! The Rust crates do the work; this crate only converts. Every dataset adapter of
//! `nest-data` opens through [`nest_data::registry::Source::with_options`] with the options of
//! `cargo xtask` ([`dataset::Dataset`]); batches are [`nest_data::Collated`] buffers handed to
//! numpy without a copy ([`batch`]); `Predictor` is `nest_model::FastNest` ([`predictor`]);
//! `metrics` / `evaluate` are `nest_eval`'s accumulator ([`metrics`]). The Python package
//! `python/nest_rs` re-exports this native module `nest_rs._native` and carries its type
//! stubs.
//!
//! # Shapes
//! A batch dict holds `agents [B, N, T_h, 8]` f32, `agent_mask [B, N, T_h]` f32,
//! `agent_valid [B, N]` f32, `agent_class [B, N]` i64, `lanes [B, L, P, 4]` and
//! `lane_valid [B, L]` f32 (only when some sample has lanes), `future [B, T_f, 2]` f32,
//! `future_mask [B, T_f]` f32 (the batch file's tensors, byte for byte), `frames [B, 3]` f64
//! (`origin_x, origin_y, heading`), `future_world [B, T_f, 2]` and `history_world [B, T_h, 2]`
//! f64 (NaN where unannotated), `sample_ids [B]`, `agent_ids [B][n_b]`, `classes [B]`, `dt`.
//!
//! # Errors
//! Every Rust error becomes a Python exception carrying its message (file, line, column,
//! tensor): `nest_rs.DataError`, `ModelError`, `EvalError`, all subclasses of
//! `nest_rs.NestError`; arguments of the wrong type or shape raise `ValueError` /
//! `TypeError`. Nothing panics on user data.

use pyo3::prelude::*;

pub mod batch;
pub mod dataset;
pub mod error;
pub mod metrics;
pub mod predictor;

use error::{DataError, EvalError, ModelError, NestError};

/// The native module.
#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("NestError", py.get_type::<NestError>())?;
    m.add("DataError", py.get_type::<DataError>())?;
    m.add("ModelError", py.get_type::<ModelError>())?;
    m.add("EvalError", py.get_type::<EvalError>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_class::<dataset::Dataset>()?;
    m.add_class::<dataset::BatchIterator>()?;
    m.add_class::<predictor::Predictor>()?;
    m.add_function(wrap_pyfunction!(batch::read_batch, m)?)?;
    m.add_function(wrap_pyfunction!(batch::write_batch, m)?)?;
    m.add_function(wrap_pyfunction!(metrics::metrics, m)?)?;
    m.add_function(wrap_pyfunction!(metrics::evaluate, m)?)?;
    m.add_function(wrap_pyfunction!(dataset::generate_highd, m)?)?;
    Ok(())
}
