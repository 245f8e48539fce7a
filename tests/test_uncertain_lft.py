"""Parametric uncertainty as an exact upper LFT (smartbeam_rs.uncertain_lft)."""

from __future__ import annotations

import numpy as np
import pytest

from smartbeam_rs.controller import Controller
from smartbeam_rs.errors import InputError
from smartbeam_rs.plant import GeneralizedPlant, lft_matrices
from smartbeam_rs.uncertain_lft import (
    AffineTerm,
    UncertainModel,
    relative_mdk_model,
    second_order_model,
)


def _chain(ndof: int, rng):
    """A spring–mass chain: M0 diagonal, K0 tridiagonal, Rayleigh damping."""
    m = 1.0 + rng.random(ndof)
    k = 100.0 * (1.0 + rng.random(ndof))
    K0 = np.zeros((ndof, ndof))
    for i in range(ndof):
        K0[i, i] += k[i]
        if i + 1 < ndof:
            K0[i, i] += k[i + 1]
            K0[i, i + 1] = K0[i + 1, i] = -k[i + 1]
    M0 = np.diag(m)
    return M0, 0.01 * K0 + 0.1 * M0, K0


def _close(a, b, rel=1e-12):
    scale = max(1.0, np.abs(a).max())
    return np.abs(a - b).max() <= rel * scale


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_affine_model_lft_is_exact_in_the_box(seed):
    rng = np.random.default_rng(seed)
    n, m, p = 5, 2, 3
    low_rank = lambda r, a, b: rng.standard_normal((a, r)) @ rng.standard_normal((r, b))  # noqa: E731
    terms = [
        AffineTerm("a", A=low_rank(1, n, n)),
        AffineTerm("b", A=low_rank(2, n, n), B=low_rank(1, n, m), C=low_rank(1, p, n)),
        AffineTerm("c", D=low_rank(1, p, m), E=0.1 * low_rank(1, n, n)),
    ]
    E0 = np.eye(n) + 0.1 * rng.standard_normal((n, n))
    model = UncertainModel(
        rng.standard_normal((n, n)), rng.standard_normal((n, m)), rng.standard_normal((p, n)),
        rng.standard_normal((p, m)), terms, E=E0,
    )  # fmt: skip
    lft = model.lft()
    assert lft.n_inputs == m and lft.n_outputs == p
    assert lft.names == ("a", "b", "c")
    for _ in range(20):
        delta = rng.uniform(-1, 1, 3)
        for direct, pulled in zip(model.evaluate(delta), lft.evaluate(delta), strict=True):
            assert _close(direct, pulled)


def test_block_sizes_are_the_ranks_of_each_parameters_contribution():
    rng = np.random.default_rng(4)
    M0, D0, K0 = _chain(4, rng)
    F, Cq = np.eye(4)[:, [0]], np.eye(4)[[3]]
    lft = relative_mdk_model(M0, D0, K0, F, Cq, m=0.2, d=0.5, k=0.25).lft()
    assert lft.sizes == (4, 4, 4)  # repeated blocks of size n_dof
    assert lft.names == ("mass", "damping", "stiffness")
    assert lft.structure.shape == (12, 12)
    # a stiffness change on one spring only is rank one
    spring = np.zeros((4, 4))
    spring[2:, 2:] = [[1.0, -1.0], [-1.0, 1.0]]
    one = second_order_model(M0, D0, K0, F, Cq, terms={"k3": {"stiffness": 30.0 * spring}}).lft()
    assert one.sizes == (1,)


@pytest.mark.parametrize("seed", [0, 1])
def test_second_order_lft_with_an_uncertain_mass_matrix_is_exact(seed):
    rng = np.random.default_rng(seed)
    M0, D0, K0 = _chain(3, rng)
    F = rng.standard_normal((3, 2))
    Cq, Cv = rng.standard_normal((2, 3)), rng.standard_normal((2, 3))
    model = relative_mdk_model(M0, D0, K0, F, Cq, Cv, m=0.3, d=0.5, k=0.25)
    lft = model.lft()
    for _ in range(20):
        dm, dd, dk = rng.uniform(-1, 1, 3)
        M, D, K = M0 * (1 + 0.3 * dm), D0 * (1 + 0.5 * dd), K0 * (1 + 0.25 * dk)
        A = np.block([[np.zeros((3, 3)), np.eye(3)], [-np.linalg.solve(M, K), -np.linalg.solve(M, D)]])
        B = np.vstack([np.zeros((3, 2)), np.linalg.solve(M, F)])
        C = np.hstack([Cq, Cv])
        got = lft.evaluate([dm, dd, dk])
        for direct, pulled in zip((A, B, C, np.zeros((2, 2))), got, strict=True):
            assert _close(direct, pulled)


def test_closing_a_controller_commutes_with_the_lft():
    rng = np.random.default_rng(9)
    M0, D0, K0 = _chain(3, rng)
    F = np.column_stack([np.eye(3)[:, 0], rng.standard_normal(3)])  # control, disturbance
    Cq = np.vstack([np.eye(3)[2], rng.standard_normal(3)])  # measured, performance
    model = relative_mdk_model(M0, D0, K0, F, Cq, m=0.2, d=0.3, k=0.2)
    K = Controller([[-5.0]], [[1.0]], [[2.0]], [[-0.5]])
    closed = model.lft().close(K, control=[0], measured=[0])
    assert closed.n_inputs == 1 and closed.n_outputs == 1  # the disturbance, the performance output
    for _ in range(10):
        delta = rng.uniform(-1, 1, 3)
        A, B, C, D = model.evaluate(delta)
        P = GeneralizedPlant.from_matrices(A, B[:, [1]], B[:, [0]], C[[1]], C[[0]], D[[1]][:, [1]],
                                           D[[1]][:, [0]], D[[0]][:, [1]], D[[0]][:, [0]])  # fmt: skip
        for direct, pulled in zip(lft_matrices(P, K), closed.evaluate(delta), strict=True):
            assert _close(direct, pulled, rel=1e-10)
    A, Bw, Cz, Dzw = closed.delta_loop()
    assert Bw.shape[1] == Cz.shape[0] == closed.n_delta == 9 and Dzw.shape == (9, 9)


def test_bad_input_names_the_argument():
    M0, D0, K0 = _chain(2, np.random.default_rng(0))
    F, Cq = np.eye(2)[:, [0]], np.eye(2)[[1]]
    with pytest.raises(InputError, match=r"^m: relative half-width must be in \[0, 1\)"):
        relative_mdk_model(M0, D0, K0, F, Cq, m=1.0)
    with pytest.raises(InputError, match="^m, d, k: at least one"):
        relative_mdk_model(M0, D0, K0, F, Cq, m=0, d=0, k=0)
    with pytest.raises(InputError, match=r"^terms\['x'\]: unknown parts \['mass_matrix'\]"):
        second_order_model(M0, D0, K0, F, Cq, terms={"x": {"mass_matrix": M0}})
    with pytest.raises(InputError, match=r"^terms\['x'\]\['stiffness'\]: expected shape"):
        second_order_model(M0, D0, K0, F, Cq, terms={"x": {"stiffness": np.eye(3)}})
    with pytest.raises(InputError, match="^terms: parameter 'z' changes no matrix"):
        second_order_model(M0, D0, K0, F, Cq, terms={"z": {"stiffness": np.zeros((2, 2))}}).lft()
    with pytest.raises(InputError, match="^terms: at least one"):
        UncertainModel(np.eye(2), F, Cq, [[0.0]], [])
    with pytest.raises(InputError, match="^delta: E\\(delta\\) is singular"):
        second_order_model(M0, D0, K0, F, Cq, terms={"m": {"mass": -M0}}).evaluate([1.0])
    lft = relative_mdk_model(M0, D0, K0, F, Cq).lft()
    with pytest.raises(InputError, match="^delta: expected length 3"):
        lft.evaluate([0.0])
    with pytest.raises(InputError, match="^control: expected distinct indices"):
        lft.close(np.zeros((1, 1)), control=[1], measured=[0])
