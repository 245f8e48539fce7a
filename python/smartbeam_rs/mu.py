r"""Bounds on the mixed real/complex structured singular value μ.

For a complex matrix :math:`M` and a set :math:`\mathbf\Delta` of block-diagonal perturbations

.. math::

    \Delta = \operatorname{diag}(\delta_1 I_{r_1}, \dots, \delta_k I_{r_k},\;
    \theta_1 I_{c_1}, \dots,\; \Delta_1, \dots), \qquad \delta_i \in \mathbb R,\
    \theta_i \in \mathbb C,\ \Delta_j \in \mathbb C^{p_j \times q_j},

(repeated real scalars — the parameters of a structure —, repeated complex scalars, full complex
blocks), the structured singular value is (Doyle 1982)

.. math::

    \mu_{\mathbf\Delta}(M) = \Big(\min\{\bar\sigma(\Delta) : \Delta \in \mathbf\Delta,\
    \det(I - M\Delta) = 0\}\Big)^{-1}, \quad 0 \text{ if no } \Delta \text{ makes } I - M\Delta
    \text{ singular}.

It is NP-hard in general; this module computes an upper and a lower bound, each with its
certificate.

**Upper bound** (Fan, Tits & Doyle 1991; Young, Newlin & Doyle 1995): :math:`\mu(M) \le \beta`
if there are :math:`D = D^* \succ 0` and :math:`G = G^*` commuting with :math:`\mathbf\Delta` —
for a repeated real block :math:`D_i, G_i` are full Hermitian :math:`r_i \times r_i`, for a
repeated complex scalar :math:`D_i` is full and :math:`G_i = 0`, for a full block
:math:`D_i = d_i I`, :math:`G_i = 0` — with

.. math::

    M^* D M + j(GM - M^*G) - \beta^2 D \preceq 0 .

For given scalings the best :math:`\beta` is the largest eigenvalue of a Hermitian pencil,
:math:`\beta^2(D, G) = \lambda_{\max}\big(\hat M^*\hat M + j(\hat G\hat M - \hat M^*\hat G)\big)`
with :math:`\hat M = D^{1/2} M D^{-1/2}`, :math:`\hat G = D^{-1/2} G D^{-1/2}`, so *every* pair
:math:`(D, G)` certifies a bound, checkable by one eigenvalue computation
(:meth:`MuUpperBound.residual`). The bound is minimised over the scalings — the generalised
eigenvalue problem of the LMI — by BFGS on :math:`\log\beta(D, G)` with the weak Wolfe line
search of Lewis & Overton (the function is quasi-convex and nonsmooth where the largest
eigenvalue is multiple), in the parametrisation :math:`D_i = \exp(S_i)` (Hermitian
:math:`S_i`, derivatives through the Daleckiĭ–Kreĭn formula) and :math:`\hat G`, started from the
Osborne-balanced D-only bound :math:`\bar\sigma(D^{1/2} M D^{-1/2})` and stopped when the bound
stalls, meets a target (e.g. a lower bound: the bracket is then closed) or after an iteration
budget.

*Why no conic solver.* The LMI is a semidefinite programme with one :math:`n \times n` complex
(:math:`2n \times 2n` real) cone and :math:`\sum 2 r_i^2` real variables. A general
interior-point solver pays for the dense scaling block of that cone in its KKT system,
:math:`O((2n)^6/8)` per iteration: measured with Clarabel 0.11 (Apache-2.0, a 3 MB wheel, the
best-suited of the candidates — cvxpy would only add a modelling layer over the same solvers),
one feasibility problem of the paper beam's size (:math:`n = 40`, five real blocks of 8) took
52 s, and a bisection needs ten of them per frequency. Its feasibility tests were also unreliable
where the optimal :math:`G` is large (real blocks near a lightly damped resonance, where the
infimum is approached only as :math:`G \to \infty`): on a 3×3 real problem its bisection stopped
2 % above a certificate this module's descent finds and verifies, and on a 15×15 spring-chain loop at
a resonance it returned 43.9 where the descent certifies 0.325. The descent costs one
:math:`n \times n` Hermitian eigenvalue problem per step, needs no dependency, and each iterate
is a certificate. (Clarabel remains the reference the tests compare with on small problems.)
The price is convergence: BFGS is linear on this nonsmooth function, fast where the top eigenvalue
is simple at the optimum (complex blocks, static problems) and slow at a lightly damped resonance
with real blocks, where the optimal :math:`G` is large and the top eigenvalue highly multiple —
measured on the 15×15 chain loop there: 6 % above the LMI optimum after 400 iterations, 3 %
after 2000. A structure-exploiting interior-point method (Newton steps on the barrier of the
LMI, whose Hessian the block structure makes cheap to assemble) would close that; the sweep does
not need it, since it stops every descent once it is below the best lower bound of the sweep.

**Lower bound** (Young & Doyle 1990, 1997): :math:`\mu(M) = \max_{Q \in \mathcal Q}
\rho_R(QM)`, the largest real eigenvalue over
:math:`\mathcal Q = \{Q \in \mathbf\Delta : \delta_i \in [-1, 1], |\theta_i| = 1,
\Delta_j^*\Delta_j = I\}`. Any :math:`Q \in \mathcal Q` with a real eigenvalue :math:`\lambda`
of :math:`QM` gives :math:`\Delta^\star = Q/\lambda`, :math:`\det(I - M\Delta^\star) = 0`,
:math:`\mu \ge \lambda / \max_i \bar\sigma(Q_i)`. Candidates come from a power iteration
(Packard & Doyle's alignment for the complex blocks; a real block takes the real part
:math:`\tau_i` of the alignment of its two vectors and acts as
:math:`\tau_i a_i + \sqrt{1 - \tau_i^2}\,|a_i|\hat w_i`, in the spirit of Young & Doyle's
treatment, so that it may act partly complex while the iteration moves), from several starts, the
sign patterns of their real parts and random points of the box. Each candidate is then
*polished*: Newton steps on :math:`\operatorname{Im}\lambda = 0` in the real parameters and the
phases (the eigenvalue derivative :math:`\partial\lambda = y^*\,\partial Q\,Mx / y^*x`) and
projected ascent of :math:`\operatorname{Re}\lambda` along that constraint within a trust region,
the parameters at a bound of the box held (an active set), the full blocks re-aligned
(:math:`Q_j = \hat y_j \hat a_j^*`) between rounds. With real blocks the real eigenvalues lie on a
hypersurface that a polish from an arbitrary point may not reach, so the candidate is also carried
along the ε-complexified problems (below) with ε = 0.3 → 0.001 → 0, a homotopy. A bound is
reported only with its :math:`\Delta^\star`, and only when
:math:`\sigma_{\min}(I - M\Delta^\star)` is at rounding level; it is a local maximum, so a lower
bound, never a claim of optimality.

**Real μ is discontinuous.** With only real blocks, :math:`\det(I - M\Delta) = 0` is two real
equations; for complex :math:`M` and one real block it generically has no solution (μ = 0) except
at isolated frequencies, and in general μ can jump under arbitrarily small changes of :math:`M`
(Barmish, Khargonekar, Shi, Tempo 1990; Packard & Pandey 1993). :func:`mu` therefore also bounds
the ε-complexified problem (each real :math:`\delta_i` plus a complex scalar of relative size ε,
as MATLAB's ``mussv`` does for purely real problems), which is continuous, and says so in
:attr:`MuBounds.note` when the two disagree. The frequency sweep (:func:`mu_sweep`) handles the
isolated points by treating the frequency as one more real parameter of the polish.

References: J. C. Doyle, *Analysis of feedback systems with structured uncertainties*, IEE Proc.
D 129 (1982); M. K. H. Fan, A. L. Tits, J. C. Doyle, *Robustness in the presence of mixed
parametric uncertainty and unmodeled dynamics*, IEEE TAC 36 (1991); P. M. Young, M. P. Newlin,
J. C. Doyle, *Computing bounds for the mixed μ problem*, Int. J. Robust Nonlinear Control 5
(1995); P. M. Young, J. C. Doyle, *A lower bound for the mixed μ problem*, IEEE TAC 42 (1997);
A. Packard, J. C. Doyle, *The complex structured singular value*, Automatica 29 (1993);
A. Packard, P. Pandey, *Continuity properties of the real/complex structured singular value*,
IEEE TAC 38 (1993); A. S. Lewis, M. L. Overton, *Nonsmooth optimization via quasi-Newton
methods*, Math. Programming 141 (2013).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from ._validate import integer, positive_number
from .errors import InputError
from .nonsmooth import weak_wolfe

KINDS = ("real", "complex", "full")
#: A lower-bound certificate needs ``σ_min(I − MΔ*) ≤ CERTIFY_RTOL · (1 + ‖M‖‖Δ*‖)``.
CERTIFY_RTOL = 1e-9
#: The upper bound's BFGS stops when ``log β`` fell by less than ``STALL_RTOL`` over
#: ``STALL_WINDOW`` iterations.
STALL_RTOL, STALL_WINDOW = 1e-5, 25
#: Scalings beyond e^±LOG_SCALE_LIMIT are out of range (the line search backs off).
LOG_SCALE_LIMIT = 60.0
#: Relative size of the complex part of each real block in the regularised problem.
REGULARIZATION = 1e-3
#: The regularised and the real lower bound "disagree" beyond this relative gap.
DISCONTINUITY_RTOL = 0.05


# --------------------------------------------------------------------------------------------
# Block structure
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Block:
    """One block of :math:`\\Delta`.

    Parameters
    ----------
    kind : {"real", "complex", "full"}
        A repeated real scalar :math:`\\delta I_r`, a repeated complex scalar
        :math:`\\theta I_r`, or a full complex block.
    rows, cols : int
        The block's size in :math:`\\Delta` (``rows == cols`` for the scalar kinds).
    """

    kind: str
    rows: int
    cols: int

    @property
    def size(self) -> int:
        """Side of the square block the computations use (a full block is zero-padded)."""
        return max(self.rows, self.cols)


class BlockStructure:
    """The structure of :math:`\\Delta`: a sequence of blocks along its diagonal.

    Parameters
    ----------
    blocks : sequence
        Each a :class:`Block`, or a tuple ``("real", r)``, ``("complex", r)``, ``("full", r)``
        (square) or ``("full", rows, cols)``.

    Notes
    -----
    :math:`\\Delta` is ``(Σ rows) × (Σ cols)``, so :math:`M` (with :math:`I - M\\Delta`) must be
    ``(Σ cols) × (Σ rows)``: the rows of :math:`M`'s ``i``-th block row feed block ``i``.

    Raises
    ------
    InputError
        An unknown kind, a nonpositive size, a non-square scalar block, or no blocks.

    Examples
    --------
    >>> from smartbeam_rs.mu import BlockStructure
    >>> BlockStructure([("real", 8), ("full", 2, 3)]).shape
    (10, 11)
    """

    def __init__(self, blocks: Sequence):
        parsed = []
        for k, spec in enumerate(blocks):
            if isinstance(spec, Block):
                kind, rows, cols = spec.kind, spec.rows, spec.cols
            else:
                try:
                    kind, *dims = spec
                except (TypeError, ValueError):
                    raise InputError(
                        f"blocks[{k}]: expected (kind, size) or (kind, rows, cols), got {spec!r}"
                    ) from None
                if len(dims) not in (1, 2):
                    raise InputError(
                        f"blocks[{k}]: expected (kind, size) or (kind, rows, cols), got {spec!r}"
                    )
                rows, cols = (dims[0], dims[0]) if len(dims) == 1 else dims
            if kind not in KINDS:
                raise InputError(f"blocks[{k}]: kind must be one of {KINDS}, got {kind!r}")
            rows = integer(f"blocks[{k}] rows", rows, minimum=1)
            cols = integer(f"blocks[{k}] cols", cols, minimum=1)
            if kind != "full" and rows != cols:
                raise InputError(f"blocks[{k}]: a {kind} scalar block is square, got {rows}×{cols}")
            parsed.append(Block(kind, rows, cols))
        if not parsed:
            raise InputError("blocks: at least one block is needed")
        self.blocks: tuple[Block, ...] = tuple(parsed)
        self._sizes = [b.size for b in self.blocks]
        self._offsets = np.concatenate([[0], np.cumsum(self._sizes)]).astype(int)

    @classmethod
    def real(cls, sizes: Sequence[int]) -> BlockStructure:
        """Repeated real scalar blocks of the given sizes."""
        return cls([("real", r) for r in sizes])

    def __repr__(self) -> str:
        parts = ", ".join(
            f"{b.kind} {b.rows}" if b.kind != "full" else f"full {b.rows}×{b.cols}" for b in self.blocks
        )
        return f"BlockStructure({parts})"

    def __eq__(self, other) -> bool:
        return isinstance(other, BlockStructure) and self.blocks == other.blocks

    def __hash__(self) -> int:
        return hash(self.blocks)

    @property
    def shape(self) -> tuple[int, int]:
        """Shape of :math:`\\Delta`."""
        return sum(b.rows for b in self.blocks), sum(b.cols for b in self.blocks)

    @property
    def is_real(self) -> bool:
        """True when every block is a real scalar."""
        return all(b.kind == "real" for b in self.blocks)

    @property
    def has_real(self) -> bool:
        return any(b.kind == "real" for b in self.blocks)

    def check(self, M) -> np.ndarray:
        """``M`` as a finite complex array of the shape this structure needs.

        Raises
        ------
        InputError
            Not a finite 2-D array of shape ``(Σ cols, Σ rows)``.
        """
        try:
            array = np.array(M, dtype=complex)
        except (TypeError, ValueError) as exc:
            raise InputError(f"M: cannot be read as a complex matrix ({exc})") from None
        rows, cols = self.shape
        if array.shape != (cols, rows):
            raise InputError(
                f"M: the structure {self!r} needs M of shape ({cols}, {rows}) (Δ is {rows}×{cols}), "
                f"got {array.shape}"
            )
        if not np.isfinite(array).all():
            raise InputError("M: contains NaN or infinite entries")
        return array

    # The square (padded) form used by the computations --------------------------------------

    def _pad(self, M: np.ndarray) -> np.ndarray:
        """``M`` with zero rows/columns so every block is square (μ and Δ* unchanged)."""
        if all(b.rows == b.cols for b in self.blocks):
            return M
        n = sum(self._sizes)
        out = np.zeros((n, n), dtype=complex)
        row_idx, col_idx = self._padded_indices()
        out[np.ix_(row_idx, col_idx)] = M
        return out

    def _padded_indices(self) -> tuple[np.ndarray, np.ndarray]:
        """Where ``M``'s rows (Δ's columns) and columns (Δ's rows) sit in the padded matrix."""
        rows: list[int] = []
        cols: list[int] = []
        for b, off in zip(self.blocks, self._offsets, strict=False):
            rows.extend(range(off, off + b.cols))
            cols.extend(range(off, off + b.rows))
        return np.array(rows, dtype=int), np.array(cols, dtype=int)

    def _crop(self, Delta: np.ndarray) -> np.ndarray:
        """A padded Δ back to this structure's shape."""
        row_idx, col_idx = self._padded_indices()
        return Delta[np.ix_(col_idx, row_idx)]

    def _regularized(self, epsilon: float, Mp: np.ndarray) -> tuple[BlockStructure, np.ndarray]:
        r"""The ε-complexified problem of a padded ``Mp``: each real :math:`\delta_i I` becomes
        :math:`(\delta_i + \varepsilon\gamma_i) I`, :math:`\gamma_i` a new complex scalar block.

        With :math:`S` selecting the real blocks' indices,
        :math:`\det(I - M(\Delta_0 + \varepsilon S\Gamma S^T)) = \det(I - M_\varepsilon
        \operatorname{diag}(\Delta_0, \Gamma))`,
        :math:`M_\varepsilon = \begin{bmatrix} M & MS \\ \varepsilon S^T M & \varepsilon S^T M S
        \end{bmatrix}`.
        """
        idx = self._real_indices()
        top = np.hstack([Mp, Mp[:, idx]])
        bottom = epsilon * np.hstack([Mp[idx], Mp[np.ix_(idx, idx)]])
        square = [Block(b.kind, b.size, b.size) for b in self.blocks]
        extra = [Block("complex", b.size, b.size) for b in self.blocks if b.kind == "real"]
        return BlockStructure(square + extra), np.vstack([top, bottom])

    def _real_indices(self) -> np.ndarray:
        return np.concatenate(
            [
                np.arange(off, off + b.size)
                for b, off in zip(self.blocks, self._offsets, strict=False)
                if b.kind == "real"
            ]
        )


def _structure(structure) -> BlockStructure:
    if isinstance(structure, BlockStructure):
        return structure
    return BlockStructure(structure)


# --------------------------------------------------------------------------------------------
# Hermitian blocks as real vectors (isometric: Re tr(XY) = x·y)
# --------------------------------------------------------------------------------------------

_SQRT2 = math.sqrt(2.0)
_TRIU: dict[int, tuple[np.ndarray, np.ndarray]] = {}


def _triu(r: int) -> tuple[np.ndarray, np.ndarray]:
    if r not in _TRIU:
        _TRIU[r] = np.triu_indices(r, 1)
    return _TRIU[r]


def _to_hermitian(v: np.ndarray, r: int) -> np.ndarray:
    iu, ju = _triu(r)
    m = iu.size
    X = np.zeros((r, r), dtype=complex)
    X[np.arange(r), np.arange(r)] = v[:r]
    upper = (v[r : r + m] + 1j * v[r + m :]) / _SQRT2
    X[iu, ju] = upper
    X[ju, iu] = upper.conj()
    return X


def _from_hermitian(X: np.ndarray) -> np.ndarray:
    r = X.shape[0]
    iu, ju = _triu(r)
    upper = X[iu, ju]
    return np.concatenate([np.diagonal(X).real, _SQRT2 * upper.real, _SQRT2 * upper.imag])


def _divided_differences(lam: np.ndarray, f, fprime) -> np.ndarray:
    """Daleckiĭ–Kreĭn matrix: ``(f(λ_a) − f(λ_b))/(λ_a − λ_b)``, ``f'(λ_a)`` on ties."""
    fl = f(lam)
    diff = lam[:, None] - lam[None, :]
    tie = np.abs(diff) <= 1e-10 * (1.0 + np.abs(lam[:, None]))
    return np.where(
        tie, fprime(lam)[:, None] + 0 * diff, (fl[:, None] - fl[None, :]) / np.where(tie, 1.0, diff)
    )


# --------------------------------------------------------------------------------------------
# Upper bound
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class MuUpperBound:
    r"""A certified upper bound :math:`\mu(M) \le` :attr:`value`.

    Attributes
    ----------
    value : float
        The bound :math:`\beta`.
    D, G : ndarray
        The scalings (block-diagonal Hermitian, :math:`D \succ 0`, in the square coordinates of the
        structure: rectangular full blocks are zero-padded) with
        :math:`M^*DM + j(GM - M^*G) - \beta^2 D \preceq 0`.
    iterations : int
        BFGS iterations spent.
    reason : str
        Why the descent stopped: ``"stalled"``, ``"target"``, ``"maxit"``, ``"linesearch"``,
        ``"zero"`` (the scalings prove μ = 0), ``"closed form"`` (a single full block).
    """

    value: float
    D: np.ndarray
    G: np.ndarray
    iterations: int
    reason: str

    def residual(self, M, structure) -> float:
        r""":math:`\lambda_{\max}(M^*DM + j(GM - M^*G) - \beta^2 D) / \lambda_{\max}(D)`.

        At most rounding level (≈1e-12 relative) when the certificate holds.
        """
        S = _structure(structure)
        Mp = S._pad(S.check(M))
        L = Mp.conj().T @ self.D @ Mp + 1j * (self.G @ Mp - Mp.conj().T @ self.G) - self.value**2 * self.D
        return float(np.linalg.eigvalsh((L + L.conj().T) / 2)[-1] / np.linalg.eigvalsh(self.D)[-1])


class _ZeroBound(Exception):
    """The current scalings make the LMI hold with β = 0: μ(M) = 0."""

    def __init__(self, x):
        self.x = x


class _Scalings:
    """The map from a real vector to (D, Ĝ) and the objective log β(D, G) with its gradient."""

    def __init__(self, M: np.ndarray, structure: BlockStructure):
        self.M = M
        self.blocks = structure.blocks
        self.sizes = structure._sizes
        self.offsets = structure._offsets
        self.n_d = [1 if b.kind == "full" else b.size**2 for b in self.blocks]
        self.n_g = [b.size**2 if b.kind == "real" else 0 for b in self.blocks]
        self.size = sum(self.n_d) + sum(self.n_g)
        self.evaluations = 0

    def _split(self, x):
        """Per block: eigen-decomposition of S_i, E_i = exp(S_i/2), its inverse; and Ĝ."""
        n = self.M.shape[0]
        p = 0
        factors = []
        for b, nd in zip(self.blocks, self.n_d, strict=True):
            if b.kind == "full":
                lam, Q = np.array([x[p]]), None
            else:
                lam, Q = np.linalg.eigh(_to_hermitian(x[p : p + nd], b.size))
            factors.append((lam, Q))
            p += nd
        Ghat = np.zeros((n, n), dtype=complex)
        for b, ng, off in zip(self.blocks, self.n_g, self.offsets, strict=False):
            if ng:
                Ghat[off : off + b.size, off : off + b.size] = _to_hermitian(x[p : p + ng], b.size)
                p += ng
        return factors, Ghat

    def _scale(self, factors, power: float) -> list:
        """Per block: exp(power · S_i) (a scalar for a full block)."""
        out = []
        for b, (lam, Q) in zip(self.blocks, factors, strict=True):
            if b.kind == "full":
                out.append(math.exp(power * lam[0]))
            else:
                out.append((Q * np.exp(power * lam)) @ Q.conj().T)
        return out

    def _scaled_matrix(self, factors) -> tuple[np.ndarray, list, list]:
        E, Einv = self._scale(factors, 0.5), self._scale(factors, -0.5)
        Mh = self.M.copy()
        for b, off, e, ei in zip(self.blocks, self.offsets, E, Einv, strict=False):
            sl = slice(off, off + b.size)
            if b.kind == "full":
                Mh[sl, :] *= e
                Mh[:, sl] *= ei
            else:
                Mh[sl, :] = e @ Mh[sl, :]
                Mh[:, sl] = Mh[:, sl] @ ei
        return Mh, E, Einv

    def __call__(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        r"""``(log β, ∇ log β)`` at the scalings ``x``.

        :math:`\beta^2 = \lambda_{\max}(\hat M^*\hat M + j(\hat G\hat M - \hat M^*\hat G))`.

        With :math:`v` the top eigenvector, :math:`u = \hat M v`, :math:`p = u - j\hat G v`,
        :math:`q = \hat M^* p`: :math:`d\lambda = 2\operatorname{Re}\operatorname{tr}(X(up^* - vq^*))`
        for :math:`X = dE\,E^{-1}` and :math:`d\lambda = \operatorname{tr}(d\hat G\,j(uv^* - vu^*))`.
        """
        self.evaluations += 1
        if not np.all(np.abs(x) < LOG_SCALE_LIMIT):
            return math.inf, np.zeros_like(x)
        factors, Ghat = self._split(x)
        Mh, _, Einv = self._scaled_matrix(factors)
        if not np.all(np.isfinite(Mh)):
            return math.inf, np.zeros_like(x)
        GM = Ghat @ Mh
        H = Mh.conj().T @ Mh + 1j * (GM - GM.conj().T)
        n = H.shape[0]
        w, V = scipy.linalg.eigh(H, subset_by_index=[n - 1, n - 1], check_finite=False)
        lam, v = float(w[-1]), V[:, -1]
        if lam <= 0:
            raise _ZeroBound(x.copy())
        u = Mh @ v
        p = u - 1j * (Ghat @ v)
        q = Mh.conj().T @ p
        grad_d, grad_g = [], []
        for b, off, (ev, Q), ei in zip(self.blocks, self.offsets, factors, Einv, strict=False):
            sl = slice(off, off + b.size)
            W = np.outer(u[sl], p[sl].conj()) - np.outer(v[sl], q[sl].conj())
            if b.kind == "full":
                grad_d.append(np.array([np.trace(W).real]))
            else:
                phi = _divided_differences(ev, lambda t: np.exp(t / 2), lambda t: 0.5 * np.exp(t / 2))
                Z = Q @ (phi * (Q.conj().T @ (ei @ W) @ Q)) @ Q.conj().T
                grad_d.append(_from_hermitian(Z + Z.conj().T))
            if b.kind == "real":
                grad_g.append(
                    _from_hermitian(1j * (np.outer(u[sl], v[sl].conj()) - np.outer(v[sl], u[sl].conj())))
                )
        grad = np.concatenate(grad_d + grad_g)
        return 0.5 * math.log(lam), grad / (2.0 * lam)

    def start(self) -> np.ndarray:
        """Osborne balancing of the block norms (the D-only bound's scaling), G = 0."""
        k = len(self.blocks)
        N = np.array(
            [
                [
                    np.linalg.norm(self.M[oi : oi + bi.size, oj : oj + bj.size])
                    for bj, oj in zip(self.blocks, self.offsets, strict=False)
                ]
                for bi, oi in zip(self.blocks, self.offsets, strict=False)
            ]
        )
        N2 = N**2
        np.fill_diagonal(N2, 0.0)
        d = np.zeros(k)
        for _ in range(100):
            change = 0.0
            for i in range(k):
                row = float(np.sum(N2[i] * np.exp(2 * (d[i] - d))))
                col = float(np.sum(N2[:, i] * np.exp(2 * (d - d[i]))))
                if row > 0 and col > 0:
                    step = 0.25 * math.log(col / row)
                    d[i] += step
                    change = max(change, abs(step))
            if change < 1e-8:
                break
        d -= d.mean()
        x = np.zeros(self.size)
        p = 0
        for b, nd, di in zip(self.blocks, self.n_d, d, strict=True):
            x[p : p + (1 if b.kind == "full" else b.size)] = 2.0 * di
            p += nd
        return x

    def certificate(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Full (D, G) from the vector: D = E², G = E Ĝ E (E = D^{1/2})."""
        factors, Ghat = self._split(x)
        n = self.M.shape[0]
        E = np.zeros((n, n), dtype=complex)
        for b, off, e in zip(self.blocks, self.offsets, self._scale(factors, 0.5), strict=False):
            E[off : off + b.size, off : off + b.size] = e * np.eye(b.size) if b.kind == "full" else e
        D = E @ E
        G = E @ Ghat @ E
        return (D + D.conj().T) / 2, (G + G.conj().T) / 2


def _exact_scalar_upper(M: np.ndarray, structure: BlockStructure) -> MuUpperBound | None:
    """The closed form of a single full block: μ = σ̄(M), D = I."""
    if len(structure.blocks) != 1:
        return None
    b = structure.blocks[0]
    n = M.shape[0]
    if b.kind == "full":
        return MuUpperBound(
            float(np.linalg.norm(M, 2)), np.eye(n, dtype=complex), np.zeros((n, n), complex), 0, "closed form"
        )
    return None


def mu_upper_bound(
    M,
    structure,
    *,
    target: float | None = None,
    max_iterations: int = 500,
    start: MuUpperBound | None = None,
) -> MuUpperBound:
    r"""Upper bound of :math:`\mu_{\mathbf\Delta}(M)` by D–G scalings (module notes).

    Parameters
    ----------
    M : array_like, shape (Σ cols, Σ rows)
        The matrix (complex).
    structure : BlockStructure or sequence of block specs
        The structure of :math:`\Delta`.
    target : float, optional
        Stop as soon as the bound is at most this (e.g. a known lower bound: the bracket is
        then closed, or a level that is enough for the question asked).
    max_iterations : int
        BFGS iteration budget (0: the D-only bound of the Osborne-balanced scaling).
    start : MuUpperBound, optional
        Warm start from the scalings of a nearby problem (the previous frequency of a sweep).

    Returns
    -------
    MuUpperBound
        The bound with its scalings; :meth:`MuUpperBound.residual` re-checks the LMI.

    Raises
    ------
    InputError
        Malformed ``M`` or structure, ``max_iterations < 0``.

    Examples
    --------
    A single full block: μ is the largest singular value.

    >>> import numpy as np
    >>> from smartbeam_rs.mu import mu_upper_bound
    >>> round(mu_upper_bound(np.diag([3.0, 1.0]), [("full", 2)]).value, 12)
    3.0
    """
    S = _structure(structure)
    Mp = S._pad(S.check(M))
    max_iterations = integer("max_iterations", max_iterations, minimum=0)
    if target is not None:
        target = positive_number("target", target, allow_zero=True)
    return _descend_from(Mp, S, start, target, max_iterations)


def _vector_from_certificate(problem: _Scalings, bound: MuUpperBound) -> np.ndarray:
    """The parameter vector of given (D, G): S_i = log D_i, Ĝ = D^{-1/2} G D^{-1/2}."""
    parts_d, parts_g = [], []
    for b, off in zip(problem.blocks, problem.offsets, strict=False):
        sl = slice(off, off + b.size)
        lam, Q = np.linalg.eigh(bound.D[sl, sl])
        lam = np.maximum(lam, 1e-300)
        if b.kind == "full":
            parts_d.append(np.array([math.log(float(np.mean(lam)))]))
        else:
            parts_d.append(_from_hermitian((Q * np.log(lam)) @ Q.conj().T))
        if b.kind == "real":
            root_inv = (Q / np.sqrt(lam)) @ Q.conj().T
            parts_g.append(_from_hermitian(root_inv @ bound.G[sl, sl] @ root_inv))
    return np.concatenate(parts_d + parts_g)


def _descend(problem: _Scalings, x: np.ndarray, target, max_iterations: int) -> MuUpperBound:
    """BFGS with the weak Wolfe line search on log β; any iterate is a certificate."""
    log_target = -np.inf if not target else math.log(target)
    it = 0
    try:
        f, g = problem(x)
        H = np.eye(x.size)
        history = [f]
        reason = "maxit"
        while it < max_iterations:
            if f <= log_target:
                reason = "target"
                break
            it += 1
            p = -H @ g
            if not g @ p < 0:
                H = np.eye(x.size)
                p = -g
            _, xn, fn, gn, status = weak_wolfe(problem, x, f, g, p)
            if status == 2:
                reason = "linesearch"
                break
            s, y = xn - x, gn - g
            x, f, g = xn, fn, gn
            history.append(f)
            if len(history) > STALL_WINDOW and history[-1 - STALL_WINDOW] - f <= STALL_RTOL:
                reason = "stalled"
                break
            sy = float(s @ y)
            if sy > 1e-300:
                if it == 1:
                    H *= sy / float(y @ y)
                rho = 1.0 / sy
                Hy = H @ y
                H += (rho * rho * float(y @ Hy) + rho) * np.outer(s, s) - rho * (
                    np.outer(s, Hy) + np.outer(Hy, s)
                )
    except _ZeroBound as zero:
        D, G = problem.certificate(zero.x)
        return MuUpperBound(0.0, D, G, it, "zero")
    D, G = problem.certificate(x)
    return MuUpperBound(math.exp(f), D, G, it, reason)


# --------------------------------------------------------------------------------------------
# Lower bound
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class MuLowerBound:
    r"""A certified lower bound :math:`\mu(M) \ge` :attr:`value`, with the perturbation that proves it.

    Attributes
    ----------
    value : float
        :math:`1/\bar\sigma(\Delta^\star)` (0 when no destabilising perturbation was found).
    delta : ndarray or None
        :math:`\Delta^\star \in \mathbf\Delta` (the structure's shape) with
        :math:`\det(I - M\Delta^\star) = 0`; real blocks are real.
    residual : float
        :math:`\sigma_{\min}(I - M\Delta^\star) / (1 + \|M\|\|\Delta^\star\|)`: rounding level.
    frequency : float or None
        Where :math:`M(j\omega)` was taken (sweeps), else None.
    """

    value: float
    delta: np.ndarray | None
    residual: float
    frequency: float | None = None


class _Perturbation:
    """A point of 𝒬: real q_i ∈ [−1, 1], complex phases φ_i, full blocks U_i (unit rank one)."""

    def __init__(self, structure: BlockStructure, q, phi, U):
        self.S = structure
        self.q, self.phi, self.U = np.asarray(q, float), np.asarray(phi, float), list(U)

    def matrix(self) -> np.ndarray:
        n = int(self.S._offsets[-1])
        Q = np.zeros((n, n), dtype=complex)
        iq = ic = iu = 0
        for b, off in zip(self.S.blocks, self.S._offsets, strict=False):
            sl = slice(off, off + b.size)
            if b.kind == "real":
                Q[sl, sl] = self.q[iq] * np.eye(b.size)
                iq += 1
            elif b.kind == "complex":
                Q[sl, sl] = np.exp(1j * self.phi[ic]) * np.eye(b.size)
                ic += 1
            else:
                Q[sl, sl] = self.U[iu]
                iu += 1
        return Q

    def norm(self) -> float:
        """max_i σ̄(Q_i)."""
        values = [abs(v) for v in self.q] + [1.0] * len(self.phi) + [np.linalg.norm(U, 2) for U in self.U]
        return float(max(values))

    def flipped(self) -> _Perturbation:
        return _Perturbation(self.S, -self.q, self.phi + np.pi, [-U for U in self.U])

    def copy(self) -> _Perturbation:
        return _Perturbation(self.S, self.q.copy(), self.phi.copy(), [U.copy() for U in self.U])

    def moved(self, dq, dphi, dpsi) -> _Perturbation:
        """Step in the real parameters (clipped to the box) and the phases."""
        U = [np.exp(1j * p) * U for p, U in zip(dpsi, self.U, strict=True)]
        return _Perturbation(self.S, np.clip(self.q + dq, -1.0, 1.0), self.phi + dphi, U)


def _align(
    S: BlockStructure, a: np.ndarray, w: np.ndarray, adjoint: bool
) -> tuple[np.ndarray, _Perturbation]:
    r"""One half-step of the power iteration: :math:`b = Qa` (or :math:`z = Q^*w`) with the
    :math:`Q` that aligns ``a`` with ``w`` block by block.

    Full block :math:`Q_i = \hat w_i \hat a_i^*`; complex scalar :math:`\theta_i = \bar c/|c|`,
    :math:`c = w_i^* a_i`; real scalar :math:`\tau_i = \operatorname{Re} c / (|a_i||w_i|)` and
    :math:`b_i = \tau_i a_i + \sqrt{1 - \tau_i^2}\,|a_i|\hat w_i` (Young & Doyle's smoothing: a
    real block acts partly as a complex one until the vectors align).
    """
    out = np.empty_like(a)
    q, phi, U = [], [], []
    for blk, off in zip(S.blocks, S._offsets, strict=False):
        sl = slice(off, off + blk.size)
        ai, wi = a[sl], w[sl]
        na, nw = np.linalg.norm(ai), np.linalg.norm(wi)
        ah = ai / na if na > 0 else np.zeros_like(ai)
        wh = wi / nw if nw > 0 else np.zeros_like(wi)
        c = np.vdot(wi, ai)
        if blk.kind == "full":
            U.append(np.outer(wh, ah.conj()))
            out[sl] = nw * ah if adjoint else na * wh
        elif blk.kind == "complex":
            theta = np.conj(c) / abs(c) if abs(c) > 0 else 1.0
            phi.append(float(np.angle(theta)))
            out[sl] = np.conj(theta) * wi if adjoint else theta * ai
        else:
            tau = float(np.clip(c.real / (na * nw), -1.0, 1.0)) if na * nw > 0 else 0.0
            q.append(tau)
            side = math.sqrt(max(0.0, 1.0 - tau * tau))
            out[sl] = tau * wi + side * nw * ah if adjoint else tau * ai + side * na * wh
    return out, _Perturbation(S, q, phi, U)


def _power_iteration(M: np.ndarray, S: BlockStructure, b: np.ndarray, w: np.ndarray, iterations: int):
    """Alternating alignment (Packard–Doyle for complex blocks, Young–Doyle for real ones).

    Returns the perturbation of the last alignment and the iteration's estimate of β.
    """
    beta = 0.0
    Q = None
    for _ in range(iterations):
        a = M @ b
        na = float(np.linalg.norm(a))
        if na == 0:
            break
        a /= na
        z, _ = _align(S, a, w, adjoint=True)
        w = M.conj().T @ z
        nw = np.linalg.norm(w)
        if nw == 0:
            break
        w /= nw
        b_new, Q = _align(S, a, w, adjoint=False)
        nb = np.linalg.norm(b_new)
        if nb == 0:
            break
        b_new /= nb
        converged = abs(abs(np.vdot(b_new, b)) - 1.0) < 1e-12 and abs(na - beta) <= 1e-10 * na
        b, beta = b_new, na
        if converged:
            break
    return Q, beta


class _Loop:
    """M as a function of the frequency (or a constant matrix) for the polish, optionally
    ε-complexified (:meth:`BlockStructure._regularized`, linear in M so applied to dM too)."""

    def __init__(self, M: np.ndarray | None = None, sys=None, S: BlockStructure | None = None, epsilon=0.0):
        self.M, self.sys, self.S, self.epsilon = M, sys, S, epsilon

    def regularized(self, S: BlockStructure, epsilon: float) -> _Loop:
        return _Loop(self.M, self.sys, S, epsilon)

    def at(self, omega):
        M, dM = self._at(omega)
        if self.S is None:
            return M, dM
        M_eps = self.S._regularized(self.epsilon, M)[1]
        return M_eps, None if dM is None else self.S._regularized(self.epsilon, dM)[1]

    def _at(self, omega):
        if self.sys is None:
            return self.M, None
        A, B, C, D = self.sys
        n = A.shape[0]
        Z = 1j * omega * np.eye(n) - A
        X = np.linalg.solve(Z, B)
        M = C @ X + D
        dM = -1j * (C @ np.linalg.solve(Z, X))
        return M, dM


def _eigenpairs(QM: np.ndarray):
    lam, Y, X = scipy.linalg.eig(QM, left=True, right=True, check_finite=False)
    return lam, X, Y


def _pick(lam: np.ndarray, previous: complex | None) -> int:
    """The eigenvalue to follow: nearest the previous one, else the largest nearly real one."""
    if previous is not None:
        return int(np.argmin(np.abs(lam - previous)))
    score = np.abs(lam.real) - 2.0 * np.abs(lam.imag)
    return int(np.argmax(score))


def _polish(loop: _Loop, S: BlockStructure, P: _Perturbation, omega=None, steps: int = 40):
    r"""Make an eigenvalue of :math:`QM` real and push it up (module notes).

    Variables: the real :math:`q_i` (kept in :math:`[-1, 1]`), the phases of the complex scalars
    and of the full blocks (held at their rank-one direction), and the frequency when ``omega``
    is given (then :math:`M = M(j\omega)`). Returns ``(λ, P, omega, x, y)`` with λ real and
    positive and its right/left eigenvectors, or None.
    """
    n_q, n_phi, n_u = P.q.size, P.phi.size, len(P.U)
    free_omega = omega is not None
    prev = None
    radius = 0.2
    best = None
    M, dM = loop.at(omega)
    for step in range(steps + 12):
        Q = P.matrix()
        lam, X, Y = _eigenpairs(Q @ M)
        k = _pick(lam, prev)
        ev = lam[k]
        if prev is None and ev.real < 0:
            P = P.flipped()
            Q = P.matrix()
            lam, X, Y = _eigenpairs(Q @ M)
            k = _pick(lam, -ev)
            ev = lam[k]
        x, y = X[:, k], Y[:, k]
        yx = np.vdot(y, x)
        if abs(yx) < 1e-14 * np.linalg.norm(x) * np.linalg.norm(y) or ev.real <= 0:
            return best
        prev = ev
        if abs(ev.imag) <= 1e-13 * abs(ev) and (best is None or ev.real > best[0]):
            best = (float(ev.real), P.copy(), omega, x, y)
        Mx = M @ x
        block_grads = []
        for blk, off in zip(S.blocks, S._offsets, strict=False):
            sl = slice(off, off + blk.size)
            if blk.kind == "real":
                block_grads.append(np.vdot(y[sl], Mx[sl]) / yx)
            else:
                block_grads.append(1j * np.vdot(y[sl], Q[sl, sl] @ Mx[sl]) / yx)
        # order of the variables: q, complex phases, full-block phases (, omega)
        kinds = np.array([blk.kind for blk in S.blocks])
        grads = np.concatenate(
            [np.array(block_grads, complex)[kinds == kind] for kind in KINDS]
            + ([np.array([np.vdot(y, Q @ (dM @ x)) / yx])] if free_omega else [])
        )
        polishing = step >= steps
        d = _step(grads, ev, P.q, radius, polishing)
        if d is None:
            break
        trial = P.moved(d[:n_q], d[n_q : n_q + n_phi], d[n_q + n_phi : n_q + n_phi + n_u])
        if free_omega:
            omega_new = max(0.0, omega + d[-1])
            M_new, dM_new = loop.at(omega_new)
        else:
            omega_new, M_new, dM_new = omega, M, dM
        lam_t = np.linalg.eigvals(trial.matrix() @ M_new)
        et = lam_t[np.argmin(np.abs(lam_t - (ev + grads @ d)))]
        if polishing:
            if abs(et.imag) >= abs(ev.imag):
                break
        elif _merit(et) < _merit(ev) - 1e-12 * abs(ev):
            radius *= 0.5
            if radius < 1e-10:
                steps = step + 1
            continue
        else:
            radius = min(2.0, 1.5 * radius)
        P, omega, M, dM = trial, omega_new, M_new, dM_new
    return best


def _step(grads: np.ndarray, ev: complex, q: np.ndarray, radius: float, polishing: bool) -> np.ndarray | None:
    """Newton restoration of Im λ = 0 plus ascent of Re λ along it, within ``radius``.

    The real parameters at a bound of [-1, 1] that the step would push out are held (an
    active set, recomputed until the step is feasible). None: converged.
    """
    n_q = q.size
    free = np.ones(grads.size, bool)
    at_upper, at_lower = q >= 1.0, q <= -1.0
    for _ in range(n_q + 1):
        gr, gi = grads.real * free, grads.imag * free
        gi2 = float(gi @ gi)
        restore = -ev.imag * gi / gi2 if gi2 > 0 else np.zeros_like(gr)
        tangent = gr - (gr @ gi / gi2) * gi if gi2 > 0 else gr
        tn = float(np.linalg.norm(tangent))
        if polishing or tn <= 1e-12 * abs(ev):
            if abs(ev.imag) <= 1e-14 * abs(ev):
                return None
            d = restore
        else:
            d = restore + tangent * (radius / tn)
            dn = float(np.linalg.norm(d))
            if dn > radius:
                d *= radius / dn
        out = ((at_upper & (d[:n_q] > 0)) | (at_lower & (d[:n_q] < 0))) & free[:n_q]
        if not out.any():
            return d
        free[:n_q] &= ~out
    return d


def _merit(ev: complex) -> float:
    """Progress measure of the polish: a larger real part, a smaller imaginary one."""
    return float(ev.real - 3.0 * abs(ev.imag))


def _realigned(
    S: BlockStructure, P: _Perturbation, M: np.ndarray, x: np.ndarray, y: np.ndarray
) -> _Perturbation:
    r"""Full blocks turned to the current eigenvectors, :math:`Q_j = \hat y_j \hat a_j^*`, a = Mx."""
    a = M @ x
    y = y * (np.vdot(x, y) / abs(np.vdot(x, y)))
    U, iu = [], 0
    for blk, off in zip(S.blocks, S._offsets, strict=False):
        if blk.kind == "full":
            sl = slice(off, off + blk.size)
            na, ny = np.linalg.norm(a[sl]), np.linalg.norm(y[sl])
            U.append(np.outer(y[sl] / ny, (a[sl] / na).conj()) if na > 0 and ny > 0 else P.U[iu])
            iu += 1
    return _Perturbation(S, P.q, P.phi, U)


#: The complex part of the real blocks along the homotopy of :func:`_homotopy` (relative size).
HOMOTOPY = (0.3, 0.1, 0.03, 0.01, 0.003, 0.001)


def _homotopy(loop: _Loop, S: BlockStructure, P: _Perturbation, omega=None, steps: int = 15):
    r"""Polish along the ε-complexified problems, ε → 0 (structures with real blocks).

    A real eigenvalue of :math:`QM` lies on a hypersurface of the real parameters, which a polish
    from an arbitrary point may not reach; with a complex part :math:`\varepsilon\gamma_i` on each
    real block it is reachable everywhere. Each stage starts from the previous one's perturbation
    (the new phases :math:`\gamma_i` last in the phase vector); the last stage is the real problem.
    """
    n_c = P.phi.size
    S_eps = S._regularized(1.0, np.zeros((int(S._offsets[-1]),) * 2))[0]
    phases = np.concatenate([P.phi, np.zeros(sum(b.kind == "real" for b in S.blocks))])
    current = _Perturbation(S_eps, P.q, phases, P.U)
    for epsilon in HOMOTOPY:
        found = _polish(loop.regularized(S, epsilon), S_eps, current, omega=omega, steps=steps)
        if found is not None:
            current, omega = found[1], found[2]
    return _polish(
        loop, S, _Perturbation(S, current.q, current.phi[:n_c], current.U), omega=omega, steps=2 * steps
    )


def _certify(
    M: np.ndarray, S: BlockStructure, lam: float, P: _Perturbation, frequency=None
) -> MuLowerBound | None:
    """Δ* = Q/λ: keep it only when I − MΔ* is singular to rounding."""
    Delta = P.matrix() / lam
    norm_delta = P.norm() / lam
    if norm_delta <= 0:
        return None
    s_min = float(np.linalg.svd(np.eye(M.shape[0]) - M @ Delta, compute_uv=False)[-1])
    residual = s_min / (1.0 + float(np.linalg.norm(M, 2)) * norm_delta)
    if residual > CERTIFY_RTOL:
        return None
    return MuLowerBound(1.0 / norm_delta, S._crop(Delta), residual, frequency)


def _random_unit(rng: np.random.Generator, n: int) -> np.ndarray:
    v = rng.standard_normal(n) + 1j * rng.standard_normal(n)
    return v / np.linalg.norm(v)


def _candidates(M: np.ndarray, S: BlockStructure, starts: int, rng, iterations: int = 30):
    """Power-iteration candidates ``(β estimate, perturbation)``, best first."""
    U, _, Vh = np.linalg.svd(M)
    pairs = [(Vh[0].conj(), U[:, 0])]
    pairs += [
        (_random_unit(rng, M.shape[0]), _random_unit(rng, M.shape[0])) for _ in range(max(0, starts - 1))
    ]
    found = []
    for b, w in pairs:
        Q, beta = _power_iteration(M, S, b, w, iterations)
        if Q is not None:
            found.append((beta, Q))
    if S.has_real:
        # Directions the iteration cannot reach from its smooth start: the sign pattern of the
        # real parts it found, and random points of the box.
        for beta, Q in list(found):
            found.append((beta, _Perturbation(S, np.sign(Q.q) + (Q.q == 0), Q.phi, Q.U)))
        n_q = sum(b.kind == "real" for b in S.blocks)
        for _ in range(starts):
            base = found[0][1] if found else None
            phi = base.phi if base is not None else np.zeros(sum(b.kind == "complex" for b in S.blocks))
            U = base.U if base is not None else []
            found.append((0.0, _Perturbation(S, rng.uniform(-1, 1, n_q), phi, U)))
    return sorted(found, key=lambda item: -item[0])


def _lower(
    M: np.ndarray, S: BlockStructure, starts: int, seed: int, polish: int, homotopy: bool = True
) -> MuLowerBound:
    rng = np.random.default_rng(seed)
    best = MuLowerBound(0.0, None, 0.0)
    loop = _Loop(M)
    n_full = sum(b.kind == "full" for b in S.blocks)
    candidates = _candidates(M, S, starts, rng)
    for index, (_, P) in enumerate(candidates):
        if index >= polish and best.delta is not None:
            break
        found = _polish(loop, S, P)
        if S.has_real and homotopy:
            again = _homotopy(loop, S, P)
            if again is not None and (found is None or again[0] > found[0]):
                found = again
        for _ in range(3 if n_full else 0):
            if found is None:
                break
            again = _polish(loop, S, _realigned(S, found[1], M, found[3], found[4]))
            if again is None or again[0] <= found[0] * (1 + 1e-9):
                break
            found = again
        if found is None:
            continue
        cert = _certify(M, S, found[0], found[1])
        if cert is not None and cert.value > best.value:
            best = cert
    return best


def mu_lower_bound(M, structure, *, starts: int = 4, polish: int = 2, seed: int = 0) -> MuLowerBound:
    r"""Lower bound of :math:`\mu_{\mathbf\Delta}(M)` with a destabilising :math:`\Delta^\star`.

    Parameters
    ----------
    M : array_like
        The matrix (shape ``(Σ cols, Σ rows)`` of the structure).
    structure : BlockStructure or sequence of block specs
    starts : int
        Power-iteration starts (the first from the top singular vectors, the others random);
        with real blocks as many random points of the box are added.
    polish : int
        How many of the best candidates are polished and certified (more while none is).
    seed : int
        Seed of the random starts (the result is reproducible).

    Returns
    -------
    MuLowerBound
        ``value`` 0 and ``delta`` None when no certified perturbation was found (for purely
        real problems this may be the truth: see :func:`mu` for the regularised bound).

    Raises
    ------
    InputError
        Malformed input.

    Examples
    --------
    >>> import numpy as np
    >>> from smartbeam_rs.mu import mu_lower_bound
    >>> M = np.array([[0.0, 2.0], [0.5, 0.0]])
    >>> lb = mu_lower_bound(M, [("real", 1), ("real", 1)])
    >>> round(lb.value, 12), round(float(abs(np.linalg.det(np.eye(2) - M @ lb.delta))), 12)
    (1.0, 0.0)
    """
    S = _structure(structure)
    Mp = S._pad(S.check(M))
    starts = integer("starts", starts, minimum=1)
    polish = integer("polish", polish, minimum=1)
    seed = integer("seed", seed, minimum=0)
    if not np.any(Mp):
        return MuLowerBound(0.0, None, 0.0)
    return _lower(Mp, S, starts, seed, polish)


# --------------------------------------------------------------------------------------------
# Both bounds, with the regularised problem
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class MuBounds:
    r""":math:`\text{lower.value} \le \mu(M) \le \text{upper.value}`, with both certificates.

    Attributes
    ----------
    upper : MuUpperBound
    lower : MuLowerBound
    regularized_lower : float or None
        Lower bound of the ε-complexified problem (structures with real blocks), an upper
        estimate of what real μ tends to under arbitrarily small complex perturbations.
    discontinuous : bool
        True when ``regularized_lower`` exceeds ``lower.value`` by more than
        :data:`DISCONTINUITY_RTOL`: real μ's discontinuity bites (the real bound is fragile, a
        tiny complex or frequency change may raise it).
    note : str
        A sentence saying so, or ``""``.
    """

    upper: MuUpperBound
    lower: MuLowerBound
    regularized_lower: float | None
    discontinuous: bool
    note: str

    @property
    def gap(self) -> float:
        """``(upper − lower) / lower`` (inf when the lower bound is 0)."""
        lo, hi = self.lower.value, self.upper.value
        return (hi - lo) / lo if lo > 0 else (0.0 if hi == 0 else math.inf)


def _regularized_lower(M: np.ndarray, S: BlockStructure, epsilon: float, starts: int, seed: int, polish: int):
    S_eps, M_eps = S._regularized(epsilon, M)
    return _lower(M_eps, S_eps, starts, seed, polish, homotopy=False).value


def _discontinuity(lower: float, regularized: float | None, epsilon: float, scale: float) -> tuple[bool, str]:
    """Disagreement beyond the O(ε‖M‖) by which the complex part moves a continuous μ."""
    if regularized is None or regularized - lower <= max(DISCONTINUITY_RTOL * lower, 10 * epsilon * scale):
        return False, ""
    return True, (
        f"real μ is discontinuous here: the real lower bound is {lower:.6g} but {regularized:.6g} with a "
        f"complex part of relative size {epsilon:g} on each real block"
    )


def mu(
    M,
    structure,
    *,
    regularization: float = REGULARIZATION,
    starts: int = 4,
    seed: int = 0,
    max_iterations: int = 500,
) -> MuBounds:
    r"""Upper and lower bounds of :math:`\mu_{\mathbf\Delta}(M)` (see the module notes).

    Parameters
    ----------
    M : array_like
        The matrix, shape ``(Σ cols, Σ rows)`` of the structure.
    structure : BlockStructure or sequence of block specs
    regularization : float
        ε of the complexified problem that checks real μ's continuity (0 skips it).
    starts, seed
        Of the lower bound (:func:`mu_lower_bound`).
    max_iterations : int
        Of the upper bound (:func:`mu_upper_bound`); it stops early once it meets the lower
        bound to 1e-6.

    Returns
    -------
    MuBounds

    Raises
    ------
    InputError
        Malformed input, negative ``regularization``.

    Examples
    --------
    Rank one with real blocks: μ(a bᵀ) = Σ |a_i b_i| (Chen, Fan, Nett 1994).

    >>> import numpy as np
    >>> from smartbeam_rs.mu import mu
    >>> a, b = np.array([1.0, -2.0, 0.5]), np.array([0.5, 1.0, 2.0])
    >>> bounds = mu(np.outer(a, b), [("real", 1)] * 3)
    >>> round(bounds.lower.value, 9), round(bounds.upper.value, 9)
    (3.5, 3.5)
    """
    S = _structure(structure)
    Mp = S._pad(S.check(M))
    epsilon = positive_number("regularization", regularization, allow_zero=True)
    starts = integer("starts", starts, minimum=1)
    seed = integer("seed", seed, minimum=0)
    max_iterations = integer("max_iterations", max_iterations, minimum=0)
    lower = _lower(Mp, S, starts, seed, 2) if np.any(Mp) else MuLowerBound(0.0, None, 0.0)
    upper = mu_upper_bound(M, S, target=lower.value * (1 + 1e-6), max_iterations=max_iterations)
    regularized = None
    if S.has_real and epsilon > 0 and np.any(Mp):
        regularized = _regularized_lower(Mp, S, epsilon, starts, seed, 2)
    discontinuous, note = _discontinuity(lower.value, regularized, epsilon, float(np.linalg.norm(Mp, 2)))
    return MuBounds(upper, lower, regularized, discontinuous, note)


# --------------------------------------------------------------------------------------------
# Frequency sweep of a state-space loop
# --------------------------------------------------------------------------------------------

#: Poles with damping ratio below this get a frequency point of their own.
LIGHT_DAMPING = 0.3
#: Golden-section evaluations that refine the peak of the upper bound.
PEAK_REFINEMENTS = 12


@dataclass(frozen=True, eq=False)
class MuSweep:
    r"""μ bounds of a stable loop :math:`M(s)` along the frequency axis.

    Attributes
    ----------
    omega : ndarray
        Frequencies in rad/s, ascending (the grid, the lightly damped poles' frequencies, 0, the
        points of the peak refinement, and ``inf`` for :math:`M(j\infty) = D` when ``D ≠ 0``).
    upper, lower : ndarray
        The bounds at each frequency. The upper bound's descent stops once it is below the best
        lower bound of the whole sweep (such a frequency cannot hold the supremum), so away from
        the peak the upper curve is a valid but not the tightest bound.
    peak : float
        :math:`\max_\omega` of the upper bound.
    peak_frequency : float
        Where it is attained.
    lower_peak : float
        The largest certified lower bound found (the grid's, or better, one polished with the
        frequency free).
    destabilizing : ndarray or None
        Its :math:`\Delta^\star`: :math:`\det(I - M(j\omega^\star)\Delta^\star) = 0`,
        :math:`\bar\sigma(\Delta^\star) = 1/\text{lower\_peak}`.
    destabilizing_frequency : float or None
        :math:`\omega^\star`.
    destabilizing_pole : complex or None
        The eigenvalue of :math:`A + B\Delta^\star(I - D\Delta^\star)^{-1}C` nearest
        :math:`j\omega^\star` (on the axis up to rounding: the perturbation destabilises).
    notes : tuple of str
        Where real μ's discontinuity showed, where the peak sits (ω = 0, ∞).
    """

    omega: np.ndarray
    upper: np.ndarray
    lower: np.ndarray
    peak: float
    peak_frequency: float
    lower_peak: float
    destabilizing: np.ndarray | None
    destabilizing_frequency: float | None
    destabilizing_pole: complex | None
    notes: tuple[str, ...]

    @property
    def margin_lower(self) -> float:
        r""":math:`1/\sup_\omega \bar\mu`: the loop is stable for every :math:`\Delta` with
        :math:`\bar\sigma(\Delta) < ` this (on the frequencies examined)."""
        return 1.0 / self.peak if self.peak > 0 else math.inf

    @property
    def margin_upper(self) -> float:
        r""":math:`1/\text{lower\_peak}`: :attr:`destabilizing` has this size."""
        return 1.0 / self.lower_peak if self.lower_peak > 0 else math.inf


def _default_grid(poles: np.ndarray, n_points: int) -> np.ndarray:
    mags = np.abs(poles)
    mags = mags[mags > 0]
    if mags.size == 0:
        lo, hi = 1e-2, 1e2
    else:
        lo, hi = 0.1 * float(mags.min()), 10.0 * float(mags.max())
    grid = np.logspace(math.log10(lo), math.log10(hi), n_points)
    light = poles[(np.abs(poles.imag) > 0) & (-poles.real < LIGHT_DAMPING * np.abs(poles))]
    return np.unique(np.concatenate([[0.0], grid, np.abs(light.imag)]))


def mu_sweep(
    sys,
    structure,
    omega=None,
    *,
    n_points: int = 200,
    refine: bool = True,
    starts: int = 1,
    seed: int = 0,
    max_iterations: int = 100,
) -> MuSweep:
    r"""μ bounds of :math:`M(j\omega)` for a stable loop :math:`M(s) = C(sI - A)^{-1}B + D`.

    :math:`M` is the system the perturbation closes (:math:`w = \Delta z`, e.g.
    :meth:`smartbeam_rs.uncertain_lft.UncertainLFT.delta_loop` of a closed loop). The frequency
    responses come from :func:`smartbeam_rs.frequency_response`. Along the grid the upper bound is
    warm-started from the previous frequency; its peak is refined by golden-section search in
    :math:`\log\omega`; the lower bound of the most promising frequencies is then polished with
    the frequency as one more real parameter, which reaches the isolated frequencies where real μ
    lives.

    **Stability margin.** With :math:`M` stable, the loop closed by :math:`k\Delta` stays stable
    for all :math:`\Delta \in \mathbf\Delta`, :math:`\bar\sigma(\Delta) \le 1`, exactly while
    :math:`k < k_{\max} = 1/\sup_{\omega \in [0, \infty]} \mu(M(j\omega))`. For :math:`k = 0` the
    poles are those of :math:`A`; they move continuously with :math:`\Delta` (the closed loop
    :math:`A + B\Delta(I - D\Delta)^{-1}C` is continuous while :math:`I - D\Delta` is invertible),
    and the set of perturbations of size :math:`\le k` is connected and contains 0, so the first
    loss of stability puts a pole on the imaginary axis, :math:`j\omega^\star`, which is
    :math:`\det(I - M(j\omega^\star)\Delta) = 0` — or makes the loop ill-posed,
    :math:`\det(I - D\Delta) = 0`, the point :math:`\omega = \infty` (zero exclusion). Conversely
    any such :math:`\Delta` puts a pole on the axis. :math:`\mu(\overline{M}) = \mu(M)` covers
    negative frequencies. So the supremum is the margin, which is why ω = 0, ∞ and the lightly
    damped poles' frequencies — where the peaks of a structural loop live, and where real μ may be
    nonzero only at isolated points — are examined explicitly. :attr:`MuSweep.margin_lower` is
    certified on the frequencies examined (as with every gridded μ analysis); the interval
    :attr:`~MuSweep.margin_lower` – :attr:`~MuSweep.margin_upper` brackets :math:`k_{\max}`, the
    upper end by a perturbation that destabilises.

    Parameters
    ----------
    sys : control.StateSpace or tuple (A, B, C, D)
        Stable; outputs and inputs sized for the structure (``M`` is ``(Σ cols) × (Σ rows)``).
    structure : BlockStructure or sequence of block specs
    omega : array_like, optional
        Frequencies (rad/s, ≥ 0). By default ``n_points`` log-spaced from a tenth of the slowest
        pole's modulus to ten times the fastest, plus 0 and the lightly damped poles' frequencies.
    n_points : int
        Size of the default grid.
    refine : bool
        Refine the peak and polish the lower bound with the frequency free.
    starts, seed
        Of the lower bounds.
    max_iterations : int
        Upper-bound iterations per frequency.

    Returns
    -------
    MuSweep

    Raises
    ------
    InputError
        A malformed or unstable model, a structure of the wrong size, bad frequencies.

    Examples
    --------
    A mass on a spring with a ±δ stiffness: μ peaks at the resonance.

    >>> from smartbeam_rs.mu import mu_sweep
    >>> A = [[0.0, 1.0], [-4.0, -0.4]]; B = [[0.0], [-1.0]]; C = [[4.0, 0.0]]
    >>> sweep = mu_sweep((A, B, C, [[0.0]]), [("real", 1)])
    >>> round(sweep.lower_peak, 6), round(sweep.peak, 6)
    (1.0, 1.0)
    """
    from .norms import frequency_response, state_space_matrices

    A, B, C, D = state_space_matrices(sys)
    S = _structure(structure)
    S.check(D)
    n_points = integer("n_points", n_points, minimum=2)
    starts = integer("starts", starts, minimum=1)
    seed = integer("seed", seed, minimum=0)
    max_iterations = integer("max_iterations", max_iterations, minimum=0)
    poles = np.linalg.eigvals(A) if A.size else np.zeros(0)
    if poles.size and poles.real.max() >= 0:
        raise InputError(
            f"sys: the nominal loop must be stable (spectral abscissa {poles.real.max():.3g} >= 0); "
            "μ measures how far a stable loop is from instability"
        )
    if omega is None:
        grid = _default_grid(poles, n_points)
    else:
        from .norms import _omega

        grid = np.unique(_omega(omega))
    grid = grid[np.isfinite(grid)]
    loop = _Loop(sys=(A, B, C, D))

    def lower_at(w: float) -> MuLowerBound:
        M = S._pad(frequency_response((A, B, C, D), [w])[0])
        if not np.any(M):
            return MuLowerBound(0.0, None, 0.0, w)
        lb = _lower(M, S, starts, seed, 1, homotopy=False)
        return MuLowerBound(lb.value, lb.delta, lb.residual, w)

    # Lower bounds first: an upper bound below the best of them cannot be the supremum, so its
    # descent stops there (it stays a valid bound; the curve is exact only where it matters).
    lowers = {float(w): lower_at(float(w)) for w in grid}
    lower_inf = None
    if np.any(D):
        Dp = S._pad(S.check(D))
        lb = _lower(Dp, S, starts, seed, 1)
        lower_inf = MuLowerBound(lb.value, lb.delta, lb.residual, math.inf)
    level = max([lb.value for lb in lowers.values()] + ([lower_inf.value] if lower_inf else []))

    def upper_at(w: float, start: MuUpperBound | None) -> MuUpperBound:
        M = S._pad(frequency_response((A, B, C, D), [w])[0])
        return _descend_from(M, S, start, level * (1 + 1e-6), max_iterations)

    def bounds_at(w: float, start: MuUpperBound | None):
        if w not in lowers:
            lowers[w] = lower_at(w)
        return upper_at(w, start), lowers[w]

    points: dict[float, tuple[MuUpperBound, MuLowerBound]] = {}
    previous = None
    for w in grid:
        points[float(w)] = bounds_at(float(w), previous)
        previous = points[float(w)][0]
    notes = []
    if refine and len(grid) >= 3:
        _refine_peak(points, bounds_at)
    omegas = np.array(sorted(points))
    upper = np.array([points[w][0].value for w in omegas])
    lower_list = [points[w][1] for w in omegas]
    if lower_inf is not None:
        hi_inf = _descend_from(S._pad(S.check(D)), S, None, level * (1 + 1e-6), max_iterations)
        omegas = np.append(omegas, np.inf)
        upper = np.append(upper, hi_inf.value)
        lower_list.append(lower_inf)
    lower = np.array([lb.value for lb in lower_list])
    best = max(lower_list, key=lambda lb: lb.value)
    grid_best = best.value
    if refine and S.has_real:
        polished = _polish_with_frequency(loop, S, omegas, upper, lower, starts, seed)
        if polished is not None and polished.value > best.value:
            best = polished
            if polished.value > grid_best * (1 + DISCONTINUITY_RTOL):
                notes.append(
                    f"real μ peaks at an isolated frequency: {polished.value:.6g} at ω = "
                    f"{polished.frequency:.6g} rad/s (grid lower bounds reach {grid_best:.6g})"
                )
    k = int(np.argmax(upper))
    if omegas[k] == 0:
        notes.append("the upper bound peaks at ω = 0 (a static, real M)")
    elif np.isinf(omegas[k]):
        notes.append("the upper bound peaks at ω = ∞: the loop's well-posedness (D) limits the margin")
    pole = None
    if best.delta is not None:
        pole = _closed_loop_pole(A, B, C, D, best.delta, best.frequency)
    return MuSweep(
        omega=omegas,
        upper=upper,
        lower=lower,
        peak=float(upper[k]),
        peak_frequency=float(omegas[k]),
        lower_peak=float(best.value),
        destabilizing=best.delta,
        destabilizing_frequency=None if best.delta is None else best.frequency,
        destabilizing_pole=pole,
        notes=tuple(notes),
    )


def _descend_from(M: np.ndarray, S: BlockStructure, start, target, max_iterations: int) -> MuUpperBound:
    """The upper bound of an already padded ``M``, warm-started from ``start`` when that helps."""
    exact = _exact_scalar_upper(M, S)
    if exact is not None:
        return exact
    n = M.shape[0]
    if not np.any(M):
        return MuUpperBound(0.0, np.eye(n, dtype=complex), np.zeros((n, n), complex), 0, "zero")
    problem = _Scalings(M, S)
    x = problem.start()
    if start is not None and start.D.shape == (n, n) and start.reason != "closed form":
        try:
            warm = _vector_from_certificate(problem, start)
            if problem(warm)[0] < problem(x)[0]:
                x = warm
        except _ZeroBound as zero:
            x = zero.x
    return _descend(problem, x, target, max_iterations)


def _refine_peak(points: dict, bounds_at) -> None:
    """Golden-section search of the upper bound in log ω around its largest grid value."""
    omegas = np.array(sorted(points))
    values = np.array([points[w][0].value for w in omegas])
    k = int(np.argmax(values))
    if k == 0 or k == len(omegas) - 1 or omegas[k - 1] <= 0:
        return
    start = points[omegas[k]][0]
    a, b = math.log(omegas[k - 1]), math.log(omegas[k + 1])
    ratio = (math.sqrt(5) - 1) / 2
    c, d = b - ratio * (b - a), a + ratio * (b - a)

    def value(t):
        w = math.exp(t)
        if w not in points:
            points[w] = bounds_at(w, start)
        return points[w][0].value

    fc, fd = value(c), value(d)
    for _ in range(PEAK_REFINEMENTS - 2):
        if fc >= fd:
            b, d, fd = d, c, fc
            c = b - ratio * (b - a)
            fc = value(c)
        else:
            a, c, fc = c, d, fd
            d = a + ratio * (b - a)
            fd = value(d)


def _polish_with_frequency(
    loop: _Loop, S, omegas, upper, lower, starts: int, seed: int
) -> MuLowerBound | None:
    """Lower bounds polished with ω free, from the frequencies where μ may peak."""
    finite = np.isfinite(omegas)
    order_u = np.argsort(-np.where(finite, upper, -np.inf))[:3]
    order_l = np.argsort(-np.where(finite, lower, -np.inf))[:3]
    rng = np.random.default_rng(seed)
    best = None
    for k in dict.fromkeys(list(order_l) + list(order_u)):
        w0 = float(omegas[k])
        M0, _ = loop.at(w0)
        M0 = S._pad(M0)
        padded = _Loop(sys=_padded_system(loop.sys, S))
        for _, P in _candidates(M0, S, starts, rng)[:2]:
            found = _polish(padded, S, P, omega=w0)
            again = _homotopy(padded, S, P, omega=w0)
            if again is not None and (found is None or again[0] > found[0]):
                found = again
            if found is None:
                continue
            M_star, _ = padded.at(found[2])
            cert = _certify(M_star, S, found[0], found[1], frequency=found[2])
            if cert is not None and (best is None or cert.value > best.value):
                best = cert
    return best


def _padded_system(sys, S: BlockStructure):
    """The state-space loop with the zero rows/columns of a padded structure."""
    A, B, C, D = sys
    if all(b.rows == b.cols for b in S.blocks):
        return sys
    n = sum(S._sizes)
    rows, cols = S._padded_indices()
    Bp = np.zeros((A.shape[0], n))
    Cp = np.zeros((n, A.shape[0]))
    Dp = np.zeros((n, n))
    Bp[:, cols] = B
    Cp[rows] = C
    Dp[np.ix_(rows, cols)] = D
    return A, Bp, Cp, Dp


def _closed_loop_pole(A, B, C, D, Delta: np.ndarray, frequency: float | None) -> complex | None:
    r"""The eigenvalue of :math:`A + B\Delta(I - D\Delta)^{-1}C` nearest :math:`j\omega`."""
    if frequency is None or not np.isfinite(frequency) or A.size == 0:
        return None
    loop = np.eye(D.shape[0]) - D @ Delta
    A_cl = A + B @ Delta @ np.linalg.solve(loop, C)
    eig = np.linalg.eigvals(A_cl)
    return complex(eig[np.argmin(np.abs(eig - 1j * frequency))])
