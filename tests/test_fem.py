"""Finite-element model: Rust vs NumPy twin parity, beam-theory checks, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest

import smartbeam_rs as sb
from smartbeam_rs.reference import fem as ref_fem


def random_beam(rng: np.random.Generator) -> sb.Beam:
    n = int(rng.integers(1, 60))
    count = int(rng.integers(0, n + 1))
    patches = tuple(int(p) for p in rng.permutation(n)[:count])
    scale = lambda: float(rng.uniform(0.5, 2.0))  # noqa: E731
    return sb.Beam(
        length=0.3 * scale(),
        width=0.04 * scale(),
        thickness=0.0096 * scale(),
        density=1600 * scale(),
        youngs_modulus=1.5e11 * scale(),
        piezo_d31=254e-12 * scale(),
        piezo_g31=11.5e-3 * scale(),
        piezo_youngs_modulus=6e10 * scale(),
        piezo_width=0.02 * float(rng.uniform(0.5, 1.0)),
        piezo_thickness=2e-4 * scale(),
        piezo_density=7600 * scale(),
        n_elements=n,
        patches=patches,
    )


def relative_difference(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300))


@pytest.mark.parametrize("seed", range(25))
def test_rust_assembly_matches_numpy_twin(seed):
    beam = random_beam(np.random.default_rng(seed))
    fe = beam.assemble()
    mass, stiffness, act, sen = ref_fem.assemble_beam(beam)
    assert relative_difference(fe.mass_band, mass) <= 1e-12
    assert relative_difference(fe.stiffness_band, stiffness) <= 1e-12
    for rust, ref in ((fe.F_sparse.toarray(), act), (fe.S_sparse.toarray(), sen)):
        dense = np.zeros(rust.shape)
        np.add.at(dense, (ref[0], ref[1]), ref[2])
        assert np.allclose(rust, dense, rtol=1e-12, atol=0)


def test_paper_sizes_and_actuator_moment():
    fe = sb.Beam.paper().assemble()
    assert fe.n_dof == 8 and fe.n_actuators == 4
    # E_p d31 b (h + h_p)/2 ≈ 7.47e-3 N·m/V on the rotation DOFs (docs/modelling.md §1).
    assert fe.F[1, 0] == pytest.approx(7.4676e-3, rel=1e-4)
    assert fe.F[1, 1] == pytest.approx(-7.4676e-3, rel=1e-4)
    assert np.all(fe.F[fe.displacement_dofs] == 0)
    plant = fe.plant()
    assert (plant.n_states, plant.n_inputs, plant.n_disturbances, plant.n_outputs) == (16, 4, 8, 4)
    assert np.linalg.norm(plant.A) > 1e11  # the badly scaled model (‖A‖ ≈ 1e12)


def test_mass_and_stiffness_are_symmetric_positive_definite():
    for beam in (sb.Beam.paper(), sb.Beam(n_elements=30, patches=(2, 7, 20))):
        fe = beam.assemble()
        for matrix in (fe.M, fe.K):
            assert np.allclose(matrix, matrix.T, rtol=0, atol=1e-14 * np.abs(matrix).max())
            assert np.linalg.eigvalsh(matrix).min() > 0


def test_bare_beam_frequencies_converge_to_analytical():
    beam = sb.Beam(n_elements=100, patches=())
    fe_freqs = beam.assemble().natural_frequencies(5)
    exact = beam.analytical_frequencies(5)
    assert np.allclose(exact[:4], [166.84, 1045.56, 2927.58, 5736.9], rtol=1e-4)
    assert np.all(np.abs(fe_freqs / exact - 1) < 1e-4)
    # Coarser meshes are stiffer (Rayleigh–Ritz upper bounds) and converge monotonically.
    errors = [
        sb.Beam(n_elements=n, patches=()).assemble().natural_frequencies(3)[2] / exact[2] - 1
        for n in (4, 8, 16)
    ]
    assert errors[0] > errors[1] > errors[2] > 0


def test_cantilever_roots():
    assert np.allclose(
        sb.beam.cantilever_roots(5), [1.8751041, 4.6940911, 7.8547574, 10.9955407, 14.1371684], atol=1e-7
    )


@pytest.mark.parametrize("n_elements", [1, 3, 10])
def test_tip_load_gives_pl3_over_3ei(n_elements):
    beam = sb.Beam(n_elements=n_elements, patches=())
    fe = beam.assemble()
    force = np.zeros(fe.n_dof)
    force[-2] = 2.5  # P at the tip
    q = fe.static_deflection(force)
    ei, _ = beam.bare_section
    assert q[-2] == pytest.approx(2.5 * beam.length**3 / (3 * ei), rel=1e-12)
    assert q[-1] == pytest.approx(2.5 * beam.length**2 / (2 * ei), rel=1e-12)


def test_patch_voltages_give_uniform_moment_curvature():
    beam = sb.Beam(n_elements=6)
    fe = beam.assemble()
    volts = 100.0
    q = fe.static_deflection(fe.F @ np.full(fe.n_actuators, volts))
    moment = (
        beam.piezo_youngs_modulus
        * beam.piezo_d31
        * beam.piezo_width
        * (beam.thickness + beam.piezo_thickness)
        / 2
        * volts
    )
    h, hp, b = beam.thickness, beam.piezo_thickness, beam.piezo_width
    ei_lam = beam.bare_section[0] + 2 * beam.piezo_youngs_modulus * b * (
        hp**3 / 12 + hp * ((h + hp) / 2) ** 2
    )
    kappa = moment / ei_lam
    x = fe.node_positions
    assert np.allclose(q[fe.displacement_dofs], kappa * x**2 / 2, rtol=1e-12)
    assert np.allclose(q[fe.rotation_dofs], kappa * x, rtol=1e-12)
    # The sensors read the slope difference over their patch: gain · κ l.
    gain = beam.piezo_youngs_modulus * beam.piezo_g31 * hp * (h + hp) / 2 / beam.element_length
    assert np.allclose(fe.S @ q, gain * kappa * beam.element_length, rtol=1e-12)


def test_single_patch_bends_only_its_element():
    beam = sb.Beam(n_elements=5, patches=(2,))
    fe = beam.assemble()
    q = fe.static_deflection(fe.F[:, 0] * 50.0)
    rot = np.concatenate([[0.0], q[fe.rotation_dofs]])
    slope_jumps = np.diff(rot)
    assert abs(slope_jumps[2]) > 0
    assert np.allclose(np.delete(slope_jumps, 2), 0, atol=1e-15)


def test_modal_plant_with_all_modes_equals_nodal_plant():
    fe = sb.Beam(n_elements=5, damping=sb.RayleighDamping(alpha=5.0, beta=1e-6)).assemble()
    nodal, modal = fe.plant(), fe.plant(n_modes=fe.n_dof)
    for s in (1j * 500.0, 1j * 2e4, 300.0 + 1j * 7e3):
        responses = []
        for p in (nodal, modal):
            resolvent = np.linalg.solve(s * np.eye(p.n_states) - p.A, np.hstack([p.B, p.G]))
            responses.append(p.C @ resolvent)
        assert relative_difference(responses[1], responses[0]) < 1e-8


def test_modal_damping_ratio_is_applied():
    fe = sb.Beam(n_elements=4, damping=0.03).assemble()
    poles = fe.plant().poles()
    zeta = -poles.real / np.abs(poles)
    assert np.allclose(zeta, 0.03, rtol=1e-6)
    omega = np.sort(np.abs(poles))[::2]
    assert np.allclose(omega / (2 * math.pi), fe.natural_frequencies(), rtol=1e-8)


def test_sensor_output_plant():
    fe = sb.Beam.paper().assemble()
    plant = fe.plant(outputs="sensor")
    assert plant.C.shape == (4, 16)
    assert np.allclose(plant.C[:, :8], fe.S)
    with pytest.raises(sb.InputError, match="outputs"):
        fe.plant(outputs="strain")
    with pytest.raises(sb.InputError, match="outputs"):
        sb.Beam(patches=()).assemble().plant(outputs="sensor")


def test_large_mesh_is_sparse_modal_and_accurate():
    # 10⁵ elements: the assembled K has condition number ~10¹⁵, yet the flexibility
    # sweeps keep the cantilever frequencies to ~1e-10.
    bare = sb.Beam(n_elements=100_000, patches=())
    fe = bare.assemble()
    assert fe.n_dof == 200_000 and not fe.is_dense
    assert fe.M.nnz < 8 * fe.n_dof
    freqs = fe.natural_frequencies(5)
    assert np.all(np.abs(freqs / bare.analytical_frequencies(5) - 1) < 1e-8)

    fe = bare.replace(patches=tuple(range(0, 100_000, 25_000))).assemble()
    plant = fe.plant(n_modes=4)
    assert (plant.n_states, plant.n_inputs, plant.n_outputs) == (8, 4, 100_000)
    plant_hz = np.sort(np.abs(plant.poles()))[::2] / (2 * math.pi)
    assert np.allclose(plant_hz, freqs[:4], rtol=0.05)  # four thin patches barely shift them
    with pytest.raises(sb.InputError, match="n_modes"):
        fe.plant()


@pytest.mark.parametrize(
    "field",
    [
        "length",
        "width",
        "thickness",
        "density",
        "youngs_modulus",
        "piezo_d31",
        "piezo_youngs_modulus",
        "piezo_thickness",
        "piezo_density",
    ],
)
@pytest.mark.parametrize("value", [0.0, -1.0, float("nan"), float("inf"), "0.3", None])
def test_bad_sizes_name_the_field(field, value):
    with pytest.raises(ValueError, match=f"^{field}:"):
        sb.Beam(**{field: value})


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"n_elements": 0}, "n_elements"),
        ({"n_elements": 2.5}, "n_elements"),
        ({"n_elements": True}, "n_elements"),
        ({"patches": (4,)}, "patches: element index 4 is outside"),
        ({"patches": (-1,)}, "patches: element index -1 is outside"),
        ({"patches": (1, 1)}, "patches: element 1 carries two overlapping"),
        ({"patches": "0,1"}, "patches"),
        ({"patches": (0.5,)}, "patches"),
        ({"piezo_width": 0.05}, "piezo_width"),
        ({"damping": "light"}, "damping"),
        ({"damping": -0.1}, "damping.zeta"),
        ({"damping": 1.5}, "damping.zeta"),
    ],
)
def test_bad_layout_is_rejected(kwargs, message):
    with pytest.raises(sb.InputError, match=message):
        sb.Beam(**kwargs)


def test_rust_kernel_validates_on_its_own():
    arguments = sb.Beam.paper()._kernel_arguments()
    with pytest.raises(sb.InputError, match="^patches:"):
        sb._core.assemble_beam(**{**arguments, "patches": [9]})
    bad = {**arguments["properties"], "length": -0.3}
    with pytest.raises(sb.InputError, match="^length:"):
        sb._core.assemble_beam(**{**arguments, "properties": bad})
    with pytest.raises(sb.InputError, match="^rhs:"):
        sb._core.solve_stiffness(np.ones((3, 1)), **arguments)


def test_beam_is_frozen_and_replace_validates():
    beam = sb.Beam.paper()
    with pytest.raises(AttributeError):
        beam.length = 1.0
    assert beam.replace(n_elements=8).patches == (0, 1, 2, 3)
    with pytest.raises(sb.InputError, match="patches"):
        beam.replace(n_elements=2)


@pytest.mark.parametrize("seed", range(8))
def test_flexibility_solve_matches_twin_and_dense_solve(seed):
    rng = np.random.default_rng(100 + seed)
    beam = random_beam(rng)
    fe = beam.assemble()
    rhs = rng.standard_normal((fe.n_dof, 3))
    x = fe.solve_stiffness(rhs)
    assert relative_difference(x, ref_fem.solve_stiffness(beam, rhs)) < 1e-10
    assert relative_difference(fe.K @ x, rhs) < 1e-9


def test_flexibility_solve_rejects_bad_rhs():
    fe = sb.Beam.paper().assemble()
    with pytest.raises(sb.InputError, match="rhs"):
        fe.solve_stiffness(np.ones((7, 1)))
    with pytest.raises(sb.InputError, match="rhs"):
        fe.solve_stiffness(np.full((8, 1), np.nan))
