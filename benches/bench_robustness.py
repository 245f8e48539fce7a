"""Benchmark: Monte Carlo robustness of the paper loop, sb.monte_carlo vs a Python loop with AB13DD.

Run after a release build (``maturin develop -r``)::

    python benches/bench_robustness.py [n]

``n`` (default 10⁴) samples of the paper beam under ±25 % on both moduli and both densities
and a modal damping ratio in 0.5–2 %, closed by the paper's order-2 HIFOO controller (§7.3)
and by the full-order ``sb.hinfsyn`` design, weighted with ``Weights.paper()``.
``sb.monte_carlo`` times the whole call (sampling included): the loops stacked in NumPy from
the nominal model's affine parts, norms and eigenvalues in Rust across the cores
(:mod:`smartbeam_rs.loop_stack`). The baseline is a plain Python loop of the same steps per
sample — ``assemble → plant → generalized_plant → lft_matrices``, the loop's eigenvalues by
NumPy and the norm by SLICOT's AB13DD (slycot) — timed on the first ``BASELINE`` samples in
the same run and scaled to ``n`` (said in the output); the baseline's norms are checked
against ``monte_carlo``'s on those samples, and each side's norm against σ_max evaluated
directly at its own reported peak frequency (a norm its frequency does not attain is off).
One timing each: the machine may be shared.
"""

from __future__ import annotations

import os
import sys
import time

import numpy as np
import slycot

import smartbeam_rs as sb
from smartbeam_rs.analysis import loop_matrix

#: Samples of the baseline loop (timed, then scaled to n).
BASELINE = 200


def ab13dd(A, B, C, D) -> tuple[float, float]:
    """AB13DD's ``(‖G‖∞, peak frequency)``."""
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    value, frequency = slycot.ab13dd("C", "I", "N", "D", n, m, p, A, np.eye(n), B, C, D, tol=1e-10)
    return value, frequency


def baseline(beams, controller, weights) -> tuple[np.ndarray, np.ndarray, list]:
    """Stability and ‖T_zw‖∞ of each beam, a plain loop with AB13DD, and the closed loops with
    AB13DD's peak frequencies (for the check after the timing)."""
    stable, norms, peaks = [], [], []
    for beam in beams:
        plant = beam.assemble().plant()
        alpha = np.linalg.eigvals(loop_matrix(plant, controller)).real.max()
        stable.append(alpha < 0)
        cl = sb.lft_matrices(sb.generalized_plant(plant, weights), controller)
        value, frequency = ab13dd(*cl) if alpha < 0 else (np.inf, np.nan)
        norms.append(value)
        peaks.append((cl, frequency))
    return np.array(stable), np.array(norms), peaks


def own_peak_error(peaks, values) -> float:
    """The largest relative gap between a reported norm and σ_max at its own reported peak
    frequency (direct evaluation, :func:`smartbeam_rs.sigma`): a norm that its frequency does
    not attain is off."""
    pairs = zip(peaks, values, strict=True)
    gaps = [abs(sb.sigma(cl, [w])[0] / v - 1) for (cl, w), v in pairs if np.isfinite(v)]
    return max(gaps, default=0.0)


def main(n: int) -> None:
    beam = sb.Beam.paper()
    weights = sb.Weights.paper()
    P = sb.generalized_plant(beam.assemble().plant(), weights)
    unc = sb.Uncertainty.paper()
    designs = {
        "order 2 (paper §7.3)": sb.paper_controller(),
        "full order (hinfsyn)": sb.hinfsyn(P).controller,
    }
    print(f"{n} samples, {os.cpu_count()} cores (a shared machine: one timing each)")
    for name, K in designs.items():
        t0 = time.perf_counter()
        mc = sb.monte_carlo(beam, K, unc, n=n, seed=0, weights=weights)
        t_mc = time.perf_counter() - t0
        subset = mc.beams[:BASELINE]
        t0 = time.perf_counter()
        stable, norms, peaks = baseline(subset, K, weights)
        t_base = (time.perf_counter() - t0) * n / len(subset)
        assert np.array_equal(stable, mc.stable[:BASELINE])
        finite = np.isfinite(norms)
        error = np.max(np.abs(norms[finite] / mc.norms[:BASELINE][finite] - 1)) if finite.any() else 0.0
        ours = [(cl, w) for (cl, _), w in zip(peaks, mc.peak_frequencies[:BASELINE], strict=True)]
        print(
            f"{name:<22} order {K.order:>2}: monte_carlo {t_mc:6.2f} s  |  Python loop + AB13DD "
            f"{t_base:7.1f} s (timed on {len(subset)}, scaled to {n})  |  speed-up {t_base / t_mc:5.1f}×  "
            f"|  stable {int(mc.stable.sum())}/{n}, max rel. diff. vs AB13DD {error:.1e}; "
            f"norm vs σ_max at its own peak frequency: AB13DD {own_peak_error(peaks, norms):.1e}, "
            f"ours {own_peak_error(ours, mc.norms[:BASELINE]):.1e}"
        )


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 10_000)
