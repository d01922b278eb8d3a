//! `cargo xtask hypergraph`: Newman-Watts small-world statistics, averaged over seeds.
//!
//! ```text
//! cargo xtask hypergraph --nw-n 1000 --nw-k 2 --nw-p 0.1 --seeds 20 --json nw.json
//! ```
//! writes `{"n", "k", "p", "seeds", "edges", "avg_clustering", "transitivity", "path_length"}`,
//! every statistic the mean over the seeds `seed0, seed0 + 1, …` (`k` neighbours on each side).

use std::path::PathBuf;

use anyhow::Context;
use nest_hypergraph::{newman_watts, stats::small_world_stats};
use serde::Serialize;

use crate::progress::Progress;

/// Arguments of `cargo xtask hypergraph`.
#[derive(clap::Args)]
pub struct Args {
    /// Number of vertices.
    #[arg(long = "nw-n", default_value_t = 1000)]
    n: usize,
    /// Lattice neighbours on each side (networkx's k is twice this).
    #[arg(long = "nw-k", default_value_t = 2)]
    k: usize,
    /// Shortcut probability per lattice edge.
    #[arg(long = "nw-p", default_value_t = 0.1)]
    p: f64,
    /// Number of seeds to average over.
    #[arg(long, default_value_t = 20)]
    seeds: u64,
    /// First seed; seeds are seed0, seed0 + 1, ...
    #[arg(long, default_value_t = 0)]
    seed0: u64,
    /// Where to write the JSON summary.
    #[arg(long)]
    json: Option<PathBuf>,
}

/// The JSON summary: means over seeds.
#[derive(Serialize)]
struct Summary {
    n: usize,
    k: usize,
    p: f64,
    seeds: u64,
    edges: f64,
    avg_clustering: f64,
    transitivity: f64,
    path_length: f64,
}

/// Generates the graphs and averages their statistics.
fn summarise(args: &Args) -> anyhow::Result<Summary> {
    anyhow::ensure!(args.seeds > 0, "--seeds must be at least 1");
    let progress = Progress::new("newman-watts", args.seeds);
    let (mut edges, mut clustering, mut transitivity, mut path) = (0.0, 0.0, 0.0, 0.0);
    for i in 0..args.seeds {
        let seed = args.seed0 + i;
        let g = newman_watts(args.n, args.k, args.p, seed)
            .with_context(|| format!("newman_watts(n={}, k={}, p={})", args.n, args.k, args.p))?;
        let s = small_world_stats(&g);
        edges += s.edges as f64;
        clustering += s.avg_clustering;
        transitivity += s.transitivity;
        path += s.path_length.mean;
        progress.step(
            i + 1,
            &format!(
                "seed {seed}: C={:.4} T={:.4} L={:.3}",
                s.avg_clustering, s.transitivity, s.path_length.mean
            ),
        );
    }
    progress.finish();
    let s = args.seeds as f64;
    Ok(Summary {
        n: args.n,
        k: args.k,
        p: args.p,
        seeds: args.seeds,
        edges: edges / s,
        avg_clustering: clustering / s,
        transitivity: transitivity / s,
        path_length: path / s,
    })
}

/// Runs the task: prints the summary and writes it as JSON when asked.
pub fn run(args: &Args) -> anyhow::Result<()> {
    let summary = summarise(args)?;
    println!(
        "Newman-Watts n={} k={} (each side) p={} over {} seeds",
        summary.n, summary.k, summary.p, summary.seeds
    );
    println!("  edges           {:>10.1}", summary.edges);
    println!("  avg clustering  {:>10.4}", summary.avg_clustering);
    println!("  transitivity    {:>10.4}", summary.transitivity);
    println!("  path length     {:>10.4}", summary.path_length);
    if let Some(path) = &args.json {
        let text = serde_json::to_string_pretty(&summary)?;
        std::fs::write(path, text + "\n").with_context(|| format!("writing {}", path.display()))?;
        println!("wrote {}", path.display());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The issue's acceptance check: n = 1000, k = 2, p = 0.1, 20 seeds against networkx's
    /// generator (golden numbers from crates/nest-hypergraph/scripts/reference.py).
    #[test]
    fn agrees_with_networkx() {
        let golden = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../crates/nest-hypergraph/tests/golden/reference.json"
        );
        let json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(golden).unwrap()).unwrap();
        let nx = &json["newman_watts"];
        let dir =
            std::env::temp_dir().join(format!("nest-xtask-hypergraph-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let out = dir.join("nw.json");
        let args = Args {
            n: 1000,
            k: 2,
            p: 0.1,
            seeds: 20,
            seed0: 0,
            json: Some(out.clone()),
        };
        run(&args).unwrap();
        let ours: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
        let keys: Vec<_> = ours.as_object().unwrap().keys().cloned().collect();
        let mut expected = vec![
            "n",
            "k",
            "p",
            "seeds",
            "edges",
            "avg_clustering",
            "transitivity",
            "path_length",
        ];
        expected.sort_unstable();
        let mut keys_sorted = keys.clone();
        keys_sorted.sort_unstable();
        assert_eq!(keys_sorted, expected);
        let rel = |key: &str| {
            let (a, b) = (ours[key].as_f64().unwrap(), nx[key].as_f64().unwrap());
            ((a - b) / b).abs()
        };
        assert!(
            rel("avg_clustering") < 0.03,
            "clustering off by {}",
            rel("avg_clustering")
        );
        assert!(
            rel("path_length") < 0.05,
            "path length off by {}",
            rel("path_length")
        );
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn zero_seeds_is_an_error() {
        let args = Args {
            n: 10,
            k: 1,
            p: 0.1,
            seeds: 0,
            seed0: 0,
            json: None,
        };
        assert!(summarise(&args).is_err());
    }
}
