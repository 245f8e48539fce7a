"""Rust FE assembly vs the NumPy reference twin, same run.

Run after a release build (``maturin develop -r`` or ``pip install .``)::

    python benches/bench_fem.py

Prints, for 10³, 10⁴ and 10⁵ elements (a patch pair on every tenth element), the
time of ``Beam.assemble()``'s kernel and of ``reference.fem.assemble_beam``, their
ratio, and the Rust time per element (linear growth means a flat column).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _timing import best_time  # noqa: E402

import smartbeam_rs as sb  # noqa: E402
from smartbeam_rs import _core  # noqa: E402
from smartbeam_rs.reference import fem as ref_fem  # noqa: E402


def main() -> None:
    print(f"{'elements':>9} {'rust (ms)':>10} {'numpy (ms)':>11} {'ratio':>8} {'rust ns/elem':>13}")
    for n in (1_000, 10_000, 100_000):
        beam = sb.Beam(n_elements=n, patches=tuple(range(0, n, 10)))
        kwargs = beam._kernel_arguments()
        rust = best_time(lambda kwargs=kwargs: _core.assemble_beam(**kwargs))
        numpy_time = best_time(lambda beam=beam: ref_fem.assemble_beam(beam), repeat=1, min_time=0.0)
        mass, _, _, _ = _core.assemble_beam(**kwargs)
        assert np.allclose(mass, ref_fem.assemble_beam(beam)[0], rtol=1e-12, atol=0)
        print(
            f"{n:>9} {rust * 1e3:>10.3f} {numpy_time * 1e3:>11.1f} {numpy_time / rust:>7.0f}x"
            f" {rust / n * 1e9:>13.1f}"
        )


if __name__ == "__main__":
    main()
