//! `cargo xtask predict`: one sample of a dataset split through a checkpoint, drawn like the
//! paper's qualitative figure by nest-eval's [`nest_eval::scene`] (PNG or SVG, chosen by the
//! extension of `--out`). This module only parses arguments and wires the library calls.
//!
//! ```text
//! cargo xtask predict --checkpoint runs/eth_ucy-zara1/best.safetensors --dataset eth_ucy \
//!     --fold zara1 --split test --sample crowds_zara01.txt/2230/148 --out zara1.png
//! cargo xtask predict --checkpoint best.safetensors --dataset eth_ucy --fold zara1 --sample 17 \
//!     --limit 500 --out s17.svg
//! ```
//!
//! The checkpoint's configuration decides the sample spec (`NestConfig::sample_spec` of the
//! dataset's protocol spec, as `cargo xtask train` builds it), `--sample` is a sample id
//! (`<scene id>/<current frame>/<target id>`) or an index into the split. The model runs with
//! `Sampling::Eval { seed: --eval-seed }` over the split (or `--limit N` evenly spaced samples
//! and the chosen one) through [`predict_dataset_with`], recording every sample's hypergraph;
//! [`diagnose`] of those records gives the dead generators (never the lowest ADE of a sample),
//! and [`SceneFigure::new`] draws the chosen sample's record with them (see
//! [`nest_eval::scene`] for what the figure shows).
//!
//! Printed: the title, the target's groups (hyperedges merged when identical, member ids, `*`
//! after a member that joined by a shortcut), the dead generators and this sample's
//! implausible modes.
//!
//! # Shapes
//! Batches of `--batch-size` samples: `agents [B, N, t_h, 8]`; per sample `K` world-frame modes
//! of `t_f` points in generator order and its hypergraph (`agents [n]`, `hyperedges [s]`).

use std::path::PathBuf;

use anyhow::{Context, bail};
use nest_data::{Sample, Selection};
use nest_eval::diagnose::{DiagnoseOptions, diagnose};
use nest_eval::predictor::predict_dataset_with;
use nest_eval::scene::{FigureFormat, SceneFigure, SceneOptions, write_figure};

use crate::dataset_args::DatasetArgs;
use crate::device::{OnDevice, device};
use crate::eval::load_model_on;

/// Arguments of `cargo xtask predict`.
#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    data: DatasetArgs,
    /// The checkpoint (safetensors, nest-model format "1").
    #[arg(long)]
    checkpoint: PathBuf,
    /// train, val or test.
    #[arg(long, default_value = "test")]
    split: String,
    /// A sample id (`<scene id>/<current frame>/<target id>`) or an index into the split.
    #[arg(long)]
    sample: String,
    /// The figure: `.png` or `.svg`.
    #[arg(long)]
    out: PathBuf,
    /// Coordinates of the figure: world or target (the target-centric frame).
    #[arg(long, default_value = "world")]
    frame: String,
    /// Evaluation seed of the hypergraph's draws (default: the model's, 0).
    #[arg(long)]
    eval_seed: Option<u64>,
    /// cpu, cuda or cuda:N (the GPU of ordinal N; cuda is 0), cuda in a build with
    /// `--features cuda`.
    #[arg(long, default_value = "cpu")]
    device: String,
    /// Diagnose the dead generators on this many evenly spaced samples of the split (and the
    /// chosen one) instead of all of them.
    #[arg(long)]
    limit: Option<usize>,
    /// Samples per forward pass.
    #[arg(long, default_value_t = 64)]
    batch_size: usize,
}

/// The index of the sample named by `key`: an exact id, else an index into `samples`.
///
/// # Errors
/// Neither an id nor an index in range: the message names `key` and lists a few valid ids.
pub fn find_sample(samples: &[Sample], key: &str, what: &str) -> anyhow::Result<usize> {
    if let Some(i) = samples.iter().position(|s| s.id == key) {
        return Ok(i);
    }
    let n = samples.len();
    if let Ok(i) = key.parse::<usize>() {
        if i < n {
            return Ok(i);
        }
        bail!(
            "sample index {i} is out of range: {what} has {n} samples (0..{})",
            n.saturating_sub(1)
        );
    }
    let examples: Vec<&str> = (0..5)
        .filter_map(|j| samples.get(j * n / 5).map(|s| s.id.as_str()))
        .collect();
    bail!(
        "no sample {key:?} in {what} ({n} samples); ids look like {}, or pass an index 0..{}",
        examples.join(", "),
        n.saturating_sub(1)
    )
}

/// The samples to predict: all of them, or `limit` evenly spaced ones and `chosen`, in index
/// order.
fn subset(n: usize, limit: Option<usize>, chosen: usize) -> Vec<usize> {
    match limit {
        Some(l) if l < n => {
            let mut picked: Vec<usize> = (0..l).map(|i| i * n / l).chain([chosen]).collect();
            picked.sort_unstable();
            picked.dedup();
            picked
        }
        _ => (0..n).collect(),
    }
}

/// Runs the task.
pub fn run(args: &Args) -> anyhow::Result<()> {
    let frame = args.frame.parse()?;
    FigureFormat::of(&args.out).context("--out")?;
    let device = device(&args.device)?;
    let (mut model, ckpt) = load_model_on(&args.checkpoint, &device)?;
    if let Some(seed) = args.eval_seed {
        model = model.with_eval_seed(seed);
    }
    let config = ckpt.config;
    let split: Selection = args.split.parse()?;
    let samples = args.data.samples(split, &config)?;
    let what = format!("the {split} split of {}", args.data.run_name());
    let chosen = find_sample(&samples, &args.sample, &what)?;
    let picked: Vec<Sample> = subset(samples.len(), args.limit, chosen)
        .into_iter()
        .filter_map(|i| samples.get(i).cloned())
        .collect();
    let sample = samples.get(chosen).context("the chosen sample")?;
    let predictor = OnDevice {
        model: &model,
        device,
    };
    let records = predict_dataset_with(&predictor, &picked, args.batch_size, true)?;
    let dead = diagnose(&records, &DiagnoseOptions::default())?.modes.dead;
    let record = records
        .iter()
        .find(|r| r.sample_id == sample.id)
        .context("the chosen sample's record")?;
    let label = format!(
        "{} {split}{}",
        args.data.run_name(),
        match config.ablation {
            nest_model::Ablation::Full => String::new(),
            a => format!(" (ablation {})", a.letter()),
        }
    );
    let options = SceneOptions {
        frame,
        label,
        dead_generators: dead.clone(),
    };
    let fig = SceneFigure::new(sample, record, &options)?;
    write_figure(&fig, &args.out)?;
    println!("{}", fig.title);
    for g in &fig.groups {
        println!("{} ({}): {}", g.name(), g.c_range(), fig.member_ids(g));
    }
    if !fig.has_hypergraph {
        println!("no hypergraph (ablation C): no groups drawn");
    }
    println!(
        "dead generators over {} samples: {dead:?}; implausible modes of this sample: {:?}",
        records.len(),
        fig.implausible_modes()
    );
    println!("wrote {}", args.out.display());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{DType, Device};
    use candle_nn::VarMap;
    use nest_model::{Ablation, NestConfig, NestModel, checkpoint, seeded_var_builder};
    use std::path::Path;

    use crate::train::tests::small;

    fn save_seeded(config: &NestConfig, path: &Path) {
        let varmap = VarMap::new();
        let vb = seeded_var_builder(&varmap, 7, DType::F32, &Device::Cpu);
        NestModel::new(config, vb).unwrap();
        checkpoint::save(&varmap, config, path).unwrap();
    }

    fn args(ckpt: &Path, sample: &str, out: PathBuf) -> Args {
        Args {
            data: DatasetArgs {
                dataset: "eth_ucy".into(),
                path: None,
                fold: Some("zara1".into()),
                stride: 1,
                extra_targets: false,
                every_scenario: false,
                model_window: false,
            },
            checkpoint: ckpt.to_path_buf(),
            split: "test".into(),
            sample: sample.into(),
            out,
            frame: "world".into(),
            eval_seed: None,
            device: "cpu".into(),
            limit: Some(40),
            batch_size: 16,
        }
    }

    #[test]
    fn the_subset_is_evenly_spaced_and_holds_the_chosen_sample() {
        assert_eq!(subset(10, Some(4), 3), [0, 2, 3, 5, 7]);
        assert_eq!(subset(10, Some(4), 5), [0, 2, 5, 7]);
        assert_eq!(subset(3, Some(4), 1), [0, 1, 2]);
        assert_eq!(subset(3, None, 1), [0, 1, 2]);
    }

    /// A seeded random checkpoint draws a PNG and an SVG of a real zara1 test sample (by index
    /// and by id); an unknown id is an error naming it, with example ids.
    #[test]
    fn draws_png_and_svg_and_names_unknown_ids() {
        let dir = std::env::temp_dir().join(format!("nest-xtask-predict-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let ckpt = dir.join("full.safetensors");
        save_seeded(&small(Ablation::Full), &ckpt);

        let png = dir.join("scene.png");
        run(&args(&ckpt, "41", png.clone())).unwrap();
        let bytes = std::fs::read(&png).unwrap();
        assert_eq!(&bytes[1..4], b"PNG");
        assert!(bytes.len() > 20_000, "PNG of {} bytes", bytes.len());

        // The same sample by id, as SVG, in the target frame.
        let config = small(Ablation::Full);
        let samples = args(&ckpt, "0", png.clone())
            .data
            .samples(nest_data::Split::Test, &config)
            .unwrap();
        let id = samples[41].id.clone();
        let svg = dir.join("scene.svg");
        let mut a = args(&ckpt, &id, svg.clone());
        a.frame = "target".into();
        run(&a).unwrap();
        let text = std::fs::read_to_string(&svg).unwrap();
        assert!(text.starts_with("<svg"), "{}", &text[..40.min(text.len())]);
        assert!(text.contains(&id), "the title names the sample");
        assert!(text.contains("minADE_6"), "the title has the metrics");
        assert!(
            text.contains("hyperedge"),
            "the legend lists the target's hyperedges"
        );
        assert!(text.contains("along the target"), "target-frame axes");
        assert!(text.matches("<polyline").count() >= 10, "lines drawn");

        let e = run(&args(&ckpt, "no/such/sample", dir.join("x.png")))
            .unwrap_err()
            .to_string();
        assert!(e.contains("\"no/such/sample\""), "{e}");
        assert!(e.contains(&samples[0].id), "{e}");
        let e = run(&args(&ckpt, "999999", dir.join("x.png")))
            .unwrap_err()
            .to_string();
        assert!(e.contains("999999") && e.contains("out of range"), "{e}");
        let e = format!(
            "{:#}",
            run(&args(&ckpt, "0", dir.join("x.pdf"))).unwrap_err()
        );
        assert!(e.contains(".png or .svg"), "{e}");
        let mut a = args(&ckpt, "0", dir.join("x.png"));
        a.frame = "map".into();
        let e = run(&a).unwrap_err().to_string();
        assert!(e.contains("world or target"), "{e}");
        std::fs::remove_dir_all(&dir).ok();
    }

    /// Ablation C has no hypergraph: the figure is drawn without groups.
    #[test]
    fn ablation_c_draws_without_groups() {
        let dir = std::env::temp_dir().join(format!("nest-xtask-predict-c-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let ckpt = dir.join("c.safetensors");
        save_seeded(&small(Ablation::PairwiseGraph), &ckpt);
        let svg = dir.join("c.svg");
        run(&args(&ckpt, "3", svg.clone())).unwrap();
        let text = std::fs::read_to_string(&svg).unwrap();
        assert!(text.contains("ablation C"));
        assert!(!text.contains("hyperedge"));
        std::fs::remove_dir_all(&dir).ok();
    }
}
