//! # nest-eval
//!
//! The standard trajectory prediction metrics computed exactly as the reference implementations
//! compute them, physics baselines, scoring of any model's predictions file, and reports.
//!
//! * [`metrics`]: per-sample minADE_k / minFDE_k / miss (nuscenes-devkit semantics, ties in
//!   probability ranked as the devkit ranks them), squared errors per step, Laplace-mixture
//!   NLL, brier-minFDE; masked ground truth.
//! * [`accumulate`]: streaming [`Accumulator`]s that merge across threads and give
//!   bit-identical [`Summary`]s for any thread count ([`exact_sum`]); breakdowns per agent class
//!   and per horizon step; CS-LSTM-style RMSE at 1..5 s.
//! * [`predictions`]: the JSON Lines predictions format and [`score_file`].
//! * [`baselines`]: constant velocity / acceleration, CTRV and multi-modal constant velocity.
//! * [`predictor`]: the [`Predictor`] interface (batch in, world-frame modes out) that the
//!   baselines and the model implement, and [`predictor::predict_dataset`].
//! * [`report`] and [`plot`]: Markdown / JSON tables and the per-horizon error plot (PNG, SVG).
//!
//! The numbers are cross-checked against golden vectors from nuscenes-devkit, a NumPy
//! transcription of the CS-LSTM evaluation and SciPy (`tests/golden/`, `scripts/golden.py`).

pub mod accumulate;
pub mod baselines;
mod error;
pub mod exact_sum;
pub mod metrics;
pub mod plot;
pub mod predictions;
pub mod predictor;
pub mod report;

pub use accumulate::{Accumulator, AtK, Evaluation, MetricsConfig, RmseAt, StepStats, Summary};
pub use baselines::{Baseline, History, MultiModalCv};
pub use error::{EvalError, Result};
pub use metrics::{Mode, SampleMetrics, rank_modes};
pub use predictions::{PredictionRecord, ScoreOptions, ScoreReport, score_file, score_file_report};
pub use predictor::{BaselinePredictor, Predictor};
pub use report::ReportRow;
