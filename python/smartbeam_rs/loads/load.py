r"""The :class:`Load` object and how a load is shared among the nodes.

A load acts on the displacement DOFs of the free nodes with per-node weights: the tip
only (``"tip"``), equal (``"uniform"``), growing away from the clamp as :math:`x_i/L`
(``"linear"``), or explicit weights.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._validate import fits_in_memory, real_array, real_matrix, real_vector
from ..errors import InputError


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
        time = real_array("time", time)
        if np.any(np.isnan(time)):
            raise InputError("time: contains NaN")
        index = np.searchsorted(self.t, time, side="right") - 1
        if np.any(index < 0):
            raise InputError(f"time: before the first sample at t = {self.t[0]}")
        return self.forces[index]

    def __repr__(self) -> str:
        return (
            f"Load(name={self.name!r}, n_samples={self.n_samples}, n_dof={self.n_dof}, "
            f"duration={self.duration:g} s)"
        )


def node_weights(fe, distribution, default_name: str) -> np.ndarray:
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


def sample_times(duration: float, dt: float, bytes_per_sample: float) -> np.ndarray:
    """The sample times ``0, dt, 2 dt, …`` up to ``duration`` (validated ``> 0``).

    Refuses, naming ``duration``, a record whose samples (``bytes_per_sample`` each, for
    everything the caller builds from them) do not fit in the available memory.
    """
    if not duration / dt < 2**62:
        raise InputError(
            f"duration: a record of duration / dt = {duration:g} s / {dt:g} s samples is too long "
            "to count; shorten duration or raise dt"
        )
    count = math.floor(duration / dt + 1e-9) + 1
    fits_in_memory(
        "duration",
        count,
        bytes_per_sample,
        f"a record of {count:.4g} samples (duration {duration:g} s at dt = {dt:g} s)",
        "shorten duration or raise dt",
    )
    return dt * np.arange(count)


def nodal_forces(fe, weights: np.ndarray, history: np.ndarray, source: str) -> np.ndarray:
    """Forces ``history[j]·weights[i]`` on the displacement DOFs, zero on the rotations.

    Refuses forces that overflow the float range, naming ``source`` (the argument the
    history comes from).
    """
    forces = np.zeros((history.size, fe.n_dof))
    with np.errstate(over="ignore", invalid="ignore"):
        forces[:, fe.displacement_dofs] = history[:, None] * weights[None, :]
    if not np.isfinite(forces).all():
        raise InputError(f"{source}: the nodal forces it gives (times the distribution) overflow")
    return forces


def load_bytes_per_sample(fe) -> int:
    """Memory per sample of a :class:`Load` on ``fe`` while it is built: the forces twice
    (built, then validated), the time and one history value."""
    return 8 * (2 * fe.n_dof + 2)


def tributary_lengths(fe) -> np.ndarray:
    """Half of each adjacent element, at every node of the model (supports carry theirs away)."""
    element = np.diff(fe.mesh.positions)
    lengths = np.zeros(element.size + 1)
    lengths[1:] += element / 2
    lengths[:-1] += element / 2
    return lengths[fe.nodes]
