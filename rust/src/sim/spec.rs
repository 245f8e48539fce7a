//! What a run is asked to do: the loop, what to keep, the load, and the kept samples,
//!
//! ```text
//!   plant        ẋ = A x + B u + G d,   y = C x + n,         d held between load samples,
//!   controller   ẋ_K = A_K x_K + B_K y,  u = sat(C_K x_K + D_K y),
//!   kept         sample i = step i·decimate:  (N_d x, N_r x, u, y, [x; x_K]),
//! ```
//!
//! and the checks of every argument, before any work.

use super::buffers;
use crate::error::{ensure_finite, ensure_positive, Error, Result};
use faer::MatRef;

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
    /// Modal coordinates for each subsystem whose basis passes the tests of [`modal`](super::modal),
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
    /// Block-diagonal coordinates `z = V⁻¹x` (see [`modal`](super::modal)).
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
    /// Seed of the [`super::Xoshiro256`] stream.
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

impl<'a> LoopSpec<'a> {
    /// The loop of `[A, B, G, C, A_K, B_K, C_K, D_K]` (in that order).
    pub fn new(
        matrices: [MatRef<'a, f64>; 8],
        v_max: &'a [f64],
        noise: Option<NoiseModel>,
        dt: f64,
        method: Method,
        form: StepForm,
    ) -> Self {
        let [a, b, g, c, ak, bk, ck, dk] = matrices;
        LoopSpec { a, b, g, c, ak, bk, ck, dk, v_max, noise, dt, method, form }
    }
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
    pub(super) t: Vec<f64>,
    pub(super) forces: Vec<f64>,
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

    /// Whether sample `j` is in force at step `step` of `dt` (`t_j ≤ step·dt`, with a
    /// tolerance of 10⁻⁶ dt for sample times that are multiples of `dt` up to rounding).
    #[inline]
    pub(super) fn started(&self, j: usize, step: u64, dt: f64) -> bool {
        self.t[j] <= step as f64 * dt + 1e-6 * dt
    }

    /// The sample in force at step `step` of `dt`, looking on from sample `from` (a run's
    /// steps only move forward).
    #[inline]
    pub(super) fn in_force(&self, mut from: usize, step: u64, dt: f64) -> usize {
        while from + 1 < self.t.len() && self.started(from + 1, step, dt) {
            from += 1;
        }
        from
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
    /// Running metrics instead of the samples (see [`Running`]): when set, a run keeps no
    /// sample, only `count` and these accumulators.
    pub running: Option<Running>,
}

/// Running metrics of the kept samples, instead of the samples themselves:
///
/// ```text
///   Σᵢ sᵢ²   (compensated: Kahan's summation, error ≈ ε·Σ sᵢ² whatever the count),
///   maxᵢ |sᵢ|   for each displacement row s,     maxᵢ |uᵢ|   for each actuator,
/// ```
///
/// so that `√(Σ sᵢ² / count)` is the RMS over the kept samples (as `numpy.sqrt(numpy.mean(s**2))`
/// of the kept history, to rounding). A NaN sample makes its sums and peaks NaN.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Running {
    /// Σ sᵢ² per displacement row.
    pub sum_squares: Vec<f64>,
    /// The running compensation of each sum (Kahan).
    pub(super) compensation: Vec<f64>,
    /// maxᵢ |sᵢ| per displacement row.
    pub peak: Vec<f64>,
    /// maxᵢ |uᵢ| per actuator.
    pub peak_voltage: Vec<f64>,
}

impl Running {
    /// Empty accumulators for `rows` displacement rows and `m` actuators.
    pub fn new(rows: usize, m: usize) -> Self {
        Running {
            sum_squares: vec![0.0; rows],
            compensation: vec![0.0; rows],
            peak: vec![0.0; rows],
            peak_voltage: vec![0.0; m],
        }
    }

    /// Adds one sample: the displacement rows `s` and the voltages `u`.
    #[inline(always)]
    pub(super) fn add(&mut self, s: &[f64], u: &[f64]) {
        let rows = self.sum_squares.len();
        for (((sum, comp), peak), &v) in
            self.sum_squares.iter_mut().zip(&mut self.compensation).zip(&mut self.peak).zip(&s[..rows])
        {
            let y = v * v - *comp;
            let t = *sum + y;
            *comp = (t - *sum) - y;
            *sum = t;
            *peak = max_keeping_nan(*peak, v.abs());
        }
        for (peak, &v) in self.peak_voltage.iter_mut().zip(u) {
            *peak = max_keeping_nan(*peak, v.abs());
        }
    }
}

/// `max(a, b)`, NaN when either is.
#[inline(always)]
fn max_keeping_nan(a: f64, b: f64) -> f64 {
    if a >= b || a.is_nan() {
        a
    } else {
        b
    }
}

/// Values per sample of each kept quantity: (displacement, rotation, voltage, measured, state).
pub type Widths = (usize, usize, usize, usize, usize);

impl Samples {
    /// Reserves room for `count` more samples of the given widths, so that appending them
    /// never reallocates (nothing to reserve with running metrics); `false` (nothing reserved beyond what fits) when the sizes
    /// overflow or the memory cannot be allocated. Never aborts.
    pub fn try_reserve(&mut self, count: u64, (d, r, v, y, x): Widths) -> bool {
        if self.running.is_some() {
            return true;
        }
        let Ok(count) = usize::try_from(count) else {
            return false;
        };
        [
            (&mut self.displacement, d),
            (&mut self.rotation, r),
            (&mut self.voltage, v),
            (&mut self.measured, y),
            (&mut self.state, x),
        ]
        .into_iter()
        .all(|(values, width)| count.checked_mul(width).is_some_and(|more| reserve(values, more)))
    }
}

/// Room for `more` values in `values`: a reused buffer ([`buffers::take`]) when `values`
/// has none yet, else a reservation; whether it succeeded.
fn reserve(values: &mut Vec<f64>, more: usize) -> bool {
    if values.capacity() == 0 {
        if let Some(buffer) = buffers::take(more) {
            *values = buffer;
            return true;
        }
    }
    values.try_reserve_exact(more).is_ok()
}

/// Most steps a run may have (so that the `n_steps + 1` samples of `decimate = 1` count in 64 bits).
pub const MAX_STEPS: u64 = u64::MAX - 1;

/// The sizes of a loop whose arguments passed [`Dims::check`].
#[derive(Debug, Clone, Copy)]
pub(super) struct Dims {
    /// Plant states, actuators, load channels, measurements.
    pub n: usize,
    pub m: usize,
    pub q: usize,
    pub p: usize,
    /// Controller order.
    pub k: usize,
    /// Displacement and rotation rows kept.
    pub rows_d: usize,
    pub rows_r: usize,
}

impl Dims {
    /// Checks every argument of [`super::Simulator::new`] (shapes, finite entries, `dt`,
    /// limits, noise levels, step count, decimation, load coverage, initial states).
    pub(super) fn check(
        spec: &LoopSpec<'_>,
        load: &Load,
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
        if n_steps > MAX_STEPS {
            return Err(Error::input("t_final", format!("the run may have at most {MAX_STEPS} steps, got {n_steps}")));
        }
        if outputs.decimate == 0 {
            return Err(Error::input("decimate", "must be >= 1"));
        }
        let (rows_d, rows_r) = (outputs.displacement_map.nrows(), outputs.rotation_map.nrows());
        check_shape("displacement_map", outputs.displacement_map, rows_d, n)?;
        check_shape("rotation_map", outputs.rotation_map, rows_r, n)?;
        check_load_covers_the_run(load, q, n_steps, spec.dt)?;
        for (name, init, len) in [("x0", x0, n), ("xk0", xk0, k)] {
            if let Some(v) = init {
                if v.len() != len {
                    return Err(Error::input(name, format!("expected length {len}, got {}", v.len())));
                }
                ensure_finite(name, v)?;
            }
        }
        Ok(Dims { n, m, q, p, k, rows_d, rows_r })
    }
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

/// The load has `q` channels, starts at `t ≤ 0` and reaches the last step's start
/// `(n_steps − 1)·dt` (both up to 10⁻⁶ dt).
fn check_load_covers_the_run(load: &Load, q: usize, n_steps: u64, dt: f64) -> Result<()> {
    if load.forces.len() != load.t.len() * q {
        return Err(Error::input("load", format!("expected {q} force channels (columns of G)")));
    }
    let margin = 1e-6 * dt;
    if load.t[0] > margin {
        return Err(Error::input("load", format!("must start at t <= 0, starts at {}", load.t[0])));
    }
    let last_start = (n_steps - 1) as f64 * dt;
    let t_end = load.t[load.t.len() - 1];
    if t_end < last_start - margin {
        return Err(Error::input(
            "load",
            format!("ends at t = {t_end} s, before the run's last step at t = {last_start} s"),
        ));
    }
    Ok(())
}
