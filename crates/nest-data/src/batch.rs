//! Padded batches of samples as candle tensors.
//!
//! # Shapes
//! With `B` samples, `N` the most agents of any sample in the batch (target included),
//! `L` the most lanes, `P` points per lane, `T_h` / `T_f` history / future steps:
//!
//! | field | shape | dtype | meaning |
//! |---|---|---|---|
//! | `agents` | `[B, N, T_h, 8]` | f32 | `[x, y, vx, vy, ax, ay, sin h, cos h]`, agent 0 the target |
//! | `agent_mask` | `[B, N, T_h]` | f32 | 1 where annotated |
//! | `agent_valid` | `[B, N]` | f32 | 1 for a real agent, 0 for padding |
//! | `agent_class` | `[B, N]` | u32 | [`crate::AgentClass::index`] (0 for padding) |
//! | `lanes` | `[B, L, P, 4]` | f32 | `[x, y, dx, dy]` per point, `(dx, dy)` to the next point |
//! | `lane_valid` | `[B, L]` | f32 | 1 for a real lane |
//! | `future` | `[B, T_f, 2]` | f32 | target future |
//! | `future_mask` | `[B, T_f]` | f32 | 1 where the future is annotated |
//!
//! `lanes` and `lane_valid` are `None` when no sample of the batch has a lane, so a dataset
//! without maps skips the lane branch cleanly.

use std::borrow::Borrow;

use candle_core::{Device, Tensor};

use crate::error::{DataError, Result};
use crate::frame::Frame2;
use crate::sample::{AGENT_FEATURES, Sample};

/// Features per lane point.
pub const LANE_FEATURES: usize = 4;

/// A padded batch (see the module docs for shapes).
#[derive(Debug, Clone)]
pub struct Batch {
    /// `[B, N, T_h, 8]` agent features.
    pub agents: Tensor,
    /// `[B, N, T_h]` per-step annotation mask.
    pub agent_mask: Tensor,
    /// `[B, N]` real-agent mask.
    pub agent_valid: Tensor,
    /// `[B, N]` agent classes.
    pub agent_class: Tensor,
    /// `[B, L, P, 4]` lane points, `None` without lanes.
    pub lanes: Option<Tensor>,
    /// `[B, L]` real-lane mask, `None` without lanes.
    pub lane_valid: Option<Tensor>,
    /// `[B, T_f, 2]` target futures.
    pub future: Tensor,
    /// `[B, T_f]` future mask.
    pub future_mask: Tensor,
    /// The samples' ids, `[B]`.
    pub sample_ids: Vec<String>,
    /// The dataset's ids of each sample's real agents in row order (target first), `[B][n_b]`.
    pub agent_ids: Vec<Vec<String>>,
    /// Each sample's target frame, `[B]`.
    pub transforms: Vec<Frame2>,
    /// Seconds between steps (shared by every sample of the batch).
    pub dt: f64,
}

impl Batch {
    /// Number of samples `B`.
    pub fn len(&self) -> usize {
        self.sample_ids.len()
    }

    /// Whether the batch is empty (never, for a collated batch).
    pub fn is_empty(&self) -> bool {
        self.sample_ids.is_empty()
    }

    /// The batch with every floating-point tensor (`agents`, the masks, `lanes`, `future`)
    /// converted to `dtype`; `agent_class` and the ids are kept. For a model built in another
    /// precision (an f64 reference of an f32 model, for example).
    ///
    /// # Errors
    /// [`DataError::Tensor`] when a conversion fails.
    pub fn to_dtype(&self, dtype: candle_core::DType) -> Result<Batch> {
        let f = |t: &Tensor| t.to_dtype(dtype);
        Ok(Batch {
            agents: f(&self.agents)?,
            agent_mask: f(&self.agent_mask)?,
            agent_valid: f(&self.agent_valid)?,
            lanes: self.lanes.as_ref().map(f).transpose()?,
            lane_valid: self.lane_valid.as_ref().map(f).transpose()?,
            future: f(&self.future)?,
            future_mask: f(&self.future_mask)?,
            ..self.clone()
        })
    }

    /// Pads and stacks `samples` onto `device`: the [`Collated`] buffers of
    /// [`Collated::new`] as tensors.
    ///
    /// # Errors
    /// [`DataError::InvalidConfig`] for an empty slice or samples of different history,
    /// future or lane-point lengths; [`DataError::Tensor`] when the device fails.
    pub fn collate(samples: &[Sample], device: &Device) -> Result<Batch> {
        Collated::new(samples)?.into_batch(device)
    }
}

/// A collated batch as flat row-major buffers before they become tensors: what
/// [`Batch::collate`] puts on a device, and what a caller that hands the buffers to another
/// array library (the Python module's numpy arrays) takes without a copy.
///
/// # Shapes
/// `agents [B, N, T_h, 8]`, `agent_mask [B, N, T_h]`, `agent_valid [B, N]`,
/// `agent_class [B, N]`, `lanes [B, L, P, 4]`, `lane_valid [B, L]`, `future [B, T_f, 2]`,
/// `future_mask [B, T_f]` (see the [module docs](self)); `L = P = 0` without lanes.
#[derive(Debug, Clone, PartialEq)]
pub struct Collated {
    /// `B`.
    pub b: usize,
    /// `N`, the most agents of any sample (at least 1).
    pub n: usize,
    /// `T_h`.
    pub th: usize,
    /// `T_f`.
    pub tf: usize,
    /// `L`, the most lanes of any sample.
    pub l: usize,
    /// `P`, points per lane (0 without lanes).
    pub p: usize,
    /// `[B, N, T_h, 8]`.
    pub agents: Vec<f32>,
    /// `[B, N, T_h]`.
    pub agent_mask: Vec<f32>,
    /// `[B, N]`.
    pub agent_valid: Vec<f32>,
    /// `[B, N]`.
    pub agent_class: Vec<u32>,
    /// `[B, L, P, 4]` (empty without lanes).
    pub lanes: Vec<f32>,
    /// `[B, L]` (empty without lanes).
    pub lane_valid: Vec<f32>,
    /// `[B, T_f, 2]`.
    pub future: Vec<f32>,
    /// `[B, T_f]`.
    pub future_mask: Vec<f32>,
    /// The samples' ids, `[B]`.
    pub sample_ids: Vec<String>,
    /// Each sample's real agents' ids, `[B][n_b]`.
    pub agent_ids: Vec<Vec<String>>,
    /// Each sample's target frame, `[B]`.
    pub transforms: Vec<Frame2>,
    /// Seconds between steps.
    pub dt: f64,
}

impl Collated {
    /// Pads and stacks `samples` (owned, or references into a dataset) into flat buffers.
    ///
    /// # Errors
    /// [`DataError::InvalidConfig`] for an empty slice or samples of different history,
    /// future or lane-point lengths.
    pub fn new<S: Borrow<Sample>>(samples: &[S]) -> Result<Collated> {
        let samples: Vec<&Sample> = samples.iter().map(Borrow::borrow).collect();
        let first = *samples.first().ok_or_else(|| DataError::InvalidConfig {
            what: "batch",
            field: "samples",
            reason: "cannot collate an empty batch".into(),
        })?;
        let th = first.agents.first().map_or(0, |a| a.mask.len());
        let tf = first.future.len();
        let p = samples
            .iter()
            .find_map(|s| s.lanes.first().map(|l| l.points.len()))
            .unwrap_or(0);
        let b = samples.len();
        let n = samples
            .iter()
            .map(|s| s.agents.len())
            .max()
            .unwrap_or(1)
            .max(1);
        let l = samples.iter().map(|s| s.lanes.len()).max().unwrap_or(0);
        let mismatch =
            |sample: &Sample, field: &'static str, reason: String| DataError::InvalidConfig {
                what: "batch",
                field,
                reason: format!("sample {}: {reason}", sample.id),
            };

        let mut agents = vec![0f32; b * n * th * AGENT_FEATURES];
        let mut agent_mask = vec![0f32; b * n * th];
        let mut agent_valid = vec![0f32; b * n];
        let mut agent_class = vec![0u32; b * n];
        let mut lanes = vec![0f32; b * l * p * LANE_FEATURES];
        let mut lane_valid = vec![0f32; b * l];
        let mut future = vec![0f32; b * tf * 2];
        let mut future_mask = vec![0f32; b * tf];
        for (bi, s) in samples.iter().enumerate() {
            if s.agents.is_empty() {
                return Err(mismatch(s, "agents", "no target agent".into()));
            }
            if (s.dt - first.dt).abs() > 1e-12 {
                return Err(mismatch(
                    s,
                    "dt",
                    format!("{} s steps, batch has {} s", s.dt, first.dt),
                ));
            }
            if s.future.len() != tf || s.future_mask.len() != tf {
                return Err(mismatch(
                    s,
                    "future",
                    format!("{} steps, batch has {tf}", s.future.len()),
                ));
            }
            for (ai, a) in s.agents.iter().enumerate() {
                if a.mask.len() != th || a.features.len() != th {
                    return Err(mismatch(
                        s,
                        "agents",
                        format!("{} history steps, batch has {th}", a.mask.len()),
                    ));
                }
                let slot = bi * n + ai;
                agent_valid[slot] = 1.0;
                agent_class[slot] = a.class.index() as u32;
                for t in 0..th {
                    agent_mask[slot * th + t] = if a.mask[t] { 1.0 } else { 0.0 };
                    let o = (slot * th + t) * AGENT_FEATURES;
                    agents[o..o + AGENT_FEATURES].copy_from_slice(&a.features[t]);
                }
            }
            for t in 0..tf {
                future[(bi * tf + t) * 2] = s.future[t][0];
                future[(bi * tf + t) * 2 + 1] = s.future[t][1];
                future_mask[bi * tf + t] = if s.future_mask[t] { 1.0 } else { 0.0 };
            }
            for (li, lane) in s.lanes.iter().enumerate() {
                if lane.points.len() != p {
                    return Err(mismatch(
                        s,
                        "lanes",
                        format!("{} points per lane, batch has {p}", lane.points.len()),
                    ));
                }
                lane_valid[bi * l + li] = 1.0;
                for (k, pt) in lane.points.iter().enumerate() {
                    let next = lane.points.get(k + 1).copied();
                    let prev = k.checked_sub(1).map(|j| lane.points[j]);
                    let dir = match (next, prev) {
                        (Some(nx), _) => [nx[0] - pt[0], nx[1] - pt[1]],
                        (None, Some(pv)) => [pt[0] - pv[0], pt[1] - pv[1]],
                        (None, None) => [0.0, 0.0],
                    };
                    let o = ((bi * l + li) * p + k) * LANE_FEATURES;
                    lanes[o..o + LANE_FEATURES].copy_from_slice(&[pt[0], pt[1], dir[0], dir[1]]);
                }
            }
        }
        let has_lanes = l > 0 && p > 0;
        if !has_lanes {
            lanes.clear();
            lane_valid.clear();
        }
        Ok(Collated {
            b,
            n,
            th,
            tf,
            l: if has_lanes { l } else { 0 },
            p: if has_lanes { p } else { 0 },
            agents,
            agent_mask,
            agent_valid,
            agent_class,
            lanes,
            lane_valid,
            future,
            future_mask,
            sample_ids: samples.iter().map(|s| s.id.clone()).collect(),
            agent_ids: samples
                .iter()
                .map(|s| s.agents.iter().map(|a| a.id.clone()).collect())
                .collect(),
            transforms: samples.iter().map(|s| s.transform).collect(),
            dt: first.dt,
        })
    }

    /// Whether the batch has lanes (`L > 0` and `P > 0`).
    pub fn has_lanes(&self) -> bool {
        self.l > 0 && self.p > 0
    }

    /// The buffers of a tensor batch (read back from its device): the inverse of
    /// [`Collated::into_batch`].
    ///
    /// # Errors
    /// [`DataError::Tensor`] when a tensor cannot be read.
    pub fn from_batch(batch: &Batch) -> Result<Collated> {
        let flat = |t: &Tensor| -> Result<Vec<f32>> { Ok(t.flatten_all()?.to_vec1::<f32>()?) };
        let (b, n, th, _) = batch.agents.dims4()?;
        let tf = batch.future.dim(1)?;
        let (lanes, lane_valid, l, p) = match (&batch.lanes, &batch.lane_valid) {
            (Some(lanes), Some(valid)) => {
                let (_, l, p, _) = lanes.dims4()?;
                (flat(lanes)?, flat(valid)?, l, p)
            }
            _ => (Vec::new(), Vec::new(), 0, 0),
        };
        Ok(Collated {
            b,
            n,
            th,
            tf,
            l,
            p,
            agents: flat(&batch.agents)?,
            agent_mask: flat(&batch.agent_mask)?,
            agent_valid: flat(&batch.agent_valid)?,
            agent_class: batch.agent_class.flatten_all()?.to_vec1::<u32>()?,
            lanes,
            lane_valid,
            future: flat(&batch.future)?,
            future_mask: flat(&batch.future_mask)?,
            sample_ids: batch.sample_ids.clone(),
            agent_ids: batch.agent_ids.clone(),
            transforms: batch.transforms.clone(),
            dt: batch.dt,
        })
    }

    /// The buffers as tensors on `device` (moved, not copied, on the CPU).
    ///
    /// # Errors
    /// [`DataError::Tensor`] when the device fails.
    pub fn into_batch(self, device: &Device) -> Result<Batch> {
        let (b, n, th, tf, l, p) = (self.b, self.n, self.th, self.tf, self.l, self.p);
        let has_lanes = self.has_lanes();
        Ok(Batch {
            agents: Tensor::from_vec(self.agents, (b, n, th, AGENT_FEATURES), device)?,
            agent_mask: Tensor::from_vec(self.agent_mask, (b, n, th), device)?,
            agent_valid: Tensor::from_vec(self.agent_valid, (b, n), device)?,
            agent_class: Tensor::from_vec(self.agent_class, (b, n), device)?,
            lanes: if has_lanes {
                Some(Tensor::from_vec(
                    self.lanes,
                    (b, l, p, LANE_FEATURES),
                    device,
                )?)
            } else {
                None
            },
            lane_valid: if has_lanes {
                Some(Tensor::from_vec(self.lane_valid, (b, l), device)?)
            } else {
                None
            },
            future: Tensor::from_vec(self.future, (b, tf, 2), device)?,
            future_mask: Tensor::from_vec(self.future_mask, (b, tf), device)?,
            sample_ids: self.sample_ids,
            agent_ids: self.agent_ids,
            transforms: self.transforms,
            dt: self.dt,
        })
    }
}
