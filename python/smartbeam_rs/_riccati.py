r"""Algebraic Riccati equations by the ordered Schur form of the Hamiltonian, on a scaled problem.

The continuous-time algebraic Riccati equation (CARE)

.. math::

    A^T X + X A - X G X + Q = 0, \qquad G = G^T, \quad Q = Q^T,

has the Hamiltonian :math:`H = \begin{bmatrix} A & -G \\ -Q & -A^T \end{bmatrix}`. If
:math:`H` has no imaginary-axis eigenvalue and the stable invariant subspace
:math:`\mathrm{span}\,[U_{11}; U_{21}]` (the leading columns of a real Schur form ordered
with the left-half-plane eigenvalues first) is complementary to
:math:`\mathrm{span}\,[0; I]`, then :math:`X = U_{21} U_{11}^{-1}` is the stabilising
solution: symmetric, with :math:`A - G X` Hurwitz. A few Newton–Kleinman steps
(:math:`(A - GX)^T \Delta + \Delta (A - GX) = -\mathcal{R}(X)`) then polish it while
the residual :math:`\mathcal{R}` decreases. For LQR, :math:`G = B R^{-1} B^T \succeq 0`;
for H∞ synthesis :math:`G = B_2 B_2^T - \gamma^{-2} B_1 B_1^T` is indefinite, which the
Schur method handles unchanged.

Structural plants are badly scaled (‖A‖ ≈ 1e12 for the paper's beam), so the equation
is first rescaled without rounding error:

* a symplectic diagonal similarity :math:`\mathrm{diag}(T^{-1}, T)\, H\, \mathrm{diag}(T, T^{-1})`
  (powers of two, from LAPACK balancing of :math:`|H|`, after Benner), i.e. the state
  change :math:`x = T\tilde x`, :math:`\tilde X = T X T`;
* a scalar :math:`X = \alpha \hat X` that equalises :math:`\|\alpha G\|` and
  :math:`\|Q/\alpha\|`.

The solution is mapped back to the caller's coordinates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from .errors import InputError, NumericalError

#: Hamiltonian eigenvalues with ``|Re λ| <= IMAG_AXIS_TOL · ‖H‖`` count as imaginary.
IMAG_AXIS_TOL = 10 * np.finfo(float).eps
#: Largest accepted condition number of ``U11`` in ``X = U21 U11⁻¹``.
U11_COND_LIMIT = 1e12


@dataclass(frozen=True, eq=False)
class CareSolution:
    """Stabilising solution of ``AᵀX + XA − XGX + Q = 0``.

    Attributes
    ----------
    X : ndarray
        Symmetric stabilising solution (caller's coordinates).
    closed_loop_poles : ndarray
        Eigenvalues of ``A − G X`` (all in the open left half plane).
    residual : float
        Relative residual ``‖AᵀX + XA − XGX + Q‖ / (‖AᵀX‖ + ‖XA‖ + ‖XGX‖ + ‖Q‖)``
        in the scaled coordinates where the equation was solved (Frobenius norms).
    residual_original : float
        The same relative residual evaluated in the caller's coordinates.
    stability_margin : float
        ``min |Re λ(H)| / ‖H‖`` on the scaled Hamiltonian: how far the problem is from
        having imaginary-axis eigenvalues (no stabilising solution).
    """

    X: np.ndarray
    closed_loop_poles: np.ndarray
    residual: float
    residual_original: float
    stability_margin: float


def symplectic_scaling(A: np.ndarray, G: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """Diagonal state scaling ``t`` (powers of two) for the Hamiltonian of ``(A, G, Q)``.

    ``diag(1/t, t) H diag(t, 1/t)`` is the Hamiltonian of the equation in the states
    ``x̃ = x / t``; ``t`` is the geometric mean of the two halves of LAPACK's
    balancing of ``|H|`` (diagonal ignored), which keeps the symplectic structure.
    """
    n = A.shape[0]
    M = np.block([[np.abs(A), np.abs(G)], [np.abs(Q), np.abs(A.T)]])
    np.fill_diagonal(M, 0.0)
    if not np.any(M):
        return np.ones(n)
    _, (sca, _) = scipy.linalg.matrix_balance(M, permute=False, separate=True)
    log = np.log2(sca)
    return 2.0 ** np.round((log[:n] - log[n:]) / 2.0)


def care_residual(A, G, Q, X) -> float:
    """Relative Frobenius residual of ``AᵀX + XA − XGX + Q = 0``."""
    ax = A.T @ X
    xa = X @ A
    xgx = X @ G @ X
    scale = np.linalg.norm(ax) + np.linalg.norm(xa) + np.linalg.norm(xgx) + np.linalg.norm(Q)
    if scale == 0.0:
        return 0.0
    return float(np.linalg.norm(ax + xa - xgx + Q) / scale)


def solve_care(
    A: np.ndarray, G: np.ndarray, Q: np.ndarray, *, what: str = "Riccati equation"
) -> CareSolution:
    """Stabilising solution of ``AᵀX + XA − XGX + Q = 0`` by the ordered Hamiltonian Schur form.

    Parameters
    ----------
    A : ndarray, shape (n, n)
    G, Q : ndarray, shape (n, n)
        Symmetric (symmetrised here); ``G`` may be indefinite.
    what : str
        Name used in error messages.

    Returns
    -------
    CareSolution

    Raises
    ------
    NumericalError
        The Hamiltonian has eigenvalues on (or numerically at) the imaginary axis, the
        stable subspace is not a graph (``U11`` singular), the result is not finite,
        or ``A − GX`` is not Hurwitz.
    """
    A = np.asarray(A, dtype=float)
    n = A.shape[0]
    G = 0.5 * (np.asarray(G, dtype=float) + np.asarray(G, dtype=float).T)
    Q = 0.5 * (np.asarray(Q, dtype=float) + np.asarray(Q, dtype=float).T)
    if n == 0:  # no states: the empty X solves the equation and "stabilises" the empty A − GX
        empty = np.zeros((0, 0))
        return CareSolution(empty, np.zeros(0, dtype=complex), 0.0, 0.0, math.inf)
    t = symplectic_scaling(A, G, Q)
    As = A * t[None, :] / t[:, None]
    Gs = G / np.outer(t, t)
    Qs = Q * np.outer(t, t)
    g_norm, q_norm = np.linalg.norm(Gs), np.linalg.norm(Qs)
    alpha = np.sqrt(q_norm / g_norm) if g_norm > 0 and q_norm > 0 else 1.0
    H = np.block([[As, -alpha * Gs], [-Qs / alpha, -As.T]])
    h_norm = np.linalg.norm(H, 1)
    try:
        S, U, sdim = scipy.linalg.schur(H, output="real", sort="lhp")
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise NumericalError(f"{what}: Schur decomposition of the Hamiltonian failed ({exc})") from None
    eig = _real_schur_eigenvalues(S)
    margin = float(np.min(np.abs(eig.real)) / h_norm) if h_norm > 0 else 0.0
    if sdim != n or margin <= IMAG_AXIS_TOL:
        raise NumericalError(
            f"{what}: the Hamiltonian has eigenvalues on the imaginary axis "
            f"(min |Re λ|/‖H‖ = {margin:.2e}); no stabilising solution"
        )
    U11, U21 = U[:n, :n], U[n:, :n]
    cond = np.linalg.cond(U11)
    if not np.isfinite(cond) or cond > U11_COND_LIMIT:
        raise NumericalError(
            f"{what}: the stable invariant subspace is not a graph (cond(U11) = {cond:.2e}); "
            "no stabilising solution"
        )
    Xh = np.linalg.solve(U11.T, U21.T).T
    Xs = alpha * 0.5 * (Xh + Xh.T)
    if not np.all(np.isfinite(Xs)):
        raise NumericalError(f"{what}: the solution is not finite")
    Xs = _newton_refine(As, Gs, Qs, Xs)
    poles = np.linalg.eigvals(As - Gs @ Xs)
    if np.max(poles.real) >= 0:
        raise NumericalError(
            f"{what}: the solution is not stabilising (max Re λ(A − GX) = {np.max(poles.real):.3e})"
        )
    X = Xs / np.outer(t, t)
    X = 0.5 * (X + X.T)
    return CareSolution(
        X=X,
        closed_loop_poles=poles,
        residual=care_residual(As, Gs, Qs, Xs),
        residual_original=care_residual(A, G, Q, X),
        stability_margin=margin,
    )


def _newton_refine(A, G, Q, X, steps: int = 3):
    """Newton–Kleinman refinement: ``(A − GX)ᵀ ΔX + ΔX (A − GX) = −Res(X)`` while it helps."""
    best, best_res = X, care_residual(A, G, Q, X)
    for _ in range(steps):
        if best_res < 1e-13:
            break
        Ac = A - G @ best
        if np.max(np.linalg.eigvals(Ac).real) >= 0:
            break
        res = A.T @ best + best @ A - best @ G @ best + Q
        try:
            dX = scipy.linalg.solve_continuous_lyapunov(Ac.T, -res)
        except (np.linalg.LinAlgError, ValueError):
            break
        candidate = best + 0.5 * (dX + dX.T)
        cand_res = care_residual(A, G, Q, candidate)
        if not np.isfinite(cand_res) or cand_res >= best_res:
            break
        best, best_res = candidate, cand_res
    return best


def _real_schur_eigenvalues(S: np.ndarray) -> np.ndarray:
    """Eigenvalues read off a real quasi-triangular Schur factor (2×2 blocks in closed form)."""
    n = S.shape[0]
    diag = np.diag(S).astype(complex)
    sub = np.zeros(n, dtype=bool)
    if n > 1:
        sub[:-1] = np.diag(S, -1) != 0.0
    first = np.flatnonzero(sub)
    if first.size:
        a, d = S[first, first], S[first + 1, first + 1]
        b, c = S[first, first + 1], S[first + 1, first]
        mean = 0.5 * (a + d)
        root = np.sqrt(complex(1) * (0.25 * (a - d) ** 2 + b * c))
        diag[first], diag[first + 1] = mean + root, mean - root
    return diag


def balancing_scaling(A: np.ndarray) -> np.ndarray:
    """Diagonal state scaling ``t`` (powers of two) balancing ``A``: ``diag(1/t) A diag(t)``."""
    if A.shape[0] == 0 or not np.any(A - np.diag(np.diag(A))):
        return np.ones(A.shape[0])
    _, (t, _) = scipy.linalg.matrix_balance(A, permute=False, separate=True)
    return t


def hidden_modes(A: np.ndarray, B: np.ndarray, *, region: str, tol: float = 1e-9) -> np.ndarray:
    """Eigenvalues of ``A`` whose modes ``B`` does not reach (PBH test on the balanced pair).

    A mode λ is hidden when ``σ_min([A − λI, B]) ≤ tol · ‖[A, B]‖`` after the state is
    balanced and the columns of ``B`` normalised. ``region`` selects the modes tested:
    ``"all"`` (controllability) or ``"unstable"`` (``Re λ ≥ 0``, stabilisability).
    For observability pass ``(Aᵀ, Cᵀ)``.
    """
    if region not in ("all", "unstable"):
        raise InputError(f"region: must be 'all' or 'unstable', got {region!r}")
    n = A.shape[0]
    if n == 0:
        return np.zeros(0, dtype=complex)
    t = balancing_scaling(A)
    As = A * t[None, :] / t[:, None]
    Bs = B / t[:, None]
    col = np.linalg.norm(Bs, axis=0)
    Bs = Bs[:, col > 0] / col[col > 0]
    scale = (
        max(float(np.linalg.norm(As, 2)), 1.0)
        if Bs.size == 0
        else max(float(np.linalg.norm(np.hstack([As, Bs]), 2)), 1.0)
    )
    hidden = []
    for lam in np.linalg.eigvals(As):
        if region == "unstable" and lam.real < -tol * max(abs(lam), 1.0):
            continue
        pencil = np.hstack([As - lam * np.eye(n), Bs.astype(complex)]) if Bs.size else (As - lam * np.eye(n))
        if np.linalg.svd(pencil, compute_uv=False)[-1] <= tol * scale:
            hidden.append(lam)
    return np.array(hidden, dtype=complex)
