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
    const RADIX: f64 = 2.0;
    const FACTOR: f64 = 0.95;
    // Keep the scale factors far from overflow and underflow.
    const T_MAX: f64 = 1e150;
    const T_MIN: f64 = 1e-150;
    let n = a.nrows();
    let mut a = a.to_owned();
    let mut b = b.to_owned();
    let mut c = c.to_owned();
    let mut t = vec![1.0; n];
    for _sweep in 0..200 {
        let mut changed = false;
        for i in 0..n {
            let mut col = 0.0;
            let mut row = 0.0;
            for j in 0..n {
                if j != i {
                    col += a[(j, i)].abs();
                    row += a[(i, j)].abs();
                }
            }
            for k in 0..c.nrows() {
                col += c[(k, i)].abs();
            }
            for k in 0..b.ncols() {
                row += b[(i, k)].abs();
            }
            if col == 0.0 || row == 0.0 {
                continue;
            }
            let total = col + row;
            let mut f = 1.0;
            let (mut cc, mut rr) = (col, row);
            while cc < rr / RADIX && t[i] * f < T_MAX {
                f *= RADIX;
                cc *= RADIX;
                rr /= RADIX;
            }
            while cc / RADIX >= rr && t[i] * f > T_MIN {
                f /= RADIX;
                cc /= RADIX;
                rr *= RADIX;
            }
            if cc + rr >= FACTOR * total {
                continue;
            }
            changed = true;
            t[i] *= f;
            let g = 1.0 / f;
            for j in 0..n {
                a[(i, j)] *= g;
            }
            for j in 0..n {
                a[(j, i)] *= f;
            }
            for k in 0..b.ncols() {
                b[(i, k)] *= g;
            }
            for k in 0..c.nrows() {
                c[(k, i)] *= f;
            }
        }
        if !changed {
            break;
        }
    }
    Balanced { a, b, c, t }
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
}
