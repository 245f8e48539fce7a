r"""Twin of ``rust/src/hinf.rs`` and ``rust/src/freq.rs`` in plain NumPy/SciPy.

* :func:`frequency_response` / :func:`sigma`: one dense complex solve of
  :math:`(j\omega I - A) X = B` per frequency, :math:`G = C X + D`.
* :func:`hinf_norm_bisection`: bisection on the Hamiltonian test (Boyd–Balakrishnan),

  .. math::

      H(\gamma) = \begin{bmatrix} A + B R^{-1} D^T C & B R^{-1} B^T \\
      -C^T (I + D R^{-1} D^T) C & -(A + B R^{-1} D^T C)^T \end{bmatrix},
      \quad R = \gamma^2 I - D^T D,

  which has an eigenvalue :math:`j\omega` iff γ is a singular value of :math:`G(j\omega)`.
  The lower bound starts from a dense logarithmic σ sweep; a test counts as "γ is below the
  norm" only when σ_max at the midpoint of two consecutive crossing frequencies reaches γ.
  The state matrix is balanced first (``scipy.linalg.matrix_balance``), as structural models
  are badly scaled. Shares no code with the Rust kernel.
* :func:`discrete_hinf_norm_bisection`: the same bisection for a discrete model
  :math:`G(z) = C(zI - A)^{-1}B + D` on the unit circle, with the crossings from the
  generalized eigenvalues :math:`F w = z E w` of the symplectic pencil of
  :math:`\gamma^2 I - G^\sim(z) G(z)` (:func:`symplectic_pencil`; ``G~(z) = G(1/z)ᵀ``, so
  :math:`G^\sim(e^{j\theta}) = G(e^{j\theta})^H`), solved by QZ (``scipy.linalg.eig``). The
  Rust kernel takes another route (a Cayley transform to the continuous level set), so the
  two share no method.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg


def frequency_response(A, B, C, D, omega, dt: float | None = None) -> np.ndarray:
    """``G(jω_k)`` (with ``dt``: ``G(e^{jω_k dt})``) for every ``ω_k``, shape
    ``(len(omega), p, m)``, by dense solves."""
    A, B, C, D = (np.asarray(x, dtype=float) for x in (A, B, C, D))
    n = A.shape[0]
    out = np.empty((len(omega), C.shape[0], B.shape[1]), dtype=complex)
    for k, w in enumerate(omega):
        if dt is None and np.isinf(w):
            out[k] = D
        elif dt is None:
            out[k] = C @ np.linalg.solve(1j * w * np.eye(n) - A, B) + D
        else:
            # zI − A = (z − c)I − (A − cI) about the nearer of c = ±1, with z − c formed
            # without cancellation: accurate for poles near z = 1 (fast sampling) and near
            # z = −1 (lightly damped modes at the Nyquist frequency)
            theta = np.remainder(w * dt + np.pi, 2 * np.pi) - np.pi  # in [−π, π)
            c = 1.0 if abs(theta) <= np.pi / 2 else -1.0
            phi = theta if c > 0 else theta - np.copysign(np.pi, theta)  # z = c·e^{jφ}
            z_minus_c = c * (-2.0 * np.sin(phi / 2) ** 2 + 1j * np.sin(phi))
            out[k] = C @ np.linalg.solve(z_minus_c * np.eye(n) - (A - c * np.eye(n)), B) + D
    return out


def sigma(A, B, C, D, omega, dt: float | None = None) -> np.ndarray:
    """Largest singular value of ``G(jω_k)`` (with ``dt``: of ``G(e^{jω_k dt})``) for every ``ω_k``."""
    G = frequency_response(A, B, C, D, omega, dt)
    return np.array([np.linalg.svd(g, compute_uv=False)[0] if g.size else 0.0 for g in G])


def hamiltonian(A, B, C, D, gamma: float) -> np.ndarray:
    """``H(γ)`` of the module docs (requires ``γ > σ_max(D)``)."""
    m, p = B.shape[1], C.shape[0]
    R = gamma**2 * np.eye(m) - D.T @ D
    Ri = np.linalg.inv(R)
    F = A + B @ Ri @ D.T @ C
    return np.block([[F, B @ Ri @ B.T], [-C.T @ (np.eye(p) + D @ Ri @ D.T) @ C, -F.T]])


def _balanced(A, B, C):
    Ab, T = scipy.linalg.matrix_balance(A, permute=False)
    t = np.diag(T)
    return Ab, B / t[:, None], C * t[None, :]


def hinf_norm_bisection(A, B, C, D, tol: float = 1e-10, n_grid: int = 400):
    """``(value, peak_frequency, iterations)`` of ``‖G‖∞`` by bisection.

    ``value`` is an attained σ_max within a relative ``2·tol`` of the norm; ``inf`` for an
    unstable ``A``. ``iterations`` counts Hamiltonian eigenvalue problems.
    """
    A, B, C, D = (np.asarray(x, dtype=float) for x in (A, B, C, D))
    n = A.shape[0]
    sigma_d = np.linalg.svd(D, compute_uv=False)[0] if D.size else 0.0
    if n == 0:
        return sigma_d, 0.0, 0
    poles = np.linalg.eigvals(A)
    if np.max(poles.real) >= 0:
        return np.inf, float(abs(poles[np.argmax(poles.real)].imag)), 0
    A, B, C = _balanced(A, B, C)
    scale = np.abs(poles)
    lo_w, hi_w = max(scale.min(), 1e-12) / 100, scale.max() * 100
    grid = np.concatenate([[0.0], np.geomspace(lo_w, hi_w, n_grid), np.abs(poles)])
    values = sigma(A, B, C, D, grid)
    k = int(np.argmax(values))
    lower, peak = float(values[k]), float(grid[k])
    if sigma_d >= lower:
        lower, peak = sigma_d, np.inf
    if lower == 0.0:
        return 0.0, 0.0, 0

    def witness(gamma):
        """Best (σ, ω) at the midpoints of the crossings of H(γ), or None."""
        lam = np.linalg.eigvals(hamiltonian(A, B, C, D, gamma))
        size = np.abs(lam)
        # Near the peak two crossings merge into a double eigenvalue, which rounding moves
        # off the axis by up to √ε·‖H‖: a generous test, since a spurious crossing only adds
        # a σ evaluation (a midpoint is accepted only where σ reaches γ).
        axis = np.abs(lam.real) <= 1e-6 * size + np.sqrt(np.finfo(float).eps) * size.max()
        w = np.sort(np.abs(lam[axis & (lam.imag >= 0)].imag))
        if w.size == 0:
            return None
        mids = 0.5 * (np.concatenate([[0.0], w[:-1]]) + w)
        s = sigma(A, B, C, D, mids)
        j = int(np.argmax(s))
        return float(s[j]), float(mids[j])

    return _bisect(witness, lower, peak, tol)


def _bisect(witness, lower: float, peak: float, tol: float):
    """``(value, peak, iterations)``: bracket by doubling γ from the attained ``lower``, then
    bisect, with ``witness(γ)`` the best ``(σ, ω)`` at the crossings' midpoints (or None)."""
    iterations = 0
    upper = 2.0 * lower
    while True:
        iterations += 1
        found = witness(upper)
        if found is None or found[0] < upper:
            break
        lower, peak = found
        upper = 2.0 * lower
    while upper - lower > 2 * tol * lower:
        gamma = 0.5 * (lower + upper)
        iterations += 1
        found = witness(gamma)
        if found is not None and found[0] >= gamma:
            lower, peak = found
        else:
            upper = gamma
    return lower, peak, iterations


def symplectic_pencil(A, B, C, D, gamma: float) -> tuple[np.ndarray, np.ndarray]:
    """``(F, E)`` with ``F w = z E w``, ``w = [x; ξ; v]``, iff ``(γ²I − G~(z)G(z)) v = 0``.

    From ``z x = A x + B v``, ``y = C x + D v``, the adjoint ``ξ = z (Aᵀ ξ + Cᵀ y)`` and
    ``γ² v = Bᵀ ξ + Dᵀ y``.
    """
    n, m = B.shape
    Z, I = np.zeros, np.eye
    E = np.block(
        [[I(n), Z((n, n)), Z((n, m))], [-C.T @ C, -A.T, -C.T @ D], [Z((m, n)), Z((m, n)), Z((m, m))]]
    )
    F = np.block(
        [[A, Z((n, n)), B], [Z((n, n)), -I(n), Z((n, m))], [D.T @ C, B.T, D.T @ D - gamma**2 * I(m)]]
    )
    return F, E


def discrete_hinf_norm_bisection(A, B, C, D, dt: float, tol: float = 1e-10, n_grid: int = 2000):
    """``(value, peak_frequency, iterations)`` of ``‖G‖∞`` of a discrete model by bisection.

    ``value`` is an attained ``σ_max(G(e^{jωdt}))`` within a relative ``2·tol`` of the norm
    (``peak_frequency`` in rad/s, ``≤ π/dt``); ``inf`` when a pole has ``|z| ≥ 1``.
    """
    A, B, C, D = (np.asarray(x, dtype=float) for x in (A, B, C, D))
    n = A.shape[0]
    sigma_d = np.linalg.svd(D, compute_uv=False)[0] if D.size else 0.0
    if n == 0:
        return sigma_d, 0.0, 0
    poles = np.linalg.eigvals(A)
    k = int(np.argmax(np.abs(poles)))
    if abs(poles[k]) >= 1:
        return np.inf, float(abs(np.angle(poles[k]))) / dt, 0
    A, B, C = _balanced(A, B, C)
    nyquist = np.pi / dt
    grid = np.concatenate([np.linspace(0.0, nyquist, n_grid), np.abs(np.angle(poles)) / dt])
    values = sigma(A, B, C, D, grid, dt)
    k = int(np.argmax(values))
    lower, peak = float(values[k]), float(grid[k])
    if lower == 0.0:
        return 0.0, 0.0, 0

    def witness(gamma):
        """Best (σ, ω) at the midpoints of the unit-circle crossings of the pencil, or None."""
        F, E = symplectic_pencil(A, B, C, D, gamma)
        lam = scipy.linalg.eig(F, E, right=False)
        lam = lam[np.isfinite(lam)]
        on_circle = np.abs(np.abs(lam) - 1.0) <= 1e-6
        theta = np.sort(np.abs(np.angle(lam[on_circle])))
        if theta.size == 0:
            return None
        edges = np.concatenate([[0.0], theta, [np.pi]])
        mids = 0.5 * (edges[:-1] + edges[1:]) / dt
        s = sigma(A, B, C, D, mids, dt)
        j = int(np.argmax(s))
        return float(s[j]), float(mids[j])

    return _bisect(witness, lower, peak, tol)
