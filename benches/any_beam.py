"""Any beam: supports, patches by position, weights from the plant, the paper's own controller.

Run after a release build (``maturin develop -r``)::

    python benches/any_beam.py [--t-final 0.5] [--hifoo-time 30] [--only SECTION ...]

Sections (all by default):

``frequencies``
    Relative error of the first five elastic frequencies of the bare Table 1 beam against
    beam theory for every support, at 100 elements (dense) and 2·10⁴ elements (sparse
    shift-invert on the flexibility sweeps / force method).
``parity``
    A patch by position against the same patch by element index (M, K, F, S) on every
    support, and Rust against the NumPy twin on 30 seeded random layouts.
``weights``
    Free-end peak/RMS reductions and peak voltage under the three loads of §5 (``Noise.paper()``,
    500 V, dt = 1e-5) for ``Weights.paper()`` and ``Weights.for_plant`` designs, full order
    (``hinfsyn``) and order 2 (``hifoo``, started from the full-order design).
``aluminium``
    The 0.5 m × 30 mm × 2 mm aluminium beam (20 elements, PZT pairs on the two root elements,
    ζ = 0.5 %, 6-mode plant): for_plant designs under a 1 mN·s tip impulse.
``paper_controller``
    The printed §7.3 controller in both signs (``sb.assess_controller``).
``cost``
    Assembly of a uniform mesh against a mesh refined by patches by position (same number of
    patches, each edge inside an element), and the stiffness solve and modal analysis of
    each support against the cantilever, timed interleaved in the same run.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

from _timing import interleaved_best_times  # noqa: E402
from test_any_beam import random_layout_beam  # noqa: E402
from test_design_any_beam import aluminium_beam, reductions  # noqa: E402

import smartbeam_rs as sb  # noqa: E402
from smartbeam_rs import _core  # noqa: E402
from smartbeam_rs.reference import fem as ref_fem  # noqa: E402

BOUNDARIES = ("clamped-free", "clamped-clamped", "clamped-pinned", "pinned-pinned", "free-free")
V_MAX, DT = 500.0, 1e-5


def relative(a, b) -> float:
    a, b = np.asarray(a), np.asarray(b)
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300)) if b.size else 0.0


def frequencies() -> None:
    print("## Bare-beam frequencies against beam theory (max relative error, first 5 elastic modes)")
    print(f"{'boundary':<17}{'100 el.':>10}{'2e4 el.':>10}  rigid modes")
    for boundary in BOUNDARIES:
        errors, rigid = [], 0
        for n in (100, 20_000):
            beam = sb.Beam(n_elements=n, patches=(), boundary=boundary)
            exact = beam.analytical_frequencies(7)
            hz = beam.assemble().natural_frequencies(7)
            elastic = exact > 0
            rigid = int(np.count_nonzero(hz[~elastic] == 0))
            errors.append(np.max(np.abs(hz[elastic][:5] / exact[elastic][:5] - 1)))
        print(f"{boundary:<17}{errors[0]:>10.2e}{errors[1]:>10.2e}  {rigid}")


def parity() -> None:
    print("\n## Patch by position vs by element index (max relative difference)")
    for boundary in BOUNDARIES:
        beam = sb.Beam(n_elements=12, patches=(2, 7), boundary=boundary)
        l = beam.length / 12
        placed = beam.replace(patches=(sb.Patch(2 * l, l), sb.Patch(7 * l, l))).assemble()
        fe = beam.assemble()
        diffs = [relative(getattr(placed, m), getattr(fe, m)) for m in ("M", "K", "F", "S")]
        print(f"{boundary:<17}" + "".join(f"{name} {d:.1e}  " for name, d in zip("MKFS", diffs, strict=True)))

    worst = dict.fromkeys(("M", "K", "F", "S", "parts", "solve"), 0.0)
    for seed in range(30):
        rng = np.random.default_rng(seed)
        beam = random_layout_beam(rng)
        fe = beam.assemble()
        mass, stiffness, _, _ = ref_fem.assemble_beam(beam)
        F, S = ref_fem.couplings(beam)
        parts = fe.parts()
        twin = ref_fem.assemble_parts(beam)[:4]
        rhs = rng.standard_normal((fe.n_dof, 2))
        for key, value in (
            ("M", relative(fe.mass_band, mass)),
            ("K", relative(fe.stiffness_band, stiffness)),
            ("F", relative(fe.F, F)),
            ("S", relative(fe.S, S)),
            (
                "parts",
                max(
                    relative(a, b)
                    for a, b in zip(
                        (
                            parts.mass_host_band,
                            parts.mass_patch_band,
                            parts.stiffness_host_band,
                            parts.stiffness_patch_band,
                        ),
                        twin,
                        strict=True,
                    )
                ),
            ),
            ("solve", relative(fe.solve_stiffness(rhs), ref_fem.solve_stiffness(beam, rhs))),
        ):
            worst[key] = max(worst[key], value)
    print("Rust vs NumPy twin, 30 random layouts: " + ", ".join(f"{k} {v:.1e}" for k, v in worst.items()))


def _designs(P, hifoo_time, tol=1e-4):
    start = time.perf_counter()
    full = sb.hinfsyn(P, tol=tol)
    full_time = time.perf_counter() - start
    start = time.perf_counter()
    try:
        fixed = sb.hifoo(P, order=2, seed=0, init=full, max_time=hifoo_time)
    except sb.InputError:  # an unstable full-order controller cannot be truncated to order 2
        fixed = sb.hifoo(P, order=2, seed=0, max_time=hifoo_time)
    return {
        "full order": (full.controller, full.gamma, full_time),
        "order 2": (fixed.controller, fixed.gamma, time.perf_counter() - start),
    }


def weights(t_final: float, hifoo_time: float) -> None:
    print(f"\n## Paper beam: Weights.paper() vs Weights.for_plant ({t_final:g} s, dt = {DT:g} s, ZOH)")
    fe = sb.Beam.paper().assemble()
    plant = fe.plant()
    loads = {
        "constant": sb.loads.step(fe, duration=t_final),
        "sinusoidal": sb.loads.sine(fe, duration=t_final, dt=DT),
        "wind": sb.loads.wind(fe, turbulence_intensity=0.2, duration=t_final, dt=1e-4),
    }
    W = sb.Weights.for_plant(plant)
    corners = ", ".join(
        f"{n} {getattr(W, n).corner[0] / 2 / np.pi:.0f} Hz" for n in ("W_y", "W_d", "W_u", "W_n")
    )
    print(f"for_plant corners: {corners}")
    print(f"{'weights':<11}{'design':<12}{'γ':>8}{'time':>7}  " + "  ".join(f"{n:>22}" for n in loads))
    print(f"{'':<38}" + "  ".join(f"{'peak  RMS  max|V|':>22}" for _ in loads))
    for label, weights in (("paper", sb.Weights.paper()), ("for_plant", W)):
        for name, (K, gamma, seconds) in _designs(sb.generalized_plant(plant, weights), hifoo_time).items():
            cells = reductions(plant, K, loads, t_final)
            row = "  ".join(f"{p:6.1f} {r:6.1f} {v:7.1f}" for p, r, v in cells.values())
            print(f"{label:<11}{name:<12}{gamma:>8.3f}{seconds:>6.1f}s  {row}")


def aluminium(hifoo_time: float) -> None:
    print("\n## Aluminium beam, Weights.for_plant, 1 mN·s tip impulse, 1 s")
    beam = aluminium_beam()
    fe = beam.assemble()
    print(f"modes (Hz): {np.round(fe.natural_frequencies(6), 1)}")
    impulse = sb.loads.impulse(fe, duration=1.0)
    for outputs in ("displacement", "sensor"):
        plant = fe.plant(n_modes=6, outputs=outputs)
        W = sb.Weights.for_plant(plant)
        P = sb.generalized_plant(plant, W)
        print(
            f"outputs={outputs}: generalized plant {P.n_states} states, "
            f"band {W.W_y.corner[0] / 2 / np.pi:.1f} Hz"
        )
        designs = _designs(P, hifoo_time, tol=1e-3)
        for name, (K, gamma, seconds) in designs.items():
            a = sb.assess_controller(plant, K, {"impulse": impulse}, dt=DT, v_max=V_MAX)
            o = a.loads["impulse"]
            print(
                f"  {name:<11} γ = {gamma:8.3f} ({seconds:5.1f} s)  abscissa {a.spectral_abscissa:8.3f} 1/s  "
                f"RMS {o.rms_reduction:5.1f} %  peak {o.peak_reduction:5.1f} %  max|V| {o.max_voltage:6.1f}"
            )


def paper_controller(t_final: float) -> None:
    print("\n## The paper's §7.3 controller on our plant")
    fe = sb.Beam.paper().assemble()
    loads = {
        "constant": sb.loads.step(fe, duration=t_final),
        "sinusoidal": sb.loads.sine(fe, duration=t_final, dt=DT),
        "wind": sb.loads.wind(fe, turbulence_intensity=0.2, duration=t_final, dt=1e-4),
    }
    for printed in (False, True):
        print(sb.assess_controller(fe.plant(), sb.paper_controller(as_printed=printed), loads).to_markdown())
        print()


def cost() -> None:
    print("\n## Cost of refined meshes and other supports (best of interleaved runs; shared machine)")
    print(f"{'elements':>9}{'uniform':>11}{'refined':>11}{'ratio':>7}{'nodes':>9}")
    for n in (1_000, 10_000, 100_000):
        l = 0.3 / n
        uniform = sb.Beam(n_elements=n, patches=tuple(range(0, n, 10)))
        refined = uniform.replace(patches=tuple(sb.Patch((e + 0.3) * l, 0.5 * l) for e in range(0, n, 10)))
        args = [b._kernel_arguments() for b in (uniform, refined)]
        (tu, tr), _ = interleaved_best_times([lambda a=a: _core.assemble_beam(**a) for a in args], budget=1.5)
        print(f"{n:>9}{tu * 1e3:>9.2f}ms{tr * 1e3:>9.2f}ms{tr / tu:>6.2f}x{refined.mesh.positions.size:>9}")
    n = 20_000
    print(f"\nstiffness solve (1 rhs) and 6 modes at {n} elements, against clamped-free:")
    fes = [sb.Beam(n_elements=n, patches=(), boundary=b).assemble() for b in BOUNDARIES]
    rhs = [np.ones((fe.n_dof, 1)) for fe in fes]
    solve, _ = interleaved_best_times(
        [lambda fe=fe, r=r: fe.solve_stiffness(r) for fe, r in zip(fes, rhs, strict=True)], budget=2.0
    )
    modes, _ = interleaved_best_times([lambda fe=fe: fe.modes(6) for fe in fes], budget=6.0, min_calls=2)
    for boundary, ts, tm in zip(BOUNDARIES, solve, modes, strict=True):
        print(
            f"{boundary:<17} solve {ts * 1e3:7.2f} ms ({ts / solve[0]:4.2f}x)   "
            f"modes {tm:6.3f} s ({tm / modes[0]:4.2f}x)"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--t-final", type=float, default=0.5, help="simulated time of the §5 loads (s)")
    parser.add_argument("--hifoo-time", type=float, default=30.0, help="HIFOO budget per design (s)")
    sections = ("frequencies", "parity", "weights", "aluminium", "paper_controller", "cost")
    parser.add_argument("--only", nargs="+", choices=sections, default=sections)
    args = parser.parse_args()
    for section in args.only:
        if section == "weights":
            weights(args.t_final, args.hifoo_time)
        elif section == "aluminium":
            aluminium(args.hifoo_time)
        elif section == "paper_controller":
            paper_controller(args.t_final)
        else:
            globals()[section]()


if __name__ == "__main__":
    main()
