r"""The closed loop of the beam and a controller, seen from its loads and its sensor noise.

With the plant :math:`\dot x = A x + B u + G d`, measurements :math:`y = C x + n` and a
controller :math:`u = K(s)\,y` (LFT convention), the unweighted maps of Figures 11–14 are
the blocks of the lower LFT of

.. math::

    P_0:\quad w = [d; n] \mapsto z = [u; J x], \qquad y = C x + n,

where :math:`J` picks the nodal displacements. The weighted loop :math:`F_l(P, K)` of
:func:`smartbeam_rs.generalized_plant` comes with them when weights are given.
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

from .plant import GeneralizedPlant, lft
from .weights import Weights, generalized_plant


@dataclass(frozen=True, eq=False)
class ClosedLoopMaps:
    """The loop ``plant + controller`` seen from its inputs ``d``, ``n`` (Figures 11–14).

    Attributes
    ----------
    disturbance_to_error : control.StateSpace
        Nodal loads ``d`` → nodal displacements ``J x`` (Figure 12).
    noise_to_error : control.StateSpace
        Sensor noise ``n`` → displacements (Figure 13).
    disturbance_to_control : control.StateSpace
        Loads → voltages ``u`` (Figure 14).
    noise_to_control : control.StateSpace
        Sensor noise → voltages.
    open_loop_disturbance_to_error : control.StateSpace
        Loads → displacements without control, for comparison.
    weighted : control.StateSpace or None
        The weighted closed loop ``F_l(P, K)`` (Figure 11) when weights were given.
    """

    disturbance_to_error: control.StateSpace
    noise_to_error: control.StateSpace
    disturbance_to_control: control.StateSpace
    noise_to_control: control.StateSpace
    open_loop_disturbance_to_error: control.StateSpace
    weighted: control.StateSpace | None = None

    def maps(self) -> dict[str, control.StateSpace]:
        """Every map by name (``weighted`` only when present)."""
        names = (
            "disturbance_to_error",
            "noise_to_error",
            "disturbance_to_control",
            "noise_to_control",
            "open_loop_disturbance_to_error",
            "weighted",
        )
        return {k: getattr(self, k) for k in names if getattr(self, k) is not None}

    def sigma(self, omega) -> dict[str, np.ndarray]:
        """Largest singular value of every map at the frequencies ``omega`` (rad/s)."""
        from .norms import sigma

        return {name: np.asarray(sigma(sys, omega)) for name, sys in self.maps().items()}


def closed_loop_maps(plant, controller, weights: Weights | None = None) -> ClosedLoopMaps:
    r"""Unweighted closed-loop transfer maps of ``plant`` with ``u = K(s)(Cx + n)``.

    Parameters
    ----------
    plant : Plant
    controller : Controller, control.StateSpace, HinfDesign or static gain
        In the LFT convention ``u = K y``.
    weights : Weights, optional
        Also return the weighted closed loop of :func:`generalized_plant`.

    Returns
    -------
    ClosedLoopMaps

    Raises
    ------
    InputError
        The controller does not fit the plant.
    """
    from .controller import as_controller

    K = as_controller(controller)
    A, B, G, C = (np.asarray(getattr(plant, k), dtype=float) for k in ("A", "B", "G", "C"))
    J = getattr(plant, "displacement_map", None)
    J = C if J is None or np.shape(J)[0] == 0 else np.asarray(J, dtype=float)
    nq, nu, p, r = G.shape[1], B.shape[1], C.shape[0], J.shape[0]
    # w = [d; n], z = [u; J x], y = C x + n
    P0 = GeneralizedPlant.from_matrices(
        A,
        np.hstack([G, np.zeros((A.shape[0], p))]),
        B,
        np.vstack([np.zeros((nu, A.shape[0])), J]),
        C,
        np.zeros((nu + r, nq + p)),
        np.vstack([np.eye(nu), np.zeros((r, nu))]),
        np.hstack([np.zeros((p, nq)), np.eye(p)]),
    )
    cl = lft(P0, K)

    def part(rows, cols):
        return control.ss(cl.A, cl.B[:, cols], cl.C[rows], cl.D[rows][:, cols])

    u_rows, e_rows = slice(0, nu), slice(nu, nu + r)
    d_cols, n_cols = slice(0, nq), slice(nq, nq + p)
    weighted = None if weights is None else lft(generalized_plant(plant, weights), K)
    return ClosedLoopMaps(
        disturbance_to_error=part(e_rows, d_cols),
        noise_to_error=part(e_rows, n_cols),
        disturbance_to_control=part(u_rows, d_cols),
        noise_to_control=part(u_rows, n_cols),
        open_loop_disturbance_to_error=control.ss(A, G, J, np.zeros((r, nq))),
        weighted=weighted,
    )


def loop_matrix(plant, controller) -> np.ndarray:
    r"""State matrix of the loop ``plant + controller`` (no loads, no noise), states :math:`[x; x_K]`:

    .. math::

        \begin{bmatrix} A + B D_K C & B C_K \\ B_K C & A_K \end{bmatrix}.

    The loop is stable iff every eigenvalue has a negative real part.

    Raises
    ------
    InputError
        The controller does not fit the plant, or is discrete-time.
    """
    from .controller import as_controller
    from .errors import InputError

    K = as_controller(controller)
    if (K.nu, K.ny) != (plant.nu, plant.ny):
        raise InputError(
            f"controller: maps {K.ny} measurements to {K.nu} inputs, the plant has {plant.ny} and {plant.nu}"
        )
    if K.dt:
        raise InputError(f"controller: is discrete-time (dt = {K.dt:g} s); the plant is continuous")
    A, B, C = plant.A, plant.B, plant.C
    return np.block([[A + B @ K.D @ C, B @ K.C], [K.B @ C, K.A]])
