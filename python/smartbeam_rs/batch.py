r"""Many closed loops of one controller in one call: per-loop metrics instead of histories.

A Monte Carlo over uncertain beams simulates every sample's loop (and its open loop) under
the same load with the same controller. :func:`simulate_batch` runs all of them in the Rust
core (``rust/src/sim/batch.rs``) across threads with the GIL released and keeps, instead of
each loop's history, running accumulators over its samples :math:`k = 0, \dots, N`
(:math:`N = \lceil t_{final}/h \rceil`, every step kept):

.. math::

    \mathrm{RMS}_j = \sqrt{\tfrac{1}{N+1} \textstyle\sum_k s_{j,k}^2}, \qquad
    \mathrm{peak}_j = \max_k |s_{j,k}|, \qquad
    V_{max} = \max_{k,i} |u_{k,i}|,

for the displacement :math:`s_j` of each requested node, and the same for the open loop
(:math:`u \equiv 0`) of each plant, so that the free-end RMS reduction is
:math:`100\,(1 - \mathrm{RMS}^{closed}/\mathrm{RMS}^{open})`. Each loop is exactly the one
:func:`~smartbeam_rs.simulate` runs (same discretisation, coordinates and step; the sums
are compensated), so the metrics equal those of one-by-one runs to rounding. Loops in modal
coordinates run eight at a time side by side in the SIMD lanes, one loop per lane, each lane
doing its own loop's arithmetic in the order of a single run (bit for bit with AVX2/FMA). The
NumPy twin is :func:`smartbeam_rs.reference.sim.simulate_batch`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from . import _core
from ._validate import integer
from .errors import InputError, NumericalError
from .loads import Load
from .noise import Noise
from .plant import Plant
from .simulate import _loop_arguments


@dataclass(frozen=True, eq=False)
class BatchResult:
    """Per-loop metrics of :func:`simulate_batch` (loop ``i`` is ``plants[i]``).

    Attributes
    ----------
    nodes : ndarray of int, shape (r,)
        The displacement rows (nodes) measured.
    samples : int
        Samples per loop, :math:`N + 1`.
    rms, peak : ndarray, shape (n, r)
        Closed-loop RMS and peak :math:`|\\cdot|` of each node's displacement (m).
    peak_voltage : ndarray, shape (n, n_actuators)
        Closed-loop :math:`\\max_k |u_{k,i}|` of each actuator (V).
    open_rms, open_peak : ndarray, shape (n, r), or None
        The same for each plant's open loop (``open_loop=True``).
    """

    nodes: np.ndarray
    samples: int
    rms: np.ndarray
    peak: np.ndarray
    peak_voltage: np.ndarray
    open_rms: np.ndarray | None
    open_peak: np.ndarray | None

    @property
    def max_voltage(self) -> np.ndarray:
        """:math:`\\max_{k,i} |u_{k,i}|` of each loop (V), shape (n,)."""
        return np.max(self.peak_voltage, axis=1)

    def reduction(self, metric: str = "rms") -> np.ndarray:
        """Vibration reduction of each loop and node in percent, :math:`100\\,(1 - m_{closed}/m_{open})`
        (as :func:`~smartbeam_rs.reduction` of the two runs), shape (n, r).

        Parameters
        ----------
        metric : {"rms", "peak"}

        Raises
        ------
        InputError
            An unknown metric, or a result without open loops.
        """
        if metric not in ("rms", "peak"):
            raise InputError(f"metric: must be 'rms' or 'peak', got {metric!r}")
        if self.open_rms is None or self.open_peak is None:
            raise InputError("metric: this batch ran no open loops (open_loop=False)")
        closed, reference = (self.rms, self.open_rms) if metric == "rms" else (self.peak, self.open_peak)
        return 100.0 * (1.0 - closed / reference)


def simulate_batch(
    plants: Sequence[Plant],
    controller,
    load: Load,
    t_final: float,
    dt: float,
    noise: Noise | None = None,
    v_max=500.0,
    method: str = "zoh",
    nodes=-1,
    open_loop: bool = True,
    step_form: str = "auto",
    threads: int | None = None,
) -> BatchResult:
    r"""Close the loop of every plant with one controller under one load; metrics only.

    Parameters
    ----------
    plants : sequence of Plant
        The loops' plants, all with the same sizes (states, actuators, outputs, load channels).
    controller, load, t_final, dt, noise, v_max, method, step_form
        As in :func:`~smartbeam_rs.simulate` (a continuous controller; every step kept).
    nodes : int or sequence of int
        Displacement rows (``plant.displacement_map``) to measure; ``-1`` is the tip.
    open_loop : bool
        Also run each plant without control (:math:`u = 0`), for the reductions.
    threads : int, optional
        Worker threads (default: the available cores).

    Returns
    -------
    BatchResult

    Raises
    ------
    InputError
        As :func:`~smartbeam_rs.simulate` for the first plant, plants of different sizes, a
        discrete controller, a bad node index or thread count — before any work.
    NumericalError
        A loop diverged (named by its index).

    Examples
    --------
    >>> import smartbeam_rs as sb
    >>> beam = sb.Beam.paper()
    >>> plants = [b.assemble().plant() for b in sb.Uncertainty({"density": 0.1}).sample(beam, 3, 0)]
    >>> load = sb.loads.wind(beam.assemble(), duration=0.02, dt=1e-3)
    >>> batch = sb.simulate_batch(plants, sb.paper_controller(), load, t_final=0.02, dt=1e-5)
    >>> batch.reduction().shape, batch.max_voltage.shape
    ((3, 1), (3,))
    """
    plants = list(plants)
    if not plants or not all(isinstance(p, Plant) for p in plants):
        raise InputError("plants: expected a non-empty sequence of smartbeam_rs.Plant")
    first = plants[0]
    controller, limits, n_steps, dt = _loop_arguments(
        first, controller, load, t_final, dt, noise, v_max, method, step_form
    )
    if controller.dt > 0:
        raise InputError(
            "controller: simulate_batch runs continuous controllers; use simulate for a discrete one"
        )
    sizes = (first.n_states, first.nu, first.ny, first.nd, first.displacement_map.shape[0])
    for i, plant in enumerate(plants):
        if (plant.n_states, plant.nu, plant.ny, plant.nd, plant.displacement_map.shape[0]) != sizes:
            raise InputError(
                f"plants: plant {i} has other sizes than plant 0 (states, actuators, outputs, loads)"
            )
    rows = _node_rows(nodes, sizes[4])
    threads = None if threads is None else integer("threads", threads, minimum=1)
    return _run(
        [np.stack([getattr(p, name) for p in plants]) for name in ("A", "B", "G", "C")],
        np.stack([p.displacement_map[rows] for p in plants]),
        controller,
        dict(v_max=limits, dt=dt, method=method, noise=noise, step_form=step_form),
        load,
        n_steps,
        open_loop,
        threads,
        rows,
    )


def _node_rows(nodes, count: int) -> np.ndarray:
    """The displacement rows ``nodes`` names (an index or a sequence of them), checked."""
    values = np.atleast_1d(np.asarray(nodes))
    if values.ndim != 1 or values.size == 0 or not np.issubdtype(values.dtype, np.integer):
        raise InputError(f"nodes: expected a node index or a non-empty sequence of them, got {nodes!r}")
    if np.any(values < -count) or np.any(values >= count):
        raise InputError(f"nodes: the plants have {count} nodes, got {nodes!r}")
    return np.where(values < 0, values + count, values).astype(np.intp)


def _run(stack, metric_maps, controller, settings, load, n_steps, open_loop, threads, rows) -> BatchResult:
    """The Rust batch on stacked plant matrices ``[A, B, G, C]`` and metric maps (checked arguments)."""
    noise = settings["noise"]
    A, B, G, C = (np.ascontiguousarray(m, dtype=float) for m in stack)
    samples, sum_squares, peak, peak_voltage, open_sum_squares, open_peak, errors = _core.simulate_batch(
        a=A,
        b=B,
        g=G,
        c=C,
        metric_map=np.ascontiguousarray(metric_maps, dtype=float),
        ak=controller.A,
        bk=controller.B,
        ck=controller.C,
        dk=controller.D,
        v_max=settings["v_max"],
        dt=settings["dt"],
        method=settings["method"],
        noise=None if noise is None else (noise.relative, noise.absolute, noise.seed),
        load_t=load.t,
        load_forces=load.forces,
        n_steps=n_steps,
        open_loop=open_loop,
        step_form=settings["step_form"],
        threads=threads,
    )
    for i, error in enumerate(errors):
        if error:
            raise NumericalError(f"plants[{i}]: {error}")
    return BatchResult(
        nodes=rows,
        samples=samples,
        rms=np.sqrt(sum_squares / samples),
        peak=peak,
        peak_voltage=peak_voltage,
        open_rms=np.sqrt(open_sum_squares / samples) if open_loop else None,
        open_peak=open_peak if open_loop else None,
    )
