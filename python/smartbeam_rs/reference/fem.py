"""Twin of ``rust/src/fem.rs``: the beam's mesh, sections and assembly with plain NumPy.

Returns what the ``smartbeam_rs._core`` FE kernels return, computed from the formulas
of ``docs/modelling.md`` §1 and of the ``fem.rs`` module docs (laminate about the neutral
axis, supports, patches by position) with dense matrices, sharing no code with the Rust
kernels.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from ..beam import Patch

#: Snapping tolerance of patch edges, as a fraction of the beam length (as in Rust).
SNAP = 1e-9
_HOLDS = {"clamped": (True, True), "pinned": (True, False), "free": (False, False)}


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


def _patches(beam) -> list[dict]:
    """Every patch as ``{start, end, faces, act, sense, t, b}`` (ints are whole-element pairs)."""
    l = beam.length / beam.n_elements
    out: list[dict] = []
    for p in beam.patches:
        if isinstance(p, Patch):
            faces = {"both": (0, 1), "top": (0,), "bottom": (1,)}[p.side]
            act = {"pair": (1,), "actuator": faces, "sensor": ()}[p.role]
            sense = {"pair": (0,), "sensor": faces, "actuator": ()}[p.role]
            t = beam.piezo_thickness if p.thickness is None else p.thickness
            b = beam.piezo_width if p.width is None else p.width
            out.append(
                dict(
                    element=None,
                    start=p.start,
                    end=p.start + p.length,
                    faces=faces,
                    act=act,
                    sense=sense,
                    t=t,
                    b=b,
                )
            )
        else:
            out.append(
                dict(
                    element=p,
                    start=None,
                    end=None,
                    faces=(0, 1),
                    act=(1,),
                    sense=(0,),
                    t=beam.piezo_thickness,
                    b=beam.piezo_width,
                )
            )
    for p in out:
        if p["element"] is not None:
            p["start"], p["end"] = l * p["element"], l * (p["element"] + 1)
    return out


def mesh(beam):
    """``(positions, lengths, dofs, spans, faces)`` of the refined mesh.

    Nodes: the uniform ``x_i = l·i`` plus every patch edge farther than ``SNAP·L`` from
    them (edges within that of each other merged); ``dofs[i] = [w, ψ]`` free indices (−1
    where held); ``spans[k] = (first, end)`` elements of patch ``k``; ``faces[e] = [top,
    bottom]`` patch index or −1.
    """
    n, L = beam.n_elements, beam.length
    l, tol = L / n, SNAP * L
    base = [l * i for i in range(n + 1)]
    patches = _patches(beam)
    extra = []
    for p in patches:
        if p["element"] is not None:
            continue
        for x in (p["start"], p["end"]):
            k = int(np.rint(x / l))
            if not (0 <= k <= n and abs(x - k * l) <= tol):
                extra.append(x)
    kept: list[float] = []
    for x in sorted(extra):
        if not kept or x - kept[-1] > tol:
            kept.append(x)
    points = sorted([(x, True, i) for i, x in enumerate(base)] + [(x, False, -1) for x in kept])
    positions = np.array([x for x, _, _ in points])
    lengths = np.array(
        [
            l if (a[1] and b[1] and b[2] == a[2] + 1) else b[0] - a[0]
            for a, b in zip(points[:-1], points[1:], strict=True)
        ]
    )

    def node(x):  # nearest node (edges were merged onto it within the tolerance)
        k = int(np.clip(np.searchsorted(positions, x), 1, positions.size - 1))
        return k if abs(positions[k] - x) < abs(positions[k - 1] - x) else k - 1

    spans = []
    faces = -np.ones((lengths.size, 2), dtype=int)
    for k, p in enumerate(patches):
        first, end = node(p["start"]), node(p["end"])
        spans.append((first, end))
        for e in range(first, end):
            for f in p["faces"]:
                assert faces[e, f] < 0, "overlapping patches"
                faces[e, f] = k
    left, right = beam.boundary.split("-")
    held = np.zeros((positions.size, 2), dtype=bool)
    held[0] = _HOLDS[left]
    held[-1] = _HOLDS[right]
    dofs = -np.ones((positions.size, 2), dtype=int)
    dofs[~held] = np.arange(np.count_nonzero(~held))
    return positions, lengths, dofs, spans, faces


def laminate(beam, layers):
    """Section of the host with ``layers = [(face, t, b), …]`` about its neutral axis.

    Returns ``(ei_host, rho_a_host, ei_patch, rho_a_patch, levers, symmetric)`` with
    ``levers[face] = |z − z_n|`` (see the ``fem.rs`` module docs).
    """
    E, Ep, h, W = beam.youngs_modulus, beam.piezo_youngs_modulus, beam.thickness, beam.width
    z = {face: (1 if face == 0 else -1) * (h + t) / 2 for face, t, _ in layers}
    axial = E * W * h + sum(Ep * b * t for _, t, b in layers)
    zn = sum(Ep * b * t * z[face] for face, t, b in layers) / axial
    ei_host = E * W * h**3 / 12 + E * W * h * zn**2
    ei_patch = sum(Ep * b * (t**3 / 12 + t * (z[face] - zn) ** 2) for face, t, b in layers)
    rho_a_patch = sum(beam.piezo_density * b * t for _, t, b in layers)
    levers = np.zeros(2)
    for face, _, _ in layers:
        levers[face] = abs(z[face] - zn)
    geometric = [b * t * z[face] for face, t, b in layers]
    symmetric = abs(sum(geometric)) <= 1e-12 * sum(abs(g) for g in geometric)
    return ei_host, beam.density * W * h, ei_patch, rho_a_patch, levers, symmetric


def _sections(beam, faces):
    patches = _patches(beam)
    return [
        laminate(beam, [(f, patches[k]["t"], patches[k]["b"]) for f, k in enumerate(row) if k >= 0])
        for row in faces
    ]


def _assemble_bands(beam, pick):
    """Lower bands (n_dof × 4) of ``Σ_e`` ``pick(section, l) = (M_e, K_e)`` on the free DOFs."""
    _, lengths, dofs, _, faces = mesh(beam)
    n = int(dofs.max()) + 1
    mass, stiffness = np.zeros((n, 4)), np.zeros((n, 4))
    for e, (section, l) in enumerate(zip(_sections(beam, faces), lengths, strict=True)):
        me, ke = pick(section, l)
        index = np.concatenate([dofs[e], dofs[e + 1]])
        for a in range(4):
            for c in range(a + 1):
                ga, gc = index[a], index[c]
                if ga >= 0 and gc >= 0:
                    mass[gc, ga - gc] += me[a, c]
                    stiffness[gc, ga - gc] += ke[a, c]
    return mass, stiffness


def _total(section, l):
    ei_h, ra_h, ei_p, ra_p, _, _ = section
    return element_mass(ra_h + ra_p, l), element_stiffness(ei_h + ei_p, l)


def _coupling_triplets(beam):
    """``(actuator, sensor)`` as ``{(row, col): value}`` of ``F`` and of the sensor map."""
    _, lengths, dofs, spans, faces = mesh(beam)
    sections = _sections(beam, faces)
    F: dict[tuple[int, int], float] = {}
    S: dict[tuple[int, int], float] = {}
    n_act = n_sen = 0
    for p, (first, end) in zip(_patches(beam), spans, strict=True):
        for layers, per_lever, entries, column in (
            (p["act"], beam.piezo_youngs_modulus * beam.piezo_d31 * p["b"], F, n_act),
            (
                p["sense"],
                beam.piezo_youngs_modulus * beam.piezo_g31 * p["t"] / lengths[first:end].sum(),
                S,
                n_sen,
            ),
        ):
            if not layers:
                continue
            for e in range(first, end):
                c = per_lever * sum(sections[e][4][f] for f in layers)
                for node, sign in ((e, -1.0), (e + 1, 1.0)):
                    if dofs[node, 1] >= 0:
                        key = (dofs[node, 1], column) if entries is F else (column, dofs[node, 1])
                        entries[key] = entries.get(key, 0.0) + sign * c
        n_act += bool(p["act"])
        n_sen += bool(p["sense"])
    return F, S, n_act, n_sen


def couplings(beam) -> tuple[np.ndarray, np.ndarray]:
    """Dense ``F`` (n_dof × n_actuators) and sensor map ``S`` (n_sensors × n_dof)."""
    F_entries, S_entries, n_act, n_sen = _coupling_triplets(beam)
    n = int(mesh(beam)[2].max()) + 1
    F, S = np.zeros((n, n_act)), np.zeros((n_sen, n))
    for entries, matrix in ((F_entries, F), (S_entries, S)):
        for (i, j), value in entries.items():
            matrix[i, j] = value
    return F, S


def _dense(band: np.ndarray) -> np.ndarray:
    n = band.shape[0]
    dense = np.diag(band[:, 0])
    for k in range(1, min(4, n)):
        dense += np.diag(band[: n - k, k], -k) + np.diag(band[: n - k, k], k)
    return dense


def assemble_beam(beam):
    """Assemble ``beam`` (a :class:`smartbeam_rs.Beam`) like the Rust kernel.

    Returns ``(mass_band, stiffness_band, actuator_coo, sensor_coo)``.
    """
    mass, stiffness = _assemble_bands(beam, _total)
    F, S, _, _ = _coupling_triplets(beam)

    def coo(entries):
        keys = [k for k, v in entries.items() if v != 0.0]
        rows = np.array([k[0] for k in keys], dtype=np.uintp)
        cols = np.array([k[1] for k in keys], dtype=np.uintp)
        return rows, cols, np.array([entries[k] for k in keys])

    return mass, stiffness, coo(F), coo(S)


def assemble_parts(beam):
    """``(mass_host, mass_patch, stiffness_host, stiffness_patch, stiffness_affine)`` bands."""
    Mh, Kh = _assemble_bands(beam, lambda s, l: (element_mass(s[1], l), element_stiffness(s[0], l)))
    Mp, Kp = _assemble_bands(beam, lambda s, l: (element_mass(s[3], l), element_stiffness(s[2], l)))
    affine = all(section[5] for section in _sections(beam, mesh(beam)[4]))
    return Mh, Mp, Kh, Kp, affine


def rigid_modes(beam) -> np.ndarray:
    """Rigid motions ``a·t + b·r`` (``t``: w = 1; ``r``: w = x, ψ = 1) the supports allow."""
    positions, _, dofs, _, _ = mesh(beam)
    t = np.stack([np.ones_like(positions), np.zeros_like(positions)], axis=1)
    r = np.stack([positions, np.ones_like(positions)], axis=1)
    held = dofs < 0
    conditions = np.stack([t[held], r[held]], axis=1)
    null = scipy.linalg.null_space(conditions) if conditions.size else np.eye(2)
    n = int(dofs.max()) + 1
    basis = np.zeros((n, null.shape[1]))
    free = dofs >= 0
    for j, (a, b) in enumerate(null.T):
        basis[dofs[free], j] = (a * t + b * r)[free]
    return basis


def solve_stiffness(beam, rhs: np.ndarray) -> np.ndarray:
    """Twin of the Rust stiffness solve.

    Clamped-free: the square deformation map ``G`` (θ_a = ψ₁ − (w₂ − w₁)/l,
    θ_b = ψ₂ − (w₂ − w₁)/l per element) and the element flexibilities built explicitly,
    ``K = Gᵀ W G`` solved by three dense solves. Other supports: the bordered system
    ``[K, M R; (M R)ᵀ, 0] [x; μ] = [f; 0]`` with the rigid modes ``R`` the supports allow
    (none: plain ``K x = f``), i.e. ``K x = f − M R (Rᵀ M R)⁻¹ Rᵀ f``, ``Rᵀ M x = 0``.
    """
    if beam.boundary != "clamped-free":
        M, K = (_dense(band) for band in _assemble_bands(beam, _total))
        R = rigid_modes(beam)
        MR = M @ R
        r = R.shape[1]
        bordered = np.block([[K, MR], [MR.T, np.zeros((r, r))]])
        return np.linalg.solve(bordered, np.vstack([rhs, np.zeros((r, rhs.shape[1]))]))[: K.shape[0]]
    _, lengths, _, _, faces = mesh(beam)
    ei = [s[0] + s[2] for s in _sections(beam, faces)]
    ne = lengths.size
    n = 2 * ne
    G = np.zeros((n, n))
    W = np.zeros((n, n))
    for e, l in enumerate(lengths):
        rows = slice(2 * e, 2 * e + 2)
        local = np.array([[1 / l, 1, -1 / l, 0], [1 / l, 0, -1 / l, 1]])
        for a in range(4):
            g = 2 * e + a - 2
            if g >= 0:
                G[rows, g] += local[:, a]
        W[rows, rows] = ei[e] / l * np.array([[4.0, 2.0], [2.0, 4.0]])
    z = np.linalg.solve(G.T, rhs)
    return np.linalg.solve(G, np.linalg.solve(W, z))
