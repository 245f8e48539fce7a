"""Benchmark: H∞ norm and σ sweeps, Rust vs SLICOT AB13DD (slycot) vs the NumPy twin.

Run after a release build (``maturin develop -r``)::

    python benches/bench_hinf.py

Same systems, same run; prints times and ratios (< 1 means Rust is faster). Rust and
AB13DD are called in turn for two seconds per system and the best call of each counts,
so a slow spell of a shared machine slows both alike. Random systems
are block-diagonal modal forms (ζ down to 1e-4) behind a random similarity, 4 inputs and
4 outputs; the paper's open loop is ``[u; d] → y`` of ``sb.Beam.paper().assemble().plant()``
and its closed loop ``T_zw`` with the full-order ``sb.hinfsyn`` controller (AB13DD gets the
balanced paper models: unbalanced it is off by ~1e-6 on the open loop).

A second table times discrete-time models (``dt > 0``, AB13DD with ``DICO = "D"``): the
random modal systems sampled exactly at 1 kHz (``reference.systems.random_discrete_system``,
poles from next to ``z = 1`` to beyond the Nyquist frequency) and the paper's open loop
sampled (ZOH) at 5 kHz.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import control
import numpy as np
import scipy.linalg
import slycot

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _timing import interleaved_best_times  # noqa: E402

import smartbeam_rs as sb  # noqa: E402
from smartbeam_rs.reference import norms as ref  # noqa: E402
from smartbeam_rs.reference.systems import random_discrete_system, random_modal_system  # noqa: E402


def best_time(fn, repeat):
    """Best wall time of ``repeat`` calls (seconds) and the last result."""
    best, out = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def ab13dd(A, B, C, D, dico="C"):
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    jobd = "D" if np.any(D) else "Z"
    return slycot.ab13dd(dico, "I", "N", jobd, n, m, p, A, np.eye(n), B, C, D, tol=1e-10)[0]


def discrete_rows():
    """Discrete-time norms, Rust vs AB13DD (``DICO = "D"``), same run, interleaved."""
    rng = np.random.default_rng(2)
    dt = 1e-3
    cases = [
        (f"random n={n}, dt=1 ms", dt, random_discrete_system(rng, n, 4, 4, dt)) for n in (10, 36, 72, 100)
    ]
    plant = sb.Beam.paper().assemble().plant()
    sysd = control.sample_system(plant.to_control(disturbance=True), 2e-4, method="zoh")
    cases.append(("paper open loop, ZOH 5 kHz (n=16)", 2e-4, (sysd.A, sysd.B, sysd.C, sysd.D)))
    header = f"{'rust ms':>9s} {'ab13dd ms':>10s} {'ratio':>7s} {'rel. diff':>10s} {'iters':>5s}"
    print(f"\n{'discrete system':34s} {header}")
    for name, dt, (A, B, C, D) in cases:
        (t_rs, t_ab), (res, gpeak) = interleaved_best_times(
            [lambda: sb.hinf_norm((A, B, C, D), dt=dt), lambda: ab13dd(A, B, C, D, "D")]  # noqa: B023
        )
        rel = (res.value - gpeak) / gpeak
        times = f"{t_rs * 1e3:9.3f} {t_ab * 1e3:10.3f} {t_rs / t_ab:7.2f}"
        print(f"{name:34s} {times} {rel:10.1e} {res.iterations:5d}")


def main():
    rng = np.random.default_rng(0)
    cases = [(f"random n={n}", random_modal_system(rng, n, 4, 4)) for n in (10, 36, 72, 150)]
    plant = sb.Beam.paper().assemble().plant()
    sysp = plant.to_control(disturbance=True)
    Ab, T = scipy.linalg.matrix_balance(sysp.A, permute=False)
    t = np.diag(T)
    cases.append(("paper open loop [u;d]->y (n=16)", (sysp.A, sysp.B, sysp.C, sysp.D)))
    balanced = {len(cases) - 1: (Ab, sysp.B / t[:, None], sysp.C * t[None, :], sysp.D)}
    P = sb.generalized_plant(plant, sb.Weights.paper())
    closed = P.lft(sb.hinfsyn(P).controller)
    A, B, C, D = closed.A, closed.B, closed.C, closed.D
    Ab, T = scipy.linalg.matrix_balance(A, permute=False)
    t = np.diag(T)
    cases.append((f"paper closed loop T_zw (n={A.shape[0]})", (A, B, C, D)))
    balanced[len(cases) - 1] = (Ab, B / t[:, None], C * t[None, :], D)
    print(
        f"{'system':34s} {'rust ms':>9s} {'ab13dd ms':>10s} {'ratio':>7s} "
        f"{'numpy ms':>10s} {'speed-up':>9s} {'rel. diff':>10s} {'iters':>5s}"
    )
    for k, (name, (A, B, C, D)) in enumerate(cases):
        peer = balanced.get(k, (A, B, C, D))
        (t_rs, t_ab), (res, gpeak) = interleaved_best_times(
            [lambda: sb.hinf_norm((A, B, C, D)), lambda: ab13dd(*peer)]  # noqa: B023
        )
        t_np, (v_np, _, _) = best_time(lambda: ref.hinf_norm_bisection(A, B, C, D), 1)  # noqa: B023
        rel = abs(res.value - gpeak) / gpeak
        print(
            f"{name:34s} {t_rs * 1e3:9.3f} {t_ab * 1e3:10.3f} {t_rs / t_ab:7.2f} "
            f"{t_np * 1e3:10.1f} {t_np / t_rs:8.0f}x {rel:10.1e} {res.iterations:5d}"
        )
        assert abs(v_np - res.value) <= 1e-8 * res.value
    A, B, C, D = random_modal_system(np.random.default_rng(1), 72, 4, 4)
    omega = np.geomspace(1e-2, 1e4, 2000)
    t_rs, s_rs = best_time(lambda: sb.sigma((A, B, C, D), omega), 10)
    t_np, s_np = best_time(lambda: ref.sigma(A, B, C, D, omega), 2)
    assert np.allclose(s_rs, s_np, rtol=1e-8)
    print(
        f"2000-point sigma sweep, n=72: rust {t_rs * 1e3:.2f} ms, numpy loop {t_np * 1e3:.1f} ms,"
        f" speed-up {t_np / t_rs:.0f}x"
    )
    discrete_rows()


if __name__ == "__main__":
    main()
