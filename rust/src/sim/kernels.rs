//! The dense kernels of the step loop: row-major matrices with rows zero-padded to whole
//! SIMD blocks, and their products with a vector,
//!
//! ```text
//!   out_i = Σ_j M_ij x_j   (j over the padded row: a whole number of 8-wide blocks),
//! ```
//!
//! eight independent sums per row (fused multiply-adds in the AVX2 instance), or four
//! rows at a time in AVX2/FMA registers.

use crate::simd::Simd;
use faer::MatRef;

/// Width of a SIMD block; every padded row is a multiple of it.
pub(super) const LANES: usize = 8;

pub(super) fn pad(n: usize) -> usize {
    n.div_ceil(LANES) * LANES
}

/// A row-major matrix whose rows are zero-padded to `stride = pad(cols)`.
#[derive(Debug, Clone)]
pub(super) struct Padded {
    pub(super) rows: usize,
    pub(super) stride: usize,
    pub(super) data: Vec<f64>,
}

impl Padded {
    /// `[blocks₀ blocks₁ …]` side by side (all with the same number of rows).
    pub(super) fn hstack(rows: usize, blocks: &[MatRef<'_, f64>]) -> Self {
        let cols: usize = blocks.iter().map(|b| b.ncols()).sum();
        let stride = pad(cols);
        let mut data = vec![0.0; rows * stride];
        let mut offset = 0;
        for b in blocks {
            for i in 0..rows {
                for j in 0..b.ncols() {
                    data[i * stride + offset + j] = b[(i, j)];
                }
            }
            offset += b.ncols();
        }
        Padded { rows, stride, data }
    }

    #[inline(always)]
    pub(super) fn row(&self, i: usize) -> &[f64] {
        &self.data[i * self.stride..(i + 1) * self.stride]
    }
}

/// `a·x` for slices of equal length, a multiple of [`LANES`], with eight independent sums.
#[inline(always)]
pub(super) fn dot<S: Simd>(simd: S, a: &[f64], x: &[f64]) -> f64 {
    let mut acc = [0.0f64; LANES];
    for (ca, cx) in a.chunks_exact(LANES).zip(x.chunks_exact(LANES)) {
        for l in 0..LANES {
            acc[l] = fma(simd, ca[l], cx[l], acc[l]);
        }
    }
    lane_sum(&acc)
}

/// `a·b + c`: one fused multiply-add with an AVX2/FMA token, a product and a sum otherwise.
#[inline(always)]
pub(super) fn fma<S: Simd>(_simd: S, a: f64, b: f64, c: f64) -> f64 {
    if S::AVX2_FMA {
        a.mul_add(b, c)
    } else {
        c + a * b
    }
}

#[inline(always)]
pub(super) fn lane_sum(acc: &[f64; LANES]) -> f64 {
    ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]))
}

/// Rows of `m` applied to `x` (length `m.stride`), into `out[..m.rows]`.
///
/// With an AVX2/FMA token (the step loop under [`crate::simd::dispatch`]) the explicit
/// AVX2 kernel [`avx2::gemv`]; the portable one takes one [`dot`] per row.
#[inline(always)]
pub(super) fn gemv<S: Simd>(simd: S, m: &Padded, x: &[f64], out: &mut [f64]) {
    #[cfg(target_arch = "x86_64")]
    if S::AVX2_FMA {
        // SAFETY: a token with `AVX2_FMA` exists only on a CPU with AVX2 and FMA, inside
        // a function compiled with both (so the kernel's intrinsics inline).
        unsafe { avx2::gemv(simd, m, x, out) };
        return;
    }
    let x = &x[..m.stride];
    for (i, o) in out[..m.rows].iter_mut().enumerate() {
        *o = dot(simd, m.row(i), x);
    }
}

/// Appends `m·x` (its `m.rows` values) to `out`.
#[inline(always)]
pub(super) fn append_gemv<S: Simd>(simd: S, m: &Padded, x: &[f64], out: &mut Vec<f64>) {
    let start = out.len();
    out.resize(start + m.rows, 0.0);
    gemv(simd, m, x, &mut out[start..]);
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use super::{dot, Padded, Simd, LANES};
    use std::arch::x86_64::{
        _mm256_add_pd, _mm256_fmadd_pd, _mm256_hadd_pd, _mm256_loadu_pd, _mm256_permute2f128_pd, _mm256_setzero_pd,
        _mm256_storeu_pd,
    };

    /// `out[i] = m.row(i)·x`: four rows at a time, each with two 4-wide partial sums
    /// (eight independent FMA chains sharing the loads of `x`), reduced and stored
    /// four at a time.
    ///
    /// # Safety
    /// The CPU must support AVX2 and FMA. (Bounds are checked: `x` must hold
    /// `m.stride` values and `out` `m.rows`, else this panics.)
    ///
    /// Always inlined rather than `#[target_feature]`: it is compiled into its only
    /// caller, the step loop under `simd::dispatch` (AVX2 + FMA enabled), so the intrinsics inline
    /// there and the call overhead (a third of the kernel at these sizes) goes away.
    #[inline(always)]
    pub unsafe fn gemv<S: Simd>(simd: S, m: &Padded, x: &[f64], out: &mut [f64]) {
        let stride = m.stride;
        let x = &x[..stride];
        let out = &mut out[..m.rows];
        let full = m.rows / 4 * 4;
        // A counted loop: cheaper here than a `step_by` iterator.
        let mut i = 0;
        while i < full {
            let block = &m.data[i * stride..(i + 4) * stride];
            let (p, xp) = (block.as_ptr(), x.as_ptr());
            let mut acc = [_mm256_setzero_pd(); 8];
            let mut j = 0;
            // SAFETY: j + 8 ≤ stride (a multiple of LANES = 8), so every load stays inside
            // `x` (stride values) and `block` (4·stride values); the store writes out[i..i+4].
            unsafe {
                while j < stride {
                    let x0 = _mm256_loadu_pd(xp.add(j));
                    let x1 = _mm256_loadu_pd(xp.add(j + 4));
                    for r in 0..4 {
                        let row = p.add(r * stride + j);
                        acc[2 * r] = _mm256_fmadd_pd(_mm256_loadu_pd(row), x0, acc[2 * r]);
                        acc[2 * r + 1] = _mm256_fmadd_pd(_mm256_loadu_pd(row.add(4)), x1, acc[2 * r + 1]);
                    }
                    j += LANES;
                }
                let s0 = _mm256_add_pd(acc[0], acc[1]);
                let s1 = _mm256_add_pd(acc[2], acc[3]);
                let s2 = _mm256_add_pd(acc[4], acc[5]);
                let s3 = _mm256_add_pd(acc[6], acc[7]);
                // hadd: [a₀+a₁, b₀+b₁, a₂+a₃, b₂+b₃]; the lane swaps gather row r in lane r.
                let t0 = _mm256_hadd_pd(s0, s1);
                let t1 = _mm256_hadd_pd(s2, s3);
                let lo = _mm256_permute2f128_pd::<0x20>(t0, t1);
                let hi = _mm256_permute2f128_pd::<0x31>(t0, t1);
                _mm256_storeu_pd(out.as_mut_ptr().add(i), _mm256_add_pd(lo, hi));
            }
            i += 4;
        }
        for (i, o) in out.iter_mut().enumerate().skip(full) {
            *o = dot(simd, m.row(i), x);
        }
    }
}

/// `dst.extend_from_slice(src)`, with the common four-value sample (4 voltages, 4
/// sensors, 4 nodes) copied as a fixed-size array: inline moves instead of a `memcpy`
/// call, which costs more than the copy at these lengths.
#[inline(always)]
pub(super) fn append(dst: &mut Vec<f64>, src: &[f64]) {
    match <&[f64; 4]>::try_from(src) {
        Ok(four) => dst.extend_from_slice(four),
        Err(_) => dst.extend_from_slice(src),
    }
}
