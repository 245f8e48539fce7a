r"""Full-order H∞ synthesis (paper §7): γ-iteration on the Glover–Doyle two-Riccati formulas.

For the plant

.. math::

    \dot x = A x + B_1 w + B_2 u, \quad z = C_1 x + D_{11} w + D_{12} u, \quad
    y = C_2 x + D_{21} w + D_{22} u

:func:`hinfsyn` finds a controller ``u = K(s) y`` with :math:`\|F_l(P, K)\|_\infty < \gamma`
for γ within ``tol`` of the optimum. Requirements: :math:`D_{12}` full column rank,
:math:`D_{21}` full row rank, :math:`(A, B_2)` stabilisable, :math:`(C_2, A)` detectable
(and the usual rank conditions on the imaginary axis).

**Normalisation.** With the SVDs :math:`D_{12} = U_1\Sigma_u V_u^T` and
:math:`D_{21} = U_y \Sigma_y V_1^T`, the changes :math:`u = V_u\Sigma_u^{-1}\tilde u`,
:math:`\tilde y = \Sigma_y^{-1}U_y^T y`, :math:`\tilde z = [U_2, U_1]^T z`,
:math:`w = [V_2, V_1]\tilde w` (orthogonal on ``z`` and ``w``, so norms are unchanged) give
:math:`\tilde D_{12} = [0; I]`, :math:`\tilde D_{21} = [0, I]`; :math:`D_{22}` is removed by
loop shifting, :math:`K = \tilde K (I + D_{22}\tilde K)^{-1}`. The states are balanced by a
diagonal similarity (powers of two), which the stiff beam (‖A‖ ≈ 1e12) needs.

**Riccati equations** (Glover–Doyle 1988; Zhou, Doyle & Glover, *Robust and Optimal
Control*, §17), with :math:`D_{1\bullet} = [D_{11}, D_{12}]`,
:math:`D_{\bullet 1} = [D_{11}; D_{21}]`, :math:`B = [B_1, B_2]`, :math:`C = [C_1; C_2]`,

.. math::

    R = D_{1\bullet}^T D_{1\bullet} - \begin{bmatrix}\gamma^2 I & 0\\0 & 0\end{bmatrix}, \qquad
    \tilde R = D_{\bullet 1} D_{\bullet 1}^T - \begin{bmatrix}\gamma^2 I & 0\\0 & 0\end{bmatrix},

    X_\infty = \mathrm{Ric}\begin{bmatrix} A - BR^{-1}D_{1\bullet}^TC_1 & -BR^{-1}B^T \\
      -C_1^T(I - D_{1\bullet}R^{-1}D_{1\bullet}^T)C_1 & \star \end{bmatrix}, \qquad
    Y_\infty = \mathrm{Ric}\begin{bmatrix} A^T - C^T\tilde R^{-1}D_{\bullet 1}B_1^T &
      -C^T\tilde R^{-1}C \\ -B_1(I - D_{\bullet 1}^T\tilde R^{-1}D_{\bullet 1})B_1^T & \star
      \end{bmatrix},

solved by the ordered Hamiltonian Schur method (:mod:`smartbeam_rs._riccati`). γ is
feasible iff :math:`\gamma > \max(\bar\sigma[D_{1111}, D_{1112}],
\bar\sigma[D_{1111}^T, D_{1121}^T])`, both stabilising solutions exist, :math:`X_\infty \succeq 0`,
:math:`Y_\infty \succeq 0` and :math:`\rho(X_\infty Y_\infty) < \gamma^2`; γ is bisected
(geometrically) on these conditions. When every γ tried is feasible down to
:math:`4^{-200}` (a disturbance that reaches nothing) the optimum is 0 to working precision
and the iteration stops there.

**Static plants** (no states, :math:`n = 0`) are the static problem
:math:`\min_K \bar\sigma(D_{11} + D_{12} K D_{21})`: the Riccati solutions are empty, the
conditions reduce to :math:`\gamma > \gamma_{min}` (Parrott's bound, the optimum) and the central
controller is the static gain :math:`\hat D_{11}`.

**Central controller.** With :math:`F = -R^{-1}(D_{1\bullet}^T C_1 + B^T X_\infty)`,
:math:`L = -(B_1 D_{\bullet 1}^T + Y_\infty C^T)\tilde R^{-1}`, partitioned conformally
with ``w = [w₁; w₂]`` (``w₂`` of size ``ny``) and ``z = [z₁; z₂]`` (``z₂`` of size ``nu``),
:math:`Z = (I - \gamma^{-2}Y_\infty X_\infty)^{-1}` and

.. math::

    \hat D_{11} = -D_{1121}D_{1111}^T(\gamma^2 I - D_{1111}D_{1111}^T)^{-1}D_{1112} - D_{1122},

    \hat D_{12}\hat D_{12}^T = I - D_{1121}(\gamma^2 I - D_{1111}^TD_{1111})^{-1}D_{1121}^T,
    \quad \hat D_{21}^T\hat D_{21} = I - D_{1112}^T(\gamma^2 I - D_{1111}D_{1111}^T)^{-1}D_{1112},

    \hat B_2 = Z(B_2 + L_{12})\hat D_{12}, \quad \hat C_2 = -\hat D_{21}(C_2 + F_{12}), \quad
    \hat B_1 = -Z L_2 + \hat B_2\hat D_{12}^{-1}\hat D_{11}, \quad
    \hat C_1 = F_2 + \hat D_{11}\hat D_{21}^{-1}\hat C_2,

    \hat A = A + BF + \hat B_1\hat D_{21}^{-1}\hat C_2, \qquad K = (\hat A, \hat B_1, \hat C_1,
    \hat D_{11}).

Every design is **certified** (:mod:`smartbeam_rs.design`): the closed loop
:math:`F_l(P, K)` is rebuilt in the caller's coordinates and its norm recomputed with
:func:`smartbeam_rs.hinf_norm`; when the central controller misses
:math:`\gamma(1 + 10^{-3})` the iteration backs off to a slightly larger γ, and a
:class:`NumericalError` is raised when none certifies.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ._riccati import balancing_scaling, hidden_modes, solve_care
from ._validate import format_values, positive_number
from .controller import Controller, loop_transform
from .design import HinfDesign, certifies, closed_loop_norm
from .errors import InputError, NumericalError
from .plant import GeneralizedPlant

#: Relative rank threshold for D12 and D21.
RANK_TOL = 1e-12
#: Relative tolerance of the positive-semidefiniteness tests on X∞, Y∞.
PSD_TOL = 1e-9
#: Largest number of γ doublings/halvings while bracketing the optimum.
MAX_BRACKET_STEPS = 200


@dataclass(frozen=True, eq=False)
class _Normalized:
    """The plant in balanced states with D12 = [0; I], D21 = [0, I], D22 removed."""

    A: np.ndarray
    B1: np.ndarray
    B2: np.ndarray
    C1: np.ndarray
    C2: np.ndarray
    D11: np.ndarray
    S_u: np.ndarray  # u = S_u ũ
    S_y: np.ndarray  # ỹ = S_y y
    D22: np.ndarray  # original D22, for the loop shift
    gamma_min: float  # max(σ̄[D1111 D1112], σ̄[D1111ᵀ D1121ᵀ])

    @property
    def sizes(self):
        nw, nu = self.B1.shape[1], self.B2.shape[1]
        nz, ny = self.C1.shape[0], self.C2.shape[0]
        return nw, nu, nz, ny


@dataclass(frozen=True, eq=False)
class _Solution:
    gamma: float
    X: np.ndarray
    Y: np.ndarray
    F: np.ndarray
    L: np.ndarray
    rho: float
    residuals: tuple[float, float]


class _Infeasible(Exception):
    """γ does not satisfy the existence conditions (internal)."""


def hinfsyn(P: GeneralizedPlant, gamma: float | None = None, tol: float = 1e-4) -> HinfDesign:
    r"""Full-order H∞ controller by γ-iteration on the two-Riccati formulas.

    Parameters
    ----------
    P : GeneralizedPlant
        The two-port plant, e.g. from :func:`smartbeam_rs.generalized_plant`.
    gamma : float, optional
        Design at this level instead of iterating to the optimum (must be feasible).
    tol : float
        Relative accuracy of the optimal γ (bisection stops when
        ``(γ_hi − γ_lo) ≤ tol · γ_hi``).

    Returns
    -------
    HinfDesign
        ``controller`` (order ``n``, LFT convention), ``gamma``, the independently
        recomputed ``closed_loop_norm``, the γ ``history`` and the ``design_time``;
        ``info`` holds the Riccati residuals, ``ρ(X∞Y∞)/γ²`` and the lower bound on γ.

    Raises
    ------
    InputError
        Not a :class:`GeneralizedPlant`; ``D12`` without full column rank or ``D21``
        without full row rank; ``(A, B2)`` not stabilisable or ``(C2, A)`` not
        detectable; ``gamma`` below the optimum; bad ``tol``.
    NumericalError
        No feasible γ found, or the controller fails certification (closed loop
        unstable or above ``γ(1 + 1e−3)``).

    Examples
    --------
    >>> import smartbeam_rs as sb
    >>> P = sb.generalized_plant(sb.Beam.paper().assemble().plant())
    >>> design = sb.hinfsyn(P)
    >>> design.order, design.closed_loop_norm <= design.gamma * (1 + 1e-3)
    (36, True)
    """
    start = time.perf_counter()
    if not isinstance(P, GeneralizedPlant):
        raise InputError(f"P: expected a GeneralizedPlant, got {type(P).__name__}")
    tol = positive_number("tol", tol)
    if tol >= 1:
        raise InputError(f"tol: must be < 1, got {tol}")
    if gamma is not None:
        gamma = positive_number("gamma", gamma)
    plant = _normalize(P)
    history: list[tuple[float, bool]] = []

    if gamma is not None:
        sol, why = _attempt(plant, gamma, history)
        if sol is None:
            raise InputError(f"gamma: {gamma:.6g} is below the optimum (not achievable: {why})")
    else:
        sol = _iterate(plant, tol, history)
    K, norm = _certified_controller(P, plant, sol)
    # near the optimum the central controller can be ill-conditioned (poles of order 1e10,
    # closed-loop poles on the axis to working precision): back off a little
    backoff, step = 0, max(tol, 1e-12)
    while K is None and gamma is None and backoff < 8:
        backoff += 1
        candidate, _ = _attempt(plant, sol.gamma * (1.0 + 4.0**backoff * step), history)
        if candidate is not None:
            sol = candidate
            K, norm = _certified_controller(P, plant, sol)
    if K is None:
        hint = "; try a slightly larger gamma" if gamma is not None else ""
        raise NumericalError(
            f"hinfsyn: no certified controller at gamma={sol.gamma:.6g} (closed-loop norm {norm:.6g}){hint}"
        )
    return HinfDesign(
        controller=K,
        gamma=float(sol.gamma),
        closed_loop_norm=float(norm),
        order=K.order,
        history=tuple(history),
        design_time=time.perf_counter() - start,
        info={
            "riccati_residuals": sol.residuals,
            "spectral_radius_ratio": sol.rho / sol.gamma**2,
            "gamma_lower_bound": plant.gamma_min,
            "method": "Glover-Doyle central controller",
        },
        plant=P,
    )


# ----------------------------------------------------------------------- normalisation


def _normalize(P: GeneralizedPlant) -> _Normalized:
    nw, nu, nz, ny = P.nw, P.nu, P.nz, P.ny
    if nu > nz:
        raise InputError(f"P.D12: must have full column rank, impossible with nu={nu} > nz={nz}")
    if ny > nw:
        raise InputError(f"P.D21: must have full row rank, impossible with ny={ny} > nw={nw}")
    Uz, su, Vu_t = np.linalg.svd(P.D12)
    if su[0] == 0 or su[-1] <= RANK_TOL * su[0]:
        raise InputError(
            f"P.D12: must have full column rank ({nu}); singular values {su}. Weight every "
            "control input in z (e.g. a biproper W_u)"
        )
    Uy, sy, Vw_t = np.linalg.svd(P.D21)
    if sy[0] == 0 or sy[-1] <= RANK_TOL * sy[0]:
        raise InputError(
            f"P.D21: must have full row rank ({ny}); singular values {sy}. Every measurement "
            "needs noise in w (e.g. a biproper W_n)"
        )
    bad = hidden_modes(P.A, P.B2, region="unstable")
    if bad.size:
        raise InputError(
            f"P: (A, B2) is not stabilisable (mode(s) at {format_values(bad)} unreachable from u)"
        )
    bad = hidden_modes(P.A.T, P.C2.T, region="unstable")
    if bad.size:
        raise InputError(f"P: (C2, A) is not detectable (mode(s) at {format_values(bad)} unseen in y)")
    S_u = Vu_t.T / su  # u = S_u ũ, D12 S_u = Uz[:, :nu]
    S_y = (Uy / sy).T  # ỹ = S_y y, S_y D21 = Vw_t[:ny]
    theta_z = np.vstack([Uz[:, nu:].T, Uz[:, :nu].T])  # z̃ = θ_z z
    theta_w = np.vstack([Vw_t[ny:], Vw_t[:ny]])  # w̃ = θ_w w
    t = balancing_scaling(P.A)
    A = P.A * t[None, :] / t[:, None]
    B1 = (P.B1 @ theta_w.T) / t[:, None]
    B2 = (P.B2 @ S_u) / t[:, None]
    C1 = theta_z @ P.C1 * t[None, :]
    C2 = S_y @ P.C2 * t[None, :]
    D11 = theta_z @ P.D11 @ theta_w.T
    nz1, nw1 = nz - nu, nw - ny
    bound = 0.0
    if nz1 and nw:
        bound = max(bound, float(np.linalg.norm(D11[:nz1, :], 2)))
    if nw1 and nz:
        bound = max(bound, float(np.linalg.norm(D11[:, :nw1], 2)))
    return _Normalized(A, B1, B2, C1, C2, D11, S_u, S_y, P.D22.copy(), float(bound))


# ----------------------------------------------------------------------- feasibility


def _solve(p: _Normalized, gamma: float) -> _Solution:
    """X∞, Y∞ and the gains at γ, or :class:`_Infeasible`."""
    nw, nu, nz, ny = p.sizes
    if gamma <= p.gamma_min * (1.0 + 1e-12):
        raise _Infeasible(f"gamma must exceed the D11 bound {p.gamma_min:.6g}")
    g2 = gamma * gamma
    D1_ = np.hstack([p.D11, np.vstack([np.zeros((nz - nu, nu)), np.eye(nu)])])
    D_1 = np.vstack([p.D11, np.hstack([np.zeros((ny, nw - ny)), np.eye(ny)])])
    B = np.hstack([p.B1, p.B2])
    C = np.vstack([p.C1, p.C2])
    R = D1_.T @ D1_
    R[:nw, :nw] -= g2 * np.eye(nw)
    Rt = D_1 @ D_1.T
    Rt[:nz, :nz] -= g2 * np.eye(nz)
    try:
        Rinv_D = np.linalg.solve(R, np.hstack([D1_.T @ p.C1, B.T]))
        Rtinv_D = np.linalg.solve(Rt, np.hstack([D_1 @ p.B1.T, C]))
    except np.linalg.LinAlgError:
        raise _Infeasible("R is singular") from None
    n_x = D1_.T @ p.C1
    Ax = p.A - B @ Rinv_D[:, : p.A.shape[0]]
    Gx = B @ Rinv_D[:, p.A.shape[0] :]
    Qx = p.C1.T @ p.C1 - n_x.T @ Rinv_D[:, : p.A.shape[0]]
    n = p.A.shape[0]
    Ay = p.A.T - C.T @ Rtinv_D[:, :n]
    Gy = C.T @ Rtinv_D[:, n:]
    Qy = p.B1 @ p.B1.T - (D_1 @ p.B1.T).T @ Rtinv_D[:, :n]
    try:
        xs = solve_care(Ax, Gx, Qx, what="X∞ Riccati equation")
        ys = solve_care(Ay, Gy, Qy, what="Y∞ Riccati equation")
    except NumericalError as exc:
        raise _Infeasible(str(exc)) from None
    X, Y = xs.X, ys.X
    for name, M in (("X∞", X), ("Y∞", Y)):
        ev = np.linalg.eigvalsh(M)
        if ev.size and ev[0] < -PSD_TOL * max(abs(ev[-1]), np.finfo(float).tiny):
            raise _Infeasible(f"{name} is not positive semidefinite (λ_min = {ev[0]:.3e})")
    rho = float(np.max(np.abs(np.linalg.eigvals(X @ Y)))) if n else 0.0
    if rho >= g2 * (1.0 - 1e-10):
        raise _Infeasible(f"ρ(X∞Y∞) = {rho:.6g} ≥ γ² = {g2:.6g}")
    F = -np.linalg.solve(R, n_x + B.T @ X)
    L = -np.linalg.solve(Rt.T, (p.B1 @ D_1.T + Y @ C.T).T).T
    return _Solution(gamma, X, Y, F, L, rho, (xs.residual, ys.residual))


def _attempt(p: _Normalized, gamma: float, history: list):
    """``(solution, None)`` if γ is feasible, else ``(None, reason)``; logs to ``history``."""
    try:
        solution = _solve(p, gamma)
    except _Infeasible as why:
        history.append((gamma, False))
        return None, str(why)
    history.append((gamma, True))
    return solution, None


def _iterate(p: _Normalized, tol: float, history: list) -> _Solution:
    """Bracket then bisect (geometrically) the optimal γ."""

    def attempt(g):
        return _attempt(p, g, history)[0]

    lo = p.gamma_min
    g = max(2.0 * lo, 1.0)
    best = attempt(g)
    steps = 0
    if best is None:
        lo = g
        while best is None:
            steps += 1
            if steps > MAX_BRACKET_STEPS:
                raise NumericalError(
                    "hinfsyn: no feasible gamma found up to "
                    f"{g:.3e}; check the rank conditions of P on the imaginary axis"
                )
            g *= 4.0
            best = attempt(g)
            if best is None:
                lo = g
    else:
        while steps < MAX_BRACKET_STEPS:
            steps += 1
            g_next = max(g / 4.0, lo) if lo > 0 else g / 4.0
            if g_next <= lo * (1.0 + 1e-12) or g_next < 1e-300:
                break
            s = attempt(g_next)
            if s is None:
                lo = g_next
                break
            best, g = s, g_next
        if lo <= 0:
            return best  # every γ tried was feasible: the optimum is 0 to working precision
    hi = best.gamma
    while hi - lo > tol * hi:
        mid = np.sqrt(lo) * np.sqrt(hi) if lo > 0 else 0.5 * hi  # (lo·hi may overflow)
        if not lo < mid < hi:
            break  # the bracket is as narrow as floating point allows (tol below rounding)
        s = attempt(mid)
        if s is None:
            lo = mid
        else:
            best, hi = s, mid
    return best


# ------------------------------------------------------------------- central controller


def _central_controller(p: _Normalized, s: _Solution):
    nw, nu, nz, ny = p.sizes
    nw1, nz1 = nw - ny, nz - nu
    g2 = s.gamma**2
    n = p.A.shape[0]
    D11 = p.D11
    D1111, D1112 = D11[:nz1, :nw1], D11[:nz1, nw1:]
    D1121, D1122 = D11[nz1:, :nw1], D11[nz1:, nw1:]
    inv_a = np.linalg.inv(g2 * np.eye(nz1) - D1111 @ D1111.T) if nz1 else np.zeros((0, 0))
    inv_b = np.linalg.inv(g2 * np.eye(nw1) - D1111.T @ D1111) if nw1 else np.zeros((0, 0))
    Dh11 = -D1121 @ D1111.T @ inv_a @ D1112 - D1122
    Dh12 = np.linalg.cholesky(np.eye(nu) - D1121 @ inv_b @ D1121.T)
    Dh21 = np.linalg.cholesky(np.eye(ny) - D1112.T @ inv_a @ D1112).T
    F, L = s.F, s.L
    F12, F2 = F[nw1:nw], F[nw:]
    L12, L2 = L[:, nz1:nz], L[:, nz:]
    Zinv = np.eye(n) - s.Y @ s.X / g2
    B = np.hstack([p.B1, p.B2])
    Bh2 = np.linalg.solve(Zinv, (p.B2 + L12) @ Dh12)
    Ch2 = -Dh21 @ (p.C2 + F12)
    Bh1 = -np.linalg.solve(Zinv, L2) + Bh2 @ np.linalg.solve(Dh12, Dh11)
    Dh21_inv_Ch2 = np.linalg.solve(Dh21, Ch2)
    Ch1 = F2 + Dh11 @ Dh21_inv_Ch2
    Ah = p.A + B @ F + Bh1 @ Dh21_inv_Ch2
    # back to the caller's u and y, then undo the loop shift of D22
    K = Controller(Ah, Bh1 @ p.S_y, p.S_u @ Ch1, p.S_u @ Dh11 @ p.S_y)
    if np.any(p.D22):
        K = loop_transform(K, -p.D22)
    # a well-scaled realisation for the caller
    t = balancing_scaling(K.A)
    return K.A * t[None, :] / t[:, None], K.B / t[:, None], K.C * t[None, :], K.D


def _certified_controller(P: GeneralizedPlant, p: _Normalized, s: _Solution):
    """The central controller at ``s.gamma`` if it certifies, else ``(None, norm)``."""
    try:
        Ak, Bk, Ck, Dk = _central_controller(p, s)
    except np.linalg.LinAlgError:
        return None, np.inf
    if not all(np.all(np.isfinite(M)) for M in (Ak, Bk, Ck, Dk)):
        return None, np.inf
    K = Controller(Ak, Bk, Ck, Dk, name="H∞ full order")
    norm = closed_loop_norm(P, K)
    if not certifies(norm, s.gamma):
        return None, norm
    return K, norm
