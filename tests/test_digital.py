"""Digital implementation: the sampled generalized plant, the sampled-data loop's stability,
the sample-rate study and the discrete fixed-order synthesis (Cayley route)."""

from __future__ import annotations

import control
import numpy as np
import pytest

import smartbeam_rs as sb
from smartbeam_rs.digital import (
    cayley_plant,
    controller_from_cayley,
    discrete_closed_loop,
    sampled_generalized_plant,
    sampled_loop_matrix,
    spectral_radius,
)


def random_plant(seed, n=5, nw=2, nz=2, nu=1, ny=1):
    """A stable random generalized plant (D22 = 0)."""
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((n, n))
    A -= (np.max(np.linalg.eigvals(A).real) + 0.5) * np.eye(n)
    r = rng.standard_normal
    return sb.GeneralizedPlant.from_matrices(
        A, r((n, nw)), r((n, nu)), r((nz, n)), r((ny, n)), 0.1 * r((nz, nw)), r((nz, nu)), r((ny, nw))
    )


def frequency_response(A, B, C, D, z):
    return C @ np.linalg.solve(z * np.eye(A.shape[0]) - A, B) + D


@pytest.fixture(scope="module")
def paper():
    fe = sb.Beam.paper().assemble()
    plant = fe.plant()
    return fe, plant, sb.hinfsyn(sb.generalized_plant(plant)).controller


def test_sampled_plant_is_the_zoh_and_the_delay_is_z_to_the_minus_delta():
    P = random_plant(1)
    dt = 0.05
    B, C = np.hstack([P.B1, P.B2]), np.vstack([P.C1, P.C2])
    D = np.block([[P.D11, P.D12], [P.D21, P.D22]])
    reference = control.sample_system(control.ss(P.A, B, C, D), dt, method="zoh")
    P0 = sampled_generalized_plant(P, dt, delay=0)
    np.testing.assert_allclose(P0.A, reference.A, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(np.hstack([P0.B1, P0.B2]), reference.B, rtol=1e-12, atol=1e-14)
    P2 = sampled_generalized_plant(P, dt, delay=2)
    assert P2.A.shape == (P.n_states + 2, P.n_states + 2)
    channels = (((P2.C1, P2.D12), (P0.C1, P0.D12)), ((P2.C2, P2.D22), (P0.C2, P0.D22)))
    for z in np.exp(1j * np.array([0.1, 1.0, 2.5])):
        for (C_delayed, D_delayed), (C_now, D_now) in channels:
            delayed = frequency_response(P2.A, P2.B2, C_delayed, D_delayed, z)
            now = frequency_response(P0.A, P0.B2, C_now, D_now, z)
            np.testing.assert_allclose(delayed, now / z**2, rtol=1e-10)
        # the disturbance channels are not delayed
        w_delayed = frequency_response(P2.A, P2.B1, P2.C1, P2.D11, z)
        np.testing.assert_allclose(w_delayed, frequency_response(P0.A, P0.B1, P0.C1, P0.D11, z), rtol=1e-10)


def test_spectral_radius_reproduces_the_issue_table_and_the_simulation(paper):
    """The issue's measurements of the full-order design: tustin with a one-sample delay
    (1.114, 1.001, 0.9998, 0.9994 at 5, 10, 20, 50 kHz); and the unstable 5 kHz loop does
    grow in the sampled-data simulation while the 50 kHz loop decays."""
    fe, plant, full = paper
    quoted = {5e3: 1.114, 1e4: 1.001, 2e4: 0.9998, 5e4: 0.9994}
    for fs, rho in quoted.items():
        got = spectral_radius(sampled_loop_matrix(plant, sb.discretize(full, fs, "tustin"), delay=1))
        assert got == pytest.approx(rho, abs=6e-4 if rho > 1.01 else 6e-5), fs
    load = sb.loads.impulse(fe, impulse=1e-3, duration=0.05)
    for fs, grows in ((5e3, True), (5e4, False)):
        res = sb.simulate(plant, sb.discretize(full, fs, "tustin"), load, t_final=0.05, dt=1 / fs, v_max=None)
        head, tail = (np.abs(res.displacement[: len(res.t) // 5, -1]).max(),
                      np.abs(res.displacement[-len(res.t) // 5 :, -1]).max())  # fmt: skip
        assert (tail > 10 * head) if grows else (tail < head), (fs, head, tail)


def test_cayley_route_preserves_the_norm_and_the_stability():
    rng = np.random.default_rng(4)
    dt = 1e-3
    Pd = sampled_generalized_plant(random_plant(2, n=6), dt, delay=1)
    Pc = cayley_plant(Pd)
    for trial in range(4):
        k = 2
        Kc = sb.Controller(-np.eye(k) * (0.5 + trial) + 0.3 * rng.standard_normal((k, k)),
                           rng.standard_normal((k, 1)), rng.standard_normal((1, k)),
                           0.3 * rng.standard_normal((1, 1)))  # fmt: skip
        Kd = controller_from_cayley(Kc, dt)
        assert Kd.dt == dt and Kd.order == k
        continuous = sb.lft_matrices(Pc, Kc)
        discrete = discrete_closed_loop(Pd, Kd)
        stable_c = np.max(np.linalg.eigvals(continuous[0]).real) < 0
        assert stable_c == (spectral_radius(discrete[0]) < 1)
        if stable_c:
            nc, nd = sb.hinf_norm(continuous).value, sb.hinf_norm(discrete, dt=dt).value
            assert nd == pytest.approx(nc, rel=1e-8), trial


def test_sample_rate_study_flags_and_tabulates(paper, tmp_path):
    fe, plant, full = paper
    load = sb.loads.impulse(fe, impulse=1e-3, duration=0.05)
    with pytest.warns(UserWarning) as record:
        study = sb.sample_rate_study(plant, full, rates=(5e3, 5e4), load=load)
    flags = [str(w.message) for w in record]
    assert any("above the Nyquist frequency of 5000 Hz" in f and "-3.42e+08" in f for f in flags), flags
    assert study.warnings == tuple(flags)
    assert isinstance(study, sb.SampleRateStudy)
    np.testing.assert_array_equal(study.stable, [False, True])
    assert study.spectral_radius[0] == pytest.approx(1.114, abs=6e-4)
    assert np.isinf(study.norm[0]) and np.isnan(study.reduction[0])
    assert np.isfinite(study.norm[1]) and study.reduction[1] > 30 and 0 < study.max_voltage[1] <= 500
    table = study.to_markdown()
    assert table.count("\n| ") == 4 and "| 50 | yes |" in table and "| 5 | no |" in table
    assert study.figure(tmp_path / "rates.png").stat().st_size > 1000


def test_discrete_hifoo_certifies_and_improves_on_a_sampled_continuous_design():
    """On a small plant sampled slowly with a delay: the discrete design (started from the
    tustin sampling of the continuous one) is certified by the discrete norm, stable, and
    no worse than that sampled continuous design."""
    P = random_plant(3, n=4)
    dt = 0.2
    continuous = sb.hifoo(P, order=1, seed=0, starts=1).controller
    sampled = sb.discretize(continuous, 1 / dt, "tustin")
    Pd = sampled_generalized_plant(P, dt, delay=1)
    before = discrete_closed_loop(Pd, sampled)
    before_norm = sb.hinf_norm(before, dt=dt).value if spectral_radius(before[0]) < 1 else np.inf
    design = sb.hifoo(P, order=1, dt=dt, delay=1, seed=0, starts=1, init=sampled)
    Kd = design.controller
    assert Kd.dt == dt and Kd.order == 1
    closed = discrete_closed_loop(Pd, Kd)
    assert spectral_radius(closed[0]) < 1
    recomputed = sb.hinf_norm(closed, dt=dt).value
    assert recomputed == pytest.approx(design.closed_loop_norm, rel=1e-10)
    assert recomputed <= design.gamma * (1 + 1e-3)
    assert recomputed <= before_norm * (1 + 1e-6)
    assert design.info["discrete"]["delay"] == 1
    with pytest.raises(sb.InputError, match="^init"):
        sb.hifoo(P, order=1, dt=dt, init=continuous)


def test_matched_sampling_holds_the_beam_and_matches_the_weights(paper):
    """The default sampling of a weighted beam: the beam by its exact ZOH, each weight by
    pole–zero matching — u → u_w is the matched W_u, u → y the beam's ZOH, all of it one
    sample late; at 10 Hz the whole plant is the continuous one to 0.5 %. The ZOH of the
    whole plant is what ``weight_method="zoh"`` gives, and a plant without weights is
    sampled whole either way."""
    fe, plant, _ = paper
    W = sb.Weights.paper()
    P = sb.generalized_plant(plant, W)
    dt = 2e-4
    Pd = sampled_generalized_plant(P, dt, delay=1)
    beam = control.sample_system(control.ss(plant.A, plant.B, plant.C, 0), dt, method="zoh")
    (au, bu, cu, du) = (np.diag(M) for M in W.W_u.matched(dt))
    for f in (10.0, 300.0, 2000.0):
        z = np.exp(2j * np.pi * f * dt)
        u_to_uw = frequency_response(Pd.A, Pd.B2, Pd.C1[: plant.nu], Pd.D12[: plant.nu], z)
        np.testing.assert_allclose(u_to_uw, np.diag(cu * bu / (z - au) + du) / z, rtol=1e-9, atol=1e-14)
        u_to_y = frequency_response(Pd.A, Pd.B2, Pd.C2, Pd.D22, z)
        expected = frequency_response(beam.A, beam.B, beam.C, beam.D, z) / z
        np.testing.assert_allclose(u_to_y, expected, rtol=1e-7, atol=1e-9 * np.abs(expected).max())
    z, s = np.exp(2j * np.pi * 10.0 * dt), 2j * np.pi * 10.0
    B, C = np.hstack([P.B1, P.B2]), np.vstack([P.C1, P.C2])
    D = np.block([[P.D11, P.D12], [P.D21, P.D22]])
    Bd, Cd = np.hstack([Pd.B1, Pd.B2]), np.vstack([Pd.C1, Pd.C2])
    Dd = np.block([[Pd.D11, Pd.D12], [Pd.D21, Pd.D22]])
    sampled, continuous = frequency_response(Pd.A, Bd, Cd, Dd, z), frequency_response(P.A, B, C, D, s)
    assert np.abs(sampled - continuous).max() <= 5e-3 * np.abs(continuous).max()
    held = sampled_generalized_plant(P, dt, delay=1, weight_method="zoh")
    whole = control.sample_system(control.ss(P.A, B, C, D), dt, method="zoh")
    # the same exponential by two routes (our Rust discretize and python-control's scipy): to
    # rounding, which moves with the BLAS (1.3e-12 relative on one entry of 1296 here)
    np.testing.assert_allclose(held.A[: P.n_states, : P.n_states], whole.A, rtol=1e-11, atol=1e-14)
    bare = random_plant(5)
    for method in ("matched", "zoh"):
        np.testing.assert_array_equal(sampled_generalized_plant(bare, dt, 1, method).A,
                                      sampled_generalized_plant(bare, dt, 1, "zoh").A)  # fmt: skip
    with pytest.raises(sb.InputError, match="^weight_method"):
        sampled_generalized_plant(P, dt, weight_method="tustin")
