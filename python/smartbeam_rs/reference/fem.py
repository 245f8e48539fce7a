"""Twin of ``rust/src/fem.rs``: beam assembly with plain Python loops.

Returns exactly what ``smartbeam_rs._core.assemble_beam`` returns, computed from
the formulas of ``docs/modelling.md`` §1 without sharing any code with the Rust kernel.
"""

from __future__ import annotations

import numpy as np


def element_stiffness(ei: float, length: float) -> np.ndarray:
    """Hermite element stiffness ``EI/l³ [12 6l −12 6l; …]``."""
    l = length
    return (
        ei
        / l**3
        * np.array(
            [
                [12, 6 * l, -12, 6 * l],
                [6 * l, 4 * l**2, -6 * l, 2 * l**2],
                [-12, -6 * l, 12, -6 * l],
                [6 * l, 2 * l**2, -6 * l, 4 * l**2],
            ]
        )
    )


def element_mass(rho_a: float, length: float) -> np.ndarray:
    """Consistent element mass ``ρA l/420 [156 22l 54 −13l; …]``."""
    l = length
    return (
        rho_a
        * l
        / 420
        * np.array(
            [
                [156, 22 * l, 54, -13 * l],
                [22 * l, 4 * l**2, 13 * l, -3 * l**2],
                [54, 13 * l, 156, -22 * l],
                [-13 * l, -3 * l**2, -22 * l, 4 * l**2],
            ]
        )
    )


def assemble_beam(beam):
    """Assemble ``beam`` (a :class:`smartbeam_rs.Beam`) like the Rust kernel.

    Returns ``(mass_band, stiffness_band, actuator_coo, sensor_coo)``.
    """
    ne = beam.n_elements
    l = beam.length / ne
    h, hp, b = beam.thickness, beam.piezo_thickness, beam.piezo_width
    z = (h + hp) / 2
    ei_bare = beam.youngs_modulus * beam.width * h**3 / 12
    rho_a_bare = beam.density * beam.width * h
    ei_lam = ei_bare + 2 * beam.piezo_youngs_modulus * b * (hp**3 / 12 + hp * z**2)
    rho_a_lam = rho_a_bare + 2 * beam.piezo_density * b * hp

    n = 2 * ne
    mass = np.zeros((n, 4))
    stiffness = np.zeros((n, 4))
    patched = set(beam.patches)
    for e in range(ne):
        if e in patched:
            ke, me = element_stiffness(ei_lam, l), element_mass(rho_a_lam, l)
        else:
            ke, me = element_stiffness(ei_bare, l), element_mass(rho_a_bare, l)
        for a in range(4):
            ga = 2 * e + a - 2
            for c in range(a + 1):
                gc = 2 * e + c - 2
                if ga < 0 or gc < 0:
                    continue
                stiffness[gc, ga - gc] += ke[a, c]
                mass[gc, ga - gc] += me[a, c]

    moment = beam.piezo_youngs_modulus * beam.piezo_d31 * b * z
    gain = beam.piezo_youngs_modulus * beam.piezo_g31 * hp * z / l
    act = ([], [], [])
    sen = ([], [], [])
    for k, e in enumerate(beam.patches):
        for node, sign in ((e, -1.0), (e + 1, 1.0)):
            if node == 0:
                continue
            dof = 2 * node - 1
            act[0].append(dof), act[1].append(k), act[2].append(sign * moment)
            sen[0].append(k), sen[1].append(dof), sen[2].append(sign * gain)

    def coo(t):
        return (np.array(t[0], dtype=np.uintp), np.array(t[1], dtype=np.uintp), np.array(t[2]))

    return mass, stiffness, coo(act), coo(sen)


def solve_stiffness(beam, rhs: np.ndarray) -> np.ndarray:
    """Twin of the Rust flexibility solve: ``K x = f`` with ``K = Gᵀ W G``.

    Builds the square deformation map ``G`` (θ_a = ψ₁ − (w₂ − w₁)/l,
    θ_b = ψ₂ − (w₂ − w₁)/l per element) and the element flexibilities explicitly
    and solves the three systems with dense NumPy solves.
    """
    ne = beam.n_elements
    n = 2 * ne
    l = beam.length / ne
    h, hp, b = beam.thickness, beam.piezo_thickness, beam.piezo_width
    ei_bare = beam.youngs_modulus * beam.width * h**3 / 12
    ei_lam = ei_bare + 2 * beam.piezo_youngs_modulus * b * (hp**3 / 12 + hp * ((h + hp) / 2) ** 2)
    G = np.zeros((n, n))
    W = np.zeros((n, n))
    for e in range(ne):
        rows = slice(2 * e, 2 * e + 2)
        local = np.array([[1 / l, 1, -1 / l, 0], [1 / l, 0, -1 / l, 1]])
        for a in range(4):
            g = 2 * e + a - 2
            if g >= 0:
                G[rows, g] += local[:, a]
        ei = ei_lam if e in beam.patches else ei_bare
        W[rows, rows] = ei / l * np.array([[4.0, 2.0], [2.0, 4.0]])
    z = np.linalg.solve(G.T, rhs)
    return np.linalg.solve(G, np.linalg.solve(W, z))
