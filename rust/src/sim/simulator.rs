//! The closed loop ready to run: its one-step maps in the running coordinates, the work
//! vectors and the load pointer,
//!
//! ```text
//!   work = [z; u | z_K; y]   (plant segment from 0, controller segment from k0),
//!   (Φ, [Γ_u Γ_d]) = discretize(A, [B G], h),   (Φ_K, Γ_K) = discretize(A_K, B_K, h),
//! ```
//!
//! set up by [`Simulator::new`] in named steps (checks, one-step maps, RK4 stability,
//! coordinates, maps in those coordinates, initial state, fused step) and advanced in
//! chunks by [`Simulator::run`].

use super::expm::discretize;
use super::fused;
use super::kernels::{dot, pad, Padded};
use super::spec::{Dims, Form, Load, LoopSpec, Method, OutputSpec, Samples, Widths};
use super::step::{Dynamics, Stepper};
use super::Xoshiro256;
use crate::error::{Error, Result};
use crate::simd::{self, Scalar, Simd, WithSimd};
use faer::{Mat, MatRef};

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
    pub(super) ns: usize,
    pub(super) ks: usize,
    /// Start of the controller segment `[z_K; y]` in the work vectors (the plant
    /// segment `[z; u]` starts at 0).
    pub(super) k0: usize,
    pub(super) dt: f64,
    pub(super) n_steps: u64,
    pub(super) step: u64,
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
    pub(super) decimate: u64,
    /// `step mod decimate`.
    pub(super) phase: u64,
    v_max: Vec<f64>,
    pub(super) noise: Option<(Xoshiro256, f64, f64)>,
    pub(super) load: Load,
    load_index: usize,
    /// The first step at which the load sample after `load_index` is in force.
    next_load_step: u64,
    /// `Γ_d d_j` for the current load sample (in the running coordinates).
    pub(super) load_term: Vec<f64>,
    /// The controller's (zero) addend of the modal step.
    no_load: Vec<f64>,
    /// The current load sample, zero-padded to the stride of `Γ_d`.
    load_sample: Vec<f64>,
    /// Room for `y` or the unsaturated `u` of a step.
    scratch: Vec<f64>,
    pub(super) work: Vec<f64>,
    next: Vec<f64>,
    /// The fused step (module `fused`) when both subsystems run in modal coordinates (or
    /// the controller has order 0) and the state is not kept; the step loop runs it when the
    /// CPU has AVX2 and FMA.
    pub(super) fused: Option<fused::Fused>,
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

/// The one-step maps of plant and controller with their inputs held over a step.
struct OneStepMaps {
    /// `Φ` and `[Γ_u Γ_d]` of the plant.
    phi: Mat<f64>,
    gamma: Mat<f64>,
    /// `Φ_K` and `Γ_K` of the controller.
    phi_k: Mat<f64>,
    gamma_k: Mat<f64>,
    /// Actuators `m` (the columns of `Γ_u`).
    m: usize,
}

impl OneStepMaps {
    /// The maps of `spec.method` (exact ZOH or RK4).
    fn new(spec: &LoopSpec<'_>, dims: &Dims) -> Result<Self> {
        Self::with_method(spec, dims, spec.method == Method::Zoh)
    }

    /// The maps of the exact step (`exact`) or of RK4.
    fn with_method(spec: &LoopSpec<'_>, dims: &Dims, exact: bool) -> Result<Self> {
        let (phi, gamma) = plant_maps(spec, dims, exact)?;
        let (phi_k, gamma_k) = discretize(spec.ak, spec.bk, spec.dt, exact)?;
        Ok(OneStepMaps { phi, gamma, phi_k, gamma_k, m: dims.m })
    }

    /// `Γ_u`, the actuator columns of `Γ`.
    fn gamma_u(&self) -> MatRef<'_, f64> {
        self.gamma.as_ref().submatrix(0, 0, self.phi.nrows(), self.m)
    }

    /// `Γ_d`, the load columns of `Γ`.
    fn gamma_d(&self) -> MatRef<'_, f64> {
        let n = self.phi.nrows();
        self.gamma.as_ref().submatrix(0, self.m, n, self.gamma.ncols() - self.m)
    }

    /// Spectral radius of the linear closed-loop step matrix of these maps.
    fn closed_loop_radius(&self, spec: &LoopSpec<'_>) -> Result<f64> {
        spectral_radius(closed_loop_step(&self.phi, self.gamma_u(), &self.phi_k, &self.gamma_k, spec).as_ref())
    }

    /// Refuses an RK4 step that is unstable where the exact step is not, or that grows more
    /// than twice as fast as an (unstable) exact loop: the integrator, not the loop, is
    /// unstable.
    fn check_rk4_stability(&self, spec: &LoopSpec<'_>, dims: &Dims) -> Result<()> {
        let rho = self.closed_loop_radius(spec)?;
        let rho_exact = Self::with_method(spec, dims, true)?.closed_loop_radius(spec)?;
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
        Ok(())
    }
}

/// `(Φ, [Γ_u Γ_d])` of the plant: the exact step (`exact`) or RK4.
fn plant_maps(spec: &LoopSpec<'_>, dims: &Dims, exact: bool) -> Result<(Mat<f64>, Mat<f64>)> {
    let (n, m, q) = (dims.n, dims.m, dims.q);
    let inputs = Mat::from_fn(n, m + q, |i, j| if j < m { spec.b[(i, j)] } else { spec.g[(i, j - m)] });
    discretize(spec.a, inputs.as_ref(), spec.dt, exact)
}

/// The one-step maps of a loop in the coordinates it runs in: what [`Simulator::new`] derives
/// from the loop's matrices before it lays the maps out, so that loops sharing a plant or a
/// controller can share it (module `batch`).
#[derive(Debug, Clone)]
pub(super) struct Prepared {
    pub(super) plant: Dynamics,
    pub(super) controller: Dynamics,
    /// `Γ_d` in the original coordinates (`n × q`).
    pub(super) gamma_d: Mat<f64>,
}

impl Prepared {
    /// The maps of `spec.method` (checked for RK4 stability).
    fn new(spec: &LoopSpec<'_>, dims: &Dims) -> Result<Self> {
        let maps = OneStepMaps::new(spec, dims)?;
        if spec.method == Method::Rk4 {
            maps.check_rk4_stability(spec, dims)?;
        }
        Ok(Prepared {
            plant: Dynamics::new(maps.phi.as_ref(), maps.gamma_u(), spec.form),
            controller: Dynamics::new(maps.phi_k.as_ref(), maps.gamma_k.as_ref(), spec.form),
            gamma_d: maps.gamma_d().to_owned(),
        })
    }

    /// The plant's exact (ZOH) maps, as [`Prepared::new`] makes them: `(dynamics, Γ_d)`.
    pub(super) fn exact_plant(spec: &LoopSpec<'_>, dims: &Dims) -> Result<(Dynamics, Mat<f64>)> {
        let (phi, gamma) = plant_maps(spec, dims, true)?;
        let (n, m) = (dims.n, dims.m);
        let gamma_u = gamma.as_ref().submatrix(0, 0, n, m);
        let gamma_d = gamma.as_ref().submatrix(0, m, n, gamma.ncols() - m).to_owned();
        Ok((Dynamics::new(phi.as_ref(), gamma_u, spec.form), gamma_d))
    }

    /// The controller's exact (ZOH) maps, as [`Prepared::new`] makes them.
    pub(super) fn exact_controller(spec: &LoopSpec<'_>) -> Result<Dynamics> {
        let (phi_k, gamma_k) = discretize(spec.ak, spec.bk, spec.dt, true)?;
        Ok(Dynamics::new(phi_k.as_ref(), gamma_k.as_ref(), spec.form))
    }
}

/// The maps the step loop reads, in the coordinates plant and controller run in.
struct RunningMaps {
    /// `C` in the plant's coordinates (`p × ns`).
    output: Mat<f64>,
    /// `C_K` in the controller's coordinates (`m × ks`).
    control: Mat<f64>,
    /// `Γ_d` in the plant's coordinates (`ns × q`).
    load_map: Mat<f64>,
    /// The displacement rows, the rotation rows, then zero rows up to a multiple of four
    /// (whole blocks for the gemv kernel), in the plant's coordinates.
    node_maps: Mat<f64>,
}

impl RunningMaps {
    fn new(
        spec: &LoopSpec<'_>,
        outputs: &OutputSpec<'_>,
        dims: &Dims,
        (plant, controller): (&Dynamics, &Dynamics),
        gamma_d: MatRef<'_, f64>,
    ) -> Self {
        let (n, rows_d, rows_r) = (dims.n, dims.rows_d, dims.rows_r);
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
        RunningMaps {
            output: plant.columns(spec.c),
            control: controller.columns(spec.ck),
            load_map: plant.rows(gamma_d),
            node_maps: plant.columns(node_maps.as_ref()),
        }
    }
}

/// The work vector `[z; u | z_K; y]` (length `len`, controller segment from `k0`) with
/// the initial states `x0`, `xk0` (zero when `None`) in the running coordinates.
fn initial_work(
    len: usize,
    k0: usize,
    (plant, controller): (&Dynamics, &Dynamics),
    (x0, xk0): (Option<&[f64]>, Option<&[f64]>),
    (n, k): (usize, usize),
) -> Vec<f64> {
    let mut work = vec![0.0; len];
    for (init, dynamics, len, start) in [(x0, plant, n, 0), (xk0, controller, k, k0)] {
        if let Some(v) = init {
            let z = dynamics.rows(Mat::from_fn(len, 1, |i, _| v[i]).as_ref());
            for i in 0..z.nrows() {
                work[start + i] = z[(i, 0)];
            }
        }
    }
    work
}

/// The fused step (module `fused`) when the plant runs in modal coordinates and the
/// controller too (or has order 0: a static gain, e.g. the open loop) and the state is not
/// kept. (Made whatever the CPU: the step loop runs it only with AVX2 and FMA, the loops side
/// by side in the SIMD lanes of module `lanes` read their maps from it with either token.)
fn fused_step(
    spec: &LoopSpec<'_>,
    outputs: &OutputSpec<'_>,
    dims: &Dims,
    (plant, controller): (&Dynamics, &Dynamics),
    maps: &RunningMaps,
    k0: usize,
) -> Option<fused::Fused> {
    let controller_map = match controller {
        Dynamics::Modal { map, .. } => Some(&**map),
        Dynamics::Dense(_) if dims.k == 0 => None,
        Dynamics::Dense(_) => return None,
    };
    match plant {
        Dynamics::Modal { map: plant_map, .. } if !outputs.state => {
            let (m, p, ks) = (dims.m, dims.p, controller.len(dims.k));
            let control =
                Mat::from_fn(m, ks + p, |i, j| if j < ks { maps.control[(i, j)] } else { spec.dk[(i, j - ks)] });
            Some(fused::Fused::new(&fused::FusedSpec {
                plant: plant_map,
                controller: controller_map,
                output: maps.output.as_ref(),
                control: control.as_ref(),
                nodes: maps.node_maps.as_ref(),
                rows_d: dims.rows_d,
                rows_r: dims.rows_r,
                v_max: spec.v_max,
                k0,
                keep_voltage: outputs.voltage,
                keep_measured: outputs.measured,
            }))
        }
        _ => None,
    }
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
        let dims = Dims::check(spec, &load, outputs, n_steps, x0, xk0)?;
        let prepared = Prepared::new(spec, &dims)?;
        Ok(Self::from_prepared(spec, load, outputs, n_steps, (x0, xk0), &dims, prepared))
    }

    /// [`Simulator::new`] from the loop's checked sizes and its maps (`spec`'s own, or shared
    /// with loops of the same plant or controller).
    pub(super) fn from_prepared(
        spec: &LoopSpec<'_>,
        load: Load,
        outputs: &OutputSpec<'_>,
        n_steps: u64,
        (x0, xk0): (Option<&[f64]>, Option<&[f64]>),
        dims: &Dims,
        prepared: Prepared,
    ) -> Self {
        let Prepared { plant, controller, gamma_d } = prepared;
        let Dims { n, m, q, p, k, rows_d, rows_r } = *dims;
        let (ns, ks) = (plant.len(n), controller.len(k));
        let k0 = pad(ns + m);
        let work_len = k0 + pad(ks + p);
        let work = initial_work(work_len, k0, (&plant, &controller), (x0, xk0), (n, k));
        let running = RunningMaps::new(spec, outputs, dims, (&plant, &controller), gamma_d.as_ref());
        let fused = fused_step(spec, outputs, dims, (&plant, &controller), &running, k0);
        let node_rows = running.node_maps.nrows();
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
            load_map: Padded::hstack(ns, &[running.load_map.as_ref()]),
            output: Padded::hstack(p, &[running.output.as_ref()]),
            control: Padded::hstack(m, &[running.control.as_ref(), spec.dk]),
            node_maps: Padded::hstack(node_rows, &[running.node_maps.as_ref()]),
            rows_d,
            rows_r,
            node_values: vec![0.0; node_rows],
            keep_voltage: outputs.voltage,
            keep_measured: outputs.measured,
            keep_state: outputs.state,
            decimate: outputs.decimate as u64,
            phase: 0,
            v_max: spec.v_max.to_vec(),
            noise: spec.noise.map(|nm| (Xoshiro256::from_seed(nm.seed), nm.relative, nm.absolute)),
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
        sim
    }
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
    pub fn n_samples(&self) -> u64 {
        self.n_steps / self.decimate + 1
    }

    /// Empty samples with room for every sample of the whole run (so the run never
    /// reallocates).
    ///
    /// # Errors
    /// [`Error::InvalidInput`] (argument `decimate`) when the kept samples cannot be
    /// allocated: the message gives their number and size and a decimation that fits.
    pub fn samples(&self) -> Result<Samples> {
        let mut out = Samples::default();
        self.reserve(&mut out, self.n_samples())?;
        Ok(out)
    }

    /// Reserves room in `out` for `count` more samples, or says why it cannot.
    fn reserve(&self, out: &mut Samples, count: u64) -> Result<()> {
        if out.try_reserve(count, self.widths()) {
            return Ok(());
        }
        let (d, r, v, y, x) = self.widths();
        let values = d + r + v + y + x;
        let per_sample = values as f64 * 8.0;
        // The decimation that keeps the buffers near 1 GiB (⌊n_steps / decimate⌋ + 1 samples).
        let fitting = ((1u64 << 30) as f64 / per_sample).floor().max(2.0);
        let suggested = ((self.n_steps as f64 / (fitting - 1.0)).ceil() as u64).max(self.decimate.saturating_add(1));
        let kept_then = (self.n_steps / suggested + 1) as f64 * per_sample;
        let state = if x > 0 { format!(" (the state alone is {x} values per sample)") } else { String::new() };
        Err(Error::input(
            "decimate",
            format!(
                "with decimate = {} the run of {} steps keeps {} samples of {values} values ({:.3e} bytes), more \
                 than can be allocated; decimate = {suggested} keeps {:.3e} bytes, or keep fewer quantities{state}",
                self.decimate,
                self.n_steps,
                self.n_samples(),
                self.n_samples() as f64 * per_sample,
                kept_then,
            ),
        ))
    }

    /// Widths of the kept quantities: (displacement, rotation, voltage, measured, state).
    pub fn widths(&self) -> Widths {
        (
            self.rows_d,
            self.rows_r,
            if self.keep_voltage { self.m } else { 0 },
            if self.keep_measured { self.p } else { 0 },
            if self.keep_state { self.n + self.k } else { 0 },
        )
    }

    /// Whether load sample `j` is in force at step `step` ([`Load::started`]).
    fn load_started(&self, j: usize, step: u64) -> bool {
        self.load.started(j, step, self.dt)
    }

    /// Moves the load pointer to the sample in force at step `step`; whether it moved.
    /// Also finds the first step at which the next sample takes over, so that the step
    /// loop only compares step counts.
    fn seek_load(&mut self, step: u64) -> bool {
        let start = self.load_index;
        self.load_index = self.load.in_force(self.load_index, step, self.dt);
        let next = self.load_index + 1;
        let last = self.n_steps - 1;
        self.next_load_step = if next < self.load.t.len() && self.load_started(next, last) {
            // A guess from the sample time, then the exact test (monotone in the step); the
            // sample takes over within the run, so the search stays in step + 1..=last.
            let mut s = ((self.load.t[next] / self.dt - 1e-6).ceil().max(0.0) as u64).clamp(step + 1, last);
            while s > step + 1 && self.load_started(next, s - 1) {
                s -= 1;
            }
            while !self.load_started(next, s) {
                s += 1;
            }
            s
        } else {
            // No further sample takes over before the last step.
            u64::MAX
        };
        self.load_index != start
    }

    fn update_load_term(&mut self) {
        let (q, start) = (self.q, self.load_index * self.q);
        self.load_sample[..q].copy_from_slice(&self.load.forces[start..start + q]);
        for i in 0..self.ns {
            self.load_term[i] = dot(Scalar, self.load_map.row(i), &self.load_sample);
        }
    }

    /// Runs `steps` steps: between load samples, [`Self::run_segment`].
    #[inline(always)]
    fn run_steps<S: Simd>(&mut self, simd: S, steps: u64, out: &mut Samples) {
        let mut done = 0;
        while done < steps {
            let segment = self.load_segment(steps - done);
            self.run_segment(simd, segment, out);
            done += segment;
        }
    }

    /// Moves to the load sample in force at the current step (its load term in `load_term`)
    /// and returns how many of the next `max` steps it stays in force.
    pub(super) fn load_segment(&mut self, max: u64) -> u64 {
        if self.step == self.next_load_step && self.seek_load(self.step) {
            self.update_load_term();
        }
        max.min(self.next_load_step - self.step)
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
    fn run_segment<S: Simd>(&mut self, simd: S, steps: u64, out: &mut Samples) {
        let decimate = self.decimate;
        #[cfg(target_arch = "x86_64")]
        if S::AVX2_FMA {
            let Simulator { fused, work, next, load_term, noise, phase, step, node_values, .. } = self;
            if let Some(fused) = fused {
                let segment = fused::Segment { work, next, load_term, noise, phase, decimate, node_values };
                // SAFETY: a token with `AVX2_FMA` exists only on a CPU with AVX2 and FMA,
                // and `fused` was made for these work vectors.
                unsafe { fused.run_segment(steps, segment, out) };
                *step += steps;
                return;
            }
        }
        let (mut stepper, work, next, step, phase) = self.split();
        let (mut cur, mut nxt): (&mut [f64], &mut [f64]) = (work, next);
        for _ in 0..steps {
            stepper.evaluate(simd, cur);
            if *phase == 0 {
                stepper.record(simd, cur, out);
            }
            stepper.advance(simd, cur, nxt);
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

    /// Runs up to `max_steps` more steps, appending the kept samples to `out`;
    /// returns the number of steps done. After the last step, call [`Simulator::finish`]
    /// for the final sample.
    ///
    /// # Errors
    /// [`Error::Numerical`] when the state stops being finite (a diverging loop).
    pub fn run(&mut self, max_steps: u64, out: &mut Samples) -> Result<u64> {
        let steps = max_steps.min(self.n_steps - self.step);
        self.reserve(out, kept_samples(self.phase, steps, self.decimate))?;
        simd::dispatch(RunSteps { sim: self, steps, out });
        self.check_finite()?;
        Ok(steps)
    }

    /// [`Error::Numerical`] unless the plant and controller states are finite.
    pub(super) fn check_finite(&self) -> Result<()> {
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
        self.reserve(out, u64::from(self.phase == 0))?;
        self.finished = true;
        let (mut stepper, work, _, _, phase) = self.split();
        stepper.evaluate(Scalar, work);
        if *phase == 0 {
            stepper.record(Scalar, work, out);
        }
        Ok(())
    }

    /// The current plant and controller states `(x, x_K)` (mapped back from modal
    /// coordinates where used).
    pub fn state(&self) -> (Vec<f64>, Vec<f64>) {
        let (mut x, mut xk) = (Vec::with_capacity(self.n), Vec::with_capacity(self.k));
        self.plant.push_state(Scalar, &self.work, self.n, &mut x);
        self.controller.push_state(Scalar, &self.work[self.k0..], self.k, &mut xk);
        (x, xk)
    }
}

/// Samples kept by `steps` steps starting at `phase` (`step mod decimate`): the steps `j`
/// with `(phase + j) mod decimate = 0`.
pub(super) fn kept_samples(phase: u64, steps: u64, decimate: u64) -> u64 {
    let first = (decimate - phase) % decimate;
    if steps > first {
        (steps - first - 1) / decimate + 1
    } else {
        0
    }
}

/// [`Simulator::run_steps`] as a [`WithSimd`] job.
struct RunSteps<'a> {
    sim: &'a mut Simulator,
    steps: u64,
    out: &'a mut Samples,
}

impl WithSimd for RunSteps<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: Simd>(self, simd: S) {
        self.sim.run_steps(simd, self.steps, self.out);
    }
}
