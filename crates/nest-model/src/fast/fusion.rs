//! Fast twin of [`crate::fusion`]: `F_c = F_i + Attn(Q = F_i, K = F_l, V = F_l)` per sample
//! over its valid lanes (`F_c = F_i` for a sample without one).
//!
//! # Shapes
//! [`Fusion::fuse`]: `F_i [Bc, d]`, `F_l [lanes, d]` with each sample's run of lanes
//! `starts [Bc + 1]` → `F_c [Bc, d]`.

use super::attention::Attention;
use crate::error::Result;
use crate::fusion::ContextFusion;

/// Context fusion, as [`ContextFusion`].
#[derive(Debug, Clone)]
pub(super) struct Fusion {
    attn: Attention,
}

impl Fusion {
    /// The weights of a candle [`ContextFusion`].
    pub(super) fn new(fusion: &ContextFusion) -> Result<Fusion> {
        Ok(Fusion {
            attn: Attention::new(fusion.attn())?,
        })
    }

    /// `F_c [Bc, d]` of `fi [Bc, d]` and the lanes `fl [lanes, d]` of runs `starts`.
    pub(super) fn fuse(&self, fi: &[f32], fl: &[f32], starts: &[usize]) -> Vec<f32> {
        let attn = &self.attn;
        let d = attn.d;
        let bc = starts.len().saturating_sub(1);
        let count = starts[bc];
        let q = attn.q.forward(fi, bc);
        let kv = attn.kv.forward(fl, count);
        let mut merged = vec![0f32; bc * d];
        attn.attend_per_run(&q, d, 1, &kv, starts, &mut merged, &mut Vec::new());
        let fused = attn.out.forward(&merged, bc);
        let mut fc = fi.to_vec();
        for slot in 0..bc {
            if starts[slot + 1] > starts[slot] {
                for (c, x) in fc[slot * d..(slot + 1) * d]
                    .iter_mut()
                    .zip(&fused[slot * d..(slot + 1) * d])
                {
                    *c += x;
                }
            }
        }
        fc
    }
}
