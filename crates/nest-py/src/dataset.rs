//! `nest_rs.Dataset`: every sample of one dataset selection, built once (in parallel, the GIL
//! released) by the same code as `cargo xtask train / eval / data batch`, and
//! `nest_rs.BatchIterator`, the seeded, sharded batches of `nest_data::Loader`.
//!
//! # Shapes
//! `Dataset[i]` and every batch are batch dicts (see the [crate docs](crate)); `len(dataset)`
//! is the number of samples, `len(iterator)` the number of this rank's batches.

use std::path::PathBuf;
use std::sync::Arc;

use nest_data::registry::{Source, SourceOptions};
use nest_data::{Collated, Loader, Sample, SampleSpec, Selection, Split};
use nest_model::Checkpoint;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::batch::to_dict;
use crate::error::{data_err, model_err, value_err};

/// A selection's samples (see the [module docs](self)).
#[pyclass(module = "nest_rs", frozen)]
pub struct Dataset {
    samples: Arc<Vec<Sample>>,
    /// What was read and what each filter skipped (`xtask data inspect`'s summary).
    report: nest_data::registry::Inspection,
    spec: SampleSpec,
    name: String,
    split: String,
}

/// `value` as Python data, through its JSON (numbers exact: shortest round trip both ways).
pub(crate) fn to_python<'py, T: serde::Serialize>(
    py: Python<'py>,
    value: &T,
) -> PyResult<Bound<'py, PyAny>> {
    let text = serde_json::to_string(value).map_err(|e| value_err(e.to_string()))?;
    py.import("json")?.call_method1("loads", (text,))
}

/// Python data as `T`, through JSON.
fn from_python<T: serde::de::DeserializeOwned>(value: &Bound<'_, PyAny>) -> PyResult<T> {
    let text: String = value
        .py()
        .import("json")?
        .call_method1("dumps", (value,))?
        .extract()?;
    serde_json::from_str(&text).map_err(|e| value_err(e.to_string()))
}

/// The protocol spec of `source` with the user's `spec` entries over it.
fn spec_with(source: &Source, spec: Option<&Bound<'_, PyDict>>) -> PyResult<SampleSpec> {
    let base = source.default_spec().map_err(data_err)?;
    let Some(over) = spec else { return Ok(base) };
    let py = over.py();
    let merged = to_python(py, &base)?.cast_into::<PyDict>()?;
    for (k, v) in over.iter() {
        let key: String = k.extract()?;
        if !merged.contains(&key)? {
            return Err(value_err(format!(
                "unknown sample spec field {key:?} (fields: {})",
                merged
                    .keys()
                    .iter()
                    .map(|k| k.to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            )));
        }
        merged.set_item(key, v)?;
    }
    let spec: SampleSpec = from_python(merged.as_any())?;
    spec.validate().map_err(data_err)?;
    Ok(spec)
}

fn parse_split(split: &str) -> PyResult<Selection> {
    match split {
        "all" => Ok(Selection::All),
        "train" => Ok(Selection::Split(Split::Train)),
        "val" => Ok(Selection::Split(Split::Val)),
        "test" => Ok(Selection::Split(Split::Test)),
        other => Err(value_err(format!(
            "unknown split {other:?} (train, val, test or all)"
        ))),
    }
}

#[pymethods]
impl Dataset {
    /// Opens `dataset` (`eth_ucy`, `highd`, `av2`, `nuscenes`, `ngsim-mat`, `ngsim-csv`,
    /// `argoverse1`, `commonroad`) and builds every sample of `split` (`train`, `val`,
    /// `test`, or `all`: every recording of highd / ngsim-csv / commonroad).
    ///
    /// `path`: the data folder or file (`None`: the bundled copy of eth_ucy / av2); `fold`: the
    /// ETH/UCY fold; `stride`, `extra_targets`, `every_scenario`: as `cargo xtask`'s flags.
    /// `checkpoint`: build the samples the model of that checkpoint reads (its sample spec and
    /// kinematics, as `xtask eval --checkpoint`), with `model_window` the model's `t_h` / `t_f`
    /// windows of a longer protocol. Without it: the dataset's protocol spec, with the entries
    /// of `spec` (a dict of `SampleSpec` fields) over it. `target_only`: every sample keeps
    /// only its target (`--target-only`).
    ///
    /// Raises `nest_rs.DataError` for a missing or damaged file (with its path, row and
    /// column), `nest_rs.ModelError` for a checkpoint that does not read, `ValueError` for
    /// bad options.
    #[new]
    #[pyo3(signature = (dataset, path = None, fold = None, split = "test", *, stride = 1,
        extra_targets = false, every_scenario = false, checkpoint = None, model_window = false,
        spec = None, target_only = false))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        dataset: &str,
        path: Option<PathBuf>,
        fold: Option<&str>,
        split: &str,
        stride: usize,
        extra_targets: bool,
        every_scenario: bool,
        checkpoint: Option<PathBuf>,
        model_window: bool,
        spec: Option<&Bound<'_, PyDict>>,
        target_only: bool,
    ) -> PyResult<Self> {
        let selection = parse_split(split)?;
        let source = Source::with_options(
            dataset,
            path,
            fold,
            selection,
            SourceOptions {
                stride,
                extra_targets,
                every_scenario,
            },
        )
        .map_err(data_err)?;
        let spec = match checkpoint {
            Some(ckpt) => {
                if spec.is_some() {
                    return Err(value_err(
                        "give checkpoint or spec, not both: the checkpoint fixes the sample spec",
                    ));
                }
                let ckpt = py
                    .detach(|| Checkpoint::read(&ckpt, &candle_core::Device::Cpu))
                    .map_err(model_err)?;
                let mut base = source.default_spec().map_err(data_err)?;
                if model_window {
                    base.history = ckpt.config.t_h;
                    base.future = ckpt.config.t_f;
                }
                ckpt.config.sample_spec(&base).map_err(model_err)?
            }
            None if model_window => {
                return Err(value_err("model_window needs the model's checkpoint"));
            }
            None => spec_with(&source, spec)?,
        };
        // Open, build every sample, and summarise them (what `Source::samples` does without a
        // cache, keeping the adapter's counts of what it read and skipped).
        let (mut samples, report) = py
            .detach(|| -> nest_data::Result<_> {
                let opened = source.open(&spec)?;
                let samples = nest_data::dataset::build_all(&opened)?;
                let report = opened.summarise(dataset, selection, &samples);
                Ok((samples, report))
            })
            .map_err(data_err)?;
        if target_only {
            samples.iter_mut().for_each(Sample::keep_target_only);
        }
        Ok(Dataset {
            samples: Arc::new(samples),
            report,
            spec,
            name: match fold {
                Some(f) => format!("{dataset}-{f}"),
                None => dataset.to_string(),
            },
            split: selection.to_string(),
        })
    }

    fn __len__(&self) -> usize {
        self.samples.len()
    }

    fn __repr__(&self) -> String {
        let skipped: usize = self.report.skipped.values().sum();
        format!(
            "nest_rs.Dataset({} {}, {} samples ({skipped} skipped items, see .report), T_h = {}, T_f = {}, {} Hz)",
            self.name,
            self.split,
            self.samples.len(),
            self.spec.history,
            self.spec.future,
            self.spec.rate_hz
        )
    }

    /// The 1-sample batch dict of sample `i` (negative indices count from the end).
    fn __getitem__<'py>(&self, py: Python<'py>, i: isize) -> PyResult<Bound<'py, PyDict>> {
        let n = self.samples.len() as isize;
        let j = if i < 0 { i + n } else { i };
        if !(0..n).contains(&j) {
            return Err(pyo3::exceptions::PyIndexError::new_err(format!(
                "sample {i} of a dataset of {n}"
            )));
        }
        self.collate(py, vec![j as usize])
    }

    /// The batch dict of the samples `indices`, in that order (`nest_data::Batch::collate`'s
    /// padding).
    fn collate<'py>(&self, py: Python<'py>, indices: Vec<usize>) -> PyResult<Bound<'py, PyDict>> {
        let c = collate(py, &self.samples, &indices)?;
        to_dict(py, c)
    }

    /// The batches of `epoch`: the samples in order, or shuffled with `seed` (a permutation per
    /// epoch, `nest_data::Loader::order`: the Rust trainer's order), `batch_size` per batch;
    /// with `world_size > 1` this `rank`'s shard (the global batch `g` is `order[g·B·W ..
    /// (g+1)·B·W]`, rank `r` takes its `r`-th slice of `B`; a last partial global batch is
    /// split into near-equal contiguous parts; `drop_last` drops it, giving every rank
    /// `len // (B·W)` batches).
    #[pyo3(signature = (batch_size, *, shuffle = false, seed = 0, epoch = 0, drop_last = false,
        rank = 0, world_size = 1))]
    #[allow(clippy::too_many_arguments)]
    fn batches(
        &self,
        batch_size: usize,
        shuffle: bool,
        seed: u64,
        epoch: u64,
        drop_last: bool,
        rank: usize,
        world_size: usize,
    ) -> PyResult<BatchIterator> {
        let mut loader = Loader::new(self.samples.as_ref(), batch_size)
            .map_err(data_err)?
            .drop_last(drop_last)
            .shard(rank, world_size)
            .map_err(data_err)?;
        if shuffle {
            loader = loader.shuffle(seed);
        }
        Ok(BatchIterator {
            samples: Arc::clone(&self.samples),
            batches: loader.batch_indices(epoch),
            next: std::sync::atomic::AtomicUsize::new(0),
        })
    }

    /// The sample spec (a dict of `SampleSpec` fields).
    #[getter]
    fn spec<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_python(py, &self.spec)
    }

    /// What the adapter read and what its filters skipped, by reason (`cargo xtask data
    /// inspect --json`'s summary of the same selection and spec): files, agents, windows,
    /// samples, `skipped` (agents beyond `max_agents`, vehicles too short, ...), `counts`,
    /// traffic statistics where the dataset has them. Counted before `target_only`.
    #[getter]
    fn report<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        to_python(py, &self.report)
    }

    /// The samples' ids (`<scene>/<frame>/<target>`), in index order.
    #[getter]
    fn sample_ids<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        PyList::new(py, self.samples.iter().map(|s| s.id.as_str()))
    }

    /// `eth_ucy-zara1`, `highd`, ...
    #[getter]
    fn name(&self) -> &str {
        &self.name
    }

    /// The selection read: `train`, `val`, `test` or `all`.
    #[getter]
    fn split(&self) -> &str {
        &self.split
    }
}

impl Dataset {
    /// The samples.
    pub(crate) fn samples(&self) -> &Vec<Sample> {
        &self.samples
    }
}

/// The [`Collated`] buffers of `samples[indices]`, built with the GIL released.
fn collate(py: Python<'_>, samples: &[Sample], indices: &[usize]) -> PyResult<Collated> {
    let picked = indices
        .iter()
        .map(|&i| {
            samples.get(i).ok_or_else(|| {
                pyo3::exceptions::PyIndexError::new_err(format!(
                    "sample {i} of a dataset of {}",
                    samples.len()
                ))
            })
        })
        .collect::<PyResult<Vec<&Sample>>>()?;
    py.detach(|| Collated::new(&picked)).map_err(data_err)
}

/// One rank's batches of one epoch (see [`Dataset::batches`]).
#[pyclass(module = "nest_rs", frozen)]
pub struct BatchIterator {
    samples: Arc<Vec<Sample>>,
    batches: Vec<Vec<usize>>,
    next: std::sync::atomic::AtomicUsize,
}

#[pymethods]
impl BatchIterator {
    fn __len__(&self) -> usize {
        self.batches.len()
    }

    fn __iter__(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }

    fn __next__<'py>(&self, py: Python<'py>) -> PyResult<Option<Bound<'py, PyDict>>> {
        let i = self.next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let Some(idx) = self.batches.get(i) else {
            return Ok(None);
        };
        let c = collate(py, &self.samples, idx)?;
        Ok(Some(to_dict(py, c)?))
    }

    /// The sample indices of every batch, in order (for a `torch.utils.data` batch sampler).
    #[getter]
    fn indices(&self) -> Vec<Vec<usize>> {
        self.batches.clone()
    }
}

/// Writes `recordings` generated highD recordings (ids `1..=recordings`, the project's
/// IDM/MOBIL traffic generator, `cargo xtask data generate-highd`) into `out`; returns each
/// recording's summary as a dict.
///
/// `position_noise`: Gauss-Markov measurement noise of this standard deviation (m) with
/// correlation time `noise_correlation` (s), as real trackers have it. Raises
/// `nest_rs.DataError` for a bad configuration or an unwritable folder.
#[pyfunction]
#[pyo3(signature = (out, *, recordings = 1, seed = 0, duration = 300.0, lanes = 3,
    density = 15.0, truck_share = None, position_noise = None, noise_correlation = 0.0))]
#[allow(clippy::too_many_arguments)]
pub fn generate_highd<'py>(
    py: Python<'py>,
    out: PathBuf,
    recordings: u32,
    seed: u64,
    duration: f64,
    lanes: usize,
    density: f64,
    truck_share: Option<f64>,
    position_noise: Option<f64>,
    noise_correlation: f64,
) -> PyResult<Bound<'py, PyAny>> {
    use nest_data::highd::generator::{GeneratorConfig, PositionNoise, generate};
    let mut config = GeneratorConfig {
        duration,
        lanes,
        density,
        ..GeneratorConfig::default()
    };
    if let Some(share) = truck_share {
        config.truck_share = share;
    }
    config.position_noise = position_noise.map(|sigma_m| PositionNoise {
        sigma_m,
        correlation_s: noise_correlation,
    });
    let summaries = py
        .detach(|| generate(&config, &out, recordings, seed))
        .map_err(data_err)?;
    to_python(py, &summaries)
}
