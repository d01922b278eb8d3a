//! Fast twin of [`crate::pooling`]: `H` iterations of vertex-to-hyperedge and
//! hyperedge-to-vertex message passing over each sample's memberships, then the readout
//! (evaluation only: no Gumbel noise).
//!
//! # Shapes
//! [`Pooling::pool`]: the chunk's valid agents `v [R, d]` (runs per sample) and memberships →
//! `F_i [Bc, d]` (for [`Readout::TargetRelative`], `V_0` before the readout of
//! `fast/readout.rs`).

use super::mlp::Mlp;
use super::norm::Norm;
use super::view::run_means;
use crate::config::{NestConfig, Readout};
use crate::error::Result;
use crate::pooling::HypergraphPooling;

/// One pooling iteration.
#[derive(Debug, Clone)]
struct PoolLayer {
    lambda: Mlp,
    personality: Mlp,
    intention: Mlp,
    willingness: Mlp,
    vertex: Mlp,
    norm: Option<Norm>,
}

/// Hypergraph pooling, as [`HypergraphPooling`].
#[derive(Debug, Clone)]
pub(super) struct Pooling {
    layers: Vec<PoolLayer>,
}

impl Pooling {
    /// The weights of a candle [`HypergraphPooling`].
    pub(super) fn new(pooling: &HypergraphPooling) -> Result<Pooling> {
        let layers = pooling
            .layers()
            .iter()
            .map(|layer| {
                let [lambda, personality, intention, willingness, vertex] = layer.mlps();
                Ok(PoolLayer {
                    lambda: Mlp::new(lambda)?,
                    personality: Mlp::new(personality)?,
                    intention: Mlp::new(intention)?,
                    willingness: Mlp::new(willingness)?,
                    vertex: Mlp::new(vertex)?,
                    norm: layer.norm().map(Norm::new).transpose()?,
                })
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(Pooling { layers })
    }

    /// Hypergraph pooling of the chunk; returns `F_i [Bc, d]`.
    pub(super) fn pool(
        &self,
        cfg: &NestConfig,
        samples: &[usize],
        starts: &[usize],
        members: &[usize],
        mut v: Vec<f32>,
        entries: &[Vec<(usize, usize)>],
    ) -> Vec<f32> {
        let (d, s, kk) = (cfg.hidden, cfg.hyperedges, cfg.modes);
        let bc = samples.len();
        let rows = members.len();
        let inv_tau = (1.0 / cfg.tau) as f32;
        let mut ia = vec![0f32; bc * s * d];
        let mut agg = vec![0f32; rows * d];
        let mut cat = vec![0f32; rows * 2 * d];
        for layer in &self.layers {
            let score = layer.lambda.forward(&v, rows); // [R, 1]
            ia.fill(0.0);
            for (slot, list) in entries.iter().enumerate() {
                let mut max = vec![f32::NEG_INFINITY; s];
                for &(r, j) in list {
                    max[j] = max[j].max(score[r]);
                }
                let mut denom = vec![0f32; s];
                for &(r, j) in list {
                    denom[j] += (score[r] - max[j]).exp();
                }
                for &(r, j) in list {
                    let lambda = (score[r] - max[j]).exp() / denom[j];
                    let dst = &mut ia[(slot * s + j) * d..(slot * s + j + 1) * d];
                    for (a, x) in dst.iter_mut().zip(&v[r * d..(r + 1) * d]) {
                        *a += lambda * x;
                    }
                }
            }
            let m = bc * s;
            let ip = layer.personality.forward(&ia, m);
            let il = layer.intention.forward(&ia, m);
            let iw = layer.willingness.forward(&ia, m);
            let mut fg = ip;
            for e in 0..m {
                let logits = &il[e * kk..(e + 1) * kk];
                let max = logits
                    .iter()
                    .map(|z| z * inv_tau)
                    .fold(f32::NEG_INFINITY, f32::max);
                let mut sum = 0f32;
                let ex: Vec<f32> = logits
                    .iter()
                    .map(|z| {
                        let x = (z * inv_tau - max).exp();
                        sum += x;
                        x
                    })
                    .collect();
                let g: f32 = ex
                    .iter()
                    .zip(&iw[e * kk..(e + 1) * kk])
                    .map(|(x, w)| (x / sum) * w)
                    .sum();
                for x in &mut fg[e * d..(e + 1) * d] {
                    *x *= g;
                }
            }
            agg.fill(0.0);
            for (slot, list) in entries.iter().enumerate() {
                for &(r, j) in list {
                    let src = &fg[(slot * s + j) * d..(slot * s + j + 1) * d];
                    for (a, x) in agg[r * d..(r + 1) * d].iter_mut().zip(src) {
                        *a += x;
                    }
                }
            }
            for r in 0..rows {
                cat[r * 2 * d..r * 2 * d + d].copy_from_slice(&v[r * d..(r + 1) * d]);
                cat[r * 2 * d + d..(r + 1) * 2 * d].copy_from_slice(&agg[r * d..(r + 1) * d]);
            }
            let update = layer.vertex.forward(&cat, rows);
            match &layer.norm {
                None => v = update,
                Some(norm) => {
                    for (x, u) in v.iter_mut().zip(&update) {
                        *x += u;
                    }
                    norm.apply(&mut v);
                }
            }
        }
        match cfg.readout {
            Readout::Mean => run_means(&v, &starts[..=bc], d),
            Readout::Target | Readout::TargetRelative => {
                let mut fi = vec![0f32; bc * d];
                for slot in 0..bc {
                    let o = starts[slot];
                    if starts[slot + 1] > o && members[o] == 0 {
                        fi[slot * d..(slot + 1) * d].copy_from_slice(&v[o * d..(o + 1) * d]);
                    }
                }
                fi
            }
        }
    }
}
