"""Type stubs of the Rust extension module ``smartbeam_rs._core``."""

from typing import Self, final

import numpy as np
import numpy.typing as npt

__all__ = [
    "InputError",
    "NumericalError",
    "assemble_beam",
    "assemble_parts",
    "beam_mesh",
    "discretize",
    "expm",
    "noise_stream",
    "ClosedLoop",
    "solve_stiffness",
    "spectral_abscissa",
    "FixedOrderObjective",
    "FamilyObjective",
    "frequency_response",
    "hinf_gradient",
    "hinf_norm",
    "hinf_norm_batch",
    "simulate_batch",
    "whole_loop",
    "sigma_max",
    "spectral_abscissa_batch",
]

class InputError(ValueError): ...
class NumericalError(ArithmeticError): ...

_F = npt.NDArray[np.float64]
_C = npt.NDArray[np.complex128]
_U = npt.NDArray[np.uintp]
_Coo = tuple[_U, _U, _F]

_I = npt.NDArray[np.int64]
# A patch: an element index (the paper's pair), or {"start", "length", "side", "role",
# "thickness", "width"} (m; side both/top/bottom; role pair/actuator/sensor).
_Patch = int | dict[str, float | str]

def assemble_beam(
    properties: dict[str, float], n_elements: int, patches: list[_Patch], boundary: str = "clamped-free"
) -> tuple[_F, _F, _Coo, _Coo]:
    """Mass band, stiffness band (n_dof × 4, band[j, k] = A[j+k, j]), actuator and sensor triplets."""

def beam_mesh(
    properties: dict[str, float], n_elements: int, patches: list[_Patch], boundary: str = "clamped-free"
) -> tuple[_F, _F, _I, _F, _U]:
    """(positions, lengths, dofs [w, ψ] per node or -1, rigid-body modes n_dof × r, patch element spans)."""

def assemble_parts(
    properties: dict[str, float], n_elements: int, patches: list[_Patch], boundary: str = "clamped-free"
) -> tuple[_F, _F, _F, _F, bool]:
    """Bands of M_host, M_patch, K_host, K_patch, and whether K is affine in E and E_p."""

_Chunk = tuple[_F, _F, _F, _F, _F]

def whole_loop(
    *,
    a: _F,
    b: _F,
    g: _F,
    c: _F,
    ak: _F,
    bk: _F,
    ck: _F,
    dk: _F,
    v_max: _F,
    dt: float,
    noise: tuple[float, float, int] | None,
    load_t: _F,
    load_forces: _F,
    displacement_map: _F,
    rotation_map: _F,
    state: bool,
    decimate: int,
    n_steps: int,
    sampled: tuple[int, int, tuple[int, _F] | None, int | None] | None = None,
    x0: _F | None = None,
) -> _Chunk:
    """A whole run, ``(displacement, rotation, voltage, measured, state)``: with ``sampled =
    (ratio, delay, adc, dac_bits)`` the sampled-data loop (discrete controller every ``ratio``
    steps, ``delay`` samples late, quantised converters), else the continuous loop as one system
    (plant and controller in each step's exact map, per saturation pattern)."""

def simulate_batch(
    *,
    a: _F,
    b: _F,
    g: _F,
    c: _F,
    metric_map: _F,
    ak: _F,
    bk: _F,
    ck: _F,
    dk: _F,
    v_max: _F,
    dt: float,
    method: str,
    noise: tuple[float, float, int] | None,
    load_t: _F,
    load_forces: _F,
    n_steps: int,
    open_loop: bool,
    step_form: str = "auto",
    threads: int | None = None,
) -> tuple[int, _F, _F, _F, _F, _F, list[str | None]]:
    """(samples, Σs², max|s| per metric row, max|u| per actuator, the open loop's Σs² and max|s|,
    errors) of N stacked plants closed with one controller, across threads (metrics only)."""

@final
class ClosedLoop:
    """A discretised closed loop run in chunks (see ``smartbeam_rs.simulate``)."""

    def __new__(
        cls,
        *,
        a: _F,
        b: _F,
        g: _F,
        c: _F,
        ak: _F,
        bk: _F,
        ck: _F,
        dk: _F,
        v_max: _F,
        dt: float,
        method: str,
        noise: tuple[float, float, int] | None,
        load_t: _F,
        load_forces: _F,
        displacement_map: _F,
        rotation_map: _F,
        voltage: bool,
        measured: bool,
        state: bool,
        decimate: int,
        n_steps: int,
        x0: _F | None = None,
        step_form: str = "auto",
    ) -> Self: ...
    @property
    def forms(self) -> tuple[str, str]:
        """Coordinates of the plant and the controller: ``"modal"`` or ``"dense"``."""
    @property
    def n_steps(self) -> int: ...
    @property
    def steps_done(self) -> int: ...
    @property
    def n_samples(self) -> int: ...
    def run(self, max_steps: int) -> int:
        """Advance at most ``max_steps`` (GIL released); the number of steps done."""
    def finish(self) -> _Chunk:
        """Add the final sample; every kept sample as
        ``(displacement, rotation, voltage, measured, state)`` (sample ``k`` is step
        ``k·decimate``)."""

def expm(a: _F) -> _F:
    """``e^A`` by balanced scaling and squaring with the [13/13] Padé approximant."""

def discretize(a: _F, b: _F, dt: float, method: str = "zoh") -> tuple[_F, _F]:
    """One-step maps ``(Phi, Gamma)`` of ``x' = A x + B w`` with ``w`` held over ``dt``."""

def noise_stream(seed: int, count: int) -> _F:
    """The first ``count`` uniform draws in [-1, 1) of the xoshiro256** stream of ``seed``."""

def solve_stiffness(
    rhs: _F,
    properties: dict[str, float],
    n_elements: int,
    patches: list[_Patch],
    boundary: str = "clamped-free",
) -> _F:
    """Solve K X = rhs (n_dof × k) by the flexibility sweeps K = Gᵀ W G and the force method
    (in the complement of the rigid-body modes where the supports leave some)."""

def hinf_norm(
    a: _F,
    b: _F,
    c: _F,
    d: _F,
    *,
    tol: float = 1e-10,
    method: str = "levelset",
    warm_frequency: float | None = None,
    dt: float | None = None,
) -> tuple[float, float, int, str]:
    """(value, peak_frequency, iterations, stability) of ‖C(sI − A)⁻¹B + D‖∞ (with dt: of the
    discrete model on the unit circle); value = inf for unstable or marginal a, stability one of
    "stable", "marginal", "unstable"."""

def hinf_norm_batch(
    a: _F,
    b: _F,
    c: _F,
    d: _F,
    *,
    tol: float = 1e-10,
    warm_frequency: float | None = None,
    threads: int | None = None,
) -> tuple[_F, _F, _F, list[str | None]]:
    """(values, peak_frequencies, abscissae, errors) of N models stacked along the first axis,
    across threads; abscissae: max Re λ(a_k) as the norm's stability test computed it."""

def spectral_abscissa_batch(a: _F, *, threads: int | None = None) -> tuple[_F, list[str | None]]:
    """(max Re λ(a_k) for each k, errors) of N stacked square matrices, across threads."""

def hinf_gradient(
    a: _F, b: _F, c: _F, d: _F, peak_frequency: float, *, dt: float | None = None
) -> tuple[_F, _F, _F, _F]:
    """(dA, dB, dC, dD): gradient of σ_max(G(jω)) (with dt: G(e^{jω dt})) at ω = peak_frequency."""

def frequency_response(a: _F, b: _F, c: _F, d: _F, omega: _F, *, dt: float | None = None) -> _C:
    """G(jω_k) (with dt: G(e^{jω_k dt})), complex array of shape (len(omega), p, m)."""

def sigma_max(a: _F, b: _F, c: _F, d: _F, omega: _F, *, dt: float | None = None) -> _F:
    """σ_max(G(jω_k)) (with dt: of G(e^{jω_k dt})), shape (len(omega),)."""

@final
class FixedOrderObjective:
    """HIFOO objective of a generalized plant (D22 = 0) for one controller order.

    x = [vec(A_K), vec(B_K), vec(C_K), vec(D_K)] (row-major blocks); phase "stabilize"
    (max(α(A_cl), α(A_K))) or "hinf" (max(‖T_zw‖∞, ε‖K‖∞), inf when unstable).
    """

    def __new__(
        cls,
        a: _F,
        b1: _F,
        b2: _F,
        c1: _F,
        c2: _F,
        d11: _F,
        d12: _F,
        d21: _F,
        d22: _F,
        *,
        order: int,
        eps: float = 0.0,
        tol: float = 1e-10,
        stable_controller: bool = True,
        controller_scaling: tuple[list[float], list[float]] | None = None,
    ) -> Self: ...
    @property
    def n_variables(self) -> int: ...
    @property
    def order(self) -> int: ...
    def evaluate(self, x: _F, phase: str, warm_frequency: float | None = None) -> tuple[float, _F, float]:
        """(value, gradient, peak_frequency); peak is nan in phase "stabilize"."""
    def evaluate_batch(self, xs: _F, phase: str, warm_frequency: float | None = None) -> tuple[_F, _F, _F]:
        """(values, gradients (one row per point), peak_frequencies)."""
    def closed_loop(self, x: _F) -> tuple[_F, _F, _F, _F]:
        """Closed-loop (A, B, C, D) at x."""

@final
class FamilyObjective:
    """max_j of the HIFOO objectives of a family of generalized plants (D22 = 0) sharing one
    controller; the plants are evaluated on ``threads`` threads (0: every core).

    ``plants``: one list ``[A, B1, B2, C1, C2, D11, D12, D21, D22]`` per plant.
    """

    def __new__(
        cls,
        plants: list[list[_F]],
        *,
        order: int,
        eps: float = 0.0,
        tol: float = 1e-10,
        stable_controller: bool = True,
        controller_scaling: tuple[list[float], list[float]] | None = None,
        threads: int = 0,
    ) -> FamilyObjective: ...
    @property
    def n_variables(self) -> int: ...
    @property
    def n_plants(self) -> int: ...
    def evaluate(
        self,
        x: _F,
        phase: str,
        warm_frequencies: list[float] | None = None,
        stop_above: float | None = None,
    ) -> tuple[float, _F, _F]:
        """(max value, active plant's gradient, every plant's peak frequency); with
        stop_above, phase 2 may return an attained value >= stop_above (gradient zero)."""
    def evaluate_batch(
        self, xs: _F, phase: str, warm_frequencies: list[float] | None = None
    ) -> tuple[_F, _F, _F]:
        """(values, gradients (one row per point), peak frequencies (points × plants))."""
    def plant_values(self, x: _F, phase: str) -> _F:
        """Every plant's objective value at x."""
    def peaks(self, x: _F, plants: list[int], frequencies: list[float]) -> tuple[_F, _F, _F]:
        """(frequencies, values, gradients): the phase-2 pieces of plants[i] at x, the local
        maxima of σ_max(T_zw(jω)) followed from frequencies[i], one gradient row each."""

def spectral_abscissa(a: _F) -> tuple[float, _F]:
    """(max Re λ(a), its gradient Re(ū vᵀ / uᴴv))."""
