"""Fixed-order H∞ synthesis (HIFOO style): objective parity, gradients, benchmarks, errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import scipy.optimize

import smartbeam_rs as sb
from smartbeam_rs import _core, nonsmooth
from smartbeam_rs import fixed_order as fo
from smartbeam_rs.reference import fixed_order as ref

COMPLEIB = Path(__file__).resolve().parent / "data" / "compleib"
KEYS = ("A", "B1", "B2", "C1", "C2", "D11", "D12", "D21", "D22")


def load(name: str):
    data = json.loads((COMPLEIB / f"{name}.json").read_text())
    return sb.GeneralizedPlant.from_matrices(*[np.array(data[k]) for k in KEYS]), data


def random_plant(rng, n=4, nw=2, nu=2, nz=2, ny=3):
    A = rng.standard_normal((n, n))
    A -= (np.max(np.linalg.eigvals(A).real) + 1.0) * np.eye(n)
    mats = [A] + [
        rng.standard_normal(s) for s in [(n, nw), (n, nu), (nz, n), (ny, n), (nz, nw), (nz, nu), (ny, nw)]
    ]
    return sb.GeneralizedPlant.from_matrices(*mats)


def objectives(P, order, **kw):
    args = [getattr(P, k) for k in KEYS]
    return (
        _core.FixedOrderObjective(*args, order=order, **kw),
        ref.Objective(*args, order=order, **kw),
    )


def stabilising_point(rng, rust, order, scale=0.1):
    for _ in range(100):
        x = scale * rng.standard_normal(rust.n_variables)
        for i in range(order):
            x[i * order + i] -= 2.0
        if np.isfinite(rust.evaluate(x, "hinf")[0]):
            return x
    raise AssertionError("no stabilising point found")


def central_difference(fun, x, h=1e-6):
    out = np.empty_like(x)
    for i in range(x.size):
        e = np.zeros_like(x)
        e[i] = h
        out[i] = (fun(x + e) - fun(x - e)) / (2 * h)
    return out


# --------------------------------------------------------------------- objective and gradients


def test_spectral_abscissa_matches_reference_and_finite_differences():
    rng = np.random.default_rng(0)
    for n in (1, 2, 5, 8):
        M = rng.standard_normal((n, n))
        value, grad = _core.spectral_abscissa(M)
        v_ref, g_ref = ref.spectral_abscissa(M)
        assert value == pytest.approx(v_ref, rel=1e-12, abs=1e-12)
        np.testing.assert_allclose(grad, g_ref, rtol=1e-8, atol=1e-10)
        fd = central_difference(
            lambda m, n=n: _core.spectral_abscissa(m.reshape(n, n))[0], M.ravel()
        ).reshape(n, n)
        np.testing.assert_allclose(grad, fd, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("order", [0, 1, 2])
@pytest.mark.parametrize("phase", ["stabilize", "hinf"])
def test_rust_objective_equals_numpy_twin(order, phase):
    rng = np.random.default_rng(10 + order)
    P = random_plant(rng)
    rust, twin = objectives(P, order)
    for _ in range(3):
        x = stabilising_point(rng, rust, order)
        f, g, w = rust.evaluate(x, phase)
        f_ref, g_ref, w_ref = twin.evaluate(x, phase)
        assert f == pytest.approx(f_ref, rel=1e-8)
        np.testing.assert_allclose(g, g_ref, rtol=1e-5, atol=1e-7 * np.max(np.abs(g_ref)))
        if phase == "hinf" and np.isfinite(w_ref):
            assert w == pytest.approx(w_ref, rel=1e-4, abs=1e-6)


@pytest.mark.parametrize("order", [0, 1, 2])
def test_gradients_match_central_differences(order):
    rng = np.random.default_rng(20 + order)
    P = random_plant(rng)
    rust, _ = objectives(P, order)
    for _ in range(3):
        x = stabilising_point(rng, rust, order)
        for phase in ("stabilize", "hinf"):
            _, g, _ = rust.evaluate(x, phase)
            fd = central_difference(lambda y, ph=phase: rust.evaluate(y, ph)[0], x)
            np.testing.assert_allclose(g, fd, rtol=1e-4, atol=1e-6 * (1 + np.max(np.abs(fd))))


def test_controller_norm_term_parity_and_gradient():
    rng = np.random.default_rng(5)
    P = random_plant(rng)
    scaling = ([2.0, 0.5], [1.0, 3.0, 0.2])
    rust, twin = objectives(P, 1, eps=1e3, controller_scaling=scaling)
    x = stabilising_point(rng, rust, 1)
    f, g, _ = rust.evaluate(x, "hinf")
    f_ref, g_ref, _ = twin.evaluate(x, "hinf")
    assert f == pytest.approx(f_ref, rel=1e-8)
    np.testing.assert_allclose(g, g_ref, rtol=1e-5, atol=1e-8 * np.max(np.abs(g_ref)))
    fd = central_difference(lambda y: rust.evaluate(y, "hinf")[0], x)
    np.testing.assert_allclose(g, fd, rtol=1e-4, atol=1e-6 * np.max(np.abs(fd)))


def test_unstable_controller_allowed_only_when_asked():
    rng = np.random.default_rng(6)
    P = random_plant(rng)
    strict, _ = objectives(P, 1)
    loose, twin = objectives(P, 1, stable_controller=False)
    for _ in range(2000):  # a stable loop around an unstable controller
        x = rng.standard_normal(strict.n_variables)
        x[0] = abs(x[0])
        if np.max(np.linalg.eigvals(strict.closed_loop(x)[0]).real) < 0:
            break
    else:
        raise AssertionError("no stable loop with an unstable controller found")
    assert strict.evaluate(x, "hinf")[0] == np.inf
    assert strict.evaluate(x, "stabilize")[0] == pytest.approx(x[0])
    f, _, _ = loose.evaluate(x, "hinf")
    assert np.isfinite(f) and f == pytest.approx(twin.evaluate(x, "hinf")[0], rel=1e-8)
    assert loose.evaluate(x, "stabilize")[0] < 0


def test_batch_equals_single_evaluations():
    rng = np.random.default_rng(7)
    P = random_plant(rng)
    rust, _ = objectives(P, 2)
    xs = np.array([stabilising_point(rng, rust, 2) for _ in range(4)])
    fs, gs, ws = rust.evaluate_batch(xs, "hinf")
    for x, f, g, w in zip(xs, fs, gs, ws, strict=True):
        f1, g1, w1 = rust.evaluate(x, "hinf")
        assert f == pytest.approx(f1, rel=1e-12)
        assert w == pytest.approx(w1, rel=1e-9)
        np.testing.assert_allclose(g, g1, rtol=1e-9, atol=1e-12)


def test_closed_loop_matches_lft():
    rng = np.random.default_rng(8)
    P = random_plant(rng)
    rust, _ = objectives(P, 2)
    x = rng.standard_normal(rust.n_variables)
    Ak, Bk, Ck, Dk = fo._unpack(x, 2, P.nu, P.ny)
    for got, want in zip(rust.closed_loop(x), sb.lft_matrices(P, sb.Controller(Ak, Bk, Ck, Dk)), strict=True):
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)


def test_min_norm_element_matches_a_qp_solver():
    rng = np.random.default_rng(9)
    for m, n in ((1, 3), (4, 3), (10, 5), (30, 8)):
        G = rng.standard_normal((m, n)) + 0.5
        d = nonsmooth.min_norm_element(G)
        res = scipy.optimize.minimize(
            lambda lam, G=G: np.sum((lam @ G) ** 2),
            np.full(m, 1 / m),
            method="SLSQP",
            bounds=[(0, 1)] * m,
            constraints={"type": "eq", "fun": lambda lam: np.sum(lam) - 1},
            options={"ftol": 1e-14, "maxiter": 500},
        )
        assert np.linalg.norm(d) <= np.linalg.norm(res.x @ G) + 1e-7


def test_simplex_qp_matches_a_qp_solver():
    rng = np.random.default_rng(10)
    for m in (1, 3, 8, 20):
        G = rng.standard_normal((m, 6))
        Q, r = G @ G.T, rng.uniform(0, 2, m)
        lam = nonsmooth.simplex_qp(Q, r)
        assert np.all(lam >= 0) and lam.sum() == pytest.approx(1.0, abs=1e-12)
        res = scipy.optimize.minimize(
            lambda mu, Q=Q, r=r: 0.5 * mu @ Q @ mu + r @ mu,
            np.full(m, 1 / m),
            method="SLSQP",
            bounds=[(0, 1)] * m,
            constraints={"type": "eq", "fun": lambda mu: np.sum(mu) - 1},
            options={"ftol": 1e-15, "maxiter": 500},
        )
        assert 0.5 * lam @ Q @ lam + r @ lam <= res.fun + 1e-9


class _Quadratics:
    """``f(x) = max_i ½‖A_i x − b_i‖² + c_i``: a max of smooth pieces keyed ``(i, 0.0)``."""

    def __init__(self, rng, m, n):
        self.A = rng.standard_normal((m, n, n)) + 2 * np.eye(n)
        self.b = rng.standard_normal((m, n))
        self.c = rng.uniform(0, 1, m)
        self.active = 0

    def piece(self, i, x):
        r = self.A[i] @ x - self.b[i]
        return 0.5 * r @ r + self.c[i], self.A[i].T @ r

    def __call__(self, x):
        values = [self.piece(i, x)[0] for i in range(len(self.c))]
        self.active = int(np.argmax(values))
        return self.piece(self.active, x)

    def active_pieces(self):
        return [(self.active, 0.0)]

    def pieces(self, x, keys):
        parts = [self.piece(i, x) for i, _ in keys]
        return list(keys), np.array([v for v, _ in parts]), np.array([g for _, g in parts])


def test_peak_sqp_finds_the_minimax_of_smooth_pieces():
    rng = np.random.default_rng(11)
    for m, n in ((3, 2), (5, 4), (8, 6)):
        fun = _Quadratics(rng, m, n)
        x0 = rng.standard_normal(n)
        f, g = fun(x0)
        sqp = nonsmooth.PeakSQP(fun, x0, f, g)
        r = sqp.run(nonsmooth.SQP_MAXIT)
        # the epigraph form min t s.t. f_i(x) <= t, by SLSQP (ftol 1e-13 is below what its
        # rounding allows on some BLAS: it reaches the same point and reports a failed line search)
        res = scipy.optimize.minimize(
            lambda z: z[-1],
            np.append(x0, f),
            jac=lambda z, n=n: np.eye(n + 1)[-1],
            method="SLSQP",
            constraints=[
                {
                    "type": "ineq",
                    "fun": lambda z, i=i, fun=fun: z[-1] - fun.piece(i, z[:-1])[0],
                    "jac": lambda z, i=i, fun=fun: np.append(-fun.piece(i, z[:-1])[1], 1.0),
                }
                for i in range(m)
            ],
            options={"ftol": 1e-12, "maxiter": 1000},
        )
        assert res.success
        assert r.reason in ("converged", "stalled"), r.reason
        assert r.f == pytest.approx(res.fun, rel=1e-6), (m, n, r.f, res.fun)
        assert r.iterations < 100


def test_peak_sqp_starts_from_a_given_inverse_hessian():
    # One ill-conditioned quadratic piece: from H = (AᵀA)⁻¹ the first step is Newton's and
    # lands on the minimiser; from the scaled identity it takes many more iterations.
    rng = np.random.default_rng(5)
    fun = _Quadratics(rng, 1, 6)
    fun.A[0] = np.diag(np.logspace(0, 2, 6)) @ fun.A[0]
    x0 = rng.standard_normal(6)
    runs = {}
    for name, H in (("newton", np.linalg.inv(fun.A[0].T @ fun.A[0])), ("identity", None)):
        f, g = fun(x0)
        sqp = nonsmooth.PeakSQP(fun, x0, f, g, H=H)
        runs[name] = sqp.run(nonsmooth.SQP_MAXIT)
    assert runs["newton"].f == pytest.approx(fun.c[0], rel=1e-9)
    assert runs["newton"].iterations <= 2 < runs["identity"].iterations


def test_an_sqp_without_a_first_step_starts_again_from_bfgs_curvature(monkeypatch):
    # Every SQP from the scaled identity fails its first line search: each start must try
    # again from its BFGS inverse Hessian before BFGS takes over, and that SQP runs on.
    starts: dict = {}  # each start's SQPs (by its objective), in order: from BFGS's H or not

    class FailingFromIdentity(nonsmooth.PeakSQP):
        def __init__(self, fun, *args, H=None, **kwargs):
            super().__init__(fun, *args, H=H, **kwargs)
            starts.setdefault(id(fun), []).append(H is not None)

        def _iterate(self):
            if self.H_start is None:
                self.reason = "linesearch"
                return
            super()._iterate()

    monkeypatch.setattr(nonsmooth, "PeakSQP", FailingFromIdentity)
    P, _ = load("AC1")
    design = sb.hifoo(P, order=1, seed=0, starts=1, stable_controller=False)
    assert starts and all(sqps == [False, True] for sqps in starts.values()), starts
    assert len(design.info["phase_history"]["sqp"]) > 2  # the second SQP took steps


def test_weak_wolfe_halves_through_unstable_trials_beyond_its_bisections():
    # f = 1e8·x, unstable (inf) below x = −1e-9: the step −∇f needs about 57 halvings
    # through inf before a finite trial, more than the 30 bisections of finite ones.
    def fun(x):
        return (1e8 * float(x[0]) if x[0] > -1e-9 else np.inf), np.array([1e8])

    x0 = np.zeros(1)
    t, x, f, _, status = nonsmooth.weak_wolfe(fun, x0, 0.0, np.array([1e8]), np.array([-1e8]))
    assert status in (0, 1) and f < 0.0 and -1e-9 < x[0] < 0.0
    # with no halvings through instability allowed it fails, as it did before
    assert nonsmooth.weak_wolfe(fun, x0, 0.0, np.array([1e8]), np.array([-1e8]), max_unstable=30)[4] == 2


def test_race_stops_starts_far_behind_the_best_at_the_check(monkeypatch):
    P, _ = load("HE1")
    reached = {}
    advance = fo._Start.advance

    def recording(self, iterations):
        advance(self, iterations)
        reached[self.label] = iterations

    monkeypatch.setattr(fo._Start, "advance", recording)
    monkeypatch.setattr(fo, "RACE_KEEP", 1)
    monkeypatch.setattr(fo, "RACE_PRUNE", 1.0 + 1e-12)  # only the best start goes on
    design = sb.hifoo(P, order=1, seed=0, starts=3, stable_controller=False)
    best = design.info["start"]
    assert reached[best] == nonsmooth.BFGS_MAXIT
    assert all(n == fo.RACE_CHECK for label, n in reached.items() if label != best), reached
    assert all(v >= design.info["starts"][best] for v in design.info["starts"].values())


def test_a_bounded_trial_is_never_the_best_point():
    P = sb.GeneralizedPlant.from_matrices(*[np.asarray(m) for m in _small_plant()])
    norm = fo._Normalisation.of(P)
    fun = fo._Function(fo._backend([norm], 1, 0.0, True), "hinf", nonsmooth.Budget(None))
    x = np.array([-1.0, 0.1, 0.1, 0.0])
    f, g = fun(x)
    assert fun.best[0] == f
    y = x + np.array([0.0, 0.0, 0.0, 0.3])
    exact = fun.backend.evaluate(y, "hinf")[0]
    v, gv = fun.bounded(y, 0.5 * exact)  # rejected: any attained value >= the bound
    assert 0.5 * exact <= v <= exact * (1 + 1e-12) and not np.any(gv)
    assert fun.best[0] == f and fun.evaluations == 2
    v, gv = fun.bounded(y, 2.0 * exact)  # accepted: the exact value and gradient
    assert v == exact and np.any(gv)


def _small_plant():
    A = [[-1.0, 2.0], [-2.0, -0.3]]
    return (A, [[1.0], [0.5]], [[0.0], [1.0]], [[1.0, 0.0], [0.0, 0.0]], [[0.0, 1.0]], [[0.0], [0.0]],
            [[0.0], [1.0]], [[0.1]], [[0.0]])  # fmt: skip


def test_normalisation_preserves_the_closed_loop_norm():
    P, _ = load("HE1")
    norm = fo._Normalisation.of(P)
    rng = np.random.default_rng(3)
    K = sb.Controller(
        -np.eye(1), rng.standard_normal((1, P.ny)), rng.standard_normal((P.nu, 1)), np.zeros((P.nu, P.ny))
    )
    x = norm.to_normalised(K)
    back = norm.to_physical(x, 1)
    np.testing.assert_allclose(back.D, K.D, atol=1e-12)
    np.testing.assert_allclose(
        np.linalg.eigvals(sb.lft_matrices(P, back)[0]).real.max(),
        np.linalg.eigvals(sb.lft_matrices(P, K)[0]).real.max(),
        rtol=1e-9,
    )
    rust = fo._backend([norm], 1, 0.0, False)
    f_norm = rust.evaluate(x, "hinf")[0]
    f_phys = ref.hinf_norm(*sb.lft_matrices(P, K))[0]
    assert f_norm == pytest.approx(f_phys, rel=1e-7)


def test_nonzero_d22_is_handled_by_the_loop_transformation():
    rng = np.random.default_rng(11)
    P0 = random_plant(rng)
    P = sb.GeneralizedPlant.from_matrices(
        P0.A, P0.B1, P0.B2, P0.C1, P0.C2, P0.D11, P0.D12, P0.D21, 0.1 * rng.standard_normal((3, 2))
    )
    with pytest.raises(sb.InputError, match="D22"):
        _core.FixedOrderObjective(*[getattr(P, k) for k in KEYS], order=0)
    design = sb.hifoo(P, order=1, seed=0, starts=1)
    assert design.info["stable"]
    # The certified norm is computed on the original plant (D22 included).
    K = design.controller
    assert isinstance(K, sb.Controller)
    assert ref.hinf_norm(*sb.lft_matrices(P, K))[0] == pytest.approx(design.gamma, rel=1e-6)


# ------------------------------------------------------------------------ COMPleib benchmarks


@pytest.mark.parametrize("name", ["AC1", "HE1", "REA1"])
@pytest.mark.parametrize("order", [0, 1, 2])
def test_compleib_no_worse_than_hifoo(name, order):
    P, data = load(name)
    recorded = data["hifoo_3_5_octave"][str(order)]["hinf"]
    # HIFOO 3.5 does not constrain the controller's own stability; compare like with like.
    design = sb.hifoo(P, order=order, seed=0, starts=3, stable_controller=False)
    assert design.info["stable"]
    assert design.order == order and design.controller.nstates == order
    assert design.closed_loop_norm <= 1.01 * recorded
    assert design.closed_loop_norm == pytest.approx(design.gamma, rel=1e-6, abs=1e-15)
    assert design.info["evaluations"] > 0
    assert design.history and design.history[-1][1]


# ------------------------------------------------------------------------------- paper plant


@pytest.fixture(scope="module")
def paper():
    plant = sb.Beam.paper().assemble().plant()
    P = sb.generalized_plant(plant, sb.Weights.paper())
    return P, sb.hinfsyn(P)


def test_paper_order_2_close_to_full_order(paper):
    P, full = paper
    design = sb.hifoo(P, order=2, seed=0, starts=0, init=full)
    assert isinstance(design, sb.HinfDesign)
    assert design.info["stable"]
    K = design.controller
    assert isinstance(K, sb.Controller)
    assert np.max(np.linalg.eigvals(sb.lft_matrices(P, K)[0]).real) < 0
    ratio = design.closed_loop_norm / full.closed_loop_norm
    assert 1.0 - 1e-6 <= ratio <= 1.25, ratio
    assert np.max(np.linalg.eigvals(K.A).real) < 0  # stable controller by default
    assert len(design.info["phase_history"]["sqp"]) > 1  # the peaks' SQP took over from BFGS


@pytest.mark.parametrize("order", [0, 1])
def test_paper_low_orders_stabilise(paper, order):
    P, full = paper
    design = sb.hifoo(P, order=order, seed=0, starts=0, init=full, max_time=6.0)
    assert design.info["stable"] and np.isfinite(design.closed_loop_norm)
    assert design.closed_loop_norm >= full.closed_loop_norm * (1 - 1e-6)


def test_same_seed_same_controller(paper):
    P, full = paper
    runs = [sb.hifoo(P, order=0, seed=3, starts=2, init=full) for _ in range(2)]
    a, b = (r.controller for r in runs)
    for m in ("A", "B", "C", "D"):
        np.testing.assert_array_equal(getattr(a, m), getattr(b, m))
    assert runs[0].closed_loop_norm == runs[1].closed_loop_norm


# -------------------------------------------------------------------------------- bad input


def test_bad_input_is_rejected():
    P, _ = load("HE1")
    with pytest.raises(sb.InputError, match="^order"):
        sb.hifoo(P, order=-1)
    with pytest.raises(sb.InputError, match="^P"):
        sb.hifoo("plant")
    with pytest.raises(sb.InputError, match="^eps"):
        sb.hifoo(P, eps=-1.0)
    with pytest.raises(sb.InputError, match="^max_time"):
        sb.hifoo(P, max_time=0)
    with pytest.raises(sb.InputError, match="^init"):
        sb.hifoo(P, order=2, init=np.zeros((P.nu, P.ny)))
    with pytest.raises(sb.InputError, match="^progress"):
        sb.hifoo(P, progress="yes")
    rust, _ = objectives(P, 0)
    with pytest.raises(sb.InputError, match="^phase"):
        rust.evaluate(np.zeros(rust.n_variables), "fast")
    with pytest.raises(sb.InputError, match="^x"):
        rust.evaluate(np.zeros(rust.n_variables + 1), "hinf")


def test_unstabilisable_plant_says_so():
    # ẋ = x + 0·u: no controller can move the unstable pole.
    P = sb.GeneralizedPlant.from_matrices(
        [[1.0]], [[1.0]], [[0.0]], [[1.0]], [[1.0]], [[0.0]], [[1.0]], [[0.0]]
    )
    with pytest.raises(sb.NumericalError, match="no stabilising order-1 controller"):
        sb.hifoo(P, order=1, seed=0, starts=1)


def test_max_time_returns_best_so_far_and_progress_is_reported():
    P, _ = load("HE1")
    calls = []
    design = sb.hifoo(
        P, order=2, seed=0, starts=3, max_time=0.05, progress=lambda done, total: calls.append((done, total))
    )
    assert design.info["stopped"] == "max_time"
    assert design.design_time < 5.0
    assert calls and calls[-1][0] == calls[-1][1]
    if design.info["stable"]:
        assert np.isfinite(design.closed_loop_norm)


def test_progress_never_goes_back_through_the_race_and_the_sqp():
    P, _ = load("HE1")
    calls = []
    design = sb.hifoo(P, order=1, seed=0, starts=1, progress=lambda done, total: calls.append(done))
    assert design.info["phase_history"]["sqp"], "the SQP ran"
    assert all(b >= a - 1e-12 for a, b in zip(calls, calls[1:], strict=False)), calls
    assert design.info["piece_evaluations"] > 0


@pytest.mark.parametrize("order", [0, 1])
def test_static_plant(order):
    # issue 16: "ValueError: zero-size array"; the optimum is 0.5 at K = 0
    empty = np.zeros
    P = sb.GeneralizedPlant.from_matrices(
        empty((0, 0)), empty((0, 2)), empty((0, 1)), empty((2, 0)), empty((1, 0)),
        np.diag([0.5, 0.0]), [[0.0], [1.0]], [[1.0, 1.0]],
    )  # fmt: skip
    design = sb.hifoo(P, order=order, seed=0, starts=1, max_time=10.0)
    assert design.order == order and design.controller.order == order
    assert design.closed_loop_norm == pytest.approx(0.5, rel=1e-6)
    assert design.closed_loop_norm == pytest.approx(sb.hinf_norm(sb.lft_matrices(P, design.controller)).value)
    # z = w + u, y = w + u/2 (D22 ≠ 0): K = −2 cancels w
    P = sb.GeneralizedPlant.from_matrices(
        empty((0, 0)), empty((0, 1)), empty((0, 1)), empty((1, 0)), empty((1, 0)),
        [[1.0]], [[1.0]], [[1.0]], [[0.5]],
    )  # fmt: skip
    design = sb.hifoo(P, order=order, seed=0, starts=1, max_time=10.0)
    assert design.closed_loop_norm < 1e-6
