//! The Python exceptions of the module and the conversions of each crate's error into them:
//! `nest_rs.NestError` ⊃ `DataError` (nest-data), `ModelError` (nest-model), `EvalError`
//! (nest-eval), each carrying the Rust message unchanged (file, line, column, tensor).

use pyo3::prelude::*;

pyo3::create_exception!(
    nest_rs,
    NestError,
    pyo3::exceptions::PyException,
    "The base of every error raised by nest's Rust crates."
);
pyo3::create_exception!(
    nest_rs,
    DataError,
    NestError,
    "A nest-data error: a damaged or missing file (with its path, row and column), a bad option."
);
pyo3::create_exception!(
    nest_rs,
    ModelError,
    NestError,
    "A nest-model error: a checkpoint that does not read, a batch the model cannot take."
);
pyo3::create_exception!(
    nest_rs,
    EvalError,
    NestError,
    "A nest-eval error: predictions or ground truth that cannot be scored."
);

/// A nest-data error as `nest_rs.DataError`.
pub(crate) fn data_err(e: nest_data::DataError) -> PyErr {
    DataError::new_err(e.to_string())
}

/// A nest-model error as `nest_rs.ModelError`.
pub(crate) fn model_err(e: nest_model::ModelError) -> PyErr {
    ModelError::new_err(e.to_string())
}

/// A nest-eval error as `nest_rs.EvalError`.
pub(crate) fn eval_err(e: nest_eval::EvalError) -> PyErr {
    EvalError::new_err(e.to_string())
}

/// A `ValueError` with `message`.
pub(crate) fn value_err(message: impl Into<String>) -> PyErr {
    pyo3::exceptions::PyValueError::new_err(message.into())
}
