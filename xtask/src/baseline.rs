//! `cargo xtask baseline`: a physics baseline's predictions for a dataset split, written in
//! nest-eval's JSON Lines predictions format (world coordinates), ready for
//! `cargo xtask metrics`.
//!
//! ```text
//! cargo xtask baseline --name cv --dataset eth_ucy --fold zara1 --split test --predictions cv.jsonl
//! cargo xtask metrics --predictions cv.jsonl --k 1
//! cargo xtask baseline --name nn --dataset eth_ucy --fold zara1 --split test --predictions nn.jsonl
//! ```
//!
//! `nn` is nest-eval's nearest-neighbour baseline: it reads the train split of the same
//! source as its training trajectories.

use std::path::PathBuf;

use nest_data::Split;
use nest_eval::predictions::write_predictions;
use nest_eval::predictor::predict_dataset;
use nest_eval::{
    Baseline, BaselinePredictor, NearestNeighbour, NearestNeighbourOptions, Predictor,
};

use crate::data::SourceArgs;
use crate::progress::Progress;

/// Arguments of `cargo xtask baseline`.
#[derive(clap::Args)]
pub struct Args {
    /// cv, ca, ctrv, cv-multi (Schöller et al.'s multi-modal constant velocity, 20 modes) or
    /// nn (the nearest-neighbour baseline over the train split of the same source).
    #[arg(long)]
    name: String,
    #[command(flatten)]
    source: SourceArgs,
    /// Seed of cv-multi's draws.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Neighbours (modes) of nn.
    #[arg(long, default_value_t = 6)]
    nn_k: usize,
    /// Softmax temperature of nn's probabilities, metres.
    #[arg(long, default_value_t = 1.0)]
    nn_temperature: f64,
    /// Where to write the predictions (JSON Lines).
    #[arg(long)]
    predictions: PathBuf,
}

/// Runs the task.
pub fn run(args: &Args) -> anyhow::Result<()> {
    let source = args.source.source()?;
    let spec = source.default_spec()?;
    let dataset = source.open(&spec)?;
    let physics;
    let nearest;
    let predictor: &dyn Predictor = if args.name == "nn" {
        let train = nest_data::registry::Source {
            split: Split::Train.into(),
            ..source.clone()
        };
        let (samples, _) = train.samples(&spec, None)?;
        nearest = NearestNeighbour::new(
            &samples,
            NearestNeighbourOptions {
                k: args.nn_k,
                temperature: args.nn_temperature,
            },
        )?;
        let r = nearest.report();
        println!(
            "nn: {} of {} training samples of the train split ({} skipped: a masked future step)",
            r.kept, r.samples, r.masked_future
        );
        &nearest
    } else {
        physics = BaselinePredictor {
            baseline: Baseline::parse(&args.name)?,
            seed: args.seed,
        };
        &physics
    };
    let progress = Progress::new(&format!("baseline {}", args.name), 1);
    let records = predict_dataset(predictor, &dataset, 256)?;
    progress.step(1, &format!("{} samples", records.len()));
    progress.finish();
    write_predictions(&args.predictions, &records)?;
    println!(
        "wrote {} predictions of {} on {} {} to {}",
        records.len(),
        args.name,
        source.dataset,
        source.split,
        args.predictions.display()
    );
    Ok(())
}
