"""Multi-model fixed-order H∞: the family objective (parity with its NumPy twin), hifoo on a
family (certified per plant, better worst case than a single-plant design), plant families of an
uncertainty box, and bad input."""

from __future__ import annotations

import numpy as np
import pytest

import smartbeam_rs as sb
from smartbeam_rs import _core
from smartbeam_rs.design import closed_loop_norm
from smartbeam_rs.reference import fixed_order as ref

KEYS = ("A", "B1", "B2", "C1", "C2", "D11", "D12", "D21", "D22")


def random_plant(rng, n=4, nw=2, nu=2, nz=2, ny=2):
    A = rng.standard_normal((n, n))
    A -= (np.max(np.linalg.eigvals(A).real) + 0.5) * np.eye(n)
    mats = [A] + [
        rng.standard_normal(s) for s in [(n, nw), (n, nu), (nz, n), (ny, n), (nz, nw), (nz, nu), (ny, nw)]
    ]
    return sb.GeneralizedPlant.from_matrices(*mats)


def perturbed(P, rng, size):
    """``P`` with its state matrix perturbed (a family member)."""
    A = P.A + size * rng.standard_normal(P.A.shape)
    return sb.GeneralizedPlant.from_matrices(A, P.B1, P.B2, P.C1, P.C2, P.D11, P.D12, P.D21, P.D22)


def family(seed=0, m=4, size=0.3):
    rng = np.random.default_rng(seed)
    P = random_plant(rng)
    return [P] + [perturbed(P, rng, size) for _ in range(m - 1)]


# --------------------------------------------------------------------------- the objective


@pytest.mark.parametrize("phase", ["stabilize", "hinf"])
def test_family_objective_matches_its_twin_and_the_single_plant_objectives(phase):
    plants = family(1, m=5)
    mats = [[getattr(P, k) for k in KEYS] for P in plants]
    order = 1
    rust = _core.FamilyObjective(mats, order=order)
    twin = ref.FamilyObjective(mats, order)
    singles = [_core.FixedOrderObjective(*m, order=order) for m in mats]
    rng = np.random.default_rng(2)
    for _ in range(5):
        x = 0.1 * rng.standard_normal(rust.n_variables)
        x[0] = -2.0
        value, grad, peaks = rust.evaluate(x, phase)
        t_value, t_grad, t_peaks = twin.evaluate(x, phase)
        assert value == pytest.approx(t_value, rel=1e-9)
        np.testing.assert_allclose(grad, t_grad, rtol=1e-6, atol=1e-9)
        values = np.array([s.evaluate(x, phase)[0] for s in singles])
        assert value == values.max()
        np.testing.assert_array_equal(rust.plant_values(x, phase), values)
        active = int(np.argmax(values))
        np.testing.assert_array_equal(grad, singles[active].evaluate(x, phase)[1])
        if phase == "hinf":
            np.testing.assert_allclose(peaks, t_peaks, rtol=1e-6)
    xs = 0.1 * rng.standard_normal((6, rust.n_variables))
    xs[:, 0] = -2.0
    values, grads, peaks = rust.evaluate_batch(xs, phase)
    assert peaks.shape == (6, len(plants))
    for x, v, g in zip(xs, values, grads, strict=True):
        one = rust.evaluate(x, phase)
        assert v == one[0]
        np.testing.assert_array_equal(g, one[1])
    serial = _core.FamilyObjective(mats, order=order, threads=1).evaluate_batch(xs, phase)
    for a, b in zip(serial, (values, grads, peaks), strict=True):
        np.testing.assert_array_equal(a, b)


def test_family_peaks_match_their_twin_and_are_local_maxima():
    plants = family(4, m=3)
    mats = [[getattr(P, k) for k in KEYS] for P in plants]
    order = 1
    rust = _core.FamilyObjective(mats, order=order)
    twin = ref.FamilyObjective(mats, order)
    rng = np.random.default_rng(5)
    for _ in range(4):
        x = 0.1 * rng.standard_normal(rust.n_variables)
        x[0] = -2.0
        value, _, peaks = rust.evaluate(x, "hinf")
        # every plant's peak, and a start 2 % off each finite one
        plants_asked = [0, 1, 2] + [j for j in range(3) if 0 < peaks[j] < np.inf]
        starts = list(peaks) + [1.02 * peaks[j] for j in plants_asked[3:]]
        omegas, values, grads = rust.peaks(x, plants_asked, starts)
        t_omegas, t_values, t_grads = twin.peaks(x, plants_asked, starts)
        np.testing.assert_allclose(values, t_values, rtol=1e-9)
        np.testing.assert_allclose(omegas, t_omegas, rtol=1e-4)
        # the gradient moves with ω at first order: compare it where the kernel stopped
        pairs = zip(plants_asked, omegas, strict=True)
        at_rust = np.vstack([twin.objectives[j].peaks(x, [w], window=1e-12)[2] for j, w in pairs])
        np.testing.assert_allclose(grads, at_rust, rtol=1e-6, atol=1e-9 * np.abs(t_grads).max())
        np.testing.assert_allclose(grads, t_grads, rtol=1e-3, atol=1e-6 * np.abs(t_grads).max())
        np.testing.assert_allclose(values[:3], rust.plant_values(x, "hinf"), rtol=1e-9)
        assert values.max() == pytest.approx(value, rel=1e-9)
    with pytest.raises(sb.InputError, match="^plants: index 3"):
        rust.peaks(x, [3], [1.0])
    with pytest.raises(sb.InputError, match="^frequencies"):
        rust.peaks(x, [0], [np.nan])


def test_family_objective_stop_above_gives_an_attained_bound_or_the_value():
    plants = family(6, m=3)
    mats = [[getattr(P, k) for k in KEYS] for P in plants]
    rust = _core.FamilyObjective(mats, order=1)
    rng = np.random.default_rng(7)
    for _ in range(4):
        x = 0.1 * rng.standard_normal(rust.n_variables)
        x[0] = -2.0
        value, grad, peaks = rust.evaluate(x, "hinf")
        above = rust.evaluate(x, "hinf", None, 1.5 * value)
        assert above[0] == value
        np.testing.assert_array_equal(above[1], grad)
        for warm in (None, list(peaks)):
            bound = 0.8 * value
            v, g, _ = rust.evaluate(x, "hinf", warm, bound)
            assert bound <= v <= value * (1 + 1e-12)
            assert not np.any(g)
    for phase in ("hinf", "stabilize"):
        with pytest.raises(sb.InputError, match="^stop_above: must not be NaN"):
            rust.evaluate(x, phase, None, np.nan)


def test_family_objective_refuses_bad_families_by_name():
    plants = family(2, m=2)
    mats = [[getattr(P, k) for k in KEYS] for P in plants]
    with pytest.raises(sb.InputError, match="^plants: the family is empty"):
        _core.FamilyObjective([], order=1)
    with pytest.raises(sb.InputError, match=r"^plants: plants\[1\] has 8 matrices"):
        _core.FamilyObjective([mats[0], mats[1][:8]], order=1)
    other = random_plant(np.random.default_rng(3), ny=3)
    with pytest.raises(sb.InputError, match=r"^plants: plants\[1\] has 2 inputs and 3 measurements"):
        _core.FamilyObjective([mats[0], [getattr(other, k) for k in KEYS]], order=1)
    with pytest.raises(sb.InputError, match="^warm_frequencies"):
        _core.FamilyObjective(mats, order=0).evaluate(np.zeros(4), "hinf", [1.0])


# --------------------------------------------------------------------------- hifoo on a family


def test_hifoo_on_a_family_certifies_every_plant_and_beats_a_single_plant_design():
    plants = family(4, m=4, size=0.4)
    design = sb.hifoo(plants, order=1, seed=0, starts=1)
    assert len(design.closed_loop_norms) == len(plants)
    recomputed = [closed_loop_norm(P, design.controller) for P in plants]
    np.testing.assert_allclose(design.closed_loop_norms, recomputed, rtol=1e-12)
    assert design.closed_loop_norm == max(design.closed_loop_norms)
    assert design.closed_loop_norm <= design.gamma * (1 + 1e-3)
    assert design.plant is plants[0] and design.info["plants"] == len(plants)
    # The single-plant design on the first plant is worse somewhere in the family.
    single = sb.hifoo(plants[0], order=1, seed=0, starts=1)
    worst_single = max(closed_loop_norm(P, single.controller) for P in plants)
    assert design.closed_loop_norm < worst_single
    assert single.closed_loop_norms == (single.closed_loop_norm,)


def test_a_family_of_one_plant_is_the_single_plant_design():
    P = family(5, m=1)[0]
    a = sb.hifoo(P, order=1, seed=3, starts=1)
    b = sb.hifoo([P], order=1, seed=3, starts=1)
    assert a.closed_loop_norm == b.closed_loop_norm
    for m, n in zip(a.controller_matrices, b.controller_matrices, strict=True):
        np.testing.assert_array_equal(m, n)


def test_hifoo_family_bad_input_names_the_plants():
    plants = family(6, m=2)
    with pytest.raises(sb.InputError, match="^P: the list of plants is empty"):
        sb.hifoo([], order=1)
    other = random_plant(np.random.default_rng(7), nu=1)
    with pytest.raises(sb.InputError, match=r"^P: plants\[2\] has 1 inputs and 2 measurements"):
        sb.hifoo([*plants, other], order=1)
    with pytest.raises(sb.InputError, match=r"^P: plants\[1\] is a str"):
        sb.hifoo([plants[0], "P2"], order=1)
    P = plants[1]
    shifted = sb.GeneralizedPlant.from_matrices(
        P.A, P.B1, P.B2, P.C1, P.C2, P.D11, P.D12, P.D21, 0.1 * np.ones((2, 2))
    )
    with pytest.raises(sb.InputError, match=r"^P: plants\[1\] has another D22"):
        sb.hifoo([plants[0], shifted], order=1)


def test_an_unstabilisable_family_member_is_named_not_dropped():
    good = family(8, m=1)[0]
    # An unstable mode no input reaches: no controller stabilises this plant.
    n = good.n_states
    A = np.zeros((n + 1, n + 1))
    A[:n, :n] = good.A
    A[n, n] = 0.5
    pad = lambda M, axis: np.insert(M, n, 0.0, axis=axis)  # noqa: E731
    bad = sb.GeneralizedPlant.from_matrices(
        A,
        np.vstack([good.B1, np.ones((1, good.nw))]),
        pad(good.B2, 0),
        pad(good.C1, 1),
        pad(good.C2, 1),
        good.D11,
        good.D12,
        good.D21,
    )
    with pytest.raises(sb.NumericalError, match=r"left unstable: plants\[1\] \(α = "):
        sb.hifoo([good, bad, good], order=1, seed=0, starts=1)


# --------------------------------------------------------------------------- plant families


def test_plant_family_of_a_box():
    beam = sb.Beam.paper()
    unc = sb.Uncertainty({"youngs_modulus": 0.25, "density": 0.2})
    plants = sb.plant_family(beam, unc, grid=3)
    assert len(plants) == 9
    nominal = sb.generalized_plant(beam.assemble().plant())
    np.testing.assert_array_equal(plants[0].A, nominal.A)
    assert all(P.weights is plants[0].weights for P in plants)
    # The grid's corner (-1, -1) is the second plant: E and ρ at their lower ends.
    low = beam.replace(youngs_modulus=0.75 * beam.youngs_modulus, density=0.8 * beam.density)
    expected = sb.generalized_plant(low.assemble().plant(), plants[0].weights)
    np.testing.assert_allclose(plants[1].A, expected.A, rtol=1e-12, atol=0)
    assert len(sb.plant_family(beam, unc, grid="corners")) == 5
    assert len(sb.plant_family(beam, unc, grid=2)) == 5
    # n samples: the beams of unc.sample(beam, n, seed), weighted as the nominal beam's plant
    sampled = sb.plant_family(beam, unc, n=3, seed=1)
    assert len(sampled) == 3 and all(P.weights is sampled[0].weights for P in sampled)
    for P, b in zip(sampled, unc.sample(beam, 3, seed=1), strict=True):
        np.testing.assert_allclose(
            P.A, sb.generalized_plant(b.assemble().plant(), plants[0].weights).A, rtol=1e-12
        )


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"grid": 1}, "^grid"),
        ({"grid": "edges"}, "^grid"),
        ({"n": 0}, "^n"),
        ({"weights": "paper"}, "^weights"),
    ],
)
def test_plant_family_bad_input(kwargs, match):
    unc = sb.Uncertainty({"youngs_modulus": 0.25})
    with pytest.raises(sb.InputError, match=match):
        sb.plant_family(sb.Beam.paper(), unc, **kwargs)
    with pytest.raises(sb.InputError, match="^unc"):
        sb.plant_family(sb.Beam.paper(), {"youngs_modulus": 0.25})


def test_one_order_2_controller_for_a_box_of_paper_beams_is_within_25_percent_of_each_optimum():
    """The issue's goal on the 3×3×3 grid of ±25 % beams in the host modulus and both densities:
    the certified worst case over the 27 plants within 1.25 × max_j γ_j (the full-order optimum
    of each plant, a lower bound for any one controller), and a Monte Carlo of the same box no
    worse than 1.1 × the grid's worst case."""
    beam = sb.Beam.paper()
    unc = sb.Uncertainty({"youngs_modulus": 0.25, "density": 0.25, "piezo_density": 0.25})
    plants = sb.plant_family(beam, unc, grid=3)
    assert len(plants) == 27
    gammas = [sb.hinfsyn(P).closed_loop_norm for P in plants]
    design = sb.hifoo(plants, order=2, seed=0)
    recomputed = [closed_loop_norm(P, design.controller) for P in plants]
    np.testing.assert_allclose(design.closed_loop_norms, recomputed, rtol=1e-12)
    assert design.closed_loop_norm <= 1.25 * max(gammas)
    # No controller beats a plant's optimum (hinfsyn's design lies within its tol of it).
    assert min(np.array(recomputed) / gammas) >= 1.0 - 1e-3
    mc = sb.monte_carlo(beam, design, unc, n=1000, seed=0)
    assert mc.stable.all()
    assert np.max(mc.norms) <= 1.1 * design.closed_loop_norm
