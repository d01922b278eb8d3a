//! Fast twin of [`crate::attention`]: `torch.nn.MultiheadAttention` on f32 rows, every key
//! valid (callers pass only the valid ones, which gives the masking of
//! [`crate::MultiHeadAttention`]), with the input projections **fused** (`in_proj_weight` as
//! one `d → 3d` product for self-attention, `d → 2d` for the keys of cross-attention).
//!
//! # Shapes
//! [`Attention::attend`]: `q [L_q, d]`, `k`, `v [L_k, d]` (rows of any stride) → `[L_q, d]`,
//! heads merged (before `out_proj`). [`Attention::attend_runs`]: `qkv [R, 3d]` with runs
//! `starts [S + 1]` → `[R, d]`.

use super::linear::Dense;
use super::view::host;
use crate::attention::MultiHeadAttention;
use crate::error::Result;

/// `torch.nn.MultiheadAttention` with the masking of [`crate::MultiHeadAttention`].
#[derive(Debug, Clone)]
pub(super) struct Attention {
    /// Fused `d → 3d` (`q | k | v`) for self-attention.
    pub(super) qkv: Dense,
    /// `d → d` for the query of cross-attention.
    pub(super) q: Dense,
    /// `d → 2d` (`k | v`) for the keys of cross-attention.
    pub(super) kv: Dense,
    /// `out_proj`.
    pub(super) out: Dense,
    /// The width `d`.
    pub(super) d: usize,
    heads: usize,
}

impl Attention {
    /// The weights of a candle [`MultiHeadAttention`].
    pub(super) fn new(mha: &MultiHeadAttention) -> Result<Attention> {
        let d = mha.dim();
        let w = host(mha.in_proj_weight())?;
        let b = host(mha.in_proj_bias())?;
        Ok(Attention {
            qkv: Dense::new(&w, Some(b.clone()), 3 * d, d),
            q: Dense::new(&w[..d * d], Some(b[..d].to_vec()), d, d),
            kv: Dense::new(&w[d * d..], Some(b[d..].to_vec()), 2 * d, d),
            out: Dense::from_linear(mha.out_proj())?,
            d,
            heads: mha.heads(),
        })
    }

    /// Scaled dot-product attention of `lq` queries over `lk` keys, all keys valid (callers
    /// pass only the valid ones), heads merged into `merged [lq, d]` (before `out_proj`).
    /// `q`, `k`, `v` are rows with strides `qs`, `ks`, `vs` (so fused buffers need no copy).
    #[allow(clippy::too_many_arguments)]
    pub(super) fn attend(
        &self,
        q: &[f32],
        qs: usize,
        lq: usize,
        k: &[f32],
        v: &[f32],
        kvs: usize,
        lk: usize,
        merged: &mut [f32],
        scores: &mut Vec<f32>,
    ) {
        let d = self.d;
        let dh = d / self.heads;
        let scale = (1.0 / (dh as f64).sqrt()) as f32;
        // Per head, the keys transposed to `[d_h, L_k]` so that a query's scores accumulate
        // over `c` with all keys in one vector (the same order per score as a plain dot).
        scores.clear();
        scores.resize(lk * (dh + 1) + dh, 0.0);
        let (kt, rest) = scores.split_at_mut(dh * lk);
        let (row, qs_buf) = rest.split_at_mut(lk);
        for h in 0..self.heads {
            let c0 = h * dh;
            for j in 0..lk {
                for c in 0..dh {
                    kt[c * lk + j] = k[j * kvs + c0 + c];
                }
            }
            for i in 0..lq {
                for (qv, &x) in qs_buf.iter_mut().zip(&q[i * qs + c0..i * qs + c0 + dh]) {
                    *qv = x * scale;
                }
                row.fill(0.0);
                for (c, &qc) in qs_buf.iter().enumerate() {
                    for (s, &kv) in row.iter_mut().zip(&kt[c * lk..(c + 1) * lk]) {
                        *s += qc * kv;
                    }
                }
                let max = row.iter().copied().fold(f32::NEG_INFINITY, f32::max);
                let mut sum = 0f32;
                for s in row.iter_mut() {
                    *s = (*s - max).exp();
                    sum += *s;
                }
                let out = &mut merged[i * d + c0..i * d + c0 + dh];
                out.fill(0.0);
                for (j, s) in row.iter().enumerate() {
                    let w = s / sum;
                    let vj = &v[j * kvs + c0..j * kvs + c0 + dh];
                    for (o, x) in out.iter_mut().zip(vj) {
                        *o += w * x;
                    }
                }
            }
        }
    }

    /// Cross-attention per run: the `lq` query rows `q[k · q_step..]` (`q_step = 0`: the same
    /// queries for every run) over the rows `starts[k]..starts[k + 1]` of the fused key
    /// projection `kv [R, 2d]`, heads merged into `merged [runs · lq, d]`; empty runs are left
    /// as they are.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn attend_per_run(
        &self,
        q: &[f32],
        q_step: usize,
        lq: usize,
        kv: &[f32],
        starts: &[usize],
        merged: &mut [f32],
        scores: &mut Vec<f32>,
    ) {
        let d = self.d;
        for (slot, w) in starts.windows(2).enumerate() {
            let (o, len) = (w[0], w[1] - w[0]);
            if len == 0 {
                continue;
            }
            self.attend(
                &q[slot * q_step..],
                d,
                lq,
                &kv[o * 2 * d..],
                &kv[o * 2 * d + d..],
                2 * d,
                len,
                &mut merged[slot * lq * d..(slot + 1) * lq * d],
                scores,
            );
        }
    }

    /// Self-attention within each run `starts[k]..starts[k + 1]` of rows of the fused
    /// projection `qkv [R, 3d]` (each run one sequence, every key valid), heads merged into
    /// `merged [R, d]`; empty runs are left as they are.
    pub(super) fn attend_runs(
        &self,
        qkv: &[f32],
        starts: &[usize],
        merged: &mut [f32],
        scores: &mut Vec<f32>,
    ) {
        let d = self.d;
        for w in starts.windows(2) {
            let (o, len) = (w[0], w[1] - w[0]);
            if len == 0 {
                continue;
            }
            let q = &qkv[o * 3 * d..];
            self.attend(
                q,
                3 * d,
                len,
                &q[d..],
                &q[2 * d..],
                3 * d,
                len,
                &mut merged[o * d..(o + len) * d],
                scores,
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn attention_of_one_key_is_its_value() {
        let d = 4;
        let eye: Vec<f32> = (0..3 * d * d)
            .map(|k| if (k / d) % d == k % d { 1.0 } else { 0.0 })
            .collect();
        let attn = Attention {
            qkv: Dense::new(&eye, None, 3 * d, d),
            q: Dense::new(&eye[..d * d], None, d, d),
            kv: Dense::new(&eye[d * d..], None, 2 * d, d),
            out: Dense::new(&eye[..d * d], None, d, d),
            d,
            heads: 2,
        };
        let (q, k, v) = ([1.0, 2.0, 3.0, 4.0], [0.5; 4], [7.0, -1.0, 2.0, 3.0]);
        let mut merged = vec![0f32; d];
        let mut kv = k.to_vec();
        kv.extend_from_slice(&v);
        attn.attend(
            &q,
            d,
            1,
            &kv,
            &kv[d..],
            2 * d,
            1,
            &mut merged,
            &mut Vec::new(),
        );
        assert_eq!(merged, v.to_vec());
    }
}
