r"""Loads on the beam and measurement noise (paper §5).

A :class:`Load` is a sampled nodal force history ``d(t)`` — the disturbance of eq. 6,
in N on the displacement DOFs and N·m on the rotation DOFs of the free nodes —
held constant from each sample to the next.

Wind (eq. 13)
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

Synthetic gusts (:func:`wind`)
    The turbulent part :math:`u = V - \bar V` is synthesised by the spectral representation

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

Noise (:class:`Noise`)
    Each measurement gets :math:`n_{k,i} = (\rho\,|y_{k,i}| + \alpha)\,r_{k,i}`,
    :math:`r_{k,i} \sim U[-1, 1)`. The draws come from xoshiro256** seeded by splitmix64
    (see :mod:`smartbeam_rs.reference.sim`), in the order step by step, output by output,
    so a run is reproducible from its seed.

Reading of the paper's noise (§5)
    §5 says the noise is "within a probability interval of ±1 %" and that, "due to small
    displacements of system nodal points, noise amplitude is taken to be small, of the
    order of 5×10⁻⁵". Read literally as an absolute ±5·10⁻⁵ m, the noise would exceed
    every response the paper reports (nodal displacements "of order of 10⁻⁵" under
    wind; here 12 µm at the tip, 35 µm under the 1 N step). With 50 µm of white sensor
    noise and actuators that move the tip by only 0.67 µm per volt (all four patches
    together), no feedback law comes near the reported 90 %: LQR with any observer we
    tried amplifies the wind response, and an H∞ design for that noise level reduces the
    step peak by ≈30 % at best and amplifies the wind peak. The self-consistent reading,
    and the default :meth:`Noise.paper`, is "±1 % of the signal" (:math:`\rho = 0.01`)
    on top of a floor of ±1 % of the 5·10⁻⁵ m reference amplitude,
    :math:`\alpha = 0.01 \cdot 5\cdot10^{-5} = 5\cdot10^{-7}` m (half a micrometre, a
    good displacement sensor's resolution), so that a zero signal is still noisy. The
    literal reading stays available as
    ``Noise(relative=0.01, absolute=5e-5)`` (:data:`PAPER_NOISE_REFERENCE`).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import _core
from ._validate import integer, positive_number, real_matrix, real_vector
from .errors import InputError

#: Drag (pressure) coefficient of eq. 13.
DRAG_COEFFICIENT = 1.5
#: Air density (kg/m³).
AIR_DENSITY = 1.225
#: §5 noise: "within ±1 %" — the share of the signal (and of the reference amplitude).
PAPER_NOISE_RELATIVE = 0.01
#: §5 noise amplitude "of the order of 5·10⁻⁵" (m), the reference the ±1 % floor is taken of.
PAPER_NOISE_REFERENCE = 5e-5
#: Absolute noise floor of :meth:`Noise.paper`: ±1 % of the reference, 5·10⁻⁷ m.
PAPER_NOISE_FLOOR = 5e-7  # PAPER_NOISE_RELATIVE · PAPER_NOISE_REFERENCE, rounded

_SPECTRA = ("kaimal", "von_karman")
_SPEED_UNITS = {"m/s": 1.0, "km/h": 1.0 / 3.6, "knots": 1852.0 / 3600.0}

__all__ = [
    "AIR_DENSITY",
    "DRAG_COEFFICIENT",
    "PAPER_NOISE_FLOOR",
    "PAPER_NOISE_REFERENCE",
    "PAPER_NOISE_RELATIVE",
    "Load",
    "Noise",
    "from_csv",
    "impulse",
    "sine",
    "step",
    "wind",
    "wind_spectrum",
]


@dataclass(frozen=True, eq=False)
class Load:
    """A nodal force history, held constant between samples.

    Parameters
    ----------
    t : array_like, shape (nt,)
        Sample times (s), strictly increasing. A simulation needs ``t[0] <= 0`` and
        samples up to the start of its last step.
    forces : array_like, shape (nt, n_dof)
        ``forces[j]`` acts from ``t[j]`` to ``t[j+1]``: N on the displacement DOFs,
        N·m on the rotation DOFs of the free nodes (the ``d`` of eq. 6).
    speed : array_like, shape (nt,), optional
        The wind speed (m/s) the forces come from, kept for plotting (Figure 3).
    name : str
        Label for reports.

    Raises
    ------
    InputError
        Non-increasing or non-finite times, NaN forces, mismatched shapes.

    Examples
    --------
    >>> load = Load(t=[0.0, 0.5], forces=[[0.0, 0.0], [1.0, 0.0]])
    >>> load.at(0.7)
    array([1., 0.])
    """

    t: np.ndarray
    forces: np.ndarray
    speed: np.ndarray | None = None
    name: str = "load"

    def __post_init__(self):
        t = real_vector("t", self.t)
        if t.size == 0:
            raise InputError("t: a load needs at least one sample")
        steps = np.diff(t)
        if np.any(steps <= 0):
            i = int(np.argmax(steps <= 0))
            raise InputError(
                f"t: must be strictly increasing, but t[{i}] = {t[i]} >= t[{i + 1}] = {t[i + 1]}"
            )
        forces = real_matrix("forces", self.forces, (t.size, None))
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "forces", forces)
        if self.speed is not None:
            object.__setattr__(self, "speed", real_vector("speed", self.speed, t.size))

    @property
    def n_samples(self) -> int:
        """Number of samples."""
        return self.t.size

    @property
    def n_dof(self) -> int:
        """Number of force channels (free DOFs)."""
        return self.forces.shape[1]

    @property
    def duration(self) -> float:
        """Time of the last sample (s)."""
        return float(self.t[-1])

    def at(self, time) -> np.ndarray:
        """The forces in effect at ``time`` (the last sample at or before it)."""
        index = np.searchsorted(self.t, np.asarray(time, dtype=float), side="right") - 1
        if np.any(index < 0):
            raise InputError(f"time: before the first sample at t = {self.t[0]}")
        return self.forces[index]

    def __repr__(self) -> str:
        return (
            f"Load(name={self.name!r}, n_samples={self.n_samples}, n_dof={self.n_dof}, "
            f"duration={self.duration:g} s)"
        )


@dataclass(frozen=True)
class Noise:
    """Uniform measurement noise ``n = (relative·|y| + absolute)·r``, ``r ~ U[-1, 1)``.

    The defaults are :meth:`Noise.paper` (see "Reading of the paper's noise" in the
    module docs); ``Noise(relative=0.01, absolute=5e-5)`` is the literal reading of §5.

    Parameters
    ----------
    relative : float
        Share of the noise-free signal (0.01 is ±1 %).
    absolute : float
        Amplitude in output units (m for displacement outputs).
    seed : int
        Seed of the xoshiro256** stream, ``0 <= seed < 2**64``.

    Examples
    --------
    >>> Noise.paper()
    Noise(relative=0.01, absolute=5e-07, seed=0)
    """

    relative: float = PAPER_NOISE_RELATIVE
    absolute: float = PAPER_NOISE_FLOOR
    seed: int = 0

    def __post_init__(self):
        object.__setattr__(self, "relative", positive_number("relative", self.relative, allow_zero=True))
        object.__setattr__(self, "absolute", positive_number("absolute", self.absolute, allow_zero=True))
        seed = integer("seed", self.seed, minimum=0)
        if seed >= 2**64:
            raise InputError(f"seed: must be below 2**64, got {seed}")
        object.__setattr__(self, "seed", seed)

    @classmethod
    def paper(cls, seed: int = 0) -> Noise:
        """The paper's noise (§5) as we read it: ±1 % of the signal, floor ±5·10⁻⁷ m.

        The floor is ±1 % of the §5 amplitude 5·10⁻⁵ m (:data:`PAPER_NOISE_FLOOR`); the
        module docs argue why the literal absolute ±5·10⁻⁵ m cannot be what the paper
        simulated. Use ``Noise(relative=0.01, absolute=5e-5)`` for that reading.
        """
        return cls(relative=PAPER_NOISE_RELATIVE, absolute=PAPER_NOISE_FLOOR, seed=seed)

    def draws(self, count: int) -> np.ndarray:
        """The first ``count`` uniform draws ``r`` of the stream (in simulation order)."""
        return _core.noise_stream(self.seed, integer("count", count, minimum=0))

    def apply(self, y) -> np.ndarray:
        """``y`` (shape (nt, p), noise-free) plus the noise a simulation would add to it."""
        y = real_matrix("y", y)
        r = self.draws(y.size).reshape(y.shape)
        return y + (self.relative * np.abs(y) + self.absolute) * r


def _shares(fe, distribution, default_name: str) -> np.ndarray:
    """Per-node weights from a law name or an explicit array."""
    x = fe.node_positions
    if distribution is None:
        distribution = default_name
    if isinstance(distribution, str):
        if distribution == "linear":
            return x / fe.beam.length
        if distribution == "uniform":
            return np.ones_like(x)
        if distribution == "tip":
            return np.eye(x.size)[fe.tip_node]
        raise InputError(
            f"distribution: must be 'linear', 'uniform', 'tip' or per-node weights, got {distribution!r}"
        )
    return real_vector("distribution", distribution, x.size)


def _nodal(fe, weights: np.ndarray, history: np.ndarray) -> np.ndarray:
    """Forces ``history[j]·weights[i]`` on the displacement DOFs, zero on the rotations."""
    forces = np.zeros((history.size, fe.n_dof))
    forces[:, fe.displacement_dofs] = history[:, None] * weights[None, :]
    return forces


def _tributary_lengths(fe) -> np.ndarray:
    """Half of each adjacent element, at every node of the model (supports carry theirs away)."""
    element = np.diff(fe.mesh.positions)
    lengths = np.zeros(element.size + 1)
    lengths[1:] += element / 2
    lengths[:-1] += element / 2
    return lengths[fe.nodes]


def _wind_load(fe, t, speed, distribution, drag_coefficient, air_density, name) -> Load:
    drag = positive_number("drag_coefficient", drag_coefficient)
    rho = positive_number("air_density", air_density)
    shares = _shares(fe, distribution, "linear")
    pressure = 0.5 * rho * drag * speed * np.abs(speed)
    area = fe.beam.width * _tributary_lengths(fe)
    return Load(t=t, forces=_nodal(fe, shares * area, pressure), speed=speed, name=name)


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
    f = np.asarray(frequency, dtype=float)
    if spectrum == "kaimal":
        return sigma**2 * 4 * scale / (1 + 6 * f * scale) ** (5 / 3)
    return sigma**2 * 4 * scale / (1 + 70.8 * (f * scale) ** 2) ** (5 / 6)


def wind(
    fe,
    mean_speed: float = 10.0,
    turbulence_intensity: float = 0.15,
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
        Non-positive sizes, an unknown spectrum, ``dt > duration``.

    Examples
    --------
    >>> fe = Beam.paper().assemble()  # doctest: +SKIP
    >>> load = wind(fe, mean_speed=10.0, duration=2.0, dt=1e-3)  # doctest: +SKIP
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
    n = int(math.floor(duration / dt + 1e-9)) + 1
    t = dt * np.arange(n)
    gust = _gust(n, dt, mean_speed, turbulence_intensity, spectrum, scale, seed)
    speed = positive_number("mean_speed", mean_speed) + gust
    label = f"wind ({spectrum}, {mean_speed:g} m/s, I = {turbulence_intensity:g}, seed {seed})"
    return _wind_load(fe, t, speed, distribution, drag_coefficient, air_density, label)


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


def sine(
    fe,
    amplitude: float = 1.0,
    frequency: float | None = None,
    duration: float = 1.0,
    dt: float = 1e-4,
    phase: float = 0.0,
    distribution="tip",
) -> Load:
    r"""Harmonic nodal forces :math:`f_i(t) = w_i\,F_0 \sin(2\pi f t + \phi)`.

    Parameters
    ----------
    fe : FEModel
    amplitude : float
        :math:`F_0` (N) per unit weight.
    frequency : float, optional
        :math:`f` (Hz); default the beam's first natural frequency (resonance).
    duration, dt : float
        Record length and sample spacing (s).
    phase : float
        :math:`\phi` (rad).
    distribution : {"tip", "uniform", "linear"} or array_like
        Node weights :math:`w_i` (default: the tip node only).

    Returns
    -------
    Load
    """
    amplitude = _real("amplitude", amplitude)
    frequency = fe.natural_frequencies(1)[0] if frequency is None else positive_number("frequency", frequency)
    duration = positive_number("duration", duration)
    dt = positive_number("dt", dt)
    n = int(math.floor(duration / dt + 1e-9)) + 1
    t = dt * np.arange(n)
    history = amplitude * np.sin(2 * math.pi * frequency * t + _real("phase", phase))
    weights = _shares(fe, distribution, "tip")
    return Load(t=t, forces=_nodal(fe, weights, history), name=f"sine {frequency:g} Hz, {amplitude:g} N")


def step(fe, amplitude: float = 1.0, duration: float = 1.0, start: float = 0.0, distribution="tip") -> Load:
    """A constant force switched on at ``start``: :math:`f_i(t) = w_i F_0` for ``t >= start``.

    Parameters
    ----------
    fe : FEModel
    amplitude : float
        :math:`F_0` (N) per unit weight.
    duration : float
        Time of the last sample (s): the load covers runs up to ``duration``.
    start : float
        Switch-on time (s), ``0 <= start < duration``.
    distribution : {"tip", "uniform", "linear"} or array_like
        Node weights (default: the tip node only).

    Returns
    -------
    Load
    """
    amplitude = _real("amplitude", amplitude)
    duration = positive_number("duration", duration)
    start = positive_number("start", start, allow_zero=True)
    if start >= duration:
        raise InputError(f"start: must be before the duration {duration}, got {start}")
    t = np.array([start, duration]) if start == 0 else np.array([0.0, start, duration])
    history = np.full(t.size, amplitude)
    if start > 0:
        history[0] = 0.0
    weights = _shares(fe, distribution, "tip")
    return Load(t=t, forces=_nodal(fe, weights, history), name=f"step {amplitude:g} N")


def impulse(
    fe,
    impulse: float = 1e-3,
    duration: float = 1.0,
    start: float = 0.0,
    width: float = 1e-4,
    distribution="tip",
) -> Load:
    """A rectangular force pulse of area ``impulse`` (N·s) and length ``width`` (s).

    The pulse force is ``impulse / width`` from ``start`` to ``start + width``. A
    simulation holds each load sample over whole steps, so pick ``width`` as a
    multiple of the simulation step to deliver exactly ``impulse``.

    Parameters
    ----------
    fe : FEModel
    impulse : float
        Impulse per unit weight (N·s).
    duration : float
        Time of the last sample (s).
    start, width : float
        Pulse start and length (s).
    distribution : {"tip", "uniform", "linear"} or array_like
        Node weights (default: the tip node only).

    Returns
    -------
    Load
    """
    area = _real("impulse", impulse)
    duration = positive_number("duration", duration)
    start = positive_number("start", start, allow_zero=True)
    width = positive_number("width", width)
    if start + width >= duration:
        raise InputError(f"width: the pulse must end before the duration {duration}")
    t = np.array([start, start + width, duration])
    history = np.array([area / width, 0.0, 0.0])
    if start > 0:
        t = np.concatenate([[0.0], t])
        history = np.concatenate([[0.0], history])
    weights = _shares(fe, distribution, "tip")
    return Load(t=t, forces=_nodal(fe, weights, history), name=f"impulse {area:g} N·s")


def from_csv(
    fe,
    path,
    time_column: int = 0,
    speed_column: int = 1,
    speed_unit: str = "m/s",
    delimiter: str | None = None,
    distribution="linear",
    drag_coefficient: float = DRAG_COEFFICIENT,
    air_density: float = AIR_DENSITY,
) -> Load:
    """A measured wind record, converted to nodal forces like :func:`wind`.

    The file has one sample per line: time in seconds and wind speed (in
    ``speed_unit``), separated by commas, semicolons or whitespace; a header line
    and ``#`` comments are allowed. Times are shifted so the record starts at 0.

    Parameters
    ----------
    fe : FEModel
    path : str or Path
    time_column, speed_column : int
        Zero-based columns of the time (s) and speed.
    speed_unit : {"m/s", "km/h", "knots"}
    delimiter : str, optional
        Column separator; default: comma, semicolon or whitespace.
    distribution, drag_coefficient, air_density
        As in :func:`wind`.

    Returns
    -------
    Load
        With ``.speed`` the record in m/s.

    Raises
    ------
    InputError
        A missing or unreadable file, non-numeric values after the header, NaN,
        non-increasing time, an unknown unit.
    """
    if speed_unit not in _SPEED_UNITS:
        raise InputError(f"speed_unit: must be one of {tuple(_SPEED_UNITS)}, got {speed_unit!r}")
    time_column = integer("time_column", time_column, minimum=0)
    speed_column = integer("speed_column", speed_column, minimum=0)
    file = Path(path)
    try:
        text = file.read_text()
    except OSError as exc:
        raise InputError(f"path: cannot read {file} ({exc.strerror})") from None
    rows = []
    for number, line in enumerate(text.splitlines(), start=1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        fields = line.split(delimiter) if delimiter else line.replace(";", ",").replace(",", " ").split()
        try:
            rows.append([float(fields[time_column]), float(fields[speed_column])])
        except (ValueError, IndexError):
            if not rows:
                continue  # header line
            raise InputError(
                f"path: line {number} of {file.name} is not a (time, speed) sample: {line!r}"
            ) from None
    if len(rows) < 2:
        raise InputError(f"path: {file.name} holds fewer than two samples")
    data = np.array(rows)
    if not np.all(np.isfinite(data)):
        raise InputError(f"path: {file.name} contains NaN or infinite values")
    t = data[:, 0] - data[0, 0]
    if np.any(np.diff(t) <= 0):
        i = int(np.argmax(np.diff(t) <= 0))
        raise InputError(f"path: time must increase, but sample {i + 1} of {file.name} does not")
    speed = data[:, 1] * _SPEED_UNITS[speed_unit]
    return _wind_load(fe, t, speed, distribution, drag_coefficient, air_density, f"wind record {file.name}")


def _real(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        raise InputError(f"{name}: must be a finite real number, got {value!r}")
    return float(value)
