"""Discrete controllers: discretize against python-control, matched pole-zero maps, C export
compiled and run, MATLAB/JSON export."""

from __future__ import annotations

import math
import os
import shutil
import subprocess

import control
import numpy as np
import pytest
import scipy.io

import smartbeam_rs as sb
from smartbeam_rs.codegen import realisation


def random_controller(seed, n=5, ny=3, nu=2, unstable=False):
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n))
    shift = np.max(np.linalg.eigvals(A).real) + (-0.5 if unstable else 1.0)
    A -= shift * np.eye(n)
    return sb.Controller(A * 300, rng.standard_normal((n, ny)) * 300, rng.standard_normal((nu, n)),
                         rng.standard_normal((nu, ny)), name=f"random {seed}")  # fmt: skip


def relative_error(ours: sb.Controller, theirs) -> float:
    return max(
        float(np.max(np.abs(getattr(ours, k) - getattr(theirs, k)), initial=0.0))
        / max(1.0, float(np.max(np.abs(getattr(theirs, k)), initial=0.0)))
        for k in "ABCD"
    )


@pytest.fixture(scope="module")
def paper_designs():
    P = sb.generalized_plant(sb.Beam.paper().assemble().plant())
    return {"full": sb.hinfsyn(P).controller, "order 2": sb.hifoo(P, order=2, seed=0, starts=1).controller}


@pytest.mark.parametrize("method, prewarp", [("zoh", None), ("tustin", None), ("tustin", 900.0)])
@pytest.mark.parametrize("seed", range(6))
def test_discretize_equals_python_control(seed, method, prewarp):
    K = random_controller(seed, unstable=seed % 3 == 0)
    fs = 2000.0
    Kd = sb.discretize(K, fs, method, prewarp)
    reference = control.sample_system(K.to_control(), 1 / fs, method=method, prewarp_frequency=prewarp)
    assert Kd.dt == 1 / fs and isinstance(Kd, sb.Controller)
    assert relative_error(Kd, reference) <= 1e-12


@pytest.mark.parametrize("method, prewarp", [("zoh", None), ("tustin", None), ("tustin", 2 * math.pi * 162)])
@pytest.mark.parametrize("design", ["full", "order 2"])
def test_discretize_paper_designs_equals_python_control(paper_designs, design, method, prewarp):
    K = paper_designs[design]
    Kd = sb.discretize(K, 20_000.0, method, prewarp)
    reference = control.sample_system(K.to_control(), 1 / 20_000.0, method=method, prewarp_frequency=prewarp)
    assert relative_error(Kd, reference) <= 1e-12


def frequency_response(K: sb.Controller, z: complex) -> np.ndarray:
    return K.C @ np.linalg.solve(z * np.eye(K.order) - K.A, K.B) + K.D


def test_tustin_prewarp_is_exact_at_its_frequency():
    K = random_controller(3, n=4, ny=1, nu=1)
    w, T = 700.0, 1 / 1500.0
    Kd = sb.discretize(K, 1 / T, "tustin", prewarp=w)
    continuous = K.C @ np.linalg.solve(1j * w * np.eye(K.order) - K.A, K.B) + K.D
    np.testing.assert_allclose(frequency_response(Kd, np.exp(1j * w * T)), continuous, rtol=1e-11)
    plain = sb.discretize(K, 1 / T, "tustin")
    assert (
        np.abs(frequency_response(plain, np.exp(1j * w * T)) - continuous).max()
        > 1e-3 * np.abs(continuous).max()
    )


@pytest.mark.parametrize("nu, ny", [(1, 1), (2, 3), (3, 2)])
def test_matched_maps_poles_and_zeros_and_keeps_the_dc_gain(nu, ny):
    K = random_controller(7, n=3, ny=ny, nu=nu)
    T = 1 / 3000.0
    Kd = sb.discretize(K, 1 / T, "matched")
    assert Kd.order == K.order * min(nu, ny)
    # the discrete poles are e^{pT} of the continuous ones (each repeated per channel group)
    expected = np.sort_complex(np.tile(np.exp(np.linalg.eigvals(K.A) * T), min(nu, ny)))
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(Kd.A)), expected, rtol=1e-9)
    dc = K.C @ np.linalg.solve(-K.A, K.B) + K.D
    np.testing.assert_allclose(frequency_response(Kd, 1.0), dc, rtol=1e-9, atol=1e-12)
    # entry by entry it is the SISO matched map: zeros e^{zT}, infinite zeros at z = -1
    for i in range(nu):
        for j in range(ny):
            siso = sb.Controller(K.A, K.B[:, [j]], K.C[[i]], K.D[[i]][:, [j]])
            Ks = sb.discretize(siso, 1 / T, "matched")
            z = np.exp(1j * 400.0 * T)
            assert frequency_response(Kd, z)[i, j] == pytest.approx(frequency_response(Ks, z)[0, 0], rel=1e-9)


def test_matched_siso_agrees_with_python_control_where_it_is_accurate():
    # python-control maps no zeros to z = -1 and matches the DC gain through its transfer
    # function; for a biproper channel (no zeros at infinity) the two agree to its accuracy
    K = sb.Controller([[-50.0, 10.0], [-10.0, -50.0]], [[1.0], [0.5]], [[1.0, 2.0]], [[0.3]])
    T = 1e-3
    ours = sb.discretize(K, 1 / T, "matched")
    theirs = control.sample_system(control.ss2tf(K.to_control()), T, method="matched")
    for w in (1.0, 30.0, 300.0, 2000.0):
        z = np.exp(1j * w * T)
        assert frequency_response(ours, z)[0, 0] == pytest.approx(complex(theirs(z)), rel=1e-6)


def test_discretize_errors_name_the_argument():
    K = random_controller(1)
    with pytest.raises(sb.InputError, match="^method"):
        sb.discretize(K, 1000.0, "euler")
    with pytest.raises(sb.InputError, match="^fs"):
        sb.discretize(K, -1.0)
    with pytest.raises(sb.InputError, match="^prewarp: .*Nyquist"):
        sb.discretize(K, 1000.0, "tustin", prewarp=4000.0)
    with pytest.raises(sb.InputError, match="^prewarp: applies"):
        sb.discretize(K, 1000.0, "zoh", prewarp=10.0)
    with pytest.raises(sb.InputError, match="^controller: is already discrete"):
        sb.discretize(sb.discretize(K, 1000.0), 1000.0)
    with pytest.raises(sb.InputError, match="^method: 'matched' is offered up to order"):
        sb.discretize(random_controller(2, n=20), 1000.0, "matched")


def test_static_gains_and_continuous_controllers_have_the_right_dt():
    K = sb.Controller.static(np.eye(2))
    assert K.dt == 0 and not K.is_discrete
    Kd = sb.discretize(K, 100.0, "zoh")
    assert Kd.dt == 0.01 and Kd.is_discrete and Kd.order == 0
    assert Kd.to_control().dt == 0.01
    assert sb.Controller.from_control(Kd.to_control()).dt == 0.01


# ------------------------------------------------------------------------------- C export


def compiler():
    cc = shutil.which(os.environ.get("CC", "cc")) or shutil.which("gcc") or shutil.which("clang")
    if cc is None:
        pytest.skip("no C compiler on this machine (set CC): the exported C cannot be compiled")
    return cc


def run_exported(tmp_path, K, measurements, precision, v_max):
    sb.export_c(K, name="beam_ctrl", folder=tmp_path, precision=precision, v_max=v_max)
    exe = tmp_path / "driver"
    flags = ["-std=c99", "-O2", "-Wall", "-Wextra", "-pedantic", "-Werror"]
    sources = [str(tmp_path / "beam_ctrl.c"), str(tmp_path / "beam_ctrl_driver.c")]
    subprocess.run([compiler(), *flags, "-o", str(exe), *sources, "-lm"], check=True, capture_output=True)
    text = "\n".join(" ".join(f"{v:.17g}" for v in row) for row in measurements)
    out = subprocess.run([str(exe)], input=text, capture_output=True, text=True, check=True).stdout
    return np.array([[float(v) for v in line.split()] for line in out.splitlines()])


def reference_outputs(K: sb.Controller, measurements, v_max):
    """``u_k = sat(C x_k + D y_k)``, ``x_{k+1} = A x_k + B y_k`` in the controller's own realisation."""
    x = np.zeros(K.order)
    out = np.empty((len(measurements), K.nu))
    for k, y in enumerate(measurements):
        out[k] = np.clip(K.C @ x + K.D @ y, -v_max, v_max)
        x = K.A @ x + K.B @ y
    return out


@pytest.fixture(scope="module")
def measurements():
    """10⁵ samples of four displacement sensors: a resonant response plus noise (m)."""
    rng = np.random.default_rng(1)
    t = np.arange(100_000) / 5000.0
    shape = np.array([0.2, 0.5, 0.8, 1.0])
    return 1e-6 * (np.sin(2 * np.pi * 162 * t)[:, None] * shape + 0.1 * rng.uniform(-1, 1, (t.size, 4)))


@pytest.mark.parametrize("precision, tol", [("double", 1e-12), ("float", 1e-5)])
@pytest.mark.parametrize("design", ["full", "order 2"])
def test_exported_c_matches_the_controller(tmp_path, paper_designs, measurements, design, precision, tol):
    Kd = sb.discretize(paper_designs[design], 5000.0, "tustin")
    expected = reference_outputs(Kd, measurements, 500.0)
    got = run_exported(tmp_path, Kd, measurements, precision, 500.0)
    assert got.shape == expected.shape
    assert np.max(np.abs(got - expected)) <= tol * np.max(np.abs(expected))


def test_exported_c_saturates_and_handles_static_gains(tmp_path):
    K = sb.Controller.static([[2e3, -1e3]], dt=1e-3)
    y = np.array([[0.1, 0.0], [0.0, 0.1], [1.0, 0.0], [-1.0, 0.0]])
    got = run_exported(tmp_path, K, y, "double", 500.0)
    np.testing.assert_array_equal(got[:, 0], [200.0, -100.0, 500.0, -500.0])


def test_modal_realisation_is_block_diagonal_and_equivalent(paper_designs):
    Kd = sb.discretize(paper_designs["full"], 5000.0, "tustin")
    r = realisation(Kd)
    assert r.form == "modal" and all(size in (1, 2) for _, size in r.blocks)
    mask = np.zeros_like(r.A, dtype=bool)
    for start, size in r.blocks:
        mask[start : start + size, start : start + size] = True
    assert not np.any(r.A[~mask])
    for z in np.exp(1j * np.array([0.01, 0.3, 1.0, 3.0])):
        same = sb.Controller(r.A, r.B, r.C, r.D)
        np.testing.assert_allclose(
            frequency_response(same, z), frequency_response(Kd, z), rtol=1e-9, atol=1e-6
        )


def test_export_errors_name_the_argument(tmp_path):
    K = random_controller(4)
    with pytest.raises(sb.InputError, match="^controller: must be discrete"):
        sb.export_c(K, folder=tmp_path)
    Kd = sb.discretize(K, 1000.0)
    for bad in ("1abc", "int", "has space", ""):
        with pytest.raises(sb.InputError, match="^name"):
            sb.export_c(Kd, name=bad, folder=tmp_path)
    with pytest.raises(sb.InputError, match="^precision"):
        sb.export_c(Kd, folder=tmp_path, precision="half")
    with pytest.raises(sb.InputError, match="^folder"):
        sb.export_c(Kd, folder=tmp_path / "missing")
    with pytest.raises(sb.InputError, match="^v_max"):
        sb.export_c(Kd, folder=tmp_path, v_max=-1.0)


# ----------------------------------------------------------------------- MATLAB and JSON


def test_matlab_and_json_round_trips(tmp_path):
    Kd = sb.discretize(random_controller(5), 1000.0)
    Kd.to_mat(tmp_path / "k.mat")
    data = scipy.io.loadmat(tmp_path / "k.mat")
    for key in "ABCD":
        np.testing.assert_array_equal(data[key], getattr(Kd, key))
    assert data["Ts"].item() == Kd.dt
    for source in (Kd.to_json(), Kd.to_json(tmp_path / "k.json") and tmp_path / "k.json"):
        back = sb.Controller.from_json(source)
        assert back.dt == Kd.dt and back.name == Kd.name
        for key in "ABCD":
            np.testing.assert_array_equal(getattr(back, key), getattr(Kd, key))
    with pytest.raises(sb.InputError, match="^source: not valid JSON"):
        sb.Controller.from_json("{nope")
    with pytest.raises(sb.InputError, match="^data: missing"):
        sb.Controller.from_dict({"A": [], "B": []})


@pytest.mark.parametrize("precision, tol", [("double", 1e-12), ("float", 1e-5)])
def test_exported_c_matches_the_sampled_data_simulation(tmp_path, paper_designs, precision, tol):
    """The exported C, driven with the 10⁵ measurements a sampled-data ``simulate`` run
    recorded (wind and sensor noise, the order-2 design by ZOH at 20 kHz, no delay so that
    ``u_k`` answers ``y_k``), reproduces that run's voltages."""
    fe = sb.Beam.paper().assemble()
    fs = 20_000.0
    Kd = sb.discretize(paper_designs["order 2"], fs, "zoh")
    load = sb.loads.wind(fe, duration=5.0, dt=1e-3)
    t_final = (100_000 - 1) / fs
    res = sb.simulate(fe.plant(), Kd, load, t_final=t_final, dt=1 / fs, noise=sb.Noise.paper(), delay=0)
    assert res.y.shape == (100_000, 4)
    got = run_exported(tmp_path, Kd, res.y, precision, 500.0)
    assert np.max(np.abs(got - res.voltage)) <= tol * np.max(np.abs(res.voltage))
