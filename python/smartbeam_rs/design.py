r"""The result of an H∞ synthesis and its certificate.

Every design function (:func:`~smartbeam_rs.hinfsyn`, :func:`~smartbeam_rs.hifoo`)
returns a :class:`HinfDesign` whose closed-loop norm was **recomputed independently** of
the synthesis: the loop :math:`F_l(P, K)` is rebuilt in the caller's coordinates
(:func:`~smartbeam_rs.lft_matrices`) and its norm taken by
:func:`~smartbeam_rs.hinf_norm`. A design is certified when the loop is stable and

.. math:: \|F_l(P, K)\|_\infty \le \gamma\,(1 + \mathrm{CERTIFY\_TOL}),

otherwise the design function raises :class:`~smartbeam_rs.NumericalError`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .controller import Controller

#: A certified design may exceed its γ by this relative margin at most.
CERTIFY_TOL = 1e-3


@dataclass(frozen=True, eq=False)
class HinfDesign:
    r"""An H∞ controller with its certified closed-loop norm.

    Attributes
    ----------
    controller : Controller
        ``u = K(s) y`` (LFT convention, no implicit minus sign);
        ``controller.to_control()`` for a ``control.StateSpace``.
    gamma : float
        The level the design certifies, :math:`\|F_l(P, K)\|_\infty \le
        \gamma(1 + \mathrm{CERTIFY\_TOL})`: for :func:`~smartbeam_rs.hinfsyn` the γ of the
        final Riccati solution, for :func:`~smartbeam_rs.hifoo` the objective the optimiser
        reached.
    closed_loop_norm : float
        ``‖F_l(P, K)‖∞`` recomputed independently of the synthesis with
        :func:`smartbeam_rs.hinf_norm` (:func:`closed_loop_norm`).
    order : int
        Number of controller states.
    history : tuple of (float, bool)
        The performance levels the synthesis visited, in order, each with whether a
        stabilising controller achieved it: the γ tried by the γ-iteration and their
        feasibility (:func:`~smartbeam_rs.hinfsyn`), or the objective of each iterate of
        the winning start, ``False`` while it was the spectral abscissa of the
        stabilisation phase (:func:`~smartbeam_rs.hifoo`).
    design_time : float
        Wall-clock seconds spent designing.
    info : dict
        Method-specific extras (e.g. Riccati residuals, optimiser statistics).
    plant : GeneralizedPlant or None
        The plant the design was made on (its ``weights`` say how it was weighted); the
        first plant of a multi-model design.
    closed_loop_norms : tuple of float
        ``‖F_l(P_j, K)‖∞`` recomputed for every plant of a multi-model design
        (:func:`~smartbeam_rs.hifoo` on a family; :attr:`closed_loop_norm` is their maximum);
        ``(closed_loop_norm,)`` for a single plant.
    """

    controller: Controller
    gamma: float
    closed_loop_norm: float
    order: int
    history: tuple = ()
    design_time: float = 0.0
    info: dict = field(default_factory=dict)
    plant: object = None
    closed_loop_norms: tuple = ()

    def __post_init__(self):
        if not self.closed_loop_norms:
            object.__setattr__(self, "closed_loop_norms", (self.closed_loop_norm,))
        object.__setattr__(self, "closed_loop_norms", tuple(float(v) for v in self.closed_loop_norms))

    def __repr__(self) -> str:
        return (
            f"HinfDesign(order={self.order}, gamma={self.gamma:.6g}, "
            f"closed_loop_norm={self.closed_loop_norm:.6g}, design_time={self.design_time:.3g}s)"
        )

    @property
    def controller_matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(A_K, B_K, C_K, D_K)`` as arrays."""
        K = self.controller
        return (np.asarray(K.A), np.asarray(K.B), np.asarray(K.C), np.asarray(K.D))


def closed_loop_norm(P, controller) -> float:
    """``‖F_l(P, K)‖∞`` recomputed with :func:`smartbeam_rs.hinf_norm` (``inf`` if unstable).

    Parameters
    ----------
    P : GeneralizedPlant
    controller : Controller, control.StateSpace, HinfDesign, (A, B, C, D) or gain matrix

    Returns
    -------
    float
    """
    from .norms import hinf_norm
    from .plant import lft_matrices

    return float(hinf_norm(lft_matrices(P, controller)).value)


def certifies(norm: float, gamma: float, floor: float = 0.0) -> bool:
    """Whether a recomputed closed-loop ``norm`` certifies the level ``gamma``.

    ``floor`` is an absolute allowance for levels at rounding-error size (a closed loop
    whose optimum is 0 is computed as some 1e-17 either way); the caller derives it from
    the size of its data.
    """
    return math.isfinite(norm) and norm <= gamma * (1.0 + CERTIFY_TOL) + floor
