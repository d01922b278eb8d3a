//! `cargo xtask eval`: a checkpoint's metrics on a dataset split beside the physics baselines;
//! with no arguments, the README's main job: the shipped ETH/UCY checkpoints on the bundled
//! data, all five folds, best-of-20, beside constant velocity and published numbers.
//!
//! ```text
//! cargo xtask eval
//! cargo xtask eval --checkpoint weights/eth_ucy-zara1.safetensors --predictions zara1.jsonl
//! cargo xtask eval --checkpoint weights/highway.safetensors --dataset highd --path runs/highd-gen
//! cargo xtask eval --checkpoint weights/eth_ucy-zara1.safetensors --baselines cv,cv-multi,nn --metrics argoverse1
//! ```
//!
//! With a checkpoint, `--baselines` chooses the baseline rows (default `cv,cv-multi`; any of
//! `cv`, `ca`, `ctrv`, `cv-multi`, and `nn`, nest-eval's nearest-neighbour baseline over the
//! train split of the same dataset), and `--metrics argoverse1` adds the Argoverse 1 leaderboard
//! table (minADE_k / minFDE_k / MR_k at `--argoverse-ks`, brier-minFDE_k, argoverse-api
//! semantics) for every row, printed and in the JSON summary.
//!
//! Every number is deterministic: the model evaluates with `Sampling::Eval` (η keyed by the
//! sample id, no Gumbel noise), cv-multi draws with per-sample seeds, and sums are exact
//! (nest-eval's accumulator), so a checkpoint gives the same table on every run and thread count.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use candle_core::{DType, Device};
use candle_nn::{VarBuilder, VarMap};
use nest_data::registry::Source;
use nest_data::{Sample, Selection, Split};
use nest_eval::predictions::{PredictionRecord, write_predictions};
use nest_eval::predictor::{predict_dataset, predict_dataset_with};
use nest_eval::report::{
    ReportRow, argoverse_json, argoverse_markdown, horizon_markdown, metrics_json, metrics_markdown,
};
use nest_eval::{
    ArgoverseConfig, Baseline, BaselinePredictor, NearestNeighbour, NearestNeighbourOptions,
    Predictor, Summary,
};
use nest_model::checkpoint::Checkpoint;
use nest_model::{FastNest, HypergraphMode, NestModel};
use serde_json::{Value, json};

use crate::dataset_args::{DatasetArgs, keep_target_only};
use crate::device::{OnDevice, device};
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
    /// NEST's (minADE, minFDE) with the learned hypergraph, beside the draws of a randomised
    /// hypergraph (`--draws N > 1` only).
    learned: Option<(f64, f64)>,
}

/// One draw's NEST (minADE_K, minFDE_K) and (minADE_5, minFDE_5).
type DrawMetrics = ((f64, f64), (f64, f64));

/// Mean, sample standard deviation (0 for one draw) and the values over the draws, per fold
/// (in table order) and for the five-fold average of each draw.
type Spread = ((f64, f64), (f64, f64), Vec<(f64, f64)>);

/// Mean (`Σ v / n`) and sample standard deviation (`n − 1`; 0 for fewer than two values) of
/// `values`.
fn mean_sd(values: &[f64]) -> (f64, f64) {
    let n = values.len().max(1) as f64;
    let mean = values.iter().fold(0.0, |acc, v| acc + v / n);
    let sd = if values.len() < 2 {
        0.0
    } else {
        (values.iter().fold(0.0, |acc, v| acc + (v - mean).powi(2)) / (n - 1.0)).sqrt()
    };
    (mean, sd)
}

fn draw_spread(per_fold: &BTreeMap<&str, FoldRow>) -> Vec<(String, Spread)> {
    let stats = |values: Vec<(f64, f64)>| -> Spread {
        let a = mean_sd(&values.iter().map(|v| v.0).collect::<Vec<_>>());
        let f = mean_sd(&values.iter().map(|v| v.1).collect::<Vec<_>>());
        ((a.0, f.0), (a.1, f.1), values)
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
    /// The hypergraph the model pools over: learned (as formed), empty (no memberships),
    /// random[:SEED] (each hyperedge's members redrawn among the sample's agents, same sizes) or
    /// degree-preserving[:SEED] (the learned one randomised by swaps of members between
    /// hyperedges: every agent keeps its number of memberships, every hyperedge its size).
    #[arg(long, default_value = "learned")]
    hypergraph: HypergraphMode,
    /// Write each sample's agents and hyperedges (members, shortcuts, C, alpha, beta) into the
    /// predictions file.
    #[arg(long)]
    with_hypergraph: bool,
    /// Evaluate on the candle path instead of the inference fast path (`nest_model::fast`;
    /// the two agree to 1e-5, `crates/nest-model/tests/fast.rs`). The candle path is always
    /// used for `--hypergraph empty|random|degree-preserving` and `--with-hypergraph`.
    #[arg(long)]
    candle: bool,
    /// Counterfactual: drop every surrounding agent, so the model sees only the target (the
    /// baselines never use them). Tells whether a model uses its neighbours at all, whatever
    /// its interaction module (also ablation C).
    #[arg(long)]
    target_only: bool,
    /// With `--hypergraph random[:SEED]` or `degree-preserving[:SEED]`: evaluate `N` random
    /// draws, seeds `SEED .. SEED + N`, and report their mean (the five-fold table's NEST row)
    /// and the sample standard deviation over the draws, every draw, and the learned
    /// hypergraph's numbers beside them (per fold and for the average without a checkpoint).
    /// One draw is a noisy estimate of a counterfactual whose expected effect may be smaller
    /// than its spread.
    #[arg(long, default_value_t = 1)]
    draws: u64,
    /// With `--checkpoint`: the baseline rows, comma separated, among cv, ca, ctrv, cv-multi
    /// and nn (the nearest-neighbour baseline over the train split of the same dataset).
    /// Default: cv,cv-multi.
    #[arg(long, value_delimiter = ',')]
    baselines: Option<Vec<String>>,
    /// Neighbours (modes) of the nn baseline.
    #[arg(long, default_value_t = 6)]
    nn_k: usize,
    /// Softmax temperature of the nn baseline's probabilities, metres.
    #[arg(long, default_value_t = 1.0)]
    nn_temperature: f64,
    /// With `--checkpoint`: `argoverse1` adds the Argoverse 1 leaderboard metrics
    /// (argoverse-api semantics) of every row to the output and the JSON summary.
    #[arg(long)]
    metrics: Option<String>,
    /// The ks of the Argoverse 1 metrics.
    #[arg(long, value_delimiter = ',', default_value = "1,6")]
    argoverse_ks: Vec<usize>,
    /// The miss threshold of the Argoverse 1 MR_k (a miss: minFDE_k > this), metres.
    #[arg(long, default_value_t = 2.0)]
    argoverse_miss_threshold: f64,
    /// cpu, cuda or cuda:N (the GPU of ordinal N; cuda is 0), cuda in a build with
    /// `--features cuda`. On a GPU the model evaluates on the candle path, as with `--candle`
    /// (the inference fast path is CPU-only); the baselines always run on the CPU.
    #[arg(long, default_value = "cpu")]
    device: String,
}

/// A baseline row of `eval`: a physics baseline or the nearest-neighbour baseline.
enum BaselineChoice {
    Physics(Baseline),
    Nearest,
}

impl BaselineChoice {
    fn parse(name: &str) -> anyhow::Result<Self> {
        Ok(match name {
            "nn" => Self::Nearest,
            other => Self::Physics(
                Baseline::parse(other)
                    .map_err(|e| anyhow::anyhow!("{e}; or nn, the nearest-neighbour baseline"))?,
            ),
        })
    }
}

/// The choices of `--baselines`, `--metrics` and the nn options that `evaluate` needs.
struct Rows {
    baselines: Vec<BaselineChoice>,
    argoverse: Option<ArgoverseConfig>,
    nn: NearestNeighbourOptions,
}

impl Rows {
    fn of(args: &Args) -> anyhow::Result<Self> {
        let names: Vec<String> = match &args.baselines {
            Some(names) => names.clone(),
            None => vec!["cv".into(), "cv-multi".into()],
        };
        let argoverse = match args.metrics.as_deref() {
            None => None,
            Some("argoverse1") => Some(ArgoverseConfig::new(
                &args.argoverse_ks,
                args.argoverse_miss_threshold,
            )?),
            Some(other) => bail!("unknown --metrics {other:?} (argoverse1)"),
        };
        Ok(Self {
            baselines: names
                .iter()
                .map(|n| BaselineChoice::parse(n.trim()))
                .collect::<anyhow::Result<_>>()?,
            argoverse,
            nn: NearestNeighbourOptions {
                k: args.nn_k,
                temperature: args.nn_temperature,
            },
        })
    }

    /// Today's rows: cv and cv-multi, no Argoverse metrics (the five-fold table).
    fn default_rows() -> Self {
        Self {
            baselines: vec![
                BaselineChoice::Physics(Baseline::ConstantVelocity),
                BaselineChoice::Physics(Baseline::MultiModalCv(Default::default())),
            ],
            argoverse: None,
            nn: NearestNeighbourOptions::default(),
        }
    }
}

/// The data a checkpoint runs on, defaulting to what its metadata records (`eval`, `diagnose`).
#[derive(clap::Args)]
pub struct CheckpointData {
    /// eth_ucy, highd, argoverse1, av2, nuscenes, ngsim-mat, ngsim-csv or commonroad
    /// (default: the dataset recorded in the checkpoint).
    #[arg(long)]
    pub dataset: Option<String>,
    /// Data directory (default for eth_ucy: the bundled copy).
    #[arg(long)]
    pub path: Option<PathBuf>,
    /// ETH/UCY fold (default: the checkpoint's).
    #[arg(long)]
    pub fold: Option<String>,
    /// highd, ngsim-csv, commonroad: spec steps between consecutive current frames of a
    /// vehicle (5 = 1 s at 5 Hz).
    #[arg(long, default_value_t = 5)]
    pub stride: usize,
    /// train, val, test, or all: every recording / scenario / file of the source, as a test
    /// set (highd, ngsim-csv, commonroad).
    #[arg(long, default_value = "test")]
    pub split: String,
    /// av2: every scenario under `--path` (default: the bundled root), whatever the split:
    /// the transfer of a model trained on other data (Argoverse 1).
    #[arg(long)]
    pub every_scenario: bool,
    /// Window the data with the checkpoint's `t_h` / `t_f` instead of the dataset protocol's
    /// (its rate must be the one the checkpoint was trained at): with `--dataset av2`, an
    /// Argoverse 1 model on the last 20 observed and the first 30 future steps.
    #[arg(long)]
    pub model_window: bool,
    /// argoverse1: the train split (the nn baseline's trajectories) holds the extra targets
    /// too, as a model trained with `--extra-targets` saw them; the evaluated split keeps the
    /// protocol's AGENT only.
    #[arg(long)]
    pub extra_targets: bool,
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
            (None, false) => rec_dataset.clone(),
            (None, true) => bail!("{} records no dataset: pass --dataset", path.display()),
        };
        if self.model_window && !rec_dataset.is_empty() {
            check_same_rate(&rec_dataset, &dataset)
                .with_context(|| format!("--model-window with {}", path.display()))?;
        }
        Ok(DatasetArgs {
            dataset,
            path: self.path.clone(),
            fold: self.fold.clone().or(rec_fold),
            stride: self.stride,
            extra_targets: self.extra_targets,
            every_scenario: self.every_scenario,
            model_window: self.model_window,
        })
    }

    /// The dataset of the arguments alone (no checkpoint: `--dataset` is required).
    pub fn protocol(&self) -> anyhow::Result<DatasetArgs> {
        let Some(dataset) = self.dataset.clone() else {
            bail!("without --checkpoint, --dataset is needed");
        };
        if self.model_window {
            bail!("--model-window needs the model's --checkpoint");
        }
        Ok(DatasetArgs {
            dataset,
            path: self.path.clone(),
            fold: self.fold.clone(),
            stride: self.stride,
            extra_targets: self.extra_targets,
            every_scenario: self.every_scenario,
            model_window: false,
        })
    }

    /// The split (or `all`).
    pub fn split(&self) -> anyhow::Result<Selection> {
        Ok(self.split.parse()?)
    }
}

/// `--model-window`: the model's steps are those of the dataset it was trained on
/// (`trained`), so the dataset it reads (`read`) must have the same protocol rate.
fn check_same_rate(trained: &str, read: &str) -> anyhow::Result<()> {
    let rate = |name: &str| -> anyhow::Result<f64> {
        let source = Source {
            dataset: name.to_string(),
            path: None,
            fold: None,
            split: Split::Test.into(),
            highd: Default::default(),
            av2: Default::default(),
            nuscenes: Default::default(),
            ngsim: Default::default(),
            argoverse1: Default::default(),
            commonroad: Default::default(),
        };
        Ok(source.default_spec()?.rate_hz)
    };
    let (a, b) = (rate(trained)?, rate(read)?);
    if (a - b).abs() > 1e-9 {
        bail!("trained on {trained} at {a} Hz, {read} is {b} Hz");
    }
    Ok(())
}

/// The inference fast path of `ckpt` (it covers every configuration), unless `--candle` or
/// the model is on a GPU (then `None`, and the candle path evaluates).
fn fast_path(args: &Args, ckpt: &Checkpoint, device: &Device) -> anyhow::Result<Option<FastNest>> {
    if args.candle || !device.is_cpu() {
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
    summarise_with(records, ks, None)
}

/// [`summarise`], with the Argoverse 1 metrics of `argoverse` when given.
pub fn summarise_with(
    records: &[PredictionRecord],
    ks: &[usize],
    argoverse: Option<&ArgoverseConfig>,
) -> anyhow::Result<Summary> {
    Ok(nest_eval::summarise_records(records, ks, argoverse)?)
}

/// The model and the baselines of `choice` on `samples` (`nn`: the nearest-neighbour
/// predictor built on the training samples): rows in table order, and the model's records.
#[allow(clippy::too_many_arguments)]
fn evaluate(
    on: &OnDevice,
    fast: Option<&FastNest>,
    samples: &Vec<Sample>,
    batch_size: usize,
    label: &str,
    with_hypergraph: bool,
    choice: &Rows,
    nearest: Option<&NearestNeighbour>,
) -> anyhow::Result<(Vec<ReportRow>, Vec<PredictionRecord>)> {
    let model = on.model;
    let k = model.modes();
    let ks: Vec<usize> = {
        let mut ks = vec![1, 5.min(k), k];
        ks.dedup();
        ks
    };
    let progress = Progress::new(label, 1 + choice.baselines.len() as u64);
    let argoverse = choice.argoverse.as_ref();
    // The inference fast path computes the same predictions (`crates/nest-model/tests/fast.rs`);
    // the candle path is kept for what only it records (counterfactual hypergraphs, per-sample
    // hyperedges).
    let predictor: &dyn nest_eval::Predictor = match fast {
        Some(f) if !with_hypergraph && model.hypergraph_mode() == HypergraphMode::Learned => f,
        _ => on,
    };
    let records = predict_dataset_with(predictor, samples, batch_size, with_hypergraph)?;
    progress.step(1, &format!("{} on {} samples", model.name(), records.len()));
    let name = match model.hypergraph_mode() {
        HypergraphMode::Learned => model.name(),
        mode => format!("{} (hypergraph {})", model.name(), mode.name()),
    };
    let mut rows = vec![ReportRow::new(
        name,
        summarise_with(&records, &ks, argoverse)?,
    )];
    for (i, b) in choice.baselines.iter().enumerate() {
        let physics;
        let predictor: &dyn Predictor = match b {
            BaselineChoice::Physics(baseline) => {
                physics = BaselinePredictor {
                    baseline: *baseline,
                    seed: 0,
                };
                &physics
            }
            BaselineChoice::Nearest => {
                nearest.context("the nn baseline needs its training samples")?
            }
        };
        let recs = predict_dataset(predictor, samples, batch_size)?;
        rows.push(ReportRow::new(
            predictor.name(),
            summarise_with(&recs, &[1, 5.min(k), k], argoverse)?,
        ));
        let step_name = match b {
            BaselineChoice::Physics(Baseline::MultiModalCv(_)) => "cv-multi".to_string(),
            _ => predictor.name(),
        };
        progress.step(2 + i as u64, &step_name);
    }
    progress.finish();
    Ok((rows, records))
}

/// The model's records on `samples` with the learned hypergraph (the fast path when there is
/// one), whatever hypergraph `model` evaluates with.
fn predict_learned(
    on: &OnDevice,
    fast: Option<&FastNest>,
    samples: &Vec<Sample>,
    batch_size: usize,
) -> anyhow::Result<Vec<PredictionRecord>> {
    let model = on
        .model
        .clone()
        .with_hypergraph_mode(HypergraphMode::Learned);
    let learned = OnDevice {
        model: &model,
        device: on.device.clone(),
    };
    let predictor: &dyn Predictor = match fast {
        Some(f) => f,
        None => &learned,
    };
    Ok(predict_dataset_with(predictor, samples, batch_size, false)?)
}

/// `+0.0123 / −0.0045`-style cell of a signed pair, or of the pair divided by `sd` (one decimal;
/// `–` where the standard deviation is 0).
fn signed(v: (f64, f64), sd: Option<(f64, f64)>) -> String {
    let one = |x: f64, s: Option<f64>| match s {
        None => format!("{x:+.4}"),
        Some(s) if s > 0.0 => format!("{:+.1}", x / s),
        Some(_) => "–".to_string(),
    };
    format!(
        "{} / {}",
        one(v.0, sd.map(|s| s.0)),
        one(v.1, sd.map(|s| s.1))
    )
}

/// A row of the comparison with the learned hypergraph: learned, the draws' mean, their
/// difference and the difference in standard deviations of the draws.
fn against_learned(name: &str, learned: (f64, f64), mean: (f64, f64), sd: (f64, f64)) -> String {
    let diff = (mean.0 - learned.0, mean.1 - learned.1);
    format!(
        "| {name} | {:.4} / {:.4} | {:.4} / {:.4} | {} | {} |",
        learned.0,
        learned.1,
        mean.0,
        mean.1,
        signed(diff, None),
        signed(diff, Some(sd))
    )
}

/// One evaluation's minADE_K, minFDE_K and RMSE of the most probable mode at 5 s.
type OneDraw = (f64, f64, Option<f64>);

fn one_draw(records: &[PredictionRecord], k: usize) -> anyhow::Result<OneDraw> {
    let summary = summarise(records, &[k])?;
    let rmse = summary
        .rmse_at_s
        .iter()
        .find(|r| (r.seconds - 5.0).abs() < 1e-9)
        .and_then(|r| r.rmse);
    match summary.at(k).map(|a| (a.min_ade, a.min_fde)) {
        Some((Some(a), Some(f))) => Ok((a, f, rmse)),
        _ => bail!("no metrics at k = {k}"),
    }
}

/// `--draws N > 1` with a checkpoint: draws `1 .. N` of the randomised hypergraph (draw 0 is
/// `first`, the records already evaluated), the learned hypergraph beside them, printed as a
/// table (mean, sample standard deviation, their difference from learned, every draw) and
/// returned as JSON.
fn one_draws(
    args: &Args,
    on: &OnDevice,
    fast: Option<&FastNest>,
    samples: &Vec<Sample>,
    first: &[PredictionRecord],
) -> anyhow::Result<Value> {
    let model = on.model;
    let k = model.modes();
    let seed = args.hypergraph.seed().unwrap_or(0);
    let mut draws = vec![one_draw(first, k)?];
    for d in 1..args.draws {
        let drawn = model
            .clone()
            .with_hypergraph_mode(args.hypergraph.with_seed(seed.wrapping_add(d)));
        let drawn = OnDevice {
            model: &drawn,
            device: on.device.clone(),
        };
        let records = predict_dataset_with(&drawn, samples, args.batch_size, false)?;
        draws.push(one_draw(&records, k)?);
        eprintln!(
            "{} draw {} of {}",
            args.hypergraph.name(),
            d + 1,
            args.draws
        );
    }
    let learned = one_draw(&predict_learned(on, fast, samples, args.batch_size)?, k)?;
    let rmse: Option<Vec<f64>> = draws.iter().map(|d| d.2).collect();
    let ade = mean_sd(&draws.iter().map(|d| d.0).collect::<Vec<_>>());
    let fde = mean_sd(&draws.iter().map(|d| d.1).collect::<Vec<_>>());
    let rmse = rmse.as_deref().map(mean_sd).zip(learned.2);
    let cells = |a: String, f: String, r: Option<String>| match (&rmse, r) {
        (Some(_), Some(r)) => format!("{a} | {f} | {r} |"),
        _ => format!("{a} | {f} |"),
    };
    println!(
        "{} hypergraph, {} draws (seeds {seed}..{}): mean ± standard deviation over the draws\n",
        args.hypergraph.name(),
        args.draws,
        seed.wrapping_add(args.draws - 1)
    );
    println!(
        "{}",
        cells(
            format!("| hypergraph | minADE_{k}"),
            format!("minFDE_{k}"),
            Some("RMSE 5 s".into())
        )
    );
    println!(
        "{}",
        cells("|---|---:".into(), "---:".into(), Some("---:".into()))
    );
    let f4 = |v: f64| format!("{v:.4}");
    let row = |name: &str, a: f64, f: f64, r: Option<f64>| {
        println!(
            "{}",
            cells(format!("| {name} | {}", f4(a)), f4(f), r.map(f4))
        )
    };
    row("learned", learned.0, learned.1, learned.2);
    let name = args.hypergraph.name();
    row(
        &format!("{name}, mean of {} draws", args.draws),
        ade.0,
        fde.0,
        rmse.map(|r| r.0.0),
    );
    row(
        "standard deviation over the draws",
        ade.1,
        fde.1,
        rmse.map(|r| r.0.1),
    );
    let diff = |mean: f64, reference: f64| mean - reference;
    let (da, df) = (diff(ade.0, learned.0), diff(fde.0, learned.1));
    let dr = rmse.map(|(r, l)| diff(r.0, l));
    println!(
        "{}",
        cells(
            format!("| mean − learned | {da:+.4}"),
            format!("{df:+.4}"),
            dr.map(|d| format!("{d:+.4}"))
        )
    );
    let in_sd = |d: f64, sd: f64| {
        if sd > 0.0 {
            format!("{:+.1}", d / sd)
        } else {
            "–".to_string()
        }
    };
    println!(
        "{}",
        cells(
            format!("| (mean − learned) / sd | {}", in_sd(da, ade.1)),
            in_sd(df, fde.1),
            dr.zip(rmse).map(|(d, (r, _))| in_sd(d, r.1))
        )
    );
    for (d, draw) in draws.iter().enumerate() {
        row(
            &format!("draw, seed {}", seed.wrapping_add(d as u64)),
            draw.0,
            draw.1,
            draw.2,
        );
    }
    println!();
    let json_draw = |d: &OneDraw| json!({ format!("minADE_{k}"): d.0, format!("minFDE_{k}"): d.1, "rmse_5s": d.2 });
    Ok(json!({
        "count": args.draws,
        "seeds": [seed, seed.wrapping_add(args.draws - 1)],
        "learned": json_draw(&learned),
        "mean": json_draw(&(ade.0, fde.0, rmse.map(|r| r.0.0))),
        "sd": json_draw(&(ade.1, fde.1, rmse.map(|r| r.0.1))),
        "per_draw": draws.iter().map(json_draw).collect::<Vec<_>>(),
    }))
}

fn write(path: &Path, text: &str) -> anyhow::Result<()> {
    std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))
}

/// Per horizon in `seconds`, the samples whose ground truth is valid at its step
/// (`round(seconds / dt)`, 1-based, as nest-eval's RMSE): the denominators of the RMSE
/// column, the same for every row.
fn horizon_counts(samples: &[Sample], seconds: &[f64]) -> Vec<u64> {
    seconds
        .iter()
        .map(|&s| {
            samples
                .iter()
                .filter(|x| {
                    let step = (s / x.dt).round().max(0.0) as usize;
                    step >= 1 && x.future_mask.get(step - 1).copied().unwrap_or(false)
                })
                .count() as u64
        })
        .collect()
}

/// nest-eval's per-horizon RMSE table with a last row of the samples per horizon.
fn horizon_table(rows: &[ReportRow], seconds: &[f64], counts: &[u64]) -> String {
    let mut out = horizon_markdown(rows, seconds);
    let cells: Vec<String> = counts.iter().map(u64::to_string).collect();
    out.push_str(&format!("| samples | {} |\n", cells.join(" | ")));
    out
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
    if args.draws > 1 && args.hypergraph.seed().is_none() {
        bail!("--draws N > 1 needs --hypergraph random[:SEED] or degree-preserving[:SEED]");
    }
    // Before any work: a CUDA name without the feature is refused here.
    let device = device(&args.device)?;
    match &args.checkpoint {
        Some(path) => one(args, path, &device),
        None if args.baselines.is_some() || args.metrics.is_some() => bail!(
            "--baselines and --metrics need --checkpoint (the five-fold table has fixed rows)"
        ),
        None => main_job(args, &device),
    }
}

fn one(args: &Args, path: &Path, device: &Device) -> anyhow::Result<()> {
    let (model, ckpt) = load_model_on(path, device)?;
    let model = model.with_hypergraph_mode(args.hypergraph);
    let on = OnDevice {
        model: &model,
        device: device.clone(),
    };
    let fast = fast_path(args, &ckpt, device)?;
    let data = args.data.resolve(&ckpt, path)?;
    let split = args.data.split()?;
    let mut samples = data.samples(split, model.config())?;
    if args.target_only {
        keep_target_only(&mut samples);
    }
    let choice = Rows::of(args)?;
    let nearest = if choice
        .baselines
        .iter()
        .any(|b| matches!(b, BaselineChoice::Nearest))
    {
        let train = data.samples(Split::Train, model.config())?;
        Some(NearestNeighbour::new(&train, choice.nn)?)
    } else {
        None
    };
    let (rows, records) = evaluate(
        &on,
        fast.as_ref(),
        &samples,
        args.batch_size,
        &data.run_name(),
        args.with_hypergraph,
        &choice,
        nearest.as_ref(),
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
    if let Some(nn) = &nearest {
        let r = nn.report();
        println!(
            "nn: {} of {} training samples of the train split ({} skipped: a masked future step), \
             k = {}, temperature {} m\n",
            r.kept, r.samples, r.masked_future, choice.nn.k, choice.nn.temperature
        );
    }
    println!("{}", metrics_markdown(&rows));
    if let Some(av) = &choice.argoverse {
        println!(
            "Argoverse 1 metrics (argoverse-api semantics: the lowest-FDE mode of the k most \
             probable, probabilities renormalised over them; a miss: FDE > {} m)\n",
            av.miss_threshold
        );
        println!("{}", argoverse_markdown(&rows));
    }
    let seconds = [1.0, 2.0, 3.0, 4.0, 5.0];
    let horizon = samples
        .first()
        .map_or(0.0, |s| s.dt * s.future.len() as f64);
    let counts = horizon_counts(&samples, &seconds);
    if horizon >= 5.0 - 1e-9 {
        println!(
            "RMSE of the most probable mode (m); samples: those with ground truth at the horizon\n"
        );
        println!("{}", horizon_table(&rows, &seconds, &counts));
    }
    let draws = if args.draws > 1 {
        Some(one_draws(args, &on, fast.as_ref(), &samples, &records)?)
    } else {
        None
    };
    if let Some(out) = &args.predictions {
        write_predictions(out, &records)?;
        println!("wrote {} predictions to {}", records.len(), out.display());
    }
    if let Some(out) = &args.json {
        let mut value = json!({
            "checkpoint": path.display().to_string(),
            "dataset": data.run_name(),
            "split": split.to_string(),
            "hypergraph": args.hypergraph.name(),
            "target_only": args.target_only,
            "rows": metrics_json(&rows),
            "rmse": nest_eval::report::horizon_json(&rows, &seconds),
            "rmse_samples": counts,
        });
        if let (Some(draws), Some(map)) = (draws, value.as_object_mut()) {
            map.insert("draws".into(), draws);
        }
        if let (Some(_), Some(m)) = (&choice.argoverse, value.as_object_mut()) {
            m.insert("argoverse1".into(), argoverse_json(&rows));
        }
        if let (Some(nn), Some(m)) = (&nearest, value.as_object_mut()) {
            let r = nn.report();
            m.insert(
                "nn".into(),
                json!({
                    "training_samples": r.samples,
                    "kept": r.kept,
                    "skipped_masked_future": r.masked_future,
                    "k": choice.nn.k,
                    "temperature_m": choice.nn.temperature,
                }),
            );
        }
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

fn main_job(args: &Args, device: &Device) -> anyhow::Result<()> {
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
        let (model, ckpt) = load_model_on(&path, device)?;
        let model = model.with_hypergraph_mode(args.hypergraph);
        let on = OnDevice {
            model: &model,
            device: device.clone(),
        };
        let fast = fast_path(args, &ckpt, device)?;
        k = model.modes();
        let data = DatasetArgs {
            dataset: "eth_ucy".into(),
            path: args.data.path.clone(),
            fold: Some(fold.to_string()),
            stride: 1,
            extra_targets: false,
            every_scenario: false,
            model_window: false,
        };
        let mut samples = data.samples(Split::Test, model.config())?;
        if args.target_only {
            keep_target_only(&mut samples);
        }
        let (rows, _) = evaluate(
            &on,
            fast.as_ref(),
            &samples,
            args.batch_size,
            fold,
            false,
            &Rows::default_rows(),
            None,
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
        if let Some(seed) = args.hypergraph.seed() {
            for d in 1..args.draws {
                let drawn = model
                    .clone()
                    .with_hypergraph_mode(args.hypergraph.with_seed(seed.wrapping_add(d)));
                let on_drawn = OnDevice {
                    model: &drawn,
                    device: device.clone(),
                };
                let records = predict_dataset_with(&on_drawn, &samples, args.batch_size, false)?;
                let summary = summarise(&records, &[5.min(k), k])?;
                let row = ReportRow::new(drawn.name(), summary);
                match (at(&row, k), at(&row, 5.min(k))) {
                    ((Some(a), Some(f)), (Some(a5), Some(f5))) => draws.push(((a, f), (a5, f5))),
                    _ => bail!("fold {fold}, draw {}: no metrics", seed.wrapping_add(d)),
                }
                eprintln!(
                    "{fold}: {} draw {} of {}",
                    args.hypergraph.name(),
                    d + 1,
                    args.draws
                );
            }
        }
        // The learned hypergraph beside the draws of a randomised one.
        let learned = if args.draws > 1 {
            let records = predict_learned(&on, fast.as_ref(), &samples, args.batch_size)?;
            match at(&ReportRow::new(model.name(), summarise(&records, &[k])?), k) {
                (Some(a), Some(f)) => Some((a, f)),
                _ => bail!("fold {fold}, learned hypergraph: no metrics"),
            }
        } else {
            None
        };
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
                learned,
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
        if let Some(seed) = args.hypergraph.seed() {
            println!(
                "\n{} hypergraph, {} draws (seeds {seed}..{}): mean ± standard deviation over the draws\n",
                args.hypergraph.name(),
                args.draws,
                seed.wrapping_add(args.draws - 1)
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
        println!(
            "\nagainst the learned hypergraph: mean of the draws − learned, and that difference in standard deviations of the draws\n"
        );
        println!(
            "| minADE_{k} / minFDE_{k} | learned | {} (mean) | mean − learned | (mean − learned) / sd |\n|---|---:|---:|---:|---:|",
            args.hypergraph.name()
        );
        let learned: Vec<(f64, f64)> = FOLDS
            .iter()
            .filter_map(|f| per_fold.get(f).and_then(|v| v.learned))
            .collect();
        let learned_avg = {
            let n = learned.len().max(1) as f64;
            learned
                .iter()
                .fold((0.0, 0.0), |acc, v| (acc.0 + v.0 / n, acc.1 + v.1 / n))
        };
        let references = learned.iter().copied().chain([learned_avg]);
        for ((name, (mean, sd, _)), reference) in spread.iter().zip(references) {
            println!("{}", against_learned(name, reference, *mean, *sd));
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
            if let (Some((a, f)), Some(Value::Object(m))) = (v.learned, folds.get_mut(*fold)) {
                m.insert("learned".into(), json!({ ade.clone(): a, fde.clone(): f }));
            }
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
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        args: Args,
    }

    /// Argoverse 1 and 2 are both 10 Hz; ETH/UCY is 2.5 Hz and highD 5 Hz.
    #[test]
    fn model_window_needs_the_training_rate() {
        check_same_rate("argoverse1", "av2").unwrap();
        check_same_rate("argoverse1", "argoverse1").unwrap();
        let err = check_same_rate("argoverse1", "eth_ucy")
            .unwrap_err()
            .to_string();
        assert!(err.contains("10 Hz") && err.contains("2.5 Hz"), "{err}");
        assert!(check_same_rate("highd", "av2").is_err());
    }

    fn parse(argv: &[&str]) -> Args {
        Cli::try_parse_from(std::iter::once("eval").chain(argv.iter().copied()))
            .unwrap()
            .args
    }

    #[test]
    fn default_rows_are_cv_and_cv_multi_without_argoverse() {
        let rows = Rows::of(&parse(&[])).unwrap();
        assert!(rows.argoverse.is_none());
        let names: Vec<&str> = rows
            .baselines
            .iter()
            .map(|b| match b {
                BaselineChoice::Physics(b) => b.name(),
                BaselineChoice::Nearest => "nn",
            })
            .collect();
        assert_eq!(names, ["cv", "mmcv"]);
        let default = Rows::default_rows();
        assert_eq!(default.baselines.len(), 2);
        assert!(default.argoverse.is_none());
    }

    #[test]
    fn baselines_and_argoverse_metrics_are_parsed() {
        let args = parse(&[
            "--baselines",
            "cv,nn,ctrv",
            "--metrics",
            "argoverse1",
            "--argoverse-ks",
            "6,1",
            "--argoverse-miss-threshold",
            "3",
            "--nn-k",
            "4",
        ]);
        let rows = Rows::of(&args).unwrap();
        assert!(matches!(rows.baselines[1], BaselineChoice::Nearest));
        assert!(matches!(
            rows.baselines[2],
            BaselineChoice::Physics(Baseline::Ctrv)
        ));
        let av = rows.argoverse.unwrap();
        assert_eq!(av.ks, [1, 6]);
        assert_eq!(av.miss_threshold, 3.0);
        assert_eq!(rows.nn.k, 4);
        let leaderboard = Rows::of(&parse(&["--metrics", "argoverse1"])).unwrap();
        assert_eq!(leaderboard.argoverse, Some(ArgoverseConfig::leaderboard()));
    }

    #[test]
    fn bad_choices_are_refused() {
        let err = |argv: &[&str]| Rows::of(&parse(argv)).err().unwrap().to_string();
        assert!(err(&["--baselines", "cv,knn"]).contains("nn, the nearest-neighbour"));
        assert!(err(&["--metrics", "argoverse2"]).contains("unknown --metrics"));
        assert!(err(&["--metrics", "argoverse1", "--argoverse-ks", "0"]).contains(">= 1"));
        // The five-fold table has fixed rows.
        let e = run(&parse(&["--baselines", "nn"])).unwrap_err().to_string();
        assert!(e.contains("need --checkpoint"), "{e}");
        let e = run(&parse(&["--metrics", "argoverse1"]))
            .unwrap_err()
            .to_string();
        assert!(e.contains("need --checkpoint"), "{e}");
    }

    /// `--device`: cpu by default; cuda, cuda:N parse (refused before any work without the
    /// feature, naming the build); other names are refused.
    #[test]
    fn device_is_parsed_and_cuda_refused_without_the_feature() {
        assert_eq!(parse(&[]).device, "cpu");
        assert_eq!(parse(&["--device", "cuda:1"]).device, "cuda:1");
        let e = run(&parse(&["--device", "tpu"])).unwrap_err().to_string();
        assert!(e.contains("unknown device"), "{e}");
        let e = run(&parse(&["--device", "cuda:x"]))
            .unwrap_err()
            .to_string();
        assert!(e.contains("GPU ordinal"), "{e}");
        if !cfg!(feature = "cuda") {
            // Refused before the checkpoint is read (it does not exist).
            for name in ["cuda", "cuda:0"] {
                let args = parse(&["--checkpoint", "missing.safetensors", "--device", name]);
                let e = run(&args).unwrap_err().to_string();
                assert!(e.contains("--features cuda"), "{name}: {e}");
            }
        }
    }

    fn row(draws: Vec<(f64, f64)>) -> FoldRow {
        FoldRow {
            samples: 1,
            nest: draws[0],
            nest5: draws[0],
            cv: (0.0, 0.0),
            cvm: (0.0, 0.0),
            draws,
            learned: None,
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

    /// The comparison row: differences signed to 4 decimals, in standard deviations to one,
    /// a dash where the draws did not vary.
    #[test]
    fn against_learned_signs_the_differences() {
        assert_eq!(
            against_learned("eth", (0.5, 1.0), (0.51, 0.99), (0.005, 0.0)),
            "| eth | 0.5000 / 1.0000 | 0.5100 / 0.9900 | +0.0100 / -0.0100 | +2.0 / – |"
        );
        assert_eq!(mean_sd(&[1.0, 3.0]), (2.0, 2f64.sqrt()));
        assert_eq!(mean_sd(&[4.0]), (4.0, 0.0));
    }

    /// Counts per horizon: a sample counts at `s` seconds when its future step `s / dt` is
    /// valid. Two samples at 5 Hz, one valid for 1 s (5 steps), one for all 25.
    #[test]
    fn horizon_counts_are_the_samples_with_ground_truth_there() {
        let mut samples = nest_data::synthetic::crowd_samples(4, 0..2, 16, 25, 1).unwrap();
        for (s, valid) in samples.iter_mut().zip([5usize, 25]) {
            s.dt = 0.2;
            s.future_mask = (0..25).map(|k| k < valid).collect();
        }
        assert_eq!(
            horizon_counts(&samples, &[1.0, 2.0, 3.0, 4.0, 5.0]),
            vec![2, 1, 1, 1, 1]
        );
        assert_eq!(horizon_counts(&samples, &[0.0, 6.0]), vec![0, 0]);
    }

    #[test]
    fn split_all_parses_and_stride_is_kept() {
        let a = parse(&[
            "--checkpoint",
            "x.safetensors",
            "--split",
            "all",
            "--stride",
            "2",
        ]);
        assert_eq!(a.data.split().unwrap(), Selection::All);
        assert_eq!(a.data.stride, 2);
        assert!(parse(&["--split", "every"]).data.split().is_err());
    }
}
