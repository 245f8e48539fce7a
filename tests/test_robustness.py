"""Uncertainty boxes, Monte Carlo and the worst case of a design over the box."""

from __future__ import annotations

import math

import numpy as np
import pytest

import smartbeam_rs as sb
from smartbeam_rs.config import load_config

FIVE = {
    "youngs_modulus": 0.25,
    "density": 0.25,
    "piezo_youngs_modulus": 0.25,
    "piezo_density": 0.25,
    "damping": (0.005, 0.02),
}


@pytest.fixture(scope="module")
def paper():
    beam = sb.Beam.paper()
    P = sb.generalized_plant(beam.assemble().plant(), sb.Weights.paper())
    return beam, P, sb.hinfsyn(P)


# ----------------------------------------------------------------------------- the box


def test_the_paper_box_is_the_authors_and_the_config_default():
    assert sb.Uncertainty.paper().spec == FIVE
    default = load_config()["robustness"]["uncertainty"]
    assert {f: tuple(v) if isinstance(v, list) else v for f, v in default.items()} == FIVE


def test_ranges_relative_absolute_and_scaled():
    beam = sb.Beam.paper()
    unc = sb.Uncertainty(FIVE)
    ranges = {r.field: r for r in unc.ranges(beam)}
    assert ranges["youngs_modulus"].low == pytest.approx(1.125e11)
    assert ranges["youngs_modulus"].high == pytest.approx(1.875e11)
    assert (ranges["damping"].low, ranges["damping"].nominal, ranges["damping"].high) == (0.005, 0.01, 0.02)
    half = {r.field: r for r in unc.scaled(0.5).ranges(beam)}
    assert half["damping"].low == pytest.approx(0.0075) and half["damping"].high == pytest.approx(0.015)
    assert half["density"].high == pytest.approx(1600 * 1.125)
    nominal = unc.scaled(0).sample(beam, 3, seed=1)
    assert all(b == beam for b in nominal)
    assert unc.scaled(0.5).scaled(2) == unc


def test_samples_are_reproducible_uniform_and_inside_the_box():
    beam = sb.Beam.paper()
    unc = sb.Uncertainty(FIVE)
    a = unc.sample(beam, 2000, seed=7)
    assert a[:10] == unc.sample(beam, 10, seed=7)
    assert a != unc.sample(beam, 2000, seed=8)
    E = np.array([b.youngs_modulus for b in a])
    zeta = np.array([b.damping.zeta for b in a])
    assert E.min() >= 1.125e11 and E.max() <= 1.875e11
    assert zeta.min() >= 0.005 and zeta.max() <= 0.02
    # uniform: mean in the middle of the range, variance (h - l)²/12
    assert abs(E.mean() - 1.5e11) < 0.03 * 0.375e11
    assert abs(zeta.var() / ((0.015**2) / 12) - 1) < 0.1
    assert all(b.n_elements == beam.n_elements and b.patches == beam.patches for b in a)


def test_coordinates_and_beam_at_are_inverse_and_the_grid_has_the_corners():
    beam = sb.Beam.paper()
    unc = sb.Uncertainty(FIVE)
    for b in unc.sample(beam, 20, seed=2):
        np.testing.assert_allclose(
            [getattr(unc.beam_at(beam, unc.coordinates(beam, b)), f) for f in ("youngs_modulus", "density")],
            [b.youngs_modulus, b.density],
            rtol=1e-14,
        )
    samples = unc.sample(beam, 50, seed=3) + [beam, unc.beam_at(beam, [1, -1, 0, 1, -1])]
    many = unc.coordinates_of(beam, samples)
    assert many.shape == (52, 5) and np.all(np.abs(many) <= 1)
    fields = ("youngs_modulus", "density", "piezo_youngs_modulus", "piezo_density")
    for b, delta in zip(samples, many, strict=True):
        back = unc.beam_at(beam, delta)
        np.testing.assert_allclose(
            [getattr(back, f) for f in fields], [getattr(b, f) for f in fields], rtol=1e-14
        )
        assert back.damping.zeta == pytest.approx(b.damping.zeta, rel=1e-14)
    np.testing.assert_array_equal(many[-2:], [[0, 0, 0, 0, 0], [1, -1, 0, 1, -1]])
    corner = unc.beam_at(beam, [1, -1, 1, -1, -1])
    assert corner.youngs_modulus == pytest.approx(1.875e11) and corner.damping.zeta == pytest.approx(0.005)
    grid = sb.Uncertainty({"density": 0.1, "damping": (0.005, 0.02)}).grid(beam, 3)
    assert len(grid) == 9 and sum(g.density == pytest.approx(1600) for g in grid) == 3


def test_bad_boxes_name_the_field():
    beam = sb.Beam.paper()
    with pytest.raises(sb.InputError, match="^spec: unknown field 'stiffness'"):
        sb.Uncertainty({"stiffness": 0.1})
    with pytest.raises(sb.InputError, match="^density: a relative half-width of 1"):
        sb.Uncertainty({"density": 1.0})
    with pytest.raises(sb.InputError, match="^density"):
        sb.Uncertainty({"density": -0.1})
    with pytest.raises(sb.InputError, match="^density: low"):
        sb.Uncertainty({"density": (2000.0, 1000.0)})
    with pytest.raises(sb.InputError, match="^density"):
        sb.Uncertainty({"density": (-1.0, 2000.0)})
    with pytest.raises(sb.InputError, match="^density: the range .* does not contain"):
        sb.Uncertainty({"density": (2000.0, 3000.0)}).ranges(beam)
    with pytest.raises(sb.InputError, match="^youngs_modulus: scaled by 5"):
        sb.Uncertainty({"youngs_modulus": 0.25}).scaled(5).ranges(beam)
    with pytest.raises(sb.InputError, match="^damping: uncertain 'damping' is the modal ratio"):
        sb.Uncertainty({"damping": 0.2}).ranges(beam.replace(damping=sb.RayleighDamping(1.0, 1e-6)))
    with pytest.raises(sb.InputError, match="^n"):
        sb.Uncertainty({"density": 0.1}).sample(beam, 0)
    with pytest.raises(sb.InputError, match="^spec"):
        sb.Uncertainty({})


# ----------------------------------------------------------------------------- Monte Carlo


def public_pipeline(beam, controller, weights):
    """``assemble → plant → generalized_plant → lft → hinf_norm`` by the public API."""
    plant = beam.assemble().plant()
    return sb.hinf_norm(sb.lft(sb.generalized_plant(plant, weights), controller)).value


def test_monte_carlo_equals_a_plain_loop_over_the_public_api(paper):
    beam, P, full = paper
    unc = sb.Uncertainty(FIVE)
    beams = unc.sample(beam, 100, seed=11)
    mc = sb.monte_carlo(beam, full, unc, beams=beams)
    expected = np.array([public_pipeline(b, full.controller, P.weights) for b in beams])
    assert mc.norms.shape == (100,)
    finite = np.isfinite(expected)
    assert np.array_equal(np.isfinite(mc.norms), finite)
    np.testing.assert_allclose(mc.norms[finite], expected[finite], rtol=1e-9)
    assert np.array_equal(mc.stable, mc.spectral_abscissa < 0)
    assert mc.nominal.norm == pytest.approx(full.closed_loop_norm, rel=1e-9)
    assert "‖T_zw‖∞" in mc.summary()


@pytest.mark.parametrize(
    "total, chunk_size, workers", [(10_000, 250, 2), (1001, 250, 2), (6, 2, 2), (7, 3, 1), (1, 250, 8)]
)
def test_chunks_shrink_towards_the_end_on_the_local_pool(total, chunk_size, workers):
    from smartbeam_rs._executor import chunk_bounds

    bounds = chunk_bounds(total, chunk_size, workers)
    sizes = np.diff(bounds)
    assert bounds[0] == 0 and bounds[-1] == total and (sizes > 0).all() and (sizes <= chunk_size).all()
    if workers == 1:
        assert (sizes[:-1] == chunk_size).all()
    else:
        assert (np.diff(sizes) <= 0).all()  # never a larger chunk after a smaller one
        # when one worker takes the last chunk, the others hold at most about that much
        for k in range(len(sizes)):
            assert sizes[k] <= max(-(-chunk_size // 16), -(-(total - bounds[k]) // (2 * workers)))
    assert chunk_bounds(0, chunk_size, workers) == [0]


def test_monte_carlo_with_loads_and_an_executor(paper, tmp_path):
    from concurrent.futures import ProcessPoolExecutor

    beam, P, full = paper
    fe = beam.assemble()
    unc = sb.Uncertainty({"youngs_modulus": 0.1, "density": 0.1})
    load = sb.loads.step(fe, duration=0.01)
    serial = sb.monte_carlo(beam, full, unc, n=6, seed=3, loads={"step": load}, chunk_size=2)
    with ProcessPoolExecutor(max_workers=2) as pool:
        parallel = sb.monte_carlo(
            beam, full, unc, n=6, seed=3, loads={"step": load}, chunk_size=2, executor=pool
        )
    assert np.array_equal(serial.norms, parallel.norms)
    assert np.array_equal(serial.reduction["step"], parallel.reduction["step"])
    # each sample's reduction is that of its own open and closed loop
    plant = serial.beams[4].assemble().plant()
    kwargs = {"t_final": 0.01, "dt": 1e-5, "noise": sb.Noise.paper(), "v_max": 500.0}
    open_loop = sb.simulate(plant, None, load, **kwargs)
    closed = sb.simulate(plant, full.controller, load, **kwargs)
    assert serial.reduction["step"][4] == pytest.approx(
        sb.reduction(open_loop, closed, metric="rms"), rel=1e-12
    )
    assert serial.max_voltage["step"][4] == pytest.approx(np.max(np.abs(closed.voltage)), rel=1e-12)
    # noise=None is no noise, as for simulate (whose defaults then give the same reduction)
    quiet = sb.monte_carlo(beam, full, unc, beams=serial.beams[4:5], loads={"step": load}, noise=None)
    open_loop, closed = (sb.simulate(plant, K, load, t_final=0.01, dt=1e-5) for K in (None, full.controller))
    assert quiet.reduction["step"][0] == pytest.approx(
        sb.reduction(open_loop, closed, metric="rms"), rel=1e-12
    )
    assert quiet.reduction["step"][0] != serial.reduction["step"][4]
    # method="continuous": the loops one by one, as simulate(method="continuous") runs them
    joint = sb.monte_carlo(
        beam, full, unc, beams=serial.beams[4:5], loads={"step": load}, method="continuous"
    )
    kwargs = {**kwargs, "method": "continuous"}
    open_loop, closed = (sb.simulate(plant, K, load, **kwargs) for K in (None, full.controller))
    assert joint.reduction["step"][0] == pytest.approx(
        sb.reduction(open_loop, closed, metric="rms"), rel=1e-12
    )
    paths = serial.figures(tmp_path)
    assert all(p.exists() and p.stat().st_size > 0 for p in paths)


def test_an_unstable_nominal_loop_is_refused_before_sampling(paper):
    beam, P, full = paper
    wrong_sign = sb.Controller(full.controller.A, full.controller.B, -full.controller.C, -full.controller.D)
    with pytest.raises(sb.InputError, match="^controller: the nominal closed loop is unstable"):
        sb.monte_carlo(beam, wrong_sign, sb.Uncertainty({"density": 0.1}), n=10)
    with pytest.raises(sb.InputError, match="^unc"):
        sb.monte_carlo(beam, full, {"density": 0.1}, n=10)
    with pytest.raises(sb.InputError, match="^controller: maps"):
        sb.monte_carlo(beam, np.zeros((2, 2)), sb.Uncertainty({"density": 0.1}), n=10)


# ----------------------------------------------------------------------------- worst case


def test_worst_case_matches_a_dense_grid_on_three_parameters(paper):
    beam, P, full = paper
    unc = sb.Uncertainty({"youngs_modulus": 0.25, "density": 0.25, "piezo_youngs_modulus": 0.25})
    grid = np.linspace(-1, 1, 5)
    values = [
        public_pipeline(unc.beam_at(beam, [a, b, c]), full.controller, P.weights)
        for a in grid
        for b in grid
        for c in grid
    ]
    wc = sb.worst_case(beam, full, unc)
    assert math.isfinite(wc.value)
    assert wc.value >= max(values) * (1 - 1e-3)
    assert wc.value == pytest.approx(public_pipeline(wc.beam, full.controller, P.weights), rel=1e-12)
    assert wc.value > wc.nominal


def test_worst_case_reports_an_unstable_corner(paper):
    beam, P, full = paper
    wc = sb.worst_case(beam, full, sb.Uncertainty(FIVE))
    assert wc.value == math.inf
    plant = wc.beam.assemble().plant()
    assert np.max(np.linalg.eigvals(sb.analysis.loop_matrix(plant, full.controller)).real) >= 0


# ----------------------------------------------------------------------------- the stacked loops


@pytest.mark.parametrize("damping", [sb.ModalDamping(0.01), sb.RayleighDamping(2.0, 2e-6)])
def test_stacked_closed_loops_are_those_of_the_public_pipeline(damping):
    from smartbeam_rs.loop_stack import LoopStack

    beam = sb.Beam.paper().replace(damping=damping)
    plant = beam.assemble().plant()
    weights = sb.Weights.paper()
    K = sb.hinfsyn(sb.generalized_plant(plant, weights)).controller
    spec = dict(FIVE) if isinstance(damping, sb.ModalDamping) else {k: FIVE[k] for k in list(FIVE)[:4]}
    spec["piezo_d31"] = 0.2
    beams = sb.Uncertainty(spec).sample(beam, 6, seed=5)
    stack = LoopStack.build(beam, K, weights, "displacement", None)
    assert all(stack.covers(b) for b in beams) and not stack.covers(beam.replace(length=0.31))
    for got, b in zip(zip(*stack.closed_loops(beams), strict=True), beams, strict=True):
        want = sb.lft_matrices(sb.generalized_plant(b.assemble().plant(), weights), K)
        for x, y in zip(got, want, strict=True):
            assert np.abs(x - y).max() <= 1e-12 * max(1.0, np.abs(y).max())
    # no stack where the nodal form does not apply
    assert LoopStack.build(beam, K, weights, "displacement", 4) is None


def test_batch_kernels_equal_the_single_ones_and_report_bad_samples():
    from smartbeam_rs import _core

    rng = np.random.default_rng(3)
    n, m, p, count = 6, 2, 3, 7
    A = rng.standard_normal((count, n, n)) - 4.0 * np.eye(n)
    A[2] += 10.0 * np.eye(n)  # unstable: norm inf
    B, C = rng.standard_normal((count, n, m)), rng.standard_normal((count, p, n))
    D = rng.standard_normal((count, p, m))
    A[5, 0, 0] = np.nan
    values, peaks, abscissae, errors = _core.hinf_norm_batch(A, B, C, D, threads=2)
    alpha, alpha_errors = _core.spectral_abscissa_batch(A, threads=3)
    for k in range(count):
        if k == 5:
            assert errors[k] and alpha_errors[k] and math.isnan(values[k]) and math.isnan(alpha[k])
            continue
        assert errors[k] is None and alpha_errors[k] is None
        value, peak, _, _ = _core.hinf_norm(A[k], B[k], C[k], D[k])
        assert values[k] == value and peaks[k] == peak
        assert alpha[k] == pytest.approx(np.linalg.eigvals(A[k]).real.max(), rel=1e-12, abs=1e-12)
        assert abscissae[k] == pytest.approx(alpha[k], rel=1e-12, abs=1e-12)
    assert values[2] == math.inf
    with pytest.raises(sb.InputError, match="^b: must stack as many models"):
        _core.hinf_norm_batch(A, B[:3], C, D)
    with pytest.raises(sb.InputError, match="^threads"):
        _core.spectral_abscissa_batch(A, threads=0)


def test_the_loops_abscissae_are_the_norms_rightmost_poles_right_of_the_weights(paper):
    from smartbeam_rs import _core, loop_stack

    beam, P, full = paper
    stack = loop_stack.LoopStack.build(beam, full.controller, sb.Weights.paper(), "displacement", None)
    weights = np.setdiff1d(np.arange(stack.A.shape[0]), stack.loop_states)
    alpha_w = np.linalg.eigvals(stack.A[np.ix_(weights, weights)]).real.max()
    assert alpha_w < stack.loop_pole_bound < 0.999 * alpha_w
    beams = sb.Uncertainty.paper().sample(beam, n=40, seed=2)
    A = stack.closed_loops(beams)[0]
    _, _, closed, _ = _core.hinf_norm_batch(*(np.ascontiguousarray(x) for x in stack.closed_loops(beams)))
    assert np.all(closed > stack.loop_pole_bound)  # every sample decided by the norm's poles
    own = np.array([np.linalg.eigvals(a[np.ix_(stack.loop_states, stack.loop_states)]).real.max() for a in A])
    evaluated = np.array([e.spectral_abscissa for e in stack.evaluate(beams)])
    np.testing.assert_allclose(evaluated, own, rtol=1e-6)
    # a weight state that feeds back joins the loop's component: the loop's eigenvalues decide
    coupled = stack.A.copy()
    coupled[stack.loop_states[0], weights[0]] = coupled[weights[0], stack.loop_states[0]] = 1.0
    assert loop_stack._loop_pole_bound(coupled, stack.loop_states, slice(8, 16)) == np.inf


def test_bad_input_to_the_analyses_names_it_before_any_sampling(paper):
    beam, P, full = paper
    with pytest.raises(sb.InputError, match="^spec: unknown field 'modulus': it is not a Beam field"):
        sb.monte_carlo(beam, full, sb.Uncertainty({"modulus": 0.1}), n=10)
    with pytest.raises(sb.InputError, match="^spec: unknown field 'n_elements': it is a Beam field, but not"):
        sb.Uncertainty({"n_elements": 0.1})
    step = sb.loads.step(beam.assemble(), duration=0.01)
    with pytest.raises(sb.InputError, match="^loads: two loads are named"):
        sb.monte_carlo(beam, full, sb.Uncertainty({"density": 0.1}), n=2, loads=(step, step))
    far = sb.Uncertainty({"youngs_modulus": 0.25}).scaled(5)
    for analysis in (sb.monte_carlo, sb.worst_case, sb.stability_margin):
        with pytest.raises(sb.InputError, match="^youngs_modulus: scaled by 5 the range reaches"):
            analysis(beam, full, far)
    for n in (0, -3):
        with pytest.raises(sb.InputError, match="^n: "):
            sb.monte_carlo(beam, full, sb.Uncertainty({"density": 0.1}), n=n)
    wrong_sign = sb.Controller(full.controller.A, full.controller.B, -full.controller.C, -full.controller.D)
    for analysis in (sb.worst_case, sb.stability_margin):
        with pytest.raises(sb.InputError, match="^controller: the nominal closed loop is unstable"):
            analysis(beam, wrong_sign, sb.Uncertainty({"density": 0.1}))


def test_the_analyses_measure_what_the_design_was_made_on():
    """A design on the sensor voltages (the same 4 × 4 shape as the displacements) is analysed
    on them by default; it had been closed around the displacements, unstable."""
    beam = sb.Beam.paper()
    P = sb.generalized_plant(beam.assemble().plant(outputs="sensor"), sb.Weights.paper())
    assert P.outputs == "sensor"
    design = sb.hinfsyn(P)
    unc = sb.Uncertainty({"youngs_modulus": 0.01})  # this design loses stability at E −5 %
    mc = sb.monte_carlo(beam, design, unc, n=4, seed=0)
    explicit = sb.monte_carlo(beam, design, unc, n=4, seed=0, outputs="sensor")
    assert mc.stable.all() and np.array_equal(mc.norms, explicit.norms)
    assert mc.nominal.norm == pytest.approx(design.closed_loop_norm, rel=1e-9)
    with pytest.raises(sb.InputError, match="^controller: the nominal closed loop is unstable"):
        sb.monte_carlo(beam, design, unc, n=4, outputs="displacement")
    margin = sb.stability_margin(beam, design, unc, n_points=6, max_iterations=5, peak_ray=False)
    assert margin.lower > 0
