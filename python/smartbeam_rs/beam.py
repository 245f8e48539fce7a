r"""The smart beam and its finite-element model.

A beam of length :math:`L` is divided into ``n_elements`` equal Euler–Bernoulli
elements with cubic Hermite shape functions (two DOFs per node, :math:`w` and
:math:`\psi`), refined where a patch placed by position has an edge inside an element.
Each end is clamped, pinned or free (``boundary``). Where piezo patches sit, their
layers stiffen and weigh down the section, which bends about its neutral axis
:math:`z_n = \sum E_i b_i t_i z_i / \sum E_i b_i t_i`:

.. math::

    EI = \frac{E W h^3}{12} + E W h z_n^2
         + \sum_{\text{layers}} E_p b \Big(\frac{t^3}{12} + t (z - z_n)^2\Big),
    \qquad \rho A = \rho W h + \sum_{\text{layers}} \rho_p b t ,

with :math:`z = \pm (h + t)/2` on the top/bottom face; the paper's sensor/actuator pair
(one layer on each face) gives :math:`z_n = 0` and
:math:`EI = E W h^3/12 + 2 E_p b (h_p^3/12 + h_p ((h + h_p)/2)^2)`.

The assembled model is :math:`M \ddot q + D \dot q + K q = d(t) + F u(t)` on the free
DOFs (the held ones removed). The assembly itself runs in Rust
(``smartbeam_rs._core.assemble_beam``, equations in ``rust/src/fem.rs``); its twin is
:mod:`smartbeam_rs.reference.fem`.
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

#: The end supports: ``"<left>-<right>"`` with each of these.
SUPPORTS = ("clamped", "pinned", "free")
#: The faces a :class:`Patch` may cover.
SIDES = ("both", "top", "bottom")
#: What a :class:`Patch` may do.
ROLES = ("pair", "actuator", "sensor")


@dataclass(frozen=True)
class ModalDamping:
    r"""Modal damping: ratio :math:`\zeta` in every mode.

    In the nodal basis :math:`D = M \Phi \,\mathrm{diag}(2\zeta\omega_i)\, \Phi^T M` with
    mass-normalised modes :math:`\Phi`. The default, 1 %, is a typical value for a
    lightly damped composite beam; the paper does not state its damping. Rigid-body
    modes (:math:`\omega = 0`) stay undamped.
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

    def modal_coefficients(self, omega: np.ndarray) -> np.ndarray:
        r"""Modal damping coefficients :math:`2\zeta_i\omega_i` (0 for a rigid-body mode)."""
        return 2.0 * self.zeta * np.asarray(omega, dtype=float)


@dataclass(frozen=True)
class RayleighDamping:
    r"""Rayleigh (proportional) damping :math:`D = \alpha M + \beta K`.

    The modal ratio is :math:`\zeta_i = \alpha / (2\omega_i) + \beta \omega_i / 2`; a
    rigid-body mode gets the coefficient :math:`\alpha` (no ratio is defined at
    :math:`\omega = 0`).
    """

    alpha: float = 0.0
    beta: float = 0.0

    def __post_init__(self):
        object.__setattr__(self, "alpha", positive_number("damping.alpha", self.alpha, allow_zero=True))
        object.__setattr__(self, "beta", positive_number("damping.beta", self.beta, allow_zero=True))

    def modal_ratios(self, omega: np.ndarray) -> np.ndarray:
        """Damping ratio of each mode of circular frequency ``omega`` (> 0)."""
        return self.alpha / (2.0 * omega) + self.beta * omega / 2.0

    def modal_coefficients(self, omega: np.ndarray) -> np.ndarray:
        r"""Modal damping coefficients :math:`2\zeta_i\omega_i = \alpha + \beta\omega_i^2`."""
        return self.alpha + self.beta * np.asarray(omega, dtype=float) ** 2


@dataclass(frozen=True)
class Patch:
    r"""A piezo patch placed by position along the beam.

    Parameters
    ----------
    start : float
        Abscissa of its edge nearer :math:`x = 0` (m).
    length : float
        Its length along the beam (m), > 0.
    side : {"both", "top", "bottom"}
        The faces it covers: a layer on each face, or one layer on one face.
    role : {"pair", "actuator", "sensor"}
        ``"pair"`` (needs ``side="both"``): the paper's sensor on the top face and
        actuator on the bottom face; ``"actuator"`` / ``"sensor"``: every layer of the
        patch is one actuator (driven by one voltage) or one sensor (read in series).
    thickness, width : float, optional
        Layer thickness :math:`t` and width :math:`b` (m); default the beam's
        ``piezo_thickness`` and ``piezo_width``.

    Notes
    -----
    Actuators (columns of ``F``) and sensors (rows of ``S``) are numbered in patch
    order among the patches that have that role. A one-sided patch makes the section
    asymmetric: it bends about the shifted neutral axis, and the patch's lever arm
    :math:`|z - z_n|` sets its moment per volt and its sensor gain. Every patch is
    taken as poled so that a positive voltage bends the beam to positive curvature and
    a positive curvature reads positive, on either face.

    Raises
    ------
    InputError
        A negative start, a non-positive length, thickness or width, an unknown side
        or role, a pair on one face. (Fit to the beam is checked by :class:`Beam`.)

    Examples
    --------
    >>> Patch(start=0.0, length=0.04)
    Patch(start=0.0, length=0.04, side='both', role='pair', thickness=None, width=None)
    """

    start: float
    length: float
    side: str = "both"
    role: str = "pair"
    thickness: float | None = None
    width: float | None = None

    def __post_init__(self):
        object.__setattr__(self, "start", positive_number("start", self.start, allow_zero=True))
        object.__setattr__(self, "length", positive_number("length", self.length))
        for name, allowed in (("side", SIDES), ("role", ROLES)):
            if getattr(self, name) not in allowed:
                raise InputError(f"{name}: must be one of {allowed}, got {getattr(self, name)!r}")
        if self.role == "pair" and self.side != "both":
            raise InputError(
                f"role: 'pair' puts the sensor on one face and the actuator on the other, so it needs "
                f"side='both', got side={self.side!r}"
            )
        for name in ("thickness", "width"):
            if getattr(self, name) is not None:
                object.__setattr__(self, name, positive_number(name, getattr(self, name)))

    @property
    def acts(self) -> bool:
        """Whether the patch has an actuator channel."""
        return self.role != "sensor"

    @property
    def senses(self) -> bool:
        """Whether the patch has a sensor channel."""
        return self.role != "actuator"


def _acts(patch) -> bool:
    return not isinstance(patch, Patch) or patch.acts


def _senses(patch) -> bool:
    return not isinstance(patch, Patch) or patch.senses


@dataclass(frozen=True, eq=False)
class BeamMesh:
    """The refined mesh of a :class:`Beam` (see ``rust/src/fem/mesh.rs``).

    Attributes
    ----------
    positions : ndarray, shape (N + 1,)
        Abscissae of every node, supports included (m).
    lengths : ndarray, shape (N,)
        Element lengths (m): ``L/n_elements`` exactly where no patch edge splits an element.
    dofs : ndarray of int, shape (N + 1, 2)
        Free-DOF index of ``[w, ψ]`` of each node, -1 where a support holds it.
    rigid_basis : ndarray, shape (n_dof, r)
        The rigid-body motions the supports allow (not normalised; ``r`` is 0, 1 or 2).
    spans : ndarray of int, shape (n_patches, 2)
        Elements ``first..end`` covered by each patch.
    """

    positions: np.ndarray
    lengths: np.ndarray
    dofs: np.ndarray
    rigid_basis: np.ndarray
    spans: np.ndarray

    @property
    def n_dof(self) -> int:
        """Number of free DOFs."""
        return self.rigid_basis.shape[0]

    @property
    def n_elements(self) -> int:
        """Number of elements after refinement."""
        return self.lengths.size


#: The material constants: they enter the element matrices but not the mesh.
MATERIAL_FIELDS = frozenset(
    ("density", "youngs_modulus", "piezo_d31", "piezo_g31", "piezo_youngs_modulus", "piezo_density")
)


def _checked_damping(damping) -> ModalDamping | RayleighDamping:
    """``damping`` as a damping model (a bare number is a modal ratio)."""
    if isinstance(damping, bool) or not isinstance(damping, (ModalDamping, RayleighDamping)):
        if isinstance(damping, (int, float, np.integer, np.floating)) and not isinstance(damping, bool):
            return ModalDamping(zeta=damping)  # type: ignore[arg-type]  # validated (and converted) there
        raise InputError(
            f"damping: must be ModalDamping, RayleighDamping or a modal ratio, got {type(damping).__name__}"
        )
    return damping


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
    """Parameters of the smart beam (SI units), Table 1 of the paper by default.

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
        Patch :math:`E_p` (N/m²), :math:`b` and :math:`h_p` (m) (the default size of
        every patch).
    piezo_density : float
        Patch density :math:`\\rho_p` (kg/m³). The paper gives none; 7600 kg/m³ is a
        typical PZT value and is the assumption here.
    n_elements : int
        Number of equal finite elements (refined where a patch edge falls inside one).
    patches : tuple of int or Patch, or None
        The piezo patches, in channel order: an int is the paper's sensor/actuator pair
        on that element of the uniform mesh (0 at ``x = 0``), a :class:`Patch` a patch
        by position. ``None`` puts one pair on every element (the paper's layout);
        ``()`` is the bare beam.
    damping : ModalDamping, RayleighDamping or float
        A float is a modal damping ratio. Default: 1 % modal damping.
    boundary : str
        ``"<left>-<right>"`` supports at ``x = 0`` and ``x = L``, each ``"clamped"``,
        ``"pinned"`` or ``"free"``: ``"clamped-free"`` (the paper's cantilever, the
        default), ``"clamped-clamped"``, ``"clamped-pinned"``, ``"pinned-pinned"``,
        ``"free-free"``, …. Supports that leave rigid-body motion (free-free,
        pinned-free) give zero-frequency modes, see :meth:`FEModel.modes`.

    Raises
    ------
    InputError
        A non-positive, non-finite or non-numeric size, an invalid element count, an
        unknown boundary, a patch outside the beam, overlapping another on a face, or
        wider than the beam (the message names the patch and the field).

    Examples
    --------
    >>> import numpy as np
    >>> beam = Beam.paper()
    >>> np.round(beam.assemble().natural_frequencies()[:2], 1)
    array([ 162.1, 1016.8])
    >>> supported = Beam(boundary="pinned-pinned", patches=(Patch(start=0.1, length=0.05),))
    >>> supported.assemble().n_actuators
    1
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
    patches: tuple[int | Patch, ...] = None  # type: ignore[assignment]  # a pair per element (__post_init__)
    damping: ModalDamping | RayleighDamping = field(default_factory=ModalDamping)
    boundary: str = "clamped-free"

    def __post_init__(self):
        for name in _POSITIVE_FIELDS:
            object.__setattr__(self, name, positive_number(name, getattr(self, name)))
        n_elements = integer("n_elements", self.n_elements, minimum=1)
        object.__setattr__(self, "n_elements", n_elements)
        if self.piezo_width > self.width:
            raise InputError(
                f"piezo_width: patch width {self.piezo_width} exceeds the beam width {self.width}"
            )
        if not isinstance(self.boundary, str):
            raise InputError(f"boundary: must be a string like 'clamped-free', got {self.boundary!r}")
        object.__setattr__(self, "patches", self._checked_patches(n_elements))
        object.__setattr__(self, "damping", _checked_damping(self.damping))
        _ = self.mesh  # the layout (boundary, patch fit and overlaps) is checked by the Rust mesh

    def _checked_patches(self, n_elements: int) -> tuple[int | Patch, ...]:
        if self.patches is None:
            try:
                return tuple(range(n_elements))
            except MemoryError:  # the mesh itself is checked by the Rust kernels
                raise InputError(
                    f"n_elements: a patch pair on each of {n_elements} elements is more than can be allocated"
                ) from None
        if isinstance(self.patches, (str, bytes, Patch)) or not hasattr(self.patches, "__iter__"):
            raise InputError(
                f"patches: must be a sequence of element indices and Patch objects, got {self.patches!r}"
            )
        checked: list[int | Patch] = []
        for item in self.patches:
            if isinstance(item, Patch):
                checked.append(item)
                continue
            index = integer("patches", item)
            if not 0 <= index < n_elements:
                raise InputError(f"patches: element index {index} is outside the beam (0..{n_elements - 1})")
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
        """A copy with some fields changed (validated like a new beam).

        A copy that changes only material constants (:data:`MATERIAL_FIELDS`) or the damping
        keeps this beam's mesh, which they do not enter: only the changed values are checked
        (the uncertainty samples of a Monte Carlo study are such copies).
        """
        if changes and all(name in MATERIAL_FIELDS or name == "damping" for name in changes):
            return self._with_checked(
                {
                    name: _checked_damping(value) if name == "damping" else positive_number(name, value)
                    for name, value in changes.items()
                }
            )
        return dataclasses.replace(self, **changes)

    def _with_checked(self, values: dict) -> Beam:
        """A copy with the material constants or the damping ``values``, already checked (a
        positive float, a damping model): the fields and the cached mesh, which they do not
        enter, without ``__post_init__``."""
        beam = object.__new__(type(self))
        beam.__dict__.update(self.__dict__, **values)
        return beam

    @property
    def element_length(self) -> float:
        """Length of one element of the uniform mesh (m), before refinement."""
        return self.length / self.n_elements

    @property
    def bare_section(self) -> tuple[float, float]:
        """``(EI, ρA)`` of the host beam alone."""
        ei = self.youngs_modulus * self.width * self.thickness**3 / 12.0
        return ei, self.density * self.width * self.thickness

    @property
    def n_actuators(self) -> int:
        """Number of actuator channels (patches with role ``pair`` or ``actuator``)."""
        return sum(_acts(p) for p in self.patches)

    @property
    def n_sensors(self) -> int:
        """Number of sensor channels (patches with role ``pair`` or ``sensor``)."""
        return sum(_senses(p) for p in self.patches)

    def analytical_frequencies(self, count: int = 5) -> np.ndarray:
        r"""Exact frequencies (Hz) of the bare uniform beam on its supports.

        :math:`f_n = (\beta_n L)^2 / (2\pi L^2) \sqrt{EI/\rho A}` with the roots
        :math:`\beta_n L` of :func:`characteristic_roots`; rigid-body modes come first,
        at 0 Hz, as in :meth:`FEModel.natural_frequencies`.
        """
        beta_l = characteristic_roots(self.boundary, count)
        ei, rho_a = self.bare_section
        return beta_l**2 / (2.0 * math.pi * self.length**2) * math.sqrt(ei / rho_a)

    def _kernel_arguments(self) -> dict:
        """The keyword arguments of the Rust FE kernels for this beam."""
        properties = {name: getattr(self, name) for name in _POSITIVE_FIELDS}
        patches = [p if not isinstance(p, Patch) else self._patch_argument(p) for p in self.patches]
        return {
            "properties": properties,
            "n_elements": self.n_elements,
            "patches": patches,
            "boundary": self.boundary,
        }

    def _patch_argument(self, patch: Patch) -> dict:
        return {
            "start": patch.start,
            "length": patch.length,
            "side": patch.side,
            "role": patch.role,
            "thickness": self.piezo_thickness if patch.thickness is None else patch.thickness,
            "width": self.piezo_width if patch.width is None else patch.width,
        }

    @cached_property
    def mesh(self) -> BeamMesh:
        """The refined mesh and its DOF numbering (built, and the layout checked, in Rust)."""
        return BeamMesh(*_core.beam_mesh(**self._kernel_arguments()))

    def assemble(self) -> FEModel:
        """Assemble the finite-element model (in Rust)."""
        mass, stiffness, actuator, sensor = _core.assemble_beam(**self._kernel_arguments())
        return FEModel(self, mass, stiffness, actuator, sensor)


#: ``(left, right)`` support pairs → the characteristic equation of their bending modes
#: (scaled by ``1/cosh x`` so it stays finite) and a bracket of its n-th root, n = 1, 2, …
_CHARACTERISTIC = {
    "cantilever": (lambda x: 1.0 / math.cosh(x) + math.cos(x), lambda n: (n - 0.5) * math.pi),
    "clamped-clamped": (lambda x: 1.0 / math.cosh(x) - math.cos(x), lambda n: (n + 0.5) * math.pi),
    "clamped-pinned": (lambda x: math.sin(x) - math.cos(x) * math.tanh(x), lambda n: (n + 0.25) * math.pi),
}
_EQUATION = {
    ("clamped", "free"): ("cantilever", 0),
    ("clamped", "clamped"): ("clamped-clamped", 0),
    ("free", "free"): ("clamped-clamped", 2),
    ("clamped", "pinned"): ("clamped-pinned", 0),
    ("pinned", "free"): ("clamped-pinned", 1),
    ("pinned", "pinned"): ("pinned-pinned", 0),
}


def characteristic_roots(boundary: str, count: int) -> np.ndarray:
    r"""The first ``count`` values :math:`\beta_n L` of a bare uniform beam on ``boundary``.

    Roots of :math:`1 + \cos x \cosh x = 0` (clamped-free), :math:`1 - \cos x \cosh x = 0`
    (clamped-clamped, and free-free after its two rigid-body modes), :math:`\tan x = \tanh x`
    (clamped-pinned, and pinned-free after its rigid rotation) and :math:`x = n\pi`
    (pinned-pinned); a mirrored pair (e.g. free-clamped) has the same roots. Rigid-body
    modes are listed first as 0.

    Raises
    ------
    InputError
        An unknown boundary or a count below 1.
    """
    count = integer("count", count, minimum=1)
    ends = tuple(boundary.split("-")) if isinstance(boundary, str) else ()
    key = ends if ends in _EQUATION else ends[::-1]
    if key not in _EQUATION:
        raise InputError(
            f"boundary: must be '<left>-<right>' with each end one of {SUPPORTS}, got {boundary!r}"
        )
    name, rigid = _EQUATION[key]
    roots = [0.0] * min(rigid, count)
    for n in range(1, count - len(roots) + 1):
        if name == "pinned-pinned":
            roots.append(n * math.pi)
            continue
        equation, guess = _CHARACTERISTIC[name]
        roots.append(scipy.optimize.brentq(equation, guess(n) - 0.6, guess(n) + 0.6, xtol=1e-14))
    return np.array(roots)


def cantilever_roots(count: int) -> np.ndarray:
    r"""The first ``count`` roots :math:`\beta_n L` of :math:`1 + \cos x \cosh x = 0`."""
    return characteristic_roots("clamped-free", count)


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

    The free DOFs are numbered in node order, ``w`` before ``ψ``, skipping those a
    support holds: on the paper's clamped-free beam DOF ``2(i-1)`` is the displacement
    :math:`w` of node ``i`` and ``2(i-1)+1`` its rotation :math:`\\psi`, for nodes
    ``i = 1..n_elements`` (node 0 is the clamp). The *nodes* of the model
    (:attr:`node_positions`, :attr:`displacement_dofs`, :attr:`rotation_dofs`, the rows
    of a plant's displacement and rotation maps, the nodal loads) are the mesh nodes
    whose displacement is free: a pinned end keeps its rotation DOF but is not one of
    them (:attr:`mesh` has every node).

    Attributes
    ----------
    beam : Beam
        The parameters it was assembled from.
    mesh : BeamMesh
        The refined mesh, supports included.
    mass_band, stiffness_band : ndarray, shape (n_dof, 4)
        Lower bands of ``M`` and ``K`` (``band[j, k] = A[j + k, j]``).
    M, K, D : ndarray or scipy.sparse.csr_array
        Mass, stiffness and damping matrices: dense when ``n_dof <= DENSE_LIMIT``,
        sparse otherwise (``D`` for modal damping exists only dense).
    F : ndarray or scipy.sparse.csr_array, shape (n_dof, n_actuators)
        Generalised forces per actuator volt.
    S : ndarray or scipy.sparse.csr_array, shape (n_sensors, n_dof)
        Sensor volts per unit DOF (slope differences over each sensor patch).
    """

    def __init__(self, beam: Beam, mass_band, stiffness_band, actuator_coo, sensor_coo):
        self.beam = beam
        self.mesh = beam.mesh
        self.mass_band = np.asarray(mass_band)
        self.stiffness_band = np.asarray(stiffness_band)
        self.n_dof = self.mass_band.shape[0]
        rows, cols, vals = actuator_coo
        self.F_sparse = scipy.sparse.csr_array((vals, (rows, cols)), shape=(self.n_dof, beam.n_actuators))
        rows, cols, vals = sensor_coo
        self.S_sparse = scipy.sparse.csr_array((vals, (rows, cols)), shape=(beam.n_sensors, self.n_dof))

    def __repr__(self) -> str:
        return (
            f"FEModel(n_elements={self.mesh.n_elements}, boundary={self.beam.boundary!r}, "
            f"n_dof={self.n_dof}, n_actuators={self.n_actuators}, n_sensors={self.n_sensors})"
        )

    @property
    def is_dense(self) -> bool:
        """Whether ``M``, ``K``, ``D``, ``F`` are exposed as dense arrays."""
        return self.n_dof <= DENSE_LIMIT

    @cached_property
    def nodes(self) -> np.ndarray:
        """Mesh indices of the model's nodes: those whose displacement is free."""
        return np.flatnonzero(self.mesh.dofs[:, 0] >= 0)

    @property
    def n_nodes(self) -> int:
        """Number of nodes with a free displacement (the clamp excluded)."""
        return self.nodes.size

    @property
    def n_actuators(self) -> int:
        """Number of actuator channels (columns of ``F``)."""
        return self.F_sparse.shape[1]

    @property
    def n_sensors(self) -> int:
        """Number of sensor channels (rows of ``S``)."""
        return self.S_sparse.shape[0]

    @property
    def node_positions(self) -> np.ndarray:
        """Abscissae of the nodes (m); on a cantilever from the first element's end to the tip."""
        return self.mesh.positions[self.nodes]

    @property
    def displacement_dofs(self) -> np.ndarray:
        """Indices of the nodal displacements :math:`w` among the free DOFs, node by node."""
        return self.mesh.dofs[self.nodes, 0]

    @property
    def rotation_dofs(self) -> np.ndarray:
        """Indices of the rotations :math:`\\psi` of the same nodes among the free DOFs."""
        return self.mesh.dofs[self.nodes, 1]

    @cached_property
    def tip_node(self) -> int:
        """Index (among the nodes) of the beam's reference point, the "tip".

        The free end (``x = L`` when that end is free, else ``x = 0`` when that one is);
        a beam supported at both ends has none, and the node nearest the midspan
        (exactly the midspan for an even number of equal elements) takes its place.
        """
        left, right = self.beam.boundary.split("-")
        if right == "free":
            return self.n_nodes - 1
        if left == "free":
            return 0
        return int(np.argmin(np.abs(self.node_positions - 0.5 * self.beam.length)))

    @property
    def tip_position(self) -> float:
        """Abscissa of :attr:`tip_node` (m)."""
        return float(self.node_positions[self.tip_node])

    def displacement_rows(self, positions) -> np.ndarray:
        r"""Rows that read the displacement :math:`w(x)` at ``positions`` from the DOFs.

        Inside element :math:`[x_e, x_e + l]`, with :math:`\xi = (x - x_e)/l`,
        :math:`w = N_1 w_1 + N_2 \psi_1 + N_3 w_2 + N_4 \psi_2` (the cubic Hermite shape
        functions :math:`N_1 = 1 - 3\xi^2 + 2\xi^3`, :math:`N_2 = l(\xi - 2\xi^2 + \xi^3)`,
        :math:`N_3 = 3\xi^2 - 2\xi^3`, :math:`N_4 = l(\xi^3 - \xi^2)`); at a node it is
        that node's :math:`w`.

        Parameters
        ----------
        positions : array_like, shape (p,)
            Abscissae in :math:`[0, L]` (m).

        Returns
        -------
        ndarray, shape (p, n_dof)

        Raises
        ------
        InputError
            A position outside the beam.
        """
        x = real_vector("outputs", np.atleast_1d(np.asarray(positions, dtype=float)))
        nodes = self.mesh.positions
        outside = (x < 0.0) | (x > nodes[-1] * (1 + 1e-12))
        if np.any(outside):
            raise InputError(
                f"outputs: position {x[outside][0]} m is outside the beam [0, {self.beam.length}] m"
            )
        element = np.clip(np.searchsorted(nodes, x, side="right") - 1, 0, self.mesh.n_elements - 1)
        rows = np.zeros((x.size, self.n_dof))
        for row, (e, position) in enumerate(zip(element, x, strict=True)):
            l = self.mesh.lengths[e]
            xi = (position - nodes[e]) / l
            shape = (
                1 - 3 * xi**2 + 2 * xi**3,
                l * (xi - 2 * xi**2 + xi**3),
                3 * xi**2 - 2 * xi**3,
                l * (xi**3 - xi**2),
            )
            dofs = np.concatenate([self.mesh.dofs[e], self.mesh.dofs[e + 1]])
            for dof, value in zip(dofs, shape, strict=True):
                if dof >= 0:
                    rows[row, dof] += value
        return rows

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
        return mphi @ np.diag(damping.modal_coefficients(omega)) @ mphi.T

    @cached_property
    def rigid_modes(self) -> np.ndarray:
        r"""Mass-normalised rigid-body modes the supports allow, shape (n_dof, r).

        ``r = 2`` (translation and rotation) for a free-free beam, ``1`` (rotation about
        the pin) for pinned-free, 0 otherwise; :math:`R^T M R = I`.
        """
        basis = self.mesh.rigid_basis
        if basis.shape[1] == 0:
            return basis
        gram = basis.T @ (self.M_sparse @ basis)
        return basis @ np.linalg.inv(np.linalg.cholesky(gram)).T

    def modes(self, n_modes: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        r"""Circular frequencies (rad/s, ascending) and mass-normalised mode shapes.

        Solves :math:`K\phi = \omega^2 M\phi`: densely for small models (all modes when
        ``n_modes`` is None), by shift-invert Lanczos about 0 for large ones
        (``n_modes`` then defaults to 10), with :math:`K^{-1}` applied by
        :meth:`solve_stiffness`. Rigid-body modes (free-free, pinned-free) come first,
        exactly: :math:`\omega = 0` and the :attr:`rigid_modes`; the elastic modes are
        :math:`M`-orthogonal to them (the sparse solve works in their complement, where
        the rigid modes map to 0 and stay out of the Lanczos iteration).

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
        rigid = self.rigid_modes
        if self.is_dense:
            select = None if n_modes is None else (0, n_modes - 1)
            lam, phi = scipy.linalg.eigh(self.K, self.M, subset_by_index=select)
            r = min(rigid.shape[1], lam.size)
            lam[:r] = 0.0
            phi[:, :r] = rigid[:, :r]
            if r:
                elastic = phi[:, r:] - rigid @ (rigid.T @ (self.M @ phi[:, r:]))
                phi[:, r:] = elastic / np.sqrt(np.einsum("ij,ij->j", elastic, self.M @ elastic))
        else:
            # Shift-invert Lanczos about 0 with K⁻¹ applied by the flexibility sweeps:
            # a factorisation of the assembled K would lose every digit on fine meshes.
            k = 10 if n_modes is None else n_modes
            r = min(rigid.shape[1], k)
            if k >= self.n_dof - 1:
                raise InputError(f"n_modes: at most {self.n_dof - 2} for a sparse model, got {k}")
            inverse = scipy.sparse.linalg.LinearOperator(
                (self.n_dof, self.n_dof),
                matvec=lambda v: self.solve_stiffness(np.reshape(v, (-1, 1)))[:, 0],
                dtype=float,
            )
            lam, phi = scipy.sparse.linalg.eigsh(
                self.K_sparse, k=k - r, M=self.M_sparse, sigma=0.0, which="LM", OPinv=inverse
            )
            order = np.argsort(lam)
            lam, phi = lam[order], phi[:, order]
            phi = phi / np.sqrt(np.einsum("ij,ij->j", phi, self.M_sparse @ phi))
            lam = np.concatenate([np.zeros(r), lam])
            phi = np.hstack([rigid[:, :r], phi])
        return np.sqrt(np.maximum(lam, 0.0)), phi

    def natural_frequencies(self, n_modes: int | None = None) -> np.ndarray:
        """Natural frequencies in Hz, ascending (see :meth:`modes` for ``n_modes``)."""
        omega, _ = self.modes(n_modes)
        return omega / (2.0 * math.pi)

    def solve_stiffness(self, rhs) -> np.ndarray:
        r"""Solve :math:`K X = F` for a matrix of loads ``rhs`` (n_dof × k), in Rust.

        A clamped-free beam uses the exact deformation-mode factorisation
        :math:`K = G^T W G` (three O(n) sweeps); any other supports add the force method
        (that cantilever, a rigid motion and the support reactions, see
        ``rust/src/fem/solve.rs``). Both stay accurate on meshes where the assembled
        :math:`K` (condition number ~ n³) cannot be factored.

        Where the supports leave rigid-body modes :math:`R` (free-free, pinned-free),
        :math:`K` is singular and the solve is taken in their complement, like an
        inertia-relief analysis: the result satisfies
        :math:`K X = F - M R R^T F` and :math:`R^T M X = 0` (the load less the part that
        accelerates the beam rigidly; the deflection relative to the rigid motion).
        """
        matrix = real_matrix("rhs", rhs, (self.n_dof, None))
        return _core.solve_stiffness(np.ascontiguousarray(matrix), **self.beam._kernel_arguments())

    def static_deflection(self, force) -> np.ndarray:
        """Static DOFs :math:`q = K^{-1} f` under the nodal load ``force`` (length n_dof).

        On supports that leave rigid-body modes, the elastic deflection relative to the
        rigid motion under the inertia-relieved load (see :meth:`solve_stiffness`).
        """
        f = real_vector("force", force, self.n_dof)
        return self.solve_stiffness(f[:, None])[:, 0]

    def parts(self) -> AffineParts:
        """``M`` and ``K`` split into host and patch parts, assembled separately in Rust.

        See :class:`AffineParts`: each part is linear in one material constant, which
        is what an exact linear-fractional model of parametric uncertainty needs.
        """
        return AffineParts(self, *_core.assemble_parts(**self.beam._kernel_arguments()))

    def plant(self, n_modes: int | None = None, outputs="displacement", rigid_modes: bool = True):
        """The state-space plant (eqs. 6–7); see :func:`smartbeam_rs.plant.plant_from_fe`."""
        from .plant import plant_from_fe

        return plant_from_fe(self, n_modes=n_modes, outputs=outputs, rigid_modes=rigid_modes)


#: For each Beam field that the assembly is linear in: the matrices it multiplies
#: (``M``, ``K``, ``F``, ``S``) and the part that carries it.
AFFINE_FIELDS = {
    "density": {"M": "M_host"},
    "piezo_density": {"M": "M_patch"},
    "youngs_modulus": {"K": "K_host"},
    "piezo_youngs_modulus": {"K": "K_patch", "F": "F", "S": "S"},
    "piezo_d31": {"F": "F"},
    "piezo_g31": {"S": "S"},
}


@dataclass(frozen=True, eq=False)
class AffineParts:
    r"""The host and patch parts of ``M`` and ``K`` (:meth:`FEModel.parts`).

    .. math::

        M = M_{host}(\rho) + M_{patch}(\rho_p), \qquad K = K_{host}(E) + K_{patch}(E_p),

    with :math:`M_{host} \propto \rho` and :math:`M_{patch} \propto \rho_p` exactly, and
    :math:`F \propto E_p d_{31}`, :math:`S \propto E_p g_{31}`. The stiffness parts are
    proportional to :math:`E` and :math:`E_p` only where every section is symmetric
    (``stiffness_affine``): a one-sided patch puts the neutral axis at
    :math:`z_n = \sum E_i b_i t_i z_i / \sum E_i b_i t_i`, which moves with
    :math:`E/E_p`, so :math:`K` (and :math:`F`, :math:`S` through the lever arms) is
    then not affine in the moduli; the parts still add up to :math:`K` at the nominal
    values. The damping enters through the modal ratios, not these matrices.

    Attributes
    ----------
    fe : FEModel
    mass_host_band, mass_patch_band, stiffness_host_band, stiffness_patch_band : ndarray
        Lower bands (n_dof × 4) as :attr:`FEModel.mass_band`.
    stiffness_affine : bool
    """

    fe: FEModel
    mass_host_band: np.ndarray
    mass_patch_band: np.ndarray
    stiffness_host_band: np.ndarray
    stiffness_patch_band: np.ndarray
    stiffness_affine: bool

    def _matrix(self, band):
        return self.fe._maybe_dense(band_to_sparse(band))

    @cached_property
    def M_host(self):
        """:math:`M_{host}`, proportional to ``density`` (dense when small)."""
        return self._matrix(self.mass_host_band)

    @cached_property
    def M_patch(self):
        """:math:`M_{patch}`, proportional to ``piezo_density``."""
        return self._matrix(self.mass_patch_band)

    @cached_property
    def K_host(self):
        """:math:`K_{host}`, proportional to ``youngs_modulus`` where ``stiffness_affine``."""
        return self._matrix(self.stiffness_host_band)

    @cached_property
    def K_patch(self):
        """:math:`K_{patch}`, proportional to ``piezo_youngs_modulus`` where ``stiffness_affine``."""
        return self._matrix(self.stiffness_patch_band)

    def sensitivity(self, name: str) -> dict:
        r"""The matrices the Beam field ``name`` multiplies, per unit of it.

        For a field :math:`p` that enters linearly, :math:`X = p\,\partial X/\partial p`
        for each matrix it scales: e.g. ``sensitivity("density")`` is
        ``{"M": M_host / ρ}``, ``sensitivity("piezo_youngs_modulus")`` is
        ``{"K": K_patch / E_p, "F": F / E_p, "S": S / E_p}``.

        Raises
        ------
        InputError
            A field the matrices are not linear in (also ``youngs_modulus`` and
            ``piezo_youngs_modulus`` when a one-sided patch makes the stiffness
            non-affine, see the class docs).
        """
        if name not in AFFINE_FIELDS:
            raise InputError(f"name: the FE matrices are linear only in {tuple(AFFINE_FIELDS)}, got {name!r}")
        if name in ("youngs_modulus", "piezo_youngs_modulus") and not self.stiffness_affine:
            raise InputError(
                f"name: a one-sided patch moves the neutral axis with E/E_p, so K is not affine in {name}"
            )
        value = getattr(self.fe.beam, name)
        return {
            key: (getattr(self.fe, part) if part in ("F", "S") else getattr(self, part)) / value
            for key, part in AFFINE_FIELDS[name].items()
        }
