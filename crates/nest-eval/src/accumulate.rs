//! Streaming accumulators: per-sample metrics in, dataset summaries out.
//!
//! An [`Accumulator`] sums every metric of [`SampleMetrics`] over samples, overall, per agent
//! class and per horizon step. Accumulators built on different threads [`merge`](Accumulator::merge);
//! every sum is an [`ExactSum`], so the result is bit-identical whatever the split into threads,
//! the merge order or the run (and the drivers of this crate merge in a fixed order anyway).
//!
//! Averages are over the *included* samples, those with at least one valid ground-truth step;
//! the others are counted in `excluded`.
//!
//! With [`MetricsConfig::with_argoverse`] the accumulator also sums the Argoverse 1 leaderboard
//! metrics ([`crate::metrics`], "Argoverse 1") at their own ks and miss threshold, reported in
//! [`Summary::argoverse`].

use std::collections::BTreeMap;

use serde::ser::SerializeMap;
use serde::{Deserialize, Serialize};

use crate::error::{EvalError, Result};
use crate::exact_sum::ExactSum;
use crate::metrics::{Mode, SampleMetrics};

/// What to compute: the ks, the miss threshold and the horizons of the RMSE.
#[derive(Debug, Clone, PartialEq)]
pub struct MetricsConfig {
    /// The k of minADE_k / minFDE_k / MR_k, sorted ascending, distinct, each >= 1.
    pub ks: Vec<usize>,
    /// Miss threshold in metres (a mode misses when its largest error is `>=` this): 2.
    pub miss_threshold: f64,
    /// Horizons (seconds) at which the RMSE is reported: 1, 2, 3, 4, 5.
    pub rmse_seconds: Vec<f64>,
    /// Seconds between predicted steps (maps a horizon `s` to step `round(s / dt)`, 1-based).
    pub dt: f64,
    /// The Argoverse 1 metrics to compute as well (none by default).
    pub argoverse: Option<ArgoverseConfig>,
}

/// What to compute of the Argoverse 1 leaderboard metrics (argoverse-api semantics,
/// [`crate::metrics`]): minADE_k, minFDE_k, MR_k and brier-minFDE_k at each k.
#[derive(Debug, Clone, PartialEq)]
pub struct ArgoverseConfig {
    /// The ks, sorted ascending, distinct, each >= 1.
    pub ks: Vec<usize>,
    /// A sample misses when its minFDE_k is `>` this (strict), metres.
    pub miss_threshold: f64,
}

impl ArgoverseConfig {
    /// The ks (sorted and deduplicated) and the miss threshold (finite, > 0).
    pub fn new(ks: &[usize], miss_threshold: f64) -> Result<Self> {
        let mut ks = ks.to_vec();
        ks.sort_unstable();
        ks.dedup();
        if ks.is_empty() || ks[0] == 0 {
            return Err(EvalError::Config(format!(
                "the Argoverse ks must be non-empty and >= 1, got {ks:?}"
            )));
        }
        if !(miss_threshold.is_finite() && miss_threshold > 0.0) {
            return Err(EvalError::Config(format!(
                "the miss threshold must be > 0, got {miss_threshold}"
            )));
        }
        Ok(Self { ks, miss_threshold })
    }

    /// The leaderboard's: k = 1 and 6, a 2 m miss threshold.
    pub fn leaderboard() -> Self {
        Self {
            ks: vec![1, 6],
            miss_threshold: 2.0,
        }
    }
}

impl MetricsConfig {
    /// The ks (sorted and deduplicated), a 2 m miss threshold and RMSE at 1..5 s.
    pub fn new(ks: &[usize], dt: f64) -> Result<Self> {
        let mut ks = ks.to_vec();
        ks.sort_unstable();
        ks.dedup();
        if ks.is_empty() || ks[0] == 0 {
            return Err(EvalError::Config(format!(
                "the ks must be non-empty and >= 1, got {ks:?}"
            )));
        }
        if !(dt.is_finite() && dt > 0.0) {
            return Err(EvalError::Config(format!("dt must be > 0, got {dt}")));
        }
        Ok(Self {
            ks,
            miss_threshold: 2.0,
            rmse_seconds: vec![1.0, 2.0, 3.0, 4.0, 5.0],
            dt,
            argoverse: None,
        })
    }

    /// Also computes the Argoverse 1 metrics of `argoverse`.
    pub fn with_argoverse(mut self, argoverse: ArgoverseConfig) -> Self {
        self.argoverse = Some(argoverse);
        self
    }

    /// Replaces the miss threshold (metres, finite, > 0).
    pub fn with_miss_threshold(mut self, metres: f64) -> Result<Self> {
        if !(metres.is_finite() && metres > 0.0) {
            return Err(EvalError::Config(format!(
                "the miss threshold must be > 0, got {metres}"
            )));
        }
        self.miss_threshold = metres;
        Ok(self)
    }

    /// Replaces the RMSE horizons (seconds, finite, > 0; kept in the given order).
    pub fn with_rmse_seconds(mut self, seconds: &[f64]) -> Result<Self> {
        if let Some(s) = seconds.iter().find(|s| !(s.is_finite() && **s > 0.0)) {
            return Err(EvalError::Config(format!(
                "RMSE horizons must be > 0 s, got {s}"
            )));
        }
        self.rmse_seconds = seconds.to_vec();
        Ok(self)
    }

    /// The 1-based horizon step of `seconds`: `round(seconds / dt)`.
    pub fn step_of(&self, seconds: f64) -> usize {
        (seconds / self.dt).round().max(0.0) as usize
    }
}

/// The sums of one group of samples (overall, or one class).
#[derive(Debug, Clone, Default, PartialEq)]
struct Totals {
    samples: u64,
    excluded: u64,
    min_ade: Vec<ExactSum>,
    min_fde: Vec<ExactSum>,
    misses: Vec<u64>,
    step_sq: Vec<ExactSum>,
    step_l2: Vec<ExactSum>,
    step_n: Vec<u64>,
    nll: ExactSum,
    nll_samples: u64,
    brier: ExactSum,
    /// Argoverse 1 sums, one per Argoverse k (empty without [`MetricsConfig::argoverse`]).
    av_ade: Vec<ExactSum>,
    av_fde: Vec<ExactSum>,
    av_misses: Vec<u64>,
    av_brier: Vec<ExactSum>,
}

impl Totals {
    fn new(config: &MetricsConfig) -> Self {
        let ks = config.ks.len();
        let av = config.argoverse.as_ref().map_or(0, |a| a.ks.len());
        Self {
            min_ade: vec![ExactSum::new(); ks],
            min_fde: vec![ExactSum::new(); ks],
            misses: vec![0; ks],
            av_ade: vec![ExactSum::new(); av],
            av_fde: vec![ExactSum::new(); av],
            av_misses: vec![0; av],
            av_brier: vec![ExactSum::new(); av],
            ..Self::default()
        }
    }

    fn grow(&mut self, steps: usize) {
        if self.step_n.len() < steps {
            self.step_sq.resize(steps, ExactSum::new());
            self.step_l2.resize(steps, ExactSum::new());
            self.step_n.resize(steps, 0);
        }
    }

    fn push(&mut self, config: &MetricsConfig, sample: Option<&SampleMetrics>) {
        let Some(s) = sample else {
            self.excluded += 1;
            return;
        };
        self.samples += 1;
        for (i, &k) in config.ks.iter().enumerate() {
            self.min_ade[i].add(s.min_ade(k));
            self.min_fde[i].add(s.min_fde(k));
            self.misses[i] += u64::from(s.miss(k, config.miss_threshold));
        }
        self.grow(s.top1_sq.len());
        for (t, e) in s.top1_sq.iter().enumerate() {
            if let Some(e) = e {
                self.step_sq[t].add(*e);
                self.step_l2[t].add(e.sqrt());
                self.step_n[t] += 1;
            }
        }
        if let Some(nll) = s.nll {
            self.nll.add(nll);
            self.nll_samples += 1;
        }
        self.brier.add(s.brier_min_fde());
        if let Some(av) = &config.argoverse {
            for (i, &k) in av.ks.iter().enumerate() {
                self.av_ade[i].add(s.argoverse_min_ade(k));
                self.av_fde[i].add(s.argoverse_min_fde(k));
                self.av_misses[i] += u64::from(s.argoverse_miss(k, av.miss_threshold));
                self.av_brier[i].add(s.argoverse_brier_min_fde(k));
            }
        }
    }

    fn merge(&mut self, other: &Totals) {
        self.samples += other.samples;
        self.excluded += other.excluded;
        for i in 0..self.min_ade.len() {
            self.min_ade[i].merge(&other.min_ade[i]);
            self.min_fde[i].merge(&other.min_fde[i]);
            self.misses[i] += other.misses[i];
        }
        self.grow(other.step_n.len());
        for t in 0..other.step_n.len() {
            self.step_sq[t].merge(&other.step_sq[t]);
            self.step_l2[t].merge(&other.step_l2[t]);
            self.step_n[t] += other.step_n[t];
        }
        self.nll.merge(&other.nll);
        self.nll_samples += other.nll_samples;
        self.brier.merge(&other.brier);
        for i in 0..self.av_ade.len() {
            self.av_ade[i].merge(&other.av_ade[i]);
            self.av_fde[i].merge(&other.av_fde[i]);
            self.av_misses[i] += other.av_misses[i];
            self.av_brier[i].merge(&other.av_brier[i]);
        }
    }

    fn rmse(&self, t: usize) -> Option<f64> {
        let n = *self.step_n.get(t)?;
        (n > 0).then(|| (self.step_sq[t].value() / n as f64).sqrt())
    }

    fn summary(&self, config: &MetricsConfig) -> Summary {
        let n = self.samples as f64;
        let mean = |s: &ExactSum| (self.samples > 0).then(|| s.value() / n);
        Summary {
            samples: self.samples,
            excluded: self.excluded,
            at_k: config
                .ks
                .iter()
                .enumerate()
                .map(|(i, &k)| AtK {
                    k,
                    min_ade: mean(&self.min_ade[i]),
                    min_fde: mean(&self.min_fde[i]),
                    miss_rate: (self.samples > 0).then(|| self.misses[i] as f64 / n),
                })
                .collect(),
            rmse_at_s: config
                .rmse_seconds
                .iter()
                .map(|&seconds| RmseAt {
                    seconds,
                    rmse: config
                        .step_of(seconds)
                        .checked_sub(1)
                        .and_then(|t| self.rmse(t)),
                })
                .collect(),
            nll: (self.samples > 0 && self.nll_samples == self.samples)
                .then(|| self.nll.value() / n),
            brier_min_fde: mean(&self.brier),
            argoverse: config.argoverse.as_ref().map(|av| ArgoverseSummary {
                miss_threshold: av.miss_threshold,
                at_k: av
                    .ks
                    .iter()
                    .enumerate()
                    .map(|(i, &k)| ArgoverseAtK {
                        k,
                        min_ade: mean(&self.av_ade[i]),
                        min_fde: mean(&self.av_fde[i]),
                        miss_rate: (self.samples > 0).then(|| self.av_misses[i] as f64 / n),
                        brier_min_fde: mean(&self.av_brier[i]),
                    })
                    .collect(),
            }),
        }
    }
}

/// Streaming accumulator of every metric, overall and per agent class.
#[derive(Debug, Clone, PartialEq)]
pub struct Accumulator {
    config: MetricsConfig,
    all: Totals,
    by_class: BTreeMap<String, Totals>,
}

impl Accumulator {
    /// An empty accumulator.
    pub fn new(config: MetricsConfig) -> Self {
        let all = Totals::new(&config);
        Self {
            config,
            all,
            by_class: BTreeMap::new(),
        }
    }

    /// The configuration.
    pub fn config(&self) -> &MetricsConfig {
        &self.config
    }

    /// Adds one sample's metrics (`None`: the sample had no valid step and is excluded), also
    /// to the breakdown of `class` when given.
    pub fn push(&mut self, class: Option<&str>, sample: Option<&SampleMetrics>) {
        self.all.push(&self.config, sample);
        if let Some(class) = class {
            let config = &self.config;
            self.by_class
                .entry(class.to_string())
                .or_insert_with(|| Totals::new(config))
                .push(&self.config, sample);
        }
    }

    /// Computes the metrics of one sample ([`SampleMetrics::compute`]) and adds them.
    pub fn push_sample(
        &mut self,
        class: Option<&str>,
        gt: &[Option<[f64; 2]>],
        modes: &[Mode],
    ) -> Result<()> {
        let sample = SampleMetrics::compute(gt, modes)?;
        self.push(class, sample.as_ref());
        Ok(())
    }

    /// Adds everything `other` accumulated; both must have the same configuration.
    pub fn merge(&mut self, other: &Accumulator) -> Result<()> {
        if self.config != other.config {
            return Err(EvalError::Config(
                "cannot merge accumulators with different configurations".into(),
            ));
        }
        self.all.merge(&other.all);
        for (class, totals) in &other.by_class {
            let config = &self.config;
            self.by_class
                .entry(class.clone())
                .or_insert_with(|| Totals::new(config))
                .merge(totals);
        }
        Ok(())
    }

    /// The summary over all samples.
    pub fn summary(&self) -> Summary {
        self.all.summary(&self.config)
    }

    /// One summary per agent class, classes in lexicographic order.
    pub fn class_summaries(&self) -> Vec<ClassSummary> {
        self.by_class
            .iter()
            .map(|(class, t)| ClassSummary {
                class: class.clone(),
                summary: t.summary(&self.config),
            })
            .collect()
    }

    /// Per horizon step statistics of the most probable mode over all samples.
    pub fn per_step(&self) -> Vec<StepStats> {
        let t = &self.all;
        (0..t.step_n.len())
            .map(|i| StepStats {
                step: i + 1,
                seconds: (i + 1) as f64 * self.config.dt,
                count: t.step_n[i],
                rmse: t.rmse(i),
                mean_l2: (t.step_n[i] > 0).then(|| t.step_l2[i].value() / t.step_n[i] as f64),
            })
            .collect()
    }

    /// Summary, class breakdown and per-step breakdown together.
    pub fn evaluation(&self) -> Evaluation {
        Evaluation {
            summary: self.summary(),
            by_class: self.class_summaries(),
            per_step: self.per_step(),
        }
    }
}

/// minADE_k, minFDE_k and MR_k for one k (`None` when no sample was included).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AtK {
    /// The k.
    pub k: usize,
    /// `minADE_k = (1/N) Σ_i min_{r < min(k, M_i)} ADE_{i,r}`.
    pub min_ade: Option<f64>,
    /// `minFDE_k = (1/N) Σ_i min_{r < min(k, M_i)} FDE_{i,r}`.
    pub min_fde: Option<f64>,
    /// `MR_k = (1/N) #{i : MAX_{i,r} >= 2 m for every r < min(k, M_i)}`.
    pub miss_rate: Option<f64>,
}

/// The RMSE of the most probable mode at one horizon.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RmseAt {
    /// The horizon in seconds (step `round(seconds / dt)`).
    pub seconds: f64,
    /// `RMSE(t) = sqrt( Σ_i mask_i(t) e²_{i,top1}(t) / Σ_i mask_i(t) )`; `None` when the
    /// horizon is beyond every sample or no ground truth is valid there.
    pub rmse: Option<f64>,
}

/// The dataset-level metrics, serialised exactly as
/// `{"samples", "excluded", "minADE_k", "minFDE_k", "MR_k" (per k), "rmse_at_s": {"1": ..},
/// "nll", "brier_minFDE"}` (values `null` when undefined).
#[derive(Debug, Clone, PartialEq)]
pub struct Summary {
    /// Samples with at least one valid ground-truth step (the `N` of every mean).
    pub samples: u64,
    /// Samples without any valid ground-truth step, left out of every metric.
    pub excluded: u64,
    /// One entry per k, ascending.
    pub at_k: Vec<AtK>,
    /// RMSE per requested horizon.
    pub rmse_at_s: Vec<RmseAt>,
    /// `NLL = (1/N) Σ_i NLL_i` of the Laplace mixture; `None` unless every included sample
    /// carried scales.
    pub nll: Option<f64>,
    /// `brier-minFDE = (1/N) Σ_i [FDE_{i,b} + (1 − p_{i,b})²]`, `b` the lowest-FDE mode of all.
    pub brier_min_fde: Option<f64>,
    /// The Argoverse 1 metrics, when configured ([`MetricsConfig::with_argoverse`]); serialised
    /// as the object `"argoverse1": {"miss_threshold", "minADE_k", "minFDE_k", "MR_k",
    /// "brier-minFDE_k" (per k)}`, absent otherwise.
    pub argoverse: Option<ArgoverseSummary>,
}

/// The Argoverse 1 leaderboard metrics of a set of samples (argoverse-api semantics).
#[derive(Debug, Clone, PartialEq)]
pub struct ArgoverseSummary {
    /// The miss threshold of `MR_k`, metres (strict `>`).
    pub miss_threshold: f64,
    /// One entry per k, ascending.
    pub at_k: Vec<ArgoverseAtK>,
}

impl ArgoverseSummary {
    /// The entry of `k`, if it was computed.
    pub fn at(&self, k: usize) -> Option<&ArgoverseAtK> {
        self.at_k.iter().find(|a| a.k == k)
    }
}

/// The Argoverse 1 metrics at one k (`None` when no sample was included); `b_i` is the mode
/// of lowest FDE among sample `i`'s `k` most probable ([`SampleMetrics::argoverse_choice`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArgoverseAtK {
    /// The k.
    pub k: usize,
    /// `minADE_k = (1/N) Σ_i ADE_{i,b_i}`.
    pub min_ade: Option<f64>,
    /// `minFDE_k = (1/N) Σ_i FDE_{i,b_i}`.
    pub min_fde: Option<f64>,
    /// `MR_k = (1/N) #{i : FDE_{i,b_i} > threshold}`.
    pub miss_rate: Option<f64>,
    /// `brier-minFDE_k = (1/N) Σ_i [FDE_{i,b_i} + (1 − p̂_{i,b_i})²]`, `p̂` renormalised over
    /// the k kept modes.
    pub brier_min_fde: Option<f64>,
}

impl Serialize for ArgoverseSummary {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let mut map = serializer.serialize_map(Some(1 + 4 * self.at_k.len()))?;
        map.serialize_entry("miss_threshold", &self.miss_threshold)?;
        for a in &self.at_k {
            map.serialize_entry(&format!("minADE_{}", a.k), &a.min_ade)?;
            map.serialize_entry(&format!("minFDE_{}", a.k), &a.min_fde)?;
            map.serialize_entry(&format!("MR_{}", a.k), &a.miss_rate)?;
            map.serialize_entry(&format!("brier-minFDE_{}", a.k), &a.brier_min_fde)?;
        }
        map.end()
    }
}

impl Summary {
    /// The entry of `k`, if it was computed.
    pub fn at(&self, k: usize) -> Option<&AtK> {
        self.at_k.iter().find(|a| a.k == k)
    }
}

/// The JSON key of a horizon: `1.0` -> `"1"`, `0.5` -> `"0.5"`.
fn seconds_key(s: f64) -> String {
    format!("{s}")
}

impl Serialize for Summary {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        struct Rmse<'a>(&'a [RmseAt]);
        impl Serialize for Rmse<'_> {
            fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                let mut map = s.serialize_map(Some(self.0.len()))?;
                for r in self.0 {
                    map.serialize_entry(&seconds_key(r.seconds), &r.rmse)?;
                }
                map.end()
            }
        }
        let entries = 6 + 3 * self.at_k.len() + usize::from(self.argoverse.is_some());
        let mut map = serializer.serialize_map(Some(entries))?;
        map.serialize_entry("samples", &self.samples)?;
        map.serialize_entry("excluded", &self.excluded)?;
        for a in &self.at_k {
            map.serialize_entry(&format!("minADE_{}", a.k), &a.min_ade)?;
            map.serialize_entry(&format!("minFDE_{}", a.k), &a.min_fde)?;
            map.serialize_entry(&format!("MR_{}", a.k), &a.miss_rate)?;
        }
        map.serialize_entry("rmse_at_s", &Rmse(&self.rmse_at_s))?;
        map.serialize_entry("nll", &self.nll)?;
        map.serialize_entry("brier_minFDE", &self.brier_min_fde)?;
        if let Some(av) = &self.argoverse {
            map.serialize_entry("argoverse1", av)?;
        }
        map.end()
    }
}

/// The ks of a summary's `minADE_{k}` keys, ascending.
fn ks_of<'a>(keys: impl Iterator<Item = &'a String>) -> Vec<usize> {
    let mut ks: Vec<usize> = keys
        .filter_map(|key| key.strip_prefix("minADE_")?.parse().ok())
        .collect();
    ks.sort_unstable();
    ks
}

impl<'de> Deserialize<'de> for Summary {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        use serde::de::Error;
        use serde_json::Value;
        let map = BTreeMap::<String, Value>::deserialize(deserializer)?;
        let num = |v: &Value, key: &str| -> Result<Option<f64>, D::Error> {
            match v {
                Value::Null => Ok(None),
                v => v
                    .as_f64()
                    .map(Some)
                    .ok_or_else(|| D::Error::custom(format!("{key}: expected a number or null"))),
            }
        };
        let count = |key: &str| -> Result<u64, D::Error> {
            map.get(key)
                .and_then(Value::as_u64)
                .ok_or_else(|| D::Error::custom(format!("missing or invalid {key:?}")))
        };
        let get = |key: &str| -> Result<Option<f64>, D::Error> {
            map.get(key)
                .ok_or_else(|| D::Error::custom(format!("missing {key:?}")))
                .and_then(|v| num(v, key))
        };
        let at_k = ks_of(map.keys())
            .iter()
            .map(|&k| {
                Ok(AtK {
                    k,
                    min_ade: get(&format!("minADE_{k}"))?,
                    min_fde: get(&format!("minFDE_{k}"))?,
                    miss_rate: get(&format!("MR_{k}"))?,
                })
            })
            .collect::<Result<Vec<_>, D::Error>>()?;
        let mut rmse_at_s = Vec::new();
        if let Some(Value::Object(r)) = map.get("rmse_at_s") {
            for (key, v) in r {
                let seconds: f64 = key
                    .parse()
                    .map_err(|_| D::Error::custom(format!("rmse_at_s: bad horizon {key:?}")))?;
                rmse_at_s.push(RmseAt {
                    seconds,
                    rmse: num(v, key)?,
                });
            }
        } else {
            return Err(D::Error::custom("missing object \"rmse_at_s\""));
        }
        rmse_at_s.sort_by(|a, b| a.seconds.total_cmp(&b.seconds));
        let argoverse = match map.get("argoverse1") {
            None => None,
            Some(Value::Object(av)) => {
                let get = |key: &str| -> Result<Option<f64>, D::Error> {
                    av.get(key)
                        .ok_or_else(|| D::Error::custom(format!("argoverse1: missing {key:?}")))
                        .and_then(|v| num(v, key))
                };
                let miss_threshold = av
                    .get("miss_threshold")
                    .and_then(Value::as_f64)
                    .ok_or_else(|| D::Error::custom("argoverse1: missing \"miss_threshold\""))?;
                let at_k = ks_of(av.keys())
                    .iter()
                    .map(|&k| {
                        Ok(ArgoverseAtK {
                            k,
                            min_ade: get(&format!("minADE_{k}"))?,
                            min_fde: get(&format!("minFDE_{k}"))?,
                            miss_rate: get(&format!("MR_{k}"))?,
                            brier_min_fde: get(&format!("brier-minFDE_{k}"))?,
                        })
                    })
                    .collect::<Result<Vec<_>, D::Error>>()?;
                Some(ArgoverseSummary {
                    miss_threshold,
                    at_k,
                })
            }
            Some(_) => return Err(D::Error::custom("\"argoverse1\" must be an object")),
        };
        Ok(Summary {
            argoverse,
            samples: count("samples")?,
            excluded: count("excluded")?,
            at_k,
            rmse_at_s,
            nll: get("nll")?,
            brier_min_fde: get("brier_minFDE")?,
        })
    }
}

/// The summary of one agent class.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClassSummary {
    /// The class name as given in the input.
    pub class: String,
    /// Its metrics.
    pub summary: Summary,
}

/// Statistics of the most probable mode at one horizon step, over all samples.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StepStats {
    /// The 1-based step.
    pub step: usize,
    /// `step * dt`.
    pub seconds: f64,
    /// Samples whose ground truth is valid at this step.
    pub count: u64,
    /// `sqrt( Σ_i mask_i e²_i / Σ_i mask_i )`.
    pub rmse: Option<f64>,
    /// `Σ_i mask_i e_i / Σ_i mask_i`, the mean L2 error.
    pub mean_l2: Option<f64>,
}

/// A full evaluation: the summary and its breakdowns.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Evaluation {
    /// All samples.
    pub summary: Summary,
    /// Per agent class.
    pub by_class: Vec<ClassSummary>,
    /// Per horizon step (most probable mode).
    pub per_step: Vec<StepStats>,
}
