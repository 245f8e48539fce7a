"""Designs from weights derived from the plant (Weights.for_plant), on the paper's beam and another.

Fast variants (small HIFOO budgets, short horizons); ``benches/any_beam.py`` prints the
full-length numbers.
"""

from __future__ import annotations

import pytest

import smartbeam_rs as sb

DT = 1e-5
V_MAX = 500.0


def reductions(plant, controller, loads, t_final):
    """``{load: (peak %, RMS %, max |V|)}`` at the plant's free end, with the paper's noise."""
    outcome = sb.assess_controller(plant, controller, loads, t_final, dt=DT, v_max=V_MAX)
    return {name: (o.peak_reduction, o.rms_reduction, o.max_voltage) for name, o in outcome.loads.items()}


def designs(P, hifoo_time):
    full = sb.hinfsyn(P)
    fixed = sb.hifoo(P, order=2, seed=0, starts=0, init=full, max_time=hifoo_time)
    return {"full order": full.controller, "order 2": fixed.controller}


def test_for_plant_designs_on_the_paper_beam_match_the_paper_weights():
    fe = sb.Beam.paper().assemble()
    plant = fe.plant()
    t_final = 0.2
    loads = {
        "constant": sb.loads.step(fe, duration=t_final),
        "sinusoidal": sb.loads.sine(fe, duration=t_final, dt=DT),
        "wind": sb.loads.wind(fe, turbulence_intensity=0.2, duration=t_final, dt=1e-4),
    }
    results = {}
    for label, weights in (("paper", sb.Weights.paper()), ("for_plant", sb.Weights.for_plant(plant))):
        for name, K in designs(sb.generalized_plant(plant, weights), hifoo_time=6.0).items():
            results[label, name] = reductions(plant, K, loads, t_final)
    for name in ("full order", "order 2"):
        for load in loads:
            paper, derived = results["paper", name][load], results["for_plant", name][load]
            assert derived[0] >= paper[0] - 10 and derived[1] >= paper[1] - 10, (name, load, paper, derived)
            assert derived[2] <= V_MAX


def aluminium_beam() -> sb.Beam:
    """0.5 m × 30 mm × 2 mm aluminium, 20 elements, the paper's PZT pairs on the two root elements."""
    return sb.Beam(
        length=0.5,
        width=0.03,
        thickness=0.002,
        density=2700.0,
        youngs_modulus=70e9,
        piezo_width=0.03,
        n_elements=20,
        patches=(0, 1),
        damping=0.005,
    )


@pytest.fixture(scope="module")
def aluminium():
    return aluminium_beam().assemble()


def test_for_plant_designs_control_the_aluminium_beam(aluminium):
    fe = aluminium
    plant = fe.plant(n_modes=6)
    weights = sb.Weights.for_plant(plant, v_max=V_MAX)
    P = sb.generalized_plant(plant, weights)
    full = sb.hinfsyn(P, tol=1e-2)
    fixed = sb.hifoo(P, order=2, seed=0, starts=0, init=full, max_time=3.0)
    t_final = 1.0
    impulse = sb.loads.impulse(fe, duration=t_final)
    for K in (full.controller, fixed.controller):
        outcome = sb.assess_controller(plant, K, {"impulse": impulse}, t_final, dt=DT, v_max=V_MAX)
        assert outcome.stable
        assert outcome.loads["impulse"].rms_reduction >= 30.0
        assert outcome.loads["impulse"].max_voltage <= V_MAX
