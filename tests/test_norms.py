"""H∞ norms, peak frequencies, gradients and frequency responses (smartbeam_rs.norms).

Parity against SLICOT AB13DD (slycot, test-only peer) and the NumPy twin
``smartbeam_rs.reference.norms``.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import control
import numpy as np
import pytest
import scipy.linalg
from peers import ab13dd

import smartbeam_rs as sb
from smartbeam_rs.reference import norms as ref
from smartbeam_rs.reference.systems import random_modal_system

DATA = Path(__file__).resolve().parent / "data"


def balanced(A, B, C):
    Ab, T = scipy.linalg.matrix_balance(A, permute=False)
    t = np.diag(T)
    return Ab, B / t[:, None], C * t[None, :]


def _sizes(count=200, seed=1):
    rng = np.random.default_rng(seed)
    out = []
    for k in range(count):
        if k < 6:
            n = [72, 100, 120, 150, 90, 64][k]
        else:
            n = int(rng.integers(2, 31))
        out.append((k, n, int(rng.integers(1, 11)), int(rng.integers(1, 11)), k % 2 == 0))
    return out


def test_matches_ab13dd_on_200_random_systems():
    rng = np.random.default_rng(12345)
    peaks_checked = 0
    for k, n, m, p, with_d in _sizes():
        A, B, C, D = random_modal_system(rng, n, m, p, with_d)
        ours = sb.hinf_norm((A, B, C, D))
        gpeak, fpeak = ab13dd(A, B, C, D)
        rel = abs(ours.value - gpeak) / gpeak
        assert rel <= 1e-8, (k, n, m, p, with_d, ours, gpeak, fpeak)
        assert ours.iterations <= 10
        # Peak frequencies agree unless another peak is (numerically) as high.
        same = np.isclose(ours.peak_frequency, fpeak, rtol=1e-4) or (
            np.isinf(ours.peak_frequency) and np.isinf(fpeak)
        )
        if not same:
            other = sb.sigma((A, B, C, D), [fpeak])[0]
            assert other >= ours.value * (1 - 1e-8), (k, ours, fpeak, other)
        else:
            peaks_checked += 1
    assert peaks_checked >= 190


@pytest.mark.parametrize("disturbance", [False, True], ids=["u->y", "[u;d]->y"])
def test_paper_open_loop_matches_ab13dd_and_reference(disturbance):
    plant = sb.Beam.paper().assemble().plant()
    sys = plant.to_control(disturbance=disturbance)
    A, B, C, D = sys.A, sys.B, sys.C, sys.D
    assert np.linalg.norm(A) > 1e11  # the badly scaled case this is about
    ours = sb.hinf_norm(sys)
    # AB13DD works unbalanced and is off by ~1e-6 on this plant (σ at its own peak is below
    # the value it reports); the well-posed comparison is AB13DD on the balanced model.
    gpeak, fpeak = ab13dd(*balanced(A, B, C), D)
    assert abs(ours.value - gpeak) <= 1e-8 * gpeak
    assert ours.peak_frequency == pytest.approx(fpeak, rel=1e-6)
    value, peak, _ = ref.hinf_norm_bisection(A, B, C, D)
    assert abs(ours.value - value) <= 1e-8 * value
    assert sb.sigma(sys, [ours.peak_frequency])[0] == pytest.approx(ours.value, rel=1e-12)
    # The first mode (162 Hz) carries the peak.
    assert ours.peak_frequency / (2 * np.pi) == pytest.approx(162, rel=0.02)


def test_paper_closed_loop_matches_ab13dd_and_reference():
    # T_zw of the paper's weighted plant with the full-order sb.hinfsyn controller: an
    # H∞-optimal, nearly all-pass closed loop (σ_max flat to ~1e-10 up to 10⁴ rad/s) with
    # a controller pole near −3e8, so the peak frequency is not unique and the full
    # Hamiltonian eigenvalue problem, not the squared spectrum, certifies the bound.
    plant = sb.Beam.paper().assemble().plant()
    P = sb.generalized_plant(plant, sb.Weights.paper())
    closed = P.lft(sb.hinfsyn(P).controller)
    A, B, C, D = closed.A, closed.B, closed.C, closed.D
    assert A.shape == (72, 72) and np.abs(np.linalg.eigvals(A)).max() > 1e8
    ours = sb.hinf_norm(closed)
    gpeak, _ = ab13dd(*balanced(A, B, C), D)
    assert abs(ours.value - gpeak) <= 1e-8 * gpeak
    bisection = sb.hinf_norm(closed, method="bisection")
    assert abs(bisection.value - ours.value) <= 3e-10 * ours.value
    value, _, _ = ref.hinf_norm_bisection(A, B, C, D)
    assert abs(ours.value - value) <= 1e-8 * value
    # σ_max of the unbalanced model is only good to ~1e-11 here (the −3e8 pole), so the
    # checks are at the norm's tolerance: attained, and never exceeded on the plateau.
    assert sb.sigma(closed, [ours.peak_frequency])[0] == pytest.approx(ours.value, rel=1e-10)
    plateau = sb.sigma(closed, np.geomspace(1.0, 1e4, 400))
    assert plateau.max() <= ours.value * (1 + 2e-10)
    assert plateau.min() >= ours.value * (1 - 1e-8)


def test_levelset_bisection_and_reference_agree():
    rng = np.random.default_rng(7)
    for k in range(12):
        A, B, C, D = random_modal_system(rng, 2 + 3 * k, 1 + k % 3, 1 + k % 4, k % 2 == 1)
        ls = sb.hinf_norm((A, B, C, D), method="levelset")
        bi = sb.hinf_norm((A, B, C, D), method="bisection")
        value, _, iterations = ref.hinf_norm_bisection(A, B, C, D)
        # σ_max itself is only evaluated to ~1e-12 relative at the sharpest peaks (ζ ≈ 2e-4:
        # neighbouring ω one ulp apart differ by that much), so the peaks agree to 1e-11.
        assert bi.value <= ls.value * (1 + 1e-11)
        assert abs(ls.value - bi.value) <= 3e-10 * ls.value
        assert abs(ls.value - value) <= 3e-10 * ls.value
        assert bi.iterations > ls.iterations


def test_norm_bounds_a_dense_sigma_grid_and_is_attained():
    rng = np.random.default_rng(3)
    omega = np.concatenate([[0.0], np.geomspace(1e-2, 1e4, 20000)])
    for k in range(10):
        sys = random_modal_system(rng, 4 + 4 * k, 2, 3, k % 2 == 0, zeta_min=1e-3)
        r = sb.hinf_norm(sys)
        assert np.max(sb.sigma(sys, omega)) <= r.value * (1 + 1e-12)
        assert sb.sigma(sys, [r.peak_frequency])[0] == pytest.approx(r.value, rel=1e-12)


def test_a_bump_just_above_the_feedthrough_is_not_lost():
    """A loop met by the fixed-order search on the Cayley image of the sampled aluminium beam
    (79 states, 60 inputs, 3 outputs): σ_max stays below σ_max(D) = 20.36 except for a 0.18 %
    bump at ω ≈ 0.0295, between the poles. Every test frequency is below σ_max(D), and the
    Hamiltonian at σ_max(D)(1 + 2·tol) holds (γ²I − DᵀD)⁻¹ with condition 2.5e9 (‖H‖ ≈ 8e15),
    which lost the crossings: the norm came out as σ_max(D). It is the bump's peak."""
    data = np.load(DATA / "near_feedthrough_peak.npz")
    sys = tuple(data[k] for k in "ABCD")
    result = sb.hinf_norm(sys)
    sigma_d = np.linalg.norm(sys[3], 2)
    w = np.linspace(0.02, 0.04, 4001)
    grid = np.max(sb.sigma(sys, w))
    assert grid > sigma_d * 1.0015
    assert grid <= result.value <= grid * (1 + 1e-8)
    assert result.peak_frequency == pytest.approx(0.029516, rel=1e-4)
    assert np.max(sb.sigma(sys, [result.peak_frequency])) == pytest.approx(result.value, rel=1e-12)


def test_a_flat_peak_of_a_full_order_loop_is_found_from_any_start():
    """A Monte Carlo sample of the paper loop with the full-order controller (72 states):
    σ_max is flat within 1e-4 from DC to 1500 rad/s, its peak at 546 rad/s 8e-5 above σ_max(0).
    The controller's states give ``B`` and ``C`` entries near 1e6 whose products nearly cancel,
    and with ``(A, B, C)`` balanced alone the Hamiltonian's norm was 1.6e12: its crossings near
    0.5 and 818 rad/s were lost, so every search whose lower bound was σ_max(0) — a warm start
    away from the peak, bisection — "certified" that lower bound (8e-5 and 7e-6 below the norm)."""
    data = np.load(DATA / "flat_peak_full_order_loop.npz")
    sys = tuple(data[k] for k in "ABCD")
    cold = sb.hinf_norm(sys)
    w = np.linspace(0.0, 2000.0, 2001)
    grid = np.max(sb.sigma(sys, w))
    assert grid > sb.sigma(sys, [0.0])[0] * (1 + 5e-5)
    assert grid <= cold.value <= grid * (1 + 1e-8)
    assert cold.peak_frequency == pytest.approx(546.1, rel=1e-3)
    assert sb.sigma(sys, [cold.peak_frequency])[0] == pytest.approx(cold.value, rel=1e-12)
    for warm in (5000.0, 18000.0, 35000.0):
        assert sb.hinf_norm(sys, warm_frequency=warm).value == pytest.approx(cold.value, rel=1e-10)
    assert sb.hinf_norm(sys, method="bisection").value == pytest.approx(cold.value, rel=2e-10)


def test_a_low_bump_on_a_stiff_loop_is_found_from_a_warm_start_away_from_it():
    """COMPleib REA1 with an order-1 controller (5 states, ‖H‖ ≈ 9e6): σ_max rises 2e-5 above
    σ_max(0) at 0.12 rad/s. From a warm start far from it the first lower bound is σ_max(0), and
    at that level the two crossings are closer than the eigen-solve's error: they came out as the
    quadruple ±0.077 ± 0.139j, outside the acceptance band, and the search returned σ_max(0).
    Bisection, whose bracket such crossings cannot narrow, closed 7e-9 below the peak."""
    data = np.load(DATA / "rea1_order1_flat_bump_loop.npz")
    sys = tuple(data[k] for k in "ABCD")
    w = np.concatenate([[0.0], np.geomspace(1e-3, 1e3, 20001)])
    grid = np.max(sb.sigma(sys, w))
    assert grid > sb.sigma(sys, [0.0])[0] * (1 + 1e-5)
    for warm in (None, 1e-3, 1e6, 2e6):
        r = sb.hinf_norm(sys, warm_frequency=warm)
        assert grid <= r.value <= grid * (1 + 1e-8), warm
        assert r.peak_frequency == pytest.approx(0.1194, rel=1e-2)
    # Bisection's bracket closed 7e-9 below the peak there; its end point is polished.
    bisection = sb.hinf_norm(sys, method="bisection")
    assert grid <= bisection.value <= grid * (1 + 1e-8)


def test_closed_forms():
    # 1/(s + 2): peak 1/2 at DC.
    r = sb.hinf_norm(control.ss([[-2.0]], [[1.0]], [[1.0]], 0))
    assert r.value == pytest.approx(0.5, rel=1e-14) and r.peak_frequency == 0.0
    # Lightly damped second order: 1/(2ζ√(1−ζ²)) at ωn√(1−2ζ²).
    zeta, wn = 1e-4, 300.0
    sys = control.ss(control.tf([wn**2], [1, 2 * zeta * wn, wn**2]))
    r = sb.hinf_norm(sys)
    assert r.value == pytest.approx(1 / (2 * zeta * np.sqrt(1 - zeta**2)), rel=1e-10)
    assert r.peak_frequency == pytest.approx(wn * np.sqrt(1 - 2 * zeta**2), rel=1e-9)
    # Supremum at infinity.
    r = sb.hinf_norm(([[-1.0]], [[1.0]], [[-0.5]], [[1.0]]))
    assert r.value == pytest.approx(1.0) and np.isinf(r.peak_frequency)


def test_unstable_model_gives_inf():
    r = sb.hinf_norm(([[0.5, 3.0], [-3.0, 0.5]], [[1.0], [0.0]], [[1.0, 0.0]], [[0.0]]))
    assert np.isinf(r.value)
    assert r.peak_frequency == pytest.approx(3.0)
    assert r.stability == "unstable"
    value, _, _ = ref.hinf_norm_bisection(np.array([[1.0]]), [[1.0]], [[1.0]], [[0.0]])
    assert np.isinf(value)


def test_a_lossless_oscillator_is_marginal_in_every_basis():
    # issue 16: under a random similarity the computed poles fell on either side of the
    # axis, and the norm came out as ~1e13 or inf depending on the basis
    rng = np.random.default_rng(16)
    rotation = np.array([[0.0, 2.0], [-2.0, 0.0]])
    seen_sides = set()
    for _ in range(60):
        T = rng.normal(size=(2, 2)) * np.array([[1.0, 1e-3], [1e-3, 1.0]]) * 10.0 ** rng.uniform(0, 4)
        A = T @ rotation @ np.linalg.inv(T)
        seen_sides.add(bool(np.linalg.eigvals(A).real.max() < 0))
        r = sb.hinf_norm((A, rng.normal(size=(2, 1)), rng.normal(size=(1, 2)), [[0.0]]))
        assert (r.value, r.stability) == (np.inf, "marginal")
        assert r.peak_frequency == pytest.approx(2.0, rel=1e-6)
    assert seen_sides == {True, False}  # rounding put the poles on both sides of the axis
    # a light but real damping stays stable, with the attained σ_max as its norm
    A = T @ np.array([[-1e-8, 2.0], [-2.0, -1e-8]]) @ np.linalg.inv(T)
    sys = (A, rng.normal(size=(2, 1)), rng.normal(size=(1, 2)), [[0.0]])
    r = sb.hinf_norm(sys)
    assert r.stability == "stable" and r.value > 1e6
    assert sb.sigma(sys, [r.peak_frequency])[0] == pytest.approx(r.value, rel=1e-9)


def test_gradient_matches_central_differences():
    rng = np.random.default_rng(11)
    for k in range(4):
        A, B, C, D = random_modal_system(rng, 4 + 2 * k, 2, 2, k % 2 == 0, zeta_min=0.05)
        grad = sb.hinf_norm_gradient((A, B, C, D))
        mats = [A, B, C, D]
        for which, g in enumerate(grad):
            for idx in np.ndindex(g.shape):
                # (Steps below ~1e-7 would resolve differences of the norm at the level of
                # σ_max's own rounding, ~1e-15 relative at the peak.)
                h = 1e-6 * max(abs(mats[which][idx]), 0.1)
                plus = [x.copy() for x in mats]
                minus = [x.copy() for x in mats]
                plus[which][idx] += h
                minus[which][idx] -= h
                up = sb.hinf_norm(tuple(plus), tol=1e-13).value
                down = sb.hinf_norm(tuple(minus), tol=1e-13).value
                fd = (up - down) / (2 * h)
                assert fd == pytest.approx(g[idx], rel=1e-4, abs=1e-6 * (1 + abs(fd)))


def test_gradient_at_infinity_is_only_in_d():
    dA, dB, dC, dD = sb.hinf_norm_gradient(([[-1.0]], [[1.0]], [[-0.5]], [[1.0]]))
    assert dA[0, 0] == 0 and dB[0, 0] == 0 and dC[0, 0] == 0 and dD[0, 0] == pytest.approx(1.0)


def test_frequency_response_and_sigma_match_reference():
    rng = np.random.default_rng(5)
    A, B, C, D = random_modal_system(rng, 30, 3, 2, True)
    omega = np.concatenate([[0.0], np.geomspace(0.05, 5e3, 300), [np.inf]])
    G = sb.frequency_response((A, B, C, D), omega)
    assert G.shape == (len(omega), 2, 3) and G.dtype == complex
    want = ref.frequency_response(A, B, C, D, omega)
    assert np.allclose(G, want, rtol=1e-9, atol=1e-9 * np.abs(want).max())
    assert np.allclose(sb.sigma((A, B, C, D), omega), ref.sigma(A, B, C, D, omega), rtol=1e-9)
    plant = sb.Beam.paper().assemble().plant()
    w = np.geomspace(100, 1e5, 200)
    got = sb.sigma(plant.to_control(), w)
    assert np.allclose(got, ref.sigma(plant.A, plant.B, plant.C, np.zeros((4, 4)), w), rtol=1e-7)


def test_warm_start_and_result_types():
    rng = np.random.default_rng(9)
    sys = random_modal_system(rng, 20, 2, 2, False)
    cold = sb.hinf_norm(sys)
    warm = sb.hinf_norm(sys, warm_frequency=cold.peak_frequency)
    assert warm.value == pytest.approx(cold.value, rel=1e-12) and warm.iterations == 1
    with pytest.raises(dataclasses.FrozenInstanceError):
        cold.value = 0.0
    ss = control.ss(*sys)
    assert sb.hinf_norm(ss).value == pytest.approx(cold.value, rel=1e-12)
    K = sb.Controller(*sys)
    assert sb.hinf_norm(K).value == pytest.approx(cold.value, rel=1e-12)


@pytest.mark.parametrize(
    ("sys", "name"),
    [
        (([[1.0, 2.0]], [[1.0]], [[1.0]], [[0.0]]), "sys.A"),
        (([[-1.0]], [[1.0], [2.0]], [[1.0]], [[0.0]]), "sys.B"),
        (([[-1.0]], [[1.0]], [[1.0, 2.0]], [[0.0]]), "sys.C"),
        (([[-1.0]], [[1.0]], [[1.0]], [[0.0, 1.0]]), "sys.D"),
        (([[np.nan]], [[1.0]], [[1.0]], [[0.0]]), "sys.A"),
        (([[-1.0]], [[np.inf]], [[1.0]], [[0.0]]), "sys.B"),
        (([[-1.0]], [[1.0]], [[1.0]]), "sys"),
        ("not a model", "sys"),
    ],
)
def test_bad_input_names_the_argument(sys, name):
    with pytest.raises(sb.InputError, match=f"^{name}"):
        sb.hinf_norm(sys)
    with pytest.raises(sb.InputError, match=f"^{name}"):
        sb.sigma(sys, [1.0])


def test_bad_options_name_the_argument():
    sys = ([[-1.0]], [[1.0]], [[1.0]], [[0.0]])
    for kwargs, name in [
        ({"tol": 0.0}, "tol"),
        ({"tol": np.nan}, "tol"),
        ({"method": "newton"}, "method"),
        ({"warm_frequency": -1.0}, "warm_frequency"),
    ]:
        with pytest.raises(sb.InputError, match=f"^{name}"):
            sb.hinf_norm(sys, **kwargs)
    with pytest.raises(sb.InputError, match="^omega"):
        sb.frequency_response(sys, [-1.0])
    with pytest.raises(sb.InputError, match="^omega"):
        sb.sigma(sys, [[1.0, 2.0]])
    with pytest.raises(sb.InputError, match="^peak_frequency"):
        sb.hinf_norm_gradient(sys, peak_frequency=np.nan)
    with pytest.raises(sb.InputError, match="^sys"):  # discrete, but without a sample time
        sb.hinf_norm(control.ss([[0.5]], [[1.0]], [[1.0]], [[0.0]], True))
    # The Rust kernels check shapes themselves too.
    with pytest.raises(sb.InputError, match="^a"):
        sb._core.hinf_norm(np.zeros((2, 3)), np.zeros((2, 1)), np.zeros((1, 2)), np.zeros((1, 1)))


def test_non_finite_entries_are_named_by_every_entry_point_and_inputs_are_copied():
    # The kernels check finiteness themselves; their rejection still names sys.X.
    good = [np.array([[-1.0, 0.5], [0.0, -2.0]]), np.ones((2, 1)), np.ones((1, 2)), np.zeros((1, 1))]
    for k, name in enumerate("ABCD"):
        bad = [m.copy() for m in good]
        bad[k][0, 0] = np.inf if k % 2 else np.nan
        for call in (
            lambda s: sb.hinf_norm(s),
            lambda s: sb.hinf_norm_gradient(s),
            lambda s: sb.hinf_norm_gradient(s, peak_frequency=1.0),
            lambda s: sb.sigma(s, [1.0]),
            lambda s: sb.frequency_response(s, [1.0]),
        ):
            with pytest.raises(sb.InputError, match=f"^sys.{name}: contains NaN"):
                call(tuple(bad))
    # state_space_matrices returns copies; integer and nested-list inputs are converted.
    A = sb.state_space_matrices(tuple(good))[0]
    assert np.array_equal(A, good[0]) and not np.shares_memory(A, good[0])
    r = sb.hinf_norm(([[-2]], [[1]], [[1]], [[0]]))
    assert r.value == pytest.approx(0.5, rel=1e-14)


def test_complex_systems_are_refused_by_name_and_exactly_real_ones_read():
    # issue 16: (1+1j) was cast to 1 with only a ComplexWarning, giving 1.0 instead of √2
    sys = (np.array([[-1 + 0j]]), np.array([[1 + 1j]]), np.array([[1 + 0j]]), np.array([[0j]]))
    for function in (sb.hinf_norm, sb.hinf_norm_gradient, lambda s: sb.sigma(s, [0.0])):
        with pytest.raises(
            sb.InputError, match=r"^sys\.B: has complex entries \(\(1\+1j\) at index \(0, 0\)\)"
        ):
            function(sys)
    real = tuple(np.array(M, dtype=complex) for M in ([[-1.0]], [[2.0]], [[1.0]], [[0.0]]))
    assert sb.hinf_norm(real).value == pytest.approx(2.0, rel=1e-12)
    with pytest.raises(sb.InputError, match="^omega: has complex entries"):
        sb.sigma(([[-1.0]], [[1.0]], [[1.0]], [[0.0]]), [1j])
    with pytest.raises(sb.InputError, match="^sys.A: expected a real matrix, got entries of type <U"):
        sb.hinf_norm(([["-1"]], [[1.0]], [[1.0]], [[0.0]]))


def test_numpy_scalars_are_numbers():
    sys = ([[-1.0]], [[1.0]], [[2.0]], [[0.0]])
    assert sb.hinf_norm(sys, tol=np.float32(1e-8)).value == pytest.approx(2.0)
    gradient = sb.hinf_norm_gradient(sys, peak_frequency=np.float32(0.0))
    assert gradient.peak_frequency == 0.0 and float(gradient.C[0, 0]) == pytest.approx(1.0)
