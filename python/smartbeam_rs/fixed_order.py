r"""Fixed-order H∞ synthesis in the style of HIFOO (paper §7.2–7.3).

The variables are the entries of an order-:math:`k` controller
:math:`\dot x_K = A_K x_K + B_K y,\ u = C_K x_K + D_K y` — :math:`(k + n_u)(k + n_y)` numbers;
:math:`k = 0` is static output feedback. Two nonsmooth, nonconvex objectives are minimised in
turn (Burke, Henrion, Lewis, Overton 2006):

1. stabilisation, :math:`f_1 = \max(\alpha(A_{cl}), \alpha(A_K))` (spectral abscissae), until
   it is below a small negative margin;
2. performance, :math:`f_2 = \max(\|T_{zw}\|_\infty, \varepsilon \|K\|_\infty)`, :math:`+\infty`
   while :math:`A_{cl}` or :math:`A_K` is unstable.

Both are minimised by BFGS with the weak Wolfe line search of Lewis & Overton (2013)
(:math:`c_1 = 0`, :math:`c_2 = 1/2`, bracketing and bisection, infinite values treated as
failures of the sufficient-decrease test), from several starts. Near an H∞ optimum several
peaks of :math:`\sigma_{\max}(T_{zw}(j\omega))` are active at once (on the paper plant seven
within 0.1 %), and BFGS on the norm alone creeps along that kink (1000 iterations from 1.81
to 0.910). So, where :math:`\varepsilon = 0`, the starts that survive the race continue with
:class:`~smartbeam_rs.nonsmooth.PeakSQP`: an SQP on the near-active peaks as smooth pieces
(the tangent program of Apkarian & Noll 2006, with a BFGS metric of the pieces' Lagrangian),
the kernel's ``peaks`` following each local maximum of :math:`\sigma_{\max}` in frequency
(on the paper plant: 1.81 to 0.8996 in 180 iterations). The best point is then polished by
gradient sampling (Burke, Lewis, Overton 2005), whose stopping test is HIFOO's optimality
measure: the norm of the smallest vector in the convex hull of the gradients sampled within
``evaldist`` of the point, at most ``normtol``, when the best point came from BFGS: where the
SQP's line search fails (the peaks do not model the norm, e.g. on a flat
:math:`\sigma_{\max}`) BFGS takes over from its point; an SQP end point is not polished.

The objective and its gradient come from the Rust kernel ``smartbeam_rs._core.FamilyObjective``
(closed-loop assembly, eigenvectors of the active eigenvalue, H∞ norm with the gradient at its
peak frequency, warm-started from the last peak; for a family of plants the maximum of their
objectives, evaluated on parallel threads).

**Scaling decides success.** Structural plants are badly scaled: in SI units the useful gains of
the beam are ~1e7 V/m, where O(1) random starts make no progress at all. Before optimising, the
plant is brought to a normalised form that leaves the closed-loop norm unchanged — the states
balanced (a diagonal similarity), time rescaled by the plant's characteristic frequency
:math:`\omega_0` (:math:`\tilde A = T^{-1} A T / \omega_0`, an H∞ norm is invariant under
:math:`s \to s/\omega_0`), the controls and measurements scaled by diagonal :math:`S_u, S_y`
chosen so that the low-frequency gains :math:`|G_{yu}(s)|` seen by the controller are O(1) —
so that good controller entries are O(1). The controller found is mapped back,
:math:`A_K = \omega_0 \tilde A_K,\ B_K = \omega_0 \tilde B_K S_y,\ C_K = S_u \tilde C_K,\
D_K = S_u \tilde D_K S_y`. A plant with :math:`D_{22} \ne 0` is first reduced to
:math:`D_{22} = 0` by the loop transformation :math:`\tilde K = (I - K D_{22})^{-1} K`.

A static plant (no states) gets one decoupled state at :math:`s = -1` (neither driven nor
seen: every closed loop keeps its transfer function), for the objective's kernel.
"""

from __future__ import annotations

from concurrent.futures import Executor, ThreadPoolExecutor
from concurrent.futures import wait as wait_futures
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from . import nonsmooth
from ._validate import integer, positive_number
from .controller import Controller, as_controller, loop_transform
from .design import CERTIFY_TOL, HinfDesign, certifies, closed_loop_norm
from .errors import InputError, NumericalError
from .plant import GeneralizedPlant
from .progress import as_callback

#: Race of the starts: every start runs this many phase-2 BFGS iterations, then only the
#: best ``RACE_SURVIVORS`` continue (the others rarely catch up: on the paper plant the
#: ranking after 100 iterations already holds the eventual winner).
RACE_ITERATIONS, RACE_SURVIVORS = 100, 2
#: Before that, after ``RACE_CHECK`` iterations, only the ``RACE_KEEP`` best starts and those
#: within ``RACE_PRUNE`` times the best value go on. On the paper plant, the 8- and
#: 12-element beams and COMPleib's AC1, HE1, REA1 every eventual winner was one of the
#: best two there or within 1.9 times the best (the 12-element winner was second, 11.7
#: times off); the random starts of the beams were 11–10⁵ times off and cost half the race.
RACE_CHECK, RACE_KEEP, RACE_PRUNE = 25, RACE_SURVIVORS + 1, 10.0
#: Phase 1 ends when the spectral abscissa (in normalised time) is below ``-STABILITY_MARGIN``.
STABILITY_MARGIN = 1e-6


class _Function:
    """One phase's objective ``x ↦ (f, ∇f)``: warm peak frequencies (one per plant), counter,
    best point; in phase 2 also the pieces of :class:`~smartbeam_rs.nonsmooth.PeakSQP` (keys
    ``(plant, frequency)``: the local maxima of each plant's σ_max over frequency)."""

    def __init__(self, backend, phase: str, budget: nonsmooth.Budget):
        self.backend, self.phase, self.budget = backend, phase, budget
        self.warm: list[float] | None = None  # last finite peak frequency per plant
        self.last_peaks = np.zeros(0)  # every plant's peak frequency at the last point
        self.evaluations = 0
        self.piece_evaluations = 0
        self.best = (np.inf, None, None)

    def __getstate__(self) -> dict:
        """The phase's state without the budget (a start sent to another process gets its own)."""
        return {**self.__dict__, "budget": None}

    def _note(self, f, x, g, peaks, candidate=True):
        finite = np.isfinite(peaks)
        if np.any(finite):
            previous = np.full(peaks.shape, np.nan) if self.warm is None else np.array(self.warm)
            self.warm = np.where(finite, peaks, previous).tolist()
        if candidate and f < self.best[0]:
            self.best = (f, x.copy(), g.copy())

    def __call__(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        return self.bounded(x, None)

    def bounded(self, x: np.ndarray, bound: float | None) -> tuple[float, np.ndarray]:
        """``(f, ∇f)``, or an attained value ``≥ bound`` with a zero gradient once the kernel
        finds one (no Hamiltonian test, no gradient): a line search's trial point. A bound is
        never the best point; ``bound = None``: the exact value."""
        self.budget.check()
        f, g, peak = self.backend.evaluate(x, self.phase, self.warm, bound)
        self.evaluations += 1
        self._note(f, x, g, peak, candidate=bound is None or f < bound)
        self.last_peaks = peak
        return f, g

    def active_pieces(self) -> list[tuple[int, float]]:
        """``(plant, peak frequency)`` of every plant at the last point evaluated."""
        return [(j, float(w)) for j, w in enumerate(self.last_peaks) if not np.isnan(w)]

    def pieces(self, x: np.ndarray, keys: list) -> tuple[list, np.ndarray, np.ndarray]:
        """The pieces followed from ``keys`` to ``x``: ``(keys, values, gradient rows)``."""
        self.budget.check()
        plants = [int(j) for j, _ in keys]
        omegas, values, grads = self.backend.peaks(x, plants, [float(w) for _, w in keys])
        self.piece_evaluations += len(keys)
        return list(zip(plants, omegas.tolist(), strict=True)), values, grads

    def batch(self, xs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        self.budget.check()
        fs, gs, peaks = self.backend.evaluate_batch(xs, self.phase, self.warm)
        self.evaluations += xs.shape[0]
        for f, x, g, peak in zip(fs, xs, gs, peaks, strict=True):
            self._note(f, x, g, peak)
        return fs, gs


@dataclass(frozen=True, eq=False)
class _Normalisation:
    """The normalised plant (``D22 = 0``) and the map back to physical controllers."""

    plant: GeneralizedPlant
    state_scale: np.ndarray
    omega0: float
    su: np.ndarray
    sy: np.ndarray
    d22: np.ndarray
    reference_gain: np.ndarray

    @classmethod
    def of(cls, P: GeneralizedPlant, scales: tuple | None = None) -> _Normalisation:
        """The normalisation of ``P``; ``scales = (ω₀, s_u, s_y)`` imposes the controller's
        scalings (a family's), else they are ``P``'s own."""
        A = P.A
        _, (t, _) = scipy.linalg.matrix_balance(A, permute=False, separate=True)
        Ab = A * t[None, :] / t[:, None]
        lam = np.linalg.eigvals(Ab)
        mags = np.abs(lam)
        nonzero = mags[mags > 1e-9 * max(1.0, float(np.max(mags)))]
        omega0 = float(np.exp(np.mean(np.log(nonzero)))) if nonzero.size else 1.0
        if scales is not None:
            omega0 = scales[0]
        A_n = Ab / omega0
        B1 = P.B1 / t[:, None] / omega0
        B2 = P.B2 / t[:, None] / omega0
        C1 = P.C1 * t[None, :]
        C2 = P.C2 * t[None, :]
        # Low-frequency gains |G_yu(s)| at real s = |λ| (above any unstable pole).
        alpha = max(0.0, float(np.max(lam.real)) / omega0)
        points = np.unique(nonzero / omega0)
        points = points[points > 2 * alpha]
        if points.size == 0:
            points = np.array([1.0 + 2 * alpha])
        n = A_n.shape[0]
        gains = [C2 @ np.linalg.solve(s * np.eye(n) - A_n, B2) for s in points]
        M = np.max(np.abs(np.array(gains)), axis=0)
        col = np.max(M, axis=0)
        su = np.where(col > 0, 1.0 / np.sqrt(np.where(col > 0, col, 1.0)), 1.0)
        row = np.max(M * su[None, :], axis=1)
        sy = np.where(row > 0, 1.0 / np.where(row > 0, row, 1.0), 1.0)
        if scales is not None:
            su, sy = scales[1], scales[2]
        plant = GeneralizedPlant.from_matrices(
            A_n,
            B1,
            B2 * su[None, :],
            C1,
            sy[:, None] * C2,
            P.D11,
            P.D12 * su[None, :],
            sy[:, None] * P.D21,
        )
        reference = sy[:, None] * gains[0] * su[None, :]
        return cls(plant, t, omega0, su, sy, P.D22, reference)

    @classmethod
    def family(cls, plants: list[GeneralizedPlant]) -> list[_Normalisation]:
        r"""The plants normalised with common controller scalings: the geometric means of their
        own :math:`\omega_0`, :math:`S_u`, :math:`S_y` (one plant: its own), so that one
        normalised controller is one physical controller for every plant."""
        own = [cls.of(P) for P in plants]
        if len(own) == 1:
            return own

        def geometric_mean(values):
            return np.exp(np.mean(np.log(np.array(values)), axis=0))

        scales = (
            float(geometric_mean([n.omega0 for n in own])),
            geometric_mean([n.su for n in own]),
            geometric_mean([n.sy for n in own]),
        )
        return [cls.of(P, scales) for P in plants]

    def to_physical(self, x: np.ndarray, order: int) -> Controller:
        nu, ny = self.su.size, self.sy.size
        Ak, Bk, Ck, Dk = _unpack(x, order, nu, ny)
        K = Controller(
            self.omega0 * Ak,
            self.omega0 * Bk * self.sy[None, :],
            self.su[:, None] * Ck,
            self.su[:, None] * Dk * self.sy[None, :],
            name=f"hifoo order {order}",
        )
        return loop_transform(K, -self.d22) if np.any(self.d22) else K

    def to_normalised(self, K: Controller) -> np.ndarray:
        if np.any(self.d22):
            K = loop_transform(K, self.d22)
        parts = (
            K.A / self.omega0,
            K.B / self.sy[None, :] / self.omega0,
            K.C / self.su[:, None],
            K.D / self.su[:, None] / self.sy[None, :],
        )
        return np.concatenate([p.ravel() for p in parts])


def _unpack(x, order, nu, ny):
    sizes = ((order, order), (order, ny), (nu, order), (nu, ny))
    out, offset = [], 0
    for r, c in sizes:
        out.append(np.asarray(x[offset : offset + r * c]).reshape(r, c))
        offset += r * c
    return out


@dataclass
class _Outcome:
    """The end of one start: its best point, in normalised coordinates."""

    label: str
    stable: bool
    x: np.ndarray
    value: float
    g: np.ndarray | None
    measure: float
    reason: str
    evaluations: int
    history: dict
    pieces: int = 0  # piece evaluations of the SQP (each a local peak and its gradient)


class _Start:
    """One start: phase 1 (stabilise) then phase 2 (minimise the H∞ norm) from ``x0``: BFGS,
    then (``eps = 0``, beyond the race) the SQP on the peaks, BFGS again if its line search fails.

    :meth:`advance` runs it up to a number of phase-2 iterations and can be called again
    to continue where it stopped; :meth:`outcome` is its best point so far.
    """

    def __init__(self, label, backend, x0, budget, tick):
        self.label, self.x0, self.budget, self.tick = label, x0, budget, tick
        self.stab = _Function(backend, "stabilize", budget)
        self.perf = _Function(backend, "hinf", budget)
        self.history: dict[str, list[float]] = {"stabilize": [], "hinf": [], "sqp": []}
        self.bfgs: nonsmooth.BFGS | None = None
        self.sqp: nonsmooth.PeakSQP | None = None
        self.fallback: nonsmooth.BFGS | None = None  # BFGS again where the SQP's model fails
        self.uses_sqp = backend.smooth_pieces
        self.unstable: _Outcome | None = None
        self.stopped = False

    @property
    def finished(self) -> bool:
        if self.stopped or self.unstable is not None:
            return True
        last = self._last()
        return last is not None and last.finished and not self._needs_fallback()

    def _last(self):
        """The run the start is in (or ended in)."""
        return self.fallback or self.sqp or (None if self.uses_sqp else self.bfgs)

    def _start_sqp(self, bfgs: nonsmooth.BFGS, H) -> nonsmooth.PeakSQP:
        """:class:`~smartbeam_rs.nonsmooth.PeakSQP` from ``bfgs``'s point, with the inverse
        Hessian ``H`` (``None``: its own scaled identity), as the start's SQP."""
        f, g = self.perf(bfgs.x)  # the pieces active at x
        self.sqp = nonsmooth.PeakSQP(self.perf, bfgs.x, f, g, tick=self.tick, H=H)
        self.sqp.progress_from = bfgs.progress
        return self.sqp

    def _needs_fallback(self) -> bool:
        """The SQP stopped because its peaks do not model the objective (a line search
        without decrease, e.g. on a flat σ_max) and BFGS has not taken over yet."""
        return self.fallback is None and self.sqp is not None and self.sqp.reason == "linesearch"

    def evaluations(self) -> int:
        return self.stab.evaluations + self.perf.evaluations

    def __getstate__(self) -> dict:
        """The start's state without budget and progress callback (see :func:`_advance_remote`)."""
        return {**self.__dict__, "budget": None, "tick": None}

    def attach(self, budget: nonsmooth.Budget, tick) -> None:
        """Gives a start that was pickled (run elsewhere) its budget and progress callback."""
        self.budget, self.tick = budget, tick
        self.stab.budget = self.perf.budget = budget
        for run in (self.bfgs, self.sqp, self.fallback):
            if run is not None:
                run.tick = tick

    def _phase1(self) -> None:
        x0 = self.x0
        f, g = self.stab(x0)
        x = x0
        self.history["stabilize"] = [f]
        if f >= -STABILITY_MARGIN:
            r = nonsmooth.BFGS(self.stab, x0, f, g, maxit=nonsmooth.BFGS_MAXIT, target=-STABILITY_MARGIN).run(
                nonsmooth.BFGS_MAXIT
            )
            self.history["stabilize"] = r.history
            x, f = r.x, r.f
            if f >= -STABILITY_MARGIN:
                self.unstable = _Outcome(
                    self.label, False, x, f, None, np.nan, "not stabilised", self.evaluations(), self.history
                )
                return
        f, g = self.perf(x)
        self.bfgs = nonsmooth.BFGS(self.perf, x, f, g, maxit=nonsmooth.BFGS_MAXIT, tick=self.tick)

    def advance(self, iterations: int) -> None:
        """Runs up to phase-2 iteration ``iterations`` (phase 1 first, if not done yet).

        Where the objective's pieces are available (``eps = 0``), BFGS runs the first
        ``RACE_ITERATIONS`` and :class:`~smartbeam_rs.nonsmooth.PeakSQP` continues from its
        point up to ``SQP_MAXIT`` iterations (when ``iterations`` goes beyond the race); if
        the SQP's line search fails, BFGS takes over from its point for the iterations the
        race left.
        """
        if self.finished:
            return
        try:
            if self.bfgs is None:
                self._phase1()
                if self.bfgs is None:  # not stabilised (self.unstable)
                    return
            bfgs_until = min(iterations, RACE_ITERATIONS) if self.uses_sqp else iterations
            self.history["hinf"] = self.bfgs.run(bfgs_until).history
            if self.uses_sqp and iterations > RACE_ITERATIONS:
                sqp = self.sqp or self._start_sqp(self.bfgs, None)
                self.history["sqp"] = sqp.run(nonsmooth.SQP_MAXIT).history
                if self._needs_fallback() and sqp.it == 0 and sqp.H_start is None:
                    # Not one step from the identity-scaled start: its first model lacked
                    # the pieces' curvature (a steep piece at ω = 0 whose value rose faster
                    # than its tangent at every trial). BFGS's inverse Hessian has learnt
                    # it over the race; the SQP starts again with it before BFGS takes over.
                    sqp = self._start_sqp(self.bfgs, self.bfgs.H)
                    self.history["sqp"] = sqp.run(nonsmooth.SQP_MAXIT).history
                if self._needs_fallback():
                    r = sqp.result()
                    self.fallback = nonsmooth.BFGS(
                        self.perf, r.x, r.f, r.g, maxit=nonsmooth.BFGS_MAXIT - RACE_ITERATIONS, tick=self.tick
                    )
                    self.fallback.progress_from = sqp.progress
                if self.fallback is not None:
                    self.history["fallback"] = self.fallback.run(nonsmooth.BFGS_MAXIT).history
        except nonsmooth.Stopped:
            self.stopped = True
            for key, run in (("hinf", self.bfgs), ("sqp", self.sqp), ("fallback", self.fallback)):
                if run is not None:
                    self.history[key] = run.history

    def value(self) -> float:
        """Best phase-2 value so far (``inf`` before phase 2 or when not stabilised)."""
        return self.perf.best[0] if self.perf.best[1] is not None else np.inf

    def outcome(self) -> _Outcome:
        if self.unstable is not None:
            return self.unstable
        last = self.fallback or self.sqp or self.bfgs
        if last is not None and not self.stopped:
            r = last.result()
            return _Outcome(
                self.label,
                True,
                r.x,
                r.f,
                r.g,
                r.measure,
                r.reason if self.finished else "pruned",
                self.evaluations(),
                self.history,
                self.perf.piece_evaluations,
            )
        reason = self.budget.reason or "stopped"
        if self.perf.best[1] is not None and np.isfinite(self.perf.best[0]):
            f, x, g = self.perf.best
            n, pieces = self.evaluations(), self.perf.piece_evaluations
            return _Outcome(self.label, True, x, f, g, np.nan, reason, n, self.history, pieces)
        f, x, _ = self.stab.best
        x = self.x0 if x is None else x
        return _Outcome(self.label, False, x, f, None, np.nan, reason, self.evaluations(), self.history)


def _embed(D: np.ndarray, order: int, rng: np.random.Generator) -> np.ndarray:
    """A start of order ``order`` around the static gain ``D``: stable A_K = −I, small B_K, C_K."""
    nu, ny = D.shape
    parts = (
        -np.eye(order),
        0.1 * rng.standard_normal((order, ny)),
        0.1 * rng.standard_normal((nu, order)),
        D,
    )
    return np.concatenate([p.ravel() for p in parts])


def _static_start(norm: _Normalisation, order: int, backend, rng, budget) -> np.ndarray:
    """The best of scaled static gains ``t·D₀``, ``D₀ = −G_yu(s₀)⁺`` (normalised), ``t`` on a grid."""
    D0 = -np.linalg.pinv(norm.reference_gain)
    D0 /= max(float(np.max(np.abs(D0))), 1e-300)
    tail = _embed(np.zeros_like(D0), order, rng)[: -D0.size]
    candidates = []
    for t in np.concatenate([np.logspace(-2, 2, 9), -np.logspace(-2, 2, 9)]):
        budget.check()
        x = np.concatenate([tail, (t * D0).ravel()])
        alpha, _, _ = backend.evaluate(x, "stabilize", None)
        if alpha < -STABILITY_MARGIN:
            value, _, _ = backend.evaluate(x, "hinf", None)
            key = (0, value)
        else:
            key = (1, alpha)
        candidates.append((key, x))
    return min(candidates, key=lambda candidate: candidate[0])[1]


def _riccati_start(P: GeneralizedPlant, norm: _Normalisation, order: int):
    """The balanced truncation of the full-order H∞ controller, when Riccati synthesis applies.

    Returns ``(x, full_norm)`` (normalised variables, the full-order closed-loop norm), or
    ``None`` when ``D12`` is not of full column rank or ``D21`` not of full row rank, or
    the synthesis or the truncation to ``order`` states fails.
    """
    from .errors import NumericalError
    from .hinf import hinfsyn
    from .reduction import reduce

    if np.linalg.matrix_rank(P.D12) < P.nu or np.linalg.matrix_rank(P.D21) < P.ny:
        return None
    try:
        full = hinfsyn(P)
        Kr = reduce(full.controller, order)
    except (InputError, NumericalError, np.linalg.LinAlgError):
        return None
    if Kr.order != order:
        return None
    return norm.to_normalised(Kr), float(full.closed_loop_norm)


def hifoo(
    P,
    order: int = 2,
    seed: int = 0,
    starts: int = 3,
    init=None,
    eps: float = 0.0,
    max_time: float | None = None,
    progress=None,
    stable_controller: bool = True,
    dt: float | None = None,
    delay: int = 1,
    weight_method: str = "matched",
    executor: Executor | None = None,
):
    r"""Fixed-order H∞ controller by nonsmooth optimisation (HIFOO), for one plant or a family.

    Minimises :math:`\max(\|F_l(P, K)\|_\infty, \varepsilon\|K\|_\infty)` over the controllers
    :math:`K` of the given order, :math:`u = C_K x_K + D_K y`,
    :math:`\dot x_K = A_K x_K + B_K y`, requiring the closed loop and :math:`A_K` stable.
    Works on any plant, including those where Riccati synthesis cannot run
    (:math:`D_{12}` or :math:`D_{21}` rank deficient).

    Given plants :math:`P_1, \dots, P_m` (HIFOO 2.0's multi-model form), one controller
    minimises :math:`\max_j \max(\|F_l(P_j, K)\|_\infty, \varepsilon\|K\|_\infty)` with every
    closed loop stable (phase 1 minimises :math:`\max_j \alpha(A_{cl,j})`); the :math:`m`
    objectives and gradients are evaluated in Rust on parallel threads
    (:mod:`smartbeam_rs._core` ``FamilyObjective``). The search works on an active set of
    plants (a cutting-plane scheme): the first plant alone, then, after each search, the
    plant worst for the controller found is added and the search continues from that
    controller, until no plant outside the set exceeds the set's maximum by more than
    ``CERTIFY_TOL`` (relative); gradient sampling polishes the last round (one more round on
    the same plants) unless the SQP settled it, and ``gamma`` is
    the maximum over **all** plants. A box's worst case is usually held by a few corners, so
    few plants are ever optimised over. The plants are normalised with common
    controller scalings (the geometric means of their own). The full-order start is built on the
    first plant (e.g. the nominal one of :func:`~smartbeam_rs.plant_family`).

    Starts: ``starts`` seeded random controllers, the best of a sweep of scaled static gains
    (embedded with a stable :math:`A_K`), ``init`` if given, and the balanced truncation of the
    full-order H∞ controller when :func:`smartbeam_rs.hinfsyn` applies (``D12`` of full column
    rank, ``D21`` of full row rank). Each start runs BFGS
    on the stabilisation objective, then on the H∞ objective (in parallel threads), raced:
    after ``RACE_ITERATIONS`` H∞ iterations only the ``RACE_SURVIVORS`` best continue, by the
    SQP on the peaks when ``eps = 0`` (BFGS otherwise, and where the SQP's line search fails);
    the best end point is polished by gradient sampling when it came from BFGS (see the
    module notes). The plant is normalised first so that good controller
    entries are O(1).

    Parameters
    ----------
    P : GeneralizedPlant or sequence of GeneralizedPlant
        The plant, or a family of plants with the same control inputs and measurements
        (``nu``, ``ny``) and the same ``D22``.
    order : int
        Controller order :math:`k \ge 0` (0: static output feedback).
    seed : int
        Seed of the random starts and of gradient sampling; a fixed seed gives the same
        controller (unless ``max_time`` cuts the search).
    starts : int
        Number of random starts (HIFOO's default 3).
    init : Controller, control.StateSpace, HinfDesign, (A, B, C, D) or gain matrix, optional
        An additional start. A higher-order controller (e.g. ``sb.hinfsyn(P)``) is reduced to
        ``order`` by balanced truncation and replaces the internal full-order start (saves
        the Riccati synthesis when designing several orders).
    eps : float
        Weight of the controller's own norm, :math:`\varepsilon \ge 0`.
    max_time : float, optional
        Wall-clock budget in seconds; when it runs out the best controller found so far
        is returned (``info["stopped"]`` says so). Ctrl-C does the same.
    progress : None, True or callable(done, total)
        ``True`` draws a progress bar on standard error; a callable is called with the
        number of finished runs (fractional) and the total.
    stable_controller : bool
        Require :math:`A_K` stable (the default). ``False`` constrains only the closed loop,
        which is what HIFOO 3.5 does by default (its COMPleib results need unstable
        controllers, e.g. HE1 at orders 1–2).
    dt : float, optional
        Design a **discrete** controller with this sample time (s) for the continuous
        ``P`` sampled exactly (ZOH) with ``delay`` samples of computation delay: the
        Cayley-transform route of :mod:`smartbeam_rs.digital`
        (:func:`~smartbeam_rs.digital.discrete_hifoo`), certified by the discrete norm.
    delay : int, default 1
        With ``dt``: whole samples between sampling ``y`` and applying ``u``.
    weight_method : {"matched", "zoh"}
        With ``dt``: how the weights of a plant built by :func:`smartbeam_rs.generalized_plant`
        are discretized (:func:`~smartbeam_rs.digital.sampled_generalized_plant`: by default
        pole–zero matched, keeping their shape below the Nyquist frequency; the beam is
        always held and sampled exactly).
    executor : concurrent.futures.Executor, optional
        Runs the starts as work items of this executor (e.g. a Dask cluster's
        ``distributed.Client(...).get_executor()``) instead of on this machine's threads:
        each race round sends every start still running (its BFGS state and the plant
        matrices of the objective, plain picklable data) and gets it back advanced, so the
        controller is the one found without an executor, bit for bit. ``max_time`` holds
        for the work items too (as seconds left when each is sent); Ctrl-C cancels those
        not started.

    Returns
    -------
    HinfDesign
        ``controller`` (a :class:`~smartbeam_rs.Controller`), ``gamma`` (the objective
        reached), ``closed_loop_norm`` (recomputed independently on ``lft(P, K)``; for a
        family the maximum over the plants), ``closed_loop_norms`` (one recomputed norm per
        plant), ``plant`` (the first plant), ``order``,
        ``history`` (``(value, stable)`` per iterate of the best start: spectral abscissa
        while unstable, then H∞ norm) and ``info``: ``optimality`` (the min-norm element of
        the sampled gradients, or of the peaks' gradients in the SQP's metric),
        ``evaluations`` (of the objective; ``piece_evaluations``: of the SQP's peaks, each a
        local maximum and its gradient), ``stable``, ``start`` (which start won),
        ``starts`` (value reached by each), ``phase_history``, ``stopped``, ``message``.

    Raises
    ------
    InputError
        ``P`` is not a GeneralizedPlant or a non-empty sequence of them with the same ``nu``,
        ``ny`` and ``D22``, ``order < 0``, bad ``starts``/``eps``/``max_time``, or ``init`` of
        the wrong size.
    NumericalError
        No start stabilised the closed loop (of every plant: the message names those left
        unstable) within ``max_time``, or a recomputed closed-loop norm exceeds the objective
        reached by more than ``CERTIFY_TOL``.

    Examples
    --------
    A static output feedback (order 0) for a small plant:

    >>> import smartbeam_rs as sb
    >>> P = sb.GeneralizedPlant.from_matrices(
    ...     [[-1.0, 1.0], [0.0, 2.0]], [[1.0], [1.0]], [[0.0], [1.0]], [[1.0, 0.0], [0.0, 0.0]],
    ...     [[0.0, 1.0]], [[0.0], [0.0]], [[0.0], [1.0]], [[0.0]])
    >>> design = sb.hifoo(P, order=0, seed=0)
    >>> design.order, design.closed_loop_norm <= design.gamma * (1 + 1e-3)
    (0, True)
    """
    if dt is not None:
        from .digital import discrete_hifoo

        if isinstance(P, list | tuple):
            raise InputError(f"dt: discrete synthesis takes one plant, got a family of {len(P)}")
        return discrete_hifoo(
            P, order, dt, delay, weight_method, seed=seed, starts=starts, init=init, eps=eps,
            max_time=max_time, progress=progress, stable_controller=stable_controller, executor=executor,
        )  # fmt: skip
    plants = _plants(P)
    P = plants[0]
    order = integer("order", order, minimum=0)
    seed = integer("seed", seed, minimum=0)
    starts = integer("starts", starts, minimum=0)
    eps = positive_number("eps", eps, allow_zero=True)
    if max_time is not None:
        max_time = positive_number("max_time", max_time)
    report = as_callback(progress, f"hifoo order {order}")
    budget = nonsmooth.Budget(max_time)
    norms = _Normalisation.family([_with_states(p) for p in plants])
    norm = norms[0]
    if not isinstance(stable_controller, bool):
        raise InputError(f"stable_controller: must be a bool, got {stable_controller!r}")
    settings = (order, eps, stable_controller)
    full = _backend(norms, *settings)
    backend = full if len(plants) == 1 else _backend(norms[:1], *settings)  # a family starts on plant 0
    rng = np.random.default_rng(seed)
    nv = (order + P.nu) * (order + P.ny)

    candidates: list[tuple[str, np.ndarray]] = []
    riccati = None
    if init is not None:
        K0 = as_controller(init, "init")
        if (K0.nu, K0.ny) != (P.nu, P.ny) or K0.order < order:
            raise InputError(
                f"init: expected a controller of order >= {order} mapping {P.ny} measurements "
                f"to {P.nu} inputs, got order {K0.order}, {K0.ny} → {K0.nu}"
            )
        if K0.order > order:
            from .reduction import reduce

            K0 = reduce(K0, order)
            if K0.order != order:
                raise InputError(f"init: balanced truncation to order {order} gave {K0.order}")
            riccati = (None, getattr(init, "closed_loop_norm", np.nan))
        candidates.append(("init", norm.to_normalised(K0)))
    if riccati is None:
        riccati = _riccati_start(P, norm, order)
    full_norm = np.nan
    if riccati is not None:
        if riccati[0] is not None:
            candidates.append(("balanced truncation", riccati[0]))
        full_norm = riccati[1]
    try:
        candidates.append(("static gain", _static_start(norm, order, backend, rng, budget)))
    except nonsmooth.Stopped:
        pass
    candidates += [(f"random {i}", rng.standard_normal(nv)) for i in range(starts)]
    if not candidates:
        candidates.append(("zero", _embed(np.zeros((P.nu, P.ny)), order, rng)))
    gs_rng = np.random.default_rng([seed, 1])

    total = len(candidates) + 1
    done = [0.0] * len(candidates)

    def ticker(i):
        if report is None:
            return None

        def tick(fraction):
            done[i] = fraction
            report(sum(done), total)

        return tick

    search = first = _search(candidates, backend, budget, ticker, gs_rng, len(plants) == 1, executor)
    evaluations, pieces = search.evaluations, search.pieces
    rounds: list = []
    if len(plants) > 1:
        search, rounds, evaluations, pieces = _active_set(
            search, norms, full, budget, ticker, gs_rng, settings
        )
    best, stable, x, value, measure = search.best, search.stable, search.x, search.value, search.measure
    outcomes = first.outcomes
    if report is not None:
        report(total, total)
    K = norm.to_physical(x, order)
    if not stable:
        raise NumericalError(
            f"hifoo: no stabilising order-{order} controller found (best spectral abscissa "
            f"{best.value:.3g} in normalised time{_unstable_plants(full, x, len(plants))}, stopped by "
            f"{budget.reason or 'convergence'}); try a higher order, more starts or a longer max_time"
        )
    closed_norms = tuple(closed_loop_norm(p, K) for p in plants)
    closed = max(closed_norms)
    if not certifies(closed, value, floor=max(_rounding_floor(n.plant) for n in norms)):
        raise NumericalError(
            f"hifoo: the order-{order} controller does not certify: its recomputed closed-loop norm "
            f"{closed:.6g}{_worst_plant(closed_norms)} exceeds the objective reached {value:.6g} by more "
            f"than {CERTIFY_TOL:g} (relative)"
        )
    message = f"stabilising order-{order} controller, ‖T_zw‖∞ = {closed:.6g}{_worst_plant(closed_norms)}"
    history = tuple((float(v), False) for v in best.history["stabilize"]) + tuple(
        (float(v), True)
        for v in best.history["hinf"]
        + best.history.get("sqp", [])[1:]
        + best.history.get("fallback", [])[1:]
        + best.history["gradient_sampling"]
    )
    info = {
        "optimality": measure,
        "evaluations": evaluations,
        "piece_evaluations": pieces,
        "stable": True,
        "start": best.label,
        "starts": {o.label: (o.value if o.stable else np.inf) for o in outcomes},
        "phase_history": best.history,
        "stopped": budget.reason,
        "message": message,
        "normalisation": {"omega0": norm.omega0, "su": norm.su, "sy": norm.sy},
        "full_order_norm": full_norm,
        "plants": len(plants),
        "rounds": rounds,
    }
    return HinfDesign(
        controller=K,
        gamma=float(value),
        closed_loop_norm=float(closed),
        closed_loop_norms=closed_norms,
        order=order,
        history=history,
        design_time=budget.elapsed(),
        info=info,
        plant=P,
    )


@dataclass
class _Search:
    """Where one search (raced starts, then gradient sampling) ended, in normalised coordinates."""

    outcomes: list
    best: _Outcome
    stable: bool
    x: np.ndarray
    value: float
    measure: float
    evaluations: int
    pieces: int


def _search(candidates, backend, budget, ticker, gs_rng, polish: bool, executor=None) -> _Search:
    """Races ``candidates`` on ``backend`` (on ``executor`` if given); the best stable end point
    polished by gradient sampling when ``polish`` (and time remains)."""
    outcomes = _run_starts(candidates, backend, budget, ticker, executor)
    stable = [o for o in outcomes if o.stable]
    measure = np.nan
    evaluations = sum(o.evaluations for o in outcomes)
    pieces = sum(o.pieces for o in outcomes)
    if not stable:
        best = min(outcomes, key=lambda o: o.value)
        best.history["gradient_sampling"] = []
        return _Search(outcomes, best, False, best.x, np.inf, measure, evaluations, pieces)
    best = min(stable, key=lambda o: o.value)
    x, value, measure = best.x, best.value, best.measure
    gs_history: list = []
    if polish and not budget.stop.is_set() and not _settled_by_sqp(best):
        fun = _Function(backend, "hinf", budget)
        try:
            f, g = fun(x)
            r = nonsmooth.gradient_sampling(fun, x, f, g, rng=gs_rng)
            x, value, measure, gs_history = r.x, r.f, r.measure, r.history
        except (nonsmooth.Stopped, KeyboardInterrupt):
            budget.reason = budget.reason or "interrupted"
            f, xb, _ = fun.best
            if xb is not None and f <= value:
                x, value = xb, f
        evaluations += fun.evaluations
    best.history["gradient_sampling"] = gs_history
    return _Search(outcomes, best, True, x, value, measure, evaluations, pieces)


def _settled_by_sqp(outcome: _Outcome) -> bool:
    """Whether ``outcome`` ended in the peaks' SQP (converged, stalled or at ``SQP_MAXIT``),
    not in the BFGS that takes over where its line search fails: gradient sampling polishes
    the kinks BFGS stalls at, which the SQP models, and from an SQP end point it spends
    ``2n`` evaluations per iteration to gain nothing (0.005 % in 5 iterations on the
    8-element beam, 11 s)."""
    ended_in_sqp = bool(outcome.history.get("sqp")) and "fallback" not in outcome.history
    return ended_in_sqp and outcome.reason in ("converged", "stalled", "maxit")


def _active_set(search, norms, full, budget, ticker, gs_rng, settings):
    """The cutting-plane rounds of a family (see :func:`hifoo`), from the first plant's search.

    Returns the last search (its value replaced by the objective over every plant), the rounds
    ``(active plants, value on them, worst value over all plants)`` and the evaluations and
    piece evaluations spent.
    """
    active, rounds, polish = [0], [], False
    evaluations, pieces = search.evaluations, search.pieces
    while search.stable:
        values = full.plant_values(search.x, "hinf")
        worst = int(np.argmax(values))
        rounds.append((tuple(active), float(search.value), float(values[worst])))
        search.value = float(values[worst])
        if budget.stop.is_set() or len(active) == len(norms):
            break
        if values[worst] <= rounds[-1][1] * (1.0 + CERTIFY_TOL):
            if polish or _settled_by_sqp(search.best):  # nothing left for gradient sampling
                break
            polish = True
        else:
            active = sorted({*active, worst})
        sub = full if len(active) == len(norms) else _backend([norms[j] for j in active], *settings)
        search = _search([("previous round", search.x)], sub, budget, ticker, gs_rng, polish)
        evaluations += search.evaluations
        pieces += search.pieces
    return search, rounds, evaluations, pieces


def _plants(P) -> list[GeneralizedPlant]:
    """``[P]`` for a plant; a family checked: non-empty, same ``nu``, ``ny`` and ``D22``."""
    if isinstance(P, GeneralizedPlant):
        return [P]
    if isinstance(P, (str, bytes)) or not hasattr(P, "__iter__"):
        raise InputError(
            f"P: expected a GeneralizedPlant or a sequence of them (plants), got {type(P).__name__}"
        )
    plants = list(P)
    if not plants:
        raise InputError("P: the list of plants is empty; give at least one GeneralizedPlant")
    for j, p in enumerate(plants):
        if not isinstance(p, GeneralizedPlant):
            raise InputError(f"P: plants[{j}] is a {type(p).__name__}, not a GeneralizedPlant")
        if (p.nu, p.ny) != (plants[0].nu, plants[0].ny):
            raise InputError(
                f"P: plants[{j}] has {p.nu} inputs and {p.ny} measurements, plants[0] has "
                f"{plants[0].nu} and {plants[0].ny}; one controller needs the same channels on every plant"
            )
        if not np.array_equal(p.D22, plants[0].D22):
            raise InputError(f"P: plants[{j}] has another D22 than plants[0]; a family must share D22")
    return plants


def _unstable_plants(backend, x: np.ndarray, count: int) -> str:
    """``"; unstable: plants[3] (α = 0.12), …"`` at ``x`` for a family, ``""`` for one plant."""
    if count == 1:
        return ""
    alphas = backend.plant_values(x, "stabilize")
    bad = [f"plants[{j}] (α = {a:.3g})" for j, a in enumerate(alphas) if a >= -STABILITY_MARGIN]
    return f"; left unstable: {', '.join(bad)}" if bad else ""


def _worst_plant(norms: tuple) -> str:
    """``" (plants[j])"``: where a family's closed-loop norm is reached; ``""`` for one plant."""
    return f" (plants[{int(np.argmax(norms))}])" if len(norms) > 1 else ""


def _with_states(P: GeneralizedPlant) -> GeneralizedPlant:
    """``P``, or for a static plant (no states) ``P`` with one decoupled state at ``s = −1``.

    The state is neither driven (zero rows of ``B1``, ``B2``) nor seen (zero columns of
    ``C1``, ``C2``), so every closed loop has the same transfer function and one more pole at
    −1 (stable, and a stabilisation target met at once); the objective's kernel needs a state.
    """
    if P.n_states:
        return P
    return GeneralizedPlant.from_matrices(
        -np.eye(1),
        np.zeros((1, P.nw)),
        np.zeros((1, P.nu)),
        np.zeros((P.nz, 1)),
        np.zeros((P.ny, 1)),
        P.D11,
        P.D12,
        P.D21,
        P.D22,
    )


def _run_starts(candidates, backend, budget, ticker, executor=None) -> list[_Outcome]:
    """Races the starts, in parallel threads (the Rust objective releases the GIL), or as
    work items of ``executor``.

    Every start runs ``RACE_CHECK`` phase-2 BFGS iterations, the ``RACE_KEEP`` best and
    those within ``RACE_PRUNE`` times the best value go on to ``RACE_ITERATIONS``, and then
    only the ``RACE_SURVIVORS`` best (lowest H∞ norm so far) continue
    (:meth:`_Start.advance`). The choices depend only on the values reached, so a fixed
    seed still gives a fixed result, wherever the starts ran.
    """
    import os

    starts = [_Start(label, backend, x0, budget, ticker(i)) for i, (label, x0) in enumerate(candidates)]
    workers = max(1, min(os.cpu_count() or 1, len(starts)))

    def race(group, iterations):
        pending = {pool.submit(s.advance, iterations) for s in group}
        while pending:
            try:
                done, pending = wait_futures(pending, timeout=0.1)
                for future in done:
                    future.result()  # a start's error is the search's, not a silently lost start
            except KeyboardInterrupt:
                budget.reason = "interrupted"
                budget.stop.set()

    def race_remote(group, iterations):
        futures = [executor.submit(_advance_remote, (s, iterations, budget.remaining())) for s in group]
        try:
            for s, future in zip(group, futures, strict=True):
                remote, reason = future.result()
                tick = s.tick
                s.__dict__.update(remote.__dict__)
                s.attach(budget, tick)
                budget.reason = budget.reason or reason
                if s.tick is not None and s.bfgs is not None:
                    s.tick((s.fallback or s.sqp or s.bfgs).progress)
        except KeyboardInterrupt:
            budget.reason = "interrupted"
            budget.stop.set()
            for future in futures:
                future.cancel()
            for s in group:  # those not back keep their state before this round
                s.stopped = s.stopped or not s.finished

    def rounds(run):
        run(starts, RACE_CHECK)
        ranked = sorted((s for s in starts if np.isfinite(s.value())), key=_Start.value)
        near = [s for s in ranked[RACE_KEEP:] if s.value() <= RACE_PRUNE * ranked[0].value()]
        kept = ranked[:RACE_KEEP] + near
        if not budget.stop.is_set():
            run(kept, RACE_ITERATIONS)
        ranked = sorted((s for s in kept if np.isfinite(s.value())), key=_Start.value)
        if not budget.stop.is_set():
            run(ranked[:RACE_SURVIVORS], nonsmooth.BFGS_MAXIT)

    if executor is not None:
        rounds(race_remote)
        return [s.outcome() for s in starts]
    with ThreadPoolExecutor(max_workers=workers) as pool:
        rounds(race)
    return [s.outcome() for s in starts]


def _advance_remote(item) -> tuple[_Start, str]:
    """``(start, iterations, seconds left)`` → the start advanced (:meth:`_Start.advance`) under
    a budget of its own, and that budget's stop reason: the work item of an executor (plain
    picklable data; the Rust objective is rebuilt from the plant matrices it was made of)."""
    start, iterations, remaining = item
    budget = nonsmooth.Budget(None if remaining is None else max(remaining, 0.0))
    start.attach(budget, None)
    start.advance(iterations)
    return start, budget.reason  # pickled without the budget (_Start.__getstate__)


def _rounding_floor(p: GeneralizedPlant) -> float:
    """Absolute size of rounding errors in a closed-loop norm of the normalised plant ``p``
    (``A`` of order 1 there): ``10⁻¹² (‖D11‖ + ‖C1‖‖B1‖)``."""
    return 1e-12 * float(np.linalg.norm(p.D11, 2) + np.linalg.norm(p.C1, 2) * np.linalg.norm(p.B1, 2))


def _backend(norms: list[_Normalisation], order: int, eps: float, stable_controller: bool) -> _Backend:
    """The Rust objective of the normalised plants (their maximum)."""
    keys = ("A", "B1", "B2", "C1", "C2", "D11", "D12", "D21", "D22")
    return _Backend(
        [[getattr(n.plant, k) for k in keys] for n in norms],
        order,
        eps,
        stable_controller,
        (norms[0].su.tolist(), norms[0].sy.tolist()),
    )


class _Backend:
    """The Rust ``FamilyObjective`` of normalised plants, picklable: it pickles as the plain
    data it is built from (a start run by an executor rebuilds it where it runs)."""

    def __init__(self, plants: list, order: int, eps: float, stable_controller: bool, scaling: tuple):
        from ._core import FamilyObjective

        self.args = (plants, order, eps, stable_controller, scaling)
        self.kernel = FamilyObjective(
            plants, order=order, eps=eps, stable_controller=stable_controller, controller_scaling=scaling
        )

    def __reduce__(self):
        return (_Backend, self.args)

    @property
    def smooth_pieces(self) -> bool:
        """Whether phase 2 is the maximum of the peaks alone (no ``ε‖K‖∞`` term): the pieces
        of :class:`~smartbeam_rs.nonsmooth.PeakSQP`."""
        return self.args[2] == 0.0

    # Points come back from other processes as arrays over received buffers, which may be
    # misaligned: the kernel reads aligned, contiguous float64 (``_aligned``).

    def evaluate(self, x, phase, warm=None, stop_above=None):
        return self.kernel.evaluate(_aligned(x), phase, warm, stop_above)

    def evaluate_batch(self, xs, phase, warm=None):
        return self.kernel.evaluate_batch(_aligned(xs), phase, warm)

    def plant_values(self, x, phase):
        return self.kernel.plant_values(_aligned(x), phase)

    def peaks(self, x, plants, frequencies):
        return self.kernel.peaks(_aligned(x), plants, frequencies)


def _aligned(x) -> np.ndarray:
    """``x`` as an aligned, C-contiguous float64 array (a copy only where it is not one)."""
    return np.require(x, np.float64, ("C", "A"))
