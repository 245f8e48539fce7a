r"""The closed loops of many beams at once, from the affine parts of one nominal model.

Beams that differ from a nominal beam only in fields the FE matrices are linear in
(:data:`~smartbeam_rs.beam.AFFINE_FIELDS`) and in the modal damping ratio share the nominal
model's parts (:meth:`FEModel.parts`): with the ratios :math:`s_f = p_f / p_f^0`,

.. math::

    M = s_\rho M_{host} + s_{\rho_p} M_{patch}, \qquad K = s_E K_{host} + s_{E_p} K_{patch},
    \qquad F = s_{E_p} s_{d_{31}} F_0,

and :math:`D = \alpha M + \beta K`, or the modal
:math:`D = L V\,\mathrm{diag}(2\zeta\omega_i)\,V^T L^T` with :math:`M = LL^T` and
:math:`L^{-1}KL^{-T} = V\,\mathrm{diag}(\omega_i^2)\,V^T` (stacked Cholesky factors and
symmetric eigensolvers of order ``n_dof``: 8 for the paper beam). In the nodal plant only the
velocity rows :math:`r` of the state equation depend on the sample, so in the weighted
generalized plant :math:`P` (:func:`~smartbeam_rs.generalized_plant`) and in the closed loop
:math:`F_l(P, K)` (:func:`~smartbeam_rs.plant.lft_matrices`, :math:`D_{22} = 0`) only those rows
change:

.. math::

    [A_{cl}]_r = M^{-1}\big([X_A\ \ 0] + F\,[D_K C_2\ \ C_K]\big), \qquad
    [B_{cl}]_r = M^{-1}\big(X_B + F D_K D_{21}\big),

with :math:`X_A = M_0 [P_0.A]_r` (its first blocks replaced by :math:`-K, -D`) and
:math:`X_B = M_0 [P_0.B_1]_r` taken from the nominal plant :math:`P_0`. The norms and the
loops' spectral abscissae (the principal block of plant and controller states of
:math:`A_{cl}`: the weights' states do not feed back) are then taken in Rust, many models per
call (``_core.hinf_norm_batch``; its stability test's rightmost pole is the loop's where it
lies right of the weights' poles, else ``_core.spectral_abscissa_batch`` on the loop block).
The result is that of the
public pipeline (``assemble → plant → generalized_plant → lft → hinf_norm``) on each beam, to
rounding; :meth:`LoopStack.build` returns ``None`` where this form does not apply (a modal
plant, rigid-body modes, sensor outputs whose gains move, a field outside the parts).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse.csgraph

from . import _core
from .beam import Beam, ModalDamping, RayleighDamping
from .errors import NumericalError
from .plant import lft_matrices
from .weights import generalized_plant

#: The fields a stack may vary (besides the modal damping ratio); all in
#: :data:`~smartbeam_rs.beam.AFFINE_FIELDS`.
STACK_FIELDS = ("density", "piezo_density", "youngs_modulus", "piezo_youngs_modulus", "piezo_d31")


@dataclass(frozen=True, eq=False)
class LoopStack:
    """What the closed loops of the samples of one nominal beam share (plain, picklable data)."""

    beam: Beam
    fields: tuple
    M_host: np.ndarray
    M_patch: np.ndarray
    K_host: np.ndarray
    K_patch: np.ndarray
    F: np.ndarray
    X_A: np.ndarray
    X_B: np.ndarray
    feedback_A: np.ndarray  # [D_K C_2, C_K]
    feedback_B: np.ndarray  # D_K D_21
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    loop_states: np.ndarray
    #: Right of this, the closed loop's rightmost pole is the loop's (:meth:`evaluate`).
    loop_pole_bound: float

    @classmethod
    def build(cls, beam: Beam, controller, weights, outputs, n_modes) -> LoopStack | None:
        """The stack of ``beam``'s loop with ``controller``, or ``None`` where it does not apply."""
        if n_modes is not None or not isinstance(beam.damping, (ModalDamping, RayleighDamping)):
            return None
        fe = beam.assemble()
        if not fe.is_dense or fe.rigid_modes.shape[1]:
            return None
        plant = fe.plant(outputs=outputs)
        parts = fe.parts()
        if not parts.stiffness_affine:
            return None
        sensor = plant.output_kind == "sensor"  # S moves with E_p: the outputs would change
        fields = ("density", "piezo_density", "youngs_modulus") if sensor else STACK_FIELDS
        P = generalized_plant(plant, weights)
        if np.any(P.D22) or (controller.nu, controller.ny) != (P.nu, P.ny):
            return None
        nd = fe.n_dof
        rows = slice(nd, 2 * nd)
        M0 = np.asarray(fe.M)
        A, B, C, D = lft_matrices(P, controller)
        n_plant = P.n_states
        loop_states = np.concatenate([np.arange(2 * nd), n_plant + np.arange(controller.order)])
        return cls(
            beam=beam,
            fields=fields,
            M_host=np.asarray(parts.M_host),
            M_patch=np.asarray(parts.M_patch),
            K_host=np.asarray(parts.K_host),
            K_patch=np.asarray(parts.K_patch),
            F=np.asarray(fe.F),
            X_A=M0 @ P.A[rows],
            X_B=M0 @ P.B1[rows],
            feedback_A=np.hstack([controller.D @ P.C2, controller.C]),
            feedback_B=controller.D @ P.D21,
            A=A,
            B=B,
            C=C,
            D=D,
            loop_states=loop_states,
            loop_pole_bound=_loop_pole_bound(A, loop_states, rows),
        )

    def covers(self, beam: Beam) -> bool:
        """Whether ``beam`` differs from the nominal one only in the stack's fields and damping ratio."""
        nominal = self.beam
        if type(beam.damping) is not type(nominal.damping):
            return False
        if isinstance(nominal.damping, RayleighDamping) and beam.damping != nominal.damping:
            return False
        moving = set(self.fields) | {"damping"}
        return all(
            getattr(beam, name) == getattr(nominal, name)
            for name in beam.__dataclass_fields__
            if name not in moving
        )

    def _structure(self, beams) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(M, K, D, F)`` of ``beams`` (mass, stiffness, damping, actuator matrices), stacked."""
        nominal = self.beam
        ratio = {f: np.array([getattr(b, f) for b in beams]) / getattr(nominal, f) for f in STACK_FIELDS}
        M = ratio["density"][:, None, None] * self.M_host
        M = M + ratio["piezo_density"][:, None, None] * self.M_patch
        K = ratio["youngs_modulus"][:, None, None] * self.K_host
        K = K + ratio["piezo_youngs_modulus"][:, None, None] * self.K_patch
        F = (ratio["piezo_youngs_modulus"] * ratio["piezo_d31"])[:, None, None] * self.F
        damping = nominal.damping
        if isinstance(damping, RayleighDamping):
            Dm = damping.alpha * M + damping.beta * K
        else:
            zeta = np.array([b.damping.zeta for b in beams])
            L = np.linalg.cholesky(M)
            half = np.linalg.solve(L, K)
            lam, V = np.linalg.eigh(np.linalg.solve(L, np.swapaxes(half, 1, 2)))
            LV = L @ V
            coefficients = 2.0 * zeta[:, None] * np.sqrt(np.maximum(lam, 0.0))
            Dm = (LV * coefficients[:, None, :]) @ np.swapaxes(LV, 1, 2)
        return M, K, Dm, F

    def plants(self, beams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        r"""The nodal plant matrices ``(A, B, G)`` of ``beams``, stacked along the first axis:
        :math:`A = [0, I; -M^{-1}K, -M^{-1}D]`, :math:`B = [0; M^{-1}F]`, :math:`G = [0; M^{-1}]`
        (``C`` and the node maps are the nominal plant's: they do not move with the fields)."""
        M, K, Dm, F = self._structure(beams)
        n, nd = len(beams), self.M_host.shape[0]
        solved = np.linalg.solve(M, np.concatenate([K, Dm, F, np.broadcast_to(np.eye(nd), M.shape)], axis=2))
        m = F.shape[2]
        A = np.zeros((n, 2 * nd, 2 * nd))
        A[:, :nd, nd:] = np.eye(nd)
        A[:, nd:] = -solved[:, :, : 2 * nd]
        B = np.zeros((n, 2 * nd, m))
        B[:, nd:] = solved[:, :, 2 * nd : 2 * nd + m]
        G = np.zeros((n, 2 * nd, nd))
        G[:, nd:] = solved[:, :, 2 * nd + m :]
        return A, B, G

    def closed_loops(self, beams) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The closed-loop matrices ``(A, B, C, D)`` of ``beams``, stacked along the first axis."""
        M, K, Dm, F = self._structure(beams)
        nd = self.M_host.shape[0]
        n = len(beams)
        X = np.broadcast_to(self.X_A, (n, *self.X_A.shape)).copy()
        X[:, :, :nd] = -K
        X[:, :, nd : 2 * nd] = -Dm
        top = np.concatenate([X, np.zeros((n, nd, self.A.shape[1] - X.shape[2]))], axis=2)
        top = top + F @ self.feedback_A
        bottom = self.X_B + F @ self.feedback_B
        # M⁻¹ once per sample, then one product: the batched solve with 84 right-hand sides
        # costs 3.5× as much on these 8×8 mass matrices.
        solved = np.linalg.inv(M) @ np.concatenate([top, bottom], axis=2)
        A = np.broadcast_to(self.A, (n, *self.A.shape)).copy()
        B = np.broadcast_to(self.B, (n, *self.B.shape)).copy()
        A[:, nd : 2 * nd] = solved[:, :, : self.A.shape[1]]
        B[:, nd : 2 * nd] = solved[:, :, self.A.shape[1] :]
        return A, B, np.broadcast_to(self.C, (n, *self.C.shape)), np.broadcast_to(self.D, (n, *self.D.shape))

    def abscissae(self, beams, threads: int | None = None) -> np.ndarray:
        """The spectral abscissa of each beam's loop (plant and controller states).

        Raises
        ------
        NumericalError
            A sample whose eigenvalues could not be computed (named by its index).
        """
        return self._abscissae(self.closed_loops(beams)[0], threads)

    def _abscissae(self, A: np.ndarray, threads) -> np.ndarray:
        loops = np.ascontiguousarray(A[:, self.loop_states][:, :, self.loop_states])
        alpha, errors = _core.spectral_abscissa_batch(loops, threads=threads)
        _raise_first(errors)
        return alpha

    def evaluate(self, beams, threads: int | None = 1) -> list:
        """The :class:`~smartbeam_rs.robustness.Evaluation` of each beam (no simulations).

        Raises
        ------
        NumericalError
            A sample whose norm or eigenvalues could not be computed (named by its index).
        """
        from .robustness import Evaluation

        A, B, C, D = self.closed_loops(beams)
        # No warm start: the nominal peak frequency is off every sample's peak (the
        # resonances move with the parameters), and polishing from it cost more than the
        # pole frequencies it saved (2000 paper loops: 1.8–2.0 s cold against 2.0 s warm
        # with the order-2 controller, 6.9–7.2 s against 9.8–10.8 s with the full-order one).
        values, peaks, alpha, errors = _core.hinf_norm_batch(
            np.ascontiguousarray(A),
            np.ascontiguousarray(B),
            np.ascontiguousarray(C),
            np.ascontiguousarray(D),
            threads=threads,
        )
        _raise_first(errors)
        # The closed loop's poles are the loop's and the weights' (see _loop_pole_bound): its
        # rightmost one, from the norm's stability test, is the loop's right of the bound;
        # elsewhere the loop's own eigenvalues decide.
        undecided = ~(alpha > self.loop_pole_bound)
        if undecided.any():
            alpha[undecided] = self._abscissae(A[undecided], threads)
        return [
            Evaluation(stable=bool(a < 0), spectral_abscissa=float(a), norm=float(v), peak_frequency=float(w))
            for a, v, w in zip(alpha, values, peaks, strict=True)
        ]


def _loop_pole_bound(A: np.ndarray, loop_states: np.ndarray, moving: slice) -> float:
    r"""A bound right of which the rightmost pole of a sample's closed loop (``A`` with other
    ``moving`` rows, loop rows) is a pole of the loop (the principal block of ``loop_states``).

    The weights' states do not feed back into the loop, so no strongly connected component of
    the graph of ``A``'s nonzeros holds loop and weight states (the moving rows taken as
    nonzero in every column that one of them reaches: a sample mixes them by :math:`M^{-1}`):
    ``A`` is block triangular up to a permutation, and its poles are the loop's and those of
    the weight states' block, which the samples share. The bound is that block's abscissa
    :math:`\alpha_W` plus :math:`10^{-6} \max |\lambda(A_W)|`, far beyond the error of its
    computed poles (the norm's block-by-block reduction takes the weights' 1×1 blocks
    exactly; a dense eigen-solve errs by :math:`\approx \varepsilon \|A\| \kappa`); ``inf``
    (every loop's own eigenvalues decide) where a component mixes the two.
    """
    weights = np.setdiff1d(np.arange(A.shape[0]), loop_states)
    if weights.size == 0:
        return -np.inf
    pattern = A != 0
    pattern[moving] = pattern[moving].any(axis=0)
    _, component = scipy.sparse.csgraph.connected_components(pattern, directed=True, connection="strong")
    if np.intersect1d(component[loop_states], component[weights]).size:
        return np.inf
    poles = np.linalg.eigvals(A[np.ix_(weights, weights)])
    return float(poles.real.max() + 1e-6 * np.abs(poles).max())


def _raise_first(errors: list) -> None:
    for k, error in enumerate(errors):
        if error:
            raise NumericalError(f"beams[{k}]: {error}")
