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

use crate::balance::{binary_exponent, power_of_two, times_power_of_two};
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

/// `e^M` by balanced scaling and squaring with the [13/13] Padé approximant, for
///
/// ```text
///   M = ⎡X  s Y⎤   (n_states rows, then held inputs),   e^M = ⎡Φ  s Γ⎤ ,   s = input_scale,
///       ⎣0   0 ⎦                                             ⎣0    I ⎦
/// ```
///
/// given `m = [X Y; 0 0]`: the held inputs are excluded from balancing, their columns are
/// scaled to the balanced norm of the leading block instead, and their rows of `e^M̃` are
/// set to exactly `[0 I]` before the squarings (rounded, `(1 + δ)^(2ˢ)` would vanish or
/// overflow and take `Γ` with it). The diagonal similarity is kept as binary exponents and
/// `s` enters only at the end, so that neither a huge nor a subnormal step (`s = h`)
/// leaves the range of `f64` before the result does. `n_states = m.nrows()`: a plain
/// exponential.
///
/// Entries of the result are infinite when `e^M` overflows (the callers refuse them).
///
/// # Errors
/// [`Error::InvalidInput`] for a non-square or non-finite `m` or nonzero rows of held
/// inputs; [`Error::Numerical`] when the Padé denominator is singular.
fn exponential(m: MatRef<'_, f64>, n_states: usize, input_scale: f64) -> Result<Mat<f64>> {
    let n = m.nrows();
    if m.ncols() != n {
        return Err(Error::input("a", format!("must be square, got {}×{}", n, m.ncols())));
    }
    if (0..n).any(|j| (0..n).any(|i| !m[(i, j)].is_finite())) {
        return Err(Error::input("a", "contains NaN or infinite entries"));
    }
    let ns = n_states.min(n);
    if (ns..n).any(|i| (0..n).any(|j| m[(i, j)] != 0.0)) {
        return Err(Error::input("a", format!("rows {ns}.. are held inputs and must be zero")));
    }
    if n == 0 {
        return Ok(Mat::zeros(0, 0));
    }
    // M̃ = T⁻¹ M T with T = diag(2^t). Inputs first to unit scale (so they do not dominate
    // the state rows), then balance the states, then bring the inputs to the balanced
    // state scale.
    let mut work = m.to_owned();
    let mut t = vec![0i32; n];
    let column_exponent = |work: &Mat<f64>, j: usize| {
        let col: f64 = (0..n).map(|i| work[(i, j)].abs()).sum();
        (col > 0.0).then(|| binary_exponent(col))
    };
    let scale_column = |work: &mut Mat<f64>, t: &mut [i32], j: usize, k: i32| {
        t[j] += k;
        for i in 0..n {
            work[(i, j)] = times_power_of_two(work[(i, j)], k);
        }
    };
    for j in ns..n {
        if let Some(e) = column_exponent(&work, j) {
            scale_column(&mut work, &mut t, j, -e);
        }
    }
    let mut states = work.as_ref().submatrix(0, 0, ns, ns).to_owned();
    let ds = balance(&mut states);
    let target = binary_exponent(norm1(states.as_ref()).max(1.0));
    for (i, &f) in ds.iter().enumerate() {
        t[i] = binary_exponent(f);
        for j in 0..n {
            work[(i, j)] /= f;
            work[(j, i)] *= f;
        }
    }
    for j in ns..n {
        if let Some(e) = column_exponent(&work, j) {
            scale_column(&mut work, &mut t, j, target - e);
        }
    }
    let norm = norm1(work.as_ref());
    // (At most 1022: a norm whose sum overflowed gives an overflowing result.)
    let squarings = if norm > THETA_13 { ((norm / THETA_13).log2().ceil() as i32).min(1022) } else { 0 };
    let mut e = pade13(&(power_of_two(-squarings) * &work))?;
    for i in ns..n {
        for j in 0..n {
            e[(i, j)] = if i == j { 1.0 } else { 0.0 };
        }
    }
    for _ in 0..squarings {
        e = &e * &e;
    }
    // e^M = T e^{M̃} T⁻¹, and s Γ with s = σ·2^q (σ near 1, exact).
    let q = if input_scale != 0.0 && input_scale.is_finite() { binary_exponent(input_scale.abs()) } else { 0 };
    let sigma = input_scale * power_of_two(-q);
    for j in 0..n {
        for i in 0..n {
            let (x, k) = if i < ns && j >= ns { (e[(i, j)] * sigma, q) } else { (e[(i, j)], 0) };
            e[(i, j)] = times_power_of_two(x, t[i] - t[j] + k);
        }
    }
    Ok(e)
}

/// Whether every entry of `m` is finite.
fn all_finite(m: MatRef<'_, f64>) -> bool {
    m.col_iter().all(|c| c.iter().all(|x| x.is_finite()))
}

/// `e^M` by balanced scaling and squaring with the [13/13] Padé approximant (see the module docs).
///
/// # Errors
/// [`Error::InvalidInput`] for a non-square or non-finite `m`; [`Error::Numerical`]
/// when the Padé denominator is singular or `e^M` overflows.
pub fn expm(m: MatRef<'_, f64>) -> Result<Mat<f64>> {
    let e = exponential(m, m.nrows(), 1.0)?;
    if !all_finite(e.as_ref()) {
        return Err(Error::Numerical("matrix exponential overflowed: h·A is too large".into()));
    }
    Ok(e)
}

/// One-step maps `(Φ, Γ)` of `ẋ = A x + B w` with `w` held over a step `h`, by the
/// exact zero-order hold (`exact = true`: `Γ` is exact also where `e^{Ah}` underflows,
/// at `h|λ| ≫ 1`, and for subnormal `h`) or classical RK4.
///
/// # Errors
/// [`Error::InvalidInput`] naming `a` or `b` for non-finite entries, and `dt` when `hA`
/// or the maps overflow (the state grows beyond the range of `f64` over one step: no map
/// can be represented); otherwise as [`expm`].
pub fn discretize(a: MatRef<'_, f64>, b: MatRef<'_, f64>, h: f64, exact: bool) -> Result<(Mat<f64>, Mat<f64>)> {
    let (n, r) = (a.nrows(), b.ncols());
    let overflow = || {
        Error::input(
            "dt",
            format!("the one-step maps overflow at dt = {h:e} s (the state grows beyond 1e308 over a step)"),
        )
    };
    for (name, m) in [("a", a), ("b", b)] {
        if !all_finite(m) {
            return Err(Error::input(name, "contains NaN or infinite entries"));
        }
    }
    let z = h * a.to_owned();
    if !all_finite(z.as_ref()) {
        return Err(Error::input("dt", format!("{h:e} s times the state matrix overflows")));
    }
    let (phi, gamma) = if exact {
        let mut aug = Mat::<f64>::zeros(n + r, n + r);
        aug.as_mut().submatrix_mut(0, 0, n, n).copy_from(&z);
        aug.as_mut().submatrix_mut(0, n, n, r).copy_from(b);
        let e = exponential(aug.as_ref(), n, h)?;
        (e.as_ref().submatrix(0, 0, n, n).to_owned(), e.as_ref().submatrix(0, n, n, r).to_owned())
    } else {
        // Horner: S = I + Z/2 (I + Z/3 (I + Z/4)),  R = I + Z S,  Z = hA.
        let eye = Mat::<f64>::identity(n, n);
        let s = &eye + 0.5 * &z * (&eye + (1.0 / 3.0) * &z * (&eye + 0.25 * &z));
        (&eye + &z * &s, h * (&s * b))
    };
    if !(all_finite(phi.as_ref()) && all_finite(gamma.as_ref())) {
        return Err(overflow());
    }
    Ok((phi, gamma))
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

    /// At `h|λ| ≫ 1` (here up to 10²⁰⁰) `Φ = e^{Ah}` underflows to 0 and `Γ = −A⁻¹B`: the
    /// rounded input rows of the Padé approximant, squared hundreds of times, took `Γ`
    /// to 0 from `h ≈ 10⁵⁰` on (and lost seven digits at `h = 10¹⁰`).
    #[test]
    fn zoh_maps_are_exact_at_huge_steps() {
        let mut rng = Xoshiro256::from_seed(9);
        let n = 4;
        let a = random(&mut rng, n, n, 1.0) - 3.0 * Mat::<f64>::identity(n, n);
        let b = random(&mut rng, n, 2, 1.0);
        let expected = -1.0 * a.partial_piv_lu().solve(&b);
        for h in [1e3, 1e10, 1e50, 1e100, 1e200] {
            let (phi, gamma) = discretize(a.as_ref(), b.as_ref(), h, true).unwrap();
            assert_eq!(max_abs(phi.as_ref()), 0.0, "h = {h}");
            let err = max_abs((&gamma - &expected).as_ref()) / max_abs(expected.as_ref());
            assert!(err < 1e-13, "h = {h}: {err}");
        }
    }

    /// A subnormal step: `Φ = I + hA` and `Γ = hB` to the subnormals' resolution (an ulp
    /// of 2⁻¹⁰⁷⁴); a tiny normal step: the same to rounding (the next terms are `O(h²)`).
    #[test]
    fn zoh_maps_are_exact_at_tiny_steps() {
        let mut rng = Xoshiro256::from_seed(13);
        let n = 3;
        let a = random(&mut rng, n, n, 1.0);
        let b = random(&mut rng, n, 2, 1.0);
        for (h, tol) in [(1e-320, 2.0 * f64::from_bits(1)), (1e-300, 1e-315)] {
            let (phi, gamma) = discretize(a.as_ref(), b.as_ref(), h, true).unwrap();
            for i in 0..n {
                for j in 0..n {
                    // (1 + hAᵢᵢ rounds to 1.)
                    let (want, tol) = if i == j { (1.0, f64::EPSILON) } else { (h * a[(i, j)], tol) };
                    assert!((phi[(i, j)] - want).abs() <= tol, "h = {h}: Φ[{i}, {j}] = {}", phi[(i, j)]);
                }
            }
            let err = max_abs((&gamma - h * &b).as_ref());
            assert!(err <= tol, "h = {h}: Γ {err}");
        }
    }

    /// Maps that cannot be represented are refused naming `dt`: `hA` overflows, or the
    /// state grows beyond `f64` over one step (unstable `A`, either method).
    #[test]
    fn overflowing_maps_name_the_step() {
        let (stable, b) = (Mat::from_fn(1, 1, |_, _| -1e10), Mat::from_fn(1, 1, |_, _| 1.0));
        let unstable = Mat::from_fn(1, 1, |_, _| 1.0);
        for (a, h, exact) in [(&stable, 1e300, true), (&unstable, 1e3, true), (&unstable, 1e80, false)] {
            let e = discretize(a.as_ref(), b.as_ref(), h, exact).unwrap_err();
            assert!(matches!(e, Error::InvalidInput { argument: "dt", .. }), "{e}");
        }
        assert!(matches!(expm((1e3 * &unstable).as_ref()), Err(Error::Numerical(_))));
    }

    #[test]
    fn non_finite_input_is_rejected() {
        let mut m = Mat::<f64>::zeros(2, 2);
        m[(0, 1)] = f64::NAN;
        assert!(matches!(expm(m.as_ref()), Err(Error::InvalidInput { argument: "a", .. })));
    }
}
