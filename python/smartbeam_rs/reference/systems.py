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


def random_discrete_system(
    rng: np.random.Generator,
    n: int,
    m: int,
    p: int,
    dt: float,
    with_d: bool = False,
    zeta_min: float = 1e-4,
    delay: bool = False,
    near_nyquist: bool = False,
):
    r"""A stable discrete ``(A, B, C, D)``: :func:`random_modal_system` sampled exactly,
    :math:`A = e^{A_c\,dt}`, so lightly damped modes give poles close to the unit circle
    (near :math:`z = 1` when :math:`\omega\,dt \ll 1`).

    ``delay`` adds a one-sample delay on every input (``m`` extra states, poles at
    :math:`z = 0`, a singular ``A``); ``near_nyquist`` negates ``A`` and ``C``
    (:math:`G(-z)`: the poles move next to :math:`z = -1`).
    """
    A, B, C, D = random_modal_system(rng, n, m, p, with_d, zeta_min)
    A = scipy.linalg.expm(A * dt)
    if near_nyquist:
        A, C = -A, -C
    if delay:
        A = np.block([[A, B], [np.zeros((m, n)), np.zeros((m, m))]])
        B = np.vstack([np.zeros((n, m)), np.eye(m)])
        C = np.hstack([C, np.zeros((p, m))])
    return A, B, C, D
