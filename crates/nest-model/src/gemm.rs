//! Strided matrix products through the `gemm` crate (the kernels of candle's CPU backend),
//! single-threaded: the dense products of the inference fast path ([`crate::fast`]) and of the
//! fused training kernels ([`crate::kernels`]).
//!
//! Paper: none (an implementation detail of every dense layer).
//!
//! This file holds the workspace's only `unsafe` block: the call of `gemm::gemm` in
//! [`gemm_view`], after an assertion that bounds every index it touches (`tests/tidy.rs`
//! checks that no other file has any).
//!
//! # Shapes
//! [`gemm_view`]: `y [m, n] (+)= a [m, k] · b [k, n]`, `y` row-major, `a`, `b` strided.
//! [`gemm_strided`]: `y [rows, n] (+)= x [rows, k] · w [k, n]`, `x` rows of stride `x_rs`.

use ::gemm::Parallelism;

/// A strided matrix operand of [`gemm_view`]: element `(i, j)` is `data[i · rs + j · cs]`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Operand<'a> {
    /// The elements.
    pub data: &'a [f32],
    /// Row stride.
    pub rs: usize,
    /// Column stride.
    pub cs: usize,
}

impl<'a> Operand<'a> {
    /// A row-major matrix of `cols` columns.
    pub fn rows(data: &'a [f32], cols: usize) -> Self {
        Operand {
            data,
            rs: cols,
            cs: 1,
        }
    }

    /// The transpose of a row-major matrix of `cols` columns.
    pub fn transposed(data: &'a [f32], cols: usize) -> Self {
        Operand {
            data,
            rs: 1,
            cs: cols,
        }
    }

    /// Whether every element of an `r × c` matrix lies inside `data`.
    fn holds(&self, r: usize, c: usize) -> bool {
        r == 0 || c == 0 || (r - 1) * self.rs + (c - 1) * self.cs < self.data.len()
    }
}

/// `y [m, n] (+)= a [m, k] · b [k, n]`, `y` row-major, `a` and `b` strided, single-threaded.
/// The workspace's only `unsafe` code: the call of the `gemm` kernel, after an assertion
/// that bounds every index it touches.
#[allow(unsafe_code)]
pub(crate) fn gemm_view(
    m: usize,
    n: usize,
    k: usize,
    a: Operand,
    b: Operand,
    y: &mut [f32],
    acc: bool,
) {
    if m == 0 || n == 0 {
        return;
    }
    assert!(a.holds(m, k) && b.holds(k, n) && y.len() >= m * n);
    if k == 0 {
        if !acc {
            y[..m * n].fill(0.0);
        }
        return;
    }
    // SAFETY: the assertion above bounds every index the product reads and writes: `a` holds
    // an `m × k` matrix of strides `(a.rs, a.cs)`, `b` a `k × n` one, `y` is `[m, n]`
    // row-major, and `y` is a distinct mutable borrow, so it overlaps neither input.
    unsafe {
        ::gemm::gemm(
            m,
            n,
            k,
            y.as_mut_ptr(),
            1,
            n as isize,
            acc,
            a.data.as_ptr(),
            a.cs as isize,
            a.rs as isize,
            b.data.as_ptr(),
            b.cs as isize,
            b.rs as isize,
            1.0,
            1.0,
            false,
            false,
            false,
            Parallelism::None,
        );
    }
}

/// `y [rows, n] (+)= x [rows, k] · w [k, n]`, row-major, with a row stride `x_rs ≥ k` for `x`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn gemm_strided(
    x: &[f32],
    x_rs: usize,
    rows: usize,
    k: usize,
    w: &[f32],
    n: usize,
    y: &mut [f32],
    acc: bool,
) {
    gemm_view(
        rows,
        n,
        k,
        Operand {
            data: x,
            rs: x_rs,
            cs: 1,
        },
        Operand::rows(w, n),
        y,
        acc,
    );
}
