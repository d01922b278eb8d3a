//! The dataset arguments shared by the tasks that read a dataset (`train`, `eval`,
//! `diagnose`, `predict`): [`DatasetArgs`] (`--dataset`, `--path`, `--fold`, `--stride`)
//! and how they become samples, and the `--target-only` reduction ([`keep_target_only`]).
//!
//! A low module: it imports no other task module, so the tasks share it without importing
//! each other.

use std::path::PathBuf;

use anyhow::{Context, bail};
use nest_data::eth_ucy::Fold;
use nest_data::highd::HighdOptions;
use nest_data::registry::Source;
use nest_data::{Sample, Split};
use nest_model::NestConfig;

/// Which dataset to read (the splits are chosen by the task).
#[derive(clap::Args, Clone)]
pub struct DatasetArgs {
    /// eth_ucy, highd, av2, nuscenes, ngsim-mat, ngsim-csv or argoverse1.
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
    /// argoverse1: in the *train* split, every other track observed at all 50 steps is a
    /// target too, besides the AGENT (validation and test keep the protocol's AGENT only).
    #[arg(long)]
    pub extra_targets: bool,
    /// av2: read every scenario under `--path` (default: the bundled root), `train/`, `val/`
    /// and `test/` together, as the requested split: for a model trained on other data.
    #[arg(long)]
    pub every_scenario: bool,
    /// Window the dataset with the model's `t_h` / `t_f` (the last `t_h` observed steps up to
    /// the current one, the first `t_f` future ones) instead of the dataset protocol's: the
    /// transfer of a model to a dataset of the same rate and a longer window (Argoverse 1 →
    /// Argoverse 2: 20 of 50 observed, 30 of 60 future steps).
    #[arg(long)]
    pub model_window: bool,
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
            av2: nest_data::av2::Av2Options {
                scored_targets: false,
                every_scenario: self.every_scenario,
            },
            nuscenes: Default::default(),
            ngsim: Default::default(),
            argoverse1: nest_data::argoverse1::Argoverse1Options {
                extra_targets: self.extra_targets && split == Split::Train,
            },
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
        let mut base = source.default_spec()?;
        if self.model_window {
            base.history = config.t_h;
            base.future = config.t_f;
        }
        let spec = config.sample_spec(&base)?;
        let (samples, _) = source
            .samples(&spec, None)
            .with_context(|| format!("reading the {split} split of {}", self.dataset))?;
        if samples.is_empty() {
            bail!(
                "no samples in the {split} split of {} ({})",
                self.run_name(),
                describe_files(&source)
            );
        }
        Ok(samples)
    }
}

/// The files of a source for a message: the first three and how many in all.
fn describe_files(source: &Source) -> String {
    match source.source_files() {
        Ok(files) if files.is_empty() => "no files".into(),
        Ok(files) => {
            let shown: Vec<String> = files
                .iter()
                .take(3)
                .map(|f| f.display().to_string())
                .collect();
            if files.len() > shown.len() {
                format!("{}, ... ({} files)", shown.join(", "), files.len())
            } else {
                shown.join(", ")
            }
        }
        Err(e) => e.to_string(),
    }
}

/// Leaves every sample with only its target agent ([`Sample::keep_target_only`]).
pub fn keep_target_only(samples: &mut [Sample]) {
    samples.iter_mut().for_each(Sample::keep_target_only);
}
