"""H∞ weights, the generalized plant of eqs. 17–18 / 30–32, and the closed-loop maps."""

import control
import numpy as np
import pytest
import scipy.linalg

import smartbeam_rs as sb


@pytest.fixture(scope="module")
def paper_plant():
    return sb.Beam.paper().assemble().plant()


def freq(sys, omega):
    """Complex response, shape (len(omega), p, m), computed on the balanced realisation.

    (python-control's own frequency response loses 4-5 digits on the unbalanced beam.)
    """
    A, B, C, D = (np.asarray(M, dtype=float) for M in (sys.A, sys.B, sys.C, sys.D))
    t = np.ones(A.shape[0])
    if A.size:
        _, (t, _) = scipy.linalg.matrix_balance(A, permute=False, separate=True)
    As, Bs, Cs = A * t[None, :] / t[:, None], B / t[:, None], C * t[None, :]
    eye = np.eye(A.shape[0])
    return np.array([Cs @ np.linalg.solve(1j * w * eye - As, Bs) + D for w in np.atleast_1d(omega)])


def test_diagonal_weight_realisation_matches_formula():
    w = sb.DiagonalWeight(low=[1.0, 2.0], high=[0.1, 5.0], corner=[10.0, 1e3])
    omega = np.logspace(-1, 5, 13)
    expected = w.response(omega)
    sys = control.ss(*w.matrices)
    H = freq(sys, omega)
    assert np.allclose(H[:, [0, 1], [0, 1]], expected, rtol=1e-12)
    assert np.allclose(H[:, 0, 1], 0) and np.allclose(H[:, 1, 0], 0)
    assert np.allclose(w.response([0.0])[0], [1.0, 2.0])
    assert np.allclose(np.abs(w.response([1e12])[0]), [0.1, 5.0], rtol=1e-6)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"low": [1.0, 0.0], "high": [1.0, 1.0], "corner": [1.0, 1.0]}, "low: every entry"),
        ({"low": [1.0], "high": [0.0], "corner": [1.0]}, "high: every entry"),
        ({"low": [1.0], "high": [1.0], "corner": [-1.0]}, "corner: every entry"),
        ({"low": [1.0, 2.0], "high": [1.0, 1.0, 1.0], "corner": [1.0]}, "high"),
    ],
)
def test_diagonal_weight_bad_input(kwargs, match):
    with pytest.raises(sb.InputError, match=match):
        sb.DiagonalWeight(**kwargs)


def test_paper_weights_sizes_and_bode():
    w = sb.Weights.paper()
    assert (w.W_d.size, w.W_u.size, w.W_n.size, w.W_y.size) == (8, 4, 4, 4)
    assert w.n_states == 20
    omega = np.logspace(1, 6, 50)
    bode = w.bode(omega)
    assert set(bode) == {"W_d", "W_u", "W_n", "W_y"}
    assert bode["W_d"].shape == (50, 8)
    # shapes of Figure 10: W_y low-pass, W_u and W_n rising, W_d low-pass
    assert bode["W_y"][0, 0] > 50 * bode["W_y"][-1, 0]
    assert bode["W_u"][-1, 0] > 10 * bode["W_u"][0, 0]
    assert bode["W_n"][-1, 0] > 5 * bode["W_n"][0, 0]
    assert bode["W_d"][0, 0] > 10 * bode["W_d"][-1, 0]
    # moment channels are smaller than force channels
    assert bode["W_d"][0, 1] == pytest.approx(0.01 * bode["W_d"][0, 0])


def test_paper_weights_ask_for_the_quasi_static_cut(paper_plant):
    """W_y must bind at DC (the loads are quasi-static) and W_n sits at the sensor floor."""
    w = sb.Weights.paper()
    fe = sb.Beam.paper().assemble()
    tip = np.zeros(fe.n_dof)
    tip[fe.displacement_dofs[-1]] = 1.0
    static_tip = fe.static_deflection(tip)[fe.displacement_dofs[-1]]  # ≈ 17 µm for 1 N
    # the open loop violates the requirement at DC by several times: a cut is demanded
    assert w.W_y.response([0.0])[0, -1].real * static_tip > 3
    # flat through the quasi-static band, still high at the first mode (162 Hz)
    first = 2 * np.pi * fe.natural_frequencies(1)[0]
    assert abs(w.W_y.response([first])[0, -1]) > 0.6 * w.W_y.low[-1]
    np.testing.assert_array_equal(w.W_n.low, sb.Noise.paper().absolute)
    # the voltage price at DC is the actuator limit
    np.testing.assert_allclose(w.W_u.low, 1 / 500)


def test_generalized_plant_structure(paper_plant):
    P = sb.generalized_plant(paper_plant)
    assert isinstance(P, sb.GeneralizedPlant)
    assert (P.n_states, P.nw, P.nz, P.ny, P.nu) == (36, 12, 8, 4, 4)
    w = sb.Weights.paper()
    assert np.array_equal(P.D11, np.zeros((8, 12)))
    assert np.array_equal(P.D22, np.zeros((4, 4)))
    assert np.allclose(P.D12, np.vstack([w.W_u.matrices[3], np.zeros((4, 4))]))
    assert np.allclose(P.D21, np.hstack([np.zeros((4, 8)), w.W_n.matrices[3]]))
    assert np.linalg.matrix_rank(P.D12) == 4 and np.linalg.matrix_rank(P.D21) == 4


def test_generalized_plant_equals_eq18_transfer_matrix(paper_plant):
    """P(s) = [[0, 0, W_u], [W_y J F G W_d, 0, W_y J F B], [C F G W_d, W_n, C F B]]."""
    w = sb.Weights.paper()
    P = sb.generalized_plant(paper_plant, w)
    p = paper_plant
    J = p.displacement_map
    omega = np.array([30.0, 1e3, 1.02e4, 4e4, 2e5])
    H = freq(P.sys, omega)
    for k, om in enumerate(omega):
        s = 1j * om
        F = np.linalg.inv(s * np.eye(p.n_states) - p.A)
        Wd, Wu = np.diag(w.W_d.response([om])[0]), np.diag(w.W_u.response([om])[0])
        Wn, Wy = np.diag(w.W_n.response([om])[0]), np.diag(w.W_y.response([om])[0])
        top = np.hstack([np.zeros((4, 8)), np.zeros((4, 4)), Wu])
        mid = np.hstack([Wy @ J @ F @ p.G @ Wd, np.zeros((4, 4)), Wy @ J @ F @ p.B])
        bot = np.hstack([p.C @ F @ p.G @ Wd, Wn, p.C @ F @ p.B])
        expected = np.vstack([top, mid, bot])
        scale = np.abs(expected).max(axis=1, keepdims=True)
        assert np.allclose(H[k] / scale, expected / scale, atol=1e-9)


def test_generalized_plant_channel_mismatch(paper_plant):
    w = sb.Weights.paper(n_inputs=3)
    with pytest.raises(sb.InputError, match="W_u has 3 channels but the plant has 4 actuators"):
        sb.generalized_plant(paper_plant, w)
    with pytest.raises(sb.InputError, match="weights: expected a Weights"):
        sb.generalized_plant(paper_plant, "paper")
    with pytest.raises(sb.InputError, match="performance"):
        sb.generalized_plant(paper_plant, performance=np.eye(3))


def test_closed_loop_maps_open_loop_and_formula(paper_plant):
    p = paper_plant
    zero = sb.closed_loop_maps(p, np.zeros((4, 4)))
    omega = np.array([1e3, 5e3])
    assert np.allclose(
        freq(zero.disturbance_to_error, omega), freq(zero.open_loop_disturbance_to_error, omega)
    )
    # a static output feedback u = Kd y: check every map against the explicit formulas
    Kd = -2e5 * np.eye(4)
    maps = sb.closed_loop_maps(p, Kd)
    for om in omega:
        F = np.linalg.inv(1j * om * np.eye(p.n_states) - p.A)
        S = np.linalg.inv(np.eye(4) - Kd @ p.C @ F @ p.B)  # u = S Kd (C F G d + n)
        u_d = S @ Kd @ p.C @ F @ p.G
        u_n = S @ Kd
        e_d = p.displacement_map @ F @ (p.G + p.B @ u_d)
        e_n = p.displacement_map @ F @ p.B @ u_n
        for sys, want in (
            (maps.disturbance_to_control, u_d),
            (maps.noise_to_control, u_n),
            (maps.disturbance_to_error, e_d),
            (maps.noise_to_error, e_n),
        ):
            got = freq(sys, [om])[0]
            assert np.allclose(got, want, rtol=1e-8, atol=1e-10 * np.abs(want).max())
    assert maps.weighted is None
    assert "weighted" not in maps.maps()


def test_closed_loop_maps_weighted_is_lft(paper_plant):
    w = sb.Weights.paper()
    K = -2e5 * np.eye(4)
    maps = sb.closed_loop_maps(paper_plant, K, weights=w)
    direct = sb.lft(sb.generalized_plant(paper_plant, w), K)
    omega = [2e3]
    assert np.allclose(freq(maps.weighted, omega), freq(direct, omega))


def test_for_plant_follows_its_rules_on_the_paper_beam(paper_plant):
    fe = sb.Beam.paper().assemble()
    w = sb.Weights.for_plant(paper_plant)
    assert (w.W_d.size, w.W_u.size, w.W_n.size, w.W_y.size) == (8, 4, 4, 1)
    np.testing.assert_array_equal(w.performance, paper_plant.tip_map)
    hz = fe.natural_frequencies()
    corner = {name: getattr(w, name).corner[0] / (2 * np.pi) for name in ("W_d", "W_u", "W_n", "W_y")}
    # The patches reach modes 1 and 2 at the free end (the second's peak gain is ~15 % of the
    # first's, the third's ~5 %): band 1.25 f2, loads in band to twice the next mode.
    assert corner["W_y"] == pytest.approx(1.25 * hz[1], rel=1e-6)
    assert corner["W_d"] == pytest.approx(2 * hz[2], rel=1e-6)
    assert corner["W_u"] == pytest.approx(1.5 * corner["W_d"]) and corner["W_n"] == pytest.approx(
        2.5 * corner["W_d"]
    )
    # Unit loads: 1 N forces, moments of the node spacing / 12; the static responses to them
    # computed independently by the FE solve.
    scale = np.where(np.arange(8) % 2 == 0, 1.0, 0.075 / 12)
    np.testing.assert_allclose(w.W_d.low, scale, rtol=1e-12)
    static = fe.solve_stiffness(np.diag(scale))  # column j: the DOFs under unit load j
    tip = np.linalg.norm(static[fe.displacement_dofs[-1]])
    np.testing.assert_allclose(w.W_y.low, 1 / (0.1 * tip), rtol=1e-8)
    noise = sb.Noise.paper()
    levels = np.linalg.norm(static[fe.displacement_dofs], axis=1)
    np.testing.assert_allclose(w.W_n.low, noise.absolute + noise.relative * levels, rtol=1e-8)
    np.testing.assert_allclose(w.W_u.low, 1 / 500)
    # γ ≈ 1 asks for the quasi-static free-end response to drop to `target` of its open-loop level.
    assert w.W_y.response([0.0])[0, 0].real * tip == pytest.approx(10.0, rel=1e-8)
    P = sb.generalized_plant(paper_plant, w)
    assert (P.nz, P.nw, P.ny, P.nu) == (5, 12, 4, 4)


def test_for_plant_options(paper_plant):
    base = sb.Weights.for_plant(paper_plant)
    halved = sb.Weights.for_plant(paper_plant, target=0.05, v_max=250.0, band=300.0)
    np.testing.assert_allclose(halved.W_y.low, 2 * base.W_y.low)
    np.testing.assert_allclose(halved.W_u.low, 2 * base.W_u.low)
    assert halved.W_y.corner[0] == pytest.approx(2 * np.pi * 300.0)
    every = sb.Weights.for_plant(
        paper_plant, performance="displacement", noise=sb.Noise(relative=0, absolute=1e-6)
    )
    assert every.W_y.size == 4 and np.all(every.W_y.low[:-1] > every.W_y.low[-1])
    np.testing.assert_allclose(every.W_n.low, 1e-6)
    custom = sb.Weights.for_plant(paper_plant, performance=paper_plant.displacement_map[[1, 3]])
    assert custom.W_y.size == 2
    assert sb.generalized_plant(paper_plant, custom).nz == 4 + 2  # the weights carry their J


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"v_max": 0.0}, "^v_max"),
        ({"target": -0.1}, "^target"),
        ({"band": 0.0}, "^band"),
        ({"noise": sb.Noise(relative=0.0, absolute=0.0)}, "^noise: needs a nonzero"),
        ({"noise": 1e-6}, "^noise: expected a Noise"),
        ({"performance": "free end"}, "^performance"),
        ({"performance": np.eye(3)}, "^performance"),
    ],
)
def test_for_plant_bad_input(paper_plant, kwargs, match):
    with pytest.raises(sb.InputError, match=match):
        sb.Weights.for_plant(paper_plant, **kwargs)


def test_for_plant_refuses_rigid_body_modes():
    fe = sb.Beam(n_elements=6, patches=(1, 4), boundary="free-free").assemble()
    with pytest.raises(sb.InputError, match="^plant: has poles on or right of the imaginary axis"):
        sb.Weights.for_plant(fe.plant(n_modes=5))
    elastic = fe.plant(n_modes=4, rigid_modes=False)
    w = sb.Weights.for_plant(elastic)
    assert w.W_d.size == fe.n_dof and w.W_y.size == 1


def test_matched_weight_keeps_the_shape_below_the_nyquist_frequency():
    """Pole e^{-ωT}, zero e^{-ℓωT/h}, DC gain ℓ; on the unit circle it follows the continuous
    element within 5 % up to fs/5, where the zero-order hold of the same element is off by
    more than ×2 (the paper's W_u and W_n at 5 kHz)."""
    two_pi, dt = 2 * np.pi, 2e-4
    w = sb.DiagonalWeight(low=[1 / 500, 5e-7], high=[20 / 500, 5e-6], corner=[two_pi * 3000, two_pi * 5000])
    A, B, C, D = w.matched(dt)
    a, b, c, d = (np.diag(M) for M in (A, B, C, D))
    np.testing.assert_allclose(a, np.exp(-w.corner * dt), rtol=1e-14)

    def response(z, a=a, b=b, c=c, d=d):
        return c * b / (z - a) + d

    np.testing.assert_allclose(response(1.0), w.low, rtol=1e-12)
    assert np.all(np.abs(response(np.exp(-w.low * w.corner * dt / w.high))) <= 1e-12 * w.low)
    held = control.sample_system(control.ss(*w.matrices), dt, method="zoh")
    for f in (100.0, 500.0, 1000.0):
        z = np.exp(1j * two_pi * f * dt)
        continuous = np.abs(w.response([two_pi * f])[0])
        np.testing.assert_allclose(np.abs(response(z)), continuous, rtol=0.05)
        zoh = np.abs(np.diag(held.C @ np.linalg.solve(z * np.eye(2) - held.A, held.B) + held.D))
        if f >= 500.0:
            assert np.all(zoh > 2 * continuous), (f, zoh, continuous)
    with pytest.raises(sb.InputError, match="^dt"):
        w.matched(0.0)


def test_beam_blocks_reads_the_beam_back_and_refuses_other_layouts(paper_plant):
    from smartbeam_rs.weights import beam_blocks

    P = sb.generalized_plant(paper_plant, sb.Weights.paper())
    A, B, G, C, J = beam_blocks(P)
    p = paper_plant
    for ours, theirs in ((A, p.A), (B, p.B), (G, p.G), (C, p.C), (J, p.displacement_map)):
        np.testing.assert_allclose(ours, theirs, rtol=1e-14, atol=0)
    tampered = sb.GeneralizedPlant.from_matrices(
        P.A + np.diag(np.r_[np.zeros(p.n_states), np.full(P.n_states - p.n_states, 1.0)]),
        P.B1, P.B2, P.C1, P.C2, P.D11, P.D12, P.D21, P.D22, weights=P.weights,
    )  # fmt: skip
    with pytest.raises(sb.InputError, match="^P: its A is not"):
        beam_blocks(tampered)
    bare = sb.GeneralizedPlant.from_matrices(P.A, P.B1, P.B2, P.C1, P.C2, P.D11, P.D12, P.D21, P.D22)
    with pytest.raises(sb.InputError, match="^P: carries no Weights"):
        beam_blocks(bare)
