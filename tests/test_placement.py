"""Placement study: every layout designed and certified, ranked by γ and by load reductions;
bad input refused before any design."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import smartbeam_rs as sb

BEAM = sb.Beam(n_elements=5)


@pytest.fixture(scope="module")
def study():
    return sb.placement_study(BEAM, n_pairs=2, candidates=(0, 1, 2, 4), n_modes=4)


def test_every_layout_is_designed_certified_and_ranked(study, tmp_path):
    assert [tuple(s.elements) for s in sorted(study.layouts, key=lambda s: s.elements)] == [
        (0, 1), (0, 2), (0, 4), (1, 2), (1, 4), (2, 4),
    ]  # fmt: skip
    assert all(s.certified and s.error == "" for s in study.layouts)
    gammas = [s.gamma for s in study.layouts]
    assert gammas == sorted(gammas) and study.best is study.layouts[0]
    assert len(set(np.round(gammas, 6))) > 1  # the layouts differ
    # The best layout's γ, recomputed by hand through the public API with the study's weights.
    best = study.best
    plant = BEAM.replace(patches=best.elements).assemble().plant(n_modes=4, outputs="sensor")
    weights = sb.Weights.for_plant(
        BEAM.replace(patches=(0, 1)).assemble().plant(n_modes=4, outputs="sensor"), performance="tip"
    )
    P = sb.generalized_plant(plant, dataclasses.replace(weights, performance=plant.tip_map))
    assert sb.hinfsyn(P).gamma == pytest.approx(best.gamma, rel=1e-9)
    assert best.closed_loop_norm <= best.gamma * (1 + 1e-3)
    assert best.positions == pytest.approx(tuple((e + 0.5) * 0.3 / 5 for e in best.elements))
    assert study.to_markdown(top=3).count("\n") == 5
    paths = study.figures(tmp_path)
    assert [p.name for p in paths] == ["placement_gamma.png"] and paths[0].stat().st_size > 1000
    with pytest.raises(sb.InputError, match="^by"):
        study.ranked("wind")


def test_fixed_order_layouts_ranked_by_their_reductions_under_a_load(tmp_path):
    load = sb.loads.step(BEAM.assemble(), amplitude=1.0, duration=0.01)
    study = sb.placement_study(
        BEAM, n_pairs=1, candidates=(0, 4), design="hifoo", order=0, n_modes=4, loads={"step": load}
    )
    assert all(s.certified and s.order == 0 and s.error == "" for s in study.layouts)
    by_step = study.ranked("step")
    reductions = [s.reduction["step"] for s in by_step]
    assert reductions == sorted(reductions, reverse=True) and all(np.isfinite(reductions))
    assert all(0 < s.max_voltage["step"] <= 500.0 for s in by_step)
    table = study.to_markdown(by="step")
    assert "RMS reduction, step" in table and table.count("\n") == 4
    assert [p.name for p in study.figures(tmp_path)][1] == "placement_reduction_step.png"


def test_full_order_layouts_are_simulated_as_continuous_loops():
    """The paper beam's hinfsyn layouts have controller poles near 1e8 rad/s: a command held
    over each step of 1e-5 s diverged in every one; the loop integrated as one system follows
    them."""
    beam = sb.Beam.paper()
    fe = beam.assemble()
    loads = {"step": sb.loads.step(fe, duration=0.01)}
    study = sb.placement_study(beam, n_pairs=2, loads=loads, noise=None)
    assert len(study.layouts) == 6 and all(s.certified and s.error == "" for s in study.layouts)
    assert all(50 < s.reduction["step"] < 100 and s.max_voltage["step"] <= 500 for s in study.layouts)
    held = sb.placement_study(beam, n_pairs=2, candidates=(0, 2), loads=loads, noise=None, method="zoh")
    assert np.isnan(held.layouts[0].reduction["step"]) and "diverged" in held.layouts[0].error


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"n_pairs": 6}, "^n_pairs"),
        ({"method": "euler"}, "^method"),
        ({"n_pairs": 0}, "^n_pairs"),
        ({"candidates": (0, 7)}, "^candidates"),
        ({"candidates": (1, 1)}, "^candidates"),
        ({"design": "lqr"}, "^design"),
        ({"weights": sb.Weights.paper(8, 2, 2, 2)}, "^weights"),
        ({"weights": sb.Weights.paper(8, 3, 3, 1)}, "^weights"),
        ({"n_modes": 0}, "^n_modes"),
    ],
)
def test_bad_input_is_refused_by_name(kwargs, match):
    with pytest.raises(sb.InputError, match=match):
        sb.placement_study(BEAM, **kwargs)
    with pytest.raises(sb.InputError, match="^beam"):
        sb.placement_study("beam")
