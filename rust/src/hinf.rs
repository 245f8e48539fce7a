//! H∞ norm of a continuous-time model, its peak frequency and its gradient.
//!
//! For a strictly stable `G(s) = C (sI − A)⁻¹ B + D`,
//! `‖G‖∞ = sup_ω σ_max(G(jω))`. With `R = γ²I − DᵀD` (γ > σ_max(D)) the Hamiltonian
//!
//! ```text
//!   H(γ) = ⎡ A + B R⁻¹ Dᵀ C              γ B R⁻¹ Bᵀ          ⎤
//!          ⎣ −γ⁻¹ Cᵀ (I + D R⁻¹ Dᵀ) C    −(A + B R⁻¹ Dᵀ C)ᵀ ⎦
//! ```
//!
//! (similar to the form of DESIGN.md §4 through `diag(I, γI)`) has the eigenvalue
//! `jω` exactly when γ is a singular value of `G(jω)`, so it has imaginary-axis
//! eigenvalues iff `γ < ‖G‖∞` (Boyd–Balakrishnan–Bruinsma–Steinbuch).
//!
//! **Level-set method** ([`NormMethod::LevelSet`]): a lower bound `γ_lb` from the test
//! frequencies `0`, `∞`, each resonance's `|λ|` (complex poles with damping ratio below
//! one half; and `Im λ` for the better damped of them) or, given a warm-start frequency,
//! that one and the two pole frequencies next to it, each candidate
//! peak polished by a safeguarded secant search on
//! `dσ/dω = Re(uᴴ G'(jω) v)`, `G'(jω) = −j C (jωI − A)⁻² B`; then `H(γ_lb(1 + 2 tol))`
//! is tested (never below `σ_max(D)(1 + 10⁻⁶)`, where `R⁻¹` would swamp the eigenvalues;
//! see `level_set`): no imaginary eigenvalue certifies `‖G‖∞ ≤ γ_lb(1 + 2 tol)`; otherwise
//! σ_max is evaluated at the midpoints of the crossing frequencies (and at a frequency
//! found twice: two crossings closer than the eigenvalues' error). Every interval where
//! σ_max > γ runs between two consecutive crossings and contains their midpoint, so when
//! no midpoint reaches γ the bound is certified all the same. The best midpoint, unless
//! it is within `γ_lb(1 + tol)`, is polished and becomes the new `γ_lb`; the loop goes on
//! while that reaches γ (quadratic convergence). Near-imaginary
//! eigenvalues are accepted with a relative tolerance on `|Re λ|` and confirmed by
//! σ_max evaluations, so spurious candidates only cost evaluations and can never
//! raise the bound: the returned value is always an attained σ_max.
//!
//! The eigenvalues of `H(γ)` come from Van Loan's squared spectrum
//! ([`crate::hamiltonian`], order `n`) when its error scale `ε‖H‖²` is far below the
//! slowest pole's `|λ|²`, and otherwise from the symplectic URV decomposition with the
//! periodic QR algorithm ([`crate::urv`], backward stable with error `ε‖H‖`, about twice
//! as fast as an unstructured solve of order `2n`); always from the latter with
//! [`HamiltonianSolve::Structured`], for loops whose squared spectra are usually in doubt.
//!
//! **Bisection** ([`NormMethod::Bisection`]): the same confirmed Hamiltonian test on
//! `γ = (γ_lo + γ_hi)/2` until `γ_hi − γ_lo ≤ 2 tol γ_lo`.
//!
//! All frequency evaluations use one balanced Hessenberg form of `A`
//! ([`crate::freq::HessenbergSystem`]); the Hamiltonian is built from the balanced
//! model with `B` and `C` scaled by `β, 1/β` so that its off-diagonal blocks have
//! comparable norms, and its states then scaled by powers of two so that the rows of
//! `[A G]` and the columns of `[A; Q]` balance ([`crate::balance::balance_hamiltonian`]; all
//! three leave `G` unchanged). The last matters where large `B` and `C` nearly cancel, as
//! a full-order H∞ controller's states do in its closed loop: balancing `(A, B, C)` alone
//! left `‖H‖ = 1.6·10¹²` on such a paper loop, whose crossing pair near 818 rad/s on a
//! flat response (σ_max within 10⁻⁴ from 0 to 1500 rad/s) the eigen-solve then lost, so
//! that a test from a poor lower bound "certified" a value 8·10⁻⁵ below the norm;
//! with the Hamiltonian balanced, `‖H‖ = 10⁹` and the crossings come out on the axis.
//!
//! Extreme scales are exact: a model whose gain lies outside `2^±300` is computed as
//! `2^g ‖(A, B, 2^−g C, 2^−g D)‖∞`, and one whose poles lie outside `2^±200` in the
//! frequency unit `ω₀ = 2^f` (`G(ω₀ s)`: `A/ω₀`, `B/ω₀`), both scalings by powers of two.
//!
//! **Gradient** at the peak `ω`, with `Z = jωI − A` and `u`, `v` the top singular
//! vectors of `G(jω)`:
//! `∂σ/∂A = Re((CZ⁻¹)ᴴ u vᴴ (Z⁻¹B)ᴴ)`, `∂σ/∂B = Re((CZ⁻¹)ᴴ u vᴴ)`,
//! `∂σ/∂C = Re(u vᴴ (Z⁻¹B)ᴴ)`, `∂σ/∂D = Re(u vᴴ)` (only the last at `ω = ∞`).
//!
//! Discrete-time models (the unit circle instead of the imaginary axis): [`discrete`].

#![allow(clippy::needless_range_loop)] // index loops mirror the formulas

use crate::balance::{balance, balance_hamiltonian, binary_exponent, power_of_two, Balanced};
use crate::eig::{eigenvalue_condition, hessenberg_eigenvalues};
use crate::error::{ensure_positive, Error, Result};
use crate::freq::{check_system, Domain, FreqWorkspace, HessenbergSystem};
use crate::hamiltonian::SquareReduced;
use crate::singular::{largest_singular_value, TopSingular};
use crate::urv::UrvEigenvalues;
use faer::linalg::solvers::Solve;
use faer::{c64, Mat, MatRef, Side};

pub mod discrete;

/// How [`hinf_norm`] searches for the norm.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum NormMethod {
    /// Level-set iteration (quadratic convergence, a few Hamiltonian tests).
    #[default]
    LevelSet,
    /// Plain bisection on the Hamiltonian test (linear convergence).
    Bisection,
}

/// Options of [`hinf_norm`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NormOptions {
    /// Relative tolerance on the norm (default `1e-10`).
    pub tol: f64,
    /// Search method (default level set).
    pub method: NormMethod,
    /// A previous peak frequency (rad/s), e.g. the last iterate's peak inside an
    /// optimisation loop: the level-set search then samples it and the two pole
    /// frequencies next to it instead of every pole's (the Hamiltonian test certifies
    /// the result either way).
    pub warm_frequency: Option<f64>,
    /// Stop at the first attained σ_max at or above this value: the result is then that
    /// lower bound (`≥ stop_above`), not the norm. For callers that only need to know
    /// whether `‖G‖∞ < stop_above`, such as the sufficient-decrease test of a line search.
    /// `None` (the default): the norm to `tol`.
    pub stop_above: Option<f64>,
    /// How the level-set search solves the Hamiltonian eigenvalue problems.
    pub hamiltonian: HamiltonianSolve,
}

/// The eigen-solver of the level-set search's Hamiltonian tests.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum HamiltonianSolve {
    /// Van Loan's squared spectrum (order `n`) where its error scale allows, the structured
    /// solve where it does not or where its result is in doubt (a fallback that repeats the
    /// work).
    #[default]
    Auto,
    /// The structured solve (symplectic URV, periodic QR) every time. For models whose
    /// squared spectra are usually in doubt: the near-all-pass loops of an H∞ optimiser,
    /// whose Hamiltonian has eigenvalues near the axis at every frequency, 0 included.
    Structured,
}

impl Default for NormOptions {
    fn default() -> Self {
        NormOptions {
            tol: 1e-10,
            method: NormMethod::LevelSet,
            warm_frequency: None,
            stop_above: None,
            hamiltonian: HamiltonianSolve::Auto,
        }
    }
}

/// The H∞ norm and where it is attained.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NormResult {
    /// `‖G‖∞` (`f64::INFINITY` when `A` is not strictly stable).
    pub value: f64,
    /// The frequency (rad/s) where σ_max(G(jω)) = `value`; `f64::INFINITY` if the
    /// supremum is at `ω = ∞`. For an unstable or marginal `A`, `|Im λ|` of the pole
    /// that decided it.
    pub peak_frequency: f64,
    /// Number of Hamiltonian eigenvalue problems solved.
    pub iterations: usize,
    /// How the poles of `A` were classified (`classify_poles`).
    pub stability: Stability,
    /// The computed poles' largest signed distance from the stability boundary: `max Re λ(A)`
    /// (rad/s) for a continuous model, `max |λ(A)| − 1` for a discrete one; `−∞` without
    /// states. (A block triangular `A` has the poles of its diagonal blocks: a closed loop's
    /// rightmost pole, when it lies right of every pole of the weights, is the loop's.)
    pub abscissa: f64,
}

/// Where the poles of `A` lie, as far as their computed values can tell.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stability {
    /// Every pole lies left of the axis (inside the unit circle) by more than its error bound.
    Stable,
    /// A pole lies within its error bound of the axis (of the unit circle) and none clearly
    /// beyond it: on the axis to working precision, so the norm is infinite.
    Marginal,
    /// A pole lies beyond the axis (outside the unit circle) by more than its error bound.
    Unstable,
}

impl Stability {
    /// `"stable"`, `"marginal"` or `"unstable"`.
    pub fn name(self) -> &'static str {
        match self {
            Stability::Stable => "stable",
            Stability::Marginal => "marginal",
            Stability::Unstable => "unstable",
        }
    }
}

/// Poles closer to the axis than `√ε ‖H‖_F` have their condition number computed
/// ([`classify_poles`]); the others are decided by their side of it, which only a
/// `κ(λ) > 1/(AXIS_FACTOR √ε)` could overturn.
const CANDIDATE_DISTANCE: f64 = 1.490_116_119_384_765_6e-8; // √ε

/// The multiple of LAPACK's eigenvalue error bound `ε ‖H‖_F κ(λ)` within which a pole
/// counts as on the axis (lossless oscillators and rotations formed in random bases, as
/// in the tests, put their computed poles up to about 1.5 bounds off the axis).
const AXIS_FACTOR: f64 = 4.0;

/// The [`Stability`] of the poles `λ = re + j im` computed from `h` by a backward-stable
/// eigen-solve, with the pole that decided it.
///
/// `distance(λ)` is the signed distance to the stability boundary (`Re λ` for the
/// imaginary axis), in the units of `h`'s eigenvalues; `shift` is `s` when `h = D⁻¹AD − sI`
/// was formed from the data `A` (1 for the delta form of a discrete model, else 0). The
/// computed poles are exact for `H + E` with `‖E‖ ≲ ε ‖D⁻¹AD‖_F ≤ ε (‖H‖_F + s√n)`: the
/// eigen-solve's backward error and the rounding of `A`'s entries, both scaled by the
/// balancing `D`. A pole is on the boundary when `|distance| ≤ τ(λ) = AXIS_FACTOR · ε
/// (‖H‖_F + s√n) κ(λ)` ([`eigenvalue_condition`]), the first-order bound on how far the
/// computed pole may sit from the true one (the error bound of LAPACK's `dgeevx`,
/// `ε ‖H‖ / rcond(λ)`); the boundary is crossed when some pole has `distance > τ(λ)`.
/// Only poles within [`CANDIDATE_DISTANCE`]` · (‖H‖_F + s√n)` of the boundary need `κ(λ)`
/// (one LU each); the others are stable or unstable by the sign of `distance`. A
/// lossless oscillator in any basis is therefore `Marginal`, whatever side of the axis
/// rounding put its poles.
pub(crate) fn classify_poles(
    h: MatRef<'_, f64>,
    shift: f64,
    poles: impl Iterator<Item = c64>,
    distance: impl Fn(c64) -> f64,
) -> (Stability, c64) {
    let h_norm = (0..h.ncols()).flat_map(|j| (0..h.nrows()).map(move |i| h[(i, j)].powi(2))).sum::<f64>().sqrt();
    let data_norm = h_norm + shift * (h.nrows() as f64).sqrt();
    let unit = AXIS_FACTOR * f64::EPSILON * data_norm;
    let mut decision = (Stability::Stable, c64::new(0.0, 0.0));
    for lambda in poles.filter(|p| p.im >= 0.0) {
        let d = distance(lambda);
        if d.abs() > CANDIDATE_DISTANCE * data_norm {
            if d > 0.0 {
                return (Stability::Unstable, lambda);
            }
            continue;
        }
        let tolerance = unit * eigenvalue_condition(h, lambda);
        if d > tolerance {
            return (Stability::Unstable, lambda);
        }
        if d >= -tolerance && decision.0 == Stability::Stable {
            decision = (Stability::Marginal, lambda);
        }
    }
    decision
}

/// Gradient of σ_max(G(jω)) with respect to the four model matrices.
#[derive(Debug, Clone)]
pub struct NormGradient {
    /// `∂σ/∂A` (n×n).
    pub a: Mat<f64>,
    /// `∂σ/∂B` (n×m).
    pub b: Mat<f64>,
    /// `∂σ/∂C` (p×n).
    pub c: Mat<f64>,
    /// `∂σ/∂D` (p×m).
    pub d: Mat<f64>,
}

const MAX_ITERATIONS: usize = 100;

/// The relative distance above σ_max(D) below which no level-set test is taken
/// ([`level_set`]): there `R = γ²I − DᵀD` has condition ≈ `1/(2 SINGULAR_GAP)`.
const SINGULAR_GAP: f64 = 1e-6;

/// The factor by which [`balance_hamiltonian`] must shrink `‖H‖_F` for the Hamiltonian test
/// to take its scaling. Below it the model's own balancing stays: the test's acceptance band
/// (`10⁴ ε‖H‖`) absorbs a smaller excess, and the searches that call the test thousands of
/// times keep their paths (on the fixed-order search's loops of the paper plant the scaling
/// shrank `‖H‖` by less than 1 % in half the evaluations and by more than 4× in 2 of 1813;
/// taking it in all of them changed the order-2 search's path on the 8-element beam, to a
/// local optimum 14 % worse). The full-order paper loops it is made for shrink 1600×.
const HAMILTONIAN_BALANCE_GAIN: f64 = 16.0;

/// The damping ratio `−Re λ/|λ|` below which a pole is a resonance, whose frequency a cold
/// search samples for its first lower bound. A real or well-damped pole rarely holds the peak
/// (in 60 full-order paper loops of the Monte Carlo bench, once, 0.3 % above the resonance
/// next to it), and the Hamiltonian test finds a peak elsewhere from the first bound (a
/// search from `ω = 0` alone gave the same norms, to 2·10⁻¹¹, on 200 random modal systems
/// and 2000 paper loops); the full-order paper loops have 34 real poles among 72, and
/// skipping them halved the σ_max evaluations (about 40 to 18).
const RESONANT_DAMPING: f64 = 0.5;

/// In a warm-started search, the runner-up test frequency and the warm start are polished by
/// [`Evaluator::refine`] before the first Hamiltonian test only when their σ_max is at least
/// this fraction of the bound. Kept for the optimisers' paths: their searches are sensitive to
/// the last digits of each norm (with [`COLD_REFINE_FRACTION`] here too, the order-2 search
/// on the 8-element beam of `bench_hifoo.py` ended 1.330× the full-order γ instead of 1.134×).
const REFINE_FRACTION: f64 = 0.5;

/// [`REFINE_FRACTION`] for a cold search (every resonance sampled): the runner-up is polished
/// only when its σ_max is within 3 % of the best one's. Further below, its polished peak rarely
/// beats the best one's, and the Hamiltonian test finds it when it does (1000 full-order
/// Monte Carlo loops of the paper: 1054 Hamiltonian tests instead of 1050, norms the same to
/// 1.4·10⁻¹³, 3 % less time than with 0.5).
const COLD_REFINE_FRACTION: f64 = 0.97;

/// σ_max evaluations (with slopes) on the Hessenberg form, at `jω` or (discrete) `e^{jωT}`.
struct Evaluator {
    sys: HessenbergSystem,
    domain: Domain,
    ws: FreqWorkspace,
    g: Mat<c64>,
    y: Vec<c64>,
    top: TopSingular,
}

impl Evaluator {
    fn new(sys: HessenbergSystem, domain: Domain) -> Self {
        let ws = sys.workspace();
        let g = Mat::zeros(sys.n_outputs(), sys.n_inputs());
        let y = vec![c64::new(0.0, 0.0); sys.n_states()];
        Evaluator { sys, domain, ws, g, y, top: TopSingular::default() }
    }

    /// The largest frequency of the search: `∞`, or the Nyquist frequency `π/T`.
    fn limit(&self) -> f64 {
        match self.domain {
            Domain::Continuous => f64::INFINITY,
            Domain::Discrete { dt } => std::f64::consts::PI / dt,
        }
    }

    fn sigma(&mut self, omega: f64) -> Result<f64> {
        self.sys.response_in(self.domain, omega, &mut self.ws, self.g.as_mut())?;
        Ok(self.top.compute(self.g.as_ref(), false))
    }

    /// σ_max(G(jω)) and dσ/dω (discrete: σ_max(G(e^{jωT})) and its slope in ω).
    fn sigma_and_slope(&mut self, omega: f64) -> Result<(f64, f64)> {
        self.sys.response_in(self.domain, omega, &mut self.ws, self.g.as_mut())?;
        let s = self.top.compute(self.g.as_ref(), true);
        let (u, v) = (&self.top.u, &self.top.v);
        let (n, m, p) = (self.sys.n_states(), self.sys.n_inputs(), self.sys.n_outputs());
        // y = Z⁻¹ (X v), X = Z⁻¹ B̃.
        for i in 0..n {
            let mut acc = c64::new(0.0, 0.0);
            for q in 0..m {
                acc += self.ws.solution(i, q) * v[q];
            }
            self.y[i] = acc;
        }
        self.ws.solve_vector(&mut self.y);
        // dσ/dω = Re(uᴴ (dG/dω) v) with dG/dω = −C̃ Z⁻² B̃ · ds/dω: ds/dω = j gives
        // Re(−j uᴴ C̃ y) = Im(uᴴ C̃ y); for z = e^{jωT}, dz/dω = jTz gives T·Im(z uᴴ C̃ y).
        let mut acc = c64::new(0.0, 0.0);
        for r in 0..p {
            let mut cy = c64::new(0.0, 0.0);
            for i in 0..n {
                cy += self.y[i] * self.sys.c[(r, i)];
            }
            acc += u[r].conj() * cy;
        }
        let slope = match self.domain {
            Domain::Continuous => acc.im,
            Domain::Discrete { dt } => {
                let theta = omega * dt;
                dt * (c64::new(theta.cos(), theta.sin()) * acc).im
            }
        };
        Ok((s, slope))
    }

    /// Polishes a local maximum of σ_max near `omega` (safeguarded secant on dσ/dω),
    /// stopping once the quadratic model predicts a further gain below `gain_tol · σ`
    /// (and the slope is shrinking) or the step is at rounding level.
    /// The search stays in `(0, limit)` (`limit` = ∞ or the Nyquist frequency, where
    /// σ_max is stationary by symmetry).
    fn refine(&mut self, omega: f64, gain_tol: f64) -> Result<(f64, f64)> {
        let limit = self.limit();
        if omega == 0.0 || !omega.is_finite() || omega >= limit || self.sys.n_states() == 0 {
            return Ok((omega, self.sigma(omega)?));
        }
        let (mut w0, (mut f0, mut d0)) = (omega, self.sigma_and_slope(omega)?);
        if d0 == 0.0 || !d0.is_finite() {
            return Ok((w0, f0));
        }
        let mut w1 = (w0 * (1.0 + 1e-6 * d0.signum())).min(limit);
        let (mut f1, mut d1) = self.sigma_and_slope(w1)?;
        if f1 < f0 {
            std::mem::swap(&mut w0, &mut w1);
            std::mem::swap(&mut f0, &mut f1);
            std::mem::swap(&mut d0, &mut d1);
        }
        for _ in 0..60 {
            let curvature = (d1 - d0) / (w1 - w0);
            if curvature < 0.0 && d1.abs() <= d0.abs() && d1 * d1 <= -2.0 * curvature * gain_tol * f1 {
                break;
            }
            let mut step = if curvature < 0.0 { -d1 / curvature } else { 4.0 * (w1 - w0).abs() * d1.signum() };
            if !step.is_finite() {
                break;
            }
            step = step.clamp(-0.5 * w1, w1.min(0.5 * (limit - w1)));
            if curvature >= 0.0 && (d1 * step).abs() <= gain_tol * f1 {
                // No concave model and a first-order gain over the next (expanding) step
                // below the tolerance: a plateau (e.g. an all-pass closed loop), where the
                // slope is rounding noise and further steps only cost evaluations.
                break;
            }
            if step.abs() <= 1e-14 * w1 {
                break;
            }
            let mut accepted = None;
            for _ in 0..8 {
                let w2 = w1 + step;
                let (f2, d2) = self.sigma_and_slope(w2)?;
                if f2 >= f1 {
                    accepted = Some((w2, f2, d2));
                    break;
                }
                step *= 0.5;
                if step.abs() <= 1e-14 * w1 {
                    break;
                }
            }
            let Some((w2, f2, d2)) = accepted else { break };
            (w0, d0) = (w1, d1);
            (w1, f1, d1) = (w2, f2, d2);
            if d1 == 0.0 {
                break;
            }
        }
        Ok((w1, f1))
    }
}

/// Top singular value and vectors `(u, σ, v)` of a complex matrix.
fn top_singular_triplet(g: MatRef<'_, c64>) -> Result<(Vec<c64>, f64, Vec<c64>)> {
    let mut top = TopSingular::default();
    let s = top.compute(g, true);
    if !s.is_finite() {
        return Err(Error::Numerical("the frequency response is not finite".into()));
    }
    Ok((top.u, s, top.v))
}

/// The Hamiltonian test on a balanced model.
struct Hamiltonian {
    a: Mat<f64>,
    b: Mat<f64>,
    /// `B Bᵀ`, `Cᵀ C`, `Dᵀ C`, `Dᵀ D` (the last two empty when `D = 0`).
    bbt: Mat<f64>,
    ctc: Mat<f64>,
    dtc: Mat<f64>,
    dtd: Mat<f64>,
    /// `H₁₁ = A + B R⁻¹ Dᵀ C` (unused when `D = 0`: then `H₁₁ = A`).
    h11: Mat<f64>,
    /// The symmetrised off-diagonal blocks `G`, `Q` of `H(γ)`.
    g: Mat<f64>,
    q: Mat<f64>,
    /// The square-reduced workspace, made on the first attempt.
    sqr: Option<SquareReduced>,
    /// The structured eigen-solver (symplectic URV, periodic QR), made on first use.
    urv: Option<UrvEigenvalues>,
    /// Number of square-reduced attempts that fell back to the structured solve.
    fallbacks: usize,
    /// `Some(|λ_min(A)|²)`: try the square-reduced eigenvalues first when their error
    /// scale `8nε‖H‖²` is below a thousandth of it; `None`: always the structured solve.
    squaring: Option<f64>,
    d_is_zero: bool,
}

impl Hamiltonian {
    /// The test of `(a, b, c, d)`, whose states it rescales first ([`balance_hamiltonian`]).
    fn new(
        mut a: Mat<f64>,
        mut b: Mat<f64>,
        mut c: Mat<f64>,
        d: MatRef<'_, f64>,
        squaring: Option<f64>,
        d_is_zero: bool,
    ) -> Self {
        let n = a.nrows();
        let (mut bbt, mut ctc) = (&b * b.transpose(), c.transpose() * &c);
        balance_hamiltonian(&mut a, &mut b, &mut c, &mut bbt, &mut ctc, HAMILTONIAN_BALANCE_GAIN);
        let (dtc, dtd) = if d_is_zero { (Mat::new(), Mat::new()) } else { (d.transpose() * &c, d.transpose() * d) };
        Hamiltonian {
            bbt,
            ctc,
            dtc,
            dtd,
            h11: Mat::new(),
            a,
            b,
            g: Mat::zeros(n, n),
            q: Mat::zeros(n, n),
            sqr: None,
            urv: None,
            fallbacks: 0,
            squaring,
            d_is_zero,
        }
    }

    /// Sorted frequencies `ω ≥ 0` of the (near-)imaginary eigenvalues `jω` of `H(γ)`.
    fn crossings(&mut self, gamma: f64) -> Result<Vec<f64>> {
        let n = self.a.nrows();
        let m = self.b.ncols();
        let (g, q) = (&mut self.g, &mut self.q);
        if self.d_is_zero {
            // H₁₁ = A, H₁₂ = γ⁻¹ B Bᵀ, H₂₁ = −γ⁻¹ Cᵀ C (symmetrised in place).
            symmetric_part(g, &self.bbt, 1.0 / gamma);
            symmetric_part(q, &self.ctc, -1.0 / gamma);
        } else {
            let r = Mat::<f64>::from_fn(m, m, |i, j| if i == j { gamma * gamma } else { 0.0 }) - &self.dtd;
            let llt = r.llt(Side::Lower).map_err(|_| {
                Error::Numerical(format!("γ = {gamma} is not above σ_max(d): γ²I − dᵀd is not positive definite"))
            })?;
            let w = llt.solve(&self.dtc); // R⁻¹ Dᵀ C
            let v = llt.solve(self.b.transpose()); // R⁻¹ Bᵀ
            self.h11 = &self.a + &self.b * &w;
            let h12 = &self.b * &v * faer::Scale(gamma);
            let h21 = (&self.ctc + self.dtc.transpose() * &w) * faer::Scale(-1.0 / gamma);
            // Scaling by 1 is exact: 0.5 (h_ij + h_ji).
            symmetric_part(g, &h12, 1.0);
            symmetric_part(q, &h21, 1.0);
        }
        let h11 = if self.d_is_zero { self.a.as_ref() } else { self.h11.as_ref() };
        let (g, q) = (&self.g, &self.q);
        let hnorm2 = 2.0 * h11.squared_norm_l2() + g.squared_norm_l2() + q.squared_norm_l2();
        let hnorm = hnorm2.sqrt();
        let abs_tol = 1e4 * f64::EPSILON * hnorm;
        let band = |re: f64, im: f64| 1e-6 * re.hypot(im) + abs_tol;
        // Square-reduced eigenvalues μ = λ² (λ = √μ, Re λ ≥ 0). An error `err` in μ moves
        // λ by `err/(2|λ|)`, or by up to `√err` for a nearly double μ (two crossings about
        // to merge), so candidates get that slack (spurious ones only cost σ evaluations);
        // when `|λ|` is so small that 16 times the slack could hide a crossing, or some μ
        // is not even known to three digits, the structured eigen-solve decides.
        // The squared spectrum is not even tried when its error scale already swamps the
        // slowest pole (‖H‖² ≫ |λ|²: the spectrum spans too many decades).
        let predicted = SquareReduced::error_scale(n, hnorm2);
        let attempt = matches!(self.squaring, Some(floor) if 1e3 * predicted < floor);
        let mut omegas = Vec::new();
        let mut doubtful = !attempt;
        if attempt {
            let sqr = self.sqr.get_or_insert_with(|| SquareReduced::reused(n));
            sqr.compute(h11, g.as_ref(), q.as_ref())?;
            let err = sqr.error_bound();
            for (re, im) in sqr.squares() {
                let lam = c64::new(re, im).sqrt();
                let (a, w) = (lam.re.abs(), lam.im.abs());
                let simple = err / lam.norm().max(f64::MIN_POSITIVE);
                if a <= band(a, w) + simple.max(err.sqrt()) {
                    omegas.push(w);
                } else if a <= band(a, w) + 16.0 * simple {
                    doubtful = true;
                }
                // A μ known to less than three digits may be a lost crossing: H spans too
                // many decades (‖H‖² ≫ |λ|²) for the squared spectrum.
                doubtful |= re.hypot(im) <= 1e3 * err;
            }
        }
        if doubtful {
            self.fallbacks += usize::from(attempt);
            let urv = self.urv.get_or_insert_with(|| UrvEigenvalues::reused(n));
            urv.compute(h11, g.as_ref(), q.as_ref())?;
            // Two crossings closer than the error (the pair around a flat bump, or one near 0
            // and its mirror) make a nearly double eigenvalue, which an error ε‖H‖ moves by up
            // to √ε‖H‖, off the axis as a quadruple ±a ± jω: its frequency, found twice, is
            // then evaluated itself ([`best_midpoint`]). COMPleib REA1's order-1 loop, a bump
            // 2·10⁻⁵ high at 0.12 rad/s with ‖H‖ = 9·10⁶, came out as ±0.077 ± 0.139j.
            let near_double = f64::EPSILON.sqrt() * hnorm;
            omegas = urv
                .pairs()
                .filter(|&(re, im)| im >= 0.0 && re.abs() <= band(re, im) + near_double)
                .map(|(_, im)| im)
                .collect();
        }
        // Repeats are kept: a frequency found twice is a pair of crossings too close for the
        // eigen-solve to separate (a near-imaginary quadruple ±a ± jω), see [`best_midpoint`].
        omegas.sort_by(f64::total_cmp);
        Ok(omegas)
    }
}

/// `out ← ½ (s M + s Mᵀ)`, entry by entry `½ (m_ij s + m_ji s)` (square, column-major):
/// formed once on and above the diagonal and mirrored, since the sum commutes.
fn symmetric_part(out: &mut Mat<f64>, m: &Mat<f64>, s: f64) {
    for j in 0..m.ncols() {
        let m_j = m.col_as_slice(j);
        for i in 0..=j {
            let x = 0.5 * (m_j[i] * s + m.col_as_slice(i)[j] * s);
            (out[(i, j)], out[(j, i)]) = (x, x);
        }
    }
}

impl Drop for Hamiltonian {
    fn drop(&mut self) {
        if let Some(urv) = self.urv.take() {
            urv.recycle();
        }
        if let Some(sqr) = self.sqr.take() {
            sqr.recycle();
        }
    }
}

fn check_options(opts: &NormOptions) -> Result<()> {
    ensure_positive("tol", opts.tol)?;
    if opts.tol >= 1.0 {
        return Err(Error::input("tol", format!("must be < 1, got {}", opts.tol)));
    }
    if let Some(w) = opts.warm_frequency {
        if w.is_nan() || w < 0.0 {
            return Err(Error::input("warm_frequency", format!("must be ≥ 0, got {w}")));
        }
    }
    if opts.stop_above.is_some_and(f64::is_nan) {
        return Err(Error::input("stop_above", "must not be NaN"));
    }
    Ok(())
}

fn is_zero(m: MatRef<'_, f64>) -> bool {
    (0..m.ncols()).all(|j| (0..m.nrows()).all(|i| m[(i, j)] == 0.0))
}

/// `σ_max(d)` of a real matrix (0 for a zero or empty one, without a decomposition).
fn feedthrough_gain(d: MatRef<'_, f64>) -> Result<f64> {
    if is_zero(d) {
        return Ok(0.0);
    }
    largest_singular_value(d.map(|&x| c64::new(x, 0.0)).as_ref())
}

/// `‖G‖∞` of `(A, B, C, D)` to the relative tolerance `opts.tol`, with its peak frequency.
///
/// Returns `value = f64::INFINITY` (not an error) when `A` has an eigenvalue with
/// `Re λ ≥ 0`. Errors: [`Error::InvalidInput`] for bad shapes, non-finite entries or
/// options; [`Error::Numerical`] if an eigenvalue problem fails.
pub fn hinf_norm(
    a: MatRef<'_, f64>,
    b: MatRef<'_, f64>,
    c: MatRef<'_, f64>,
    d: MatRef<'_, f64>,
    opts: &NormOptions,
) -> Result<NormResult> {
    check_system(a, b, c, d)?;
    check_options(opts)?;
    continuous_norm(a, b, c, d, opts, true)
}

/// Gains (the largest σ_max at the test frequencies) inside which the Hamiltonian is
/// formed as given: `γ²` and `γ⁻¹ CᵀC` stay far from overflow and underflow.
const GAIN_RANGE: (f64, f64) = (power_of_two(-300), power_of_two(300));

/// Poles (by the balanced `A`'s largest entry) inside which the frequencies are kept:
/// the squared spectra and `‖H‖²` stay in range.
const FREQUENCY_RANGE: (f64, f64) = (power_of_two(-200), power_of_two(200));

/// 1, or the power of two nearest `x > 0` when `x` lies outside `range`.
fn unit_outside(x: f64, (lo, hi): (f64, f64)) -> f64 {
    if x > 0.0 && x.is_finite() && !(lo..=hi).contains(&x) {
        power_of_two(binary_exponent(x))
    } else {
        1.0
    }
}

/// Largest entry magnitude of `m` (0 for an empty matrix).
fn max_abs(m: MatRef<'_, f64>) -> f64 {
    (0..m.ncols()).flat_map(|j| (0..m.nrows()).map(move |i| m[(i, j)].abs())).fold(0.0, f64::max)
}

/// [`hinf_norm`] on a validated model. Outside [`FREQUENCY_RANGE`] the balanced model runs
/// in the frequency unit `ω₀ = 2^f` (`A/ω₀`, `B/ω₀`: `G'(s) = G(ω₀ s)`, the same norm);
/// outside [`GAIN_RANGE`] (when `rescale`) the norm is that of `2^−g (C, D)` times `2^g`.
/// Both scalings are exact, and neither applies to models inside the ranges.
fn continuous_norm(
    a: MatRef<'_, f64>,
    b: MatRef<'_, f64>,
    c: MatRef<'_, f64>,
    d: MatRef<'_, f64>,
    opts: &NormOptions,
    rescale: bool,
) -> Result<NormResult> {
    let (n, m, p) = (a.nrows(), b.ncols(), c.nrows());
    if n == 0 || m == 0 || p == 0 {
        return static_or_empty_norm(a, d, |b, c, d| continuous_norm(a, b, c, d, opts, false));
    }
    let d_is_zero = is_zero(d);
    let sigma_d = feedthrough_gain(d)?;
    let mut bal = balance(a, b, c);
    let unit = unit_outside(max_abs(bal.a.as_ref()), FREQUENCY_RANGE);
    if unit != 1.0 {
        let inv = 1.0 / unit;
        bal.a = &bal.a * faer::Scale(inv);
        bal.b = &bal.b * faer::Scale(inv);
    }
    let opts = &NormOptions { warm_frequency: opts.warm_frequency.map(|w| w / unit), ..*opts };
    scale_sides(&mut bal);
    let mut ev = Evaluator::of_balanced(&bal, d, Domain::Continuous);
    // The poles, from the Hessenberg form the frequency evaluations use.
    let (mut pole_re, mut pole_im) = (vec![0.0; n], vec![0.0; n]);
    hessenberg_eigenvalues(ev.sys.h.as_ref(), &mut pole_re, &mut pole_im)?;
    let poles = || pole_re.iter().copied().zip(pole_im.iter().copied());
    let abscissa = pole_re.iter().copied().fold(f64::NEG_INFINITY, f64::max) * unit;
    let pole_values = poles().map(|(re, im)| c64::new(re, im));
    let (stability, decisive) = classify_poles(ev.sys.h.as_ref(), 0.0, pole_values, |lambda| lambda.re);
    if stability != Stability::Stable {
        return Ok(NormResult {
            value: f64::INFINITY,
            peak_frequency: decisive.im * unit,
            iterations: 0,
            stability,
            abscissa,
        });
    }
    if (is_zero(b) || is_zero(c)) && sigma_d == 0.0 {
        return Ok(NormResult { value: 0.0, peak_frequency: 0.0, iterations: 0, stability, abscissa });
    }

    if let (Some(bound), Some(w)) = (opts.stop_above, opts.warm_frequency) {
        // A bound reached at the warm start needs no other frequency (a rejected trial point).
        let s = ev.sigma(w)?;
        if s.is_finite() && s >= bound {
            return Ok(NormResult { value: s, peak_frequency: w * unit, iterations: 0, stability, abscissa });
        }
    }
    // Test frequencies: 0, each pole's |λ| (and Im λ when clearly different). A cold search
    // evaluates those of the resonances ([`RESONANT_DAMPING`]); with a warm start, those next
    // to it ([`near_warm`]) and the warm start itself.
    let mut tests = vec![0.0];
    let mut resonances = vec![0.0];
    for (re, im) in poles() {
        if im >= 0.0 {
            let modulus = re.hypot(im);
            let resonant = im > 0.0 && -re < RESONANT_DAMPING * modulus;
            for w in [Some(modulus), (im > 0.0 && im < 0.99 * modulus).then_some(im)].into_iter().flatten() {
                tests.push(w);
                if resonant {
                    resonances.push(w);
                }
            }
        }
    }
    let evaluated = match opts.warm_frequency {
        Some(w) if opts.method == NormMethod::LevelSet => near_warm(&tests, w),
        _ => resonances,
    };
    tests.extend(opts.warm_frequency);
    let tested = evaluated.into_iter().chain(opts.warm_frequency).collect();
    let samples = sample(&mut ev, tested, Some(sigma_d), refine_fraction(opts))?;
    let lower = samples[0].0;
    if rescale {
        // The gain's binary exponent: from `lower`, or, when σ_max underflowed at every
        // test frequency or overflowed at one, from the entries (|C|·|B|/|A|).
        let g = if lower > 0.0 && lower.is_finite() {
            (!(GAIN_RANGE.0..=GAIN_RANGE.1).contains(&lower)).then(|| binary_exponent(lower))
        } else {
            let e = |m: MatRef<'_, f64>| binary_exponent(max_abs(m).max(f64::MIN_POSITIVE));
            (!is_zero(c) && !is_zero(b)).then(|| (e(c) + e(b) - e(a)).clamp(-1022, 1022))
        };
        if let Some(g) = g.filter(|&g| g != 0) {
            let down = power_of_two(-g);
            let (cs, ds) = (c * faer::Scale(down), d * faer::Scale(down));
            let original = NormOptions {
                warm_frequency: opts.warm_frequency.map(|w| w * unit),
                stop_above: opts.stop_above.map(|s| s * down),
                ..*opts
            };
            let r = continuous_norm(a, b, cs.as_ref(), ds.as_ref(), &original, false)?;
            return Ok(NormResult { value: r.value * power_of_two(g), ..r });
        }
    }
    // Bisection (the conservative reference) always takes the structured eigen-solve: its γ
    // come arbitrarily close to ‖G‖∞ from below, where the square-reduced error of a
    // low-frequency crossing pair is largest.
    let slowest = poles().map(|(re, im)| re * re + im * im).fold(f64::INFINITY, f64::min);
    let squaring =
        (opts.method == NormMethod::LevelSet && opts.hamiltonian == HamiltonianSolve::Auto).then_some(slowest);
    let mut ham = Hamiltonian::new(bal.a, bal.b, bal.c, d, squaring, d_is_zero);
    let (value, peak, iterations) = level_set(&mut ev, samples, &tests, |gamma| ham.crossings(gamma), sigma_d, opts)?;
    Ok(NormResult { value, peak_frequency: peak * unit, iterations: iterations + ham.fallbacks, stability, abscissa })
}

/// The norm of a model without states (`σ_max(D)`) or without inputs or outputs (0,
/// whatever `A` is), with the stability of `A` decided all the same: by `norm` (the
/// continuous or discrete search) on `A` with a zero input and output.
pub(crate) fn static_or_empty_norm(
    a: MatRef<'_, f64>,
    d: MatRef<'_, f64>,
    norm: impl FnOnce(MatRef<'_, f64>, MatRef<'_, f64>, MatRef<'_, f64>) -> Result<NormResult>,
) -> Result<NormResult> {
    let n = a.nrows();
    let (stability, abscissa) = if n == 0 {
        (Stability::Stable, f64::NEG_INFINITY)
    } else {
        let zero = |rows, cols| Mat::<f64>::zeros(rows, cols);
        let poles = norm(zero(n, 1).as_ref(), zero(1, n).as_ref(), zero(1, 1).as_ref())?;
        (poles.stability, poles.abscissa)
    };
    Ok(NormResult { value: feedthrough_gain(d)?, peak_frequency: 0.0, iterations: 0, stability, abscissa })
}

/// `(A, B, C)` balanced ([`balance`]) with the input and output sides scaled by `β, 1/β`
/// ([`scale_sides`]; both leave `G` unchanged).
fn balance_sides(a: MatRef<'_, f64>, b: MatRef<'_, f64>, c: MatRef<'_, f64>) -> Balanced {
    let mut bal = balance(a, b, c);
    scale_sides(&mut bal);
    bal
}

/// β-balances the input and output sides of a balanced model: `‖βB‖ = ‖C/β‖`.
fn scale_sides(bal: &mut Balanced) {
    let (n, m, p) = (bal.a.nrows(), bal.b.ncols(), bal.c.nrows());
    let (nb, nc) = (bal.b.norm_l2(), bal.c.norm_l2());
    let beta = if nb > 0.0 && nc > 0.0 { (nc / nb).sqrt() } else { 1.0 };
    let (bb, cc) = (&mut bal.b, &mut bal.c);
    let inv_beta = 1.0 / beta;
    for j in 0..m {
        for i in 0..n {
            bb[(i, j)] *= beta;
        }
    }
    for j in 0..n {
        for i in 0..p {
            cc[(i, j)] *= inv_beta;
        }
    }
}

impl Evaluator {
    /// The evaluator of a [`balance_sides`] model in `domain`: σ_max and its slope of `Gᵀ`
    /// are those of `G`, so it evaluates with `min(m, p)` right-hand sides.
    fn of_balanced(bal: &Balanced, d: MatRef<'_, f64>, domain: Domain) -> Self {
        let sys = HessenbergSystem::from_balanced(bal.a.clone(), bal.b.clone(), bal.c.clone(), d.to_owned());
        let sys = if d.nrows() < d.ncols() { sys.transposed() } else { sys };
        Evaluator::new(sys, domain)
    }
}

/// The test frequencies a warm-started level-set search evaluates: `0` and the pole
/// frequencies of `tests` next to the warm frequency `w` (the closest at or below it and
/// above it; `w` itself is added by the caller).
///
/// A warm start is the peak of a nearby model (an optimiser's last iterate), so the peak
/// sits at `w` or at the resonance it moved with, and the Hamiltonian test finds any other
/// that is higher: the remaining poles' σ_max evaluations buy nothing there. Where the
/// peak may have moved to another resonance (Monte Carlo samples of ±25 % parameters), a
/// cold search's lower bound from every pole saves Hamiltonian tests that cost more.
fn near_warm(tests: &[f64], w: f64) -> Vec<f64> {
    let below = tests.iter().copied().filter(|&t| t <= w).fold(0.0, f64::max);
    let above = tests.iter().copied().filter(|&t| t > w).fold(f64::INFINITY, f64::min);
    [0.0, below, above].into_iter().filter(|t| t.is_finite()).collect()
}

/// `(σ_max, ω)` at the test frequencies `tests` (sorted, near-duplicates dropped) and
/// `at_infinity` = σ_max(D) at `ω = ∞` if given, largest first — wherever σ_max can come
/// within the fraction `keep` of the largest one; the others are left out.
///
/// [`level_set`] reads the best sample and those within its refine fraction of it
/// ([`refine_fraction`], passed as `keep`). Each response's Frobenius norm bounds its
/// σ_max, `σ_max(G) ≤ ‖G‖_F`, so the responses are taken first and σ_max only in the order
/// of their bounds until a bound falls below `keep` times the best σ_max so far (less a
/// relative `10⁻¹²` for the rounding of both): the samples that matter, and their order,
/// are those of evaluating σ_max everywhere.
fn sample(ev: &mut Evaluator, mut tests: Vec<f64>, at_infinity: Option<f64>, keep: f64) -> Result<Vec<(f64, f64)>> {
    tests.sort_by(f64::total_cmp);
    tests.dedup_by(|x, y| (*x - *y).abs() <= 1e-9 * x.abs().max(*y));
    let (p, m) = (ev.g.nrows(), ev.g.ncols());
    let mut responses = Vec::with_capacity(tests.len() * p * m);
    let mut bounds = Vec::with_capacity(tests.len());
    for &w in &tests {
        ev.sys.response_in(ev.domain, w, &mut ev.ws, ev.g.as_mut())?;
        let mut squares = 0.0;
        for j in 0..m {
            for &z in ev.g.col_as_slice(j) {
                squares += z.re * z.re + z.im * z.im;
            }
            responses.extend_from_slice(ev.g.col_as_slice(j));
        }
        bounds.push(squares.sqrt());
    }
    let mut order: Vec<usize> = (0..tests.len()).collect();
    order.sort_by(|&x, &y| bounds[y].total_cmp(&bounds[x]));
    let mut best = at_infinity.unwrap_or(0.0);
    let mut exact = vec![None; tests.len()];
    for c in order {
        if bounds[c] < keep * (1.0 - 1e-12) * best {
            break;
        }
        let g = MatRef::from_column_major_slice(&responses[c * p * m..(c + 1) * p * m], p, m);
        let s = ev.top.compute(g, false);
        exact[c] = Some(s);
        best = best.max(s);
    }
    let mut samples: Vec<(f64, f64)> = tests.iter().zip(&exact).filter_map(|(&w, s)| s.map(|s| (s, w))).collect();
    if let Some(sigma_d) = at_infinity {
        samples.push((sigma_d, f64::INFINITY));
    }
    samples.sort_by(|x, y| y.0.total_cmp(&x.0));
    Ok(samples)
}

/// The fraction of the bound within which [`level_set`] polishes the runner-up test frequency
/// and the warm start: [`REFINE_FRACTION`] with a warm start, else [`COLD_REFINE_FRACTION`].
fn refine_fraction(opts: &NormOptions) -> f64 {
    if opts.warm_frequency.is_some() {
        REFINE_FRACTION
    } else {
        COLD_REFINE_FRACTION
    }
}

/// The level-set or bisection search of the module docs from the [`sample`]s (largest
/// first), with `crossings(γ)` the sorted frequencies at which γ is a singular value of the
/// response, and `sigma_d` the σ_max of the feedthrough of the Hamiltonian's model: `(value,
/// peak frequency, Hamiltonian tests)`.
///
/// The Hamiltonian holds `R⁻¹ = (γ²I − DᵀD)⁻¹`, whose norm grows like `1/(γ² − σ_max(D)²)`,
/// and its eigenvalues' errors with it: at `γ = σ_max(D)(1 + 2 tol)` a crossing can be lost
/// altogether (a response that stays just below σ_max(D) except for a small bump, as
/// optimised loops have). A level-set test is therefore never taken below
/// `σ_max(D)(1 + SINGULAR_GAP)`; when such a raised test certifies the bound, the norm lies
/// within `SINGULAR_GAP` of the attained value, and [`sweep_for_peak`] looks for a peak in
/// that band, over the range of the test frequencies `span` (every pole's, also when only
/// some of them were sampled).
fn level_set(
    ev: &mut Evaluator,
    samples: Vec<(f64, f64)>,
    span: &[f64],
    mut crossings: impl FnMut(f64) -> Result<Vec<f64>>,
    sigma_d: f64,
    opts: &NormOptions,
) -> Result<(f64, f64, usize)> {
    let (mut lower, mut peak) = samples[0];
    if lower == 0.0 {
        return Err(Error::Numerical("σ_max(G(jω)) vanished at every test frequency".into()));
    }
    let mut iterations = 0;
    let reached = |lower: f64| opts.stop_above.is_some_and(|bound| lower >= bound);
    // Polishing beyond a small fraction of the tolerance buys nothing: the Hamiltonian test at
    // γ = lower·(1 + 2 tol) certifies the bound either way.
    let gain_tol = 1e-4 * opts.tol;
    if reached(lower) {
        return Ok((lower, peak, iterations));
    }

    match opts.method {
        NormMethod::LevelSet => {
            // The best test frequency is polished; the runner-up and the warm start only
            // when their σ_max comes within a fraction of the bound so far (REFINE_FRACTION,
            // COLD_REFINE_FRACTION: a peak whose σ at the nearby pole is that far below is
            // rare, and the Hamiltonian test finds it anyway), and each frequency once.
            let warm = opts.warm_frequency.and_then(|w| samples.iter().find(|s| s.1 == w).copied());
            let mut polished: Vec<f64> = Vec::with_capacity(3);
            let fraction = refine_fraction(opts);
            for (k, (s, w)) in samples.iter().take(2).copied().chain(warm).enumerate() {
                if reached(lower) {
                    break;
                }
                if polished.contains(&w) || (k > 0 && s < fraction * lower) {
                    continue;
                }
                polished.push(w);
                let (wr, sr) = ev.refine(w, gain_tol)?;
                if sr > lower {
                    (lower, peak) = (sr, wr);
                }
            }
            let floor = sigma_d * (1.0 + SINGULAR_GAP);
            let mut raised = false;
            while iterations < MAX_ITERATIONS && !reached(lower) {
                let level = lower * (1.0 + 2.0 * opts.tol);
                raised = floor > level;
                let gamma = level.max(floor);
                let crossings = crossings(gamma)?;
                iterations += 1;
                let Some((s_mid, w_mid)) = best_midpoint(ev, &crossings)? else {
                    break;
                };
                if s_mid <= lower * (1.0 + opts.tol) {
                    // Every interval where σ_max > γ lies between two consecutive
                    // crossings and contains their midpoint; none reached γ, so the
                    // crossings are not confirmed: ‖G‖∞ ≤ γ = lower (1 + 2 tol), as in
                    // bisection. A midpoint within half that band of the bound (e.g. on
                    // the plateau of an all-pass loop, where spurious crossings land) is
                    // not worth a polish, and the polished peak stays.
                    break;
                }
                let (wr, sr) = ev.refine(w_mid, gain_tol)?;
                (lower, peak) = if sr > s_mid { (sr, wr) } else { (s_mid, w_mid) };
                if lower < gamma {
                    // No midpoint (nor its polished peak) reached γ: certified as above.
                    break;
                }
            }
            if raised && !reached(lower) {
                if let Some((s, w)) = sweep_for_peak(ev, span, gain_tol)? {
                    if s > lower {
                        (lower, peak) = (s, w);
                    }
                }
            }
        }
        NormMethod::Bisection => {
            // Bracket: double γ until the test fails.
            let mut upper = 2.0 * lower;
            while iterations < MAX_ITERATIONS && !reached(lower) {
                let crossings = crossings(upper)?;
                iterations += 1;
                match best_midpoint(ev, &crossings)? {
                    Some((s, w)) if s >= upper => {
                        (lower, peak) = (s, w);
                        upper = 2.0 * s;
                    }
                    _ => break,
                }
            }
            while upper - lower > 2.0 * opts.tol * lower && iterations < MAX_ITERATIONS && !reached(lower) {
                let gamma = 0.5 * (lower + upper);
                let crossings = crossings(gamma)?;
                iterations += 1;
                match best_midpoint(ev, &crossings)? {
                    Some((s, w)) if s >= gamma => (lower, peak) = (s, w),
                    _ => upper = gamma,
                }
            }
            // The bracket's lower end is σ_max at a midpoint, not at a local maximum: where the
            // crossings are ill-conditioned (a flat bump, which the eigen-solve cannot place)
            // the bracket can close below the peak (COMPleib REA1's order-1 loop: 7·10⁻⁹), so
            // that point is polished; the result stays an attained σ_max and can only rise.
            if !reached(lower) {
                let (wr, sr) = ev.refine(peak, gain_tol)?;
                if sr > lower {
                    (lower, peak) = (sr, wr);
                }
            }
        }
    }
    Ok((lower, peak, iterations))
}

/// Points per decade of [`sweep_for_peak`].
const SWEEP_PER_DECADE: f64 = 40.0;

/// The polished best of σ_max on a logarithmic grid ([`SWEEP_PER_DECADE`]) from a tenth of
/// the smallest positive frequency of `span` to ten times the largest finite one (at most
/// the Nyquist frequency), or `None` when there is no such range.
fn sweep_for_peak(ev: &mut Evaluator, span: &[f64], gain_tol: f64) -> Result<Option<(f64, f64)>> {
    let finite = span.iter().copied().filter(|w| w.is_finite() && *w > 0.0);
    let (lo, hi) = finite.fold((f64::INFINITY, 0.0f64), |(lo, hi), w| (lo.min(w), hi.max(w)));
    if hi == 0.0 {
        return Ok(None);
    }
    let (lo, hi) = (0.1 * lo, (10.0 * hi).min(ev.limit()));
    let points = ((hi / lo).log10() * SWEEP_PER_DECADE).ceil().max(1.0) as usize;
    let mut best: Option<(f64, f64)> = None;
    for k in 0..=points {
        let w = lo * (hi / lo).powf(k as f64 / points as f64);
        let s = ev.sigma(w)?;
        if best.is_none_or(|b| s > b.0) {
            best = Some((s, w));
        }
    }
    let Some((_, w)) = best else { return Ok(None) };
    let (wr, sr) = ev.refine(w, gain_tol)?;
    Ok(Some((sr, wr)))
}

/// The largest σ_max at the midpoints of consecutive crossing frequencies (sorted, with 0
/// prepended, and the Nyquist frequency appended for a discrete model), and at each
/// crossing that comes twice (to `10⁻¹²`, relative).
///
/// A spike of σ_max narrower than the eigenvalues' error crosses γ twice within that error:
/// the eigen-solve returns the pair as a quadruple `±a ± jω` just off the axis, one
/// frequency twice, and the spike lies there, not at a midpoint (a lightly damped pole
/// nearly cancelled by a zero in an optimised loop: COMPleib AC1 at order 1 had a spike
/// 3·10⁻⁶ above a flat response, 10⁻⁵ wide, that the midpoints missed).
fn best_midpoint(ev: &mut Evaluator, crossings: &[f64]) -> Result<Option<(f64, f64)>> {
    if crossings.is_empty() {
        return Ok(None);
    }
    let mut best: Option<(f64, f64)> = None;
    let mut left = 0.0;
    let limit = ev.limit();
    let nyquist = limit.is_finite().then_some(limit);
    for &w in crossings.iter().chain(nyquist.iter()) {
        let repeated = w > 0.0 && (w - left).abs() <= 1e-12 * w;
        let at = if repeated { Some(w) } else { (w > left).then_some(0.5 * (left + w)) };
        if let Some(at) = at {
            let s = ev.sigma(at)?;
            if best.is_none_or(|b| s > b.0) {
                best = Some((s, at));
            }
        }
        left = w;
    }
    Ok(best)
}

/// Gradient of σ_max(G(jω)) at `ω = peak_frequency` with respect to `(A, B, C, D)`.
///
/// Meaningful where the top singular value is simple (then σ_max is differentiable);
/// at `ω = ∞` only `∂/∂D = Re(u vᴴ)` is nonzero.
pub fn hinf_gradient(
    a: MatRef<'_, f64>,
    b: MatRef<'_, f64>,
    c: MatRef<'_, f64>,
    d: MatRef<'_, f64>,
    peak_frequency: f64,
) -> Result<NormGradient> {
    check_system(a, b, c, d)?;
    if peak_frequency.is_nan() || peak_frequency < 0.0 {
        return Err(Error::input("peak_frequency", format!("must be ≥ 0 (∞ allowed), got {peak_frequency}")));
    }
    gradient_at(a, b, c, d, Domain::Continuous.point(peak_frequency))
}

/// A local maximum of `σ_max(G(jω))` over `ω` and the gradient of σ_max there.
#[derive(Debug, Clone)]
pub struct LocalPeak {
    /// The frequency of the maximum (`0` and `∞` are kept where they start: σ_max is
    /// stationary there by symmetry, though not necessarily maximal; such a piece is still an
    /// attained σ_max, a valid lower piece of the norm).
    pub frequency: f64,
    /// `σ_max(G(j·frequency))`.
    pub value: f64,
    /// Its gradient with respect to `(A, B, C, D)` ([`hinf_gradient`]).
    pub gradient: NormGradient,
}

/// The local maxima of `σ_max(G(jω))` reached from each of `starts` by the safeguarded secant
/// search on `dσ/dω` that polishes the norm's peaks (until the predicted further gain is below
/// `gain_tol·σ`), each with its gradient: the smooth pieces `f_i(A, B, C, D) = max_{ω near ω_i}
/// σ_max(G(jω))` whose maximum is the norm, with `∇f_i` the gradient at the maximiser
/// (envelope theorem), for the nonsmooth methods that model the norm as their maximum.
///
/// Does not decide stability (the pieces of an unstable model are those of its response).
pub fn local_peaks(
    a: MatRef<'_, f64>,
    b: MatRef<'_, f64>,
    c: MatRef<'_, f64>,
    d: MatRef<'_, f64>,
    starts: &[f64],
    gain_tol: f64,
) -> Result<Vec<LocalPeak>> {
    check_system(a, b, c, d)?;
    ensure_positive("gain_tol", gain_tol)?;
    if let Some(&w) = starts.iter().find(|w| w.is_nan() || **w < 0.0) {
        return Err(Error::input("frequencies", format!("must be ≥ 0 (∞ allowed), got {w}")));
    }
    let (n, m, p) = (a.nrows(), b.ncols(), c.nrows());
    if n == 0 || m == 0 || p == 0 {
        let gradient = gradient_at(a, b, c, d, None)?;
        let value = feedthrough_gain(d)?;
        return Ok(starts.iter().map(|&w| LocalPeak { frequency: w, value, gradient: gradient.clone() }).collect());
    }
    let bal = balance(a, b, c);
    let mut sides = bal.clone();
    scale_sides(&mut sides);
    let mut ev = Evaluator::of_balanced(&sides, d, Domain::Continuous);
    let mut gradients = HessenbergGradients::new(&bal, d);
    starts
        .iter()
        .map(|&start| {
            let (frequency, value) = ev.refine(start, gain_tol)?;
            let gradient = match Domain::Continuous.point(frequency) {
                Some(point) => gradients.at(point)?,
                None => gradient_at(a, b, c, d, None)?,
            };
            Ok(LocalPeak { frequency, value, gradient })
        })
        .collect()
}

/// The gradient of σ_max(G(s)) at the point `s` (`None`: `s = ∞`, where only `∂/∂D`
/// is nonzero) with respect to `(A, B, C, D)`, `Z = sI − A` in the module docs' formulas.
fn gradient_at(
    a: MatRef<'_, f64>,
    b: MatRef<'_, f64>,
    c: MatRef<'_, f64>,
    d: MatRef<'_, f64>,
    point: Option<c64>,
) -> Result<NormGradient> {
    let (n, m, p) = (a.nrows(), b.ncols(), c.nrows());
    let mut grad = NormGradient { a: Mat::zeros(n, n), b: Mat::zeros(n, m), c: Mat::zeros(p, n), d: Mat::zeros(p, m) };
    if m == 0 || p == 0 {
        return Ok(grad);
    }
    let to_c = |x: &f64| c64::new(*x, 0.0);
    let Some(point) = point.filter(|_| n > 0) else {
        let (u, _, v) = top_singular_triplet(d.map(to_c).as_ref())?;
        grad.d = Mat::from_fn(p, m, |i, j| (u[i] * v[j].conj()).re);
        return Ok(grad);
    };
    gradient_of_balanced(&balance(a, b, c), d, point)
}

/// The gradients of σ_max(G(s)) at many points of one model with `O(n²)` work per point:
/// the balanced model reduced once to Hessenberg form `A_b = Q H Qᵀ` with `Q` kept (the
/// reduction of `[B_b, I]` gives `[Qᵀ B_b, Qᵀ]`), so that at each `s` the factors of
/// `sI − H` give `f_b = Q (sI − H)⁻¹ B̃ v` and `g_b = Q (sI − H)⁻ᴴ C̃ᴴ u` without a dense LU.
struct HessenbergGradients<'a> {
    bal: &'a Balanced,
    sys: HessenbergSystem,
    /// `Qᵀ` (n × n).
    qt: Mat<f64>,
    ws: FreqWorkspace,
    g: Mat<c64>,
}

impl<'a> HessenbergGradients<'a> {
    fn new(bal: &'a Balanced, d: MatRef<'_, f64>) -> Self {
        let (n, m) = (bal.a.nrows(), bal.b.ncols());
        let augmented = Mat::from_fn(n, m + n, |i, j| {
            if j < m {
                bal.b[(i, j)]
            } else if i == j - m {
                1.0
            } else {
                0.0
            }
        });
        let reduced = HessenbergSystem::from_balanced(bal.a.clone(), augmented, bal.c.clone(), d.to_owned());
        let qt = reduced.b.subcols(m, n).to_owned();
        let sys =
            HessenbergSystem::from_hessenberg(reduced.h, reduced.b.subcols(0, m).to_owned(), reduced.c, reduced.d);
        let ws = sys.workspace();
        let g = Mat::zeros(sys.n_outputs(), m);
        HessenbergGradients { bal, sys, qt, ws, g }
    }

    /// [`gradient_at`] the finite point `s`.
    fn at(&mut self, point: c64) -> Result<NormGradient> {
        let (n, m, p) = (self.sys.n_states(), self.sys.n_inputs(), self.sys.n_outputs());
        self.sys.response_at_into(point, &mut self.ws, self.g.as_mut())?;
        let (u, _, v) = top_singular_triplet(self.g.as_ref())?;
        let ft: Vec<c64> =
            (0..n).map(|i| (0..m).fold(c64::new(0.0, 0.0), |acc, q| acc + self.ws.solution(i, q) * v[q])).collect();
        let mut gt: Vec<c64> =
            (0..n).map(|i| (0..p).fold(c64::new(0.0, 0.0), |acc, r| acc + u[r] * self.sys.c[(r, i)])).collect();
        self.ws.solve_adjoint_vector(&mut gt);
        let qt = &self.qt;
        let back = |x: &[c64], k: usize| (0..n).fold(c64::new(0.0, 0.0), |acc, l| acc + x[l] * qt[(l, k)]);
        let fb: Vec<c64> = (0..n).map(|k| back(&ft, k)).collect();
        let gb: Vec<c64> = (0..n).map(|k| back(&gt, k)).collect();
        gradient_from_vectors(self.bal, &fb, &gb, &u, &v, point)
    }
}

/// The four gradients from `f_b = Z_b⁻¹ B_b v`, `g_b = Z_b⁻ᴴ C_bᵀ u` of the balanced model and
/// the top singular vectors: `f = T f_b`, `g = T⁻¹ g_b`, `∂σ/∂A = Re(ḡ fᵀ)`, `∂σ/∂B = Re(ḡ vᵀ)`,
/// `∂σ/∂C = Re(u f̄ᵀ)`, `∂σ/∂D = Re(u v̄ᵀ)`.
fn gradient_from_vectors(
    bal: &Balanced,
    fb: &[c64],
    gb: &[c64],
    u: &[c64],
    v: &[c64],
    point: c64,
) -> Result<NormGradient> {
    let (n, m, p) = (fb.len(), v.len(), u.len());
    let f: Vec<c64> = (0..n).map(|i| fb[i] * bal.t[i]).collect();
    let gv: Vec<c64> = (0..n).map(|i| gb[i] / bal.t[i]).collect();
    if f.iter().chain(gv.iter()).any(|z| !z.re.is_finite() || !z.im.is_finite()) {
        return Err(Error::Numerical(format!("s = {point} is (numerically) an eigenvalue of a")));
    }
    Ok(NormGradient {
        a: Mat::from_fn(n, n, |k, l| (gv[k].conj() * f[l]).re),
        b: Mat::from_fn(n, m, |k, j| (gv[k].conj() * v[j]).re),
        c: Mat::from_fn(p, n, |i, l| (u[i] * f[l].conj()).re),
        d: Mat::from_fn(p, m, |i, j| (u[i] * v[j].conj()).re),
    })
}

/// [`gradient_at`] a finite point `s` of a model with states, inputs and outputs, from its
/// [`balance`]d form (`A = T A_b T⁻¹`, the gradients mapped back through `T`).
fn gradient_of_balanced(bal: &Balanced, d: MatRef<'_, f64>, point: c64) -> Result<NormGradient> {
    let (n, m, p) = (bal.a.nrows(), bal.b.ncols(), bal.c.nrows());
    let to_c = |x: &f64| c64::new(*x, 0.0);
    let z = Mat::<c64>::from_fn(n, n, |i, j| {
        let x = c64::new(-bal.a[(i, j)], 0.0);
        if i == j {
            x + point
        } else {
            x
        }
    });
    let lu = z.partial_piv_lu();
    let x = lu.solve(bal.b.map(to_c)); // Z_b⁻¹ B_b
    let g = bal.c.map(to_c) * &x + d.map(to_c);
    let (u, _, v) = top_singular_triplet(g.as_ref())?;
    let vcol = Mat::<c64>::from_fn(m, 1, |i, _| v[i]);
    let ucol = Mat::<c64>::from_fn(p, 1, |i, _| u[i]);
    let fb = &x * &vcol; // Z_b⁻¹ B_b v
    let gb = lu.solve_adjoint(bal.c.map(to_c).transpose() * &ucol); // Z_b⁻ᴴ C_bᵀ u
    let fb: Vec<c64> = (0..n).map(|i| fb[(i, 0)]).collect();
    let gb: Vec<c64> = (0..n).map(|i| gb[(i, 0)]).collect();
    gradient_from_vectors(bal, &fb, &gb, &u, &v, point)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::freq::sigma_max;
    use crate::testing::{in_random_basis, random_stable, Rng};

    /// The samples of `sample` are those of evaluating σ_max at every test frequency: the
    /// same best sample, and every one within `keep` of it present with the same value, in
    /// the same order, on random lightly damped models (with and without feedthrough).
    #[test]
    fn pruned_samples_are_the_exhaustive_ones_that_matter() {
        let mut rng = Rng(61);
        let mut left_out = 0;
        for (n, m, p, keep) in [(6usize, 2usize, 3usize, 0.97), (20, 4, 3, 0.97), (36, 3, 5, 0.5), (9, 1, 1, 0.97)] {
            for trial in 0..6 {
                let [a, b, c, mut d] = random_stable(&mut rng, n, m, p, 1e-3);
                if trial % 2 == 1 {
                    d = Mat::from_fn(p, m, |_, _| 0.1 * rng.normal());
                }
                let bal = balance_sides(a.as_ref(), b.as_ref(), c.as_ref());
                let mut ev = Evaluator::of_balanced(&bal, d.as_ref(), Domain::Continuous);
                let tests: Vec<f64> = (0..25).map(|k| 0.05 * 1.4f64.powi(k)).collect();
                let sigma_d = feedthrough_gain(d.as_ref()).unwrap();
                let mut all: Vec<(f64, f64)> = tests.iter().map(|&w| (ev.sigma(w).unwrap(), w)).collect();
                all.push((sigma_d, f64::INFINITY));
                all.sort_by(|x, y| y.0.total_cmp(&x.0));
                let pruned = sample(&mut ev, tests.clone(), Some(sigma_d), keep).unwrap();
                assert_eq!(pruned[0], all[0], "n = {n}, trial {trial}: the best sample");
                let wanted: Vec<_> = all.iter().copied().filter(|s| s.0 >= keep * all[0].0).collect();
                assert_eq!(pruned[..wanted.len()], wanted[..], "n = {n}, trial {trial}");
                assert!(pruned.iter().all(|s| all.contains(s)), "n = {n}, trial {trial}: exact values");
                left_out += all.len() - pruned.len();
            }
        }
        assert!(left_out > 100, "the bounds leave samples out ({left_out})");
    }

    fn norm(sys: &[Mat<f64>; 4], method: NormMethod) -> NormResult {
        let opts = NormOptions { method, ..Default::default() };
        hinf_norm(sys[0].as_ref(), sys[1].as_ref(), sys[2].as_ref(), sys[3].as_ref(), &opts).unwrap()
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
    fn first_and_second_order_closed_forms() {
        let sys = siso(&[&[-2.0]], &[1.0], &[1.0], 0.0);
        let r = norm(&sys, NormMethod::LevelSet);
        assert!((r.value - 0.5).abs() < 1e-14 && r.peak_frequency == 0.0, "{r:?}");
        for &zeta in &[0.3, 1e-2, 1e-4] {
            let wn: f64 = 150.0;
            let sys = siso(&[&[0.0, 1.0], &[-wn * wn, -2.0 * zeta * wn]], &[0.0, wn * wn], &[1.0, 0.0], 0.0);
            let want = 1.0 / (2.0 * zeta * (1.0 - zeta * zeta).sqrt());
            let w_peak = wn * (1.0 - 2.0 * zeta * zeta).sqrt();
            for method in [NormMethod::LevelSet, NormMethod::Bisection] {
                let r = norm(&sys, method);
                assert!((r.value - want).abs() <= 2e-10 * want, "ζ={zeta} {method:?}: {r:?} vs {want}");
                assert!((r.peak_frequency - w_peak).abs() <= 1e-4 * zeta * wn, "ζ={zeta} {method:?}: {r:?}");
            }
        }
    }

    #[test]
    fn supremum_at_infinity_and_static_gain() {
        // G = 1 − 0.5/(s + 1): |G(0)| = 0.5 < |G(∞)| = 1.
        let sys = siso(&[&[-1.0]], &[1.0], &[-0.5], 1.0);
        let r = norm(&sys, NormMethod::LevelSet);
        assert!((r.value - 1.0).abs() < 1e-12 && r.peak_frequency.is_infinite(), "{r:?}");
        let d = Mat::from_fn(2, 2, |i, j| [[3.0, 0.0], [4.0, 5.0]][i][j]);
        let e = Mat::<f64>::zeros(0, 0);
        let r = hinf_norm(
            e.as_ref(),
            Mat::zeros(0, 2).as_ref(),
            Mat::zeros(2, 0).as_ref(),
            d.as_ref(),
            &NormOptions::default(),
        )
        .unwrap();
        assert!((r.value - 45f64.sqrt()).abs() < 1e-12, "{r:?}");
    }

    #[test]
    fn unstable_models_have_infinite_norm() {
        let sys = siso(&[&[0.1, 2.0], &[-2.0, 0.1]], &[1.0, 0.0], &[1.0, 0.0], 0.0);
        let r = norm(&sys, NormMethod::LevelSet);
        assert!(r.value.is_infinite() && (r.peak_frequency - 2.0).abs() < 1e-12, "{r:?}");
        assert_eq!(r.stability, Stability::Unstable);
        assert!((r.abscissa - 0.1).abs() < 1e-14, "{r:?}");
        let sys = siso(&[&[0.0]], &[1.0], &[1.0], 0.0);
        let r = norm(&sys, NormMethod::Bisection);
        assert!(r.value.is_infinite() && r.stability == Stability::Marginal, "{r:?}");
    }

    #[test]
    fn the_abscissa_is_the_rightmost_pole_the_stability_test_computed() {
        // Poles −1 ± 3j, −0.25 and a fast −1e4 in a random basis, with a feedthrough and
        // without inputs (where only the stability of A is decided).
        let mut rng = Rng(5);
        let modal = Mat::from_fn(4, 4, |i, j| {
            [[-1.0, 3.0, 0.0, 0.0], [-3.0, -1.0, 0.0, 0.0], [0.0, 0.0, -0.25, 0.0], [0.0, 0.0, 0.0, -1e4]][i][j]
        });
        let a = in_random_basis(&mut rng, modal, 10.0);
        for (m, d) in [(2, 0.0), (2, 0.3), (0, 0.0)] {
            let sys = [a.clone(), rng.mat(4, m), rng.mat(1, 4), Mat::from_fn(1, m, |_, _| d)];
            let r = norm(&sys, NormMethod::LevelSet);
            assert!((r.abscissa + 0.25).abs() < 1e-10, "m = {m}, d = {d}: {r:?}");
        }
        let empty = Mat::<f64>::zeros(0, 0);
        let r = norm(
            &[empty.clone(), Mat::zeros(0, 1), Mat::zeros(1, 0), Mat::from_fn(1, 1, |_, _| 2.0)],
            NormMethod::LevelSet,
        );
        assert_eq!((r.value, r.abscissa), (2.0, f64::NEG_INFINITY));
    }

    /// A ζ-damped oscillator of frequency ω in a random basis ([`in_random_basis`]).
    fn rotated_oscillator(rng: &mut Rng, omega: f64, zeta: f64, spread: f64) -> [Mat<f64>; 4] {
        let (re, im) = (-zeta * omega, omega * (1.0 - zeta * zeta).sqrt());
        let modal = Mat::from_fn(2, 2, |i, j| [[re, im], [-im, re]][i][j]);
        let a = in_random_basis(rng, modal, spread);
        [a, rng.mat(2, 1), rng.mat(1, 2), Mat::zeros(1, 1)]
    }

    #[test]
    fn a_lossless_oscillator_is_marginal_in_every_basis() {
        // issue 16: rounding put the poles on either side of the axis, giving ~1e13 or inf
        let mut rng = Rng(16);
        for trial in 0..200 {
            let spread = 10f64.powf(6.0 * rng.uniform());
            let omega = 10f64.powf(4.0 * rng.uniform() - 2.0);
            let sys = rotated_oscillator(&mut rng, omega, 0.0, spread);
            let r = norm(&sys, if trial % 2 == 0 { NormMethod::LevelSet } else { NormMethod::Bisection });
            assert!(r.value.is_infinite() && r.stability == Stability::Marginal, "trial {trial}: {r:?}");
        }
    }

    #[test]
    fn light_damping_in_a_rotated_basis_stays_stable_and_finite() {
        // ζ = 1e-9 is far above the rounding error of the poles: the norm is the σ_max attained
        let mut rng = Rng(61);
        for trial in 0..50 {
            let omega = 10f64.powf(2.0 * rng.uniform() - 1.0);
            let spread = 10f64.powf(3.0 * rng.uniform());
            let sys = rotated_oscillator(&mut rng, omega, 1e-9, spread);
            let r = norm(&sys, NormMethod::LevelSet);
            assert_eq!(r.stability, Stability::Stable, "trial {trial}: {r:?}");
            let at_peak = crate::freq::sigma_max(
                sys[0].as_ref(),
                sys[1].as_ref(),
                sys[2].as_ref(),
                sys[3].as_ref(),
                &[r.peak_frequency],
            )
            .unwrap()[0];
            assert!((at_peak / r.value - 1.0).abs() < 1e-6 && r.value > 1e6, "trial {trial}: {r:?} vs {at_peak}");
        }
    }

    #[test]
    fn an_empty_map_has_norm_zero_and_the_stability_of_its_poles() {
        for (pole, expected) in [(-1.0, Stability::Stable), (0.0, Stability::Marginal), (1.0, Stability::Unstable)] {
            let a = Mat::from_fn(1, 1, |_, _| pole);
            let (b, c, d) = (Mat::<f64>::zeros(1, 0), Mat::<f64>::zeros(2, 1), Mat::<f64>::zeros(2, 0));
            let r = hinf_norm(a.as_ref(), b.as_ref(), c.as_ref(), d.as_ref(), &NormOptions::default()).unwrap();
            assert!(r.value == 0.0 && r.stability == expected, "{pole}: {r:?}");
        }
    }

    #[test]
    fn level_set_bisection_and_dense_grid_agree_on_random_models() {
        let mut rng = Rng(2024);
        for trial in 0..40 {
            let n = 1 + (trial * 7) % 30;
            let (m, p) = (1 + trial % 4, 1 + (trial / 2) % 3);
            let mut sys = random_stable(&mut rng, n, m, p, 1e-3);
            if trial % 2 == 0 {
                sys[3] = Mat::zeros(p, m);
            }
            let ls = norm(&sys, NormMethod::LevelSet);
            let bi = norm(&sys, NormMethod::Bisection);
            assert!((ls.value - bi.value).abs() <= 3e-10 * ls.value, "trial {trial}: {ls:?} vs {bi:?}");
            assert!(bi.value <= ls.value * (1.0 + 1e-12), "trial {trial}");
            assert!(ls.iterations <= 10 && bi.iterations >= ls.iterations, "trial {trial}: {ls:?} {bi:?}");
            // The value is attained at the peak frequency and bounds a dense grid.
            let [a, b, c, d] = &sys;
            let at_peak = sigma_max(a.as_ref(), b.as_ref(), c.as_ref(), d.as_ref(), &[ls.peak_frequency]).unwrap()[0];
            assert!((at_peak - ls.value).abs() <= 1e-12 * ls.value, "trial {trial}");
            let grid: Vec<f64> = (0..4000).map(|k| 10f64.powf(-2.0 + 5.0 * k as f64 / 3999.0)).collect();
            let s = sigma_max(a.as_ref(), b.as_ref(), c.as_ref(), d.as_ref(), &grid).unwrap();
            let top = s.iter().copied().fold(0.0, f64::max);
            assert!(top <= ls.value * (1.0 + 1e-12), "trial {trial}: grid {top} > {}", ls.value);
        }
    }

    #[test]
    fn widely_spread_spectra_fall_back_to_the_structured_eigen_solve() {
        // A slow resonance (ω = 0.3, ζ = 1e-3) next to a pole at −5e6: ‖H‖² ≈ 1e13 ≫ ω²,
        // so the squared spectrum cannot resolve the crossings near 0.3.
        let (wn, zeta, fast) = (0.3f64, 1e-3, 5e6);
        let a = Mat::from_fn(3, 3, |i, j| match (i, j) {
            (0, 1) => 1.0,
            (1, 0) => -wn * wn,
            (1, 1) => -2.0 * zeta * wn,
            (2, 2) => -fast,
            _ => 0.0,
        });
        let b = Mat::from_fn(3, 1, |i, _| [0.0, wn * wn, fast][i]);
        let c = Mat::from_fn(1, 3, |_, j| [1.0, 0.0, 1.0][j]);
        let sys = [a, b, c, Mat::zeros(1, 1)];
        let ls = norm(&sys, NormMethod::LevelSet);
        let bi = norm(&sys, NormMethod::Bisection);
        assert!((ls.value - bi.value).abs() <= 3e-10 * bi.value && ls.value > 400.0, "{ls:?} vs {bi:?}");
        assert!((ls.peak_frequency - wn).abs() <= 1e-3 * wn, "{ls:?}");
        // Below the peak the level set must report the two crossings around ω = 0.3.
        let [a, b, c, d] = sys;
        // (An infinite pole floor forces the square-reduced attempt, so that its own
        // doubt test is what sends the solve to the URV eigenvalue problem.)
        let mut ham = Hamiltonian::new(a, b, c, d.as_ref(), Some(f64::INFINITY), true);
        let crossings = ham.crossings(0.5 * ls.value).unwrap();
        let near = crossings.iter().filter(|w| (**w - wn).abs() <= 0.01 * wn).count();
        assert!(near >= 2 && ham.fallbacks == 1, "{crossings:?}");
    }

    #[test]
    fn warm_start_reproduces_the_norm() {
        let mut rng = Rng(5);
        let sys = random_stable(&mut rng, 24, 3, 2, 1e-4);
        let cold = norm(&sys, NormMethod::LevelSet);
        let opts = NormOptions { warm_frequency: Some(cold.peak_frequency), ..Default::default() };
        let warm = hinf_norm(sys[0].as_ref(), sys[1].as_ref(), sys[2].as_ref(), sys[3].as_ref(), &opts).unwrap();
        assert!((warm.value - cold.value).abs() <= 1e-12 * cold.value && warm.iterations == 1, "{warm:?}");
    }

    #[test]
    fn a_warm_start_away_from_the_peak_still_finds_it() {
        // Lightly damped models with resonances over three decades: warm starts at
        // frequencies that are not the peak (between resonances, at a minor one, far
        // outside) sample only the poles next to them, so the Hamiltonian test must find
        // the peak; the value is the cold search's to the tolerance.
        let mut rng = Rng(17);
        for trial in 0..12 {
            let sys = random_stable(&mut rng, 10 + 2 * (trial % 4), 2, 2, 1e-3);
            let cold = norm(&sys, NormMethod::LevelSet);
            for w in [0.0, 0.37 * cold.peak_frequency, 2.9 * cold.peak_frequency, 1e-3, 1e4] {
                let opts = NormOptions { warm_frequency: Some(w), ..Default::default() };
                let warm =
                    hinf_norm(sys[0].as_ref(), sys[1].as_ref(), sys[2].as_ref(), sys[3].as_ref(), &opts).unwrap();
                let gap = (warm.value - cold.value).abs() / cold.value;
                assert!(gap <= 4e-10, "trial {trial}, warm {w}: {} against {}", warm.value, cold.value);
            }
        }
    }

    #[test]
    fn a_spike_narrower_than_the_eigenvalue_error_is_found() {
        // An order-1 COMPleib AC1 loop from a hifoo search (normalised): σ_max is flat at
        // 1.75807995e-3 over a wide band, with a spike 2.8e-6 higher and 1e-5 wide at
        // ω ≈ 5.4756 (a pole of damping 5e-6). At γ just above the flat level both
        // eigen-solves return the spike's two crossings as one quadruple ±7e-8 ± 5.4756j.
        let a = Mat::from_fn(6, 6, |i, j| {
            [
                0.0,
                0.0,
                2.3255157743919037,
                0.0,
                -2.0543425568833076,
                0.0,
                -0.1608956742608169,
                0.22520550524773722,
                -2.054862679268104,
                0.0,
                0.14483115026027316,
                2.6690977480152567,
                0.0,
                0.0,
                0.0,
                2.0543425568833076,
                0.0,
                0.0,
                2.2134944802429657,
                13.056489641094903,
                -14.08291466605551,
                -1.757695491669358,
                -2.0810490101227903,
                -7.688601296620548,
                0.16990330808797105,
                -2.9213435371762095,
                -0.8202760654073113,
                2.163633580909499,
                -1.4090735597662605,
                -1.851133296278865,
                0.8964116958583928,
                -2.6148178948270537,
                -2.565606666256764,
                0.0,
                0.0,
                -20.41660930720285,
            ][i * 6 + j]
        });
        let b = Mat::from_fn(6, 3, |i, j| {
            [
                0.07381252806881723,
                0.0,
                0.0343486075510889,
                0.0,
                0.02031744788757591,
                0.0,
                0.0,
                -0.15506177619355208,
                0.0,
                0.0,
                0.0,
                0.11576220308037437,
                0.002978796707480796,
                0.0,
                0.13852431861064143,
                0.0,
                0.0,
                0.0,
            ][i * 3 + j]
        });
        let c = Mat::from_fn(2, 6, |i, j| {
            [
                0.018095817624739705,
                -0.014182486431733365,
                -0.05014109661811822,
                0.0,
                0.0,
                -0.37720422793381025,
                -0.0532089553309304,
                0.029003594882488923,
                0.1148607226952425,
                0.0,
                0.0,
                0.8734416309925891,
            ][i * 6 + j]
        });
        let d = Mat::from_fn(2, 3, |i, j| [0.0, 0.0, 0.0, 0.0, 0.0, 0.0][i * 3 + j]);
        for hamiltonian in [HamiltonianSolve::Auto, HamiltonianSolve::Structured] {
            let opts = NormOptions { hamiltonian, ..Default::default() };
            let r = hinf_norm(a.as_ref(), b.as_ref(), c.as_ref(), d.as_ref(), &opts).unwrap();
            assert!(r.value >= 1.758_084_8e-3 && (r.peak_frequency - 5.475_56).abs() < 1e-4, "{hamiltonian:?}: {r:?}");
        }
    }

    #[test]
    fn the_structured_solve_gives_the_same_norm() {
        // HamiltonianSolve::Structured skips the squared spectrum; the level-set search is
        // otherwise the same, so the values agree to the tolerance, cold and warm-started.
        let mut rng = Rng(23);
        for trial in 0..10 {
            let sys = random_stable(&mut rng, 6 + 3 * trial, 1 + trial % 3, 1 + (trial + 1) % 3, 1e-3);
            let [a, b, c, d] = &sys;
            for warm in [None, Some(1.0)] {
                let auto = NormOptions { warm_frequency: warm, ..Default::default() };
                let structured = NormOptions { hamiltonian: HamiltonianSolve::Structured, ..auto };
                let x = hinf_norm(a.as_ref(), b.as_ref(), c.as_ref(), d.as_ref(), &auto).unwrap();
                let y = hinf_norm(a.as_ref(), b.as_ref(), c.as_ref(), d.as_ref(), &structured).unwrap();
                assert!((x.value - y.value).abs() <= 4e-10 * x.value, "trial {trial}: {x:?} against {y:?}");
            }
        }
    }

    #[test]
    fn gradient_matches_central_differences() {
        let mut rng = Rng(11);
        for trial in 0..6 {
            let (n, m, p) = (3 + 2 * trial, 1 + trial % 3, 1 + (trial + 1) % 3);
            let sys = random_stable(&mut rng, n, m, p, 5e-2);
            let r = norm(&sys, NormMethod::LevelSet);
            let g = hinf_gradient(sys[0].as_ref(), sys[1].as_ref(), sys[2].as_ref(), sys[3].as_ref(), r.peak_frequency)
                .unwrap();
            let grads = [&g.a, &g.b, &g.c, &g.d];
            for (k, grad) in grads.iter().enumerate() {
                for i in 0..grad.nrows() {
                    for j in 0..grad.ncols() {
                        let h = 1e-6 * sys[k][(i, j)].abs().max(1e-2);
                        let mut plus = sys.clone();
                        plus[k][(i, j)] += h;
                        let mut minus = sys.clone();
                        minus[k][(i, j)] -= h;
                        let fd = (norm(&plus, NormMethod::LevelSet).value - norm(&minus, NormMethod::LevelSet).value)
                            / (2.0 * h);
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

    /// Every local maximum of a dense σ_max sweep, started from a neighbouring grid point,
    /// is polished to the maximum of a finer sweep around it, with `hinf_gradient`'s
    /// gradient there; the largest is the norm.
    #[test]
    fn local_peaks_are_the_sweeps_local_maxima() {
        let mut rng = Rng(5);
        for trial in 0..4 {
            let sys = random_stable(&mut rng, 8 + 2 * trial, 2, 3, 1e-2);
            let [a, b, c, d] = [sys[0].as_ref(), sys[1].as_ref(), sys[2].as_ref(), sys[3].as_ref()];
            let grid: Vec<f64> = (0..4000).map(|k| 10f64.powf(-2.0 + 5.0 * k as f64 / 3999.0)).collect();
            let s = sigma_max(a, b, c, d, &grid).unwrap();
            let starts: Vec<f64> =
                (1..grid.len() - 1).filter(|&k| s[k] > s[k - 1] && s[k] >= s[k + 1]).map(|k| grid[k - 1]).collect();
            assert!(!starts.is_empty(), "trial {trial}");
            let peaks = local_peaks(a, b, c, d, &starts, 1e-12).unwrap();
            for (start, peak) in starts.iter().zip(&peaks) {
                let fine: Vec<f64> = (0..401).map(|k| start * 10f64.powf(2e-3 * (k as f64 / 400.0))).collect();
                let best = sigma_max(a, b, c, d, &fine).unwrap().into_iter().fold(0.0, f64::max);
                assert!(peak.value >= best * (1.0 - 1e-9), "trial {trial} from {start}: {peak:?} vs {best}");
                let g = hinf_gradient(a, b, c, d, peak.frequency).unwrap();
                assert!((&g.a - &peak.gradient.a).norm_l2() <= 1e-12 * g.a.norm_l2().max(1.0), "trial {trial}");
            }
            let top = peaks.iter().map(|p| p.value).fold(0.0, f64::max);
            let r = norm(&sys, NormMethod::LevelSet);
            assert!((top - r.value).abs() <= 1e-9 * r.value, "trial {trial}: {top} vs {}", r.value);
        }
        let sys = siso(&[&[-1.0]], &[1.0], &[1.0], 0.0);
        let e = local_peaks(sys[0].as_ref(), sys[1].as_ref(), sys[2].as_ref(), sys[3].as_ref(), &[f64::NAN], 1e-10);
        assert!(matches!(e, Err(Error::InvalidInput { argument: "frequencies", .. })), "{e:?}");
    }

    /// With `stop_above` below the norm the result is an attained σ_max at or above it (and
    /// no more than the norm); above the norm it is the norm itself, bit for bit.
    #[test]
    fn stop_above_returns_an_attained_bound_or_the_norm() {
        let mut rng = Rng(31);
        let (mut stopped_tests, mut full_tests) = (0, 0);
        for trial in 0..8 {
            let sys = random_stable(&mut rng, 2 + 3 * trial, 1 + trial % 3, 1 + trial % 2, 1e-3);
            let [a, b, c, d] = [sys[0].as_ref(), sys[1].as_ref(), sys[2].as_ref(), sys[3].as_ref()];
            for method in [NormMethod::LevelSet, NormMethod::Bisection] {
                let full = norm(&sys, method);
                for factor in [0.3, 0.9, 0.999, 1.5] {
                    let bound = factor * full.value;
                    let opts = NormOptions { method, stop_above: Some(bound), ..Default::default() };
                    let r = hinf_norm(a, b, c, d, &opts).unwrap();
                    let at_peak = sigma_max(a, b, c, d, &[r.peak_frequency]).unwrap()[0];
                    if factor == 0.3 {
                        (stopped_tests, full_tests) = (stopped_tests + r.iterations, full_tests + full.iterations);
                    }
                    if factor < 1.0 {
                        assert!(r.value >= bound && r.value <= full.value * (1.0 + 1e-12), "{trial} {factor}: {r:?}");
                        assert!((at_peak - r.value).abs() <= 1e-12 * r.value, "{trial} {factor}: not attained");
                    } else {
                        assert_eq!(r.value.to_bits(), full.value.to_bits(), "{trial} {factor}: {r:?} vs {full:?}");
                    }
                }
            }
        }
        // The search did stop early: a third of the norm is reached before most Hamiltonian tests.
        assert!(2 * stopped_tests < full_tests, "{stopped_tests} vs {full_tests} Hamiltonian tests");
        let sys = siso(&[&[-1.0]], &[1.0], &[1.0], 0.0);
        let opts = NormOptions { stop_above: Some(f64::NAN), ..Default::default() };
        let e = hinf_norm(sys[0].as_ref(), sys[1].as_ref(), sys[2].as_ref(), sys[3].as_ref(), &opts);
        assert!(matches!(e, Err(Error::InvalidInput { argument: "stop_above", .. })), "{e:?}");
    }

    #[test]
    fn gradient_at_infinity_is_only_in_d() {
        let sys = siso(&[&[-1.0]], &[1.0], &[-0.5], 1.0);
        let g =
            hinf_gradient(sys[0].as_ref(), sys[1].as_ref(), sys[2].as_ref(), sys[3].as_ref(), f64::INFINITY).unwrap();
        assert_eq!(g.a[(0, 0)], 0.0);
        assert!((g.d[(0, 0)] - 1.0).abs() < 1e-15);
    }

    /// `‖(A, B, 2ᵏC, 2ᵏD)‖∞ = 2ᵏ‖G‖∞` (and likewise for `B`), and `‖(2ᵏA, 2ᵏB, C, D)‖∞ =
    /// ‖G‖∞` at the peak `2ᵏω`, for `k = ±600`: far beyond the range where `γ²`, `CᵀC` or
    /// `|λ|²` can be formed, and by powers of two, so that the scaled data are exact.
    #[test]
    fn norms_scale_exactly_by_powers_of_two() {
        let mut rng = Rng(77);
        for trial in 0..8 {
            let (n, m, p) = (1 + trial % 5, 1 + trial % 2, 1 + trial % 3);
            let mut sys = random_stable(&mut rng, n, m, p, 1e-2);
            if trial % 2 == 0 {
                sys[3] = Mat::zeros(p, m);
            }
            for method in [NormMethod::LevelSet, NormMethod::Bisection] {
                let base = norm(&sys, method);
                for k in [-600, -300, 300, 600] {
                    let s = 2f64.powi(k);
                    let [a, b, c, d] = &sys;
                    let outputs = [a.clone(), b.clone(), c * faer::Scale(s), d * faer::Scale(s)];
                    let inputs = [a.clone(), b * faer::Scale(s), c.clone(), d * faer::Scale(s)];
                    for (side, scaled) in [("C, D", outputs), ("B, D", inputs)] {
                        let r = norm(&scaled, method);
                        let want = base.value * s;
                        assert!((r.value - want).abs() <= 1e-9 * want, "trial {trial} {side} 2^{k}: {r:?} vs {base:?}");
                    }
                    let faster = [a * faer::Scale(s), b * faer::Scale(s), c.clone(), d.clone()];
                    let r = norm(&faster, method);
                    assert!((r.value - base.value).abs() <= 1e-9 * base.value, "trial {trial} A, B 2^{k}: {r:?}");
                    let at_peak = |sys: &[Mat<f64>; 4], w: f64| {
                        let [a, b, c, d] = sys;
                        sigma_max(a.as_ref(), b.as_ref(), c.as_ref(), d.as_ref(), &[w]).unwrap()[0]
                    };
                    // The peak is attained: σ_max of the scaled model at it is the norm.
                    let attained = at_peak(&faster, r.peak_frequency);
                    assert!((attained - r.value).abs() <= 1e-9 * r.value, "trial {trial} 2^{k}: {attained} vs {r:?}");
                }
            }
        }
    }

    #[test]
    fn bad_options_and_inputs_name_the_argument() {
        let sys = siso(&[&[-1.0]], &[1.0], &[1.0], 0.0);
        let [a, b, c, d] = &sys;
        for (opts, name) in [
            (NormOptions { tol: 0.0, ..Default::default() }, "tol"),
            (NormOptions { tol: f64::NAN, ..Default::default() }, "tol"),
            (NormOptions { warm_frequency: Some(-1.0), ..Default::default() }, "warm_frequency"),
        ] {
            let e = hinf_norm(a.as_ref(), b.as_ref(), c.as_ref(), d.as_ref(), &opts).unwrap_err();
            assert!(matches!(e, Error::InvalidInput { argument, .. } if argument == name), "{e}");
        }
        let e = hinf_norm(a.as_ref(), b.as_ref(), b.as_ref(), c.as_ref(), &NormOptions::default());
        assert!(e.is_ok(), "1×1 shapes are consistent");
        let bad = Mat::<f64>::zeros(1, 2);
        let e = hinf_norm(a.as_ref(), bad.as_ref(), c.as_ref(), d.as_ref(), &NormOptions::default()).unwrap_err();
        assert!(matches!(e, Error::InvalidInput { argument: "d", .. }), "{e}");
        let e = hinf_gradient(a.as_ref(), b.as_ref(), c.as_ref(), d.as_ref(), f64::NAN).unwrap_err();
        assert!(matches!(e, Error::InvalidInput { argument: "peak_frequency", .. }), "{e}");
    }
}
