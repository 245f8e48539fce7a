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
//! (default, exact at any `h` for the held inputs) or classical RK4 (see [`expm`](mod@expm)).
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
//! subsystems run modal (or the controller has order 0, e.g. the open loop), the state is
//! not kept and the CPU has AVX2 and FMA, one fused step (module `fused`) does all of it
//! with every map laid out for the registers; loops that share a controller run that step
//! side by side, one loop per SIMD lane (module `lanes`, for [`batch`]). Only the
//! requested outputs are kept, every `decimate`-th sample; the run can be advanced in
//! chunks ([`Simulator::run`]) so that a caller can report progress or stop between them.
//! Instead of the samples, a run can keep running metrics (sums of squares and peaks:
//! [`Running`]); [`batch`] runs many loops of one controller that way across threads.
//!
//! | module | owns |
//! | --- | --- |
//! | [`spec`] | the loop, output and load specifications, the kept samples, the argument checks |
//! | [`buffers`] | the kept samples' buffers, reused from one run to the next |
//! | [`expm`](mod@expm) | the matrix exponential and the one-step maps (ZOH, RK4) |
//! | [`modal`] | block-diagonal coordinates of a one-step map and its step |
//! | `kernels` | padded row-major matrices and their products with a vector (portable and AVX2) |
//! | `step` | one step of the general loop (dense or modal subsystems) and the recording of a sample |
//! | `fused` | the fused AVX2 step of a modal/modal loop |
//! | `lanes` | loops of one controller side by side in the SIMD lanes, each its own plant, metrics only |
//! | [`simulator`] | [`Simulator`]: the set-up in named steps, the chunked run, the final sample |
//! | [`rng`] | the seeded measurement-noise generator |
//! | [`sampled`] | the sampled-data loop: a discrete controller every `r` steps, its delay, quantised converters |
//! | [`joint`] | the continuous loop as one system: plant and controller in each step's exact map, per saturation pattern |
//! | [`batch`] | many loops of one controller and one load, each with its own plant, across threads, metrics only |

pub mod batch;
pub mod buffers;
pub mod expm;
mod fused;
pub mod joint;
mod kernels;
mod lanes;
pub mod modal;
pub mod rng;
pub mod sampled;
pub mod simulator;
pub mod spec;
mod step;

pub use batch::{simulate_batch, BatchPlant, Outcome};
pub use expm::{discretize, expm};
pub use joint::simulate_joint;
pub use modal::Modal;
pub use rng::Xoshiro256;
pub use sampled::{simulate_sampled, Converter, SampledSpec};
pub use simulator::Simulator;
pub use spec::{Form, Load, LoopSpec, Method, NoiseModel, OutputSpec, Running, Samples, StepForm, Widths, MAX_STEPS};

use crate::error::Result;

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
    let mut out = sim.samples()?;
    sim.run(n_steps, &mut out)?;
    sim.finish(&mut out)?;
    Ok(out)
}

#[cfg(test)]
mod tests;
