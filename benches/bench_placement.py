"""Placement study: every two-pair layout of a 20-element beam, each designed and certified.

Run after ``maturin develop -r`` (one BLAS thread per worker: the layouts are the
parallelism)::

    OPENBLAS_NUM_THREADS=1 python benches/bench_placement.py [--n-modes 8] [--threads]

Baseline, in the same run: one layout designed alone, serially; the study's wall time is
compared with that time × the number of layouts.
"""

from __future__ import annotations

import argparse
import os
import time
from concurrent.futures import ThreadPoolExecutor

import smartbeam_rs as sb


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n-elements", type=int, default=20)
    parser.add_argument("--n-modes", type=int, default=8)
    parser.add_argument(
        "--threads", action="store_true", help="a thread pool instead of the default processes"
    )
    args = parser.parse_args()
    beam = sb.Beam(n_elements=args.n_elements)
    print(f"Placement study: {args.n_elements}-element beam, 2 pairs, hinfsyn, n_modes={args.n_modes}")
    start = time.perf_counter()
    one = sb.placement_study(beam, n_pairs=2, candidates=(0, 1), n_modes=args.n_modes)
    single = time.perf_counter() - start
    executor = ThreadPoolExecutor(os.cpu_count() or 1) if args.threads else None
    start = time.perf_counter()
    study = sb.placement_study(beam, n_pairs=2, n_modes=args.n_modes, executor=executor)
    wall = time.perf_counter() - start
    if executor is not None:
        executor.shutdown()
    n = len(study.layouts)
    certified = sum(s.certified for s in study.layouts)
    print(f"  one layout alone: {single:.2f} s (γ = {one.best.gamma:.4g})")
    print(
        f"  {n} layouts in {wall:.1f} s ({'threads' if args.threads else 'processes'}, "
        f"{os.cpu_count()} cores), {certified} certified; serial estimate {single * n:.0f} s, "
        f"ratio {single * n / wall:.2f}x"
    )
    print(study.to_markdown(top=5))


if __name__ == "__main__":
    main()
