r"""The robustness section of a run: every design under the configured parametric uncertainty.

For the run's beam, each of its designs (:func:`smartbeam_rs.reproduce.design_controllers`)
and the box of ``config['robustness']`` (an :class:`~smartbeam_rs.Uncertainty`; by default
the paper authors' later one: ±25 % on the host's and the patches' moduli and densities,
modal damping 0.5–2 %), :func:`robustness_study` runs

* a **Monte Carlo** study (:func:`~smartbeam_rs.monte_carlo`): ``robustness.samples``
  uniform beams of the box (seed ``robustness.seed``, the same beams for every design), the
  fraction of stable loops and the spread of :math:`\|F_l(P, K)\|_\infty` on the run's
  weighted plant, and — under each load of ``robustness.loads`` — of the free-end RMS
  reduction and the peak voltage;
* the **worst case** (:func:`~smartbeam_rs.worst_case`): the largest norm over the box and
  the beam where it is reached, certified by recomputing it at that beam;
* the **stability margin** (:func:`~smartbeam_rs.stability_margin`): bounds
  :math:`\text{lower} \le k_{\max} \le \text{upper}` on the largest scale of the box over
  which the loop stays stable — lower certified by the mixed μ upper bound of the nodal
  model's LFT, upper by a destabilising beam.

An analysis that fails for one design (a :class:`~smartbeam_rs.NumericalError` of the μ
bound, a design whose nominal loop is unstable on this beam, a field the margin cannot take)
is reported in :attr:`RobustnessStudy.failures`, not raised: the rest of the section stands.
The stability margin is computed on the nodal plant, so a run on a modal plant
(``plant.n_modes > 0``) skips it and says so.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .beam import Beam
from .errors import InputError, NumericalError
from .margin import StabilityMargin, stability_margin
from .robustness import MonteCarloResult, WorstCase, monte_carlo, worst_case
from .uncertainty import Uncertainty, _nominal


@dataclass
class DesignRobustness:
    """One design's analyses (``None``: not run, or failed — see the study's failures)."""

    name: str
    monte_carlo: MonteCarloResult | None = None
    worst_case: WorstCase | None = None
    margin: StabilityMargin | None = None
    times: dict = field(default_factory=dict)


@dataclass
class RobustnessStudy:
    """Every design of a run under one uncertainty box (see the module notes).

    Attributes
    ----------
    beam : Beam
        The nominal beam.
    uncertainty : Uncertainty
    samples, seed : int
        Of the Monte Carlo study.
    designs : list of DesignRobustness
        In the run's order.
    failures : list of str
        One line per analysis that failed or was skipped.
    """

    beam: Beam
    uncertainty: Uncertainty
    samples: int
    seed: int
    designs: list
    failures: list

    def box_description(self) -> str:
        """The box in words: each field's range about its nominal value."""
        parts = []
        for r in self.uncertainty.ranges(self.beam):
            if r.symmetric:
                parts.append(f"{r.field} ±{(r.high - r.nominal) / r.nominal:.0%} about {r.nominal:.4g}")
            else:
                parts.append(f"{r.field} {r.low:.4g}–{r.high:.4g} (nominal {r.nominal:.4g})")
        return "; ".join(parts)

    def markdown(self) -> str:
        """The section: the box, an overview table, each design's details, the failures."""
        lines = [
            "## Robustness under parametric uncertainty",
            "",
            f"Box: {self.box_description()}; parameters independent and uniform. Monte Carlo: "
            f"{self.samples} beams (seed {self.seed}), the same for every design; ‖T_zw‖∞ on the run's "
            "weighted plant. Stability margin k: the loop is stable on every beam of the box scaled by "
            "k < lower (mixed μ upper bound of the nodal LFT); a beam at scale upper is unstable.",
            "",
            "| controller | stable samples | ‖T_zw‖∞ nominal | median | 95 % | worst sample | worst case "
            "| margin lower | margin upper | μ peak (rad/s) |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for design in self.designs:
            lines.append("| " + " | ".join(_overview_cells(design)) + " |")
        lines.append("")
        for design in self.designs:
            lines += [f"### {design.name}", ""]
            if design.monte_carlo is not None:
                lines += [design.monte_carlo.summary(), ""]
            if design.worst_case is not None:
                wc = design.worst_case
                unstable = (
                    f" — its loop is unstable, so k ≤ {np.max(np.abs(wc.coordinates)):.3g}"
                    if math.isinf(wc.value)
                    else ""
                )
                lines.append(
                    f"- Worst case: ‖T_zw‖∞ = {_number(wc.value)} (nominal {wc.nominal:.4g}) at "
                    f"{wc.frequency:.4g} rad/s, {wc.evaluations} loops evaluated; beam: "
                    f"{self._beam_text(wc.beam)}{unstable}."
                )
            if design.margin is not None:
                sm = design.margin
                lines.append(
                    f"- Stability margin: {sm.lower:.4g} ≤ k ≤ {_number(sm.upper)} (μ upper bound peaks at "
                    f"{sm.frequency:.4g} rad/s; the lower bound "
                    f"{'certified for the beams' if sm.certified else 'certified for the linearised model'})."
                )
                if sm.destabilizing is not None:
                    lines.append(
                        f"  Destabilising beam (spectral abscissa {sm.spectral_abscissa:.3g} 1/s, crossing "
                        f"{sm.crossing_frequency:.4g} rad/s): {self._beam_text(sm.destabilizing)}."
                    )
                lines += [f"  Note: {note}." for note in sm.notes]
            lines.append("")
        lines += [f"- {failure}" for failure in self.failures]
        return "\n".join(lines).rstrip() + "\n"

    def notes(self) -> list[str]:
        """One line per design for the top of a report: its stable fraction and margin bounds."""
        notes = []
        for design in self.designs:
            parts = []
            if design.monte_carlo is not None:
                mc = design.monte_carlo
                parts.append(f"{int(mc.stable.sum())} of {mc.n} sampled beams stable")
            if design.margin is not None:
                parts.append(f"stability margin {design.margin.lower:.3g} ≤ k ≤ {design.margin.upper:.3g}")
            if parts:
                notes.append(f"Robustness: {design.name}: {', '.join(parts)}.")
        return notes

    def _beam_text(self, beam: Beam) -> str:
        """The uncertain fields of ``beam``, each with its change from nominal."""
        parts = []
        for name in self.uncertainty.fields:
            value, nominal = _nominal(beam, name), _nominal(self.beam, name)
            parts.append(f"{name} = {value:.4g} ({(value - nominal) / nominal:+.1%})")
        return ", ".join(parts)

    def results(self) -> dict:
        """The section's numbers for ``results.json`` (non-finite floats left to the caller)."""
        return {
            "uncertainty": self.uncertainty.spec,
            "box": {r.field: [r.low, r.nominal, r.high] for r in self.uncertainty.ranges(self.beam)},
            "samples": self.samples,
            "seed": self.seed,
            "designs": {design.name: self._design_results(design) for design in self.designs},
            "failures": list(self.failures),
        }

    def _design_results(self, design: DesignRobustness) -> dict:
        out: dict = {"times_s": dict(design.times)}
        mc = design.monte_carlo
        if mc is not None:
            out["monte_carlo"] = {
                "samples": mc.n,
                "stable": int(mc.stable.sum()),
                "stable_fraction": float(mc.stable.mean()),
                "norm_nominal": mc.nominal.norm,
                "norm": _quantiles(mc.norms, (50, 95)),
                "worst_sample_norm": float(mc.norms.max()),
                "reduction_pct": {
                    name: {"nominal": mc.nominal.reduction[name], **_quantiles(values, (5, 50))}
                    for name, values in mc.reduction.items()
                },
                "max_voltage_v": {
                    name: {"nominal": mc.nominal.max_voltage[name], **_quantiles(values, (50, 95))}
                    for name, values in mc.max_voltage.items()
                },
            }
        wc = design.worst_case
        if wc is not None:
            out["worst_case"] = {
                "value": wc.value,
                "nominal": wc.nominal,
                "frequency_rad_s": wc.frequency,
                "beam": self._fields_of(wc.beam),
                "coordinates": wc.coordinates.tolist(),
                "evaluations": wc.evaluations,
            }
        sm = design.margin
        if sm is not None:
            out["stability_margin"] = {
                "lower": sm.lower,
                "upper": sm.upper,
                "gap": sm.gap,
                "certified": sm.certified,
                "frequency_rad_s": sm.frequency,
                "crossing_frequency_rad_s": sm.crossing_frequency,
                "spectral_abscissa": sm.spectral_abscissa,
                "destabilizing": None if sm.destabilizing is None else self._fields_of(sm.destabilizing),
                "coordinates": None if sm.coordinates is None else sm.coordinates.tolist(),
                "omega_rad_s": sm.omega.tolist(),
                "mu_upper": sm.mu_upper.tolist(),
                "notes": list(sm.notes),
            }
        return out

    def _fields_of(self, beam: Beam) -> dict:
        return {name: _nominal(beam, name) for name in self.uncertainty.fields}

    def figures(self, folder: Path) -> list[tuple[str, Path]]:
        """Histograms of the norms (and reductions), μ against frequency for each design, and the
        worst-case and destabilising beams in the box: ``(caption, path)`` pairs."""
        from .report.figures import plot_box_points
        from .reproduce import _slug  # the run's figure names

        figures: list[tuple[str, Path]] = []
        points = {}
        for design in self.designs:
            slug = _slug(design.name)
            if design.monte_carlo is not None:
                paths = design.monte_carlo.figures(folder, prefix=f"robustness_{slug}")
                what = ["‖T_zw‖∞"] + [
                    f"free-end RMS reduction ({name})" for name in design.monte_carlo.reduction
                ]
                over = f"over {design.monte_carlo.n} beams of the box"
                figures += [
                    (f"Robustness — {design.name}: {quantity} {over}", path)
                    for quantity, path in zip(what, paths, strict=True)
                ]
            if design.margin is not None:
                title = f"μ upper bound against frequency, {design.name}"
                path = design.margin.figure(folder / f"robustness_{slug}_mu.png", title=title)
                figures.append((f"Robustness — {design.name}: μ upper bound against frequency", path))
                if design.margin.coordinates is not None:
                    points[f"{design.name}: destabilising (k = {design.margin.upper:.3g})"] = (
                        design.margin.coordinates
                    )
            if design.worst_case is not None:
                points[f"{design.name}: worst case"] = design.worst_case.coordinates
        if points:
            path = plot_box_points(self.uncertainty.fields, points, folder / "robustness_parameters.png")
            figures.append(
                ("Robustness — the worst-case and destabilising beams' parameters in the box", path)
            )
        return figures


def _overview_cells(design: DesignRobustness) -> list[str]:
    cells = [design.name]
    mc = design.monte_carlo
    if mc is None:
        cells += ["—"] * 5
    else:
        finite = mc.norms[np.isfinite(mc.norms)]
        median, p95 = np.percentile(finite, [50, 95]) if finite.size else (math.nan, math.nan)
        cells += [
            f"{int(mc.stable.sum())} of {mc.n}",
            f"{mc.nominal.norm:.4g}",
            _number(median),
            _number(p95),
            _number(float(mc.norms.max())),
        ]
    cells.append("—" if design.worst_case is None else _number(design.worst_case.value))
    sm = design.margin
    cells += ["—"] * 3 if sm is None else [f"{sm.lower:.4g}", _number(sm.upper), f"{sm.frequency:.4g}"]
    return cells


def _number(value: float) -> str:
    if math.isnan(value):
        return "—"
    return "∞" if math.isinf(value) else f"{value:.4g}"


def _quantiles(values: np.ndarray, percents: tuple) -> dict:
    """``min``, ``p<q>`` for each percent and ``max`` of the finite values (NaN if none)."""
    finite = values[np.isfinite(values)]
    names = ["min", *(f"p{q}" for q in percents), "max"]
    if not finite.size:
        return dict.fromkeys(names, math.nan)
    return dict(zip(names, np.percentile(finite, [0, *percents, 100]).tolist(), strict=True))


def robustness_stage(config: dict) -> str:
    """The name of a run's robustness stage: what it runs."""
    cfg = config["robustness"]
    parts = [f"{cfg['samples']} samples"]
    parts += [name.replace("_", " ") for name in ("worst_case", "stability_margin") if cfg[name]]
    return f"robustness ({', '.join(parts)})"


def build_uncertainty(beam: Beam, config: dict) -> Uncertainty:
    """The box of ``config['robustness']['uncertainty']``, checked against ``beam`` (a pair that
    does not contain the beam's value, damping on a beam without modal damping), and the
    section's loads checked against ``loads.cases``; errors name the key."""
    from .config import uncertainty_box

    cfg = config["robustness"]
    unc = uncertainty_box(cfg["uncertainty"], beam)
    missing = [name for name in cfg["loads"] if name not in config["loads"]["cases"]]
    if missing:
        raise InputError(
            f"config: robustness.loads: {missing[0]!r} is not among loads.cases {config['loads']['cases']}"
        )
    return unc


def robustness_study(beam: Beam, weights, records: list, load_set: dict, noise, config: dict, stages):
    """Run the section's analyses for every design of ``records`` (see the module notes).

    Parameters
    ----------
    beam : Beam
        The run's beam.
    weights : Weights
        The run's weights (those of every design's ``‖T_zw‖∞``).
    records : list of DesignRecord
    load_set : dict of str to Load
        The run's loads; those of ``robustness.loads`` are simulated on every sample.
    noise : Noise
        The run's sensor noise.
    config : dict
    stages : Stages
        Where the progress goes.

    Returns
    -------
    RobustnessStudy
    """
    cfg, sim, plant_cfg = config["robustness"], config["simulation"], config["plant"]
    unc = build_uncertainty(beam, config)
    n_modes = plant_cfg["n_modes"] or None
    options = dict(weights=weights, outputs=plant_cfg["outputs"], n_modes=n_modes)
    loads = {name: load_set[name] for name in cfg["loads"]}
    beams = unc.sample(beam, cfg["samples"], cfg["seed"])
    designs, failures = [], []
    if cfg["stability_margin"] and n_modes is not None:
        failures.append(
            "Robustness: the stability margin needs the nodal plant (plant.n_modes = 0); not computed for "
            f"this run's {n_modes}-mode plant"
        )
    for record in records:
        design = DesignRobustness(record.name)
        designs.append(design)
        K = record.controller
        design.monte_carlo = _attempt(
            design,
            "monte carlo",
            failures,
            stages.stream,
            lambda K=K, label=f"monte carlo: {record.name}": monte_carlo(
                beam,
                K,
                unc,
                beams=beams,
                loads=loads,
                dt=sim["dt"],
                noise=noise,
                v_max=sim["v_max"],
                method=sim["method"],
                progress=stages.progress(label),
                **options,
            ),
        )
        if cfg["worst_case"]:
            design.worst_case = _attempt(
                design,
                "worst case",
                failures,
                stages.stream,
                lambda K=K: worst_case(
                    beam, K, unc, seed=cfg["seed"], starts=cfg["worst_case_starts"], **options
                ),
            )
        if cfg["stability_margin"] and n_modes is None:
            design.margin = _attempt(
                design,
                "stability margin",
                failures,
                stages.stream,
                lambda K=K: stability_margin(
                    beam,
                    K,
                    unc,
                    outputs=plant_cfg["outputs"],
                    n_points=cfg["mu_points"],
                    max_iterations=cfg["mu_iterations"],
                    seed=cfg["seed"],
                    peak_ray=cfg["mu_peak_ray"],
                ),
            )
    return RobustnessStudy(beam, unc, cfg["samples"], cfg["seed"], designs, failures)


def _attempt(design: DesignRobustness, what: str, failures: list, stream, run):
    """``run()``, timed into ``design.times[what]`` and said on ``stream``; ``None`` with a line in
    ``failures`` if it raises an :class:`InputError` or a :class:`NumericalError`."""
    start = time.perf_counter()
    try:
        result = run()
    except (InputError, NumericalError) as exc:
        failures.append(f"Robustness: {what} of {design.name} failed: {exc}")
        return None
    finally:
        design.times[what] = time.perf_counter() - start
    stream.write(f"      {design.name}: {what} {design.times[what]:.2f} s\n")
    stream.flush()
    return result
