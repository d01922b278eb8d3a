//! `cargo xtask data`: inspect, export and generate datasets.
//!
//! ```text
//! cargo xtask data inspect --dataset eth_ucy --fold zara1 --split test --json zara1.json
//! cargo xtask data inspect --dataset highd --path DIR --split test --json highd.json
//! cargo xtask data inspect --dataset av2 --path crates/nest-data/data/av2/val --split val [--scored]
//! cargo xtask data inspect --dataset nuscenes --path DATAROOT --split test --json nuscenes.json
//! cargo xtask data inspect --dataset ngsim-mat --path TestSet.mat --split test
//! cargo xtask data inspect --dataset ngsim-csv --path DIR --split test [--ngsim-split file]
//! cargo xtask data inspect --dataset argoverse1 --path DIR --split val [--extra-targets]
//! cargo xtask data inspect --dataset commonroad --path crates/nest-data/data/commonroad/us101 --split all
//! cargo xtask data export --dataset eth_ucy --fold zara1 --split test --out zara1.jsonl [--cache DIR]
//! cargo xtask data batch --checkpoint weights/eth_ucy-zara1.safetensors --split test --samples 8 --out b.safetensors
//! cargo xtask data generate-highd --out DIR --recordings 3 --seed 1 --duration 300 --lanes 3 --density 25
//! ```
//! With no `--path`, `eth_ucy` means the bundled copy and `av2` the bundled scenario of the
//! split; an `av2` `--path` names one scenario folder or a folder of them. For `nuscenes`,
//! `--path` is the dataroot (the folder holding `v1.0-mini/` or `v1.0-trainval/` and `maps/`);
//! the splits are the prediction challenge's: train = `train`, val = `train_val`, test = `val`
//! (on v1.0-mini: train = `mini_train`, test = `mini_val`). For NGSIM, `--path` names one file
//! or a folder of them (`ngsim-mat`: the folder's `.mat` files whose name contains the split).

use std::io::Write;
use std::path::PathBuf;

use anyhow::Context;
use nest_data::argoverse1::Argoverse1Options;
use nest_data::av2::Av2Options;
use nest_data::commonroad::CommonRoadOptions;
use nest_data::eth_ucy::Fold;
use nest_data::highd::HighdOptions;
use nest_data::highd::generator::{GeneratorConfig, generate as generate_highd};
use nest_data::ngsim::{CsvOptions, CsvSplit};
use nest_data::nuscenes::NuscenesOptions;
use nest_data::registry::{ExportedSample, Source};
use nest_data::{SampleCache, Selection};

/// Arguments of `cargo xtask data`.
#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    command: Command,
}

#[derive(clap::Subcommand)]
enum Command {
    /// Count files, agents, windows and samples of a split (traffic statistics for highD, lanes
    /// for datasets with maps).
    Inspect {
        #[command(flatten)]
        source: SourceArgs,
        /// Where to write the JSON summary.
        #[arg(long)]
        json: Option<PathBuf>,
    },
    /// Write one JSON line per sample in world coordinates.
    Export {
        #[command(flatten)]
        source: SourceArgs,
        /// The JSON Lines file to write.
        #[arg(long)]
        out: PathBuf,
        /// Cache built samples here; a second run with the same files and spec skips parsing.
        #[arg(long)]
        cache: Option<PathBuf>,
    },
    /// Write highD-format recordings of simulated highway traffic (IDM + MOBIL).
    GenerateHighd(GenerateArgs),
    /// Write evenly spaced samples of a checkpoint's data, built with its configuration's
    /// sample spec, as one collated batch (safetensors, `nest_data::batch_file`): the inputs
    /// of the PyTorch twin's golden vectors and of `bench --compare-torch`.
    Batch(BatchArgs),
}

/// Arguments of `data batch`.
#[derive(clap::Args)]
struct BatchArgs {
    /// The checkpoint whose configuration decides the sample spec (agents kept, t_h, t_f);
    /// without it the dataset protocol's spec (`--dataset` is then needed).
    #[arg(long)]
    checkpoint: Option<PathBuf>,
    #[command(flatten)]
    data: crate::eval::CheckpointData,
    /// Samples in the batch: indices `i · n / samples` of the split's `n` samples.
    #[arg(long, default_value_t = 8)]
    samples: usize,
    /// The safetensors file to write.
    #[arg(long)]
    out: PathBuf,
}

/// Arguments of `data generate-highd`; the fields map onto `GeneratorConfig`.
#[derive(clap::Args)]
struct GenerateArgs {
    /// Output directory.
    #[arg(long)]
    out: PathBuf,
    /// Number of recordings (ids 1..=N).
    #[arg(long, default_value_t = 1)]
    recordings: u32,
    /// Seed; recording id selects the stream.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Seconds per recording.
    #[arg(long, default_value_t = 300.0)]
    duration: f64,
    /// Lanes per driving direction.
    #[arg(long, default_value_t = 3)]
    lanes: usize,
    /// Target density, vehicles per km and lane (initial fill and inflow).
    #[arg(long, default_value_t = 15.0)]
    density: f64,
    /// Share of trucks among the vehicles.
    #[arg(long)]
    truck_share: Option<f64>,
    /// Measurement noise on the written positions: the standard deviation `σ` of each
    /// coordinate's error, metres (`nest_data::highd::generator::PositionNoise`; default none).
    #[arg(long)]
    position_noise: Option<f64>,
    /// The measurement error's correlation time `τ`, seconds (0: white noise); with
    /// `--position-noise`.
    #[arg(long, default_value_t = 0.0, requires = "position_noise")]
    noise_correlation: f64,
}

/// Which data to open (shared by the tasks that read a dataset split).
#[derive(clap::Args)]
pub struct SourceArgs {
    /// eth_ucy, highd, av2, nuscenes, ngsim-mat, ngsim-csv, argoverse1 or commonroad.
    #[arg(long)]
    dataset: String,
    /// Data directory (default for eth_ucy: the bundled copy; for av2: the bundled scenario
    /// of the split). av2: one scenario folder or a folder of them; nuscenes: the dataroot;
    /// NGSIM: one file or a folder of them; argoverse1: the folder of train/, val/,
    /// test_obs/ or of numbered sequences (split by number).
    #[arg(long)]
    path: Option<PathBuf>,
    /// ETH/UCY fold: eth, hotel, univ, zara1, zara2.
    #[arg(long)]
    fold: Option<String>,
    /// train, val, test, or all (every recording / scenario / file: highd, ngsim-csv,
    /// commonroad).
    #[arg(long, default_value = "test")]
    split: String,
    /// Between consecutive current frames of a vehicle: highD and commonroad 5 Hz steps;
    /// ngsim-csv 10 Hz frames (1 = every row, as CS-LSTM).
    #[arg(long, default_value_t = 1)]
    stride: usize,
    /// av2: the scored tracks (category 2) are targets too, besides the focal track.
    #[arg(long)]
    scored: bool,
    /// av2: every scenario under `--path` (default: the bundled root: train, val, test and the
    /// av2-api fixture), whatever `--split`.
    #[arg(long)]
    every_scenario: bool,
    /// argoverse1: every other track observed at all 50 steps is a target too, besides the
    /// AGENT (the training option).
    #[arg(long)]
    extra_targets: bool,
    /// nuScenes: the table folder under the dataroot (default: v1.0-trainval, else v1.0-mini).
    #[arg(long)]
    nuscenes_version: Option<String>,
    /// nuScenes: spacing of the discretised lane centrelines, metres.
    #[arg(long, default_value_t = 1.0)]
    lane_resolution: f64,
    /// ngsim-csv split rule: `vehicle` (CS-LSTM's 70/10/20 % by vehicle id in each file) or
    /// `file`.
    #[arg(long, default_value = "vehicle")]
    ngsim_split: String,
}

impl SourceArgs {
    /// The selection as a nest-data [`Source`].
    pub fn source(&self) -> anyhow::Result<Source> {
        Ok(Source {
            dataset: self.dataset.clone(),
            path: self.path.clone(),
            fold: self.fold.as_deref().map(str::parse::<Fold>).transpose()?,
            split: self.split.parse::<Selection>()?,
            highd: HighdOptions {
                stride: self.stride,
                recordings: None,
            },
            av2: Av2Options {
                scored_targets: self.scored,
                every_scenario: self.every_scenario,
            },
            nuscenes: NuscenesOptions {
                version: self.nuscenes_version.clone(),
                lane_resolution: self.lane_resolution,
            },
            ngsim: CsvOptions {
                stride: self.stride,
                split_by: self.ngsim_split.parse::<CsvSplit>()?,
            },
            argoverse1: Argoverse1Options {
                extra_targets: self.extra_targets,
            },
            commonroad: CommonRoadOptions {
                stride: self.stride,
            },
        })
    }
}

/// Runs the task.
pub fn run(args: &Args) -> anyhow::Result<()> {
    match &args.command {
        Command::Inspect { source, json } => inspect(source, json.as_ref()),
        Command::Export { source, out, cache } => export(source, out, cache.as_ref()),
        Command::GenerateHighd(g) => generate(g),
        Command::Batch(b) => write_batch(b),
    }
}

fn write_batch(args: &BatchArgs) -> anyhow::Result<()> {
    let split = args.data.split()?;
    let (data, all) = match &args.checkpoint {
        Some(path) => {
            let ckpt = nest_model::Checkpoint::read(path, &candle_core::Device::Cpu)
                .with_context(|| format!("reading checkpoint {}", path.display()))?;
            let data = args.data.resolve(&ckpt, path)?;
            let all = data.samples(split, &ckpt.config)?;
            (data, all)
        }
        None => {
            let data = args.data.protocol()?;
            let all = data.protocol_samples(split)?;
            (data, all)
        }
    };
    let n = all.len();
    let k = args.samples.clamp(1, n);
    let picked: Vec<nest_data::Sample> = (0..k).map(|i| all[i * n / k].clone()).collect();
    let batch = nest_data::Batch::collate(&picked, &candle_core::Device::Cpu)?;
    let command = std::env::args().skip(1).collect::<Vec<_>>().join(" ");
    let extra = std::collections::BTreeMap::from([
        ("command".to_string(), format!("cargo xtask {command}")),
        ("dataset".to_string(), data.run_name()),
        ("split".to_string(), split.to_string()),
        (
            "checkpoint".to_string(),
            args.checkpoint.as_ref().map_or_else(
                || "none (protocol spec)".to_string(),
                |p| p.display().to_string(),
            ),
        ),
    ]);
    if let Some(dir) = args.out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    batch.write_safetensors(&args.out, &extra)?;
    println!(
        "wrote {k} of {n} {split} samples of {} ({} agents padded) to {}",
        data.run_name(),
        batch.agents.dim(1)?,
        args.out.display()
    );
    Ok(())
}

fn generate(args: &GenerateArgs) -> anyhow::Result<()> {
    let mut config = GeneratorConfig {
        duration: args.duration,
        lanes: args.lanes,
        density: args.density,
        ..GeneratorConfig::default()
    };
    if let Some(share) = args.truck_share {
        config.truck_share = share;
    }
    if let Some(sigma_m) = args.position_noise {
        config.position_noise = Some(nest_data::highd::generator::PositionNoise {
            sigma_m,
            correlation_s: args.noise_correlation,
        });
    }
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    eprintln!(
        "simulating {} recordings of {} s in parallel ...",
        args.recordings, args.duration
    );
    let summaries = generate_highd(&config, &args.out, args.recordings, args.seed)?;
    println!(
        "{:>4} {:>9} {:>7} {:>6} {:>9} {:>10} {:>8} {:>9}",
        "id", "vehicles", "trucks", "rows", "speed m/s", "headway s", "changes", "veh/km/l"
    );
    for s in &summaries {
        println!(
            "{:>4} {:>9} {:>7} {:>6}k {:>9.2} {:>10.2} {:>8} {:>9.1}",
            s.id,
            s.vehicles,
            s.trucks,
            s.rows / 1000,
            s.mean_speed,
            s.mean_time_headway,
            s.lane_changes,
            s.mean_density
        );
    }
    std::fs::write(
        args.out.join("generator.json"),
        serde_json::to_string_pretty(&serde_json::json!({
            "config": config,
            "seed": args.seed,
            "recordings": summaries,
        }))? + "\n",
    )?;
    println!(
        "wrote {} recordings to {}",
        summaries.len(),
        args.out.display()
    );
    Ok(())
}

fn inspect(args: &SourceArgs, json: Option<&PathBuf>) -> anyhow::Result<()> {
    let source = args.source()?;
    let spec = source.default_spec()?;
    let opened = source.open(&spec)?;
    let report = opened.inspect(&source.dataset, source.split)?;
    println!(
        "{} {} ({} files)",
        report.dataset, report.split, report.files
    );
    println!("  agents                  {:>10}", report.agents);
    if let Some(lanes) = report.lanes {
        println!("  lanes                   {lanes:>10}");
    }
    println!("  windows                 {:>10}", report.windows);
    println!("  samples                 {:>10}", report.samples);
    println!(
        "  mean agents per sample  {:>10.2}",
        report.mean_agents_per_sample
    );
    println!(
        "  max agents per sample   {:>10}",
        report.max_agents_per_sample
    );
    if let Some(n) = report.samples_without_future {
        println!("  samples without future  {n:>10}");
    }
    for (reason, count) in &report.skipped {
        println!("  skipped {reason:<28} {count:>6}");
    }
    if let Some(lanes) = report.lanes {
        println!("  lanes in the maps read   {lanes:>10}");
    }
    for (what, count) in &report.counts {
        println!("  {what:<36} {count:>6}");
    }
    for file in &report.missing_files {
        println!("  missing (skipped)       {file}");
    }
    if let Some(t) = &report.traffic {
        println!("  mean speed (m/s)        {:>10.2}", t.mean_speed);
        println!("  mean time headway (s)   {:>10.2}", t.mean_time_headway);
        println!("  lane changes            {:>10}", t.lane_changes);
    }
    if let Some(path) = json {
        std::fs::write(path, serde_json::to_string_pretty(&report)? + "\n")
            .with_context(|| format!("writing {}", path.display()))?;
        println!("wrote {}", path.display());
    }
    Ok(())
}

fn export(args: &SourceArgs, out: &PathBuf, cache: Option<&PathBuf>) -> anyhow::Result<()> {
    let source = args.source()?;
    let spec = source.default_spec()?;
    let cache = cache.map(SampleCache::new);
    let (samples, outcome) = source.samples(&spec, cache.as_ref())?;
    if let Some(outcome) = outcome {
        eprintln!("sample cache: {outcome:?}");
    }
    let file = std::fs::File::create(out).with_context(|| format!("creating {}", out.display()))?;
    let mut w = std::io::BufWriter::new(file);
    for s in &samples {
        serde_json::to_writer(&mut w, &ExportedSample::from(s))?;
        w.write_all(b"\n")?;
    }
    w.flush()?;
    println!(
        "wrote {} samples of {} to {}",
        samples.len(),
        source.dataset,
        out.display()
    );
    Ok(())
}
