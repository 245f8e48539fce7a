"""The reference peers of the tests: SLICOT through slycot (the ``test`` extra).

slycot is a test-only dependency. A test that compares against it calls one of these
helpers, which skips the test with a clear reason when slycot is not installed, so the
rest of the suite still runs.
"""

from __future__ import annotations

import numpy as np
import pytest

SKIP_REASON = "slycot (the reference peer, in the 'test' extra) is not installed"


def slycot():
    """The slycot module, or skip the calling test."""
    return pytest.importorskip("slycot", reason=SKIP_REASON)


def ab13dd(A, B, C, D, tol: float = 1e-10, dt: float = 0.0) -> tuple[float, float]:
    """``(‖G‖∞, peak frequency)`` by SLICOT AB13DD (continuous, or discrete when ``dt > 0``)."""
    A, B, C, D = (np.asarray(M, dtype=float) for M in (A, B, C, D))
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    jobd = "D" if np.any(D) else "Z"
    dico = "D" if dt > 0 else "C"
    gpeak, fpeak = slycot().ab13dd(dico, "I", "N", jobd, n, m, p, A, np.eye(n), B, C, D, tol=tol)
    return float(gpeak), float(fpeak)


def independent_norm(A, B, C, D) -> float:
    """``‖G‖∞`` computed without the Rust kernel: AB13DD where slycot is installed, else
    the NumPy twin's bisection (:func:`smartbeam_rs.reference.norms.hinf_norm_bisection`)."""
    try:
        import slycot as _  # noqa: F401
    except ImportError:
        from smartbeam_rs.reference.norms import hinf_norm_bisection

        return float(hinf_norm_bisection(A, B, C, D)[0])
    return ab13dd(A, B, C, D)[0]
