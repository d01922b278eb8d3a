//! On-disk cache of built samples, keyed by the source files and the `SampleSpec`, so that a
//! second run skips parsing and window building.
//!
//! The key is the 64-bit FNV-1a hash of: the crate version, the dataset name and options, the
//! spec as JSON, and for every source file its path, length and modification time. Any change
//! of a source file or of the spec gives a new key; stale entries are never read. Entries are
//! postcard files (serde's compact binary encoding, f32 as 4 bytes) `<dir>/<dataset>-<key>.postcard`,
//! written to a temporary file and renamed, so a killed run never leaves a half-written entry.

use std::path::{Path, PathBuf};

use crate::error::{DataError, Result};
use crate::sample::Sample;
use crate::spec::SampleSpec;

/// A cache directory.
#[derive(Debug, Clone)]
pub struct SampleCache {
    dir: PathBuf,
}

/// What a cache lookup did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CacheOutcome {
    /// The samples were read from the cache.
    Hit,
    /// The samples were built and written to the cache.
    Miss,
}

impl SampleCache {
    /// A cache in `dir` (created on first write).
    pub fn new(dir: impl Into<PathBuf>) -> Self {
        SampleCache { dir: dir.into() }
    }

    /// The key of a dataset built from `sources` with `spec` and `options`.
    ///
    /// # Errors
    /// [`DataError::Io`] when a source file cannot be inspected.
    pub fn key(
        &self,
        dataset: &str,
        options: &str,
        spec: &SampleSpec,
        sources: &[PathBuf],
    ) -> Result<u64> {
        let mut h = Fnv::new();
        h.write(env!("CARGO_PKG_VERSION").as_bytes());
        h.write(dataset.as_bytes());
        h.write(options.as_bytes());
        let spec_json = serde_json::to_string(spec).map_err(|e| DataError::InvalidConfig {
            what: "cache",
            field: "spec",
            reason: e.to_string(),
        })?;
        h.write(spec_json.as_bytes());
        for path in sources {
            let meta = std::fs::metadata(path).map_err(|source| DataError::Io {
                path: path.clone(),
                source,
            })?;
            h.write(path.to_string_lossy().as_bytes());
            h.write(&meta.len().to_le_bytes());
            if let Ok(modified) = meta.modified() {
                if let Ok(d) = modified.duration_since(std::time::UNIX_EPOCH) {
                    h.write(&d.as_nanos().to_le_bytes());
                }
            }
        }
        Ok(h.finish())
    }

    fn entry(&self, dataset: &str, key: u64) -> PathBuf {
        self.dir.join(format!("{dataset}-{key:016x}.postcard"))
    }

    /// Reads the samples for `key`, or builds them with `build` and writes them.
    ///
    /// # Errors
    /// [`DataError::Io`] for an unreadable or unwritable entry, [`DataError::Parse`] for a
    /// corrupt one, or the error of `build`.
    pub fn load_or_build(
        &self,
        dataset: &str,
        key: u64,
        build: impl FnOnce() -> Result<Vec<Sample>>,
    ) -> Result<(Vec<Sample>, CacheOutcome)> {
        let path = self.entry(dataset, key);
        if path.exists() {
            return Ok((read_entry(&path)?, CacheOutcome::Hit));
        }
        let samples = build()?;
        write_entry(&self.dir, &path, &samples)?;
        Ok((samples, CacheOutcome::Miss))
    }
}

fn read_entry(path: &Path) -> Result<Vec<Sample>> {
    let bytes = std::fs::read(path).map_err(|source| DataError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let samples: Vec<Sample> = postcard::from_bytes(&bytes).map_err(|e| DataError::Parse {
        path: path.to_path_buf(),
        row: 0,
        column: "entry".into(),
        message: format!("corrupt cache entry: {e}"),
    })?;
    if let Some(bad) = samples.iter().position(|s| s.agents.is_empty()) {
        return Err(DataError::Parse {
            path: path.to_path_buf(),
            row: bad + 1,
            column: "agents".into(),
            message: "corrupt cache entry: sample without a target".into(),
        });
    }
    Ok(samples)
}

fn write_entry(dir: &Path, path: &Path, samples: &[Sample]) -> Result<()> {
    let io = |p: &Path| {
        let p = p.to_path_buf();
        move |source| DataError::Io { path: p, source }
    };
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let bytes = postcard::to_stdvec(samples).map_err(|e| DataError::InvalidConfig {
        what: "cache",
        field: "samples",
        reason: e.to_string(),
    })?;
    let tmp = path.with_extension(format!("tmp{}", std::process::id()));
    std::fs::write(&tmp, bytes).map_err(io(&tmp))?;
    std::fs::rename(&tmp, path).map_err(io(path))
}

/// 64-bit FNV-1a (the published constants).
struct Fnv(u64);

impl Fnv {
    fn new() -> Self {
        Fnv(0xcbf2_9ce4_8422_2325)
    }

    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0 ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3);
        }
        // Separate fields so that ("ab", "c") and ("a", "bc") differ.
        self.0 = (self.0 ^ 0xff).wrapping_mul(0x0000_0100_0000_01b3);
    }

    fn finish(&self) -> u64 {
        self.0
    }
}
