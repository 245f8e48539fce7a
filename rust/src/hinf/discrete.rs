//! H∞ norm of a discrete-time model, its peak frequency and its gradient.
//!
//! For `G(z) = C (zI − A)⁻¹ B + D` with sample time `T` and `A` strictly stable
//! (`ρ(A) < 1`),
//!
//! ```text
//!   ‖G‖∞ = max_{θ ∈ [0, π]} σ_max(G(e^{jθ})),   θ = ωT  (ω in rad/s, up to the Nyquist π/T),
//! ```
//!
//! and `∞` when a pole lies on or outside the unit circle.
//!
//! **The unit-circle level set through a Cayley transform.** The bilinear map
//! `z = (1 + s)/(1 − s)` takes the imaginary axis onto the unit circle,
//! `e^{jθ} = (1 + jν)/(1 − jν)` with `ν = tan(θ/2)`, and the open left half plane onto
//! the open unit disk. With `N = A − I` and `M = I + A = 2I + N`,
//!
//! ```text
//!   G((1 + s)/(1 − s)) = D_c + C_c (sI − A_c)⁻¹ B_c,
//!   A_c = M⁻¹ N,   B_c = √2 M⁻¹ B,   C_c = √2 C M⁻¹,   D_c = D − C M⁻¹ B,
//! ```
//!
//! exactly (`I − A_c = 2M⁻¹`, and `(1 − s)(sI − A_c)⁻¹ = (I − A_c)(sI − A_c)⁻¹ − I`). So γ
//! is a singular value of `G(e^{jθ})` iff it is one of `G_c(jν)`: the imaginary-axis
//! eigenvalues `jν` of the continuous Hamiltonian `H(γ)` of `(A_c, B_c, C_c, D_c)`
//! ([`super`]) are the unit-circle crossings `θ = 2 arctan ν`, with no approximation in
//! the frequency map. The level-set (or bisection) search of [`super`] then runs
//! unchanged: the lower bound from the test frequencies `θ = 0`, `π`, each pole's angle
//! `arg λ` and its continuous-equivalent frequency `|ln λ|` (when below π), and the warm
//! start; each candidate peak polished by the safeguarded secant search on
//! `dσ/dω = T · Im(z uᴴ C Z⁻² B v)` (`Z = zI − A`, `dz/dω = jTz`), kept inside `[0, π/T]`;
//! midpoints of consecutive crossings (with `0` and `π/T` added) until no midpoint reaches
//! `γ = γ_lb (1 + 2 tol)`.
//!
//! Why this route rather than the symplectic pencil of `γ²I − G(1/z)ᵀ G(z)`:
//!
//! * **Exactness of the map.** The Cayley transform is an exact identity of transfer
//!   functions; the Hamiltonian test only locates crossings, and **every σ_max value**
//!   (test frequencies, midpoints, the secant polish) **is evaluated on the original model
//!   on the unit circle** ([`Domain::Discrete`]). The returned value is therefore a σ_max
//!   attained at the returned frequency, and the rounding errors of the transform can only
//!   shift crossings, which the midpoint test absorbs (a spurious or shifted crossing costs
//!   an evaluation, it never raises the bound).
//! * **Structure.** The transformed problem is a real Hamiltonian one, solved by the
//!   crate's structured, backward-stable eigen-solvers ([`crate::hamiltonian`],
//!   [`crate::urv`]); the symplectic pencil needs a generalized (QZ) eigen-solver, and its
//!   reduction to a symplectic matrix needs `A⁻¹`, which does not exist for the poles at
//!   `z = 0` of every computational delay. The transform needs only `(2I + N)⁻¹`.
//! * **Poles near `z = 1` at fast sampling.** The sampled structural modes of a fast
//!   controller sit at `λ = e^{pT} ≈ 1 + pT`, `|pT| ≪ 1`. Everything is computed from the
//!   *delta form* `N = A − I`, formed exactly: the frequency responses as
//!   `C ((z − 1)I − N)⁻¹ B + D` with `z − 1 = −2 sin²(θ/2) + j sin θ` (see [`crate::freq`]),
//!   the Cayley model as above (`A_c = M⁻¹N ≈ N/2`: slow, lightly damped continuous
//!   poles, the case the continuous level set handles, with the URV fallback when the
//!   spectrum spans many decades; `M ≈ 2I` is perfectly conditioned). Working on `A`
//!   itself would lose `log₁₀(1/|pT|)` digits (a relative error `ε/|pT|`, 10⁻⁷ for
//!   `|pT| = 10⁻⁹`) in every σ value near such a resonance.
//! * **Poles near `z = −1`.** `M = 2I + N` is ill-conditioned when a pole lies close to
//!   `z = −1` (a lightly damped mode near the Nyquist frequency, sent to `|s| ≈ 2/|1 + λ|`).
//!   Then the mirrored model `G(−z) = (−A, B, −C, D)` is searched instead (its poles are
//!   near `z = 1`, its delta form `−(A + I)` is exact there) and the peak mapped back by
//!   `θ = π − θ'`: the mirror is taken when a pole is nearer `z = −1` than any is to
//!   `z = 1`.
//!
//! **Gradient** at the peak `z = e^{jωT}`, with `Z = zI − A` and `u`, `v` the top singular
//! vectors of `G(z)`: the formulas of [`super`] (`∂σ/∂A = Re((CZ⁻¹)ᴴ u vᴴ (Z⁻¹B)ᴴ)`, …),
//! since `∂G/∂A = C Z⁻¹ (∂A) Z⁻¹ B` whatever the point (computed in the delta form,
//! `Z = (z − 1)I − N`).

use super::NormGradient;
use super::{
    balance_sides, check_options, feedthrough_gain, gradient_at, is_zero, level_set, refine_fraction, sample,
    Evaluator, Hamiltonian,
};
use super::{classify_poles, static_or_empty_norm, NormMethod, NormOptions, NormResult, Stability};
use crate::balance::Balanced;
use crate::eig::hessenberg_eigenvalues;
use crate::error::{ensure_positive, Error, Result};
use crate::freq::{check_system, Domain};
use faer::linalg::solvers::Solve;
use faer::{c64, Mat, MatRef};
use std::f64::consts::{PI, SQRT_2};

/// `‖G‖∞` of the discrete-time model `(A, B, C, D)` with sample time `dt` (s), to the
/// relative tolerance `opts.tol`, with its peak frequency in rad/s (`θ/dt`, `θ ∈ [0, π]`).
///
/// Returns `value = f64::INFINITY` (not an error) when `A` has an eigenvalue with
/// `|λ| ≥ 1` (`peak_frequency` its `|arg λ|/dt`). `opts.warm_frequency` is folded into
/// `[0, π/dt]` (the response is `2π/dt`-periodic and conjugate-symmetric). Errors:
/// [`Error::InvalidInput`] for bad shapes, non-finite entries, `dt` or options;
/// [`Error::Numerical`] if an eigenvalue problem fails.
pub fn discrete_hinf_norm(
    a: MatRef<'_, f64>,
    b: MatRef<'_, f64>,
    c: MatRef<'_, f64>,
    d: MatRef<'_, f64>,
    dt: f64,
    opts: &NormOptions,
) -> Result<NormResult> {
    let (n, m, p) = check_system(a, b, c, d)?;
    ensure_positive("dt", dt)?;
    check_options(opts)?;
    if n == 0 || m == 0 || p == 0 {
        return static_or_empty_norm(a, d, |b, c, d| discrete_hinf_norm(a, b, c, d, dt, opts));
    }
    let sigma_d = feedthrough_gain(d)?;
    let nyquist = PI / dt;
    // The model, or its mirror G(−z) when a pole is nearer z = −1 than any is to z = 1.
    let mut model = DeltaModel::new(a, b, c, d, dt, false)?;
    if model.distance_to(-1.0) < model.distance_to(1.0) {
        model = DeltaModel::new(a, b, c, d, dt, true)?;
    }
    let mirrored = model.mirrored;
    let to_original = move |omega: f64| if mirrored { nyquist - omega } else { omega };
    // |λ|² − 1 = 2 Re ν + |ν|² for ν = λ − 1, without cancellation near 1, and the distance
    // |λ| − 1 = (|λ|² − 1)/(1 + |λ|) to the unit circle; conjugate poles give the same.
    let excess = |nu: c64| 2.0 * nu.re + nu.norm_sqr();
    let outside = |nu: c64| excess(nu) / (1.0 + (nu + 1.0).norm());
    let poles = model.poles.iter().map(|nu| c64::new(nu.re, nu.im.abs()));
    let abscissa = poles.clone().map(outside).fold(f64::NEG_INFINITY, f64::max);
    let (stability, decisive) = classify_poles(model.evaluator.sys.h.as_ref(), 1.0, poles, outside);
    if stability != Stability::Stable {
        let angle = decisive.im.atan2(1.0 + decisive.re).abs();
        return Ok(NormResult {
            value: f64::INFINITY,
            peak_frequency: to_original(angle / dt),
            iterations: 0,
            stability,
            abscissa,
        });
    }
    if (is_zero(b) || is_zero(c)) && sigma_d == 0.0 {
        return Ok(NormResult { value: 0.0, peak_frequency: 0.0, iterations: 0, stability, abscissa });
    }

    // Test frequencies (rad/s, of the model searched): 0, Nyquist, each pole's angle and
    // the modulus of its continuous equivalent ln λ (where below the Nyquist frequency),
    // the warm start.
    let mut tests = vec![0.0, nyquist];
    for nu in model.poles.iter().filter(|nu| nu.im >= 0.0) {
        let angle = nu.im.atan2(1.0 + nu.re);
        tests.push(angle / dt);
        if excess(*nu) > -1.0 {
            let equivalent = (0.5 * excess(*nu).ln_1p()).hypot(angle);
            if equivalent < PI {
                tests.push(equivalent / dt);
            }
        }
    }
    let warm = opts.warm_frequency.map(|w| to_original(fold_to_nyquist(w, dt)));
    let opts = &NormOptions { warm_frequency: warm, ..*opts };
    tests.extend(warm);

    let cayley = CayleyModel::new(&model.balanced, d)?;
    // Bisection always takes the structured eigen-solve (see `super::hinf_norm`).
    let slowest = model.poles.iter().map(|&nu| (nu / (nu + 2.0)).norm_sqr()).fold(f64::INFINITY, f64::min);
    let squaring = (opts.method == NormMethod::LevelSet).then_some(slowest);
    let d_c_is_zero = is_zero(cayley.d.as_ref());
    let scaled = balance_sides(cayley.a.as_ref(), cayley.b.as_ref(), cayley.c.as_ref());
    let mut ham = Hamiltonian::new(scaled.a, scaled.b, scaled.c, cayley.d.as_ref(), squaring, d_c_is_zero);
    let crossings = |gamma: f64| -> Result<Vec<f64>> {
        let mut omegas: Vec<f64> = ham.crossings(gamma)?.into_iter().map(|nu| 2.0 * nu.atan() / dt).collect();
        omegas.sort_by(f64::total_cmp);
        Ok(omegas)
    };
    let cayley_sigma_d = feedthrough_gain(cayley.d.as_ref())?;
    let samples = sample(&mut model.evaluator, tests.clone(), None, refine_fraction(opts))?;
    let (value, peak, iterations) = level_set(&mut model.evaluator, samples, &tests, crossings, cayley_sigma_d, opts)?;
    Ok(NormResult {
        value,
        peak_frequency: to_original(peak),
        iterations: iterations + ham.fallbacks,
        stability,
        abscissa,
    })
}

/// `ω` (rad/s) folded into `[0, π/dt]`: `G(e^{jωdt})` is `2π/dt`-periodic and its singular
/// values are even in `ω`.
fn fold_to_nyquist(omega: f64, dt: f64) -> f64 {
    if !omega.is_finite() {
        return 0.0;
    }
    let theta = (omega * dt).rem_euclid(2.0 * PI);
    (if theta > PI { 2.0 * PI - theta } else { theta }) / dt
}

/// The model searched: the delta form `N = A − I` of `G` (or, `mirrored`, of `G(−z)`, i.e.
/// of `(−A, B, −C, D)`), balanced, its evaluator on the unit circle and its poles `λ − 1`.
struct DeltaModel {
    mirrored: bool,
    balanced: Balanced,
    evaluator: Evaluator,
    /// The eigenvalues `ν = λ − 1` of `N`.
    poles: Vec<c64>,
}

impl DeltaModel {
    fn new(
        a: MatRef<'_, f64>,
        b: MatRef<'_, f64>,
        c: MatRef<'_, f64>,
        d: MatRef<'_, f64>,
        dt: f64,
        mirrored: bool,
    ) -> Result<Self> {
        let sign = if mirrored { -1.0 } else { 1.0 };
        let (n, p) = (a.nrows(), c.nrows());
        // −A − I = −(A + I), exact where A has entries near −1.
        let delta = Mat::from_fn(n, n, |i, j| sign * (a[(i, j)] + if i == j { -sign } else { 0.0 }));
        let c = Mat::from_fn(p, n, |i, j| sign * c[(i, j)]);
        let balanced = balance_sides(delta.as_ref(), b, c.as_ref());
        let evaluator = Evaluator::of_balanced(&balanced, d, Domain::Discrete { dt });
        let (mut re, mut im) = (vec![0.0; n], vec![0.0; n]);
        hessenberg_eigenvalues(evaluator.sys.h.as_ref(), &mut re, &mut im)?;
        let poles = re.into_iter().zip(im).map(|(re, im)| c64::new(re, im)).collect();
        Ok(DeltaModel { mirrored, balanced, evaluator, poles })
    }

    /// `min |λ − point|` over the poles of the model searched.
    fn distance_to(&self, point: f64) -> f64 {
        self.poles.iter().map(|nu| (nu + (1.0 - point)).norm()).fold(f64::INFINITY, f64::min)
    }
}

/// The continuous model `G_c(s) = G((1 + s)/(1 − s))` of the module docs, made from the
/// balanced delta form `N = A − I`: with `M = I + A = 2I + N`,
/// `A_c = M⁻¹ N`, `B_c = √2 M⁻¹ B`, `C_c = √2 C M⁻¹`, `D_c = D − C M⁻¹ B`.
struct CayleyModel {
    a: Mat<f64>,
    b: Mat<f64>,
    c: Mat<f64>,
    d: Mat<f64>,
}

impl CayleyModel {
    fn new(delta: &Balanced, d: MatRef<'_, f64>) -> Result<Self> {
        let n = delta.a.nrows();
        let m = Mat::from_fn(n, n, |i, j| delta.a[(i, j)] + if i == j { 2.0 } else { 0.0 });
        let lu = m.partial_piv_lu();
        let x = lu.solve(&delta.b); // M⁻¹ B
        let y = lu.solve_transpose(delta.c.transpose()); // M⁻ᵀ Cᵀ
        let model = CayleyModel {
            a: lu.solve(&delta.a),
            b: &x * faer::Scale(SQRT_2),
            c: y.transpose() * faer::Scale(SQRT_2),
            d: d - &delta.c * &x,
        };
        let finite = |m: &Mat<f64>| (0..m.ncols()).all(|j| (0..m.nrows()).all(|i| m[(i, j)].is_finite()));
        if [&model.a, &model.b, &model.c, &model.d].into_iter().all(finite) {
            Ok(model)
        } else {
            Err(Error::Numerical("the Cayley transform of the discrete model is singular (a pole at z = −1)".into()))
        }
    }
}

/// Gradient of σ_max(G(e^{jωdt})) at `ω = peak_frequency` with respect to `(A, B, C, D)`
/// (see the module docs); meaningful where the top singular value is simple.
pub fn discrete_hinf_gradient(
    a: MatRef<'_, f64>,
    b: MatRef<'_, f64>,
    c: MatRef<'_, f64>,
    d: MatRef<'_, f64>,
    dt: f64,
    peak_frequency: f64,
) -> Result<NormGradient> {
    check_system(a, b, c, d)?;
    ensure_positive("dt", dt)?;
    if !peak_frequency.is_finite() || peak_frequency < 0.0 {
        return Err(Error::input(
            "peak_frequency",
            format!("must be finite and ≥ 0 for a discrete model, got {peak_frequency}"),
        ));
    }
    // In the delta form (Z = (z − 1)I − (A − I) = zI − A, and ∂/∂(A − I) = ∂/∂A).
    let domain = Domain::Discrete { dt };
    gradient_at(domain.state_matrix(a).as_ref(), b, c, d, domain.point(peak_frequency))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::freq::sigma_max_in;
    use crate::sim::expm;
    use crate::testing::{in_random_basis, random_stable, Rng};

    fn norm(sys: &[Mat<f64>; 4], dt: f64, method: NormMethod) -> NormResult {
        norm_to(sys, dt, method, 1e-10)
    }

    fn norm_to(sys: &[Mat<f64>; 4], dt: f64, method: NormMethod, tol: f64) -> NormResult {
        let opts = NormOptions { method, tol, ..Default::default() };
        discrete_hinf_norm(sys[0].as_ref(), sys[1].as_ref(), sys[2].as_ref(), sys[3].as_ref(), dt, &opts).unwrap()
    }

    fn sigma(sys: &[Mat<f64>; 4], dt: f64, omega: &[f64]) -> Vec<f64> {
        let [a, b, c, d] = sys;
        sigma_max_in(Domain::Discrete { dt }, a.as_ref(), b.as_ref(), c.as_ref(), d.as_ref(), omega).unwrap()
    }

    /// A random stable discrete model: the exact sampling `e^{A T}` of a random continuous
    /// one (modes with ζ down to `zeta_min`, |p| from 0.1 to 100 rad/s, so that `T` from
    /// 1e-3 to 0.03 puts poles from near `z = 1` to beyond the Nyquist frequency).
    fn random_discrete(rng: &mut Rng, n: usize, m: usize, p: usize, zeta_min: f64, dt: f64) -> [Mat<f64>; 4] {
        let [a, b, c, d] = random_stable(rng, n, m, p, zeta_min);
        [expm((&a * faer::Scale(dt)).as_ref()).unwrap(), b, c, d]
    }

    fn siso(a: &[&[f64]], b: &[f64], c: &[f64], d: f64) -> [Mat<f64>; 4] {
        let n = b.len();
        [
            Mat::from_fn(n, n, |i, j| a[i][j]),
            Mat::from_fn(n, 1, |i, _| b[i]),
            Mat::from_fn(1, n, |_, j| c[j]),
            Mat::from_fn(1, 1, |_, _| d),
        ]
    }

    #[test]
    fn first_order_closed_forms_at_dc_and_at_nyquist() {
        // G(z) = 1/(z − a): the peak is 1/(1 − |a|), at θ = 0 for a > 0 and at θ = π for
        // a < 0 (near z = −1: the mirrored transform).
        let dt = 1e-3;
        for &pole in &[0.5, 0.999, -0.5, -0.999, 0.0] {
            let sys = siso(&[&[pole]], &[1.0], &[1.0], 0.0);
            for method in [NormMethod::LevelSet, NormMethod::Bisection] {
                let r = norm(&sys, dt, method);
                let want = 1.0 / (1.0 - pole.abs());
                assert!((r.value - want).abs() <= 2e-10 * want, "a={pole} {method:?}: {r:?} vs {want}");
                let w_peak = if pole < 0.0 { PI / dt } else { 0.0 };
                assert!(pole == 0.0 || (r.peak_frequency - w_peak).abs() <= 1e-9 / dt, "a={pole}: {r:?}");
            }
        }
    }

    #[test]
    fn sampled_resonances_peak_at_the_analytic_maximum() {
        // A lightly damped mode sampled fast (poles near z = 1) and near Nyquist (z ≈ −1).
        for &(wn, zeta, dt) in
            &[(150.0f64, 1e-3, 1e-4), (150.0, 1e-4, 2e-5), (3000.0, 5e-3, 1e-3), (3100.0, 1e-3, 1e-3)]
        {
            let a = Mat::from_fn(2, 2, |i, j| [[0.0, 1.0], [-wn * wn, -2.0 * zeta * wn]][i][j]);
            let sys = [
                expm((&a * faer::Scale(dt)).as_ref()).unwrap(),
                Mat::from_fn(2, 1, |i, _| [0.0, wn * wn * dt][i]),
                Mat::from_fn(1, 2, |_, j| [1.0, 0.0][j]),
                Mat::zeros(1, 1),
            ];
            let r = norm(&sys, dt, NormMethod::LevelSet);
            let bi = norm(&sys, dt, NormMethod::Bisection);
            assert!((r.value - bi.value).abs() <= 3e-10 * bi.value, "{r:?} vs {bi:?}");
            // Attained at the reported frequency, and above a dense grid around the mode.
            assert!((sigma(&sys, dt, &[r.peak_frequency])[0] - r.value).abs() <= 1e-12 * r.value);
            let grid: Vec<f64> = (0..20001).map(|k| k as f64 * (PI / dt) / 20000.0).collect();
            let top = sigma(&sys, dt, &grid).into_iter().fold(0.0, f64::max);
            assert!(top <= r.value * (1.0 + 1e-12), "grid {top} > {r:?}");
        }
    }

    #[test]
    fn level_set_bisection_and_dense_grid_agree_on_random_models() {
        let mut rng = Rng(77);
        for trial in 0..40 {
            let n = 1 + (trial * 7) % 30;
            let (m, p) = (1 + trial % 4, 1 + (trial / 2) % 3);
            let dt = [1e-3, 5e-3, 0.03][trial % 3];
            let mut sys = random_discrete(&mut rng, n, m, p, 1e-3, dt);
            if trial % 2 == 0 {
                sys[3] = Mat::zeros(p, m);
            }
            let ls = norm(&sys, dt, NormMethod::LevelSet);
            let bi = norm(&sys, dt, NormMethod::Bisection);
            assert!((ls.value - bi.value).abs() <= 3e-10 * ls.value, "trial {trial}: {ls:?} vs {bi:?}");
            assert!(ls.iterations <= 12, "trial {trial}: {ls:?}");
            let at_peak = sigma(&sys, dt, &[ls.peak_frequency])[0];
            assert!((at_peak - ls.value).abs() <= 1e-12 * ls.value, "trial {trial}");
            assert!(ls.peak_frequency <= PI / dt * (1.0 + 1e-15), "trial {trial}: {ls:?}");
            let grid: Vec<f64> = (0..4000).map(|k| (PI / dt) * k as f64 / 3999.0).collect();
            let top = sigma(&sys, dt, &grid).into_iter().fold(0.0, f64::max);
            assert!(top <= ls.value * (1.0 + 1e-12), "trial {trial}: grid {top} > {}", ls.value);
        }
    }

    #[test]
    fn delays_give_a_singular_state_matrix_that_is_handled() {
        // y_k = u_{k−2} + 0.5 y of a first-order lag: A has two poles at z = 0.
        let a = Mat::from_fn(3, 3, |i, j| [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.8]][i][j]);
        let sys = [
            a,
            Mat::from_fn(3, 1, |i, _| [1.0, 0.0, 0.0][i]),
            Mat::from_fn(1, 3, |_, j| [0.0, 0.0, 1.0][j]),
            Mat::zeros(1, 1),
        ];
        let r = norm(&sys, 1e-3, NormMethod::LevelSet);
        assert!((r.value - 5.0).abs() <= 1e-9 && r.peak_frequency == 0.0, "{r:?}");
    }

    #[test]
    fn poles_on_or_outside_the_unit_circle_give_an_infinite_norm() {
        let dt = 1e-3;
        let (c, s) = (0.3f64.cos(), 0.3f64.sin());
        let sys = siso(&[&[1.01 * c, 1.01 * s], &[-1.01 * s, 1.01 * c]], &[1.0, 0.0], &[1.0, 0.0], 0.0);
        let r = norm(&sys, dt, NormMethod::LevelSet);
        assert!(r.value.is_infinite() && (r.peak_frequency - 0.3 / dt).abs() < 1e-9 / dt, "{r:?}");
        assert_eq!(r.stability, Stability::Unstable);
        assert!((r.abscissa - 0.01).abs() < 1e-13, "|λ| − 1: {r:?}");
        let r = norm(&siso(&[&[0.5, 0.0], &[0.0, -0.8]], &[1.0, 1.0], &[1.0, 1.0], 0.0), dt, NormMethod::LevelSet);
        assert!(r.value.is_finite() && (r.abscissa + 0.2).abs() < 1e-13, "the pole at −0.8: {r:?}");
        for pole in [1.0, -1.0] {
            let r = norm(&siso(&[&[pole]], &[1.0], &[1.0], 0.0), dt, NormMethod::Bisection);
            assert!(r.value.is_infinite() && r.stability == Stability::Marginal, "{r:?}");
        }
    }

    #[test]
    fn a_rotation_in_any_basis_is_marginal_and_a_contraction_stable() {
        // poles exactly on the unit circle, hidden by a random similarity (issue 16)
        let mut rng = Rng(17);
        let dt = 1e-3;
        for trial in 0..100 {
            let angle = PI * rng.uniform();
            let (radius, spread) = (if trial % 2 == 0 { 1.0 } else { 1.0 - 1e-8 }, 10f64.powf(5.0 * rng.uniform()));
            let rotation =
                Mat::from_fn(2, 2, |i, j| radius * [[angle.cos(), angle.sin()], [-angle.sin(), angle.cos()]][i][j]);
            let a = in_random_basis(&mut rng, rotation, spread);
            let r = norm(&[a, rng.mat(2, 1), rng.mat(1, 2), Mat::zeros(1, 1)], dt, NormMethod::LevelSet);
            let expected = if radius == 1.0 { Stability::Marginal } else { Stability::Stable };
            assert!(r.stability == expected && r.value.is_infinite() == (radius == 1.0), "trial {trial}: {r:?}");
        }
    }

    #[test]
    fn warm_start_reproduces_the_norm_and_is_folded_into_the_nyquist_band() {
        let mut rng = Rng(9);
        let dt = 2e-3;
        let sys = random_discrete(&mut rng, 20, 3, 2, 1e-4, dt);
        let cold = norm(&sys, dt, NormMethod::LevelSet);
        let [a, b, c, d] = &sys;
        for warm in [cold.peak_frequency, cold.peak_frequency + 2.0 * PI / dt, 2.0 * PI / dt - cold.peak_frequency] {
            let opts = NormOptions { warm_frequency: Some(warm), ..Default::default() };
            let r = discrete_hinf_norm(a.as_ref(), b.as_ref(), c.as_ref(), d.as_ref(), dt, &opts).unwrap();
            // Within the tolerance band (σ_max near this sharp peak is only known to ~1e-11).
            assert!((r.value - cold.value).abs() <= 3e-10 * cold.value && r.iterations <= 2, "{r:?} vs {cold:?}");
            assert!((r.peak_frequency - cold.peak_frequency).abs() <= 1e-6 * cold.peak_frequency, "{r:?}");
        }
        assert!((fold_to_nyquist(2.5 * PI / dt, dt) - 0.5 * PI / dt).abs() < 1e-9 / dt);
        assert!((fold_to_nyquist(1.5 * PI / dt, dt) - 0.5 * PI / dt).abs() < 1e-9 / dt);
    }

    #[test]
    fn gradient_matches_central_differences() {
        let mut rng = Rng(21);
        for trial in 0..6 {
            let (n, m, p) = (3 + 2 * trial, 1 + trial % 3, 1 + (trial + 1) % 3);
            let dt = 0.01;
            let sys = random_discrete(&mut rng, n, m, p, 5e-2, dt);
            let r = norm(&sys, dt, NormMethod::LevelSet);
            let [a, b, c, d] = &sys;
            let g =
                discrete_hinf_gradient(a.as_ref(), b.as_ref(), c.as_ref(), d.as_ref(), dt, r.peak_frequency).unwrap();
            for (k, grad) in [&g.a, &g.b, &g.c, &g.d].iter().enumerate() {
                for i in 0..grad.nrows() {
                    for j in 0..grad.ncols() {
                        // Steps of at least 1e-6 (near z = 1, σ_max is only known to
                        // ε/|z − λ|, which smaller steps would amplify), with Richardson's
                        // extrapolation of two central differences for the sharp peaks.
                        let h = 1e-6 * sys[k][(i, j)].abs().max(1.0);
                        let value = |sys: &[Mat<f64>; 4]| norm_to(sys, dt, NormMethod::LevelSet, 1e-14).value;
                        let central = |h: f64| {
                            let (mut plus, mut minus) = (sys.clone(), sys.clone());
                            plus[k][(i, j)] += h;
                            minus[k][(i, j)] -= h;
                            (value(&plus) - value(&minus)) / (2.0 * h)
                        };
                        let fd = (4.0 * central(0.5 * h) - central(h)) / 3.0;
                        let tol = 1e-5 * (1.0 + r.value + grad[(i, j)].abs());
                        assert!(
                            (fd - grad[(i, j)]).abs() <= tol,
                            "trial {trial} matrix {k} ({i},{j}): fd {fd} vs {}",
                            grad[(i, j)]
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn bad_inputs_name_the_argument() {
        let sys = siso(&[&[0.5]], &[1.0], &[1.0], 0.0);
        let [a, b, c, d] = &sys;
        let (a, b, c, d) = (a.as_ref(), b.as_ref(), c.as_ref(), d.as_ref());
        for dt in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            let e = discrete_hinf_norm(a, b, c, d, dt, &NormOptions::default()).unwrap_err();
            assert!(matches!(e, Error::InvalidInput { argument: "dt", .. }), "{e}");
        }
        let e = discrete_hinf_norm(a, b, c, d, 1.0, &NormOptions { tol: 0.0, ..Default::default() }).unwrap_err();
        assert!(matches!(e, Error::InvalidInput { argument: "tol", .. }), "{e}");
        for w in [f64::INFINITY, -1.0, f64::NAN] {
            let e = discrete_hinf_gradient(a, b, c, d, 1.0, w).unwrap_err();
            assert!(matches!(e, Error::InvalidInput { argument: "peak_frequency", .. }), "{e}");
        }
    }
}
