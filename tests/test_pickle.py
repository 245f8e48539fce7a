"""Every public object crosses a process boundary: pickle round trips keep type and content."""

from __future__ import annotations

import dataclasses
import pickle
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

import smartbeam_rs as sb
from smartbeam_rs import _core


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


# ------------------------------------------------------------------------------ exceptions


@pytest.mark.parametrize("cls", [sb.InputError, sb.NumericalError])
def test_exceptions_pickle_by_reference(cls):
    assert cls.__module__ == "smartbeam_rs.errors"
    error = cls("dt: must be finite and > 0, got -1")
    back = pickle.loads(pickle.dumps(error))
    assert type(back) is cls
    assert back.args == error.args and str(back) == str(error)


def _raise_from_rust(kind: str):
    """Errors raised inside Rust kernels (run in a worker process by the last test)."""
    if kind == "input":
        _core.sigma_max(np.zeros((2, 3)), np.zeros((2, 1)), np.zeros((1, 2)), np.zeros((1, 1)), np.ones(1))
    else:
        # jω = 0 is an eigenvalue of A: the Hessenberg LU meets a zero pivot.
        _core.frequency_response(
            np.zeros((1, 1)), np.ones((1, 1)), np.ones((1, 1)), np.zeros((1, 1)), np.zeros(1)
        )


@pytest.mark.parametrize(
    ("kind", "cls", "start"), [("input", sb.InputError, "a:"), ("numerical", sb.NumericalError, "jω")]
)
def test_an_exception_raised_by_a_rust_kernel_round_trips(kind, cls, start):
    with pytest.raises(cls) as info:
        _raise_from_rust(kind)
    error = info.value
    assert str(error).startswith(start)
    back = pickle.loads(pickle.dumps(error))
    assert type(back) is cls and str(back) == str(error)
    assert isinstance(back, ValueError if cls is sb.InputError else ArithmeticError)


def test_a_rust_error_in_a_worker_process_arrives_as_its_class():
    with ProcessPoolExecutor(max_workers=1) as pool:
        future = pool.submit(_raise_from_rust, "input")
        with pytest.raises(sb.InputError, match="^a: must be square"):
            future.result(timeout=120)
