"""LQR, reduced-order and Kalman observers, the observer-based controller (paper §4, §6)."""

import control
import numpy as np
import pytest
import scipy.linalg
import scipy.signal

import smartbeam_rs as sb
from smartbeam_rs.observers import _pole_mismatch


@pytest.fixture(scope="module")
def paper_plant():
    return sb.Beam.paper().assemble().plant()


def random_plant(seed, n=6, m=2, p=2, q=3):
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n))
    return sb.Plant(A, rng.standard_normal((n, m)), rng.standard_normal((n, q)), rng.standard_normal((p, n)))


def closed_loop(plant, K):
    """Plant ẋ = Ax + Bu, y = Cx with u = C_K x_K + D_K y."""
    return np.block([[plant.A + plant.B @ K.D @ plant.C, plant.B @ K.C], [K.B @ plant.C, K.A]])


# ------------------------------------------------------------------------- LQR


@pytest.mark.parametrize("seed", range(6))
def test_lqr_matches_python_control_on_well_scaled_plants(seed):
    plant = random_plant(seed)
    rng = np.random.default_rng(100 + seed)
    L = rng.standard_normal((6, 6))
    Q = L @ L.T + 0.1 * np.eye(6)
    R = np.diag(rng.uniform(0.5, 2.0, 2))
    lq = sb.lqr_design(plant, Q, R)
    K, X, _ = control.lqr(plant.A, plant.B, Q, R)
    assert np.allclose(lq.gain, K, rtol=1e-9, atol=1e-9 * np.abs(K).max())
    assert np.allclose(lq.riccati, X, rtol=1e-9, atol=1e-9 * np.abs(X).max())
    # (python-control returns its poles in single precision: compare with A − BK instead)
    assert _pole_mismatch(np.linalg.eigvals(plant.A - plant.B @ K), lq.closed_loop_poles) < 1e-9
    assert lq.residual < 1e-12


def test_lqr_paper_plant_defaults(paper_plant):
    lq = sb.lqr_design(paper_plant)
    n = paper_plant.n_states
    expected_q = np.zeros(n)
    expected_q[[0, 2, 4, 6]] = 1.0 / 0.00316228**2  # displacement states w1..w4
    assert np.allclose(lq.Q, np.diag(expected_q))
    assert np.allclose(lq.R, 1e-4 * np.eye(4))
    assert lq.gain.shape == (4, n)
    assert lq.residual < 1e-10
    assert lq.closed_loop_poles.real.max() < 0
    # the closed-loop poles are those of A − B·gain, and they moved (more damping)
    direct = np.linalg.eigvals(paper_plant.A - paper_plant.B @ lq.gain)
    assert _pole_mismatch(lq.closed_loop_poles, direct) < 1e-8
    assert lq.closed_loop_poles.real.max() < paper_plant.poles().real.max()
    # X solves the CARE in the caller's coordinates and is PSD
    X = lq.riccati
    assert np.allclose(X, X.T)
    assert np.linalg.eigvalsh(X).min() > -1e-12 * np.abs(X).max()


def test_lqr_paper_plant_beats_scipy_residual(paper_plant):
    """scipy's solver is far less accurate on the stiff beam; ours agrees to its accuracy."""
    lq = sb.lqr_design(paper_plant)
    X_scipy = scipy.linalg.solve_continuous_are(paper_plant.A, paper_plant.B, lq.Q, lq.R)
    assert np.linalg.norm(X_scipy - lq.riccati) / np.linalg.norm(lq.riccati) < 1e-4
    G = paper_plant.B @ np.linalg.solve(lq.R, paper_plant.B.T)
    from smartbeam_rs._riccati import care_residual

    assert lq.residual <= care_residual(paper_plant.A, G, lq.Q, X_scipy)


def test_bryson_weights_custom_limits(paper_plant):
    Q, R = sb.bryson_weights(paper_plant, max_displacement=1e-3, max_voltage=500.0)
    assert Q[0, 0] == pytest.approx(1e6)
    assert Q[1, 1] == 0.0
    assert R[0, 0] == pytest.approx(1 / 500.0**2)


def test_lqr_static_controller_sign(paper_plant):
    lq = sb.lqr_design(paper_plant)
    K = lq.controller()
    assert np.array_equal(K.D, -lq.gain)


@pytest.mark.parametrize(
    ("Q", "R", "match"),
    [
        (np.eye(5), None, "Q: expected shape"),
        (None, np.eye(3), "R: expected shape"),
        (np.triu(np.ones((16, 16))), None, "Q: must be symmetric"),
        (-np.eye(16), None, "Q: must be positive semidefinite"),
        (None, np.diag([1.0, 1.0, 1.0, -1.0]), "R: must be positive definite"),
        (None, np.zeros((4, 4)), "R: must be positive definite"),
        (np.full((16, 16), np.nan), None, "Q: contains NaN"),
    ],
)
def test_lqr_bad_weights(paper_plant, Q, R, match):
    with pytest.raises(sb.InputError, match=match):
        sb.lqr_design(paper_plant, Q, R)


def test_lqr_unstabilisable_plant():
    A = np.diag([1.0, -2.0, -3.0])
    B = np.array([[0.0], [1.0], [1.0]])  # the unstable mode is unreachable
    plant = sb.Plant(A, B, np.eye(3), np.eye(3))
    with pytest.raises(sb.InputError, match="not stabilisable"):
        sb.lqr_design(plant, np.eye(3), np.eye(1))


def test_lqr_undetectable_imaginary_mode():
    A = np.array([[0.0, 1.0], [-1.0, 0.0]])  # undamped oscillator
    plant = sb.Plant(A, np.array([[0.0], [1.0]]), np.eye(2), np.eye(2))
    with pytest.raises(sb.InputError, match="not weighted by Q"):
        sb.lqr_design(plant, np.zeros((2, 2)), np.eye(1))


def test_lqr_rejects_non_plant():
    with pytest.raises(sb.InputError, match="plant"):
        sb.lqr_design("beam")


# ------------------------------------------------------------ reduced-order observer


def test_reduced_observer_paper_order_and_poles(paper_plant):
    obs = sb.reduced_order_observer(paper_plant)
    assert obs.order == 12
    assert obs.kind == "reduced-order"
    assert _pole_mismatch(obs.poles, np.linalg.eigvals(obs.A)) <= 1e-6
    assert obs.placement_error <= 1e-6
    # "about twice as fast": the slowest observer pole is twice the first natural frequency
    w1 = np.abs(paper_plant.poles()).min()
    assert np.abs(obs.poles).min() == pytest.approx(2 * w1, rel=1e-12)
    assert obs.poles.real.max() < 0


def test_reduced_observer_user_real_poles_knv0():
    plant = random_plant(3, n=6, p=2)
    poles = -np.array([1.0, 2.0, 3.0, 4.0])
    obs = sb.reduced_order_observer(plant, poles)
    assert obs.order == 4
    assert _pole_mismatch(poles, np.linalg.eigvals(obs.A)) <= 1e-6


def test_reduced_observer_reconstructs_state_exactly_at_zero_error(paper_plant):
    """With v = w (zero error), x̂ = C_o v + D_o y is exactly x: the observer is consistent."""
    obs = sb.reduced_order_observer(paper_plant)
    rng = np.random.default_rng(1)
    x = rng.standard_normal(paper_plant.n_states)
    y = paper_plant.C @ x
    # x̂ = C_o x_o + D_o y must be able to represent x: solve for x_o in least squares
    xo, *_ = np.linalg.lstsq(obs.C, x - obs.D @ y, rcond=None)
    assert np.allclose(obs.C @ xo + obs.D @ y, x, atol=1e-10 * np.abs(x).max())
    # measured components are passed through: C x̂ = y regardless of x_o
    assert np.allclose(paper_plant.C @ obs.C, 0.0, atol=1e-12)
    assert np.allclose(paper_plant.C @ obs.D, np.eye(4), atol=1e-12)


def _observer_error_history(plant, obs, x0, t, u):
    """Simulate plant and observer side by side (exact ZOH via lsim) and return x − x̂."""
    n, k = plant.n_states, obs.order
    A = np.block([[plant.A, np.zeros((n, k))], [obs.B_y @ plant.C, obs.A]])
    B = np.vstack([plant.B, obs.B_u])
    sys = scipy.signal.StateSpace(A, B, np.eye(n + k), np.zeros((n + k, plant.n_inputs)))
    _, _, states = scipy.signal.lsim(sys, u, t, X0=np.concatenate([x0, np.zeros(k)]))
    x, xo = states[:, :n], states[:, n:]
    xhat = xo @ obs.C.T + (x @ plant.C.T) @ obs.D.T
    return x - xhat


def test_reduced_observer_estimation_error_decays(paper_plant):
    obs = sb.reduced_order_observer(paper_plant)
    rng = np.random.default_rng(7)
    x0 = 1e-4 * rng.standard_normal(paper_plant.n_states)
    t = np.linspace(0.0, 0.02, 4001)
    u = 50.0 * np.sin(2 * np.pi * 200.0 * t)[:, None] * np.ones((1, 4))
    err = _observer_error_history(paper_plant, obs, x0, t, u)
    scale = np.abs(err[0]).max()
    assert scale > 0
    # slowest error pole: Re = −2·ω1·0.5 ≈ −1018/s → e^{−20} after 20 ms
    assert np.abs(err[-1]).max() < 1e-6 * scale
    # measured displacements are never in error
    assert np.abs(err @ paper_plant.C.T).max() < 1e-9 * scale


@pytest.mark.parametrize(
    ("poles", "match"),
    [
        (-np.arange(1.0, 12.0), "expected 12 poles"),
        (np.r_[-np.arange(1.0, 12.0), 1.0], "open left half plane"),
        (np.r_[-np.arange(1.0, 11.0), -1 + 1j, -2 + 1j], "conjugate pairs"),
        (np.r_[-np.ones(5), -np.arange(2.0, 9.0)], "repeated more than 4 times"),
    ],
)
def test_reduced_observer_bad_poles(paper_plant, poles, match):
    with pytest.raises(sb.InputError, match=match):
        sb.reduced_order_observer(paper_plant, poles)


def test_reduced_observer_unobservable_plant():
    A = np.diag([-1.0, -2.0, -3.0])
    C = np.array([[1.0, 1.0, 0.0]])  # mode −3 invisible
    plant = sb.Plant(A, np.ones((3, 1)), np.eye(3), C)
    with pytest.raises(sb.InputError, match="not observable"):
        sb.reduced_order_observer(plant)


def test_reduced_observer_rank_deficient_c():
    plant = random_plant(0)
    bad = sb.Plant(plant.A, plant.B, plant.G, np.vstack([plant.C[0], 2 * plant.C[0]]))
    with pytest.raises(sb.InputError, match="full row rank"):
        sb.reduced_order_observer(bad)


# --------------------------------------------------------------------- Kalman


@pytest.mark.parametrize("seed", range(4))
def test_kalman_matches_python_control_lqe(seed):
    plant = random_plant(seed)
    W, V = np.eye(3), np.diag([0.5, 2.0])
    obs = sb.kalman_observer(plant, W, V)
    L, _, _ = control.lqe(plant.A, plant.G, plant.C, W, V)
    assert np.allclose(obs.gain, L, rtol=1e-9, atol=1e-9 * np.abs(L).max())
    assert obs.order == 6
    assert _pole_mismatch(np.linalg.eigvals(plant.A - L @ plant.C), obs.achieved_poles) < 1e-9


def test_kalman_paper_plant_defaults(paper_plant):
    obs = sb.kalman_observer(paper_plant)
    assert obs.order == 16
    assert np.linalg.eigvals(obs.A).real.max() < 0
    W, V = sb.paper_noise_intensities(paper_plant)
    # the Noise.paper() floor ±5e-7 m, uniform (variance a²/3), held over 1e-4 s
    assert V == pytest.approx((5e-7) ** 2 / 3 * 1e-4 * np.eye(4), rel=1e-12, abs=0)
    assert W == pytest.approx(0.1**2 * 1e-4 * np.eye(8), rel=1e-12, abs=0)


def test_kalman_bad_noise(paper_plant):
    with pytest.raises(sb.InputError, match="measurement_noise: must be positive definite"):
        sb.kalman_observer(paper_plant, measurement_noise=np.zeros((4, 4)))
    with pytest.raises(sb.InputError, match="process_noise: expected shape"):
        sb.kalman_observer(paper_plant, process_noise=np.eye(3))


# ---------------------------------------------------------- observer-based controller


@pytest.mark.parametrize("kind", ["reduced", "kalman"])
def test_observer_controller_separation_principle(paper_plant, kind):
    lq = sb.lqr_design(paper_plant)
    if kind == "reduced":
        obs = sb.reduced_order_observer(paper_plant)
    else:
        obs = sb.kalman_observer(paper_plant)
    K = sb.observer_controller(lq, obs)
    assert isinstance(K, sb.Controller)
    assert K.order == obs.order
    poles = np.linalg.eigvals(closed_loop(paper_plant, K))
    assert poles.real.max() < 0
    expected = np.concatenate([lq.closed_loop_poles, obs.achieved_poles])
    assert _pole_mismatch(expected, poles) < 1e-6


def test_observer_controller_via_generalized_plant_lft(paper_plant):
    """The same loop through the package's LFT machinery (u = K y, no hidden minus)."""
    lq = sb.lqr_design(paper_plant)
    K = sb.observer_controller(lq, sb.reduced_order_observer(paper_plant))
    p = paper_plant
    P = sb.GeneralizedPlant.from_matrices(
        p.A, p.G, p.B, p.C, p.C, np.zeros((4, 8)), np.zeros((4, 4)), np.zeros((4, 8))
    )
    A_cl, *_ = sb.lft_matrices(P, K)
    assert np.linalg.eigvals(A_cl).real.max() < 0


def test_observer_controller_mismatch():
    lq = sb.lqr_design(random_plant(0), np.eye(6), np.eye(2))
    obs = sb.reduced_order_observer(random_plant(1, n=5, p=2))
    with pytest.raises(sb.InputError, match="obs: estimates 5 states"):
        sb.observer_controller(lq, obs)
    with pytest.raises(sb.InputError, match="lq: expected an LQRDesign"):
        sb.observer_controller(obs, obs)


def test_empty_sizes():
    # found by tests/test_fuzz.py: NumPy's "zero-size array" from the weight checks and the poles
    no_states = sb.Plant(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((0, 1)), np.zeros((1, 0)))
    assert sb.lqr_design(no_states, np.zeros((0, 0)), np.eye(1)).gain.shape == (1, 0)
    no_inputs = sb.Plant([[-1.0]], np.zeros((1, 0)), [[1.0]], [[1.0]])
    design = sb.lqr_design(no_inputs, np.eye(1), np.zeros((0, 0)))
    assert design.gain.shape == (0, 1) and design.riccati == pytest.approx(0.5)  # −2X + 1 = 0
