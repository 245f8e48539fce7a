"""The μ engine on the size of the paper beam's field-level LFT: 40×40, five real blocks of 8.

An 8-mass spring chain with five uncertain parameters, each a repeated real block of size 8 (the
mass matrix, the damping, the springs, the grounding springs, a set of point masses), closed by
collocated velocity feedback, gives a stable loop M(s) with 16 states seen by a 40×40 Δ. Timed:

* one frequency at the first resonance: the D-only (Osborne) bound, the D–G upper bound, the
  lower bound (power iteration + polish + homotopy), each with its value;
* the sweep ``mu_sweep`` on a 200-point grid (plus 0, the poles' frequencies and the peak
  refinement), with its margin interval.

Reference row (same run): one Clarabel feasibility SDP of the same LMI at one β, which is what a
bisection on a general conic solver costs per step (``--clarabel``; ~1 min, needs clarabel).

Run: ``python benches/bench_mu.py [--points 200] [--clarabel]``. BLAS threads pinned to 1.
"""

from __future__ import annotations

import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from smartbeam_rs.mu import mu_lower_bound, mu_sweep, mu_upper_bound  # noqa: E402
from smartbeam_rs.norms import frequency_response  # noqa: E402
from smartbeam_rs.uncertain_lft import second_order_model  # noqa: E402


def chain_loop(ndof: int = 8, seed: int = 0, gain: float = 2.0):
    """The uncertain chain closed by u = −gain · (velocities of masses ndof and ndof/2)."""
    rng = np.random.default_rng(seed)
    masses = 1 + 0.3 * rng.random(ndof)
    springs = 100 * (1 + 0.3 * rng.random(ndof))
    M0 = np.diag(masses)
    K0 = np.zeros((ndof, ndof))
    for i in range(ndof):
        K0[i, i] += springs[i]
        if i + 1 < ndof:
            K0[i, i] += springs[i + 1]
            K0[i, i + 1] = K0[i + 1, i] = -springs[i + 1]
    D0 = 0.002 * K0 + 0.05 * M0
    F = np.zeros((ndof, 2))
    F[-1, 0] = F[ndof // 2, 1] = 1.0
    terms = {
        "mass": {"mass": 0.25 * M0},
        "damping": {"damping": 0.5 * D0},
        "stiffness": {"stiffness": 0.25 * K0},
        "ground": {"stiffness": 0.2 * np.diag(springs)},
        "point_masses": {"mass": 0.1 * np.diag(rng.random(ndof) + 0.5)},
    }
    model = second_order_model(M0, D0, K0, F, np.zeros((2, ndof)), velocity_outputs=F.T, terms=terms)
    return model.lft().close(-gain * np.eye(2), control=[0, 1], measured=[0, 1])


def timed(call):
    start = time.perf_counter()
    value = call()
    return value, time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=200)
    parser.add_argument("--clarabel", action="store_true")
    args = parser.parse_args()
    loop = chain_loop()
    A, B, C, D = loop.delta_loop()
    S = loop.structure
    poles = np.linalg.eigvals(A)
    w1 = float(np.sort(np.abs(poles.imag))[0])
    M = frequency_response((A, B, C, D), [w1])[0]
    print(f"loop: {A.shape[0]} states, Δ {S.shape[0]}×{S.shape[1]} ({S}), first resonance {w1:.4f} rad/s")
    d_only, t_d = timed(lambda: mu_upper_bound(M, S, max_iterations=0))
    upper, t_u = timed(lambda: mu_upper_bound(M, S))
    lower, t_l = timed(lambda: mu_lower_bound(M, S))
    print(f"σ̄(M) = {np.linalg.norm(M, 2):.5g}")
    print(f"D-only (Osborne) bound  {d_only.value:10.5g}   {t_d * 1e3:8.1f} ms")
    print(
        f"D–G upper bound         {upper.value:10.5g}   {t_u * 1e3:8.1f} ms  "
        f"({upper.iterations} it, {upper.reason})"
    )
    print(
        f"lower bound             {lower.value:10.5g}   {t_l * 1e3:8.1f} ms  (residual {lower.residual:.1e})"
    )
    sweep, t_s = timed(lambda: mu_sweep((A, B, C, D), S, n_points=args.points))
    print(
        f"sweep: {sweep.omega.size} frequencies in {t_s:.1f} s ({t_s / sweep.omega.size * 1e3:.0f} ms each); "
        f"peak {sweep.peak:.5g} at {sweep.peak_frequency:.5g} rad/s, lower {sweep.lower_peak:.5g}; "
        f"margin [{sweep.margin_lower:.5g}, {sweep.margin_upper:.5g}]"
    )
    for note in sweep.notes:
        print("  note:", note)
    if args.clarabel:
        from smartbeam_rs.reference.mu import lmi_upper_bound

        _, t_c = timed(lambda: lmi_upper_bound(M, [("real", 8)] * 5, rtol=0.9))
        print(f"Clarabel, one LMI feasibility problem: {t_c:.1f} s ({t_c / t_u:.0f}× the whole D–G descent)")


if __name__ == "__main__":
    main()
