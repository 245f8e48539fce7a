"""Discrete-time H∞ norms, frequency responses and gradients (``dt > 0``).

Parity against SLICOT AB13DD for discrete systems (slycot, test-only peer) and the NumPy
twin ``smartbeam_rs.reference.norms`` (bisection on the symplectic pencil, QZ).
"""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
from peers import ab13dd

import smartbeam_rs as sb
from smartbeam_rs.reference import norms as ref
from smartbeam_rs.reference.systems import random_discrete_system


def seeded_systems(count=200, seed=7):
    """``count`` discrete systems: sampled modal systems (ζ down to 1e-4, sample times from
    1e-4 to 0.03 s, i.e. poles from next to z = 1 to beyond the Nyquist frequency), a
    fifth with a one-sample input delay (poles at z = 0), a seventh mirrored next to
    z = −1, half with a feedthrough."""
    rng = np.random.default_rng(seed)
    for k in range(count):
        n = [60, 90, 100, 48][k] if k < 4 else int(rng.integers(1, 31))
        m, p = int(rng.integers(1, 6)), int(rng.integers(1, 6))
        dt = 10 ** rng.uniform(-4, -1.5)
        system = random_discrete_system(
            rng, n, m, p, dt, with_d=k % 2 == 0, delay=k % 5 == 0, near_nyquist=k % 7 == 3
        )
        yield k, dt, system


def compare_with_ab13dd(A, B, C, D, dt, ours) -> str:
    """``"agree"`` (to 1e-8), ``"beats"`` (AB13DD under-reports: ours is higher and
    attained at our frequency) or ``"not attained"`` (AB13DD's value is not attained at its
    own frequency, where σ is no higher than ours); fails otherwise.

    "Attained" is judged by the twin's independent dense evaluation on the unit circle.
    """
    attained = ref.sigma(A, B, C, D, [ours.peak_frequency], dt)[0]
    assert abs(attained - ours.value) <= 1e-8 * ours.value, (ours, attained)
    gpeak, fpeak = ab13dd(A, B, C, D, dt=dt)
    rel = (ours.value - gpeak) / gpeak
    if abs(rel) <= 1e-8:
        return "agree"
    if rel > 0:
        return "beats"
    theirs = ref.sigma(A, B, C, D, [fpeak / dt], dt)[0]
    assert theirs <= ours.value * (1 + 1e-8), (ours, gpeak, fpeak, theirs)
    return "not attained"


def test_matches_ab13dd_or_beats_it_on_200_seeded_systems():
    """Agreement to 1e-8, or else the value attained at the reported frequency wins."""
    outcomes = {"agree": 0, "beats": 0, "not attained": 0}
    for k, dt, (A, B, C, D) in seeded_systems():
        ours = sb.hinf_norm((A, B, C, D), dt=dt)
        assert 0 <= ours.peak_frequency <= math.pi / dt * (1 + 1e-15), (k, ours)
        outcomes[compare_with_ab13dd(A, B, C, D, dt, ours)] += 1
    assert sum(outcomes.values()) == 200
    print(outcomes)
    assert outcomes["agree"] >= 170, outcomes


def test_agrees_with_the_numpy_twin():
    """To 3e-10, or the twin (whose QZ crossings are less accurate) under-reports a peak
    that ours attains (the twin's dense QZ is slow: the small systems only)."""
    for k, dt, (A, B, C, D) in seeded_systems(count=20, seed=3):
        if A.shape[0] > 40:
            continue
        ours = sb.hinf_norm((A, B, C, D), dt=dt)
        value, peak, _ = ref.discrete_hinf_norm_bisection(A, B, C, D, dt, n_grid=300)
        if abs(ours.value - value) > 3e-10 * value:
            assert value < ours.value, (k, ours, value, peak)
            attained = ref.sigma(A, B, C, D, [ours.peak_frequency], dt)[0]
            assert abs(attained - ours.value) <= 1e-8 * ours.value, (k, ours, attained)
        bisection = sb.hinf_norm((A, B, C, D), dt=dt, method="bisection")
        assert abs(bisection.value - ours.value) <= 3e-10 * ours.value, (k, ours, bisection)


def test_sampled_paper_plant_matches_ab13dd():
    """The paper's open loop ``u → y`` sampled (ZOH) at 5 and 20 kHz: AB13DD is a few 1e-6
    off on the lightly damped first mode, under or over depending on the BLAS (on one
    machine it under-reported by 4e-6 at 5 kHz: σ at its frequency, in 50-digit arithmetic,
    was 2.35275291368e-5 against our attained 2.35275291833e-5; on another it reports
    2.3527586e-5, which σ at its own frequency does not reach). Ours is attained and is the
    maximum of a dense grid about its peak."""
    plant = sb.Beam.paper().assemble().plant()
    for fs in (5e3, 2e4):
        sysd = control.sample_system(control.ss(plant.A, plant.B, plant.C, 0), 1 / fs, method="zoh")
        ours = sb.hinf_norm(sysd)
        compare_with_ab13dd(sysd.A, sysd.B, sysd.C, sysd.D, 1 / fs, ours)
        around = ours.peak_frequency * np.linspace(1 - 1e-5, 1 + 1e-5, 2001)
        assert ref.sigma(sysd.A, sysd.B, sysd.C, sysd.D, around, 1 / fs).max() <= ours.value * (1 + 1e-10)
        gpeak, fpeak = ab13dd(sysd.A, sysd.B, sysd.C, sysd.D, dt=1 / fs)
        assert ours.value == pytest.approx(gpeak, rel=1e-5)
        assert ours.peak_frequency == pytest.approx(fpeak * fs, rel=1e-5)
        # the first mode (162 Hz) carries the peak, as in continuous time
        assert ours.peak_frequency / (2 * np.pi) == pytest.approx(162, rel=0.02)


def test_closed_forms_dc_nyquist_and_delays():
    dt = 1e-3
    for pole in (0.9, -0.9, -0.999):
        r = sb.hinf_norm(([[pole]], [[1.0]], [[1.0]], [[0.0]]), dt=dt)
        assert r.value == pytest.approx(1 / (1 - abs(pole)), rel=1e-12)
        assert r.peak_frequency == pytest.approx(0.0 if pole > 0 else math.pi / dt, abs=1e-9 / dt)
    # two delays in front of a lag: A singular, |G| = 1/|z − 0.8| peaks at z = 1
    A = [[0, 0, 0], [1, 0, 0], [0, 1, 0.8]]
    r = sb.hinf_norm((A, [[1.0], [0], [0]], [[0, 0, 1.0]], [[0.0]]), dt=dt)
    assert r.value == pytest.approx(5.0, rel=1e-12) and r.peak_frequency == 0.0


def test_unstable_or_marginal_poles_give_inf():
    dt = 0.01
    angle = 0.4
    rot = 1.001 * np.array([[math.cos(angle), math.sin(angle)], [-math.sin(angle), math.cos(angle)]])
    r = sb.hinf_norm((rot, [[1.0], [0.0]], [[1.0, 0.0]], [[0.0]]), dt=dt)
    assert math.isinf(r.value) and r.peak_frequency == pytest.approx(angle / dt)
    assert r.stability == "unstable"
    r = sb.hinf_norm(([[1.0]], [[1.0]], [[1.0]], [[0.0]]), dt=dt)
    assert math.isinf(r.value) and r.stability == "marginal"
    # a pure rotation in a random basis: on the unit circle to working precision
    rng = np.random.default_rng(18)
    T = rng.normal(size=(2, 2)) * 1e3
    A = T @ (rot / 1.001) @ np.linalg.inv(T)
    r = sb.hinf_norm((A, [[1.0], [0.0]], [[1.0, 0.0]], [[0.0]]), dt=dt)
    assert math.isinf(r.value) and r.stability == "marginal"


def test_frequency_response_and_sigma_match_the_twin_and_the_definition():
    rng = np.random.default_rng(5)
    dt = 2e-3
    A, B, C, D = random_discrete_system(rng, 12, 3, 2, dt, with_d=True)
    omega = np.array([0.0, 1.0, 50.0, 700.0, math.pi / dt, 2 * math.pi / dt + 50.0])
    G = sb.frequency_response((A, B, C, D), omega, dt=dt)
    np.testing.assert_allclose(G, ref.frequency_response(A, B, C, D, omega, dt), rtol=1e-10, atol=0)
    z = np.exp(1j * omega * dt)
    direct = np.array([C @ np.linalg.solve(zk * np.eye(12) - A, B) + D for zk in z])
    np.testing.assert_allclose(G, direct, rtol=1e-9)
    np.testing.assert_allclose(G[-1], G[2], rtol=1e-9)  # 2π/dt-periodic
    s = sb.sigma((A, B, C, D), omega, dt=dt)
    np.testing.assert_allclose(s, ref.sigma(A, B, C, D, omega, dt), rtol=1e-10)


def test_call_forms_share_the_sample_time():
    rng = np.random.default_rng(9)
    dt = 1e-3
    A, B, C, D = random_discrete_system(rng, 6, 2, 2, dt)
    from_tuple = sb.hinf_norm((A, B, C, D), dt=dt)
    from_control = sb.hinf_norm(control.ss(A, B, C, D, dt))
    from_controller = sb.hinf_norm(sb.Controller(A, B, C, D, dt=dt))
    assert from_tuple == from_control == from_controller
    assert sb.hinf_norm(control.ss(A, B, C, D, dt), dt=dt) == from_tuple
    # the same matrices read as a continuous model: poles near s = 1, unstable
    assert math.isinf(sb.hinf_norm((A, B, C, D)).value)
    with pytest.raises(sb.InputError, match="^dt: .*contradicts"):
        sb.hinf_norm(control.ss(A, B, C, D, dt), dt=2 * dt)
    with pytest.raises(sb.InputError, match="^dt"):
        sb.hinf_norm((A, B, C, D), dt=-1.0)
    with pytest.raises(sb.InputError, match="^sys: .*numeric sample time"):
        sb.hinf_norm(control.ss(A, B, C, D, True))
    with pytest.raises(sb.InputError, match="^omega: .*finite"):
        sb.sigma((A, B, C, D), [np.inf], dt=dt)
    with pytest.raises(sb.InputError, match="^sys: must be continuous"):
        sb.state_space_matrices(control.ss(A, B, C, D, dt))
    with pytest.raises(sb.InputError, match="^peak_frequency"):
        sb.hinf_norm_gradient((A, B, C, D), peak_frequency=np.inf, dt=dt)


def test_gradient_matches_central_differences():
    rng = np.random.default_rng(11)
    dt = 0.01
    A, B, C, D = random_discrete_system(rng, 6, 2, 2, dt, with_d=True, zeta_min=0.05)
    grad = sb.hinf_norm_gradient((A, B, C, D), dt=dt)
    base = [A, B, C, D]
    for index, analytic in enumerate(grad):
        for i, j in [(0, 0), (analytic.shape[0] - 1, analytic.shape[1] - 1)]:
            h = 1e-6 * max(1.0, abs(base[index][i, j]))
            values = []
            for sign in (1, -1):
                perturbed = [M.copy() for M in base]
                perturbed[index][i, j] += sign * h
                values.append(sb.hinf_norm(tuple(perturbed), dt=dt, tol=1e-14).value)
            fd = (values[0] - values[1]) / (2 * h)
            assert fd == pytest.approx(analytic[i, j], rel=1e-4, abs=1e-6 * grad.D.size), (index, i, j)
