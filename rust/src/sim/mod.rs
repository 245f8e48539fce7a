//! Fixed-step closed-loop simulation of the beam with a state-space controller,
//! actuator saturation, measurement noise and a sampled load.
//!
//! ```text
//!   plant        ẋ   = A x + B u + G d,
//!   controller   ẋ_K = A_K x_K + B_K y,       u = sat(C_K x_K + D_K y)   (LFT sign convention)
//!   saturation   sat(v)ᵢ = min(max(vᵢ, −v_maxᵢ), v_maxᵢ)
//!   noise        yₖ = C xₖ + nₖ,   nₖ,ᵢ = (ρ·|(C xₖ)ᵢ| + α)·rₖ,ᵢ,   rₖ,ᵢ ~ U[−1, 1)   (see [`rng`])
//! ```
//!
//! Step `k` (time `tₖ = k·h`) of the sampled-data loop:
//!
//! ```text
//!   1. yₖ = C xₖ + nₖ
//!   2. uₖ = sat(C_K x_{K,k} + D_K yₖ)
//!   3. dₖ = the load sample j with t_j ≤ tₖ (held between samples; the load may be coarser than h)
//!   4. xₖ₊₁ = Φ xₖ + Γ_u uₖ + Γ_d dₖ,    x_{K,k+1} = Φ_K x_{K,k} + Γ_K yₖ
//! ```
//!
//! with `(Φ, [Γ_u Γ_d])` and `(Φ_K, Γ_K)` the one-step maps of the plant and of the
//! controller with their inputs held over the step: the exact zero-order hold
//! (default, exact at any `h` for the held inputs) or classical RK4 (see [`expm`]).
//! RK4 is refused up front when the spectral radius of its closed-loop step matrix
//!
//! ```text
//!   M = ⎡Φ + Γ_u D_K C   Γ_u C_K⎤
//!       ⎣Γ_K C           Φ_K    ⎦
//! ```
//!
//! exceeds 1 while the exact step's does not, or grows more than twice as fast as an
//! unstable exact loop (i.e. the integrator, not the loop, is unstable).
//!
//! **Coordinates.** Plant and controller are discretised separately, so an exact
//! similarity of each one-step map leaves the sampled-data loop unchanged in exact
//! arithmetic. With [`StepForm::Auto`] (the default) each subsystem whose map has a well
//! conditioned eigenvector basis runs in real block-diagonal coordinates
//!
//! ```text
//!   Φ = V Λ V⁻¹,  z = V⁻¹x:   zₖ₊₁ = Λ zₖ + V⁻¹Γ wₖ,   C xₖ = (C V) zₖ,   x = V z only when recorded,
//! ```
//!
//! `Λ` with 2×2 blocks `[[a, b], [−b, a]]` for the pairs `a ± ib` and diagonal pairs of
//! real eigenvalues, `O(n)` per step for the dynamics instead of `O(n²)` (the 36-state
//! controller step falls from 1296 to 72 multiply-adds; the input and output maps stay
//! dense). The test (for the balanced map: `κ₂ ≤ 10⁵` for its basis with unit columns,
//! reconstruction residual `≤ 10⁻¹¹‖Φ_b‖`) and the error argument (the modal path
//! perturbs the map by `≈ κ·ε` per step, where the dense path's stored `Φ` already does by
//! `≈ ε`) are in [`modal`]; a defective `Φ` (a Jordan block, e.g. repeated
//! integrator-like poles) keeps the dense map. [`StepForm::Dense`] forces the dense maps
//! for both; [`Simulator::forms`] tells which were used. The noise law uses
//! `C x = (C V) z`, so it is unchanged.
//!
//! The dense loop runs on row-major, zero-padded matrices (rows padded to multiples of 8
//! so every dot product is a whole number of SIMD-width blocks; an explicit AVX2+FMA
//! kernel, four rows at a time, is used when the CPU has it), the modal step on blocks
//! of four slots (an explicit AVX2 kernel too); nothing is allocated per step. When both
//! subsystems run modal, the state is not kept and the CPU has AVX2 and FMA, one fused
//! step (module `fused`) does all of it with every map laid out for the registers. Only the
//! requested outputs are kept, every `decimate`-th sample; the run can be advanced in
//! chunks ([`Simulator::run`]) so that a caller can report progress or stop between them.

pub mod expm;
mod fused;
pub mod modal;
pub mod rng;

pub use expm::{discretize, expm};
pub use modal::Modal;
pub use rng::Xoshiro256;

use crate::error::{ensure_finite, ensure_positive, Error, Result};
use faer::{Mat, MatRef};

/// Integration method of the one-step maps.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// Exact zero-order hold (matrix exponential of the augmented system).
    Zoh,
    /// Classical fourth-order Runge–Kutta with the inputs held over the step.
    Rk4,
}

/// Which coordinates the step loop may use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum StepForm {
    /// Modal coordinates for each subsystem whose basis passes the tests of [`modal`],
    /// the dense map otherwise (the default).
    #[default]
    Auto,
    /// The dense maps `[Φ Γ]` for both subsystems.
    Dense,
}

/// The coordinates one subsystem ran in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Form {
    /// `x⁺ = Φ x + Γ w` with dense `Φ`.
    Dense,
    /// Block-diagonal coordinates `z = V⁻¹x` (see [`modal`]).
    Modal,
}

impl Form {
    /// `"dense"` or `"modal"`.
    pub fn name(self) -> &'static str {
        match self {
            Form::Dense => "dense",
            Form::Modal => "modal",
        }
    }
}

/// Uniform measurement noise `n = (relative·|y| + absolute)·r`, `r ~ U[−1, 1)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NoiseModel {
    /// Share of the noise-free signal, e.g. 0.01 for ±1 %.
    pub relative: f64,
    /// Absolute amplitude (output units).
    pub absolute: f64,
    /// Seed of the [`Xoshiro256`] stream.
    pub seed: u64,
}

/// The loop to simulate. The controller may have order 0 (`ak` 0×0, a static gain `dk`).
#[derive(Debug, Clone, Copy)]
pub struct LoopSpec<'a> {
    /// Plant `A` (n×n).
    pub a: MatRef<'a, f64>,
    /// Plant `B` (n×m), actuator voltages.
    pub b: MatRef<'a, f64>,
    /// Plant `G` (n×q), nodal loads.
    pub g: MatRef<'a, f64>,
    /// Plant `C` (p×n), measured outputs.
    pub c: MatRef<'a, f64>,
    /// Controller `A_K` (k×k).
    pub ak: MatRef<'a, f64>,
    /// Controller `B_K` (k×p).
    pub bk: MatRef<'a, f64>,
    /// Controller `C_K` (m×k).
    pub ck: MatRef<'a, f64>,
    /// Controller `D_K` (m×p).
    pub dk: MatRef<'a, f64>,
    /// Saturation limits, one per actuator (`f64::INFINITY` for none).
    pub v_max: &'a [f64],
    /// Measurement noise, if any.
    pub noise: Option<NoiseModel>,
    /// Step `h` (s).
    pub dt: f64,
    /// Integration method.
    pub method: Method,
    /// Coordinates of the step loop.
    pub form: StepForm,
}

/// What to keep of a run. Maps are `rows × n` (0 rows: not kept).
#[derive(Debug, Clone, Copy)]
pub struct OutputSpec<'a> {
    /// Nodal displacements from the plant state.
    pub displacement_map: MatRef<'a, f64>,
    /// Nodal rotations from the plant state.
    pub rotation_map: MatRef<'a, f64>,
    /// Keep the voltages `u`.
    pub voltage: bool,
    /// Keep the measurements `y` (with noise).
    pub measured: bool,
    /// Keep the full state `[x; x_K]`.
    pub state: bool,
    /// Keep every `decimate`-th sample (samples `k = 0, decimate, 2·decimate, …`).
    pub decimate: usize,
}

/// A load held constant between its samples: times `t` (strictly increasing) and
/// forces, row-major `t.len() × q`.
#[derive(Debug, Clone, PartialEq)]
pub struct Load {
    t: Vec<f64>,
    forces: Vec<f64>,
}

impl Load {
    /// A validated load with `q` force channels.
    ///
    /// # Errors
    /// [`Error::InvalidInput`] (argument `load`) for an empty or non-increasing time
    /// vector, non-finite values, or a force array of the wrong size.
    pub fn new(t: Vec<f64>, forces: Vec<f64>, q: usize) -> Result<Self> {
        if t.is_empty() {
            return Err(Error::input("load", "needs at least one sample"));
        }
        ensure_finite("load", &t)?;
        if let Some(i) = t.windows(2).position(|w| w[1] <= w[0]) {
            return Err(Error::input(
                "load",
                format!("times must be strictly increasing; t[{}] = {} ≥ t[{}] = {}", i, t[i], i + 1, t[i + 1]),
            ));
        }
        if forces.len() != t.len() * q {
            return Err(Error::input(
                "load",
                format!("expected {}×{q} forces for {} samples, got {} values", t.len(), t.len(), forces.len()),
            ));
        }
        ensure_finite("load", &forces)?;
        Ok(Load { t, forces })
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// Whether the load has no samples (never, for a validated load).
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }
}

/// Samples kept by a run, row-major (`count × width` for each kept quantity).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Samples {
    /// Number of samples (sample `i` is step `i·decimate`).
    pub count: usize,
    /// Nodal displacements.
    pub displacement: Vec<f64>,
    /// Nodal rotations.
    pub rotation: Vec<f64>,
    /// Voltages `u`.
    pub voltage: Vec<f64>,
    /// Measurements `y`.
    pub measured: Vec<f64>,
    /// States `[x; x_K]`.
    pub state: Vec<f64>,
}

impl Samples {
    /// Empty samples with room for `count` samples of the given widths
    /// (displacement, rotation, voltage, measured, state), so a run never reallocates.
    pub fn with_capacity(count: usize, widths: (usize, usize, usize, usize, usize)) -> Self {
        let (d, r, v, y, x) = widths;
        Samples {
            count: 0,
            displacement: Vec::with_capacity(count * d),
            rotation: Vec::with_capacity(count * r),
            voltage: Vec::with_capacity(count * v),
            measured: Vec::with_capacity(count * y),
            state: Vec::with_capacity(count * x),
        }
    }
}

/// Width of a SIMD block; every padded row is a multiple of it.
const LANES: usize = 8;

fn pad(n: usize) -> usize {
    n.div_ceil(LANES) * LANES
}

/// A row-major matrix whose rows are zero-padded to `stride = pad(cols)`.
#[derive(Debug, Clone)]
struct Padded {
    rows: usize,
    stride: usize,
    data: Vec<f64>,
}

impl Padded {
    /// `[blocks₀ blocks₁ …]` side by side (all with the same number of rows).
    fn hstack(rows: usize, blocks: &[MatRef<'_, f64>]) -> Self {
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
    fn row(&self, i: usize) -> &[f64] {
        &self.data[i * self.stride..(i + 1) * self.stride]
    }
}

/// `a·x` for slices of equal length, a multiple of [`LANES`], with eight independent sums.
#[inline(always)]
fn dot<const FMA: bool>(a: &[f64], x: &[f64]) -> f64 {
    let mut acc = [0.0f64; LANES];
    for (ca, cx) in a.chunks_exact(LANES).zip(x.chunks_exact(LANES)) {
        for l in 0..LANES {
            acc[l] = fma::<FMA>(ca[l], cx[l], acc[l]);
        }
    }
    lane_sum(&acc)
}

#[inline(always)]
fn fma<const FMA: bool>(a: f64, b: f64, c: f64) -> f64 {
    if FMA {
        a.mul_add(b, c)
    } else {
        c + a * b
    }
}

#[inline(always)]
fn lane_sum(acc: &[f64; LANES]) -> f64 {
    ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]))
}

/// Rows of `m` applied to `x` (length `m.stride`), into `out[..m.rows]`.
///
/// The `FMA = true` instance (only reached through [`Simulator::run`] on a CPU with
/// AVX2 and FMA) uses the explicit AVX2 kernel [`avx2::gemv`]; the portable one takes
/// one [`dot`] per row.
#[inline(always)]
fn gemv<const FMA: bool>(m: &Padded, x: &[f64], out: &mut [f64]) {
    #[cfg(target_arch = "x86_64")]
    if FMA {
        // SAFETY: `FMA = true` is only instantiated by `Simulator::run_steps_avx2`, which
        // `Simulator::run` calls after detecting AVX2 and FMA.
        unsafe { avx2::gemv(m, x, out) };
        return;
    }
    let x = &x[..m.stride];
    for (i, o) in out[..m.rows].iter_mut().enumerate() {
        *o = dot::<FMA>(m.row(i), x);
    }
}

/// Appends `m·x` (its `m.rows` values) to `out`.
#[inline(always)]
fn append_gemv<const FMA: bool>(m: &Padded, x: &[f64], out: &mut Vec<f64>) {
    let start = out.len();
    out.resize(start + m.rows, 0.0);
    gemv::<FMA>(m, x, &mut out[start..]);
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use super::{dot, Padded, LANES};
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
    /// caller, `Simulator::run_steps_avx2` (AVX2 + FMA enabled), so the intrinsics inline
    /// there and the call overhead (a third of the kernel at these sizes) goes away.
    #[inline(always)]
    pub unsafe fn gemv(m: &Padded, x: &[f64], out: &mut [f64]) {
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
            *o = dot::<true>(m.row(i), x);
        }
    }
}

/// The one-step map of a subsystem in the coordinates it runs in.
#[derive(Debug, Clone)]
enum Dynamics {
    /// `[Φ Γ]` applied to the segment `[x; w]`.
    Dense(Padded),
    /// Block-diagonal coordinates; `to_state` rows give `x = V z`.
    Modal { map: Box<Modal>, to_state: Padded },
}

impl Dynamics {
    /// The map of `(Φ, Γ)`: modal when allowed and well conditioned.
    fn new(phi: MatRef<'_, f64>, gamma: MatRef<'_, f64>, form: StepForm) -> Self {
        let modal = match form {
            StepForm::Auto => Modal::new(phi, gamma),
            StepForm::Dense => None,
        };
        match modal {
            Some(map) => {
                let to_state = Padded::hstack(phi.nrows(), &[map.to_state.as_ref()]);
                Dynamics::Modal { map: Box::new(map), to_state }
            }
            None => Dynamics::Dense(Padded::hstack(phi.nrows(), &[phi, gamma])),
        }
    }

    fn form(&self) -> Form {
        match self {
            Dynamics::Dense(_) => Form::Dense,
            Dynamics::Modal { .. } => Form::Modal,
        }
    }

    /// Slots of the state in the work vector (`n` dense, `2·half` modal).
    fn len(&self, n: usize) -> usize {
        match self {
            Dynamics::Dense(_) => n,
            Dynamics::Modal { map, .. } => map.len(),
        }
    }

    /// `M` in the running coordinates (`M` for dense, `M V` for modal), `rows × n`.
    fn columns(&self, m: MatRef<'_, f64>) -> Mat<f64> {
        match self {
            Dynamics::Dense(_) => m.to_owned(),
            Dynamics::Modal { map, .. } => m * &map.to_state,
        }
    }

    /// `M` in the running coordinates (`M` for dense, `V⁻¹ M` for modal), `len × cols`.
    fn rows(&self, m: MatRef<'_, f64>) -> Mat<f64> {
        match self {
            Dynamics::Dense(_) => m.to_owned(),
            Dynamics::Modal { map, .. } => &map.from_state * m,
        }
    }

    /// Appends the physical state `x` of the running state `z` (its `n` values).
    #[inline(always)]
    fn push_state<const FMA: bool>(&self, z: &[f64], n: usize, out: &mut Vec<f64>) {
        match self {
            Dynamics::Dense(_) => out.extend_from_slice(&z[..n]),
            Dynamics::Modal { to_state, .. } => append_gemv::<FMA>(to_state, z, out),
        }
    }
}

/// `dst.extend_from_slice(src)`, with the common four-value sample (4 voltages, 4
/// sensors, 4 nodes) copied as a fixed-size array: inline moves instead of a `memcpy`
/// call, which costs more than the copy at these lengths.
#[inline(always)]
fn append(dst: &mut Vec<f64>, src: &[f64]) {
    match <&[f64; 4]>::try_from(src) {
        Ok(four) => dst.extend_from_slice(four),
        Err(_) => dst.extend_from_slice(src),
    }
}

/// The parts of a [`Simulator`] one step reads and writes, borrowed apart once per run
/// segment: the step loop then keeps their addresses and lengths in registers instead
/// of reloading them from the simulator after every store into the work vectors.
struct Stepper<'a> {
    n: usize,
    m: usize,
    p: usize,
    k: usize,
    ns: usize,
    ks: usize,
    k0: usize,
    rows_d: usize,
    rows_r: usize,
    keep_voltage: bool,
    keep_measured: bool,
    keep_state: bool,
    plant: &'a Dynamics,
    controller: &'a Dynamics,
    output: &'a Padded,
    control: &'a Padded,
    node_maps: &'a Padded,
    v_max: &'a [f64],
    noise: &'a mut Option<(Xoshiro256, f64, f64)>,
    load_term: &'a [f64],
    no_load: &'a [f64],
    scratch: &'a mut [f64],
    node_values: &'a mut [f64],
}

impl Stepper<'_> {
    /// Steps 1–2 of the module docs: measurements and saturated voltages in `cur`.
    #[inline(always)]
    fn evaluate<const FMA: bool>(&mut self, cur: &mut [f64]) {
        let (ns, m, p, k0, ks) = (self.ns, self.m, self.p, self.k0, self.ks);
        gemv::<FMA>(self.output, cur, &mut self.scratch[..p]);
        for (i, &clean) in self.scratch[..p].iter().enumerate() {
            cur[k0 + ks + i] = match self.noise {
                Some((rng, rel, abs)) => clean + (*rel * clean.abs() + *abs) * rng.uniform_pm1(),
                None => clean,
            };
        }
        gemv::<FMA>(self.control, &cur[k0..], &mut self.scratch[..m]);
        for (u, (&v, &limit)) in cur[ns..ns + m].iter_mut().zip(self.scratch[..m].iter().zip(self.v_max)) {
            // sat(v) by two comparisons (`f64::clamp` also asserts its bounds every call);
            // a NaN passes through, so a diverging loop is still reported.
            *u = if v > limit {
                limit
            } else if v < -limit {
                -limit
            } else {
                v
            };
        }
    }

    /// Appends the sample of `cur` to `out`.
    #[inline(always)]
    fn record<const FMA: bool>(&mut self, cur: &[f64], out: &mut Samples) {
        let (ns, k0, ks, rows_d) = (self.ns, self.k0, self.ks, self.rows_d);
        out.count += 1;
        gemv::<FMA>(self.node_maps, cur, self.node_values);
        append(&mut out.displacement, &self.node_values[..rows_d]);
        append(&mut out.rotation, &self.node_values[rows_d..rows_d + self.rows_r]);
        if self.keep_voltage {
            append(&mut out.voltage, &cur[ns..ns + self.m]);
        }
        if self.keep_measured {
            append(&mut out.measured, &cur[k0 + ks..k0 + ks + self.p]);
        }
        if self.keep_state {
            self.plant.push_state::<FMA>(cur, self.n, &mut out.state);
            self.controller.push_state::<FMA>(&cur[k0..], self.k, &mut out.state);
        }
    }

    /// Step 4: advances plant and controller from `cur` into `nxt` with `u`, `d`, `y` held.
    #[inline(always)]
    fn advance<const FMA: bool>(&self, cur: &[f64], nxt: &mut [f64]) {
        let (ns, m, p, k0, ks) = (self.ns, self.m, self.p, self.k0, self.ks);
        match self.plant {
            Dynamics::Dense(step) => {
                gemv::<FMA>(step, cur, &mut nxt[..ns]);
                for (x, d) in nxt[..ns].iter_mut().zip(self.load_term) {
                    *x += d;
                }
            }
            Dynamics::Modal { map, .. } => map.step::<FMA>(cur, &cur[ns..ns + m], self.load_term, nxt),
        }
        let (segment, next_segment) = (&cur[k0..], &mut nxt[k0..]);
        match self.controller {
            Dynamics::Dense(step) => gemv::<FMA>(step, segment, &mut next_segment[..ks]),
            Dynamics::Modal { map, .. } => map.step::<FMA>(segment, &segment[ks..ks + p], self.no_load, next_segment),
        }
    }
}

/// A closed loop ready to run, carrying its state between [`Simulator::run`] calls.
///
/// The work vectors hold the plant segment `[z; u]` from 0 and the controller segment
/// `[z_K; y]` from `k0`, with `z = x` (dense) or the modal coordinates.
#[derive(Debug, Clone)]
pub struct Simulator {
    n: usize,
    m: usize,
    p: usize,
    q: usize,
    k: usize,
    /// Slots of the plant and controller states in the work vectors.
    ns: usize,
    ks: usize,
    /// Start of the controller segment `[z_K; y]` in the work vectors (the plant
    /// segment `[z; u]` starts at 0).
    k0: usize,
    dt: f64,
    n_steps: u64,
    step: u64,
    finished: bool,
    /// Plant and controller maps; `Γ_d`, `C`, `[C_K D_K]`, output maps in the running
    /// coordinates.
    plant: Dynamics,
    controller: Dynamics,
    load_map: Padded,
    output: Padded,
    control: Padded,
    /// The displacement rows, then the rotation rows (in the running coordinates), then
    /// zero rows up to a multiple of four.
    node_maps: Padded,
    rows_d: usize,
    rows_r: usize,
    /// Room for one sample of `node_maps`.
    node_values: Vec<f64>,
    keep_voltage: bool,
    keep_measured: bool,
    keep_state: bool,
    decimate: u64,
    /// `step mod decimate`.
    phase: u64,
    v_max: Vec<f64>,
    noise: Option<(Xoshiro256, f64, f64)>,
    load: Load,
    load_index: usize,
    /// The first step at which the load sample after `load_index` is in force.
    next_load_step: u64,
    /// `Γ_d d_j` for the current load sample (in the running coordinates).
    load_term: Vec<f64>,
    /// The controller's (zero) addend of the modal step.
    no_load: Vec<f64>,
    /// The current load sample, zero-padded to the stride of `Γ_d`.
    load_sample: Vec<f64>,
    /// Room for `y` or the unsaturated `u` of a step.
    scratch: Vec<f64>,
    work: Vec<f64>,
    next: Vec<f64>,
    /// The fused step (module `fused`) when both subsystems run in modal coordinates, the
    /// state is not kept and the CPU has AVX2 and FMA.
    fused: Option<fused::Fused>,
}

fn check_shape(name: &'static str, m: MatRef<'_, f64>, rows: usize, cols: usize) -> Result<()> {
    if m.nrows() != rows || m.ncols() != cols {
        return Err(Error::input(name, format!("expected shape ({rows}, {cols}), got ({}, {})", m.nrows(), m.ncols())));
    }
    if (0..cols).any(|j| (0..rows).any(|i| !m[(i, j)].is_finite())) {
        return Err(Error::input(name, "contains NaN or infinite entries"));
    }
    Ok(())
}

/// Largest eigenvalue modulus.
fn spectral_radius(m: MatRef<'_, f64>) -> Result<f64> {
    if m.nrows() == 0 {
        return Ok(0.0);
    }
    let eig = m.eigenvalues().map_err(|e| Error::Numerical(format!("eigenvalues of the step matrix: {e:?}")))?;
    Ok(eig.iter().map(|z| z.re.hypot(z.im)).fold(0.0, f64::max))
}

/// The linear (unsaturated, noise-free) closed-loop step matrix of the module docs.
fn closed_loop_step(
    phi: &Mat<f64>,
    gamma_u: MatRef<'_, f64>,
    phi_k: &Mat<f64>,
    gamma_k: &Mat<f64>,
    spec: &LoopSpec<'_>,
) -> Mat<f64> {
    let (n, k) = (phi.nrows(), phi_k.nrows());
    let mut m = Mat::<f64>::zeros(n + k, n + k);
    let top_left = phi + gamma_u * spec.dk * spec.c;
    let top_right = gamma_u * spec.ck;
    let bottom_left = gamma_k * spec.c;
    m.as_mut().submatrix_mut(0, 0, n, n).copy_from(&top_left);
    m.as_mut().submatrix_mut(0, n, n, k).copy_from(&top_right);
    m.as_mut().submatrix_mut(n, 0, k, n).copy_from(&bottom_left);
    m.as_mut().submatrix_mut(n, n, k, k).copy_from(phi_k);
    m
}

impl Simulator {
    /// Discretises the loop and checks every argument before any work.
    ///
    /// `n_steps` steps are run in total (samples at `k = 0..=n_steps`); the load must
    /// start at `t ≤ 0` and reach the last step's start `(n_steps − 1)·h`. `x0` and
    /// `xk0` are the initial plant and controller states (zero when `None`).
    ///
    /// # Errors
    /// [`Error::InvalidInput`] naming the argument for mismatched shapes, non-finite
    /// entries, `dt ≤ 0`, a bad limit or noise level, a load that does not cover the
    /// run, `decimate = 0`, or RK4 unstable at this `dt`; [`Error::Numerical`] if the
    /// discretisation fails.
    pub fn new(
        spec: &LoopSpec<'_>,
        load: Load,
        outputs: &OutputSpec<'_>,
        n_steps: u64,
        x0: Option<&[f64]>,
        xk0: Option<&[f64]>,
    ) -> Result<Self> {
        let n = spec.a.nrows();
        let (m, q, p, k) = (spec.b.ncols(), spec.g.ncols(), spec.c.nrows(), spec.ak.nrows());
        check_shape("A", spec.a, n, n)?;
        check_shape("B", spec.b, n, m)?;
        check_shape("G", spec.g, n, q)?;
        check_shape("C", spec.c, p, n)?;
        check_shape("A_K", spec.ak, k, k)?;
        check_shape("B_K", spec.bk, k, p)?;
        check_shape("C_K", spec.ck, m, k)?;
        check_shape("D_K", spec.dk, m, p)?;
        ensure_positive("dt", spec.dt)?;
        if spec.v_max.len() != m {
            return Err(Error::input("v_max", format!("expected {m} limits, got {}", spec.v_max.len())));
        }
        if let Some(v) = spec.v_max.iter().find(|v| v.is_nan() || **v <= 0.0) {
            return Err(Error::input("v_max", format!("limits must be > 0 (inf for none), got {v}")));
        }
        if let Some(noise) = spec.noise {
            for (name, value) in [("noise", noise.relative), ("noise", noise.absolute)] {
                if !(value.is_finite() && value >= 0.0) {
                    return Err(Error::input(name, format!("levels must be finite and >= 0, got {value}")));
                }
            }
        }
        if n_steps == 0 {
            return Err(Error::input("t_final", "the run must have at least one step"));
        }
        if outputs.decimate == 0 {
            return Err(Error::input("decimate", "must be >= 1"));
        }
        let (rows_d, rows_r) = (outputs.displacement_map.nrows(), outputs.rotation_map.nrows());
        check_shape("displacement_map", outputs.displacement_map, rows_d, n)?;
        check_shape("rotation_map", outputs.rotation_map, rows_r, n)?;
        if load.forces.len() != load.t.len() * q {
            return Err(Error::input("load", format!("expected {q} force channels (columns of G)")));
        }
        let margin = 1e-6 * spec.dt;
        if load.t[0] > margin {
            return Err(Error::input("load", format!("must start at t <= 0, starts at {}", load.t[0])));
        }
        let last_start = (n_steps - 1) as f64 * spec.dt;
        let t_end = load.t[load.t.len() - 1];
        if t_end < last_start - margin {
            return Err(Error::input(
                "load",
                format!("ends at t = {t_end} s, before the run's last step at t = {last_start} s"),
            ));
        }
        for (name, init, len) in [("x0", x0, n), ("xk0", xk0, k)] {
            if let Some(v) = init {
                if v.len() != len {
                    return Err(Error::input(name, format!("expected length {len}, got {}", v.len())));
                }
                ensure_finite(name, v)?;
            }
        }

        let exact = spec.method == Method::Zoh;
        let inputs = Mat::from_fn(n, m + q, |i, j| if j < m { spec.b[(i, j)] } else { spec.g[(i, j - m)] });
        let (phi, gamma) = discretize(spec.a, inputs.as_ref(), spec.dt, exact)?;
        let (phi_k, gamma_k) = discretize(spec.ak, spec.bk, spec.dt, exact)?;
        let gamma_u = gamma.as_ref().submatrix(0, 0, n, m);
        let gamma_d = gamma.as_ref().submatrix(0, m, n, q);
        if spec.method == Method::Rk4 {
            let rho = spectral_radius(closed_loop_step(&phi, gamma_u, &phi_k, &gamma_k, spec).as_ref())?;
            let (phi_e, gamma_e) = discretize(spec.a, inputs.as_ref(), spec.dt, true)?;
            let (phi_ke, gamma_ke) = discretize(spec.ak, spec.bk, spec.dt, true)?;
            let exact_step = closed_loop_step(&phi_e, gamma_e.as_ref().submatrix(0, 0, n, m), &phi_ke, &gamma_ke, spec);
            let rho_exact = spectral_radius(exact_step.as_ref())?;
            // Unstable integration: RK4 grows where the exact step does not, or grows more
            // than twice as fast as an (unstable) exact loop.
            if rho > 1.0 + 1e-12 && (rho_exact <= 1.0 || rho - 1.0 > 2.0 * (rho_exact - 1.0)) {
                let fastest = spectral_radius(spec.a)?.max(spectral_radius(spec.ak)?);
                return Err(Error::input(
                    "dt",
                    format!(
                        "RK4 is unstable at dt = {:e} s: its closed-loop step matrix has spectral radius {rho:.6} \
                         (the exact step has {rho_exact:.6}); the fastest mode is {fastest:.4e} rad/s, so use \
                         dt below about {:.2e} s or method='zoh'",
                        spec.dt,
                        2.7 / fastest
                    ),
                ));
            }
        }

        let plant = Dynamics::new(phi.as_ref(), gamma_u, spec.form);
        let controller = Dynamics::new(phi_k.as_ref(), gamma_k.as_ref(), spec.form);
        let (ns, ks) = (plant.len(n), controller.len(k));
        let k0 = pad(ns + m);
        let work_len = k0 + pad(ks + p);
        let mut work = vec![0.0; work_len];
        for (init, dynamics, len, start) in [(x0, &plant, n, 0), (xk0, &controller, k, k0)] {
            if let Some(v) = init {
                let z = dynamics.rows(Mat::from_fn(len, 1, |i, _| v[i]).as_ref());
                for i in 0..z.nrows() {
                    work[start + i] = z[(i, 0)];
                }
            }
        }
        let (output, control) = (plant.columns(spec.c), controller.columns(spec.ck));
        let load_map = plant.rows(gamma_d);
        // Zero rows pad the maps to whole blocks of four rows for the gemv kernel.
        let node_rows = (rows_d + rows_r).div_ceil(4) * 4;
        let node_maps = Mat::from_fn(node_rows, n, |i, j| {
            if i < rows_d {
                outputs.displacement_map[(i, j)]
            } else if i < rows_d + rows_r {
                outputs.rotation_map[(i - rows_d, j)]
            } else {
                0.0
            }
        });
        let node_maps = plant.columns(node_maps.as_ref());
        let fused = match (&plant, &controller) {
            (Dynamics::Modal { map: plant_map, .. }, Dynamics::Modal { map: controller_map, .. })
                if !outputs.state && fused_step_available() =>
            {
                let control =
                    Mat::from_fn(m, ks + p, |i, j| if j < ks { control[(i, j)] } else { spec.dk[(i, j - ks)] });
                Some(fused::Fused::new(&fused::FusedSpec {
                    plant: plant_map,
                    controller: controller_map,
                    output: output.as_ref(),
                    control: control.as_ref(),
                    nodes: node_maps.as_ref(),
                    rows_d,
                    rows_r,
                    v_max: spec.v_max,
                    k0,
                    keep_voltage: outputs.voltage,
                    keep_measured: outputs.measured,
                }))
            }
            _ => None,
        };
        let noise = spec.noise.map(|nm| (Xoshiro256::from_seed(nm.seed), nm.relative, nm.absolute));
        let mut sim = Simulator {
            n,
            m,
            p,
            q,
            k,
            ns,
            ks,
            k0,
            dt: spec.dt,
            n_steps,
            step: 0,
            finished: false,
            plant,
            controller,
            load_map: Padded::hstack(ns, &[load_map.as_ref()]),
            output: Padded::hstack(p, &[output.as_ref()]),
            control: Padded::hstack(m, &[control.as_ref(), spec.dk]),
            node_maps: Padded::hstack(node_rows, &[node_maps.as_ref()]),
            rows_d,
            rows_r,
            node_values: vec![0.0; node_rows],
            keep_voltage: outputs.voltage,
            keep_measured: outputs.measured,
            keep_state: outputs.state,
            decimate: outputs.decimate as u64,
            phase: 0,
            v_max: spec.v_max.to_vec(),
            noise,
            load,
            load_index: 0,
            next_load_step: 0,
            load_term: vec![0.0; ns],
            no_load: vec![0.0; ks],
            load_sample: vec![0.0; pad(q)],
            scratch: vec![0.0; m.max(p)],
            next: vec![0.0; work_len],
            work,
            fused,
        };
        sim.seek_load(0);
        sim.update_load_term();
        Ok(sim)
    }

    /// Runs the general step loop even where the fused step applies (for parity tests).
    #[cfg(test)]
    pub(crate) fn without_fused_step(mut self) -> Self {
        self.fused = None;
        self
    }

    /// The coordinates the plant and the controller run in.
    pub fn forms(&self) -> (Form, Form) {
        (self.plant.form(), self.controller.form())
    }

    /// Total number of steps of the run.
    pub fn n_steps(&self) -> u64 {
        self.n_steps
    }

    /// Steps done so far.
    pub fn steps_done(&self) -> u64 {
        self.step
    }

    /// Number of samples the whole run keeps: `⌊n_steps / decimate⌋ + 1`.
    pub fn n_samples(&self) -> usize {
        (self.n_steps / self.decimate) as usize + 1
    }

    /// Widths of the kept quantities: (displacement, rotation, voltage, measured, state).
    pub fn widths(&self) -> (usize, usize, usize, usize, usize) {
        (
            self.rows_d,
            self.rows_r,
            if self.keep_voltage { self.m } else { 0 },
            if self.keep_measured { self.p } else { 0 },
            if self.keep_state { self.n + self.k } else { 0 },
        )
    }

    /// Whether load sample `j` is in force at step `step` (`t_j ≤ step·h`, with a
    /// tolerance of 10⁻⁶ h for sample times that are multiples of `h` up to rounding).
    fn load_started(&self, j: usize, step: u64) -> bool {
        self.load.t[j] <= step as f64 * self.dt + 1e-6 * self.dt
    }

    /// Moves the load pointer to the sample in force at step `step`; whether it moved.
    /// Also finds the first step at which the next sample takes over, so that the step
    /// loop only compares step counts.
    fn seek_load(&mut self, step: u64) -> bool {
        let start = self.load_index;
        while self.load_index + 1 < self.load.t.len() && self.load_started(self.load_index + 1, step) {
            self.load_index += 1;
        }
        let next = self.load_index + 1;
        self.next_load_step = if next < self.load.t.len() {
            // A guess from the sample time, then the exact test (monotone in the step).
            let mut s = ((self.load.t[next] / self.dt - 1e-6).ceil().max(0.0) as u64).max(step + 1);
            while s > step + 1 && self.load_started(next, s - 1) {
                s -= 1;
            }
            while !self.load_started(next, s) {
                s += 1;
            }
            s
        } else {
            u64::MAX
        };
        self.load_index != start
    }

    fn update_load_term(&mut self) {
        let (q, start) = (self.q, self.load_index * self.q);
        self.load_sample[..q].copy_from_slice(&self.load.forces[start..start + q]);
        for i in 0..self.ns {
            self.load_term[i] = dot::<false>(self.load_map.row(i), &self.load_sample);
        }
    }

    /// Runs `steps` steps: between load samples, [`Self::run_segment`].
    #[inline(always)]
    fn run_steps<const FMA: bool>(&mut self, steps: u64, out: &mut Samples) {
        let mut done = 0;
        while done < steps {
            if self.step == self.next_load_step && self.seek_load(self.step) {
                self.update_load_term();
            }
            let segment = (steps - done).min(self.next_load_step - self.step);
            self.run_segment::<FMA>(segment, out);
            done += segment;
        }
    }

    /// The pieces one step reads and writes, borrowed apart (see [`Stepper`]), with the
    /// two work vectors and the step and phase counters.
    fn split(&mut self) -> (Stepper<'_>, &mut Vec<f64>, &mut Vec<f64>, &mut u64, &mut u64) {
        let Simulator {
            n,
            m,
            p,
            k,
            ns,
            ks,
            k0,
            plant,
            controller,
            output,
            control,
            node_maps,
            rows_d,
            rows_r,
            node_values,
            keep_voltage,
            keep_measured,
            keep_state,
            v_max,
            noise,
            load_term,
            no_load,
            scratch,
            work,
            next,
            step,
            phase,
            ..
        } = self;
        let stepper = Stepper {
            n: *n,
            m: *m,
            p: *p,
            k: *k,
            ns: *ns,
            ks: *ks,
            k0: *k0,
            rows_d: *rows_d,
            rows_r: *rows_r,
            keep_voltage: *keep_voltage,
            keep_measured: *keep_measured,
            keep_state: *keep_state,
            plant,
            controller,
            output,
            control,
            node_maps,
            v_max,
            noise,
            load_term,
            no_load,
            scratch,
            node_values,
        };
        (stepper, work, next, step, phase)
    }

    /// Steps 1, 2 and 4 of the module docs `steps` times with the load term fixed,
    /// keeping every `decimate`-th sample.
    #[inline(always)]
    fn run_segment<const FMA: bool>(&mut self, steps: u64, out: &mut Samples) {
        let decimate = self.decimate;
        #[cfg(target_arch = "x86_64")]
        if FMA {
            let Simulator { fused, work, next, load_term, noise, phase, step, node_values, .. } = self;
            if let Some(fused) = fused {
                let segment = fused::Segment { work, next, load_term, noise, phase, decimate, node_values };
                // SAFETY: `FMA = true` is only instantiated by `run_steps_avx2` (AVX2 + FMA
                // detected by `run`), and `fused` was made for these work vectors.
                unsafe { fused.run_segment(steps, segment, out) };
                *step += steps;
                return;
            }
        }
        let (mut stepper, work, next, step, phase) = self.split();
        let (mut cur, mut nxt): (&mut [f64], &mut [f64]) = (work, next);
        for _ in 0..steps {
            stepper.evaluate::<FMA>(cur);
            if *phase == 0 {
                stepper.record::<FMA>(cur, out);
            }
            stepper.advance::<FMA>(cur, nxt);
            std::mem::swap(&mut cur, &mut nxt);
            *step += 1;
            *phase += 1;
            if *phase == decimate {
                *phase = 0;
            }
        }
        if steps % 2 == 1 {
            std::mem::swap(work, next);
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    fn run_steps_avx2(&mut self, steps: u64, out: &mut Samples) {
        self.run_steps::<true>(steps, out);
    }

    /// Runs up to `max_steps` more steps, appending the kept samples to `out`;
    /// returns the number of steps done. After the last step, call [`Simulator::finish`]
    /// for the final sample.
    ///
    /// # Errors
    /// [`Error::Numerical`] when the state stops being finite (a diverging loop).
    pub fn run(&mut self, max_steps: u64, out: &mut Samples) -> Result<u64> {
        let steps = max_steps.min(self.n_steps - self.step);
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
                // SAFETY: the CPU supports the features enabled on `run_steps_avx2`.
                unsafe { self.run_steps_avx2(steps, out) };
            } else {
                self.run_steps::<false>(steps, out);
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        self.run_steps::<false>(steps, out);
        self.check_finite()?;
        Ok(steps)
    }

    fn check_finite(&self) -> Result<()> {
        let plant = &self.work[..self.ns];
        let ctrl = &self.work[self.k0..self.k0 + self.ks];
        if plant.iter().chain(ctrl).all(|v| v.is_finite()) {
            Ok(())
        } else {
            Err(Error::Numerical(format!(
                "the closed loop diverged: the state is not finite at t = {} s",
                self.step as f64 * self.dt
            )))
        }
    }

    /// Evaluates and keeps the final sample (`k = n_steps`, if on the decimation grid).
    ///
    /// # Errors
    /// [`Error::InvalidInput`] (argument `t_final`) if steps remain or it was already called.
    pub fn finish(&mut self, out: &mut Samples) -> Result<()> {
        if self.step != self.n_steps || self.finished {
            return Err(Error::input("t_final", "finish() needs a completed run, called once"));
        }
        self.finished = true;
        let (mut stepper, work, _, _, phase) = self.split();
        stepper.evaluate::<false>(work);
        if *phase == 0 {
            stepper.record::<false>(work, out);
        }
        Ok(())
    }

    /// The current plant and controller states `(x, x_K)` (mapped back from modal
    /// coordinates where used).
    pub fn state(&self) -> (Vec<f64>, Vec<f64>) {
        let (mut x, mut xk) = (Vec::with_capacity(self.n), Vec::with_capacity(self.k));
        self.plant.push_state::<false>(&self.work, self.n, &mut x);
        self.controller.push_state::<false>(&self.work[self.k0..], self.k, &mut xk);
        (x, xk)
    }
}

/// Whether the CPU runs the fused step (module `fused` needs AVX2 and FMA).
fn fused_step_available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Runs a whole loop in one call (see [`Simulator::new`]).
///
/// # Errors
/// As [`Simulator::new`] and [`Simulator::run`].
pub fn simulate(
    spec: &LoopSpec<'_>,
    load: Load,
    outputs: &OutputSpec<'_>,
    n_steps: u64,
    x0: Option<&[f64]>,
) -> Result<Samples> {
    let mut sim = Simulator::new(spec, load, outputs, n_steps, x0, None)?;
    let mut out = Samples::with_capacity(sim.n_samples(), sim.widths());
    sim.run(n_steps, &mut out)?;
    sim.finish(&mut out)?;
    Ok(out)
}

#[cfg(test)]
mod tests;
