//! `cargo xtask diagnose`: what a checkpoint's hypergraph and generators do on a dataset split
//! (nest-eval's [`nest_eval::diagnose`]): group sizes, distinct hyperedges, shortcut share,
//! `C` / `α` / `β` percentiles, small-world `σ` of the clique expansion; generator win rates,
//! dead generators, implausible modes, smoothness, best-of-K over plausible modes only.
//!
//! ```text
//! cargo xtask diagnose --checkpoint weights/eth_ucy-zara1.safetensors
//! cargo xtask diagnose --checkpoint weights/highway.safetensors --path runs/highd-gen --json d.json
//! cargo xtask diagnose --predictions zara1.jsonl    # from `xtask eval --with-hypergraph`
//! cargo xtask diagnose --checkpoint weights/eth_ucy-{eth,hotel,univ,zara1,zara2}.safetensors
//! ```
//!
//! With several checkpoints (or `--summary`) it prints two summary tables, one row per
//! checkpoint: the groups (samples with at least `--min-agents` agents), and the generators with
//! the best-of-K metrics under the learned, empty and random hypergraphs (`xtask eval
//! --hypergraph`), the tables of `weights/README.md`.
//!
//! The dataset and fold default to the ones recorded in the checkpoint; `--limit N` keeps `N`
//! evenly spaced samples of the split. Deterministic: the model evaluates with
//! `Sampling::Eval`, the reference graphs of `σ` are seeded by the sample ids.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use nest_data::Sample;
use nest_eval::diagnose::{DiagnoseOptions, Diagnosis, diagnose};
use nest_eval::predictions::read_predictions;
use nest_eval::predictor::predict_dataset_with;
use nest_model::{HypergraphMode, NestModel};
use serde_json::json;

use crate::dataset_args::DatasetArgs;
use crate::eval::{CheckpointData, load_model, summarise};
use crate::progress::Progress;

/// Arguments of `cargo xtask diagnose`.
#[derive(clap::Args)]
pub struct Args {
    /// The checkpoint to run (or `--predictions`); several (`--checkpoint A --checkpoint B`)
    /// or `--checkpoint A B` give the summary tables, one row each.
    #[arg(long, required_unless_present = "predictions", num_args = 1..)]
    checkpoint: Vec<PathBuf>,
    /// Summary tables (groups; generators and counterfactual metrics under the learned, empty
    /// and random hypergraph) instead of the full report; implied by several checkpoints.
    #[arg(long)]
    summary: bool,
    /// Diagnose a predictions file instead (with hyperedges: `xtask eval --with-hypergraph`).
    #[arg(long, conflicts_with = "checkpoint")]
    predictions: Option<PathBuf>,
    #[command(flatten)]
    data: CheckpointData,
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
    /// Check the kinematic limits on the path sampled every this many seconds from the
    /// present (0: at every step). At 10 Hz, real tracking noise alone breaks 10 m/s² at
    /// every step of every ground truth (Argoverse 1); 0.5 s sees through it.
    #[arg(long, default_value_t = 0.0)]
    limit_interval: f64,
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
        limit_interval_s: args.limit_interval,
        ..DiagnoseOptions::default()
    };
    if args.predictions.is_none() && (args.summary || args.checkpoint.len() > 1) {
        return summary(args, &options);
    }
    let (source, records) = match (&args.predictions, args.checkpoint.first()) {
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
            let (model, data, samples) = prepare(args, path)?;
            let split = &args.data.split;
            let model = model.with_hypergraph_mode(args.hypergraph);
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
            "split": args.data.split,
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

/// The model, dataset and (limited) samples of one checkpoint.
fn prepare(args: &Args, path: &Path) -> anyhow::Result<(NestModel, DatasetArgs, Vec<Sample>)> {
    let (model, ckpt) = load_model(path)?;
    let data = args.data.resolve(&ckpt, path)?;
    let split = args.data.split()?;
    let samples = evenly_spaced(&data.samples(split, model.config())?, args.limit);
    Ok((model, data, samples))
}

/// Best-of-K and the top mode's RMSE at 5 s under one hypergraph.
#[derive(serde::Serialize)]
struct Metrics {
    hypergraph: &'static str,
    min_ade: Option<f64>,
    min_fde: Option<f64>,
    rmse_5s: Option<f64>,
}

/// One checkpoint's row of the summary tables.
struct Row {
    name: String,
    diagnosis: Diagnosis,
    /// Under the learned, empty and random hypergraph.
    metrics: Vec<Metrics>,
}

fn summary(args: &Args, options: &DiagnoseOptions) -> anyhow::Result<()> {
    let mut rows = Vec::new();
    for path in &args.checkpoint {
        let (model, data, samples) = prepare(args, path)?;
        let k = model.modes();
        let progress = Progress::new(&data.run_name(), 3);
        let mut metrics = Vec::new();
        let mut diagnosis = None;
        for (i, mode) in [
            HypergraphMode::Learned,
            HypergraphMode::Empty,
            HypergraphMode::Random { seed: 0 },
        ]
        .into_iter()
        .enumerate()
        {
            let model = model.clone().with_hypergraph_mode(mode);
            let records = predict_dataset_with(&model, &samples, args.batch_size, i == 0)
                .with_context(|| format!("running {} on {}", path.display(), data.run_name()))?;
            let s = summarise(&records, &[k])?;
            let (ade, fde) = s.at(k).map_or((None, None), |a| (a.min_ade, a.min_fde));
            let rmse5 = s
                .rmse_at_s
                .iter()
                .find(|r| (r.seconds - 5.0).abs() < 1e-9)
                .and_then(|r| r.rmse);
            metrics.push(Metrics {
                hypergraph: mode.name(),
                min_ade: ade,
                min_fde: fde,
                rmse_5s: rmse5,
            });
            if i == 0 {
                diagnosis = Some(diagnose(&records, options)?);
            }
            progress.step(i as u64 + 1, mode.name());
        }
        progress.finish();
        let name = path.file_stem().map_or_else(
            || path.display().to_string(),
            |s| s.to_string_lossy().into_owned(),
        );
        if let Some(diagnosis) = diagnosis {
            rows.push(Row {
                name,
                diagnosis,
                metrics,
            });
        }
    }
    print!("{}", summary_tables(&rows, args.min_agents));
    if let Some(out) = &args.json {
        let value: Vec<_> = rows
            .iter()
            .map(|r| {
                json!({
                    "checkpoint": r.name,
                    "split": args.data.split,
                    "limit": args.limit,
                    "diagnosis": r.diagnosis,
                    "metrics": r.metrics,
                })
            })
            .collect();
        std::fs::write(out, serde_json::to_string_pretty(&value)? + "\n")
            .with_context(|| format!("writing {}", out.display()))?;
        println!("wrote {}", out.display());
    }
    Ok(())
}

fn summary_tables(rows: &[Row], min_agents: usize) -> String {
    let f2 = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.3}"));
    let mut out = format!(
        "Groups, in samples with at least {min_agents} agents\n\n| checkpoint | samples | agents p50 | size / agents (mean) | distinct hyperedges | shortcut memberships | C p5-p95 | alpha std (samples) | clique density | sigma (median) |\n|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n"
    );
    for r in rows {
        match &r.diagnosis.hypergraph_min_agents {
            Some(h) => out.push_str(&format!(
                "| {} | {} | {:.0} | {:.3} | {:.2} of {} | {:.2} % | {:.3}-{:.3} | {:.4} | {:.3} | {} |\n",
                r.name,
                h.samples,
                h.agents.p50,
                h.size_fraction.mean,
                h.distinct.mean,
                h.hyperedges,
                100.0 * h.shortcut_share,
                h.clustering.p5,
                h.clustering.p95,
                h.alpha_sample_mean.std,
                h.clique.density.mean,
                if h.clique.sigma.count > 0 {
                    format!("{:.3}", h.clique.sigma.p50)
                } else {
                    "-".to_string()
                },
            )),
            None => out.push_str(&format!("| {} | 0 | no hypergraph |  |  |  |  |  |  |  |\n", r.name)),
        }
    }
    out.push_str("\nGenerators and counterfactual hypergraphs (minADE_K / minFDE_K, m)\n\n| checkpoint | dead generators | least ADE win rate | implausible modes (ground truth) | minFDE_K plausible only | learned | empty | random | RMSE 5 s learned / empty / random |\n|---|---:|---:|---:|---:|---:|---:|---:|---:|\n");
    for r in rows {
        let m = &r.diagnosis.modes;
        let cell = |i: usize| {
            r.metrics.get(i).map_or("-".to_string(), |m| {
                format!("{} / {}", f2(m.min_ade), f2(m.min_fde))
            })
        };
        let rmse: Vec<String> = r.metrics.iter().map(|m| f2(m.rmse_5s)).collect();
        out.push_str(&format!(
            "| {} | {} of {} | {:.2} % | {:.2} % ({:.2} %) | {} | {} | {} | {} | {} |\n",
            r.name,
            m.dead.len(),
            m.generators.len(),
            100.0
                * m.generators
                    .iter()
                    .map(|g| g.ade_win_rate)
                    .fold(f64::INFINITY, f64::min),
            100.0 * m.implausible_share,
            100.0 * m.gt_implausible as f64 / m.samples.max(1) as f64,
            f2(m.metrics.plausible_min_fde),
            cell(0),
            cell(1),
            cell(2),
            rmse.join(" / "),
        ));
    }
    if rows.len() > 1 {
        let mean = |i: usize, f: &dyn Fn(&Metrics) -> Option<f64>| {
            let v: Option<Vec<f64>> = rows.iter().map(|r| r.metrics.get(i).and_then(f)).collect();
            v.map(|v| v.iter().sum::<f64>() / v.len() as f64)
        };
        let cell = |i: usize| {
            format!(
                "{} / {}",
                f2(mean(i, &|m| m.min_ade)),
                f2(mean(i, &|m| m.min_fde))
            )
        };
        out.push_str(&format!(
            "| mean of {} | | | | | {} | {} | {} | |\n",
            rows.len(),
            cell(0),
            cell(1),
            cell(2)
        ));
    }
    out
}
