//! `cargo xtask baseline`: a physics baseline's predictions for a dataset split, written in
//! nest-eval's JSON Lines predictions format (world coordinates), ready for
//! `cargo xtask metrics`.
//!
//! ```text
//! cargo xtask baseline --name cv --dataset eth_ucy --fold zara1 --split test --predictions cv.jsonl
//! cargo xtask metrics --predictions cv.jsonl --k 1
//! ```

use std::path::PathBuf;

use nest_eval::predictions::write_predictions;
use nest_eval::predictor::predict_dataset;
use nest_eval::{Baseline, BaselinePredictor};

use crate::data::SourceArgs;
use crate::progress::Progress;

/// Arguments of `cargo xtask baseline`.
#[derive(clap::Args)]
pub struct Args {
    /// cv, ca, ctrv or cv-multi (Schöller et al.'s multi-modal constant velocity, 20 modes).
    #[arg(long)]
    name: String,
    #[command(flatten)]
    source: SourceArgs,
    /// Seed of cv-multi's draws.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Where to write the predictions (JSON Lines).
    #[arg(long)]
    predictions: PathBuf,
}

/// Runs the task.
pub fn run(args: &Args) -> anyhow::Result<()> {
    let source = args.source.source()?;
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
        source.dataset,
        source.split,
        args.predictions.display()
    );
    Ok(())
}
