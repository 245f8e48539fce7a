"""Every public object crosses a process boundary: pickle round trips keep type and content."""

from __future__ import annotations

import dataclasses
import pickle

import numpy as np
import pytest

import smartbeam_rs as sb


def assert_same(a, b, path="object"):
    """``a`` and ``b`` have the same type and (recursively) the same content."""
    assert type(a) is type(b), path
    if isinstance(a, np.ndarray):
        np.testing.assert_array_equal(a, b, err_msg=path)
    elif dataclasses.is_dataclass(a):
        for f in dataclasses.fields(a):
            assert_same(getattr(a, f.name), getattr(b, f.name), f"{path}.{f.name}")
    elif isinstance(a, dict):
        assert a.keys() == b.keys(), path
        for key in a:
            assert_same(a[key], b[key], f"{path}[{key!r}]")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            assert_same(x, y, f"{path}[{i}]")
    elif isinstance(a, float) and np.isnan(a):
        assert np.isnan(b), path
    elif hasattr(a, "__dict__") and not isinstance(a, type):
        assert_same(vars(a), vars(b), path)
    else:
        assert a == b, path


@pytest.fixture(scope="module")
def objects():
    beam = sb.Beam.paper()
    fe = beam.assemble()
    plant = fe.plant()
    P = sb.generalized_plant(plant, sb.Weights.paper())
    full = sb.hinfsyn(P)
    load = sb.loads.wind(fe, duration=0.01, dt=1e-4)
    noise = sb.Noise.paper(seed=3)
    result = sb.simulate(plant, full.controller, load, t_final=0.01, dt=1e-5, noise=noise)
    lq = sb.lqr_design(plant)
    observer = sb.reduced_order_observer(plant)
    return {
        "Beam": beam,
        "FEModel": fe,
        "Plant": plant,
        "GeneralizedPlant": P,
        "Controller": full.controller,
        "HinfDesign": full,
        "Load": load,
        "Noise": noise,
        "SimResult": result,
        "NormResult": sb.hinf_norm(sb.lft(P, full.controller)),
        "Weights": sb.Weights.paper(),
        "LQRDesign": lq,
        "Observer": observer,
        "LQR + observer": sb.observer_controller(lq, observer),
        "RayleighDamping": sb.RayleighDamping(1.0, 1e-6),
    }


NAMES = [
    "Beam", "FEModel", "Plant", "GeneralizedPlant", "Controller", "HinfDesign", "Load", "Noise",
    "SimResult", "NormResult", "Weights", "LQRDesign", "Observer", "LQR + observer", "RayleighDamping",
]  # fmt: skip


@pytest.mark.parametrize("name", NAMES)
def test_public_objects_round_trip(objects, name):
    original = objects[name]
    copy = pickle.loads(pickle.dumps(original))
    assert copy is not original
    assert_same(original, copy, name)


def test_an_fe_model_still_works_after_the_trip(objects):
    fe = pickle.loads(pickle.dumps(objects["FEModel"]))
    np.testing.assert_array_equal(fe.natural_frequencies(), objects["FEModel"].natural_frequencies())
    np.testing.assert_array_equal(fe.plant().A, objects["Plant"].A)


@pytest.mark.parametrize("error", [sb.InputError("x: bad"), sb.NumericalError("diverged")])
def test_exceptions_round_trip(error):
    copy = pickle.loads(pickle.dumps(error))
    assert type(copy) is type(error) and str(copy) == str(error)
