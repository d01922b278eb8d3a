//! `cargo xtask inspect FILE`: what a checkpoint holds: format version, configuration,
//! run metadata (seed, command, dataset), parameter count and the tensor table.
//!
//! ```text
//! cargo xtask inspect weights/eth_ucy-zara1.safetensors
//! ```

use std::path::PathBuf;

use anyhow::Context;
use candle_core::Device;
use nest_model::checkpoint::{Checkpoint, META_CONFIG};

/// Arguments of `cargo xtask inspect`.
#[derive(clap::Args)]
pub struct Args {
    /// The checkpoint (safetensors).
    file: PathBuf,
    /// Print the summary as JSON instead.
    #[arg(long)]
    json: bool,
}

/// Runs the task.
pub fn run(args: &Args) -> anyhow::Result<()> {
    let ckpt = Checkpoint::read(&args.file, &Device::Cpu)
        .with_context(|| format!("reading {}", args.file.display()))?;
    let mut rows = Vec::new();
    let mut total = 0usize;
    for name in ckpt.names() {
        if let Some(t) = ckpt.get(name) {
            let n = t.elem_count();
            total += n;
            rows.push((
                name.to_string(),
                t.dims().to_vec(),
                format!("{:?}", t.dtype()),
                n,
            ));
        }
    }
    let meta: Vec<(&String, &String)> = ckpt
        .metadata()
        .iter()
        .filter(|(k, _)| k.as_str() != META_CONFIG)
        .collect();
    if args.json {
        let value = serde_json::json!({
            "file": args.file.display().to_string(),
            "metadata": meta.iter().map(|(k, v)| ((*k).clone(), serde_json::Value::String((*v).clone()))).collect::<serde_json::Map<_, _>>(),
            "config": ckpt.config,
            "parameters": total,
            "tensors": rows.iter().map(|(n, s, d, c)| serde_json::json!({"name": n, "shape": s, "dtype": d, "numel": c})).collect::<Vec<_>>(),
        });
        println!("{}", serde_json::to_string_pretty(&value)?);
        return Ok(());
    }
    println!("{}", args.file.display());
    for (k, v) in &meta {
        println!("  {k:<16} {v}");
    }
    println!("  parameters       {total} ({} tensors)", rows.len());
    println!("\nconfig\n{}", ckpt.config.to_json()?);
    println!(
        "\n{:<64} {:<16} {:<6} {:>9}",
        "tensor", "shape", "dtype", "numel"
    );
    for (name, shape, dtype, n) in &rows {
        println!("{name:<64} {:<16} {dtype:<6} {n:>9}", format!("{shape:?}"));
    }
    Ok(())
}
