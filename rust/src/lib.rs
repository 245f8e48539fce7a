//! # smartbeam — the numerical core of `smartbeam_rs`
//!
//! Active vibration control of a piezoelectric smart cantilever beam
//! (Moutsopoulou, Stavroulakis, Pouliezos 2014). The beam obeys
//!
//! ```text
//!   M q̈ + D q̇ + K q = f_m(t) + F u(t),        x = [q; q̇],
//!   ẋ = A x + B u + G d,    y = C x,
//! ```
//!
//! with `q` the free nodal displacements and rotations of an Euler–Bernoulli
//! finite-element model, `u` the actuator voltages and `d = f_m` the nodal loads.
//!
//! The crate is pure Rust; the PyO3 bindings live behind the `python` feature
//! (turned on by maturin) so that `cargo test` and `cargo bench` need no Python.
//!
//! | module | owns |
//! | --- | --- |
//! | [`fem`] | Hermite beam elements, laminate sections, banded global M and K, actuator and sensor maps |
//! | [`balance`] | diagonal similarity scaling of state-space models (gebal/TB01ID style) |
//! | [`eig`] | eigenvalues of Hessenberg matrices (Francis double-shift QR) and of Hessenberg-triangular products (periodic QR) |
//! | [`freq`] | batched frequency responses through one Hessenberg reduction (the reduction, the per-frequency solve, the sweeps), on the imaginary axis or the unit circle |
//! | [`singular`] | σ_max and its vectors of small complex matrices (Gram matrix, tridiagonalisation, implicit QL) |
//! | [`hamiltonian`] | Hamiltonian eigenvalues by Van Loan's square-reduced method (PVL reduction of `H²`) |
//! | [`urv`] | Hamiltonian eigenvalues by the symplectic URV decomposition and periodic QR (backward stable) |
//! | [`hinf`] | H∞ norm (level set, bisection), peak frequency, gradient; discrete-time models through a Cayley transform ([`hinf::discrete`]) |
//! | [`reflector`] | applying a Householder reflector to column-major blocks (shared by the unblocked reductions) |
//! | [`sim`] | fixed-step closed-loop simulation: specification and checks, exact ZOH (balanced Padé matrix exponential) or RK4 maps, dense/modal/fused step loops, saturation, seeded noise |
//! | [`fixed_order`] | HIFOO-style objective: closed-loop assembly, spectral abscissa, H∞ norm and their gradients w.r.t. the controller |
//! | [`multi_model`] | the multi-model objective: one controller, the maximum over a family of plants, evaluated on scoped threads |
//! | [`simd`] | the one CPU-feature detection and dispatch of the explicit AVX2/FMA kernels |
//! | [`error`] | the typed error enum every kernel returns |

pub mod balance;
pub mod eig;
pub mod error;
pub mod fem;
pub mod fixed_order;
pub mod freq;
pub mod hamiltonian;
pub mod hinf;
pub mod multi_model;
pub mod reflector;
pub mod sim;
pub mod simd;
pub mod singular;
pub mod urv;

#[cfg(test)]
mod testing;

#[cfg(feature = "python")]
mod python;

pub use error::{Error, Result};
