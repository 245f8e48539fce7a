r"""Linear controllers, in the LFT sign convention.

A controller maps measurements to actuator voltages with no implicit minus sign,

.. math::

    \dot x_K = A_K x_K + B_K y, \qquad u = C_K x_K + D_K y,

so a static gain is the order-0 case :math:`u = D_K y`. (Only the LQR state
feedback keeps the textbook :math:`u = -K_{lqr} x`.) A discrete-time controller
(``dt > 0``) runs :math:`x_{K,k+1} = A_K x_{K,k} + B_K y_k`, :math:`u_k = C_K x_{K,k} + D_K y_k`
once every ``dt`` seconds.

Every design function returns this one type (:class:`Controller`); ``to_control()``
gives a ``control.StateSpace`` for python-control, and the attributes ``A``, ``B``,
``C``, ``D``, ``nstates``, ``ninputs``, ``noutputs`` and ``dt`` read like one.

**Loop transformation.** A plant with a direct feedthrough :math:`y = \ldots + D_{22} u`
and a controller :math:`u = K y` form the same loop as the plant with :math:`D_{22} = 0`
and the controller :math:`v \mapsto u` of :math:`u = K(v + D_{22} u)`
(:func:`loop_transform` with ``F = D22``); ``F = −D22`` maps back.
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass

import control
import numpy as np

from ._validate import positive_number, real_matrix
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
    dt : float
        Sample time (s) of a discrete-time controller; 0 for a continuous one.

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
    dt: float = 0.0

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
        object.__setattr__(self, "dt", positive_number("dt", self.dt, allow_zero=True))

    @classmethod
    def static(cls, gain, name: str = "static gain", dt: float = 0.0) -> Controller:
        """The order-0 controller ``u = gain · y``."""
        D = real_matrix("gain", gain)
        return cls(np.zeros((0, 0)), np.zeros((0, D.shape[1])), np.zeros((D.shape[0], 0)), D, name, dt)

    @classmethod
    def from_control(cls, sys: control.StateSpace, name: str = "controller") -> Controller:
        """Wrap a ``control.StateSpace`` (continuous, or discrete with a numeric ``dt``)."""
        if not isinstance(sys, control.StateSpace):
            raise InputError(f"sys: expected control.StateSpace, got {type(sys).__name__}")
        if sys.dt is True:
            raise InputError("sys: a discrete-time system needs a numeric sample time, got dt=True")
        return cls(sys.A, sys.B, sys.C, sys.D, name, 0.0 if sys.dt is None else float(sys.dt))

    @property
    def order(self) -> int:
        """Number of controller states."""
        return self.A.shape[0]

    @property
    def ny(self) -> int:
        """Number of measurements it reads (the plant's ``ny``)."""
        return self.D.shape[1]

    @property
    def nu(self) -> int:
        """Number of inputs it drives (the plant's ``nu``)."""
        return self.D.shape[0]

    #: Aliases: the controller's inputs are the plant's measurements, its outputs the
    #: plant's control inputs.
    n_inputs = ny
    n_outputs = nu
    #: ``control.StateSpace``-style names.
    nstates = order
    ninputs = ny
    noutputs = nu

    @property
    def is_discrete(self) -> bool:
        """Whether it is a discrete-time controller (``dt > 0``)."""
        return self.dt > 0

    def to_control(self) -> control.StateSpace:
        """The controller as a ``control.StateSpace`` (with its ``dt``)."""
        if self.order == 0:
            return control.ss([], [], [], self.D, self.dt)
        return control.ss(self.A, self.B, self.C, self.D, self.dt)

    def to_dict(self) -> dict:
        """``{"name", "dt", "A", "B", "C", "D"}`` with nested lists (JSON-ready)."""
        return {
            "name": self.name,
            "dt": self.dt,
            **{key: getattr(self, key).tolist() for key in ("A", "B", "C", "D")},
        }

    @classmethod
    def from_dict(cls, data: dict) -> Controller:
        """The inverse of :meth:`to_dict` (missing ``name``/``dt``: defaults)."""
        if not isinstance(data, dict):
            raise InputError(f"data: expected a dict, got {type(data).__name__}")
        missing = [key for key in ("A", "B", "C", "D") if key not in data]
        if missing:
            raise InputError(f"data: missing {', '.join(missing)}")
        shapes = {key: np.asarray(data[key], dtype=float) for key in ("A", "B", "C", "D")}
        k = shapes["A"].size and shapes["A"].shape[0]
        nu, ny = np.atleast_2d(shapes["D"]).shape
        A = shapes["A"].reshape(k, k)
        B = shapes["B"].reshape(k, ny)
        C = shapes["C"].reshape(nu, k)
        return cls(
            A,
            B,
            C,
            shapes["D"].reshape(nu, ny),
            str(data.get("name", "controller")),
            float(data.get("dt", 0.0)),
        )

    def to_json(self, path=None) -> str:
        """The controller as JSON text (:meth:`to_dict`); also written to ``path`` if given."""
        import json

        text = json.dumps(self.to_dict(), indent=1)
        if path is not None:
            from .output import write_text_atomic

            write_text_atomic(path, text)
        return text

    @classmethod
    def from_json(cls, source) -> Controller:
        """A controller from :meth:`to_json` text or a path to such a file."""
        import json
        from pathlib import Path

        text = source
        if isinstance(source, Path) or (isinstance(source, str) and not source.lstrip().startswith("{")):
            try:
                text = Path(source).read_text(encoding="utf-8")
            except OSError as exc:
                raise InputError(f"source: cannot read {source} ({exc.strerror})") from None
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise InputError(f"source: not valid JSON ({exc})") from None
        return cls.from_dict(data)

    def to_mat(self, path) -> None:
        """Save for MATLAB: variables ``A``, ``B``, ``C``, ``D``, ``Ts`` (0 when continuous)
        and ``name``, so that ``K = ss(A, B, C, D, Ts)`` (or ``ss(A, B, C, D)``) rebuilds it."""
        import os
        import tempfile
        from pathlib import Path

        import scipy.io

        path = Path(path)
        handle, temporary = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".mat", dir=path.parent)
        os.close(handle)
        try:
            scipy.io.savemat(
                temporary,
                {"A": self.A, "B": self.B, "C": self.C, "D": self.D, "Ts": self.dt, "name": self.name},
            )
            os.replace(temporary, path)
        except BaseException:
            Path(temporary).unlink(missing_ok=True)
            raise

    def __repr__(self) -> str:
        timing = f", dt={self.dt:g}" if self.dt else ""
        return f"Controller(name={self.name!r}, order={self.order}, ny={self.ny}, nu={self.nu}{timing})"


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
        try:
            return Controller(*value, name=name)
        except InputError as exc:  # "A: …" → "controller.A: …"
            raise InputError(f"{name}.{exc}") from None
    if hasattr(value, "controller") and isinstance(value.controller, (Controller, control.StateSpace)):
        return as_controller(value.controller, name)
    if isinstance(value, np.ndarray | list | numbers.Number):
        # a static gain: its own errors (NaN entries, a complex gain, a 1-D array) say more
        return Controller.static(real_matrix(name, value), name)
    raise InputError(
        f"{name}: expected a Controller, control.StateSpace, (A, B, C, D) or a static gain "
        f"matrix, got {type(value).__name__}"
    )


def loop_transform(controller: Controller, F) -> Controller:
    r"""The controller :math:`v \mapsto u` of :math:`u = K(v + F u)` (see the module notes).

    With :math:`R = (I - D_K F)^{-1}`:
    :math:`A = A_K + B_K F R C_K`, :math:`B = B_K (I + F R D_K)`, :math:`C = R C_K`,
    :math:`D = R D_K`.

    Parameters
    ----------
    controller : Controller
    F : ndarray, shape (ny, nu)
        ``D22`` to remove it from the plant, ``−D22`` to put it back.

    Returns
    -------
    Controller

    Raises
    ------
    InputError
        ``F`` of the wrong shape, or the loop is ill-posed (:math:`I - D_K F` singular).
    """
    K = controller
    F = real_matrix("F", F, (K.ny, K.nu))
    loop = np.eye(K.nu) - K.D @ F
    if np.linalg.cond(loop) > 1e12:
        raise InputError("controller: the feedback loop is ill-posed (I - D_K D22 is singular)")
    R = np.linalg.inv(loop)
    A = K.A + K.B @ F @ R @ K.C
    B = K.B @ (np.eye(K.ny) + F @ R @ K.D)
    return Controller(A, B, R @ K.C, R @ K.D, name=K.name, dt=K.dt)
