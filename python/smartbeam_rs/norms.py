r"""H∞ norms, peak frequencies, norm gradients and batched frequency responses.

For a continuous-time model :math:`G(s) = C (sI - A)^{-1} B + D`,

.. math::

    \|G\|_\infty = \sup_{\omega \ge 0} \sigma_{\max}\bigl(G(j\omega)\bigr)
    \quad (= \infty \text{ if } A \text{ is not strictly stable}).

The Rust kernel (``smartbeam_rs._core``) uses the level-set method of Boyd–Balakrishnan /
Bruinsma–Steinbuch on the Hamiltonian

.. math::

    H(\gamma) = \begin{bmatrix} A + B R^{-1} D^T C & \gamma B R^{-1} B^T \\
    -\gamma^{-1} C^T (I + D R^{-1} D^T) C & -(A + B R^{-1} D^T C)^T \end{bmatrix},
    \qquad R = \gamma^2 I - D^T D,

which has imaginary-axis eigenvalues iff :math:`\gamma < \|G\|_\infty`, or plain bisection
on the same test. Models are balanced internally (diagonal similarity), so badly scaled
structural models (:math:`\|A\| \approx 10^{12}`) are handled. Frequency responses use one
Hessenberg reduction of :math:`A` for all frequencies.

The gradient of :math:`\sigma_{\max}(G(j\omega))` at the peak, with :math:`Z = j\omega I - A`
and :math:`u, v` the top singular vectors of :math:`G(j\omega)`:

.. math::

    \partial_A = \mathrm{Re}\bigl((CZ^{-1})^H u v^H (Z^{-1}B)^H\bigr),\;
    \partial_B = \mathrm{Re}\bigl((CZ^{-1})^H u v^H\bigr),\;
    \partial_C = \mathrm{Re}\bigl(u v^H (Z^{-1}B)^H\bigr),\;
    \partial_D = \mathrm{Re}(u v^H).

**Discrete-time models** (``dt > 0``: a ``control.StateSpace`` with a numeric ``dt``, a
discrete :class:`~smartbeam_rs.Controller`, or any model with the ``dt=`` argument):
:math:`G(z) = C (zI - A)^{-1} B + D` on the unit circle, :math:`z = e^{j\omega T}`,

.. math::

    \|G\|_\infty = \max_{0 \le \omega \le \pi/T} \sigma_{\max}\bigl(G(e^{j\omega T})\bigr)
    \quad (= \infty \text{ if } \rho(A) \ge 1),

with ω in rad/s up to the Nyquist frequency :math:`\pi/T`. The crossings of a level γ are
those of the continuous Hamiltonian of the Cayley transform
:math:`G((1 + s)/(1 - s))` (an exact map of the imaginary axis onto the unit circle,
:math:`\theta = 2\arctan\nu`; of :math:`G(-z)` when a pole is nearer :math:`z = -1` than
:math:`z = 1`), and every σ value is evaluated on the unit circle itself
(``rust/src/hinf/discrete.rs`` argues the choice). The gradient is the one above with
:math:`Z = e^{j\omega T} I - A`.
"""

from __future__ import annotations

import numbers
from collections.abc import Iterator
from dataclasses import dataclass

import control
import numpy as np

from . import _core
from ._validate import positive_number, real_array, real_matrix
from .errors import InputError

_METHODS = ("levelset", "bisection")


@dataclass(frozen=True)
class NormResult:
    """Result of :func:`hinf_norm`.

    Attributes
    ----------
    value : float
        :math:`\\|G\\|_\\infty` (``inf`` when ``A`` is not strictly stable).
    peak_frequency : float
        Frequency (rad/s) where :math:`\\sigma_{\\max}(G(j\\omega))` equals ``value``;
        ``inf`` when the supremum is at :math:`\\omega = \\infty`. For an unstable ``A``,
        :math:`|\\mathrm{Im}\\,\\lambda|` of its rightmost pole. For a discrete model
        :math:`\\theta/T` with :math:`\\theta \\in [0, \\pi]` the angle of the peak on the
        unit circle (of the largest pole for an unstable ``A``).
    iterations : int
        Number of Hamiltonian eigenvalue problems solved.
    stability : {"stable", "marginal", "unstable"}
        Where the poles of ``A`` lie, as far as their computed values can tell. A pole
        :math:`\\lambda` is on the stability boundary (``"marginal"``, ``value = inf``) when its
        distance :math:`\\mathrm{Re}\\,\\lambda` to the imaginary axis (discrete:
        :math:`|\\lambda| - 1`) is within :math:`\\tau(\\lambda) = 4\\varepsilon\\,
        \\|H\\|_F\\, \\kappa(\\lambda)`, four times the first-order bound on the error of the
        computed pole (LAPACK's ``dgeevx`` bound; :math:`H` the balanced Hessenberg form of ``A``,
        :math:`\\kappa(\\lambda) = \\|x\\|\\|y\\|/|y^H x|` its condition number from the right
        and left eigenvectors), so that a lossless system is marginal in every basis;
        ``"unstable"`` when a pole lies beyond the boundary by more than
        :math:`\\tau(\\lambda)`.
    """

    value: float
    peak_frequency: float
    iterations: int
    stability: str = "stable"


@dataclass(frozen=True, eq=False)
class NormGradient:
    """Gradient of :math:`\\sigma_{\\max}(G(j\\omega))` at ``peak_frequency``.

    Unpacks as ``dA, dB, dC, dD = hinf_norm_gradient(sys)``.

    Attributes
    ----------
    A, B, C, D : ndarray
        :math:`\\partial\\sigma/\\partial A` (n×n), ``∂/∂B`` (n×m), ``∂/∂C`` (p×n), ``∂/∂D`` (p×m).
    peak_frequency : float
        The frequency (rad/s) at which the gradient was taken.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    peak_frequency: float

    def __iter__(self) -> Iterator[np.ndarray]:
        return iter((self.A, self.B, self.C, self.D))


def _sample_time(sys, dt) -> float:
    """The sample time of ``sys`` (s): ``dt`` if given, else the model's own (a
    ``control.StateSpace`` or an object with a ``dt`` attribute, e.g. a discrete
    :class:`~smartbeam_rs.Controller`); 0 for a continuous model."""
    own = 0.0
    if isinstance(sys, control.StateSpace):
        if sys.dt is True:
            raise InputError("sys: a discrete-time model needs a numeric sample time, got dt=True")
        own = float(sys.dt or 0.0)
    elif not isinstance(sys, tuple | list):
        own = float(getattr(sys, "dt", 0.0) or 0.0)
    if dt is None:
        return own
    dt = positive_number("dt", dt)
    if own and own != dt:
        raise InputError(f"dt: {dt:g} s contradicts the model's own sample time {own:g} s")
    return dt


def state_space_matrices(sys) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Return ``(A, B, C, D)`` of a continuous-time model as validated float arrays.

    Parameters
    ----------
    sys : control.StateSpace, tuple (A, B, C, D), or object with ``A, B, C, D`` attributes
        The model (e.g. a :class:`smartbeam_rs.Controller`).

    Returns
    -------
    tuple of ndarray
        ``A`` (n×n), ``B`` (n×m), ``C`` (p×n), ``D`` (p×m).

    Raises
    ------
    InputError
        If ``sys`` is discrete-time or of another type, or a matrix is malformed; the
        message names the offending matrix (``sys.A`` …).
    """
    return _matrices(sys, copy=True, finite=True)


def _matrices(sys, *, copy: bool, finite: bool, discrete: bool = False):
    """:func:`state_space_matrices`; with ``copy=False`` float64 arrays are not copied,
    with ``finite=False`` their entries are not checked (see :func:`_kernel`), with
    ``discrete=True`` a discrete-time ``control.StateSpace`` is accepted too."""
    if isinstance(sys, control.StateSpace):
        if not discrete and sys.dt not in (0, None):
            raise InputError(f"sys: must be continuous-time, got dt={sys.dt}")
        mats = (sys.A, sys.B, sys.C, sys.D)
    elif isinstance(sys, tuple | list):
        if len(sys) != 4:
            raise InputError(f"sys: expected a tuple (A, B, C, D), got {len(sys)} items")
        mats = tuple(sys)
    elif all(hasattr(sys, name) for name in "ABCD"):
        mats = (sys.A, sys.B, sys.C, sys.D)
    else:
        raise InputError(f"sys: expected control.StateSpace or (A, B, C, D), got {type(sys).__name__}")
    A = real_matrix("sys.A", mats[0], copy=copy, finite=finite)
    n = A.shape[0]
    if A.shape[1] != n:
        raise InputError(f"sys.A: must be square, got shape {A.shape}")
    B = real_matrix("sys.B", mats[1], (n, None), copy=copy, finite=finite)
    C = real_matrix("sys.C", mats[2], (None, n), copy=copy, finite=finite)
    D = real_matrix("sys.D", mats[3], (C.shape[0], B.shape[1]), copy=copy, finite=finite)
    return A, B, C, D


def _kernel(sys, call):
    """``call()``, a Rust kernel on the unchecked matrices of ``sys``.

    The kernels reject non-finite entries themselves (naming ``a`` … ``d``); such a
    rejection is re-diagnosed by the full validation, whose message names ``sys.A`` …,
    so the common case pays for one finiteness pass instead of two.
    """
    try:
        return call()
    except InputError:
        _matrices(sys, copy=False, finite=True, discrete=True)
        raise


def _model(sys, dt):
    """``(A, B, C, D, T)`` of a continuous (``T = None``, as the kernels take it) or a
    discrete-time model (``T`` its sample time)."""
    T = _sample_time(sys, dt)
    A, B, C, D = _matrices(sys, copy=False, finite=False, discrete=True)
    return A, B, C, D, (T or None)


def hinf_norm(
    sys,
    tol: float = 1e-10,
    method: str = "levelset",
    warm_frequency: float | None = None,
    dt: float | None = None,
) -> NormResult:
    """H∞ norm of a continuous- or discrete-time model, with its peak frequency.

    Parameters
    ----------
    sys : control.StateSpace, tuple (A, B, C, D), or object with ``A, B, C, D``
        The model; ``D`` may be nonzero. A ``control.StateSpace`` with a numeric ``dt``
        or a discrete :class:`~smartbeam_rs.Controller` is discrete-time.
    tol : float, default 1e-10
        Relative tolerance: the true norm lies in ``[value, value·(1 + 2 tol)]``.
    method : {"levelset", "bisection"}
        Level-set iteration (fast, quadratic) or plain bisection on the Hamiltonian test.
    warm_frequency : float, optional
        A previous peak frequency (rad/s), to speed up repeated calls on slowly changing
        models (optimisation loops): the level-set search then samples σ_max at it, at 0
        and at the two pole frequencies next to it instead of at all the poles' (in
        continuous time those of the resonances, the complex poles with damping ratio below
        1/2; in discrete time every pole's); the Hamiltonian test certifies the result
        either way. Where the peak may jump to
        another resonance between calls, leave it out: a lower first bound costs more
        Hamiltonian tests than the pole frequencies it saves.
    dt : float, optional
        Sample time (s) of a discrete-time model given by its matrices; must agree with
        the model's own ``dt`` when it has one.

    Returns
    -------
    NormResult
        ``value``, ``peak_frequency`` (rad/s; for a discrete model ``θ/dt`` with
        ``θ ∈ [0, π]``), ``iterations`` and ``stability``; ``value = inf`` when ``A`` has an
        eigenvalue with nonnegative real part (discrete: on or outside the unit circle), to
        within the error bound of the computed eigenvalue (``stability = "marginal"``).

    Raises
    ------
    InputError
        For a malformed model or option (the message names it).
    NumericalError
        If an eigenvalue problem fails to converge.

    Examples
    --------
    >>> import smartbeam_rs as sb
    >>> r = sb.hinf_norm(([[-1.0]], [[1.0]], [[2.0]], [[0.0]]))
    >>> round(r.value, 12), r.peak_frequency
    (2.0, 0.0)

    A discrete lag ``1/(z + 0.5)`` peaks at the Nyquist frequency ``π/dt``:

    >>> r = sb.hinf_norm(([[-0.5]], [[1.0]], [[1.0]], [[0.0]]), dt=1e-3)
    >>> round(r.value, 12), round(r.peak_frequency, 6)
    (2.0, 3141.592654)
    """
    A, B, C, D, T = _model(sys, dt)
    tol = positive_number("tol", tol)
    if method not in _METHODS:
        raise InputError(f"method: must be one of {_METHODS}, got {method!r}")
    if warm_frequency is not None:
        warm_frequency = positive_number("warm_frequency", warm_frequency, allow_zero=True)
    value, peak, iterations, stability = _kernel(
        sys, lambda: _core.hinf_norm(A, B, C, D, tol=tol, method=method, warm_frequency=warm_frequency, dt=T)
    )
    return NormResult(value=value, peak_frequency=peak, iterations=iterations, stability=stability)


def hinf_norm_gradient(sys, peak_frequency: float | None = None, dt: float | None = None) -> NormGradient:
    """Gradient of the H∞ norm with respect to ``A, B, C, D``.

    The gradient of :math:`\\sigma_{\\max}(G(j\\omega))` (discrete:
    :math:`\\sigma_{\\max}(G(e^{j\\omega T}))`) at ``ω = peak_frequency``: where the
    peak is unique and its singular value simple, this is the gradient of
    :math:`\\|G\\|_\\infty` (the formulas are in the module docstring).

    Parameters
    ----------
    sys : control.StateSpace, tuple (A, B, C, D), or object with ``A, B, C, D``
        The model (discrete-time as in :func:`hinf_norm`).
    peak_frequency : float, optional
        Where to differentiate (rad/s, ``inf`` allowed for a continuous model); by
        default the peak found by :func:`hinf_norm` with ``tol=1e-13``.
    dt : float, optional
        Sample time (s) of a discrete-time model given by its matrices.

    Returns
    -------
    NormGradient
        ``A, B, C, D`` partial derivatives (unpackable as a 4-tuple) and the frequency.

    Raises
    ------
    InputError
        For a malformed model or frequency, or an unstable model without an explicit
        ``peak_frequency``.

    Examples
    --------
    >>> import smartbeam_rs as sb
    >>> dA, dB, dC, dD = sb.hinf_norm_gradient(([[-1.0]], [[1.0]], [[2.0]], [[0.0]]))
    >>> float(dC[0, 0])   # ‖G‖∞ = |c b / a| = c at ω = 0
    1.0
    """
    A, B, C, D, T = _model(sys, dt)
    if peak_frequency is None:
        # The gradient is that of σ_max at a stationary point: locate it tightly (the
        # default tolerance polishes the peak only as far as the norm's value needs).
        result = hinf_norm((A, B, C, D), tol=1e-13, dt=T)
        if not np.isfinite(result.value):
            raise InputError("sys: the model is unstable, its H∞ norm has no gradient")
        peak_frequency = result.peak_frequency
    else:
        if isinstance(peak_frequency, bool) or not isinstance(peak_frequency, numbers.Real):
            raise InputError(f"peak_frequency: must be a real number, got {peak_frequency!r}")
        peak_frequency = float(peak_frequency)
        if np.isnan(peak_frequency) or peak_frequency < 0:
            raise InputError(f"peak_frequency: must be >= 0 (inf allowed), got {peak_frequency}")
    dA, dB, dC, dD = _kernel(sys, lambda: _core.hinf_gradient(A, B, C, D, peak_frequency, dt=T))
    return NormGradient(A=dA, B=dB, C=dC, D=dD, peak_frequency=peak_frequency)


def _omega(omega) -> np.ndarray:
    w = np.atleast_1d(real_array("omega", omega, what="vector of real frequencies"))
    if w.ndim != 1:
        raise InputError(f"omega: must be 1-D, got shape {w.shape}")
    if np.any(np.isnan(w)) or np.any(w < 0):
        raise InputError("omega: frequencies must be >= 0 (rad/s; inf allowed)")
    return np.ascontiguousarray(w)


def frequency_response(sys, omega, dt: float | None = None) -> np.ndarray:
    """Frequency response :math:`G(j\\omega_k)` (discrete: :math:`G(e^{j\\omega_k T})`) at many frequencies.

    Parameters
    ----------
    sys : control.StateSpace, tuple (A, B, C, D), or object with ``A, B, C, D``
        The model (discrete-time as in :func:`hinf_norm`).
    omega : array_like, shape (k,)
        Frequencies in rad/s (``>= 0``; ``inf`` gives ``D`` for a continuous model).
    dt : float, optional
        Sample time (s) of a discrete-time model given by its matrices.

    Returns
    -------
    ndarray of complex, shape (k, p, m)

    Raises
    ------
    InputError
        For a malformed model or frequency vector.
    NumericalError
        If some :math:`j\\omega_k` is an eigenvalue of ``A``.

    Examples
    --------
    >>> import smartbeam_rs as sb
    >>> sb.frequency_response(([[-1.0]], [[1.0]], [[1.0]], [[0.0]]), [1.0])[0, 0, 0]
    np.complex128(0.5-0.5j)
    """
    A, B, C, D, T = _model(sys, dt)
    w = _omega(omega)
    return _kernel(sys, lambda: _core.frequency_response(A, B, C, D, w, dt=T))


def sigma(sys, omega, dt: float | None = None) -> np.ndarray:
    """Largest singular value :math:`\\sigma_{\\max}(G(j\\omega_k))` at many frequencies
    (discrete: of :math:`G(e^{j\\omega_k T})`).

    Parameters
    ----------
    sys : control.StateSpace, tuple (A, B, C, D), or object with ``A, B, C, D``
        The model (discrete-time as in :func:`hinf_norm`).
    omega : array_like, shape (k,)
        Frequencies in rad/s (``>= 0``; ``inf`` gives :math:`\\sigma_{\\max}(D)` for a
        continuous model).
    dt : float, optional
        Sample time (s) of a discrete-time model given by its matrices.

    Returns
    -------
    ndarray, shape (k,)

    Raises
    ------
    InputError
        For a malformed model or frequency vector.

    Examples
    --------
    >>> import smartbeam_rs as sb
    >>> float(sb.sigma(([[-1.0]], [[1.0]], [[1.0]], [[0.0]]), [0.0])[0])
    1.0
    """
    A, B, C, D, T = _model(sys, dt)
    w = _omega(omega)
    return _kernel(sys, lambda: _core.sigma_max(A, B, C, D, w, dt=T))


__all__ = [
    "NormGradient",
    "NormResult",
    "frequency_response",
    "hinf_norm",
    "hinf_norm_gradient",
    "sigma",
    "state_space_matrices",
]
