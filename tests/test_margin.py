"""The robust stability margin of a design over an uncertainty box (smartbeam_rs.margin)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import smartbeam_rs as sb
from smartbeam_rs.analysis import loop_matrix
from smartbeam_rs.margin import _field_problem


@pytest.fixture(scope="module")
def small():
    """A two-element beam with a patch pair on each element, Rayleigh damping (the LFT is exact)."""
    beam = sb.Beam.paper().replace(n_elements=2, patches=(0, 1), damping=sb.RayleighDamping(5.0, 2e-6))
    plant = beam.assemble().plant()
    return beam, sb.hinfsyn(sb.generalized_plant(plant, sb.Weights.for_plant(plant))).controller


def abscissa(beam, controller) -> float:
    """Spectral abscissa of the loop of ``beam`` by the public pipeline."""
    return float(np.max(np.linalg.eigvals(loop_matrix(beam.assemble().plant(), controller)).real))


def grid_margin(beam, controller, unc, extent: float, n: int) -> float:
    """Smallest scale on a dense grid of the box ``unc.scaled(extent)`` with an unstable beam,
    scanning the points by increasing size (the real beams, the public pipeline)."""
    axes = np.linspace(-1.0, 1.0, n)
    points = np.array(np.meshgrid(*[axes] * len(unc.fields))).reshape(len(unc.fields), -1).T
    sizes = np.abs(points).max(axis=1)
    box = unc.scaled(extent)
    for index in np.argsort(sizes, kind="stable"):
        if sizes[index] == 0:
            continue
        if abscissa(box.beam_at(beam, points[index]), controller) >= 0:
            return float(sizes[index] * extent)
    return math.inf


def test_the_field_level_lft_is_the_beam_exactly():
    beam = sb.Beam.paper().replace(damping=sb.RayleighDamping(2.0, 2e-6))
    unc = sb.Uncertainty({"youngs_modulus": 0.25, "density": 0.2, "piezo_youngs_modulus": (1.2e11, 2.1e11)})
    problem = _field_problem(beam, unc, "sensor")
    rng = np.random.default_rng(0)
    for delta in rng.uniform(-1, 1, (5, 3)):
        A, B, C, _ = problem.model.evaluate(delta)
        plant = problem.beam_of(delta).assemble().plant(outputs="sensor")
        for got, want in ((A, plant.A), (B, plant.B), (C, plant.C)):
            assert np.abs(got - want).max() <= 1e-12 * np.abs(want).max()
    # E_p moves K_patch (rank 8) and the four actuators' F and sensors' S: rank 8 + 4
    assert problem.model.lft().sizes == (8, 8, 12)
    # the asymmetric range is covered by its larger side; scales are measured on each side
    ranges = {r.field: r for r in unc.ranges(beam)}
    side = ranges["piezo_youngs_modulus"]
    assert problem.scale_of([0.0, 0.0, -1.0]) == pytest.approx(
        max(side.high - side.nominal, side.nominal - side.low) / (side.nominal - side.low)
    )


def test_modal_damping_enters_the_lft_linearised():
    """The model's error is of second order in δ (the frozen D₀ left a first-order one), and
    the margin says that its lower bound is not certified for the beams."""
    beam = sb.Beam.paper()
    unc = sb.Uncertainty({"youngs_modulus": 0.25, "density": 0.25})
    problem = _field_problem(beam, unc, "displacement")

    def error(t: float) -> float:
        delta = t * np.array([1.0, -0.6])
        A = problem.model.evaluate(delta)[0]
        want = problem.beam_of(delta).assemble().plant().A
        return float(np.abs(A - want).max() / np.abs(want).max())

    # halving δ quarters the error (second order), far below the frozen model's first order
    assert error(0.02) / error(0.01) == pytest.approx(4.0, rel=0.05)
    D0 = beam.assemble().D
    frozen = np.abs(problem.beam_of([0.02, -0.012]).assemble().D - D0).max() / np.abs(D0).max()
    assert error(0.02) < 1e-3 * frozen
    assert any("linearised" in note for note in problem.notes)


def test_the_bounds_tie_in_order_when_the_lft_is_exact():
    """At the crossing frequency a real μ spikes to 1/k; at the unstable end's |Im λ| it had
    fallen below 1/upper, and .lower came out above .upper by 1e-9 (E alone, paper loop)."""
    beam = sb.Beam.paper().replace(damping=sb.RayleighDamping(5.0, 2e-6))
    plant = beam.assemble().plant()
    K = sb.hinfsyn(sb.generalized_plant(plant, sb.Weights.paper())).controller
    sm = sb.stability_margin(beam, K, sb.Uncertainty({"youngs_modulus": 0.25}), n_points=16)
    assert sm.certified and sm.lower <= sm.upper and sm.gap < 1e-5, (sm.lower, sm.upper)
    assert sm.crossing_frequency in sm.omega
    # one repeated real scalar: real μ is nonzero only at the crossing, the result says so
    assert any("real μ is discontinuous" in note for note in sm.notes)
    modal = sb.stability_margin(sb.Beam.paper(), K, sb.Uncertainty({"youngs_modulus": 0.25}), n_points=16)
    assert not modal.certified and abs(modal.gap) < 1e-4


def test_the_matrix_level_form_is_a_beam_for_either_damping():
    from smartbeam_rs.margin import _matrix_problem

    for damping in (sb.ModalDamping(0.01), sb.RayleighDamping(3.0, 1e-6)):
        beam = sb.Beam.paper().replace(damping=damping)
        problem = _matrix_problem(beam, 0.25, 0.2, 0.3, "displacement")
        fe = beam.assemble()
        for delta in ([1.0, -1.0, 0.5], [-0.3, 0.8, -1.0]):
            A, B, C, _ = problem.model.evaluate(delta)
            plant = problem.beam_of(delta).assemble().plant()
            assert np.abs(A - plant.A).max() <= 1e-10 * np.abs(plant.A).max()
            assert np.abs(B - plant.B).max() <= 1e-10 * np.abs(plant.B).max()
            moved = problem.beam_of(delta).assemble()
            a, d, k = 1 + 0.25 * delta[0], 1 + 0.2 * delta[1], 1 + 0.3 * delta[2]
            np.testing.assert_allclose(moved.M, a * fe.M, rtol=1e-12, atol=1e-18)
            np.testing.assert_allclose(moved.K, k * fe.K, rtol=1e-12)
            np.testing.assert_allclose(moved.D, d * fe.D, rtol=1e-9, atol=1e-12 * np.abs(fe.D).max())


def test_the_margin_brackets_a_dense_grid_with_two_parameters(small, tmp_path):
    beam, K = small
    unc = sb.Uncertainty({"youngs_modulus": 0.25, "density": 0.25})
    sm = sb.stability_margin(beam, K, unc, n_points=16, max_iterations=40)
    grid = grid_margin(beam, K, unc, extent=1.6, n=33)
    step = 1.6 * 2 / 32
    assert sm.lower <= grid <= sm.upper + step, (sm.lower, grid, sm.upper)
    assert sm.gap < 0.25
    # the destabilising beam is in unc.scaled(upper) and its loop is unstable
    assert abscissa(sm.destabilizing, K) == pytest.approx(sm.spectral_abscissa) and sm.spectral_abscissa >= 0
    assert np.max(np.abs(sm.coordinates)) == pytest.approx(sm.upper, rel=1e-9)
    np.testing.assert_allclose(unc.coordinates(beam, sm.destabilizing), sm.coordinates, rtol=1e-9)
    # just inside the bracket, the loop along the same direction is stable
    inside = unc.beam_at(beam, sm.coordinates * (sm.lower / sm.upper) * (1 - 1e-3))
    assert abscissa(inside, K) < 0
    assert sm.mu_upper.max() == pytest.approx(1 / sm.lower)
    assert sm.figure(tmp_path / "mu.png").stat().st_size > 0


def test_the_margin_brackets_a_dense_grid_with_three_parameters(small):
    beam, K = small
    unc = sb.Uncertainty({"youngs_modulus": 0.25, "density": 0.25, "piezo_youngs_modulus": 0.25})
    sm = sb.stability_margin(beam, K, unc, n_points=10, max_iterations=30)
    grid = grid_margin(beam, K, unc, extent=0.9, n=19)
    step = 0.9 * 2 / 18
    assert sm.lower <= grid <= sm.upper + step, (sm.lower, grid, sm.upper)
    assert abscissa(sm.destabilizing, K) >= 0


def test_bad_input_is_refused_before_any_mu(small):
    beam, K = small
    with pytest.raises(sb.InputError, match="^unc: the stability margin needs fields .* 'length' is not"):
        sb.stability_margin(beam, K, sb.Uncertainty({"length": 0.1}))
    with pytest.raises(sb.InputError, match="^unc: expected"):
        sb.stability_margin(beam, K, {"density": 0.1})
    wrong_sign = sb.Controller(K.A, K.B, -K.C, -K.D)
    with pytest.raises(sb.InputError, match="^controller: the nominal closed loop is unstable"):
        sb.stability_margin(beam, wrong_sign, sb.Uncertainty({"density": 0.1}))
    with pytest.raises(sb.InputError, match="^damping: uncertain 'damping' is the modal ratio"):
        sb.stability_margin(beam, K, sb.Uncertainty({"damping": 0.1}))
    for name in ("mass", "damping", "stiffness"):
        with pytest.raises(sb.InputError, match=f"^{name}: a relative half-width must be in"):
            sb.matrix_stability_margin(beam, K, **{name: 1.5})
