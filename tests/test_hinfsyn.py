"""Full-order H∞ synthesis: parity with slycot, certification, the paper plant, errors, reduction."""

import control
import numpy as np
import pytest
import scipy.optimize
from peers import independent_norm, slycot

import smartbeam_rs as sb


def reference_norm(sys):
    """‖sys‖∞ computed independently of the Rust kernel (AB13DD), inf when unstable."""
    A, B, C, D = (np.asarray(M, dtype=float) for M in (sys.A, sys.B, sys.C, sys.D))
    if A.size and np.linalg.eigvals(A).real.max() >= 0:
        return np.inf
    return independent_norm(A, B, C, D)


def random_plant(seed, n=5, nw=3, nu=2, nz=3, ny=2, d11=False, d22=False):
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n))
    if seed % 2:  # half of them stable, half (generically) unstable
        A -= (np.linalg.eigvals(A).real.max() + 0.5) * np.eye(n)
    return sb.GeneralizedPlant.from_matrices(
        A,
        rng.standard_normal((n, nw)),
        rng.standard_normal((n, nu)),
        rng.standard_normal((nz, n)),
        rng.standard_normal((ny, n)),
        0.3 * rng.standard_normal((nz, nw)) if d11 else np.zeros((nz, nw)),
        rng.standard_normal((nz, nu)),
        rng.standard_normal((ny, nw)),
        0.5 * rng.standard_normal((ny, nu)) if d22 else None,
    )


def assert_certified(P, design):
    K = design.controller
    assert isinstance(K, sb.Controller)
    assert isinstance(K.to_control(), control.StateSpace)
    assert design.order == K.nstates == K.order == P.n_states
    closed = sb.lft(P, K)
    assert np.linalg.eigvals(closed.A).real.max() < 0
    independent = reference_norm(closed)
    assert independent <= design.gamma * (1 + 1e-3)
    assert design.closed_loop_norm == pytest.approx(independent, rel=1e-6)


def check_against_slycot(P, ours):
    """γ within 1 % of SB10AD's where SB10AD's own controller achieves its γ; otherwise
    (SB10AD's closed loop exceeds the γ it reports) ours must beat its achieved norm."""
    slycot()  # python-control's hinfsyn is SB10AD
    _, closed_slycot, gamma_slycot, _ = control.hinfsyn(P.sys, P.ny, P.nu)
    achieved_slycot = reference_norm(closed_slycot)
    if achieved_slycot <= gamma_slycot * (1 + 1e-3):
        assert ours.gamma == pytest.approx(gamma_slycot, rel=1e-2)
        return True
    assert ours.closed_loop_norm <= achieved_slycot
    return False


# slycot takes seconds per call here, so the sample is small
@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize("d11", [False, True])
def test_parity_with_slycot_random(seed, d11):
    P = random_plant(seed, d11=d11)
    ours = sb.hinfsyn(P)
    assert_certified(P, ours)
    assert check_against_slycot(P, ours)  # these seeds are all regular cases for SB10AD


def test_slycot_gamma_not_achieved_ours_is():
    """Seed 7 with D11: SB10AD reports 3.15 but its controller gives 3.39; the X∞
    Hamiltonian has imaginary-axis eigenvalues below 3.34, so that γ is not achievable."""
    P = random_plant(7, d11=True)
    ours = sb.hinfsyn(P)
    assert_certified(P, ours)
    assert not check_against_slycot(P, ours)
    with pytest.raises(sb.InputError, match="below the optimum"):
        sb.hinfsyn(P, gamma=3.2)


def test_parity_with_slycot_d22_loop_shift():
    P = random_plant(20, n=4, d22=True)
    ours = sb.hinfsyn(P)
    assert_certified(P, ours)
    check_against_slycot(P, ours)


def test_mixed_sensitivity_textbook():
    """Skogestad & Postlethwaite Example 2.11: G = 200/((10s+1)(0.05s+1)²), W1, W2, W3."""
    G = control.tf([200], [0.025, 1.01, 10.1, 1])  # (10s+1)(0.05s+1)^2 expanded
    M, wb, A_ = 1.5, 10.0, 1e-4
    W1 = control.tf([1 / M, wb], [1, wb * A_])
    W2 = control.tf([0.1], [1])
    W3 = control.tf([1, 0.1 * wb], [0.01, wb])  # biproper, rises at high frequency
    aug = control.augw(control.ss(G), W1, W2, W3)
    n = aug.nstates
    P = sb.GeneralizedPlant.from_matrices(
        aug.A,
        aug.B[:, :1],
        aug.B[:, 1:],
        aug.C[:-1],
        aug.C[-1:],
        aug.D[:-1, :1],
        aug.D[:-1, 1:],
        aug.D[-1:, :1],
        aug.D[-1:, 1:],
    )
    assert P.n_states == n
    ours = sb.hinfsyn(P)
    assert_certified(P, ours)
    assert check_against_slycot(P, ours)


@pytest.fixture(scope="module")
def paper_problem():
    plant = sb.Beam.paper().assemble().plant()
    return plant, sb.generalized_plant(plant)


def test_paper_plant_slycot_refuses_ours_certifies(paper_problem):
    plant, P = paper_problem
    slycot()
    with pytest.raises(Exception, match="full row rank|rank"):
        control.hinfsyn(P.sys, P.ny, P.nu)
    design = sb.hinfsyn(P)
    assert design.order == 36
    assert design.closed_loop_norm <= design.gamma * (1 + 1e-3)
    # the history brackets the optimum: a feasible γ within tol of an infeasible one
    feasible = [g for g, ok in design.history if ok]
    infeasible = [g for g, ok in design.history if not ok]
    assert min(feasible) == pytest.approx(design.gamma)
    assert max(g for g in infeasible if g < design.gamma) >= design.gamma * (1 - 2e-4)
    # closed loop stable with the beam itself
    K = design.controller
    A = np.block([[plant.A + plant.B @ K.D @ plant.C, plant.B @ K.C], [K.B @ plant.C, K.A]])
    assert np.linalg.eigvals(A).real.max() < 0
    assert design.info["riccati_residuals"][0] < 1e-10
    assert design.design_time > 0


def test_paper_design_cuts_the_quasi_static_response(paper_problem):
    """With Weights.paper() γ < 1 and the loop cuts the DC and resonant gains tenfold."""
    plant, P = paper_problem
    design = sb.hinfsyn(P)
    assert 0.5 < design.gamma < 1.0
    maps = sb.closed_loop_maps(plant, design)
    first = 2 * np.pi * sb.Beam.paper().assemble().natural_frequencies(1)[0]
    omega = np.array([1e-2, 2 * np.pi * 10.0, first])
    closed = np.abs(maps.disturbance_to_error(1j * omega))[-1, 6]  # tip force -> tip
    opened = np.abs(maps.open_loop_disturbance_to_error(1j * omega))[-1, 6]
    assert np.all(closed < 0.12 * opened), closed / opened


def test_given_gamma_above_and_below_optimum():
    P = random_plant(3)
    opt = sb.hinfsyn(P)
    relaxed = sb.hinfsyn(P, gamma=1.5 * opt.gamma)
    assert relaxed.gamma == pytest.approx(1.5 * opt.gamma)
    assert relaxed.closed_loop_norm < relaxed.gamma
    assert_certified(P, relaxed)
    with pytest.raises(sb.InputError, match="gamma: .* below the optimum"):
        sb.hinfsyn(P, gamma=0.9 * opt.gamma)


def test_bad_input():
    P = random_plant(0)
    with pytest.raises(sb.InputError, match="P: expected a GeneralizedPlant"):
        sb.hinfsyn(P.sys)
    with pytest.raises(sb.InputError, match="tol"):
        sb.hinfsyn(P, tol=0.0)
    with pytest.raises(sb.InputError, match="gamma"):
        sb.hinfsyn(P, gamma=-1.0)
    bad_d12 = sb.GeneralizedPlant.from_matrices(
        P.A, P.B1, P.B2, P.C1, P.C2, P.D11, np.array([[1.0, 2.0], [2.0, 4.0], [0.0, 0.0]]), P.D21
    )
    with pytest.raises(sb.InputError, match="P.D12: must have full column rank"):
        sb.hinfsyn(bad_d12)
    bad_d21 = sb.GeneralizedPlant.from_matrices(
        P.A, P.B1, P.B2, P.C1, P.C2, P.D11, P.D12, np.array([[1.0, 0.0, 0.0], [2.0, 0.0, 0.0]])
    )
    with pytest.raises(sb.InputError, match="P.D21: must have full row rank"):
        sb.hinfsyn(bad_d21)
    wide = random_plant(1, nu=4, nz=3)
    with pytest.raises(sb.InputError, match="nu=4 > nz=3"):
        sb.hinfsyn(wide)


def test_unstabilisable_and_undetectable():
    A = np.diag([1.0, -1.0])
    kw = dict(
        B1=np.eye(2),
        C1=np.eye(2),
        D11=np.zeros((2, 2)),
        D12=np.array([[0.0], [1.0]]),
        D21=np.array([[0.0, 1.0]]),
    )
    unreachable = sb.GeneralizedPlant.from_matrices(
        A, B2=np.array([[0.0], [1.0]]), C2=np.array([[1.0, 1.0]]), **kw
    )
    with pytest.raises(sb.InputError, match="not stabilisable"):
        sb.hinfsyn(unreachable)
    unseen = sb.GeneralizedPlant.from_matrices(
        A, B2=np.array([[1.0], [1.0]]), C2=np.array([[0.0, 1.0]]), **kw
    )
    with pytest.raises(sb.InputError, match="not detectable"):
        sb.hinfsyn(unseen)


# ----------------------------------------------------------------------- reduction


def test_reduce_stable_controller_error_bound():
    P = random_plant(5, n=8, nw=3, nz=3)
    design = sb.hinfsyn(P)
    K = sb.as_controller(design)
    hsv = sb.hankel_singular_values(design)
    n_unstable = int(np.sum(np.linalg.eigvals(K.A).real >= 0))
    for order in (n_unstable + 2, n_unstable + 4):
        Kr = sb.reduce(design, order)
        assert Kr.order == order
        kept = order - n_unstable
        bound = 2 * hsv[kept:].sum()
        err = sb.Controller(
            np.block([[K.A, np.zeros((K.order, Kr.order))], [np.zeros((Kr.order, K.order)), Kr.A]]),
            np.vstack([K.B, Kr.B]),
            np.hstack([K.C, -Kr.C]),
            K.D - Kr.D,
        )
        assert reference_norm(err.to_control()) <= bound * (1 + 1e-6) + 1e-12


def test_reduce_keeps_unstable_part():
    A = np.diag([2.0, -1.0, -50.0, -300.0])
    B = np.array([[1.0], [1.0], [1.0], [1e-3]])
    C = np.array([[1.0, 1.0, 1.0, 1e-3]])
    K = sb.Controller(A, B, C, np.zeros((1, 1)))
    Kr = sb.reduce(K, 2)
    poles = np.sort(np.linalg.eigvals(Kr.A).real)
    assert poles[-1] == pytest.approx(2.0)
    assert poles[0] == pytest.approx(-1.0, rel=0.2)
    with pytest.raises(sb.InputError, match="unstable poles"):
        sb.reduce(K, 0)
    with pytest.raises(sb.InputError, match="order: must be <="):
        sb.reduce(K, 5)


def static_plant(D11, D12, D21, D22=None):
    """A plant without states: ``z = D11 w + D12 u``, ``y = D21 w + D22 u``."""
    D11, D12, D21 = (np.atleast_2d(np.asarray(M, dtype=float)) for M in (D11, D12, D21))
    (nz, nw), nu, ny = D11.shape, D12.shape[1], D21.shape[0]
    empty = np.zeros
    return sb.GeneralizedPlant.from_matrices(
        empty((0, 0)), empty((0, nw)), empty((0, nu)), empty((nz, 0)), empty((ny, 0)), D11, D12, D21, D22
    )


def test_static_plant_is_the_static_hinf_problem():
    # issue 16: "no feasible gamma up to 2.6e120"; the optimum is 0.5 at K = 0
    design = sb.hinfsyn(static_plant(np.diag([0.5, 0.0]), [[0.0], [1.0]], [[1.0, 1.0]]))
    assert design.order == 0 and design.controller.D == pytest.approx(0.0, abs=1e-6)
    assert design.gamma == pytest.approx(0.5, rel=2e-4) and design.closed_loop_norm == pytest.approx(0.5)
    # z = w + u, y = w + u/2: K = −2 cancels w exactly (loop shift of D22)
    design = sb.hinfsyn(static_plant([[1.0]], [[1.0]], [[1.0]], [[0.5]]))
    assert design.controller.D == pytest.approx(-2.0)
    assert design.closed_loop_norm == pytest.approx(0, abs=1e-12)


@pytest.mark.parametrize("seed", range(4))
def test_static_plant_optimum_matches_a_scan_over_the_gain(seed):
    rng = np.random.default_rng(seed)
    P = static_plant(rng.standard_normal((3, 3)), rng.standard_normal((3, 1)), rng.standard_normal((1, 3)))
    design = sb.hinfsyn(P)

    def norm(k):
        return np.linalg.norm(P.D11 + k * P.D12 @ P.D21, 2)

    gains = np.linspace(-20, 20, 2001)
    best = gains[np.argmin([norm(k) for k in gains])]
    optimum = scipy.optimize.minimize_scalar(norm, bounds=(best - 0.04, best + 0.04), method="bounded").fun
    assert optimum * (1 - 1e-9) <= design.closed_loop_norm <= optimum * (1 + 2e-4)
    assert design.gamma >= optimum * (1 - 1e-9)
    D = sb.lft_matrices(P, design.controller)[3]
    assert design.closed_loop_norm == pytest.approx(np.linalg.norm(D, 2))


def test_a_disturbance_that_reaches_nothing_has_optimum_zero():
    # B1 = 0, D11 = 0: every γ > 0 is feasible; the iteration used to halve γ forever
    one, zero = [[1.0]], [[0.0]]
    P = sb.GeneralizedPlant.from_matrices([[-1.0]], zero, one, one, one, zero, one, one)
    design = sb.hinfsyn(P)
    assert design.closed_loop_norm == 0.0 and design.gamma < 1e-6
    design = sb.hinfsyn(static_plant(np.zeros((2, 2)), [[0.0], [1.0]], [[1.0, 1.0]]))
    assert design.closed_loop_norm == 0.0


def test_a_tolerance_below_rounding_ends_the_bisection():
    # found by tests/test_fuzz.py: tol = 5e-324 bisected forever between adjacent floats
    P = random_plant(3)
    fine = sb.hinfsyn(P, tol=5e-324)
    assert fine.gamma == pytest.approx(sb.hinfsyn(P, tol=1e-9).gamma, rel=1e-8)
