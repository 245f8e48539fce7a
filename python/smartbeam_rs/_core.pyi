"""Type stubs of the Rust extension module ``smartbeam_rs._core``."""

import numpy as np
import numpy.typing as npt

class InputError(ValueError): ...
class NumericalError(ArithmeticError): ...

_F = npt.NDArray[np.float64]
_U = npt.NDArray[np.uintp]
_Coo = tuple[_U, _U, _F]

def assemble_beam(
    *,
    length: float,
    width: float,
    thickness: float,
    density: float,
    youngs_modulus: float,
    piezo_d31: float,
    piezo_g31: float,
    piezo_youngs_modulus: float,
    piezo_width: float,
    piezo_thickness: float,
    piezo_density: float,
    n_elements: int,
    patches: list[int],
) -> tuple[_F, _F, _Coo, _Coo]:
    """Mass band, stiffness band (n_dof × 4, band[j, k] = A[j+k, j]), actuator and sensor triplets."""

def solve_stiffness(
    rhs: _F,
    *,
    length: float,
    width: float,
    thickness: float,
    density: float,
    youngs_modulus: float,
    piezo_d31: float,
    piezo_g31: float,
    piezo_youngs_modulus: float,
    piezo_width: float,
    piezo_thickness: float,
    piezo_density: float,
    n_elements: int,
    patches: list[int],
) -> _F:
    """Solve K X = rhs (n_dof × k) by the flexibility sweeps K = Gᵀ W G."""

class FixedOrderObjective:
    """HIFOO objective of a generalized plant (D22 = 0) for one controller order.

    x = [vec(A_K), vec(B_K), vec(C_K), vec(D_K)] (row-major blocks); phase "stabilize"
    (max(α(A_cl), α(A_K))) or "hinf" (max(‖T_zw‖∞, ε‖K‖∞), inf when unstable).
    """

    def __init__(
        self,
        a: _F, b1: _F, b2: _F, c1: _F, c2: _F, d11: _F, d12: _F, d21: _F, d22: _F,
        *,
        order: int,
        eps: float = 0.0,
        tol: float = 1e-10,
        stable_controller: bool = True,
        controller_scaling: tuple[list[float], list[float]] | None = None,
    ) -> None: ...
    @property
    def n_variables(self) -> int: ...
    @property
    def order(self) -> int: ...
    def evaluate(
        self, x: _F, phase: str, warm_frequency: float | None = None
    ) -> tuple[float, _F, float]:
        """(value, gradient, peak_frequency); peak is nan in phase "stabilize"."""
    def evaluate_batch(
        self, xs: _F, phase: str, warm_frequency: float | None = None
    ) -> tuple[_F, _F, _F]:
        """(values, gradients (one row per point), peak_frequencies)."""
    def closed_loop(self, x: _F) -> tuple[_F, _F, _F, _F]:
        """Closed-loop (A, B, C, D) at x."""

def spectral_abscissa(a: _F) -> tuple[float, _F]:
    """(max Re λ(a), its gradient Re(ū vᵀ / uᴴv))."""
