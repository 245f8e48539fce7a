"""Loads (wind, sine, step, impulse, CSV records) and measurement noise."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.integrate
import scipy.signal

import smartbeam_rs as sb
from smartbeam_rs import loads, noise
from smartbeam_rs.loads import gusts


@pytest.fixture(scope="module")
def fe():
    return sb.Beam.paper().assemble()


def test_load_validates_its_samples():
    load = sb.Load(t=[0.0, 0.5, 1.0], forces=np.arange(6.0).reshape(3, 2), speed=[1.0, 2.0, 3.0])
    assert load.n_samples == 3 and load.n_dof == 2 and load.duration == 1.0
    np.testing.assert_array_equal(load.at([0.0, 0.49, 0.5, 7.0]), [[0, 1], [0, 1], [2, 3], [4, 5]])
    with pytest.raises(sb.InputError, match="^t: must be strictly increasing"):
        sb.Load(t=[0.0, 1.0, 1.0], forces=np.zeros((3, 2)))
    with pytest.raises(sb.InputError, match="^t"):
        sb.Load(t=[0.0, np.nan], forces=np.zeros((2, 2)))
    with pytest.raises(sb.InputError, match="^forces"):
        sb.Load(t=[0.0, 1.0], forces=[[0.0, np.inf], [0.0, 0.0]])
    with pytest.raises(sb.InputError, match="^forces"):
        sb.Load(t=[0.0, 1.0], forces=np.zeros((3, 2)))
    with pytest.raises(sb.InputError, match="^speed"):
        sb.Load(t=[0.0, 1.0], forces=np.zeros((2, 2)), speed=[1.0])
    with pytest.raises(sb.InputError, match="^time"):
        load.at(-1.0)


def test_wind_forces_follow_eq_13_with_the_linear_share(fe):
    load = loads.wind(fe, mean_speed=12.0, turbulence_intensity=0.2, duration=2.0, dt=1e-3, seed=3)
    assert load.t.size == 2001 and load.forces.shape == (2001, fe.n_dof)
    assert np.all(load.forces[:, fe.rotation_dofs] == 0)
    pressure = 0.5 * 1.225 * 1.5 * load.speed * np.abs(load.speed)
    element = fe.beam.length / fe.beam.n_elements
    tributary = np.array([element] * (fe.n_nodes - 1) + [element / 2])
    share = fe.node_positions / fe.beam.length
    expected = pressure[:, None] * (fe.beam.width * tributary * share)[None, :]
    np.testing.assert_allclose(load.forces[:, fe.displacement_dofs], expected, rtol=1e-14)
    # The clamp side carries the least load; the tip carries half a tributary length.
    first, tip = load.forces[0, fe.displacement_dofs][[0, -1]]
    assert first < tip
    assert abs(load.speed.mean() - 12.0) < 1.0


def test_wind_is_reproducible_from_its_seed(fe):
    a = loads.wind(fe, duration=1.0, seed=5)
    b = loads.wind(fe, duration=1.0, seed=5)
    c = loads.wind(fe, duration=1.0, seed=6)
    assert np.array_equal(a.forces, b.forces) and not np.array_equal(a.forces, c.forces)
    uniform = loads.wind(fe, duration=1.0, seed=5, distribution="uniform")
    np.testing.assert_allclose(
        uniform.forces[:, 0] * 0.25, a.forces[:, 0], rtol=1e-14
    )  # x₁/L = 0.25 on the paper beam


@pytest.mark.parametrize("spectrum", ["kaimal", "von_karman"])
def test_spectra_integrate_to_the_variance(spectrum):
    total, _ = scipy.integrate.quad(
        lambda f: loads.wind_spectrum(f, 10.0, 0.15, spectrum, 56.7), 0, np.inf, limit=200
    )
    # von Kármán's 70.8 is the customary rounding of 70.78, hence 1.4e-4 off unity.
    assert total == pytest.approx((0.15 * 10.0) ** 2, rel=1e-6 if spectrum == "kaimal" else 2e-4)


@pytest.mark.parametrize("spectrum", ["kaimal", "von_karman"])
def test_synthetic_gusts_have_their_target_spectrum(fe, spectrum):
    # A one-hour record at 10 Hz: Welch estimates over 64 segments, averaged in octave
    # bands, must match the target within a few standard errors (1/sqrt(segments·bins)).
    dt, mean, intensity, scale = 0.1, 10.0, 0.15, 56.7
    load = loads.wind(
        fe,
        mean_speed=mean,
        turbulence_intensity=intensity,
        duration=3600.0,
        dt=dt,
        spectrum=spectrum,
        seed=11,
        length_scale=scale,
    )
    gust = load.speed - mean
    f, psd = scipy.signal.welch(gust, fs=1 / dt, nperseg=1024, detrend=False)
    target = loads.wind_spectrum(f, mean, intensity, spectrum, scale)
    edges = 2.0 ** np.arange(-6, 3)  # 1/64 Hz … 4 Hz
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        band = (f >= lo) & (f < hi)
        ratio = psd[band].mean() / target[band].mean()
        assert abs(ratio - 1) < 0.12 + 3 / np.sqrt(64 * band.sum()), (lo, hi, ratio)
    resolved = scipy.integrate.quad(
        lambda x: loads.wind_spectrum(x, mean, intensity, spectrum, scale), 1 / 3600.0, 5.0
    )[0]
    assert gust.var() == pytest.approx(resolved, rel=0.1)


def test_sine_step_and_impulse_patterns(fe):
    tip = fe.displacement_dofs[-1]
    s = loads.sine(fe, amplitude=2.0, frequency=50.0, duration=0.1, dt=1e-3)
    np.testing.assert_allclose(s.forces[:, tip], 2.0 * np.sin(2 * np.pi * 50.0 * s.t), atol=1e-15)
    assert np.count_nonzero(s.forces.any(axis=0)) == 1
    resonance = loads.sine(fe, duration=0.01, dt=1e-4)
    assert resonance.name.startswith(f"sine {fe.natural_frequencies(1)[0]:g} Hz")
    st = loads.step(fe, amplitude=3.0, duration=2.0, start=0.5, distribution="uniform")
    np.testing.assert_array_equal(st.t, [0.0, 0.5, 2.0])
    np.testing.assert_array_equal(st.forces[:, fe.displacement_dofs], [[0.0] * 4, [3.0] * 4, [3.0] * 4])
    imp = loads.impulse(fe, impulse=2e-3, duration=1.0, start=0.1, width=1e-3)
    area = np.sum(np.diff(imp.t) * imp.forces[:-1, tip])
    assert area == pytest.approx(2e-3, rel=1e-12)
    shaped = loads.step(fe, duration=1.0, distribution=[1.0, 0.0, 0.0, 2.0])
    np.testing.assert_array_equal(shaped.forces[0, fe.displacement_dofs], [1.0, 0.0, 0.0, 2.0])


def test_bad_load_arguments(fe):
    with pytest.raises(sb.InputError, match="^spectrum"):
        loads.wind(fe, spectrum="davenport")
    with pytest.raises(sb.InputError, match="^duration"):
        loads.wind(fe, duration=0.0)
    with pytest.raises(sb.InputError, match="^dt"):
        loads.wind(fe, duration=1.0, dt=2.0)
    with pytest.raises(sb.InputError, match="^distribution"):
        loads.step(fe, distribution="parabolic")
    with pytest.raises(sb.InputError, match="^distribution"):
        loads.step(fe, distribution=[1.0, 2.0])
    with pytest.raises(sb.InputError, match="^start"):
        loads.step(fe, duration=1.0, start=1.0)
    with pytest.raises(sb.InputError, match="^width"):
        loads.impulse(fe, duration=1.0, start=0.9, width=0.2)
    with pytest.raises(sb.InputError, match="^amplitude"):
        loads.sine(fe, amplitude=float("nan"))


def test_csv_record_is_read_validated_and_converted(fe, tmp_path):
    path = tmp_path / "wind.csv"
    path.write_text("time [s],speed [km/h]\n# Estavromenos-like record\n10.0,36.0\n10.5,43.2\n11.0,28.8\n")
    load = loads.from_csv(fe, path, speed_unit="km/h")
    np.testing.assert_allclose(load.t, [0.0, 0.5, 1.0])
    np.testing.assert_allclose(load.speed, [10.0, 12.0, 8.0])
    same = gusts._wind_load(fe, load.t, load.speed, "linear", 1.5, 1.225, "x")
    np.testing.assert_allclose(load.forces, same.forces, rtol=1e-15)
    spaced = tmp_path / "wind.txt"
    spaced.write_text("0 10\n1 11\n")
    assert loads.from_csv(fe, spaced).speed.tolist() == [10.0, 11.0]

    bad = tmp_path / "bad.csv"
    bad.write_text("t,v\n0,10\n1,nan\n")
    with pytest.raises(sb.InputError, match="NaN"):
        loads.from_csv(fe, bad)
    bad.write_text("t,v\n0,10\n0,11\n")
    with pytest.raises(sb.InputError, match="time must increase"):
        loads.from_csv(fe, bad)
    bad.write_text("t,v\n0,10\n1,fast\n")
    with pytest.raises(sb.InputError, match="line 3"):
        loads.from_csv(fe, bad)
    with pytest.raises(sb.InputError, match="^path: cannot read"):
        loads.from_csv(fe, tmp_path / "missing.csv")
    with pytest.raises(sb.InputError, match="^speed_unit"):
        loads.from_csv(fe, path, speed_unit="mph")


def test_noise_parameters():
    # §5 read as ±1 % of the signal plus ±1 % of the 5e-5 m reference amplitude
    assert sb.Noise.paper() == sb.Noise(relative=0.01, absolute=5e-7, seed=0) == sb.Noise()
    assert sb.Noise.paper(seed=4).seed == 4
    assert noise.PAPER_NOISE_FLOOR == pytest.approx(
        noise.PAPER_NOISE_RELATIVE * noise.PAPER_NOISE_REFERENCE, rel=1e-12
    )
    assert noise.PAPER_NOISE_REFERENCE == 5e-5
    draws = sb.Noise(seed=3).draws(100_000)
    assert np.all((draws >= -1) & (draws < 1))
    assert abs(draws.mean()) < 0.01 and abs(draws.var() - 1 / 3) < 0.01
    y = np.full((1000, 2), 1e-3)
    noisy = sb.Noise(relative=0.01, absolute=5e-5).apply(y)
    assert np.all(np.abs(noisy - y) <= 0.01 * 1e-3 + 5e-5)
    with pytest.raises(sb.InputError, match="^relative"):
        sb.Noise(relative=-0.1)
    with pytest.raises(sb.InputError, match="^seed"):
        sb.Noise(seed=2**64)
    with pytest.raises(sb.InputError, match="^seed"):
        sb.Noise(seed=1.5)
