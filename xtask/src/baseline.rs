//! `cargo xtask baseline`: a physics baseline's predictions for a dataset split, written in
//! nest-eval's JSON Lines predictions format (world coordinates), ready for
//! `cargo xtask metrics`.
//!
//! ```text
//! cargo xtask baseline --name cv --dataset eth_ucy --fold zara1 --split test --predictions cv.jsonl
//! cargo xtask metrics --predictions cv.jsonl --k 1
//! ```

use std::path::PathBuf;

use nest_data::Split;
use nest_data::eth_ucy::Fold;
use nest_data::highd::HighdOptions;
use nest_data::registry::Source;
use nest_eval::predictions::write_predictions;
use nest_eval::predictor::predict_dataset;
use nest_eval::{Baseline, BaselinePredictor};

use crate::progress::Progress;

/// Arguments of `cargo xtask baseline`.
#[derive(clap::Args)]
pub struct Args {
    /// cv, ca, ctrv or cv-multi (Schöller et al.'s multi-modal constant velocity, 20 modes).
    #[arg(long)]
    name: String,
    /// eth_ucy or highd.
    #[arg(long)]
    dataset: String,
    /// Data directory (default for eth_ucy: the bundled copy).
    #[arg(long)]
    path: Option<PathBuf>,
    /// ETH/UCY fold: eth, hotel, univ, zara1, zara2.
    #[arg(long)]
    fold: Option<String>,
    /// train, val or test.
    #[arg(long, default_value = "test")]
    split: String,
    /// highD: steps between consecutive current frames of a vehicle.
    #[arg(long, default_value_t = 1)]
    stride: usize,
    /// Seed of cv-multi's draws.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Where to write the predictions (JSON Lines).
    #[arg(long)]
    predictions: PathBuf,
}

/// Runs the task.
pub fn run(args: &Args) -> anyhow::Result<()> {
    let source = Source {
        dataset: args.dataset.clone(),
        path: args.path.clone(),
        fold: args.fold.as_deref().map(str::parse::<Fold>).transpose()?,
        split: args.split.parse::<Split>()?,
        highd: HighdOptions {
            stride: args.stride,
            recordings: None,
        },
    };
    let spec = source.default_spec()?;
    let dataset = source.open(&spec)?;
    let predictor = BaselinePredictor {
        baseline: Baseline::parse(&args.name)?,
        seed: args.seed,
    };
    let progress = Progress::new(&format!("baseline {}", args.name), 1);
    let records = predict_dataset(&predictor, &dataset, 256)?;
    progress.step(1, &format!("{} samples", records.len()));
    progress.finish();
    write_predictions(&args.predictions, &records)?;
    println!(
        "wrote {} predictions of {} on {} {} to {}",
        records.len(),
        args.name,
        args.dataset,
        args.split,
        args.predictions.display()
    );
    Ok(())
}
