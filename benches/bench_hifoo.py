"""Fixed-order H∞ (HIFOO style): objective speed, COMPleib vs HIFOO 3.5, the paper plant.

Run after ``maturin develop -r``::

    python benches/bench_hifoo.py

1. objective + gradient evaluations per second, Rust vs the NumPy twin, same points;
2. the COMPleib table (AC1, HE1, REA1; orders 0–2): our norm and wall time against HIFOO 3.5's
   recorded ones (seed 0, 3 random starts plus the static-gain and balanced-truncation
   candidates, unconstrained controller stability as HIFOO);
3. the order-2 design of the paper plant, same candidates (wall time, norm vs full order).

``python benches/bench_hifoo.py --sizes 4 8 12`` prints the larger-beam table instead: beams of
4, 8, 12 elements with a sensor/actuator pair on each and ``Weights.paper`` sized to them
(``2n`` disturbances, ``n`` inputs, measurements and performance outputs: P of order ``9n``),
``hinfsyn`` (the baseline, measured in the same run) against the order-2 ``hifoo`` (seed 0, 3
random starts): wall and process CPU time, norms and their ratio, evaluations.

``python benches/bench_hifoo.py --multi-model`` prints the multi-model rows instead: one order-2
controller for the 27 plants of a 3×3×3 grid of ±25 % beams — host and patch moduli and host
density, then host modulus and host and patch densities (:data:`MULTI_MODEL_BOXES`) — and for
the 81 plants of all four, its certified worst case against max_j γ_j (the full-order optimum
of each plant, a lower bound for any single controller; the ``hinfsyn`` runs are the
baseline), and its Monte Carlo worst case over 10⁴ samples of the same box against the grid's.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

import smartbeam_rs as sb
from smartbeam_rs import fixed_order as fo
from smartbeam_rs.reference import fixed_order as ref

COMPLEIB = Path(__file__).resolve().parents[1] / "tests" / "data" / "compleib"
KEYS = ("A", "B1", "B2", "C1", "C2", "D11", "D12", "D21", "D22")


def load(name):
    data = json.loads((COMPLEIB / f"{name}.json").read_text())
    return sb.GeneralizedPlant.from_matrices(*[np.array(data[k]) for k in KEYS]), data


def rate(evaluate, xs, min_time=1.0):
    count, start = 0, time.perf_counter()
    while True:
        for x in xs:
            evaluate(x)
        count += len(xs)
        elapsed = time.perf_counter() - start
        if elapsed >= min_time:
            return count / elapsed


def objective_speed(label, P, design):
    norm = fo._Normalisation.of(P)
    order = design.order
    rust = fo._backend([norm], order, 0.0, False)
    p = norm.plant
    twin = ref.Objective(*[getattr(p, k) for k in KEYS], order=order, stable_controller=False)
    x0 = norm.to_normalised(design.controller)
    rng = np.random.default_rng(0)
    xs = [x0 + 1e-6 * rng.standard_normal(x0.size) for _ in range(8)]
    xs = [x for x in xs if np.isfinite(rust.evaluate(x, "hinf")[0])] or [x0]
    _, _, warm = rust.evaluate(x0, "hinf")
    assert np.isfinite(twin.evaluate(xs[0], "hinf")[0]), "benchmark points must be stabilising"
    r = rate(lambda x: rust.evaluate(x, "hinf", warm), xs)
    t = rate(lambda x: twin.evaluate(x, "hinf"), xs[:2], min_time=2.0)
    print(f"  {label:<28} Rust {r:10.0f}/s   NumPy twin {t:8.1f}/s   ratio {r / t:7.1f}x")


def main():
    print("Fixed-order H∞ (HIFOO style)")
    designs = {}
    print("\nCOMPleib vs HIFOO 3.5 (seed 0, starts=3, stable_controller=False)")
    print(
        f"  {'plant':<5} {'k':>2} {'ours':>12} {'HIFOO':>12} {'ratio':>8} "
        f"{'ours s':>8} {'HIFOO s':>8} {'speed-up':>9}"
    )
    for name in ("AC1", "HE1", "REA1"):
        P, data = load(name)
        for order in (0, 1, 2):
            start = time.perf_counter()
            d = sb.hifoo(P, order=order, seed=0, starts=3, stable_controller=False)
            wall = time.perf_counter() - start
            rec = data["hifoo_3_5_octave"][str(order)]
            designs[(name, order)] = (P, d)
            print(
                f"  {name:<5} {order:>2} {d.closed_loop_norm:12.6g} {rec['hinf']:12.6g} "
                f"{d.closed_loop_norm / rec['hinf']:8.4f} {wall:8.2f} {rec['wall_s']:8.2f} "
                f"{rec['wall_s'] / wall:8.1f}x"
            )

    plant = sb.Beam.paper().assemble().plant()
    P = sb.generalized_plant(plant, sb.Weights.paper())
    print("\nPaper plant (36 states, 4 in, 4 out), order 2, seed 0, starts=3 (2 cores)")
    start = time.perf_counter()
    d = sb.hifoo(P, order=2, seed=0, starts=3)
    wall = time.perf_counter() - start
    full = d.info["full_order_norm"]
    print(
        f"  wall {wall:.1f} s (incl. hinfsyn start), ‖T_zw‖∞ = {d.closed_loop_norm:.6g}, "
        f"full order {full:.6g}, ratio {d.closed_loop_norm / full:.3f}, "
        f"{d.info['evaluations']} evaluations, winning start {d.info['start']!r}"
    )

    print("\nObjective + gradient evaluations (H∞ phase), same points")
    objective_speed("HE1 order 2 (6 states)", *designs[("HE1", 2)])
    objective_speed("AC1 order 2 (7 states)", *designs[("AC1", 2)])
    objective_speed("paper order 2 (38 states)", P, d)


def sized_plant(n_elements: int) -> sb.GeneralizedPlant:
    """The beam of ``n_elements`` with a pair on each, under ``Weights.paper`` sized to it."""
    n = n_elements
    weights = sb.Weights.paper(n_disturbances=2 * n, n_inputs=n, n_outputs=n, n_performance=n)
    return sb.generalized_plant(sb.Beam(n_elements=n).assemble().plant(), weights)


def sizes(elements):
    print("Order-2 hifoo on larger beams (Weights.paper sized to the beam, seed 0, starts=3, 2 cores)")
    print(
        f"  {'elements':>8} {'P order':>7} {'hinfsyn s':>9} {'hifoo s':>8} {'CPU s':>7} "
        f"{'full γ':>9} {'hifoo γ':>9} {'ratio':>6} {'evals':>6}  winner"
    )
    for n in elements:
        P = sized_plant(n)
        start = time.perf_counter()
        gamma = sb.hinfsyn(P).closed_loop_norm
        baseline = time.perf_counter() - start
        cpu, start = time.process_time(), time.perf_counter()
        d = sb.hifoo(P, order=2, seed=0, starts=3)  # its own hinfsyn start included, as above
        wall, cpu = time.perf_counter() - start, time.process_time() - cpu
        print(
            f"  {n:>8} {P.n_states:>7} {baseline:9.2f} {wall:8.1f} {cpu:7.1f} {gamma:9.5g} "
            f"{d.closed_loop_norm:9.5g} {d.closed_loop_norm / gamma:6.3f} {d.info['evaluations']:>6}  "
            f"{d.info['start']}{' (' + d.info['stopped'] + ')' if d.info['stopped'] else ''}",
            flush=True,
        )


#: The boxes of the multi-model row. The issue asks for "a 3×3×3 grid of ±25 % beams (moduli and
#: densities)": three of the four moduli and densities, which leaves two readings — both moduli
#: and the host density, or the host modulus and both densities — and both are measured. The
#: four together (a 3⁴ grid) are measured for comparison.
MULTI_MODEL_BOXES = {
    "E, ρ, E_p": ("youngs_modulus", "density", "piezo_youngs_modulus"),
    "E, ρ, ρ_p": ("youngs_modulus", "density", "piezo_density"),
    "E, ρ, E_p, ρ_p": ("youngs_modulus", "density", "piezo_youngs_modulus", "piezo_density"),
}


def multi_model(samples: int = 10_000):
    beam = sb.Beam.paper()
    for label, fields in MULTI_MODEL_BOXES.items():
        unc = sb.Uncertainty(dict.fromkeys(fields, 0.25))
        plants = sb.plant_family(beam, unc, grid=3)
        print(f"Multi-model: {len(plants)} plants of a ±25 % box ({label}), order 2, seed 0 (2 cores)")
        start = time.perf_counter()
        gammas = [sb.hinfsyn(P).closed_loop_norm for P in plants]
        baseline = time.perf_counter() - start
        start = time.perf_counter()
        d = sb.hifoo(plants, order=2, seed=0)
        wall = time.perf_counter() - start
        worst = d.closed_loop_norm
        print(
            f"  {len(plants)} × hinfsyn {baseline:.1f} s: γ_j in [{min(gammas):.4g}, {max(gammas):.4g}]\n"
            f"  hifoo on the family {wall:.1f} s ({wall / baseline:.1f}× the {len(plants)} hinfsyn), "
            f"certified worst case {worst:.5g} = {worst / max(gammas):.3f} × max_j γ_j; "
            f"{len(d.info['rounds'])} rounds, active set {d.info['rounds'][-1][0]}, "
            f"{d.info['evaluations']} evaluations"
        )
        start = time.perf_counter()
        mc = sb.monte_carlo(beam, d, unc, n=samples, seed=0)
        mc_wall = time.perf_counter() - start
        mc_worst = float(np.max(mc.norms))
        print(
            f"  Monte Carlo {samples} samples {mc_wall:.1f} s: {int(mc.stable.sum())} stable, worst "
            f"{mc_worst:.5g} = {mc_worst / worst:.4f} × the grid's worst case"
        )


if __name__ == "__main__":
    import sys

    if "--multi-model" in sys.argv:
        multi_model()
    elif "--sizes" in sys.argv:
        sizes([int(a) for a in sys.argv[sys.argv.index("--sizes") + 1 :]] or [4, 8, 12])
    else:
        main()
