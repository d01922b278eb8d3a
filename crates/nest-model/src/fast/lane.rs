//! Fast twin of [`crate::lane`]: the VectorNet-style lane encoder on the valid lanes of a
//! chunk of samples, all their points batched into one product per layer.
//!
//! # Shapes
//! [`Lanes::encode`]: the lanes of a [`LaneView`] `[B, L, P, 4]` → `F_l [lanes, d]` of the
//! chunk's valid lanes and each sample's run of them, `starts [Bc + 1]`.

use super::linear::{Dense, relu};
use super::norm::Norm;
use super::view::LaneView;
use crate::error::Result;
use crate::lane::LaneEncoder;

/// One subgraph layer: `relu(norm(linear(x)))`.
#[derive(Debug, Clone)]
struct LaneLayer {
    linear: Dense,
    norm: Norm,
}

/// The lane encoder, as [`LaneEncoder`].
#[derive(Debug, Clone)]
pub(super) struct Lanes {
    layers: Vec<LaneLayer>,
}

impl Lanes {
    /// The weights of a candle [`LaneEncoder`].
    pub(super) fn new(encoder: &LaneEncoder) -> Result<Lanes> {
        let layers = encoder
            .layers()
            .map(|(linear, norm)| {
                Ok(LaneLayer {
                    linear: Dense::from_linear(linear)?,
                    norm: Norm::new(norm)?,
                })
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(Lanes { layers })
    }

    /// `F_l [lanes, d]` of the valid lanes of `samples`, and each sample's run of rows of it.
    pub(super) fn encode(&self, lanes: &LaneView, samples: &[usize]) -> (Vec<f32>, Vec<usize>) {
        let layers = &self.layers;
        let (l, p) = (lanes.l, lanes.p);
        let lf = nest_data::batch::LANE_FEATURES;
        let bc = samples.len();
        let mut starts = Vec::with_capacity(bc + 1);
        let mut x = Vec::new();
        let mut count = 0;
        for &b in samples {
            starts.push(count);
            for li in 0..l {
                if lanes.valid[b * l + li] {
                    let o = (b * l + li) * p * lf;
                    x.extend_from_slice(&lanes.points[o..o + p * lf]);
                    count += 1;
                }
            }
        }
        starts.push(count);
        let lane_rows = count * p;
        let last = layers.len() - 1;
        let mut width = lf;
        for (i, layer) in layers.iter().enumerate() {
            let mut g = layer.linear.forward(&x[..lane_rows * width], lane_rows);
            layer.norm.apply(&mut g);
            relu(&mut g);
            let w = layer.linear.out;
            if i == last {
                x = g;
                width = w;
            } else {
                let mut next = vec![0f32; lane_rows * 2 * w];
                for lane in 0..count {
                    let mut max = vec![f32::NEG_INFINITY; w];
                    for pt in 0..p {
                        for (m, v) in max
                            .iter_mut()
                            .zip(&g[(lane * p + pt) * w..(lane * p + pt + 1) * w])
                        {
                            *m = m.max(*v);
                        }
                    }
                    for pt in 0..p {
                        let r = lane * p + pt;
                        next[r * 2 * w..r * 2 * w + w].copy_from_slice(&g[r * w..(r + 1) * w]);
                        next[r * 2 * w + w..(r + 1) * 2 * w].copy_from_slice(&max);
                    }
                }
                x = next;
                width = 2 * w;
            }
        }
        // F_l [lanes, d]: max over points.
        let mut fl = vec![f32::NEG_INFINITY; count * width];
        for lane in 0..count {
            for pt in 0..p {
                for (m, v) in fl[lane * width..(lane + 1) * width]
                    .iter_mut()
                    .zip(&x[(lane * p + pt) * width..(lane * p + pt + 1) * width])
                {
                    *m = m.max(*v);
                }
            }
        }
        (fl, starts)
    }
}
