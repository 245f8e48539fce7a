//! The left reflectors of consecutive bulge positions, applied to the columns beyond the
//! bulge's reach in one pass per column:
//!
//! ```text
//!   H(:, j) ← P_{k₀+c−1} ⋯ P_{k₀+1} P_{k₀} H(:, j),   j ≥ k₀ + CHAIN + 3,
//! ```
//!
//! `P_k` acting on rows `k..k+3`. A bulge chase applies `P_k` from the left to rows
//! `k..k+3` of every column `k..=i` of the active window; the chase itself only reads and
//! writes the columns next to the bulge (the bulge column, and `k..k+4` from the right),
//! so a column `j ≥ k₀ + CHAIN + 3` is touched by nothing but these reflectors while the
//! bulge moves from `k₀` through `k₀ + CHAIN − 1`. Its updates can wait and come in one
//! pass: its rows `k₀..k₀+8` loaded once (four columns at a time, transposed into AVX2
//! registers with one row of four columns per register), every pending reflector applied
//! in turn, stored once — instead of one strided load and store of three rows per
//! reflector, each overlapping the last one's store. Each column sees the same operations
//! in the same order as before, so the eigenvalues are bit-identical.

use super::kernels::{apply, Reflector2, Reflector3, REFLECT32_ROWS, REFLECT3_ROWS};
use crate::simd::{Scalar, Simd};

/// Bulge positions whose left reflectors wait for one pass ([`LeftChain`]): six, whose
/// reflectors reach the eight rows `k₀..k₀+8` a pass loads (four left two of them idle: the
/// periodic QR of 214 paper-loop Hamiltonians 401–407 → 391–398 µs, the same eigenvalues).
pub(super) const CHAIN: usize = 6;

/// The left reflectors of at most [`CHAIN`] consecutive bulge positions `k₀, k₀ + 1, …`
/// whose application to the columns from `k₀ + CHAIN + 3` on waits for
/// [`LeftChain::flush`] ([`LeftChain::reflect`] applies each to the columns before them).
pub(super) struct LeftChain<R> {
    k0: usize,
    count: usize,
    items: [R; CHAIN],
}

/// A reflector [`LeftChain`] can hold: the 3×3 one of the bulge, or (periodic QR) the 3×3
/// one followed by a 2×2 one on its last two rows.
pub(super) trait ChainReflector: Copy + Default {
    /// Applies the reflector at rows `k..` to columns `j0..=j1` (its kernel of `simd`).
    fn reflect<S: Simd>(self, simd: S, hs: &mut [f64], n: usize, k: usize, columns: (usize, usize));

    /// Applies `reflectors[q]` at rows `k0 + q..` in turn to each of columns `j0..=j1`
    /// (the scalar kernels).
    fn apply_scalar(hs: &mut [f64], n: usize, k0: usize, (j0, j1): (usize, usize), reflectors: &[Self]) {
        for j in j0..=j1 {
            for (q, &p) in reflectors.iter().enumerate() {
                p.reflect(Scalar, hs, n, k0 + q, (j, j));
            }
        }
    }

    /// The same on the rows `r[q..q + 3]` of four columns, one row per register.
    #[cfg(target_arch = "x86_64")]
    unsafe fn apply_lanes(r: &mut [std::arch::x86_64::__m256d; 8], q: usize, reflector: Self);
}

impl<R: ChainReflector> LeftChain<R> {
    pub(super) fn new() -> Self {
        LeftChain { k0: 0, count: 0, items: [R::default(); CHAIN] }
    }

    /// Applies the reflector of bulge position `k` (the next after the chain's last) from the
    /// left to columns `first..=last` of the column-major `n × n` matrix `hs`: at once to
    /// those before the chain's reach, the rest when the chain is flushed. A full chain is
    /// flushed first.
    pub(super) fn reflect<S: Simd>(
        &mut self,
        simd: S,
        hs: &mut [f64],
        n: usize,
        k: usize,
        (first, last): (usize, usize),
        reflector: R,
    ) {
        if self.count == CHAIN {
            self.flush(simd, hs, n, last);
        }
        if self.count == 0 {
            self.k0 = k;
        }
        debug_assert_eq!(k, self.k0 + self.count, "consecutive positions");
        reflector.reflect(simd, hs, n, k, (first, last.min(self.k0 + CHAIN + 2)));
        self.items[self.count] = reflector;
        self.count += 1;
    }

    /// Applies the waiting reflectors to columns `k₀ + CHAIN + 3..=last` of the column-major
    /// `n × n` matrix `hs`, and empties the chain.
    pub(super) fn flush<S: Simd>(&mut self, _simd: S, hs: &mut [f64], n: usize, last: usize) {
        let (k0, items) = (self.k0, &self.items[..self.count]);
        let first = k0 + CHAIN + 3;
        self.count = 0;
        if items.is_empty() || first > last {
            return;
        }
        // The last reflector acts on rows up to k0 + count + 1 ≤ last.
        assert!(k0 + items.len() < last && last < n && hs.len() == n * n, "chain window");
        #[cfg(target_arch = "x86_64")]
        if S::AVX2_FMA && k0 + 8 <= n {
            // SAFETY: a token with `AVX2_FMA` exists only on a CPU with AVX2; rows
            // `k0..k0 + 8 ≤ n` of columns up to `last < n` lie inside `hs`.
            unsafe { apply_avx2(hs, n, k0, (first, last), items) };
            return;
        }
        R::apply_scalar(hs, n, k0, (first, last), items);
    }
}

impl ChainReflector for Reflector3 {
    fn reflect<S: Simd>(self, simd: S, hs: &mut [f64], n: usize, k: usize, columns: (usize, usize)) {
        apply(simd, &REFLECT3_ROWS, hs, n, k, columns, self);
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn apply_lanes(r: &mut [std::arch::x86_64::__m256d; 8], q: usize, p: Self) {
        reflect3_lanes(r, q, p);
    }
}

impl ChainReflector for (Reflector3, Reflector2) {
    fn reflect<S: Simd>(self, simd: S, hs: &mut [f64], n: usize, k: usize, columns: (usize, usize)) {
        apply(simd, &REFLECT32_ROWS, hs, n, k, columns, self);
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn apply_lanes(r: &mut [std::arch::x86_64::__m256d; 8], q: usize, (z1, (w2, u1)): Self) {
        use std::arch::x86_64::*;
        reflect3_lanes(r, q, z1);
        // The 2×2 reflector on rows q + 1, q + 2, as `reflect32_rows_scalar`.
        let (w, u, v) = (_mm256_set1_pd(w2), _mm256_set1_pd(u1), _mm256_set1_pd(u1 * w2));
        let sum = _mm256_add_pd(r[q + 1], _mm256_mul_pd(w, r[q + 2]));
        r[q + 1] = _mm256_sub_pd(r[q + 1], _mm256_mul_pd(sum, u));
        r[q + 2] = _mm256_sub_pd(r[q + 2], _mm256_mul_pd(sum, v));
    }
}

/// The 3×3 reflector `([v₂, v₃], τ)` on the rows `r[q..q + 3]`, as `reflect3_rows_scalar`:
/// `s = (x₀ + v₂x₁) + v₃x₂`, `x₀ −= s τ`, `x₁ −= s τv₂`, `x₂ −= s τv₃`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
fn reflect3_lanes(r: &mut [std::arch::x86_64::__m256d; 8], q: usize, ([v2, v3], t1): Reflector3) {
    use std::arch::x86_64::*;
    let (v2v, v3v, t1v) = (_mm256_set1_pd(v2), _mm256_set1_pd(v3), _mm256_set1_pd(t1));
    let (t2v, t3v) = (_mm256_set1_pd(t1 * v2), _mm256_set1_pd(t1 * v3));
    let sum = _mm256_add_pd(_mm256_add_pd(r[q], _mm256_mul_pd(v2v, r[q + 1])), _mm256_mul_pd(v3v, r[q + 2]));
    r[q] = _mm256_sub_pd(r[q], _mm256_mul_pd(sum, t1v));
    r[q + 1] = _mm256_sub_pd(r[q + 1], _mm256_mul_pd(sum, t2v));
    r[q + 2] = _mm256_sub_pd(r[q + 2], _mm256_mul_pd(sum, t3v));
}

/// The transpose of four columns of four rows (its own inverse).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
fn transpose4(x: [std::arch::x86_64::__m256d; 4]) -> [std::arch::x86_64::__m256d; 4] {
    use std::arch::x86_64::*;
    let (a, b) = (_mm256_unpacklo_pd(x[0], x[1]), _mm256_unpackhi_pd(x[0], x[1]));
    let (c, d) = (_mm256_unpacklo_pd(x[2], x[3]), _mm256_unpackhi_pd(x[2], x[3]));
    [
        _mm256_permute2f128_pd(a, c, 0x20),
        _mm256_permute2f128_pd(b, d, 0x20),
        _mm256_permute2f128_pd(a, c, 0x31),
        _mm256_permute2f128_pd(b, d, 0x31),
    ]
}

/// [`ChainReflector::apply_scalar`] four columns at a time: rows `k0..k0 + 8` of each
/// loaded, transposed, every reflector applied, transposed back and stored (the rows no
/// reflector touches go back unchanged). The last one to three columns go through the
/// registers beside zero columns (`spare`, on the stack: a select per lane, unrolled; a
/// static buffer behind a loop over the lanes measured 6 % slower), read but never stored:
/// a column's operations do not depend on the other lanes, so it gets the scalar loop's
/// all the same (a scalar pass over those columns cost a tenth of the periodic QR on the
/// paper loop's Hamiltonians).
///
/// # Safety
/// The CPU must support AVX2; rows `k0..k0 + 8` of columns `j0..=j1` lie inside `hs`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn apply_avx2<R: ChainReflector>(
    hs: &mut [f64],
    n: usize,
    k0: usize,
    (j0, j1): (usize, usize),
    reflectors: &[R],
) {
    use std::arch::x86_64::*;
    let p = hs.as_mut_ptr();
    let mut j = j0;
    // SAFETY (whole body): every pointer is `p + r + c·n` with `k0 ≤ r < k0 + 8 ≤ n` and
    // `c ≤ j1 < n`, or one of the eight entries of a `spare` row.
    let spare = [[0.0f64; 8]; 3];
    unsafe {
        while j <= j1 {
            let width = (j1 + 1 - j).min(4);
            let mut at = [p; 4];
            for c in 0..4 {
                at[c] = if c < width { p.add(k0 + (j + c) * n) } else { spare[c - 1].as_ptr().cast_mut() };
            }
            let top = transpose4([
                _mm256_loadu_pd(at[0]),
                _mm256_loadu_pd(at[1]),
                _mm256_loadu_pd(at[2]),
                _mm256_loadu_pd(at[3]),
            ]);
            let bottom = transpose4([
                _mm256_loadu_pd(at[0].add(4)),
                _mm256_loadu_pd(at[1].add(4)),
                _mm256_loadu_pd(at[2].add(4)),
                _mm256_loadu_pd(at[3].add(4)),
            ]);
            let mut r = [top[0], top[1], top[2], top[3], bottom[0], bottom[1], bottom[2], bottom[3]];
            for (q, &reflector) in reflectors.iter().enumerate() {
                R::apply_lanes(&mut r, q, reflector);
            }
            let top = transpose4([r[0], r[1], r[2], r[3]]);
            let bottom = transpose4([r[4], r[5], r[6], r[7]]);
            for c in 0..width {
                _mm256_storeu_pd(at[c], top[c]);
                _mm256_storeu_pd(at[c].add(4), bottom[c]);
            }
            j += width;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::simd::{self, WithSimd};
    use crate::testing::Rng;

    /// Reflecting through a chain and flushing it gives, bit for bit, what applying each
    /// reflector to all its columns in turn gives, with and without AVX2, for chains of every
    /// length up to past two full chains (which flush themselves).
    #[test]
    fn a_chain_is_its_reflectors_in_turn() {
        use crate::eig::kernels::{reflect32_rows_scalar, reflect3_rows_scalar};
        struct Check(usize);
        impl WithSimd for Check {
            type Output = ();
            fn with_simd<S: Simd>(self, simd: S) {
                let n = self.0;
                let mut rng = Rng(7 + n as u64);
                let (k0, last) = (1, n - 1);
                for count in (1..=2 * CHAIN + 1).filter(|&c| k0 + c < last) {
                    let h: Vec<f64> = (0..n * n).map(|_| rng.normal()).collect();
                    let threes: Vec<Reflector3> =
                        (0..count).map(|_| ([rng.normal(), rng.normal()], 1.0 + rng.normal().abs())).collect();
                    let pairs: Vec<(Reflector3, Reflector2)> =
                        threes.iter().map(|&z| (z, (rng.normal(), 1.0 + rng.normal().abs()))).collect();
                    let (mut expected3, mut expected32) = (h.clone(), h.clone());
                    let (mut got3, mut got32) = (h.clone(), h.clone());
                    let (mut chain3, mut chain32) = (LeftChain::new(), LeftChain::new());
                    for q in 0..count {
                        let (k, columns) = (k0 + q, (k0 + q, last));
                        reflect3_rows_scalar(&mut expected3, n, k, columns, threes[q]);
                        reflect32_rows_scalar(&mut expected32, n, k, columns, pairs[q]);
                        chain3.reflect(simd, &mut got3, n, k, columns, threes[q]);
                        chain32.reflect(simd, &mut got32, n, k, columns, pairs[q]);
                    }
                    chain3.flush(simd, &mut got3, n, last);
                    chain32.flush(simd, &mut got32, n, last);
                    assert_eq!(got3, expected3, "n = {n}, {count} reflectors");
                    assert_eq!(got32, expected32, "n = {n}, {count} paired reflectors");
                }
            }
        }
        for n in [9usize, 12, 13, 19, 30] {
            simd::dispatch(Check(n));
            Check(n).with_simd(simd::Scalar);
        }
    }
}
