"""Type stubs of the Rust extension module ``smartbeam_rs._core``."""

import numpy as np
import numpy.typing as npt

class InputError(ValueError): ...
class NumericalError(ArithmeticError): ...

_F = npt.NDArray[np.float64]
_C = npt.NDArray[np.complex128]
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

def hinf_norm(
    a: _F,
    b: _F,
    c: _F,
    d: _F,
    *,
    tol: float = 1e-10,
    method: str = "levelset",
    warm_frequency: float | None = None,
) -> tuple[float, float, int]:
    """(value, peak_frequency, iterations) of ‖C(sI − A)⁻¹B + D‖∞; value = inf for unstable a."""

def hinf_gradient(a: _F, b: _F, c: _F, d: _F, peak_frequency: float) -> tuple[_F, _F, _F, _F]:
    """(dA, dB, dC, dD): gradient of σ_max(G(jω)) at ω = peak_frequency."""

def frequency_response(a: _F, b: _F, c: _F, d: _F, omega: _F) -> _C:
    """G(jω_k), complex array of shape (len(omega), p, m)."""

def sigma_max(a: _F, b: _F, c: _F, d: _F, omega: _F) -> _F:
    """σ_max(G(jω_k)), shape (len(omega),)."""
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
