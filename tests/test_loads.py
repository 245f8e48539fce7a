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
    same = gusts.wind_load(fe, load.t, load.speed, "linear", 1.5, 1.225, "x", "path")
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


def test_loads_above_nyquist_are_refused(fe):
    # issue 16: a 100 kHz sine sampled at 10 kHz peaked at 1.1e-12 N instead of 1 N
    with pytest.raises(sb.InputError, match=r"^frequency: 100000 Hz is at or above the Nyquist frequency"):
        loads.sine(fe, frequency=1e5, dt=1e-4, duration=0.01)
    with pytest.raises(sb.InputError, match="^frequency"):
        loads.sine(fe, frequency=5000.0, dt=1e-4, duration=0.01)  # at Nyquist: sin(πk) = 0
    with pytest.raises(sb.InputError, match=r"^dt: the default frequency \(the first natural frequency"):
        loads.sine(fe, dt=1e-2, duration=1.0)  # 162 Hz sampled at 100 Hz
    below = loads.sine(fe, frequency=4000.0, dt=1e-4, duration=0.01, phase=np.pi / 2)
    assert np.max(np.abs(below.forces)) == pytest.approx(1.0)


def test_loads_refuse_overflow_and_oversized_records_by_name(fe):
    with pytest.raises(sb.InputError, match="^turbulence_intensity: the spectrum overflows"):
        loads.wind(fe, turbulence_intensity=1e200, duration=0.1)
    with pytest.raises(sb.InputError, match="^mean_speed: .* too large"):
        loads.wind(fe, mean_speed=1e200, duration=0.1)
    with pytest.raises(sb.InputError, match="^amplitude: the nodal forces"):
        loads.sine(fe, amplitude=1e308, duration=0.1, distribution=[1.0, 1.0, 1.0, 10.0])
    with pytest.raises(sb.InputError, match="^impulse: the nodal forces"):
        loads.impulse(fe, impulse=1e300, width=1e-10)
    with pytest.raises(sb.InputError, match="^duration: a record of duration / dt"):
        loads.sine(fe, frequency=1.0, duration=1e300, dt=1e-300)
    # 10¹⁰ samples of 8 DOF: refused before any allocation, with the size it would need
    with pytest.raises(sb.InputError, match=r"^duration: a record of 1e\+10 samples .* would need 1\.\d+ TB"):
        loads.sine(fe, frequency=1.0, duration=1e5, dt=1e-5)
    with pytest.raises(sb.InputError, match="^duration: a record of"):
        loads.wind(fe, duration=1e5, dt=1e-5)


def _read(fe, tmp_path, data: bytes, **options):
    path = tmp_path / "record.csv"
    path.write_bytes(data)
    return loads.from_csv(fe, path, **options)


@pytest.mark.parametrize(
    ("data", "t", "speed"),
    [
        # issue 16: read 10, 11, 12 (the decimal comma taken as a separator)
        (b"Zeit;Wind\n0;10,5\n1;11,5", [0, 1], [10.5, 11.5]),
        # issue 16: the byte-order mark made line 1 the "header" (one sample lost, time re-zeroed)
        ("\ufeff5,10\n6,11\n7,12\n".encode(), [0, 1, 2], [10, 11, 12]),
        (b"t,v\r\n0,10\r\n1,11\r\n", [0, 1], [10, 11]),
        (b"t,v\r0,10\r1,11\r", [0, 1], [10, 11]),
        ("Zeit;Wind (m/s)\r\n0;10,5\r\n1;11,5\r\n".encode("utf-16"), [0, 1], [10.5, 11.5]),
        ("t;v\n0;1\n1;2\n".encode("utf-32"), [0, 1], [1, 2]),
        ("Zeit;Windgeschwindigkeit (m/s) ä°\n0;10,5\n1;11,5".encode("latin-1"), [0, 1], [10.5, 11.5]),
        ("Zeit;Wind €\n0;10,5\n1;11,5".encode("cp1252"), [0, 1], [10.5, 11.5]),
        (b"t\tv\n0\t10,5\n1\t11,5\n", [0, 1], [10.5, 11.5]),
        (b"0 10,5\n1 11,5\n", [0, 1], [10.5, 11.5]),
        (b"0, 10.5\n1, 11.5\n", [0, 1], [10.5, 11.5]),
        (b'"t";"v"\n"0";"10,5"\n"1";"11,5"\n', [0, 1], [10.5, 11.5]),
        (b'"0.0", "10.5"\n"1.0", "11.5"\n', [0, 1], [10.5, 11.5]),  # (found by test_fuzz.py)
    ],
)
def test_csv_reads_what_spreadsheets_write(fe, tmp_path, data, t, speed):
    load = _read(fe, tmp_path, data)
    np.testing.assert_array_equal(load.t, t)
    np.testing.assert_array_equal(load.speed, speed)


@pytest.mark.parametrize(
    ("data", "options", "message"),
    [
        (b"a,b\nc,d\n0,1\n1,2\n", {}, r"^path: line 2 of record.csv .* \(only one header line is allowed\)"),
        (
            b"0;1\n1,2\n2;3\n",
            {},
            "^path: mixed column separators in record.csv: line 2 uses ',', line 3 uses ';'",
        ),
        (b"0,1\n1;2\n2;3\n", {}, "^path: mixed column separators in record.csv: line 1 uses ','"),
        # issue 16: said "fewer than two samples"
        (
            b"t,v\n0,1\n1,2\n",
            {"speed_column": 5},
            "^speed_column: column 5 is beyond the 2 column.s. of line 2",
        ),
        (b"0,1\n1,2\n", {"time_column": 3}, "^time_column: column 3 is beyond the 2 column.s. of line 1"),
        (b"0,10,5\n1,11\n", {}, "^path: line 2 of record.csv has 2 columns but line 1 has 3"),
        (b"0;1.000,5\n1;2\n", {}, r"^path: line 1 .* \('1.000,5': decimal and thousands separators"),
        (b'0,"10,5"\n1,"11,5"\n', {}, "a comma inside a field of a comma-separated file is ambiguous"),
        (b"0,1\n1,1_0\n", {}, r"^path: line 2 .* \('1_0' is not a number\)"),
        (b"t,v\n0,1\n1,inf\n", {}, "^path: line 3 of record.csv holds a NaN or infinite value"),
        (b"0\x00,\x001\x00", {}, "^path: record.csv holds NUL bytes"),
        (b"\xff\xfe\x00\xd8", {}, "^path: record.csv starts with a UTF-16 byte-order mark but is not"),
        (b"# only a comment\n", {}, "^path: record.csv holds no samples"),
        (b"0,1\n", {}, "^path: record.csv holds fewer than two samples"),
        (b"0,1\n1,2\n", {"delimiter": ";;"}, "^delimiter: must be one character"),
        (b"0,1e200\n1,2\n", {}, "^path: the nodal forces it gives"),
    ],
)
def test_csv_refuses_what_is_ambiguous_with_the_line(fe, tmp_path, data, options, message):
    with pytest.raises(sb.InputError, match=message):
        _read(fe, tmp_path, data, **options)


def test_csv_path_must_be_a_readable_file(fe, tmp_path):
    with pytest.raises(sb.InputError, match="^path: expected a file path, got int"):
        loads.from_csv(fe, 5)
    with pytest.raises(sb.InputError, match="^path: cannot read .*Is a directory"):
        loads.from_csv(fe, tmp_path)
