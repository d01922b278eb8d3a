//! Fast twin of [`crate::readout`]: the relative readout, the target's refined vertex
//! attending over the agents that share a hyperedge with it, keyed by their position and
//! velocity relative to it.
//!
//! # Shapes
//! [`Relative::apply`]: `V_0` in `fi [Bc, d]`, the chunk's `F_a` rows `v0 [R, d]` and
//! memberships → `F_i [Bc, d]`, in place.

use super::attention::Attention;
use super::mlp::Mlp;
use super::view::View;
use crate::error::Result;
use crate::readout::RelativeReadout;

/// The relative readout, as [`RelativeReadout`].
#[derive(Debug, Clone)]
pub(super) struct Relative {
    attn: Attention,
    geometry: Mlp,
}

impl Relative {
    /// The weights of a candle [`RelativeReadout`].
    pub(super) fn new(readout: &RelativeReadout) -> Result<Relative> {
        Ok(Relative {
            attn: Attention::new(readout.attn())?,
            geometry: Mlp::new(readout.geometry())?,
        })
    }

    /// [`crate::config::Readout::TargetRelative`] on the chunk, in place:
    /// `F_i ← V_0 + MHA(V_0, K, K)` over the target's co-members (rows in agent order),
    /// `K_j = F_a,j + G(r_j)`, as [`RelativeReadout`] computes it. `fi [Bc, d]` holds `V_0` on
    /// entry (zeros for a sample without its target, which is left as it is).
    #[allow(clippy::too_many_arguments)]
    pub(super) fn apply(
        &self,
        view: &View,
        samples: &[usize],
        starts: &[usize],
        members: &[usize],
        v0: &[f32],
        entries: &[Vec<(usize, usize)>],
        fi: &mut [f32],
    ) {
        let (attn, geometry) = (&self.attn, &self.geometry);
        let d = attn.d;
        let scale = crate::readout::RELATIVE_SCALE;
        let mut scores = Vec::new();
        let mut merged = vec![0f32; d];
        for (slot, &b) in samples.iter().enumerate() {
            let o = starts[slot];
            if starts[slot + 1] == o || members[o] != 0 {
                continue;
            }
            let mine: Vec<usize> = entries[slot]
                .iter()
                .filter(|&&(r, _)| r == o)
                .map(|&(_, j)| j)
                .collect();
            let mut co = vec![o];
            for &(r, j) in &entries[slot] {
                if r != o && mine.contains(&j) && !co.contains(&r) {
                    co.push(r);
                }
            }
            co.sort_unstable();
            let cur = |r: usize| &view.last_step(b, members[r])[..4];
            let target = cur(o);
            let mut rel = Vec::with_capacity(co.len() * 4);
            for &r in &co {
                for ((x, t), s) in cur(r).iter().zip(target).zip(&scale) {
                    rel.push((x - t) / s);
                }
            }
            let mut keys = geometry.forward(&rel, co.len());
            for (k, &r) in co.iter().enumerate() {
                for (x, f) in keys[k * d..(k + 1) * d]
                    .iter_mut()
                    .zip(&v0[r * d..(r + 1) * d])
                {
                    *x += f;
                }
            }
            let q = attn.q.forward(&fi[slot * d..(slot + 1) * d], 1);
            let kv = attn.kv.forward(&keys, co.len());
            attn.attend(
                &q,
                d,
                1,
                &kv,
                &kv[d..],
                2 * d,
                co.len(),
                &mut merged,
                &mut scores,
            );
            let read = attn.out.forward(&merged, 1);
            for (x, r) in fi[slot * d..(slot + 1) * d].iter_mut().zip(&read) {
                *x += r;
            }
        }
    }
}
