//! Largest singular value (and its vectors) of small complex matrices, through the
//! Gram matrix:
//!
//! ```text
//!   σ_max(G) = √λ_max(M),   M = GᴴG (p ≥ m) or GGᴴ (p < m),   k = min(p, m),
//!   T = Qᴴ M Q  (real symmetric tridiagonal, Householder),
//!   λ_max(T) by Laguerre's iteration (σ alone) or by implicit QL (with the vectors),
//!   G v = σ u,   ‖u‖ = ‖v‖ = 1.
//! ```
//!
//! Used by the frequency sweeps of [`crate::freq`] and by the H∞ norm and its gradient
//! in [`crate::hinf`].

#![allow(clippy::needless_range_loop)] // index loops mirror the formulas

use crate::balance::{binary_exponent, power_of_two};
use crate::error::Result;
use faer::{c64, MatRef};

/// Largest entry magnitude for which the Gram products of the entries as given can
/// neither overflow nor lose accuracy to underflow (products ≥ 2⁻⁹⁶⁰, sums of up to 2⁶³
/// terms ≤ 2¹⁰²³); outside `[SAFE_MIN, SAFE_MAX]` the entries are first scaled by a power
/// of two.
const SAFE_MAX: f64 = power_of_two(480);
/// See [`SAFE_MAX`].
const SAFE_MIN: f64 = power_of_two(-480);

/// Largest singular value (and optionally its vectors) of small complex matrices.
///
/// With `k = min(p, m)`, the `k × k` Gram matrix `M = GᴴG` (or `GGᴴ`) is reduced to a
/// real symmetric tridiagonal `T = Qᴴ M Q` by Householder reflectors (LAPACK `zhetd2`).
/// For `σ_max` alone, `λ_max(T)` comes from Laguerre's iteration on its characteristic
/// polynomial (`largest_eigenvalue`, a few steps of `O(k)`); with the vectors, every
/// eigenvalue from the implicit QL iteration with Wilkinson shifts (`tql2`, EISPACK), the
/// rotations accumulated into `Q`. The two `σ_max` agree to a few ulps (on 1000 full-order
/// paper loops the norms moved in 4, by at most 3.3e-15; on 1000 order-2 loops in none),
/// and the QL sweep costs five times Laguerre's steps: each of its rotations waits on a
/// square root and a division. Every step is backward stable, so `σ_max = √λ_max(M)` has
/// a relative error of a few ulps (Weyl: the perturbation of `λ_max` is at most
/// `c k ε‖M‖ = c k ε σ_max²`). The vectors satisfy `G v = σ u`. The scratch space is
/// reused across calls.
#[derive(Debug, Clone, Default)]
pub struct TopSingular {
    gram: Vec<c64>,
    q: Vec<c64>,
    /// Diagonal and subdiagonal of the tridiagonal form (`e[k − 1]` is scratch).
    d: Vec<f64>,
    e: Vec<f64>,
    /// Householder scratch (`τ M w`, then the rank-2 update vector).
    work: Vec<c64>,
    /// Left singular vector of the last [`TopSingular::compute`] with `vectors = true`.
    pub u: Vec<c64>,
    /// Right singular vector (`G v = σ u`).
    pub v: Vec<c64>,
}

impl TopSingular {
    /// `σ_max(g)`; with `vectors`, also fills [`Self::u`] and [`Self::v`].
    pub fn compute(&mut self, g: MatRef<'_, c64>, vectors: bool) -> f64 {
        let (p, m) = (g.nrows(), g.ncols());
        let (mut scale, mut nan) = (0.0f64, false);
        for j in 0..m {
            for i in 0..p {
                let z = g[(i, j)];
                scale = scale.max(z.re.abs()).max(z.im.abs());
                nan |= z.re.is_nan() || z.im.is_nan();
            }
        }
        if vectors {
            self.u.clear();
            self.u.resize(p, c64::new(0.0, 0.0));
            self.v.clear();
            self.v.resize(m, c64::new(0.0, 0.0));
        }
        if nan || scale == 0.0 || !scale.is_finite() {
            return if nan {
                f64::NAN
            } else if scale == 0.0 {
                0.0
            } else {
                f64::INFINITY
            };
        }
        let tall = m <= p;
        let k = m.min(p);
        // The entries enter every product times `unit`: 1 inside the safe range, otherwise
        // the power of two (exact) that brings the largest near 1.
        let unit = if (SAFE_MIN..=SAFE_MAX).contains(&scale) { 1.0 } else { power_of_two(-binary_exponent(scale)) };
        let inv = 1.0 / (scale * unit);
        // M = GᴴG (tall) or GGᴴ, of the scaled G, row-major.
        self.gram.clear();
        self.gram.resize(k * k, c64::new(0.0, 0.0));
        for i in 0..k {
            for j in i..k {
                let mut acc = c64::new(0.0, 0.0);
                if tall {
                    for r in 0..p {
                        acc += (g[(r, i)] * unit).conj() * (g[(r, j)] * unit);
                    }
                } else {
                    for c in 0..m {
                        acc += (g[(i, c)] * unit) * (g[(j, c)] * unit).conj();
                    }
                }
                acc *= inv * inv;
                self.gram[i * k + j] = acc;
                self.gram[j * k + i] = acc.conj();
            }
        }
        self.d.clear();
        self.d.resize(k, 0.0);
        self.e.clear();
        self.e.resize(k, 0.0);
        self.work.resize(k, c64::new(0.0, 0.0));
        let q = if vectors {
            self.q.clear();
            self.q.resize(k * k, c64::new(0.0, 0.0));
            for i in 0..k {
                self.q[i * k + i] = c64::new(1.0, 0.0);
            }
            Some(&mut self.q[..])
        } else {
            None
        };
        let (d, e) = (&mut self.d[..], &mut self.e[..]);
        let q = tridiagonalize(k, &mut self.gram, d, e, &mut self.work, q);
        // σ alone: λ_max by Laguerre's iteration; with the vectors (or where Laguerre has not
        // settled), every eigenvalue by QL with the rotations accumulated.
        let lambda = if vectors { None } else { largest_eigenvalue(d, e) };
        let mut top = 0;
        let lambda = match lambda {
            Some(x) => x,
            None => {
                tridiagonal_ql(k, d, e, q);
                for i in 1..k {
                    if d[i] > d[top] {
                        top = i;
                    }
                }
                d[top]
            }
        };
        let sigma_scaled = lambda.max(0.0).sqrt();
        let sigma = sigma_scaled * scale;
        if vectors && sigma_scaled > 0.0 {
            let w = 1.0 / sigma_scaled;
            if tall {
                for i in 0..m {
                    self.v[i] = self.q[i * k + top];
                }
                for r in 0..p {
                    let mut acc = c64::new(0.0, 0.0);
                    for c in 0..m {
                        acc += (g[(r, c)] * unit) * self.v[c];
                    }
                    self.u[r] = acc * (w * inv);
                }
            } else {
                for i in 0..p {
                    self.u[i] = self.q[i * k + top];
                }
                for c in 0..m {
                    let mut acc = c64::new(0.0, 0.0);
                    for r in 0..p {
                        acc += (g[(r, c)] * unit).conj() * self.u[r];
                    }
                    self.v[c] = acc * (w * inv);
                }
            }
        }
        sigma
    }
}

/// Reduces the Hermitian `k × k` matrix `a` (row-major, both triangles; overwritten) to
/// the real tridiagonal `T = Qᴴ A Q` (diagonal `d`, subdiagonal `e[..k − 1]`) by the
/// reflectors `H_j = I − τ w wᴴ` of LAPACK `zhetd2`/`zlarfg`, `Q = H₀ H₁ ⋯ H_{k−2}`;
/// with `q` (the identity on entry, row-major) also forms `Q` in it and returns it.
fn tridiagonalize<'q>(
    k: usize,
    a: &mut [c64],
    d: &mut [f64],
    e: &mut [f64],
    work: &mut [c64],
    mut q: Option<&'q mut [c64]>,
) -> Option<&'q mut [c64]> {
    let zero = c64::new(0.0, 0.0);
    for j in 0..k.saturating_sub(1) {
        let t = j + 1;
        // Column j below the subdiagonal: x = a[t + 1.., j]; w = [1, x / (α − β)].
        let alpha = a[t * k + j];
        let xnorm2: f64 = (t + 1..k).map(|r| a[r * k + j].norm_sqr()).sum();
        d[j] = a[j * k + j].re;
        if xnorm2 == 0.0 && alpha.im == 0.0 {
            e[j] = alpha.re;
            continue;
        }
        let beta = -(alpha.norm_sqr() + xnorm2).sqrt().copysign(alpha.re);
        let tau = c64::new((beta - alpha.re) / beta, -alpha.im / beta);
        let shift = alpha - beta;
        let scale = shift.conj() * (1.0 / shift.norm_sqr());
        a[t * k + j] = c64::new(1.0, 0.0);
        for r in t + 1..k {
            a[r * k + j] *= scale;
        }
        e[j] = beta;
        // p = τ A₂₂ w, then p ← p − ½ τ (pᴴ w) w, then A₂₂ ← A₂₂ − w pᴴ − p wᴴ.
        let w = |r: usize, a: &[c64]| a[r * k + j];
        let mut dot = zero;
        for r in t..k {
            let mut acc = zero;
            for c in t..k {
                acc += a[r * k + c] * w(c, a);
            }
            work[r] = tau * acc;
            dot += work[r].conj() * w(r, a);
        }
        let coef = tau * dot * (-0.5);
        for r in t..k {
            work[r] += coef * w(r, a);
        }
        for r in t..k {
            let (wr, pr) = (w(r, a), work[r]);
            for c in t..k {
                let (wc, pc) = (w(c, a), work[c]);
                a[r * k + c] -= wr * pc.conj() + pr * wc.conj();
            }
        }
        if let Some(q) = q.as_deref_mut() {
            // Q ← Q H_j = Q − τ (Q w) wᴴ on columns t...
            for r in 0..k {
                let mut acc = zero;
                for c in t..k {
                    acc += q[r * k + c] * w(c, a);
                }
                let acc = acc * tau;
                for c in t..k {
                    q[r * k + c] -= acc * w(c, a).conj();
                }
            }
        }
    }
    if k > 0 {
        d[k - 1] = a[(k - 1) * k + k - 1].re;
    }
    q
}

/// Largest eigenvalue of the real symmetric tridiagonal `(d, e[..k − 1])` by Laguerre's
/// iteration on `f(x) = det(T − xI)` from Gershgorin's bound above it; `None` if it has not
/// settled within [`LAGUERRE_STEPS`].
///
/// ```text
///   f = Π qᵢ,  qᵢ = (dᵢ − x) − e²ᵢ₋₁/qᵢ₋₁   (the pivots of T − xI = LDLᵀ),
///   aᵢ = qᵢ'/qᵢ,  bᵢ = qᵢ''/qᵢ:   G = f'/f = Σ aᵢ,  H = −(ln f)'' = Σ (aᵢ² − bᵢ),
///   x ← x − k / (G + √((k − 1)(kH − G²))).
/// ```
///
/// `f` has only real roots, so from above the largest the iterates decrease monotonically
/// to it, cubically for a simple one (Laguerre): a few steps, against a QL sweep of the
/// whole spectrum whose every rotation waits on a square root and a division. (The sign
/// before the root is that of `G`: one the rounding leaves just below the root steps back.)
fn largest_eigenvalue(d: &[f64], e: &[f64]) -> Option<f64> {
    let k = d.len();
    if k == 1 {
        return Some(d[0]);
    }
    let mut x = f64::NEG_INFINITY;
    let mut e2max = 0.0f64;
    for i in 0..k {
        let left = if i > 0 { e[i - 1].abs() } else { 0.0 };
        let right = if i + 1 < k { e[i].abs() } else { 0.0 };
        x = x.max(d[i] + left + right);
        e2max = e2max.max(right * right);
    }
    // LAPACK dstebz's smallest pivot magnitude.
    let pivmin = f64::MIN_POSITIVE * e2max.max(1.0);
    let kf = k as f64;
    for _ in 0..LAGUERRE_STEPS {
        let mut q = d[0] - x;
        if q.abs() < pivmin {
            q = -pivmin;
        }
        let (mut a, mut b) = (-1.0 / q, 0.0);
        let (mut g, mut h) = (a, a * a);
        for i in 1..k {
            let r = e[i - 1] * e[i - 1] / q;
            let (dq, ddq) = (-1.0 + r * a, r * (b - 2.0 * a * a));
            q = (d[i] - x) - r;
            if q.abs() < pivmin {
                q = -pivmin;
            }
            (a, b) = (dq / q, ddq / q);
            g += a;
            h += a * a - b;
        }
        // The root of the larger |denominator|: from above, G > 0 and the step goes down;
        // an iterate that rounding left just below the root has G < 0 and steps back up.
        let spread = ((kf - 1.0) * (kf * h - g * g)).max(0.0).sqrt();
        let step = kf / if g >= 0.0 { g + spread } else { g - spread };
        if !step.is_finite() {
            return Some(x);
        }
        let next = x - step;
        if step.abs() <= 4.0 * f64::EPSILON * x.abs() {
            return Some(next);
        }
        x = next;
    }
    None
}

/// Laguerre steps [`largest_eigenvalue`] takes before it leaves the spectrum to the QL sweep.
const LAGUERRE_STEPS: usize = 12;

/// Eigenvalues (into `d`) of the real symmetric tridiagonal `(d, e[..k − 1])` by the
/// implicit QL iteration with Wilkinson shifts (EISPACK `tql2`); each rotation is also
/// applied to the columns of `q` (row-major `k × k`) when given. `e` is destroyed.
fn tridiagonal_ql(k: usize, d: &mut [f64], e: &mut [f64], mut q: Option<&mut [c64]>) {
    if k == 0 {
        return;
    }
    e[k - 1] = 0.0;
    // Global convergence of the Wilkinson-shifted QL is guaranteed; the cap only bounds
    // the work on pathological rounding.
    let mut budget = 30 * k;
    for l in 0..k {
        loop {
            let mut m = l;
            while m + 1 < k {
                let dd = d[m].abs() + d[m + 1].abs();
                if e[m].abs() <= f64::EPSILON * dd {
                    break;
                }
                m += 1;
            }
            if m == l || budget == 0 {
                break;
            }
            budget -= 1;
            let mut g = (d[l + 1] - d[l]) / (2.0 * e[l]);
            let mut r = (g * g + 1.0).sqrt();
            g = d[m] - d[l] + e[l] / (g + r.copysign(g));
            let (mut s, mut c, mut p) = (1.0, 1.0, 0.0);
            let mut underflow = false;
            for i in (l..m).rev() {
                let f = s * e[i];
                let b = c * e[i];
                r = (f * f + g * g).sqrt();
                e[i + 1] = r;
                if r == 0.0 {
                    // f and g underflowed: deflate here (an absolute change far below ε‖T‖).
                    d[i + 1] -= p;
                    e[m] = 0.0;
                    underflow = true;
                    break;
                }
                s = f / r;
                c = g / r;
                g = d[i + 1] - p;
                r = (d[i] - g) * s + 2.0 * c * b;
                p = s * r;
                d[i + 1] = g + p;
                g = c * r - b;
                if let Some(q) = q.as_deref_mut() {
                    for row in q.chunks_exact_mut(k) {
                        let f = row[i + 1];
                        row[i + 1] = row[i] * s + f * c;
                        row[i] = row[i] * c - f * s;
                    }
                }
            }
            if underflow {
                continue;
            }
            d[l] -= p;
            e[l] = g;
            e[m] = 0.0;
        }
    }
}

/// Largest singular value of a complex matrix (see [`TopSingular`]).
pub fn largest_singular_value(g: MatRef<'_, c64>) -> Result<f64> {
    Ok(TopSingular::default().compute(g, false))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::Rng;
    use faer::Mat;

    /// σ_max and its vectors against faer's SVD: random shapes, a graded matrix (column
    /// scales down to 1e-160) and a repeated top singular value.
    #[test]
    fn top_singular_matches_the_svd() {
        let mut rng = Rng(17);
        let mut cases: Vec<Mat<c64>> = [(1usize, 1usize), (1, 5), (5, 1), (3, 3), (4, 4), (7, 3), (2, 9)]
            .iter()
            .map(|&(p, m)| Mat::from_fn(p, m, |_, _| c64::new(rng.normal(), rng.normal())))
            .collect();
        let scales = [1.0, 1e-8, 1e-160, 0.3];
        cases.push(Mat::from_fn(5, 4, |_, j| c64::new(rng.normal(), rng.normal()) * scales[j]));
        // U diag(2, 2, 1) Vᴴ with unitary U, V from QR of random matrices.
        let q = |rng: &mut Rng| Mat::<c64>::from_fn(3, 3, |_, _| c64::new(rng.normal(), rng.normal())).qr().compute_Q();
        let (u, v) = (q(&mut rng), q(&mut rng));
        let sig = Mat::<c64>::from_fn(3, 3, |i, j| c64::new(if i == j { [2.0, 2.0, 1.0][i] } else { 0.0 }, 0.0));
        cases.push(&u * &sig * v.adjoint());
        let mut top = TopSingular::default();
        for g in &cases {
            let want = g.singular_values().unwrap()[0];
            let got = top.compute(g.as_ref(), true);
            assert!((got - want).abs() <= 1e-14 * want, "{got} vs {want}");
            // G v = σ u with unit vectors.
            let (uu, vv) = (
                Mat::<c64>::from_fn(g.nrows(), 1, |i, _| top.u[i]),
                Mat::<c64>::from_fn(g.ncols(), 1, |i, _| top.v[i]),
            );
            assert!((vv.norm_l2() - 1.0).abs() <= 1e-13);
            assert!((g * &vv - &uu * faer::Scale(c64::new(got, 0.0))).norm_l2() <= 1e-13 * want);
            let alone = top.compute(g.as_ref(), false);
            assert!((alone - got).abs() <= 8.0 * f64::EPSILON * got, "σ alone {alone} vs {got}");
        }
    }

    /// Laguerre's λ_max against the QL sweep's on tridiagonals of orders 1 to 12: random,
    /// graded over 16 decades, with a double and a nearly double top eigenvalue, with zero
    /// couplings (a split matrix) and the Gram matrices of random complex matrices.
    #[test]
    fn laguerre_finds_the_largest_eigenvalue() {
        let mut rng = Rng(29);
        let mut cases: Vec<(Vec<f64>, Vec<f64>)> = Vec::new();
        for k in 1..=12usize {
            let d: Vec<f64> = (0..k).map(|_| rng.normal()).collect();
            let e: Vec<f64> = (0..k).map(|_| rng.normal()).collect();
            cases.push((d.clone(), e.clone()));
            let graded: Vec<f64> = (0..k).map(|i| 10f64.powi(-(16 * i as i32) / k as i32)).collect();
            cases.push((
                d.iter().zip(&graded).map(|(x, g)| x * g).collect(),
                e.iter().zip(&graded).map(|(x, g)| x * g).collect(),
            ));
            // diag(3, 3, 1, …) (a double top) and 3 + 1e-9 beside 3, uncoupled; the pair split.
            let mut double = vec![1.0; k];
            double[0] = 3.0;
            if k > 1 {
                double[k - 1] = 3.0;
            }
            cases.push((double.clone(), vec![0.0; k]));
            double[0] += 1e-9;
            cases.push((double, vec![0.0; k]));
        }
        for trial in 0..40 {
            let (p, m) = (1 + trial % 9, 1 + (trial / 4) % 9);
            let g = Mat::from_fn(p, m, |_, _| c64::new(rng.normal(), rng.normal()));
            let k = p.min(m);
            let gram = if p >= m { g.adjoint() * &g } else { &g * g.adjoint() };
            let mut a: Vec<c64> = (0..k * k).map(|t| gram[(t / k, t % k)]).collect();
            let (mut d, mut e, mut work) = (vec![0.0; k], vec![0.0; k], vec![c64::new(0.0, 0.0); k]);
            tridiagonalize(k, &mut a, &mut d, &mut e, &mut work, None);
            cases.push((d, e));
        }
        for (d, e) in cases {
            let k = d.len();
            let laguerre = largest_eigenvalue(&d, &e).expect("settles");
            let (mut dq, mut eq) = (d.clone(), e.clone());
            tridiagonal_ql(k, &mut dq, &mut eq, None);
            let ql = dq.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let scale = d.iter().chain(&e).fold(0.0f64, |s, x| s.max(x.abs()));
            assert!((laguerre - ql).abs() <= 8.0 * k as f64 * f64::EPSILON * scale, "{d:?} {e:?}: {laguerre} vs {ql}");
        }
    }

    /// σ_max(2ᵏG) = 2ᵏσ_max(G) to rounding, and the same vectors, for `k` from −1040 (entries
    /// near the subnormal floor) to 1020 (near overflow), where the Gram matrix of the
    /// entries as given would overflow or underflow; NaN entries give NaN.
    #[test]
    fn top_singular_value_scales_exactly() {
        use crate::balance::times_power_of_two;
        let times = |z: c64, k: i32| c64::new(times_power_of_two(z.re, k), times_power_of_two(z.im, k));
        let mut rng = Rng(43);
        let mut top = TopSingular::default();
        for &(p, m) in &[(1usize, 1usize), (3, 2), (2, 4), (4, 4)] {
            let g = Mat::from_fn(p, m, |_, _| c64::new(rng.normal(), rng.normal()));
            for k in [-1040, -1000, -600, -481, 481, 600, 1000, 1020] {
                let scaled = Mat::from_fn(p, m, |i, j| times(g[(i, j)], k));
                // Below 2⁻¹⁰²² the entries are rounded to subnormals: the reference is the
                // σ_max of the rounded entries scaled back (exactly) by 2⁻ᵏ.
                let back = Mat::from_fn(p, m, |i, j| times(scaled[(i, j)], -k));
                let base = top.compute(back.as_ref(), true);
                let (u, v) = (top.u.clone(), top.v.clone());
                let got = top.compute(scaled.as_ref(), true);
                let want = times_power_of_two(base, k);
                // (σ_max itself may be subnormal: up to an ulp of the subnormals apart.)
                let ulp = f64::from_bits(1);
                assert!((got - want).abs() <= 1e-14 * want + ulp, "{p}×{m} 2^{k}: {got} vs {want}");
                for (x, y) in top.u.iter().zip(&u).chain(top.v.iter().zip(&v)) {
                    assert!((x - y).norm() <= 1e-13, "{p}×{m} 2^{k}: vectors");
                }
            }
        }
        let mut g = Mat::from_fn(2, 2, |_, _| c64::new(1e300, 0.0));
        g[(1, 0)].im = f64::NAN;
        assert!(top.compute(g.as_ref(), false).is_nan());
    }

    /// The top vectors are singular vectors (`Gᴴu = σ v` as well as `G v = σ u`) on wide,
    /// tall, nearly rank-deficient and widely graded matrices of orders up to 8.
    #[test]
    fn top_vectors_are_singular_vectors() {
        let mut rng = Rng(31);
        let mut top = TopSingular::default();
        for trial in 0..60 {
            let (p, m) = (1 + trial % 8, 1 + (trial / 3) % 8);
            let mut g = Mat::from_fn(p, m, |_, _| c64::new(rng.normal(), rng.normal()));
            match trial % 3 {
                // Nearly rank one: a dominant outer product plus 1e-9 noise.
                1 => {
                    let (x, y): (Vec<c64>, Vec<c64>) = (
                        (0..p).map(|_| c64::new(rng.normal(), rng.normal())).collect(),
                        (0..m).map(|_| c64::new(rng.normal(), rng.normal())).collect(),
                    );
                    g = Mat::from_fn(p, m, |i, j| x[i] * y[j] + g[(i, j)] * 1e-9);
                }
                // Columns graded over 60 decades.
                2 => g = Mat::from_fn(p, m, |i, j| g[(i, j)] * 10f64.powi(-(60 * j as i32) / m as i32)),
                _ => {}
            }
            let want = g.singular_values().unwrap()[0];
            let s = top.compute(g.as_ref(), true);
            assert!((s - want).abs() <= 1e-14 * want, "trial {trial}: {s} vs {want}");
            let (u, v) = (Mat::<c64>::from_fn(p, 1, |i, _| top.u[i]), Mat::<c64>::from_fn(m, 1, |i, _| top.v[i]));
            let sc = faer::Scale(c64::new(s, 0.0));
            assert!((g.adjoint() * &u - &v * sc).norm_l2() <= 1e-12 * s, "trial {trial}");
            assert!((&g * &v - &u * sc).norm_l2() <= 1e-12 * s, "trial {trial}");
            let alone = top.compute(g.as_ref(), false);
            assert!((alone - s).abs() <= 8.0 * f64::EPSILON * s, "trial {trial}: σ alone {alone} vs {s}");
        }
    }
}
