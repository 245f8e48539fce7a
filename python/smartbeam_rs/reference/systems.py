"""Seeded test systems shared by the parity tests and the benchmarks."""

from __future__ import annotations

import numpy as np
import scipy.linalg


def random_modal_system(
    rng: np.random.Generator, n: int, m: int, p: int, with_d: bool = False, zeta_min: float = 1e-4
):
    r"""A stable ``(A, B, C, D)`` with lightly damped modes, in non-modal coordinates.

    ``A = T⁻¹ Λ T`` with ``Λ`` block diagonal: mostly 2×2 blocks
    :math:`[-\zeta\omega, \omega_d; -\omega_d, -\zeta\omega]` (ω log-uniform in [0.1, 1000],
    ζ log-uniform in [``zeta_min``, 0.5]) and some real poles, and ``T = I + 0.3 N/√n``
    with a standard normal ``N``. ``B``, ``C`` (and ``D`` when ``with_d``) are standard normal.
    """
    blocks = []
    size = 0
    while size < n:
        w = 10 ** rng.uniform(-1, 3)
        if size + 1 < n and rng.uniform() < 0.8:
            zeta = zeta_min * (0.5 / zeta_min) ** rng.uniform()
            re, im = -zeta * w, w * np.sqrt(1 - zeta**2)
            blocks.append(np.array([[re, im], [-im, re]]))
            size += 2
        else:
            blocks.append(np.array([[-w]]))
            size += 1
    modal = scipy.linalg.block_diag(*blocks)
    T = np.eye(n) + rng.standard_normal((n, n)) * 0.3 / np.sqrt(n)
    A = np.linalg.solve(T, modal @ T)
    B = rng.standard_normal((n, m))
    C = rng.standard_normal((p, n))
    D = rng.standard_normal((p, m)) if with_d else np.zeros((p, m))
    return A, B, C, D
