r"""Deterministic loads: a step, a sine and a rectangular impulse."""

from __future__ import annotations

import math
import numbers

import numpy as np

from .._validate import positive_number
from ..errors import InputError
from .load import Load, load_bytes_per_sample, nodal_forces, node_weights, sample_times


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

    Raises
    ------
    InputError
        A frequency at or above the Nyquist frequency :math:`1/(2\,dt)` of the sampling
        (whose samples would show an alias), non-finite or non-positive values, forces that
        overflow, a record too large for the available memory.
    """
    amplitude = _real("amplitude", amplitude)
    phase = _real("phase", phase)
    duration = positive_number("duration", duration)
    dt = positive_number("dt", dt)
    nyquist = 0.5 / dt
    if frequency is None:
        frequency = float(fe.natural_frequencies(1)[0])
        if frequency >= nyquist:
            raise InputError(
                f"dt: the default frequency (the first natural frequency, {frequency:g} Hz) is at or "
                f"above the Nyquist frequency 1/(2 dt) = {nyquist:g} Hz of the sampling"
            )
    else:
        frequency = positive_number("frequency", frequency)
        if frequency >= nyquist:
            raise InputError(
                f"frequency: {frequency:g} Hz is at or above the Nyquist frequency 1/(2 dt) = "
                f"{nyquist:g} Hz of the sampling, whose samples would alias it; lower it or decrease dt"
            )
    weights = node_weights(fe, distribution, "tip")
    t = sample_times(duration, dt, load_bytes_per_sample(fe))
    history = amplitude * np.sin(2 * math.pi * frequency * t + phase)
    return Load(
        t=t,
        forces=nodal_forces(fe, weights, history, "amplitude"),
        name=f"sine {frequency:g} Hz, {amplitude:g} N",
    )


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
    weights = node_weights(fe, distribution, "tip")
    return Load(t=t, forces=nodal_forces(fe, weights, history, "amplitude"), name=f"step {amplitude:g} N")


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
    weights = node_weights(fe, distribution, "tip")
    return Load(t=t, forces=nodal_forces(fe, weights, history, "impulse"), name=f"impulse {area:g} N·s")


def _real(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        raise InputError(f"{name}: must be a finite real number, got {value!r}")
    return float(value)
