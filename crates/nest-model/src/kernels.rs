//! Fused CPU kernels with their own backward pass, for the fast training step.
//!
//! Paper: none (an implementation detail of `LayerNorm` and the dense layers of every module).
//!
//! candle's autograd records every primitive as a node, and its backward pass accumulates
//! each node's gradient into a fresh zero tensor: a layer norm written from primitives is 14
//! nodes forward and about 30 full-size tensors backward, a dense layer with bias 4 nodes
//! (matrix product, transpose, the rank-1 bias product of [`crate::linear::add_row`], the
//! sum). On the small activations of a training batch that per-node cost, not the
//! arithmetic, is most of a step (docs/design/speed.md, *Training speed*). The
//! kernels here are one node each, as [`candle_core::CustomOp3`] / [`candle_core::CustomOp2`]
//! with a hand-written backward:
//!
//! - [`layer_norm`]: `y = (x − μ) / sqrt(σ² + ε) ⊙ w + b` over the last dimension
//!   (`torch.nn.LayerNorm`); backward `dx = r (g − mean(g) − x̂ · mean(g ⊙ x̂))`, `g = dy ⊙ w`,
//!   `dw = Σ_rows dy ⊙ x̂`, `db = Σ_rows dy`.
//! - [`linear`]: `y = x Wᵀ + b` in one `gemm` call; backward `dx = dy W`, `dW = dyᵀ x`,
//!   `db = Σ_rows dy` (two `gemm` calls and a column sum).
//! - [`linear_relu`]: `relu(x Wᵀ + b)`, the ReLU's gradient gate folded into the backward.
//! - [`self_attention`]: the masked scaled dot-product attention of
//!   [`crate::MultiHeadAttention`] over the fused `[q | k | v]` projection, heads merged:
//!   `a = softmax(q kᵀ / √d_h + (m − 1)·10³⁰)`, `p = a ⊙ m`, `o = p v` per sequence and head;
//!   backward `dv = pᵀ do`, `ds = a ⊙ (dp ⊙ m − Σ_j a (dp ⊙ m))` with `dp = do vᵀ`,
//!   `dq = ds k / √d_h`, `dk = dsᵀ q / √d_h` (a few hundred sequences of `t_h` = 8 steps:
//!   plain loops, no `gemm`).
//!
//! They compute the same functions as the composed ops but round differently (another
//! summation order), so they run only where asked for: inside [`fused`], on a CPU tensor of
//! dtype f32 ([`usable`]). Elsewhere (evaluation, diagnostics, the reference training step,
//! CUDA, f64) the layers use candle's primitives, and their numbers do not depend on this
//! module. `tests/kernels.rs` checks values and gradients against the composed ops and
//! against central finite differences.
//!
//! # Shapes
//! [`layer_norm`]: `x [R, d]`, `w [d]`, `b [d]` → `[R, d]`. [`linear`]: `x [R, in]`,
//! `W [out, in]`, `b [out]` → `[R, out]`. [`self_attention`]: `qkv [B·L, 3d]` (rows
//! sequence-major), key mask `m [B, L]` → `[B·L, d]`.

use std::cell::Cell;

use candle_core::{CpuStorage, CustomOp2, CustomOp3, DType, Layout, Shape, Storage, Tensor, bail};

use crate::gemm::{Operand, gemm_view};

thread_local! {
    static FUSED: Cell<bool> = const { Cell::new(false) };
}

/// Runs `f` with the fused kernels switched on for this thread (restored afterwards, also
/// when `f` returns an error).
pub fn fused<R>(f: impl FnOnce() -> R) -> R {
    struct Restore(bool);
    impl Drop for Restore {
        fn drop(&mut self) {
            FUSED.with(|c| c.set(self.0));
        }
    }
    let _restore = Restore(FUSED.with(|c| c.replace(true)));
    f()
}

/// Whether the layers use the fused kernels for `x`: inside [`fused`], on the CPU, in f32.
pub fn usable(x: &Tensor) -> bool {
    FUSED.with(Cell::get) && x.device().is_cpu() && x.dtype() == DType::F32
}

/// The contiguous f32 elements of a CPU storage under `layout`.
fn slice<'a>(s: &'a CpuStorage, l: &Layout, what: &str) -> candle_core::Result<&'a [f32]> {
    let CpuStorage::F32(v) = s else {
        bail!("{what}: the fused kernels take f32 tensors")
    };
    match l.contiguous_offsets() {
        Some((a, b)) => Ok(&v[a..b]),
        None => bail!("{what}: the fused kernels take contiguous tensors"),
    }
}

/// A contiguous CPU f32 copy-free view of `t`'s elements, passed to `f`.
fn with_data<R>(
    t: &Tensor,
    what: &str,
    f: impl FnOnce(&[f32]) -> candle_core::Result<R>,
) -> candle_core::Result<R> {
    let t = t.contiguous()?;
    let (storage, layout) = t.storage_and_layout();
    match &*storage {
        Storage::Cpu(s) => f(slice(s, layout, what)?),
        _ => bail!("{what}: the fused kernels run on the CPU only"),
    }
}

/// `(rows, width)` of a 2-D layout.
fn dims2(l: &Layout, what: &str) -> candle_core::Result<(usize, usize)> {
    match l.dims() {
        [r, c] => Ok((*r, *c)),
        d => bail!("{what}: expected a 2-D tensor, got shape {d:?}"),
    }
}

/// Per row of `x [R, d]`: the mean and `1 / sqrt(σ² + ε)` (σ² the biased variance).
fn row_stats(x: &[f32], d: usize, eps: f32) -> Vec<(f32, f32)> {
    x.chunks_exact(d)
        .map(|row| {
            let mean = row.iter().sum::<f32>() / d as f32;
            let var = row.iter().map(|v| (v - mean) * (v - mean)).sum::<f32>() / d as f32;
            (mean, 1.0 / (var + eps).sqrt())
        })
        .collect()
}

/// The fused layer norm (see the module docs).
#[derive(Debug, Clone, Copy)]
struct LayerNormOp {
    eps: f32,
}

impl CustomOp3 for LayerNormOp {
    fn name(&self) -> &'static str {
        "nest-layer-norm"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
        s3: &CpuStorage,
        l3: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let (r, d) = dims2(l1, "layer_norm x")?;
        let x = slice(s1, l1, "layer_norm x")?;
        let w = slice(s2, l2, "layer_norm weight")?;
        let b = slice(s3, l3, "layer_norm bias")?;
        if w.len() != d || b.len() != d {
            bail!("layer_norm: weight and bias must have {d} elements");
        }
        let mut y = vec![0f32; r * d];
        for ((row, out), (mean, rstd)) in x
            .chunks_exact(d)
            .zip(y.chunks_exact_mut(d))
            .zip(row_stats(x, d, self.eps))
        {
            for j in 0..d {
                out[j] = (row[j] - mean) * rstd * w[j] + b[j];
            }
        }
        Ok((CpuStorage::F32(y), Shape::from((r, d))))
    }

    fn bwd(
        &self,
        x: &Tensor,
        w: &Tensor,
        _b: &Tensor,
        _res: &Tensor,
        dy: &Tensor,
    ) -> candle_core::Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let (r, d) = x.dims2()?;
        let (dx, dw, db) = with_data(x, "layer_norm x", |x| {
            with_data(w, "layer_norm weight", |w| {
                with_data(dy, "layer_norm gradient", |dy| {
                    let mut dx = vec![0f32; r * d];
                    let mut dw = vec![0f32; d];
                    let mut db = vec![0f32; d];
                    let mut g = vec![0f32; d];
                    let mut xhat = vec![0f32; d];
                    for (((row, gy), out), (mean, rstd)) in x
                        .chunks_exact(d)
                        .zip(dy.chunks_exact(d))
                        .zip(dx.chunks_exact_mut(d))
                        .zip(row_stats(x, d, self.eps))
                    {
                        let (mut mg, mut mgx) = (0f32, 0f32);
                        for j in 0..d {
                            xhat[j] = (row[j] - mean) * rstd;
                            g[j] = gy[j] * w[j];
                            mg += g[j];
                            mgx += g[j] * xhat[j];
                            dw[j] += gy[j] * xhat[j];
                            db[j] += gy[j];
                        }
                        mg /= d as f32;
                        mgx /= d as f32;
                        for j in 0..d {
                            out[j] = rstd * (g[j] - mg - xhat[j] * mgx);
                        }
                    }
                    Ok((dx, dw, db))
                })
            })
        })?;
        let device = x.device();
        Ok((
            Some(Tensor::from_vec(dx, (r, d), device)?),
            Some(Tensor::from_vec(dw, d, device)?),
            Some(Tensor::from_vec(db, d, device)?),
        ))
    }
}

/// `torch.nn.LayerNorm` over the last dimension of `x [R, d]` in one node (see the module
/// docs).
///
/// # Shapes
/// `x [R, d]`, `weight [d]`, `bias [d]` → `[R, d]`.
///
/// # Errors
/// A candle error for a non-CPU or non-f32 tensor or mismatched shapes.
pub fn layer_norm(
    x: &Tensor,
    weight: &Tensor,
    bias: &Tensor,
    eps: f64,
) -> candle_core::Result<Tensor> {
    x.contiguous()?.apply_op3(
        &weight.contiguous()?,
        &bias.contiguous()?,
        LayerNormOp { eps: eps as f32 },
    )
}

/// `y [R, out] = x [R, in] · Wᵀ` for a row-major `W [out, in]`.
fn forward_product(x: &[f32], w: &[f32], r: usize, inp: usize, out: usize) -> Vec<f32> {
    let mut y = vec![0f32; r * out];
    gemm_view(
        r,
        out,
        inp,
        Operand::rows(x, inp),
        Operand::transposed(w, inp),
        &mut y,
        false,
    );
    y
}

/// Shapes of a dense layer's operands: `(R, in, out)`.
fn linear_dims(lx: &Layout, lw: &Layout) -> candle_core::Result<(usize, usize, usize)> {
    let (r, inp) = dims2(lx, "linear x")?;
    let (out, win) = dims2(lw, "linear weight")?;
    if win != inp {
        bail!("linear: x has {inp} columns, the weight [{out}, {win}]");
    }
    Ok((r, inp, out))
}

/// The gradients of `y = x Wᵀ (+ b)`: `dx [R, in]`, `dW [out, in]`, and `db [out]` when
/// `bias`.
fn linear_grads(
    x: &Tensor,
    w: &Tensor,
    dy: &Tensor,
    bias: bool,
) -> candle_core::Result<(Tensor, Tensor, Option<Tensor>)> {
    let (r, inp) = x.dims2()?;
    let out = w.dim(0)?;
    let (dx, dw, db) = with_data(x, "linear x", |x| {
        with_data(w, "linear weight", |w| {
            with_data(dy, "linear gradient", |dy| {
                let mut dx = vec![0f32; r * inp];
                gemm_view(
                    r,
                    inp,
                    out,
                    Operand::rows(dy, out),
                    Operand::rows(w, inp),
                    &mut dx,
                    false,
                );
                let mut dw = vec![0f32; out * inp];
                gemm_view(
                    out,
                    inp,
                    r,
                    Operand::transposed(dy, out),
                    Operand::rows(x, inp),
                    &mut dw,
                    false,
                );
                let db = bias.then(|| {
                    let mut db = vec![0f32; out];
                    for row in dy.chunks_exact(out) {
                        for (s, v) in db.iter_mut().zip(row) {
                            *s += v;
                        }
                    }
                    db
                });
                Ok((dx, dw, db))
            })
        })
    })?;
    let device = x.device();
    Ok((
        Tensor::from_vec(dx, (r, inp), device)?,
        Tensor::from_vec(dw, (out, inp), device)?,
        db.map(|db| Tensor::from_vec(db, out, device)).transpose()?,
    ))
}

/// The fused dense layer with bias, optionally followed by a ReLU.
#[derive(Debug, Clone, Copy)]
struct LinearOp {
    relu: bool,
}

impl CustomOp3 for LinearOp {
    fn name(&self) -> &'static str {
        "nest-linear"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
        s3: &CpuStorage,
        l3: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let (r, inp, out) = linear_dims(l1, l2)?;
        let x = slice(s1, l1, "linear x")?;
        let w = slice(s2, l2, "linear weight")?;
        let b = slice(s3, l3, "linear bias")?;
        if b.len() != out {
            bail!("linear: the bias must have {out} elements, got {}", b.len());
        }
        let mut y = forward_product(x, w, r, inp, out);
        for row in y.chunks_exact_mut(out) {
            for (v, bias) in row.iter_mut().zip(b) {
                *v += bias;
            }
        }
        if self.relu {
            for v in &mut y {
                *v = v.max(0.0);
            }
        }
        Ok((CpuStorage::F32(y), Shape::from((r, out))))
    }

    fn bwd(
        &self,
        x: &Tensor,
        w: &Tensor,
        _b: &Tensor,
        res: &Tensor,
        dy: &Tensor,
    ) -> candle_core::Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let (dx, dw, db) = if self.relu {
            // The ReLU passes the gradient where its output is positive.
            let gated = with_data(res, "linear output", |y| {
                with_data(dy, "linear gradient", |g| {
                    Ok(y.iter()
                        .zip(g)
                        .map(|(y, g)| if *y > 0.0 { *g } else { 0.0 })
                        .collect::<Vec<f32>>())
                })
            })?;
            let gated = Tensor::from_vec(gated, res.dims(), res.device())?;
            linear_grads(x, w, &gated, true)?
        } else {
            linear_grads(x, w, dy, true)?
        };
        Ok((Some(dx), Some(dw), db))
    }
}

/// The fused dense layer without bias.
#[derive(Debug, Clone, Copy)]
struct LinearNoBiasOp;

impl CustomOp2 for LinearNoBiasOp {
    fn name(&self) -> &'static str {
        "nest-linear-no-bias"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let (r, inp, out) = linear_dims(l1, l2)?;
        let x = slice(s1, l1, "linear x")?;
        let w = slice(s2, l2, "linear weight")?;
        Ok((
            CpuStorage::F32(forward_product(x, w, r, inp, out)),
            Shape::from((r, out)),
        ))
    }

    fn bwd(
        &self,
        x: &Tensor,
        w: &Tensor,
        _res: &Tensor,
        dy: &Tensor,
    ) -> candle_core::Result<(Option<Tensor>, Option<Tensor>)> {
        let (dx, dw, _) = linear_grads(x, w, dy, false)?;
        Ok((Some(dx), Some(dw)))
    }
}

/// `y = x Wᵀ + b` (`torch.nn.Linear`) in one node (see the module docs).
///
/// # Shapes
/// `x [R, in]`, `weight [out, in]`, `bias [out]` → `[R, out]`.
///
/// # Errors
/// A candle error for a non-CPU or non-f32 tensor or mismatched shapes.
pub fn linear(x: &Tensor, weight: &Tensor, bias: Option<&Tensor>) -> candle_core::Result<Tensor> {
    let x = x.contiguous()?;
    let w = weight.contiguous()?;
    match bias {
        Some(b) => x.apply_op3(&w, &b.contiguous()?, LinearOp { relu: false }),
        None => x.apply_op2(&w, LinearNoBiasOp),
    }
}

/// `relu(x Wᵀ + b)` in one node: [`linear`] followed by a ReLU, whose backward passes the
/// gradient where the output is positive (candle's `relu` also passes it at exactly 0, a set of
/// measure zero).
///
/// # Shapes
/// As [`linear`].
///
/// # Errors
/// As [`linear`].
pub fn linear_relu(x: &Tensor, weight: &Tensor, bias: &Tensor) -> candle_core::Result<Tensor> {
    x.contiguous()?.apply_op3(
        &weight.contiguous()?,
        &bias.contiguous()?,
        LinearOp { relu: true },
    )
}

/// Masked multi-head self-attention over a fused `[q | k | v]` projection (see the module
/// docs).
#[derive(Debug, Clone, Copy)]
struct AttentionOp {
    seqs: usize,
    len: usize,
    heads: usize,
    head_dim: usize,
}

/// The additive mask penalty of [`crate::MultiHeadAttention`].
const MASK_PENALTY: f32 = 1e30;

impl AttentionOp {
    fn width(&self) -> usize {
        self.heads * self.head_dim
    }

    /// The softmax weights `a [L, L]` of sequence `s`, head `h` (before the `⊙ m`).
    fn weights(&self, qkv: &[f32], mask: &[f32], s: usize, h: usize, a: &mut [f32]) {
        let (l, dh, d) = (self.len, self.head_dim, self.width());
        let scale = 1.0 / (dh as f32).sqrt();
        let row = |i: usize, part: usize| {
            let at = (s * l + i) * 3 * d + part * d + h * dh;
            &qkv[at..at + dh]
        };
        let m = &mask[s * l..(s + 1) * l];
        for i in 0..l {
            let q = row(i, 0);
            let out = &mut a[i * l..(i + 1) * l];
            for (j, o) in out.iter_mut().enumerate() {
                let k = row(j, 1);
                let dot: f32 = q.iter().zip(k).map(|(x, y)| x * scale * y).sum();
                *o = dot + (m[j] - 1.0) * MASK_PENALTY;
            }
            let max = out.iter().copied().fold(f32::NEG_INFINITY, f32::max);
            let mut sum = 0f32;
            for o in out.iter_mut() {
                *o = (*o - max).exp();
                sum += *o;
            }
            for o in out.iter_mut() {
                *o /= sum;
            }
        }
    }

    fn check(&self, lq: &Layout, lm: &Layout) -> candle_core::Result<()> {
        let (r, w) = dims2(lq, "attention qkv")?;
        let (b, l) = dims2(lm, "attention mask")?;
        if r != self.seqs * self.len || w != 3 * self.width() || (b, l) != (self.seqs, self.len) {
            bail!(
                "attention: qkv [{r}, {w}] and mask [{b}, {l}] do not fit {} sequences of {} \
                 steps, {} heads of {}",
                self.seqs,
                self.len,
                self.heads,
                self.head_dim
            );
        }
        Ok(())
    }
}

impl CustomOp2 for AttentionOp {
    fn name(&self) -> &'static str {
        "nest-self-attention"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        self.check(l1, l2)?;
        let qkv = slice(s1, l1, "attention qkv")?;
        let mask = slice(s2, l2, "attention mask")?;
        let (l, dh, d) = (self.len, self.head_dim, self.width());
        let mut out = vec![0f32; self.seqs * l * d];
        let mut a = vec![0f32; l * l];
        for s in 0..self.seqs {
            let m = &mask[s * l..(s + 1) * l];
            for h in 0..self.heads {
                self.weights(qkv, mask, s, h, &mut a);
                for i in 0..l {
                    let o = (s * l + i) * d + h * dh;
                    for j in 0..l {
                        let p = a[i * l + j] * m[j];
                        if p != 0.0 {
                            let v = (s * l + j) * 3 * d + 2 * d + h * dh;
                            for c in 0..dh {
                                out[o + c] += p * qkv[v + c];
                            }
                        }
                    }
                }
            }
        }
        Ok((CpuStorage::F32(out), Shape::from((self.seqs * l, d))))
    }

    fn bwd(
        &self,
        qkv: &Tensor,
        mask: &Tensor,
        _res: &Tensor,
        dout: &Tensor,
    ) -> candle_core::Result<(Option<Tensor>, Option<Tensor>)> {
        let (l, dh, d) = (self.len, self.head_dim, self.width());
        let scale = 1.0 / (dh as f32).sqrt();
        let grad = with_data(qkv, "attention qkv", |qkv| {
            with_data(mask, "attention mask", |mask| {
                with_data(dout, "attention gradient", |dout| {
                    let mut g = vec![0f32; self.seqs * l * 3 * d];
                    let mut a = vec![0f32; l * l];
                    let mut ds = vec![0f32; l * l];
                    for s in 0..self.seqs {
                        let m = &mask[s * l..(s + 1) * l];
                        for h in 0..self.heads {
                            let at =
                                |i: usize, part: usize| (s * l + i) * 3 * d + part * d + h * dh;
                            self.weights(qkv, mask, s, h, &mut a);
                            for i in 0..l {
                                let o = (s * l + i) * d + h * dh;
                                let go = &dout[o..o + dh];
                                // da_ij = (do_i · v_j) m_j; ds = a (da − Σ_j a da).
                                let mut dot = 0f32;
                                for j in 0..l {
                                    let v = at(j, 2);
                                    let dp: f32 =
                                        go.iter().zip(&qkv[v..v + dh]).map(|(x, y)| x * y).sum();
                                    let da = dp * m[j];
                                    ds[i * l + j] = da;
                                    dot += a[i * l + j] * da;
                                    // dv_j += p_ij do_i
                                    let p = a[i * l + j] * m[j];
                                    if p != 0.0 {
                                        for c in 0..dh {
                                            g[v + c] += p * go[c];
                                        }
                                    }
                                }
                                for j in 0..l {
                                    ds[i * l + j] = a[i * l + j] * (ds[i * l + j] - dot);
                                }
                            }
                            for i in 0..l {
                                let q = at(i, 0);
                                for j in 0..l {
                                    let w = ds[i * l + j] * scale;
                                    if w != 0.0 {
                                        let k = at(j, 1);
                                        for c in 0..dh {
                                            g[q + c] += w * qkv[k + c];
                                            g[k + c] += w * qkv[q + c];
                                        }
                                    }
                                }
                            }
                        }
                    }
                    Ok(g)
                })
            })
        })?;
        Ok((
            Some(Tensor::from_vec(
                grad,
                (self.seqs * l, 3 * d),
                qkv.device(),
            )?),
            None,
        ))
    }
}

/// [`crate::MultiHeadAttention`]'s masked self-attention over `qkv = x [W_q | W_k | W_v]ᵀ + b`
/// in one node, heads merged (before the output projection): sequence `s`, step `i`, head `h`
/// gets `Σ_j p_ij v_j` (see the module docs). The mask gets no gradient.
///
/// # Shapes
/// `qkv [B·L, 3d]` (row `s·L + i`), `key_valid [B, L]` (f32, 1 = valid) → `[B·L, d]`.
///
/// # Errors
/// A candle error for a non-CPU or non-f32 tensor or mismatched shapes.
pub fn self_attention(
    qkv: &Tensor,
    key_valid: &Tensor,
    heads: usize,
) -> candle_core::Result<Tensor> {
    let (seqs, len) = key_valid.dims2()?;
    let width = qkv.dim(1)? / 3;
    if heads == 0 || width % heads != 0 {
        bail!("attention: {heads} heads do not divide the width {width}");
    }
    qkv.contiguous()?.apply_op2(
        &key_valid.to_dtype(DType::F32)?.contiguous()?,
        AttentionOp {
            seqs,
            len,
            heads,
            head_dim: width / heads,
        },
    )
}
