r"""The state-space plant of the beam (paper eqs. 6–7).

With :math:`x = [q; \dot q]`,

.. math::

    \dot x = \underbrace{\begin{bmatrix} 0 & I \\ -M^{-1}K & -M^{-1}D \end{bmatrix}}_{A} x
      + \underbrace{\begin{bmatrix} 0 \\ M^{-1}F \end{bmatrix}}_{B} u
      + \underbrace{\begin{bmatrix} 0 \\ M^{-1} \end{bmatrix}}_{G} d,
    \qquad y = C x,

where :math:`u` are the actuator voltages, :math:`d` the nodal forces and moments and
:math:`y` the nodal displacements (eq. 7), the piezo-sensor voltages, the free-end
displacement or displacements at chosen abscissae. A modal plant keeps the first
:math:`r` mass-normalised modes, :math:`q \approx \Phi\eta`, :math:`x = [\eta; \dot\eta]`,
with :math:`A = [0, I; -\Omega^2, -2Z\Omega]`, :math:`B = [0; \Phi^T F]`,
:math:`G = [0; \Phi^T]`, and outputs mapped back to the nodes.

Rigid-body modes (free-free, pinned-free beams) are double poles at :math:`s = 0`:
the piezo patches only apply self-equilibrated moment couples, so :math:`\Phi_r^T F = 0`
and the actuators can neither move nor stop the rigid motion. Such a plant is not
stabilisable: H∞ norms of anything it feeds are infinite and no synthesis applies.
``fe.plant(n_modes=r, rigid_modes=False)`` keeps the elastic modes only, so that the
outputs measure the deflection relative to the rigid motion (the :math:`M`-orthogonal
complement of the rigid modes), which is what a controller on the beam can act on.
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np
import scipy.linalg
import scipy.sparse

from ._validate import integer, real_array, real_matrix
from .errors import InputError

#: Largest number of DOFs for which a full nodal (non-modal) plant is built.
NODAL_PLANT_LIMIT = 2000

#: The measurement kinds of :func:`plant_from_fe` (besides a list of positions).
OUTPUT_KINDS = ("displacement", "sensor", "tip")


@dataclass(frozen=True, eq=False)
class Plant:
    """Linear model :math:`\\dot x = Ax + Bu + Gd`, :math:`y = Cx`.

    Parameters
    ----------
    A : ndarray, shape (n, n)
    B : ndarray, shape (n, m)
        Actuator voltages to state derivatives.
    G : ndarray, shape (n, q)
        Disturbance (nodal forces/moments) to state derivatives.
    C : ndarray, shape (p, n)
        Measured outputs.
    displacement_map, rotation_map : ndarray, shape (n_nodes, n), optional
        Nodal displacements and rotations from the state (used by the simulator
        to report the beam's motion). Default: none (0 rows).
    node_positions : ndarray, shape (n_nodes,), optional
        Abscissae of the nodes of the maps (m).
    output_kind : str
        ``"displacement"``, ``"sensor"``, ``"tip"``, ``"positions"`` or ``"custom"``.
    tip_node : int
        Row of the maps that is the beam's reference point: the free end, or the node
        nearest the midspan of a beam supported at both ends (see
        :attr:`FEModel.tip_node`). Default ``-1``, the last node.
    disturbance_units : tuple of str, optional
        Unit of each disturbance input, ``"N"`` (a force) or ``"N·m"`` (a moment).

    Raises
    ------
    InputError
        Inconsistent shapes or non-finite entries.
    """

    A: np.ndarray
    B: np.ndarray
    G: np.ndarray
    C: np.ndarray
    # None is the default of the argument only: __post_init__ stores the array it stands for.
    displacement_map: np.ndarray = None  # type: ignore[assignment]  # zeros((0, n))
    rotation_map: np.ndarray = None  # type: ignore[assignment]  # zeros((0, n))
    node_positions: np.ndarray = None  # type: ignore[assignment]  # 1, 2, …, n_nodes
    output_kind: str = "custom"
    tip_node: int = -1
    disturbance_units: tuple[str, ...] | None = None

    def __post_init__(self):
        A = real_matrix("A", self.A)
        n = A.shape[0]
        if A.shape != (n, n):
            raise InputError(f"A: must be square, got shape {A.shape}")
        set_ = object.__setattr__
        set_(self, "A", A)
        set_(self, "B", real_matrix("B", self.B, (n, None)))
        set_(self, "G", real_matrix("G", self.G, (n, None)))
        set_(self, "C", real_matrix("C", self.C, (None, n)))
        for name in ("displacement_map", "rotation_map"):
            value = getattr(self, name)
            set_(self, name, np.zeros((0, n)) if value is None else real_matrix(name, value, (None, n)))
        if self.displacement_map.shape[0] != self.rotation_map.shape[0]:
            raise InputError(
                "rotation_map: must have as many rows as displacement_map "
                f"({self.displacement_map.shape[0]}), got {self.rotation_map.shape[0]}"
            )
        n_nodes = self.displacement_map.shape[0]
        positions = (
            np.arange(1, n_nodes + 1, dtype=float)
            if self.node_positions is None
            else real_array("node_positions", self.node_positions)
        )
        if positions.shape != (n_nodes,):
            raise InputError(f"node_positions: expected shape ({n_nodes},), got {positions.shape}")
        set_(self, "node_positions", positions)
        if n_nodes and not -n_nodes <= self.tip_node < n_nodes:
            raise InputError(f"tip_node: must index one of the {n_nodes} nodes, got {self.tip_node}")
        if self.disturbance_units is not None:
            units = tuple(self.disturbance_units)
            if len(units) != self.G.shape[1]:
                raise InputError(
                    f"disturbance_units: expected {self.G.shape[1]} entries (one per column of G), "
                    f"got {len(units)}"
                )
            set_(self, "disturbance_units", units)

    @property
    def tip_map(self) -> np.ndarray:
        """The reference-point displacement from the state, shape (1, n) (row ``tip_node``)."""
        if self.n_nodes == 0:
            raise InputError("plant: has no displacement map to take the tip from")
        return self.displacement_map[[self.tip_node]]

    @property
    def n_states(self) -> int:
        """Number of states."""
        return self.A.shape[0]

    @property
    def nu(self) -> int:
        """Number of control inputs ``u`` (actuator voltages)."""
        return self.B.shape[1]

    @property
    def nd(self) -> int:
        """Number of disturbance inputs ``d`` (nodal forces and moments)."""
        return self.G.shape[1]

    @property
    def ny(self) -> int:
        """Number of measured outputs ``y``."""
        return self.C.shape[0]

    #: Aliases of :attr:`nu`, :attr:`nd`, :attr:`ny` (the package-wide names are those of
    #: :class:`GeneralizedPlant`: ``n_states``, ``nu``, ``ny``, ``nw``, ``nz``).
    n_inputs = nu
    n_disturbances = nd
    n_outputs = ny

    @property
    def n_nodes(self) -> int:
        """Number of nodes reported by the displacement/rotation maps."""
        return self.displacement_map.shape[0]

    def poles(self) -> np.ndarray:
        """Eigenvalues of ``A``."""
        return np.linalg.eigvals(self.A)

    def to_control(self, disturbance: bool = False) -> control.StateSpace:
        """The plant as a ``control.StateSpace``: ``u → y``, or ``[u; d] → y``."""
        B = np.hstack([self.B, self.G]) if disturbance else self.B
        return control.ss(self.A, B, self.C, np.zeros((self.ny, B.shape[1])))

    def __repr__(self) -> str:
        return (
            f"Plant(n_states={self.n_states}, nu={self.nu}, nd={self.nd}, ny={self.ny}, "
            f"output_kind={self.output_kind!r})"
        )


def plant_from_fe(fe, n_modes: int | None = None, outputs="displacement", rigid_modes: bool = True) -> Plant:
    """Build the state-space plant of an assembled beam.

    Parameters
    ----------
    fe : FEModel
    n_modes : int, optional
        Keep only the first ``n_modes`` modes (modal coordinates; rigid-body modes
        count). Default: the full nodal model (eqs. 6–7), allowed up to
        :data:`NODAL_PLANT_LIMIT` DOFs.
    outputs : {"displacement", "sensor", "tip"} or array_like of float
        The measurements: the nodal displacements (eq. 7), the piezo-sensor voltages
        (sensor ``k`` is the ``k``-th patch with a sensor), the displacement of the
        reference point (:attr:`FEModel.tip_node`: the free end, or the node nearest the
        midspan of a beam supported at both ends), or the displacements at these
        abscissae (m), Hermite-interpolated inside the elements.
    rigid_modes : bool
        ``False`` drops the rigid-body modes from a modal plant (``n_modes`` then
        counts elastic modes only); see the module docs for what they mean for control.

    Returns
    -------
    Plant
        With ``tip_node`` and ``disturbance_units`` (``"N"`` on the displacement DOFs,
        ``"N·m"`` on the rotations) filled in.

    Raises
    ------
    InputError
        Unknown ``outputs``, sensor outputs without sensors, a position outside the
        beam, a model too large for a nodal plant, a bad ``n_modes``, or
        ``rigid_modes=False`` on a nodal plant.
    """
    rows, kind = _output_rows(fe, outputs)
    n = fe.n_dof
    w, psi = fe.displacement_dofs, fe.rotation_dofs
    if n_modes is None:
        if not rigid_modes:
            raise InputError("rigid_modes: only a modal plant (n_modes=r) can leave the rigid-body modes out")
        if n > NODAL_PLANT_LIMIT:
            raise InputError(
                f"n_modes: a nodal plant of {n} DOFs is too large (limit {NODAL_PLANT_LIMIT}); "
                "pass n_modes=r for a modal-truncated plant"
            )
        M, K, D = np.asarray(fe.M), np.asarray(fe.K), np.asarray(fe.D)
        F = np.asarray(fe.F)
        chol = scipy.linalg.cho_factor(M)
        minv = scipy.linalg.cho_solve(chol, np.eye(n))
        A = np.block([[np.zeros((n, n)), np.eye(n)], [-minv @ K, -minv @ D]])
        B = np.vstack([np.zeros((n, F.shape[1])), minv @ F])
        G = np.vstack([np.zeros((n, n)), minv])
        basis = np.eye(n)
    else:
        n_rigid = 0 if rigid_modes else fe.rigid_modes.shape[1]
        omega, basis = fe.modes(integer("n_modes", n_modes, minimum=1) + n_rigid)
        omega, basis = omega[n_rigid:], basis[:, n_rigid:]
        r = omega.size
        damping = fe.beam.damping.modal_coefficients(omega)
        A = np.block([[np.zeros((r, r)), np.eye(r)], [-np.diag(omega**2), -np.diag(damping)]])
        B = np.vstack([np.zeros((r, fe.n_actuators)), np.asarray(fe.F_sparse.T @ basis).T])
        G = np.vstack([np.zeros((r, n)), basis.T])
    zeros = np.zeros((fe.n_nodes, basis.shape[1]))
    displacement_map = np.hstack([basis[w], zeros])
    rotation_map = np.hstack([basis[psi], zeros])
    C = np.hstack([np.asarray(rows @ basis), np.zeros((rows.shape[0], basis.shape[1]))])
    units = np.full(n, "N·m", dtype=object)
    units[fe.mesh.dofs[fe.mesh.dofs[:, 0] >= 0, 0]] = "N"
    return Plant(
        A,
        B,
        G,
        C,
        displacement_map,
        rotation_map,
        fe.node_positions,
        kind,
        tip_node=fe.tip_node,
        disturbance_units=tuple(units),
    )


#: The measurement kinds a :class:`GeneralizedPlant` records (``outputs``): those that
#: :meth:`FEModel.plant` rebuilds for another beam from the name alone.
DESIGN_OUTPUTS = ("displacement", "sensor", "tip")


def design_outputs(controller, outputs=None):
    """``outputs`` if given, else the measurements a design was made on: its plant's
    ``outputs`` (a generalized plant) or ``output_kind`` (a beam plant) when one of
    :data:`DESIGN_OUTPUTS`, else ``"displacement"`` (the paper's)."""
    if outputs is not None:
        return outputs
    plant = getattr(controller, "plant", None)
    kind = getattr(plant, "outputs", None) or getattr(plant, "output_kind", None)
    return kind if kind in DESIGN_OUTPUTS else "displacement"


def _output_rows(fe, outputs):
    """The rows reading the measurements from the DOFs, and the plant's ``output_kind``."""
    if isinstance(outputs, str):
        if outputs not in OUTPUT_KINDS:
            raise InputError(
                f"outputs: must be one of {OUTPUT_KINDS} or a list of positions (m), got {outputs!r}"
            )
        if outputs == "sensor":
            if fe.n_sensors == 0:
                raise InputError("outputs: 'sensor' needs at least one patch with a sensor on the beam")
            return fe.S_sparse, "sensor"
        if outputs == "tip":
            return scipy.sparse.csr_array(
                ([1.0], ([0], [fe.displacement_dofs[fe.tip_node]])), shape=(1, fe.n_dof)
            ), "tip"
        return scipy.sparse.csr_array(
            (np.ones(fe.n_nodes), (np.arange(fe.n_nodes), fe.displacement_dofs)), shape=(fe.n_nodes, fe.n_dof)
        ), "displacement"
    try:
        positions = np.asarray(outputs, dtype=float)
    except (TypeError, ValueError):
        raise InputError(
            f"outputs: must be one of {OUTPUT_KINDS} or a list of positions (m), got {outputs!r}"
        ) from None
    if positions.ndim != 1 or positions.size == 0:
        raise InputError(
            f"outputs: a list of positions must be 1-D and nonempty, got shape {positions.shape}"
        )
    return fe.displacement_rows(positions), "positions"


@dataclass(frozen=True, eq=False)
class GeneralizedPlant:
    r"""Two-port plant (eq. 27): exogenous ``w`` and control ``u`` in, ``z`` and ``y`` out.

    .. math::

        \dot x = A x + B_1 w + B_2 u, \quad z = C_1 x + D_{11} w + D_{12} u, \quad
        y = C_2 x + D_{21} w + D_{22} u .

    Build one with :meth:`from_matrices` (any user plant) or
    :func:`smartbeam_rs.generalized_plant` (the beam with its weights, kept in
    ``weights``, and the kind of its measurements, kept in ``outputs`` — ``"displacement"``,
    ``"sensor"`` or ``"tip"``, ``None`` when not one of these — so that analyses of a design
    can rebuild the same plant for other beams).
    """

    A: np.ndarray
    B1: np.ndarray
    B2: np.ndarray
    C1: np.ndarray
    C2: np.ndarray
    D11: np.ndarray
    D12: np.ndarray
    D21: np.ndarray
    D22: np.ndarray
    weights: object = None
    outputs: str | None = None

    def __post_init__(self):
        A = real_matrix("A", self.A)
        n = A.shape[0]
        if A.shape != (n, n):
            raise InputError(f"A: must be square, got shape {A.shape}")
        B1 = real_matrix("B1", self.B1, (n, None))
        B2 = real_matrix("B2", self.B2, (n, None))
        C1 = real_matrix("C1", self.C1, (None, n))
        C2 = real_matrix("C2", self.C2, (None, n))
        nw, nu, nz, ny = B1.shape[1], B2.shape[1], C1.shape[0], C2.shape[0]
        if min(nw, nu, nz, ny) == 0:
            raise InputError(
                f"B1, B2, C1, C2: every channel must be nonempty, got nw={nw}, nu={nu}, nz={nz}, ny={ny}"
            )
        values = {
            "A": A,
            "B1": B1,
            "B2": B2,
            "C1": C1,
            "C2": C2,
            "D11": real_matrix("D11", self.D11, (nz, nw)),
            "D12": real_matrix("D12", self.D12, (nz, nu)),
            "D21": real_matrix("D21", self.D21, (ny, nw)),
            "D22": real_matrix("D22", self.D22, (ny, nu)),
        }
        for name, value in values.items():
            object.__setattr__(self, name, value)

    @classmethod
    def from_matrices(
        cls, A, B1, B2, C1, C2, D11, D12, D21, D22=None, weights=None, outputs=None
    ) -> GeneralizedPlant:
        """Any plant given by its nine matrices (``D22`` defaults to zero)."""
        if D22 is None:
            D22 = np.zeros((np.shape(C2)[0], np.shape(B2)[1]))
        return cls(A, B1, B2, C1, C2, D11, D12, D21, D22, weights, outputs)

    @property
    def n_states(self) -> int:
        """Number of states."""
        return self.A.shape[0]

    @property
    def nw(self) -> int:
        """Number of exogenous inputs ``w``."""
        return self.B1.shape[1]

    @property
    def nu(self) -> int:
        """Number of control inputs ``u``."""
        return self.B2.shape[1]

    @property
    def nz(self) -> int:
        """Number of performance outputs ``z``."""
        return self.C1.shape[0]

    @property
    def ny(self) -> int:
        """Number of measurements ``y``."""
        return self.C2.shape[0]

    @property
    def sys(self) -> control.StateSpace:
        """The whole plant ``[w; u] → [z; y]`` as a ``control.StateSpace``."""
        B = np.hstack([self.B1, self.B2])
        C = np.vstack([self.C1, self.C2])
        D = np.block([[self.D11, self.D12], [self.D21, self.D22]])
        return control.ss(self.A, B, C, D)

    def lft(self, controller) -> control.StateSpace:
        """The closed loop ``w → z`` with ``u = K(s) y`` (lower LFT, eq. 25); see :func:`lft`."""
        return lft(self, controller)

    def __repr__(self) -> str:
        return (
            f"GeneralizedPlant(n_states={self.n_states}, nw={self.nw}, nz={self.nz}, "
            f"ny={self.ny}, nu={self.nu})"
        )


def lft_matrices(P: GeneralizedPlant, K) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    r"""Closed-loop matrices of the lower LFT :math:`F_l(P, K)`, ``D22`` included.

    For :math:`D_{22} = 0`, with states :math:`[x; x_K]`:

    .. math::

        A_{cl} = \begin{bmatrix} A + B_2 D_K C_2 & B_2 C_K \\ B_K C_2 & A_K \end{bmatrix}, \quad
        B_{cl} = \begin{bmatrix} B_1 + B_2 D_K D_{21} \\ B_K D_{21} \end{bmatrix},

        C_{cl} = [C_1 + D_{12} D_K C_2,\; D_{12} C_K], \quad
        D_{cl} = D_{11} + D_{12} D_K D_{21};

    a plant with :math:`D_{22} \ne 0` is closed with the loop-transformed controller
    (:func:`smartbeam_rs.controller.loop_transform`).

    Raises
    ------
    InputError
        The controller's sizes do not match ``(nu, ny)``, or the loop is ill-posed
        (:math:`I - D_K D_{22}` singular).
    """
    from .controller import as_controller, loop_transform

    if not isinstance(P, GeneralizedPlant):
        raise InputError(f"P: expected a GeneralizedPlant, got {type(P).__name__}")
    K = as_controller(K, "K")
    if (K.nu, K.ny) != (P.nu, P.ny):
        raise InputError(f"K: must map {P.ny} measurements to {P.nu} inputs, got {K.ny} → {K.nu}")
    if K.dt:
        raise InputError(
            f"K: is discrete-time (dt = {K.dt:g} s) but the plant is continuous; "
            "close it around the discretised plant"
        )
    if np.any(P.D22):
        try:
            K = loop_transform(K, P.D22)
        except InputError:
            raise InputError("K: the feedback loop is ill-posed (I - D_K D22 is singular)") from None
    A = np.block([[P.A + P.B2 @ K.D @ P.C2, P.B2 @ K.C], [K.B @ P.C2, K.A]])
    B = np.vstack([P.B1 + P.B2 @ K.D @ P.D21, K.B @ P.D21])
    C = np.hstack([P.C1 + P.D12 @ K.D @ P.C2, P.D12 @ K.C])
    D = P.D11 + P.D12 @ K.D @ P.D21
    return A, B, C, D


def lft(P: GeneralizedPlant, K) -> control.StateSpace:
    """The closed loop ``w → z`` as a ``control.StateSpace`` (see :func:`lft_matrices`)."""
    return control.ss(*lft_matrices(P, K))
