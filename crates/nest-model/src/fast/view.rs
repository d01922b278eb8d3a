//! The fast path's bookkeeping that has no layer twin: the batch's tensors as host buffers
//! ([`View`]), the split of work into balanced chunks ([`balanced`]) and the mean over runs of
//! rows ([`run_means`], the masked means of the encoder, the mean readout and ablation C).
//!
//! # Shapes
//! [`View`]: `agents [B, N, t_h, 8]`, `agent_mask [B, N, t_h]`, `agent_valid`,
//! `agent_class [B, N]`, optional `lanes [B, L, P, 4]` with `lane_valid [B, L]`, all
//! row-major. [`run_means`]: `v [R, d]` with runs `starts [runs + 1]` → `[runs, d]`.

use candle_core::{DType, Tensor};
use nest_data::Batch;

use crate::config::NestConfig;
use crate::error::{ModelError, Result};

/// The batch's tensors as host buffers.
pub(super) struct View {
    pub(super) b: usize,
    pub(super) n: usize,
    pub(super) th: usize,
    pub(super) agents: Vec<f32>,
    pub(super) mask: Vec<f32>,
    pub(super) valid: Vec<bool>,
    pub(super) class: Vec<u32>,
    pub(super) lanes: Option<LaneView>,
    pub(super) dt: f64,
}

/// The batch's lanes as host buffers: `points [B, L, P, 4]`, `valid [B, L]`.
pub(super) struct LaneView {
    pub(super) l: usize,
    pub(super) p: usize,
    pub(super) points: Vec<f32>,
    pub(super) valid: Vec<bool>,
}

/// A tensor's elements as f32, row-major.
pub(super) fn host(t: &Tensor) -> Result<Vec<f32>> {
    Ok(t.to_dtype(DType::F32)?.flatten_all()?.to_vec1::<f32>()?)
}

impl View {
    pub(super) fn new(batch: &Batch, cfg: &NestConfig) -> Result<View> {
        let f = crate::encoder::AGENT_FEATURES;
        let (b, n, th, feats) = batch.agents.dims4()?;
        if th != cfg.t_h || feats != f {
            return Err(ModelError::Shape {
                what: "agents",
                expected: format!("[B, N, t_h={}, {f}]", cfg.t_h),
                got: batch.agents.dims().to_vec(),
            });
        }
        if batch.sample_ids.len() != b {
            return Err(ModelError::Shape {
                what: "sample_ids",
                expected: format!("[B = {b}]"),
                got: vec![batch.sample_ids.len()],
            });
        }
        let class = batch
            .agent_class
            .to_dtype(DType::U32)?
            .flatten_all()?
            .to_vec1::<u32>()?;
        let classes = nest_data::AgentClass::ALL.len() as u32;
        if let Some(bad) = class.iter().find(|&&c| c >= classes) {
            return Err(ModelError::Shape {
                what: "agent_class",
                expected: format!("class indices below {classes}"),
                got: vec![*bad as usize],
            });
        }
        let lanes = match (&batch.lanes, &batch.lane_valid) {
            (Some(lanes), Some(valid)) => {
                let (lb, l, p, lf) = lanes.dims4()?;
                if lb != b || lf != nest_data::batch::LANE_FEATURES {
                    return Err(ModelError::Shape {
                        what: "lanes",
                        expected: "[B, L, P, 4]".into(),
                        got: lanes.dims().to_vec(),
                    });
                }
                Some(LaneView {
                    l,
                    p,
                    points: host(lanes)?,
                    valid: host(valid)?.iter().map(|&v| v > 0.5).collect(),
                })
            }
            _ => None,
        };
        Ok(View {
            b,
            n,
            th,
            agents: host(&batch.agents)?,
            mask: host(&batch.agent_mask)?,
            valid: host(&batch.agent_valid)?.iter().map(|&v| v > 0.5).collect(),
            class,
            lanes,
            dt: batch.dt,
        })
    }

    /// Observed steps of agent row `row` (global `b·N + i`).
    pub(super) fn observed(&self, row: usize) -> usize {
        self.mask[row * self.th..(row + 1) * self.th]
            .iter()
            .filter(|&&m| m > 0.5)
            .count()
    }

    /// Valid agents of sample `b`.
    pub(super) fn count(&self, b: usize) -> usize {
        self.valid[b * self.n..(b + 1) * self.n]
            .iter()
            .filter(|&&v| v)
            .count()
    }

    /// The features `[8]` of agent `i` of sample `b` at its last history step.
    pub(super) fn last_step(&self, b: usize, i: usize) -> &[f32] {
        let f = crate::encoder::AGENT_FEATURES;
        let base = ((b * self.n + i) * self.th + self.th.saturating_sub(1)) * f;
        &self.agents[base..base + f]
    }
}

/// Splits `0..weights.len()` into at most `parts` contiguous ranges of about equal total
/// weight, none lighter than `min_weight` unless it is the only one.
pub(super) fn balanced(
    weights: &[usize],
    parts: usize,
    min_weight: usize,
) -> Vec<std::ops::Range<usize>> {
    let total: usize = weights.iter().sum();
    let parts = parts.min(total / min_weight.max(1)).max(1);
    if weights.is_empty() {
        return Vec::new();
    }
    let mut out = Vec::with_capacity(parts);
    let (mut start, mut acc) = (0, 0);
    for (i, &w) in weights.iter().enumerate() {
        acc += w;
        let target = total * (out.len() + 1) / parts;
        if acc >= target && out.len() + 1 < parts {
            out.push(start..i + 1);
            start = i + 1;
        }
    }
    out.push(start..weights.len());
    out.retain(|r| !r.is_empty());
    out
}

/// The mean of each run `starts[k]..starts[k + 1]` of the rows of `v [R, d]`, `[runs, d]`
/// (zeros for an empty run).
pub(super) fn run_means(v: &[f32], starts: &[usize], d: usize) -> Vec<f32> {
    let runs = starts.len().saturating_sub(1);
    let mut out = vec![0f32; runs * d];
    for (k, w) in starts.windows(2).enumerate() {
        let (o, len) = (w[0], w[1] - w[0]);
        let dst = &mut out[k * d..(k + 1) * d];
        for r in o..o + len {
            for (acc, x) in dst.iter_mut().zip(&v[r * d..(r + 1) * d]) {
                *acc += x;
            }
        }
        let count = (len as f32).max(1.0);
        for acc in dst.iter_mut() {
            *acc /= count;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn balanced_ranges_cover_everything_in_order() {
        let w = [5, 1, 1, 1, 5, 1, 1, 1];
        let r = balanced(&w, 2, 1);
        assert_eq!(r, vec![0..4, 4..8]);
        assert_eq!(balanced(&w, 2, 100), vec![0..8]);
        assert_eq!(balanced(&[3], 4, 1), vec![0..1]);
        let r = balanced(&[1; 10], 3, 1);
        assert_eq!(r.first().map(|r| r.start), Some(0));
        assert_eq!(r.last().map(|r| r.end), Some(10));
        assert!(r.windows(2).all(|p| p[0].end == p[1].start));
    }
}
