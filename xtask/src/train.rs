//! `cargo xtask train`: trains NEST on a dataset's train split, validating on its val split
//! after every epoch, into a resumable run directory (see `nest_model::train`).
//!
//! ```text
//! cargo xtask train --dataset eth_ucy --fold zara1 --epochs 8 --out runs/eth_ucy-zara1
//! cargo xtask train --dataset eth_ucy --fold zara1 --out runs/eth_ucy-zara1 --resume
//! cargo xtask train --dataset highd --path data/highd-gen --ablation C --out runs/highd-C
//! ```
//!
//! # One run per folder, resumes that cannot change the run
//! The run folder is locked ([`nest_model::RunLock`]) before any data is built, for the whole
//! run: a second writer is refused at once, naming the folder and the holder, and a read-only
//! `--out` is reported before the data is read. Every option that defines the run
//! ([`RunOptions`]: dataset, path, fold, stride, training limit; the resolved model
//! configuration; seed, learning rate, batch size, rotation, validation limit) is recorded in
//! `options.json` and the resume state. `--resume` compares what it is given with them and
//! refuses any difference, listing each option with its stored and its given value; an option
//! not given is taken from the run. Only `--epochs` may differ, and only grow.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, bail};
use nest_data::{Sample, Split};
use nest_model::train::{EpochRecord, Observer, TrainOptions, TrainStep, Trainer};
use nest_model::{Ablation, Clustering, ClusteringMode, NestConfig, RunLock};
use serde::{Deserialize, Serialize};

use crate::dataset_args::{DatasetArgs, keep_target_only};
use crate::device::device;
use crate::progress::Progress;

/// The options of `cargo xtask train` that define a run besides the [`TrainOptions`] and the
/// model configuration: what data the weights were trained on. Stored in `options.json`
/// (under `"run"`) and in the resume state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunOptions {
    /// `--dataset`.
    pub dataset: String,
    /// `--path` (absent: the dataset's default, the bundled copy for eth_ucy).
    pub path: Option<PathBuf>,
    /// `--fold`.
    pub fold: Option<String>,
    /// `--stride`.
    pub stride: usize,
    /// `--train-limit` (0: all).
    pub train_limit: usize,
    /// `--target-only`: every sample reduced to its target (absent in runs recorded before
    /// the option: false).
    #[serde(default)]
    pub target_only: bool,
    /// `--extra-targets` (argoverse1; absent in runs recorded before the option: false).
    #[serde(default)]
    pub extra_targets: bool,
}

/// Arguments of `cargo xtask train`.
#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    data: DatasetArgs,
    /// A NestConfig JSON file (default: the dataset's preset).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Ablation method A-F (overrides the configuration's).
    #[arg(long)]
    ablation: Option<char>,
    /// Clustering variant of C: prototypes or anchored (overrides the configuration's).
    #[arg(long)]
    clustering: Option<String>,
    /// Run directory (default runs/<dataset>[-<fold>]).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Epochs (with --resume: the new total).
    #[arg(long)]
    epochs: Option<usize>,
    /// Run seed (weights, shuffling, augmentation, sampling).
    #[arg(long)]
    seed: Option<u64>,
    /// Samples per step.
    #[arg(long)]
    batch_size: Option<usize>,
    /// Peak learning rate.
    #[arg(long)]
    lr: Option<f64>,
    /// Rotation augmentation, degrees (0: off; default: the dataset's).
    #[arg(long)]
    rotation_deg: Option<f64>,
    /// Validate on at most this many evenly spaced val samples (0: all).
    #[arg(long)]
    val_limit: Option<usize>,
    /// Train on at most this many evenly spaced training samples (0: all; default 0, with
    /// --resume the run's).
    #[arg(long)]
    train_limit: Option<usize>,
    /// How a step computes the gradient: sharded (default: the batch split into --shards
    /// shards on their own threads, fused CPU kernels) or reference (one candle graph from
    /// candle's primitives, the step of the checkpoints of before issue 12's fourth session).
    #[arg(long, value_parser = ["sharded", "reference"])]
    step: Option<String>,
    /// Shards of each batch under --step sharded (default 2; fixed per run, so the numbers do
    /// not depend on the machine's thread count).
    #[arg(long)]
    shards: Option<usize>,
    /// Continue the run in --out from its last completed epoch.
    #[arg(long)]
    resume: bool,
    /// Baseline without neighbours: every training and validation sample keeps only its
    /// target, so the model never sees another agent (what its interaction module can add at
    /// most is the gap to the same model trained without this; evaluate it with
    /// `eval --target-only`).
    #[arg(long)]
    target_only: bool,
    /// cpu, cuda or cuda:N (the GPU of ordinal N; cuda is 0), cuda in a build with
    /// `--features cuda`.
    #[arg(long, default_value = "cpu")]
    device: String,
}

/// The dataset's preset model configuration.
pub fn preset_config(dataset: &str) -> NestConfig {
    match dataset {
        "eth_ucy" => NestConfig::eth_ucy(),
        "nuscenes" => NestConfig::nuscenes(),
        "av2" => NestConfig::argoverse2(),
        "argoverse1" => NestConfig::argoverse1(),
        // highd, ngsim-mat, ngsim-csv: the highway protocol (3 s / 5 s at 5 Hz).
        _ => NestConfig::highway(),
    }
}

/// The dataset's default training options (design decisions, see the README).
pub fn preset_options(dataset: &str) -> TrainOptions {
    match dataset {
        "eth_ucy" => TrainOptions {
            epochs: 8,
            batch_size: 64,
            lr: 2e-3,
            rotation_deg: 15.0,
            val_limit: 2000,
            ..TrainOptions::default()
        },
        _ => TrainOptions {
            epochs: 8,
            batch_size: 64,
            lr: 1e-3,
            val_limit: 2000,
            ..TrainOptions::default()
        },
    }
}

/// `--step`: `sharded` or `reference`.
fn parse_step(s: &str) -> anyhow::Result<TrainStep> {
    match s {
        "sharded" => Ok(TrainStep::Sharded),
        "reference" => Ok(TrainStep::Reference),
        other => bail!("--step: expected sharded or reference, got {other}"),
    }
}

/// Evenly spaced subset of at most `limit` samples (0: all).
fn subset(samples: Vec<Sample>, limit: usize) -> Vec<Sample> {
    if limit == 0 || limit >= samples.len() {
        return samples;
    }
    let n = samples.len();
    (0..limit)
        .filter_map(|i| samples.get(i * n / limit).cloned())
        .collect()
}

struct Bars {
    bar: Option<Progress>,
    epochs: usize,
}

impl Observer for Bars {
    fn batch(&mut self, epoch: usize, done: usize, total: usize, loss: f64) {
        if done == 1 || self.bar.is_none() {
            self.bar = Some(Progress::new(
                &format!("epoch {epoch}/{}", self.epochs),
                total as u64,
            ));
        }
        if let Some(bar) = &self.bar {
            if done == total
                || done % 10 == 0
                || std::io::IsTerminal::is_terminal(&std::io::stderr())
            {
                bar.step(done as u64, &format!("loss {loss:.4}"));
            }
        }
    }

    fn epoch(&mut self, r: &EpochRecord) {
        if let Some(bar) = self.bar.take() {
            bar.finish();
        }
        let fmt = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.4}"));
        println!(
            "epoch {:>3}  loss {:>8.4}  nll {:>8.4}  ce {:>6.3}  train minADE {:>6.3}  |g| {:>7.3}  lr {:.2e}  val minADE_{} {}  minFDE_{} {}{}  {:.0} s",
            r.epoch,
            r.train_loss,
            r.train_nll,
            r.train_ce,
            r.train_min_ade,
            r.grad_norm,
            r.lr,
            r.val_k,
            fmt(r.val_min_ade),
            r.val_k,
            fmt(r.val_min_fde),
            if r.best { "  *best" } else { "" },
            r.seconds
        );
    }

    fn message(&mut self, text: &str) {
        eprintln!("{text}");
    }
}

/// The configuration of `--config` (else `base`, else the dataset's preset) with the
/// `--ablation` / `--clustering` overrides.
fn build_config(args: &Args, base: Option<&NestConfig>) -> anyhow::Result<NestConfig> {
    let mut config = match (&args.config, base) {
        (Some(path), _) => NestConfig::from_json(
            &std::fs::read_to_string(path)
                .with_context(|| format!("reading {}", path.display()))?,
        )
        .with_context(|| format!("parsing {}", path.display()))?,
        (None, Some(base)) => base.clone(),
        (None, None) => preset_config(&args.data.dataset),
    };
    if let Some(letter) = args.ablation {
        config.ablation = Ablation::from_letter(letter)
            .with_context(|| format!("unknown ablation {letter:?} (expected A-F)"))?;
    }
    if let Some(c) = &args.clustering {
        let mode = match c.as_str() {
            "prototypes" => ClusteringMode::Prototypes,
            "anchored" => ClusteringMode::Anchored,
            other => bail!("unknown clustering {other:?} (expected prototypes or anchored)"),
        };
        // The configuration's own variant keeps its parameters; another kind takes the
        // shipped settings' parameters for it (`Clustering::of_mode`).
        if config.clustering.mode() != mode {
            config.clustering = Clustering::of_mode(mode);
        }
    }
    config.validate()?;
    Ok(config)
}

/// `old → new` lines of every option where `given` differs from `stored` (`None`: not given).
fn differ<T: PartialEq + std::fmt::Debug>(
    out: &mut Vec<String>,
    name: &str,
    stored: &T,
    given: Option<&T>,
) {
    if let Some(given) = given
        && given != stored
    {
        out.push(format!("{name}: run has {stored:?}, given {given:?}"));
    }
}

/// The differences between the stored run and what `--resume` was given; `--epochs` may grow.
fn resume_differences(trainer: &Trainer, stored: &RunOptions, args: &Args) -> Vec<String> {
    let mut d = Vec::new();
    let data = &args.data;
    differ(&mut d, "--dataset", &stored.dataset, Some(&data.dataset));
    differ(
        &mut d,
        "--path",
        &stored.path,
        data.path.as_ref().map(|_| &data.path),
    );
    differ(
        &mut d,
        "--fold",
        &stored.fold,
        data.fold.as_ref().map(|_| &data.fold),
    );
    differ(&mut d, "--stride", &stored.stride, Some(&data.stride));
    differ(
        &mut d,
        "--extra-targets",
        &stored.extra_targets,
        data.extra_targets.then_some(&true),
    );
    differ(
        &mut d,
        "--target-only",
        &stored.target_only,
        args.target_only.then_some(&true),
    );
    differ(
        &mut d,
        "--train-limit",
        &stored.train_limit,
        args.train_limit.as_ref(),
    );
    let o = trainer.options();
    differ(&mut d, "--seed", &o.seed, args.seed.as_ref());
    differ(&mut d, "--lr", &o.lr, args.lr.as_ref());
    differ(
        &mut d,
        "--batch-size",
        &o.batch_size,
        args.batch_size.as_ref(),
    );
    differ(
        &mut d,
        "--rotation-deg",
        &o.rotation_deg,
        args.rotation_deg.as_ref(),
    );
    differ(&mut d, "--val-limit", &o.val_limit, args.val_limit.as_ref());
    let step = args.step.as_deref().and_then(|s| parse_step(s).ok());
    differ(&mut d, "--step", &o.step, step.as_ref());
    differ(&mut d, "--shards", &o.shards, args.shards.as_ref());
    if let Some(epochs) = args.epochs
        && epochs < o.epochs
    {
        d.push(format!(
            "--epochs: run has {}, given {epochs} (--epochs may only grow)",
            o.epochs
        ));
    }
    if args.config.is_some() || args.ablation.is_some() || args.clustering.is_some() {
        // Without --config, the overrides apply to the run's configuration.
        match build_config(args, Some(trainer.model.config())) {
            Ok(given) => config_differences(&mut d, trainer.model.config(), &given),
            Err(e) => d.push(format!("--config: {e:#}")),
        }
    }
    d
}

/// The configuration fields that differ, as `config.<field>: run has .., given ..` lines.
fn config_differences(out: &mut Vec<String>, stored: &NestConfig, given: &NestConfig) {
    let (Ok(a), Ok(b)) = (serde_json::to_value(stored), serde_json::to_value(given)) else {
        out.push("--config: the configurations cannot be compared".into());
        return;
    };
    let (Some(a), Some(b)) = (a.as_object(), b.as_object()) else {
        return;
    };
    let keys: std::collections::BTreeSet<&String> = a.keys().chain(b.keys()).collect();
    for key in keys {
        let (x, y) = (a.get(key), b.get(key));
        if x != y {
            let show =
                |v: Option<&serde_json::Value>| v.map_or("nothing".into(), |v| v.to_string());
            out.push(format!(
                "config.{key}: run has {}, given {}",
                show(x),
                show(y)
            ));
        }
    }
}

/// The command line, for the metadata and the lock file.
fn command_line() -> String {
    let command: Vec<String> = std::env::args().skip(1).collect();
    format!("cargo xtask {}", command.join(" "))
}

/// Runs the task.
pub fn run(args: &Args) -> anyhow::Result<()> {
    let device = device(&args.device)?;
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| Path::new("runs").join(args.data.run_name()));
    let started = Instant::now();
    // One writer per run folder, for the whole run; this also checks that the folder is
    // writable before any data is built.
    let _lock = RunLock::acquire(&out, &command_line())?;
    let (mut trainer, data, train_limit, target_only) = if args.resume {
        let t = Trainer::resume(&out, None, &device)
            .with_context(|| format!("resuming {}", out.display()))?;
        let stored: RunOptions = t
            .run_options()
            .cloned()
            .map(serde_json::from_value)
            .transpose()
            .with_context(|| format!("{}: the stored run options", out.display()))?
            .with_context(|| {
                format!(
                    "{} records no run options (written before they were stored): its dataset \
                     options cannot be checked; train it again into a new --out",
                    out.display()
                )
            })?;
        let differences = resume_differences(&t, &stored, args);
        if !differences.is_empty() {
            bail!(
                "--resume would change the run in {} ({} option{} differ; only --epochs may \
                 grow, options not given are taken from the run):\n  {}",
                out.display(),
                differences.len(),
                if differences.len() == 1 { "" } else { "s" },
                differences.join("\n  ")
            );
        }
        let mut t = Trainer::resume(&out, args.epochs, &device)
            .with_context(|| format!("resuming {}", out.display()))?;
        t.set_metadata("resume_command", &command_line());
        eprintln!(
            "resuming {} after epoch {} of {}",
            out.display(),
            t.state().epochs_done,
            t.options().epochs
        );
        let data = DatasetArgs {
            dataset: stored.dataset.clone(),
            path: stored.path.clone(),
            fold: stored.fold.clone(),
            stride: stored.stride,
            extra_targets: stored.extra_targets,
            every_scenario: false,
            model_window: false,
        };
        (t, data, stored.train_limit, stored.target_only)
    } else {
        if out.join("resume.safetensors").exists() {
            bail!(
                "{} already holds a run; pass --resume to continue it or choose another --out",
                out.display()
            );
        }
        let mut options = preset_options(&args.data.dataset);
        if let Some(v) = args.epochs {
            options.epochs = v;
        }
        if let Some(v) = args.seed {
            options.seed = v;
        }
        if let Some(v) = args.batch_size {
            options.batch_size = v;
        }
        if let Some(v) = args.lr {
            options.lr = v;
        }
        if let Some(v) = args.rotation_deg {
            options.rotation_deg = v;
        }
        if let Some(v) = args.val_limit {
            options.val_limit = v;
        }
        if let Some(v) = &args.step {
            options.step = parse_step(v)?;
        }
        if let Some(v) = args.shards {
            options.shards = v;
        }
        let config = build_config(args, None)?;
        let train_limit = args.train_limit.unwrap_or(0);
        let mut t = Trainer::new(&config, &options, &out, &device)?;
        t.set_metadata("command", &command_line());
        t.set_metadata("dataset", &args.data.run_name());
        t.set_metadata("train_limit", &train_limit.to_string());
        let run = RunOptions {
            dataset: args.data.dataset.clone(),
            path: args.data.path.clone(),
            fold: args.data.fold.clone(),
            stride: args.data.stride,
            train_limit,
            target_only: args.target_only,
            extra_targets: args.data.extra_targets,
        };
        t.set_run_options(serde_json::to_value(&run)?);
        (t, args.data.clone(), train_limit, args.target_only)
    };
    let config = trainer.model.config().clone();
    let all_train = data.samples(Split::Train, &config)?;
    let val = data.samples(Split::Val, &config)?;
    // Leak check: no validation sample may also be a training sample. (The test split is not
    // read: building it would double the memory of a large dataset; a path that merges the
    // splits, the usual cause of a leak, merges validation and training alike.)
    let shared = nest_data::sample::shared_samples(&all_train, &val);
    if let Some(first) = shared.first() {
        bail!(
            "{} validation samples are also training samples (first: {first}): the splits of {} \
             leak; give --path the dataset root whose splits are separate",
            shared.len(),
            data.run_name()
        );
    }
    let mut train = subset(all_train, train_limit);
    let mut val = val;
    if target_only {
        keep_target_only(&mut train);
        keep_target_only(&mut val);
        eprintln!("--target-only: every training and validation sample keeps only its target");
    }
    eprintln!(
        "{}: {} training and {} validation samples ({:.1} s to build)",
        data.run_name(),
        train.len(),
        val.len(),
        started.elapsed().as_secs_f64()
    );
    let threads = candle_core::utils::get_num_threads();
    eprintln!(
        "training {} ({}), {} epochs, batch {}, lr {}, seed {}, device {}, {threads} threads",
        trainer.model.config().ablation.letter(),
        match trainer.model.config().clustering.mode() {
            ClusteringMode::Prototypes => "prototypes",
            ClusteringMode::Anchored => "anchored",
        },
        trainer.options().epochs,
        trainer.options().batch_size,
        trainer.options().lr,
        trainer.options().seed,
        args.device
    );
    let mut bars = Bars {
        bar: None,
        epochs: trainer.options().epochs,
    };
    let summary = trainer.run(&train, &val, &mut bars)?;
    match summary.best {
        Some((ade, epoch)) => println!(
            "best val minADE_{} {ade:.4} at epoch {epoch}; checkpoints in {} (best.safetensors, last.safetensors), log {}",
            trainer.model.modes(),
            out.display(),
            out.join("log.jsonl").display()
        ),
        None => println!("done; checkpoints in {}", out.display()),
    }
    eprintln!("total {:.1} min", started.elapsed().as_secs_f64() / 60.0);
    Ok(())
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use candle_core::Device;
    use nest_data::eth_ucy::{Fold, fold_files};
    use nest_model::checkpoint::Checkpoint;

    fn temp(name: &str) -> PathBuf {
        let dir =
            std::env::temp_dir().join(format!("nest-xtask-train-{name}-{}", std::process::id()));
        std::fs::remove_dir_all(&dir).ok();
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    /// A small eth_ucy model, so that a run of two steps takes a moment (also `predict`'s
    /// tests).
    pub(crate) fn small(ablation: nest_model::Ablation) -> NestConfig {
        NestConfig {
            hidden: 16,
            heads: 2,
            encoder_layers: 1,
            ffn_hidden: 32,
            hyperedges: 4,
            modes: 6,
            ablation,
            ..NestConfig::eth_ucy()
        }
    }

    /// [`small`] (full model) written to `dir/small.json`.
    fn small_config(dir: &Path) -> PathBuf {
        let path = dir.join("small.json");
        let json = small(nest_model::Ablation::Full).to_json().unwrap();
        std::fs::write(&path, json).unwrap();
        path
    }

    fn args(out: &Path, config: &Path) -> Args {
        Args {
            data: DatasetArgs {
                dataset: "eth_ucy".into(),
                path: None,
                fold: Some("zara1".into()),
                stride: 1,
                extra_targets: false,
                every_scenario: false,
                model_window: false,
            },
            config: Some(config.to_path_buf()),
            ablation: None,
            clustering: None,
            out: Some(out.to_path_buf()),
            epochs: Some(1),
            seed: Some(3),
            batch_size: Some(16),
            lr: None,
            rotation_deg: None,
            val_limit: Some(16),
            train_limit: Some(32),
            step: None,
            shards: None,
            resume: false,
            target_only: false,
            device: "cpu".into(),
        }
    }

    /// Only the options that were given on the command line.
    fn resume_args(out: &Path) -> Args {
        Args {
            data: DatasetArgs {
                dataset: "eth_ucy".into(),
                path: None,
                fold: None,
                stride: 1,
                extra_targets: false,
                every_scenario: false,
                model_window: false,
            },
            config: None,
            ablation: None,
            clustering: None,
            out: Some(out.to_path_buf()),
            epochs: None,
            seed: None,
            batch_size: None,
            lr: None,
            rotation_deg: None,
            val_limit: None,
            train_limit: None,
            step: None,
            shards: None,
            resume: true,
            target_only: false,
            device: "cpu".into(),
        }
    }

    #[test]
    fn resume_refuses_every_option_that_would_change_the_run() {
        let dir = temp("resume");
        let out = dir.join("zara1");
        run(&args(&out, &small_config(&dir))).unwrap();
        let committed = std::fs::read(out.join("resume.safetensors")).unwrap();

        // The zara1 run resumed as hotel (whose training split holds zara1's test scenes),
        // with another seed, learning rate, training limit and ablation.
        let mut a = resume_args(&out);
        a.data.fold = Some("hotel".into());
        a.epochs = Some(3);
        a.seed = Some(4);
        a.lr = Some(0.01);
        a.train_limit = Some(16);
        a.ablation = Some('C');
        a.target_only = true;
        let msg = format!("{:#}", run(&a).unwrap_err());
        for needle in [
            "--fold: run has Some(\"zara1\"), given Some(\"hotel\")",
            "--seed: run has 3, given 4",
            "--lr: run has 0.002, given 0.01",
            "--train-limit: run has 32, given 16",
            "config.ablation: run has \"full\", given \"pairwise_graph\"",
            "--target-only: run has false, given true",
        ] {
            assert!(msg.contains(needle), "{needle} in {msg}");
        }
        assert!(!msg.contains("--epochs:"), "{msg}");
        assert!(msg.contains("(6 options differ;"), "{msg}");
        // Refused before anything was written.
        assert_eq!(
            std::fs::read(out.join("resume.safetensors")).unwrap(),
            committed
        );

        // Growing --epochs, everything else taken from the run: epoch 2 trains on zara1 with
        // the stored limit, and the metadata still describes exactly that.
        let mut a = resume_args(&out);
        a.epochs = Some(2);
        a.data.fold = Some("zara1".into());
        run(&a).unwrap();
        let ckpt = Checkpoint::read(out.join("last.safetensors"), &Device::Cpu).unwrap();
        let meta = ckpt.metadata();
        assert_eq!(meta["run.dataset"], "eth_ucy-zara1");
        assert_eq!(meta["run.train_limit"], "32");
        assert_eq!(meta["run.seed"], "3");
        assert_eq!(meta["run.epochs_done"], "2");
        let options: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("options.json")).unwrap())
                .unwrap();
        assert_eq!(options["epochs"], 2);
        assert_eq!(options["run"]["fold"], "zara1");
        assert_eq!(options["run"]["train_limit"], 32);
        assert_eq!(options["run"]["target_only"], false);

        // --epochs may grow, never shrink.
        let mut a = resume_args(&out);
        a.epochs = Some(1);
        let msg = format!("{:#}", run(&a).unwrap_err());
        assert!(
            msg.contains("--epochs: run has 2, given 1 (--epochs may only grow)"),
            "{msg}"
        );
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn target_only_runs_are_recorded_and_resumed_as_such() {
        let dir = temp("target-only");
        let out = dir.join("zara1");
        let mut a = args(&out, &small_config(&dir));
        a.target_only = true;
        run(&a).unwrap();
        let options: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("options.json")).unwrap())
                .unwrap();
        assert_eq!(options["run"]["target_only"], true);
        // A resume without the flag takes it from the run; it trains on.
        let mut a = resume_args(&out);
        a.epochs = Some(2);
        run(&a).unwrap();
        let ckpt = Checkpoint::read(out.join("last.safetensors"), &Device::Cpu).unwrap();
        assert_eq!(ckpt.metadata()["run.epochs_done"], "2");
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn a_second_writer_is_refused_before_the_data_is_built() {
        let dir = temp("second");
        let out = dir.join("run");
        let _held = RunLock::acquire(&out, "cargo xtask train (the first)").unwrap();
        let mut a = args(&out, &small_config(&dir));
        a.data.path = Some(dir.join("no such data"));
        let msg = format!("{:#}", run(&a).unwrap_err());
        assert!(
            msg.contains(&format!("run folder {} is in use", out.display())),
            "{msg}"
        );
        assert!(msg.contains("(cargo xtask train (the first))"), "{msg}");
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn an_unwritable_out_is_reported_before_the_data_is_built() {
        let dir = temp("unwritable");
        std::fs::write(dir.join("file"), "").unwrap();
        let out = dir.join("file").join("run");
        let mut a = args(&out, &small_config(&dir));
        a.data.path = Some(dir.join("no such data"));
        let msg = format!("{:#}", run(&a).unwrap_err());
        assert!(msg.contains(&out.display().to_string()), "{msg}");
        assert!(msg.contains("cannot create the run folder"), "{msg}");
        assert!(!msg.contains("no such data"), "{msg}");
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn empty_inputs_are_no_samples_errors() {
        // ETH/UCY files that are empty.
        let dir = temp("empty");
        let data = dir.join("eth_ucy");
        std::fs::create_dir_all(&data).unwrap();
        for split in [Split::Train, Split::Val] {
            for f in fold_files(Fold::Zara1, split) {
                std::fs::write(data.join(f), "").unwrap();
            }
        }
        let mut a = args(&dir.join("run"), &small_config(&dir));
        a.data.path = Some(data);
        let msg = format!("{:#}", run(&a).unwrap_err());
        assert!(
            msg.contains("no samples in the train split of eth_ucy-zara1 ("),
            "{msg}"
        );
        assert!(msg.contains("biwi_eth_train.txt"), "{msg}");

        // A highD recording whose tracks files hold only their headers.
        use nest_data::highd::format::{RECORDING_META, TRACKS, TRACKS_META, file_names};
        let highd = dir.join("highd");
        std::fs::create_dir_all(&highd).unwrap();
        let [meta, tracks_meta, tracks] = file_names(1);
        std::fs::write(
            highd.join(meta),
            format!(
                "{}\n1,25,1,-1,9,Tue,08:00,12,0,0,0,0,0,1.00;4.75;8.50,12.00;15.75;19.50\n",
                RECORDING_META.join(",")
            ),
        )
        .unwrap();
        std::fs::write(highd.join(tracks_meta), TRACKS_META.join(",") + "\n").unwrap();
        std::fs::write(highd.join(tracks), TRACKS.join(",") + "\n").unwrap();
        let data = DatasetArgs {
            dataset: "highd".into(),
            path: Some(highd),
            fold: None,
            stride: 1,
            extra_targets: false,
            every_scenario: false,
            model_window: false,
        };
        let msg = format!(
            "{:#}",
            data.samples(Split::Train, &preset_config("highd"))
                .unwrap_err()
        );
        assert!(
            msg.starts_with("no samples in the train split of highd ("),
            "{msg}"
        );
        assert!(msg.contains("01_tracks.csv"), "{msg}");
        std::fs::remove_dir_all(&dir).ok();
    }
}
