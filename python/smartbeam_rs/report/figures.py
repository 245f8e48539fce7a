"""Matplotlib figures of a run, drawn off-screen (Agg) and saved as PNG.

Every function takes plain arrays and a destination path, so the figures do not
depend on how the data were produced.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

_OPEN_STYLE: dict[str, Any] = {"color": "0.6", "lw": 0.9, "label": "without control"}
_DPI = 110


def _save(fig, path: str | Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=_DPI)
    plt.close(fig)
    return Path(path)


def plot_load(t, speed, tip_force, path, title: str = "Wind load") -> Path:
    """Figure 3: wind speed (m/s) and the resulting free-end force (N) against time."""
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(7, 4.5), sharex=True)
    top.plot(t, speed, lw=0.8)
    top.set_ylabel("wind speed (m/s)")
    top.set_title(title)
    bottom.plot(t, tip_force, lw=0.8, color="tab:red")
    bottom.set_ylabel("free-end force (N)")
    bottom.set_xlabel("time (s)")
    return _save(fig, path)


def plot_nodal_response(
    t, open_loop, closed_loop, node_positions, quantity: str, controller: str, path
) -> Path:
    """Figures 4, 5, 15, 16: one panel per node, response with and without control.

    ``open_loop`` and ``closed_loop`` are ``(nt, n_nodes)`` arrays.
    """
    n_nodes = open_loop.shape[1]
    fig, axes = plt.subplots(n_nodes, 1, figsize=(7, 1.6 * n_nodes + 0.8), sharex=True, squeeze=False)
    for k, ax in enumerate(axes[:, 0]):
        ax.plot(t, open_loop[:, k], **_OPEN_STYLE)
        ax.plot(t, closed_loop[:, k], lw=0.9, color="tab:blue", label=f"with {controller}")
        ax.set_ylabel(f"x = {node_positions[k]:.3g} m", fontsize=8)
        ax.tick_params(labelsize=7)
    axes[0, 0].set_title(f"{quantity} at the beam nodes, with and without {controller}")
    axes[0, 0].legend(fontsize=7, loc="upper right")
    axes[-1, 0].set_xlabel("time (s)")
    return _save(fig, path)


def plot_voltages(t, voltage, v_max: float, controller: str, path) -> Path:
    """Figures 6, 17, 19: actuator voltages against time, with the ±v_max limits."""
    fig, ax = plt.subplots(figsize=(7, 3.5))
    for k in range(voltage.shape[1]):
        ax.plot(t, voltage[:, k], lw=0.8, label=f"actuator {k + 1}")
    peak = float(np.max(np.abs(voltage))) if voltage.size else 0.0
    if peak > 0.2 * v_max:
        for sign in (-1, 1):
            ax.axhline(sign * v_max, color="k", ls="--", lw=0.8)
    ax.set_title(f"Actuator voltages with {controller} (peak {peak:.3g} V, limit ±{v_max:g} V)")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("voltage (V)")
    ax.legend(fontsize=7, ncol=4)
    return _save(fig, path)


def _db_figure(
    curves: dict[str, tuple[np.ndarray, np.ndarray]],
    path,
    title: str,
    ylabel: str,
    level: float | None = None,
    level_label: str = "",
) -> Path:
    """Gains in dB against frequency (Hz) on a log axis, with an optional horizontal level."""
    fig, ax = plt.subplots(figsize=(7, 4))
    for label, (omega, gain) in curves.items():
        ax.semilogx(omega / (2 * np.pi), 20 * np.log10(np.maximum(gain, 1e-300)), label=label)
    if level is not None:
        ax.axhline(20 * np.log10(level), color="k", ls="--", lw=0.8, label=level_label)
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, which="both", lw=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)


def plot_bode_magnitudes(
    curves: dict[str, tuple[np.ndarray, np.ndarray]], path, title: str = "Weights (diagonal elements)"
) -> Path:
    """Figure 10: magnitude (dB) against frequency (Hz) of each named filter."""
    return _db_figure(curves, path, title, "magnitude (dB)")


def plot_sigma(
    curves: dict[str, tuple[np.ndarray, np.ndarray]], path, title: str, gamma: float | None = None
) -> Path:
    """Figures 11–14: maximum singular value (dB) against frequency (Hz), with γ if given."""
    label = "" if gamma is None else f"γ = {gamma:.4g}"
    return _db_figure(curves, path, title, "σ_max (dB)", level=gamma, level_label=label)


def plot_free_end(
    t, open_loop, closed: dict[str, np.ndarray], path, title: str = "Free-end displacement"
) -> Path:
    """Figure 18: free-end displacement without control and with each controller."""
    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.plot(t, open_loop, **_OPEN_STYLE)
    for label, values in closed.items():
        ax.plot(t, values, lw=0.9, label=f"with {label}")
    ax.set_title(title)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("displacement (m)")
    ax.legend(fontsize=8)
    return _save(fig, path)


def plot_histogram(values, nominal: float, quantity: str, title: str, path) -> Path:
    """A histogram of ``values`` with the nominal value marked."""
    fig, ax = plt.subplots(figsize=(6, 3.4))
    values = np.asarray(values, dtype=float)
    if values.size:
        ax.hist(values, bins=min(60, max(10, int(np.sqrt(values.size)))), color="tab:blue", alpha=0.8)
    if np.isfinite(nominal):
        ax.axvline(nominal, color="tab:red", lw=1.2, label=f"nominal {nominal:.4g}")
        ax.legend(fontsize=8)
    ax.set_xlabel(quantity)
    ax.set_ylabel("samples")
    ax.set_title(title, fontsize=10)
    return _save(fig, path)


def plot_mu_bounds(omega, upper, level: float | None, crossing: float | None, title: str, path) -> Path:
    """The μ upper bound against frequency (rad/s), with the level ``1/upper margin`` of a
    destabilising beam and its crossing frequency marked."""
    fig, ax = plt.subplots(figsize=(7, 3.4))
    omega, upper = np.asarray(omega, dtype=float), np.asarray(upper, dtype=float)
    shown = omega > 0
    ax.semilogx(omega[shown], upper[shown], marker=".", ms=3, lw=1.0, label="μ upper bound (D–G scalings)")
    if level is not None and np.isfinite(level) and level > 0:
        ax.axhline(level, color="tab:red", lw=1.0, ls="--", label=f"1 / upper margin = {level:.4g}")
    if crossing is not None and crossing > 0:
        ax.axvline(crossing, color="0.5", lw=0.8, ls=":", label=f"crossing {crossing:.4g} rad/s")
    ax.set_xlabel("ω (rad/s)")
    ax.set_ylabel("μ")
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=8)
    return _save(fig, path)


def plot_box_points(fields, points: dict, path, title: str = "Worst-case and destabilising beams") -> Path:
    """Points of an uncertainty box in normalised coordinates (``[-1, 1]`` per field, the box
    shaded; a destabilising beam of a scale above 1 lies outside it), one marker line per
    ``label → coordinates``."""
    fig, ax = plt.subplots(figsize=(10, 3.8))
    x = np.arange(len(fields))
    ax.axhspan(-1.0, 1.0, color="0.92", zorder=0, label="the box")
    ax.axhline(0.0, color="0.6", lw=0.6)
    markers = "osD^v<>ph*"
    for k, (label, coordinates) in enumerate(points.items()):
        marker = markers[k % len(markers)]
        ax.plot(x, np.asarray(coordinates, dtype=float), marker=marker, ls=":", lw=0.7, label=label)
    ax.set_xticks(x, list(fields), rotation=15, fontsize=8)
    ax.set_ylabel("normalised coordinate δ")
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return _save(fig, path)


def plot_mode_shapes(x, shapes, frequencies, path) -> Path:
    """The first mode shapes along the beam (unit peak), labelled by frequency."""
    fig, ax = plt.subplots(figsize=(7, 3.4))
    for shape, frequency in zip(shapes, frequencies, strict=True):
        label = "rigid" if frequency < 1e-6 * max(1.0, float(np.max(frequencies))) else f"{frequency:.4g} Hz"
        ax.plot(x, shape, marker=".", lw=1.1, label=label)
    ax.axhline(0.0, color="0.7", lw=0.6)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("displacement (unit peak)")
    ax.set_title("Mode shapes")
    ax.legend(fontsize=8)
    return _save(fig, path)


def plot_sample_rate_study(studies: dict, path) -> Path:
    """Sampled-data loop's spectral radius and free-end RMS reduction against the rate, one
    line per :class:`~smartbeam_rs.SampleRateStudy` (label → study)."""
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    for label, study in studies.items():
        rates = np.asarray(study.rates) / 1e3
        top.semilogx(rates, study.spectral_radius, "o-", lw=0.9, label=label)
        bottom.semilogx(rates, study.reduction, "o-", lw=0.9, label=label)
    top.axhline(1.0, color="0.5", lw=0.8, ls="--")
    top.set_ylabel("spectral radius")
    top.set_title("Sampled-data loop against the sample rate")
    top.legend(fontsize=8)
    bottom.set_xlabel("sample rate (kHz)")
    bottom.set_ylabel("free-end RMS reduction (%)")
    return _save(fig, path)


def plot_ranking_along_beam(centres, score, marked, quantity: str, title: str, path) -> Path:
    """A score per element along the beam (bars at the element centres, m), ``marked``
    positions highlighted (e.g. the best layout's pairs)."""
    fig, ax = plt.subplots(figsize=(7, 3.4))
    centres = np.asarray(centres, dtype=float)
    width = 0.8 * (centres[1] - centres[0]) if centres.size > 1 else 0.8 * max(abs(centres[0]), 1.0)
    ax.bar(centres, np.asarray(score, dtype=float), width=width, color="tab:blue", alpha=0.8)
    for x in np.asarray(marked, dtype=float):
        ax.axvline(x, color="tab:red", lw=1.2)
    ax.set_xlabel("element centre along the beam (m)")
    ax.set_ylabel(quantity, fontsize=8)
    ax.set_title(title, fontsize=10)
    return _save(fig, path)
