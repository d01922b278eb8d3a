//! # nest-eval
//!
//! The standard trajectory prediction metrics computed exactly as the reference implementations
//! compute them, physics baselines, scoring of any model's predictions file, and reports.
//!
//! * [`metrics`]: per-sample minADE_k / minFDE_k / miss (nuscenes-devkit semantics, ties in
//!   probability ranked as the devkit ranks them), squared errors per step, Laplace-mixture
//!   NLL, brier-minFDE; masked ground truth; and the Argoverse 1 leaderboard's minADE_k /
//!   minFDE_k / MR_k / brier-minFDE_k with argoverse-api's semantics (the lowest-FDE mode of
//!   the k most probable, probabilities renormalised over them).
//! * [`accumulate`]: streaming [`Accumulator`]s that merge across threads and give
//!   bit-identical [`Summary`]s for any thread count ([`exact_sum`]); breakdowns per agent class
//!   and per horizon step; CS-LSTM-style RMSE at 1..5 s.
//! * [`predictions`]: the JSON Lines predictions format and [`score_file`].
//! * [`baselines`]: constant velocity / acceleration, CTRV and multi-modal constant velocity.
//! * [`predictor`]: the [`Predictor`] interface (batch in, world-frame modes out) that the
//!   baselines and the model implement, and [`predictor::predict_dataset`].
//! * [`nearest`]: the Argoverse paper's map-free nearest-neighbour baseline
//!   ([`NearestNeighbour`]): the futures of the `k` training trajectories whose observed parts,
//!   each in its own target frame, are nearest to the query's.
//! * [`hypergraph`]: a sample's interaction hypergraph as plain data (members, shortcuts, `C`,
//!   `α`, `β`), as a model reports it and the predictions file stores it.
//! * [`diagnose`]: hypergraph statistics (group sizes, shortcuts, `C`, `α`, `β`, small-world
//!   `σ` of the clique expansion) and mode statistics (generator win rates, dead generators,
//!   implausible modes, smoothness) of a set of records.
//! * [`report`] and [`plot`]: Markdown / JSON tables and the per-horizon error plot (PNG, SVG).
//! * [`scene`]: one sample's scene figure (histories, lanes, ground truth, the `K` modes with
//!   dead generators and implausible modes marked, the target's hyperedges), PNG or SVG.
//!
//! The numbers are cross-checked against golden vectors from nuscenes-devkit, a NumPy
//! transcription of the CS-LSTM evaluation and SciPy (`tests/golden/`, `scripts/golden.py`).

pub mod accumulate;
pub mod baselines;
pub mod diagnose;
mod error;
pub mod exact_sum;
pub mod hypergraph;
pub mod metrics;
pub mod nearest;
pub mod plot;
pub mod predictions;
pub mod predictor;
pub mod report;
pub mod scene;

pub use accumulate::{
    Accumulator, ArgoverseAtK, ArgoverseConfig, ArgoverseSummary, AtK, Evaluation, MetricsConfig,
    RmseAt, StepStats, Summary,
};
pub use baselines::{Baseline, History, MultiModalCv};
pub use error::{EvalError, Result};
pub use hypergraph::{HyperedgeRecord, SampleHypergraph};
pub use metrics::{ArgoverseChoice, Mode, SampleMetrics, argoverse_rank_modes, rank_modes};
pub use nearest::{NearestNeighbour, NearestNeighbourOptions};
pub use predictions::{
    PredictionRecord, ScoreOptions, ScoreReport, score_file, score_file_report, summarise_records,
};
pub use predictor::{BaselinePredictor, Predicted, Predictor};
pub use report::ReportRow;
