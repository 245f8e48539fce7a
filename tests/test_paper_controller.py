"""The paper's own order-2 HIFOO controller (§7.3) and controller assessment."""

from __future__ import annotations

import numpy as np
import pytest

import smartbeam_rs as sb


@pytest.fixture(scope="module")
def paper():
    fe = sb.Beam.paper().assemble()
    return fe, fe.plant()


def test_paper_controller_holds_the_printed_matrices():
    printed = sb.paper_controller(as_printed=True)
    ours = sb.paper_controller()
    assert (ours.order, ours.n_inputs, ours.n_outputs) == (2, 4, 4)
    np.testing.assert_array_equal(printed.A, ours.A)
    np.testing.assert_array_equal(printed.B, ours.B)
    np.testing.assert_array_equal(ours.C, -printed.C)
    np.testing.assert_array_equal(ours.D, -printed.D)
    assert printed.A[0, 1] == -5034 and printed.D[3, 3] == 43.51 and printed.C[3, 1] == -82.59
    # A stable controller: poles ≈ −29.8 and −650.1 1/s.
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(ours.A).real), [-650.072, -29.828], atol=1e-3)


def test_both_signs_are_stable_and_the_margins_bracket_them(paper):
    _, plant = paper
    ours, printed = (sb.assess_controller(plant, sb.paper_controller(as_printed=p)) for p in (False, True))
    assert ours.stable and printed.stable
    assert ours.spectral_abscissa == pytest.approx(-5.067, abs=1e-3)
    assert printed.spectral_abscissa == pytest.approx(-6.177, abs=1e-3)
    assert ours.open_loop_abscissa == pytest.approx(-0.01 * 2 * np.pi * 162.0648, rel=1e-4)
    # u = k K y is stable for lower < k < upper, and reversing the sign mirrors the interval.
    lower, upper = ours.gain_margin
    assert lower == pytest.approx(-printed.gain_margin[1], rel=1e-5)
    assert upper == pytest.approx(-printed.gain_margin[0], rel=1e-5)
    assert 1.9 < upper < 2.0 and -1.3 < lower < -1.2
    # At the margins an eigenvalue is on the imaginary axis.
    K = sb.paper_controller()
    for k, inside in ((upper * (1 - 1e-4), True), (upper * (1 + 1e-4), False), (lower * (1 + 1e-4), False)):
        scaled = sb.Controller(K.A, K.B, k * K.C, k * K.D)
        assert sb.assess_controller(plant, scaled).stable is inside


def test_the_sign_that_reproduces_the_paper(paper):
    """u = −K y (our paper_controller) cuts the quasi-static responses with ≈ 6 V under wind,
    like the paper's 7 V; the printed sign amplifies them."""
    fe, plant = paper
    t_final = 0.2
    loads = {
        "constant": sb.loads.step(fe, duration=t_final),
        "wind": sb.loads.wind(fe, turbulence_intensity=0.2, duration=t_final, dt=1e-4),
    }
    ours = sb.assess_controller(plant, sb.paper_controller(), loads)
    printed = sb.assess_controller(plant, sb.paper_controller(as_printed=True), loads)
    for name in loads:
        assert ours.loads[name].rms_reduction > 20 and printed.loads[name].rms_reduction < -100
    assert ours.loads["wind"].max_voltage < 10 < printed.loads["wind"].max_voltage
    table = ours.to_markdown()
    assert "| wind |" in table and "spectral abscissa -5.067" in table


def test_unstable_loops_and_bad_controllers(paper):
    _, plant = paper
    K = sb.paper_controller()
    unstable = sb.assess_controller(plant, sb.Controller(K.A, K.B, 3 * K.C, 3 * K.D))
    assert not unstable.stable and np.isnan(unstable.gain_margin).all()
    with pytest.raises(sb.InputError, match="^controller: must map 4 measurements"):
        sb.assess_controller(plant, np.zeros((4, 3)))
    tip = sb.Beam.paper().assemble().plant(outputs="tip")
    assert sb.assess_controller(tip, np.zeros((4, 1))).gain_margin == (-np.inf, np.inf)


def test_the_assessment_takes_no_noise_as_simulate_does(paper):
    """``noise=None`` is no noise (as for simulate); the default is the paper's."""
    fe, plant = paper
    load = sb.loads.step(fe, duration=0.01)
    K = sb.paper_controller()
    quiet = sb.assess_controller(plant, K, {"step": load}, noise=None).loads["step"]
    noisy = sb.assess_controller(plant, K, {"step": load}).loads["step"]
    open_loop, closed = (sb.simulate(plant, k, load, t_final=load.duration, dt=1e-5) for k in (None, K))
    assert quiet.rms_reduction == pytest.approx(
        sb.reduction(open_loop, closed, node=-1, metric="rms"), rel=1e-12
    )
    assert noisy.rms_reduction != quiet.rms_reduction
