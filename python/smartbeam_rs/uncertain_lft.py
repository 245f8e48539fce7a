r"""Parametric uncertainty as an upper linear fractional transformation ("pulling out the δ's").

An uncertain model is a state-space model whose matrices depend affinely on real parameters
:math:`\delta_1, \dots, \delta_k`, each normalised to :math:`[-1, 1]`, with an affine
left-hand side :math:`E(\delta)` for the rational dependence a mass matrix brings:

.. math::

    E(\delta)\,\dot x = A(\delta)\,x + B(\delta)\,u, \qquad y = C(\delta)\,x + D(\delta)\,u,
    \qquad X(\delta) = X_0 + \textstyle\sum_i \delta_i X_i .

(:math:`E_0` must be invertible; :math:`E(\delta)` must stay invertible in the box, which is
the model being well posed there.) Collect what parameter :math:`i` changes into one matrix
acting on :math:`[x; u; \dot x]`,

.. math::

    T_i = \begin{bmatrix} A_i & B_i & -E_i \\ C_i & D_i & 0 \end{bmatrix} = L_i R_i,
    \qquad L_i = U_i \Sigma_i^{1/2},\ R_i = \Sigma_i^{1/2} V_i^T

(a rank factorisation by the SVD, :math:`r_i = \operatorname{rank} T_i`). With
:math:`z_i = R_i [x; u; \dot x]` and :math:`w_i = \delta_i z_i` the model is
:math:`E_0 \dot x = A_0 x + B_0 u + L^x w`, :math:`y = C_0 x + D_0 u + L^y w`, so the
interconnection :math:`N` seen by :math:`\Delta = \operatorname{diag}(\delta_i I_{r_i})` is,
with :math:`\hat A = E_0^{-1} A_0`, :math:`\hat B = E_0^{-1} B_0`, :math:`\hat L = E_0^{-1} L^x`,

.. math::

    N = \left[\begin{array}{c|cc}
        \hat A & \hat L & \hat B \\ \hline
        R_x + R_{\dot x} \hat A & R_{\dot x} \hat L & R_u + R_{\dot x} \hat B \\
        C_0 & L^y & D_0 \end{array}\right],
    \qquad F_u(N, \Delta) = \text{the model at } \delta,

exactly: :math:`D_{zw} = R_{\dot x} E_0^{-1} L^x` is nonzero only when the left-hand side is
uncertain, and :math:`I - D_{zw}\Delta` is singular exactly where :math:`E(\delta)` is. The
upper LFT of a state-space :math:`N` with a constant :math:`\Delta` is

.. math::

    F_u(N, \Delta) = \left[\begin{array}{c|c}
        A + B_w \Delta S C_z & B_u + B_w \Delta S D_{zu} \\ \hline
        C_y + D_{yw} \Delta S C_z & D_{yu} + D_{yw} \Delta S D_{zu} \end{array}\right],
    \qquad S = (I - D_{zw}\Delta)^{-1}.

Closing a controller :math:`u = K(s) y` around some of the inputs and outputs commutes with
:math:`F_u`, so :meth:`UncertainLFT.close` returns the uncertain closed loop, whose
:meth:`~UncertainLFT.delta_loop` is the :math:`M(s)` of a μ analysis
(:mod:`smartbeam_rs.mu`).

For structural models :math:`M(\delta)\ddot q + D(\delta)\dot q + K(\delta) q = F(\delta) u`
:func:`second_order_model` builds the state form :math:`x = [q; \dot q]`,
:math:`E = \operatorname{diag}(I, M)`, and :func:`relative_mdk_model` the matrix-level form of
the paper's authors' later work (Moutsopoulou, Stavroulakis, Pouliezos, Petousis, Vidakis),
:math:`M = M_0(1 + m\,\delta_M)`, :math:`D = D_0(1 + d\,\delta_D)`,
:math:`K = K_0(1 + k\,\delta_K)`: three repeated real blocks of size ``n_dof`` (the rank of each
matrix).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import cast

import numpy as np

from ._validate import real_matrix, real_vector
from .errors import InputError

#: Singular values of a parameter's part below ``RANK_RTOL · σ_max`` are dropped from its block.
RANK_RTOL = 1e-12
#: ``E(δ)`` (or ``I − D_zw Δ``) counts as singular beyond this condition number.
SINGULAR_COND = 1e12


@dataclass(frozen=True, eq=False)
class AffineTerm:
    r"""What one normalised parameter :math:`\delta \in [-1, 1]` adds to each matrix.

    Parameters
    ----------
    name : str
        The parameter's name (reports, :attr:`UncertainLFT.names`).
    A, B, C, D, E : ndarray or None
        The parts :math:`A_i, B_i, C_i, D_i, E_i` (shapes of the nominal matrices); ``None``
        is zero.
    """

    name: str
    A: np.ndarray | None = None
    B: np.ndarray | None = None
    C: np.ndarray | None = None
    D: np.ndarray | None = None
    E: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class UncertainModel:
    r"""An affinely uncertain descriptor model :math:`E(\delta)\dot x = A(\delta)x + B(\delta)u`,
    :math:`y = C(\delta)x + D(\delta)u`, each :math:`\delta_i \in [-1, 1]`.

    Parameters
    ----------
    A : ndarray, shape (n, n)
    B : ndarray, shape (n, m)
    C : ndarray, shape (p, n)
    D : ndarray, shape (p, m)
        The nominal matrices.
    terms : sequence of AffineTerm
        One per parameter, in the order of :math:`\delta`.
    E : ndarray, shape (n, n), optional
        Nominal left-hand side (invertible); identity when omitted.

    Raises
    ------
    InputError
        Shapes that do not match, non-finite entries, repeated or empty names, a singular
        :math:`E_0`, or no terms.

    Examples
    --------
    >>> import numpy as np
    >>> from smartbeam_rs.uncertain_lft import AffineTerm, UncertainModel
    >>> model = UncertainModel([[-1.0]], [[1.0]], [[1.0]], [[0.0]], [AffineTerm("a", A=[[0.5]])])
    >>> model.evaluate([1.0])[0]
    array([[-0.5]])
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    terms: tuple[AffineTerm, ...]
    E: np.ndarray = None  # type: ignore[assignment]  # the identity (__post_init__)

    def __post_init__(self):
        A = real_matrix("A", self.A)
        n = A.shape[0]
        if A.shape != (n, n):
            raise InputError(f"A: must be square, got shape {A.shape}")
        B = real_matrix("B", self.B, (n, None))
        C = real_matrix("C", self.C, (None, n))
        D = real_matrix("D", self.D, (C.shape[0], B.shape[1]))
        E = np.eye(n) if self.E is None else real_matrix("E", self.E, (n, n))
        if np.linalg.cond(E) > SINGULAR_COND:
            raise InputError("E: the nominal left-hand side must be invertible")
        terms = tuple(self.terms)
        if not terms:
            raise InputError("terms: at least one uncertain parameter is needed")
        shapes = {"A": A.shape, "B": B.shape, "C": C.shape, "D": D.shape, "E": E.shape}
        checked, names = [], set()
        for k, term in enumerate(terms):
            if not isinstance(term, AffineTerm):
                raise InputError(f"terms[{k}]: expected an AffineTerm, got {type(term).__name__}")
            if not isinstance(term.name, str) or not term.name or term.name in names:
                raise InputError(f"terms[{k}]: names must be distinct nonempty strings, got {term.name!r}")
            names.add(term.name)
            parts = {
                key: np.zeros(shape)
                if getattr(term, key) is None
                else real_matrix(f"terms[{k}].{key}", getattr(term, key), shape)
                for key, shape in shapes.items()
            }
            checked.append(AffineTerm(term.name, **parts))
        for name, value in (("A", A), ("B", B), ("C", C), ("D", D), ("E", E)):
            object.__setattr__(self, name, value)
        object.__setattr__(self, "terms", tuple(checked))

    @property
    def n_states(self) -> int:
        """Number of states ``n``."""
        return self.A.shape[0]

    @property
    def n_inputs(self) -> int:
        """Number of inputs ``m``."""
        return self.B.shape[1]

    @property
    def n_outputs(self) -> int:
        """Number of outputs ``p``."""
        return self.C.shape[0]

    @property
    def names(self) -> tuple[str, ...]:
        """The parameters' names, in the order of :math:`\\delta`."""
        return tuple(t.name for t in self.terms)

    def _delta(self, delta) -> np.ndarray:
        return real_vector("delta", delta, len(self.terms))

    def evaluate(self, delta) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        r"""The state-space model at :math:`\delta`, assembled directly.

        Parameters
        ----------
        delta : array_like, shape (k,)
            One value per parameter (normally in :math:`[-1, 1]`; any value is accepted).

        Returns
        -------
        A, B, C, D : ndarray
            :math:`E(\delta)^{-1}A(\delta)`, :math:`E(\delta)^{-1}B(\delta)`, :math:`C(\delta)`,
            :math:`D(\delta)`.

        Raises
        ------
        InputError
            Wrong length, or :math:`E(\delta)` singular (the model is not well posed there).
        """
        d = self._delta(delta)
        mats = {
            key: getattr(self, key) + sum(di * getattr(t, key) for di, t in zip(d, self.terms, strict=True))
            for key in "ABCDE"
        }
        if np.linalg.cond(mats["E"]) > SINGULAR_COND:
            raise InputError(
                f"delta: E(delta) is singular at {d.tolist()} (the model is not well posed there)"
            )
        EA = np.linalg.solve(mats["E"], np.hstack([mats["A"], mats["B"]]))
        n = self.n_states
        return EA[:, :n], EA[:, n:], mats["C"], mats["D"]

    def lft(self, rtol: float = RANK_RTOL) -> UncertainLFT:
        r"""The interconnection :math:`N` with :math:`F_u(N, \Delta)` = the model at :math:`\delta`.

        Parameters
        ----------
        rtol : float
            Relative rank tolerance of each parameter's factorisation :math:`T_i = L_i R_i`.

        Returns
        -------
        UncertainLFT
            Its block sizes are the ranks :math:`r_i`.

        Raises
        ------
        InputError
            A parameter that changes nothing (rank 0).
        """
        n, m, p = self.n_states, self.n_inputs, self.n_outputs
        lefts, rights, sizes = [], [], []
        for term in self.terms:
            E_i = cast(np.ndarray, term.E)  # __post_init__ replaced each None part with zeros
            T = np.block([[term.A, term.B, -E_i], [term.C, term.D, np.zeros((p, n))]])
            U, s, Vt = np.linalg.svd(T, full_matrices=False)
            r = int(np.sum(s > rtol * s[0])) if s.size and s[0] > 0 else 0
            if r == 0:
                raise InputError(f"terms: parameter {term.name!r} changes no matrix (its part is zero)")
            root = np.sqrt(s[:r])
            lefts.append(U[:, :r] * root)
            rights.append(root[:, None] * Vt[:r])
            sizes.append(r)
        L, R = np.hstack(lefts), np.vstack(rights)
        Lx, Ly = L[:n], L[n:]
        Rx, Ru, Rd = R[:, :n], R[:, n : n + m], R[:, n + m :]
        hat = np.linalg.solve(self.E, np.hstack([self.A, Lx, self.B]))
        Ah, Lh, Bh = hat[:, :n], hat[:, n : n + L.shape[1]], hat[:, n + L.shape[1] :]
        B_N = np.hstack([Lh, Bh])
        C_N = np.vstack([Rx + Rd @ Ah, self.C])
        D_N = np.block([[Rd @ Lh, Ru + Rd @ Bh], [Ly, self.D]])
        return UncertainLFT(Ah, B_N, C_N, D_N, tuple(sizes), self.names)


@dataclass(frozen=True, eq=False)
class UncertainLFT:
    r"""A state-space interconnection :math:`N` whose top channel :math:`w = \Delta z` carries
    :math:`\Delta = \operatorname{diag}(\delta_1 I_{r_1}, \dots, \delta_k I_{r_k})`.

    Inputs are :math:`[w; u]` and outputs :math:`[z; y]`, with :math:`w, z` of size
    :math:`\sum r_i`. Build one with :meth:`UncertainModel.lft`.

    Attributes
    ----------
    A, B, C, D : ndarray
        The matrices of :math:`N`.
    sizes : tuple of int
        The block sizes :math:`r_i`.
    names : tuple of str
        The parameters' names.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    sizes: tuple[int, ...]
    names: tuple[str, ...]

    @property
    def n_delta(self) -> int:
        """Size of the uncertainty channel, :math:`\\sum r_i`."""
        return int(sum(self.sizes))

    @property
    def n_inputs(self) -> int:
        """Number of inputs besides :math:`w`."""
        return self.B.shape[1] - self.n_delta

    @property
    def n_outputs(self) -> int:
        """Number of outputs besides :math:`z`."""
        return self.C.shape[0] - self.n_delta

    @property
    def structure(self):
        """The block structure of :math:`\\Delta`: repeated real scalars of sizes :attr:`sizes`
        (a :class:`smartbeam_rs.mu.BlockStructure`)."""
        from .mu import BlockStructure

        return BlockStructure.real(self.sizes)

    def delta(self, values) -> np.ndarray:
        r"""The matrix :math:`\Delta = \operatorname{diag}(\delta_i I_{r_i})` for the given :math:`\delta`."""
        d = real_vector("delta", values, len(self.sizes))
        return np.diag(np.repeat(d, self.sizes))

    def delta_loop(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        r"""The system :math:`M(s)` from :math:`w` to :math:`z` that :math:`\Delta` closes.

        Returns
        -------
        A, B, C, D : ndarray
            :math:`(A, B_w, C_z, D_{zw})`.
        """
        q = self.n_delta
        return self.A, self.B[:, :q], self.C[:q], self.D[:q, :q]

    def evaluate(self, values) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        r"""The upper LFT :math:`F_u(N, \Delta)` at :math:`\delta` (see the module notes).

        Raises
        ------
        InputError
            Wrong length, or :math:`I - D_{zw}\Delta` singular (not well posed at :math:`\delta`).
        """
        Delta = self.delta(values)
        q = self.n_delta
        loop = np.eye(q) - self.D[:q, :q] @ Delta
        if np.linalg.cond(loop) > SINGULAR_COND:
            raise InputError("delta: I - D_zw Delta is singular there (the loop is not well posed)")
        DS = Delta @ np.linalg.inv(loop)
        Bw, Bu = self.B[:, :q], self.B[:, q:]
        Cz, Cy = self.C[:q], self.C[q:]
        Dzu, Dyw, Dyu = self.D[:q, q:], self.D[q:, :q], self.D[q:, q:]
        return (
            self.A + Bw @ DS @ Cz,
            Bu + Bw @ DS @ Dzu,
            Cy + Dyw @ DS @ Cz,
            Dyu + Dyw @ DS @ Dzu,
        )

    def close(self, controller, control: Sequence[int], measured: Sequence[int]) -> UncertainLFT:
        r"""The uncertain closed loop with :math:`u_{\text{control}} = K(s)\, y_{\text{measured}}`.

        Parameters
        ----------
        controller : Controller, control.StateSpace, (A, B, C, D) or static gain
            In the LFT sign convention (``u = K(s) y``).
        control : sequence of int
            Indices (among the model's inputs :math:`u`) driven by the controller.
        measured : sequence of int
            Indices (among the model's outputs :math:`y`) the controller reads.

        Returns
        -------
        UncertainLFT
            Inputs :math:`[w; \text{the other inputs}]`, outputs
            :math:`[z; \text{the other outputs}]`, states: the model's then the controller's.

        Raises
        ------
        InputError
            Bad or repeated indices, a controller of the wrong size, an ill-posed loop.
        """
        from .plant import GeneralizedPlant, lft_matrices

        u_idx = _indices("control", control, self.n_inputs)
        y_idx = _indices("measured", measured, self.n_outputs)
        q = self.n_delta
        exo = [q + i for i in range(self.n_inputs) if i not in u_idx]
        perf = [q + i for i in range(self.n_outputs) if i not in y_idx]
        w_cols = list(range(q)) + exo
        z_rows = list(range(q)) + perf
        u_cols = [q + i for i in u_idx]
        y_rows = [q + i for i in y_idx]
        P = GeneralizedPlant.from_matrices(
            self.A,
            self.B[:, w_cols],
            self.B[:, u_cols],
            self.C[z_rows],
            self.C[y_rows],
            self.D[np.ix_(z_rows, w_cols)],
            self.D[np.ix_(z_rows, u_cols)],
            self.D[np.ix_(y_rows, w_cols)],
            self.D[np.ix_(y_rows, u_cols)],
        )
        return UncertainLFT(*lft_matrices(P, controller), self.sizes, self.names)


def _indices(name: str, values, size: int) -> list[int]:
    try:
        idx = [int(v) for v in values]
    except (TypeError, ValueError):
        raise InputError(f"{name}: expected a sequence of indices, got {values!r}") from None
    if not idx or len(set(idx)) != len(idx) or min(idx) < 0 or max(idx) >= size:
        raise InputError(f"{name}: expected distinct indices in 0..{size - 1}, got {idx}")
    return idx


def second_order_model(
    mass,
    damping,
    stiffness,
    inputs,
    displacement_outputs,
    velocity_outputs=None,
    feedthrough=None,
    terms: Mapping[str, Mapping[str, np.ndarray]] | None = None,
) -> UncertainModel:
    r"""An uncertain structural model :math:`M(\delta)\ddot q + D(\delta)\dot q + K(\delta) q = F(\delta) u`,
    :math:`y = C_q(\delta) q + C_v(\delta)\dot q + D_{yu} u`, in the state :math:`x = [q; \dot q]`.

    The descriptor form is :math:`E = \operatorname{diag}(I, M)`,
    :math:`A = \begin{bmatrix} 0 & I \\ -K & -D \end{bmatrix}`,
    :math:`B = \begin{bmatrix} 0 \\ F \end{bmatrix}`, :math:`C = [C_q, C_v]`, so the mass
    matrix's inverse is never formed with :math:`\delta` in it: :meth:`UncertainModel.lft`
    keeps the rational dependence exact.

    Parameters
    ----------
    mass, damping, stiffness : ndarray, shape (n_dof, n_dof)
        Nominal :math:`M_0` (invertible), :math:`D_0`, :math:`K_0`.
    inputs : ndarray, shape (n_dof, m)
        Nominal input map :math:`F_0` (control and disturbance columns alike; choose which are
        control when closing the loop, :meth:`UncertainLFT.close`).
    displacement_outputs : ndarray, shape (p, n_dof)
        :math:`C_q`.
    velocity_outputs : ndarray, shape (p, n_dof), optional
        :math:`C_v` (zero when omitted).
    feedthrough : ndarray, shape (p, m), optional
        :math:`D_{yu}` (zero when omitted).
    terms : mapping name -> mapping, optional
        Each parameter's parts, with keys among ``"mass"``, ``"damping"``, ``"stiffness"``,
        ``"inputs"``, ``"displacement_outputs"``, ``"velocity_outputs"`` (for
        :math:`\delta_i \in [-1, 1]`, so a part is the half-width of the change).

    Returns
    -------
    UncertainModel

    Raises
    ------
    InputError
        Shapes that do not match, an unknown key, or no terms.

    Examples
    --------
    A mass on a spring with ±10 % stiffness:

    >>> from smartbeam_rs.uncertain_lft import second_order_model
    >>> model = second_order_model([[1.0]], [[0.1]], [[4.0]], [[1.0]], [[1.0]],
    ...                            terms={"k": {"stiffness": [[0.4]]}})
    >>> model.lft().sizes
    (1,)
    """
    M = real_matrix("mass", mass)
    ndof = M.shape[0]
    if M.shape != (ndof, ndof):
        raise InputError(f"mass: must be square, got shape {M.shape}")
    Dm = real_matrix("damping", damping, (ndof, ndof))
    K = real_matrix("stiffness", stiffness, (ndof, ndof))
    F = real_matrix("inputs", inputs, (ndof, None))
    Cq = real_matrix("displacement_outputs", displacement_outputs, (None, ndof))
    p, m = Cq.shape[0], F.shape[1]
    Cv = (
        np.zeros((p, ndof))
        if velocity_outputs is None
        else real_matrix("velocity_outputs", velocity_outputs, (p, ndof))
    )
    Dyu = np.zeros((p, m)) if feedthrough is None else real_matrix("feedthrough", feedthrough, (p, m))
    shapes = {
        "mass": (ndof, ndof),
        "damping": (ndof, ndof),
        "stiffness": (ndof, ndof),
        "inputs": (ndof, m),
        "displacement_outputs": (p, ndof),
        "velocity_outputs": (p, ndof),
    }

    Z, eye = np.zeros((ndof, ndof)), np.eye(ndof)
    A0 = np.block([[Z, eye], [-K, -Dm]])
    B0 = np.vstack([np.zeros((ndof, m)), F])
    E0 = np.block([[eye, Z], [Z, M]])
    if not terms:
        raise InputError("terms: at least one uncertain parameter is needed")
    affine = []
    for name, parts in terms.items():
        if not isinstance(parts, Mapping):
            raise InputError(f"terms[{name!r}]: expected a mapping of parts, got {type(parts).__name__}")
        unknown = set(parts) - set(shapes)
        if unknown:
            raise InputError(
                f"terms[{name!r}]: unknown parts {sorted(unknown)}; expected some of {sorted(shapes)}"
            )
        got = {
            key: real_matrix(f"terms[{name!r}][{key!r}]", parts[key], shape)
            if key in parts
            else np.zeros(shape)
            for key, shape in shapes.items()
        }
        Ai = np.block([[Z, Z], [-got["stiffness"], -got["damping"]]])
        Bi = np.vstack([np.zeros((ndof, m)), got["inputs"]])
        Ci = np.hstack([got["displacement_outputs"], got["velocity_outputs"]])
        Ei = np.block([[Z, Z], [Z, got["mass"]]])
        affine.append(AffineTerm(str(name), A=Ai, B=Bi, C=Ci, E=Ei))
    return UncertainModel(A0, B0, np.hstack([Cq, Cv]), Dyu, tuple(affine), E=E0)


def relative_mdk_model(
    mass,
    damping,
    stiffness,
    inputs,
    displacement_outputs,
    velocity_outputs=None,
    *,
    m: float = 0.25,
    d: float = 0.25,
    k: float = 0.25,
) -> UncertainModel:
    r"""The matrix-level uncertainty of the authors' later work:
    :math:`M = M_0(1 + m\,\delta_M)`, :math:`D = D_0(1 + d\,\delta_D)`, :math:`K = K_0(1 + k\,\delta_K)`.

    A relative width of 0 leaves that matrix certain (no block). Each remaining parameter is a
    repeated real block of size :math:`\operatorname{rank}` of its matrix (``n_dof`` for a
    nonsingular one). :math:`m < 1` keeps :math:`M` positive definite in the box.

    Parameters
    ----------
    mass, damping, stiffness, inputs, displacement_outputs, velocity_outputs
        As in :func:`second_order_model`.
    m, d, k : float
        Relative half-widths (``0.25`` is ±25 %), each in ``[0, 1)``.

    Returns
    -------
    UncertainModel
        Parameters named ``"mass"``, ``"damping"``, ``"stiffness"`` (those with a nonzero width).

    Raises
    ------
    InputError
        A width outside ``[0, 1)``, or all widths zero.
    """
    widths = {}
    for name, value in (("m", m), ("d", d), ("k", k)):
        try:
            widths[name] = float(value)
        except (TypeError, ValueError):
            raise InputError(f"{name}: must be a real number, got {value!r}") from None
        if not 0.0 <= widths[name] < 1.0:
            raise InputError(f"{name}: relative half-width must be in [0, 1), got {value!r}")
    M = real_matrix("mass", mass)
    Dm = real_matrix("damping", damping)
    K = real_matrix("stiffness", stiffness)
    terms = {}
    for name, width, nominal in (
        ("mass", widths["m"], M),
        ("damping", widths["d"], Dm),
        ("stiffness", widths["k"], K),
    ):
        if width > 0 and np.any(nominal):
            terms[name] = {name: width * nominal}
    if not terms:
        raise InputError("m, d, k: at least one relative width must be positive (on a nonzero matrix)")
    return second_order_model(M, Dm, K, inputs, displacement_outputs, velocity_outputs, terms=terms)
