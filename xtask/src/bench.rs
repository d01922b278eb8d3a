//! `cargo xtask bench`: inference latency, throughput, training-step time and the scaling of
//! the forward pass with the number of agents, for NEST and for its pairwise ablation C.
//!
//! ```text
//! cargo xtask bench --json bench.json
//! cargo xtask bench --checkpoint runs/eth_ucy-zara1/best.safetensors --agents 12,64,256,1024,2048
//! RAYON_NUM_THREADS=1 cargo xtask bench --json bench-1thread.json
//! ```
//!
//! The model is the `eth_ucy` preset with the seeded initialisation (`--seed`), or the model of
//! `--checkpoint`; the pairwise model is the same configuration with ablation C (seeded: a
//! checkpoint holds no pairwise weights unless it is a C model). Timings are wall-clock
//! medians and 95th percentiles (nearest rank) over `--runs` repetitions after `--warmup`
//! untimed ones, in evaluation mode (`Sampling::Eval`) unless stated:
//!
//! 1. **Scene latency** (the paper's protocol): every agent of one 12-agent scene predicted,
//!    i.e. the 12 agent-centric samples of one ETH/UCY test window with exactly 12 targets (of
//!    those, the one whose samples have the fewest agents: a window's samples also hold the
//!    pedestrians seen during the observation who are not targets), one batch, one forward
//!    pass. Collation is outside the clock.
//! 2. **Throughput**: `--batch-size` (64) evenly spaced samples of the zara1 test split in one
//!    batch; samples per second = batch / median.
//! 3. **Training step**: forward + loss + backward + gradient norm + AdamW step
//!    (`nest_model::train::AdamW`, `Sampling::Train`) on `--batch-size` evenly spaced samples
//!    of the zara1 val split (the same kind of samples as training, built faster; `--train-runs`
//!    repetitions; the weights change between repetitions, as in training).
//! 4. **Scaling**: the forward pass of one sample with `n` agents (target + `n − 1`
//!    neighbours) for `n` in `--agents`, with `s` fixed by the configuration, for the full model
//!    and ablation C, and the interaction module alone on the same `F_a` (hypergraph forming +
//!    pooling vs pairwise attention). The sample comes from a synthetic pedestrian scene built
//!    with nest-data's [`nest_data::synthetic`] crowd: ETH/UCY has no window with 1024
//!    agents. The growth exponent is the least-squares slope of `log t` over `log n`.
//!
//! When the configuration's `t_h` / `t_f` are not ETH/UCY's (8 / 12), items 1–3 use synthetic
//! scenes of the same sizes instead (said in the output).
//!
//! The JSON (`--json`) holds every number: device, threads, load average, configuration,
//! parameter counts, and each timing's runs, median, p95, mean, min (milliseconds).
//!
//! # Shapes
//! Scene latency: `agents [12, N, 8, 8]`, `N` the most agents of the 12 samples; throughput and
//! training: `[64, N, 8, 8]`; scaling: `[1, n, t_h, 8]`.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, bail};
use candle_core::{DType, Device};
use candle_nn::VarMap;
use nest_data::eth_ucy::{EthUcy, Fold, bundled_root};
use nest_data::{Batch, Dataset, Sample, SampleSpec, Split};
use nest_model::train::{AdamW, OptimConfig};
use nest_model::{
    Ablation, Checkpoint, HypergraphForming, HypergraphPooling, NestConfig, NestLoss, NestModel,
    PairwiseInteraction, Sampling, seeded_var_builder,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::progress::Progress;
use crate::train::device;

/// Arguments of `cargo xtask bench`.
#[derive(clap::Args)]
pub struct Args {
    /// Where to write every number as JSON.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Time this checkpoint's model (default: the eth_ucy preset, seeded).
    #[arg(long)]
    checkpoint: Option<PathBuf>,
    /// Seed of the initial weights (and of the synthetic scenes).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Timed repetitions of the scene latency and throughput (at least 100 for the latency).
    #[arg(long, default_value_t = 100)]
    runs: usize,
    /// Untimed repetitions before each measurement.
    #[arg(long, default_value_t = 5)]
    warmup: usize,
    /// Timed training steps.
    #[arg(long, default_value_t = 20)]
    train_runs: usize,
    /// Timed repetitions per agent count of the scaling measurement.
    #[arg(long, default_value_t = 30)]
    scaling_runs: usize,
    /// Samples per batch of the throughput and training measurements.
    #[arg(long, default_value_t = 64)]
    batch_size: usize,
    /// Agent counts n of the scaling measurement, comma separated.
    #[arg(long, value_delimiter = ',', default_value = "12,64,256,1024")]
    agents: Vec<usize>,
    /// cpu or cuda.
    #[arg(long, default_value = "cpu")]
    device: String,
}

/// Wall-clock statistics of one measurement, milliseconds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Timing {
    /// Timed repetitions.
    pub runs: usize,
    /// Median.
    pub median_ms: f64,
    /// 95th percentile (nearest rank).
    pub p95_ms: f64,
    /// Mean.
    pub mean_ms: f64,
    /// Fastest run.
    pub min_ms: f64,
}

impl Timing {
    /// Statistics of `ms` (at least one value).
    pub fn of(ms: &[f64]) -> Timing {
        let mut s = ms.to_vec();
        s.sort_by(f64::total_cmp);
        let n = s.len().max(1);
        let rank = |q: f64| {
            s.get(((q * n as f64).ceil() as usize).clamp(1, n) - 1)
                .copied()
        };
        let median = if n % 2 == 1 {
            s.get(n / 2).copied()
        } else {
            match (s.get(n / 2 - 1), s.get(n / 2)) {
                (Some(a), Some(b)) => Some(0.5 * (a + b)),
                _ => None,
            }
        };
        Timing {
            runs: s.len(),
            median_ms: median.unwrap_or(f64::NAN),
            p95_ms: rank(0.95).unwrap_or(f64::NAN),
            mean_ms: s.iter().sum::<f64>() / n as f64,
            min_ms: s.first().copied().unwrap_or(f64::NAN),
        }
    }
}

/// Times `f`: `warmup` untimed calls, then `runs` timed ones (the device synchronised before
/// the clock stops), with a progress bar.
fn measure(
    label: &str,
    warmup: usize,
    runs: usize,
    device: &Device,
    mut f: impl FnMut() -> anyhow::Result<()>,
) -> anyhow::Result<Timing> {
    let runs = runs.max(1);
    let bar = Progress::new(label, (warmup + runs) as u64);
    let every = ((warmup + runs) / 10).max(1);
    let mut ms = Vec::with_capacity(runs);
    for i in 0..warmup + runs {
        let start = Instant::now();
        f()?;
        device.synchronize()?;
        let elapsed = start.elapsed().as_secs_f64() * 1e3;
        if i >= warmup {
            ms.push(elapsed);
        }
        if (i + 1) % every == 0 || i + 1 == warmup + runs {
            let what = if i < warmup { "warm-up" } else { "timed" };
            bar.step((i + 1) as u64, &format!("{what}, last {elapsed:.2} ms"));
        }
    }
    bar.finish();
    Ok(Timing::of(&ms))
}

/// The samples of `targets` of nest-data's synthetic crowd of `n` pedestrians
/// ([`nest_data::synthetic::crowd_samples`]) over the configuration's `t_h + t_f` steps, every
/// other agent a neighbour.
///
/// # Errors
/// As [`nest_data::synthetic::crowd_samples`].
pub fn synthetic_samples(
    n: usize,
    targets: std::ops::Range<usize>,
    config: &NestConfig,
    seed: u64,
) -> anyhow::Result<Vec<Sample>> {
    Ok(nest_data::synthetic::crowd_samples(
        n, targets, config.t_h, config.t_f, seed,
    )?)
}

/// The 12 samples of the ETH/UCY test window with exactly 12 targets whose samples have the
/// fewest agents (the most agents of any of its samples; ties: the first window of the test
/// files of zara1, zara2, univ, eth, hotel, in that order), with its description.
fn twelve_agent_scene(config: &NestConfig) -> anyhow::Result<Option<(Vec<Sample>, String)>> {
    let spec = config.sample_spec(&SampleSpec::eth_ucy())?;
    let mut best: Option<(usize, Vec<Sample>, String)> = None;
    for fold in [Fold::Zara1, Fold::Zara2, Fold::Univ, Fold::Eth, Fold::Hotel] {
        let data = EthUcy::load(&bundled_root(), fold, Split::Test, &spec)?;
        let samples: Vec<Sample> = (0..data.len())
            .map(|i| data.get(i))
            .collect::<nest_data::Result<_>>()?;
        // Samples of one window are consecutive (one entry per target of the window).
        for group in samples.chunk_by(|a, b| a.scene_id == b.scene_id && a.frame == b.frame) {
            if group.len() != 12 {
                continue;
            }
            let most = group.iter().map(|s| s.agents.len()).max().unwrap_or(0);
            if best.as_ref().is_none_or(|b| most < b.0) {
                let what = format!(
                    "eth_ucy {} test, {} frame {}: 12 targets, {}..={} agents per sample",
                    fold.name(),
                    group[0].scene_id,
                    group[0].frame,
                    group.iter().map(|s| s.agents.len()).min().unwrap_or(0),
                    most
                );
                best = Some((most, group.to_vec(), what));
            }
        }
        if best.as_ref().is_some_and(|b| b.0 <= 12) {
            break;
        }
    }
    Ok(best.map(|(_, g, w)| (g, w)))
}

/// At most `k` evenly spaced samples of `fold`'s `split`.
fn spaced_samples(
    config: &NestConfig,
    fold: Fold,
    split: Split,
    k: usize,
) -> anyhow::Result<Vec<Sample>> {
    let spec = config.sample_spec(&SampleSpec::eth_ucy())?;
    let data = EthUcy::load(&bundled_root(), fold, split, &spec)?;
    let n = data.len();
    let k = k.min(n);
    (0..k)
        .map(|i| Ok(data.get(i * n / k)?))
        .collect::<anyhow::Result<Vec<_>>>()
}

/// One row of the scaling table.
#[derive(Debug, Clone, Serialize)]
pub struct ScalingRow {
    /// Agents `n` of the sample (target included).
    pub agents: usize,
    /// Forward pass of the full model.
    pub full: Timing,
    /// Forward pass of ablation C.
    pub pairwise: Timing,
    /// Hypergraph forming + pooling alone on `F_a`.
    pub full_interaction: Timing,
    /// Pairwise attention alone on `F_a`.
    pub pairwise_interaction: Timing,
}

/// A batch measurement.
#[derive(Debug, Clone, Serialize)]
pub struct BatchTiming {
    /// Where the samples come from.
    pub source: String,
    /// Samples in the batch `B`.
    pub samples: usize,
    /// Padded agents per sample `N`.
    pub padded_agents: usize,
    /// Mean real agents per sample.
    pub mean_agents: f64,
    /// The timing.
    pub timing: Timing,
    /// `B / median`.
    pub samples_per_s: f64,
}

/// Everything `cargo xtask bench` measures.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    /// `cpu` or `cuda`.
    pub device: String,
    /// `candle_core::utils::get_num_threads()`.
    pub candle_threads: usize,
    /// `RAYON_NUM_THREADS`, when set.
    pub rayon_num_threads: Option<String>,
    /// `CANDLE_NUM_THREADS`, when set.
    pub candle_num_threads: Option<String>,
    /// `std::thread::available_parallelism()`.
    pub available_parallelism: usize,
    /// `/proc/loadavg` at the start and at the end (1, 5, 15 minutes), where readable.
    pub load_average: BTreeMap<String, Vec<f64>>,
    /// Where the weights come from.
    pub weights: String,
    /// The model's configuration.
    pub config: NestConfig,
    /// Parameters of the model and of its ablation C.
    pub parameters: BTreeMap<String, usize>,
    /// Warm-up repetitions before each measurement.
    pub warmup: usize,
    /// (1) every agent of a 12-agent scene in one batch.
    pub scene_latency: BatchTiming,
    /// (2) batched throughput.
    pub throughput: BatchTiming,
    /// (3) one training step.
    pub train_step: BatchTiming,
    /// (4) forward time against the number of agents, with `s` fixed.
    pub scaling: Vec<ScalingRow>,
    /// Least-squares slope of `log t` over `log n` per column of `scaling`.
    pub scaling_exponent: BTreeMap<String, f64>,
    /// The hyperedges `s` of the scaling measurement.
    pub hyperedges: usize,
}

fn load_average() -> Option<Vec<f64>> {
    let text = std::fs::read_to_string("/proc/loadavg").ok()?;
    text.split_whitespace()
        .take(3)
        .map(|v| v.parse().ok())
        .collect()
}

/// The least-squares slope of `ln y` over `ln x`.
pub fn log_log_slope(points: &[(f64, f64)]) -> f64 {
    let pts: Vec<(f64, f64)> = points
        .iter()
        .filter(|p| p.0 > 0.0 && p.1 > 0.0)
        .map(|p| (p.0.ln(), p.1.ln()))
        .collect();
    let n = pts.len() as f64;
    if pts.len() < 2 {
        return f64::NAN;
    }
    let (mx, my) = (
        pts.iter().map(|p| p.0).sum::<f64>() / n,
        pts.iter().map(|p| p.1).sum::<f64>() / n,
    );
    let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    let sxx: f64 = pts.iter().map(|p| (p.0 - mx) * (p.0 - mx)).sum();
    sxy / sxx
}

fn param_count(varmap: &VarMap) -> usize {
    varmap
        .all_vars()
        .iter()
        .map(|v| v.as_tensor().elem_count())
        .sum()
}

fn batch_timing(
    source: String,
    samples: &[Sample],
    timing: Timing,
    padded_agents: usize,
) -> BatchTiming {
    let b = samples.len();
    BatchTiming {
        source,
        samples: b,
        padded_agents,
        mean_agents: samples.iter().map(|s| s.agents.len()).sum::<usize>() as f64 / b.max(1) as f64,
        samples_per_s: b as f64 / (timing.median_ms / 1e3),
        timing,
    }
}

/// Runs the task.
/// `--batch-size` samples for the throughput (`Split::Test`) and training-step (`Split::Val`)
/// timings: evenly spaced zara1 samples of that split, or, for a configuration with other
/// `t_h` / `t_f`, a synthetic scene; with a description of the source.
fn batch_samples(
    config: &NestConfig,
    args: &Args,
    eth_ucy_sizes: bool,
    split: Split,
) -> anyhow::Result<(Vec<Sample>, String)> {
    Ok(if eth_ucy_sizes {
        (
            spaced_samples(config, Fold::Zara1, split, args.batch_size)?,
            format!("eth_ucy zara1 {split}, evenly spaced"),
        )
    } else {
        (
            synthetic_samples(
                args.batch_size.max(16),
                0..args.batch_size,
                config,
                args.seed,
            )?,
            "synthetic scene".to_string(),
        )
    })
}

pub fn run(args: &Args) -> anyhow::Result<()> {
    if args.runs < 100 {
        eprintln!(
            "note: --runs {} (< 100) runs; the protocol asks for at least 100",
            args.runs
        );
    }
    if args.agents.contains(&0) || args.batch_size == 0 {
        bail!("--agents and --batch-size must be positive");
    }
    let device = device(&args.device)?;
    let mut load = BTreeMap::new();
    if let Some(l) = load_average() {
        load.insert("start".to_string(), l);
    }
    let threads = candle_core::utils::get_num_threads();
    let rayon = std::env::var("RAYON_NUM_THREADS").ok();
    let candle_env = std::env::var("CANDLE_NUM_THREADS").ok();
    println!(
        "device {}, {threads} candle threads{}{}, load average {}",
        args.device,
        rayon
            .as_deref()
            .map_or(String::new(), |v| format!(", RAYON_NUM_THREADS={v}")),
        candle_env
            .as_deref()
            .map_or(String::new(), |v| format!(", CANDLE_NUM_THREADS={v}")),
        load.get("start")
            .map_or("unknown".to_string(), |l| format!("{l:?}"))
    );

    // The models: full (or the checkpoint's) and ablation C, sharing the seeded weights.
    let full_map = VarMap::new();
    let (config, weights) = match &args.checkpoint {
        Some(path) => {
            let ckpt = Checkpoint::read(path, &device)
                .with_context(|| format!("reading {}", path.display()))?;
            (
                ckpt.config.clone(),
                format!("checkpoint {}", path.display()),
            )
        }
        None => (
            NestConfig::eth_ucy(),
            format!("eth_ucy preset, seeded initialisation (seed {})", args.seed),
        ),
    };
    let vb = seeded_var_builder(&full_map, args.seed, DType::F32, &device);
    let full = NestModel::new(&config, vb.clone())?;
    if let Some(path) = &args.checkpoint {
        Checkpoint::read(path, &device)?
            .load_into(&full_map)
            .with_context(|| format!("loading {}", path.display()))?;
    }
    let pair_config = NestConfig {
        ablation: Ablation::PairwiseGraph,
        ..config.clone()
    };
    let pair_map = VarMap::new();
    let pair_vb = seeded_var_builder(&pair_map, args.seed, DType::F32, &device);
    let pairwise = NestModel::new(&pair_config, pair_vb.clone())?;
    let mut parameters = BTreeMap::new();
    parameters.insert(format!("{:?}", config.ablation), param_count(&full_map));
    parameters.insert("PairwiseGraph".to_string(), param_count(&pair_map));
    println!(
        "model: {weights}; ablation {} ({} parameters), pairwise C ({} parameters)",
        config.ablation.letter(),
        param_count(&full_map),
        param_count(&pair_map)
    );
    let eval = full.eval_seed();
    let forward = |model: &NestModel, batch: &Batch| -> anyhow::Result<()> {
        model.forward(batch, Sampling::Eval { seed: eval })?;
        Ok(())
    };
    let eth_ucy_sizes = config.t_h == 8 && config.t_f == 12;

    // (1) Scene latency.
    let scene = if eth_ucy_sizes {
        twelve_agent_scene(&config)?
    } else {
        None
    };
    let (scene, scene_source) = match scene {
        Some(s) => s,
        None => (
            synthetic_samples(12, 0..12, &config, args.seed)?,
            "synthetic 12-agent scene (every agent a target)".to_string(),
        ),
    };
    let batch = Batch::collate(&scene, &device)?;
    let n_pad = batch.agents.dims4()?.1;
    let timing = measure("scene latency", args.warmup, args.runs, &device, || {
        forward(&full, &batch)
    })?;
    let scene_latency = batch_timing(scene_source, &scene, timing, n_pad);
    println!(
        "(1) scene latency, {} samples ({}): median {:.2} ms, p95 {:.2} ms over {} runs",
        scene_latency.samples, scene_latency.source, timing.median_ms, timing.p95_ms, timing.runs
    );

    // (2) Throughput.
    let (samples, source) = batch_samples(&config, args, eth_ucy_sizes, Split::Test)?;
    let batch = Batch::collate(&samples, &device)?;
    let n_pad = batch.agents.dims4()?.1;
    let timing = measure("throughput", args.warmup, args.runs, &device, || {
        forward(&full, &batch)
    })?;
    let throughput = batch_timing(source, &samples, timing, n_pad);
    println!(
        "(2) throughput, batch {} (N = {n_pad}): median {:.2} ms, p95 {:.2} ms: {:.0} samples/s",
        throughput.samples, timing.median_ms, timing.p95_ms, throughput.samples_per_s
    );

    // (3) Training step.
    let (samples, source) = batch_samples(&config, args, eth_ucy_sizes, Split::Val)?;
    let batch = Batch::collate(&samples, &device)?;
    let n_pad = batch.agents.dims4()?.1;
    let train_map = VarMap::new();
    let train_model = NestModel::new(
        &config,
        seeded_var_builder(&train_map, args.seed, DType::F32, &device),
    )?;
    if let Some(path) = &args.checkpoint {
        Checkpoint::read(path, &device)?.load_into(&train_map)?;
    }
    let mut optim = AdamW::new(&train_map, OptimConfig::default())?;
    let criterion = NestLoss::default();
    let mut rng = ChaCha8Rng::seed_from_u64(args.seed);
    let timing = measure(
        "train step",
        args.warmup.min(3),
        args.train_runs,
        &device,
        || {
            let (_, parts) = train_model.loss(&batch, Sampling::Train(&mut rng), &criterion)?;
            let grads = parts.total.backward()?;
            let norm = optim.grad_norm(&grads)?;
            optim.step(&grads, 1e-4, (1.0 / (norm + 1e-6)).min(1.0))?;
            Ok(())
        },
    )?;
    let train_step = batch_timing(source, &samples, timing, n_pad);
    println!(
        "(3) training step, batch {} (N = {n_pad}): median {:.1} ms, p95 {:.1} ms: {:.0} samples/s",
        train_step.samples, timing.median_ms, timing.p95_ms, train_step.samples_per_s
    );

    // (4) Scaling with n.
    let forming = if config.ablation.uses_hypergraph() {
        Some((
            HypergraphForming::new(&config, vb.pp("forming"))?,
            HypergraphPooling::new(&config, vb.pp("pooling"))?,
        ))
    } else {
        None
    };
    let pair_module = PairwiseInteraction::new(&pair_config, pair_vb.pp("pairwise"))?;
    let mut scaling = Vec::new();
    for &n in &args.agents {
        let samples = synthetic_samples(n, 0..1, &config, args.seed)?;
        let batch = Batch::collate(&samples, &device)?;
        let runs = args.scaling_runs;
        let full_t = measure(&format!("full n={n}"), args.warmup, runs, &device, || {
            forward(&full, &batch)
        })?;
        let pair_t = measure(
            &format!("pairwise n={n}"),
            args.warmup,
            runs,
            &device,
            || forward(&pairwise, &batch),
        )?;
        let fa = full
            .forward(&batch, Sampling::Eval { seed: eval })?
            .agent_features;
        let full_i = match &forming {
            Some((forming, pooling)) => measure(
                &format!("forming+pooling n={n}"),
                args.warmup,
                runs,
                &device,
                || {
                    let graph =
                        forming.forward_batch(&fa, &batch, Sampling::Eval { seed: eval })?;
                    pooling.forward(&fa, &batch.agent_valid, &graph, None)?;
                    Ok(())
                },
            )?,
            None => Timing::of(&[f64::NAN]),
        };
        let fa_c = pairwise
            .forward(&batch, Sampling::Eval { seed: eval })?
            .agent_features;
        let pair_i = measure(
            &format!("pairwise attention n={n}"),
            args.warmup,
            runs,
            &device,
            || {
                pair_module.forward(&fa_c, &batch.agent_valid)?;
                Ok(())
            },
        )?;
        println!(
            "(4) n = {n:>5}: full {:>9.2} ms (forming+pooling {:>8.2} ms), pairwise C {:>9.2} ms (attention {:>8.2} ms)",
            full_t.median_ms, full_i.median_ms, pair_t.median_ms, pair_i.median_ms
        );
        scaling.push(ScalingRow {
            agents: n,
            full: full_t,
            pairwise: pair_t,
            full_interaction: full_i,
            pairwise_interaction: pair_i,
        });
    }
    let column = |f: &dyn Fn(&ScalingRow) -> f64| {
        log_log_slope(
            &scaling
                .iter()
                .map(|r| (r.agents as f64, f(r)))
                .collect::<Vec<_>>(),
        )
    };
    let mut exponent = BTreeMap::new();
    exponent.insert("full".to_string(), column(&|r| r.full.median_ms));
    exponent.insert("pairwise".to_string(), column(&|r| r.pairwise.median_ms));
    exponent.insert(
        "full_interaction".to_string(),
        column(&|r| r.full_interaction.median_ms),
    );
    exponent.insert(
        "pairwise_interaction".to_string(),
        column(&|r| r.pairwise_interaction.median_ms),
    );
    println!(
        "    growth exponent of the median over n (log-log slope): full {:.2}, pairwise {:.2}, forming+pooling {:.2}, pairwise attention {:.2}",
        exponent["full"],
        exponent["pairwise"],
        exponent["full_interaction"],
        exponent["pairwise_interaction"]
    );
    if let Some(l) = load_average() {
        load.insert("end".to_string(), l);
    }
    let report = Report {
        device: args.device.clone(),
        candle_threads: threads,
        rayon_num_threads: rayon,
        candle_num_threads: candle_env,
        available_parallelism: std::thread::available_parallelism().map_or(1, usize::from),
        load_average: load,
        weights,
        config: config.clone(),
        parameters,
        warmup: args.warmup,
        scene_latency,
        throughput,
        train_step,
        scaling,
        scaling_exponent: exponent,
        hyperedges: config.hyperedges,
    };
    if let Some(path) = &args.json {
        std::fs::write(path, serde_json::to_string_pretty(&report)? + "\n")
            .with_context(|| format!("writing {}", path.display()))?;
        println!("wrote {}", path.display());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timing_statistics_by_hand() {
        let ms: Vec<f64> = (1..=20).map(f64::from).rev().collect();
        let t = Timing::of(&ms);
        assert_eq!(t.runs, 20);
        assert_eq!(t.median_ms, 10.5);
        assert_eq!(t.p95_ms, 19.0); // nearest rank: ceil(0.95 · 20) = 19th value
        assert_eq!(t.mean_ms, 10.5);
        assert_eq!(t.min_ms, 1.0);
        let t = Timing::of(&[3.0, 1.0, 2.0]);
        assert_eq!((t.median_ms, t.p95_ms), (2.0, 3.0));
    }

    #[test]
    fn log_log_slope_recovers_powers() {
        let lin: Vec<(f64, f64)> = [12.0, 64.0, 256.0, 1024.0].map(|n| (n, 3.0 * n)).to_vec();
        assert!((log_log_slope(&lin) - 1.0).abs() < 1e-12);
        let quad: Vec<(f64, f64)> = [12.0, 64.0, 256.0].map(|n| (n, 0.5 * n * n)).to_vec();
        assert!((log_log_slope(&quad) - 2.0).abs() < 1e-12);
        assert!(log_log_slope(&[(1.0, 1.0)]).is_nan());
    }

    /// Every synthetic sample has the n agents asked for, all observed, with the spec's sizes;
    /// the scene is the same for the same seed.
    #[test]
    fn synthetic_samples_have_n_agents() {
        let config = NestConfig::eth_ucy();
        for n in [1, 12, 64] {
            let s = synthetic_samples(n, 0..1, &config, 3).unwrap();
            assert_eq!(s[0].agents.len(), n);
            assert_eq!(s[0].future.len(), 12);
            assert!(s[0].agents.iter().all(|a| a.mask.iter().all(|&m| m)));
        }
        let scene = synthetic_samples(12, 0..12, &config, 3).unwrap();
        assert_eq!(scene.len(), 12);
        assert_eq!(scene, synthetic_samples(12, 0..12, &config, 3).unwrap());
        assert_ne!(scene, synthetic_samples(12, 0..12, &config, 4).unwrap());
    }
}
