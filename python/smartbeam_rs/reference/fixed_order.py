r"""Twin of ``rust/src/fixed_order.rs``: the HIFOO objective in plain NumPy/SciPy.

Same variables, same values, same gradients as ``smartbeam_rs._core.FixedOrderObjective``,
computed without sharing any code with the Rust kernel:

* closed loop of the plant (``D22 = 0``) and ``u = C_K x_K + D_K y``, ``ẋ_K = A_K x_K + B_K y``,
  built block by block;
* spectral abscissa from ``scipy.linalg.eig`` (left and right vectors),
  :math:`\partial\alpha/\partial M = \mathrm{Re}(\bar u v^T / u^H v)`;
* H∞ norm by plain Hamiltonian bisection on γ (no level-set step), the peak frequency
  polished by a bounded scalar search of :math:`\sigma_{\max}(G(j\omega))`, and its gradient
  :math:`\partial\sigma/\partial A = \mathrm{Re}((C Z^{-1})^H u v^H (Z^{-1} B)^H)`,
  :math:`Z = j\omega I - A`, chained to the controller by finite-dimensional calculus
  (directional derivatives of the closed-loop maps, no hand-derived block formula).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
import scipy.optimize

PHASES = ("stabilize", "hinf")


def unpack(x: np.ndarray, order: int, nu: int, ny: int):
    """``x = [vec(A_K); vec(B_K); vec(C_K); vec(D_K)]`` (row-major blocks) → the four matrices."""
    x = np.asarray(x, dtype=float)
    sizes = [(order, order), (order, ny), (nu, order), (nu, ny)]
    out, offset = [], 0
    for r, c in sizes:
        out.append(x[offset : offset + r * c].reshape(r, c))
        offset += r * c
    if offset != x.size:
        raise ValueError(f"x: expected {offset} entries, got {x.size}")
    return tuple(out)


def closed_loop(plant: dict, AK, BK, CK, DK):
    """Closed-loop ``(A, B, C, D)`` of the lower LFT (``D22 = 0``)."""
    A, B1, B2 = plant["A"], plant["B1"], plant["B2"]
    C1, C2, D11, D12, D21 = plant["C1"], plant["C2"], plant["D11"], plant["D12"], plant["D21"]
    Acl = np.block([[A + B2 @ DK @ C2, B2 @ CK], [BK @ C2, AK]])
    Bcl = np.vstack([B1 + B2 @ DK @ D21, BK @ D21])
    Ccl = np.hstack([C1 + D12 @ DK @ C2, D12 @ CK])
    Dcl = D11 + D12 @ DK @ D21
    return Acl, Bcl, Ccl, Dcl


def spectral_abscissa(M: np.ndarray) -> tuple[float, np.ndarray]:
    """``max Re λ(M)`` and its gradient ``Re(conj(u) vᵀ / (uᴴ v))``."""
    if M.shape[0] == 0:
        return -np.inf, np.zeros((0, 0))
    w, vl, vr = scipy.linalg.eig(M, left=True, right=True)
    k = int(np.argmax(w.real))
    u, v = vl[:, k], vr[:, k]
    grad = np.real(np.outer(u.conj(), v) / (u.conj() @ v))
    return float(w[k].real), grad


def _sigma(A, B, C, D, omega):
    n = A.shape[0]
    G = C @ np.linalg.solve(1j * omega * np.eye(n) - A, B) + D
    return np.linalg.svd(G, compute_uv=False)[0]


def hinf_norm(A, B, C, D, tol: float = 1e-10) -> tuple[float, float]:
    """``(‖G‖∞, peak frequency)`` by Hamiltonian bisection; ``(inf, nan)`` if ``A`` is unstable."""
    n = A.shape[0]
    if n and np.max(np.linalg.eigvals(A).real) >= 0:
        return np.inf, np.nan
    d_norm = np.linalg.svd(D, compute_uv=False)[0] if D.size else 0.0
    if n == 0:
        return float(d_norm), np.inf
    eig_abs = np.abs(np.linalg.eigvals(A))
    candidates = np.concatenate([[0.0], eig_abs[eig_abs > 0]])
    sigmas = [_sigma(A, B, C, D, w) for w in candidates]
    lo, peak = max(sigmas), float(candidates[int(np.argmax(sigmas))])
    if d_norm >= lo:
        lo, peak = d_norm, np.inf
    lo = max(lo, 1e-300)
    hi = 2.0 * lo
    while True:
        crossing = _has_imaginary_eigenvalues(A, B, C, D, hi)
        if crossing is None or crossing.size == 0:
            break
        hi *= 2.0
    frequencies = None
    while hi - lo > tol * lo:
        mid = 0.5 * (lo + hi)
        crossing = _has_imaginary_eigenvalues(A, B, C, D, mid)
        if crossing is not None and crossing.size:
            lo, frequencies = mid, crossing
        else:
            hi = mid
    if frequencies is not None:
        # The peak lies between crossings of the last feasible level: polish it.
        best = peak
        best_value = _sigma(A, B, C, D, peak) if np.isfinite(peak) else d_norm
        for w in np.unique(frequencies):
            res = scipy.optimize.minimize_scalar(
                lambda t: -_sigma(A, B, C, D, t),
                bounds=(w * (1 - 1e-3), w * (1 + 1e-3) + 1e-12),
                method="bounded",
                options={"xatol": 1e-12 * max(w, 1e-12)},
            )
            if -res.fun > best_value:
                best, best_value = float(res.x), -res.fun
        peak = best
        lo = max(lo, best_value)
    return float(lo), float(peak)


def _has_imaginary_eigenvalues(A, B, C, D, gamma):
    """Imaginary-axis eigenvalue frequencies (≥ 0) of the Hamiltonian at level γ, or None."""
    R = gamma**2 * np.eye(D.shape[1]) - D.T @ D
    if np.min(np.linalg.eigvalsh(R)) <= 0:
        return None
    Ri = np.linalg.inv(R)
    Ae = A + B @ Ri @ D.T @ C
    H = np.block(
        [
            [Ae, B @ Ri @ B.T],
            [-C.T @ (np.eye(C.shape[0]) + D @ Ri @ D.T) @ C, -Ae.T],
        ]
    )
    lam = np.linalg.eigvals(H)
    # Loose test (eigenvalues of a badly scaled H carry errors ~ eps·‖H‖), then confirm:
    # σ_max(G(jω)) ≥ γ at a candidate or between two of them iff level γ is crossed.
    loose = 1e-6 * (1.0 + np.abs(lam)) + 1e-13 * np.linalg.norm(H)
    candidates = np.unique(np.abs(lam[np.abs(lam.real) < loose].imag))
    points = np.concatenate([candidates, 0.5 * (candidates[1:] + candidates[:-1])])
    if any(_sigma(A, B, C, D, w) >= gamma for w in points):
        return candidates
    return np.zeros(0)


def hinf_gradient(A, B, C, D, omega):
    """Gradient of ``σ_max(G(jω))`` w.r.t. ``(A, B, C, D)``."""
    if not np.isfinite(omega):
        U, _, Vh = np.linalg.svd(D)
        uv = np.outer(U[:, 0], Vh[0])
        return np.zeros_like(A), np.zeros_like(B), np.zeros_like(C), uv
    n = A.shape[0]
    Z = 1j * omega * np.eye(n) - A
    CZ = C @ np.linalg.inv(Z)
    ZB = np.linalg.solve(Z, B)
    G = CZ @ B + D
    U, _, Vh = np.linalg.svd(G)
    uvh = np.outer(U[:, 0], Vh[0])  # u vᴴ (Vh[0] is vᴴ)
    gA = np.real(CZ.conj().T @ uvh @ ZB.conj().T)
    gB = np.real(CZ.conj().T @ uvh)
    gC = np.real(uvh @ ZB.conj().T)
    gD = np.real(uvh)
    return gA, gB, gC, gD


class Objective:
    """NumPy twin of ``smartbeam_rs._core.FixedOrderObjective``.

    Parameters
    ----------
    A, B1, B2, C1, C2, D11, D12, D21, D22 : ndarray
        The generalized plant; ``D22`` must be zero.
    order : int
    eps : float
        Weight of ``‖K‖∞`` in phase 2.
    """

    def __init__(
        self,
        A,
        B1,
        B2,
        C1,
        C2,
        D11,
        D12,
        D21,
        D22,
        order,
        eps=0.0,
        stable_controller=True,
        controller_scaling=None,
    ):
        if np.any(np.asarray(D22) != 0):
            raise ValueError("D22: must be zero")
        self.plant = {
            "A": np.asarray(A, float),
            "B1": np.asarray(B1, float),
            "B2": np.asarray(B2, float),
            "C1": np.asarray(C1, float),
            "C2": np.asarray(C2, float),
            "D11": np.asarray(D11, float),
            "D12": np.asarray(D12, float),
            "D21": np.asarray(D21, float),
        }
        self.order, self.eps = int(order), float(eps)
        self.stable_controller = bool(stable_controller)
        self.nu, self.ny = self.plant["B2"].shape[1], self.plant["C2"].shape[0]
        self.n_variables = (self.order + self.nu) * (self.order + self.ny)
        su, sy = controller_scaling if controller_scaling else (np.ones(self.nu), np.ones(self.ny))
        self.su, self.sy = np.asarray(su, float), np.asarray(sy, float)

    def _chain(self, grads):
        """Gradient w.r.t. x of ``Σ ⟨G_M, M(x)⟩`` for the closed-loop maps (they are affine in x)."""
        x0 = np.zeros(self.n_variables)
        base = closed_loop(self.plant, *unpack(x0, self.order, self.nu, self.ny))
        out = np.empty(self.n_variables)
        for i in range(self.n_variables):
            e = np.zeros(self.n_variables)
            e[i] = 1.0
            mats = closed_loop(self.plant, *unpack(e, self.order, self.nu, self.ny))
            out[i] = sum(
                np.sum(g * (m - b)) for g, m, b in zip(grads, mats, base, strict=True) if g is not None
            )
        return out

    def evaluate(self, x, phase, warm_frequency=None):
        """``(value, gradient, peak_frequency)`` of the phase's objective at ``x``."""
        if phase not in PHASES:
            raise ValueError(f"phase: must be one of {PHASES}, got {phase!r}")
        AK, BK, CK, DK = unpack(x, self.order, self.nu, self.ny)
        Acl, Bcl, Ccl, Dcl = closed_loop(self.plant, AK, BK, CK, DK)
        a_cl, g_cl = spectral_abscissa(Acl)
        a_k, g_k = spectral_abscissa(AK) if self.stable_controller else (-np.inf, np.zeros((0, 0)))
        if phase == "stabilize":
            if self.order > 0 and a_k > a_cl:
                grad = np.concatenate([g_k.ravel(), np.zeros(self.n_variables - g_k.size)])
                return a_k, grad, np.nan
            return a_cl, self._chain([g_cl, None, None, None]), np.nan
        if a_cl >= 0 or a_k >= 0:
            return np.inf, np.zeros(self.n_variables), np.nan
        value, peak = hinf_norm(Acl, Bcl, Ccl, Dcl)
        if self.eps > 0:
            su, sy = self.su[:, None], self.sy[None, :]
            Ks = (AK, BK * sy, su * CK, su * DK * sy)
            k_norm, k_peak = hinf_norm(*Ks)
            if self.eps * k_norm > value:
                gA, gB, gC, gD = hinf_gradient(*Ks, k_peak)
                grads = (gA, gB * sy, su * gC, su * gD * sy)
                grad = self.eps * np.concatenate([g.ravel() for g in grads])
                return self.eps * k_norm, grad, peak
        grads = hinf_gradient(Acl, Bcl, Ccl, Dcl, peak)
        return value, self._chain(list(grads)), peak

    def peaks(self, x, frequencies, window=0.05):
        """``(frequencies, values, gradients)`` of the phase-2 pieces: the maximum of
        ``σ_max(T_zw(jω))`` over ``ln ω`` within ``window`` of each start (bounded Brent;
        ``0`` and ``∞`` stay), with the gradient there chained to ``x``."""
        Acl, Bcl, Ccl, Dcl = closed_loop(self.plant, *unpack(x, self.order, self.nu, self.ny))
        sigma = _sigma_at(Acl, Bcl, Ccl, Dcl)
        omegas, values, grads = [], [], []
        for w in frequencies:
            if 0 < w < np.inf:
                res = scipy.optimize.minimize_scalar(
                    lambda lw: -sigma(np.exp(lw)),
                    bounds=(np.log(w) - window, np.log(w) + window),
                    method="bounded",
                    options={"xatol": 1e-12},
                )
                w = float(np.exp(res.x))
            omegas.append(w)
            values.append(sigma(w))
            grads.append(self._chain(list(hinf_gradient(Acl, Bcl, Ccl, Dcl, w))))
        return np.array(omegas), np.array(values), np.array(grads).reshape(len(omegas), self.n_variables)


def _sigma_at(A, B, C, D):
    """``ω ↦ σ_max(G(jω))`` (``D``'s at ``ω = ∞``)."""
    return lambda w: float(np.linalg.norm(D, 2)) if np.isinf(w) else float(_sigma(A, B, C, D, w))


class FamilyObjective:
    """NumPy twin of ``smartbeam_rs._core.FamilyObjective``: the maximum of :class:`Objective`
    over the plants, the gradient of the first plant reaching it.

    Parameters
    ----------
    plants : list of list of ndarray
        ``[A, B1, B2, C1, C2, D11, D12, D21, D22]`` per plant.
    order, eps, stable_controller, controller_scaling
        As for :class:`Objective`.
    """

    def __init__(self, plants, order, eps=0.0, stable_controller=True, controller_scaling=None):
        self.objectives = [
            Objective(
                A,
                B1,
                B2,
                C1,
                C2,
                D11,
                D12,
                D21,
                D22,
                order,
                eps=eps,
                stable_controller=stable_controller,
                controller_scaling=controller_scaling,
            )
            for A, B1, B2, C1, C2, D11, D12, D21, D22 in plants
        ]
        self.n_variables = self.objectives[0].n_variables

    def plant_values(self, x, phase):
        """Every plant's objective value."""
        return np.array([o.evaluate(x, phase)[0] for o in self.objectives])

    def evaluate(self, x, phase):
        """``(value, gradient, peak_frequencies)``: the maximum, its plant's gradient, every peak."""
        results = [o.evaluate(x, phase) for o in self.objectives]
        active = int(np.argmax([r[0] for r in results]))
        return results[active][0], results[active][1], np.array([r[2] for r in results])

    def peaks(self, x, plants, frequencies):
        """The pieces of ``plants[i]`` from ``frequencies[i]`` (:meth:`Objective.peaks`), in order."""
        out = [self.objectives[j].peaks(x, [w]) for j, w in zip(plants, frequencies, strict=True)]
        return tuple(np.concatenate([o[k] for o in out]) for k in range(3))
