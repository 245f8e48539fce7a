//! The sampled-data loop: the continuous plant integrated exactly at the simulation step
//! `h`, a discrete controller updated every `T = r·h`, a computation delay of `δ` whole
//! controller samples and quantised converters.
//!
//! ```text
//!   plant, every step k (t = k h):    x_{k+1} = Φ x_k + Γ_u u_k + Γ_d d_k      (exact ZOH over h)
//!   controller, every sample j (k = j r):
//!       y_j     = Q_adc(C x_{jr} + n_j)
//!       v_j     = C_K ξ_j + D_K y_j,      ξ_{j+1} = A_K ξ_j + B_K y_j
//!       u_k     = Q_dac(sat(v_{j−δ}))   for jr ≤ k < (j + 1) r       (v_{j−δ} = 0 for j < δ)
//! ```
//!
//! with `sat` the actuator limits `±v_max` (as in the continuous loop of [`super`]), the
//! noise `n_j` of the [`super::rng`] stream (one draw per measurement per controller
//! sample: `n = (ρ|C x| + α) r`), and the `b`-bit two's-complement converter over `±R`,
//!
//! ```text
//!   Q(v) = q · clamp(⌊v/q + ½⌋, −2^{b−1}, 2^{b−1} − 1),    q = 2R / 2^b,
//! ```
//!
//! (`R` per channel: the ADC's ranges, the DAC's are `v_max`); without bits a converter
//! passes its input through. The plant's maps come from [`super::discretize`]
//! (the load sample held over each step, as in [`super`]); nothing is approximated
//! between controller samples. Sample `k` records the displacement and rotation maps of
//! `x_k`, the voltage `u_k` and the measurement held by the controller (`y_j`, `jr ≤ k`);
//! sample `k = N` (the end of the run) takes a controller sample when `N` is a multiple
//! of `r`. The NumPy twin is `smartbeam_rs.reference.sim.simulate_sampled`.

use super::expm::discretize;
use super::rng::Xoshiro256;
use super::spec::{Dims, Load, LoopSpec, OutputSpec, Samples};
use crate::error::{Error, Result};
use faer::{Mat, MatRef};
use std::collections::VecDeque;

/// A `b`-bit converter over `±range` per channel.
#[derive(Debug, Clone, PartialEq)]
pub struct Converter {
    /// Resolution in bits (1 to 52).
    pub bits: u32,
    /// Full-scale range `R > 0` per channel (finite).
    pub range: Vec<f64>,
}

impl Converter {
    fn check(&self, name: &'static str, channels: usize) -> Result<()> {
        if !(1..=52).contains(&self.bits) {
            return Err(Error::input(name, format!("bits must be between 1 and 52, got {}", self.bits)));
        }
        if self.range.len() != channels {
            return Err(Error::input(name, format!("expected {channels} ranges, got {}", self.range.len())));
        }
        if let Some(r) = self.range.iter().find(|r| !(r.is_finite() && **r > 0.0)) {
            return Err(Error::input(name, format!("ranges must be finite and > 0, got {r}")));
        }
        Ok(())
    }

    /// `Q(v)` of the module docs, in place.
    fn quantise(&self, values: &mut [f64]) {
        let half_codes = (1u64 << (self.bits - 1)) as f64;
        for (v, &range) in values.iter_mut().zip(&self.range) {
            let q = 2.0 * range / (2.0 * half_codes);
            *v = q * (*v / q + 0.5).floor().clamp(-half_codes, half_codes - 1.0);
        }
    }
}

/// The sampled-data loop of the module docs.
#[derive(Debug, Clone)]
pub struct SampledSpec<'a> {
    /// Plant, discrete controller, limits, noise and the simulation step `h` (`dt`);
    /// `method` and `form` are not used (the plant map is the exact ZOH).
    pub base: LoopSpec<'a>,
    /// Simulation steps per controller sample, `r ≥ 1`.
    pub ratio: u64,
    /// Computation delay in controller samples, `δ ≥ 0`.
    pub delay: usize,
    /// The measurement converter, if any.
    pub adc: Option<Converter>,
    /// The DAC's resolution (its ranges are the finite `v_max`), if any.
    pub dac_bits: Option<u32>,
}

/// Runs the sampled-data loop for `n_steps` steps of `h` (samples `k = 0, decimate, …`,
/// and `N` when on that grid).
///
/// # Errors
/// [`Error::InvalidInput`] for bad shapes, limits, converters, a load that does not cover
/// the run or kept samples that cannot be allocated (all before any work);
/// [`Error::Numerical`] when the loop diverges (a non-finite state).
pub fn simulate_sampled(
    spec: &SampledSpec<'_>,
    load: &Load,
    outputs: &OutputSpec<'_>,
    n_steps: u64,
    x0: Option<&[f64]>,
) -> Result<Samples> {
    let base = &spec.base;
    let dims = Dims::check(base, load, outputs, n_steps, x0, None)?;
    let Dims { n, m, q, p, k, .. } = dims;
    if spec.ratio == 0 {
        return Err(Error::input("dt", "the controller's sample time must be a whole number (≥ 1) of steps"));
    }
    if let Some(adc) = &spec.adc {
        adc.check("adc_bits", p)?;
    }
    let dac = match spec.dac_bits {
        None => None,
        Some(bits) => {
            let dac = Converter { bits, range: base.v_max.to_vec() };
            if base.v_max.iter().any(|v| v.is_infinite()) {
                return Err(Error::input("dac_bits", "the DAC's range is v_max, which must be finite"));
            }
            dac.check("dac_bits", m)?;
            Some(dac)
        }
    };
    let inputs = Mat::from_fn(n, m + q, |i, j| if j < m { base.b[(i, j)] } else { base.g[(i, j - m)] });
    let (phi, gamma) = discretize(base.a, inputs.as_ref(), base.dt, true)?;

    let decimate = outputs.decimate as u64;
    let mut out = reserve_samples(&dims, outputs, n_steps)?;

    let mut x = x0.map_or_else(|| vec![0.0; n], <[f64]>::to_vec);
    let mut xk = vec![0.0; k];
    let (mut y, mut u, mut v) = (vec![0.0; p], vec![0.0; m], vec![0.0; m]);
    let mut w = vec![0.0; m + q];
    let (mut x_next, mut xk_next) = (vec![0.0; n], vec![0.0; k]);
    let mut pending: VecDeque<Vec<f64>> = (0..spec.delay).map(|_| vec![0.0; m]).collect();
    let mut rng = base.noise.map(|noise| (Xoshiro256::from_seed(noise.seed), noise.relative, noise.absolute));
    let mut load_index = 0;

    for step in 0..=n_steps {
        if step % spec.ratio == 0 {
            // The controller sample: measure, convert, update, queue the command.
            product(base.c, &x, &mut y);
            if let Some((rng, relative, absolute)) = rng.as_mut() {
                for value in y.iter_mut() {
                    *value += rng.noise(*relative, *absolute, *value);
                }
            }
            if let Some(adc) = &spec.adc {
                adc.quantise(&mut y);
            }
            product(base.ck, &xk, &mut v);
            add_product(base.dk, &y, &mut v);
            product(base.ak, &xk, &mut xk_next);
            add_product(base.bk, &y, &mut xk_next);
            std::mem::swap(&mut xk, &mut xk_next);
            for (value, &limit) in v.iter_mut().zip(base.v_max) {
                *value = value.clamp(-limit, limit);
            }
            if let Some(dac) = &dac {
                dac.quantise(&mut v);
            }
            pending.push_back(v.clone());
            u = pending.pop_front().unwrap_or_default();
            if x.iter().chain(&xk).any(|value| !value.is_finite()) {
                return Err(Error::Numerical(format!(
                    "the sampled-data loop diverged (non-finite state) at t = {} s",
                    step as f64 * base.dt
                )));
            }
        }
        if step % decimate == 0 {
            record(outputs, &x, &xk, &u, &y, &mut out);
        }
        if step == n_steps {
            break;
        }
        load_index = load.in_force(load_index, step, base.dt);
        w[..m].copy_from_slice(&u);
        w[m..].copy_from_slice(&load.forces[load_index * q..(load_index + 1) * q]);
        product(phi.as_ref(), &x, &mut x_next);
        add_product(gamma.as_ref(), &w, &mut x_next);
        std::mem::swap(&mut x, &mut x_next);
    }
    Ok(out)
}

/// The kept samples of a one-call run ([`simulate_sampled`], [`super::joint`]): every
/// `decimate`-th of `n_steps + 1`, each with the rows `outputs` asks for, reserved up front.
///
/// # Errors
/// [`Error::InvalidInput`] naming `decimate` when they cannot be allocated.
pub(super) fn reserve_samples(dims: &Dims, outputs: &OutputSpec<'_>, n_steps: u64) -> Result<Samples> {
    let Dims { n, m, p, k, rows_d, rows_r, .. } = *dims;
    let count = n_steps / outputs.decimate as u64 + 1;
    let widths = (rows_d, rows_r, if outputs.voltage { m } else { 0 }, if outputs.measured { p } else { 0 }, 0);
    let widths = if outputs.state { (widths.0, widths.1, widths.2, widths.3, n + k) } else { widths };
    let mut out = Samples::default();
    if !out.try_reserve(count, widths) {
        return Err(Error::input("decimate", format!("{count} kept samples do not fit in memory; decimate more")));
    }
    Ok(out)
}

/// `out = M x`.
pub(super) fn product(mat: MatRef<'_, f64>, x: &[f64], out: &mut [f64]) {
    out.fill(0.0);
    add_product(mat, x, out);
}

/// `out += M x` (column by column: `M` is column-major).
pub(super) fn add_product(mat: MatRef<'_, f64>, x: &[f64], out: &mut [f64]) {
    for (j, &xj) in x.iter().enumerate() {
        for (i, o) in out.iter_mut().enumerate() {
            *o += mat[(i, j)] * xj;
        }
    }
}

/// Appends sample `(x, ξ, u, y)` to the requested outputs.
pub(super) fn record(outputs: &OutputSpec<'_>, x: &[f64], xk: &[f64], u: &[f64], y: &[f64], out: &mut Samples) {
    let mapped = |map: MatRef<'_, f64>, values: &mut Vec<f64>| {
        let start = values.len();
        values.resize(start + map.nrows(), 0.0);
        add_product(map, x, &mut values[start..]);
    };
    mapped(outputs.displacement_map, &mut out.displacement);
    mapped(outputs.rotation_map, &mut out.rotation);
    if outputs.voltage {
        out.voltage.extend_from_slice(u);
    }
    if outputs.measured {
        out.measured.extend_from_slice(y);
    }
    if outputs.state {
        out.state.extend_from_slice(x);
        out.state.extend_from_slice(xk);
    }
    out.count += 1;
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::{simulate, Method, NoiseModel, StepForm};

    fn spec<'a>(mats: &'a [Mat<f64>; 8], v_max: &'a [f64], dt: f64, noise: Option<NoiseModel>) -> LoopSpec<'a> {
        LoopSpec::new(mats.each_ref().map(|m| m.as_ref()), v_max, noise, dt, Method::Zoh, StepForm::Dense)
    }

    /// A lightly damped two-state plant with one actuator, one load, one sensor, and a
    /// one-state discrete controller.
    fn loop_matrices() -> [Mat<f64>; 8] {
        let a = Mat::from_fn(2, 2, |i, j| [[0.0, 1.0], [-400.0, -0.4]][i][j]);
        let b = Mat::from_fn(2, 1, |i, _| [0.0, 1.0][i]);
        let g = Mat::from_fn(2, 1, |i, _| [0.0, 2.0][i]);
        let c = Mat::from_fn(1, 2, |_, j| [1.0, 0.0][j]);
        let ak = Mat::from_fn(1, 1, |_, _| 0.5);
        let bk = Mat::from_fn(1, 1, |_, _| 1.0);
        let ck = Mat::from_fn(1, 1, |_, _| -3.0);
        let dk = Mat::from_fn(1, 1, |_, _| -10.0);
        [a, b, g, c, ak, bk, ck, dk]
    }

    fn outputs<'a>(dmap: &'a Mat<f64>, rmap: &'a Mat<f64>) -> OutputSpec<'a> {
        OutputSpec {
            displacement_map: dmap.as_ref(),
            rotation_map: rmap.as_ref(),
            voltage: true,
            measured: true,
            state: true,
            decimate: 1,
        }
    }

    #[test]
    fn one_step_per_sample_without_delay_is_the_loop_of_the_discrete_controller() {
        // With r = 1 and δ = 0 the sampled loop is the continuous loop of super with the
        // controller's maps replaced by (A_K, B_K): compare against the exact loop run on
        // a "continuous" controller whose ZOH maps are exactly these (a static gain).
        let mut mats = loop_matrices();
        mats[4] = Mat::zeros(0, 0);
        mats[5] = Mat::zeros(0, 1);
        mats[6] = Mat::zeros(1, 0);
        let (dmap, rmap) = (Mat::from_fn(1, 2, |_, j| [1.0, 0.0][j]), Mat::zeros(0, 2));
        let load = Load::new(vec![0.0, 0.01, 1.0], vec![1.0, 0.0, 0.0], 1).unwrap();
        let v_max = [0.5];
        let noise = Some(NoiseModel { relative: 0.01, absolute: 1e-4, seed: 5 });
        let base = spec(&mats, &v_max, 1e-3, noise);
        let sampled = SampledSpec { base, ratio: 1, delay: 0, adc: None, dac_bits: None };
        let outs = outputs(&dmap, &rmap);
        let ours = simulate_sampled(&sampled, &load, &outs, 300, None).unwrap();
        let reference = simulate(&base, load, &OutputSpec { state: false, ..outs }, 300, None).unwrap();
        assert_eq!(ours.count, reference.count);
        for (a, b) in ours.displacement.iter().zip(&reference.displacement) {
            assert!((a - b).abs() <= 1e-12 * (1.0 + b.abs()), "{a} vs {b}");
        }
        for (a, b) in ours.voltage.iter().zip(&reference.voltage) {
            assert!((a - b).abs() <= 1e-12, "{a} vs {b}");
        }
    }

    #[test]
    fn the_controller_holds_its_command_and_the_delay_shifts_it() {
        let mats = loop_matrices();
        let (dmap, rmap) = (Mat::zeros(0, 2), Mat::zeros(0, 2));
        let load = Load::new(vec![0.0, 100.0], vec![1.0, 1.0], 1).unwrap();
        let v_max = [f64::INFINITY];
        let outs = outputs(&dmap, &rmap);
        let run = |delay: usize| {
            let sampled =
                SampledSpec { base: spec(&mats, &v_max, 1e-4, None), ratio: 5, delay, adc: None, dac_bits: None };
            simulate_sampled(&sampled, &load, &outs, 100, None).unwrap()
        };
        let (now, late) = (run(0), run(2));
        for k in 0..=100 {
            // Constant over each controller period of 5 steps.
            assert_eq!(now.voltage[k], now.voltage[k - k % 5]);
            // Two samples late: nothing before the command of sample 0 arrives at k = 10.
            if k < 10 {
                assert_eq!(late.voltage[k], 0.0, "k = {k}");
            }
        }
        assert_eq!(late.measured[..10], now.measured[..10]);
        assert!(now.voltage[5] != 0.0 && late.voltage[10] != now.voltage[10]);
    }

    #[test]
    fn converters_quantise_to_their_codes() {
        let adc = Converter { bits: 3, range: vec![1.0, 8.0] };
        let mut values = [0.3, -9.0];
        adc.quantise(&mut values);
        // q = 0.25 and 2: codes −4 … 3.
        assert_eq!(values, [0.25, -8.0]);
        let mut values = [10.0, 3.0];
        adc.quantise(&mut values);
        assert_eq!(values, [0.75, 4.0]);
        assert!(Converter { bits: 0, range: vec![1.0] }.check("adc_bits", 1).is_err());
        assert!(Converter { bits: 8, range: vec![0.0] }.check("adc_bits", 1).is_err());
        assert!(Converter { bits: 8, range: vec![1.0] }.check("adc_bits", 2).is_err());
    }

    #[test]
    fn bad_inputs_name_the_argument() {
        let mats = loop_matrices();
        let (dmap, rmap) = (Mat::zeros(0, 2), Mat::zeros(0, 2));
        let load = Load::new(vec![0.0, 100.0], vec![1.0, 1.0], 1).unwrap();
        let outs = outputs(&dmap, &rmap);
        let v_max = [f64::INFINITY];
        let base = spec(&mats, &v_max, 1e-4, None);
        let run = |sampled: SampledSpec<'_>| simulate_sampled(&sampled, &load, &outs, 10, None).unwrap_err();
        let e = run(SampledSpec { base, ratio: 0, delay: 0, adc: None, dac_bits: None });
        assert!(matches!(e, Error::InvalidInput { argument: "dt", .. }), "{e}");
        let e = run(SampledSpec { base, ratio: 1, delay: 0, adc: None, dac_bits: Some(12) });
        assert!(matches!(e, Error::InvalidInput { argument: "dac_bits", .. }), "{e}");
        let adc = Some(Converter { bits: 12, range: vec![1.0, 1.0] });
        let e = run(SampledSpec { base, ratio: 1, delay: 0, adc, dac_bits: None });
        assert!(matches!(e, Error::InvalidInput { argument: "adc_bits", .. }), "{e}");
    }

    #[test]
    fn an_unstable_loop_reports_divergence() {
        let mut mats = loop_matrices();
        mats[7] = Mat::from_fn(1, 1, |_, _| 1e30);
        let (dmap, rmap) = (Mat::zeros(0, 2), Mat::zeros(0, 2));
        let load = Load::new(vec![0.0, 100.0], vec![1.0, 1.0], 1).unwrap();
        let v_max = [f64::INFINITY];
        let sampled =
            SampledSpec { base: spec(&mats, &v_max, 1e-3, None), ratio: 1, delay: 1, adc: None, dac_bits: None };
        let e = simulate_sampled(&sampled, &load, &outputs(&dmap, &rmap), 10_000, None).unwrap_err();
        assert!(matches!(e, Error::Numerical(_)), "{e}");
    }
}
