r"""Brute-force twins of :mod:`smartbeam_rs.mu` for small problems.

* :func:`real_mu_brute_force`: real μ with scalar real blocks of size 1 (:math:`k \le 3`), by a
  dense grid over the boundary of the box. Along a direction :math:`q`
  (:math:`\max_i |q_i| = 1`) the smallest :math:`t > 0` with
  :math:`\det(I - tM\operatorname{diag}(q)) = 0` is :math:`1/\lambda` for a real eigenvalue
  :math:`\lambda > 0` of :math:`M\operatorname{diag}(q)`, so
  :math:`\mu = \max_q \rho_R(M\operatorname{diag}(q))`. For real :math:`M` real eigenvalues are
  read off each grid point; for complex :math:`M` they exist only on a hypersurface of
  directions, located by the sign changes of :math:`\operatorname{Im}\lambda` along the grid
  lines of each face and refined by bisection. A grid maximum: at most μ, converging from below.
* :func:`lmi_upper_bound`: the D–G LMI solved as a semidefinite programme by Clarabel
  (complex Hermitian constraints in real symmetric form), bisection on β — the textbook route,
  for small problems only (it needs ``clarabel``, a test dependency).

Shares no code with the fast path.
"""

from __future__ import annotations

import itertools

import numpy as np


def _face_points(k: int, n_grid: int) -> list[np.ndarray]:
    """For each face of [-1, 1]^k, its grid lines: arrays of points (n_grid, k)."""
    axis = np.linspace(-1.0, 1.0, n_grid)
    lines = []
    for fixed in range(k):
        for sign in (-1.0, 1.0):
            free = [i for i in range(k) if i != fixed]
            if not free:
                lines.append(np.array([[sign]]))
                continue
            # lines along each free axis, the other free axes on the grid
            for along in free:
                others = [i for i in free if i != along]
                for values in itertools.product(axis, repeat=len(others)):
                    pts = np.zeros((n_grid, k))
                    pts[:, fixed] = sign
                    pts[:, along] = axis
                    for i, v in zip(others, values, strict=True):
                        pts[:, i] = v
                    lines.append(pts)
    return lines


def _largest_real_eigenvalue(M: np.ndarray, q: np.ndarray) -> float:
    lam = np.linalg.eigvals(M * q[None, :])
    real = lam[np.abs(lam.imag) <= 1e-12 * (1.0 + np.abs(lam))]
    return float(np.max(np.abs(real.real))) if real.size else 0.0


def _crossings_on_line(M: np.ndarray, pts: np.ndarray, bisections: int = 40) -> float:
    """max |Re λ| over the points of a line where an eigenvalue of M diag(q) turns real."""
    lams = [np.linalg.eigvals(M * q[None, :]) for q in pts]
    tiny = 1e-10 * (1.0 + np.abs(M).max())  # zero eigenvalues (a zero q_i) cross trivially
    best = 0.0
    for j in range(len(pts) - 1):
        lam0, lam1 = lams[j], lams[j + 1]
        for e0 in lam0:
            e1 = lam1[np.argmin(np.abs(lam1 - e0))]
            if e0.imag == 0 or e0.imag * e1.imag > 0 or abs(e0) < tiny or abs(e1) < tiny:
                continue
            a, b, ea = 0.0, 1.0, e0
            for _ in range(bisections):
                mid = 0.5 * (a + b)
                lm = np.linalg.eigvals(M * (pts[j] + mid * (pts[j + 1] - pts[j]))[None, :])
                em = lm[np.argmin(np.abs(lm - ea))]
                if em.imag * ea.imag > 0:
                    a, ea = mid, em
                else:
                    b = mid
            if abs(ea) >= tiny:
                best = max(best, abs(ea.real))
    return best


def real_mu_brute_force(M, n_grid: int = 81) -> float:
    """Real μ of ``M`` for ``k = M.shape[0] ≤ 3`` real scalar blocks of size 1 (grid maximum)."""
    M = np.asarray(M, dtype=complex)
    k = M.shape[0]
    if k > 3:
        raise ValueError("real_mu_brute_force: at most 3 parameters")
    real = not np.any(M.imag)
    best = 0.0
    for pts in _face_points(k, n_grid):
        if real:
            best = max(best, max(_largest_real_eigenvalue(M.real, q) for q in pts))
        else:
            best = max(best, _crossings_on_line(M, pts))
    return best


def lmi_upper_bound(M, structure, rtol: float = 1e-6) -> float:
    r"""min β with :math:`M^*DM + j(GM - M^*G) \preceq \beta^2 D`, by Clarabel and bisection.

    ``structure`` is a sequence of ``(kind, size)`` with square blocks. The feasibility problem
    at :math:`t = \beta^2` asks for :math:`tD - M^*DM - j(GM - M^*G) \succeq 0`,
    :math:`D \succeq I` (by homogeneity), in real symmetric form
    :math:`\begin{bmatrix} \operatorname{Re} H & -\operatorname{Im} H \\ \operatorname{Im} H &
    \operatorname{Re} H \end{bmatrix}`.
    """
    import clarabel
    import scipy.sparse as sp

    M = np.asarray(M, dtype=complex)
    n = M.shape[0]

    def real_form(H):
        return np.block([[H.real, -H.imag], [H.imag, H.real]])

    def svec_index(N):
        # Clarabel's PSD triangle: the upper triangle column by column, off-diagonals × √2
        pairs = [(i, j) for j in range(N) for i in range(j + 1)]
        rows, cols = (np.array(v) for v in zip(*pairs, strict=True))
        return rows, cols, np.where(rows == cols, 1.0, np.sqrt(2.0))

    def hermitian_basis(r):
        basis = []
        for i in range(r):
            E = np.zeros((r, r), complex)
            E[i, i] = 1
            basis.append(E)
        for i, j in itertools.combinations(range(r), 2):
            E = np.zeros((r, r), complex)
            E[i, j] = E[j, i] = 1
            basis.append(E)
            E = np.zeros((r, r), complex)
            E[i, j], E[j, i] = 1j, -1j
            basis.append(E)
        return basis

    d_mats, g_mats, owner = [], [], []
    offset = 0
    for index, (kind, r) in enumerate(structure):
        basis = [np.eye(r, dtype=complex)] if kind == "full" else hermitian_basis(r)
        for E in basis:
            Z = np.zeros((n, n), complex)
            Z[offset : offset + r, offset : offset + r] = E
            d_mats.append(Z)
            owner.append(index)
        if kind == "real":
            for E in hermitian_basis(r):
                Z = np.zeros((n, n), complex)
                Z[offset : offset + r, offset : offset + r] = E
                g_mats.append(Z)
        offset += r
    rows, cols, scale = svec_index(2 * n)
    n_var = len(d_mats) + len(g_mats)
    part_a = np.array(
        [real_form(M.conj().T @ E @ M)[rows, cols] * scale for E in d_mats]
        + [real_form(1j * (E @ M - M.conj().T @ E))[rows, cols] * scale for E in g_mats]
    ).T
    part_d = np.array(
        [real_form(E)[rows, cols] * scale for E in d_mats] + [np.zeros(rows.size)] * len(g_mats)
    ).T
    blocks, rhs, cones = [], [], []
    offset = 0
    for index, (_, r) in enumerate(structure):
        br, bc, bs = svec_index(2 * r)
        rows_block = np.zeros((br.size, n_var))
        for j, E in enumerate(d_mats):
            if owner[j] == index:
                rows_block[:, j] = -real_form(E[offset : offset + r, offset : offset + r])[br, bc] * bs
        blocks.append(rows_block)
        rhs.append(-np.eye(2 * r)[br, bc] * bs)
        cones.append(clarabel.PSDTriangleConeT(2 * r))
        offset += r

    def feasible(t):
        A = sp.csc_matrix(np.vstack([-(t * part_d - part_a), *blocks]))
        b = np.concatenate([np.zeros(rows.size), *rhs])
        settings = clarabel.DefaultSettings()
        settings.verbose = False
        solver = clarabel.DefaultSolver(
            sp.csc_matrix((n_var, n_var)),
            np.zeros(n_var),
            A,
            b,
            [clarabel.PSDTriangleConeT(2 * n), *cones],
            settings,
        )
        return str(solver.solve().status) == "Solved"

    lo, hi = 0.0, float(np.linalg.norm(M, 2)) ** 2 * (1 + 1e-9)
    while hi - lo > rtol * hi:
        mid = 0.5 * (lo + hi)
        if feasible(mid):
            hi = mid
        else:
            lo = mid
    return float(np.sqrt(hi))
