//! `cargo xtask diagnose`: what a checkpoint's hypergraph and generators do on a dataset split
//! (nest-eval's [`nest_eval::diagnose`]): group sizes, distinct hyperedges, shortcut share,
//! `C` / `α` / `β` percentiles, small-world `σ` of the clique expansion; generator win rates,
//! dead generators, implausible modes, smoothness, best-of-K over plausible modes only.
//!
//! ```text
//! cargo xtask diagnose --checkpoint weights/eth_ucy-zara1.safetensors
//! cargo xtask diagnose --checkpoint weights/highway.safetensors --path runs/highd-gen --json d.json
//! cargo xtask diagnose --predictions zara1.jsonl    # from `xtask eval --with-hypergraph`
//! ```
//!
//! The dataset and fold default to the ones recorded in the checkpoint; `--limit N` keeps `N`
//! evenly spaced samples of the split. Deterministic: the model evaluates with
//! `Sampling::Eval`, the reference graphs of `σ` are seeded by the sample ids.

use std::path::PathBuf;

use anyhow::{Context, bail};
use nest_data::{Sample, Split};
use nest_eval::diagnose::{DiagnoseOptions, diagnose};
use nest_eval::predictions::read_predictions;
use nest_eval::predictor::predict_dataset_with;
use nest_model::HypergraphMode;
use serde_json::json;

use crate::eval::{checkpoint_data, load_model};

/// Arguments of `cargo xtask diagnose`.
#[derive(clap::Args)]
pub struct Args {
    /// The checkpoint to run (or `--predictions`).
    #[arg(long, required_unless_present = "predictions")]
    checkpoint: Option<PathBuf>,
    /// Diagnose a predictions file instead (with hyperedges: `xtask eval --with-hypergraph`).
    #[arg(long, conflicts_with = "checkpoint")]
    predictions: Option<PathBuf>,
    /// eth_ucy, highd, av2, nuscenes, ngsim-mat or ngsim-csv (default: the checkpoint's).
    #[arg(long)]
    dataset: Option<String>,
    /// Data directory (default for eth_ucy: the bundled copy).
    #[arg(long)]
    path: Option<PathBuf>,
    /// ETH/UCY fold (default: the checkpoint's).
    #[arg(long)]
    fold: Option<String>,
    /// highD: steps between consecutive current frames of a vehicle.
    #[arg(long, default_value_t = 5)]
    stride: usize,
    /// train, val or test.
    #[arg(long, default_value = "test")]
    split: String,
    /// Keep this many evenly spaced samples of the split.
    #[arg(long)]
    limit: Option<usize>,
    /// The hypergraph the model pools over: learned, empty or random[:SEED].
    #[arg(long, default_value = "learned")]
    hypergraph: HypergraphMode,
    /// The second hypergraph report keeps samples with at least this many agents.
    #[arg(long, default_value_t = 6)]
    min_agents: usize,
    /// Erdős-Rényi reference graphs per sample for the small-world sigma.
    #[arg(long, default_value_t = 16)]
    references: usize,
    /// Samples per batch.
    #[arg(long, default_value_t = 256)]
    batch_size: usize,
    /// Where to write the whole diagnosis as JSON.
    #[arg(long)]
    json: Option<PathBuf>,
}

/// `limit` evenly spaced elements of `items` (all when `limit` is `None` or not smaller).
pub fn evenly_spaced<T: Clone>(items: &[T], limit: Option<usize>) -> Vec<T> {
    match limit {
        Some(n) if n < items.len() => (0..n).map(|i| items[i * items.len() / n].clone()).collect(),
        _ => items.to_vec(),
    }
}

/// Runs the task.
pub fn run(args: &Args) -> anyhow::Result<()> {
    let options = DiagnoseOptions {
        min_agents: args.min_agents,
        references: args.references,
        ..DiagnoseOptions::default()
    };
    let (source, records) = match (&args.predictions, &args.checkpoint) {
        (Some(file), _) => {
            let records: Vec<_> = read_predictions(file)?
                .into_iter()
                .map(|(_, r)| r)
                .collect();
            (
                file.display().to_string(),
                evenly_spaced(&records, args.limit),
            )
        }
        (None, Some(path)) => {
            let (model, ckpt) = load_model(path)?;
            let model = model.with_hypergraph_mode(args.hypergraph);
            let data = checkpoint_data(
                &ckpt,
                path,
                args.dataset.as_deref(),
                args.path.as_deref(),
                args.fold.as_deref(),
                args.stride,
            )?;
            let split: Split = args.split.parse()?;
            let samples: Vec<Sample> =
                evenly_spaced(&data.samples(split, model.config())?, args.limit);
            let records = predict_dataset_with(&model, &samples, args.batch_size, true)
                .with_context(|| format!("running {} on {}", path.display(), data.run_name()))?;
            (
                format!(
                    "{} on {} {split} (hypergraph {})",
                    path.display(),
                    data.run_name(),
                    args.hypergraph.name()
                ),
                records,
            )
        }
        (None, None) => bail!("pass --checkpoint or --predictions"),
    };
    let diagnosis = diagnose(&records, &options).with_context(|| format!("diagnosing {source}"))?;
    println!("{source}: {} samples\n", records.len());
    println!("{}", diagnosis.to_text());
    if let Some(out) = &args.json {
        let value = json!({
            "source": source,
            "split": args.split,
            "hypergraph": args.hypergraph.name(),
            "limit": args.limit,
            "diagnosis": diagnosis,
        });
        std::fs::write(out, serde_json::to_string_pretty(&value)? + "\n")
            .with_context(|| format!("writing {}", out.display()))?;
        println!("wrote {}", out.display());
    }
    Ok(())
}
