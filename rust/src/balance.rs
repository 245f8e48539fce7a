//! Diagonal similarity scaling of a state-space model (LAPACK `gebal` / SLICOT `TB01ID` style).
//!
//! For `ẋ = A x + B u, y = C x` and a diagonal `T = diag(t)` with power-of-two entries,
//!
//! ```text
//!   A_b = T⁻¹ A T,   B_b = T⁻¹ B,   C_b = C T,      C_b (sI − A_b)⁻¹ B_b = C (sI − A)⁻¹ B,
//! ```
//!
//! chosen (Parlett–Reinsch iteration) so that for every state `i` the 1-norm of
//! row `i` of `[A_b B_b]` and of column `i` of `[A_b; C_b]` (diagonal of `A_b` excluded)
//! are within a factor of two. Structural models with `‖A‖ ≈ 10¹²` become
//! `‖A_b‖ ≈ ω_max`, which keeps Hessenberg reductions, eigenvalues and
//! Hamiltonian tests accurate. Powers of two make the scaling exact in floating point.

#![allow(clippy::needless_range_loop)] // index loops mirror the formulas

use faer::{Mat, MatRef};

/// `2^k` for `−1022 ≤ k ≤ 1023` (a normal number, exact).
pub const fn power_of_two(k: i32) -> f64 {
    debug_assert!(-1022 <= k && k <= 1023, "a normal power of two");
    f64::from_bits(((1023 + k) as u64) << 52)
}

/// `⌊log₂ x⌋` for finite `x > 0`, clamped to `−1022..=1022` (so that both `2^e` and
/// `2^−e` are [`power_of_two`]s): `x · 2^(−binary_exponent(x))` is near 1, or for
/// subnormal `x` at least `2⁻⁵²`.
pub fn binary_exponent(x: f64) -> i32 {
    (x.log2().floor() as i32).clamp(-1022, 1022)
}

/// `x · 2^k` for any `k`, in factors within the normal range (scaling up is exact until
/// overflow; scaling down rounds once, where the result is subnormal, for `|x| ≥ 2⁻⁹⁰⁰`).
pub fn times_power_of_two(mut x: f64, mut k: i32) -> f64 {
    const STEP: i32 = 1000;
    if k < 0 {
        // The remainder first, so that the value stays normal until the last factors.
        x *= power_of_two(k % STEP);
        k -= k % STEP;
    }
    while k > STEP {
        x *= power_of_two(STEP);
        k -= STEP;
    }
    while k < 0 {
        x *= power_of_two(-STEP);
        k += STEP;
    }
    x * power_of_two(k)
}

/// A balanced model and its scaling `t` (`A_b = T⁻¹ A T`, `B_b = T⁻¹ B`, `C_b = C T`).
#[derive(Debug, Clone)]
pub struct Balanced {
    /// `T⁻¹ A T`.
    pub a: Mat<f64>,
    /// `T⁻¹ B`.
    pub b: Mat<f64>,
    /// `C T`.
    pub c: Mat<f64>,
    /// The diagonal of `T`.
    pub t: Vec<f64>,
}

/// Balances `(A, B, C)` by a diagonal similarity (see the module docs).
///
/// Shapes are the caller's responsibility (`A` n×n, `B` n×m, `C` p×n).
pub fn balance(a: MatRef<'_, f64>, b: MatRef<'_, f64>, c: MatRef<'_, f64>) -> Balanced {
    let n = a.nrows();
    let mut scaling = Scaling::new(a);
    // Column i of C and row i of B scale as t_i and 1/t_i: their sums are taken once.
    let c_sums: Vec<f64> = (0..n).map(|i| (0..c.nrows()).map(|k| c[(k, i)].abs()).sum()).collect();
    let b_sums: Vec<f64> = (0..n).map(|i| (0..b.ncols()).map(|k| b[(i, k)].abs()).sum()).collect();
    for _sweep in 0..MAX_SWEEPS {
        let mut changed = false;
        for i in 0..n {
            let [col, row] = scaling.sums(i, []);
            let (col, row) = (col + scaling.t[i] * c_sums[i], row + scaling.s[i] * b_sums[i]);
            let Some(f) = radix_factor(|f| col * f, |f| row / f, scaling.t[i]) else { continue };
            changed = true;
            scaling.scale(i, f);
        }
        if !changed {
            break;
        }
    }
    let Scaling { a: mut scaled, t, s, .. } = scaling;
    scale_similar(&mut scaled, &s, &t);
    let (ones_m, ones_p) = (vec![1.0; b.ncols()], vec![1.0; c.nrows()]);
    let (mut b, mut c) = (b.to_owned(), c.to_owned());
    scale_similar(&mut b, &s, &ones_m);
    scale_similar(&mut c, &ones_p, &t);
    Balanced { a: scaled, b, c, t }
}

/// Balances the Hamiltonian `[A G; −Q −Aᵀ]` of `(A, B, C)`, `G = BBᵀ`, `Q = CᵀC`, by the
/// symplectic diagonal similarity `diag(T, T⁻¹)`, i.e. the state scaling
/// `A ← T⁻¹AT`, `B ← T⁻¹B`, `C ← CT` (so `G ← T⁻¹GT⁻¹`, `Q ← TQT`), in place — where that
/// shrinks `‖H‖_F` by more than `min_gain`; otherwise the five are left as they are.
/// Returns whether it scaled.
///
/// The criterion is that of [`balance`] on the Hamiltonian's rows and columns: for each
/// state `i`, row `i` of `[A G]` against column `i` of `[A; Q]` (diagonal of `A`
/// excluded). It differs from [`balance`] where the model's realization has large `B`
/// and `C` whose products nearly cancel (a full-order H∞ controller's states in a closed
/// loop): there `‖G‖ ≈ ‖B‖²` and `‖Q‖ ≈ ‖C‖²` dominate `‖H‖` while `‖A‖` does not, and the
/// eigenvalues' error `ε‖H‖` with them. On such a paper loop (72 states) `‖H‖` fell from
/// `1.6·10¹²` to `10⁹`.
pub fn balance_hamiltonian(
    a: &mut Mat<f64>,
    b: &mut Mat<f64>,
    c: &mut Mat<f64>,
    g: &mut Mat<f64>,
    q: &mut Mat<f64>,
    min_gain: f64,
) -> bool {
    let n = a.nrows();
    let before = hamiltonian_norm(a, g, q);
    let mut scaling = Scaling::new(a.as_ref());
    for _sweep in 0..HAMILTONIAN_SWEEPS {
        let mut changed = false;
        for i in 0..n {
            // Row i of [A G] and column i of [A; Q] after scaling state i by f: the
            // off-diagonal parts go as 1/f and f, the diagonals g_ii, q_ii as 1/f², f².
            // G and Q are symmetric: row i of G is its column i. Scaled, g_ki is
            // g_ki s_k s_i and q_ki is q_ki t_k t_i.
            let (t, s) = (&scaling.t, &scaling.s);
            let [col, row, q_col, g_row] = scaling.sums(i, [(q.col_as_slice(i), t), (g.col_as_slice(i), s)]);
            let (col, row) = (col + t[i] * q_col, row + s[i] * g_row);
            let (gd, qd) = (g[(i, i)].abs() * (s[i] * s[i]), q[(i, i)].abs() * (t[i] * t[i]));
            let cc = |f: f64| col * f + qd * f * f;
            let rr = |f: f64| row / f + gd / (f * f);
            let Some(f) = radix_factor(cc, rr, t[i]) else { continue };
            changed = true;
            scaling.scale(i, f);
        }
        if !changed {
            break;
        }
    }
    let Scaling { a: mut a1, t, s, .. } = scaling;
    scale_similar(&mut a1, &s, &t);
    let (mut g1, mut q1) = (g.clone(), q.clone());
    scale_similar(&mut g1, &s, &s);
    scale_similar(&mut q1, &t, &t);
    if hamiltonian_norm(&a1, &g1, &q1) * min_gain >= before {
        return false;
    }
    (*a, *g, *q) = (a1, g1, q1);
    let (ones_m, ones_p) = (vec![1.0; b.ncols()], vec![1.0; c.nrows()]);
    scale_similar(b, &s, &ones_m);
    scale_similar(c, &ones_p, &t);
    true
}

/// `M ← diag(left) M diag(right)` (powers of two: exact).
fn scale_similar(m: &mut Mat<f64>, left: &[f64], right: &[f64]) {
    for (j, &r) in right.iter().enumerate() {
        m.col_as_slice_mut(j).iter_mut().zip(left).for_each(|(x, &l)| *x = *x * l * r);
    }
}

/// The running state scaling of a balancing, `t` and `s = 1/t` (powers of two), over the
/// unscaled `A` and a copy of `Aᵀ` (whose columns are `A`'s rows, contiguous).
///
/// The scaled entries are never stored: `(T⁻¹AT)_ki = a_ki s_k t_i` exactly (products with
/// powers of two are exact), and a sum of such terms scaled by a common power of two is that
/// power times the sum, bit for bit, so the sums below are those of the scaled matrices.
struct Scaling {
    a: Mat<f64>,
    at: Mat<f64>,
    t: Vec<f64>,
    s: Vec<f64>,
}

impl Scaling {
    fn new(a: MatRef<'_, f64>) -> Self {
        let n = a.nrows();
        let a = a.to_owned();
        let mut at = Mat::zeros(n, n);
        for j in 0..n {
            for (i, &x) in a.col_as_slice(j).iter().enumerate() {
                at.col_as_slice_mut(i)[j] = x;
            }
        }
        Self { a, at, t: vec![1.0; n], s: vec![1.0; n] }
    }

    /// State `i` scaled by `f` (a power of two).
    fn scale(&mut self, i: usize, f: f64) {
        self.t[i] *= f;
        self.s[i] = 1.0 / self.t[i];
    }

    /// `[col, row, extra…]`: the off-diagonal 1-norms of column `i` and row `i` of `T⁻¹AT`,
    /// then `Σ_{k≠i} |x_k| w_k` for each `(x, w)` of `extra`, all in one pass: each sum in
    /// [`SUM_LANES`] partial sums (entry `k` into lane `k mod SUM_LANES` of its range),
    /// so that the additions do not wait on one another. The sums only choose the powers
    /// of two of the scaling (by comparisons with margins of 2 and 5 %), which their
    /// rounding does not move.
    fn sums<const E: usize, const N: usize>(&self, i: usize, extra: [(&[f64], &[f64]); E]) -> [f64; N] {
        const { assert!(N == E + 2, "two sums of A and one per extra") };
        let n = self.t.len();
        let (col, row) = (&self.a.col_as_slice(i)[..n], &self.at.col_as_slice(i)[..n]);
        let (t, s) = (&self.t[..n], &self.s[..n]);
        let extra = extra.map(|(x, w)| (&x[..n], &w[..n]));
        let mut lanes = [[0.0; SUM_LANES]; N];
        for range in [0..i, i + 1..n] {
            let mut k = range.start;
            while k + SUM_LANES <= range.end {
                for l in 0..SUM_LANES {
                    lanes[0][l] += col[k + l].abs() * s[k + l];
                    lanes[1][l] += row[k + l].abs() * t[k + l];
                    for e in 0..E {
                        lanes[e + 2][l] += extra[e].0[k + l].abs() * extra[e].1[k + l];
                    }
                }
                k += SUM_LANES;
            }
            for k in k..range.end {
                lanes[0][0] += col[k].abs() * s[k];
                lanes[1][0] += row[k].abs() * t[k];
                for e in 0..E {
                    lanes[e + 2][0] += extra[e].0[k].abs() * extra[e].1[k];
                }
            }
        }
        let mut sums = lanes.map(|l| l.iter().sum::<f64>());
        sums[0] *= self.t[i];
        sums[1] *= self.s[i];
        sums
    }
}

/// Partial sums of [`Scaling::sums`].
const SUM_LANES: usize = 4;

/// Sweeps of [`balance_hamiltonian`] at most: each one costs `O(n²)`, and a few bring `‖H‖`
/// near its balanced size (scaling state `i` also moves the other rows' `g_ki`, `q_ki`, so
/// the iteration need not settle exactly).
const HAMILTONIAN_SWEEPS: usize = 20;

/// Sweeps of the Parlett–Reinsch iteration at most (it stops when no scaling changes).
const MAX_SWEEPS: usize = 200;

/// `‖[A G; −Q −Aᵀ]‖_F`.
fn hamiltonian_norm(a: &Mat<f64>, g: &Mat<f64>, q: &Mat<f64>) -> f64 {
    (2.0 * a.squared_norm_l2() + g.squared_norm_l2() + q.squared_norm_l2()).sqrt()
}

/// The power of two `f` that brings a state's column norm `col(f)` and row norm `row(f)`
/// (after scaling it by `f`: `col · f` and `row / f` for [`balance`]) within a factor of two,
/// or `None` where that would not shrink their sum by 5 % (or a norm is zero); the
/// accumulated scale `t · f` stays within `10^±150`.
fn radix_factor(col: impl Fn(f64) -> f64, row: impl Fn(f64) -> f64, t: f64) -> Option<f64> {
    const RADIX: f64 = 2.0;
    const FACTOR: f64 = 0.95;
    const T_MAX: f64 = 1e150;
    const T_MIN: f64 = 1e-150;
    if col(1.0) == 0.0 || row(1.0) == 0.0 {
        return None;
    }
    let mut f = 1.0;
    while col(f) < row(f) / RADIX && t * f < T_MAX {
        f *= RADIX;
    }
    while col(f) / RADIX >= row(f) && t * f > T_MIN {
        f /= RADIX;
    }
    (col(f) + row(f) < FACTOR * (col(1.0) + row(1.0))).then_some(f)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn balancing_is_an_exact_similarity_and_shrinks_the_norm() {
        let n = 6;
        // A badly scaled chain: entries spanning 24 orders of magnitude.
        let a = Mat::<f64>::from_fn(n, n, |i, j| {
            let s = 10f64.powi(4 * i as i32 - 4 * j as i32);
            if i == j {
                -1.0
            } else {
                s * (1.0 + (i + 2 * j) as f64 * 0.1)
            }
        });
        let b = Mat::<f64>::from_fn(n, 2, |i, k| 10f64.powi(3 * i as i32) * (1.0 + k as f64));
        let c = Mat::<f64>::from_fn(1, n, |_, j| 10f64.powi(-3 * j as i32));
        let bal = balance(a.as_ref(), b.as_ref(), c.as_ref());
        for i in 0..n {
            for j in 0..n {
                let back = bal.a[(i, j)] * bal.t[i] / bal.t[j];
                assert!((back - a[(i, j)]).abs() <= 1e-15 * a[(i, j)].abs(), "({i},{j})");
            }
            for k in 0..2 {
                assert!((bal.b[(i, k)] * bal.t[i] - b[(i, k)]).abs() <= 1e-15 * b[(i, k)].abs());
            }
            assert!((bal.c[(0, i)] / bal.t[i] - c[(0, i)]).abs() <= 1e-15 * c[(0, i)].abs());
        }
        assert!(bal.a.norm_l2() < 1e-6 * a.norm_l2(), "{} vs {}", bal.a.norm_l2(), a.norm_l2());
    }

    #[test]
    fn hamiltonian_balancing_is_a_state_scaling_that_shrinks_the_hamiltonian() {
        let (n, m, p) = (7, 3, 2);
        // A well-scaled model seen through the state scaling x = diag(10^(3i mod 7 − 3)) x̃:
        // B and C entries from 10⁻⁹ to 10⁹ whose products C·Aᵏ·B stay of order one.
        let s = |i: usize| 10f64.powi(3 * ((3 * i) % 7) as i32 - 9);
        let a0 =
            Mat::<f64>::from_fn(
                n,
                n,
                |i, j| if i == j { -1.0 - i as f64 } else { ((i * 5 + j * 3) % 7) as f64 / 7.0 - 0.4 },
            );
        let a = Mat::<f64>::from_fn(n, n, |i, j| a0[(i, j)] * s(j) / s(i));
        let b0 = Mat::<f64>::from_fn(n, m, |i, k| ((i + 2 * k) % 5) as f64 / 5.0 + 0.1);
        let b = Mat::<f64>::from_fn(n, m, |i, k| b0[(i, k)] / s(i));
        let c0 = Mat::<f64>::from_fn(p, n, |r, j| ((3 * r + j) % 4) as f64 / 4.0 + 0.2);
        let c = Mat::<f64>::from_fn(p, n, |r, j| c0[(r, j)] * s(j));
        let (mut a1, mut b1, mut c1) = (a.clone(), b.clone(), c.clone());
        let (mut g, mut q) = (&b * b.transpose(), c.transpose() * &c);
        let before = hamiltonian_norm(&a, &g, &q);
        assert!(balance_hamiltonian(&mut a1, &mut b1, &mut c1, &mut g, &mut q, 16.0));
        // Powers of two: G and Q are those of the scaled B and C, bit for bit.
        assert_eq!(g, &b1 * b1.transpose());
        assert_eq!(q, c1.transpose() * &c1);
        let after = hamiltonian_norm(&a1, &g, &q);
        assert!(after < 1e-8 * before, "{after} vs {before}");
        // Balanced, it stays as it is: a second pass would not shrink it 16 times.
        let copies = (a1.clone(), b1.clone(), c1.clone());
        assert!(!balance_hamiltonian(&mut a1, &mut b1, &mut c1, &mut g, &mut q, 16.0));
        assert_eq!((a1.clone(), b1.clone(), c1.clone()), copies);
        // A similarity: the Markov parameters C Aᵏ B are unchanged.
        let (mut ab, mut ab1) = (b.clone(), b1.clone());
        for k in 0..3 {
            let (h, h1) = (&c * &ab, &c1 * &ab1);
            let err = (&h - &h1).norm_l2() / h.norm_l2();
            assert!(err < 1e-12, "C A^{k} B: {err}");
            ab = &a * &ab;
            ab1 = &a1 * &ab1;
        }
    }
}
