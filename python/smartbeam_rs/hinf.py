r"""Full-order H∞ synthesis (paper §7): the shared result type :class:`HinfDesign`.

Every H∞ design — full order (:func:`hinfsyn`) or fixed order (``hifoo``) — returns a
:class:`HinfDesign` whose ``closed_loop_norm`` was recomputed independently from the
closed loop :math:`F_l(P, K)`, never copied from the synthesis.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import control
import numpy as np


@dataclass(frozen=True, eq=False)
class HinfDesign:
    """An H∞ controller with its certified closed-loop norm.

    Attributes
    ----------
    controller : control.StateSpace
        ``u = K(s) y`` (LFT convention, no implicit minus sign).
    gamma : float
        The performance level the design was made for (full order: the γ of the final
        Riccati solution; fixed order: the objective reached).
    closed_loop_norm : float
        ``‖F_l(P, K)‖∞`` recomputed with :func:`smartbeam_rs.hinf_norm` (``inf`` when the
        closed loop is unstable).
    order : int
        Number of controller states.
    history : tuple of (float, bool)
        The γ values tried and whether each was feasible (synthesis-specific; may be empty).
    design_time : float
        Wall-clock seconds spent designing.
    info : dict
        Method-specific extras (e.g. Riccati residuals, optimiser statistics).
    """

    controller: control.StateSpace
    gamma: float
    closed_loop_norm: float
    order: int
    history: tuple = ()
    design_time: float = 0.0
    info: dict = field(default_factory=dict)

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
