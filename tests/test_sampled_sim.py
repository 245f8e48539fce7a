"""Sampled-data simulation: a discrete controller every ``Kd.dt`` on the exactly integrated
plant, its computation delay and quantised converters, against the NumPy twin loop
``smartbeam_rs.reference.sim.simulate_sampled``."""

from __future__ import annotations

import numpy as np
import pytest

import smartbeam_rs as sb
from smartbeam_rs.reference import sim as ref


@pytest.fixture(scope="module")
def beam():
    fe = sb.Beam.paper().assemble()
    return fe, fe.plant()


def damping_controller(plant, fs, gain=2e6, seed=0):
    """A small discrete controller for the paper plant: a random stable second-order filter
    times a modest gain (it need not be a good design, only a deterministic loop)."""
    rng = np.random.default_rng(seed)
    A = np.array([[0.9, 0.2], [-0.2, 0.9]])
    B = gain * 1e-3 * rng.standard_normal((2, plant.ny))
    C = rng.standard_normal((plant.nu, 2))
    D = -gain * np.abs(rng.standard_normal((plant.nu, plant.ny))) * 0.1
    return sb.Controller(A, B, C, D, name="test filter", dt=1 / fs)


def twin(plant, Kd, load, n_steps, dt, ratio, delay, v_max, **kw):
    return ref.simulate_sampled(
        plant.A, plant.B, plant.G, plant.C, Kd.A, Kd.B, Kd.C, Kd.D, load.t, load.forces,
        n_steps, dt, ratio, delay, np.full(plant.nu, v_max), **kw,
    )  # fmt: skip


@pytest.mark.parametrize(
    "ratio, delay, adc_bits, dac_bits, noisy",
    [(1, 0, None, None, False), (4, 1, None, None, True), (5, 2, 14, 10, True), (3, 1, 8, None, False)],
)
def test_matches_the_numpy_twin(beam, ratio, delay, adc_bits, dac_bits, noisy):
    fe, plant = beam
    dt = 2e-5
    Kd = damping_controller(plant, 1 / (ratio * dt))
    load = sb.loads.impulse(fe, impulse=1e-3, duration=0.02)
    noise = sb.Noise.paper() if noisy else None
    adc_range = 2e-5
    res = sb.simulate(plant, Kd, load, t_final=400 * dt, dt=dt, noise=noise, v_max=200.0, delay=delay,
                      adc_bits=adc_bits, dac_bits=dac_bits, adc_range=adc_range if adc_bits else None,
                      store_state=True)  # fmt: skip
    kw = {}
    if adc_bits:
        kw["adc"] = (adc_bits, np.full(plant.ny, adc_range))
    if noisy:
        kw["noise"] = (noise.relative, noise.absolute, noise.seed)
    expected = twin(plant, Kd, load, 400, dt, ratio, delay, 200.0, dac_bits=dac_bits, **kw)
    assert res.t.shape == (401,) and res.dt == dt
    scale = np.abs(expected["x"]).max()
    np.testing.assert_allclose(res.state[:, : plant.n_states], expected["x"], rtol=0, atol=1e-10 * scale)
    np.testing.assert_allclose(res.voltage, expected["u"], rtol=0, atol=1e-9 * np.abs(expected["u"]).max())
    np.testing.assert_allclose(res.y, expected["y"], rtol=0, atol=1e-10 * np.abs(expected["y"]).max())
    assert np.abs(expected["u"]).max() > 1.0  # the controller acts
    # The voltage is held over each controller period and starts `delay` samples late.
    assert np.all(res.voltage[: delay * ratio] == 0.0) and np.any(res.voltage[(delay + 1) * ratio] != 0.0)
    held = res.voltage[: 400 // ratio * ratio].reshape(-1, ratio, plant.nu)
    assert np.all(held == held[:, :1, :])
    if dac_bits:
        q = 2 * 200.0 / 2**dac_bits
        np.testing.assert_allclose(res.voltage / q, np.round(res.voltage / q), atol=1e-9)
    if adc_bits:
        q = 2 * adc_range / 2**adc_bits
        np.testing.assert_allclose(res.y / q, np.round(res.y / q), atol=1e-6)


def test_quantiser_codes():
    # 3 bits over ±1: q = 0.25, codes −4 … 3 (the top code is R − q).
    got = ref.quantise([0.3, -0.13, 5.0, -5.0, 0.125], 3, 1.0)
    np.testing.assert_array_equal(got, [0.25, -0.25, 0.75, -1.0, 0.25])


def test_sampling_slower_than_the_simulation_step_degrades_a_design(beam):
    """The same continuous design, discretized at 50 kHz and at 2 kHz: a slower controller
    with its one-sample delay removes less of the impulse response."""
    fe, plant = beam
    K = sb.Controller(np.zeros((0, 0)), np.zeros((0, plant.ny)), np.zeros((plant.nu, 0)),
                      -2e6 * np.eye(plant.nu, plant.ny))  # fmt: skip
    load = sb.loads.impulse(fe, impulse=1e-3, duration=0.1)
    open_loop = sb.simulate(plant, None, load, t_final=0.1, dt=2e-5)
    reductions = []
    for fs in (5e4, 2e3):
        Kd = sb.discretize(K, fs, "zoh")
        closed = sb.simulate(plant, Kd, load, t_final=0.1, dt=2e-5, delay=1)
        reductions.append(sb.reduction(open_loop, closed, metric="rms"))
    assert reductions[0] > reductions[1] + 5, reductions


def test_bad_arguments_name_themselves(beam):
    fe, plant = beam
    Kd = damping_controller(plant, 5000.0)
    load = sb.loads.impulse(fe, duration=0.01)
    run = dict(plant=plant, controller=Kd, load=load, t_final=1e-3)
    with pytest.raises(sb.InputError, match="^dt: .*whole multiple"):
        sb.simulate(**run, dt=3e-5)
    with pytest.raises(sb.InputError, match="^delay"):
        sb.simulate(**run, dt=2e-4, delay=-1)
    with pytest.raises(sb.InputError, match="^adc_range"):
        sb.simulate(**run, dt=2e-4, adc_bits=12)
    with pytest.raises(sb.InputError, match="^adc_range"):
        sb.simulate(**run, dt=2e-4, adc_bits=12, adc_range=[1.0, 2.0])
    with pytest.raises(sb.InputError, match="^dac_bits"):
        sb.simulate(**run, dt=2e-4, dac_bits=12, v_max=None)
    with pytest.raises(sb.InputError, match="^adc_bits: converters .*discrete controller"):
        K = sb.Controller(np.zeros((0, 0)), np.zeros((0, 4)), np.zeros((4, 0)), np.zeros((4, 4)))
        sb.simulate(plant, K, load, t_final=1e-3, dt=1e-5, adc_bits=12, adc_range=1.0)


def test_divergence_is_reported_with_its_time(beam):
    fe, plant = beam
    Kd = damping_controller(plant, 5000.0, gain=1e12)
    load = sb.loads.impulse(fe, duration=1.0)
    with pytest.raises(sb.NumericalError, match="diverged .* t = "):
        sb.simulate(plant, Kd, load, t_final=1.0, dt=2e-4, v_max=None)
