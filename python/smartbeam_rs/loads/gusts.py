r"""Wind loads (paper §5, eq. 13): seeded synthetic gusts and measured records.

A wind speed record :math:`V(t)` becomes the pressure

.. math:: p(t) = \tfrac12 \rho_{air} C_u V(t)\,|V(t)|,
          \qquad C_u = 1.5,\ \rho_{air} = 1.225\ \mathrm{kg/m^3}

(:math:`\tfrac12\rho C_u V^2` for :math:`V \ge 0`, the sign kept if a gust reverses), and
node :math:`i` (abscissa :math:`x_i`) receives the transverse force

.. math:: f_i(t) = s_i \, W \, \ell_i \, p(t),

with :math:`W` the beam width, :math:`\ell_i` the node's tributary length (half of each
adjacent element: :math:`\ell` inside, :math:`\ell/2` at the tip) and :math:`s_i` the
node's share. The paper only says the share is lower near the clamp; the default law
here is :math:`s_i = x_i / L` (``distribution="linear"``); ``"uniform"`` (:math:`s_i = 1`)
or explicit per-node shares can be passed instead.

**Synthetic gusts** (:func:`wind`). The turbulent part :math:`u = V - \bar V` is
synthesised by the spectral representation

.. math:: u(t) = \sum_{k=1}^{N} \sqrt{2 S(\omega_k)\Delta\omega}\,\cos(\omega_k t + \varphi_k),
          \qquad \varphi_k \sim U[0, 2\pi)\ \text{(seeded)},

where :math:`S(\omega)` is the one-sided spectrum per rad/s
(:math:`S(\omega) = S_f(\omega/2\pi)/2\pi`), :math:`\omega_k = k\Delta\omega`,
:math:`\Delta\omega = 2\pi/(n\,\Delta t)` over the record's :math:`n` samples and
:math:`\omega_N` below the Nyquist frequency (evaluated by one FFT). The
one-sided spectra per Hz, with :math:`\sigma = I\,\bar V`, are (IEC 61400-1)

.. math::
    S_f^{Kaimal}(f) = \sigma^2 \frac{4 L/\bar V}{(1 + 6 f L/\bar V)^{5/3}}, \qquad
    S_f^{vK}(f) = \sigma^2 \frac{4 L/\bar V}{(1 + 70.8 (f L/\bar V)^2)^{5/6}},

both integrating to :math:`\sigma^2`. The default integral length scale is IEC's
:math:`L = 8.1\Lambda` (Kaimal) or :math:`3.5\Lambda` (von Kármán) with
:math:`\Lambda = 0.7 z` below 60 m height and 42 m above.

**Measured records** (:func:`smartbeam_rs.loads.from_csv`, :mod:`smartbeam_rs.loads.records`):
a (time, speed) file converted the same way.
"""

from __future__ import annotations

import math

import numpy as np

from .._validate import integer, positive_number, real_array
from ..errors import InputError
from .load import Load, load_bytes_per_sample, nodal_forces, node_weights, sample_times, tributary_lengths

#: Drag (pressure) coefficient of eq. 13.
DRAG_COEFFICIENT = 1.5
#: Air density (kg/m³).
AIR_DENSITY = 1.225

_SPECTRA = ("kaimal", "von_karman")
#: Memory per sample of the gust synthesis beyond the load itself: the spectral lines
#: (frequency, spectrum, amplitude, phase), the complex coefficients and their FFT.
_GUST_BYTES_PER_SAMPLE = 4 * 8 + 2 * 16


def _length_scale(spectrum: str, height: float) -> float:
    lam = 0.7 * height if height < 60.0 else 42.0
    return 8.1 * lam if spectrum == "kaimal" else 3.5 * lam


def wind_spectrum(
    frequency,
    mean_speed: float,
    turbulence_intensity: float,
    spectrum: str = "kaimal",
    length_scale: float = 56.7,
) -> np.ndarray:
    """One-sided gust spectrum per Hz, :math:`S_f(f)` in (m/s)²/Hz (see the module docs).

    Parameters
    ----------
    frequency : array_like
        Frequencies (Hz), ``>= 0``.
    mean_speed, turbulence_intensity : float
        :math:`\\bar V` (m/s) and :math:`I = \\sigma/\\bar V`.
    spectrum : {"kaimal", "von_karman"}
    length_scale : float
        Integral length scale :math:`L` (m).

    Returns
    -------
    ndarray
        :math:`S_f`, integrating to :math:`\\sigma^2` over :math:`[0, \\infty)`.
    """
    if spectrum not in _SPECTRA:
        raise InputError(f"spectrum: must be one of {_SPECTRA}, got {spectrum!r}")
    v = positive_number("mean_speed", mean_speed)
    sigma = positive_number("turbulence_intensity", turbulence_intensity, allow_zero=True) * v
    scale = positive_number("length_scale", length_scale) / v
    f = real_array("frequency", frequency)
    if np.any(np.isnan(f)) or np.any(f < 0):
        raise InputError("frequency: must be >= 0 (Hz)")
    if not math.isfinite(v * v):
        raise InputError(f"mean_speed: {v:g} m/s is too large (its square overflows)")
    peak = sigma * sigma * 4 * scale  # S_f(0), the largest value (float products do not raise)
    if not math.isfinite(peak):
        raise InputError(
            f"turbulence_intensity: the spectrum overflows: S(0) = 4 σ² L / V̄ with σ = "
            f"turbulence_intensity · mean_speed = {sigma:.3g} m/s and L / V̄ = {scale:.3g} s"
        )
    with np.errstate(over="ignore"):  # a huge f·L/V̄ only sends S to 0
        if spectrum == "kaimal":
            return peak / (1 + 6 * f * scale) ** (5 / 3)
        return peak / (1 + 70.8 * (f * scale) ** 2) ** (5 / 6)


def wind(
    fe,
    mean_speed: float = 10.0,
    turbulence_intensity: float = 0.2,
    duration: float = 5.0,
    dt: float = 1e-3,
    spectrum: str = "kaimal",
    seed: int = 0,
    height: float = 10.0,
    length_scale: float | None = None,
    distribution="linear",
    drag_coefficient: float = DRAG_COEFFICIENT,
    air_density: float = AIR_DENSITY,
) -> Load:
    r"""Seeded synthetic gusts converted to nodal wind forces (eq. 13).

    Parameters
    ----------
    fe : FEModel
        The beam (node positions, width, DOF numbering).
    mean_speed : float
        :math:`\bar V` (m/s).
    turbulence_intensity : float
        :math:`I = \sigma_u/\bar V`.
    duration, dt : float
        Record length and sample spacing (s); samples at ``0, dt, …, duration``.
    spectrum : {"kaimal", "von_karman"}
    seed : int
        Seed of the random phases.
    height : float
        Height above ground (m), for the default length scale.
    length_scale : float, optional
        Integral length scale (m); default IEC 61400-1 (see the module docs).
    distribution : {"linear", "uniform"} or array_like
        Nodal shares :math:`s_i` (default :math:`x_i/L`).
    drag_coefficient, air_density : float
        :math:`C_u` and :math:`\rho_{air}` of eq. 13.

    Returns
    -------
    Load
        With ``.speed`` the synthetic :math:`V(t)`.

    Raises
    ------
    InputError
        Non-positive sizes, an unknown spectrum, ``dt > duration``, gusts or forces that
        overflow the float range, a record too large for the available memory.

    Examples
    --------
    >>> import smartbeam_rs as sb
    >>> load = sb.loads.wind(sb.Beam.paper().assemble(), mean_speed=10.0, duration=2.0, dt=1e-3)
    >>> load
    Load(name='wind (kaimal, 10 m/s, I = 0.2, seed 0)', n_samples=2001, n_dof=8, duration=2 s)
    """
    duration = positive_number("duration", duration)
    dt = positive_number("dt", dt)
    if dt > duration:
        raise InputError(f"dt: the sample spacing {dt} exceeds the duration {duration}")
    seed = integer("seed", seed, minimum=0)
    height = positive_number("height", height)
    if spectrum not in _SPECTRA:
        raise InputError(f"spectrum: must be one of {_SPECTRA}, got {spectrum!r}")
    scale = (
        _length_scale(spectrum, height)
        if length_scale is None
        else positive_number("length_scale", length_scale)
    )
    mean_speed = positive_number("mean_speed", mean_speed)
    turbulence_intensity = positive_number("turbulence_intensity", turbulence_intensity, allow_zero=True)
    t = sample_times(duration, dt, wind_bytes_per_sample(fe))
    gust = _gust(t.size, dt, mean_speed, turbulence_intensity, spectrum, scale, seed)
    speed = mean_speed + gust
    if not np.isfinite(speed).all():
        raise InputError(
            f"turbulence_intensity: the gusts of σ = {turbulence_intensity * mean_speed:.3g} m/s overflow"
        )
    label = f"wind ({spectrum}, {mean_speed:g} m/s, I = {turbulence_intensity:g}, seed {seed})"
    return wind_load(fe, t, speed, distribution, drag_coefficient, air_density, label, "mean_speed")


def wind_bytes_per_sample(fe) -> int:
    """Memory per sample while :func:`wind` builds a record on ``fe``."""
    return load_bytes_per_sample(fe) + _GUST_BYTES_PER_SAMPLE


def _gust(n, dt, mean_speed, intensity, spectrum, scale, seed) -> np.ndarray:
    """The spectral-representation sum at ``t_j = j·dt``, ``j < n``, by one FFT."""
    dw = 2 * math.pi / (n * dt)
    k = np.arange(1, (n - 1) // 2 + 1)
    omega = k * dw
    s_omega = wind_spectrum(omega / (2 * math.pi), mean_speed, intensity, spectrum, scale) / (2 * math.pi)
    amplitude = np.sqrt(2 * s_omega * dw)
    phase = np.random.default_rng(seed).uniform(0.0, 2 * math.pi, k.size)
    coefficients = np.zeros(n, dtype=complex)
    coefficients[k] = amplitude * np.exp(1j * phase)
    # Σ_k c_k e^{iω_k t_j} = n·ifft(c)_j since ω_k t_j = 2π k j / n.
    return n * np.fft.ifft(coefficients).real


def wind_load(fe, t, speed, distribution, drag_coefficient, air_density, name, source) -> Load:
    """Eq. 13 on the speed record ``speed``; overflowing forces name ``source``."""
    drag = positive_number("drag_coefficient", drag_coefficient)
    rho = positive_number("air_density", air_density)
    shares = node_weights(fe, distribution, "linear")
    with np.errstate(over="ignore"):
        pressure = 0.5 * rho * drag * speed * np.abs(speed)
    area = fe.beam.width * tributary_lengths(fe)
    return Load(t=t, forces=nodal_forces(fe, shares * area, pressure, source), speed=speed, name=name)
