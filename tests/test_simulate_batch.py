"""Batch simulation (``sb.simulate_batch``): one-by-one ``sb.simulate`` runs and the NumPy twin."""

from __future__ import annotations

import numpy as np
import pytest

import smartbeam_rs as sb
from smartbeam_rs import _core
from smartbeam_rs.reference import sim as twin

FOUR = {"youngs_modulus": 0.25, "density": 0.25, "piezo_youngs_modulus": 0.25, "piezo_density": 0.25}


@pytest.fixture(scope="module")
def beams():
    beam = sb.Beam.paper()
    return beam, sb.Uncertainty(FOUR).sample(beam, 4, seed=2)


def random_plant(rng, n=6, m=2, q=3, p=2) -> sb.Plant:
    A = rng.standard_normal((n, n)) - 3.0 * np.eye(n)
    return sb.Plant(
        A,
        rng.standard_normal((n, m)),
        rng.standard_normal((n, q)),
        rng.standard_normal((p, n)),
        displacement_map=np.eye(n)[:3],
        rotation_map=np.eye(n)[3:6],
    )


def random_load(rng, q, duration, spacing) -> sb.Load:
    t = spacing * np.arange(int(round(duration / spacing)) + 1)
    return sb.Load(t=t, forces=rng.standard_normal((t.size, q)))


@pytest.mark.parametrize("v_max", [500.0, 2.0])
def test_batch_metrics_equal_one_by_one_simulate_runs(beams, v_max):
    beam, samples = beams
    fe = beam.assemble()
    plants = [b.assemble().plant() for b in samples]
    load = sb.loads.wind(fe, duration=0.02, dt=1e-3, seed=1)
    K = sb.paper_controller()
    kwargs = {"t_final": 0.02, "dt": 1e-5, "noise": sb.Noise.paper(), "v_max": v_max}
    batch = sb.simulate_batch(plants, K, load, nodes=[-1, 1], **kwargs)
    assert batch.samples == 2001 and batch.rms.shape == (4, 2) and batch.peak_voltage.shape == (4, 4)
    saturated = False
    for i, plant in enumerate(plants):
        open_loop = sb.simulate(plant, None, load, **kwargs)
        closed = sb.simulate(plant, K, load, **kwargs)
        for j, node in enumerate([-1, 1]):
            expected = sb.reduction(open_loop, closed, node=node, metric="rms")
            assert batch.reduction("rms")[i, j] == pytest.approx(expected, rel=1e-12)
            expected = sb.reduction(open_loop, closed, node=node, metric="peak")
            assert batch.reduction("peak")[i, j] == pytest.approx(expected, rel=1e-12)
            assert batch.rms[i, j] == pytest.approx(closed.rms(node=node), rel=1e-12)
            assert batch.open_peak[i, j] == pytest.approx(open_loop.peak(node=node), rel=1e-12)
        assert batch.max_voltage[i] == pytest.approx(np.max(np.abs(closed.voltage)), rel=1e-12)
        saturated |= bool(np.any(np.abs(closed.voltage) == v_max))
    assert saturated == (v_max == 2.0)  # the small limit is reached, so saturation is tested


@pytest.mark.parametrize("step_form", ["auto", "dense"])
def test_batch_matches_the_twin_on_random_loops(step_form):
    rng = np.random.default_rng(7)
    plants = [random_plant(rng) for _ in range(3)]
    K = sb.Controller(
        -5 * np.eye(3) + rng.standard_normal((3, 3)),
        rng.standard_normal((3, 2)),
        rng.standard_normal((2, 3)),
        0.3 * rng.standard_normal((2, 2)),
    )
    load = random_load(rng, 3, 0.5, 0.01)
    noise = sb.Noise(relative=0.02, absolute=0.01, seed=4)
    v_max = np.array([0.1, 0.03])
    batch = sb.simulate_batch(
        plants, K, load, 0.3, 1e-3, noise=noise, v_max=v_max, nodes=[0, 2], step_form=step_form
    )
    ref = twin.simulate_batch(
        [(p.A, p.B, p.G, p.C) for p in plants],
        (K.A, K.B, K.C, K.D),
        [p.displacement_map[[0, 2]] for p in plants],
        load.t,
        load.forces,
        300,
        1e-3,
        v_max,
        noise=(noise.relative, noise.absolute, noise.seed),
    )
    np.testing.assert_allclose(batch.rms**2 * batch.samples, ref["sum_squares"], rtol=1e-10)
    np.testing.assert_allclose(batch.peak, ref["peak"], rtol=1e-10)
    np.testing.assert_allclose(batch.peak_voltage, ref["peak_voltage"], rtol=1e-10)
    np.testing.assert_allclose(batch.open_rms**2 * batch.samples, ref["open_sum_squares"], rtol=1e-10)
    np.testing.assert_allclose(batch.open_peak, ref["open_peak"], rtol=1e-10)
    assert np.any(batch.peak_voltage == v_max)  # saturation reached


def test_batch_matches_the_twin_on_the_paper_loop(beams):
    beam, samples = beams
    plants = [b.assemble().plant() for b in samples[:2]]
    load = sb.loads.wind(beam.assemble(), duration=0.002, dt=1e-4, seed=3)
    K = sb.paper_controller()
    noise = sb.Noise.paper()
    batch = sb.simulate_batch(plants, K, load, 0.002, 1e-5, noise=noise, v_max=500.0)
    ref = twin.simulate_batch(
        [(p.A, p.B, p.G, p.C) for p in plants],
        (K.A, K.B, K.C, K.D),
        [p.displacement_map[[-1]] for p in plants],
        load.t,
        load.forces,
        200,
        1e-5,
        np.full(4, 500.0),
        noise=(noise.relative, noise.absolute, noise.seed),
    )
    np.testing.assert_allclose(batch.rms**2 * batch.samples, ref["sum_squares"], rtol=1e-9)
    np.testing.assert_allclose(batch.peak_voltage, ref["peak_voltage"], rtol=1e-9)
    np.testing.assert_allclose(batch.open_peak, ref["open_peak"], rtol=1e-9)


def test_loops_side_by_side_are_those_run_alone_whatever_the_grouping(beams):
    # Ten samples: with one thread a full group of eight loops side by side in the SIMD lanes and
    # a group of two; with three threads groups of four, four and two. Each lane runs its own
    # loop's arithmetic, so the grouping changes nothing, and every loop is its one-by-one run.
    beam, _ = beams
    plants = [b.assemble().plant() for b in sb.Uncertainty(FOUR).sample(beam, 10, seed=4)]
    load = sb.loads.wind(beam.assemble(), duration=0.005, dt=1e-3, seed=2)
    K = sb.paper_controller()
    kwargs = {"t_final": 0.005, "dt": 1e-5, "noise": sb.Noise.paper(), "v_max": 2.0}
    one = sb.simulate_batch(plants, K, load, threads=1, **kwargs)
    three = sb.simulate_batch(plants, K, load, threads=3, **kwargs)
    for name in ("rms", "peak", "peak_voltage", "open_rms", "open_peak"):
        assert np.array_equal(getattr(one, name), getattr(three, name)), name
    for i in (0, 7, 8, 9):
        open_loop = sb.simulate(plants[i], None, load, **kwargs)
        closed = sb.simulate(plants[i], K, load, **kwargs)
        for metric in ("rms", "peak"):
            expected = sb.reduction(open_loop, closed, metric=metric)
            assert one.reduction(metric)[i, 0] == pytest.approx(expected, rel=1e-12)
        assert one.max_voltage[i] == np.max(np.abs(closed.voltage))


def test_threads_and_open_loop_do_not_change_the_closed_loops(beams):
    beam, samples = beams
    plants = [b.assemble().plant() for b in samples]
    load = sb.loads.step(beam.assemble(), duration=0.005)
    K = sb.paper_controller()
    one = sb.simulate_batch(plants, K, load, 0.005, 1e-5, threads=1)
    two = sb.simulate_batch(plants, K, load, 0.005, 1e-5, threads=2, open_loop=False)
    assert np.array_equal(one.rms, two.rms) and np.array_equal(one.peak_voltage, two.peak_voltage)
    assert two.open_rms is None
    with pytest.raises(sb.InputError, match="^metric: this batch ran no open loops"):
        two.reduction()
    with pytest.raises(sb.InputError, match="^metric: must be"):
        one.reduction("mean")


def test_bad_input_is_refused_naming_the_argument(beams):
    beam, samples = beams
    fe = beam.assemble()
    plant = fe.plant()
    load = sb.loads.step(fe, duration=0.001)
    K = sb.paper_controller()
    cases = [
        ("^plants: expected a non-empty", dict(plants=[])),
        ("^plants: expected a non-empty", dict(plants=[plant, "beam"])),
        ("^plants: plant 1 has other sizes", dict(plants=[plant, random_plant(np.random.default_rng(0))])),
        ("^nodes: the plants have 4 nodes", dict(nodes=4)),
        ("^nodes: expected a node index", dict(nodes=[])),
        ("^nodes: expected a node index", dict(nodes=0.5)),
        ("^threads", dict(threads=0)),
        ("^controller: simulate_batch runs continuous", dict(controller=sb.discretize(K, 1e-4))),
        ("^controller: maps", dict(controller=np.zeros((2, 2)))),
        ("^load: ends at", dict(t_final=0.01)),
        ("^v_max", dict(v_max=-1.0)),
        ("^dt", dict(dt=0.0)),
        ("^method", dict(method="euler")),
    ]
    for message, change in cases:
        arguments = dict(plants=[plant], controller=K, load=load, t_final=0.001, dt=1e-5) | change
        with pytest.raises(sb.InputError, match=message):
            sb.simulate_batch(**arguments)
    stack = np.stack([plant.A, plant.A])
    with pytest.raises(sb.InputError, match="^b: must stack as many loops as a"):
        _core.simulate_batch(
            a=stack,
            b=plant.B[None],
            g=np.stack([plant.G] * 2),
            c=np.stack([plant.C] * 2),
            metric_map=np.stack([plant.displacement_map] * 2),
            ak=K.A,
            bk=K.B,
            ck=K.C,
            dk=K.D,
            v_max=np.full(4, 500.0),
            dt=1e-5,
            method="zoh",
            noise=None,
            load_t=load.t,
            load_forces=load.forces,
            n_steps=10,
            open_loop=True,
        )


def test_a_diverging_loop_is_named_and_a_bad_sample_does_not_cost_the_others():
    rng = np.random.default_rng(3)
    good = random_plant(rng)
    bad = sb.Plant(
        good.A + 1000.0 * np.eye(6), good.B, good.G, good.C, good.displacement_map, good.rotation_map
    )
    load = random_load(rng, 3, 1.0, 0.01)
    K = sb.Controller.static(np.zeros((2, 2)))
    with pytest.raises(sb.NumericalError, match=r"^plants\[1\]: the closed loop diverged"):
        sb.simulate_batch([good, bad, good], K, load, 1.0, 1e-3)
    rows = np.stack([good.displacement_map] * 3)
    result = _core.simulate_batch(
        a=np.stack([good.A, bad.A, good.A]),
        b=np.stack([good.B] * 3),
        g=np.stack([good.G] * 3),
        c=np.stack([good.C] * 3),
        metric_map=rows,
        ak=K.A,
        bk=K.B,
        ck=K.C,
        dk=K.D,
        v_max=np.full(2, np.inf),
        dt=1e-3,
        method="zoh",
        noise=None,
        load_t=load.t,
        load_forces=load.forces,
        n_steps=1000,
        open_loop=False,
    )
    sum_squares, errors = result[1], result[-1]
    assert errors[0] is None and errors[2] is None and "diverged" in errors[1]
    assert np.all(np.isnan(sum_squares[1])) and np.array_equal(sum_squares[0], sum_squares[2])


def test_stacked_plants_are_those_of_the_assembled_beams(beams):
    from smartbeam_rs.loop_stack import LoopStack

    beam, _ = beams
    samples = sb.Uncertainty(FOUR | {"damping": (0.005, 0.02)}).sample(beam, 3, seed=5)
    stack = LoopStack.build(beam, sb.paper_controller(), None, "displacement", None)
    for A, B, G, b in zip(*stack.plants(samples), samples, strict=True):
        plant = b.assemble().plant()
        for got, expected in ((A, plant.A), (B, plant.B), (G, plant.G)):
            np.testing.assert_allclose(got, expected, rtol=1e-11, atol=1e-11 * np.max(np.abs(expected)))
