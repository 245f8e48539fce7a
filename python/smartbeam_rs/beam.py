r"""The smart cantilever beam and its finite-element model.

A cantilever of length :math:`L` is divided into ``n_elements`` equal
Euler–Bernoulli elements with cubic Hermite shape functions (two DOFs per node,
:math:`w` and :math:`\psi`). On the elements listed in ``patches`` a pair of PZT
patches (sensor on top, actuator below) stiffens and weighs down the section:

.. math::

    EI = \frac{E W h^3}{12} + 2 E_p b \Big(\frac{h_p^3}{12} + h_p \big(\tfrac{h + h_p}{2}\big)^2\Big),
    \qquad \rho A = \rho W h + 2 \rho_p b h_p .

The assembled model is :math:`M \ddot q + D \dot q + K q = d(t) + F u(t)` on the free
DOFs (the clamp at :math:`x = 0` removed). The assembly itself runs in Rust
(``smartbeam_rs._core.assemble_beam``); its twin is :mod:`smartbeam_rs.reference.fem`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import scipy.linalg
import scipy.optimize
import scipy.sparse
import scipy.sparse.linalg

from . import _core
from ._validate import integer, positive_number, real_matrix, real_vector
from .errors import InputError

#: Models with at most this many free DOFs expose dense ``M``, ``K``, ``D``, ``F``.
DENSE_LIMIT = 4000


@dataclass(frozen=True)
class ModalDamping:
    r"""Modal damping: ratio :math:`\zeta` in every mode.

    In the nodal basis :math:`D = M \Phi \,\mathrm{diag}(2\zeta\omega_i)\, \Phi^T M` with
    mass-normalised modes :math:`\Phi`. The default, 1 %, is a typical value for a
    lightly damped composite beam; the paper does not state its damping.
    """

    zeta: float = 0.01

    def __post_init__(self):
        zeta = positive_number("damping.zeta", self.zeta, allow_zero=True)
        if zeta >= 1.0:
            raise InputError(f"damping.zeta: must be < 1 (underdamped modes), got {zeta}")
        object.__setattr__(self, "zeta", zeta)

    def modal_ratios(self, omega: np.ndarray) -> np.ndarray:
        """Damping ratio of each mode of circular frequency ``omega``."""
        return np.full_like(omega, self.zeta)


@dataclass(frozen=True)
class RayleighDamping:
    r"""Rayleigh (proportional) damping :math:`D = \alpha M + \beta K`.

    The modal ratio is :math:`\zeta_i = \alpha / (2\omega_i) + \beta \omega_i / 2`.
    """

    alpha: float = 0.0
    beta: float = 0.0

    def __post_init__(self):
        object.__setattr__(self, "alpha", positive_number("damping.alpha", self.alpha, allow_zero=True))
        object.__setattr__(self, "beta", positive_number("damping.beta", self.beta, allow_zero=True))

    def modal_ratios(self, omega: np.ndarray) -> np.ndarray:
        """Damping ratio of each mode of circular frequency ``omega``."""
        return self.alpha / (2.0 * omega) + self.beta * omega / 2.0


_POSITIVE_FIELDS = (
    "length",
    "width",
    "thickness",
    "density",
    "youngs_modulus",
    "piezo_d31",
    "piezo_g31",
    "piezo_youngs_modulus",
    "piezo_width",
    "piezo_thickness",
    "piezo_density",
)


@dataclass(frozen=True)
class Beam:
    """Parameters of the smart cantilever (SI units), Table 1 of the paper by default.

    Parameters
    ----------
    length, width, thickness : float
        Host beam :math:`L`, :math:`W`, :math:`h` (m).
    density : float
        Host beam density :math:`\\rho` (kg/m³).
    youngs_modulus : float
        Host beam Young's modulus :math:`E` (N/m²).
    piezo_d31 : float
        Piezoelectric strain constant :math:`d_{31}` (m/V).
    piezo_g31 : float
        Piezoelectric voltage constant (Table 1's "electric constant" :math:`\\xi_{33}`,
        V·m/N); sets the sensor gain.
    piezo_youngs_modulus, piezo_width, piezo_thickness : float
        Patch :math:`E_p` (N/m²), :math:`b` and :math:`h_p` (m).
    piezo_density : float
        Patch density :math:`\\rho_p` (kg/m³). The paper gives none; 7600 kg/m³ is a
        typical PZT value and is the assumption here.
    n_elements : int
        Number of equal finite elements.
    patches : tuple of int or None
        Element indices (0 at the clamp) carrying a sensor/actuator pair; actuator
        ``k`` is the one on ``patches[k]``. ``None`` puts one pair on every element
        (the paper's layout); ``()`` is the bare beam.
    damping : ModalDamping, RayleighDamping or float
        A float is a modal damping ratio. Default: 1 % modal damping.

    Raises
    ------
    InputError
        A non-positive, non-finite or non-numeric size, an invalid element count,
        a patch outside the beam, or the same element listed twice.

    Examples
    --------
    >>> import numpy as np
    >>> beam = Beam.paper()
    >>> np.round(beam.assemble().natural_frequencies()[:2], 1)
    array([ 162.1, 1016.8])
    """

    length: float = 0.3
    width: float = 0.04
    thickness: float = 0.0096
    density: float = 1600.0
    youngs_modulus: float = 1.5e11
    piezo_d31: float = 254e-12
    piezo_g31: float = 11.5e-3
    piezo_youngs_modulus: float = 1.5e11
    piezo_width: float = 0.04
    piezo_thickness: float = 0.0002
    piezo_density: float = 7600.0
    n_elements: int = 4
    patches: tuple[int, ...] | None = None
    damping: ModalDamping | RayleighDamping = field(default_factory=ModalDamping)

    def __post_init__(self):
        for name in _POSITIVE_FIELDS:
            object.__setattr__(self, name, positive_number(name, getattr(self, name)))
        n_elements = integer("n_elements", self.n_elements, minimum=1)
        object.__setattr__(self, "n_elements", n_elements)
        if self.piezo_width > self.width:
            raise InputError(
                f"piezo_width: patch width {self.piezo_width} exceeds the beam width {self.width}"
            )
        object.__setattr__(self, "patches", self._checked_patches(n_elements))
        damping = self.damping
        if isinstance(damping, bool) or not isinstance(damping, (ModalDamping, RayleighDamping)):
            if isinstance(damping, (int, float, np.integer, np.floating)) and not isinstance(damping, bool):
                damping = ModalDamping(zeta=damping)
            else:
                raise InputError(
                    "damping: must be ModalDamping, RayleighDamping or a modal ratio, "
                    f"got {type(self.damping).__name__}"
                )
        object.__setattr__(self, "damping", damping)

    def _checked_patches(self, n_elements: int) -> tuple[int, ...]:
        if self.patches is None:
            return tuple(range(n_elements))
        if isinstance(self.patches, (str, bytes)) or not hasattr(self.patches, "__iter__"):
            raise InputError(f"patches: must be a sequence of element indices, got {self.patches!r}")
        checked = []
        for item in self.patches:
            index = integer("patches", item)
            if not 0 <= index < n_elements:
                raise InputError(f"patches: element index {index} is outside the beam (0..{n_elements - 1})")
            if index in checked:
                raise InputError(f"patches: element {index} carries two overlapping patches")
            checked.append(index)
        return tuple(checked)

    @classmethod
    def numeric_fields(cls) -> tuple[str, ...]:
        """The real-valued material and geometry fields (SI units), in declaration order."""
        return _POSITIVE_FIELDS

    @classmethod
    def paper(cls) -> Beam:
        """The paper's beam: Table 1, 4 elements, a sensor/actuator pair on each."""
        return cls()

    def replace(self, **changes) -> Beam:
        """A copy with some fields changed (validated like a new beam)."""
        return dataclasses.replace(self, **changes)

    @property
    def element_length(self) -> float:
        """Length of one element (m)."""
        return self.length / self.n_elements

    @property
    def bare_section(self) -> tuple[float, float]:
        """``(EI, ρA)`` of the host beam alone."""
        ei = self.youngs_modulus * self.width * self.thickness**3 / 12.0
        return ei, self.density * self.width * self.thickness

    def analytical_frequencies(self, count: int = 5) -> np.ndarray:
        r"""Exact frequencies (Hz) of the bare uniform cantilever.

        :math:`f_n = (\beta_n L)^2 / (2\pi L^2) \sqrt{EI/\rho A}`, with
        :math:`\cos\beta L \cosh\beta L = -1`.
        """
        beta_l = cantilever_roots(count)
        ei, rho_a = self.bare_section
        return beta_l**2 / (2.0 * math.pi * self.length**2) * math.sqrt(ei / rho_a)

    def _kernel_arguments(self) -> dict:
        """The keyword arguments of the Rust FE kernels for this beam."""
        properties = {name: getattr(self, name) for name in _POSITIVE_FIELDS}
        return {"properties": properties, "n_elements": self.n_elements, "patches": list(self.patches)}

    def assemble(self) -> FEModel:
        """Assemble the finite-element model (in Rust)."""
        mass, stiffness, actuator, sensor = _core.assemble_beam(**self._kernel_arguments())
        return FEModel(self, mass, stiffness, actuator, sensor)


def cantilever_roots(count: int) -> np.ndarray:
    r"""The first ``count`` roots :math:`\beta_n L` of :math:`1 + \cos x \cosh x = 0`."""
    count = integer("count", count, minimum=1)
    roots = []
    for n in range(1, count + 1):
        guess = (n - 0.5) * math.pi
        roots.append(
            scipy.optimize.brentq(lambda x: 1.0 + math.cos(x) * math.cosh(x), guess - 1.0, guess + 1.0)
        )
    return np.array(roots)


def band_to_sparse(band: np.ndarray) -> scipy.sparse.csr_array:
    """Symmetric sparse matrix from its lower band ``band[j, k] = A[j + k, j]``."""
    n, width = band.shape
    rows, cols, vals = [], [], []
    for k in range(min(width, n)):
        j = np.arange(n - k)
        rows.append(j + k)
        cols.append(j)
        vals.append(band[: n - k, k])
        if k:
            rows.append(j)
            cols.append(j + k)
            vals.append(band[: n - k, k])
    return scipy.sparse.csr_array(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)
    )


class FEModel:
    """The assembled beam on its free DOFs.

    DOF ``2(i-1)`` is the displacement :math:`w` of node ``i`` and ``2(i-1)+1`` its
    rotation :math:`\\psi`, for nodes ``i = 1..n_elements`` (node 0 is the clamp).

    Attributes
    ----------
    beam : Beam
        The parameters it was assembled from.
    mass_band, stiffness_band : ndarray, shape (n_dof, 4)
        Lower bands of ``M`` and ``K`` (``band[j, k] = A[j + k, j]``).
    M, K, D : ndarray or scipy.sparse.csr_array
        Mass, stiffness and damping matrices: dense when ``n_dof <= DENSE_LIMIT``,
        sparse otherwise (``D`` for modal damping exists only dense).
    F : ndarray or scipy.sparse.csr_array, shape (n_dof, n_actuators)
        Generalised forces per actuator volt.
    S : ndarray or scipy.sparse.csr_array, shape (n_actuators, n_dof)
        Sensor volts per unit DOF (slope difference over each patch).
    """

    def __init__(self, beam: Beam, mass_band, stiffness_band, actuator_coo, sensor_coo):
        self.beam = beam
        self.mass_band = np.asarray(mass_band)
        self.stiffness_band = np.asarray(stiffness_band)
        self.n_dof = self.mass_band.shape[0]
        n_act = len(beam.patches)
        rows, cols, vals = actuator_coo
        self.F_sparse = scipy.sparse.csr_array((vals, (rows, cols)), shape=(self.n_dof, n_act))
        rows, cols, vals = sensor_coo
        self.S_sparse = scipy.sparse.csr_array((vals, (rows, cols)), shape=(n_act, self.n_dof))

    def __repr__(self) -> str:
        return (
            f"FEModel(n_elements={self.beam.n_elements}, n_dof={self.n_dof}, n_actuators={self.n_actuators})"
        )

    @property
    def is_dense(self) -> bool:
        """Whether ``M``, ``K``, ``D``, ``F`` are exposed as dense arrays."""
        return self.n_dof <= DENSE_LIMIT

    @property
    def n_nodes(self) -> int:
        """Number of free nodes (the clamp excluded)."""
        return self.n_dof // 2

    @property
    def n_actuators(self) -> int:
        """Number of sensor/actuator pairs."""
        return self.F_sparse.shape[1]

    @property
    def node_positions(self) -> np.ndarray:
        """Abscissae of the free nodes (m), from the first element's end to the tip."""
        return self.beam.element_length * np.arange(1, self.n_nodes + 1)

    @property
    def displacement_dofs(self) -> np.ndarray:
        """Indices of the nodal displacements :math:`w` among the free DOFs."""
        return np.arange(0, self.n_dof, 2)

    @property
    def rotation_dofs(self) -> np.ndarray:
        """Indices of the nodal rotations :math:`\\psi` among the free DOFs."""
        return np.arange(1, self.n_dof, 2)

    @cached_property
    def M_sparse(self) -> scipy.sparse.csr_array:
        """Mass matrix, sparse."""
        return band_to_sparse(self.mass_band)

    @cached_property
    def K_sparse(self) -> scipy.sparse.csr_array:
        """Stiffness matrix, sparse."""
        return band_to_sparse(self.stiffness_band)

    def _maybe_dense(self, matrix):
        return matrix.toarray() if self.is_dense else matrix

    @cached_property
    def M(self):
        """Mass matrix (dense when small, see :data:`DENSE_LIMIT`)."""
        return self._maybe_dense(self.M_sparse)

    @cached_property
    def K(self):
        """Stiffness matrix (dense when small, see :data:`DENSE_LIMIT`)."""
        return self._maybe_dense(self.K_sparse)

    @cached_property
    def F(self):
        """Actuator influence matrix, N·m per volt on the rotation DOFs."""
        return self._maybe_dense(self.F_sparse)

    @cached_property
    def S(self):
        """Sensor matrix: volts per unit DOF."""
        return self._maybe_dense(self.S_sparse)

    @cached_property
    def D(self):
        r"""Damping matrix: :math:`\alpha M + \beta K` or the modal :math:`M\Phi\,2Z\Omega\,\Phi^T M`."""
        damping = self.beam.damping
        if isinstance(damping, RayleighDamping):
            return self._maybe_dense(damping.alpha * self.M_sparse + damping.beta * self.K_sparse)
        if not self.is_dense:
            raise InputError(
                f"damping: the modal damping matrix of {self.n_dof} DOFs would be dense; "
                "use fe.plant(n_modes=r) (modal coordinates) or RayleighDamping"
            )
        omega, phi = self.modes()
        mphi = self.M @ phi
        return mphi @ np.diag(2.0 * damping.modal_ratios(omega) * omega) @ mphi.T

    def modes(self, n_modes: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        r"""Circular frequencies (rad/s, ascending) and mass-normalised mode shapes.

        Solves :math:`K\phi = \omega^2 M\phi`: densely for small models (all modes when
        ``n_modes`` is None), by shift-invert Lanczos about 0 for large ones
        (``n_modes`` then defaults to 10).

        Returns
        -------
        omega : ndarray, shape (r,)
        phi : ndarray, shape (n_dof, r)
            :math:`\Phi^T M \Phi = I`.
        """
        if n_modes is not None:
            n_modes = integer("n_modes", n_modes, minimum=1)
            if n_modes > self.n_dof:
                raise InputError(f"n_modes: the model has only {self.n_dof} modes, got {n_modes}")
        if self.is_dense:
            select = None if n_modes is None else (0, n_modes - 1)
            lam, phi = scipy.linalg.eigh(self.K, self.M, subset_by_index=select)
        else:
            # Shift-invert Lanczos about 0 with K⁻¹ applied by the flexibility sweeps:
            # a factorisation of the assembled K would lose every digit on fine meshes.
            k = 10 if n_modes is None else n_modes
            if k >= self.n_dof - 1:
                raise InputError(f"n_modes: at most {self.n_dof - 2} for a sparse model, got {k}")
            inverse = scipy.sparse.linalg.LinearOperator(
                (self.n_dof, self.n_dof),
                matvec=lambda v: self.solve_stiffness(np.reshape(v, (-1, 1)))[:, 0],
                dtype=float,
            )
            lam, phi = scipy.sparse.linalg.eigsh(
                self.K_sparse, k=k, M=self.M_sparse, sigma=0.0, which="LM", OPinv=inverse
            )
            order = np.argsort(lam)
            lam, phi = lam[order], phi[:, order]
            phi = phi / np.sqrt(np.einsum("ij,ij->j", phi, self.M_sparse @ phi))
        return np.sqrt(lam), phi

    def natural_frequencies(self, n_modes: int | None = None) -> np.ndarray:
        """Natural frequencies in Hz, ascending (see :meth:`modes` for ``n_modes``)."""
        omega, _ = self.modes(n_modes)
        return omega / (2.0 * math.pi)

    def solve_stiffness(self, rhs) -> np.ndarray:
        r"""Solve :math:`K X = F` for a matrix of loads ``rhs`` (n_dof × k), in Rust.

        Uses the exact deformation-mode factorisation :math:`K = G^T W G` of the clamped
        beam (three O(n) sweeps, see ``rust/src/fem.rs``), which stays accurate on
        meshes where the assembled :math:`K` (condition number ~ n³) cannot be factored.
        """
        matrix = real_matrix("rhs", rhs, (self.n_dof, None))
        return _core.solve_stiffness(np.ascontiguousarray(matrix), **self.beam._kernel_arguments())

    def static_deflection(self, force) -> np.ndarray:
        """Static DOFs :math:`q = K^{-1} f` under the nodal load ``force`` (length n_dof)."""
        f = real_vector("force", force, self.n_dof)
        return self.solve_stiffness(f[:, None])[:, 0]

    def plant(self, n_modes: int | None = None, outputs: str = "displacement"):
        """The state-space plant (eqs. 6–7); see :func:`smartbeam_rs.plant.plant_from_fe`."""
        from .plant import plant_from_fe

        return plant_from_fe(self, n_modes=n_modes, outputs=outputs)
