"""Public objects cross process boundaries: pickle round trips keep class and contents."""

from __future__ import annotations

import pickle
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

import smartbeam_rs as sb
from smartbeam_rs import _core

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
