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
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, bail};
use candle_core::{DType, Device};
use candle_nn::VarMap;
use nest_data::eth_ucy::{EthUcy, Fold, bundled_root};
use nest_data::{Batch, Dataset, Sample, SampleSpec, Split};
use nest_model::train::{AdamW, OptimConfig};
use nest_model::{
    Ablation, Checkpoint, FastNest, HypergraphForming, HypergraphPooling, NestConfig, NestLoss,
    NestModel, PairwiseInteraction, Sampling, StepSampling, TrainOptions, TrainStep,
    batch_gradients, seeded_var_builder,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::device::device;
use crate::progress::Progress;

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
    /// cpu, cuda or cuda:N (the GPU of ordinal N; cuda is 0), cuda in a build with
    /// `--features cuda`.
    #[arg(long, default_value = "cpu")]
    device: String,
    /// Time the PyTorch twin (`python/nest_torch`) on the same weights and batches in the same
    /// run, alternating in blocks, with this Python (default `python3`; it needs torch,
    /// safetensors and numpy). Without them the Rust side runs alone.
    #[arg(long, num_args = 0..=1, default_missing_value = "python3", value_name = "PYTHON")]
    compare_torch: Option<String>,
    /// Repetitions per contender and block when alternating.
    #[arg(long, default_value_t = 10)]
    block: usize,
    /// Pause after each block (milliseconds). Off by default: on the CI machine a pause lets
    /// the cores clock down, and the next block's first ~30 ms run slower (the medians by
    /// position in a 10-run block of the 12-agent scene after a 100 ms pause fall from 4.2 to
    /// 2.9 ms), which penalises the contender with the shortest runs.
    #[arg(long, default_value_t = 0)]
    pause_ms: u64,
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
    /// Forward pass of the model on the inference fast path ([`FastNest`]).
    pub fast: Timing,
    /// Forward pass of ablation C on the fast path.
    pub fast_pairwise: Timing,
    /// Forward pass of the model on the candle path.
    pub full: Timing,
    /// Forward pass of ablation C on the candle path.
    pub pairwise: Timing,
    /// Hypergraph forming + pooling alone on `F_a` (candle path).
    pub full_interaction: Timing,
    /// Pairwise attention alone on `F_a` (candle path).
    pub pairwise_interaction: Timing,
}

/// One case timed side by side: the same batch through each contender, alternating in blocks.
#[derive(Debug, Clone, Serialize)]
pub struct CaseTiming {
    /// Where the samples come from.
    pub source: String,
    /// Samples in the batch `B`.
    pub samples: usize,
    /// Padded agents per sample `N`.
    pub padded_agents: usize,
    /// Mean real agents per sample.
    pub mean_agents: f64,
    /// Per contender (`rust-fast`, `rust-candle`, `torch-eager`): its timing.
    pub timings: BTreeMap<String, Timing>,
    /// Per contender: `B / median`.
    pub samples_per_s: BTreeMap<String, f64>,
    /// Rust's median over PyTorch eager's (the fast path for inference, candle for the
    /// training step), when PyTorch ran.
    pub rust_over_torch: Option<f64>,
}

/// What the PyTorch side reported about itself.
#[derive(Debug, Clone, Serialize)]
pub struct TorchInfo {
    /// The Python interpreter.
    pub python: String,
    /// `nest_torch.bench_worker`'s `info` answer (torch version, threads, device).
    pub info: serde_json::Value,
}

/// Everything `cargo xtask bench` measures.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    /// `cpu` or `cuda`.
    pub device: String,
    /// `candle_core::utils::get_num_threads()`.
    pub candle_threads: usize,
    /// Threads of the fast path's rayon pool.
    pub rayon_threads: usize,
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
    /// Repetitions per contender and block when alternating.
    pub block: usize,
    /// Pause after each block, milliseconds.
    pub pause_ms: u64,
    /// The PyTorch side (`--compare-torch`), or why it did not run.
    pub torch: Result<TorchInfo, String>,
    /// (1) every agent of a 12-agent scene in one batch.
    pub scene_latency: CaseTiming,
    /// (2) batched throughput.
    pub throughput: CaseTiming,
    /// (3) one training step.
    pub train_step: CaseTiming,
    /// (4) forward time against the number of agents, with `s` fixed.
    pub scaling: Vec<ScalingRow>,
    /// Least-squares slope of `log t` over `log n` per column of `scaling`.
    pub scaling_exponent: BTreeMap<String, f64>,
    /// Least-squares slope of `log t` over `log n` for `n ≥ 64` per column.
    pub scaling_exponent_from_64: BTreeMap<String, f64>,
    /// The hyperedges `s` of the scaling measurement.
    pub hyperedges: usize,
}

/// `/proc/loadavg`'s three averages.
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

/// The PyTorch twin's benchmark worker (`python -m nest_torch.bench_worker`), a child process
/// answering one JSON line per JSON command line.
struct TorchWorker {
    child: std::process::Child,
    stdin: std::process::ChildStdin,
    stdout: std::io::BufReader<std::process::ChildStdout>,
}

impl TorchWorker {
    /// Starts the worker on `checkpoint` with `threads` intra-op threads; `python/` of this
    /// repository is put first on `PYTHONPATH`, so the package needs no install.
    fn start(python: &str, checkpoint: &Path, threads: usize) -> anyhow::Result<(Self, TorchInfo)> {
        use std::process::{Command, Stdio};
        let package = Path::new(env!("CARGO_MANIFEST_DIR")).join("../python");
        let path = match std::env::var_os("PYTHONPATH") {
            Some(old) => {
                let mut p = package.into_os_string();
                p.push(":");
                p.push(old);
                p
            }
            None => package.into_os_string(),
        };
        let mut child = Command::new(python)
            .args(["-m", "nest_torch.bench_worker", "--checkpoint"])
            .arg(checkpoint)
            .args(["--threads", &threads.to_string()])
            .env("PYTHONPATH", path)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .with_context(|| format!("starting {python}"))?;
        let stdin = child.stdin.take().context("no stdin")?;
        let stdout = std::io::BufReader::new(child.stdout.take().context("no stdout")?);
        let mut worker = TorchWorker {
            child,
            stdin,
            stdout,
        };
        let info = worker.call(&serde_json::json!({"cmd": "info"}))?;
        Ok((
            worker,
            TorchInfo {
                python: python.to_string(),
                info,
            },
        ))
    }

    fn call(&mut self, request: &serde_json::Value) -> anyhow::Result<serde_json::Value> {
        use std::io::{BufRead, Write};
        writeln!(self.stdin, "{request}")?;
        self.stdin.flush()?;
        let mut line = String::new();
        if self.stdout.read_line(&mut line)? == 0 {
            bail!("the PyTorch worker exited (see its messages above)");
        }
        let answer: serde_json::Value = serde_json::from_str(&line)
            .with_context(|| format!("the PyTorch worker answered {line:?}"))?;
        if let Some(e) = answer.get("error") {
            bail!("the PyTorch worker: {e}");
        }
        Ok(answer)
    }

    fn load_batch(&mut self, name: &str, batch: &Batch, dir: &Path) -> anyhow::Result<()> {
        let path = dir.join(format!("{name}.safetensors"));
        batch.write_safetensors(&path, &BTreeMap::new())?;
        self.call(&serde_json::json!({"cmd": "load_batch", "name": name, "path": path}))?;
        Ok(())
    }

    /// `iters` timed repetitions of `cmd` (`forward` or `train_step`) on batch `name`, ms.
    fn time(&mut self, cmd: &str, name: &str, iters: usize) -> anyhow::Result<Vec<f64>> {
        let answer = self.call(&serde_json::json!({"cmd": cmd, "name": name, "iters": iters}))?;
        let ms: Vec<f64> = serde_json::from_value(answer["ms"].clone())
            .with_context(|| format!("the PyTorch worker's {cmd} answer {answer}"))?;
        if ms.len() != iters {
            bail!("the PyTorch worker timed {} of {iters} runs", ms.len());
        }
        Ok(ms)
    }
}

impl Drop for TorchWorker {
    fn drop(&mut self) {
        use std::io::Write;
        let _ = writeln!(self.stdin, "{}", serde_json::json!({"cmd": "quit"}));
        let _ = self.stdin.flush();
        let _ = self.child.wait();
    }
}

/// One contender of an alternating measurement.
enum Side<'a> {
    /// A Rust closure, timed here per repetition.
    Rust(&'static str, Box<dyn FnMut() -> anyhow::Result<()> + 'a>),
    /// The PyTorch worker's `cmd` on its batch `name`, timed inside the worker.
    Torch {
        cmd: &'static str,
        name: &'static str,
    },
}

/// Times every side on the same work: `warmup` untimed repetitions each, then rounds of
/// `block` repetitions per side, side after side, until each has `runs` (so a drift of the
/// machine's load touches every side alike), with `pause` after every block. Returns each
/// side's timing by name.
#[allow(clippy::too_many_arguments)]
fn alternate(
    label: &str,
    warmup: usize,
    runs: usize,
    block: usize,
    pause: std::time::Duration,
    device: &Device,
    sides: &mut [Side<'_>],
    mut torch: Option<&mut TorchWorker>,
) -> anyhow::Result<BTreeMap<String, Timing>> {
    let runs = runs.max(1);
    let block = block.clamp(1, runs);
    let rounds = runs.div_ceil(block);
    let bar = Progress::new(label, rounds as u64 + 1);
    let mut ms: Vec<Vec<f64>> = vec![Vec::with_capacity(runs); sides.len()];
    let rust = |f: &mut Box<dyn FnMut() -> anyhow::Result<()> + '_>,
                n: usize,
                out: Option<&mut Vec<f64>>|
     -> anyhow::Result<()> {
        let mut got = Vec::with_capacity(n);
        for _ in 0..n {
            let start = Instant::now();
            f()?;
            device.synchronize()?;
            got.push(start.elapsed().as_secs_f64() * 1e3);
        }
        if let Some(out) = out {
            out.extend(got);
        }
        Ok(())
    };
    for side in sides.iter_mut() {
        match side {
            Side::Rust(_, f) => rust(f, warmup, None)?,
            Side::Torch { cmd, name } => {
                if let Some(w) = torch.as_deref_mut() {
                    w.time(cmd, name, warmup.max(1))?;
                }
            }
        }
    }
    bar.step(1, "warm-up");
    for round in 0..rounds {
        let n = block.min(runs - round * block);
        for (side, out) in sides.iter_mut().zip(ms.iter_mut()) {
            match side {
                Side::Rust(_, f) => rust(f, n, Some(out))?,
                Side::Torch { cmd, name } => {
                    if let Some(w) = torch.as_deref_mut() {
                        out.extend(w.time(cmd, name, n)?);
                    }
                }
            }
            if !pause.is_zero() {
                std::thread::sleep(pause);
            }
        }
        bar.step(
            round as u64 + 2,
            &format!("round {} of {rounds}", round + 1),
        );
    }
    bar.finish();
    Ok(sides
        .iter()
        .zip(&ms)
        .filter(|(_, ms)| !ms.is_empty())
        .map(|(side, ms)| {
            let name = match side {
                Side::Rust(name, _) => name.to_string(),
                Side::Torch { .. } => TORCH.to_string(),
            };
            (name, Timing::of(ms))
        })
        .collect())
}

/// A column of the scaling table: its median for a row.
type Column<'a> = &'a dyn Fn(&ScalingRow) -> f64;

/// Contender names in the report.
const FAST: &str = "rust-fast";
const CANDLE: &str = "rust-candle";
/// The training step [`TrainStep::Sharded`] (the reference step is [`CANDLE`]).
const SHARDED: &str = "rust-sharded";
const TORCH: &str = "torch-eager";

fn case_timing(
    source: String,
    samples: &[Sample],
    padded_agents: usize,
    timings: BTreeMap<String, Timing>,
    rust: &str,
) -> CaseTiming {
    let b = samples.len();
    let samples_per_s = timings
        .iter()
        .map(|(k, t)| (k.clone(), b as f64 / (t.median_ms / 1e3)))
        .collect();
    let rust_over_torch = match (timings.get(rust), timings.get(TORCH)) {
        (Some(r), Some(t)) => Some(r.median_ms / t.median_ms),
        _ => None,
    };
    CaseTiming {
        source,
        samples: b,
        padded_agents,
        mean_agents: samples.iter().map(|s| s.agents.len()).sum::<usize>() as f64 / b.max(1) as f64,
        timings,
        samples_per_s,
        rust_over_torch,
    }
}

fn print_case(what: &str, case: &CaseTiming) {
    println!(
        "{what}, {} samples (N = {}, {}):",
        case.samples, case.padded_agents, case.source
    );
    for (name, t) in &case.timings {
        println!(
            "    {name:<12} median {:>8.2} ms, p95 {:>8.2} ms, {:>8.0} samples/s over {} runs",
            t.median_ms, t.p95_ms, case.samples_per_s[name], t.runs
        );
    }
    if let Some(r) = case.rust_over_torch {
        println!("    Rust / PyTorch eager: {r:.2}");
    }
}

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

/// Runs the task.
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
    let rayon_threads = rayon::current_num_threads();
    let rayon = std::env::var("RAYON_NUM_THREADS").ok();
    let candle_env = std::env::var("CANDLE_NUM_THREADS").ok();
    println!(
        "device {}, {threads} candle threads, {rayon_threads} fast-path threads{}{}, load average {}",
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
    let fast = FastNest::from_varmap(&config, &full_map)?.with_eval_seed(full.eval_seed());
    let pair_config = NestConfig {
        ablation: Ablation::PairwiseGraph,
        ..config.clone()
    };
    let pair_map = VarMap::new();
    let pair_vb = seeded_var_builder(&pair_map, args.seed, DType::F32, &device);
    let pairwise = NestModel::new(&pair_config, pair_vb.clone())?;
    let fast_pairwise = FastNest::from_varmap(&pair_config, &pair_map)?;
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

    // The PyTorch twin, on a checkpoint of exactly these weights.
    let scratch = std::env::temp_dir().join(format!("nest-bench-{}", std::process::id()));
    let mut torch_worker = None;
    let torch: Result<TorchInfo, String> = match &args.compare_torch {
        None => Err("not asked for (--compare-torch [PYTHON])".to_string()),
        Some(python) => {
            let started = (|| -> anyhow::Result<(TorchWorker, TorchInfo)> {
                std::fs::create_dir_all(&scratch)?;
                let ckpt = scratch.join("model.safetensors");
                nest_model::checkpoint::save(&full_map, &config, &ckpt)?;
                TorchWorker::start(python, &ckpt, threads)
            })();
            match started {
                Ok((w, info)) => {
                    println!("PyTorch: {} via {python}", info.info);
                    torch_worker = Some(w);
                    Ok(info)
                }
                Err(e) => {
                    let why = format!("{e:#}");
                    println!("PyTorch side not available ({why}); timing the Rust side alone");
                    Err(why)
                }
            }
        }
    };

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
    // One inference case: the same batch through the fast path, the candle path and PyTorch.
    let inference = |name: &'static str,
                     label: &str,
                     samples: &[Sample],
                     source: String,
                     torch_worker: Option<&mut TorchWorker>|
     -> anyhow::Result<CaseTiming> {
        let batch = Batch::collate(samples, &device)?;
        let n_pad = batch.agents.dims4()?.1;
        let mut torch_worker = torch_worker;
        if let Some(w) = torch_worker.as_deref_mut() {
            w.load_batch(name, &batch, &scratch)?;
        }
        let timings = alternate(
            label,
            args.warmup,
            args.runs,
            args.block,
            std::time::Duration::from_millis(args.pause_ms),
            &device,
            &mut [
                Side::Rust(
                    FAST,
                    Box::new(|| {
                        fast.forward(&batch)?;
                        Ok(())
                    }),
                ),
                Side::Rust(CANDLE, Box::new(|| forward(&full, &batch))),
                Side::Torch {
                    cmd: "forward",
                    name,
                },
            ],
            torch_worker,
        )?;
        Ok(case_timing(source, samples, n_pad, timings, FAST))
    };
    let scene_latency = inference(
        "scene",
        "scene latency",
        &scene,
        scene_source,
        torch_worker.as_mut(),
    )?;
    print_case("(1) scene latency", &scene_latency);

    // (2) Throughput.
    let (samples, source) = batch_samples(&config, args, eth_ucy_sizes, Split::Test)?;
    let throughput = inference(
        "throughput",
        "throughput",
        &samples,
        source,
        torch_worker.as_mut(),
    )?;
    print_case("(2) throughput", &throughput);

    // (3) Training step (candle's autograd; PyTorch's on its own copy of the weights).
    let (samples, source) = batch_samples(&config, args, eth_ucy_sizes, Split::Val)?;
    let batch = Batch::collate(&samples, &device)?;
    let n_pad = batch.agents.dims4()?.1;
    if let Some(w) = torch_worker.as_mut() {
        w.load_batch("train", &batch, &scratch)?;
    }
    let train_map = VarMap::new();
    let train_model = NestModel::new(
        &config,
        seeded_var_builder(&train_map, args.seed, DType::F32, &device),
    )?;
    if let Some(path) = &args.checkpoint {
        Checkpoint::read(path, &device)?.load_into(&train_map)?;
    }
    let mut optim = AdamW::new(&train_map, OptimConfig::default())?;
    // The two Rust sides step the same weights, each with its own optimiser state (timing
    // only; neither trains to a result).
    let mut optim_ref = AdamW::new(&train_map, OptimConfig::default())?;
    let criterion = NestLoss::for_config(&config);
    let vars = train_map.all_vars();
    let mut rng = ChaCha8Rng::seed_from_u64(args.seed);
    let mut rng_ref = ChaCha8Rng::seed_from_u64(args.seed);
    let shards = TrainOptions::default().shards;
    let timings = alternate(
        "train step",
        args.warmup.min(3),
        args.train_runs,
        args.block.min(5),
        std::time::Duration::from_millis(args.pause_ms),
        &device,
        &mut [
            Side::Rust(
                SHARDED,
                Box::new(|| {
                    let (grads, _) = batch_gradients(
                        &train_model,
                        &vars,
                        &samples,
                        &device,
                        &criterion,
                        TrainStep::Sharded,
                        shards,
                        StepSampling::Train(&mut rng),
                    )?;
                    let norm = optim.grad_norm(&grads)?;
                    optim.step(&grads, 1e-4, (1.0 / (norm + 1e-6)).min(1.0))?;
                    Ok(())
                }),
            ),
            Side::Rust(
                CANDLE,
                Box::new(|| {
                    let (grads, _) = batch_gradients(
                        &train_model,
                        &vars,
                        &samples,
                        &device,
                        &criterion,
                        TrainStep::Reference,
                        1,
                        StepSampling::Train(&mut rng_ref),
                    )?;
                    let norm = optim_ref.grad_norm(&grads)?;
                    optim_ref.step(&grads, 1e-4, (1.0 / (norm + 1e-6)).min(1.0))?;
                    Ok(())
                }),
            ),
            Side::Torch {
                cmd: "train_step",
                name: "train",
            },
        ],
        torch_worker.as_mut(),
    )?;
    let train_step = case_timing(source, &samples, n_pad, timings, SHARDED);
    print_case("(3) training step", &train_step);
    drop(torch_worker);
    let _ = std::fs::remove_dir_all(&scratch);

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
        let fast_t = measure(&format!("fast n={n}"), args.warmup, runs, &device, || {
            fast.forward(&batch)?;
            Ok(())
        })?;
        let fast_pair_t = measure(
            &format!("fast pairwise n={n}"),
            args.warmup,
            runs,
            &device,
            || {
                fast_pairwise.forward(&batch)?;
                Ok(())
            },
        )?;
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
            "(4) n = {n:>5}: fast {:>8.2} ms (pairwise C {:>8.2} ms); candle: full {:>8.2} ms (forming+pooling {:>7.2} ms), pairwise C {:>8.2} ms (attention {:>7.2} ms)",
            fast_t.median_ms,
            fast_pair_t.median_ms,
            full_t.median_ms,
            full_i.median_ms,
            pair_t.median_ms,
            pair_i.median_ms
        );
        scaling.push(ScalingRow {
            agents: n,
            fast: fast_t,
            fast_pairwise: fast_pair_t,
            full: full_t,
            pairwise: pair_t,
            full_interaction: full_i,
            pairwise_interaction: pair_i,
        });
    }
    let columns: [(&str, Column); 6] = [
        ("fast", &|r| r.fast.median_ms),
        ("fast_pairwise", &|r| r.fast_pairwise.median_ms),
        ("full", &|r| r.full.median_ms),
        ("pairwise", &|r| r.pairwise.median_ms),
        ("full_interaction", &|r| r.full_interaction.median_ms),
        ("pairwise_interaction", &|r| {
            r.pairwise_interaction.median_ms
        }),
    ];
    let slopes = |from: usize| -> BTreeMap<String, f64> {
        columns
            .iter()
            .map(|(name, f)| {
                let points: Vec<(f64, f64)> = scaling
                    .iter()
                    .filter(|r| r.agents >= from)
                    .map(|r| (r.agents as f64, f(r)))
                    .collect();
                (name.to_string(), log_log_slope(&points))
            })
            .collect()
    };
    let exponent = slopes(0);
    let exponent_64 = slopes(64);
    println!(
        "    growth exponent of the median over n (log-log slope), all n / n >= 64: fast {:.2} / {:.2}, fast pairwise {:.2} / {:.2}, candle full {:.2} / {:.2}, candle pairwise {:.2} / {:.2}",
        exponent["fast"],
        exponent_64["fast"],
        exponent["fast_pairwise"],
        exponent_64["fast_pairwise"],
        exponent["full"],
        exponent_64["full"],
        exponent["pairwise"],
        exponent_64["pairwise"],
    );
    if let Some(l) = load_average() {
        load.insert("end".to_string(), l);
    }
    let report = Report {
        device: args.device.clone(),
        candle_threads: threads,
        rayon_threads,
        rayon_num_threads: rayon,
        candle_num_threads: candle_env,
        available_parallelism: std::thread::available_parallelism().map_or(1, usize::from),
        load_average: load,
        weights,
        config: config.clone(),
        parameters,
        warmup: args.warmup,
        block: args.block,
        pause_ms: args.pause_ms,
        torch,
        scene_latency,
        throughput,
        train_step,
        scaling,
        scaling_exponent: exponent,
        scaling_exponent_from_64: exponent_64,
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
