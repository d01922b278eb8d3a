//! `cargo xtask eval`: a checkpoint's metrics on a dataset split beside the physics baselines;
//! with no arguments, the README's main job: the shipped ETH/UCY checkpoints on the bundled
//! data, all five folds, best-of-20, beside constant velocity and published numbers.
//!
//! ```text
//! cargo xtask eval
//! cargo xtask eval --checkpoint weights/eth_ucy-zara1.safetensors --predictions zara1.jsonl
//! cargo xtask eval --checkpoint weights/highway.safetensors --dataset highd --path runs/highd-gen
//! ```
//!
//! Every number is deterministic: the model evaluates with `Sampling::Eval` (η keyed by the
//! sample id, no Gumbel noise), cv-multi draws with per-sample seeds, and sums are exact
//! (nest-eval's accumulator), so a checkpoint gives the same table on every run and thread count.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use candle_core::{DType, Device};
use candle_nn::{VarBuilder, VarMap};
use nest_data::{Sample, Split};
use nest_eval::predictions::{PredictionRecord, write_predictions};
use nest_eval::predictor::{predict_dataset, predict_dataset_with};
use nest_eval::report::{ReportRow, horizon_markdown, metrics_json, metrics_markdown};
use nest_eval::{Accumulator, Baseline, BaselinePredictor, MetricsConfig, Predictor, Summary};
use nest_model::checkpoint::Checkpoint;
use nest_model::{FastNest, HypergraphMode, NestModel};
use serde_json::{Value, json};

use crate::dataset_args::{DatasetArgs, keep_target_only};
use crate::progress::Progress;

/// A published method: name, source, and (ADE, FDE) for eth, hotel, univ, zara1, zara2 and
/// the average.
pub type Published = (&'static str, &'static str, [(f64, f64); 6]);

/// One fold's numbers in the main job: samples, then (minADE, minFDE) of NEST (best-of-K),
/// constant velocity (one mode) and cv-multi (best-of-K).
#[derive(Clone)]
struct FoldRow {
    samples: u64,
    nest: (f64, f64),
    /// minADE / minFDE of the five most probable modes.
    nest5: (f64, f64),
    cv: (f64, f64),
    cvm: (f64, f64),
    /// NEST's (minADE, minFDE) of each random draw (one entry without `--draws`).
    draws: Vec<(f64, f64)>,
}

/// One draw's NEST (minADE_K, minFDE_K) and (minADE_5, minFDE_5).
type DrawMetrics = ((f64, f64), (f64, f64));

/// Mean, sample standard deviation (0 for one draw) and the values over the draws, per fold
/// (in table order) and for the five-fold average of each draw.
type Spread = ((f64, f64), (f64, f64), Vec<(f64, f64)>);

fn draw_spread(per_fold: &BTreeMap<&str, FoldRow>) -> Vec<(String, Spread)> {
    let stats = |values: Vec<(f64, f64)>| -> Spread {
        let n = values.len().max(1) as f64;
        let mean = values
            .iter()
            .fold((0.0, 0.0), |acc, v| (acc.0 + v.0 / n, acc.1 + v.1 / n));
        let sd = if values.len() < 2 {
            (0.0, 0.0)
        } else {
            let (a, b) = values.iter().fold((0.0, 0.0), |acc, v| {
                (
                    acc.0 + (v.0 - mean.0).powi(2),
                    acc.1 + (v.1 - mean.1).powi(2),
                )
            });
            ((a / (n - 1.0)).sqrt(), (b / (n - 1.0)).sqrt())
        };
        (mean, sd, values)
    };
    let mut out: Vec<(String, Spread)> = FOLDS
        .iter()
        .filter_map(|f| {
            per_fold
                .get(f)
                .map(|v| ((*f).to_string(), stats(v.draws.clone())))
        })
        .collect();
    let draws = per_fold.values().map(|v| v.draws.len()).min().unwrap_or(0);
    let folds = per_fold.len().max(1) as f64;
    let averages = (0..draws)
        .map(|d| {
            per_fold.values().fold((0.0, 0.0), |acc, v| {
                (acc.0 + v.draws[d].0 / folds, acc.1 + v.draws[d].1 / folds)
            })
        })
        .collect();
    out.push(("average".into(), stats(averages)));
    out
}

/// The five ETH/UCY folds in the conventional table order.
pub const FOLDS: [&str; 5] = ["eth", "hotel", "univ", "zara1", "zara2"];

/// Published best-of-20 ADE / FDE (metres) per fold (eth, hotel, univ, zara1, zara2) and
/// average, as printed in each paper's ETH/UCY table.
pub const PUBLISHED: [Published; 3] = [
    (
        "Social-GAN (20VP20)",
        "Gupta et al., Social GAN, CVPR 2018, Table 1",
        [
            (0.81, 1.52),
            (0.72, 1.61),
            (0.60, 1.26),
            (0.34, 0.69),
            (0.42, 0.84),
            (0.58, 1.18),
        ],
    ),
    (
        "Social-STGCNN",
        "Mohamed et al., Social-STGCNN, CVPR 2020, Table 1",
        [
            (0.64, 1.11),
            (0.49, 0.85),
            (0.44, 0.79),
            (0.34, 0.53),
            (0.30, 0.48),
            (0.44, 0.75),
        ],
    ),
    (
        "GroupNet+CVAE",
        "Xu et al., GroupNet, CVPR 2022, Table 1",
        [
            (0.46, 0.73),
            (0.15, 0.25),
            (0.26, 0.49),
            (0.21, 0.39),
            (0.17, 0.33),
            (0.25, 0.44),
        ],
    ),
];

/// Arguments of `cargo xtask eval`.
#[derive(clap::Args)]
pub struct Args {
    /// The checkpoint (default: the shipped ETH/UCY folds, weights/eth_ucy-<fold>.safetensors).
    #[arg(long)]
    checkpoint: Option<PathBuf>,
    #[command(flatten)]
    data: CheckpointData,
    /// Where to write the JSON summary.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Where to write the model's predictions (JSON Lines, world coordinates).
    #[arg(long)]
    predictions: Option<PathBuf>,
    /// Directory of the shipped weights (no-argument mode).
    #[arg(long, default_value = "weights")]
    weights: PathBuf,
    /// Samples per batch.
    #[arg(long, default_value_t = 256)]
    batch_size: usize,
    /// The hypergraph the model pools over: learned (as formed), empty (no memberships) or
    /// random[:SEED] (each hyperedge's members redrawn among the sample's agents, same sizes).
    #[arg(long, default_value = "learned")]
    hypergraph: HypergraphMode,
    /// Write each sample's agents and hyperedges (members, shortcuts, C, alpha, beta) into the
    /// predictions file.
    #[arg(long)]
    with_hypergraph: bool,
    /// Evaluate on the candle path instead of the inference fast path (`nest_model::fast`;
    /// the two agree to 1e-5, `crates/nest-model/tests/fast.rs`). The candle path is always
    /// used for `--hypergraph empty|random` and `--with-hypergraph`.
    #[arg(long)]
    candle: bool,
    /// Counterfactual: drop every surrounding agent, so the model sees only the target (the
    /// baselines never use them). Tells whether a model uses its neighbours at all, whatever
    /// its interaction module (also ablation C).
    #[arg(long)]
    target_only: bool,
    /// With `--hypergraph random[:SEED]` and no checkpoint: evaluate `N` random draws, seeds
    /// `SEED .. SEED + N`, and report their mean (the table's NEST row) and, per fold and for
    /// the average, the standard deviation over the draws. One draw is a noisy estimate of a
    /// counterfactual whose expected effect may be smaller than its spread.
    #[arg(long, default_value_t = 1)]
    draws: u64,
}

/// The data a checkpoint runs on, defaulting to what its metadata records (`eval`, `diagnose`).
#[derive(clap::Args)]
pub struct CheckpointData {
    /// eth_ucy, highd, av2, nuscenes, ngsim-mat or ngsim-csv (default: the dataset recorded in the
    /// checkpoint).
    #[arg(long)]
    pub dataset: Option<String>,
    /// Data directory (default for eth_ucy: the bundled copy).
    #[arg(long)]
    pub path: Option<PathBuf>,
    /// ETH/UCY fold (default: the checkpoint's).
    #[arg(long)]
    pub fold: Option<String>,
    /// highD: steps between consecutive current frames of a vehicle.
    #[arg(long, default_value_t = 5)]
    pub stride: usize,
    /// train, val or test.
    #[arg(long, default_value = "test")]
    pub split: String,
}

impl CheckpointData {
    /// The dataset of checkpoint `ckpt` (read from `path`): `--dataset` / `--fold` when given,
    /// else the ones its metadata records (`run.dataset`, e.g. `eth_ucy-zara1`).
    pub fn resolve(&self, ckpt: &Checkpoint, path: &Path) -> anyhow::Result<DatasetArgs> {
        let recorded = ckpt.metadata().get("run.dataset").cloned();
        let (rec_dataset, rec_fold) = recorded
            .as_deref()
            .map(split_dataset)
            .unwrap_or_else(|| (String::new(), None));
        let dataset = match (&self.dataset, rec_dataset.is_empty()) {
            (Some(d), _) => d.clone(),
            (None, false) => rec_dataset,
            (None, true) => bail!("{} records no dataset: pass --dataset", path.display()),
        };
        Ok(DatasetArgs {
            dataset,
            path: self.path.clone(),
            fold: self.fold.clone().or(rec_fold),
            stride: self.stride,
        })
    }

    /// The split.
    pub fn split(&self) -> anyhow::Result<Split> {
        Ok(self.split.parse()?)
    }
}

/// The inference fast path of `ckpt` (it covers every configuration), unless `--candle` (then
/// `None`, and the candle path evaluates).
fn fast_path(args: &Args, ckpt: &Checkpoint) -> anyhow::Result<Option<FastNest>> {
    if args.candle {
        return Ok(None);
    }
    Ok(Some(FastNest::from_checkpoint(ckpt)?))
}

/// A loaded checkpoint as a model on the CPU.
pub fn load_model(path: &Path) -> anyhow::Result<(NestModel, Checkpoint)> {
    load_model_on(path, &Device::Cpu)
}

/// A loaded checkpoint as a model on `device`.
pub fn load_model_on(path: &Path, device: &Device) -> anyhow::Result<(NestModel, Checkpoint)> {
    let ckpt = Checkpoint::read(path, device)
        .with_context(|| format!("reading checkpoint {}", path.display()))?;
    let varmap = VarMap::new();
    let model = NestModel::new(
        &ckpt.config,
        VarBuilder::from_varmap(&varmap, DType::F32, device),
    )?;
    ckpt.load_into(&varmap)
        .with_context(|| format!("loading {}", path.display()))?;
    Ok((model, ckpt))
}

/// The metrics of `records` with minADE/minFDE/MR at `ks` and RMSE at 1..5 s.
pub fn summarise(records: &[PredictionRecord], ks: &[usize]) -> anyhow::Result<Summary> {
    let dt = records.first().map_or(1.0, |r| r.dt);
    let mut acc = Accumulator::new(MetricsConfig::new(ks, dt)?);
    for r in records {
        acc.push_sample(r.class.as_deref(), &r.gt, &r.modes)
            .with_context(|| format!("scoring sample {}", r.sample_id))?;
    }
    Ok(acc.summary())
}

/// The model and the baselines on `samples`: rows in table order, and the model's records.
fn evaluate(
    model: &NestModel,
    fast: Option<&FastNest>,
    samples: &Vec<Sample>,
    batch_size: usize,
    label: &str,
    with_hypergraph: bool,
) -> anyhow::Result<(Vec<ReportRow>, Vec<PredictionRecord>)> {
    let k = model.modes();
    let ks: Vec<usize> = {
        let mut ks = vec![1, 5.min(k), k];
        ks.dedup();
        ks
    };
    let progress = Progress::new(label, 3);
    // The inference fast path computes the same predictions (`crates/nest-model/tests/fast.rs`);
    // the candle path is kept for what only it records (counterfactual hypergraphs, per-sample
    // hyperedges).
    let predictor: &dyn nest_eval::Predictor = match fast {
        Some(f) if !with_hypergraph && model.hypergraph_mode() == HypergraphMode::Learned => f,
        _ => model,
    };
    let records = predict_dataset_with(predictor, samples, batch_size, with_hypergraph)?;
    progress.step(1, &format!("{} on {} samples", model.name(), records.len()));
    let name = match model.hypergraph_mode() {
        HypergraphMode::Learned => model.name(),
        mode => format!("{} (hypergraph {})", model.name(), mode.name()),
    };
    let mut rows = vec![ReportRow::new(name, summarise(&records, &ks)?)];
    for (i, name) in ["cv", "cv-multi"].iter().enumerate() {
        let baseline = BaselinePredictor {
            baseline: Baseline::parse(name)?,
            seed: 0,
        };
        let recs = predict_dataset(&baseline, samples, batch_size)?;
        rows.push(ReportRow::new(
            baseline.name(),
            summarise(&recs, &[1, 5.min(k), k])?,
        ));
        progress.step(2 + i as u64, name);
    }
    progress.finish();
    Ok((rows, records))
}

fn write(path: &Path, text: &str) -> anyhow::Result<()> {
    std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))
}

/// `"eth_ucy-zara1"` → (`"eth_ucy"`, `Some("zara1")`).
fn split_dataset(recorded: &str) -> (String, Option<String>) {
    match recorded.split_once('-') {
        Some((d, f)) if d == "eth_ucy" => (d.to_string(), Some(f.to_string())),
        _ => (recorded.to_string(), None),
    }
}

/// Runs the task.
pub fn run(args: &Args) -> anyhow::Result<()> {
    if args.draws == 0 {
        bail!("--draws must be at least 1");
    }
    if args.draws > 1
        && (args.checkpoint.is_some() || !matches!(args.hypergraph, HypergraphMode::Random { .. }))
    {
        bail!(
            "--draws N > 1 needs --hypergraph random[:SEED] and no --checkpoint (the five-fold table)"
        );
    }
    match &args.checkpoint {
        Some(path) => one(args, path),
        None => main_job(args),
    }
}

fn one(args: &Args, path: &Path) -> anyhow::Result<()> {
    let (model, ckpt) = load_model(path)?;
    let model = model.with_hypergraph_mode(args.hypergraph);
    let fast = fast_path(args, &ckpt)?;
    let data = args.data.resolve(&ckpt, path)?;
    let split = args.data.split()?;
    let mut samples = data.samples(split, model.config())?;
    if args.target_only {
        keep_target_only(&mut samples);
    }
    let (rows, records) = evaluate(
        &model,
        fast.as_ref(),
        &samples,
        args.batch_size,
        &data.run_name(),
        args.with_hypergraph,
    )?;
    println!(
        "{} on {} {split} ({} samples, hypergraph {}{})\n",
        path.display(),
        data.run_name(),
        samples.len(),
        args.hypergraph.name(),
        if args.target_only {
            ", target only"
        } else {
            ""
        }
    );
    println!("{}", metrics_markdown(&rows));
    let seconds = [1.0, 2.0, 3.0, 4.0, 5.0];
    let horizon = samples
        .first()
        .map_or(0.0, |s| s.dt * s.future.len() as f64);
    if horizon >= 5.0 - 1e-9 {
        println!("RMSE of the most probable mode (m)\n");
        println!("{}", horizon_markdown(&rows, &seconds));
    }
    if let Some(out) = &args.predictions {
        write_predictions(out, &records)?;
        println!("wrote {} predictions to {}", records.len(), out.display());
    }
    if let Some(out) = &args.json {
        let value = json!({
            "checkpoint": path.display().to_string(),
            "dataset": data.run_name(),
            "split": split.to_string(),
            "hypergraph": args.hypergraph.name(),
            "target_only": args.target_only,
            "rows": metrics_json(&rows),
            "rmse": nest_eval::report::horizon_json(&rows, &seconds),
        });
        write(out, &(serde_json::to_string_pretty(&value)? + "\n"))?;
        println!("wrote {}", out.display());
    }
    Ok(())
}

/// `(minADE_k, minFDE_k)` of a row.
fn at(row: &ReportRow, k: usize) -> (Option<f64>, Option<f64>) {
    row.summary
        .at(k)
        .map_or((None, None), |a| (a.min_ade, a.min_fde))
}

fn main_job(args: &Args) -> anyhow::Result<()> {
    let mut per_fold: BTreeMap<&str, FoldRow> = BTreeMap::new();
    let mut k = 20;
    for fold in FOLDS {
        let path = args.weights.join(format!("eth_ucy-{fold}.safetensors"));
        if !path.exists() {
            bail!(
                "{} is missing: the shipped checkpoints live in weights/ (see weights/README.md)",
                path.display()
            );
        }
        let (model, ckpt) = load_model(&path)?;
        let model = model.with_hypergraph_mode(args.hypergraph);
        let fast = fast_path(args, &ckpt)?;
        k = model.modes();
        let data = DatasetArgs {
            dataset: "eth_ucy".into(),
            path: args.data.path.clone(),
            fold: Some(fold.to_string()),
            stride: 1,
        };
        let mut samples = data.samples(Split::Test, model.config())?;
        if args.target_only {
            keep_target_only(&mut samples);
        }
        let (rows, _) = evaluate(
            &model,
            fast.as_ref(),
            &samples,
            args.batch_size,
            fold,
            false,
        )?;
        let get = |i: usize, k: usize| -> anyhow::Result<(f64, f64)> {
            match rows.get(i).map(|r| at(r, k)) {
                Some((Some(a), Some(f))) => Ok((a, f)),
                _ => bail!("fold {fold}: no metrics"),
            }
        };
        // Further random draws: the model's predictions only (the baselines do not change).
        // (best-of-K, top-5) of each draw.
        let mut draws: Vec<DrawMetrics> = vec![(get(0, k)?, get(0, 5.min(k))?)];
        if let HypergraphMode::Random { seed } = args.hypergraph {
            for d in 1..args.draws {
                let drawn = model
                    .clone()
                    .with_hypergraph_mode(HypergraphMode::Random { seed: seed + d });
                let records = predict_dataset_with(&drawn, &samples, args.batch_size, false)?;
                let summary = summarise(&records, &[5.min(k), k])?;
                let row = ReportRow::new(drawn.name(), summary);
                match (at(&row, k), at(&row, 5.min(k))) {
                    ((Some(a), Some(f)), (Some(a5), Some(f5))) => draws.push(((a, f), (a5, f5))),
                    _ => bail!("fold {fold}, draw {}: no metrics", seed + d),
                }
                eprintln!("{fold}: random draw {} of {}", d + 1, args.draws);
            }
        }
        let n = draws.len() as f64;
        let mean = |f: &dyn Fn(&DrawMetrics) -> (f64, f64)| {
            let (a, b) = draws
                .iter()
                .map(f)
                .fold((0.0, 0.0), |acc, v| (acc.0 + v.0, acc.1 + v.1));
            (a / n, b / n)
        };
        per_fold.insert(
            fold,
            FoldRow {
                samples: rows.first().map_or(0, |r| r.summary.samples),
                nest: mean(&|d| d.0),
                nest5: mean(&|d| d.1),
                cv: get(1, 1)?,
                cvm: get(2, k)?,
                draws: draws.iter().map(|d| d.0).collect(),
            },
        );
    }
    let mean = |f: &dyn Fn(&FoldRow) -> (f64, f64)| {
        let n = per_fold.len().max(1) as f64;
        let (a, b) = per_fold
            .values()
            .map(f)
            .fold((0.0, 0.0), |acc, v| (acc.0 + v.0, acc.1 + v.1));
        (a / n, b / n)
    };
    let nest_avg = mean(&|v| v.nest);
    let nest5_avg = mean(&|v| v.nest5);
    let cv_avg = mean(&|v| v.cv);
    let cvm_avg = mean(&|v| v.cvm);
    println!(
        "\nETH/UCY, leave-one-scene-out, best-of-{k} minADE / minFDE (m), test split of each fold\n"
    );
    let mut header = String::from("| method |");
    let mut rule = String::from("|---|");
    for fold in FOLDS {
        header.push_str(&format!(" {fold} |"));
        rule.push_str("---:|");
    }
    header.push_str(" average |");
    rule.push_str("---:|");
    println!("{header}\n{rule}");
    let line = |name: &str, values: &[(f64, f64)]| {
        let cells: Vec<String> = values
            .iter()
            .map(|(a, f)| format!(" {a:.2} / {f:.2} |"))
            .collect();
        println!("| {name} |{}", cells.concat());
    };
    let collect = |f: &dyn Fn(&FoldRow) -> (f64, f64), avg: (f64, f64)| {
        let mut v: Vec<(f64, f64)> = FOLDS
            .iter()
            .filter_map(|fold| per_fold.get(fold).map(f))
            .collect();
        v.push(avg);
        v
    };
    line(
        &match (args.hypergraph, args.target_only) {
            (HypergraphMode::Learned, false) => format!("NEST (ours, best-of-{k})"),
            (HypergraphMode::Learned, true) => format!("NEST (ours, best-of-{k}, target only)"),
            (mode, only) => format!(
                "NEST (ours, best-of-{k}, hypergraph {}{})",
                mode.name(),
                if only { ", target only" } else { "" }
            ),
        },
        &collect(&|v| v.nest, nest_avg),
    );
    line(
        &format!("NEST, the {} most probable modes", 5.min(k)),
        &collect(&|v| v.nest5, nest5_avg),
    );
    line("constant velocity (1 mode)", &collect(&|v| v.cv, cv_avg));
    line(
        &format!("constant velocity, cv-multi (best-of-{k})"),
        &collect(&|v| v.cvm, cvm_avg),
    );
    for (name, _, values) in PUBLISHED {
        line(&format!("{name} (published)"), &values);
    }
    let spread = draw_spread(&per_fold);
    if args.draws > 1 {
        if let HypergraphMode::Random { seed } = args.hypergraph {
            println!(
                "\nrandom hypergraph, {} draws (seeds {seed}..{}): mean ± standard deviation over the draws\n",
                args.draws,
                seed + args.draws - 1
            );
        }
        println!("| minADE_{k} / minFDE_{k} | mean | sd | per draw |\n|---|---:|---:|---|");
        for (name, (mean, sd, per)) in &spread {
            let per: Vec<String> = per
                .iter()
                .map(|(a, f)| format!("{a:.4} / {f:.4}"))
                .collect();
            println!(
                "| {name} | {:.4} / {:.4} | {:.4} / {:.4} | {} |",
                mean.0,
                mean.1,
                sd.0,
                sd.1,
                per.join(", ")
            );
        }
    }
    let samples: Vec<String> = FOLDS
        .iter()
        .filter_map(|f| per_fold.get(f).map(|v| format!("{f} {}", v.samples)))
        .collect();
    println!("\nsamples (targets): {}", samples.join(", "));
    println!("published numbers as printed in:");
    for (name, source, _) in PUBLISHED {
        println!("  {name}: {source}");
    }
    if let Some(out) = &args.json {
        let ade = format!("minADE_{k}");
        let fde = format!("minFDE_{k}");
        let mut folds = serde_json::Map::new();
        for (fold, v) in &per_fold {
            folds.insert(
                (*fold).to_string(),
                json!({ ade.clone(): v.nest.0, fde.clone(): v.nest.1, "samples": v.samples }),
            );
        }
        let baseline =
            |f: &dyn Fn(&FoldRow) -> (f64, f64), avg: (f64, f64), ade: &str, fde: &str| {
                let mut m = serde_json::Map::new();
                for (fold, v) in &per_fold {
                    let (a, b) = f(v);
                    m.insert((*fold).to_string(), json!({ ade: a, fde: b }));
                }
                m.insert("average".into(), json!({ ade: avg.0, fde: avg.1 }));
                Value::Object(m)
            };
        let published: serde_json::Map<String, Value> = PUBLISHED
            .iter()
            .map(|(name, source, values)| {
                let mut m = serde_json::Map::new();
                for (fold, (a, f)) in FOLDS.iter().chain(["average"].iter()).zip(values) {
                    m.insert(
                        (*fold).to_string(),
                        json!({ "minADE_20": a, "minFDE_20": f }),
                    );
                }
                m.insert("source".into(), json!(source));
                ((*name).to_string(), Value::Object(m))
            })
            .collect();
        let value = json!({
            "hypergraph": args.hypergraph.name(),
            "target_only": args.target_only,
            "folds": folds,
            "average": { ade.clone(): nest_avg.0, fde.clone(): nest_avg.1 },
            "top5": baseline(&|v| v.nest5, nest5_avg, &format!("minADE_{}", 5.min(k)), &format!("minFDE_{}", 5.min(k))),
            "baselines": {
                "cv": baseline(&|v| v.cv, cv_avg, "minADE_1", "minFDE_1"),
                "cv-multi": baseline(&|v| v.cvm, cvm_avg, &ade, &fde),
            },
            "published": published,
            "draws": {
                "count": args.draws,
                "rows": spread
                    .iter()
                    .map(|(name, (mean, sd, per))| {
                        (
                            name.clone(),
                            json!({
                                "mean": { ade.clone(): mean.0, fde.clone(): mean.1 },
                                "sd": { ade.clone(): sd.0, fde.clone(): sd.1 },
                                "per_draw": per.iter().map(|(a, f)| json!({ ade.clone(): a, fde.clone(): f })).collect::<Vec<_>>(),
                            }),
                        )
                    })
                    .collect::<serde_json::Map<String, Value>>(),
            },
        });
        write(out, &(serde_json::to_string_pretty(&value)? + "\n"))?;
        println!("wrote {}", out.display());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(draws: Vec<(f64, f64)>) -> FoldRow {
        FoldRow {
            samples: 1,
            nest: draws[0],
            nest5: draws[0],
            cv: (0.0, 0.0),
            cvm: (0.0, 0.0),
            draws,
        }
    }

    /// Mean and sample standard deviation (n − 1) worked by hand: draws (1, 2), (3, 6) on one
    /// fold and (2, 2), (2, 4) on another. Fold a: mean (2, 4), sd (√2, √8); fold b: mean (2, 3),
    /// sd (0, √2); the per-draw averages (1.5, 2), (2.5, 5): mean (2, 3.5), sd (√0.5, √4.5).
    #[test]
    fn draw_spread_matches_the_hand_computation() {
        let mut folds = BTreeMap::new();
        folds.insert("eth", row(vec![(1.0, 2.0), (3.0, 6.0)]));
        folds.insert("hotel", row(vec![(2.0, 2.0), (2.0, 4.0)]));
        let spread = draw_spread(&folds);
        let names: Vec<&str> = spread.iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(names, ["eth", "hotel", "average"]);
        let close = |a: (f64, f64), b: (f64, f64)| {
            assert!(
                (a.0 - b.0).abs() < 1e-12 && (a.1 - b.1).abs() < 1e-12,
                "{a:?} vs {b:?}"
            );
        };
        close(spread[0].1.0, (2.0, 4.0));
        close(spread[0].1.1, (2f64.sqrt(), 8f64.sqrt()));
        close(spread[1].1.0, (2.0, 3.0));
        close(spread[1].1.1, (0.0, 2f64.sqrt()));
        close(spread[2].1.0, (2.0, 3.5));
        close(spread[2].1.1, (0.5f64.sqrt(), 4.5f64.sqrt()));
        assert_eq!(spread[2].1.2, vec![(1.5, 2.0), (2.5, 5.0)]);
        // One draw: no spread.
        let mut one = BTreeMap::new();
        one.insert("eth", row(vec![(1.0, 2.0)]));
        close(draw_spread(&one)[0].1.1, (0.0, 0.0));
    }
}
