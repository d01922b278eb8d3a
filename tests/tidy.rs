//! `tidy`: the project's conventions, checked by `cargo test` (rust-analyzer's manner).

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::{BTreeMap, BTreeSet};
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

/// The four library crates, then the Python module's crate.
const LIBRARIES: [&str; 4] = ["nest-data", "nest-eval", "nest-hypergraph", "nest-model"];

#[test]
fn the_crates_exist() {
    let mut expected: Vec<&str> = LIBRARIES.to_vec();
    expected.push("nest-py");
    assert_eq!(crates(), expected);
}

/// The Python module builds with the Rust toolchain alone: an abi3 PyO3 (no interpreter
/// needed), the cdylib never linked against libpython (`PYO3_BUILD_EXTENSION_MODULE` in the
/// workspace's cargo environment), no Rust test harness in nest-py (it would link libpython),
/// and no other crate depending on PyO3.
#[test]
fn the_python_module_needs_no_python_to_build() {
    let config = read(".cargo/config.toml");
    assert!(config.contains(r#"PYO3_BUILD_EXTENSION_MODULE = "1""#));
    let workspace = toml("Cargo.toml");
    let pyo3 = &workspace["workspace"]["dependencies"]["pyo3"];
    let features: Vec<&str> = pyo3["features"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|f| f.as_str())
        .collect();
    assert!(
        features.iter().any(|f| f.starts_with("abi3")),
        "{features:?}"
    );
    let py = toml("crates/nest-py/Cargo.toml");
    assert_eq!(py["lib"]["test"].as_bool(), Some(false));
    assert_eq!(py["lib"]["crate-type"].as_array().unwrap().len(), 1);
    for name in LIBRARIES {
        let deps = dependencies(&toml(&format!("crates/{name}/Cargo.toml")));
        assert!(
            !deps.iter().any(|d| d == "pyo3" || d == "numpy"),
            "{name}: {deps:?}"
        );
    }
    let lib = read("crates/nest-py/src/lib.rs");
    for exception in ["NestError", "DataError", "ModelError", "EvalError"] {
        assert!(lib.contains(exception), "nest-py: {exception}");
    }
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
    for name in LIBRARIES {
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

/// `text` with comments and the contents of string and character literals blanked out (their
/// bytes replaced by spaces, newlines kept), so that what remains is code: a path in a doc
/// comment, an intra-doc link or a message string is no import.
fn code_only(text: &str) -> String {
    let b = text.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    let blank = |out: &mut Vec<u8>, c: u8| out.push(if c == b'\n' { b'\n' } else { b' ' });
    while i < b.len() {
        let c = b[i];
        let next = b.get(i + 1).copied().unwrap_or(0);
        if c == b'/' && next == b'/' {
            while i < b.len() && b[i] != b'\n' {
                blank(&mut out, b[i]);
                i += 1;
            }
        } else if c == b'/' && next == b'*' {
            let mut depth = 0;
            while i < b.len() {
                if b[i] == b'/' && b.get(i + 1) == Some(&b'*') {
                    depth += 1;
                    blank(&mut out, b[i]);
                    blank(&mut out, b'*');
                    i += 2;
                } else if b[i] == b'*' && b.get(i + 1) == Some(&b'/') {
                    depth -= 1;
                    blank(&mut out, b'*');
                    blank(&mut out, b'/');
                    i += 2;
                    if depth == 0 {
                        break;
                    }
                } else {
                    blank(&mut out, b[i]);
                    i += 1;
                }
            }
        } else if c == b'r'
            && (next == b'"' || next == b'#')
            && !(i > 0 && (b[i - 1].is_ascii_alphanumeric() || b[i - 1] == b'_'))
        {
            // A raw string r"..." or r#"..."#: find the hashes, then the matching close.
            let mut j = i + 1;
            while j < b.len() && b[j] == b'#' {
                j += 1;
            }
            if b.get(j) != Some(&b'"') {
                out.push(c);
                i += 1;
                continue;
            }
            let hashes = j - i - 1;
            let mut close = vec![b'"'];
            close.extend(std::iter::repeat_n(b'#', hashes));
            let body = j + 1;
            let end = b[body..]
                .windows(close.len())
                .position(|w| w == close.as_slice())
                .map_or(b.len(), |p| body + p + close.len());
            for &x in &b[i..end] {
                blank(&mut out, x);
            }
            i = end;
        } else if c == b'"' {
            blank(&mut out, c);
            i += 1;
            while i < b.len() && b[i] != b'"' {
                if b[i] == b'\\' {
                    blank(&mut out, b[i]);
                    i += 1;
                }
                if i < b.len() {
                    blank(&mut out, b[i]);
                    i += 1;
                }
            }
            if i < b.len() {
                blank(&mut out, b[i]);
                i += 1;
            }
        } else if c == b'\'' {
            // A character literal ('x', '\n', '"'); anything else is a lifetime.
            let end = if next == b'\\' {
                b[i + 2..]
                    .iter()
                    .position(|&x| x == b'\'')
                    .map(|p| i + 2 + p + 1)
            } else if b.get(i + 2) == Some(&b'\'') {
                Some(i + 3)
            } else {
                // A multi-byte character: its closing quote within four bytes.
                (i + 2..(i + 6).min(b.len()))
                    .find(|&k| b[k] == b'\'' && next >= 0x80)
                    .map(|k| k + 1)
            };
            match end {
                Some(end) => {
                    for &x in &b[i..end] {
                        blank(&mut out, x);
                    }
                    i = end;
                }
                None => {
                    out.push(c);
                    i += 1;
                }
            }
        } else {
            out.push(c);
            i += 1;
        }
    }
    String::from_utf8_lossy(&out).into_owned()
}

/// The tokens of code: identifiers, `::`, and single punctuation bytes.
fn tokens(code: &str) -> Vec<String> {
    let b = code.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    while i < b.len() {
        let c = b[i];
        if c.is_ascii_alphanumeric() || c == b'_' {
            let start = i;
            while i < b.len() && (b[i].is_ascii_alphanumeric() || b[i] == b'_') {
                i += 1;
            }
            out.push(code[start..i].to_string());
        } else if c == b':' && b.get(i + 1) == Some(&b':') {
            out.push("::".into());
            i += 2;
        } else if c.is_ascii_whitespace() {
            i += 1;
        } else {
            out.push((c as char).to_string());
            i += 1;
        }
    }
    out
}

/// The paths of a `use` tree (`a::{b, c::d}` → `a::b`, `a::c::d`), from the token after `use`
/// to its `;`; `*` globs end in `*`, `as` renames are dropped.
fn use_tree(toks: &[String], pos: &mut usize, prefix: &[String], out: &mut Vec<Vec<String>>) {
    let mut path = prefix.to_vec();
    while *pos < toks.len() {
        let t = toks[*pos].as_str();
        match t {
            "::" => *pos += 1,
            "{" => {
                *pos += 1;
                loop {
                    use_tree(toks, pos, &path, out);
                    match toks.get(*pos).map(String::as_str) {
                        Some(",") => *pos += 1,
                        Some("}") => {
                            *pos += 1;
                            break;
                        }
                        _ => break,
                    }
                    if toks.get(*pos).map(String::as_str) == Some("}") {
                        *pos += 1;
                        break;
                    }
                }
                return;
            }
            "," | "}" | ";" => break,
            "as" => *pos += 2,
            _ => {
                path.push(t.to_string());
                *pos += 1;
            }
        }
    }
    if path.len() > prefix.len() {
        out.push(path);
    }
}

/// One crate's module files, by module path (`""` the crate root, `fast::linear`).
fn crate_modules(src: &Path) -> BTreeMap<String, String> {
    let mut files = Vec::new();
    rust_files(src, &mut files);
    files
        .into_iter()
        .map(|file| {
            let rel = file.strip_prefix(src).unwrap().with_extension("");
            let mut parts: Vec<String> = rel
                .components()
                .map(|c| c.as_os_str().to_string_lossy().into_owned())
                .collect();
            if matches!(
                parts.last().map(String::as_str),
                Some("mod" | "lib" | "main")
            ) {
                parts.pop();
            }
            (parts.join("::"), code_only(&read(&file)))
        })
        .collect()
}

fn is_within(module: &str, ancestor: &str) -> bool {
    ancestor.is_empty() || module == ancestor || module.starts_with(&format!("{ancestor}::"))
}

/// The module-to-module references of a crate: module `m` → the modules whose items its code
/// names (`use crate::..`, `use super::..`, `use self::..`, a child module's `use child::..`,
/// and inline `crate::a::b` / `super::x` paths), each resolved to the deepest module of the
/// path, and a name re-exported by a module (`pub use child::Name`, the crate root's façade)
/// to the module that defines it. A module's `pub use` of its own descendants is its interface,
/// not a dependency (the crate root and `mod.rs` façades), and `mod x;` declares, it does not
/// import.
fn module_graph(src: &Path) -> BTreeMap<String, BTreeSet<String>> {
    let modules = crate_modules(src);
    let toks: BTreeMap<&String, Vec<String>> =
        modules.iter().map(|(m, c)| (m, tokens(c))).collect();
    // Every `use` statement of every module: (module, public, resolved absolute paths).
    let resolve = |module: &str, path: &[String]| -> Option<Vec<String>> {
        let mut base: Vec<String> = if module.is_empty() {
            Vec::new()
        } else {
            module.split("::").map(str::to_string).collect()
        };
        let mut rest = path;
        match rest.first().map(String::as_str) {
            Some("crate") => {
                base.clear();
                rest = &rest[1..];
            }
            Some("self") => rest = &rest[1..],
            Some("super") => {
                while rest.first().map(String::as_str) == Some("super") {
                    base.pop();
                    rest = &rest[1..];
                }
            }
            Some(first) => {
                // A child module named without `self::`; anything else is another crate.
                let child = if module.is_empty() {
                    first.to_string()
                } else {
                    format!("{module}::{first}")
                };
                if !modules.contains_key(&child) {
                    return None;
                }
            }
            None => return None,
        }
        base.extend(rest.iter().cloned());
        Some(base)
    };
    let mut uses: Vec<(String, bool, Vec<String>)> = Vec::new();
    let mut paths_inline: Vec<(String, Vec<String>)> = Vec::new();
    for (module, t) in &toks {
        let mut i = 0;
        // Inline `mod name { .. }` blocks (a file's `mod tests`): paths inside resolve from
        // there (`super::` is the file's module), and count for the file.
        let (mut depth, mut inline): (usize, Vec<(String, usize)>) = (0, Vec::new());
        let here = |inline: &[(String, usize)]| -> String {
            let mut path: Vec<&str> = if module.is_empty() {
                Vec::new()
            } else {
                vec![module.as_str()]
            };
            path.extend(inline.iter().map(|(name, _)| name.as_str()));
            path.join("::")
        };
        while i < t.len() {
            if t[i] == "mod" && t.get(i + 2).map(String::as_str) == Some("{") {
                inline.push((t[i + 1].clone(), depth));
                i += 2;
                continue;
            }
            if t[i] == "{" {
                depth += 1;
            } else if t[i] == "}" {
                depth = depth.saturating_sub(1);
                if inline.last().is_some_and(|(_, d)| *d == depth) {
                    inline.pop();
                }
            }
            let scope = here(&inline);
            if t[i] == "use" && (i == 0 || t[i - 1] != "::") {
                let public = i > 0 && (t[i - 1] == "pub" || t[i - 1] == ")");
                let mut pos = i + 1;
                let mut paths = Vec::new();
                use_tree(t, &mut pos, &[], &mut paths);
                for p in paths {
                    if let Some(abs) = resolve(&scope, &p) {
                        uses.push(((*module).clone(), public, abs));
                    }
                }
                i = pos;
            } else if (matches!(t[i].as_str(), "crate" | "super" | "self")
                || modules.contains_key(&if scope.is_empty() {
                    t[i].clone()
                } else {
                    format!("{scope}::{}", t[i])
                }))
                && t.get(i + 1).map(String::as_str) == Some("::")
                && (i == 0 || t[i - 1] != "::")
            {
                let mut path = vec![t[i].clone()];
                let mut j = i + 1;
                while j + 1 < t.len() && t[j] == "::" {
                    let seg = &t[j + 1];
                    if seg == "super" || seg.chars().all(|c| c.is_alphanumeric() || c == '_') {
                        path.push(seg.clone());
                        j += 2;
                    } else {
                        break;
                    }
                }
                if let Some(abs) = resolve(&scope, &path) {
                    paths_inline.push(((*module).clone(), abs));
                }
                i = j;
            } else {
                i += 1;
            }
        }
    }
    // The deepest module of a path; a name re-exported there by `pub use` leads on to the
    // module the re-export names (at most a few hops).
    let target = |abs: &[String]| -> String {
        let mut abs = abs.to_vec();
        for _ in 0..4 {
            let mut deepest = String::new();
            let mut depth = 0;
            for k in 1..=abs.len() {
                let candidate = abs[..k].join("::");
                if modules.contains_key(&candidate) {
                    deepest = candidate;
                    depth = k;
                }
            }
            let Some(name) = abs.get(depth) else {
                return deepest;
            };
            let re_export = uses.iter().find(|(m, public, p)| {
                *public
                    && *m == deepest
                    && p.last() == Some(name)
                    && p[..p.len() - 1] != abs[..depth]
            });
            match re_export {
                Some((_, _, p)) => abs = p.clone(),
                None => return deepest,
            }
        }
        abs.join("::")
    };
    let mut graph: BTreeMap<String, BTreeSet<String>> = modules
        .keys()
        .map(|m| (m.clone(), BTreeSet::new()))
        .collect();
    for (module, public, abs) in &uses {
        let to = target(abs);
        if *public && is_within(&to, module) {
            continue; // the module's interface: a re-export of its own descendant
        }
        if &to != module && !(module.is_empty() && to.is_empty()) {
            graph.get_mut(module).unwrap().insert(to);
        }
    }
    for (module, abs) in &paths_inline {
        let to = target(abs);
        if &to != module {
            graph.get_mut(module).unwrap().insert(to);
        }
    }
    graph
}

/// A cycle of `graph` (its modules in order, the first repeated last), if it has one.
fn find_cycle(graph: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    fn visit(
        node: &str,
        graph: &BTreeMap<String, BTreeSet<String>>,
        state: &mut BTreeMap<String, u8>,
        stack: &mut Vec<String>,
    ) -> Option<Vec<String>> {
        state.insert(node.to_string(), 1);
        stack.push(node.to_string());
        for next in graph.get(node).into_iter().flatten() {
            match state.get(next).copied().unwrap_or(0) {
                1 => {
                    let start = stack.iter().position(|m| m == next).unwrap();
                    let mut cycle = stack[start..].to_vec();
                    cycle.push(next.clone());
                    return Some(cycle);
                }
                0 => {
                    if let Some(c) = visit(next, graph, state, stack) {
                        return Some(c);
                    }
                }
                _ => {}
            }
        }
        stack.pop();
        state.insert(node.to_string(), 2);
        None
    }
    let mut state = BTreeMap::new();
    for node in graph.keys() {
        if state.get(node).copied().unwrap_or(0) == 0 {
            let mut stack = Vec::new();
            if let Some(c) = visit(node, graph, &mut state, &mut stack) {
                return Some(c);
            }
        }
    }
    None
}

/// The checker itself, on a crate made up here: it finds a loop through `use crate::`, one
/// through an inline path and one through `super::`, and ignores paths in comments, strings,
/// intra-doc links, a façade's re-exports and a file's own inline `mod tests`.
#[test]
fn the_module_graph_check_finds_what_it_should() {
    let dir = std::env::temp_dir().join(format!("nest-tidy-{}", std::process::id()));
    let write = |name: &str, text: &str| {
        let path = dir.join(name);
        fs::create_dir_all(path.parent().unwrap()).unwrap();
        fs::write(path, text).unwrap();
    };
    write(
        "lib.rs",
        "//! root\nmod a;\nmod b;\nmod f;\npub use a::A;\npub use f::Leaf;\n",
    );
    write(
        "a.rs",
        "//! [`crate::b::B`] in a doc link\nuse crate::f::Leaf;\npub struct A;\nfn g() { let _ = \"crate::b::x\"; }\n#[cfg(test)]\nmod tests {\n    use super::*;\n}\n",
    );
    write("b.rs", "//! b\nuse crate::A;\npub struct B;\n");
    write("f/mod.rs", "//! façade\nmod leaf;\npub use leaf::Leaf;\n");
    write("f/leaf.rs", "//! leaf\npub struct Leaf;\n");
    let graph = module_graph(&dir);
    assert_eq!(graph["b"], BTreeSet::from(["a".to_string()]), "{graph:?}");
    assert_eq!(
        graph["a"],
        BTreeSet::from(["f::leaf".to_string()]),
        "{graph:?}"
    );
    assert!(graph["f"].is_empty() && graph[""].is_empty(), "{graph:?}");
    assert_eq!(find_cycle(&graph), None);
    // An inline path closes a loop a → b → a.
    write(
        "a.rs",
        "//! a\npub struct A;\nfn g() -> crate::b::B { crate::b::B }\n",
    );
    assert_eq!(
        find_cycle(&module_graph(&dir)),
        Some(vec!["a".to_string(), "b".to_string(), "a".to_string()])
    );
    // A child that uses its parent while the parent calls into it.
    write("a.rs", "//! a\npub struct A;\n");
    write(
        "f/mod.rs",
        "//! f\nmod leaf;\npub use leaf::Leaf;\npub struct Top;\nfn h() { leaf::make(); }\n",
    );
    write(
        "f/leaf.rs",
        "//! leaf\nuse super::Top;\npub struct Leaf;\npub fn make() -> Top { Top }\n",
    );
    let cycle = find_cycle(&module_graph(&dir)).unwrap();
    assert!(cycle.contains(&"f".to_string()) && cycle.contains(&"f::leaf".to_string()));
    fs::remove_dir_all(&dir).unwrap();
}

/// No import circle between the files of any crate (ARCHITECTURE.md): the module graph of
/// [`module_graph`] is acyclic for every library crate, xtask and the umbrella crate.
#[test]
fn no_crate_has_an_import_circle() {
    let mut dirs: Vec<PathBuf> = crates()
        .iter()
        .map(|c| root().join("crates").join(c).join("src"))
        .collect();
    dirs.push(root().join("xtask/src"));
    dirs.push(root().join("src"));
    for dir in dirs {
        let graph = module_graph(&dir);
        if let Some(cycle) = find_cycle(&graph) {
            panic!("{}: import circle {}", dir.display(), cycle.join(" → "));
        }
    }
}

/// nest-model is layered as ARCHITECTURE.md's invariant lists it (`a` → `b`, `c` → ...: each
/// group may use only itself and the groups before it), every top-level module is in exactly
/// one group, and every reference between two modules goes down or sideways.
#[test]
fn nest_model_keeps_its_layer_order() {
    let arch = read("ARCHITECTURE.md");
    let marker = "**Architecture Invariant:** nest-model's modules are layered";
    let start = arch
        .find(marker)
        .expect("ARCHITECTURE.md: nest-model's layer invariant");
    let line = &arch[start..start + arch[start..].find("\n\n").unwrap_or(arch.len() - start)];
    // The chain starts after the last colon before its first arrow.
    let first_arrow = line.find('→').expect("the layer chain");
    let chain = &line[line[..first_arrow].rfind(':').unwrap() + 1..];
    let mut rank: BTreeMap<String, usize> = BTreeMap::new();
    for (r, group) in chain.split('→').enumerate() {
        for (k, piece) in group.split('`').enumerate() {
            if k % 2 == 1 {
                assert!(
                    rank.insert(piece.to_string(), r).is_none(),
                    "`{piece}` named twice"
                );
            }
        }
    }
    let graph = module_graph(&root().join("crates/nest-model/src"));
    let top = |m: &str| m.split("::").next().unwrap_or("").to_string();
    for module in graph.keys().filter(|m| !m.is_empty()) {
        assert!(
            rank.contains_key(&top(module)),
            "nest-model::{module} is in no layer of ARCHITECTURE.md's invariant"
        );
    }
    for name in rank.keys() {
        assert!(
            graph.contains_key(name),
            "ARCHITECTURE.md names `{name}`, no such module"
        );
    }
    for (module, targets) in &graph {
        if module.is_empty() {
            continue;
        }
        for to in targets.iter().filter(|t| !t.is_empty()) {
            let (from_rank, to_rank) = (rank[&top(module)], rank[&top(to)]);
            assert!(
                to_rank <= from_rank,
                "nest-model: {module} (layer {from_rank}) uses {to} (layer {to_rank}), a later layer"
            );
        }
    }
}
