r"""H∞ weights and the two-port generalized plant of the beam (paper §7, eqs. 17–18, 30–32).

Each weight is diagonal with biproper first-order elements

.. math::

    w_i(s) = \frac{h_i s + \ell_i \omega_i}{s + \omega_i}, \qquad
    w_i(0) = \ell_i, \quad w_i(\infty) = h_i,

realised as :math:`\dot x_i = -\omega_i x_i + \omega_i v_i`, :math:`w_i = (\ell_i - h_i) x_i
+ h_i v_i`. The generalized plant (Figure 9) is

.. math::

    \dot x_F = A x_F + G\, d_w + B u, \quad d_w = W_d d, \quad u_w = W_u u, \quad
    y_{Fw} = W_y J x_F, \quad y_n = C x_F + W_n n,

with :math:`z = [u_w; y_{Fw}]`, :math:`w = [d; n]`, :math:`y = y_n`, :math:`u = u_K`
(eq. 21) and states :math:`[x_F; x_u; x_{yF}; x_n; x_d]` (eq. 31); :math:`J` picks the
nodal displacements. Its matrices are those of eq. 32:
:math:`D_{11} = 0`, :math:`D_{12} = [D_u; 0]`, :math:`D_{21} = [0, D_n]`, :math:`D_{22} = 0`.

The paper does not print its weights (Figure 10 shows their Bode plots only), so
:meth:`Weights.paper` is our own choice, made in the same spirit and documented there.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt
import scipy.linalg

from ._validate import positive_number, real_matrix, real_vector
from .errors import InputError
from .noise import PAPER_NOISE_FLOOR
from .plant import DESIGN_OUTPUTS, GeneralizedPlant

#: The four weights of :class:`Weights`, in their order of Figure 7.
WEIGHT_NAMES = ("W_d", "W_u", "W_n", "W_y")


@dataclass(frozen=True, eq=False)
class DiagonalWeight:
    r"""Diagonal weight with biproper first-order elements :math:`(h s + \ell\omega)/(s + \omega)`.

    Parameters
    ----------
    low : array_like, shape (k,)
        Gains at zero frequency :math:`\ell_i` (> 0).
    high : array_like, shape (k,)
        Gains at infinite frequency :math:`h_i` (> 0: biproper, so that ``D12``/``D21``
        keep full rank).
    corner : array_like, shape (k,)
        Pole frequencies :math:`\omega_i` in rad/s (> 0).

    Raises
    ------
    InputError
        Mismatched lengths or non-positive values.
    """

    low: np.ndarray
    high: np.ndarray
    corner: np.ndarray

    if TYPE_CHECKING:  # the arguments are array_like (a scalar too); __post_init__ stores vectors

        def __init__(self, low: npt.ArrayLike, high: npt.ArrayLike, corner: npt.ArrayLike) -> None: ...

    def __post_init__(self):
        low = real_vector("low", np.atleast_1d(self.low))
        k = low.size
        high, corner = (
            real_vector(name, np.atleast_1d(value))
            for name, value in (("high", self.high), ("corner", self.corner))
        )
        for name, value in (("high", high), ("corner", corner)):
            if value.size not in (1, k):
                raise InputError(f"{name}: expected 1 or {k} entries (like low), got {value.size}")
        high = np.broadcast_to(high, (k,)).copy()
        corner = np.broadcast_to(corner, (k,)).copy()
        for name, value in (("low", low), ("high", high), ("corner", corner)):
            if np.any(value <= 0):
                raise InputError(f"{name}: every entry must be > 0, got {value}")
        object.__setattr__(self, "low", low)
        object.__setattr__(self, "high", high)
        object.__setattr__(self, "corner", corner)

    @classmethod
    def uniform(cls, size: int, low: float, high: float, corner: float) -> DiagonalWeight:
        """The same element on ``size`` channels."""
        if not isinstance(size, int) or size < 1:
            raise InputError(f"size: must be a positive integer, got {size!r}")
        return cls(np.full(size, float(low)), np.full(size, float(high)), np.full(size, float(corner)))

    @property
    def size(self) -> int:
        """Number of channels (and of states)."""
        return self.low.size

    @property
    def matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(A, B, C, D)`` of the diagonal realisation."""
        return (
            np.diag(-self.corner),
            np.diag(self.corner),
            np.diag(self.low - self.high),
            np.diag(self.high),
        )

    def matched(self, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        r"""``(A, B, C, D)`` of the discrete element at sample time ``dt`` by pole–zero
        matching: pole :math:`p = e^{-\omega T}`, zero :math:`z_0 = e^{-\ell\omega T/h}`,
        the gain :math:`\ell` kept at DC,

        .. math::

            w_i(z) = k\,\frac{z - z_0}{z - p}, \quad k = \ell\,\frac{1 - p}{1 - z_0},

        realised as :math:`x_{k+1} = p x_k + (1 - p) v_k`,
        :math:`w_k = k\frac{p - z_0}{1 - p} x_k + k v_k`. A weight is a specification on the
        frequency axis; below the Nyquist frequency this keeps its shape (the zero-order
        hold of a weight whose corner is near or above it does not: it prices the jumps of
        a held signal, e.g. ×3.6 on the voltage at 500 Hz for the paper's :math:`W_u` at
        5 kHz).

        Parameters
        ----------
        dt : float
            Sample time :math:`T` (s).

        Returns
        -------
        tuple of ndarray
            ``(A, B, C, D)``, diagonal, acting per sample.

        Raises
        ------
        InputError
            ``dt`` is not a positive number.

        Examples
        --------
        >>> import smartbeam_rs as sb
        >>> A, B, C, D = sb.DiagonalWeight(low=1.0, high=10.0, corner=100.0).matched(1e-3)
        >>> round(float(A[0, 0] + 0.0), 4), round(float(C[0, 0] * B[0, 0] / (1 - A[0, 0]) + D[0, 0]), 12)
        (0.9048, 1.0)
        """
        T = positive_number("dt", dt)
        p = np.exp(-self.corner * T)
        z0 = np.exp(-self.low * self.corner * T / self.high)
        k = self.low * (1.0 - p) / (1.0 - z0)
        return np.diag(p), np.diag(1.0 - p), np.diag(k * (p - z0) / (1.0 - p)), np.diag(k)

    def response(self, omega) -> np.ndarray:
        """Complex frequency response of each element, shape ``(len(omega), k)``."""
        s = 1j * real_vector("omega", np.atleast_1d(omega))[:, None]
        return (self.high * s + self.low * self.corner) / (s + self.corner)


@dataclass(frozen=True, eq=False)
class Weights:
    r"""The four H∞ weights of Figure 7: :math:`W_d` (disturbances), :math:`W_u` (control),
    :math:`W_n` (noise), :math:`W_y` (outputs).

    Attributes
    ----------
    W_d : DiagonalWeight
        One element per disturbance channel (nodal force or moment): the load spectrum.
    W_u : DiagonalWeight
        One per actuator: the price of voltage.
    W_n : DiagonalWeight
        One per measurement: the sensor-noise level.
    W_y : DiagonalWeight
        One per performance output: the performance requirement.
    performance : ndarray, shape (n_performance, n_states), optional
        The performance outputs :math:`J x_F` the weights were sized for (see
        :meth:`for_plant`); :func:`generalized_plant` uses it when it is given no
        ``performance`` of its own. Default: none (the plant's displacement map).
    """

    W_d: DiagonalWeight
    W_u: DiagonalWeight
    W_n: DiagonalWeight
    W_y: DiagonalWeight
    performance: np.ndarray | None = None

    def __post_init__(self):
        for name in WEIGHT_NAMES:
            if not isinstance(getattr(self, name), DiagonalWeight):
                raise InputError(
                    f"{name}: expected a DiagonalWeight, got {type(getattr(self, name)).__name__}"
                )
        if self.performance is not None:
            J = real_matrix("performance", self.performance, (self.W_y.size, None))
            object.__setattr__(self, "performance", J)

    @classmethod
    def paper(
        cls,
        n_disturbances: int = 8,
        n_inputs: int = 4,
        n_outputs: int = 4,
        n_performance: int = 4,
        moment_scale: float = 0.01,
    ) -> Weights:
        r"""Our weights for the paper's beam (the paper prints only their Bode plots).

        Signals are normalised so that γ < 1 means every requirement is met:

        * :math:`W_d` — the load spectrum: 1 N on the force channels up to 2 kHz, rolling
          off to 5 % at high frequency, so the wind's quasi-static gusts and the
          resonances up to the second mode (1 kHz) are in band. The disturbance channels
          follow the FE DOF order ``[w₁, ψ₁, w₂, ψ₂, …]``; the moment channels get
          ``moment_scale`` (0.01 N·m, the order of the couple a pressure load puts on a
          node of a 75 mm element) — a 1 N·m moment would dwarf the wind on this beam.
        * :math:`W_u` — voltage: :math:`1/500` V⁻¹ at low frequency (the actuator limit),
          growing ×20 beyond 3 kHz, so the controller rolls off above the modes it damps.
        * :math:`W_n` — sensor noise: 5e−7 m flat below 5 kHz (the floor of
          :meth:`~smartbeam_rs.Noise.paper`, ±1 % of the §5 amplitude 5e−5 m), rising ×10
          at high frequency where the FE model (4 elements) is unreliable.
        * :math:`W_y` — performance: :math:`1/(5\,\mu m)` on each nodal displacement
          from DC up to just below the first mode (corner 150 Hz; the mode is at
          162 Hz), rolling off to 1/(1 cm) at high frequency. The loads of §5 are mostly
          quasi-static — the constant load, and the wind's gusts, whose spectrum lies
          far below 162 Hz — so the requirement must hold at DC: a tip load of 1 N
          deflects the free end by 17 µm statically, so γ ≈ 1 asks for roughly a
          tenfold cut of the quasi-static response and, through the same weight, for
          heavy damping of the first resonance (50× the static gain at 1 % damping).

        Why the low-frequency band decides: a :math:`W_y` that only asks for damping
        (e.g. 1/(100 µm), which the open loop already meets at DC) leaves the controller
        free to trade quasi-static performance for noise rejection, and the optimum then
        *increases* the static deflection (by ≈ 55 % with such weights) while damping the
        resonance — a 96 % cut of the resonant sine response but a worse step and wind
        response. Requiring the cut at DC against a sensor-noise level that makes it
        affordable (the noise → error channel :math:`W_y W_n \approx 0.1`) gives large
        reductions under all three loads.

        With these the full-order optimum on the paper's beam is γ ≈ 0.78 (the paper,
        with its unpublished weights, reports 0.074). Under the three loads of
        :mod:`smartbeam_rs.loads` and :meth:`~smartbeam_rs.Noise.paper` the free-end
        peak and RMS drop by ≈ 90 % or more, with at most ≈ 55 V on the actuators
        (``benches/paper_results.py``).

        Each has one state per channel, so the generalized plant of the 16-state beam
        has order 16 + 8 + 4 + 4 + 4 = 36, like the paper's.

        Parameters
        ----------
        n_disturbances, n_inputs, n_outputs, n_performance : int
            Channel counts (the paper's beam: 8, 4, 4, 4).
        moment_scale : float
            Size of the moment channels (every second disturbance) relative to the forces.
        """
        two_pi = 2.0 * np.pi
        load = np.ones(n_disturbances)
        load[1::2] = positive_number("moment_scale", moment_scale)
        return cls(
            W_d=DiagonalWeight(low=load, high=0.05 * load, corner=two_pi * 2000.0),
            W_u=DiagonalWeight.uniform(n_inputs, low=1.0 / 500.0, high=20.0 / 500.0, corner=two_pi * 3000.0),
            W_n=DiagonalWeight.uniform(
                n_outputs, low=PAPER_NOISE_FLOOR, high=10.0 * PAPER_NOISE_FLOOR, corner=two_pi * 5000.0
            ),
            W_y=DiagonalWeight.uniform(n_performance, low=1.0 / 5e-6, high=1e2, corner=two_pi * 150.0),
        )

    @classmethod
    def for_plant(
        cls,
        plant,
        v_max: float = 500.0,
        noise=None,
        band: float | None = None,
        target: float = 0.1,
        performance="tip",
    ) -> Weights:
        r"""Weights sized from the plant itself: :meth:`paper`'s reasoning, for any beam.

        Let :math:`\lambda_i = -\zeta_i\omega_i \pm j\omega_i\sqrt{1-\zeta_i^2}` be the
        plant's modes (eigenvalues of ``A``), :math:`J` the performance outputs, and
        :math:`S = \mathrm{diag}(s_j)` the unit load on each disturbance channel:
        :math:`s_j = 1` N on a force and :math:`\ell/12` N·m on a moment (the couple a
        1 N load spread over an element of the mean node spacing :math:`\ell` puts on its
        node). With the static gains :math:`H_0 = -CA^{-1}GS`, :math:`H_{J,0} = -JA^{-1}GS`:

        * **Controllable modes.** The actuators control mode :math:`i` when its peak gain
          from the voltages to :math:`J`, :math:`h_i = \|R_i\|/(\zeta_i\omega_i)` with the
          residue :math:`R_i = J v_i w_i^H B / (w_i^H v_i)`, is at least 10 % of the largest
          :math:`h_i` (modes the patches barely reach, or whose response at :math:`J` is
          small, do not count). ``band`` defaults to :math:`1.25\,f_c`, :math:`f_c` the
          highest controllable mode (Hz).
        * :math:`W_y` — per performance output :math:`k`: :math:`1/(t\,y_{0,k})` up to
          ``band``, rolling off to :math:`1/2000` of that, with
          :math:`y_{0,k} = \|(H_{J,0})_k\|_2` the uncontrolled static response to the unit
          loads and :math:`t` = ``target``: γ ≈ 1 asks for the quasi-static response (the
          part below the first mode, where step and wind loads live) to drop to
          ``target`` of its uncontrolled level, and through the same weight for heavy
          damping of the controllable resonances.
        * :math:`W_d` — :math:`s_j` up to the load band :math:`f_d = 2 f_{next}`,
          :math:`f_{next}` the first mode above ``band`` (``2·band`` without one), then 5 %:
          the loads excite every mode the controller acts on and the first it must not
          spill over into.
        * :math:`W_u` — :math:`1/v_{max}` up to :math:`1.5 f_d`, rising ×20: full voltage
          is affordable in the load band, expensive above, so the controller rolls off.
        * :math:`W_n` — per measurement :math:`i`: :math:`\alpha + \rho\,\|(H_0)_i\|_2`
          (``noise.absolute`` plus ``noise.relative`` of the uncontrolled output level)
          up to :math:`2.5 f_d`, rising ×10 where the model is no longer trusted.

        On the paper's beam the first two modes count (the second's peak gain at the free
        end is 15 % of the first's, the third's 5 %): band 1.27 kHz, :math:`f_d` = 5.7 kHz
        (twice the third mode), :math:`W_u` and :math:`W_n` corners 8.6 and 14.3 kHz —
        higher than the corners :meth:`paper` picked by hand (150 Hz; 2, 3, 5 kHz), with
        one performance channel instead of four; its designs cut the free-end response
        at least as much under the three loads of §5 (``benches/any_beam.py``).

        Parameters
        ----------
        plant : Plant
            The beam (``A``, ``B``, ``G``, ``C``); stable (a rigid-body mode has an
            unbounded static response: build the plant with ``rigid_modes=False``).
        v_max : float
            Actuator voltage limit (V).
        noise : Noise, optional
            Sensor noise, in the units of the measurements. Default :meth:`Noise.paper`.
        band : float, optional
            Performance band (Hz); default from the controllable modes as above.
        target : float
            Quasi-static response asked for, as a fraction of the uncontrolled one.
        performance : {"tip", "displacement"} or ndarray, shape (r, n_states)
            The performance outputs :math:`J`: the reference point (``plant.tip_map``:
            the free end, or the midspan node), every node (``plant.displacement_map``),
            or any matrix. The weights carry it (:attr:`performance`).

        Returns
        -------
        Weights

        Raises
        ------
        InputError
            Non-positive ``v_max``, ``band`` or ``target``, a noise without any level, an
            unknown ``performance``, a plant with poles on or right of the imaginary axis,
            or without oscillatory modes.

        Examples
        --------
        >>> import smartbeam_rs as sb
        >>> plant = sb.Beam.paper().assemble().plant()
        >>> W = sb.Weights.for_plant(plant)
        >>> P = sb.generalized_plant(plant, W)   # z = [u_w; the weighted free end]
        """
        from .noise import Noise

        v_max = positive_number("v_max", v_max)
        target = positive_number("target", target)
        noise = Noise.paper() if noise is None else noise
        if not isinstance(noise, Noise):
            raise InputError(f"noise: expected a Noise, got {type(noise).__name__}")
        if noise.relative == 0 and noise.absolute == 0:
            raise InputError("noise: needs a nonzero relative or absolute level (W_n must be > 0)")
        A, B, G, C = (np.asarray(getattr(plant, name), dtype=float) for name in ("A", "B", "G", "C"))
        J = _performance_rows(plant, performance)
        lam, right = scipy.linalg.eig(A)
        if np.max(lam.real) >= 0:
            raise InputError(
                "plant: has poles on or right of the imaginary axis (rigid-body modes?), so the "
                "uncontrolled level is unbounded; use fe.plant(n_modes=r, rigid_modes=False)"
            )
        modes = np.flatnonzero(lam.imag > 0)
        if modes.size == 0:
            raise InputError("plant: has no oscillatory modes to size the weights from")
        modes = modes[np.argsort(np.abs(lam[modes]))]
        left = np.linalg.inv(right)  # rows: left eigenvectors w_iᴴ normalised to w_iᴴ v_i = 1
        peak = np.array(
            [np.linalg.norm(np.outer(J @ right[:, i], left[i] @ B)) / -lam[i].real for i in modes]
        )
        hz = np.abs(lam[modes]) / (2 * np.pi)
        controllable = hz[peak >= 0.1 * peak.max()] if peak.max() > 0 else hz[:1]
        band = 1.25 * controllable.max() if band is None else positive_number("band", band)
        above = hz[hz > band]
        load_band = 2.0 * (above[0] if above.size else band)

        scale = np.ones(G.shape[1])
        units = getattr(plant, "disturbance_units", None)
        if units is not None:
            spacing = np.diff(np.concatenate([[0.0], np.sort(np.asarray(plant.node_positions, dtype=float))]))
            moment = np.array([u == "N·m" for u in units])
            scale[moment] = spacing.mean() / 12.0 if spacing.size else 1.0
        static = np.linalg.solve(A, G * scale)
        level_y = np.linalg.norm(J @ static, axis=1)
        level_n = np.linalg.norm(C @ static, axis=1)
        two_pi = 2.0 * np.pi
        return cls(
            W_d=DiagonalWeight(low=scale, high=0.05 * scale, corner=two_pi * load_band),
            W_u=DiagonalWeight.uniform(
                B.shape[1], low=1.0 / v_max, high=20.0 / v_max, corner=two_pi * 1.5 * load_band
            ),
            W_n=DiagonalWeight(
                low=noise.absolute + noise.relative * level_n,
                high=10.0 * (noise.absolute + noise.relative * level_n),
                corner=two_pi * 2.5 * load_band,
            ),
            W_y=DiagonalWeight(
                low=1.0 / (target * level_y), high=5e-4 / (target * level_y), corner=two_pi * band
            ),
            performance=J,
        )

    @property
    def n_states(self) -> int:
        """Total number of weight states."""
        return self.W_d.size + self.W_u.size + self.W_n.size + self.W_y.size

    def bode(self, omega) -> dict[str, np.ndarray]:
        """Magnitudes of the diagonal elements (Figure 10).

        Parameters
        ----------
        omega : array_like
            Frequencies in rad/s.

        Returns
        -------
        dict
            ``{"W_d": |W_d(jω)|, "W_u": …, "W_n": …, "W_y": …}``, each of shape
            ``(len(omega), channels)``.
        """
        return {name: np.abs(getattr(self, name).response(omega)) for name in WEIGHT_NAMES}


def _performance_rows(plant, performance) -> np.ndarray:
    """The matrix :math:`J` named by ``performance`` (see :meth:`Weights.for_plant`)."""
    n = np.shape(plant.A)[0]
    if isinstance(performance, str):
        if performance == "tip":
            return np.asarray(plant.tip_map, dtype=float)
        if performance == "displacement":
            return np.asarray(plant.displacement_map, dtype=float)
        raise InputError(f"performance: must be 'tip', 'displacement' or a matrix, got {performance!r}")
    return real_matrix("performance", performance, (None, n))


def generalized_plant(plant, weights: Weights | None = None, performance=None) -> GeneralizedPlant:
    r"""The two-port generalized plant of the weighted beam (eqs. 30–32).

    Parameters
    ----------
    plant : Plant
        The beam (``A``, ``B``, ``G``, ``C``).
    weights : Weights, optional
        Default: :meth:`Weights.paper` sized for the plant.
    performance : ndarray, shape (r, n), optional
        The matrix :math:`J` of the performance outputs :math:`J x_F`. Default: the one
        the weights carry (:meth:`Weights.for_plant`), else the plant's displacement map
        (its measured outputs ``C`` if it has none).

    Returns
    -------
    GeneralizedPlant
        ``w = [d; n]`` (``n_disturbances + n_outputs``), ``u`` the voltages,
        ``z = [u_w; y_Fw]``, ``y`` the noisy measurements; states
        ``[x_F; x_u; x_yF; x_n; x_d]``.

    Raises
    ------
    InputError
        The weights' channel counts do not match the plant.

    Examples
    --------
    >>> import smartbeam_rs as sb
    >>> P = sb.generalized_plant(sb.Beam.paper().assemble().plant())
    >>> P.n_states, P.nw, P.nz, P.ny, P.nu
    (36, 12, 8, 4, 4)
    """
    A = np.asarray(plant.A, dtype=float)
    B = np.asarray(plant.B, dtype=float)
    G = np.asarray(plant.G, dtype=float)
    C = np.asarray(plant.C, dtype=float)
    n = A.shape[0]
    if performance is None and isinstance(weights, Weights) and weights.performance is not None:
        performance = weights.performance
    if performance is None:
        J = getattr(plant, "displacement_map", None)
        J = C if J is None or np.shape(J)[0] == 0 else np.asarray(J, dtype=float)
    else:
        J = real_matrix("performance", performance, (None, n))
    if weights is None:
        weights = Weights.paper(G.shape[1], B.shape[1], C.shape[0], J.shape[0])
    if not isinstance(weights, Weights):
        raise InputError(f"weights: expected a Weights, got {type(weights).__name__}")
    for name, size, what in (
        ("W_d", G.shape[1], "disturbance inputs"),
        ("W_u", B.shape[1], "actuators"),
        ("W_n", C.shape[0], "measurements"),
        ("W_y", J.shape[0], "performance outputs"),
    ):
        got = getattr(weights, name).size
        if got != size:
            raise InputError(f"weights: {name} has {got} channels but the plant has {size} {what}")
    blocks = {name: getattr(weights, name).matrices for name in WEIGHT_NAMES}
    kind = getattr(plant, "output_kind", None)
    return weighted_plant(A, B, G, C, J, blocks, weights, kind if kind in DESIGN_OUTPUTS else None)


def beam_blocks(P: GeneralizedPlant) -> tuple[np.ndarray, ...]:
    r"""``(A, B, G, C, J)`` of the beam inside a plant built by :func:`generalized_plant`
    (states ``[x_F; x_u; x_yF; x_n; x_d]``, the weights ``P.weights``), read off its blocks
    and checked by rebuilding ``P`` from them.

    Raises
    ------
    InputError
        ``P`` carries no :class:`Weights`, or is not laid out as :func:`generalized_plant`
        builds it with those weights.
    """
    weights = P.weights
    if not isinstance(weights, Weights):
        raise InputError("P: carries no Weights (sb.generalized_plant builds a plant that does)")
    sizes = [getattr(weights, name).size for name in WEIGHT_NAMES]
    n = P.n_states - sum(sizes)
    nq, nu = weights.W_d.size, weights.W_u.size
    if n <= 0 or P.nu != nu or P.nw != nq + weights.W_n.size or P.nz != nu + weights.W_y.size:
        raise InputError("P: its sizes do not match its weights' channels (not sb.generalized_plant's)")
    A, B, C = P.A[:n, :n], P.B2[:n], P.C2[:, :n]
    G = P.B1[:n, :nq] / weights.W_d.high[None, :]
    J = P.C1[nu:, :n] / weights.W_y.high[:, None]
    rebuilt = weighted_plant(A, B, G, C, J, {name: getattr(weights, name).matrices for name in WEIGHT_NAMES})
    for name in ("A", "B1", "B2", "C1", "C2", "D11", "D12", "D21", "D22"):
        ours, theirs = getattr(rebuilt, name), getattr(P, name)
        rows = np.max(np.abs(theirs), axis=1, keepdims=True, initial=0.0)  # the beam's rows are far larger
        if not np.all(np.abs(ours - theirs) <= 1e-12 * rows):
            raise InputError(
                f"P: its {name} is not the one sb.generalized_plant builds from its weights "
                "(to sample it whole, weights included: weight_method='zoh')"
            )
    return A, B, G, C, J


def weighted_plant(
    A, B, G, C, J, blocks: dict, weights: object = None, outputs: str | None = None
) -> GeneralizedPlant:
    r"""The interconnection of eqs. 30–32 for given beam and weight realisations.

    The same algebra holds in discrete time (a series connection of state-space systems
    has the same matrices at every step), so this builds both :func:`generalized_plant`
    (continuous blocks) and the sampled plant of :mod:`smartbeam_rs.digital` (the beam's
    zero-order-hold map and discrete weights).

    Parameters
    ----------
    A, B, G, C, J : ndarray
        The beam: state matrix, actuator and disturbance input maps, measurement and
        performance output maps.
    blocks : dict
        ``{"W_d": (A, B, C, D), "W_u": …, "W_n": …, "W_y": …}``, each weight's realisation.
    weights : Weights, optional
        Kept on the result (``GeneralizedPlant.weights``).
    outputs : str, optional
        The beam's measurement kind, kept on the result (``GeneralizedPlant.outputs``).

    Returns
    -------
    GeneralizedPlant
        States ``[x_F; x_u; x_yF; x_n; x_d]``.
    """
    n = A.shape[0]
    Ad, Bd, Cd, Dd = blocks["W_d"]
    Au, Bu, Cu, Du = blocks["W_u"]
    An, Bn, Cn, Dn = blocks["W_n"]
    Ay, By, Cy, Dy = blocks["W_y"]
    nd, nu, nn, ny_ = Ad.shape[0], Au.shape[0], An.shape[0], Ay.shape[0]
    nq, p, r = G.shape[1], C.shape[0], J.shape[0]
    Z = np.zeros
    # states [x_F; x_u; x_yF; x_n; x_d]
    A1 = scipy.linalg.block_diag(A, Au, Ay, An, Ad)
    A1[:n, n + nu + ny_ + nn :] = G @ Cd
    A1[n + nu : n + nu + ny_, :n] = By @ J
    B1 = np.vstack(
        [
            np.hstack([G @ Dd, Z((n, nn))]),
            Z((nu, nq + nn)),
            Z((ny_, nq + nn)),
            np.hstack([Z((nn, nq)), Bn]),
            np.hstack([Bd, Z((nd, nn))]),
        ]
    )
    B2 = np.vstack([B, Bu, Z((ny_ + nn + nd, nu))])
    C1 = np.vstack(
        [
            np.hstack([Z((nu, n)), Cu, Z((nu, ny_ + nn + nd))]),
            np.hstack([Dy @ J, Z((r, nu)), Cy, Z((r, nn + nd))]),
        ]
    )
    C2 = np.hstack([C, Z((p, nu + ny_)), Cn, Z((p, nd))])
    D11 = Z((nu + r, nq + nn))
    D12 = np.vstack([Du, Z((r, nu))])
    D21 = np.hstack([Z((p, nq)), Dn])
    return GeneralizedPlant.from_matrices(
        A1, B1, B2, C1, C2, D11, D12, D21, Z((p, nu)), weights=weights, outputs=outputs
    )
