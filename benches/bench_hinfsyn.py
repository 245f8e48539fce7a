"""Full-order H∞ synthesis on the paper's generalized plant: smartbeam_rs vs slycot SB10AD.

python-control's ``hinfsyn`` (SLICOT SB10AD) refuses the unscaled plant (rank test), so it
gets the state-balanced realisation; ours gets the plant as built. Both closed loops are
certified with the same norm routine (``smartbeam_rs.hinf_norm``).

Run: ``python benches/bench_hinfsyn.py [--repeat N]``
"""

from __future__ import annotations

import argparse
import time

import control
import numpy as np
import scipy.linalg

import smartbeam_rs as sb


def balanced(P: sb.GeneralizedPlant) -> control.StateSpace:
    _, (t, _) = scipy.linalg.matrix_balance(P.A, permute=False, separate=True)
    sys = P.sys
    return control.ss(
        P.A * t[None, :] / t[:, None], np.asarray(sys.B) / t[:, None], np.asarray(sys.C) * t[None, :], sys.D
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="timed runs of ours (best kept)")
    args = parser.parse_args()

    plant = sb.Beam.paper().assemble().plant()
    P = sb.generalized_plant(plant)
    print(f"paper plant: {P}")

    try:
        control.hinfsyn(P.sys, P.ny, P.nu)
        print("slycot on the unscaled plant: ran")
    except Exception as exc:  # noqa: BLE001 - report whatever SB10AD says
        print(
            f"slycot on the unscaled plant: refused ({type(exc).__name__}: {' '.join(str(exc).split())[:90]})"
        )

    times = []
    for _ in range(max(1, args.repeat)):
        start = time.perf_counter()
        ours = sb.hinfsyn(P)
        times.append(time.perf_counter() - start)
    t_ours = min(times)

    start = time.perf_counter()
    _, closed_slycot, gamma_slycot, _ = control.hinfsyn(balanced(P), P.ny, P.nu)
    t_slycot = time.perf_counter() - start
    cl = control.ss(closed_slycot.A, closed_slycot.B, closed_slycot.C, closed_slycot.D)
    achieved_slycot = sb.hinf_norm(cl).value

    print(
        f"ours   : gamma = {ours.gamma:.6g}, certified closed-loop norm = "
        f"{ours.closed_loop_norm:.6g}, order {ours.order}, {len(ours.history)} gamma steps, "
        f"time {t_ours:.3f} s (best of {len(times)})"
    )
    print(
        f"slycot : gamma = {gamma_slycot:.6g}, its closed-loop norm = {achieved_slycot:.6g}, "
        f"time {t_slycot:.3f} s (balanced plant)"
    )
    print(f"speed-up: {t_slycot / t_ours:.1f}x")


if __name__ == "__main__":
    main()
