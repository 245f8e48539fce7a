"""Any beam: boundary conditions, patches by position, one-sided patches, outputs, affine parts.

Rust vs NumPy twin parity on seeded random layouts, beam theory per boundary condition,
the laminate formulas, and bad layouts named by patch and field.
"""

from __future__ import annotations

import dataclasses
import math
import pickle

import numpy as np
import pytest

import smartbeam_rs as sb
from smartbeam_rs.reference import fem as ref_fem

BOUNDARIES = ("clamped-free", "clamped-clamped", "clamped-pinned", "pinned-pinned", "free-free")
ALL_BOUNDARIES = BOUNDARIES + ("free-clamped", "pinned-clamped", "pinned-free", "free-pinned")


def relative_difference(a, b) -> float:
    a, b = np.asarray(a), np.asarray(b)
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


def random_layout_beam(rng: np.random.Generator) -> sb.Beam:
    """A beam with a random boundary and a random mix of element and positioned patches."""
    n = int(rng.integers(2, 25))
    length = 0.3 * float(rng.uniform(0.5, 2.0))
    l = length / n
    patches: list = []
    occupied = {0: [], 1: []}  # intervals per face (top, bottom)

    def free(start, end, faces):
        return all(end <= a or start >= b for f in faces for a, b in occupied[f])

    for _ in range(int(rng.integers(0, 6))):
        if rng.uniform() < 0.3:
            e = int(rng.integers(0, n))
            if free(e * l, (e + 1) * l, (0, 1)):
                patches.append(e)
                occupied[0].append((e * l, (e + 1) * l))
                occupied[1].append((e * l, (e + 1) * l))
            continue
        start = float(rng.uniform(0, length * 0.9))
        size = float(rng.uniform(0.2, 2.5)) * l
        if start + size > length:
            continue
        side = str(rng.choice(["both", "top", "bottom"]))
        role = "pair" if side == "both" and rng.uniform() < 0.5 else str(rng.choice(["actuator", "sensor"]))
        faces = {"both": (0, 1), "top": (0,), "bottom": (1,)}[side]
        if not free(start, start + size, faces):
            continue
        for f in faces:
            occupied[f].append((start, start + size))
        thickness = float(rng.uniform(1e-4, 5e-4)) if rng.uniform() < 0.5 else None
        width = float(rng.uniform(0.01, 0.03)) if rng.uniform() < 0.5 else None
        patches.append(sb.Patch(start, size, side=side, role=role, thickness=thickness, width=width))
    return sb.Beam(
        length=length,
        density=1600 * float(rng.uniform(0.5, 2.0)),
        youngs_modulus=1.5e11 * float(rng.uniform(0.5, 2.0)),
        piezo_youngs_modulus=6e10 * float(rng.uniform(0.5, 2.0)),
        piezo_width=0.02,
        n_elements=n,
        patches=tuple(patches),
        boundary=str(rng.choice(ALL_BOUNDARIES)),
    )


@pytest.mark.parametrize("seed", range(30))
def test_rust_matches_numpy_twin_on_random_layouts(seed):
    beam = random_layout_beam(np.random.default_rng(seed))
    fe = beam.assemble()
    positions, lengths, dofs, spans, _ = ref_fem.mesh(beam)
    np.testing.assert_allclose(fe.mesh.positions, positions, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(fe.mesh.lengths, lengths)
    np.testing.assert_array_equal(fe.mesh.dofs, dofs)
    np.testing.assert_array_equal(fe.mesh.spans, np.array(spans).reshape(-1, 2))
    mass, stiffness, _, _ = ref_fem.assemble_beam(beam)
    assert relative_difference(fe.mass_band, mass) <= 1e-12
    assert relative_difference(fe.stiffness_band, stiffness) <= 1e-12
    F, S = ref_fem.couplings(beam)
    assert F.shape == fe.F.shape and S.shape == fe.S.shape
    if F.size:
        assert relative_difference(fe.F, F) <= 1e-12
    if S.size:
        assert relative_difference(fe.S, S) <= 1e-12
    parts = fe.parts()
    *bands, affine = ref_fem.assemble_parts(beam)
    rust = (
        parts.mass_host_band,
        parts.mass_patch_band,
        parts.stiffness_host_band,
        parts.stiffness_patch_band,
    )
    for mine, twin in zip(rust, bands, strict=True):
        assert (
            np.max(np.abs(mine - twin)) <= 1e-12 * np.max(np.abs(twin)) if np.any(twin) else not np.any(mine)
        )
    assert parts.stiffness_affine == affine
    # The rigid-body motions span the same space.
    rigid, twin = fe.mesh.rigid_basis, ref_fem.rigid_modes(beam)
    assert rigid.shape == twin.shape
    if rigid.size:
        assert np.linalg.matrix_rank(np.hstack([rigid, twin]), tol=1e-9) == rigid.shape[1]


@pytest.mark.parametrize("seed", range(12))
def test_stiffness_solve_matches_twin_on_every_support(seed):
    rng = np.random.default_rng(500 + seed)
    beam = random_layout_beam(rng)
    fe = beam.assemble()
    rhs = rng.standard_normal((fe.n_dof, 3))
    x = fe.solve_stiffness(rhs)
    assert relative_difference(x, ref_fem.solve_stiffness(beam, rhs)) < 1e-9
    # K x = f less its rigid-body part, and x is M-orthogonal to the rigid modes.
    R = fe.rigid_modes
    relieved = rhs - fe.M @ R @ (R.T @ rhs)
    scale = np.abs(fe.K) @ np.abs(x)  # the size of the terms K x sums, row by row
    assert np.all(np.abs(fe.K @ x - relieved) <= 1e-11 * scale)
    if R.size:
        assert np.max(np.abs(R.T @ fe.M @ x)) <= 1e-12 * np.max(np.abs(x)) * np.abs(R.T @ fe.M).max()


@pytest.mark.parametrize("boundary", ALL_BOUNDARIES)
def test_bare_beam_frequencies_match_beam_theory(boundary):
    beam = sb.Beam(n_elements=100, patches=(), boundary=boundary)
    fe_hz = beam.assemble().natural_frequencies(8)
    exact = beam.analytical_frequencies(8)
    rigid = exact == 0
    assert np.count_nonzero(rigid) == {"free-free": 2, "pinned-free": 1, "free-pinned": 1}.get(boundary, 0)
    assert np.all(fe_hz[rigid] == 0)
    assert np.all(np.abs(fe_hz[~rigid] / exact[~rigid] - 1) < 1e-4)


def test_characteristic_roots_are_the_textbook_values():
    roots = sb.beam.characteristic_roots
    np.testing.assert_allclose(roots("clamped-clamped", 3), [4.7300407, 7.8532046, 10.9956078], atol=1e-7)
    np.testing.assert_allclose(roots("free-free", 5), [0, 0, 4.7300407, 7.8532046, 10.9956078], atol=1e-7)
    np.testing.assert_allclose(roots("clamped-pinned", 2), [3.9266023, 7.0685827], atol=1e-7)
    np.testing.assert_allclose(roots("pinned-free", 3), [0, 3.9266023, 7.0685827], atol=1e-7)
    np.testing.assert_allclose(roots("pinned-pinned", 4), math.pi * np.arange(1, 5), rtol=1e-15)
    np.testing.assert_allclose(roots("free-clamped", 2), sb.beam.cantilever_roots(2), rtol=1e-15)
    with pytest.raises(sb.InputError, match="^boundary"):
        roots("fixed-free", 2)


def test_fine_meshes_stay_accurate_on_other_supports():
    # 2·10⁴ elements: sparse shift-invert with the force method (clamped-clamped) and in
    # the complement of the rigid modes (free-free). The force method cancels the cantilever's
    # larger deflections against the support reactions, so mode k loses about
    # log10(λ_k / λ_1 of the cantilever) digits more than the cantilever itself (measured:
    # 1.3e-8 for the sixth clamped-clamped mode, 4e-11 free-free; shift-invert on a sparse LU
    # of the assembled K is off by 11 % on the first clamped-clamped mode).
    for boundary, tol in (("clamped-clamped", 1e-7), ("free-free", 1e-9)):
        beam = sb.Beam(n_elements=20_000, patches=(), boundary=boundary)
        fe = beam.assemble()
        assert not fe.is_dense
        hz = fe.natural_frequencies(6)
        exact = beam.analytical_frequencies(6)
        elastic = exact > 0
        assert np.all(np.abs(hz[elastic] / exact[elastic] - 1) < tol)
        assert np.all(hz[~elastic] == 0)


def test_mirrored_supports_give_the_same_frequencies():
    patches = (sb.Patch(0.12, 0.06),)
    mirrored = (sb.Patch(0.3 - 0.18, 0.06),)
    for left, right in (("clamped", "free"), ("clamped", "pinned"), ("pinned", "free")):
        a = sb.Beam(n_elements=10, patches=patches, boundary=f"{left}-{right}").assemble()
        b = sb.Beam(n_elements=10, patches=mirrored, boundary=f"{right}-{left}").assemble()
        np.testing.assert_allclose(a.natural_frequencies(6), b.natural_frequencies(6), rtol=1e-9, atol=1e-6)


def test_paper_beam_keeps_its_nodes_and_dof_order():
    fe = sb.Beam.paper().assemble()
    np.testing.assert_array_equal(fe.node_positions, 0.075 * np.arange(1, 5))
    np.testing.assert_array_equal(fe.displacement_dofs, [0, 2, 4, 6])
    np.testing.assert_array_equal(fe.rotation_dofs, [1, 3, 5, 7])
    np.testing.assert_array_equal(fe.mesh.lengths, np.full(4, 0.3 / 4))
    assert fe.tip_node == 3 and fe.tip_position == pytest.approx(0.3)
    # The element-index beam is exactly the positioned one when they coincide.
    l = 0.3 / 4
    placed = sb.Beam(patches=tuple(sb.Patch(start=e * l, length=l) for e in range(4))).assemble()
    for name in ("mass_band", "stiffness_band"):
        np.testing.assert_array_equal(getattr(placed, name), getattr(fe, name))
    np.testing.assert_array_equal(placed.F, fe.F)
    np.testing.assert_array_equal(placed.S, fe.S)


@pytest.mark.parametrize("boundary", BOUNDARIES)
def test_patch_by_position_equals_patch_by_element_index(boundary):
    n = 12
    beam = sb.Beam(n_elements=n, patches=(2, 7), boundary=boundary)
    l = beam.length / n
    placed = beam.replace(patches=(sb.Patch(start=2 * l, length=l), sb.Patch(start=7 * l, length=l)))
    a, b = beam.assemble(), placed.assemble()
    for name in ("M", "K", "F", "S"):
        assert relative_difference(getattr(b, name), getattr(a, name)) <= 1e-12, name


def test_a_patch_over_part_of_an_element_sits_between_bare_and_whole():
    n, l = 6, 0.3 / 6
    bare = sb.Beam(n_elements=n, patches=()).assemble().natural_frequencies(1)[0]
    sizes = np.array([0.25, 0.5, 0.75, 1.0]) * l
    partial = np.array(
        [
            sb.Beam(n_elements=n, patches=(sb.Patch(0.0, s),)).assemble().natural_frequencies(1)[0]
            for s in sizes
        ]
    )
    whole = sb.Beam(n_elements=n, patches=(0,)).assemble().natural_frequencies(1)[0]
    assert partial[-1] == pytest.approx(whole, rel=1e-12)
    steps = np.diff(np.concatenate([[bare], partial]))
    assert np.all(steps > 0) or np.all(steps < 0)  # monotone from bare to whole
    half = partial[1]
    assert min(bare, whole) < half < max(bare, whole)
    assert sb.Beam(n_elements=n, patches=(sb.Patch(0.0, 0.5 * l),)).assemble().n_dof == 2 * (n + 1)


def test_patch_spanning_elements_acts_on_its_end_rotations_only():
    beam = sb.Beam(n_elements=6, patches=(sb.Patch(0.05, 0.15, role="actuator"),))
    fe = beam.assemble()
    assert (fe.n_actuators, fe.n_sensors) == (1, 0)
    touched = np.flatnonzero(fe.F[:, 0])
    np.testing.assert_array_equal(touched, [fe.rotation_dofs[0], fe.rotation_dofs[3]])
    # Both layers driven: twice the moment of one layer, E_p d31 b (h + t)/2 per layer.
    moment = (
        beam.piezo_youngs_modulus
        * beam.piezo_d31
        * beam.piezo_width
        * (beam.thickness + beam.piezo_thickness)
        / 2
    )
    np.testing.assert_allclose(fe.F[touched, 0], [-2 * moment, 2 * moment], rtol=1e-14)


def test_one_sided_patch_bends_about_the_shifted_neutral_axis():
    b = sb.Beam(n_elements=5, patches=(sb.Patch(0.0, 0.3, side="top", role="actuator"),))
    fe = b.assemble()
    h, t, W, bp = b.thickness, b.piezo_thickness, b.width, b.piezo_width
    E, Ep = b.youngs_modulus, b.piezo_youngs_modulus
    z = (h + t) / 2
    zn = Ep * bp * t * z / (E * W * h + Ep * bp * t)
    ei = E * W * h**3 / 12 + E * W * h * zn**2 + Ep * bp * (t**3 / 12 + t * (z - zn) ** 2)
    moment = Ep * b.piezo_d31 * bp * (z - zn)
    # A voltage on a patch covering the whole beam bends it uniformly: κ = M/EI.
    q = fe.static_deflection(fe.F[:, 0] * 100.0)
    kappa = 100.0 * moment / ei
    x = fe.node_positions
    np.testing.assert_allclose(q[fe.displacement_dofs], kappa * x**2 / 2, rtol=1e-12)
    # The same layer on the bottom face is the mirror image; both faces: z_n = 0 again.
    bottom = b.replace(patches=(sb.Patch(0.0, 0.3, side="bottom", role="actuator"),)).assemble()
    np.testing.assert_allclose(bottom.K, fe.K, rtol=1e-14)
    np.testing.assert_allclose(bottom.F, fe.F, rtol=1e-14)
    assert not fe.parts().stiffness_affine
    assert b.replace(patches=(sb.Patch(0.0, 0.3, role="actuator"),)).assemble().parts().stiffness_affine


def test_sensor_patch_reads_the_mean_curvature_over_its_length():
    b = sb.Beam(n_elements=8, patches=(sb.Patch(0.05, 0.12, side="bottom", role="sensor", thickness=3e-4),))
    fe = b.assemble()
    assert (fe.n_actuators, fe.n_sensors) == (0, 1)
    # Uniform curvature κ from a tip moment: V = E_p g31 t (z − z_n) κ (the slope change over L_p is κ L_p).
    tip_moment = np.zeros(fe.n_dof)
    tip_moment[fe.rotation_dofs[-1]] = 1.0
    q = fe.static_deflection(tip_moment)
    h, t, W, bp = b.thickness, 3e-4, b.width, b.piezo_width
    E, Ep = b.youngs_modulus, b.piezo_youngs_modulus
    z = -(h + t) / 2
    zn = Ep * bp * t * z / (E * W * h + Ep * bp * t)
    ei_patch = E * W * h**3 / 12 + E * W * h * zn**2 + Ep * bp * (t**3 / 12 + t * (z - zn) ** 2)
    expected = Ep * b.piezo_g31 * t * abs(z - zn) * (1.0 / ei_patch)
    assert (fe.S @ q)[0] == pytest.approx(expected, rel=1e-12)


def test_outputs_tip_positions_and_sensors():
    beam = sb.Beam(n_elements=5, patches=(0, sb.Patch(0.1, 0.05, side="top", role="sensor")))
    fe = beam.assemble()
    tip = fe.plant(outputs="tip")
    assert tip.output_kind == "tip" and tip.n_outputs == 1
    np.testing.assert_array_equal(tip.C, fe.plant().C[[-1]])
    sensors = fe.plant(outputs="sensor")
    assert sensors.n_outputs == 2 and sensors.n_inputs == 1
    # Positions: Hermite interpolation is exact for the cubic of a tip-loaded cantilever.
    bare = sb.Beam(n_elements=5, patches=()).assemble()
    x = np.array([0.0, 0.013, 0.06, 0.1499, 0.2, 0.3])
    force = np.zeros(bare.n_dof)
    force[bare.displacement_dofs[-1]] = 1.0
    q = bare.static_deflection(force)
    ei, _ = bare.beam.bare_section
    np.testing.assert_allclose(
        bare.displacement_rows(x) @ q, x**2 * (3 * 0.3 - x) / (6 * ei), rtol=1e-12, atol=1e-18
    )
    points = bare.plant(outputs=list(x[1:]))
    assert points.output_kind == "positions" and points.n_outputs == 5
    with pytest.raises(sb.InputError, match="^outputs: position 0.31"):
        bare.plant(outputs=[0.1, 0.31])
    with pytest.raises(sb.InputError, match="^outputs"):
        bare.plant(outputs="tips")
    with pytest.raises(sb.InputError, match="^outputs: 'sensor' needs"):
        sb.Beam(patches=(sb.Patch(0.0, 0.1, role="actuator"),)).assemble().plant(outputs="sensor")


def test_tip_of_beams_without_a_free_end_is_the_midspan():
    for boundary, n, expected in (
        ("pinned-pinned", 6, 0.15),
        ("clamped-clamped", 5, 0.12),
        ("free-clamped", 4, 0.0),
    ):
        fe = sb.Beam(n_elements=n, patches=(), boundary=boundary).assemble()
        assert fe.tip_position == pytest.approx(expected)
        plant = fe.plant(outputs="tip")
        assert plant.tip_node == fe.tip_node
        np.testing.assert_array_equal(plant.C, plant.tip_map)
        load = sb.loads.step(fe)
        assert np.flatnonzero(load.forces[0]).tolist() == [fe.displacement_dofs[fe.tip_node]]


def test_pinned_ends_keep_their_rotation_and_carry_their_tributary_load():
    fe = sb.Beam(n_elements=4, patches=(), boundary="pinned-pinned").assemble()
    assert fe.n_dof == 2 * 5 - 2
    np.testing.assert_array_equal(fe.mesh.dofs[0], [-1, 0])
    np.testing.assert_allclose(fe.node_positions, [0.075, 0.15, 0.225])
    wind = sb.loads.wind(fe, duration=0.01, dt=1e-3, distribution="uniform")
    # Uniform shares: each node carries its full element length (the pinned ends take the rest).
    nodal = wind.forces[:, fe.displacement_dofs]
    np.testing.assert_allclose(nodal, np.repeat(nodal[:, [0]], 3, axis=1), rtol=1e-15)
    free = sb.Beam(n_elements=4, patches=(), boundary="free-free").assemble()
    total = sb.loads.wind(free, duration=0.01, dt=1e-3, distribution="uniform").forces[0]
    pressure_area = total[free.displacement_dofs].sum() / (free.beam.width * 0.3)
    np.testing.assert_allclose(
        total[free.displacement_dofs] / pressure_area / free.beam.width, [0.0375, 0.075, 0.075, 0.075, 0.0375]
    )


def test_free_free_beam_has_exact_rigid_modes_and_an_elastic_plant():
    beam = sb.Beam(
        n_elements=10, patches=(3, sb.Patch(0.2, 0.05, side="top", role="sensor")), boundary="free-free"
    )
    fe = beam.assemble()
    omega, phi = fe.modes()
    assert np.all(omega[:2] == 0) and omega[2] > 0
    np.testing.assert_allclose(phi.T @ fe.M @ phi, np.eye(fe.n_dof), atol=1e-9)
    np.testing.assert_allclose(fe.K @ fe.rigid_modes, 0, atol=1e-9 * np.abs(fe.K).max())
    # The patches' couples are self-equilibrated: the actuators cannot move the rigid modes.
    assert np.max(np.abs(fe.rigid_modes.T @ fe.F)) <= 1e-12 * np.abs(fe.F).max()
    plant = fe.plant(n_modes=6)
    assert np.count_nonzero(np.abs(plant.poles()) < 1e-9) == 4  # two double poles at s = 0
    elastic = fe.plant(n_modes=6, rigid_modes=False)
    assert elastic.n_states == 12 and np.max(elastic.poles().real) < 0
    with pytest.raises(sb.InputError, match="^rigid_modes"):
        fe.plant(rigid_modes=False)
    # Rayleigh damping does not divide by ω = 0; modal damping leaves the rigid modes undamped.
    rayleigh = beam.replace(damping=sb.RayleighDamping(alpha=2.0, beta=1e-6)).assemble().plant(n_modes=4)
    assert np.all(np.isfinite(rayleigh.A))
    # (a double pole at 0 of the nodal A is only found to ~sqrt(eps)·‖A‖ ≈ 0.01 rad/s)
    assert np.count_nonzero(np.abs(fe.plant().poles()) < 1.0) == 4


def test_affine_parts_add_up_and_scale_exactly():
    beam = sb.Beam(
        n_elements=9, patches=(0, 4, sb.Patch(0.05, 0.05, thickness=4e-4)), boundary="clamped-pinned"
    )
    fe = beam.assemble()
    parts = fe.parts()
    assert parts.stiffness_affine
    assert relative_difference(parts.M_host + parts.M_patch, fe.M) <= 1e-14
    assert relative_difference(parts.K_host + parts.K_patch, fe.K) <= 1e-14
    for field, part in (("density", "M_host"), ("piezo_density", "M_patch"), ("youngs_modulus", "K_host")):
        scaled = beam.replace(**{field: 1.7 * getattr(beam, field)}).assemble().parts()
        assert relative_difference(getattr(scaled, part), 1.7 * getattr(parts, part)) <= 1e-14, field
        others = {"M_host", "M_patch", "K_host", "K_patch"} - {part}
        for other in others:
            np.testing.assert_array_equal(getattr(scaled, other), getattr(parts, other))
    stiffer = beam.replace(piezo_youngs_modulus=1.7 * beam.piezo_youngs_modulus).assemble()
    assert relative_difference(stiffer.parts().K_patch, 1.7 * parts.K_patch) <= 1e-14
    assert relative_difference(stiffer.F, 1.7 * fe.F) <= 1e-14
    sens = parts.sensitivity("piezo_youngs_modulus")
    assert relative_difference(sens["K"] * beam.piezo_youngs_modulus, parts.K_patch) <= 1e-15
    assert set(sens) == {"K", "F", "S"}
    assert relative_difference(parts.sensitivity("piezo_d31")["F"] * beam.piezo_d31, fe.F) <= 1e-15
    with pytest.raises(sb.InputError, match="^name: the FE matrices are linear only"):
        parts.sensitivity("thickness")
    one_sided = beam.replace(patches=(sb.Patch(0.05, 0.05, side="top", role="actuator"),)).assemble().parts()
    assert not one_sided.stiffness_affine
    with pytest.raises(sb.InputError, match="not affine in youngs_modulus"):
        one_sided.sensitivity("youngs_modulus")
    assert set(one_sided.sensitivity("density")) == {"M"}


@pytest.mark.parametrize(
    ("patches", "message"),
    [
        ((sb.Patch(0.28, 0.05),), r"^patches: patch 0 \(start 0.28 m, length 0.05 m\): length takes it to"),
        (
            (sb.Patch(0.0, 0.05), sb.Patch(0.04, 0.05)),
            r"^patches: patch 1 .* overlaps patch 0 .* on the top face",
        ),
        (
            (1, sb.Patch(0.1, 0.05, side="bottom", role="actuator")),
            r"patch 1 .* overlaps patch 0 \(element 1\) on the bottom",
        ),
        (
            (sb.Patch(0.0, 0.05, width=0.05),),
            r"^patches: patch 0 .*: width 0.05 m exceeds the beam width 0.04 m",
        ),
        ((sb.Patch(0.1, 1e-12),), r"^patches: patch 0 .*: length is below the mesh tolerance"),
        ((0, 0), r"^patches: element 0 carries two overlapping patches"),
        (sb.Patch(0.0, 0.1), r"^patches: must be a sequence"),
        ((sb.Patch(0.0, 0.1), "x"), r"^patches: must be an integer"),
    ],
)
def test_bad_layouts_name_the_patch_and_the_field(patches, message):
    with pytest.raises(sb.InputError, match=message):
        sb.Beam(patches=patches)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"start": 0.0, "length": 0.0}, "^length: must be finite and > 0"),
        ({"start": 0.0, "length": -0.1}, "^length"),
        ({"start": -0.01, "length": 0.1}, "^start"),
        ({"start": 0.0, "length": 0.1, "side": "left"}, "^side: must be one of"),
        ({"start": 0.0, "length": 0.1, "role": "both"}, "^role: must be one of"),
        ({"start": 0.0, "length": 0.1, "side": "top"}, "^role: 'pair' .* needs side='both'"),
        ({"start": 0.0, "length": 0.1, "thickness": 0.0}, "^thickness"),
        ({"start": 0.0, "length": 0.1, "width": float("nan")}, "^width"),
    ],
)
def test_bad_patches_name_the_field(kwargs, message):
    with pytest.raises(sb.InputError, match=message):
        sb.Patch(**kwargs)


def test_bad_boundary_is_rejected():
    for value in ("clamped", "clamped-fixed", "free-free-free", 3):
        with pytest.raises(sb.InputError, match="^boundary"):
            sb.Beam(boundary=value)
    with pytest.raises(sb.InputError, match="^n_elements: 1 element"):
        sb.Beam(n_elements=1, patches=(), boundary="clamped-clamped")


def test_patches_and_beams_pickle_and_are_frozen():
    patch = sb.Patch(0.1, 0.05, side="top", role="sensor", thickness=3e-4)
    beam = sb.Beam(patches=(0, patch), boundary="pinned-pinned")
    assert pickle.loads(pickle.dumps(patch)) == patch
    clone = pickle.loads(pickle.dumps(beam))
    assert clone == beam
    np.testing.assert_array_equal(clone.assemble().K, beam.assemble().K)
    with pytest.raises(AttributeError):
        patch.start = 0.2
    # Element indices follow the mesh, positions stay put when the mesh changes.
    finer = beam.replace(n_elements=8)
    assert finer.patches == (0, patch)
    assert finer.mesh.n_elements == 8 + 1  # 0.1 m splits an element, 0.15 m is a node


def test_rust_kernels_validate_patch_arguments_on_their_own():
    arguments = sb.Beam.paper()._kernel_arguments()
    placed = {"start": 0.0, "length": 0.1, "side": "top", "role": "pair", "thickness": 2e-4, "width": 0.04}
    with pytest.raises(sb.InputError, match="side 'both'"):
        sb._core.assemble_beam(**{**arguments, "patches": [placed]})
    with pytest.raises(sb.InputError, match="^patches: patch 0: side must be"):
        sb._core.beam_mesh(**{**arguments, "patches": [{**placed, "side": "left"}]})
    with pytest.raises(sb.InputError, match="^boundary"):
        sb._core.solve_stiffness(np.ones((8, 1)), **{**arguments, "boundary": "free"})


def test_a_material_copy_keeps_the_mesh_and_equals_a_fresh_beam():
    beam = sb.Beam(n_elements=6, patches=(sb.Patch(start=0.05, length=0.1), 3))
    changes = {"youngs_modulus": 1.2e11, "piezo_density": 7000.0, "damping": 0.02}
    copy = beam.replace(**changes)
    fresh = sb.Beam(**{**{f.name: getattr(beam, f.name) for f in dataclasses.fields(beam)}, **changes})
    assert copy == fresh and copy.mesh is beam.mesh
    mine, theirs = copy.assemble(), fresh.assemble()
    np.testing.assert_array_equal(mine.mass_band, theirs.mass_band)
    np.testing.assert_array_equal(mine.stiffness_band, theirs.stiffness_band)
    np.testing.assert_array_equal(copy.assemble().plant().A, fresh.assemble().plant().A)
    assert beam.replace(length=0.4).mesh is not beam.mesh  # geometry: a new, checked mesh
    with pytest.raises(sb.InputError, match="^density: must be finite and > 0"):
        beam.replace(density=-1.0)
    with pytest.raises(sb.InputError, match="^damping: must be ModalDamping"):
        beam.replace(damping="1 %")
    with pytest.raises(sb.InputError, match="^damping.zeta: must be finite"):
        beam.replace(damping=10**400)
