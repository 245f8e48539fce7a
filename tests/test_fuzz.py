"""Hostile input against the public API (issue 16), by hypothesis.

Every test draws a valid problem, then often spoils one argument: a wrong shape or an empty
size, another dtype (int, float32, bool, complex, object, strings), NaN or inf entries,
extreme scales (1e±300), a wrong type. Every call must end in one of two ways:

* **a right answer**: checked independently where one is cheap — norms against a dense
  σ sweep (a lower bound the norm may not exceed beyond rounding) and, for small systems,
  against the NumPy twin ``smartbeam_rs.reference.norms.hinf_norm_bisection``; frequency
  responses against dense solves; an LFT against its transfer function; simulations
  against the NumPy twin ``smartbeam_rs.reference.sim.simulate``; reductions against their
  error bound; syntheses against a recomputed closed-loop norm; CSV records against the
  numbers written; a numerically identical input (float32, int, exactly-real complex)
  against the float64 answer;
* **a clear error** (:func:`attempt`): an :class:`~smartbeam_rs.InputError` whose message
  starts with ``name:`` — a comma-separated list allowed — where each name is a parameter of
  the called function's signature, a dotted ``parameter.attribute`` (``sys.A``, ``P.D12``,
  ``controller.B``) or a name the function documents (``config``, ``--out``); or a
  :class:`~smartbeam_rs.NumericalError` whose message starts like that or with the subject
  its Raises section names (``hinfsyn:``, ``the closed loop diverged:`` …).

Anything else fails: another exception, and a Rust ``PanicException`` (which derives from
``BaseException``) in particular. Process death cannot be caught in-process: the riskiest
sizes run in forked children of one subprocess (:func:`test_huge_sizes_do_not_kill_the_process`).

Runs are reproducible (``derandomize=True``, no example database) and sized to finish in well
under a minute on two cores; ``FUZZ_EXAMPLES`` scales every test's example count.
"""

from __future__ import annotations

import inspect
import io
import json
import math
import os
import re
import subprocess
import sys
import textwrap
import traceback

import numpy as np
import pytest
import scipy.linalg
from hypothesis import HealthCheck, assume, event, example, given, settings
from hypothesis import strategies as st

import smartbeam_rs as sb
from smartbeam_rs import loads
from smartbeam_rs.config import load_config
from smartbeam_rs.progress import Stages
from smartbeam_rs.reference import norms as ref_norms
from smartbeam_rs.reference import sim as ref_sim
from smartbeam_rs.reproduce import prepare

#: Multiplies every test's number of examples (CI uses 1).
SCALE = float(os.environ.get("FUZZ_EXAMPLES", "1"))


def fuzz(examples: int, **options):
    """The settings of a fuzz test: reproducible, no deadline (the machine is shared)."""
    return settings(
        max_examples=max(1, int(examples * SCALE)),
        derandomize=True,
        database=None,
        deadline=None,
        print_blob=False,
        suppress_health_check=list(HealthCheck),
        **options,
    )


# ------------------------------------------------------------------ the outcome of a call

_PREFIX = re.compile(r"^(?P<names>[^:\n]+): ")


def _is_panic(exc: BaseException) -> bool:
    return type(exc).__name__ == "PanicException" and type(exc).__module__ == "pyo3_runtime"


def named(message: str, allowed: set[str]) -> bool:
    """Whether ``message`` starts with ``name:`` (or ``a, b:``) naming only ``allowed`` names
    or dotted names ``allowed.attribute``."""
    match = _PREFIX.match(message)
    if match is None:
        return False
    for name in match.group("names").split(", "):
        if name not in allowed and name.split(".", 1)[0] not in allowed:
            return False
    return True


def attempt(function, *args, extra=(), numerical=(), **kwargs):
    """``function(*args, **kwargs)``, or ``None`` after checking the exception it raised.

    ``extra`` are further names the function documents; ``numerical`` the subjects a
    NumericalError of it may start with (besides the argument names).
    """
    try:
        allowed = set(inspect.signature(function).parameters) | set(extra)
    except (TypeError, ValueError):  # a builtin without a signature
        allowed = set(extra)
    name = getattr(function, "__qualname__", repr(function))
    try:
        return function(*args, **kwargs)
    except sb.InputError as exc:
        error = exc
        ok = named(str(exc), allowed)
    except sb.NumericalError as exc:
        error = exc
        ok = named(str(exc), allowed) or any(str(exc).startswith(f"{s}: ") for s in numerical)
    except (KeyboardInterrupt, SystemExit, GeneratorExit):
        raise
    except BaseException as exc:  # PanicException derives from BaseException
        kind = "Rust panicked" if _is_panic(exc) else f"raised {type(exc).__name__}"
        pytest.fail(f"{name} {kind}: {exc}\n{traceback.format_exc(limit=-6)}", pytrace=False)
    if not ok:
        pytest.fail(f"{name}: {type(error).__name__} names no argument: {error}", pytrace=False)
    return None


# --------------------------------------------------------------------------- strategies

EXTREMES = (1e-300, 1e-200, 1e-155, 1e155, 1e200, 1e300)
_KINDS = (
    "float32",
    "int",
    "bool",
    "complex",
    "real complex",
    "object",
    "string",
    "nan",
    "inf",
    "huge",
    "tiny",
    "transposed",
    "extra row",
    "empty",
    "1-D",
    "scalar",
    "None",
    "nested list",
)


@st.composite
def spoiled(draw, value: np.ndarray):
    """``(kind, value)``: ``value`` itself (``"valid"``) or a hostile variant of it."""
    if draw(st.integers(0, 2)):
        return "valid", value
    kind = draw(st.sampled_from(_KINDS))
    v = np.array(value, dtype=float)
    index = tuple(draw(st.integers(0, max(s - 1, 0))) for s in v.shape)
    has_entry = v.size > 0
    if kind == "float32":
        return kind, v.astype(np.float32)
    if kind == "int":
        return kind, np.round(v).astype(np.int64)
    if kind == "bool":
        return kind, v != 0
    if kind == "complex":
        c = v.astype(complex)
        if has_entry:
            c[index] += 1j
        return kind, c
    if kind == "real complex":
        return kind, v.astype(complex)
    if kind == "object":
        return kind, v.astype(object)
    if kind == "string":
        return kind, v.astype(str)
    if kind in ("nan", "inf", "huge", "tiny") and has_entry:
        v[index] = {"nan": np.nan, "inf": -np.inf, "huge": 1e308, "tiny": 5e-324}[kind]
        return kind, v
    if kind == "transposed" and v.ndim == 2 and v.shape[0] != v.shape[1]:
        return kind, v.T
    if kind == "extra row" and v.ndim == 2:
        return kind, np.vstack([v, np.ones((1, v.shape[1]))])
    if kind == "empty":
        return kind, np.zeros((0,) * max(v.ndim, 1))
    if kind == "1-D":
        return kind, v.ravel()
    if kind == "scalar":
        return kind, 1.0
    if kind == "None":
        return kind, None
    if kind == "nested list":
        return kind, [[1.0], [2.0, 3.0]]
    return "valid", value


#: Numerically equal variants: the call must give the float64 answer.
SAME_VALUE = {"valid", "float32", "real complex", "object"}

HOSTILE_NUMBERS = st.sampled_from(
    [0.0, -1.0, math.nan, math.inf, -math.inf, 1e308, 5e-324, "1", None, True, 1j, [1.0], np.float32(0.5)]
)


def number(valid, hostile=HOSTILE_NUMBERS):
    """A valid number strategy, or now and then a hostile one."""
    return st.one_of(valid, valid, valid, hostile)


def matrix(rng, rows, cols, scale=1.0):
    return scale * rng.standard_normal((rows, cols))


def stable_matrix(rng, n, margin=0.1):
    """A random ``n × n`` matrix shifted so that its spectral abscissa is ``-margin``."""
    A = rng.standard_normal((n, n))
    if n:
        A -= (np.max(np.linalg.eigvals(A).real) + margin) * np.eye(n)
    return A


@st.composite
def systems(draw, max_n=4, max_io=3):
    """A stable ``(A, B, C, D)`` with possibly empty sizes."""
    n = draw(st.integers(0, max_n))
    m = draw(st.integers(0, max_io))
    p = draw(st.integers(0, max_io))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    margin = draw(st.sampled_from([1e-3, 0.1, 1.0, 100.0]))
    return stable_matrix(rng, n, margin), matrix(rng, n, m), matrix(rng, p, n), matrix(rng, p, m)


def dense_sigma(A, B, C, D, omega):
    """σ_max(G(jω)) by dense complex solves (NumPy only)."""
    return ref_norms.sigma(A, B, C, D, omega)


def sweep(A):
    """Frequencies for a lower bound: 0, a log grid around the poles, the poles, ∞."""
    poles = np.abs(np.linalg.eigvals(A)) if A.size else np.array([1.0])
    low, high = max(poles.min(), 1e-6) / 100, max(poles.max(), 1e-6) * 100
    return np.concatenate([[0.0], np.geomspace(low, high, 300), poles, [np.inf]])


# --------------------------------------------------------------------------------- norms


def as_float(M) -> np.ndarray:
    """An accepted matrix as the float64 values the package reads from it."""
    return np.asarray(M).astype(complex).real.astype(float)


def spoil_system(data, system):
    """``(kind, system)`` with at most one of ``A, B, C, D`` spoiled."""
    which = data.draw(st.integers(0, 3))
    kind, bad = data.draw(spoiled(system[which]))
    return kind, tuple(bad if k == which else M for k, M in enumerate(system))


#: Spoiled inputs the package must accept: the same numbers in another dtype, or other numbers.
ACCEPTED = {"valid", "float32", "real complex", "object", "int", "bool"}


@fuzz(80)
@given(system=systems(), data=st.data())
def test_hinf_norm_is_right_or_a_named_error(system, data):
    kind, sys_ = spoil_system(data, system)
    tol = data.draw(number(st.sampled_from([1e-10, 1e-8, 1e-6])))
    method = data.draw(st.sampled_from(["levelset", "bisection", "levelset", "fast"]))
    result = attempt(sb.hinf_norm, sys_, tol=tol, method=method)
    options_valid = isinstance(tol, float) and 0 < tol < 1 and method != "fast"
    event(f"{'refused' if result is None else 'answered'}: {kind}")
    if result is None:
        assert not (kind in ACCEPTED and options_valid), "a valid call was refused"
        return
    if kind in ("huge", "tiny"):
        return  # extreme entries: test_hinf_norm_scales_exactly_at_extreme_scales
    A, B, C, D = sb.state_space_matrices(sys_)  # as the package reads them
    if 0 in D.shape:
        assert result.value == 0.0  # no input or no output: the empty map
        return
    alpha = np.max(np.linalg.eigvals(A).real, initial=-np.inf)
    if result.stability != "stable":
        # a pole on (marginal) or beyond (unstable) the axis, to within its error bound
        assert result.value == np.inf
        assert alpha > -1e-6 * max(1.0, np.linalg.norm(A)), (result, alpha)
        return
    assert alpha < 0, f"stable, but NumPy finds a pole at Re λ = {alpha}"
    value = result.value
    assert np.isfinite(value), "the norm of a stable system is finite"
    lower = float(np.max(dense_sigma(A, B, C, D, sweep(A)), initial=0.0))
    assert lower <= value * (1 + 1e-6), (lower, value)
    if A.shape[0] <= 4:
        event("checked against the NumPy twin")
        twin = ref_norms.hinf_norm_bisection(A, B, C, D, tol=1e-10)[0]
        assert value == pytest.approx(twin, rel=1e-6, abs=1e-300)
    if kind != "valid":  # the dtype does not matter beyond the values it holds
        assert value == sb.hinf_norm((A, B, C, D), tol=tol, method=method).value


@fuzz(60)
@given(system=systems(max_n=3), exponent=st.integers(-140, 140), which=st.sampled_from("BCD"))
def test_hinf_norm_scales_exactly(system, exponent, which):
    # ‖(A, sB, C, sD)‖∞ = s‖G‖∞ and likewise for C: the scaling of the data must not matter
    A, B, C, D = system
    s = 10.0**exponent
    scaled = (A, B * s, C, D * s) if which in "BD" else (A, B, C * s, D * s)
    base, big = sb.hinf_norm(system).value, sb.hinf_norm(scaled).value
    assert big == pytest.approx(base * s, rel=1e-7, abs=1e-300)


@fuzz(20)
@example(system=(np.array([[-1.0]]), np.array([[1.0]]), np.array([[1.0]]), np.array([[0.0]])), exponent=-155)
@example(system=(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.array([[1.0]])), exponent=200)
@given(system=systems(max_n=3), exponent=st.sampled_from([-300, -250, -200, -155, 155, 200, 250, 300]))
def test_hinf_norm_scales_exactly_at_extreme_scales(system, exponent):
    # issue 16: 1e-155 gave inf, 1e200 gave 0
    A, B, C, D = system
    s = 10.0**exponent
    base = sb.hinf_norm(system).value
    assert sb.hinf_norm((A, B, C * s, D * s)).value == pytest.approx(base * s, rel=1e-7, abs=0)


FREQUENCIES = st.lists(st.sampled_from([0.0, 0.1, 1.0, 7.0, 1e3, 1e12, np.inf, -1.0]), max_size=5)


@fuzz(60)
@given(system=systems(), frequencies=FREQUENCIES, data=st.data())
def test_frequency_response_and_sigma_are_right_or_named(system, frequencies, data):
    A, B, C, D = system
    kind, omega = data.draw(spoiled(np.array(frequencies)))
    response = attempt(sb.frequency_response, system, omega)
    peaks = attempt(sb.sigma, system, omega)
    if kind not in ACCEPTED:
        return  # (a scalar, an empty or extreme vector may be answered: not checked here)
    w = np.atleast_1d(as_float(omega))
    if np.any(w < 0):
        assert response is None and peaks is None
        return
    expected = ref_norms.frequency_response(A, B, C, D, w)
    assert response is not None and peaks is not None
    assert response.shape == (w.size, C.shape[0], B.shape[1])
    scale = 1 + np.abs(expected).max(initial=0)
    np.testing.assert_allclose(response, expected, rtol=1e-8, atol=1e-12 * scale)
    np.testing.assert_allclose(peaks, dense_sigma(A, B, C, D, w), rtol=1e-8, atol=1e-12 * scale)


@fuzz(40)
@given(system=systems(max_n=3), data=st.data())
def test_norm_gradient_has_the_shapes_or_a_named_error(system, data):
    kind, sys_ = spoil_system(data, system)
    peak = data.draw(st.one_of(st.none(), number(st.sampled_from([0.0, 1.0, math.inf]))))
    gradient = attempt(sb.hinf_norm_gradient, sys_, peak_frequency=peak)
    if gradient is not None and kind == "valid":
        for got, M in zip(gradient, system, strict=True):
            assert got.shape == M.shape and np.all(np.isfinite(got))


# ------------------------------------------------------------------- plants and the LFT


@st.composite
def generalized_plants(draw, max_n=3, max_io=2, empty_channels=True):
    n = draw(st.integers(0, max_n))
    nw, nu, nz, ny = (draw(st.integers(1, max_io)) for _ in range(4))
    if empty_channels and draw(st.integers(0, 5)) == 0:
        nw = 0  # refused: every channel must be nonempty
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    d22 = draw(st.booleans())
    return {
        "A": stable_matrix(rng, n, 0.5),
        "B1": matrix(rng, n, nw),
        "B2": matrix(rng, n, nu),
        "C1": matrix(rng, nz, n),
        "C2": matrix(rng, ny, n),
        "D11": matrix(rng, nz, nw, 0.3),
        "D12": matrix(rng, nz, nu),
        "D21": matrix(rng, ny, nw),
        "D22": matrix(rng, ny, nu, 0.2) if d22 else np.zeros((ny, nu)),
    }


def block_response(P, s):
    """The four blocks of ``P`` at the complex frequency ``s``."""
    n = P.n_states
    X = np.linalg.solve(s * np.eye(n) - P.A, np.hstack([P.B1, P.B2])) if n else np.zeros((0, P.nw + P.nu))
    G = np.vstack([P.C1, P.C2]) @ X + np.block([[P.D11, P.D12], [P.D21, P.D22]])
    return G[: P.nz, : P.nw], G[: P.nz, P.nw :], G[P.nz :, : P.nw], G[P.nz :, P.nw :]


@fuzz(60)
@given(matrices=generalized_plants(), data=st.data())
def test_generalized_plant_controller_and_lft(matrices, data):
    name = data.draw(st.sampled_from(sorted(matrices)))
    kind, bad = data.draw(spoiled(matrices[name]))
    P = attempt(sb.GeneralizedPlant.from_matrices, **{**matrices, name: bad})
    if P is None:
        return
    rng = np.random.default_rng(data.draw(st.integers(0, 2**32 - 1)))
    k = data.draw(st.integers(0, 2))
    parts = {"A": stable_matrix(rng, k, 1.0), "B": matrix(rng, k, P.ny), "C": matrix(rng, P.nu, k)}
    parts["D"] = matrix(rng, P.nu, P.ny, 0.3)
    part = data.draw(st.sampled_from("ABCD"))
    kind_k, bad_k = data.draw(spoiled(parts[part]))
    dt = data.draw(number(st.just(0.0)))
    K = attempt(sb.Controller, **{**parts, part: bad_k}, dt=dt)
    if K is None:
        return
    closed = attempt(sb.lft_matrices, P, K)
    event("refused" if closed is None or K.dt else "checked against the transfer function")
    if closed is None or K.dt:
        return
    Acl, Bcl, Ccl, Dcl = closed
    s = 0.37 + 1.3j
    P11, P12, P21, P22 = block_response(P, s)
    Ks = (K.C @ np.linalg.solve(s * np.eye(K.order) - K.A, K.B) if K.order else 0) + K.D
    loop = np.eye(P.ny) - P22 @ Ks
    if np.linalg.cond(loop) > 1e8:
        return
    expected = P11 + P12 @ Ks @ np.linalg.solve(loop, P21)
    m = Acl.shape[0]
    got = (Ccl @ np.linalg.solve(s * np.eye(m) - Acl, Bcl) if m else 0) + Dcl
    np.testing.assert_allclose(got, expected, rtol=1e-6, atol=1e-8 * (1 + np.abs(expected).max(initial=0)))


# ---------------------------------------------------------------------- loads and noise


@pytest.fixture(scope="module")
def fe():
    return sb.Beam.paper().assemble()


@fuzz(60)
@given(data=st.data())
def test_load_and_noise_objects(data):
    nt = data.draw(st.integers(0, 4))
    t = np.cumsum(np.ones(nt)) - 1.0
    kind_t, t_ = data.draw(spoiled(t))
    kind_f, forces = data.draw(spoiled(np.ones((nt, 2))))
    speed = data.draw(st.one_of(st.none(), st.just(np.ones(nt)), st.just(np.ones(nt) + 1j)))
    load = attempt(sb.Load, t=t_, forces=forces, speed=speed)
    if load is not None:
        at = data.draw(number(st.floats(0, 10)))
        forces_at = attempt(load.at, at)
        if forces_at is not None:
            assert forces_at.shape == (load.n_dof,)
    relative, absolute = (data.draw(number(st.floats(0, 1))) for _ in range(2))
    seed = data.draw(st.one_of(st.integers(-5, 2**64 + 5), HOSTILE_NUMBERS, st.just(np.int64(7))))
    noise = attempt(sb.Noise, relative=relative, absolute=absolute, seed=seed)
    if noise is not None:
        count = data.draw(st.one_of(st.integers(-2, 50), HOSTILE_NUMBERS))
        draws = attempt(noise.draws, count)
        if draws is not None:
            assert draws.shape == (count,) and np.all(np.abs(draws) <= 1)
            np.testing.assert_array_equal(draws, ref_sim.uniform_stream(noise.seed, count))
        kind_y, y = data.draw(spoiled(np.ones((3, 2))))
        noisy = attempt(noise.apply, y)
        if noisy is not None:
            assert noisy.shape == np.shape(y) and np.all(np.isfinite(noisy))


LOAD_FUNCTIONS = {
    "step": (loads.step, {"amplitude": 1.0, "duration": 0.01, "start": 0.0}),
    "sine": (loads.sine, {"amplitude": 1.0, "frequency": 100.0, "duration": 0.01, "dt": 1e-4, "phase": 0.0}),
    "impulse": (loads.impulse, {"impulse": 1e-3, "duration": 0.01, "start": 0.0, "width": 1e-3}),
    "wind": (
        loads.wind,
        {
            "mean_speed": 10.0,
            "turbulence_intensity": 0.2,
            "duration": 0.02,
            "dt": 1e-3,
            "seed": 0,
            "height": 10.0,
        },
    ),
}


@fuzz(60)
@given(which=st.sampled_from(sorted(LOAD_FUNCTIONS)), data=st.data())
def test_load_builders(fe, which, data):
    function, valid = LOAD_FUNCTIONS[which]
    arguments = dict(valid)
    for key in data.draw(st.lists(st.sampled_from(sorted(valid)), max_size=2, unique=True)):
        arguments[key] = data.draw(
            st.one_of(HOSTILE_NUMBERS, st.sampled_from([v * valid[key] for v in (1e-300, 10.0, 1e300)]))
        )
    distribution = data.draw(
        st.sampled_from([None, "tip", "uniform", "linear", "parabolic", [1.0] * 4, [1.0, 2.0], [1e308] * 4])
    )
    load = attempt(function, fe, **arguments, distribution=distribution)
    if load is not None:
        assert load.n_dof == fe.n_dof and np.all(np.isfinite(load.forces)) and load.t[0] == 0.0


@fuzz(40)
@given(
    frequency=st.one_of(st.lists(st.floats(0, 1e6), max_size=4), HOSTILE_NUMBERS),
    mean_speed=number(st.floats(0.1, 50)),
    intensity=number(st.floats(0, 1)),
    spectrum=st.sampled_from(["kaimal", "von_karman", "dryden"]),
)
def test_wind_spectrum(frequency, mean_speed, intensity, spectrum):
    values = attempt(loads.wind_spectrum, frequency, mean_speed, intensity, spectrum)
    if values is not None:
        assert np.all(np.isfinite(values)) and np.all(values >= 0)


_ENCODINGS = ("utf-8", "utf-8-sig", "utf-16", "utf-32", "cp1252", "latin-1")


@fuzz(80)
@given(
    times=st.lists(st.integers(0, 10**6), min_size=2, max_size=6, unique=True),
    speeds=st.lists(st.floats(-60, 60, allow_nan=False).map(lambda v: round(v, 3)), min_size=6, max_size=6),
    separator=st.sampled_from([";", "\t", ",", " ", ", ", "  "]),
    decimal_comma=st.booleans(),
    header=st.sampled_from([None, "time,speed", "Zeit;Wind (m/s)", "t [s]\tV [km/h] °", "# comment"]),
    newline=st.sampled_from(["\n", "\r\n", "\r"]),
    encoding=st.sampled_from(_ENCODINGS),
    quoted=st.booleans(),
)
def test_csv_records_read_back_exactly(
    fe, tmp_path_factory, times, speeds, separator, decimal_comma, header, newline, encoding, quoted
):
    """What a spreadsheet or a logger writes reads back as the numbers written."""
    times = sorted(t / 1000 for t in times)
    comma_decimals = decimal_comma and separator.strip() != ","
    lines = [] if header is None else [header]
    for t, v in zip(times, speeds, strict=False):
        fields = [repr(t), repr(v)]
        if comma_decimals:
            fields = [f.replace(".", ",") for f in fields]
        if quoted and separator.strip():
            fields = [f'"{f}"' for f in fields]
        lines.append(separator.join(fields))
    text = newline.join(lines) + newline
    path = tmp_path_factory.mktemp("csv") / "record.csv"
    path.write_bytes(text.encode(encoding))
    load = attempt(loads.from_csv, fe, path)
    assert load is not None, text
    np.testing.assert_allclose(load.t, np.array(times) - times[0], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(load.speed, speeds[: len(times)])


@fuzz(40)
@given(
    data=st.one_of(st.binary(max_size=60), st.text(alphabet='0123456789.,;\t -\r\n#"e', max_size=60)),
    encoding=st.sampled_from(["utf-8", "utf-16", "utf-32"]),
    speed_column=st.integers(0, 3),
)
def test_csv_reader_survives_any_bytes(fe, tmp_path_factory, data, encoding, speed_column):
    if isinstance(data, str):
        data = data.encode(encoding)
    path = tmp_path_factory.mktemp("bytes") / "any.csv"
    path.write_bytes(data)
    load = attempt(loads.from_csv, fe, path, speed_column=speed_column)
    if load is not None:
        assert np.all(np.diff(load.t) > 0) and np.all(np.isfinite(load.forces))


# ----------------------------------------------------------------- beams and their plant

BEAM = sb.Beam.paper()


@fuzz(40)
@given(data=st.data())
def test_beam_assembly_and_plant(data):
    changes = {}
    for name in data.draw(st.lists(st.sampled_from(sb.Beam.numeric_fields()), max_size=2, unique=True)):
        changes[name] = data.draw(
            st.one_of(
                HOSTILE_NUMBERS,
                st.sampled_from([0.5, 2.0, 1e-6, 1e6]).map(lambda f, name=name: f * getattr(BEAM, name)),
            )
        )
    changes["n_elements"] = data.draw(st.one_of(st.integers(1, 6), st.sampled_from([0, -1, 2.5, "4", True])))
    changes["patches"] = data.draw(st.sampled_from([None, (), (0,), (0, 0), (9,), (-1,), "0", 3, (0.5,)]))
    changes["damping"] = data.draw(
        st.one_of(number(st.floats(0, 0.5)), st.just(sb.RayleighDamping(1.0, 1e-6)))
    )
    beam = attempt(sb.Beam, **changes)
    if beam is None:
        return
    fe = attempt(beam.assemble)
    if fe is None:
        return
    frequencies = fe.natural_frequencies()
    assert np.all(np.isfinite(frequencies)) and np.all(np.diff(frequencies) >= 0) and frequencies[0] > 0
    plant = attempt(fe.plant)
    if plant is not None:
        assert plant.n_states == 2 * fe.n_dof and plant.nu == fe.n_actuators
        if plant.nu:
            P = attempt(sb.generalized_plant, plant)
            assert P is None or (P.nu == plant.nu and P.ny == plant.ny)


def test_a_huge_element_count_is_refused():
    attempt(sb.Beam, n_elements=2**63 - 1)  # found by test_config_files_are_refused_by_key…


# -------------------------------------------------------------------------- simulation


@st.composite
def small_loops(draw):
    """A small stable plant, a stable controller (or static gain) and a load."""
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    n, m, q, p = (
        draw(st.integers(1, 4)),
        draw(st.integers(1, 2)),
        draw(st.integers(1, 2)),
        draw(st.integers(1, 2)),
    )
    plant = sb.Plant(stable_matrix(rng, n, 1.0), matrix(rng, n, m), matrix(rng, n, q), matrix(rng, p, n))
    k = draw(st.integers(0, 2))
    controller = sb.Controller(
        stable_matrix(rng, k, 1.0), matrix(rng, k, p), matrix(rng, m, k), matrix(rng, m, p, 0.1)
    )
    samples = draw(st.integers(2, 6))
    load = sb.Load(t=np.linspace(0.0, 3.0, samples), forces=matrix(rng, samples, q))
    return plant, controller, load


@fuzz(50)
@given(loop=small_loops(), data=st.data())
def test_simulate_matches_the_twin_or_refuses_by_name(loop, data):
    plant, controller, load = loop
    nan_x0 = np.full(plant.n_states, np.nan)
    hostile = {  # at most one argument is spoiled, so that most runs are checked
        "dt": HOSTILE_NUMBERS,
        "t_final": HOSTILE_NUMBERS,
        "v_max": st.sampled_from([[1.0] * (plant.nu + 1), -1.0, "big", math.nan, [[1.0]]]),
        "method": st.sampled_from(["euler", None, 4]),
        "decimate": st.sampled_from([0, 2.0, -1, "2", True]),
        "noise": st.sampled_from(["noise", 0.01, sb.Noise]),
        "x0": st.sampled_from([nan_x0, [0.0] * (plant.n_states + 1), "0", 1j * np.ones(plant.n_states)]),
        "controller": st.sampled_from(["nan gain", "wrong shape", "string", "complex gain"]),
        "load": st.sampled_from(["short", "wrong channels", "not a load"]),
    }
    spoil = data.draw(st.sampled_from([None, None, *hostile]))
    arguments = {
        "dt": data.draw(st.sampled_from([0.01, 0.05, 0.1])),
        "t_final": data.draw(st.sampled_from([0.05, 0.3, 1.0, 2.5])),
        "v_max": data.draw(st.sampled_from([None, 500.0, 0.5, [1.0] * plant.nu, np.inf])),
        "method": data.draw(st.sampled_from(["zoh", "zoh", "rk4"])),
        "decimate": data.draw(st.sampled_from([1, 1, 2, 3, np.int64(2)])),
        "noise": data.draw(st.sampled_from([None, sb.Noise.paper(seed=3)])),
        "x0": data.draw(st.sampled_from([None, np.ones(plant.n_states)])),
        "controller": data.draw(st.sampled_from(["controller", "gain", "tuple", None])),
        "load": "load",
    }
    if spoil is not None:
        arguments[spoil] = data.draw(hostile[spoil])
    dt, t_final = arguments["dt"], arguments["t_final"]
    # huge step counts and extreme steps: test_huge_sizes_do_not_kill_the_process and the
    # test_simulate_at_*_steps tests
    reals = [float(v) for v in (t_final, dt) if isinstance(v, int | float) and not isinstance(v, bool)]
    if len(reals) == 2 and reals[0] > 0 and reals[1] > 0:
        assume(reals[0] / reals[1] <= 1e4 and 1e-12 <= reals[1] <= 1e6)
    K = {
        "controller": controller,
        "gain": controller.D,
        "tuple": (controller.A, controller.B, controller.C, controller.D),
        None: None,
        "nan gain": np.full_like(controller.D, np.nan),
        "wrong shape": np.ones((plant.nu + 1, plant.ny)),
        "string": "K",
        "complex gain": controller.D + 1j,
    }[arguments.pop("controller")]
    forces = load.forces
    given_load = {
        "load": load,
        "short": sb.Load(t=[0.0, 0.01], forces=forces[:2]),
        "wrong channels": sb.Load(t=load.t, forces=np.hstack([forces, forces])),
        "not a load": forces,
    }[arguments.pop("load")]
    options = ("v_max", "method", "decimate", "noise", "x0")
    run = attempt(
        sb.simulate,
        plant,
        K,
        given_load,
        t_final,
        dt,
        **{k: arguments[k] for k in options},
        numerical=("the closed loop diverged",),
    )
    v_max, method, decimate, noise, x0 = (arguments[k] for k in options)
    event("refused" if run is None else "checked against the NumPy twin")
    if run is None:
        return
    steps = max(1, math.ceil(float(t_final) / float(dt) - 1e-9))
    if load.duration < (steps - 1) * float(dt) - 1e-12:
        pytest.fail("simulate ran past the end of its load")
    Kc = sb.as_controller(K) if K is not None else sb.Controller.static(np.zeros((plant.nu, plant.ny)))
    limits = np.broadcast_to(np.inf if v_max is None else np.asarray(v_max, dtype=float), (plant.nu,))
    twin = ref_sim.simulate(
        plant.A, plant.B, plant.G, plant.C, Kc.A, Kc.B, Kc.C, Kc.D, load.t, load.forces, steps, float(dt),
        limits, method=method, noise=None if noise is None else (noise.relative, noise.absolute, noise.seed),
        x0=x0,
    )  # fmt: skip
    keep = slice(None, None, int(decimate))
    for got, want in ((run.y, twin["y"][keep]), (run.voltage, twin["u"][keep])):
        scale = 1.0 + np.abs(want).max(initial=0)
        np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-7 * scale)


_DECAY = sb.Plant([[-1.0]], [[0.0]], [[1.0]], [[1.0]])  # ẋ = −x + d, y = x


def test_simulate_at_extreme_steps_is_right():
    # x₁ = ∫₀^dt e^{−s} ds · d = (1 − e^{−dt}) d = d for dt ≫ 1; the run gives y₁ = 0
    run = sb.simulate(_DECAY, None, sb.Load(t=[0.0], forces=[[1.0]]), 0.05, 1e100, v_max=None)
    assert run.y[1, 0] == pytest.approx(1.0)


def test_simulate_at_subnormal_steps_names_dt():
    load = sb.Load(t=[0.0], forces=[[1.0]])
    result = attempt(sb.simulate, _DECAY, None, load, 1e-320, 1e-320, v_max=None)
    assert result is None or result.y[1, 0] == pytest.approx(1e-320, rel=1e-3)


# ------------------------------------------------------------------------------ designs


@fuzz(30)
@given(matrices=generalized_plants(max_n=2, empty_channels=False), data=st.data())
def test_hinfsyn_is_certified_or_refused(matrices, data):
    P = sb.GeneralizedPlant.from_matrices(**matrices)
    gamma = data.draw(st.one_of(st.none(), st.none(), HOSTILE_NUMBERS, st.sampled_from([10.0, 1e3])))
    tol = data.draw(number(st.sampled_from([1e-4, 1e-3])))
    design = attempt(sb.hinfsyn, P, gamma=gamma, tol=tol, numerical=("hinfsyn",))
    event("refused" if design is None else "certified")
    if design is not None:
        certify(P, design)


@fuzz(12)
@given(matrices=generalized_plants(max_n=2, max_io=1, empty_channels=False), data=st.data())
def test_hifoo_is_certified_or_refused(matrices, data):
    P = sb.GeneralizedPlant.from_matrices(**matrices)
    order = data.draw(st.one_of(st.integers(0, 1), st.sampled_from([-1, 1.5, "1"])))
    design = attempt(sb.hifoo, P, order=order, seed=0, starts=1, max_time=0.3, numerical=("hifoo",))
    event("refused" if design is None else "certified")
    if design is not None:
        assert design.order == order == design.controller.order
        certify(P, design)


def certify(P, design):
    """The design's closed-loop norm, recomputed here: stable and at most γ(1 + 1e-3)."""
    A, B, C, D = sb.lft_matrices(P, design.controller)
    assert A.shape[0] == 0 or np.max(np.linalg.eigvals(A).real) < 0
    norm = ref_norms.hinf_norm_bisection(A, B, C, D, tol=1e-9)[0]
    assert norm == pytest.approx(design.closed_loop_norm, rel=1e-6, abs=1e-12)
    assert norm <= design.gamma * (1 + 1e-3) + 1e-12


@fuzz(40)
@given(system=systems(max_n=5, max_io=2), data=st.data())
def test_reduce_keeps_its_error_bound(system, data):
    A, B, C, D = system
    order = data.draw(st.one_of(st.integers(0, A.shape[0] + 1), HOSTILE_NUMBERS))
    K = sb.Controller(A, B, C, D)
    reduced = attempt(sb.reduce, K, order)
    if reduced is None:
        return
    hsv = sb.hankel_singular_values(K)
    # a reduction drops the states of zero Hankel singular value (asking for every state keeps all)
    assert reduced.order == (order if order == K.order else min(order, int(np.sum(hsv > 0))))
    difference = (
        scipy.linalg.block_diag(A, reduced.A),
        np.vstack([B, reduced.B]),
        np.hstack([C, -reduced.C]),
        D - reduced.D,
    )
    error = ref_norms.hinf_norm_bisection(*difference, tol=1e-9)[0]
    assert error <= 2 * hsv[order:].sum() * (1 + 1e-6) + 1e-9 * (1 + hsv.max(initial=0))


@fuzz(40)
@given(system=systems(max_n=3, max_io=2), data=st.data())
def test_lqr_and_reduced_order_observer(system, data):
    A, B, C, _ = system
    rng = np.random.default_rng(data.draw(st.integers(0, 2**32 - 1)))
    A = A + data.draw(st.sampled_from([0.0, 0.0, 2.0])) * np.eye(A.shape[0])  # unstable at times
    plant = attempt(sb.Plant, A, B, np.zeros((A.shape[0], 1)), C)
    if plant is None:
        return
    n, m = B.shape
    M = rng.standard_normal((n, n))
    Q = data.draw(st.sampled_from([None, "psd", "indefinite", "nan", "shape"]))
    Q = {
        None: None,
        "psd": M @ M.T,
        "indefinite": M + M.T - 10 * np.eye(n),
        "nan": np.full((n, n), np.nan),
    }.get(Q, np.eye(n + 1))
    R = data.draw(st.sampled_from([None, "eye", "zero", "complex"]))
    R = {None: None, "eye": np.eye(m), "zero": np.zeros((m, m))}.get(R, np.eye(m) * (1 + 1j))
    design = attempt(sb.lqr_design, plant, Q, R, numerical=("LQR", "LQR Riccati equation"))
    if design is not None:
        assert np.all(np.linalg.eigvals(A - B @ design.gain).real < 0)
    observer = attempt(sb.reduced_order_observer, plant, numerical=("reduced_order_observer",))
    if observer is not None:
        assert observer.order == n - C.shape[0]
        assert observer.placement_error <= 1e-6


# ---------------------------------------------------------------------------- config

_SECTIONS = load_config()
_VALUES = st.one_of(
    st.integers(-3, 12),  # (no beam.n_elements between 13 and 1000: valid, but slow to assemble)
    st.sampled_from([5000, 1001, 2**63 - 1, -(2**63)]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, 1e-5, 1e-3, 0.01, 0.05, 0.5, 1e4, 1e300, -1.0, math.nan, math.inf]),
    st.booleans(),
    st.sampled_from(["zoh", "rk4", "kaimal", "von_karman", "big", ""]),
    st.lists(st.integers(0, 3), max_size=2),
)


def near(default):
    """Values of the default's type around it (valid more often than not)."""
    if isinstance(default, bool) or not isinstance(default, int | float):
        return st.just(default)  # strings, lists, tables: the default itself
    if isinstance(default, int):
        return st.sampled_from([default, default + 1, max(default - 1, 0), 2 * default])
    return st.sampled_from([default, 2 * default, 0.5 * default, 10 * default])


def toml_value(value) -> str:
    """``value`` written as TOML."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float) and not math.isfinite(value):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")
    if isinstance(value, list):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {toml_value(v)}" for k, v in value.items()) + "}"
    return json.dumps(value) if isinstance(value, str) else repr(value)


@fuzz(50)
@given(data=st.data())
def test_config_files_are_refused_by_key_before_any_work(tmp_path_factory, data):
    sections = {}
    for section in data.draw(st.lists(st.sampled_from([*_SECTIONS, "extra"]), max_size=3, unique=True)):
        keys = [*_SECTIONS.get(section, {}), "unknown"]
        sections[section] = {
            key: data.draw(st.one_of(_VALUES, near(_SECTIONS.get(section, {}).get(key, 1))))
            for key in data.draw(st.lists(st.sampled_from(keys), min_size=1, max_size=3, unique=True))
        }
    text = "".join(
        f"[{section}]\n" + "".join(f"{key} = {toml_value(v)}\n" for key, v in values.items())
        for section, values in sections.items()
    )
    path = tmp_path_factory.mktemp("config") / "run.toml"
    path.write_text(text, encoding="utf-8")
    config = attempt(load_config, path, quick=True, extra=("config",))
    event("refused by load_config" if config is None else "loaded")
    if config is None:
        return
    for section, values in sections.items():
        for key, value in values.items():
            got = config[section][key]
            assert got == value or got == float(value) or (isinstance(value, float) and math.isnan(got))
    # the pipeline refuses what the file check let through before any design, naming the key
    attempt(prepare, config, Stages(total=2, stream=io.StringIO()), extra=("config",))


# -------------------------------------------------------------- sizes that kill processes

#: Each case runs in a forked child of one subprocess (forked right after the import, before
#: any thread starts), with a 4 GB address-space limit: an allocation the machine cannot make
#: fails at once instead of swapping. ``(expected, code, names)``: ``"refused"`` is an
#: InputError naming one of ``names``; ``"ok"`` a return; ``"exit 2"`` the CLI's input error.
HUGE_CASES = {
    "sine record of 1e10 samples": (
        "refused",
        "sb.loads.sine(fe, frequency=1.0, duration=1e5, dt=1e-5)",
        ("duration",),
    ),
    "wind record of 1e10 samples": ("refused", "sb.loads.wind(fe, duration=1e5, dt=1e-5)", ("duration",)),
    "step load of 1e300 s": ("ok", "sb.loads.step(fe, duration=1e300)", ()),
    "pipeline at t_final = 1e4": ("exit 2", "cli.main(['simulate', '--config', huge_config])", ()),
    "kept samples of 3.2e11 bytes": (
        "refused",
        "sb.simulate(pl, None, sb.loads.step(fe, duration=1e5), t_final=1e5, dt=1e-5)",
        ("t_final", "dt", "decimate"),
    ),
    "noise draws of 8e12 bytes": ("refused", "sb.Noise().draws(10**12)", ("count",)),
    "2**62 noise draws": ("refused", "sb.Noise().draws(2**62)", ("count",)),
    "1e19 simulation steps": (
        "refused",
        "sb.simulate(pl, None, sb.loads.step(fe, duration=1e9), 1e9, 1e-10)",
        ("t_final", "dt", "decimate"),
    ),
    "1e20 simulation steps": (
        "refused",
        "sb.simulate(pl, None, sb.loads.step(fe, duration=1e10), 1e10, 1e-10)",
        ("t_final", "dt", "decimate"),
    ),
    # A decimation beyond the run keeps the first sample (test_sim covers its contents).
    "decimate = 10**30": (
        "ok",
        "sb.simulate(pl, None, sb.loads.step(fe), 0.01, 1e-4, decimate=10**30)",
        (),
    ),
    "beam of 2**40 elements": (
        "refused",
        "sb.Beam(n_elements=2**40, patches=()).assemble()",
        ("n_elements",),
    ),
}

_CHILD = textwrap.dedent(
    """
    import json, os, resource, signal, sys
    import smartbeam_rs as sb
    from smartbeam_rs import cli

    huge_config = sys.argv[2]
    verdicts = {}
    for name, code in json.loads(sys.argv[1]).items():
        read, write = os.pipe()
        pid = os.fork()
        if pid == 0:
            os.close(read)
            resource.setrlimit(resource.RLIMIT_AS, (4 << 30, 4 << 30))
            signal.alarm(120)
            try:
                fe = sb.Beam.paper().assemble()
                pl = fe.plant()
                result = eval(code)
                verdict = f"exit {result}" if isinstance(result, int) else "ok"
            except (sb.InputError, sb.NumericalError) as exc:
                verdict = "refused: " + str(exc)
            except BaseException as exc:
                verdict = f"raised {type(exc).__name__}: {exc}"
            os.write(write, verdict.encode())
            os._exit(0)
        os.close(write)
        with os.fdopen(read, "rb") as pipe:
            verdict = pipe.read().decode()
        _, status = os.waitpid(pid, 0)
        if not os.WIFEXITED(status) or os.WEXITSTATUS(status):
            verdict = f"died (wait status {status}) after: {verdict!r}"
        verdicts[name] = verdict
    print(json.dumps(verdicts))
    """
)


@pytest.fixture(scope="module")
def huge_verdicts(tmp_path_factory):
    config = tmp_path_factory.mktemp("huge") / "huge.toml"
    config.write_text("[simulation]\nt_final = 1e4\n")
    single_threaded = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "RAYON_NUM_THREADS": "1"}
    codes = {name: code for name, (_, code, _) in HUGE_CASES.items()}
    done = subprocess.run(
        [sys.executable, "-c", _CHILD, json.dumps(codes), str(config)],
        capture_output=True,
        text=True,
        timeout=900,
        env={**os.environ, **single_threaded},
    )
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("case", HUGE_CASES)
def test_huge_sizes_do_not_kill_the_process(huge_verdicts, case):
    expected, _, names = HUGE_CASES[case]
    verdict = huge_verdicts[case]
    if expected == "refused":
        assert verdict.startswith("refused: "), verdict
        assert named(verdict.removeprefix("refused: "), set(names)), verdict
    else:
        assert verdict == expected, verdict
