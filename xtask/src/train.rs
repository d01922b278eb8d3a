//! `cargo xtask train`: trains NEST on a dataset's train split, validating on its val split
//! after every epoch, into a resumable run directory (see `nest_model::train`).
//!
//! ```text
//! cargo xtask train --dataset eth_ucy --fold zara1 --epochs 8 --out runs/eth_ucy-zara1
//! cargo xtask train --dataset eth_ucy --fold zara1 --out runs/eth_ucy-zara1 --resume
//! cargo xtask train --dataset highd --path data/highd-gen --ablation C --out runs/highd-C
//! ```

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, bail};
use candle_core::Device;
use nest_data::eth_ucy::Fold;
use nest_data::highd::HighdOptions;
use nest_data::registry::Source;
use nest_data::{Sample, Split};
use nest_model::train::{EpochRecord, Observer, TrainOptions, Trainer};
use nest_model::{Ablation, ClusteringMode, NestConfig};

use crate::progress::Progress;

/// Which dataset to read (the splits are chosen by the task).
#[derive(clap::Args, Clone)]
pub struct DatasetArgs {
    /// eth_ucy, highd, av2, nuscenes, ngsim-mat or ngsim-csv.
    #[arg(long)]
    pub dataset: String,
    /// Data directory (default for eth_ucy: the bundled copy).
    #[arg(long)]
    pub path: Option<PathBuf>,
    /// ETH/UCY fold: eth, hotel, univ, zara1, zara2.
    #[arg(long)]
    pub fold: Option<String>,
    /// highD: steps between consecutive current frames of a vehicle.
    #[arg(long, default_value_t = 1)]
    pub stride: usize,
}

impl DatasetArgs {
    /// The nest-data source of one split.
    pub fn source(&self, split: Split) -> anyhow::Result<Source> {
        Ok(Source {
            dataset: self.dataset.clone(),
            path: self.path.clone(),
            fold: self.fold.as_deref().map(str::parse::<Fold>).transpose()?,
            split,
            highd: HighdOptions {
                stride: self.stride,
                recordings: None,
            },
            av2: Default::default(),
            nuscenes: Default::default(),
            ngsim: Default::default(),
        })
    }

    /// `eth_ucy-zara1`, `highd`, ...
    pub fn run_name(&self) -> String {
        match &self.fold {
            Some(f) => format!("{}-{f}", self.dataset),
            None => self.dataset.clone(),
        }
    }

    /// Every sample of one split as `config`'s model reads it, built in parallel.
    pub fn samples(&self, split: Split, config: &NestConfig) -> anyhow::Result<Vec<Sample>> {
        let source = self.source(split)?;
        let spec = config.sample_spec(&source.default_spec()?)?;
        let (samples, _) = source
            .samples(&spec, None)
            .with_context(|| format!("reading the {split} split of {}", self.dataset))?;
        Ok(samples)
    }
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
    /// Train on at most this many evenly spaced training samples (0: all).
    #[arg(long, default_value_t = 0)]
    train_limit: usize,
    /// Continue the run in --out from its last completed epoch.
    #[arg(long)]
    resume: bool,
    /// cpu or cuda.
    #[arg(long, default_value = "cpu")]
    device: String,
}

/// The device named on the command line.
pub fn device(name: &str) -> anyhow::Result<Device> {
    match name {
        "cpu" => Ok(Device::Cpu),
        "cuda" => {
            if cfg!(feature = "cuda") {
                Ok(Device::new_cuda(0)?)
            } else {
                bail!("--device cuda needs a build with `--features cuda`")
            }
        }
        other => bail!("unknown device {other:?} (expected cpu or cuda)"),
    }
}

/// The dataset's preset model configuration.
pub fn preset_config(dataset: &str) -> NestConfig {
    match dataset {
        "eth_ucy" => NestConfig::eth_ucy(),
        "nuscenes" => NestConfig::nuscenes(),
        "av2" => NestConfig::argoverse2(),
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

fn build_config(args: &Args) -> anyhow::Result<NestConfig> {
    let mut config = match &args.config {
        Some(path) => NestConfig::from_json(
            &std::fs::read_to_string(path)
                .with_context(|| format!("reading {}", path.display()))?,
        )
        .with_context(|| format!("parsing {}", path.display()))?,
        None => preset_config(&args.data.dataset),
    };
    if let Some(letter) = args.ablation {
        config.ablation = Ablation::from_letter(letter)
            .with_context(|| format!("unknown ablation {letter:?} (expected A-F)"))?;
    }
    if let Some(c) = &args.clustering {
        config.clustering = match c.as_str() {
            "prototypes" => ClusteringMode::Prototypes,
            "anchored" => ClusteringMode::Anchored,
            other => bail!("unknown clustering {other:?} (expected prototypes or anchored)"),
        };
    }
    config.validate()?;
    Ok(config)
}

/// Runs the task.
pub fn run(args: &Args) -> anyhow::Result<()> {
    let device = device(&args.device)?;
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| Path::new("runs").join(args.data.run_name()));
    let started = Instant::now();
    let mut trainer = if args.resume {
        let t = Trainer::resume(&out, args.epochs, &device)
            .with_context(|| format!("resuming {}", out.display()))?;
        eprintln!(
            "resuming {} after epoch {} of {}",
            out.display(),
            t.state().epochs_done,
            t.options().epochs
        );
        t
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
        let config = build_config(args)?;
        let mut t = Trainer::new(&config, &options, &out, &device)?;
        let command: Vec<String> = std::env::args().skip(1).collect();
        t.set_metadata("command", &format!("cargo xtask {}", command.join(" ")));
        t.set_metadata("dataset", &args.data.run_name());
        t.set_metadata("train_limit", &args.train_limit.to_string());
        t
    };
    let config = trainer.model.config().clone();
    let all_train = args.data.samples(Split::Train, &config)?;
    let val = args.data.samples(Split::Val, &config)?;
    // Leak check: no validation sample may also be a training sample. (The test split is not
    // read: building it would double the memory of a large dataset; a path that merges the
    // splits, the usual cause of a leak, merges validation and training alike.)
    let shared = nest_data::split::shared_samples(&all_train, &val);
    if let Some(first) = shared.first() {
        bail!(
            "{} validation samples are also training samples (first: {first}): the splits of {} \
             leak; give --path the dataset root whose splits are separate",
            shared.len(),
            args.data.run_name()
        );
    }
    let train = subset(all_train, args.train_limit);
    eprintln!(
        "{}: {} training and {} validation samples ({:.1} s to build)",
        args.data.run_name(),
        train.len(),
        val.len(),
        started.elapsed().as_secs_f64()
    );
    let threads = candle_core::utils::get_num_threads();
    eprintln!(
        "training {} ({}), {} epochs, batch {}, lr {}, seed {}, device {}, {threads} threads",
        trainer.model.config().ablation.letter(),
        match trainer.model.config().clustering {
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
