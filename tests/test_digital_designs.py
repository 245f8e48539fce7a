"""The discrete designs of the digital-implementation goals at full size, with a one-sample
computation delay: the paper beam at 5 kHz and the issue's aluminium two-patch beam at 10 kHz.

Each fixed-order search runs once to its own stopping test (fixed seed, ``starts=0``: the
static-gain and full-order starts; no time budget, so the result does not depend on the
machine's load), ≈ 20 s each on a 2-core machine. ``benches/digital.py`` measures the same
with the default starts."""

from __future__ import annotations

import numpy as np
import pytest

import smartbeam_rs as sb
from smartbeam_rs.digital import (
    cayley_plant,
    controller_from_cayley,
    discrete_closed_loop,
    sampled_generalized_plant,
    sampled_loop_matrix,
    spectral_radius,
)

#: Free-end RMS reduction (%) under the report's wind load of the continuous order-2 design
#: (README, the paper-results table); the goal is to stay within 10 points of it at 5 kHz.
CONTINUOUS_ORDER2_WIND = 88.6


def discrete_optimum(P, dt, delay, weight_method):
    """The discrete full-order H∞ optimum: ``hinfsyn`` on the Cayley image of the sampled plant."""
    Pd = sampled_generalized_plant(P, dt, delay, weight_method)
    full = sb.hinfsyn(cayley_plant(Pd))
    K = controller_from_cayley(full.controller, dt)
    A, B, C, D = discrete_closed_loop(Pd, K)
    assert spectral_radius(A) < 1
    return sb.hinf_norm((A, B, C, D), dt=dt).value


def test_paper_beam_at_5_khz_with_a_delay_stays_within_10_points_of_the_continuous_design():
    """The diagnosis and the goal. Holding the weights with the beam triples the discrete
    optimum (any order: 2.70 against 1.14 with the weights pole–zero matched); with the
    default matched weights ``hifoo(P, order=2, dt=1/5000, delay=1)`` comes within 15 % of
    that bound, runs stably at 5 kHz and keeps the wind reduction within 10 points of the
    continuous order-2 design."""
    fe = sb.Beam.paper().assemble()
    plant = fe.plant()
    P = sb.generalized_plant(plant, sb.Weights.paper())
    dt = 1 / 5000
    held, matched = (discrete_optimum(P, dt, 1, method) for method in ("zoh", "matched"))
    assert held > 2 * matched, (held, matched)
    design = sb.hifoo(P, order=2, dt=dt, delay=1, starts=0)
    K = design.controller
    assert K.dt == dt and K.order == 2 and design.info["discrete"]["weight_method"] == "matched"
    reached = design.closed_loop_norm
    assert matched * (1 - 1e-6) <= reached <= 1.15 * matched, (reached, matched)
    assert spectral_radius(sampled_loop_matrix(plant, K, delay=1)) < 1
    wind = sb.loads.wind(fe, duration=0.5, dt=1e-4)
    study = sb.sample_rate_study(plant, K, rates=(5e3,), load=wind, weights=P)
    assert study.stable[0] and study.norm[0] == pytest.approx(design.closed_loop_norm, rel=1e-9)
    assert study.reduction[0] >= CONTINUOUS_ORDER2_WIND - 10, study.to_markdown()
    assert study.max_voltage[0] <= 500


def issue_aluminium_beam() -> sb.Beam:
    """The issue's beam: 0.5 m × 30 mm × 2 mm aluminium, patches on the two root elements,
    a PZT as wide as the beam (the default 40 mm patch does not fit), the rest default."""
    return sb.Beam(
        length=0.5, width=0.03, thickness=0.002, density=2700.0, youngs_modulus=70e9, piezo_width=0.03,
        patches=(0, 1),
    )  # fmt: skip


def test_aluminium_beam_is_flagged_then_controlled_at_10_khz():
    """The full-order designs are flagged before any simulation (no load is given, so none
    runs): with the paper's weights sized to the beam's channels (the issue's case) the
    controller is unstable, with poles beyond the Nyquist frequency, and its sampled loop
    indeed diverges at 10 kHz; with ``Weights.for_plant`` it has a pole at −1e6 rad/s.
    A discrete order-2 design at 10 kHz on ``Weights.for_plant`` runs stably in the
    sampled-data simulation with a one-sample delay and cuts the free-end RMS under a tip
    impulse."""
    fe = issue_aluminium_beam().assemble()
    plant = fe.plant(n_modes=6)
    paper_sized = sb.hinfsyn(sb.generalized_plant(plant)).controller
    with pytest.warns(UserWarning) as record:
        study = sb.sample_rate_study(plant, paper_sized, rates=(1e4,))
    flags = [str(w.message) for w in record]
    assert any("is unstable: poles" in f and "right half plane" in f for f in flags), flags
    assert any("above the Nyquist frequency of 10000 Hz" in f for f in flags), flags
    assert not study.stable[0] and study.spectral_radius[0] > 1.1
    P = sb.generalized_plant(plant, sb.Weights.for_plant(plant))
    with pytest.warns(UserWarning, match="1 poles above the Nyquist frequency of 10000 Hz"):
        sb.sample_rate_study(plant, sb.hinfsyn(P), rates=(1e4,))
    dt = 1e-4
    design = sb.hifoo(P, order=2, dt=dt, delay=1, starts=0)
    K = design.controller
    assert K.dt == dt and spectral_radius(sampled_loop_matrix(plant, K, delay=1)) < 1
    impulse = sb.loads.impulse(fe, duration=0.5)
    opened = sb.simulate(plant, None, impulse, 0.5, dt)
    closed = sb.simulate(plant, K, impulse, 0.5, dt, delay=1, v_max=500.0)
    assert sb.reduction(opened, closed, metric="rms") >= 50
    tail = len(closed.t) // 5
    assert np.abs(closed.displacement[-tail:, -1]).max() < 0.1 * np.abs(closed.displacement[:tail, -1]).max()
