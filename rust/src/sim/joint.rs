//! The continuous loop integrated as one system: plant and continuous controller share each
//! step's exact map, so that the controller's dynamics are followed exactly between the
//! samples however fast they are. (The loop of [`super`] holds the command over each step: a
//! sampled-data loop at `1/h`, which a controller with poles near or beyond `1/h` — a
//! near-optimal H∞ design's reach 1e8 rad/s — can destabilise.)
//!
//! ```text
//!   z = [x; x_K],   y_k = C x_k + n_k,   v_k = C_K x_{K,k} + D_K y_k,   u_k = sat(v_k),
//!   S = {i : v_{k,i} outside ±v_max,i}     (the actuators saturated at t_k; F the others;
//!                                          B_{:,S}, B_F the columns of B, D_{K,F}, C_{K,F} the rows)
//!   over [t_k, t_{k+1}):  u_S = u_{k,S} held,  u_F(t) = C_{K,F} x_K(t) + D_{K,F} (C x(t) + n_k),
//!
//!   ż = A_S z + B_S [u_S; n_k; d_k],
//!   A_S = ⎡A + B_F D_{K,F} C   B_F C_{K,F}⎤ ,   B_S = ⎡B_{:,S}   B_F D_{K,F}   G⎤
//!         ⎣B_K C               A_K        ⎦          ⎣0         B_K           0⎦
//!
//!   z_{k+1} = Φ_S z_k + Γ_S [u_S; n_k; d_k]
//! ```
//!
//! with `(Φ_S, Γ_S)` the exact zero-order-hold maps of `(A_S, B_S)` over `h`
//! ([`super::discretize`]), computed once for each saturation pattern `S` the run meets (at
//! most `2^m`, kept) and applied as one product of the padded row-major `[Φ_S Γ_S]` with
//! `[z; u_S; n_k; d_k]` (the kernels of the loop of [`super`], AVX2/FMA where available).
//! The noise `n_k` (the stream and law of [`super`]: one draw per measurement per step,
//! `n = (ρ|C x| + α) r`) and the load sample `d_k` are held over the step. So the run is the exact solution of the continuous loop with those held inputs
//! while no actuator enters or leaves saturation inside a step; a step where one does is
//! taken with the pattern of its start (an error of the order of that step). Sample `k`
//! records `x_k`, `u_k`, `y_k` as the loop of [`super`] does. The NumPy twin is
//! `smartbeam_rs.reference.sim.simulate_joint`.

use super::expm::discretize;
use super::kernels::{gemv, pad, Padded};
use super::rng::Xoshiro256;
use super::sampled::{add_product, product, record, reserve_samples};
use super::spec::{Dims, Load, LoopSpec, OutputSpec, Samples};
use crate::error::{Error, Result};
use crate::simd::{self, Simd, WithSimd};
use faer::Mat;

/// `(A_S, B_S)` of the module docs for the saturation pattern `saturated` (one flag per
/// actuator), as dense matrices of the joint state `z = [x; x_K]`.
fn joint_system(spec: &LoopSpec<'_>, saturated: &[bool]) -> (Mat<f64>, Mat<f64>) {
    let (n, m, q, p, k) = (spec.a.nrows(), spec.b.ncols(), spec.g.ncols(), spec.c.nrows(), spec.ak.nrows());
    let free: Vec<usize> = (0..m).filter(|&i| !saturated[i]).collect();
    let held: Vec<usize> = (0..m).filter(|&i| saturated[i]).collect();
    // B_F D_{K,F} (n × p) and B_F C_{K,F} (n × k).
    let bf_dk = Mat::from_fn(n, p, |r, c| free.iter().map(|&i| spec.b[(r, i)] * spec.dk[(i, c)]).sum());
    let bf_ck = Mat::from_fn(n, k, |r, c| free.iter().map(|&i| spec.b[(r, i)] * spec.ck[(i, c)]).sum());
    let bf_dk_c = &bf_dk * spec.c;
    let bk_c = spec.bk * spec.c;
    let a = Mat::from_fn(n + k, n + k, |r, c| match (r < n, c < n) {
        (true, true) => spec.a[(r, c)] + bf_dk_c[(r, c)],
        (true, false) => bf_ck[(r, c - n)],
        (false, true) => bk_c[(r - n, c)],
        (false, false) => spec.ak[(r - n, c - n)],
    });
    let (s, noise) = (held.len(), usize::from(spec.noise.is_some()) * p);
    let b = Mat::from_fn(n + k, s + noise + q, |r, c| {
        if c < s {
            if r < n {
                spec.b[(r, held[c])]
            } else {
                0.0
            }
        } else if c < s + noise {
            if r < n {
                bf_dk[(r, c - s)]
            } else {
                spec.bk[(r - n, c - s)]
            }
        } else if r < n {
            spec.g[(r, c - s - noise)]
        } else {
            0.0
        }
    });
    (a, b)
}

/// Runs the joint loop of the module docs for `n_steps` steps of `h` (samples
/// `k = 0, decimate, …`, and `N` when on that grid). `spec.method` and `spec.form` are not
/// used (the maps are the exact ZOH of the joint system, dense).
///
/// # Errors
/// [`Error::InvalidInput`] for bad shapes, limits, a load that does not cover the run or
/// kept samples that cannot be allocated (all before any work); [`Error::Numerical`] when
/// the loop diverges (a non-finite state, or a saturation pattern's maps that overflow).
pub fn simulate_joint(
    spec: &LoopSpec<'_>,
    load: &Load,
    outputs: &OutputSpec<'_>,
    n_steps: u64,
    x0: Option<&[f64]>,
) -> Result<Samples> {
    let dims = Dims::check(spec, load, outputs, n_steps, x0, None)?;
    let out = reserve_samples(&dims, outputs, n_steps)?;
    simd::dispatch(JointRun { spec, load, outputs, n_steps, x0, dims, out })
}

/// [`simulate_joint`] after its checks, as a [`WithSimd`] job (the step's product in AVX2/FMA
/// registers where the CPU has them).
struct JointRun<'a, 'b> {
    spec: &'a LoopSpec<'b>,
    load: &'a Load,
    outputs: &'a OutputSpec<'b>,
    n_steps: u64,
    x0: Option<&'a [f64]>,
    dims: Dims,
    out: Samples,
}

impl WithSimd for JointRun<'_, '_> {
    type Output = Result<Samples>;

    // Inlined into the AVX2/FMA entry point, so that the padded kernels' intrinsics inline too.
    #[inline(always)]
    fn with_simd<S: Simd>(self, simd: S) -> Result<Samples> {
        let JointRun { spec, load, outputs, n_steps, x0, dims, mut out } = self;
        let Dims { n, m, q, p, k, .. } = dims;
        let decimate = outputs.decimate as u64;
        // Every pattern met with its step `[Φ_S Γ_S]` (row-major, padded: its rows applied to
        // `[z; u_S; n; d]` give the next `z`), and the one in use (a run mostly stays in one).
        let mut steps: Vec<(Vec<bool>, Padded)> = Vec::new();
        let mut current = 0;
        // [z; u_S; n; d; 0…]: the state and the held inputs, padded for every pattern's rows.
        let mut zw = vec![0.0; pad(n + k + m + p + q)];
        if let Some(x0) = x0 {
            zw[..n].copy_from_slice(x0);
        }
        let mut z_next = vec![0.0; n + k];
        let (mut y, mut noise, mut u) = (vec![0.0; p], vec![0.0; p], vec![0.0; m]);
        let mut saturated = vec![false; m];
        let mut rng = spec.noise.map(|model| (Xoshiro256::from_seed(model.seed), model.relative, model.absolute));
        let mut load_index = 0;

        for step in 0..=n_steps {
            let (x, xk) = zw[..n + k].split_at(n);
            product(spec.c, x, &mut y);
            if let Some((rng, relative, absolute)) = rng.as_mut() {
                for (value, drawn) in y.iter_mut().zip(noise.iter_mut()) {
                    *drawn = rng.noise(*relative, *absolute, *value);
                    *value += *drawn;
                }
            }
            product(spec.ck, xk, &mut u);
            add_product(spec.dk, &y, &mut u);
            for ((value, flag), &limit) in u.iter_mut().zip(saturated.iter_mut()).zip(spec.v_max) {
                *flag = *value > limit || *value < -limit;
                *value = value.clamp(-limit, limit);
            }
            if step % decimate == 0 {
                record(outputs, x, xk, &u, &y, &mut out);
            }
            if step == n_steps {
                break;
            }
            load_index = load.in_force(load_index, step, spec.dt);
            if steps.get(current).is_none_or(|(pattern, _)| *pattern != saturated) {
                current = steps.iter().position(|(pattern, _)| *pattern == saturated).unwrap_or(steps.len());
            }
            if current == steps.len() {
                let (a, b) = joint_system(spec, &saturated);
                // A pattern first met mid-run whose maps overflow grows beyond 1e308 in one step:
                // the loop diverges (not a bad argument: the arguments were checked before the run).
                let (phi, gamma) = discretize(a.as_ref(), b.as_ref(), spec.dt, true).map_err(|e| match e {
                    Error::InvalidInput { argument: "dt", .. } => Error::Numerical(format!(
                        "the closed loop diverged: its one-step map overflows at t = {} s",
                        step as f64 * spec.dt
                    )),
                    other => other,
                })?;
                steps.push((saturated.clone(), Padded::hstack(n + k, &[phi.as_ref(), gamma.as_ref()])));
            }
            // The held inputs after z, zeros after them (a pattern's padded rows read that far).
            let mut end = n + k;
            for (&value, _) in u.iter().zip(&saturated).filter(|(_, &s)| s) {
                zw[end] = value;
                end += 1;
            }
            if rng.is_some() {
                zw[end..end + p].copy_from_slice(&noise);
                end += p;
            }
            zw[end..end + q].copy_from_slice(&load.forces[load_index * q..(load_index + 1) * q]);
            zw[end + q..].fill(0.0);
            gemv(simd, &steps[current].1, &zw, &mut z_next);
            zw[..n + k].copy_from_slice(&z_next);
            if z_next.iter().any(|value| !value.is_finite()) {
                return Err(Error::Numerical(format!(
                    "the closed loop diverged: the state is not finite at t = {} s",
                    (step + 1) as f64 * spec.dt
                )));
            }
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::{simulate, Method, NoiseModel, StepForm};

    /// A lightly damped two-state plant with one actuator, one load, one sensor, and a fast
    /// one-state controller (its pole at −10⁶ rad/s).
    fn loop_matrices(pole: f64) -> [Mat<f64>; 8] {
        let a = Mat::from_fn(2, 2, |i, j| [[0.0, 1.0], [-400.0, -0.4]][i][j]);
        let b = Mat::from_fn(2, 1, |i, _| [0.0, 1.0][i]);
        let g = Mat::from_fn(2, 1, |i, _| [0.0, 2.0][i]);
        let c = Mat::from_fn(1, 2, |_, j| [1.0, 0.0][j]);
        let ak = Mat::from_fn(1, 1, |_, _| -pole);
        let bk = Mat::from_fn(1, 1, |_, _| pole);
        let ck = Mat::from_fn(1, 1, |_, _| -30.0);
        let dk = Mat::from_fn(1, 1, |_, _| -10.0);
        [a, b, g, c, ak, bk, ck, dk]
    }

    fn spec<'a>(mats: &'a [Mat<f64>; 8], v_max: &'a [f64], dt: f64, noise: Option<NoiseModel>) -> LoopSpec<'a> {
        LoopSpec::new(mats.each_ref().map(|m| m.as_ref()), v_max, noise, dt, Method::Zoh, StepForm::Dense)
    }

    fn outputs<'a>(dmap: &'a Mat<f64>, rmap: &'a Mat<f64>, state: bool) -> OutputSpec<'a> {
        OutputSpec {
            displacement_map: dmap.as_ref(),
            rotation_map: rmap.as_ref(),
            voltage: true,
            measured: true,
            state,
            decimate: 1,
        }
    }

    #[test]
    fn an_unsaturated_run_is_the_exact_solution_of_the_loop() {
        // Without noise and saturation the run is exp(A_cl t) applied to the state: compare
        // against the closed-loop exponential at t = 50 h, from an initial displacement.
        let mats = loop_matrices(1e6);
        let (dmap, rmap) = (Mat::zeros(0, 2), Mat::zeros(0, 2));
        let load = Load::new(vec![0.0, 1.0], vec![0.0, 0.0], 1).unwrap();
        let v_max = [f64::INFINITY];
        let h = 1e-3;
        let run =
            simulate_joint(&spec(&mats, &v_max, h, None), &load, &outputs(&dmap, &rmap, true), 50, Some(&[1e-3, 0.0]))
                .unwrap();
        let (a, _) = joint_system(&spec(&mats, &v_max, h, None), &[false]);
        let exact = crate::sim::expm((&a * faer::Scale(50.0 * h)).as_ref()).unwrap();
        let last = &run.state[50 * 3..];
        for i in 0..3 {
            let want = exact[(i, 0)] * 1e-3;
            assert!((last[i] - want).abs() <= 1e-12 * 1e-3 + 1e-9 * want.abs(), "{i}: {} vs {want}", last[i]);
        }
    }

    #[test]
    fn a_slow_controller_matches_the_sampled_data_loop_as_the_step_shrinks() {
        // A controller much slower than 1/h: the held command of the loop of super and the
        // joint map agree to O(h) (here 1e-5 s against poles below 1e3 rad/s).
        let mats = loop_matrices(50.0);
        let (dmap, rmap) = (Mat::from_fn(1, 2, |_, j| [1.0, 0.0][j]), Mat::zeros(0, 2));
        let load = Load::new(vec![0.0, 0.02, 1.0], vec![1.0, 0.0, 0.0], 1).unwrap();
        let v_max = [0.02];
        let noise = Some(NoiseModel { relative: 0.01, absolute: 1e-5, seed: 3 });
        let base = spec(&mats, &v_max, 1e-5, noise);
        let outs = outputs(&dmap, &rmap, false);
        let joint = simulate_joint(&base, &load, &outs, 20_000, None).unwrap();
        let held = simulate(&base, load, &outs, 20_000, None).unwrap();
        let peak = held.displacement.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        assert!(joint.voltage.iter().any(|v| v.abs() == 0.02), "the actuator saturates");
        for (a, b) in joint.displacement.iter().zip(&held.displacement) {
            assert!((a - b).abs() <= 1e-3 * peak, "{a} vs {b}");
        }
    }

    #[test]
    fn a_controller_faster_than_the_step_is_followed() {
        // Velocity feedback K(s) = −k p s/(s + p), k = 2·10⁴, p = 10⁶ rad/s: the continuous
        // loop crosses over at k (phase margin ≈ 90°), 2/h at h = 10⁻⁴ s, so the loop that
        // holds the command over a step diverges; the joint one stays bounded.
        let (k, p) = (2e4, 1e6);
        let mut mats = loop_matrices(p);
        mats[6] = Mat::from_fn(1, 1, |_, _| k * p);
        mats[7] = Mat::from_fn(1, 1, |_, _| -k * p);
        let (dmap, rmap) = (Mat::from_fn(1, 2, |_, j| [1.0, 0.0][j]), Mat::zeros(0, 2));
        let load = Load::new(vec![0.0, 0.01, 1.0], vec![1.0, 0.0, 0.0], 1).unwrap();
        let v_max = [f64::INFINITY];
        let base = spec(&mats, &v_max, 1e-4, None);
        let outs = outputs(&dmap, &rmap, false);
        assert!(simulate(&base, load.clone(), &outs, 5000, None).is_err());
        let joint = simulate_joint(&base, &load, &outs, 5000, None).unwrap();
        let peak = joint.displacement.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        assert!(peak > 0.0 && joint.displacement[5000].abs() <= peak);
    }

    #[test]
    fn bad_inputs_name_the_argument_and_divergence_is_reported() {
        let mats = loop_matrices(50.0);
        let (dmap, rmap) = (Mat::zeros(0, 2), Mat::zeros(0, 2));
        let load = Load::new(vec![0.0, 1e-3], vec![1.0, 1.0], 1).unwrap();
        let v_max = [f64::INFINITY];
        let e = simulate_joint(&spec(&mats, &v_max, 1e-4, None), &load, &outputs(&dmap, &rmap, false), 100, None)
            .unwrap_err();
        assert!(matches!(e, Error::InvalidInput { argument: "load", .. }), "{e}");
        let mut unstable = loop_matrices(50.0);
        unstable[7] = Mat::from_fn(1, 1, |_, _| 1e6); // positive feedback: a pole far right
        let load = Load::new(vec![0.0, 100.0], vec![1.0, 1.0], 1).unwrap();
        let e =
            simulate_joint(&spec(&unstable, &v_max, 1e-3, None), &load, &outputs(&dmap, &rmap, false), 10_000, None)
                .unwrap_err();
        assert!(matches!(e, Error::Numerical(_)), "{e}");
    }
}
