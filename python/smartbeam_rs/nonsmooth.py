r"""Nonsmooth, nonconvex minimisation: BFGS with a weak Wolfe line search and gradient sampling.

The functions minimised here (a spectral abscissa, an H∞ norm) are locally Lipschitz and
smooth almost everywhere, but not at their minimisers. Two methods (the HANSO pair of
Lewis & Overton) cope:

* **BFGS** (Lewis & Overton, *Nonsmooth optimization via quasi-Newton methods*, 2013): the
  standard inverse-Hessian update :math:`H \leftarrow (I - \rho s y^T) H (I - \rho y s^T) +
  \rho s s^T`, :math:`\rho = 1/s^T y`, with the **weak Wolfe** line search
  (:func:`weak_wolfe`): find :math:`t` with :math:`f(x + td) < f(x) + c_1 t\,\nabla f^T d`
  and :math:`\nabla f(x + td)^T d \ge c_2 \nabla f^T d` by doubling and bisection,
  :math:`c_1 = 0`, :math:`c_2 = 1/2`; infinite values fail the first test.
* **Gradient sampling** (Burke, Lewis & Overton, 2005; :func:`gradient_sampling`): sample
  gradients in a ball of radius :math:`\epsilon` around :math:`x` and step along minus the
  smallest vector :math:`d` of their convex hull (:func:`min_norm_element`).
* **SQP on the peaks** (:class:`PeakSQP`, the tangent program of Apkarian & Noll,
  *Nonsmooth H∞ synthesis*, 2006, with a quasi-Newton metric): an H∞ norm is the maximum
  :math:`f = \max_i f_i` of smooth pieces, the local maxima over frequency of
  :math:`\sigma_{\max}`; stepping on a model of the near-active pieces converges where BFGS
  on :math:`f` alone creeps along the kinks.

Their line searches evaluate trial points through :func:`trial`: an objective with
``bounded(x, bound)`` may return any value ``≥ bound`` for a point it rejects (the H∞ kernel
then stops at the first frequency reaching the bound: no Hamiltonian test, no gradient).

The optimality measure of BFGS and gradient sampling is :math:`\|d\|`, the norm of the min-norm element of the
gradients gathered within ``evaldist`` of the point (HIFOO's stopping test,
:math:`\|d\| \le` ``normtol``).

An objective is any callable ``x ↦ (f, ∇f)``; gradient sampling also needs
``batch(xs) ↦ (fs, gs)`` (evaluate many points in one call), and :class:`PeakSQP` the pieces
(see there). :class:`Budget` shares a
deadline and a stop flag between threads; an objective calls :meth:`Budget.check`, which
raises :class:`Stopped`.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import numpy as np

#: Optimality tolerance on the min-norm element of the sampled gradients (HIFOO's normtol).
NORMTOL = 1e-3
#: Sampling radius of the optimality measure (HIFOO's evaldist).
EVALDIST = 1e-3
#: Weak Wolfe constants (Lewis–Overton): sufficient decrease and curvature.
WOLFE_C1, WOLFE_C2 = 0.0, 0.5
#: Halvings of a weak Wolfe step through unstable (infinite) trial points, besides its 30
#: bisections of finite ones.
WOLFE_UNSTABLE = 100
#: Iteration limits of BFGS (per phase and start) and of gradient sampling.
BFGS_MAXIT, GS_MAXIT = 1000, 100
BFGS_NORMTOL = 1e-6
#: BFGS stops when its last ``BFGS_WINDOW`` iterations gained less than ``BFGS_STALL``
#: (relative) in all.
BFGS_WINDOW, BFGS_STALL = 50, 1e-4
#: Gradient sampling stops when its last ``GS_WINDOW`` iterations gained less than
#: ``GS_STALL`` (relative) in all.
GS_WINDOW, GS_STALL = 5, 1e-4
#: :class:`PeakSQP`: pieces within ``SQP_BAND`` (relative) of the maximum enter the model, at
#: most ``SQP_PIECES`` of them; it stops when the model's decrease is below ``SQP_TOL·|f|``,
#: when its last ``SQP_WINDOW`` iterations gained less than ``SQP_STALL·|f|``, after
#: ``SQP_NULL_STEPS`` consecutive line searches that found no decrease, or ``SQP_MAXIT``.
SQP_BAND, SQP_PIECES = 0.05, 12
SQP_TOL, SQP_WINDOW, SQP_STALL = 1e-8, 10, 1e-5
SQP_NULL_STEPS, SQP_MAXIT = 5, 300
#: Sufficient-decrease fraction of the model's predicted decrease; the halvings of a step
#: with finite values before a null step (those into instability are not counted, down to
#: ``SQP_SMALLEST_STEP``).
SQP_ARMIJO, SQP_HALVINGS, SQP_SMALLEST_STEP = 0.1, 8, 1e-12


class Stopped(Exception):
    """The time budget ran out or the user interrupted the search."""


class Budget:
    """Shared deadline and stop flag of one optimisation (possibly over several threads)."""

    def __init__(self, max_time: float | None):
        self.start = time.perf_counter()
        self.deadline = np.inf if max_time is None else self.start + max_time
        self.stop = threading.Event()
        self.reason = ""

    def check(self) -> None:
        if self.stop.is_set():
            raise Stopped
        if time.perf_counter() > self.deadline:
            self.reason = self.reason or "max_time"
            self.stop.set()
            raise Stopped

    def elapsed(self) -> float:
        return time.perf_counter() - self.start

    def remaining(self) -> float | None:
        """Seconds left (``None``: no deadline), for a budget handed to another process."""
        return None if self.deadline == np.inf else self.deadline - time.perf_counter()


def min_norm_element(G: np.ndarray) -> np.ndarray:
    """Smallest-norm vector of the convex hull of the rows of ``G`` (Wolfe's algorithm).

    Parameters
    ----------
    G : ndarray, shape (m, n)

    Returns
    -------
    ndarray, shape (n,)
        :math:`\\arg\\min \\{\\|G^T\\lambda\\| : \\lambda \\ge 0, \\sum\\lambda = 1\\}`.
    """
    G = np.asarray(G, dtype=float)
    return simplex_qp(G @ G.T, np.zeros(G.shape[0])) @ G


def simplex_qp(Q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Minimiser of :math:`\\tfrac12 \\lambda^T Q \\lambda + r^T \\lambda` over the unit simplex
    (Wolfe's active-set algorithm; :math:`Q` symmetric positive semidefinite).

    Grows a face :math:`S` from the best vertex: on :math:`S` the KKT system
    :math:`Q_{SS}\\lambda_S + \\mu 1 = -r_S`, :math:`1^T\\lambda_S = 1` is solved, moving back to
    the boundary (and dropping vertices) while a weight is not positive; a vertex :math:`j`
    joins while :math:`(Q\\lambda + r)_j` is below :math:`\\lambda^T(Q\\lambda + r)`.

    Returns
    -------
    ndarray, shape (m,)
        The weights :math:`\\lambda \\ge 0`, :math:`\\sum \\lambda = 1`.
    """
    Q, r = np.asarray(Q, dtype=float), np.asarray(r, dtype=float)
    m = Q.shape[0]
    scale = max(1.0, float(np.max(np.diag(Q))))
    tol = 1e-12 * scale
    S = [int(np.argmin(0.5 * np.diag(Q) + r))]
    lam: np.ndarray = np.ones(1)
    for _ in range(5 * m + 20):
        grad = Q[:, S] @ lam + r
        j = int(np.argmin(grad))
        if grad[j] >= lam @ grad[S] - tol or j in S:
            break
        S.append(j)
        lam = np.append(lam, 0.0)
        for _ in range(len(S) + 1):
            k = len(S)
            kkt = np.zeros((k + 1, k + 1))
            kkt[:k, :k] = Q[np.ix_(S, S)]
            kkt[:k, k] = kkt[k, :k] = 1.0
            rhs = np.zeros(k + 1)
            rhs[:k] = -r[S]
            rhs[k] = 1.0
            mu = np.linalg.lstsq(kkt, rhs, rcond=None)[0][:k]
            if np.all(mu > 1e-14):
                lam = mu
                break
            mask = mu <= 1e-14
            ratio = lam[mask] / np.maximum(lam[mask] - mu[mask], 1e-300)
            theta = min(1.0, float(np.min(ratio)))
            lam = lam + theta * (mu - lam)
            keep = lam > 1e-14
            S = [s for s, kp in zip(S, keep, strict=True) if kp]
            lam = lam[keep] / np.sum(lam[keep])
    out = np.zeros(m)
    out[S] = lam
    return out


def trial(fun, x, bound):
    """``fun(x)``, through ``fun.bounded(x, bound)`` when the objective has it: a line search's
    trial point is accepted only below ``bound``, and a rejected one needs neither its exact
    value nor its gradient (any value ``≥ bound`` will do)."""
    bounded = getattr(fun, "bounded", None)
    return fun(x) if bounded is None else bounded(x, bound)


def weak_wolfe(
    fun, x0, f0, g0, d, c1=WOLFE_C1, c2=WOLFE_C2, max_bisect=30, max_expand=30, max_unstable=WOLFE_UNSTABLE
):
    """Weak Wolfe line search for nonsmooth functions (Lewis & Overton, 2013).

    Finds ``t`` with ``f(x0 + t d) < f0 + c1 t g0ᵀd`` and ``g(x0 + t d)ᵀd ≥ c2 g0ᵀd`` by
    doubling until bracketed, then bisection; ``inf`` values fail the first test. A
    bisection from an ``inf`` trial (an unstable loop: the step is only too long) counts
    against ``max_unstable``, not ``max_bisect``: the first step ``-∇f`` of a start with
    ``‖∇f‖ ~ 10⁸`` needs some 35 of them.
    Returns ``(t, x, f, g, status)``: 0 both conditions hold, 1 only sufficient decrease
    (the last such point), 2 no decrease found.
    """
    alpha, beta, t = 0.0, np.inf, 1.0
    g0d = float(g0 @ d)
    best = None
    n_bisect = n_expand = n_unstable = 0
    while True:
        x = x0 + t * d
        bound = f0 + c1 * t * g0d
        f, g = trial(fun, x, bound)
        if not np.isfinite(f) or f >= bound:
            beta = t
        else:
            best = (t, x, f, g)
            if g @ d < c2 * g0d:
                alpha = t
            else:
                return t, x, f, g, 0
        if beta < np.inf:
            if np.isfinite(f):
                n_bisect += 1
            else:
                n_unstable += 1
            if n_bisect > max_bisect or n_unstable > max_unstable:
                break
            t = 0.5 * (alpha + beta)
        else:
            if n_expand >= max_expand:
                break
            t = 2.0 * alpha
            n_expand += 1
    if best is not None:
        return (*best, 1)
    return 0.0, x0, f0, g0, 2


@dataclass
class OptimizationResult:
    """Where one optimisation run ended."""

    x: np.ndarray
    f: float
    g: np.ndarray
    measure: float
    reason: str
    iterations: int
    history: list


class _Resumable:
    """A resumable run's common state: ``x, f, g``, ``measure``, ``reason`` (empty while it
    runs), ``it`` of ``maxit``, ``history`` and a progress callback ``tick(fraction)``."""

    x: np.ndarray
    f: float
    g: np.ndarray
    measure: float
    reason: str
    it: int
    maxit: int
    history: list
    tick: object
    #: The progress already made when this run started (a run continuing another's).
    progress_from: float = 0.0

    @property
    def progress(self) -> float:
        """The fraction of the work done, from ``progress_from`` to 1 at ``maxit``."""
        return self.progress_from + (1.0 - self.progress_from) * self.it / self.maxit

    def _report(self) -> None:
        if self.tick is not None:
            self.tick(self.progress)  # type: ignore[operator]

    @property
    def finished(self) -> bool:
        return bool(self.reason)

    def __getstate__(self) -> dict:
        """The iteration's state without the progress callback (a run sent to another process)."""
        return {**self.__dict__, "tick": None}

    def result(self) -> OptimizationResult:
        return OptimizationResult(
            self.x, self.f, self.g, self.measure, self.reason or "maxit", self.it, self.history
        )


class BFGS(_Resumable):
    """BFGS for nonsmooth functions (Lewis & Overton), HANSO's stopping test; resumable.

    Stops when ``f < target``, when the min-norm element of the gradients at the recent
    iterates within ``evaldist`` of ``x`` has norm ≤ ``BFGS_NORMTOL·|f|`` (relative, so that
    objectives whose infimum is 0 are still driven down), when the line search finds no
    decrease, when the last ``BFGS_WINDOW`` iterations decreased ``f`` by less than
    ``BFGS_STALL·|f|`` in all, or after ``maxit`` iterations. :meth:`run` advances it up to a given
    iteration count, so that several starts can be raced and only the promising ones
    continued.
    """

    def __init__(self, fun, x, f, g, *, maxit, target=-np.inf, evaldist=EVALDIST, tick=None):
        self.fun, self.maxit, self.target, self.evaldist, self.tick = fun, maxit, target, evaldist, tick
        n = x.size
        self.x, self.f, self.g = x, f, g
        self.H = np.eye(n)
        self.ngrad = max(1, min(100, 2 * n, n + 10))
        self.bundle_x, self.bundle_g = [x], [g]
        self.measure = float(np.linalg.norm(g))
        self.history = [f]
        self.reason = ""
        self.it = 0

    def run(self, until: int) -> OptimizationResult:
        """Iterates until iteration ``min(until, maxit)`` or a stopping test holds."""
        n = self.x.size
        x, f, g, H = self.x, self.f, self.g, self.H
        while not self.reason and self.it < min(until, self.maxit):
            if f < self.target:
                self.reason = "target"
                break
            if self.measure <= BFGS_NORMTOL * abs(f):
                self.reason = "converged"
                break
            self.it += 1
            p = -H @ g
            if not g @ p < 0:
                H = np.eye(n)
                p = -g
            _, xn, fn, gn, status = weak_wolfe(self.fun, x, f, g, p)
            if status == 2:
                self.reason = "linesearch"
                break
            s, y = xn - x, gn - g
            x, f, g = xn, fn, gn
            self.x, self.f, self.g = x, f, g
            self.history.append(f)
            h = self.history
            if len(h) > BFGS_WINDOW and h[-1 - BFGS_WINDOW] - f <= BFGS_STALL * abs(f):
                self.reason = "stalled"
            sty = float(s @ y)
            if sty > 0:
                if self.it == 1:
                    H = (sty / float(y @ y)) * np.eye(n)
                rho = 1.0 / sty
                Hy = H @ y
                H = (
                    H
                    - rho * (np.outer(s, Hy) + np.outer(Hy, s))
                    + (rho * rho * float(y @ Hy) + rho) * np.outer(s, s)
                )
            self.H = H
            self.bundle_x.append(x)
            self.bundle_g.append(g)
            near = [
                i for i in range(len(self.bundle_x)) if np.linalg.norm(self.bundle_x[i] - x) <= self.evaldist
            ][-self.ngrad :]
            self.bundle_x = [self.bundle_x[i] for i in near]
            self.bundle_g = [self.bundle_g[i] for i in near]
            self.measure = float(np.linalg.norm(min_norm_element(np.array(self.bundle_g))))
            self._report()
        if self.it >= self.maxit:
            self.reason = self.reason or "maxit"
        return self.result()


class PeakSQP(_Resumable):
    r"""SQP on the smooth pieces of a maximum, :math:`f = \max_i f_i`; resumable like :class:`BFGS`.

    The pieces of an H∞ norm are the local maxima over frequency of :math:`\sigma_{\max}`,
    named by keys ``(source, frequency)`` (``source``: the plant of a family). At ``x`` the
    model holds the pieces within ``SQP_BAND·|f|`` of :math:`f`, with values :math:`f_i` and
    gradients :math:`g_i` (the columns of :math:`G`). The step solves the tangent program

    .. math:: \min_d\ \max_i\,(f_i + g_i^T d) + \tfrac12 d^T H^{-1} d,

    through its dual on the simplex (:func:`simplex_qp`):
    :math:`\min_\lambda \tfrac12 \lambda^T G^T H G \lambda + \sum_i \lambda_i (f - f_i)`,
    :math:`d = -H G\lambda`. It backtracks along :math:`d` until
    :math:`f(x + td) < f + c\,t\,\Delta` (``SQP_ARMIJO``), :math:`\Delta = \max_i(f_i +
    g_i^T d) - f < 0` the model's decrease (halving through unstable trial points). When
    ``SQP_HALVINGS`` finite trials fail to decrease :math:`f`, a piece the model lacks has
    risen: the peaks of the trial points join the model and the step is solved again (a null
    step). :math:`H` is the BFGS inverse-Hessian update of the
    Lagrangian :math:`\sum_i \lambda_i f_i` (:math:`s = x^+ - x`,
    :math:`y = G^+\lambda - G\lambda`, the pieces followed to :math:`x^+`), skipped when
    :math:`s^T y \le 0`; with one piece this is BFGS on :math:`f`. The optimality measure is the
    norm of the min-norm element of the model's gradients (those of the pieces within the band
    of :math:`f`) at the current point.

    Parameters
    ----------
    fun : callable
        ``x ↦ (f, ∇f)`` (line-search trials through :func:`trial`), with
        ``fun.active_pieces()``: the keys of the pieces active at the last point evaluated,
        and ``fun.pieces(x, keys) ↦ (keys, values, gradients)``: the pieces followed from
        ``keys`` to ``x`` (their keys updated, one row per piece).
    x, f, g : the start and its value and gradient (``fun``'s last evaluation).
    maxit : int
    tick : callable(fraction), optional
    H : ndarray, optional
        The inverse Hessian to start from (kept as ``H_start``), e.g. that of a BFGS run that
        ended at ``x``. By default :math:`I/\|g_1\|` (:math:`g_1` the largest piece's
        gradient), rescaled to :math:`(s^T y / y^T y) I` before the first update.
    """

    def __init__(self, fun, x, f, g, *, maxit=SQP_MAXIT, tick=None, H=None):
        self.fun, self.maxit, self.tick = fun, maxit, tick
        self.x, self.f, self.g = x, f, g
        self.H_start: np.ndarray | None = None if H is None else np.array(H, dtype=float)
        self.H: np.ndarray | None = None if self.H_start is None else self.H_start.copy()
        self.measure = float(np.linalg.norm(g))
        keys, values, grads = fun.pieces(x, fun.active_pieces())
        self._set_model(self._select(keys, values, grads, f))
        self.history = [f]
        self.reason = ""
        self.it = 0
        self.null_steps = 0

    @staticmethod
    def _select(keys, values, grads, f):
        """The model from pieces ``(keys, values, gradient rows)``: the distinct ones within the
        band of ``f``, largest first, as ``(keys, values, G)`` (gradients in columns)."""
        chosen: list[int] = []
        for i in np.argsort(-values, kind="stable"):
            if values[i] < f - SQP_BAND * abs(f) or len(chosen) == SQP_PIECES:
                break
            if not any(_same_piece(keys[i], keys[j]) for j in chosen):
                chosen.append(int(i))
        return [keys[i] for i in chosen], values[chosen], grads[chosen].T

    def _set_model(self, model) -> None:
        """Takes ``model`` at the current point, and its optimality measure."""
        self.model = model
        self.measure = float(np.linalg.norm(min_norm_element(model[2].T)))

    def run(self, until: int) -> OptimizationResult:
        """Iterates until iteration ``min(until, maxit)`` or a stopping test holds."""
        while not self.reason and self.it < min(until, self.maxit):
            self._iterate()
            self._report()
        if self.it >= self.maxit:
            self.reason = self.reason or "maxit"
        return self.result()

    def _iterate(self) -> None:
        x, f = self.x, self.f
        keys, values, G = self.model
        if self.H is None:
            self.H = np.eye(x.size) / max(float(np.linalg.norm(G[:, 0])), 1e-300)
        H = self.H
        lam = simplex_qp(G.T @ H @ G, f - values)
        step_gradient = G @ lam
        d = -H @ step_gradient
        decrease = float(np.max(values + d @ G)) - f
        if not decrease < -SQP_TOL * max(abs(f), 1e-300):
            self.reason = "converged"
            return
        t, trials, finite_trials = 1.0, [], 0
        while finite_trials < SQP_HALVINGS and t > SQP_SMALLEST_STEP:
            bound = f + SQP_ARMIJO * t * decrease
            fn, gn = trial(self.fun, x + t * d, bound)
            if fn < bound:
                break
            if np.isfinite(fn):
                finite_trials += 1
                trials += self.fun.active_pieces()
            t *= 0.5
        else:
            self.null_steps += 1
            new = [k for k in trials if not any(_same_piece(k, old) for old in keys)]
            if new and self.null_steps < SQP_NULL_STEPS:
                more = self.fun.pieces(x, keys + new)
                model = self._select(more[0], more[1], more[2], f)
                grew = any(not any(_same_piece(k, old) for old in keys) for k in model[0])
                if grew:
                    self._set_model(model)
                    return
            self.reason = "linesearch"  # no piece the model lacks: it does not describe f here
            return
        self.null_steps = 0
        self.it += 1
        xn = x + t * d
        followed, fvalues, Gn = self.fun.pieces(xn, keys + self.fun.active_pieces())
        s, y = xn - x, Gn[: len(keys)].T @ lam - step_gradient
        sty = float(s @ y)
        if sty > 0:
            if self.it == 1 and self.H_start is None:
                H = (sty / float(y @ y)) * np.eye(x.size)
            rho = 1.0 / sty
            Hy = H @ y
            outer = np.outer(s, Hy)
            self.H = H - rho * (outer + outer.T) + (rho * rho * float(y @ Hy) + rho) * np.outer(s, s)
        self.x, self.f, self.g = xn, fn, gn
        self._set_model(self._select(followed, fvalues, Gn, fn))
        self.history.append(fn)
        h = self.history
        if len(h) > SQP_WINDOW and h[-1 - SQP_WINDOW] - fn <= SQP_STALL * abs(fn):
            self.reason = "stalled"


def _same_piece(a, b) -> bool:
    """Two keys ``(source, frequency)`` of one piece: the same source, frequencies within 10⁻⁴."""
    if a[0] != b[0]:
        return False
    return a[1] == b[1] or bool(np.isfinite(a[1] - b[1]) and abs(a[1] - b[1]) <= 1e-4 * max(a[1], b[1]))


def gradient_sampling(fun, x, f, g, *, rng, radius=EVALDIST, normtol=NORMTOL, maxit=GS_MAXIT):
    """Gradient sampling (Burke, Lewis, Overton 2005) with a fixed sampling radius.

    Each iteration samples ``2n`` points uniformly in the ball of ``radius`` around ``x``,
    takes the min-norm element ``d`` of the convex hull of their gradients and ``∇f(x)``;
    stops when ``‖d‖ ≤ normtol`` (the optimality measure), else backtracks along ``−d``;
    also stops when the last ``GS_WINDOW`` iterations decreased ``f`` by less than
    ``GS_STALL·|f|`` in all (each iteration costs ``2n`` evaluations).
    """
    n = x.size
    m = 2 * n
    history = [f]
    measure = float(np.linalg.norm(g))
    reason = "maxit"
    it = 0
    while it < maxit:
        it += 1
        u = rng.standard_normal((m, n))
        u *= (rng.uniform(size=(m, 1)) ** (1.0 / n)) / np.linalg.norm(u, axis=1, keepdims=True)
        fs, gs = fun.batch(x + radius * u)
        finite = np.isfinite(fs)
        d = min_norm_element(np.vstack([g[None, :], gs[finite]]))
        measure = float(np.linalg.norm(d))
        if measure <= normtol:
            reason = "converged"
            break
        t = 1.0
        for _ in range(40):
            bound = f - 1e-8 * t * measure**2
            fn, gn = trial(fun, x - t * d, bound)
            if fn < bound:
                break
            t *= 0.5
        else:
            reason = "linesearch"
            break
        x, f, g = x - t * d, fn, gn
        history.append(f)
        if len(history) > GS_WINDOW and history[-1 - GS_WINDOW] - f <= GS_STALL * abs(f):
            reason = "stalled"
            break
    return OptimizationResult(x, f, g, measure, reason, it, history)
