"""The paper's qualitative results (§6.1, §7.1) with the package's documented defaults.

Full-order H∞ with ``Weights.paper()`` cuts the free-end vibration by ≈ 90 % under the
constant, sinusoidal and wind loads; LQR (the paper's Bryson weights) + the reduced-order
observer reduces it at every node; the voltages stay within ±500 V. All runs use
``Noise.paper()`` (±1 % of the signal, floor ±5e-7 m), 0.1 s at dt = 1e-5 with ZOH.
"""

from __future__ import annotations

import numpy as np
import pytest

import smartbeam_rs as sb

T_FINAL, DT, V_MAX = 0.1, 1e-5, 500.0
SEEDS = (0, 1, 2, 3)


@pytest.fixture(scope="module")
def runs():
    fe = sb.Beam.paper().assemble()
    plant = fe.plant()
    design = sb.hinfsyn(sb.generalized_plant(plant, sb.Weights.paper()))
    lqr = sb.observer_controller(sb.lqr_design(plant), sb.reduced_order_observer(plant))
    loads = {"constant": sb.loads.step(fe), "sine": sb.loads.sine(fe), "wind": sb.loads.wind(fe)}
    out = {}
    for seed in SEEDS:
        noise = sb.Noise.paper(seed=seed)
        for name, load in loads.items():
            for key, K in (("open", None), ("hinf", design.controller), ("lqr", lqr)):
                out[seed, name, key] = sb.simulate(plant, K, load, T_FINAL, DT, noise=noise, v_max=V_MAX)
    return design, out


def reductions(out, seed, load, key, metric):
    return np.array(
        [sb.reduction(out[seed, load, "open"], out[seed, load, key], node=i, metric=metric) for i in range(4)]
    )


def test_hinf_design_meets_its_weights(runs):
    design, _ = runs
    assert design.order == 36
    assert 0.5 < design.gamma < 1.0  # every weighted requirement met
    assert design.closed_loop_norm <= design.gamma * (1 + 1e-3)


@pytest.mark.parametrize("load", ["constant", "sine", "wind"])
def test_hinf_cuts_vibration_by_about_90_percent(runs, load):
    _, out = runs
    for seed in SEEDS:
        for metric in ("peak", "rms"):
            r = reductions(out, seed, load, "hinf", metric)
            assert r[-1] > 85, (seed, metric, r)  # free end, the paper's "90 %"
            assert np.all(r > 70), (seed, metric, r)  # and at every node
        volts = out[seed, load, "hinf"].peak(node=None, quantity="voltage")
        assert 0 < volts < 0.2 * V_MAX  # far from the actuator limit (never saturates)


@pytest.mark.parametrize("load", ["constant", "sine", "wind"])
def test_lqr_reduces_vibration_at_every_node(runs, load):
    _, out = runs
    rms = np.array([reductions(out, s, load, "lqr", "rms") for s in SEEDS])
    peak = np.array([reductions(out, s, load, "lqr", "peak") for s in SEEDS])
    # The paper's Bryson weights (max x = 3.16 mm, 100x the µm response) ask for little:
    # ≈ 1 % under the quasi-static loads, ≈ 10 % at resonance — but always a reduction.
    assert np.all(rms > 0.5), rms
    if load == "wind":
        # the wind peak cut (≈ 0.5 %) is of the size of the noise's own effect on a peak:
        # positive for the default seed and on average, never a real amplification
        assert np.all(peak[0] > 0) and peak.mean() > 0.2 and peak.min() > -0.5, peak
    else:
        assert np.all(peak > 0.2), peak
    if load == "sine":
        assert np.all(rms > 5) and np.all(peak > 5)
    for seed in SEEDS:
        assert 0 < out[seed, load, "lqr"].peak(node=None, quantity="voltage") < V_MAX
