//! `xtask eval --with-hypergraph` writes enough to recompute `xtask diagnose`'s hypergraph
//! numbers from the predictions file alone: hyperedge sizes and shortcut shares recomputed
//! here from the raw JSON (not through nest-eval's types) equal the diagnosis of the same
//! checkpoint and samples; and `--hypergraph empty` leaves no membership.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::Value;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

fn xtask(args: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_xtask"))
        .args(args)
        .current_dir(root())
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(
        out.status.success(),
        "xtask {args:?} failed:\n{text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    text
}

/// Mean hyperedge size fraction, shortcut share and distinct hyperedges per sample, from the
/// JSON Lines file (every hyperedge of every record, empty ones included).
fn recompute(jsonl: &Path) -> (usize, f64, f64, f64) {
    let (mut records, mut fractions, mut members, mut shortcuts, mut distinct) =
        (0usize, Vec::new(), 0usize, 0usize, 0usize);
    for line in std::fs::read_to_string(jsonl).unwrap().lines() {
        let r: Value = serde_json::from_str(line).unwrap();
        let n = r["agents"].as_array().unwrap().len() as f64;
        let mut sets = std::collections::BTreeSet::new();
        for e in r["hyperedges"].as_array().unwrap() {
            let m: Vec<&str> = e["members"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_str().unwrap())
                .collect();
            fractions.push(m.len() as f64 / n);
            members += m.len();
            shortcuts += e["shortcuts"].as_array().unwrap().len();
            if !m.is_empty() {
                let mut m = m.clone();
                m.sort_unstable();
                sets.insert(m.join(","));
            }
        }
        distinct += sets.len();
        records += 1;
    }
    let mean = fractions.iter().sum::<f64>() / fractions.len() as f64;
    (
        records,
        mean,
        shortcuts as f64 / members.max(1) as f64,
        distinct as f64 / records as f64,
    )
}

#[test]
fn predictions_file_reproduces_the_diagnosis() {
    let dir = std::env::temp_dir().join(format!("nest-diagnose-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // The shipped highway checkpoint forms varied groups with shortcuts only on highway data;
    // zara1 is bundled, so the test runs on every clone: its groups are what they are, and
    // the comparison holds either way.
    let jsonl = dir.join("zara1.jsonl");
    let json = dir.join("zara1.json");
    let ckpt = "weights/eth_ucy-zara1.safetensors";
    xtask(&[
        "eval",
        "--checkpoint",
        ckpt,
        "--with-hypergraph",
        "--predictions",
        jsonl.to_str().unwrap(),
    ]);
    xtask(&[
        "diagnose",
        "--checkpoint",
        ckpt,
        "--json",
        json.to_str().unwrap(),
    ]);
    let d: Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let h = &d["diagnosis"]["hypergraph"];
    let (records, size, shortcut, distinct) = recompute(&jsonl);
    assert_eq!(records as u64, d["diagnosis"]["records"].as_u64().unwrap());
    let close = |a: f64, b: &Value| (a - b.as_f64().unwrap()).abs() < 1e-12;
    assert!(
        close(size, &h["size_fraction"]["mean"]),
        "size {size} vs {}",
        h["size_fraction"]["mean"]
    );
    assert!(close(shortcut, &h["shortcut_share"]));
    assert!(close(distinct, &h["distinct"]["mean"]));
    // The diagnosis of the file itself is the same document.
    let from_file = dir.join("from-file.json");
    xtask(&[
        "diagnose",
        "--predictions",
        jsonl.to_str().unwrap(),
        "--json",
        from_file.to_str().unwrap(),
    ]);
    let f: Value = serde_json::from_str(&std::fs::read_to_string(&from_file).unwrap()).unwrap();
    assert_eq!(f["diagnosis"], d["diagnosis"]);
    // No memberships under the empty counterfactual.
    let empty = dir.join("empty.jsonl");
    xtask(&[
        "eval",
        "--checkpoint",
        ckpt,
        "--hypergraph",
        "empty",
        "--with-hypergraph",
        "--predictions",
        empty.to_str().unwrap(),
    ]);
    let (_, size, _, distinct) = recompute(&empty);
    assert_eq!((size, distinct), (0.0, 0.0));
    // --target-only: every sample is left with its target alone, and every hyperedge holds at
    // most that one agent.
    let lone = dir.join("lone.jsonl");
    xtask(&[
        "eval",
        "--checkpoint",
        ckpt,
        "--target-only",
        "--with-hypergraph",
        "--predictions",
        lone.to_str().unwrap(),
    ]);
    let mut lone_records = 0;
    for line in std::fs::read_to_string(&lone).unwrap().lines() {
        let r: Value = serde_json::from_str(line).unwrap();
        assert_eq!(
            r["agents"].as_array().unwrap().len(),
            1,
            "{}",
            r["sample_id"]
        );
        for e in r["hyperedges"].as_array().unwrap() {
            assert!(e["members"].as_array().unwrap().len() <= 1);
        }
        lone_records += 1;
    }
    assert_eq!(lone_records, records);
    std::fs::remove_dir_all(&dir).unwrap();
}
