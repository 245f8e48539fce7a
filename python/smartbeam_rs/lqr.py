r"""LQR state feedback (paper §4, §6): the gain and Bryson's-rule weights.

**LQR.** The gain minimising :math:`J = \int_0^\infty x^T Q x + u^T R u \,dt` (eq. 10) is
:math:`u = -K x` with :math:`K = R^{-1} B^T X` and :math:`X` the stabilising solution of the
Riccati equation (eq. 11)

.. math::

    A^T X + X A - X B R^{-1} B^T X + Q = 0 .

The default weights follow Bryson's rule (eq. 12), :math:`\sqrt{Q_i} = 1/\max(x_i)`,
:math:`\sqrt{R_i} = 1/\max(u_i)`, with the paper's values (eqs. 14–15): ``max(x) = 0.00316228``
m on the nodal displacements (Q = 1e5 there, 0 on rotations and velocities) and
``max(u) = 100`` V (R = 1e−4·I). The plant is badly scaled (‖A‖ ≈ 1e12), so the Riccati
equation is solved on a symplectically balanced Hamiltonian (:mod:`smartbeam_rs._riccati`).

The observers that estimate the state for it are in :mod:`smartbeam_rs.observers`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._riccati import hidden_modes, solve_care
from ._validate import format_values, plant_matrices, positive_number, real_matrix, symmetric_matrix
from .controller import Controller
from .errors import InputError, NumericalError

#: Bryson's-rule maxima used by the paper (eqs. 14–15): displacement (m) and voltage (V).
PAPER_MAX_DISPLACEMENT = 0.00316228
PAPER_MAX_VOLTAGE = 100.0


@dataclass(frozen=True, eq=False)
class LQRDesign:
    """Result of :func:`lqr_design`.

    Attributes
    ----------
    gain : ndarray, shape (m, n)
        State-feedback gain, ``u = −gain · x`` (the only textbook minus sign in the package).
    Q, R : ndarray
        The state and input weights used.
    riccati : ndarray, shape (n, n)
        Stabilising solution ``X`` of ``AᵀX + XA − XBR⁻¹BᵀX + Q = 0``.
    closed_loop_poles : ndarray
        Eigenvalues of ``A − B · gain``.
    residual : float
        Relative Riccati residual in the caller's coordinates (Frobenius norms).
    """

    gain: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    riccati: np.ndarray
    closed_loop_poles: np.ndarray
    residual: float

    @property
    def n_states(self) -> int:
        """Number of plant states."""
        return self.gain.shape[1]

    @property
    def nu(self) -> int:
        """Number of control inputs."""
        return self.gain.shape[0]

    def controller(self, name: str = "LQR state feedback") -> Controller:
        """The full-state feedback as a static :class:`Controller` ``u = (−gain) x``."""
        return Controller.static(-self.gain, name)


def bryson_weights(
    plant, max_displacement: float = PAPER_MAX_DISPLACEMENT, max_voltage: float = PAPER_MAX_VOLTAGE
) -> tuple[np.ndarray, np.ndarray]:
    r"""Bryson's-rule weights (eq. 12) on the nodal displacements and the voltages.

    :math:`Q = D^T D / \max(x)^2` with :math:`D` the plant's displacement map (its
    measured outputs ``C`` if it has none): for the nodal plant this is ``1/max(x)²`` on
    each displacement state and 0 elsewhere (eq. 15); :math:`R = I / \max(u)^2` (eq. 14).

    Parameters
    ----------
    plant : Plant
    max_displacement : float
        Largest acceptable nodal displacement (m). Default: the paper's 0.00316228.
    max_voltage : float
        Largest acceptable actuator voltage (V). Default: the paper's 100.

    Returns
    -------
    Q, R : ndarray

    Examples
    --------
    >>> import smartbeam_rs as sb
    >>> Q, R = sb.bryson_weights(sb.Beam.paper().assemble().plant())
    >>> round(float(Q[0, 0])), float(R[0, 0])
    (100000, 0.0001)
    """
    A, B, _ = plant_matrices(plant)
    x_max = positive_number("max_displacement", max_displacement)
    u_max = positive_number("max_voltage", max_voltage)
    D = getattr(plant, "displacement_map", None)
    if D is None or np.shape(D)[0] == 0:
        D = real_matrix("plant.C", getattr(plant, "C", None), (None, A.shape[0]))
    D = real_matrix("plant.displacement_map", D, (None, A.shape[0]))
    return D.T @ D / x_max**2, np.eye(B.shape[1]) / u_max**2


def lqr_design(plant, Q=None, R=None) -> LQRDesign:
    r"""Continuous-time LQR gain by the stabilising Riccati solution (eqs. 9–11).

    Parameters
    ----------
    plant : Plant
        Any object with ``A`` and ``B`` (and ``displacement_map`` or ``C`` for the
        default ``Q``), e.g. a :class:`~smartbeam_rs.Plant` or ``control.StateSpace``.
    Q : ndarray, shape (n, n), optional
        Symmetric positive semidefinite state weight. Default: Bryson's rule
        (:func:`bryson_weights`), 1e5 on the displacements.
    R : ndarray, shape (m, m), optional
        Symmetric positive definite input weight. Default: 1e−4·I.

    Returns
    -------
    LQRDesign
        ``gain`` with ``u = −gain · x``, the weights, the Riccati solution, the
        closed-loop poles and the relative residual.

    Raises
    ------
    InputError
        Wrong shapes, non-symmetric or indefinite weights, ``(A, B)`` not stabilisable,
        or an imaginary-axis mode of ``A`` that ``Q`` does not see.
    NumericalError
        The Riccati equation could not be solved accurately.

    Examples
    --------
    >>> import smartbeam_rs as sb
    >>> lq = sb.lqr_design(sb.Beam.paper().assemble().plant())
    >>> lq.gain.shape, bool(lq.closed_loop_poles.real.max() < 0)
    ((4, 16), True)
    """
    A, B, _ = plant_matrices(plant)
    n, m = B.shape
    if Q is None or R is None:
        Q0, R0 = bryson_weights(plant)
        Q = Q0 if Q is None else Q
        R = R0 if R is None else R
    Q = symmetric_matrix("Q", Q, n, definite=False)
    R = symmetric_matrix("R", R, m, definite=True)
    bad = hidden_modes(A, B, region="unstable")
    if bad.size:
        raise InputError(
            f"plant: (A, B) is not stabilisable: the mode(s) at {format_values(bad)} are unstable or "
            "undamped and the actuators cannot reach them"
        )
    unseen = hidden_modes(A.T, Q, region="unstable")
    if unseen.size:
        raise InputError(
            f"Q: the unstable or undamped mode(s) at {format_values(unseen)} are not weighted by Q "
            "(not detectable); there is no stabilising LQR gain"
        )
    G = B @ np.linalg.solve(R, B.T)
    sol = solve_care(A, G, Q, what="LQR Riccati equation")
    gain = np.linalg.solve(R, B.T @ sol.X)
    poles = np.linalg.eigvals(A - B @ gain)
    if poles.size and np.max(poles.real) >= 0:
        raise NumericalError("LQR: the computed gain does not stabilise the plant")
    return LQRDesign(
        gain=gain, Q=Q, R=R, riccati=sol.X, closed_loop_poles=poles, residual=sol.residual_original
    )
