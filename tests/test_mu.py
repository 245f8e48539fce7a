"""Bounds of the structured singular value (smartbeam_rs.mu) against closed forms and brute force."""

from __future__ import annotations

import numpy as np
import pytest

from smartbeam_rs.controller import Controller
from smartbeam_rs.errors import InputError
from smartbeam_rs.mu import (
    BlockStructure,
    mu,
    mu_lower_bound,
    mu_sweep,
    mu_upper_bound,
)
from smartbeam_rs.reference.mu import lmi_upper_bound, real_mu_brute_force
from smartbeam_rs.uncertain_lft import relative_mdk_model


def _complex(rng, rows, cols=None):
    cols = rows if cols is None else cols
    return rng.standard_normal((rows, cols)) + 1j * rng.standard_normal((rows, cols))


def _singular(M, Delta) -> float:
    """σ_min(I − MΔ) relative to its scale."""
    return np.linalg.svd(np.eye(M.shape[0]) - M @ Delta, compute_uv=False)[-1] / (
        1 + np.linalg.norm(M, 2) * np.linalg.norm(Delta, 2)
    )


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_full_block_is_the_largest_singular_value(seed):
    M = _complex(np.random.default_rng(seed), 4)
    sigma = np.linalg.norm(M, 2)
    bounds = mu(M, [("full", 4)])
    assert bounds.upper.value == pytest.approx(sigma, rel=1e-12)
    assert bounds.lower.value == pytest.approx(sigma, rel=1e-10)
    assert np.linalg.norm(bounds.lower.delta, 2) == pytest.approx(1 / bounds.lower.value, rel=1e-10)
    assert _singular(M, bounds.lower.delta) < 1e-10


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_repeated_complex_scalar_is_the_spectral_radius(seed):
    M = _complex(np.random.default_rng(seed), 4)
    rho = max(abs(np.linalg.eigvals(M)))
    bounds = mu(M, [("complex", 4)])
    assert bounds.lower.value == pytest.approx(rho, rel=1e-9)
    assert rho <= bounds.upper.value * (1 + 1e-12)
    assert bounds.upper.value == pytest.approx(rho, rel=1e-4)
    Delta = bounds.lower.delta
    assert np.allclose(Delta, Delta[0, 0] * np.eye(4))  # a repeated scalar
    assert _singular(M, Delta) < 1e-10


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_three_complex_scalars_the_d_bound_is_exact(seed):
    # For at most three full (here 1×1) complex blocks inf_D σ̄(DMD⁻¹) = μ (Doyle 1982).
    M = _complex(np.random.default_rng(seed), 3)
    bounds = mu(M, [("complex", 1)] * 3)
    assert bounds.gap < 1e-4
    assert bounds.upper.residual(M, [("complex", 1)] * 3) < 1e-10


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_rank_one_real_mu_has_the_closed_form(seed):
    rng = np.random.default_rng(seed)
    a, b = rng.standard_normal(4), rng.standard_normal(4)
    exact = float(np.sum(np.abs(a * b)))  # Chen, Fan & Nett (1994)
    bounds = mu(np.outer(a, b), BlockStructure.real([1, 1, 1, 1]))
    assert bounds.lower.value == pytest.approx(exact, rel=1e-9)
    assert bounds.upper.value == pytest.approx(exact, rel=1e-6)
    Delta = bounds.lower.delta
    assert np.all(np.isreal(Delta)) and np.allclose(Delta, np.diag(np.diag(Delta)))
    assert _singular(np.outer(a, b), Delta) < 1e-10


@pytest.mark.parametrize("seed", range(6))
def test_real_mu_of_real_matrices_against_brute_force(seed):
    rng = np.random.default_rng(seed)
    k = 2 + seed % 2
    M = rng.standard_normal((k, k))
    brute = real_mu_brute_force(M, n_grid=201 if k == 2 else 61)
    bounds = mu(M, [("real", 1)] * k)
    # the grid maximum is at most μ; it converges from below
    assert bounds.lower.value <= brute * (1 + 2e-3)
    assert brute <= bounds.upper.value * (1 + 1e-9)
    assert bounds.lower.value >= brute * (1 - 1e-2)
    assert _singular(M, bounds.lower.delta) < 1e-10


@pytest.mark.parametrize("seed", range(8))
def test_real_mu_of_complex_matrices_against_brute_force(seed):
    rng = np.random.default_rng(100 + seed)
    k = 2 + seed % 2
    M = _complex(rng, k)
    brute = real_mu_brute_force(M, n_grid=161 if k == 2 else 41)
    bounds = mu(M, [("real", 1)] * k, starts=6)
    # exact crossings on the grid lines, maxima between them missed: a finer grid only rises
    assert bounds.lower.value <= brute * (1 + (1e-6 if k == 2 else 1e-3)) + 1e-12
    assert brute <= bounds.upper.value * (1 + 1e-9) + 1e-12
    if brute > 0:
        assert bounds.lower.value > 0.5 * brute
        assert np.all(np.isreal(bounds.lower.delta))
        assert _singular(M, bounds.lower.delta) < 1e-10


def test_mixed_structure_with_a_rectangular_full_block():
    rng = np.random.default_rng(7)
    S = BlockStructure([("real", 2), ("complex", 1), ("full", 2, 1)])
    assert S.shape == (5, 4)
    M = _complex(rng, 4, 5)
    bounds = mu(M, S)
    assert 0 < bounds.lower.value <= bounds.upper.value * (1 + 1e-12)
    Delta = bounds.lower.delta
    assert Delta.shape == (5, 4)
    assert np.allclose(Delta[:2, :2], Delta[0, 0].real * np.eye(2)) and abs(Delta[0, 0].imag) < 1e-14
    assert np.linalg.norm(Delta, 2) == pytest.approx(1 / bounds.lower.value, rel=1e-9)
    assert _singular(M, Delta) < 1e-10
    assert bounds.upper.residual(M, S) < 1e-10
    assert bounds.gap < 0.15


@pytest.mark.parametrize("seed", [0, 1])
def test_bounds_are_invariant_under_the_commuting_scalings(seed):
    rng = np.random.default_rng(seed)
    S = BlockStructure([("real", 2), ("complex", 1), ("full", 2)])
    M = _complex(rng, 5)
    # T commutes with Δ: any invertible 2×2 on the repeated real block, a scalar on the others
    T = np.eye(5, dtype=complex)
    T[:2, :2] = rng.standard_normal((2, 2)) + 2 * np.eye(2)
    T[2, 2] = 3.0
    T[3:, 3:] *= 0.2
    scaled = T @ M @ np.linalg.inv(T)
    a, b = mu(M, S), mu(scaled, S)
    assert b.upper.value == pytest.approx(a.upper.value, rel=1e-3)
    # the lower bounds are local maxima (reached from different starts), yet both bound the same μ
    assert max(a.lower.value, b.lower.value) <= min(a.upper.value, b.upper.value) * (1 + 1e-9)
    # and each perturbation destabilises the other matrix once mapped: T⁻¹ΔT = Δ for commuting T
    assert _singular(scaled, b.lower.delta) < 1e-10
    assert _singular(M, np.linalg.inv(T) @ b.lower.delta @ T) < 1e-9
    assert mu(2.5 * M, S).upper.value == pytest.approx(2.5 * a.upper.value, rel=1e-3)


def test_upper_bound_certificate_is_checked_and_the_target_stops_early():
    rng = np.random.default_rng(3)
    S = BlockStructure([("real", 3), ("real", 2)])
    M = _complex(rng, 5)
    full = mu_upper_bound(M, S)
    assert full.residual(M, S) < 1e-10
    eig_D = np.linalg.eigvalsh(full.D)
    assert eig_D.min() > 0
    assert np.allclose(full.D[:3, 3:], 0) and np.allclose(full.G[:3, 3:], 0)
    early = mu_upper_bound(M, S, target=2 * full.value)
    assert early.reason == "target" and early.iterations < full.iterations
    assert early.value <= 2 * full.value
    warm = mu_upper_bound(M * 1.01, S, start=full)
    assert warm.iterations < full.iterations


def test_upper_bound_reaches_the_lmi_optimum_of_a_conic_solver():
    pytest.importorskip("clarabel", reason="clarabel (the LMI reference, 'test' extra) is not installed")
    rng = np.random.default_rng(11)
    for structure in ([("real", 2), ("complex", 1), ("full", 1)], [("real", 1), ("real", 1), ("complex", 2)]):
        M = _complex(rng, 4)
        reference = lmi_upper_bound(M, structure)
        ours = mu_upper_bound(M, structure).value
        assert ours <= reference * (1 + 1e-3)


def test_regularisation_flags_real_mus_discontinuity():
    # one real parameter, complex M: det(1 − mδ) ≠ 0 for every real δ, so μ = 0 —
    # while a complex part of relative size ε gives a positive value
    # while a complex part of relative size ε = 1e-3 needs |γ| = 0.01/ε: μ_ε ≈ 0.1
    M = np.array([[1.0 + 1e-2j]])
    bounds = mu(M, [("real", 1)])
    assert bounds.lower.value == 0 and bounds.lower.delta is None
    assert bounds.upper.value < 0.02  # the LMI infimum is 0 (approached as G → ∞)
    assert bounds.discontinuous and "discontinuous" in bounds.note
    assert 0.01 < bounds.regularized_lower <= 0.1 * (1 + 1e-9)
    real = mu(np.array([[1.0]]), [("real", 1)])
    assert real.lower.value == pytest.approx(1.0) and not real.discontinuous


def test_lower_bound_is_reproducible_per_seed():
    M = _complex(np.random.default_rng(5), 4)
    S = [("real", 1)] * 4
    a, b = mu_lower_bound(M, S, seed=3), mu_lower_bound(M, S, seed=3)
    assert a.value == b.value


@pytest.mark.parametrize(
    ("blocks", "match"),
    [
        ([], "blocks: at least one"),
        ([("weird", 2)], "kind must be one of"),
        ([("real", 0)], "rows: must be >= 1"),
        ([("real", 2, 3)], "a real scalar block is square"),
        (["real"], "expected"),
    ],
)
def test_bad_structures_are_rejected(blocks, match):
    with pytest.raises(InputError, match=match):
        BlockStructure(blocks)


def test_bad_matrices_are_rejected():
    with pytest.raises(InputError, match=r"^M: the structure .* needs M of shape \(2, 2\)"):
        mu(np.eye(3), [("real", 2)])
    with pytest.raises(InputError, match="^M: contains NaN"):
        mu_upper_bound([[np.nan]], [("real", 1)])
    with pytest.raises(InputError, match="^max_iterations"):
        mu_upper_bound(np.eye(1), [("real", 1)], max_iterations=-1)
    with pytest.raises(InputError, match="^regularization"):
        mu(np.eye(1), [("real", 1)], regularization=-1.0)


# --------------------------------------------------------------------------------------------
# Frequency sweeps and stability margins
# --------------------------------------------------------------------------------------------


def _two_mass_loop(gain: float):
    """Two masses, actuator on the first, lead–lag feedback of the second's displacement,
    ±60 % on the mass and the stiffness matrices (the M0(1 + mδ), K0(1 + kδ) form)."""
    M0 = np.diag([1.0, 0.5])
    K0 = np.array([[3.0, -1.0], [-1.0, 1.0]])
    D0 = 0.05 * K0 + 0.02 * M0
    model = relative_mdk_model(M0, D0, K0, [[1.0], [0.0]], [[0.0, 1.0]], m=0.6, d=0.0, k=0.6)
    a, b = 0.5, 5.0
    K = Controller([[-b]], [[1.0]], [[-gain * (a - b)]], [[-gain]])
    return model.lft().close(K, control=[0], measured=[0])


def _grid_margin(loop, extent=2.0, n=161) -> float:
    """Smallest ‖δ‖∞ on a dense grid of the (δ_M, δ_K) box where the closed loop is unstable
    (or not well posed), scanning the grid points by increasing size."""
    values = np.linspace(-extent, extent, n)
    dm, dk = np.meshgrid(values, values)
    points = np.column_stack([dm.ravel(), dk.ravel()])
    sizes = np.abs(points).max(axis=1)
    for index in np.argsort(sizes, kind="stable"):
        try:
            A = loop.evaluate(points[index])[0]
        except InputError:
            return float(sizes[index])
        if np.linalg.eigvals(A).real.max() >= 0:
            return float(sizes[index])
    return np.inf


@pytest.mark.parametrize("gain", [0.3, 1.0])
def test_stability_margin_brackets_a_dense_grid_of_closed_loop_eigenvalues(gain):
    loop = _two_mass_loop(gain)
    A, B, C, D = loop.delta_loop()
    sweep = mu_sweep((A, B, C, D), loop.structure, n_points=60)
    grid = _grid_margin(loop)
    step = 4.0 / 160
    assert sweep.margin_lower <= grid
    assert grid <= sweep.margin_upper + step
    gap = (sweep.margin_upper - sweep.margin_lower) / sweep.margin_lower
    assert gap < 0.01, f"margin [{sweep.margin_lower:.5f}, {sweep.margin_upper:.5f}], grid {grid:.5f}"
    # the destabilising perturbation puts a closed-loop pole on the imaginary axis at ω*
    w = sweep.destabilizing_frequency
    assert abs(sweep.destabilizing_pole - 1j * w) < 1e-8 * (1 + w)
    Delta = sweep.destabilizing
    assert np.allclose(Delta, np.diag(np.diag(Delta).real))
    assert np.linalg.norm(Delta, 2) == pytest.approx(sweep.margin_upper, rel=1e-9)
    M = C @ np.linalg.solve(1j * w * np.eye(A.shape[0]) - A, B) + D
    assert _singular(M, Delta) < 1e-9
    assert np.all(np.diff(sweep.omega) > 0) and sweep.omega[0] == 0
    assert sweep.peak == pytest.approx(sweep.upper.max())


def test_sweep_finds_the_isolated_frequency_of_a_single_real_parameter():
    # m ẍ + c ẋ + k(1 + 0.5 δ) x = u, u = −g ẋ: one real block, μ(M(jω)) is nonzero only where
    # M(jω) is real (ω = 0 here); the frequency-free polish and the ω = 0 point find it.
    A = np.array([[0.0, 1.0], [-4.0, -0.4]])
    B = np.array([[0.0], [-1.0]])
    C = np.array([[2.0, 0.0]])
    sweep = mu_sweep((A, B, C, [[0.0]]), [("real", 1)], n_points=40)
    assert sweep.lower_peak == pytest.approx(0.5, rel=1e-9)  # k(1 + 0.5δ) = 0 at δ = −2
    assert sweep.peak == pytest.approx(0.5, rel=1e-6)
    assert sweep.destabilizing_frequency == pytest.approx(0.0, abs=1e-9)


def test_sweep_rejects_unstable_loops_and_mismatched_structures():
    with pytest.raises(InputError, match="^sys: the nominal loop must be stable"):
        mu_sweep(([[1.0]], [[1.0]], [[1.0]], [[0.0]]), [("real", 1)])
    with pytest.raises(InputError, match="^M: the structure"):
        mu_sweep(([[-1.0]], [[1.0]], [[1.0]], [[0.0]]), [("real", 2)])
