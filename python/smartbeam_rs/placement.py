r"""Placement of sensor/actuator pairs: every layout designed, certified and ranked.

A layout puts ``n_pairs`` of the paper's sensor/actuator pairs on distinct elements of the
beam's uniform mesh, chosen among the candidates: :math:`\binom{c}{n_{pairs}}` layouts. For
each, the plant of the beam with those patches (the piezo-sensor voltages measured,
``outputs="sensor"``) is weighted by **the same** weights — the requirement on the free-end
displacement (:attr:`Plant.tip_map`, the performance output), the loads, the voltage price, the
sensor noise — so that the optimal levels compare across layouts:

.. math:: \gamma(\ell) = \min_K \|F_l(P_\ell, K)\|_\infty ,

designed by :func:`~smartbeam_rs.hinfsyn` (or :func:`~smartbeam_rs.hifoo`) and certified by
recomputing the closed-loop norm through the public pipeline (the robustness study's
evaluation: ``assemble → plant → generalized_plant → lft → hinf_norm``), which also simulates
the loads with and without control for the free-end RMS reductions.

The layouts are evaluated in chunks on any ``concurrent.futures.Executor`` (the work items
are plain picklable data; by default a process pool of this machine's cores); the result
does not depend on the executor.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import time
from concurrent.futures import Executor, ProcessPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from ._executor import run_chunks
from ._validate import integer, positive_number
from .beam import Beam
from .design import certifies
from .errors import InputError, NumericalError
from .noise import PAPER_NOISE, Noise
from .progress import as_callback
from .robustness import Study, _loads, _slug
from .simulate import checked_method
from .weights import Weights, generalized_plant

#: Layouts per work item handed to an executor.
CHUNK_SIZE = 8
#: The design methods.
DESIGNS = ("hinfsyn", "hifoo")


@dataclass(frozen=True, eq=False)
class Layout:
    """One layout's design (see :func:`placement_study`).

    Attributes
    ----------
    elements : tuple of int
        The elements carrying a pair, ascending.
    positions : tuple of float
        Their centres along the beam (m).
    gamma : float
        The level the design certifies (``inf``: no design).
    closed_loop_norm : float
        ``‖F_l(P, K)‖∞`` recomputed by the public pipeline.
    certified : bool
        The recomputed norm is within the design's certificate.
    order : int
        Controller order.
    reduction, max_voltage : dict of str to float
        Per load: free-end RMS reduction (%) and peak voltage (V).
    design_time : float
        Seconds spent designing and certifying.
    error : str
        Why no design was found, or why the loads could not be simulated (e.g. a controller
        too fast for the step ``dt``: the reductions are then NaN); ``""`` if all went well.
    """

    elements: tuple
    positions: tuple
    gamma: float
    closed_loop_norm: float
    certified: bool
    order: int
    reduction: dict = field(default_factory=dict)
    max_voltage: dict = field(default_factory=dict)
    design_time: float = 0.0
    error: str = ""


@dataclass(frozen=True, eq=False)
class Placement:
    """Everything a layout's evaluation needs: plain, picklable data (a work item's head)."""

    beam: Beam
    weights: Weights
    design: str = "hinfsyn"
    order: int = 2
    n_modes: int | None = None
    loads: dict = field(default_factory=dict)
    dt: float = 1e-5
    noise: Noise | None = None
    v_max: float = 500.0
    method: str = "continuous"

    def plant(self, elements: tuple):
        """The beam with pairs on ``elements`` and its plant (sensor voltages measured)."""
        beam = self.beam.replace(patches=tuple(elements))
        return beam, beam.assemble().plant(n_modes=self.n_modes, outputs="sensor")

    def evaluate(self, elements: tuple) -> Layout:
        """Designs and certifies one layout, and simulates its loads."""
        from .fixed_order import hifoo
        from .hinf import hinfsyn

        start = time.perf_counter()
        beam, plant = self.plant(elements)
        weights = dataclasses.replace(self.weights, performance=plant.tip_map)
        P = generalized_plant(plant, weights)
        width = self.beam.length / self.beam.n_elements
        positions = tuple((e + 0.5) * width for e in elements)
        try:
            design = hinfsyn(P) if self.design == "hinfsyn" else hifoo(P, order=self.order, seed=0)
        except NumericalError as err:
            names = list(self.loads)
            return Layout(
                tuple(elements), positions, math.inf, math.inf, False, 0,
                dict.fromkeys(names, math.nan), dict.fromkeys(names, math.nan),
                time.perf_counter() - start, str(err),
            )  # fmt: skip
        study = Study(
            controller=design.controller,
            weights=weights,
            outputs="sensor",
            n_modes=self.n_modes,
            loads=self.loads,
            dt=self.dt,
            noise=self.noise,
            v_max=self.v_max,
            method=self.method,
        )
        note = ""
        try:
            loop = study.evaluate(beam)
        except NumericalError as err:  # the loop diverged: keep the certificate
            unstable = np.any(np.linalg.eigvals(design.controller.A).real > 0)
            note = f"simulation: {err}" + (
                " (the controller is unstable: a saturated actuator opens its loop)" if unstable else ""
            )
            loop = dataclasses.replace(study, loads={}).evaluate(beam)
            nan = dict.fromkeys(self.loads, math.nan)
            loop = dataclasses.replace(loop, reduction=nan, max_voltage=dict(nan))
        certified = loop.stable and certifies(loop.norm, design.gamma)
        return Layout(
            elements=tuple(elements),
            positions=positions,
            gamma=float(design.gamma),
            closed_loop_norm=float(loop.norm),
            certified=bool(certified),
            order=int(design.order),
            reduction=dict(loop.reduction),
            max_voltage=dict(loop.max_voltage),
            design_time=time.perf_counter() - start,
            error=note,
        )


def evaluate_layouts(work: tuple[Placement, list]) -> list[Layout]:
    """One work item of :func:`placement_study`: ``(placement, layouts) ↦ designs`` (module
    level, so process pools and Dask workers can import it)."""
    placement, layouts = work
    return [placement.evaluate(tuple(e)) for e in layouts]


@dataclass(frozen=True, eq=False)
class PlacementResult:
    """Every layout of a placement study, ranked (see :func:`placement_study`).

    Attributes
    ----------
    layouts : list of Layout
        Ranked by certified γ, lowest first (layouts without a design last).
    beam : Beam
        The beam (its patches are replaced by each layout's).
    n_pairs : int
    candidates : tuple of int
    loads : tuple of str
        The loads simulated for every layout.
    """

    layouts: list
    beam: Beam
    n_pairs: int
    candidates: tuple
    loads: tuple

    @property
    def best(self) -> Layout:
        """The layout of lowest certified γ."""
        return self.layouts[0]

    def ranked(self, by: str = "gamma") -> list:
        """The layouts ranked by ``"gamma"`` (ascending) or by the reduction under a load (descending)."""
        if by == "gamma":
            return list(self.layouts)
        if by not in self.loads:
            raise InputError(f"by: expected 'gamma' or one of the loads {list(self.loads)}, got {by!r}")
        return sorted(self.layouts, key=lambda s: -_finite_or(s.reduction[by], -math.inf))

    def to_markdown(self, top: int = 10, by: str = "gamma") -> str:
        """A Markdown table of the ``top`` layouts ranked ``by`` (see :meth:`ranked`)."""
        top = integer("top", top, minimum=1)
        head = "| rank | elements | centres (m) | γ | ‖T_zw‖∞ | certified |"
        rule = "| --- | --- | --- | --- | --- | --- |"
        for name in self.loads:
            head += f" RMS reduction, {name} (%) | max \\|V\\|, {name} (V) |"
            rule += " --- | --- |"
        rows = [head, rule]
        for rank, s in enumerate(self.ranked(by)[:top], start=1):
            centres = ", ".join(f"{p:.3f}" for p in s.positions)
            row = (
                f"| {rank} | {', '.join(map(str, s.elements))} | {centres} "
                f"| {s.gamma:.4g} | {s.closed_loop_norm:.4g} | {'yes' if s.certified else 'no'} |"
            )
            for name in self.loads:
                row += f" {s.reduction[name]:.1f} | {s.max_voltage[name]:.3g} |"
            rows.append(row)
        return "\n".join(rows) + "\n"

    def figure(self, path, by: str = "gamma"):
        """The ranking along the beam: each element's best γ (or reduction) over the layouts
        that use it, the best layout's elements marked; saved to ``path``."""
        from .report.figures import plot_ranking_along_beam

        width = self.beam.length / self.beam.n_elements
        centres = (np.arange(self.beam.n_elements) + 0.5) * width
        ranked = self.ranked(by)
        score = np.full(self.beam.n_elements, np.nan)
        for s in reversed(ranked):
            value = s.gamma if by == "gamma" else s.reduction[by]
            score[list(s.elements)] = value
        quantity = "best certified γ of the layouts using the element" if by == "gamma" else (
            f"best free-end RMS reduction under {by} (%)"
        )  # fmt: skip
        best = ranked[0]
        title = f"{len(self.layouts)} layouts of {self.n_pairs} pairs; best: elements {best.elements}"
        return plot_ranking_along_beam(centres, score, np.array(best.positions), quantity, title, path)

    def figures(self, folder, prefix: str = "placement") -> list:
        """:meth:`figure` by γ and by each load's reduction, written into ``folder``; their paths."""
        from pathlib import Path

        folder = Path(folder)
        paths = [self.figure(folder / f"{prefix}_gamma.png")]
        paths += [self.figure(folder / f"{prefix}_reduction_{_slug(n)}.png", by=n) for n in self.loads]
        return paths


def _finite_or(value: float, default: float) -> float:
    return value if math.isfinite(value) else default


def placement_study(
    beam: Beam,
    n_pairs: int = 2,
    candidates=None,
    design: str = "hinfsyn",
    weights: Weights | None = None,
    loads=(),
    executor: Executor | None = None,
    *,
    order: int = 2,
    n_modes: int | None = None,
    dt: float = 1e-5,
    noise: Noise | None = PAPER_NOISE,
    v_max: float = 500.0,
    method: str = "continuous",
    chunk_size: int = CHUNK_SIZE,
    progress=None,
) -> PlacementResult:
    r"""Design and certify every layout of ``n_pairs`` sensor/actuator pairs, and rank them.

    Parameters
    ----------
    beam : Beam
        The beam; its own patches are ignored (each layout puts its pairs on the elements of
        its uniform mesh).
    n_pairs : int
        Pairs per layout.
    candidates : sequence of int, optional
        The elements a pair may sit on (default: every element).
    design : {"hinfsyn", "hifoo"}
        Full-order H∞ synthesis, or a fixed-order controller of order ``order`` (seed 0).
    weights : Weights, optional
        The weights of every layout's generalized plant; ``W_y`` has one channel, the free-end
        displacement (the performance output of every layout). Default:
        :meth:`Weights.for_plant` of the first layout's plant, ``performance="tip"``, used for
        all layouts.
    loads : Load, sequence of Load or dict of str to Load
        Simulated for every layout with and without control (free-end RMS reduction, peak
        voltage).
    executor : concurrent.futures.Executor, optional
        Runs the work items (chunks of ``chunk_size`` layouts): a process pool,
        ``distributed.Client(...).get_executor()``, …. Default: a process pool of this
        machine's cores (the synthesis is mostly Python and LAPACK, which a thread pool
        would serialise).
    order : int
        Controller order of ``design="hifoo"``.
    n_modes : int, optional
        Modes kept in each plant (default: all).
    dt, noise, v_max
        Simulation step (s), sensor noise (default :meth:`Noise.paper`; ``None``: none, as for
        :func:`~smartbeam_rs.simulate`; the default weights size their noise weight with the
        paper's either way), actuator limit (V).
    method : {"continuous", "zoh", "rk4"}
        How the loads are simulated (:func:`~smartbeam_rs.simulate`). The default integrates
        plant and controller as one system: a layout's H∞ design has poles far beyond
        ``1/dt`` (1e8 rad/s), which a command held over each step destabilises (with
        ``"zoh"``, all the paper beam's layouts diverged).
    chunk_size : int
    progress : bool or callable(done, total), optional

    Returns
    -------
    PlacementResult

    Raises
    ------
    InputError
        A bad argument: ``n_pairs`` outside ``[1, len(candidates)]``, candidates outside the
        mesh or repeated, an unknown ``design``, weights whose channels do not fit, … — all
        before any design.

    Examples
    --------
    >>> import smartbeam_rs as sb
    >>> study = sb.placement_study(sb.Beam(n_elements=4), n_pairs=1, n_modes=4)
    >>> len(study.layouts), study.best.certified
    (4, True)
    """
    if not isinstance(beam, Beam):
        raise InputError(f"beam: expected a smartbeam_rs.Beam, got {type(beam).__name__}")
    if candidates is None:
        candidates = tuple(range(beam.n_elements))
    else:
        candidates = tuple(integer("candidates", c, minimum=0) for c in candidates)
        if not candidates or len(set(candidates)) != len(candidates):
            raise InputError(f"candidates: expected distinct element indices, got {candidates}")
        if max(candidates) >= beam.n_elements:
            raise InputError(
                f"candidates: element {max(candidates)} is outside the beam's {beam.n_elements} elements"
            )
    n_pairs = integer("n_pairs", n_pairs, minimum=1)
    if n_pairs > len(candidates):
        raise InputError(f"n_pairs: {n_pairs} pairs do not fit on {len(candidates)} candidate elements")
    if design not in DESIGNS:
        raise InputError(f"design: expected one of {DESIGNS}, got {design!r}")
    if weights is not None and not isinstance(weights, Weights):
        raise InputError(f"weights: expected a Weights or None, got {type(weights).__name__}")
    if n_modes is not None:
        n_modes = integer("n_modes", n_modes, minimum=1)
    chunk_size = integer("chunk_size", chunk_size, minimum=1)
    layouts = list(itertools.combinations(sorted(candidates), n_pairs))
    placement = Placement(
        beam=beam.replace(patches=()),
        weights=Weights.paper(1, 1, 1, 1) if weights is None else weights,
        design=design,
        order=integer("order", order, minimum=0),
        n_modes=n_modes,
        loads=_loads(loads),
        dt=positive_number("dt", dt),
        noise=noise,
        v_max=positive_number("v_max", v_max),
        method=checked_method(method),
    )
    _, first = placement.plant(layouts[0])
    if weights is None:
        weights = Weights.for_plant(first, v_max=placement.v_max, noise=placement.noise, performance="tip")
    elif weights.W_y.size != 1:
        raise InputError(
            f"weights: W_y has {weights.W_y.size} channels; a placement study weighs one performance "
            "output, the free-end displacement"
        )
    placement = dataclasses.replace(placement, weights=weights)
    generalized_plant(first, dataclasses.replace(weights, performance=first.tip_map))  # refuses bad weights
    report = as_callback(progress, "placement")
    results = run_chunks(
        evaluate_layouts, placement, layouts, executor, chunk_size, report, local=ProcessPoolExecutor
    )
    ranked = sorted(results, key=lambda s: (not s.certified, _finite_or(s.gamma, math.inf), s.elements))
    return PlacementResult(ranked, beam, n_pairs, candidates, tuple(placement.loads))
