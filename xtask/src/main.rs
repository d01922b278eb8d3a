//! `cargo xtask <task>`: the nest task runner.
//!
//! One module per task; run through the `.cargo/config.toml` alias
//! `xtask = "run --release --package xtask --"`, so every task runs optimised.
//!
//! Tasks: `train` (resumable training runs), `eval` (a checkpoint beside the baselines; with no
//! arguments the shipped ETH/UCY table), `inspect` (a checkpoint's contents), `hypergraph`
//! (Newman-Watts small-world statistics), `data` (inspect, export, generate-highd), `metrics`
//! (score a predictions file), `baseline` (a physics baseline's predictions), `predict` (one
//! sample's scene figure), `diagnose` (what the hypergraph and the generators do) and `bench` (latency, throughput, scaling with the number of agents).

mod baseline;
mod bench;
mod data;
mod dataset_args;
mod device;
mod diagnose;
mod eval;
mod hypergraph;
mod inspect;
mod metrics;
mod predict;
mod progress;
mod train;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(name = "cargo xtask", about = "nest task runner", version)]
struct Cli {
    #[command(subcommand)]
    task: Task,
}

#[derive(Subcommand)]
enum Task {
    /// Newman-Watts small-world statistics averaged over seeds.
    Hypergraph(hypergraph::Args),
    /// Inspect, export and generate datasets.
    Data(data::Args),
    /// Score a predictions file (JSON Lines): minADE/minFDE/MR@k, RMSE per horizon, NLL,
    /// brier-minFDE; tables, JSON summary, per-horizon plot, physics baselines.
    Metrics(metrics::Args),
    /// Write a physics baseline's predictions (cv, ca, ctrv, cv-multi) for a dataset split.
    Baseline(baseline::Args),
    /// Train NEST (AdamW, warm-up + cosine, clipping, validation every epoch, resumable).
    Train(train::Args),
    /// Evaluate a checkpoint beside the baselines; no arguments: the shipped ETH/UCY folds.
    Eval(eval::Args),
    /// What a checkpoint's hypergraph and generators do on a split: group sizes, shortcuts,
    /// C / alpha / beta, small-world sigma; generator win rates, dead generators, implausible
    /// modes.
    Diagnose(diagnose::Args),
    /// Show a checkpoint: format version, configuration, metadata, parameters, tensors.
    Inspect(inspect::Args),
    /// Draw one sample's prediction with nest-eval's scene figure: lanes, histories, ground
    /// truth, the K modes (dead generators and implausible modes marked) and the target's
    /// hyperedges (PNG or SVG).
    Predict(predict::Args),
    /// Time inference (12-agent scene, batch throughput), a training step, and the forward
    /// pass against the number of agents (full model vs pairwise ablation C).
    Bench(bench::Args),
}

fn main() -> anyhow::Result<()> {
    match Cli::parse().task {
        Task::Hypergraph(args) => hypergraph::run(&args),
        Task::Data(args) => data::run(&args),
        Task::Metrics(args) => metrics::run(&args),
        Task::Baseline(args) => baseline::run(&args),
        Task::Train(args) => train::run(&args),
        Task::Eval(args) => eval::run(&args),
        Task::Diagnose(args) => diagnose::run(&args),
        Task::Inspect(args) => inspect::run(&args),
        Task::Predict(args) => predict::run(&args),
        Task::Bench(args) => bench::run(&args),
    }
}
