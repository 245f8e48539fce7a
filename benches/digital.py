"""Digital implementation: why a discrete design loses to the continuous one, and by how much.

Run after a release build (``maturin develop -r``)::

    python benches/digital.py [--only SECTION ...] [--hifoo-time 25]

Sections (all by default):

``bound``
    The paper beam (``Weights.paper()``) sampled at 5, 10 and 20 kHz with a one-sample
    delay: the discrete full-order H∞ optimum (``hinfsyn`` on the Cayley image of the
    sampled plant, an upper bound of what any order reaches on that objective) for both
    ways of sampling the weights (``weight_method`` "zoh": the whole weighted plant held;
    "matched": the beam held, the weights pole–zero matched), and the free-end RMS reduction
    of that controller under the wind load of the report (0.5 s, no noise, simulated at the
    controller's rate). At 5 kHz also without the delay.
``paper``
    ``sb.hifoo(P, order=2, dt=1/5000, delay=1)`` for both weight methods (default starts,
    no time budget unless ``--hifoo-time``), and the continuous order-2 design it must
    come within 10 points of (``hifoo`` started from the full-order design, 60 s budget, as
    in ``benches/paper_results.py``: a loaded machine gets less far), with their
    ``sample_rate_study`` rows under wind.
``aluminium``
    The issue's aluminium beam (0.5 m × 30 mm × 2 mm, ``patches=(0, 1)``, 6 modes, PZT as
    wide as the beam, the other parameters default) and the 20-element variant of
    ``tests/test_design_any_beam.py`` (ζ = 0.5 %): ``Weights.for_plant``, the full-order
    design's flags at 10 kHz, and a discrete ``hifoo`` design at 10 kHz (one-sample delay,
    ``starts=0``, order 2, else 3; each search 120 s at most unless ``--hifoo-time``) under a
    tip impulse.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

from test_design_any_beam import aluminium_beam  # noqa: E402

import smartbeam_rs as sb  # noqa: E402
from smartbeam_rs.digital import (  # noqa: E402
    cayley_plant,
    controller_from_cayley,
    sampled_generalized_plant,
    sampled_loop_matrix,
    spectral_radius,
)

T_FINAL = 0.5


def paper_case():
    fe = sb.Beam.paper().assemble()
    plant = fe.plant()
    wind = sb.loads.wind(fe, duration=T_FINAL, dt=1e-4)
    return fe, plant, sb.generalized_plant(plant, sb.Weights.paper()), wind


def wind_reduction(plant, K, load, delay: int) -> tuple[float, float]:
    """Free-end RMS reduction (%) and largest voltage of ``K`` at its own rate."""
    opened = sb.simulate(plant, None, load, T_FINAL, K.dt)
    closed = sb.simulate(plant, K, load, T_FINAL, K.dt, delay=delay)
    return sb.reduction(opened, closed, metric="rms"), float(np.max(np.abs(closed.voltage)))


def bound() -> None:
    fe, plant, P, wind = paper_case()
    print("discrete full-order H∞ optimum on Weights.paper(), paper beam, wind load")
    print(f"{'rate':>8}{'delay':>6}{'weights':>9}{'γ':>9}{'loop ρ':>10}{'RMS red.':>10}{'max |V|':>9}")
    for fs, delay in ((5e3, 1), (5e3, 0), (1e4, 1), (2e4, 1)):
        for method in ("zoh", "matched"):
            Pd = sampled_generalized_plant(P, 1 / fs, delay, method)
            full = sb.hinfsyn(cayley_plant(Pd))
            K = controller_from_cayley(full.controller, 1 / fs)
            rho = spectral_radius(sampled_loop_matrix(plant, K, delay))
            red, volts = wind_reduction(plant, K, wind, delay)
            print(
                f"{fs / 1e3:>6g}k{delay:>6}{method:>9}{full.closed_loop_norm:>9.4f}{rho:>10.6f}"
                f"{red:>9.1f}%{volts:>8.1f}V"
            )


def paper(hifoo_time: float | None) -> None:
    fe, plant, P, wind = paper_case()
    start = time.perf_counter()
    continuous = sb.hifoo(P, order=2, seed=0, init=sb.hinfsyn(P), max_time=60.0)
    opened = sb.simulate(plant, None, wind, T_FINAL, 1e-5)
    closed = sb.simulate(plant, continuous.controller, wind, T_FINAL, 1e-5)
    print(
        f"continuous order 2: γ = {continuous.closed_loop_norm:.4f} ({time.perf_counter() - start:.1f} s), "
        f"wind RMS reduction {sb.reduction(opened, closed, metric='rms'):.1f} % at dt = 1e-5 (no noise)"
    )
    for method in ("zoh", "matched"):
        start = time.perf_counter()
        design = sb.hifoo(P, order=2, dt=1 / 5000, delay=1, weight_method=method, max_time=hifoo_time)
        took = time.perf_counter() - start
        K = design.controller
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            study = sb.sample_rate_study(plant, K, rates=(5e3,), load=wind, weights=P, weight_method=method)
        print(
            f"discrete order 2 at 5 kHz, delay 1, {method} weights: γ = {design.closed_loop_norm:.4f} "
            f"(start {design.info['start']}, {took:.1f} s, stopped: {design.info['stopped'] or 'no'}), "
            f"loop ρ = {study.spectral_radius[0]:.6f}, wind RMS reduction {study.reduction[0]:.1f} %, "
            f"max |V| {study.max_voltage[0]:.1f}"
        )


def issue_aluminium_beam() -> sb.Beam:
    """The issue's beam: its dimensions, material and patches, a PZT as wide as the beam
    (the default 40 mm patch does not fit on 30 mm), every other parameter default."""
    return sb.Beam(
        length=0.5, width=0.03, thickness=0.002, density=2700.0, youngs_modulus=70e9, piezo_width=0.03,
        patches=(0, 1),
    )  # fmt: skip


def aluminium(hifoo_time: float | None) -> None:
    for label, beam in (("issue (4 elements, ζ = 1 %)", issue_aluminium_beam()),
                        ("test_design_any_beam (20 elements, ζ = 0.5 %)", aluminium_beam())):  # fmt: skip
        fe = beam.assemble()
        plant = fe.plant(n_modes=6)
        P = sb.generalized_plant(plant, sb.Weights.for_plant(plant))
        full = sb.hinfsyn(P)
        with warnings.catch_warnings(record=True) as flags:
            warnings.simplefilter("always", UserWarning)
            sb.sample_rate_study(plant, full, rates=(1e4,))
        print(f"aluminium, {label}: full order γ = {full.closed_loop_norm:.4g}; flags at 10 kHz:")
        for flag in flags:
            print(f"    {flag.message}")
        impulse = sb.loads.impulse(fe, duration=T_FINAL)
        for order in (2, 3):
            start = time.perf_counter()
            try:
                design = sb.hifoo(P, order=order, dt=1e-4, delay=1, starts=0, max_time=hifoo_time or 120.0)
            except sb.NumericalError as exc:
                print(f"  order {order} at 10 kHz: none ({time.perf_counter() - start:.1f} s): {exc}")
                continue
            took = time.perf_counter() - start
            K = design.controller
            rho = spectral_radius(sampled_loop_matrix(plant, K, 1))
            red, volts = wind_reduction(plant, K, impulse, 1)
            print(
                f"  order {order} at 10 kHz, delay 1: γ = {design.closed_loop_norm:.4g} ({took:.1f} s), "
                f"loop ρ = {rho:.6f}, impulse RMS reduction {red:.1f} %, max |V| {volts:.1f}"
            )
            break


SECTIONS = {"bound": bound, "paper": paper, "aluminium": aluminium}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", nargs="+", choices=sorted(SECTIONS), default=list(SECTIONS))
    parser.add_argument("--hifoo-time", type=float, default=None, help="budget of each discrete hifoo (s)")
    args = parser.parse_args()
    for name in args.only:
        print(f"== {name}")
        start = time.perf_counter()
        SECTIONS[name](args.hifoo_time) if name != "bound" else SECTIONS[name]()
        print(f"({time.perf_counter() - start:.1f} s)")


if __name__ == "__main__":
    main()
