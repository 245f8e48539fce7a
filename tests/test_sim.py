"""Closed-loop simulation: Rust core vs scipy/python-control and the NumPy twin."""

from __future__ import annotations

import importlib
import re

import control
import numpy as np
import pytest
import scipy.linalg
import scipy.signal

import smartbeam_rs as sb
from smartbeam_rs import _core
from smartbeam_rs.reference import sim as twin

# `sb.simulate` is the function; the module of the same name holds CHUNK_STEPS.
sim_module = importlib.import_module("smartbeam_rs.simulate")


@pytest.fixture(scope="module")
def fe():
    return sb.Beam.paper().assemble()


@pytest.fixture(scope="module")
def paper_plant(fe):
    return fe.plant()


def random_controller(seed: int, order: int, ny: int, nu: int, speed: float, gain: float):
    """A random stable controller with poles near ``-speed`` and DC gain ``gain``."""
    rng = np.random.default_rng(seed)
    A = -speed * np.eye(order) + rng.standard_normal((order, order)) * speed / (2 * np.sqrt(order))
    B = rng.standard_normal((order, ny))
    C = rng.standard_normal((nu, order))
    C *= gain / np.linalg.norm(C @ np.linalg.solve(-A, B), 2)
    return sb.Controller(A, B, C, np.zeros((nu, ny)), name=f"random{order}")


def random_plant(seed: int, n: int = 8, m: int = 2, q: int = 3, p: int = 2) -> sb.Plant:
    """A well-scaled stable random plant with two output maps."""
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n)) - 3.0 * np.eye(n)
    return sb.Plant(
        A,
        rng.standard_normal((n, m)),
        rng.standard_normal((n, q)),
        rng.standard_normal((p, n)),
        displacement_map=np.eye(n)[:2],
        rotation_map=np.eye(n)[2:4],
    )


def random_load(seed: int, q: int, duration: float, spacing: float) -> sb.Load:
    rng = np.random.default_rng(seed)
    t = spacing * np.arange(int(round(duration / spacing)) + 1)
    return sb.Load(t=t, forces=rng.standard_normal((t.size, q)))


def held_inputs(load: sb.Load, n_steps: int, dt: float) -> np.ndarray:
    """The load sample each step holds (the documented mapping rule)."""
    index = np.searchsorted(load.t, dt * np.arange(n_steps + 1) + 1e-6 * dt, side="right") - 1
    return load.forces[index]


def run_twin(plant, controller, load, t_final, dt, v_max, method="zoh", noise=None):
    n_steps = int(np.ceil(t_final / dt - 1e-9))
    noise = None if noise is None else (noise.relative, noise.absolute, noise.seed)
    return twin.simulate(
        plant.A,
        plant.B,
        plant.G,
        plant.C,
        controller.A,
        controller.B,
        controller.C,
        controller.D,
        load.t,
        load.forces,
        n_steps,
        dt,
        np.broadcast_to(v_max, plant.n_inputs),
        method=method,
        noise=noise,
    )


def relative(a, b) -> float:
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


# --- matrix exponential ----------------------------------------------------------------


@pytest.mark.parametrize("scale", [1e-3, 0.5, 4.0, 60.0])
def test_expm_matches_scipy_on_random_matrices(scale):
    rng = np.random.default_rng(int(scale * 1000))
    M = scale * rng.standard_normal((12, 12))
    expected = scipy.linalg.expm(M)
    assert relative(_core.expm(M), expected) < 1e-12 * max(1.0, scale)


@pytest.mark.parametrize("dt", [1e-6, 1e-5, 1e-4, 1e-3])
def test_zoh_of_the_stiff_paper_plant_is_accurate(fe, paper_plant, dt):
    # ‖A dt‖ reaches 2e9; the modal form gives the exact answer through a similarity.
    A, BG = paper_plant.A, np.hstack([paper_plant.B, paper_plant.G])
    phi, gamma = _core.discretize(A, BG, dt)
    ref_phi, ref_gamma = twin.zoh(A, BG, dt)
    omega, modes = fe.modes()
    T = scipy.linalg.block_diag(modes, modes)
    modal_A = np.linalg.solve(T, A @ T)
    exact_phi = T @ scipy.linalg.expm(modal_A * dt) @ np.linalg.inv(T)
    n = fe.n_dof
    for block in (np.s_[:n, :n], np.s_[:n, n:], np.s_[n:, :n], np.s_[n:, n:]):
        assert relative(phi[block], exact_phi[block]) < 1e-10
        assert relative(phi[block], ref_phi[block]) < 1e-10
    assert relative(gamma[:n], ref_gamma[:n]) < 1e-10
    assert relative(gamma[n:], ref_gamma[n:]) < 1e-10


def test_rk4_maps_are_the_rk4_polynomials():
    rng = np.random.default_rng(3)
    A, B, h = rng.standard_normal((5, 5)), rng.standard_normal((5, 2)), 0.1
    Z = h * A
    S = np.eye(5) + Z / 2 + Z @ Z / 6 + Z @ Z @ Z / 24
    phi, gamma = _core.discretize(A, B, h, "rk4")
    np.testing.assert_allclose(phi, np.eye(5) + Z @ S, rtol=0, atol=1e-14)
    np.testing.assert_allclose(gamma, h * S @ B, rtol=0, atol=1e-14)


# --- linear runs against scipy.signal.lsim and control.forced_response ---------------


def test_open_loop_paper_plant_matches_lsim(fe, paper_plant):
    dt, t_final = 1e-4, 0.1
    load = sb.loads.wind(fe, duration=0.3, dt=1e-3, seed=4)  # coarser than dt: held 10 steps
    res = sb.simulate(paper_plant, None, load, t_final, dt, v_max=None)
    n_steps = res.t.size - 1
    U = held_inputs(load, n_steps, dt)
    system = scipy.signal.StateSpace(paper_plant.A, paper_plant.G, paper_plant.C, np.zeros((4, 8)))
    _, y, _ = scipy.signal.lsim(system, U, res.t, interp=False)
    # Two exact ZOH discretisations (ours and scipy's expm) over 1000 steps: 1.04e-9 was seen
    # with multithreaded BLAS, ~1e-10 single-threaded.
    assert relative(res.y, y) < 1e-8
    assert np.all(res.voltage == 0)
    # lsim itself is off by ~1e-9 on this stiff plant; the well-scaled modal form is exact.
    omega, modes = fe.modes()
    T = scipy.linalg.block_diag(modes, modes)
    phi, gamma = twin.zoh(np.linalg.solve(T, paper_plant.A @ T), np.linalg.solve(T, paper_plant.G), dt)
    z, exact = np.zeros(16), []
    for k in range(n_steps + 1):
        exact.append(paper_plant.C @ T @ z)
        z = phi @ z + gamma @ U[k]
    assert relative(res.y, np.array(exact)) < 1e-10


def test_kept_samples_reuse_the_buffers_of_dropped_results_only(fe, paper_plant):
    # 10⁵ steps keep 4 × 10⁵ values per quantity: pooled buffers (`sim::buffers`).
    load = sb.loads.wind(fe, duration=1.1, dt=1e-3, seed=4)
    run = lambda: sb.simulate(paper_plant, None, load, 1.0, 1e-5, v_max=None)  # noqa: E731
    first = run()
    kept = {name: getattr(first, name).copy() for name in ("displacement", "rotation", "y")}
    second = run()  # while `first` is alive its memory is its own
    for name, values in kept.items():
        assert not np.shares_memory(getattr(first, name), getattr(second, name))
        np.testing.assert_array_equal(getattr(first, name), values)
        np.testing.assert_array_equal(getattr(second, name), values)
    address = second.y.__array_interface__["data"][0]
    del second
    third = run()  # written into the buffers `second` gave back, to the same values
    quantities = ("displacement", "rotation", "voltage", "y")  # four buffers of one size
    assert address in {getattr(third, name).__array_interface__["data"][0] for name in quantities}
    for name, values in kept.items():
        np.testing.assert_array_equal(getattr(third, name), values)
    assert type(third.y.base).__name__ == "SampleBuffer"  # the owner that gives the buffer back


def discrete_closed_loop(plant, controller, dt):
    """The sampled-data loop from python-control's ZOH discretisations, d → [x; x_K]."""
    Pd = control.sample_system(control.ss(plant.A, np.hstack([plant.B, plant.G]), plant.C, 0), dt, "zoh")
    Kd = control.sample_system(controller.to_control(), dt, "zoh")
    m = plant.n_inputs
    phi, gu, gd = Pd.A, Pd.B[:, :m], Pd.B[:, m:]
    C, DK = plant.C, controller.D
    A = np.block([[phi + gu @ DK @ C, gu @ Kd.C], [Kd.B @ C, Kd.A]])
    B = np.vstack([gd, np.zeros((controller.order, gd.shape[1]))])
    return control.ss(A, B, np.eye(A.shape[0]), 0, dt)


@pytest.mark.parametrize("case", ["well_scaled", "paper"])
def test_linear_closed_loop_matches_forced_response(case, fe, paper_plant):
    if case == "well_scaled":
        plant = random_plant(1)
        controller = random_controller(2, order=5, ny=2, nu=2, speed=4.0, gain=0.5)
        controller = sb.Controller(controller.A, controller.B, controller.C, 0.2 * np.eye(2))
        dt, t_final = 0.01, 5.0
        load = random_load(3, plant.n_disturbances, 6.0, 0.05)
    else:
        plant = paper_plant
        controller = random_controller(5, order=36, ny=4, nu=4, speed=3000.0, gain=2e5)
        dt, t_final = 1e-4, 0.1
        load = sb.loads.wind(fe, duration=0.2, dt=5e-4, seed=1)
    res = sb.simulate(plant, controller, load, t_final, dt, v_max=None, store_state=True)
    n_steps = res.t.size - 1
    U = held_inputs(load, n_steps, dt)
    loop = discrete_closed_loop(plant, controller, dt)
    response = control.forced_response(loop, T=res.t, U=U.T)
    n = plant.n_states
    assert relative(res.state[:, :n], response.outputs.T[:, :n]) < 1e-9
    assert relative(res.state[:, n:], response.outputs.T[:, n:]) < 1e-9


def test_each_block_matches_lsim_with_the_recorded_held_inputs(fe, paper_plant):
    # The plant driven by the run's (u_k, d_k) and the controller by its y_k, both held.
    controller = random_controller(7, order=36, ny=4, nu=4, speed=3000.0, gain=2e5)
    dt = 2e-5
    load = sb.loads.wind(fe, duration=0.05, dt=2e-4, seed=2)
    res = sb.simulate(
        paper_plant,
        controller,
        load,
        0.02,
        dt,
        v_max=None,
        store_state=True,
        noise=sb.Noise.paper(),
    )
    n_steps = res.t.size - 1
    W = np.hstack([res.voltage, held_inputs(load, n_steps, dt)])
    plant = scipy.signal.StateSpace(
        paper_plant.A, np.hstack([paper_plant.B, paper_plant.G]), np.eye(16), np.zeros((16, 12))
    )
    _, x, _ = scipy.signal.lsim(plant, W, res.t, interp=False)
    assert relative(res.state[:, :16], x) < 1e-9
    K = scipy.signal.StateSpace(controller.A, controller.B, np.eye(36), np.zeros((36, 4)))
    _, xk, _ = scipy.signal.lsim(K, res.y, res.t, interp=False)
    assert relative(res.state[:, 16:], xk) < 1e-9
    # u = C_K x_K to rounding (the run evaluates it as (C_K V_K) z_K in modal coordinates).
    u = res.state[:, 16:] @ controller.C.T
    np.testing.assert_allclose(res.voltage, u, rtol=0, atol=1e-12 * np.max(np.abs(u)))


def test_rk4_converges_to_zoh_at_fourth_order():
    plant = random_plant(11)
    controller = random_controller(12, order=4, ny=2, nu=2, speed=3.0, gain=0.5)
    load = sb.Load(t=[0.0, 10.0], forces=[[1.0, -0.5, 0.2]] * 2)
    errors = []
    for dt in (0.04, 0.02, 0.01):
        runs = [
            sb.simulate(plant, controller, load, 2.0, dt, v_max=None, method=method, store_state=True)
            for method in ("zoh", "rk4")
        ]
        errors.append(np.max(np.abs(runs[0].state - runs[1].state)))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all((orders > 3.7) & (orders < 4.4)), orders


# --- saturation, noise and the NumPy twin -----------------------------------------------


@pytest.mark.parametrize("method", ["zoh", "rk4"])
def test_saturated_noisy_run_matches_the_twin(method, fe, paper_plant):
    controller = random_controller(21, order=36, ny=4, nu=4, speed=3000.0, gain=1e6)
    dt = 5e-6 if method == "rk4" else 5e-5
    load = sb.loads.wind(fe, duration=0.02, dt=1e-4, seed=3)
    noise = sb.Noise.paper(seed=17)
    v_max = np.array([4.0, 2.5, 6.0, 3.0])
    res = sb.simulate(
        paper_plant,
        controller,
        load,
        0.006,
        dt,
        noise=noise,
        v_max=v_max,
        method=method,
        store_state=True,
    )
    ref = run_twin(paper_plant, controller, load, 0.006, dt, v_max, method=method, noise=noise)
    assert np.all(np.abs(res.voltage) <= v_max)
    assert np.sum(np.abs(res.voltage) == v_max) > 20, "the run must hit the limits"
    assert relative(res.voltage, ref["u"]) < 1e-10
    assert relative(res.y, ref["y"]) < 1e-10
    assert relative(res.state[:, :16], ref["x"]) < 1e-10
    assert relative(res.state[:, 16:], ref["xk"]) < 1e-10
    assert relative(res.displacement, ref["x"] @ paper_plant.displacement_map.T) < 1e-10


# --- modal vs dense coordinates -----------------------------------------------------------


def both_forms(plant, controller, load, t_final, dt, **options):
    runs = [
        sb.simulate(plant, controller, load, t_final, dt, store_state=True, step_form=form, **options)
        for form in ("auto", "dense")
    ]
    return runs[0], runs[1]


def assert_same_run(modal, dense, tol=1e-11):
    for name in ("state", "voltage", "y", "displacement", "rotation"):
        assert relative(getattr(modal, name), getattr(dense, name)) < tol, name


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("method", ["zoh", "rk4"])
def test_modal_and_dense_runs_agree_on_random_loops(seed, method):
    rng = np.random.default_rng(100 + seed)
    n, order = int(rng.integers(3, 12)), int(rng.integers(1, 9))
    plant = random_plant(110 + seed, n=n)
    controller = random_controller(120 + seed, order=order, ny=2, nu=2, speed=4.0, gain=0.5)
    controller = sb.Controller(controller.A, controller.B, controller.C, 0.1 * np.eye(2))
    load = random_load(130 + seed, plant.n_disturbances, 4.0, 0.03)
    modal, dense = both_forms(
        plant,
        controller,
        load,
        3.0,
        0.01,
        v_max=0.05,
        noise=sb.Noise(0.01, 1e-3, seed=seed),
        method=method,
        x0=rng.standard_normal(n),
    )
    assert modal.step_form == ("modal", "modal")
    assert dense.step_form == ("dense", "dense")
    assert np.sum(np.abs(dense.voltage) == 0.05) > 20, "the run must hit the limits"
    assert_same_run(modal, dense)


@pytest.fixture(scope="module")
def hinf_controller(paper_plant):
    design = sb.hinfsyn(sb.generalized_plant(paper_plant, sb.Weights.paper()))
    return sb.as_controller(design.controller)


def test_modal_and_dense_runs_agree_on_the_paper_loop_with_the_hinf_design(fe, paper_plant, hinf_controller):
    assert hinf_controller.order == 36
    load = sb.loads.wind(fe, duration=0.02, dt=1e-3, seed=5)
    modal, dense = both_forms(
        paper_plant, hinf_controller, load, 0.01, 1e-5, v_max=5.0, noise=sb.Noise.paper()
    )
    assert modal.step_form == ("modal", "modal")
    assert np.any(np.abs(dense.voltage) == 5.0), "the run must hit the limits"
    assert_same_run(modal, dense)


def test_a_defective_controller_runs_dense_and_matches_the_twin(fe, paper_plant):
    # A 6×6 Jordan block at −3000 rad/s: no eigenvector basis, so the dense step.
    order = 6
    A = -3000.0 * np.eye(order) + 3000.0 * np.eye(order, k=1)
    rng = np.random.default_rng(9)
    B, C = rng.standard_normal((order, 4)), rng.standard_normal((4, order))
    C *= 1e6 / np.linalg.norm(C @ np.linalg.solve(-A, B), 2)
    controller = sb.Controller(A, B, C, np.zeros((4, 4)), name="jordan")
    dt, t_final, v_max = 5e-5, 0.006, np.array([4.0, 2.5, 6.0, 3.0])
    load = sb.loads.wind(fe, duration=0.02, dt=1e-4, seed=3)
    noise = sb.Noise.paper(seed=4)
    res = sb.simulate(paper_plant, controller, load, t_final, dt, noise=noise, v_max=v_max, store_state=True)
    assert res.step_form == ("modal", "dense")
    ref = run_twin(paper_plant, controller, load, t_final, dt, v_max, noise=noise)
    assert np.sum(np.abs(res.voltage) == v_max) > 20, "the run must hit the limits"
    assert relative(res.voltage, ref["u"]) < 1e-10
    assert relative(res.state[:, :16], ref["x"]) < 1e-10
    assert relative(res.state[:, 16:], ref["xk"]) < 1e-10


def test_noise_stream_is_bit_for_bit_the_twins():
    for seed in (0, 1, 2**64 - 1):
        np.testing.assert_array_equal(_core.noise_stream(seed, 2000), twin.uniform_stream(seed, 2000))
    assert np.array_equal(sb.Noise(seed=5).draws(10), twin.uniform_stream(5, 10))


def test_measurement_noise_is_the_documented_law():
    plant = random_plant(31)
    noise = sb.Noise(relative=0.05, absolute=0.01, seed=8)
    load = random_load(32, plant.n_disturbances, 2.0, 0.1)
    res = sb.simulate(plant, None, load, 1.0, 0.01, noise=noise, store_state=True)
    clean = res.state @ plant.C.T
    expected = clean + (0.05 * np.abs(clean) + 0.01) * twin.uniform_stream(8, clean.size).reshape(clean.shape)
    np.testing.assert_allclose(res.y, expected, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(noise.apply(clean), expected, rtol=1e-13, atol=1e-15)
    again = sb.simulate(plant, None, load, 1.0, 0.01, noise=noise)  # the fused step: to rounding
    np.testing.assert_allclose(again.y, res.y, rtol=1e-13, atol=1e-15)
    other = sb.simulate(plant, None, load, 1.0, 0.01, noise=sb.Noise(0.05, 0.01, seed=9))
    assert not np.array_equal(other.y, res.y)


def test_chunked_run_is_identical_and_reports_progress(monkeypatch):
    plant = random_plant(41)
    controller = random_controller(42, order=3, ny=2, nu=2, speed=3.0, gain=0.5)
    load = random_load(43, plant.n_disturbances, 3.0, 0.02)
    kwargs = dict(noise=sb.Noise(seed=1), v_max=0.05, decimate=7, store_state=True)
    whole = sb.simulate(plant, controller, load, 2.5, 0.001, **kwargs)
    monkeypatch.setattr(sim_module, "CHUNK_STEPS", 97)
    calls = []
    parts = sb.simulate(
        plant,
        controller,
        load,
        2.5,
        0.001,
        progress=lambda done, total: calls.append((done, total)),
        **kwargs,
    )
    for name in ("t", "displacement", "rotation", "voltage", "y", "state"):
        assert np.array_equal(getattr(whole, name), getattr(parts, name)), name
    assert calls[-1] == (2500, 2500) and len(calls) == 26
    assert [done for done, _ in calls] == sorted(done for done, _ in calls)


def test_a_long_run_can_be_interrupted_between_chunks(monkeypatch):
    plant = random_plant(44)
    load = random_load(45, plant.n_disturbances, 3.0, 0.5)
    monkeypatch.setattr(sim_module, "CHUNK_STEPS", 100)
    seen = []

    def stop(done, total):
        seen.append(done)
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        sb.simulate(plant, None, load, 2.0, 0.001, progress=stop)
    assert seen == [100]


def test_decimation_keeps_every_kth_sample_only():
    plant = random_plant(51)
    controller = random_controller(52, order=2, ny=2, nu=2, speed=3.0, gain=0.5)
    load = random_load(53, plant.n_disturbances, 2.0, 0.05)
    full = sb.simulate(plant, controller, load, 1.0, 0.002)
    thin = sb.simulate(plant, controller, load, 1.0, 0.002, decimate=10)
    assert thin.state is None and thin.t.size == 51
    np.testing.assert_allclose(thin.t, full.t[::10], rtol=0, atol=1e-15)
    for name in ("displacement", "rotation", "voltage", "y"):
        np.testing.assert_array_equal(getattr(thin, name), getattr(full, name)[::10])
    # Keeping the state runs the general step loop (the fused one keeps no state): the
    # same samples up to rounding, and the node maps applied to the kept state.
    stored = sb.simulate(plant, controller, load, 1.0, 0.002, store_state=True)
    for name in ("displacement", "rotation", "voltage", "y"):
        a, b = getattr(stored, name), getattr(full, name)
        assert np.max(np.abs(a - b)) <= 1e-12 * np.max(np.abs(b)), name
    np.testing.assert_allclose(
        stored.displacement, stored.state[:, :8] @ plant.displacement_map.T, rtol=1e-13
    )
    np.testing.assert_allclose(stored.rotation, stored.state[:, :8] @ plant.rotation_map.T, rtol=1e-13)


# --- physics -----------------------------------------------------------------------------


def test_open_loop_step_settles_to_the_static_deflection(fe, paper_plant):
    load = sb.loads.step(fe, amplitude=2.0, duration=5.0, distribution="linear")
    res = sb.simulate(paper_plant, None, load, 4.0, 1e-3)
    static = fe.static_deflection(load.forces[-1])
    np.testing.assert_allclose(res.displacement[-1], static[fe.displacement_dofs], rtol=1e-8)
    np.testing.assert_allclose(res.rotation[-1], static[fe.rotation_dofs], rtol=1e-8)


def test_feedback_reduces_the_tip_vibration_and_reports_it(fe, paper_plant):
    # Rate feedback K(s) = ±g·s/(s + a) per channel (high-passed displacement), with the
    # sign that damps: the reduction helpers must report it.
    a, g = 2000.0, 3e6
    load = sb.loads.impulse(fe, impulse=1e-4, duration=0.3, width=1e-4)
    open_loop = sb.simulate(paper_plant, None, load, 0.2, 1e-4)
    runs = [
        sb.simulate(
            paper_plant,
            sb.Controller(-a * np.eye(4), np.eye(4), s * a * g * np.eye(4), -s * g * np.eye(4)),
            load,
            0.2,
            1e-4,
        )
        for s in (1.0, -1.0)
    ]
    best = max(runs, key=lambda r: sb.reduction(open_loop, r, metric="rms"))
    assert sb.reduction(open_loop, best, metric="rms") > 30
    assert 0 < best.peak(node=None, quantity="voltage") <= 500
    assert 0 < best.rms(node=-1) < open_loop.rms(node=-1)


def test_result_helpers():
    t = np.arange(4.0)
    res = sb.SimResult(
        t=t,
        displacement=np.array([[0, 1], [0, -3], [0, 2], [0, 0.0]]),
        rotation=np.zeros((4, 2)),
        voltage=np.ones((4, 1)),
        y=np.zeros((4, 0)),
        state=None,
        node_positions=np.array([0.5, 1.0]),
        dt=1.0,
        method="zoh",
        controller="k",
    )
    assert res.peak() == 3.0 and res.peak(node=0) == 0.0
    assert res.rms() == pytest.approx(np.sqrt(14 / 4))
    half = sb.SimResult(**{**res.__dict__, "displacement": res.displacement / 2})
    assert sb.reduction(res, half) == pytest.approx(50.0)
    assert sb.reduction(res, half, metric="rms") == pytest.approx(50.0)
    with pytest.raises(sb.InputError, match="quantity"):
        res.peak(quantity="speed")
    with pytest.raises(sb.InputError, match="node"):
        res.peak(node=2)
    with pytest.raises(sb.InputError, match="quantity"):
        res.peak(quantity="y")


# --- bad input ---------------------------------------------------------------------------


def test_bad_input_is_rejected_before_any_work(fe, paper_plant):
    load = sb.loads.step(fe, duration=1.0)
    K = random_controller(61, order=3, ny=4, nu=4, speed=3000.0, gain=1e5)
    run = sb.simulate
    with pytest.raises(sb.InputError, match="^dt"):
        run(paper_plant, K, load, 0.1, 0.0)
    with pytest.raises(sb.InputError, match="^dt"):
        run(paper_plant, K, load, 0.1, -1e-4)
    with pytest.raises(sb.InputError, match="^t_final"):
        run(paper_plant, K, load, float("nan"), 1e-4)
    with pytest.raises(sb.InputError, match="^controller"):
        run(paper_plant, np.zeros((4, 3)), load, 0.1, 1e-4)
    with pytest.raises(sb.InputError, match="^load"):
        run(paper_plant, K, sb.Load(t=[0.0, 1.0], forces=np.zeros((2, 3))), 0.1, 1e-4)
    with pytest.raises(sb.InputError, match="^load: ends at"):
        run(paper_plant, K, load, 1.5, 1e-4)
    with pytest.raises(sb.InputError, match="^load: must start"):
        run(paper_plant, K, sb.Load(t=[0.5, 2.0], forces=np.zeros((2, 8))), 0.1, 1e-4)
    with pytest.raises(sb.InputError, match="^forces"):
        sb.Load(t=[0.0, 1.0], forces=[[0.0] * 8, [np.nan] * 8])
    with pytest.raises(sb.InputError, match="^method"):
        run(paper_plant, K, load, 0.1, 1e-4, method="euler")
    with pytest.raises(sb.InputError, match="^v_max"):
        run(paper_plant, K, load, 0.1, 1e-4, v_max=-1.0)
    with pytest.raises(sb.InputError, match="^v_max"):
        run(paper_plant, K, load, 0.1, 1e-4, v_max=[1.0, 2.0])
    with pytest.raises(sb.InputError, match="^decimate"):
        run(paper_plant, K, load, 0.1, 1e-4, decimate=0)
    with pytest.raises(sb.InputError, match="^x0"):
        run(paper_plant, K, load, 0.1, 1e-4, x0=np.zeros(3))
    with pytest.raises(sb.InputError, match="^plant"):
        run(paper_plant.to_control(), K, load, 0.1, 1e-4)
    with pytest.raises(sb.InputError, match="^noise"):
        run(paper_plant, K, load, 0.1, 1e-4, noise=0.01)
    with pytest.raises(sb.InputError, match="^step_form"):
        run(paper_plant, K, load, 0.1, 1e-4, step_form="modal")


def test_rk4_beyond_its_stability_limit_is_refused(fe, paper_plant):
    load = sb.loads.step(fe, duration=1.0)
    with pytest.raises(sb.InputError, match="^dt: RK4 is unstable") as info:
        sb.simulate(paper_plant, None, load, 0.01, 1e-4, method="rk4")
    assert "method='zoh'" in str(info.value)
    res = sb.simulate(paper_plant, None, load, 0.001, 5e-6, method="rk4")
    assert np.all(np.isfinite(res.displacement))


def test_a_diverging_loop_raises_numerical_error():
    plant = random_plant(71)
    unstable = sb.Plant(plant.A + 60 * np.eye(8), plant.B, plant.G, plant.C)
    load = random_load(72, 3, 20.0, 1.0)
    with pytest.raises(sb.NumericalError, match="diverged"):
        sb.simulate(unstable, None, load, 20.0, 0.01)


def test_malformed_controllers_and_limits_get_their_own_message(fe, paper_plant):
    load = sb.loads.step(fe, duration=0.01)
    # issue 16: a NaN gain said "expected a Controller … got ndarray"
    with pytest.raises(sb.InputError, match="^controller: contains NaN or infinite entries"):
        sb.simulate(paper_plant, np.full((4, 4), np.nan), load, 0.01, 1e-4)
    with pytest.raises(sb.InputError, match=r"^controller: has complex entries"):
        sb.simulate(paper_plant, np.full((4, 4), 1j), load, 0.01, 1e-4)
    with pytest.raises(sb.InputError, match=r"^controller\.B: expected shape \(3, 4\)"):
        sb.simulate(
            paper_plant, (-np.eye(3), np.zeros((2, 4)), np.zeros((4, 3)), np.zeros((4, 4))), load, 0.01, 1e-4
        )
    with pytest.raises(sb.InputError, match="^controller: expected a Controller"):
        sb.simulate(paper_plant, "K", load, 0.01, 1e-4)
    # issue 16: a bare ValueError
    with pytest.raises(sb.InputError, match="^v_max: expected a limit or array of limits"):
        sb.simulate(paper_plant, None, load, 0.01, 1e-4, v_max="big")
    run = sb.simulate(paper_plant, None, load, np.float32(0.0025), np.float64(1e-4), decimate=np.int64(5))
    assert run.t.tolist() == pytest.approx([0.0, 5e-4, 1e-3, 1.5e-3, 2e-3, 2.5e-3])


# ------------------------------------------------------------------- runs too long to keep


@pytest.mark.parametrize(
    ("t_final", "dt", "samples"),
    [(1e5, 1e-5, "10000000001"), (1e9, 1e-10, "10000000000000000001")],
)
def test_kept_samples_that_cannot_be_allocated_are_refused_with_their_size(
    fe, paper_plant, t_final, dt, samples
):
    load = sb.loads.step(fe, duration=t_final)
    with pytest.raises(
        sb.InputError, match=rf"^decimate: .* keeps {samples} samples of 16 values \(.* bytes\)"
    ) as info:
        sb.simulate(paper_plant, None, load, t_final=t_final, dt=dt)
    # The suggested decimation fits (about 1 GiB).
    assert re.search(r"decimate = \d+ keeps 1\.07\de9 bytes", str(info.value))
    with pytest.raises(sb.InputError, match="the state alone is 16 values"):
        sb.simulate(paper_plant, None, load, t_final=t_final, dt=dt, store_state=True)


def test_more_steps_than_a_run_can_count_are_refused_by_name(fe, paper_plant):
    load = sb.loads.step(fe, duration=1e10)
    with pytest.raises(sb.InputError, match=r"^t_final: t_final / dt = 1e\+20 steps"):
        sb.simulate(paper_plant, None, load, t_final=1e10, dt=1e-10)


def test_a_decimation_beyond_the_run_keeps_the_first_sample(fe, paper_plant):
    load = sb.loads.step(fe, duration=0.01)
    r = sb.simulate(paper_plant, None, load, t_final=0.01, dt=1e-4, decimate=10**30)
    assert r.t.tolist() == [0.0] and r.displacement.shape == (1, paper_plant.n_nodes)
    every = sb.simulate(paper_plant, None, load, t_final=0.01, dt=1e-4)
    np.testing.assert_array_equal(r.displacement, every.displacement[:1])


@pytest.mark.parametrize("count", [2**62, 10**12])
def test_noise_draws_that_cannot_be_allocated_are_refused(count):
    with pytest.raises(sb.InputError, match=rf"^count: {count} draws need .* bytes"):
        sb.Noise().draws(count)
