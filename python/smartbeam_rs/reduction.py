r"""Controller order reduction by balanced truncation (square-root method).

A controller :math:`K = K_s + K_u` is split into its stable and antistable parts (ordered
real Schur form, then the Sylvester equation that block-diagonalises it). The unstable part
is kept whole; the stable part is balanced through square roots of its Gramians,
:math:`W_c = R_c R_c^T`, :math:`W_o = R_o R_o^T`, and the SVD
:math:`R_o^T R_c = U \Sigma V^T`, and truncated to its largest Hankel singular values
:math:`\sigma_i`, with the error bound :math:`\|K - K_r\|_\infty \le 2\sum_{i > k}\sigma_i`.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from ._validate import integer
from .controller import Controller, as_controller
from .errors import InputError


def hankel_singular_values(controller) -> np.ndarray:
    """Hankel singular values of the stable part of a controller, descending.

    Parameters
    ----------
    controller : Controller, control.StateSpace, HinfDesign or (A, B, C, D)

    Returns
    -------
    ndarray
    """
    K = as_controller(controller)
    As, Bs, Cs, _, _ = _stable_unstable_split(K)
    if As.shape[0] == 0:
        return np.zeros(0)
    _, sv, _, _ = _square_root_factors(As, Bs, Cs)
    return sv


def reduce(controller, order: int) -> Controller:
    r"""Balanced truncation of a controller to ``order`` states (square-root method).

    The controller is split :math:`K = K_s + K_u` into its stable and antistable parts
    (ordered real Schur form, then the Sylvester equation that block-diagonalises it).
    The unstable part is kept whole; the stable part is balanced through the Cholesky-
    like square roots :math:`W_c = R_c R_c^T`, :math:`W_o = R_o R_o^T` of its Gramians and
    the SVD :math:`R_o^T R_c = U \Sigma V^T`, and truncated to its largest Hankel singular
    values: :math:`T_l = \Sigma_1^{-1/2}U_1^TR_o^T`, :math:`T_r = R_cV_1\Sigma_1^{-1/2}`.
    The error bound is :math:`\|K - K_r\|_\infty \le 2\sum_{i > k}\sigma_i`. ``D`` is kept.
    States whose Hankel singular value is 0 (neither reachable nor observable) carry nothing
    and are always dropped, so the result has fewer than ``order`` states when fewer than
    ``order`` values are nonzero.

    Parameters
    ----------
    controller : Controller, control.StateSpace, HinfDesign or (A, B, C, D)
    order : int
        Number of states to keep; at least the number of unstable (``Re λ ≥ 0``) poles.

    Returns
    -------
    Controller
        Of order ``order``, or less when fewer Hankel singular values are nonzero.

    Raises
    ------
    InputError
        ``order`` negative, above the controller's order, or below its number of
        unstable poles.
    """
    K = as_controller(controller)
    order = integer("order", order, minimum=0)
    if order > K.order:
        raise InputError(f"order: must be <= the controller's order {K.order}, got {order}")
    if order == K.order:
        return Controller(K.A, K.B, K.C, K.D, name=K.name)
    As, Bs, Cs, unstable, _ = _stable_unstable_split(K)
    n_unstable = unstable[0].shape[0]
    if order < n_unstable:
        raise InputError(
            f"order: the controller has {n_unstable} unstable poles, which balanced "
            f"truncation keeps; order must be >= {n_unstable}, got {order}"
        )
    k = order - n_unstable
    roots, sv, U, V = _square_root_factors(As, Bs, Cs)
    k = min(k, int(np.sum(sv > 0)))
    Tl, Tr = _truncation_projectors(roots, sv, U, V, k)
    Ar, Br, Cr = Tl @ As @ Tr, Tl @ Bs, Cs @ Tr
    Au, Bu, Cu = unstable
    A = scipy.linalg.block_diag(Ar, Au)
    B = np.vstack([Br, Bu])
    C = np.hstack([Cr, Cu])
    return Controller(A, B, C, K.D.copy(), name=f"{K.name} (balanced truncation, order {A.shape[0]})")


def _stable_unstable_split(K: Controller):
    """``(A_s, B_s, C_s, (A_u, B_u, C_u), T)`` with ``K = K_s + K_u``."""
    n = K.order
    if n == 0:
        empty = (np.zeros((0, 0)), np.zeros((0, K.ny)), np.zeros((K.nu, 0)))
        return (*empty, empty, np.zeros((0, 0)))
    T, U, sdim = scipy.linalg.schur(K.A, output="real", sort="lhp")
    T11, T12, T22 = T[:sdim, :sdim], T[:sdim, sdim:], T[sdim:, sdim:]
    # [I X; 0 I]⁻¹ [T11 T12; 0 T22] [I X; 0 I] = diag(T11, T22) when T11 X − X T22 = −T12
    X = scipy.linalg.solve_sylvester(T11, -T22, -T12) if sdim and sdim < n else (np.zeros((sdim, n - sdim)))
    W = np.eye(n)
    W[:sdim, sdim:] = X
    Winv = np.eye(n)
    Winv[:sdim, sdim:] = -X
    B = Winv @ U.T @ K.B
    C = K.C @ U @ W
    return (T11, B[:sdim], C[:, :sdim], (T22, B[sdim:], C[:, sdim:]), U @ W)


def _square_root_factors(A, B, C):
    """Gramian square roots and the SVD of ``R_oᵀ R_c`` (rank-revealing, no Cholesky)."""
    Wc = scipy.linalg.solve_continuous_lyapunov(A, -B @ B.T)
    Wo = scipy.linalg.solve_continuous_lyapunov(A.T, -C.T @ C)
    Rc = _psd_sqrt(Wc)
    Ro = _psd_sqrt(Wo)
    U, sv, Vt = np.linalg.svd(Ro.T @ Rc)
    return (Rc, Ro), sv, U, Vt.T


def _truncation_projectors(roots, sv, U, V, k):
    Rc, Ro = roots
    s = sv[:k] ** -0.5
    Tl = (s[:, None] * U[:, :k].T) @ Ro.T
    Tr = Rc @ V[:, :k] * s[None, :]
    return Tl, Tr


def _psd_sqrt(W):
    W = 0.5 * (W + W.T)
    ev, vec = np.linalg.eigh(W)
    return vec * np.sqrt(np.clip(ev, 0.0, None))[None, :]
