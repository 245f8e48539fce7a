"""The pipeline end to end: model, loads, controllers, simulations, figures, table.

:func:`reproduce` runs every stage on a configuration — the paper's case by default
(``smartbeam reproduce``), or a user's own beam (``smartbeam design --config FILE --out
DIR``; see :mod:`smartbeam_rs.config`) — and writes, all or nothing, into one output
folder:

* ``figNN_*.png`` — figures analogous to the paper's Figures 3–19;
* ``comparison.md`` and ``report.html`` — the comparison table (free-end peak and
  RMS reduction against the open loop, peak voltage, closed-loop H∞ norm on the
  weighted plant, γ, controller order, design time) and, in the HTML, the figures;
* ``results.json`` — every number of the table plus the run's metadata, the beam's
  natural frequencies and the configuration;
* ``digital.md`` and ``sample_rates.png`` — the digital implementation: every design run
  at :data:`DIGITAL_RATES` (Tustin, a one-sample computation delay; the sampled-data
  loop's spectral radius, discrete ‖T_zw‖∞, free-end RMS reduction and peak voltage under
  the wind load, :func:`smartbeam_rs.sample_rate_study`) and a discrete fixed-order design
  at :data:`DIGITAL_RATE` (``sb.hifoo(P, order, dt=1/DIGITAL_RATE, delay=1)``: the beam
  sampled exactly, the weights pole–zero matched);
* ``robustness.md``, ``robustness_*.png`` — every design under the parametric uncertainty of
  ``config['robustness']`` (by default ±25 % on the moduli and densities, 0.5–2 % damping):
  Monte Carlo, worst case and stability margin (:mod:`smartbeam_rs.robustness_report`).

:func:`robustness_run` (``smartbeam robustness``) runs the designs and that section alone.

The reference point of every reduction is the plant's ``tip_node``: the free end, or
the node nearest the midspan of a beam supported at both ends.
"""

from __future__ import annotations

import dataclasses
import json
import math
import platform
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, TextIO

import numpy as np

from .beam import Beam, FEModel
from .config import check_config, load_config
from .errors import InputError, NumericalError
from .output import atomic_output_dir, check_output_dir, write_text_atomic
from .plant import GeneralizedPlant, Plant
from .progress import Stages
from .report import comparison_markdown, html_report

if TYPE_CHECKING:
    from .weights import Weights


@dataclass
class DesignRecord:
    """A designed controller with what the table reports about it."""

    name: str
    controller: object
    order: int
    design_time: float | None  # None: not designed here (the paper's controller)
    closed_loop_norm: float
    gamma: float | None = None
    extras: dict = field(default_factory=dict)


#: The designs of every run besides the open loop (the paper's controller may be added).
N_DESIGNS = 3
#: Sample spacing of the wind record (s) when the simulation step is finer.
WIND_DT = 1e-4
#: Sample rates (Hz) of the digital-implementation section.
DIGITAL_RATES = (1e3, 2e3, 5e3, 1e4, 2e4, 5e4)
#: Rate (Hz) of the section's discrete fixed-order design.
DIGITAL_RATE = 5e3
#: Name of the paper's own controller in the table.
PAPER_CONTROLLER = "paper's HIFOO order 2 (§7.3)"


@contextmanager
def config_keys(**keys: str):
    """Re-raise an :class:`InputError` of the block whose message starts with one of the
    argument names ``keys`` as ``config: <section.key>: …`` (the key that fed the argument)."""
    try:
        yield
    except InputError as exc:
        name, _, rest = str(exc).partition(": ")
        if name not in keys:
            raise
        raise InputError(f"config: {keys[name]}: {rest}") from None


def beam_arguments(config: dict) -> dict:
    """The keyword arguments of :class:`Beam` from ``config['beam']``."""
    from .beam import Patch

    args = dict(config["beam"])
    patches = args.pop("patches")
    if patches != "all":
        args["patches"] = tuple(p if isinstance(p, int) else Patch(**p) for p in patches)
    return args


def build_model(config: dict) -> tuple[Beam, FEModel, Plant]:
    """The beam of ``config['beam']``, its FE model and its plant (``config['plant']``)."""
    from .plant import NODAL_PLANT_LIMIT

    n_elements = config["beam"]["n_elements"]
    n_modes = config["plant"]["n_modes"] or None
    if n_modes is None and isinstance(n_elements, int) and 2 * n_elements > NODAL_PLANT_LIMIT:
        raise InputError(
            f"config: beam.n_elements: a nodal plant allows at most {NODAL_PLANT_LIMIT // 2} "
            f"elements ({NODAL_PLANT_LIMIT} DOF), got {n_elements}; set plant.n_modes for a modal plant"
        )
    try:
        beam = Beam(**beam_arguments(config))
    except InputError as exc:
        raise InputError(f"config: beam.{exc}") from None
    fe = beam.assemble()
    if fe.n_actuators == 0:
        raise InputError("config: beam.patches: the beam has no actuator to control with")
    with config_keys(n_modes="plant.n_modes", outputs="plant.outputs"):
        plant = fe.plant(n_modes=n_modes, outputs=config["plant"]["outputs"])
    return beam, fe, plant


def check_run_size(config: dict, fe: FEModel, plant: Plant) -> None:
    """Refuse, before any work, a run whose loads and kept simulation samples do not fit in
    the available memory (every controller and the open loop under every load, every step)."""
    from ._validate import fits_in_memory
    from .loads.gusts import wind_bytes_per_sample
    from .loads.load import load_bytes_per_sample

    sim = config["simulation"]
    t_final, dt = sim["t_final"], sim["dt"]
    steps = t_final / dt
    if not steps < 2**62:
        raise InputError(
            f"config: simulation.t_final: {t_final:g} s at simulation.dt = {dt:g} s is too many steps "
            "to count"
        )
    samples = math.ceil(steps - 1e-9) + 1  # as simulate keeps them
    runs = len(config["loads"]["cases"]) * (2 + N_DESIGNS)
    channels = 2 * plant.n_nodes + plant.nu + plant.ny + 1  # displacement, rotation, voltage, y, t
    wind_samples = (t_final / min(max(dt, WIND_DT), t_final) + 1) if "wind" in config["loads"]["cases"] else 0
    need = (
        runs * samples * channels * 8
        + samples * load_bytes_per_sample(fe)
        + wind_samples * wind_bytes_per_sample(fe)
    )
    fits_in_memory(
        "config: simulation.t_final",
        1,
        need,
        f"{t_final:g} s at simulation.dt = {dt:g} s ({runs} simulations of {samples:.3g} samples, "
        "and their loads)",
        "shorten simulation.t_final or raise simulation.dt",
    )


def build_noise(config: dict):
    """The sensor noise of ``config['noise']``."""
    from .noise import Noise

    ncfg = config["noise"]
    with config_keys(relative="noise.relative", absolute="noise.absolute", seed="noise.seed"):
        return Noise(relative=ncfg["relative"], absolute=ncfg["absolute"], seed=ncfg["seed"])


def build_loads(fe: FEModel, config: dict) -> dict:
    """The loads of ``config['loads']['cases']`` (the paper's three by default, §5), on the
    configured horizon: ``{name: Load}``.

    The constant, sinusoidal and impulse loads act at the plant's reference point
    (:attr:`FEModel.tip_node`); the sine is sampled at the simulation step, so a frequency
    at or above its Nyquist frequency is refused (naming ``loads.sine_frequency``); the wind
    record is sampled at ``max(simulation.dt, WIND_DT)``.
    """
    from . import loads

    cfg, sim = config["loads"], config["simulation"]
    duration, dt = sim["t_final"], sim["dt"]
    timing = {"duration": "simulation.t_final", "dt": "simulation.dt"}
    built = {}
    for case in cfg["cases"]:
        if case == "constant":
            with config_keys(amplitude="loads.step_amplitude", **timing):
                built[case] = loads.step(fe, amplitude=cfg["step_amplitude"], duration=duration)
        elif case == "sinusoidal":
            frequency = cfg["sine_frequency"] or None  # 0 selects the first natural frequency
            with config_keys(amplitude="loads.sine_amplitude", frequency="loads.sine_frequency", **timing):
                built[case] = loads.sine(
                    fe, amplitude=cfg["sine_amplitude"], frequency=frequency, duration=duration, dt=dt
                )
        elif case == "wind":
            with config_keys(
                mean_speed="loads.wind_mean_speed",
                turbulence_intensity="loads.wind_turbulence_intensity",
                spectrum="loads.wind_spectrum",
                seed="loads.wind_seed",
                **timing,
            ):
                built[case] = loads.wind(
                    fe,
                    mean_speed=cfg["wind_mean_speed"],
                    turbulence_intensity=cfg["wind_turbulence_intensity"],
                    spectrum=cfg["wind_spectrum"],
                    duration=duration,
                    dt=min(max(dt, WIND_DT), duration),
                    seed=cfg["wind_seed"],
                )
        else:
            with config_keys(impulse="loads.impulse", width="loads.impulse_width", **timing):
                built[case] = loads.impulse(
                    fe, impulse=cfg["impulse"], width=cfg["impulse_width"], duration=duration
                )
    return built


def prepare(config: dict, stages: Stages) -> tuple[Beam, FEModel, Plant, dict, object]:
    """Everything the run builds from ``config`` before the designs — the beam, its FE
    model and plant, the noise and the loads — each checked, with errors naming the key
    that fed them, and the run's memory checked: no invalid value is found after work.

    Returns ``(beam, fe, plant, loads, noise)``.
    """
    from .robustness_report import build_uncertainty

    with stages.stage("beam model and plant"):
        beam, fe, plant = build_model(config)
        check_run_size(config, fe, plant)
        noise = build_noise(config)
        build_uncertainty(beam, config)  # the robustness section's box, checked before any work
    with stages.stage(f"loads ({', '.join(config['loads']['cases'])})"):
        load_set = build_loads(fe, config)
    return beam, fe, plant, load_set, noise


def design_controllers(
    plant: Plant, config: dict, stages: Stages
) -> tuple[Weights, GeneralizedPlant, list[DesignRecord]]:
    """LQR + reduced-order observer, full-order H∞ and fixed-order H∞ designs.

    Returns the weights, the generalized plant and the :class:`DesignRecord` list.
    """
    from .design import closed_loop_norm
    from .fixed_order import hifoo
    from .hinf import hinfsyn
    from .lqr import bryson_weights, lqr_design
    from .observers import observer_controller, reduced_order_observer
    from .weights import generalized_plant

    records = []
    with stages.stage("weights and generalized plant"):
        weights = build_weights(plant, config)
        P = generalized_plant(plant, weights)
    with stages.stage("LQR with a reduced-order observer"):
        start = time.perf_counter()
        Q, R = bryson_weights(plant, config["lqr"]["max_displacement"], config["lqr"]["max_voltage"])
        lq = lqr_design(plant, Q, R)
        controller = observer_controller(lq, reduced_order_observer(plant))
        elapsed = time.perf_counter() - start
        norm = closed_loop_norm(P, controller)
        records.append(DesignRecord("LQR + observer", controller, controller.order, elapsed, norm))
    with stages.stage("full-order H∞ synthesis"):
        full = hinfsyn(P)
        records.append(
            DesignRecord(
                "H∞ full order",
                full.controller,
                full.order,
                full.design_time,
                full.closed_loop_norm,
                full.gamma,
            )
        )
    with stages.stage(f"fixed-order H∞ (order {config['hifoo']['order']})"):
        cfg = config["hifoo"]
        fixed = hifoo(
            P,
            order=cfg["order"],
            seed=cfg["seed"],
            starts=cfg["starts"],
            max_time=cfg["max_time"],
            progress=stages.progress("fixed-order search"),
        )
        if fixed.info.get("stopped") == "interrupted":
            # hifoo hands back its best point on Ctrl-C; the pipeline stops instead.
            raise KeyboardInterrupt
        records.append(
            DesignRecord(
                f"H∞ order {fixed.order} (HIFOO-style)",
                fixed.controller,
                fixed.order,
                fixed.design_time,
                fixed.closed_loop_norm,
                fixed.gamma,
            )
        )
    if config["designs"]["paper_controller"]:
        records.append(paper_controller_record(plant, P))
    return weights, P, records


def build_weights(plant: Plant, config: dict):
    """The H∞ weights of ``config['weights']``: :meth:`Weights.paper` sized for the plant, or
    :meth:`Weights.for_plant` (with ``simulation.v_max`` and the configured noise)."""
    from .weights import Weights

    cfg = config["weights"]
    if cfg["kind"] == "paper":
        J = plant.displacement_map if plant.displacement_map.shape[0] else plant.C
        return Weights.paper(plant.nd, plant.nu, plant.ny, J.shape[0])
    with config_keys(target="weights.target", band="weights.band", v_max="simulation.v_max", noise="noise"):
        return Weights.for_plant(
            plant,
            v_max=config["simulation"]["v_max"],
            noise=build_noise(config),
            band=cfg["band"] or None,
            target=cfg["target"],
        )


def paper_controller_record(plant: Plant, P) -> DesignRecord:
    """The paper's own order-2 controller (§7.3) closed around our plant (``u = −K y``, the
    stabilising sign: :func:`smartbeam_rs.paper_controller`)."""
    from .assessment import paper_controller
    from .design import closed_loop_norm

    K = paper_controller()
    if (plant.nu, plant.ny) != (K.nu, K.ny):
        raise InputError(
            f"config: designs.paper_controller: the paper's controller maps {K.ny} measurements to "
            f"{K.nu} voltages (the paper's beam); this plant has {plant.ny} and {plant.nu}: set it to false"
        )
    return DesignRecord(PAPER_CONTROLLER, K, K.order, None, closed_loop_norm(P, K))


def run_simulations(plant: Plant, records: list, load_set: dict, noise, config: dict, stages: Stages) -> dict:
    """Open loop and every controller under every load: ``{load: {name: SimResult}}``."""
    from .simulate import simulate

    sim = config["simulation"]
    runs: dict = {}
    for load_name, load in load_set.items():
        runs[load_name] = {}
        for name, controller in [("open loop", None)] + [(r.name, r.controller) for r in records]:
            runs[load_name][name] = simulate(
                plant,
                controller,
                load,
                t_final=sim["t_final"],
                dt=sim["dt"],
                noise=noise,
                v_max=sim["v_max"],
                method=sim["method"],
                progress=stages.progress(f"{load_name}: {name}"),
            )
    return runs


def comparison_rows(records: list, runs: dict, tip: int) -> list[dict]:
    """One row per controller and load: the numbers of the comparison table (reductions of
    node ``tip``, the plant's reference point)."""
    from .simulate import reduction

    rows = []
    for record in records:
        for load_name, by_controller in runs.items():
            open_loop, closed = by_controller["open loop"], by_controller[record.name]
            rows.append(
                {
                    "controller": record.name,
                    "order": record.order,
                    "closed_loop_norm": record.closed_loop_norm,
                    "gamma": record.gamma,
                    "design_time_s": record.design_time,
                    "load": load_name,
                    "peak_reduction_pct": reduction(open_loop, closed, node=tip, metric="peak"),
                    "rms_reduction_pct": reduction(open_loop, closed, node=tip, metric="rms"),
                    "max_voltage_v": float(np.max(np.abs(closed.voltage))),
                }
            )
    return rows


def mode_shapes(fe: FEModel, count: int = 4) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(x, shapes, frequencies)``: the displacement of the first ``count`` modes at every
    node of the mesh (supports included), each scaled to a unit peak, and their frequencies (Hz)."""
    omega, phi = fe.modes(None if fe.is_dense else count)
    count = min(count, omega.size)
    x = fe.mesh.positions
    shapes = np.zeros((count, x.size))
    shapes[:, fe.nodes] = phi[fe.displacement_dofs, :count].T
    peak = np.max(np.abs(shapes), axis=1, keepdims=True)
    shapes /= np.where(peak > 0, peak, 1.0)
    return x, shapes, omega[:count] / (2 * np.pi)


def write_figures(
    folder: Path,
    fe: FEModel,
    plant: Plant,
    weights,
    P,
    records: list,
    runs: dict,
    load_set: dict,
    config: dict,
) -> list[tuple[str, Path]]:
    """Every figure of the run, as ``(caption, path)`` pairs in the report's order."""
    from . import report
    from .analysis import closed_loop_maps
    from .norms import sigma
    from .plant import lft_matrices

    v_max = config["simulation"]["v_max"]
    tip = plant.tip_node
    # the paper's figures show the wind response; a run without wind shows its first load
    reference = "wind" if "wind" in runs else next(iter(runs))
    wind_runs = runs[reference]
    open_wind = wind_runs["open loop"]
    figures: list[tuple[str, Path]] = []

    def add(caption: str, path: Path) -> None:
        figures.append((caption, path))

    add(
        f"Mode shapes of the beam ({fe.beam.boundary}): the first natural frequencies",
        report.plot_mode_shapes(*mode_shapes(fe), folder / "modes.png"),
    )
    if reference == "wind":
        wind = load_set["wind"]
        tip_force = wind.forces[:, fe.displacement_dofs[tip]]
        add(
            "Figure 3 — wind load: gust speed and free-end force",
            report.plot_load(wind.t, wind.speed, tip_force, folder / "fig03_wind_load.png"),
        )
    by_name = {record.name: record for record in records}
    lqr_name, full_name, fixed_name = (record.name for record in records[:N_DESIGNS])
    numbered = ((lqr_name, 4, 5, 6), (full_name, 15, 16, 17))
    for name, fig_w, fig_psi, fig_v in numbered:
        run = wind_runs[name]
        add(
            f"Figure {fig_w} — nodal displacements under {reference}, with and without {name}",
            report.plot_nodal_response(
                run.t,
                open_wind.displacement,
                run.displacement,
                plant.node_positions,
                "Displacement (m)",
                name,
                folder / f"fig{fig_w:02d}_displacement_{_slug(name)}.png",
            ),
        )
        add(
            f"Figure {fig_psi} — nodal rotations under {reference}, with and without {name}",
            report.plot_nodal_response(
                run.t,
                open_wind.rotation,
                run.rotation,
                plant.node_positions,
                "Rotation (rad)",
                name,
                folder / f"fig{fig_psi:02d}_rotation_{_slug(name)}.png",
            ),
        )
        add(
            f"Figure {fig_v} — actuator voltages under {reference} with {name}",
            report.plot_voltages(
                run.t, run.voltage, v_max, name, folder / f"fig{fig_v:02d}_voltage_{_slug(name)}.png"
            ),
        )

    omega = np.logspace(1, 6.5, 800)
    bode = weights.bode(omega)
    curves = {}
    for label, magnitude in bode.items():
        for k in range(magnitude.shape[1]):
            if k == 0 or not np.allclose(magnitude[:, k], magnitude[:, 0]):
                curves[f"{label}[{k}]"] = (omega, magnitude[:, k])
    add(
        "Figure 10 — Bode magnitudes of the diagonal weight elements",
        report.plot_bode_magnitudes(curves, folder / "fig10_weights_bode.png"),
    )

    weighted = {
        record.name: (omega, np.asarray(sigma(lft_matrices(P, record.controller), omega)))
        for record in records
    }
    full = by_name[full_name]
    add(
        "Figure 11 — σ_max of the weighted closed loop of each design, with γ of the full-order design",
        report.plot_sigma(
            weighted, folder / "fig11_sigma_weighted.png", "Weighted closed loop T_zw", gamma=full.gamma
        ),
    )
    maps = {record.name: closed_loop_maps(plant, record.controller).sigma(omega) for record in records}
    open_curve = ("without control", (omega, next(iter(maps.values()))["open_loop_disturbance_to_error"]))
    for number, key, title in (
        (12, "disturbance_to_error", "Disturbance → error (nodal displacements)"),
        (13, "noise_to_error", "Noise → error"),
        (14, "disturbance_to_control", "Disturbance → control (voltages)"),
    ):
        curves = {name: (omega, values[key]) for name, values in maps.items()}
        if key == "disturbance_to_error":
            curves = dict([open_curve, *curves.items()])
        add(
            f"Figure {number} — σ_max, {title.lower()}, unweighted closed loops",
            report.plot_sigma(curves, folder / f"fig{number}_sigma_{key}.png", title),
        )

    fixed = wind_runs[fixed_name]
    add(
        f"Figure 18 — free-end displacement under {reference}, without control, with {full_name} "
        f"and with {fixed_name}",
        report.plot_free_end(
            fixed.t,
            open_wind.displacement[:, tip],
            {
                full_name: wind_runs[full_name].displacement[:, tip],
                fixed_name: fixed.displacement[:, tip],
            },
            folder / "fig18_free_end_fixed_order.png",
        ),
    )
    add(
        f"Figure 19 — actuator voltages under {reference} with {fixed_name}",
        report.plot_voltages(
            fixed.t, fixed.voltage, v_max, fixed_name, folder / "fig19_voltage_fixed_order.png"
        ),
    )
    for load_name, by_controller in runs.items():
        base = by_controller["open loop"]
        add(
            f"Free-end displacement under the {load_name} load, every controller",
            report.plot_free_end(
                base.t,
                base.displacement[:, tip],
                {
                    name: run.displacement[:, tip]
                    for name, run in by_controller.items()
                    if name != "open loop"
                },
                folder / f"free_end_{load_name}.png",
                title=f"Free-end displacement, {load_name} load",
            ),
        )
    return figures


def _slug(name: str) -> str:
    keep = [c.lower() if c.isalnum() else "_" for c in name.replace("∞", "inf")]
    return "_".join(filter(None, "".join(keep).split("_")))


def reproduce(
    out: str | Path,
    config: dict | None = None,
    force: bool = False,
    stream: TextIO | None = None,
    title: str | None = None,
) -> dict:
    """Run the pipeline end to end and write every output into ``out``, all or nothing.

    Parameters
    ----------
    out : path-like
        Output folder; must be absent or empty unless ``force``.
    config : dict, optional
        As returned by :func:`smartbeam_rs.config.load_config` (default: the paper).
    force : bool
        Replace a non-empty ``out``.
    stream : file-like, optional
        Where the stage timings and progress go (default: standard error).
    title : str, optional
        Title of the report (default: the paper's).

    Returns
    -------
    dict
        ``{"out": Path, "rows": [...], "markdown": str, "stage_times": {...}}``.

    Raises
    ------
    InputError
        Occupied output folder (checked before any work) or an invalid configuration.
    """
    from .report.figures import plot_sample_rate_study
    from .robustness_report import robustness_stage, robustness_study

    config = load_config() if config is None else check_config(config)
    title = TITLE if title is None else title
    check_output_dir(out, force)
    stages = Stages(total=11, stream=stream)
    start = time.perf_counter()
    beam, fe, plant, load_set, noise = prepare(config, stages)
    weights, P, records = design_controllers(plant, config, stages)
    with stages.stage("closed-loop simulations"):
        runs = run_simulations(plant, records, load_set, noise, config, stages)
    with stages.stage(
        f"digital implementation ({len(DIGITAL_RATES)} rates, discrete order {config['hifoo']['order']})"
    ):
        studies, failures = digital_implementation(plant, P, records, load_set, config, stages)
    with stages.stage(robustness_stage(config)):
        robust = robustness_study(beam, weights, records, load_set, noise, config, stages)
    rows = _finite(comparison_rows(records, runs, plant.tip_node))
    markdown = comparison_markdown(rows)
    digital = digital_markdown(studies, failures)
    robustness = robust.markdown()
    with stages.stage("figures and report"), atomic_output_dir(out, force) as staging:
        figures = write_figures(staging, fe, plant, weights, P, records, runs, load_set, config)
        figures.append(
            (
                "Digital implementation — sampled-data loop's spectral radius and free-end RMS reduction "
                "against the sample rate (Tustin, one-sample delay)",
                plot_sample_rate_study(studies, staging / "sample_rates.png"),
            )
        )
        figures += robust.figures(staging)
        notes = (
            run_notes(beam, fe, plant, P, records, config)
            + digital_notes(studies)
            + failures
            + robust.notes()
            + robust.failures
        )
        results = {
            "title": title,
            "notes": notes,
            "natural_frequencies_hz": fe.natural_frequencies().tolist(),
            "designs": [
                {
                    "controller": r.name,
                    "order": r.order,
                    "closed_loop_norm": r.closed_loop_norm,
                    "gamma": r.gamma,
                    "design_time_s": r.design_time,
                }
                for r in records
            ],
            "rows": rows,
            "digital": {name: study.rows() for name, study in studies.items()},
            "robustness": robust.results(),
            "config": config,
            "stage_times_s": dict(stages.times),
            "environment": {"python": platform.python_version(), "machine": platform.machine()},
        }
        document = f"# {title}\n\n" + markdown + "\n\n" + digital + "\n" + robustness
        write_text_atomic(staging / "comparison.md", document)
        write_text_atomic(staging / "digital.md", digital)
        write_text_atomic(staging / "robustness.md", robustness)
        write_text_atomic(staging / "report.html", html_report(title, rows, figures, notes))
        results["stage_times_s"]["total"] = time.perf_counter() - start
        text = json.dumps(_finite(results), indent=2, default=_json_value, allow_nan=False)
        write_text_atomic(staging / "results.json", text)
    total = time.perf_counter() - start
    print(f"total: {total:.1f} s", file=stages.stream)
    return {"out": Path(out), "rows": rows, "markdown": markdown, "stage_times": stages.times}


TITLE = "smartbeam_rs — active vibration control of the paper's smart cantilever"


def robustness_run(
    out: str | Path,
    config: dict | None = None,
    force: bool = False,
    stream: TextIO | None = None,
    title: str | None = None,
) -> dict:
    """``smartbeam robustness``: the run's designs under ``config['robustness']``'s uncertainty,
    written into ``out`` all or nothing: ``robustness.md``, ``robustness.json`` and the figures
    (:mod:`smartbeam_rs.robustness_report`).

    Parameters
    ----------
    out, config, force, stream
        As for :func:`reproduce`.
    title : str, optional
        Title of the report.

    Returns
    -------
    dict
        ``{"out": Path, "markdown": str, "study": RobustnessStudy, "stage_times": {...}}``.

    Raises
    ------
    InputError
        Occupied output folder (checked before any work) or an invalid configuration.
    """
    from .robustness_report import robustness_stage, robustness_study

    config = load_config() if config is None else check_config(config)
    title = "smartbeam_rs — robustness under parametric uncertainty" if title is None else title
    check_output_dir(out, force)
    stages = Stages(total=8, stream=stream)
    start = time.perf_counter()
    beam, fe, plant, load_set, noise = prepare(config, stages)
    weights, P, records = design_controllers(plant, config, stages)
    with stages.stage(robustness_stage(config)):
        study = robustness_study(beam, weights, records, load_set, noise, config, stages)
    markdown = study.markdown()
    with stages.stage("figures and report"), atomic_output_dir(out, force) as staging:
        figures = study.figures(staging)
        notes = run_notes(beam, fe, plant, P, records, config) + study.notes()
        lines = [f"# {title}", "", *(f"- {note}" for note in notes), "", markdown, "## Figures", ""]
        lines += [f"![{caption}]({path.name})" for caption, path in figures]
        write_text_atomic(staging / "robustness.md", "\n".join(lines) + "\n")
        results = {
            "title": title,
            "notes": notes,
            "designs": [
                {"controller": r.name, "order": r.order, "closed_loop_norm": r.closed_loop_norm}
                for r in records
            ],
            "robustness": study.results(),
            "figures": [path.name for _, path in figures],
            "config": config,
            "stage_times_s": {**stages.times, "total": time.perf_counter() - start},
            "environment": {"python": platform.python_version(), "machine": platform.machine()},
        }
        text = json.dumps(_finite(results), indent=2, default=_json_value, allow_nan=False)
        write_text_atomic(staging / "robustness.json", text)
    print(f"total: {time.perf_counter() - start:.1f} s", file=stages.stream)
    return {"out": Path(out), "markdown": markdown, "study": study, "stage_times": stages.times}


def digital_implementation(
    plant: Plant, P, records: list, load_set: dict, config: dict, stages: Stages
) -> tuple[dict, list[str]]:
    """``({name: SampleRateStudy}, failures)``: every design at :data:`DIGITAL_RATES` (Tustin,
    a one-sample delay), then the discrete fixed-order design at :data:`DIGITAL_RATE` (started
    from the Tustin sampling of the continuous one) at its own rate; the wind load (the
    first load of a run without wind) over ``simulation.t_final``. A discrete design that
    finds no stabilising controller is reported in ``failures``, not raised: the rest of the
    report still stands."""
    import warnings

    from .digital import sample_rate_study
    from .discrete import discretize
    from .fixed_order import hifoo

    load = load_set["wind"] if "wind" in load_set else next(iter(load_set.values()))
    sim = config["simulation"]
    study = dict(load=load, delay=1, weights=P, v_max=sim["v_max"], t_final=sim["t_final"])
    studies = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # each study keeps its own warnings
        for record in records:
            studies[record.name] = sample_rate_study(plant, record.controller, rates=DIGITAL_RATES, **study)
        cfg = config["hifoo"]
        continuous = next(r for r in records if r.name.endswith("(HIFOO-style)")).controller
        try:
            fixed = hifoo(
                P,
                order=cfg["order"],
                dt=1 / DIGITAL_RATE,
                delay=1,
                seed=cfg["seed"],
                starts=cfg["starts"],
                max_time=cfg["max_time"],
                init=discretize(continuous, DIGITAL_RATE, "tustin"),
                progress=stages.progress("discrete fixed-order search"),
            )
        except NumericalError as exc:
            design = f"discrete order-{cfg['order']} design at {DIGITAL_RATE / 1e3:g} kHz"
            return studies, [f"Digital: no {design} with a one-sample delay: {exc}"]
        if fixed.info.get("stopped") == "interrupted":
            raise KeyboardInterrupt
        name = f"discrete H∞ order {fixed.order} at {DIGITAL_RATE / 1e3:g} kHz"
        studies[name] = sample_rate_study(
            plant, dataclasses.replace(fixed.controller, name=name), rates=(DIGITAL_RATE,), **study
        )
    return studies, []


def digital_markdown(studies: dict, failures: list[str]) -> str:
    """The digital-implementation section: one sample-rate table per design, then what failed."""
    parts = ["## Digital implementation", ""]
    for study in studies.values():
        parts += [study.to_markdown(), ""]
        parts += [f"- warning: {w}" for w in study.warnings] + ([""] if study.warnings else [])
    parts += [f"- {failure}" for failure in failures]
    return "\n".join(parts).rstrip() + "\n"


def digital_notes(studies: dict) -> list[str]:
    """One line per design: the slowest rate (of those studied) with a stable sampled loop."""
    notes = []
    for name, study in studies.items():
        stable = study.rates[study.stable]
        where = f"stable from {stable.min() / 1e3:g} kHz" if stable.size else "unstable at every rate studied"
        notes.append(f"Digital ({study.method}, one-sample delay): {name} is {where}.")
    return notes


def run_notes(beam: Beam, fe: FEModel, plant: Plant, P, records: list, config: dict) -> list[str]:
    """Short facts about the run shown on top of the report."""
    sim = config["simulation"]
    freqs = ", ".join(f"{f:.1f}" for f in fe.natural_frequencies()[:4])
    notes = [
        f"Beam: {beam.boundary}, {fe.mesh.n_elements} elements, {fe.n_actuators} actuators and "
        f"{fe.n_sensors} sensor patches, {fe.n_dof} DOF, first natural frequencies {freqs} Hz.",
        f"Plant: {plant.n_states} states, outputs '{plant.output_kind}' ({plant.ny}), reductions measured at "
        f"x = {plant.node_positions[plant.tip_node]:.4g} m.",
        f"Generalized plant: order {P.n_states}, w = {P.nw}, z = {P.nz}, y = {P.ny}, u = {P.nu}.",
        f"Simulations: {sim['t_final']} s at dt = {sim['dt']} s ({sim['method']}), "
        f"actuators saturated at ±{sim['v_max']} V, sensor noise ±{config['noise']['relative']:.0%} of the "
        f"signal + {config['noise']['absolute']:.3g}; weights: {config['weights']['kind']}.",
        "Reductions compare the free-end displacement with and without control; "
        "the norms are ‖F_l(P, K)‖∞ recomputed on the weighted plant for every design.",
    ]
    return notes


def _finite(value):
    """``value`` with every non-finite float replaced by ``"inf"``, ``"-inf"`` or ``"nan"`` (strict JSON)."""
    if isinstance(value, float) and not np.isfinite(value):
        return "nan" if np.isnan(value) else ("inf" if value > 0 else "-inf")
    if isinstance(value, dict):
        return {key: _finite(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(item) for item in value]
    return value


def _json_value(value):
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"cannot serialise {type(value).__name__}")


def modes_table(config: dict) -> str:
    """``smartbeam modes``: FE natural frequencies beside the bare-beam analytical values."""
    beam, fe, _ = build_model(check_config(config))
    freqs = fe.natural_frequencies()
    exact = beam.replace(patches=()).analytical_frequencies(min(5, freqs.size))
    lines = [
        f"{beam.boundary}, {fe.mesh.n_elements} elements, {fe.n_actuators} actuators, {fe.n_dof} DOF",
        f"{'mode':>4} {'FE (Hz)':>12} {'bare beam, exact (Hz)':>22}",
    ]
    for k, f in enumerate(freqs):
        reference = f"{exact[k]:22.2f}" if k < exact.size else f"{'':>22}"
        lines.append(f"{k + 1:>4} {f:12.2f} {reference}")
    return "\n".join(lines) + "\n"


def design_table(config: dict, stream: TextIO | None = None) -> str:
    """``smartbeam design``: the three designs with their certified closed-loop norms."""
    _, _, plant = build_model(check_config(config))
    _, P, records = design_controllers(plant, config, Stages(total=4, stream=stream))
    lines = [
        f"generalized plant: order {P.n_states}, nw={P.nw}, nz={P.nz}, ny={P.ny}, nu={P.nu}",
        f"{'controller':<28} {'order':>5} {'‖F_l(P,K)‖∞':>12} {'γ':>10} {'time (s)':>9}",
    ]
    for r in records:
        gamma = "—" if r.gamma is None else f"{r.gamma:.4g}"
        seconds = "—" if r.design_time is None else f"{r.design_time:.2f}"
        lines.append(f"{r.name:<28} {r.order:>5} {r.closed_loop_norm:>12.4g} {gamma:>10} {seconds:>9}")
    return "\n".join(lines) + "\n"


def simulation_table(config: dict, stream: TextIO | None = None) -> str:
    """``smartbeam simulate``: reductions and peak voltages of every design and load."""
    stages = Stages(total=7, stream=stream)
    _, _, plant, load_set, noise = prepare(check_config(config), stages)
    _, _, records = design_controllers(plant, config, stages)
    with stages.stage("closed-loop simulations"):
        runs = run_simulations(plant, records, load_set, noise, config, stages)
    return comparison_markdown(comparison_rows(records, runs, plant.tip_node))
