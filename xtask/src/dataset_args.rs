//! The dataset arguments shared by the tasks that read a dataset (`train`, `eval`,
//! `diagnose`, `predict`): [`DatasetArgs`] (`--dataset`, `--path`, `--fold`, `--stride`)
//! and how they become samples of a [`Selection`] (a split, or `all`: every recording of a
//! highd / ngsim-csv / commonroad source), and the `--target-only` reduction
//! ([`keep_target_only`]).
//!
//! `--stride` counts steps of the sample spec between consecutive current frames of a
//! vehicle, for every dataset that has it: highD and CommonRoad take it as it is, NGSIM CSV
//! (whose option counts 10 Hz frames) gets `stride × 10 Hz / rate` frames (× 2 at the 5 Hz
//! of the NGSIM spec), so `--stride 5` is 1 s between current frames on all three.
//!
//! A low module: it imports no other task module, so the tasks share it without importing
//! each other.

use std::path::PathBuf;

use anyhow::{Context, bail};
use nest_data::registry::{Source, SourceOptions};
use nest_data::{Sample, Selection};
use nest_model::NestConfig;

/// Which dataset to read (the splits are chosen by the task).
#[derive(clap::Args, Clone)]
pub struct DatasetArgs {
    /// eth_ucy, highd, av2, nuscenes, ngsim-mat, ngsim-csv, argoverse1 or commonroad.
    #[arg(long)]
    pub dataset: String,
    /// Data directory (default for eth_ucy: the bundled copy).
    #[arg(long)]
    pub path: Option<PathBuf>,
    /// ETH/UCY fold: eth, hotel, univ, zara1, zara2.
    #[arg(long)]
    pub fold: Option<String>,
    /// highd, ngsim-csv, commonroad: spec steps between consecutive current frames of a
    /// vehicle.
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
    /// The nest-data source of one split (or of `all`).
    pub fn source(&self, split: impl Into<Selection>) -> anyhow::Result<Source> {
        Ok(Source::with_options(
            &self.dataset,
            self.path.clone(),
            self.fold.as_deref(),
            split.into(),
            SourceOptions {
                stride: self.stride,
                extra_targets: self.extra_targets,
                every_scenario: self.every_scenario,
            },
        )?)
    }

    /// `eth_ucy-zara1`, `highd`, ...
    pub fn run_name(&self) -> String {
        match &self.fold {
            Some(f) => format!("{}-{f}", self.dataset),
            None => self.dataset.clone(),
        }
    }

    /// Every sample of one split (or of `all`) as `config`'s model reads it, built in
    /// parallel.
    pub fn samples(
        &self,
        split: impl Into<Selection>,
        config: &NestConfig,
    ) -> anyhow::Result<Vec<Sample>> {
        let split = split.into();
        let source = self.source(split)?;
        let mut base = source.default_spec()?;
        if self.model_window {
            base.history = config.t_h;
            base.future = config.t_f;
        }
        let spec = config.sample_spec(&base)?;
        self.samples_of(&source, split, &spec)
    }

    /// Every sample of `source` (the selection `split` of these arguments) with `spec`.
    fn samples_of(
        &self,
        source: &Source,
        split: Selection,
        spec: &nest_data::SampleSpec,
    ) -> anyhow::Result<Vec<Sample>> {
        let (samples, _) = source
            .samples(spec, None)
            .with_context(|| format!("reading the {split} split of {}", self.dataset))?;
        if samples.is_empty() {
            bail!(
                "no samples in the {split} split of {} ({})",
                self.run_name(),
                describe_files(source)
            );
        }
        Ok(samples)
    }
}

impl DatasetArgs {
    /// Every sample of one split (or of `all`) with the dataset protocol's sample spec (no
    /// model), built in parallel.
    pub fn protocol_samples(&self, split: impl Into<Selection>) -> anyhow::Result<Vec<Sample>> {
        let split = split.into();
        let source = self.source(split)?;
        let spec = source.default_spec()?;
        self.samples_of(&source, split, &spec)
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

#[cfg(test)]
mod tests {
    use super::*;
    use nest_data::Split;

    fn args(dataset: &str, stride: usize) -> DatasetArgs {
        DatasetArgs {
            dataset: dataset.into(),
            path: None,
            fold: None,
            stride,
            extra_targets: false,
            every_scenario: false,
            model_window: false,
        }
    }

    /// `--stride` is spec steps everywhere: 3 steps of 5 Hz are 6 NGSIM 10 Hz frames.
    #[test]
    fn stride_reaches_highd_ngsim_csv_and_commonroad_in_spec_steps() {
        for dataset in ["highd", "ngsim-csv", "commonroad"] {
            let s = args(dataset, 3).source(Selection::All).unwrap();
            assert_eq!(s.highd.stride, 3, "{dataset}");
            assert_eq!(s.ngsim.stride, 6, "{dataset}");
            assert_eq!(s.commonroad.stride, 3, "{dataset}");
            assert_eq!(s.split, Selection::All);
        }
        let s = args("ngsim-csv", 1).source(Split::Test).unwrap();
        assert_eq!(s.ngsim.stride, 2);
        assert_eq!(s.split, Selection::Split(Split::Test));
    }

    #[test]
    fn extra_targets_only_in_the_train_split() {
        let mut a = args("argoverse1", 1);
        a.extra_targets = true;
        assert!(a.source(Split::Train).unwrap().argoverse1.extra_targets);
        assert!(!a.source(Split::Test).unwrap().argoverse1.extra_targets);
        assert!(!a.source(Selection::All).unwrap().argoverse1.extra_targets);
    }
}
