//! Matrix exponential and the one-step maps of a linear system with held inputs.
//!
//! For `ẋ = A x + B w` with `w` constant over a step of length `h`:
//!
//! ```text
//!   exact (ZOH)   x⁺ = Φ x + Γ w,    exp(h ⎡A B⎤) = ⎡Φ Γ⎤ ,   Φ = e^{Ah},  Γ = ∫₀ʰ e^{As} ds B
//!                                         ⎣0 0⎦    ⎣0 I⎦
//!   classical RK4 x⁺ = R(hA) x + h S(hA) B w,   R(z) = 1 + z + z²/2 + z³/6 + z⁴/24,
//!                                                 S(z) = 1 + z/2 + z²/6 + z³/24
//! ```
//!
//! (the RK4 stages `k₁ = f(x)`, `k₂ = f(x + h k₁/2)`, `k₃ = f(x + h k₂/2)`, `k₄ = f(x + h k₃)`,
//! `x⁺ = x + h(k₁ + 2k₂ + 2k₃ + k₄)/6` of a linear right-hand side collapse to these
//! polynomials exactly).
//!
//! The exponential is Higham's (2005) scaling and squaring with the [13/13] Padé
//! approximant, `e^M = (r₁₃(2⁻ˢ M))^{2ˢ}` with `‖2⁻ˢ M‖₁ ≤ θ₁₃ = 5.37`, applied after a
//! diagonal similarity `M = D M̃ D⁻¹` (Parlett–Reinsch balancing in powers of two, so
//! exact in floating point). Structural plants are badly scaled — the 4-element paper
//! beam has `‖A‖₁ ≈ 2·10¹²` but eigenvalues below `3·10⁵` — and balancing brings the norm
//! down to the spectral scale, which keeps the number of squarings (and their
//! rounding growth) small. The input columns of the augmented matrix are scaled to the
//! balanced state block's norm the same way.

use crate::error::{Error, Result};
use faer::linalg::solvers::Solve;
use faer::{Mat, MatRef};

/// `θ₁₃`: the largest 1-norm for which the [13/13] Padé approximant is accurate to the unit roundoff.
const THETA_13: f64 = 5.371_920_351_148_152;

/// Coefficients of the [13/13] Padé approximant of `eᶻ` (Higham 2005, Table 10.4).
const PADE_13: [f64; 14] = [
    64_764_752_532_480_000.0,
    32_382_376_266_240_000.0,
    7_771_770_303_897_600.0,
    1_187_353_796_428_800.0,
    129_060_195_264_000.0,
    10_559_470_521_600.0,
    670_442_572_800.0,
    33_522_128_640.0,
    1_323_241_920.0,
    40_840_800.0,
    960_960.0,
    16_380.0,
    182.0,
    1.0,
];

/// The matrix 1-norm (largest absolute column sum).
pub fn norm1(m: MatRef<'_, f64>) -> f64 {
    (0..m.ncols()).map(|j| (0..m.nrows()).map(|i| m[(i, j)].abs()).sum::<f64>()).fold(0.0, f64::max)
}

/// Diagonal scaling `d` (powers of two) with `D⁻¹ M D` balanced: for each index with a
/// nonzero off-diagonal row and column, the row and column 1-norms are made
/// comparable (LAPACK `dgebal`, job `'S'`). Indices whose row is zero keep `d = 1`.
pub(super) fn balance(m: &mut Mat<f64>) -> Vec<f64> {
    let n = m.nrows();
    let mut d = vec![1.0; n];
    let mut converged = false;
    let mut sweeps = 0;
    while !converged && sweeps < 100 {
        converged = true;
        sweeps += 1;
        for i in 0..n {
            let (mut c, mut r) = (0.0, 0.0);
            for j in 0..n {
                if j != i {
                    c += m[(j, i)].abs();
                    r += m[(i, j)].abs();
                }
            }
            if c == 0.0 || r == 0.0 {
                continue;
            }
            let total = c + r;
            let mut f = 1.0;
            let (mut cs, mut rs) = (c, r);
            while cs < rs / 2.0 {
                cs *= 2.0;
                rs /= 2.0;
                f *= 2.0;
            }
            while cs >= rs * 2.0 {
                cs /= 2.0;
                rs *= 2.0;
                f /= 2.0;
            }
            if cs + rs < 0.95 * total {
                converged = false;
                d[i] *= f;
                for j in 0..n {
                    m[(i, j)] /= f;
                    m[(j, i)] *= f;
                }
            }
        }
    }
    d
}

/// The largest power of two not above `x > 0` (`x` itself when it is not a positive finite number).
fn pow2_floor(x: f64) -> f64 {
    if x > 0.0 && x.is_finite() {
        2f64.powi(x.log2().floor() as i32)
    } else {
        1.0
    }
}

/// `r₁₃(M)` for `‖M‖₁ ≤ θ₁₃`.
fn pade13(m: &Mat<f64>) -> Result<Mat<f64>> {
    let n = m.nrows();
    let b = &PADE_13;
    let eye = Mat::<f64>::identity(n, n);
    let m2 = m * m;
    let m4 = &m2 * &m2;
    let m6 = &m4 * &m2;
    let inner_u = &m6 * (b[13] * &m6 + b[11] * &m4 + b[9] * &m2);
    let u = m * (inner_u + b[7] * &m6 + b[5] * &m4 + b[3] * &m2 + b[1] * &eye);
    let inner_v = &m6 * (b[12] * &m6 + b[10] * &m4 + b[8] * &m2);
    let v = inner_v + b[6] * &m6 + b[4] * &m4 + b[2] * &m2 + b[0] * &eye;
    let lu = (&v - &u).partial_piv_lu();
    let r = lu.solve(&v + &u);
    if r.col_iter().any(|c| c.iter().any(|x| !x.is_finite())) {
        return Err(Error::Numerical("matrix exponential: singular Padé denominator".into()));
    }
    Ok(r)
}

/// `e^M` by balanced scaling and squaring with the [13/13] Padé approximant.
///
/// Indices `n_states..` of `m` are treated as held inputs (their rows are zero in
/// the augmented ZOH matrix): they are excluded from balancing and scaled to the
/// balanced norm of the leading block instead. Pass `n_states = m.nrows()` for a
/// plain exponential.
///
/// # Errors
/// [`Error::InvalidInput`] for a non-square or non-finite `m`; [`Error::Numerical`]
/// when the Padé denominator is singular.
pub fn expm_partitioned(m: MatRef<'_, f64>, n_states: usize) -> Result<Mat<f64>> {
    let n = m.nrows();
    if m.ncols() != n {
        return Err(Error::input("a", format!("must be square, got {}×{}", n, m.ncols())));
    }
    if (0..n).any(|j| (0..n).any(|i| !m[(i, j)].is_finite())) {
        return Err(Error::input("a", "contains NaN or infinite entries"));
    }
    if n == 0 {
        return Ok(Mat::zeros(0, 0));
    }
    let ns = n_states.min(n);
    let mut work = m.to_owned();
    // Inputs first to unit scale (so they do not dominate the state rows), then balance
    // the states, then bring the inputs to the balanced state scale.
    let mut d = vec![1.0; n];
    for j in ns..n {
        let col: f64 = (0..n).map(|i| work[(i, j)].abs()).sum();
        let f = 1.0 / pow2_floor(col);
        d[j] = f;
        for i in 0..n {
            work[(i, j)] *= f;
        }
    }
    let mut states = work.as_ref().submatrix(0, 0, ns, ns).to_owned();
    let ds = balance(&mut states);
    for (i, &f) in ds.iter().enumerate() {
        d[i] = f;
        for j in 0..n {
            work[(i, j)] /= f;
            work[(j, i)] *= f;
        }
    }
    let target = norm1(work.as_ref().submatrix(0, 0, ns, ns)).max(1.0);
    for j in ns..n {
        let col: f64 = (0..n).map(|i| work[(i, j)].abs()).sum();
        let f = pow2_floor(target) / pow2_floor(col);
        d[j] *= f;
        for i in 0..n {
            work[(i, j)] *= f;
        }
    }
    let norm = norm1(work.as_ref());
    let squarings = if norm > THETA_13 { (norm / THETA_13).log2().ceil() as i32 } else { 0 };
    let scale = 2f64.powi(-squarings);
    let mut e = pade13(&(scale * &work))?;
    for _ in 0..squarings {
        e = &e * &e;
    }
    // e^M = D e^{M̃} D⁻¹.
    for j in 0..n {
        for i in 0..n {
            e[(i, j)] *= d[i] / d[j];
        }
    }
    if e.col_iter().any(|c| c.iter().any(|x| !x.is_finite())) {
        return Err(Error::Numerical("matrix exponential overflowed: h·A is too large".into()));
    }
    Ok(e)
}

/// `e^M` (see [`expm_partitioned`]).
pub fn expm(m: MatRef<'_, f64>) -> Result<Mat<f64>> {
    expm_partitioned(m, m.nrows())
}

/// One-step maps `(Φ, Γ)` of `ẋ = A x + B w` with `w` held over a step `h`, by the
/// exact zero-order hold (`exact = true`) or classical RK4.
///
/// # Errors
/// As [`expm_partitioned`].
pub fn discretize(a: MatRef<'_, f64>, b: MatRef<'_, f64>, h: f64, exact: bool) -> Result<(Mat<f64>, Mat<f64>)> {
    let (n, r) = (a.nrows(), b.ncols());
    if exact {
        let mut aug = Mat::<f64>::zeros(n + r, n + r);
        for j in 0..n {
            for i in 0..n {
                aug[(i, j)] = h * a[(i, j)];
            }
        }
        for j in 0..r {
            for i in 0..n {
                aug[(i, n + j)] = h * b[(i, j)];
            }
        }
        let e = expm_partitioned(aug.as_ref(), n)?;
        Ok((e.as_ref().submatrix(0, 0, n, n).to_owned(), e.as_ref().submatrix(0, n, n, r).to_owned()))
    } else {
        // Horner: S = I + Z/2 (I + Z/3 (I + Z/4)),  R = I + Z S,  Z = hA.
        let eye = Mat::<f64>::identity(n, n);
        let z = h * a.to_owned();
        let s = &eye + 0.5 * &z * (&eye + (1.0 / 3.0) * &z * (&eye + 0.25 * &z));
        let phi = &eye + &z * &s;
        let gamma = h * (&s * b);
        Ok((phi, gamma))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::rng::Xoshiro256;

    fn random(rng: &mut Xoshiro256, rows: usize, cols: usize, scale: f64) -> Mat<f64> {
        Mat::from_fn(rows, cols, |_, _| scale * rng.uniform_pm1())
    }

    fn max_abs(m: MatRef<'_, f64>) -> f64 {
        m.col_iter().flat_map(|c| c.iter().map(|x| x.abs()).collect::<Vec<_>>()).fold(0.0, f64::max)
    }

    #[test]
    fn exponential_of_a_rotation_block_is_exact() {
        // e^{[[σ, ω], [−ω, σ]] t} = e^{σt}[[cos ωt, sin ωt], [−sin ωt, cos ωt]] at norms up to 10⁴.
        for &(sigma, omega) in &[(-0.3, 2.0), (-20.0, 400.0), (-1.0, 9000.0)] {
            let m = Mat::from_fn(2, 2, |i, j| match (i, j) {
                (0, 0) | (1, 1) => sigma,
                (0, 1) => omega,
                _ => -omega,
            });
            let e = expm(m.as_ref()).unwrap();
            let g = sigma.exp();
            let exact = [[g * omega.cos(), g * omega.sin()], [-g * omega.sin(), g * omega.cos()]];
            // The phase ωt is only known to ‖M‖·ε, so the bound grows with ω.
            let tol = 1e-15 * (50.0 + omega);
            for i in 0..2 {
                for j in 0..2 {
                    assert!((e[(i, j)] - exact[i][j]).abs() <= tol, "{sigma} {omega}: {i},{j}");
                }
            }
        }
    }

    #[test]
    fn exponential_semigroup_and_inverse_hold_for_random_matrices() {
        let mut rng = Xoshiro256::from_seed(11);
        for &(n, scale) in &[(5, 0.1), (12, 1.0), (20, 3.0)] {
            let m = random(&mut rng, n, n, scale);
            let e1 = expm(m.as_ref()).unwrap();
            let e2 = expm((2.0 * &m).as_ref()).unwrap();
            let em = expm((-1.0 * &m).as_ref()).unwrap();
            let err = max_abs((&e1 * &e1 - &e2).as_ref()) / max_abs(e2.as_ref());
            assert!(err < 1e-12, "semigroup {n}: {err}");
            let err = max_abs((&e1 * &em - Mat::<f64>::identity(n, n)).as_ref());
            assert!(err < 1e-11 * max_abs(e1.as_ref()) * max_abs(em.as_ref()), "inverse {n}: {err}");
        }
    }

    #[test]
    fn badly_scaled_similarity_is_handled_by_balancing() {
        // M = T Λ T⁻¹ with T = diag(1, 10⁶, 10⁻⁶, 1): ‖M‖ ≈ 10¹² but e^M = T e^Λ T⁻¹.
        let lam = Mat::from_fn(4, 4, |i, j| match (i, j) {
            (0, 0) | (1, 1) => -0.5,
            (0, 1) => 3.0,
            (1, 0) => -3.0,
            (2, 2) => -2.0,
            (3, 3) => -0.1,
            (2, 3) => 1.0,
            _ => 0.0,
        });
        let t = [1.0, 1e6, 1e-6, 1.0];
        let m = Mat::from_fn(4, 4, |i, j| t[i] * lam[(i, j)] / t[j]);
        let e = expm(m.as_ref()).unwrap();
        let el = expm(lam.as_ref()).unwrap();
        for i in 0..4 {
            for j in 0..4 {
                let exact = t[i] * el[(i, j)] / t[j];
                assert!((e[(i, j)] - exact).abs() <= 1e-13 * exact.abs().max(t[i] / t[j] * 1e-3), "{i},{j}");
            }
        }
    }

    #[test]
    fn rk4_maps_match_the_stage_formulas() {
        let mut rng = Xoshiro256::from_seed(3);
        let (n, r) = (6, 2);
        let a = random(&mut rng, n, n, 1.0);
        let b = random(&mut rng, n, r, 1.0);
        let x = random(&mut rng, n, 1, 1.0);
        let w = random(&mut rng, r, 1, 1.0);
        let h = 0.05;
        let (phi, gamma) = discretize(a.as_ref(), b.as_ref(), h, false).unwrap();
        let f = |x: &Mat<f64>| &a * x + &b * &w;
        let k1 = f(&x);
        let k2 = f(&(&x + (h / 2.0) * &k1));
        let k3 = f(&(&x + (h / 2.0) * &k2));
        let k4 = f(&(&x + h * &k3));
        let stages = &x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
        let maps = &phi * &x + &gamma * &w;
        assert!(max_abs((stages - maps).as_ref()) < 1e-14);
    }

    #[test]
    fn zoh_input_map_is_the_integral_of_the_exponential() {
        // For invertible A: Γ = A⁻¹(Φ − I)B.
        let mut rng = Xoshiro256::from_seed(5);
        let n = 8;
        let a = random(&mut rng, n, n, 1.0) - 3.0 * Mat::<f64>::identity(n, n);
        let b = random(&mut rng, n, 3, 1.0);
        let (phi, gamma) = discretize(a.as_ref(), b.as_ref(), 0.7, true).unwrap();
        let expected = a.partial_piv_lu().solve((&phi - Mat::<f64>::identity(n, n)) * &b);
        assert!(max_abs((gamma - expected).as_ref()) < 1e-13);
    }

    #[test]
    fn non_finite_input_is_rejected() {
        let mut m = Mat::<f64>::zeros(2, 2);
        m[(0, 1)] = f64::NAN;
        assert!(matches!(expm(m.as_ref()), Err(Error::InvalidInput { argument: "a", .. })));
    }
}
