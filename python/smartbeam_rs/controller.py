r"""Linear controllers, in the LFT sign convention.

A controller maps measurements to actuator voltages with no implicit minus sign,

.. math::

    \dot x_K = A_K x_K + B_K y, \qquad u = C_K x_K + D_K y,

so a static gain is the order-0 case :math:`u = D_K y`. (Only the LQR state
feedback keeps the textbook :math:`u = -K_{lqr} x`.)
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

from ._validate import real_matrix
from .errors import InputError


@dataclass(frozen=True, eq=False)
class Controller:
    """State-space controller ``u = K(s) y``.

    Parameters
    ----------
    A : ndarray, shape (k, k)
    B : ndarray, shape (k, ny)
    C : ndarray, shape (nu, k)
    D : ndarray, shape (nu, ny)
    name : str
        Label used in reports and plots.

    Raises
    ------
    InputError
        Inconsistent shapes or non-finite entries.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    name: str = "controller"

    def __post_init__(self):
        D = real_matrix("D", self.D)
        nu, ny = D.shape
        A = real_matrix("A", self.A)
        k = A.shape[0]
        if A.shape != (k, k):
            raise InputError(f"A: must be square, got shape {A.shape}")
        object.__setattr__(self, "A", A)
        object.__setattr__(self, "B", real_matrix("B", self.B, (k, ny)) if k else np.zeros((0, ny)))
        object.__setattr__(self, "C", real_matrix("C", self.C, (nu, k)) if k else np.zeros((nu, 0)))
        object.__setattr__(self, "D", D)

    @classmethod
    def static(cls, gain, name: str = "static gain") -> Controller:
        """The order-0 controller ``u = gain · y``."""
        D = real_matrix("gain", gain)
        return cls(np.zeros((0, 0)), np.zeros((0, D.shape[1])), np.zeros((D.shape[0], 0)), D, name)

    @classmethod
    def from_control(cls, sys: control.StateSpace, name: str = "controller") -> Controller:
        """Wrap a continuous-time ``control.StateSpace``."""
        if not isinstance(sys, control.StateSpace):
            raise InputError(f"sys: expected control.StateSpace, got {type(sys).__name__}")
        if sys.dt not in (0, None):
            raise InputError(f"sys: must be continuous-time, got dt={sys.dt}")
        return cls(sys.A, sys.B, sys.C, sys.D, name)

    @property
    def order(self) -> int:
        """Number of controller states."""
        return self.A.shape[0]

    @property
    def n_inputs(self) -> int:
        """Number of measurements it reads."""
        return self.D.shape[1]

    @property
    def n_outputs(self) -> int:
        """Number of voltages it drives."""
        return self.D.shape[0]

    def to_control(self) -> control.StateSpace:
        """The controller as a ``control.StateSpace``."""
        if self.order == 0:
            return control.ss([], [], [], self.D)
        return control.ss(self.A, self.B, self.C, self.D)

    def __repr__(self) -> str:
        return (
            f"Controller(name={self.name!r}, order={self.order}, "
            f"n_inputs={self.n_inputs}, n_outputs={self.n_outputs})"
        )


def as_controller(value, name: str = "controller") -> Controller:
    """Coerce ``value`` to a :class:`Controller`.

    Accepts a :class:`Controller`, a ``control.StateSpace``, an ``(A, B, C, D)``
    tuple, or a 2-D array taken as a static gain ``u = value · y``.
    """
    if isinstance(value, Controller):
        return value
    if isinstance(value, control.StateSpace):
        return Controller.from_control(value, name)
    if isinstance(value, tuple) and len(value) == 4:
        return Controller(*value, name=name)
    if hasattr(value, "controller") and isinstance(value.controller, (Controller, control.StateSpace)):
        return as_controller(value.controller, name)
    try:
        return Controller.static(value, name)
    except InputError:
        raise InputError(
            f"{name}: expected a Controller, control.StateSpace, (A, B, C, D) or a static gain "
            f"matrix, got {type(value).__name__}"
        ) from None
