"""The continuous loop integrated as one system (``simulate(method="continuous")``, Rust
``rust/src/sim/joint.rs``) against its NumPy twin ``smartbeam_rs.reference.sim.simulate_joint``,
and against the exact solution of the loop."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import smartbeam_rs as sb
from smartbeam_rs.reference import sim as ref


@pytest.fixture(scope="module")
def fast_loop():
    """Pairs on elements 0 and 2 of the paper beam, sensor voltages measured, the hinfsyn
    design on its own plant's weights: controller poles to 2.2e8 rad/s, a held command at
    dt = 1e-5 s destabilises the loop (spectral radius 1.9)."""
    fe = sb.Beam.paper().replace(patches=(0, 2)).assemble()
    plant = fe.plant(outputs="sensor")
    weights = sb.Weights.for_plant(plant, performance="tip")
    weights = dataclasses.replace(weights, performance=plant.tip_map)
    return fe, plant, sb.hinfsyn(sb.generalized_plant(plant, weights)).controller


def twin(plant, K, load, n_steps, dt, v_max, noise):
    levels = None if noise is None else (noise.relative, noise.absolute, noise.seed)
    return ref.simulate_joint(
        plant.A, plant.B, plant.G, plant.C, K.A, K.B, K.C, K.D, load.t, load.forces, n_steps, dt,
        np.full(plant.nu, v_max), noise=levels,
    )  # fmt: skip


@pytest.mark.parametrize("v_max", [500.0, 20.0])
def test_the_joint_loop_equals_its_twin_with_noise_and_saturation(fast_loop, v_max):
    fe, plant, K = fast_loop
    load = sb.loads.step(fe, duration=0.004)
    noise = sb.Noise.paper()
    res = sb.simulate(
        plant,
        K,
        load,
        t_final=0.004,
        dt=1e-5,
        noise=noise,
        v_max=v_max,
        method="continuous",
        store_state=True,
    )
    expected = twin(plant, K, load, 400, 1e-5, v_max, noise)
    assert res.method == "continuous"
    n = plant.n_states
    for got, want in (
        (res.state[:, :n], expected["x"]),
        (res.state[:, n:], expected["xk"]),
        (res.voltage, expected["u"]),
        (res.y, expected["y"]),
    ):
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-8 * np.abs(want).max())
    saturated = np.isclose(np.abs(res.voltage), v_max, rtol=1e-12, atol=0).any()
    assert saturated == (v_max == 20.0)


def test_a_controller_faster_than_the_step_is_followed_exactly(fast_loop):
    """The held command diverges; the joint loop's samples are the continuous loop's, so a
    constant load gives the same trajectory at any step (to the exponentials' rounding)."""
    fe, plant, K = fast_loop
    load = sb.loads.step(fe, duration=0.02)
    with pytest.raises(sb.NumericalError, match="diverged"):  # by ×1.9 a step
        sb.simulate(plant, K, load, t_final=0.02, dt=1e-5, v_max=None)
    coarse = sb.simulate(plant, K, load, t_final=0.01, dt=1e-5, v_max=None, method="continuous")
    fine = sb.simulate(plant, K, load, t_final=0.01, dt=2.5e-6, v_max=None, method="continuous")
    tip = coarse.displacement[:, -1]
    np.testing.assert_allclose(fine.displacement[::4, -1], tip, rtol=0, atol=1e-9 * np.abs(tip).max())
    open_loop = sb.simulate(plant, None, load, t_final=0.01, dt=1e-5)
    assert sb.reduction(open_loop, coarse, node=-1, metric="rms") > 50


def test_a_slow_controller_gives_what_the_held_command_gives():
    """The paper's order-2 controller is slow beside 1/dt: the two methods agree to O(dt)."""
    fe = sb.Beam.paper().assemble()
    plant = fe.plant()
    load = sb.loads.wind(fe, duration=0.02, dt=1e-4)
    kwargs = dict(t_final=0.02, dt=1e-5, noise=sb.Noise.paper())
    joint = sb.simulate(plant, sb.paper_controller(), load, method="continuous", **kwargs)
    held = sb.simulate(plant, sb.paper_controller(), load, **kwargs)
    tip = held.displacement[:, -1]
    assert np.abs(joint.displacement[:, -1] - tip).max() <= 2e-3 * np.abs(tip).max()


def test_the_batch_kernel_refuses_the_joint_method():
    fe = sb.Beam.paper().assemble()
    plant = fe.plant()
    load = sb.loads.step(fe, duration=0.001)
    with pytest.raises(sb.InputError, match="^method: must be one of"):
        sb.simulate_batch([plant], sb.paper_controller(), load, t_final=0.001, dt=1e-5, method="continuous")
    with pytest.raises(sb.InputError, match="^method: must be one of .*'continuous'"):
        sb.simulate(plant, None, load, t_final=0.001, dt=1e-5, method="exact")
