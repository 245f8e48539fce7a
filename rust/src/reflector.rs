//! Householder reflectors `P = I − τ v vᵀ` (`v₀ = 1`): generating one that maps a
//! vector onto `β e₁` ([`householder`]), and applying one to column-major blocks:
//!
//! ```text
//!   from the left,  one column x:          x ← P x = x − τ (vᵀx) v,
//!   from the right, columns j₀..j₀+len:    M ← M P = M − τ (M v) vᵀ,
//! ```
//!
//! the two updates of the unblocked Householder reductions in [`crate::freq`] (Hessenberg
//! form of `A`) and [`crate::hamiltonian`] (PVL reduction of `H²`), each written once.
//! The bulge chases of [`crate::eig`] and the symplectic URV reduction of [`crate::urv`]
//! generate theirs with [`householder`] and apply them with kernels of their own.

use crate::simd::Simd;

/// Householder reflector `I − τ w wᵀ`, `w = [1; v[1..]]`, mapping `v` to `β e₁`:
/// returns `(β, τ)` and overwrites `v[1..]` with the tail of `w` (`τ = 0`: identity).
pub fn householder(v: &mut [f64]) -> (f64, f64) {
    let alpha = v[0];
    let tail2 = v[1..].iter().map(|x| x * x).sum::<f64>();
    if tail2 == 0.0 {
        return (alpha, 0.0);
    }
    // √(α² + ‖tail‖²) directly (no libm `hypot`: this sits in every bulge-chase step);
    // the tail's sum of squares already bounds the range to |v| < 1e154.
    let beta = -(alpha * alpha + tail2).sqrt().copysign(alpha);
    let tau = (beta - alpha) / beta;
    let scale = 1.0 / (alpha - beta);
    for x in &mut v[1..] {
        *x *= scale;
    }
    (beta, tau)
}

/// [`householder`] of the three entries of a bulge, by value: `(β, τ, [v₂, v₃])` with the
/// same operations, the tail returned in registers (a chase that stores it and reloads the
/// pair as one vector waits on a failed store-to-load forward at every position).
#[inline(always)]
pub fn householder3(v: [f64; 3]) -> (f64, f64, [f64; 2]) {
    let mut w = v;
    let (beta, tau) = householder(&mut w);
    (beta, tau, [w[1], w[2]])
}

/// `x ← (I − τ v vᵀ) x` for one column `x` of the length of `v`.
#[inline(always)]
pub fn reflect_column(x: &mut [f64], v: &[f64], tau: f64) {
    let t = tau * dot(x, v);
    for (xi, vi) in x.iter_mut().zip(v) {
        *xi -= t * vi;
    }
}

/// Lanes of [`dot`]: independent partial sums, so that the additions do not wait on one
/// another (a single running sum is bound by the latency of each addition; eight lanes
/// fill two AVX or four SSE2 registers).
const DOT_LANES: usize = 8;

/// `xᵀv` (equal lengths) in `DOT_LANES` (8) interleaved partial sums, added pairwise at the end.
#[inline(always)]
pub fn dot(x: &[f64], v: &[f64]) -> f64 {
    debug_assert_eq!(x.len(), v.len());
    let mut lanes = [0.0; DOT_LANES];
    let (xs, vs) = (x.chunks_exact(DOT_LANES), v.chunks_exact(DOT_LANES));
    let tail: f64 = xs.remainder().iter().zip(vs.remainder()).map(|(a, b)| a * b).sum();
    for (xc, vc) in xs.zip(vs) {
        for k in 0..DOT_LANES {
            lanes[k] += xc[k] * vc[k];
        }
    }
    let [a, b, c, d, e, f, g, h] = lanes;
    ((a + e) + (b + f)) + ((c + g) + (d + h)) + tail
}

/// `M ← M (I − τ v vᵀ)` on the columns `first..first + v.len()` of the column-major
/// `m` (column `j` at `m[j·stride..]`), rows `0..w.len()`; `w` is scratch for `M v`.
#[inline(always)]
pub fn reflect_columns(m: &mut [f64], stride: usize, first: usize, v: &[f64], tau: f64, w: &mut [f64]) {
    let rows = w.len();
    w.fill(0.0);
    for (i, &vi) in v.iter().enumerate() {
        let column = &m[(first + i) * stride..(first + i) * stride + rows];
        for (wr, x) in w.iter_mut().zip(column) {
            *wr += x * vi;
        }
    }
    for (i, &vi) in v.iter().enumerate() {
        let t = tau * vi;
        let column = &mut m[(first + i) * stride..(first + i) * stride + rows];
        for (x, wr) in column.iter_mut().zip(w.iter()) {
            *x -= t * wr;
        }
    }
}

/// [`reflect_column`] on each column `j` of `cols` of the column-major `m`, the segment
/// `m[j·stride + row0..][..v.len()]`: `x ← x − τ (vᵀx) v`. With [`Avx2Fma`](crate::simd)
/// the sums run in fused multiply-adds over four-lane partial sums, two columns at a time
/// (so the two columns' sums overlap); the portable token takes [`reflect_column`].
#[inline(always)]
pub fn reflect_columns_left<S: Simd>(
    _simd: S,
    m: &mut [f64],
    stride: usize,
    row0: usize,
    cols: std::ops::Range<usize>,
    v: &[f64],
    tau: f64,
) {
    if cols.is_empty() || v.is_empty() {
        return;
    }
    assert!((cols.end - 1) * stride + row0 + v.len() <= m.len(), "shapes");
    #[cfg(target_arch = "x86_64")]
    if S::AVX2_FMA {
        // SAFETY: an `S` with `AVX2_FMA` is made only after the CPU check (crate::simd);
        // every column's segment lies inside `m` (asserted above).
        return unsafe { left_avx2(m, stride, row0, cols, v, tau) };
    }
    for j in cols {
        reflect_column(&mut m[j * stride + row0..j * stride + row0 + v.len()], v, tau);
    }
}

/// [`reflect_columns`] on rows `0..rows` of the columns `first..first + v.len()` of the
/// column-major `m` (column `j` at `m[j·stride..]`): `M ← M − τ (M v) vᵀ`. With
/// [`Avx2Fma`](crate::simd) each block of rows keeps its `M v` in registers (fused
/// multiply-adds, eight independent sums per block) and is updated right after it; the
/// portable token takes [`reflect_columns`] with `w` (`rows` long) as scratch.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub fn reflect_columns_right<S: Simd>(
    _simd: S,
    m: &mut [f64],
    stride: usize,
    first: usize,
    rows: usize,
    v: &[f64],
    tau: f64,
    w: &mut [f64],
) {
    if rows == 0 || v.is_empty() {
        return;
    }
    assert!(rows <= stride && (first + v.len()) * stride <= m.len() && w.len() >= rows, "shapes");
    #[cfg(target_arch = "x86_64")]
    if S::AVX2_FMA {
        // SAFETY: as in `reflect_columns_left`; rows `0..rows` of every column lie in `m`.
        return unsafe { right_avx2(m, stride, first, rows, v, tau) };
    }
    reflect_columns(m, stride, first, v, tau, &mut w[..rows]);
}

/// Horizontal sum of the four lanes of `x`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
fn lane_sum(x: std::arch::x86_64::__m256d) -> f64 {
    use std::arch::x86_64::*;
    let pair = _mm_add_pd(_mm256_castpd256_pd128(x), _mm256_extractf128_pd(x, 1));
    _mm_cvtsd_f64(_mm_add_sd(pair, _mm_unpackhi_pd(pair, pair)))
}

/// `vᵀx` for the segment at `x` (the length of `v`): four-lane fused partial sums in two
/// registers, the leftover entries added in order.
///
/// # Safety
/// AVX2 and FMA; `x` valid for `v.len()` reads.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
unsafe fn dot_avx2(x: *const f64, v: &[f64]) -> f64 {
    use std::arch::x86_64::*;
    let (len, vp) = (v.len(), v.as_ptr());
    let full = len / 4 * 4;
    // SAFETY: every offset is below `len`.
    unsafe {
        let (mut a0, mut a1) = (_mm256_setzero_pd(), _mm256_setzero_pd());
        let mut i = 0;
        while i + 8 <= full {
            a0 = _mm256_fmadd_pd(_mm256_loadu_pd(x.add(i)), _mm256_loadu_pd(vp.add(i)), a0);
            a1 = _mm256_fmadd_pd(_mm256_loadu_pd(x.add(i + 4)), _mm256_loadu_pd(vp.add(i + 4)), a1);
            i += 8;
        }
        if i < full {
            a0 = _mm256_fmadd_pd(_mm256_loadu_pd(x.add(i)), _mm256_loadu_pd(vp.add(i)), a0);
        }
        let mut s = lane_sum(_mm256_add_pd(a0, a1));
        for (i, &vi) in v.iter().enumerate().skip(full) {
            s = (*x.add(i)).mul_add(vi, s);
        }
        s
    }
}

/// `x ← x − t v` for the segment at `x` (the length of `v`), fused.
///
/// # Safety
/// AVX2 and FMA; `x` valid for `v.len()` reads and writes.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
unsafe fn axpy_avx2(x: *mut f64, v: &[f64], t: f64) {
    use std::arch::x86_64::*;
    let (len, vp) = (v.len(), v.as_ptr());
    let full = len / 4 * 4;
    // SAFETY: every offset is below `len`.
    unsafe {
        let nt = _mm256_set1_pd(-t);
        let mut i = 0;
        while i < full {
            _mm256_storeu_pd(x.add(i), _mm256_fmadd_pd(nt, _mm256_loadu_pd(vp.add(i)), _mm256_loadu_pd(x.add(i))));
            i += 4;
        }
        for (i, &vi) in v.iter().enumerate().skip(full) {
            *x.add(i) = (-t).mul_add(vi, *x.add(i));
        }
    }
}

/// [`reflect_columns_left`] with AVX2/FMA, two columns at a time.
///
/// # Safety
/// AVX2 and FMA; every column segment inside `m`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn left_avx2(m: &mut [f64], stride: usize, row0: usize, cols: std::ops::Range<usize>, v: &[f64], tau: f64) {
    let p = m.as_mut_ptr();
    // SAFETY: the caller's bounds.
    unsafe {
        let mut j = cols.start;
        while j + 2 <= cols.end {
            let (x0, x1) = (p.add(j * stride + row0), p.add((j + 1) * stride + row0));
            let (s0, s1) = (dot_avx2(x0, v), dot_avx2(x1, v));
            axpy_avx2(x0, v, tau * s0);
            axpy_avx2(x1, v, tau * s1);
            j += 2;
        }
        if j < cols.end {
            let x = p.add(j * stride + row0);
            axpy_avx2(x, v, tau * dot_avx2(x, v));
        }
    }
}

/// [`reflect_columns_right`] with AVX2/FMA: blocks of 32, 16 and 4 rows ([`right_block`]),
/// the last `rows mod 4` rows by scalar fused loops.
///
/// # Safety
/// AVX2 and FMA; rows `0..rows` of columns `first..first + v.len()` inside `m`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn right_avx2(m: &mut [f64], stride: usize, first: usize, rows: usize, v: &[f64], tau: f64) {
    let p = m.as_mut_ptr().wrapping_add(first * stride);
    // SAFETY: the caller's bounds; each block reads and writes rows r..r + 4R.
    unsafe {
        let mut r = 0;
        while r + 32 <= rows {
            right_block::<8, 1>(p.add(r), stride, v, tau);
            r += 32;
        }
        if r + 16 <= rows {
            right_block::<4, 2>(p.add(r), stride, v, tau);
            r += 16;
        }
        while r + 4 <= rows {
            right_block::<1, 4>(p.add(r), stride, v, tau);
            r += 4;
        }
        for r in r..rows {
            let mut s = 0.0;
            for (i, &vi) in v.iter().enumerate() {
                s = (*p.add(r + i * stride)).mul_add(vi, s);
            }
            for (i, &vi) in v.iter().enumerate() {
                let x = p.add(r + i * stride);
                *x = (-tau * vi).mul_add(s, *x);
            }
        }
    }
}

/// `4R` rows at `p` (column `i` at `p + i·stride`) of `M ← M − τ (M v) vᵀ`: `M v` in `R`
/// registers, accumulated in `K` interleaved sets (column `i` into set `i mod K`) so that
/// `R·K` sums are in flight, then each column updated by one fused multiply-add per register.
///
/// # Safety
/// AVX2 and FMA; rows `0..4R` of columns `0..v.len()` at `p` valid.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
unsafe fn right_block<const R: usize, const K: usize>(p: *mut f64, stride: usize, v: &[f64], tau: f64) {
    use std::arch::x86_64::*;
    // SAFETY: the caller's bounds.
    unsafe {
        let mut acc = [[_mm256_setzero_pd(); R]; K];
        for (i, &vi) in v.iter().enumerate() {
            let (col, vv, set) = (p.add(i * stride), _mm256_set1_pd(vi), i % K);
            for (q, a) in acc[set].iter_mut().enumerate() {
                *a = _mm256_fmadd_pd(_mm256_loadu_pd(col.add(4 * q)), vv, *a);
            }
        }
        let mut w = acc[0];
        for set in &acc[1..] {
            for (wq, &sq) in w.iter_mut().zip(set) {
                *wq = _mm256_add_pd(*wq, sq);
            }
        }
        for (i, &vi) in v.iter().enumerate() {
            let (col, nt) = (p.add(i * stride), _mm256_set1_pd(-tau * vi));
            for (q, &wq) in w.iter().enumerate() {
                _mm256_storeu_pd(col.add(4 * q), _mm256_fmadd_pd(nt, wq, _mm256_loadu_pd(col.add(4 * q))));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::simd::{self, WithSimd};
    use crate::testing::Rng;

    /// Both reflector kernels, with and without AVX2 (every row block of 32, 16 and 4 rows and
    /// the leftover rows; column pairs and a single column; offsets into the columns),
    /// against the plain loops of `reflect_column` / `reflect_columns` on random blocks: equal
    /// to a few ulps of the entries (the fused sums round differently), and the entries
    /// outside the reflected part untouched, bit for bit.
    #[test]
    fn reflector_kernels_match_the_plain_loops() {
        struct Check;
        impl WithSimd for Check {
            type Output = ();
            fn with_simd<S: Simd>(self, simd: S) {
                let mut rng = Rng(41);
                for &(stride, len) in &[(1usize, 1usize), (5, 3), (9, 8), (23, 7), (37, 13), (56, 21), (61, 4)] {
                    let cols = 2 * len + 3;
                    let m0: Vec<f64> = (0..stride * cols).map(|_| rng.normal()).collect();
                    let mut v: Vec<f64> = (0..len).map(|_| rng.normal()).collect();
                    v[0] = 1.0;
                    let tau = 2.0 / v.iter().map(|x| x * x).sum::<f64>();
                    let close = |got: &[f64], want: &[f64], what: &str| {
                        for (g, w) in got.iter().zip(want) {
                            assert!((g - w).abs() <= 1e-13 * (1.0 + w.abs()), "{what}: {g} vs {w}");
                        }
                    };
                    // From the left: columns 1..cols − 1, rows row0..row0 + len.
                    for row0 in [0, stride - len] {
                        let (mut got, mut want) = (m0.clone(), m0.clone());
                        reflect_columns_left(simd, &mut got, stride, row0, 1..cols - 1, &v, tau);
                        for j in 1..cols - 1 {
                            reflect_column(&mut want[j * stride + row0..j * stride + row0 + len], &v, tau);
                        }
                        close(&got, &want, &format!("left, stride {stride}, len {len}"));
                        assert_eq!(got[..stride], m0[..stride], "column 0 untouched");
                    }
                    // From the right: columns 2..2 + len, rows 0..rows.
                    for rows in [stride, stride / 2, stride.saturating_sub(3).max(1)] {
                        let (mut got, mut want) = (m0.clone(), m0.clone());
                        let mut w = vec![0.0; rows];
                        reflect_columns_right(simd, &mut got, stride, 2, rows, &v, tau, &mut w);
                        reflect_columns(&mut want, stride, 2, &v, tau, &mut w);
                        close(&got, &want, &format!("right, stride {stride}, {rows} rows, len {len}"));
                        for j in 2..2 + len {
                            assert_eq!(
                                got[j * stride + rows..(j + 1) * stride],
                                m0[j * stride + rows..(j + 1) * stride]
                            );
                        }
                    }
                }
            }
        }
        simd::dispatch(Check);
        Check.with_simd(simd::Scalar);
    }
}
