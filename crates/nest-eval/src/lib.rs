//! # nest-eval
//!
//! The standard trajectory prediction metrics computed exactly as the reference implementations
//! compute them (nuscenes-devkit minADE_k / minFDE_k / MissRate_k, CS-LSTM-style RMSE per horizon
//! step, Laplace-mixture NLL, Argoverse 2 brier-minFDE), physics baselines behind the same
//! predictor interface as the model, scoring of any model's predictions file, and reports.
//!
//! The metrics are filled in by the evaluation issue; this crate currently provides its error
//! type so that the rest of the workspace can depend on it.

mod error;

pub use error::{EvalError, Result};
