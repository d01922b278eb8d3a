//! `tidy`: the project's conventions, checked by `cargo test` (rust-analyzer's manner).

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::fs;
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn read(path: impl AsRef<Path>) -> String {
    let path = root().join(path);
    fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn toml(path: &str) -> toml::Table {
    read(path).parse().unwrap_or_else(|e| panic!("{path}: {e}"))
}

fn crates() -> Vec<String> {
    let mut names: Vec<_> = fs::read_dir(root().join("crates"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

fn dependencies(manifest: &toml::Table) -> Vec<String> {
    ["dependencies", "dev-dependencies", "build-dependencies"]
        .iter()
        .filter_map(|k| manifest.get(*k).and_then(|v| v.as_table()))
        .flat_map(|t| t.keys().cloned())
        .collect()
}

#[test]
fn the_four_crates_exist() {
    assert_eq!(
        crates(),
        ["nest-data", "nest-eval", "nest-hypergraph", "nest-model"]
    );
}

#[test]
fn every_module_has_a_doc_header() {
    let mut files = Vec::new();
    for dir in ["src", "xtask/src", "tests", "crates"] {
        rust_files(&root().join(dir), &mut files);
    }
    for file in files {
        let text = fs::read_to_string(&file).unwrap();
        let first = text.lines().find(|l| !l.trim().is_empty()).unwrap_or("");
        assert!(
            first.starts_with("//!"),
            "{} must start with a //! module doc",
            file.display()
        );
    }
}

#[test]
fn every_library_crate_has_one_error_enum_and_a_result_alias() {
    for name in crates() {
        let error = read(format!("crates/{name}/src/error.rs"));
        assert_eq!(
            error.matches("thiserror::Error)]").count(),
            1,
            "{name}: one thiserror enum"
        );
        assert!(error.contains("pub type Result<T"), "{name}: Result alias");
        let lib = read(format!("crates/{name}/src/lib.rs"));
        assert!(
            lib.contains("pub use error::"),
            "{name}: re-export its error and Result"
        );
        assert!(
            root().join(format!("crates/{name}/README.md")).exists(),
            "{name}: README.md"
        );
        let manifest = toml(&format!("crates/{name}/Cargo.toml"));
        assert_eq!(
            manifest["lints"]["workspace"].as_bool(),
            Some(true),
            "{name}: workspace lints"
        );
    }
}

#[test]
fn architecture_invariants_hold_in_the_manifests() {
    // nest-hypergraph depends on nothing of ours.
    let hypergraph = dependencies(&toml("crates/nest-hypergraph/Cargo.toml"));
    assert!(
        hypergraph.iter().all(|d| !d.starts_with("nest")),
        "nest-hypergraph: {hypergraph:?}"
    );
    // nest-data never depends on nest-model (nor on nest-eval).
    let data = dependencies(&toml("crates/nest-data/Cargo.toml"));
    assert!(
        !data.iter().any(|d| d == "nest-model" || d == "nest-eval"),
        "nest-data: {data:?}"
    );
    // nest-eval is independent of the model.
    let eval = dependencies(&toml("crates/nest-eval/Cargo.toml"));
    assert!(
        !eval.iter().any(|d| d == "nest-model"),
        "nest-eval: {eval:?}"
    );
}

#[test]
fn cuda_is_a_feature_chain_that_is_off_by_default() {
    let feature = |path: &str, name: &str| -> Vec<String> {
        toml(path)["features"][name]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_str().unwrap().to_string())
            .collect()
    };
    let model = feature("crates/nest-model/Cargo.toml", "cuda");
    assert!(model.contains(&"candle-core/cuda".into()) && model.contains(&"candle-nn/cuda".into()));
    assert!(feature("xtask/Cargo.toml", "cuda").contains(&"nest-model/cuda".into()));
    for path in [
        "Cargo.toml",
        "xtask/Cargo.toml",
        "crates/nest-model/Cargo.toml",
        "crates/nest-hypergraph/Cargo.toml",
    ] {
        assert!(
            !feature(path, "default").iter().any(|f| f.contains("cuda")),
            "{path}: cuda on by default"
        );
    }
}

#[test]
fn ci_runs_the_readme_test_command() {
    let readme = read("README.md");
    let ci = read(".ci/run");
    let command = "cargo test --workspace --release";
    assert!(readme.contains(command), "README.md must show `{command}`");
    assert!(
        ci.lines().any(|l| l.trim() == command),
        ".ci/run must run `{command}`"
    );
    assert!(ci.contains("cargo fmt --all -- --check"));
    assert!(ci.contains("cargo clippy --workspace --all-targets -- -D warnings"));
}

#[test]
fn architecture_md_has_a_heading_per_crate() {
    let arch = read("ARCHITECTURE.md");
    for name in crates().iter().map(String::as_str).chain(["xtask"]) {
        assert!(
            arch.lines()
                .any(|l| l.starts_with("### ") && l.contains(name)),
            "ARCHITECTURE.md: heading for {name}"
        );
    }
    assert!(arch.contains("**Architecture Invariant"));
}

#[test]
fn xtask_alias_runs_optimised() {
    let config = read(".cargo/config.toml");
    assert!(config.contains(r#"xtask = "run --release --package xtask --""#));
    let manifest = toml("xtask/Cargo.toml");
    assert_eq!(manifest["package"]["publish"].as_bool(), Some(false));
}

/// `unsafe` is denied workspace-wide; the one exception is the `gemm` call of nest-model's
/// `gemm::gemm_view` (called by the fast path and the fused training kernels), allowed on that
/// function alone.
#[test]
fn unsafe_code_lives_in_one_function() {
    let lints = toml("Cargo.toml");
    let level = lints["workspace"]["lints"]["rust"]["unsafe_code"].as_str();
    assert_eq!(level, Some("deny"), "workspace lint unsafe_code");
    let mut files = Vec::new();
    for dir in ["crates", "xtask", "src", "tests"] {
        rust_files(&root().join(dir), &mut files);
    }
    let gemm = root().join("crates/nest-model/src/gemm.rs");
    let mut seen = 0;
    for file in &files {
        let text = read(file);
        // Lines of code only: comments and strings that mention the word do not count.
        let hits = text
            .lines()
            .map(str::trim_start)
            .filter(|l| !l.starts_with("//"))
            .filter(|l| {
                l.contains("unsafe {")
                    || l.contains("unsafe fn")
                    || l.contains("unsafe impl")
                    || l.contains("allow(unsafe_code")
                    || l.contains("allow(clippy::too_many_arguments, unsafe_code)")
            })
            .count();
        if file == &gemm {
            seen = hits;
        } else if file.ends_with("tests/tidy.rs") {
            // This test names the patterns it looks for.
        } else {
            assert_eq!(hits, 0, "{} uses unsafe code", file.display());
        }
    }
    // The attribute and the block of `gemm_view`.
    assert_eq!(seen, 2, "gemm.rs: expected one allow and one unsafe block");
}
