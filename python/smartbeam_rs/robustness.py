r"""Robustness of a design under parametric uncertainty: Monte Carlo and the worst case.

For a beam, a controller :math:`u = K(s)\,y` and an :class:`~smartbeam_rs.Uncertainty`
box, every point of the box is a beam; closing the loop around its plant gives

* the **stability** of the loop :math:`\dot x = A x + B u,\ y = C x` with :math:`K`, and
  its spectral abscissa :math:`\alpha = \max \mathrm{Re}\,\lambda` (stable iff
  :math:`\alpha < 0`);
* the **performance** :math:`\|F_l(P, K)\|_\infty` on the weighted generalized plant
  :math:`P` of that beam (the weights the controller was designed with);
* for each load, the free-end RMS **reduction** of a closed-loop simulation against the
  same beam without control, and the peak voltage.

:func:`monte_carlo` evaluates independent uniform samples (in chunks that any
``concurrent.futures.Executor`` can run: the work items are plain picklable data);
:func:`worst_case` maximises the norm over the box from several starts and certifies the
maximiser by recomputing its norm through the public pipeline
(``assemble → plant → generalized_plant → lft → hinf_norm``).
"""

from __future__ import annotations

import dataclasses
import math
from concurrent.futures import Executor
from dataclasses import dataclass, field

import numpy as np
import scipy.optimize

from ._executor import run_chunks
from ._validate import integer, positive_number
from .analysis import loop_matrix
from .beam import Beam
from .controller import Controller, as_controller
from .errors import InputError
from .loads import Load
from .loop_stack import LoopStack
from .noise import PAPER_NOISE, Noise
from .norms import hinf_norm
from .plant import design_outputs, lft_matrices
from .progress import as_callback
from .simulate import checked_method
from .uncertainty import Uncertainty
from .weights import Weights, generalized_plant

#: Samples per work item handed to an executor.
CHUNK_SIZE = 250


@dataclass(frozen=True, eq=False)
class Evaluation:
    """What is known of one closed loop (see the module notes)."""

    stable: bool
    spectral_abscissa: float
    norm: float
    peak_frequency: float
    reduction: dict = field(default_factory=dict)
    max_voltage: dict = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class Study:
    """Everything a sample's evaluation needs besides the beam: plain, picklable data.

    Attributes
    ----------
    controller : Controller
    weights : Weights or None
        ``None``: :meth:`Weights.paper` sized for each sample's plant.
    outputs, n_modes
        How each sample's plant is built (``fe.plant(n_modes=…, outputs=…)``).
    loads : dict of str to Load
        Simulated under each, with and without control.
    dt, noise, v_max
        Simulation settings; each run lasts as long as its load.
    method : str
        The simulations' ``method`` (:func:`~smartbeam_rs.simulate`); ``"zoh"`` runs the stable
        loops of a chunk as one batch, the others one by one.
    stack : LoopStack or None
        The nominal beam's shared parts: the loops of beams it covers are evaluated together
        (:mod:`smartbeam_rs.loop_stack`).
    """

    controller: Controller
    weights: Weights | None = None
    outputs: str | list = "displacement"
    n_modes: int | None = None
    loads: dict = field(default_factory=dict)
    dt: float = 1e-5
    noise: Noise | None = None
    v_max: float = 500.0
    method: str = "zoh"
    stack: LoopStack | None = None

    def evaluate_many(self, beams: list) -> list[Evaluation]:
        """The loops of ``beams``: their norms together by the :attr:`stack` where it covers them
        all, else one by one (:meth:`evaluate`); the simulations of the stable ones under each
        load, with ``method="zoh"`` in one batch (:func:`~smartbeam_rs.simulate_batch`'s
        kernel, which gives what one-by-one runs give), with another method one by one (the
        batch kernel holds the command over each step)."""
        stack = self.stack
        if not self.loads:
            if stack is not None and all(stack.covers(b) for b in beams):
                return stack.evaluate(beams)
            return [self.evaluate(beam) for beam in beams]
        loops = dataclasses.replace(self, loads={}).evaluate_many(beams)
        stable = [i for i, e in enumerate(loops) if e.stable]
        reductions = {name: np.full(len(beams), math.nan) for name in self.loads}
        voltages = {name: np.full(len(beams), math.nan) for name in self.loads}
        if self.method == "zoh" and stable:
            plants = self._stacked_plants([beams[i] for i in stable])
            for name, load in self.loads.items():
                batch = self._simulate(plants, load)
                reductions[name][stable] = batch.reduction("rms")[:, 0]
                voltages[name][stable] = batch.max_voltage
        else:
            for i in stable:
                plant = beams[i].assemble().plant(n_modes=self.n_modes, outputs=self.outputs)
                for name, (r, v) in self._simulations(plant).items():
                    reductions[name][i], voltages[name][i] = r, v
        return [
            dataclasses.replace(
                e,
                reduction={name: float(r[i]) for name, r in reductions.items()},
                max_voltage={name: float(v[i]) for name, v in voltages.items()},
            )
            for i, e in enumerate(loops)
        ]

    def _stacked_plants(self, beams: list) -> tuple:
        """``(a plant, [A, B, G, C] stacked, the free-end rows of the node maps stacked)`` of
        ``beams``, from each beam's own plant (as :meth:`evaluate` builds it, so that the
        simulations are those of one-by-one runs)."""
        plants = [b.assemble().plant(n_modes=self.n_modes, outputs=self.outputs) for b in beams]
        stack = [np.stack([getattr(p, name) for p in plants]) for name in ("A", "B", "G", "C")]
        return plants[0], stack, np.stack([p.displacement_map[[-1]] for p in plants])

    def _simulate(self, plants: tuple, load: Load):
        """The batch of the stacked plants' closed and open loops under ``load`` (free end)."""
        from .batch import _run
        from .simulate import _loop_arguments

        plant, stack, tip = plants
        K, limits, n_steps, dt = _loop_arguments(
            plant, self.controller, load, load.duration, self.dt, self.noise, self.v_max, "zoh", "auto"
        )
        settings = dict(v_max=limits, dt=dt, method="zoh", noise=self.noise, step_form="auto")
        node = np.array([plant.displacement_map.shape[0] - 1])
        return _run(stack, tip, K, settings, load, n_steps, True, 1, node)

    def evaluate(self, beam: Beam) -> Evaluation:
        """The loop of ``beam`` with the controller, by the public pipeline."""
        plant = beam.assemble().plant(n_modes=self.n_modes, outputs=self.outputs)
        K = self.controller
        if (K.nu, K.ny) != (plant.nu, plant.ny):
            raise InputError(
                f"controller: maps {K.ny} measurements to {K.nu} inputs, but the beam's plant has "
                f"{plant.ny} outputs and {plant.nu} actuators"
            )
        A = loop_matrix(plant, K)
        alpha = float(np.max(np.linalg.eigvals(A).real)) if A.size else -math.inf
        P = generalized_plant(plant, self.weights)
        result = hinf_norm(lft_matrices(P, K))
        runs = self._simulations(plant) if alpha < 0 else dict.fromkeys(self.loads, (math.nan, math.nan))
        reductions = {name: r for name, (r, _) in runs.items()}
        voltages = {name: v for name, (_, v) in runs.items()}
        return Evaluation(
            alpha < 0, alpha, float(result.value), float(result.peak_frequency), reductions, voltages
        )

    def _simulations(self, plant) -> dict:
        """``{load: (free-end RMS reduction %, peak voltage V)}`` of ``plant``'s closed loop, one
        simulation after another (open and closed loop under each load)."""
        from .simulate import reduction, simulate

        def run(controller, load: Load):
            return simulate(
                plant, controller, load, load.duration, self.dt, self.noise, self.v_max, method=self.method
            )

        out = {}
        for name, load in self.loads.items():
            open_loop, closed = run(None, load), run(self.controller, load)
            out[name] = (
                reduction(open_loop, closed, node=-1, metric="rms"),
                float(np.max(np.abs(closed.voltage))),
            )
        return out


def evaluate_chunk(work: tuple[Study, list]) -> list[Evaluation]:
    """One work item of :func:`monte_carlo`: ``(study, beams) ↦ evaluations`` (module level, so
    process pools and Dask workers can import it)."""
    study, beams = work
    return study.evaluate_many(beams)


@dataclass(frozen=True, eq=False)
class MonteCarloResult:
    """The closed loops of a set of beams (see :func:`monte_carlo`).

    Attributes
    ----------
    beams : list of Beam
    fields : tuple of str
        The uncertain fields.
    coordinates : ndarray, shape (n, len(fields))
        Normalised coordinates of each beam in the box (``[-1, 1]``).
    stable : ndarray of bool, shape (n,)
    spectral_abscissa : ndarray, shape (n,)
        Of the loop beam + controller (1/s).
    norms : ndarray, shape (n,)
        ``‖F_l(P, K)‖∞`` of each sample (``inf`` where unstable).
    peak_frequencies : ndarray, shape (n,)
    reduction, max_voltage : dict of str to ndarray
        Per load: free-end RMS reduction (%) and peak voltage (V) of each sample
        (NaN where unstable).
    nominal : Evaluation
        The nominal beam's loop.
    """

    beams: list
    fields: tuple
    coordinates: np.ndarray
    stable: np.ndarray
    spectral_abscissa: np.ndarray
    norms: np.ndarray
    peak_frequencies: np.ndarray
    reduction: dict
    max_voltage: dict
    nominal: Evaluation

    @property
    def n(self) -> int:
        """Number of samples."""
        return len(self.beams)

    def summary(self) -> str:
        """A Markdown table: stability, the norm's and the reductions' spread."""
        finite = self.norms[np.isfinite(self.norms)]
        rows = [
            "| quantity | nominal | min | median | 95 % | max |",
            "| --- | --- | --- | --- | --- | --- |",
            f"| stable samples | — | — | — | — | {int(self.stable.sum())} of {self.n} |",
        ]
        if finite.size:
            q = np.percentile(finite, [0, 50, 95, 100])
            worst = "∞" if finite.size < self.n else f"{q[3]:.4g}"
            rows.append(
                f"| ‖T_zw‖∞ | {self.nominal.norm:.4g} | {q[0]:.4g} | {q[1]:.4g} | {q[2]:.4g} | {worst} |"
            )
        for name, values in self.reduction.items():
            v = values[np.isfinite(values)]
            if v.size:
                q = np.percentile(v, [0, 50, 5, 100])
                rows.append(
                    f"| free-end RMS reduction, {name} (%) | {self.nominal.reduction[name]:.1f} | {q[0]:.1f} "
                    f"| {q[1]:.1f} | {q[2]:.1f} (5 %) | {q[3]:.1f} |"
                )
        for name, values in self.max_voltage.items():
            v = values[np.isfinite(values)]
            if v.size:
                q = np.percentile(v, [0, 50, 95, 100])
                rows.append(
                    f"| max \\|V\\|, {name} (V) | {self.nominal.max_voltage[name]:.3g} "
                    f"| {q[0]:.3g} | {q[1]:.3g} | {q[2]:.3g} | {q[3]:.3g} |"
                )
        return "\n".join(rows) + "\n"

    def figures(self, folder, prefix: str = "robustness") -> list:
        """Histograms of the norms and of the reductions, written into ``folder``; their paths."""
        from pathlib import Path

        from .report.figures import plot_histogram

        folder = Path(folder)
        paths = [
            plot_histogram(
                self.norms[np.isfinite(self.norms)],
                self.nominal.norm,
                "‖T_zw‖∞ (weighted)",
                f"{self.n} samples, {int(self.stable.sum())} stable",
                folder / f"{prefix}_norms.png",
            )
        ]
        for name, values in self.reduction.items():
            paths.append(
                plot_histogram(
                    values[np.isfinite(values)],
                    self.nominal.reduction[name],
                    f"free-end RMS reduction under {name} (%)",
                    f"{self.n} samples",
                    folder / f"{prefix}_reduction_{_slug(name)}.png",
                )
            )
        return paths


def _slug(name: str) -> str:
    return "".join(ch if ch.isalnum() else "_" for ch in name).strip("_").lower()


def _study(beam, controller, weights, loads, outputs, n_modes, dt, noise, v_max) -> Study:
    if not isinstance(beam, Beam):
        raise InputError(f"beam: expected a smartbeam_rs.Beam, got {type(beam).__name__}")
    K = as_controller(controller)
    outputs = design_outputs(controller, outputs)
    if weights is None:
        plant = getattr(controller, "plant", None)
        weights = getattr(plant, "weights", None)
    if weights is not None and not isinstance(weights, Weights):
        raise InputError(f"weights: expected a Weights or None, got {type(weights).__name__}")
    return Study(
        controller=K,
        weights=weights,
        outputs=outputs,
        n_modes=n_modes,
        loads=_loads(loads),
        dt=positive_number("dt", dt),
        noise=noise,
        v_max=v_max,
    )


def _loads(loads) -> dict:
    if isinstance(loads, Load):
        loads = (loads,)
    if isinstance(loads, dict):
        items = list(loads.items())
    else:
        items = [(getattr(load, "name", f"load {i}"), load) for i, load in enumerate(loads)]
    for name, load in items:
        if not isinstance(load, Load):
            raise InputError(f"loads: {name!r} is not a smartbeam_rs.Load ({type(load).__name__})")
    names = [name for name, _ in items]
    twice = sorted({name for name in names if names.count(name) > 1})
    if twice:
        raise InputError(
            f"loads: two loads are named {twice[0]!r} (results are keyed by name): pass a dict "
            "{name: load} with distinct names"
        )
    return dict(items)


def _nominal_loop(study: Study, beam: Beam) -> Evaluation:
    nominal = study.evaluate(beam)
    if not nominal.stable:
        raise InputError(
            f"controller: the nominal closed loop is unstable (spectral abscissa "
            f"{nominal.spectral_abscissa:.4g} 1/s, closed around the {study.outputs!r} measurements; a "
            "controller designed on others needs outputs=...); robustness of an unstable design is undefined"
        )
    return nominal


def monte_carlo(
    beam: Beam,
    controller,
    unc: Uncertainty,
    n: int = 10_000,
    seed: int = 0,
    weights: Weights | None = None,
    loads=(),
    executor: Executor | None = None,
    beams=None,
    *,
    outputs=None,
    n_modes: int | None = None,
    dt: float = 1e-5,
    noise: Noise | None = PAPER_NOISE,
    v_max: float = 500.0,
    method: str = "zoh",
    chunk_size: int = CHUNK_SIZE,
    progress=None,
) -> MonteCarloResult:
    r"""Close the loop around ``n`` random beams of the box and measure each.

    Parameters
    ----------
    beam : Beam
        The nominal beam.
    controller : Controller, HinfDesign, or anything :func:`~smartbeam_rs.as_controller` takes
        ``u = K(s) y``.
    unc : Uncertainty
    n, seed : int
        Number of samples (:meth:`Uncertainty.sample`) and their seed.
    weights : Weights, optional
        Weights of the generalized plant of each sample. Default: those the design was
        made with (``controller.plant.weights`` of an :class:`~smartbeam_rs.HinfDesign`),
        else :meth:`Weights.paper` sized for the plant.
    loads : Load, sequence of Load or dict of str to Load
        Each sample is simulated under each load, with and without control.
    executor : concurrent.futures.Executor, optional
        Runs the work items (chunks of ``chunk_size`` beams); e.g. a process pool or
        ``distributed.Client(...).get_executor()``. Default: a thread pool on this machine.
    beams : list of Beam, optional
        Evaluate exactly these beams instead of sampling (``n`` and ``seed`` ignored).
    outputs, n_modes
        How each sample's plant is built, as for :meth:`FEModel.plant` (the controller's
        plant). ``outputs`` defaults to the measurements the design was made on when
        ``controller`` is a design (its generalized plant's ``outputs``; a bare
        :class:`~smartbeam_rs.Controller` does not know them), else ``"displacement"``.
    dt, noise, v_max
        Simulation step (s), measurement noise (default :meth:`Noise.paper`; ``None``: none,
        as for :func:`~smartbeam_rs.simulate`), actuator limit.
    method : {"zoh", "rk4", "continuous"}
        How the loads are simulated (:func:`~smartbeam_rs.simulate`): ``"continuous"`` for a
        controller faster than ``1/dt`` (a near-optimal H∞ design), which a held command can
        destabilise; ``"zoh"`` runs each chunk's loops as one batch.
    chunk_size : int
    progress : bool or callable(done, total), optional

    Returns
    -------
    MonteCarloResult

    Raises
    ------
    InputError
        Bad arguments (see :class:`Uncertainty`), a controller that does not fit the
        beam's plant, or an unstable nominal loop — all before any sampling.

    Examples
    --------
    >>> import smartbeam_rs as sb
    >>> beam = sb.Beam.paper()
    >>> design = sb.hinfsyn(sb.generalized_plant(beam.assemble().plant()))
    >>> mc = sb.monte_carlo(beam, design, sb.Uncertainty({"youngs_modulus": 0.1}), n=20, seed=1)
    >>> bool(mc.stable.all()), mc.norms.shape
    (True, (20,))
    """
    if not isinstance(unc, Uncertainty):
        raise InputError(f"unc: expected a smartbeam_rs.Uncertainty, got {type(unc).__name__}")
    study = _study(beam, controller, weights, loads, outputs, n_modes, dt, noise, v_max)
    study = dataclasses.replace(study, method=checked_method(method))
    chunk_size = integer("chunk_size", chunk_size, minimum=1)
    if beams is None:
        n = integer("n", n, minimum=1)
        seed = integer("seed", seed, minimum=0)
        unc.ranges(beam)  # refuses a bad box before the nominal design is checked
        nominal = _nominal_loop(study, beam)
        beams = unc.sample(beam, n, seed)
    else:
        beams = list(beams)
        if not beams or not all(isinstance(b, Beam) for b in beams):
            raise InputError("beams: expected a non-empty list of smartbeam_rs.Beam")
        nominal = _nominal_loop(study, beam)
    stack = LoopStack.build(beam, study.controller, study.weights, study.outputs, n_modes)
    study = dataclasses.replace(study, stack=stack)
    report = as_callback(progress, "monte carlo")
    evaluations = _run(study, beams, executor, chunk_size, report)
    loads_names = list(study.loads)
    return MonteCarloResult(
        beams=beams,
        fields=unc.fields,
        coordinates=unc.coordinates_of(beam, beams),
        stable=np.array([e.stable for e in evaluations]),
        spectral_abscissa=np.array([e.spectral_abscissa for e in evaluations]),
        norms=np.array([e.norm for e in evaluations]),
        peak_frequencies=np.array([e.peak_frequency for e in evaluations]),
        reduction={k: np.array([e.reduction[k] for e in evaluations]) for k in loads_names},
        max_voltage={k: np.array([e.max_voltage[k] for e in evaluations]) for k in loads_names},
        nominal=nominal,
    )


def _run(study: Study, beams: list, executor, chunk_size: int, report) -> list[Evaluation]:
    """The evaluations of ``beams`` in order, chunk by chunk on ``executor``."""
    return run_chunks(evaluate_chunk, study, beams, executor, chunk_size, report)


@dataclass(frozen=True, eq=False)
class WorstCase:
    """The largest ``‖T_zw‖∞`` found in the box (see :func:`worst_case`).

    Attributes
    ----------
    value : float
        ``‖F_l(P, K)‖∞`` at :attr:`beam`, recomputed by the public pipeline (``inf``:
        the loop is unstable there).
    beam : Beam
        Where it is reached.
    frequency : float
        Its peak frequency (rad/s).
    coordinates : ndarray
        Normalised coordinates of :attr:`beam` in the box.
    nominal : float
        The nominal beam's norm.
    evaluations : int
        Closed loops evaluated by the search.
    """

    value: float
    beam: Beam
    frequency: float
    coordinates: np.ndarray
    nominal: float
    evaluations: int


def worst_case(
    beam: Beam,
    controller,
    unc: Uncertainty,
    weights: Weights | None = None,
    seed: int = 0,
    starts: int = 6,
    *,
    outputs=None,
    n_modes: int | None = None,
) -> WorstCase:
    r"""The largest ``‖T_zw‖∞`` over the box, by a multi-start local maximiser.

    The norm is a function :math:`f(\delta)` of the normalised coordinates
    :math:`\delta \in [-1, 1]^p`. Candidate starts — the centre, the corners (all
    :math:`2^p` for :math:`p \le 5`, else ``4p`` seeded ones) and ``starts`` seeded
    random points — are evaluated; from the ``starts`` best, L-BFGS-B maximises
    :math:`f` within the box (finite-difference gradients; :math:`f` is smooth almost
    everywhere), then a compass search polishes the best end point, which is robust where
    the peak switches frequency and :math:`f` has a kink. An unstable loop met anywhere
    ends the search with ``value = inf``. The result is certified by recomputing the norm
    at the returned beam through the public pipeline.

    Parameters
    ----------
    beam, controller, unc, weights
        As in :func:`monte_carlo`.
    seed : int
        Seed of the random starts.
    starts : int
        Number of local maximisations (and of random candidate starts).
    outputs, n_modes
        As in :func:`monte_carlo`.

    Returns
    -------
    WorstCase

    Raises
    ------
    InputError
        As :func:`monte_carlo`.
    """
    if not isinstance(unc, Uncertainty):
        raise InputError(f"unc: expected a smartbeam_rs.Uncertainty, got {type(unc).__name__}")
    study = _study(beam, controller, weights, (), outputs, n_modes, 1e-5, None, 500.0)
    seed = integer("seed", seed, minimum=0)
    starts = integer("starts", starts, minimum=1)
    unc.ranges(beam)
    nominal = _nominal_loop(study, beam)
    p = len(unc.fields)
    cache: dict[tuple, Evaluation] = {}

    def loop(delta) -> Evaluation:
        key = tuple(np.round(np.clip(delta, -1.0, 1.0), 15))
        if key not in cache:
            cache[key] = study.evaluate(unc.beam_at(beam, np.array(key)))
        return cache[key]

    def value(delta) -> float:
        e = loop(delta)
        return math.inf if not e.stable else e.norm

    rng = np.random.default_rng(seed)
    candidates = [np.zeros(p)]
    if p <= 5:
        candidates += [np.array(c, dtype=float) for c in np.ndindex(*(2,) * p)]
        candidates[1:] = [2 * c - 1 for c in candidates[1:]]
    else:
        candidates += list(rng.choice([-1.0, 1.0], size=(4 * p, p)))
    candidates += list(rng.uniform(-1, 1, size=(starts, p)))
    ranked = sorted(candidates, key=lambda d: -value(d))
    best = ranked[0]
    if math.isfinite(value(best)):
        for start in ranked[:starts]:
            result = scipy.optimize.minimize(
                lambda d: -value(d), start, method="L-BFGS-B", bounds=[(-1.0, 1.0)] * p,
                options={"maxiter": 50, "eps": 1e-7},
            )  # fmt: skip
            if not math.isfinite(value(result.x)):
                best = np.clip(result.x, -1, 1)
                break
            if value(result.x) > value(best):
                best = np.clip(result.x, -1, 1)
        best = _compass(value, best) if math.isfinite(value(best)) else best
    worst_beam = unc.beam_at(beam, best)
    certified = study.evaluate(worst_beam)
    return WorstCase(
        value=math.inf if not certified.stable else certified.norm,
        beam=worst_beam,
        frequency=certified.peak_frequency,
        coordinates=np.clip(best, -1.0, 1.0),
        nominal=nominal.norm,
        evaluations=len(cache) + 1,
    )


def _compass(value, x, step: float = 0.125, minimum: float = 1e-4) -> np.ndarray:
    """Coordinate (compass) search for a maximum of ``value`` in ``[-1, 1]^p`` from ``x``."""
    x = np.array(x, dtype=float)
    fx = value(x)
    while step >= minimum and math.isfinite(fx):
        improved = False
        for i in range(x.size):
            for sign in (1.0, -1.0):
                y = x.copy()
                y[i] = np.clip(y[i] + sign * step, -1.0, 1.0)
                fy = value(y)
                if fy > fx:
                    x, fx, improved = y, fy, True
                    break
        if not improved:
            step /= 2
    return x
