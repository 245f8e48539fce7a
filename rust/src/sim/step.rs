//! One step of the loop (steps 1, 2 and 4 of [`super`]) in the coordinates each
//! subsystem runs in,
//!
//! ```text
//!   yₖ = C̃ zₖ + nₖ,   uₖ = sat(C̃_K z_{K,k} + D_K yₖ),
//!   zₖ₊₁ = [Φ Γ_u] [zₖ; uₖ] + Γ_d dₖ  (dense)   or   Λ zₖ + V⁻¹Γ_u uₖ + V⁻¹Γ_d dₖ  (modal),
//!   z_{K,k+1} likewise with yₖ,
//! ```
//!
//! and the recording of a kept sample.

use super::kernels::{append, append_gemv, gemv, Padded};
use super::modal::Modal;
use super::spec::{Form, Samples, StepForm};
use super::Xoshiro256;
use crate::simd::Simd;
use faer::{Mat, MatRef};

/// The one-step map of a subsystem in the coordinates it runs in.
#[derive(Debug, Clone)]
pub(super) enum Dynamics {
    /// `[Φ Γ]` applied to the segment `[x; w]`.
    Dense(Padded),
    /// Block-diagonal coordinates; `to_state` rows give `x = V z`.
    Modal { map: Box<Modal>, to_state: Padded },
}

impl Dynamics {
    /// The map of `(Φ, Γ)`: modal when allowed and well conditioned.
    pub(super) fn new(phi: MatRef<'_, f64>, gamma: MatRef<'_, f64>, form: StepForm) -> Self {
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

    pub(super) fn form(&self) -> Form {
        match self {
            Dynamics::Dense(_) => Form::Dense,
            Dynamics::Modal { .. } => Form::Modal,
        }
    }

    /// Slots of the state in the work vector (`n` dense, `2·half` modal).
    pub(super) fn len(&self, n: usize) -> usize {
        match self {
            Dynamics::Dense(_) => n,
            Dynamics::Modal { map, .. } => map.len(),
        }
    }

    /// `M` in the running coordinates (`M` for dense, `M V` for modal), `rows × n`.
    pub(super) fn columns(&self, m: MatRef<'_, f64>) -> Mat<f64> {
        match self {
            Dynamics::Dense(_) => m.to_owned(),
            Dynamics::Modal { map, .. } => m * &map.to_state,
        }
    }

    /// `M` in the running coordinates (`M` for dense, `V⁻¹ M` for modal), `len × cols`.
    pub(super) fn rows(&self, m: MatRef<'_, f64>) -> Mat<f64> {
        match self {
            Dynamics::Dense(_) => m.to_owned(),
            Dynamics::Modal { map, .. } => &map.from_state * m,
        }
    }

    /// Appends the physical state `x` of the running state `z` (its `n` values).
    #[inline(always)]
    pub(super) fn push_state<S: Simd>(&self, simd: S, z: &[f64], n: usize, out: &mut Vec<f64>) {
        match self {
            Dynamics::Dense(_) => out.extend_from_slice(&z[..n]),
            Dynamics::Modal { to_state, .. } => append_gemv(simd, to_state, z, out),
        }
    }
}

/// The parts of a [`Simulator`] one step reads and writes, borrowed apart once per run
/// segment: the step loop then keeps their addresses and lengths in registers instead
/// of reloading them from the simulator after every store into the work vectors.
pub(super) struct Stepper<'a> {
    pub(super) n: usize,
    pub(super) m: usize,
    pub(super) p: usize,
    pub(super) k: usize,
    pub(super) ns: usize,
    pub(super) ks: usize,
    pub(super) k0: usize,
    pub(super) rows_d: usize,
    pub(super) rows_r: usize,
    pub(super) keep_voltage: bool,
    pub(super) keep_measured: bool,
    pub(super) keep_state: bool,
    pub(super) plant: &'a Dynamics,
    pub(super) controller: &'a Dynamics,
    pub(super) output: &'a Padded,
    pub(super) control: &'a Padded,
    pub(super) node_maps: &'a Padded,
    pub(super) v_max: &'a [f64],
    pub(super) noise: &'a mut Option<(Xoshiro256, f64, f64)>,
    pub(super) load_term: &'a [f64],
    pub(super) no_load: &'a [f64],
    pub(super) scratch: &'a mut [f64],
    pub(super) node_values: &'a mut [f64],
}

impl Stepper<'_> {
    /// Steps 1–2 of the module docs: measurements and saturated voltages in `cur`.
    #[inline(always)]
    pub(super) fn evaluate<S: Simd>(&mut self, simd: S, cur: &mut [f64]) {
        let (ns, m, p, k0, ks) = (self.ns, self.m, self.p, self.k0, self.ks);
        gemv(simd, self.output, cur, &mut self.scratch[..p]);
        for (i, &clean) in self.scratch[..p].iter().enumerate() {
            cur[k0 + ks + i] = match self.noise {
                Some((rng, rel, abs)) => clean + rng.noise(*rel, *abs, clean),
                None => clean,
            };
        }
        gemv(simd, self.control, &cur[k0..], &mut self.scratch[..m]);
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

    /// Appends the sample of `cur` to `out` (or adds it to its running metrics).
    #[inline(always)]
    pub(super) fn record<S: Simd>(&mut self, simd: S, cur: &[f64], out: &mut Samples) {
        let (ns, k0, ks, rows_d) = (self.ns, self.k0, self.ks, self.rows_d);
        out.count += 1;
        gemv(simd, self.node_maps, cur, self.node_values);
        if let Some(running) = &mut out.running {
            running.add(&self.node_values[..rows_d], &cur[ns..ns + self.m]);
            return;
        }
        append(&mut out.displacement, &self.node_values[..rows_d]);
        append(&mut out.rotation, &self.node_values[rows_d..rows_d + self.rows_r]);
        if self.keep_voltage {
            append(&mut out.voltage, &cur[ns..ns + self.m]);
        }
        if self.keep_measured {
            append(&mut out.measured, &cur[k0 + ks..k0 + ks + self.p]);
        }
        if self.keep_state {
            self.plant.push_state(simd, cur, self.n, &mut out.state);
            self.controller.push_state(simd, &cur[k0..], self.k, &mut out.state);
        }
    }

    /// Step 4: advances plant and controller from `cur` into `nxt` with `u`, `d`, `y` held.
    #[inline(always)]
    pub(super) fn advance<S: Simd>(&self, simd: S, cur: &[f64], nxt: &mut [f64]) {
        let (ns, m, p, k0, ks) = (self.ns, self.m, self.p, self.k0, self.ks);
        match self.plant {
            Dynamics::Dense(step) => {
                gemv(simd, step, cur, &mut nxt[..ns]);
                for (x, d) in nxt[..ns].iter_mut().zip(self.load_term) {
                    *x += d;
                }
            }
            Dynamics::Modal { map, .. } => map.step(simd, cur, &cur[ns..ns + m], self.load_term, nxt),
        }
        let (segment, next_segment) = (&cur[k0..], &mut nxt[k0..]);
        match self.controller {
            Dynamics::Dense(step) => gemv(simd, step, segment, &mut next_segment[..ks]),
            Dynamics::Modal { map, .. } => map.step(simd, segment, &segment[ks..ks + p], self.no_load, next_segment),
        }
    }
}
