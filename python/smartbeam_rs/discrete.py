r"""Discrete-time controllers: sampling a continuous design for a DSP.

A controller :math:`\dot x = A x + B y,\ u = C x + D y` run every :math:`T = 1/f_s`
seconds becomes :math:`x_{k+1} = A_d x_k + B_d y_k,\ u_k = C_d x_k + D_d y_k`:

``"zoh"`` (zero-order hold: exact for inputs held over the sample)
    :math:`A_d = e^{AT}`, :math:`B_d = \int_0^T e^{As}ds\,B`, :math:`C_d = C`,
    :math:`D_d = D`, from the exponential of :math:`T\,[[A, B], [0, 0]]`
    (``scipy.linalg.expm``, as ``scipy.signal.cont2discrete`` does).
``"tustin"`` (bilinear, :math:`s = \frac{2}{T}\frac{z - 1}{z + 1}`)
    with :math:`M = I - \tfrac{T}{2}A`: :math:`A_d = M^{-1}(I + \tfrac{T}{2}A)`,
    :math:`B_d = M^{-1}B\,T`, :math:`C_d = C M^{-1}`, :math:`D_d = D + \tfrac12 C B_d`
    (the realisation of ``scipy.signal.cont2discrete``). With ``prewarp`` =
    :math:`\omega_p` the transform is exact at :math:`\omega_p`: :math:`T` is replaced by
    :math:`T_w = \frac{2}{\omega_p}\tan\frac{\omega_p T}{2}` in these formulas, i.e.
    :math:`s = \frac{\omega_p}{\tan(\omega_p T/2)}\frac{z-1}{z+1}`.
``"matched"`` (pole–zero matching, Franklin–Powell–Workman)
    every pole and finite zero :math:`p` of each channel :math:`K_{ij}(s)` goes to
    :math:`e^{pT}`, the zeros at infinity to :math:`z = -1`, and the gain is matched at
    :math:`s = 0` (at :math:`s = j\pi/(4T)` when a channel has a pole at the origin). Pole–zero
    matching is defined channel by channel (as in MATLAB's ``c2d``), so a MIMO controller
    is realised column by column (order :math:`n \cdot \min(n_u, n_y)`); it is offered for
    controllers of order up to :data:`MATCHED_MAX_ORDER`, where the polynomial forms
    stay accurate.

The discrete controller is an :class:`~smartbeam_rs.Controller` with ``dt = T``.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg
import scipy.signal

from ._validate import positive_number
from .controller import Controller, as_controller
from .errors import InputError

_METHODS = ("zoh", "tustin", "matched")
#: Largest controller order for ``method="matched"``.
MATCHED_MAX_ORDER = 12


def discretize(controller, fs: float, method: str = "tustin", prewarp: float | None = None) -> Controller:
    r"""A discrete-time controller running at ``fs`` Hz (see the module notes for the maps).

    Parameters
    ----------
    controller : Controller, control.StateSpace, HinfDesign, (A, B, C, D) or gain matrix
        A continuous-time controller ``u = K(s) y``.
    fs : float
        Sample rate (Hz); the result has ``dt = 1/fs``.
    method : {"tustin", "zoh", "matched"}
    prewarp : float, optional
        Frequency (rad/s) at which ``"tustin"`` matches the continuous response exactly;
        below the Nyquist frequency ``π fs``.

    Returns
    -------
    Controller
        ``dt = 1/fs``, named after the original.

    Raises
    ------
    InputError
        A discrete controller, a bad ``fs``, ``method`` or ``prewarp`` (not with tustin, or
        at or above the Nyquist frequency), a matched controller above
        :data:`MATCHED_MAX_ORDER` states, or a Tustin map that is singular
        (a controller pole at :math:`s = 2 f_s`).

    Examples
    --------
    >>> import smartbeam_rs as sb
    >>> K = sb.Controller([[-100.0]], [[100.0]], [[1.0]], [[0.0]], name="low-pass")
    >>> Kd = sb.discretize(K, fs=1000.0, method="zoh")
    >>> Kd.dt, round(float(Kd.A[0, 0]), 6)
    (0.001, 0.904837)
    """
    K = as_controller(controller)
    if K.dt:
        raise InputError(f"controller: is already discrete-time (dt = {K.dt:g} s)")
    fs = positive_number("fs", fs)
    T = 1.0 / fs
    if method not in _METHODS:
        raise InputError(f"method: must be one of {_METHODS}, got {method!r}")
    if prewarp is not None:
        if method != "tustin":
            raise InputError(f"prewarp: applies to method='tustin' only, got method={method!r}")
        prewarp = positive_number("prewarp", prewarp)
        if prewarp * T >= math.pi:
            raise InputError(
                f"prewarp: {prewarp:g} rad/s is at or above the Nyquist frequency {math.pi * fs:g} rad/s"
            )
    name = f"{K.name} ({method}, {fs:g} Hz)"
    if method == "zoh":
        n = K.order
        augmented = np.zeros((n + K.ny, n + K.ny))
        augmented[:n, :n], augmented[:n, n:] = K.A * T, K.B * T
        E = scipy.linalg.expm(augmented)
        return Controller(E[:n, :n], E[:n, n:], K.C, K.D, name=name, dt=T)
    if method == "tustin":
        warped = T if prewarp is None else 2.0 / prewarp * math.tan(prewarp * T / 2.0)
        A, B, C, D = _tustin(K, warped)
    else:
        A, B, C, D = _matched(K, T)
    return Controller(A, B, C, D, name=name, dt=T)


def _tustin(K: Controller, T: float):
    n = K.order
    if n == 0:
        return K.A, K.B, K.C, K.D
    M = np.eye(n) - 0.5 * T * K.A
    if np.linalg.cond(M) > 1e14:
        raise InputError(
            f"fs: the Tustin map is singular at this rate (a controller pole at s = 2·fs = {2 / T:g})"
        )
    A = np.linalg.solve(M, np.eye(n) + 0.5 * T * K.A)
    B = np.linalg.solve(M, T * K.B)
    C = np.linalg.solve(M.T, K.C.T).T
    D = K.D + 0.5 * K.C @ B
    return A, B, C, D


def _matched(K: Controller, T: float):
    n = K.order
    if n == 0:
        return K.A, K.B, K.C, K.D
    if n > MATCHED_MAX_ORDER:
        raise InputError(
            f"method: 'matched' is offered up to order {MATCHED_MAX_ORDER} (polynomial forms), "
            f"the controller has {n} states; use 'tustin' or 'zoh'"
        )
    if K.nu < K.ny:  # fewer outputs than inputs: realise the transpose by columns
        A, B, C, D = _matched(Controller(K.A.T, K.C.T, K.B.T, K.D.T), T)
        return A.T, C.T, B.T, D.T
    blocks = [
        _common_denominator_realisation([_matched_entry(K, i, j, T) for i in range(K.nu)])
        for j in range(K.ny)
    ]
    A = scipy.linalg.block_diag(*(b[0] for b in blocks))
    B = scipy.linalg.block_diag(*(b[1] for b in blocks))
    C = np.hstack([b[2] for b in blocks])
    D = np.column_stack([b[3] for b in blocks])
    return A, B, C, D


def _matched_entry(K: Controller, i: int, j: int, T: float):
    """``(numerator, denominator)`` in ``z`` (highest power first) of ``K_ij`` matched at ``T``."""
    zeros, poles, gain = scipy.signal.ss2zpk(K.A, K.B[:, [j]], K.C[[i]], K.D[[i]][:, [j]])
    poles_d = np.exp(poles * T)
    denominator = np.real_if_close(np.poly(poles_d)).real
    if gain == 0 or not np.isfinite(gain):
        return np.zeros(poles.size + 1), denominator
    zeros = zeros[np.isfinite(zeros)]
    zeros_d = np.concatenate([np.exp(zeros * T), -np.ones(poles.size - zeros.size)])
    numerator = np.real_if_close(np.poly(zeros_d)).real
    # match the gain at s = 0 (z = 1), or at s = jπ/(4T) when a pole sits at the origin
    s0 = (
        0.0
        if np.all(np.abs(poles) > 1e-12 * max(1.0, float(np.max(np.abs(poles)))))
        else 1j * math.pi / (4 * T)
    )
    continuous = gain * np.prod(s0 - zeros) / np.prod(s0 - poles)
    z0 = np.exp(s0 * T)
    discrete = np.polyval(numerator, z0) / np.polyval(denominator, z0)
    return numerator * float(np.real(continuous / discrete)), denominator


def _common_denominator_realisation(entries):
    """Controllable canonical form of a single-input group ``N_i(z)/Δ(z)`` (same Δ)."""
    numerators = np.array([num for num, _ in entries])
    denominator = entries[0][1]
    A, B, C, D = scipy.signal.tf2ss(numerators, denominator)
    return A, B, C, D[:, 0]
