r"""State observers for the LQR loop (paper §4, §6): reduced-order (Luenberger/Gopinath) and Kalman.

**Reduced-order observer.** With :math:`p` independent measurements :math:`y = Cx`, pick
:math:`N` so that :math:`T = [C; N]` is invertible and write :math:`[y; w] = T x`. In these
coordinates :math:`\dot y = \bar A_{11} y + \bar A_{12} w + \bar B_1 u`,
:math:`\dot w = \bar A_{21} y + \bar A_{22} w + \bar B_2 u`, and the Gopinath observer of
order :math:`n - p`

.. math::

    \dot v = F v + (F L + \bar A_{21} - L \bar A_{11})\, y + (\bar B_2 - L \bar B_1)\, u,
    \qquad \hat w = v + L y, \qquad F = \bar A_{22} - L \bar A_{12},

has estimation error :math:`e = w - \hat w` with :math:`\dot e = F e` (without
disturbances). The gain :math:`L` places the eigenvalues of :math:`F` by robust
eigenstructure assignment on the balanced model: Kautsky–Nichols–Van Dooren
(``scipy.signal.place_poles``, ``KNV0``) for real poles, its Tits–Yang extension (``YT``)
when there are complex ones (scipy's KNV0 takes real poles only). By default the poles
are the plant's, twice as fast (the paper's rule):
twice the natural frequency, with the damping ratio raised to at least 0.5 so that the
estimation error dies out within a few periods instead of ringing like the 1 %-damped beam.

**Kalman filter (LQE).** The full-order alternative: :math:`\dot{\hat x} = A\hat x + Bu +
L(y - C\hat x)` with :math:`L = P C^T V^{-1}` and :math:`AP + PA^T - PC^TV^{-1}CP + GWG^T
= 0`, for disturbance intensity :math:`W` and measurement-noise intensity :math:`V`.

**Compensator.** Both observers are written :math:`\dot x_o = A_o x_o + B_y y + B_u u`,
:math:`\hat x = C_o x_o + D_o y`; with :math:`u = -K\hat x` the observer-based controller in
the LFT convention :math:`u = C_K x_K + D_K y` is

.. math::

    A_K = A_o - B_u K C_o, \quad B_K = B_y - B_u K D_o, \quad C_K = -K C_o, \quad
    D_K = -K D_o .
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.optimize
import scipy.signal

from ._riccati import balancing_scaling, hidden_modes, solve_care
from ._validate import format_values, integer, plant_matrices, positive_number, real_matrix, symmetric_matrix
from .controller import Controller
from .errors import InputError, NumericalError
from .lqr import LQRDesign
from .noise import PAPER_NOISE_FLOOR

#: Sample time (s) over which white noise is held when converting variances to intensities.
NOISE_SAMPLE_TIME = 1e-4
#: Standard deviation (N) of the nodal load fluctuations assumed by the default Kalman filter.
NOMINAL_FORCE_STD = 0.1
#: Requested observer poles must be met to this relative accuracy.
PLACEMENT_TOL = 1e-6


@dataclass(frozen=True, eq=False)
class Observer:
    r"""A state estimator ``ẋ_o = A x_o + B_y y + B_u u``, ``x̂ = C x_o + D y``.

    Attributes
    ----------
    A, B_y, B_u, C, D : ndarray
        Observer matrices (its own states ``x_o``; ``x̂`` in the plant's coordinates).
    gain : ndarray
        Observer gain ``L`` (reduced-order: in the balanced coordinates of the
        construction; Kalman: ``ẋ̂ = … + L (y − C x̂)``).
    poles : ndarray
        Requested eigenvalues of the error dynamics (Kalman: the resulting ones).
    achieved_poles : ndarray
        Eigenvalues of ``A`` as computed.
    placement_error : float
        Largest relative distance between requested and achieved poles (0 for Kalman).
    kind : str
        ``"reduced-order"`` or ``"kalman"``.
    """

    A: np.ndarray
    B_y: np.ndarray
    B_u: np.ndarray
    C: np.ndarray
    D: np.ndarray
    gain: np.ndarray
    poles: np.ndarray
    achieved_poles: np.ndarray
    placement_error: float
    kind: str

    @property
    def order(self) -> int:
        """Number of observer states."""
        return self.A.shape[0]

    @property
    def n_states(self) -> int:
        """Number of plant states estimated."""
        return self.C.shape[0]

    def __repr__(self) -> str:
        return f"Observer(kind={self.kind!r}, order={self.order}, n_states={self.n_states})"


def default_observer_poles(plant, count: int, speed: float = 2.0, min_damping: float = 0.5) -> np.ndarray:
    r"""Observer poles "about twice as fast as the plant's" (the paper's rule, §6).

    The plant's poles are taken in order of increasing natural frequency
    :math:`\omega_i = |\lambda_i|` until ``count`` are chosen (a complex pair that does
    not fit becomes one real pole); each becomes
    :math:`\mathrm{speed}\cdot\omega_i\,(-\zeta_i \pm j\sqrt{1-\zeta_i^2})` with
    :math:`\zeta_i = \max(\zeta_{\text{plant},i}, \text{min\_damping})`.

    Why this rule is kept on the paper's beam, and how it copes with the sensor noise:
    ``docs/modelling.md`` §5.

    Parameters
    ----------
    plant : Plant
    count : int
        Number of poles (the observer order).
    speed : float
        Frequency multiplier (default 2).
    min_damping : float
        Smallest damping ratio of an observer pole, in (0, 1] (default 0.5).

    Returns
    -------
    ndarray, complex, shape (count,)
    """
    A, _, _ = plant_matrices(plant)
    count = integer("count", count, minimum=0)
    if count > A.shape[0]:
        raise InputError(f"count: at most the {A.shape[0]} plant poles, got {count}")
    speed = positive_number("speed", speed)
    zmin = positive_number("min_damping", min_damping)
    if zmin > 1:
        raise InputError(f"min_damping: must be in (0, 1], got {min_damping}")
    lam = np.linalg.eigvals(A)
    lam = lam[lam.imag >= 0]
    lam = lam[np.argsort(np.abs(lam), kind="stable")]
    poles: list[complex] = []
    for value in lam:
        if len(poles) >= count:
            break
        omega = max(abs(value), np.finfo(float).tiny)
        zeta = max(-value.real / omega, zmin)
        if value.imag > 0 and count - len(poles) >= 2 and zeta < 1:
            wd = speed * omega * np.sqrt(1.0 - zeta**2)
            poles += [complex(-speed * omega * zeta, wd), complex(-speed * omega * zeta, -wd)]
        else:
            poles.append(complex(-speed * omega, 0.0))
    return np.array(poles)


def reduced_order_observer(plant, poles=None) -> Observer:
    r"""Reduced-order (Luenberger/Gopinath) observer of order ``n − p`` (paper §4, §6).

    Parameters
    ----------
    plant : Plant
        Needs ``A``, ``B``, ``C``; ``C`` of full row rank ``p`` and ``(C, A)`` observable.
    poles : array_like, shape (n − p,), optional
        Eigenvalues of the estimation-error dynamics (closed under conjugation, in the
        open left half plane, each repeated at most ``p`` times). Default:
        :func:`default_observer_poles` (twice as fast as the plant).

    Returns
    -------
    Observer
        ``kind="reduced-order"``, order ``n − p`` (12 for the paper's plant).

    Raises
    ------
    InputError
        ``C`` rank deficient, ``(C, A)`` unobservable, or bad ``poles`` (count,
        conjugate symmetry, right-half-plane values, multiplicity above ``p``).
    NumericalError
        The placement misses the requested poles by more than :data:`PLACEMENT_TOL`.

    Examples
    --------
    >>> import smartbeam_rs as sb
    >>> obs = sb.reduced_order_observer(sb.Beam.paper().assemble().plant())
    >>> obs.order
    12
    """
    A, B, C = plant_matrices(plant, need_c=True)
    n, p = A.shape[0], C.shape[0]
    if p == 0 or np.linalg.matrix_rank(C) < p:
        raise InputError(f"plant: C must have full row rank to build a reduced observer, got {C.shape}")
    if p >= n:
        raise InputError(f"plant: {p} measurements of {n} states leave nothing to observe")
    unseen = hidden_modes(A.T, C.T, region="all")
    if unseen.size:
        raise InputError(
            f"plant: (C, A) is not observable: mode(s) at {format_values(unseen)} are invisible in y"
        )
    order = n - p
    if poles is None:
        poles = default_observer_poles(plant, order)
    else:
        poles = _poles("poles", poles, order, p)

    # balance the states, normalise the measurements, complete C to a basis
    t = balancing_scaling(A)
    As = A * t[None, :] / t[:, None]
    Bs = B / t[:, None]
    Cs = C * t[None, :]
    r = np.linalg.norm(Cs, axis=1)
    Cn = Cs / r[:, None]
    N = scipy.linalg.null_space(Cn).T
    T = np.vstack([Cn, N])
    Tinv = np.linalg.inv(T)
    Ab = T @ As @ Tinv
    Bb = T @ Bs
    A11, A12, A21, A22 = Ab[:p, :p], Ab[:p, p:], Ab[p:, :p], Ab[p:, p:]
    B1, B2 = Bb[:p], Bb[p:]
    # KNV0 in scipy takes real poles only; Tits–Yang is its extension to complex ones
    method = "KNV0" if np.all(poles.imag == 0) else "YT"
    try:
        placed = scipy.signal.place_poles(A22.T, A12.T, poles, method=method, maxiter=100)
    except ValueError as exc:
        raise InputError(f"poles: cannot be placed ({exc})") from None
    L = placed.gain_matrix.T
    F = A22 - L @ A12
    achieved = np.linalg.eigvals(F)
    error = _pole_mismatch(poles, achieved)
    if error > PLACEMENT_TOL:
        raise NumericalError(
            f"reduced_order_observer: the robust placement missed the requested poles "
            f"(relative error {error:.2e} > {PLACEMENT_TOL:.0e}); choose better separated poles"
        )
    x_of = t[:, None] * Tinv  # x = diag(t) T⁻¹ [y_n; w]
    y_n = np.diag(1.0 / r)  # y_n = y / r
    return Observer(
        A=F,
        B_y=(F @ L + A21 - L @ A11) @ y_n,
        B_u=B2 - L @ B1,
        C=x_of[:, p:],
        D=(x_of[:, :p] + x_of[:, p:] @ L) @ y_n,
        gain=L,
        poles=np.asarray(poles),
        achieved_poles=achieved,
        placement_error=error,
        kind="reduced-order",
    )


def paper_noise_intensities(plant) -> tuple[np.ndarray, np.ndarray]:
    r"""Default Kalman-filter intensities ``(W, V)`` from the noise levels of §5.

    Measurement noise: the floor of :meth:`~smartbeam_rs.Noise.paper`, uniform on
    :math:`\pm a = \pm 5\cdot10^{-7}` m (variance :math:`a^2/3`; ``docs/modelling.md`` §4
    argues this reading of §5), white over a hold of :data:`NOISE_SAMPLE_TIME`, so
    :math:`V = (a^2/3)\,\Delta t\, I`. Disturbance: nodal load fluctuations of
    :data:`NOMINAL_FORCE_STD` (0.1 N, about a third of the mean wind force on a node of the
    paper's beam) on every disturbance channel, :math:`W = \sigma_d^2 \Delta t\, I`. Only the
    ratio of the two shapes the filter.
    """
    A, _, C = plant_matrices(plant, need_c=True)
    G = _disturbance_matrix(plant, A.shape[0])
    dt = NOISE_SAMPLE_TIME
    W = NOMINAL_FORCE_STD**2 * dt * np.eye(G.shape[1])
    V = PAPER_NOISE_FLOOR**2 / 3.0 * dt * np.eye(C.shape[0])
    return W, V


def kalman_observer(plant, process_noise=None, measurement_noise=None) -> Observer:
    r"""Full-order Kalman filter (LQE), the estimator the paper wished it had (§6.1).

    Parameters
    ----------
    plant : Plant
        Needs ``A``, ``B``, ``C`` and the disturbance input ``G``.
    process_noise : ndarray, shape (q, q), optional
        Intensity ``W`` of the white disturbance ``d`` (symmetric PSD).
    measurement_noise : ndarray, shape (p, p), optional
        Intensity ``V`` of the white measurement noise (symmetric PD).
        Defaults: :func:`paper_noise_intensities`.

    Returns
    -------
    Observer
        ``kind="kalman"``, order ``n``; ``gain`` is ``L = P Cᵀ V⁻¹``.

    Raises
    ------
    InputError
        Bad shapes or weights, ``(C, A)`` not detectable, or an undamped mode the
        disturbance does not excite.
    NumericalError
        The filter Riccati equation could not be solved accurately.
    """
    A, B, C = plant_matrices(plant, need_c=True)
    n, p = A.shape[0], C.shape[0]
    G = _disturbance_matrix(plant, n)
    W0, V0 = paper_noise_intensities(plant)
    W = (
        W0
        if process_noise is None
        else symmetric_matrix("process_noise", process_noise, G.shape[1], definite=False)
    )
    V = (
        V0
        if measurement_noise is None
        else symmetric_matrix("measurement_noise", measurement_noise, p, definite=True)
    )
    bad = hidden_modes(A.T, C.T, region="unstable")
    if bad.size:
        raise InputError(
            f"plant: (C, A) is not detectable: mode(s) at {format_values(bad)} are invisible in y"
        )
    GW = G @ W @ G.T
    unexcited = hidden_modes(A, GW, region="unstable")
    if unexcited.size:
        raise InputError(
            f"process_noise: the undamped mode(s) at {format_values(unexcited)} receive no process noise; "
            "no stabilising Kalman gain"
        )
    sol = solve_care(A.T, C.T @ np.linalg.solve(V, C), GW, what="Kalman filter Riccati equation")
    L = sol.X @ C.T @ np.linalg.inv(V)
    F = A - L @ C
    achieved = np.linalg.eigvals(F)
    return Observer(
        A=F,
        B_y=L,
        B_u=B.copy(),
        C=np.eye(n),
        D=np.zeros((n, p)),
        gain=L,
        poles=achieved,
        achieved_poles=achieved,
        placement_error=0.0,
        kind="kalman",
    )


def observer_controller(lq: LQRDesign, obs: Observer, name: str = "LQR + observer") -> Controller:
    r"""The observer-based compensator ``u = −K x̂`` as a :class:`Controller` (LFT convention).

    Parameters
    ----------
    lq : LQRDesign
    obs : Observer
        From :func:`reduced_order_observer` or :func:`kalman_observer` for the same plant.
    name : str

    Returns
    -------
    Controller
        :math:`A_K = A_o - B_u K C_o`, :math:`B_K = B_y - B_u K D_o`, :math:`C_K = -K C_o`,
        :math:`D_K = -K D_o` (the minus sign of ``u = −K x̂`` is inside).

    Raises
    ------
    InputError
        The two were designed for plants of different sizes.
    """
    if not isinstance(lq, LQRDesign):
        raise InputError(f"lq: expected an LQRDesign, got {type(lq).__name__}")
    if not isinstance(obs, Observer):
        raise InputError(f"obs: expected an Observer, got {type(obs).__name__}")
    if obs.n_states != lq.n_states or obs.B_u.shape[1] != lq.nu:
        raise InputError(
            f"obs: estimates {obs.n_states} states for {obs.B_u.shape[1]} inputs, but the LQR gain "
            f"is for {lq.n_states} states and {lq.nu} inputs"
        )
    K = lq.gain
    return Controller(
        A=obs.A - obs.B_u @ K @ obs.C,
        B=obs.B_y - obs.B_u @ K @ obs.D,
        C=-K @ obs.C,
        D=-K @ obs.D,
        name=name,
    )


def _disturbance_matrix(plant, n: int) -> np.ndarray:
    G = getattr(plant, "G", None)
    if G is None:
        raise InputError(f"plant: needs a disturbance input matrix G, got {type(plant).__name__}")
    return real_matrix("plant.G", G, (n, None))


def _poles(name: str, value, count: int, max_multiplicity: int) -> np.ndarray:
    try:
        poles = np.atleast_1d(np.asarray(value, dtype=complex))
    except (TypeError, ValueError):
        raise InputError(f"{name}: cannot be read as a vector of complex numbers") from None
    if poles.ndim != 1:
        raise InputError(f"{name}: must be 1-D, got shape {poles.shape}")
    if poles.size != count:
        raise InputError(f"{name}: expected {count} poles (the observer order), got {poles.size}")
    if not np.all(np.isfinite(poles)):
        raise InputError(f"{name}: contains NaN or infinite entries")
    if np.any(poles.real >= 0):
        raise InputError(
            f"{name}: must lie in the open left half plane, got {format_values(poles[poles.real >= 0])}"
        )
    if _pole_mismatch(poles, poles.conj()) > 1e-12:
        raise InputError(f"{name}: complex poles must come in conjugate pairs")
    scale = np.abs(poles)
    for value_ in poles:
        if np.sum(np.abs(poles - value_) <= 1e-12 * scale) > max_multiplicity:
            raise InputError(
                f"{name}: {value_} is repeated more than {max_multiplicity} times (the number "
                "of measurements); robust placement cannot assign it"
            )
    return poles


def _pole_mismatch(requested: np.ndarray, achieved: np.ndarray) -> float:
    """Largest relative distance after optimally matching two pole sets."""
    requested = np.asarray(requested, dtype=complex)
    achieved = np.asarray(achieved, dtype=complex)
    if requested.size == 0:
        return 0.0
    scale = np.maximum(np.abs(requested[:, None]), 1e-300)
    cost = np.abs(requested[:, None] - achieved[None, :]) / scale
    rows, cols = scipy.optimize.linear_sum_assignment(cost)
    return float(cost[rows, cols].max())
