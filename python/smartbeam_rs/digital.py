r"""Digital implementation: the sampled-data loop of a controller run at a fixed rate.

**Sampling the plant.** A DSP running every :math:`T` seconds sees the beam through its
converters: the input held over each sample (zero-order hold), the output sampled. For
inputs held over the sample the map is exact,

.. math::

    x_{k+1} = \Phi x_k + \Gamma_1 w_k + \Gamma_2 u_k, \qquad
    \Phi = e^{AT}, \quad [\Gamma_1\ \Gamma_2] = \int_0^T e^{As}\,ds\,[B_1\ B_2],

(the outputs are the continuous ones at :math:`t = kT`). The weights of a weighted beam are
not physics but a specification on the frequency axis: by default each is mapped by
pole–zero matching, which keeps its shape below the Nyquist frequency, while the beam is
held and sampled exactly (``weight_method`` of :func:`sampled_generalized_plant`; holding
the weights too prices the jumps of the held voltage and noise, which at 5 kHz makes the
paper's problem three times harder: a discrete full-order optimum of 2.70 instead of 1.14).
A computation delay of
:math:`\delta` whole samples adds :math:`\delta n_u` states: the commands
:math:`q_1, \dots, q_\delta` wait in a shift register, the plant gets
:math:`u_k = q_{1,k}`, :math:`q_{i,k+1} = q_{i+1,k}` and the controller's command
enters :math:`q_{\delta,k+1} = u^{cmd}_k` (:func:`sampled_generalized_plant`).

**The sampled-data loop.** With the discrete controller :math:`(A_K, B_K, C_K, D_K)` the
loop is :math:`F_l(P_d, K_d)` at rate :math:`1/T`; it is stable iff the spectral radius
of its state matrix is below one (:func:`sampled_loop_matrix` on the unweighted plant),
and its discrete :math:`\|T_{zw}\|_\infty` on the unit circle measures performance
(:func:`smartbeam_rs.hinf_norm` with ``dt``).

**Discrete fixed-order synthesis through the Cayley transform.** The bilinear map
:math:`z = (1 + s)/(1 - s)` takes the imaginary axis onto the unit circle and the left
half plane onto the unit disk, so for a discrete system :math:`(A, B, C, D)` with
:math:`M = I + A` invertible, :math:`G_c(s) = G((1 + s)/(1 - s))` is

.. math::

    A_c = M^{-1}(A - I),\quad B_c = \sqrt2 M^{-1}B,\quad C_c = \sqrt2 C M^{-1},\quad
    D_c = D - C M^{-1} B,

with the same :math:`\|\cdot\|_\infty` and the same stability. The substitution commutes
with the LFT (:math:`F_l(P, K)(z) = F_l(P(z), K(z))` pointwise), so a continuous
controller :math:`K_c` of order :math:`k` for :math:`P_c` maps back to a discrete one of
the same order, :math:`K_d(z) = K_c((z - 1)/(z + 1))`
(:math:`A_d = (I - A_c)^{-1}(I + A_c)`, :math:`B_d = \sqrt2 (I - A_c)^{-1}B_c`,
:math:`C_d = \sqrt2 C_c(I - A_c)^{-1}`, :math:`D_d = D_c + C_c(I - A_c)^{-1}B_c`), with
:math:`\|F_l(P_d, K_d)\|_\infty = \|F_l(P_c, K_c)\|_\infty` and the loop stable in both
or in neither: :func:`smartbeam_rs.hifoo` with ``dt`` runs the continuous machinery on
:math:`P_c` and certifies the result by the discrete norm of :math:`F_l(P_d, K_d)`.
"""

from __future__ import annotations

import dataclasses
import math
import time
import warnings
from concurrent.futures import Executor
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.linalg

from . import _core
from ._executor import run_chunks
from ._validate import integer, positive_number
from .controller import Controller, as_controller
from .design import CERTIFY_TOL, HinfDesign, certifies
from .discrete import discretize
from .errors import InputError, NumericalError
from .loads import Load
from .norms import hinf_norm
from .plant import GeneralizedPlant, Plant, lft_matrices
from .progress import as_callback
from .weights import WEIGHT_NAMES, beam_blocks, weighted_plant

#: The rates of :func:`sample_rate_study` by default (Hz).
DEFAULT_RATES = (1e3, 2e3, 5e3, 1e4, 2e4, 5e4)


#: How :func:`sampled_generalized_plant` discretizes the weights of a weighted beam.
WEIGHT_METHODS = ("matched", "zoh")


def _check_weight_method(weight_method) -> None:
    """Refuses a ``weight_method`` not in :data:`WEIGHT_METHODS`, by name."""
    if weight_method not in WEIGHT_METHODS:
        raise InputError(f"weight_method: must be one of {WEIGHT_METHODS}, got {weight_method!r}")


def sampled_generalized_plant(
    P: GeneralizedPlant, dt: float, delay: int = 1, weight_method: str = "matched"
) -> GeneralizedPlant:
    r"""The sampled plant at ``dt``: the beam by its exact zero-order hold, the weights by
    ``weight_method``, ``delay`` samples of computation delay as extra states (module docs).

    Parameters
    ----------
    P : GeneralizedPlant
        Continuous-time.
    dt : float
        Sample time :math:`T` (s).
    delay : int, default 1
        Whole samples :math:`\delta \ge 0` between sampling ``y`` and applying ``u``.
    weight_method : {"matched", "zoh"}
        ``"matched"`` (default): for a plant built by :func:`smartbeam_rs.generalized_plant`
        (it carries its :class:`~smartbeam_rs.Weights`), the beam is held and sampled
        exactly and each weight element is mapped by pole–zero matching
        (:meth:`~smartbeam_rs.DiagonalWeight.matched`), so that the discrete problem asks
        for what the continuous one does up to the Nyquist frequency; a plant without
        weights (``from_matrices``) has nothing to set apart and is sampled whole by ZOH.
        ``"zoh"``: the whole weighted plant held and sampled exactly, weights included —
        at rates near the weights' corners this prices the jumps of the held voltage and
        noise (×3.6 and ×4 at 500 Hz for :meth:`~smartbeam_rs.Weights.paper` at 5 kHz) and
        makes the problem much harder than the continuous one.

    Returns
    -------
    GeneralizedPlant
        The discrete plant (its matrices act per sample; states ``[x; q_1; …; q_δ]``).

    Raises
    ------
    InputError
        Bad ``dt``, ``delay`` or ``weight_method``; ``P`` carries weights but is not laid out
        as :func:`smartbeam_rs.generalized_plant` builds it (pass ``weight_method="zoh"``).

    Examples
    --------
    >>> import smartbeam_rs as sb
    >>> from smartbeam_rs.digital import sampled_generalized_plant
    >>> P = sb.GeneralizedPlant.from_matrices([[-1.0]], [[1.0]], [[1.0]], [[1.0]], [[1.0]],
    ...                                       [[0.0]], [[0.0]], [[0.0]])
    >>> Pd = sampled_generalized_plant(P, 0.1, delay=2)
    >>> Pd.A.shape, float(Pd.B2[-1, 0]), float(Pd.D12[0, 0])
    ((3, 3), 1.0, 0.0)
    """
    if not isinstance(P, GeneralizedPlant):
        raise InputError(f"P: expected a GeneralizedPlant, got {type(P).__name__}")
    dt = positive_number("dt", dt)
    delay = integer("delay", delay, minimum=0)
    _check_weight_method(weight_method)
    if weight_method == "matched" and P.weights is not None:
        A, B, G, C, J = beam_blocks(P)
        phi, gamma = _core.discretize(A, np.hstack([G, B]), dt, "zoh")
        blocks = {name: getattr(P.weights, name).matched(dt) for name in WEIGHT_NAMES}
        held = weighted_plant(
            phi, gamma[:, G.shape[1] :], gamma[:, : G.shape[1]], C, J, blocks, P.weights, P.outputs
        )
    else:
        nw = P.B1.shape[1]
        phi, gamma = _core.discretize(P.A, np.hstack([P.B1, P.B2]), dt, "zoh")
        held = GeneralizedPlant.from_matrices(
            phi, gamma[:, :nw], gamma[:, nw:], P.C1, P.C2, P.D11, P.D12, P.D21, P.D22, weights=P.weights
        )
    return _with_delay(held, delay)


def _with_delay(Pd: GeneralizedPlant, delay: int) -> GeneralizedPlant:
    """``Pd`` with ``delay`` samples between its controller's command and the plant's input:
    a shift register of ``delay·nu`` states (module docs)."""
    if delay == 0:
        return Pd
    n, nw, nu = Pd.A.shape[0], Pd.B1.shape[1], Pd.B2.shape[1]
    nq = delay * nu
    A = np.zeros((n + nq, n + nq))
    A[:n, :n] = Pd.A
    A[:n, n : n + nu] = Pd.B2  # u_k = q_1
    A[n : n + nq - nu, n + nu :] = np.eye(nq - nu)  # q_i ← q_{i+1}
    B1 = np.vstack([Pd.B1, np.zeros((nq, nw))])
    B2 = np.vstack([np.zeros((n + nq - nu, nu)), np.eye(nu)])  # q_δ ← u_cmd

    def through_delay(C, D):
        """The output map of ``[x; q]``: ``C x + D u`` with ``u = q_1``."""
        return np.hstack([C, D, np.zeros((C.shape[0], nq - nu))])

    return GeneralizedPlant.from_matrices(
        A,
        B1,
        B2,
        through_delay(Pd.C1, Pd.D12),
        through_delay(Pd.C2, Pd.D22),
        Pd.D11,
        np.zeros_like(Pd.D12),
        Pd.D21,
        np.zeros_like(Pd.D22),
        weights=Pd.weights,
    )


def _control_plant(plant: Plant) -> GeneralizedPlant:
    """``u → y`` of the beam as a generalized plant without performance channels."""
    n, m, p = plant.n_states, plant.nu, plant.ny
    return GeneralizedPlant.from_matrices(
        plant.A, np.zeros((n, 1)), plant.B, np.zeros((1, n)), plant.C,
        np.zeros((1, 1)), np.zeros((1, m)), np.zeros((p, 1)),
    )  # fmt: skip


def discrete_closed_loop(Pd: GeneralizedPlant, Kd) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(A, B, C, D)`` of :math:`F_l(P_d, K_d)` for a sampled plant and a discrete controller
    at the same rate (the LFT's algebra is the same as in continuous time)."""
    K = as_controller(Kd, "Kd")
    return lft_matrices(Pd, dataclasses.replace(K, dt=0.0))


def sampled_loop_matrix(plant: Plant, Kd, delay: int = 1) -> np.ndarray:
    r"""State matrix of the sampled-data loop of ``plant`` and the discrete controller
    ``Kd`` at its rate ``1/Kd.dt`` (plant ZOH, ``delay`` samples; no loads, no noise),
    states ``[x; q; x_K]``. The loop is stable iff its spectral radius is below 1.

    Raises
    ------
    InputError
        ``Kd`` is continuous-time or does not fit the plant.
    """
    K = as_controller(Kd, "Kd")
    if not K.dt:
        raise InputError("Kd: must be discrete-time (dt > 0); use sb.discretize")
    A, _, _, _ = discrete_closed_loop(sampled_generalized_plant(_control_plant(plant), K.dt, delay), K)
    return A


def spectral_radius(A) -> float:
    """:math:`\\max_i |\\lambda_i(A)|` (0 for an empty matrix)."""
    A = np.asarray(A, dtype=float)
    return float(np.max(np.abs(np.linalg.eigvals(A)), initial=0.0)) if A.size else 0.0


def _cayley(A, B, C, D):
    """``(A_c, B_c, C_c, D_c)`` of :math:`G((1 + s)/(1 - s))` (module docs), computed in the
    balanced coordinates of ``A`` (a diagonal similarity: structural models with weights
    are scaled over many decades, which the solves with :math:`I + A` would amplify)."""
    n = A.shape[0]
    if n == 0:
        return np.zeros((0, 0)), np.zeros((0, B.shape[1])), np.zeros((C.shape[0], 0)), D.copy()
    if np.min(np.abs(1.0 + np.linalg.eigvals(A))) <= 1e-10:
        raise NumericalError("a pole at (or next to) z = -1: the Cayley map is singular")
    _, (t, _) = scipy.linalg.matrix_balance(A, permute=False, separate=True)
    A, B, C = A * t[None, :] / t[:, None], B / t[:, None], C * t[None, :]
    M = np.eye(n) + A
    MinvB = np.linalg.solve(M, B)
    CMinv = np.linalg.solve(M.T, C.T).T
    Ac = np.linalg.solve(M, A - np.eye(n))
    return Ac, math.sqrt(2) * MinvB, math.sqrt(2) * CMinv, D - C @ MinvB


def cayley_plant(Pd: GeneralizedPlant) -> GeneralizedPlant:
    r"""The continuous plant :math:`P_c(s) = P_d((1 + s)/(1 - s))` of the module docs.

    Raises
    ------
    NumericalError
        A pole at :math:`z = -1` (:math:`I + A` singular).
    """
    nw, nz = Pd.B1.shape[1], Pd.C1.shape[0]
    D = np.block([[Pd.D11, Pd.D12], [Pd.D21, Pd.D22]])
    Ac, Bc, Cc, Dc = _cayley(Pd.A, np.hstack([Pd.B1, Pd.B2]), np.vstack([Pd.C1, Pd.C2]), D)
    return GeneralizedPlant.from_matrices(
        Ac, Bc[:, :nw], Bc[:, nw:], Cc[:nz], Cc[nz:],
        Dc[:nz, :nw], Dc[:nz, nw:], Dc[nz:, :nw], Dc[nz:, nw:], weights=Pd.weights,
    )  # fmt: skip


def controller_from_cayley(Kc: Controller, dt: float, name: str | None = None) -> Controller:
    r""":math:`K_d(z) = K_c((z - 1)/(z + 1))` with sample time ``dt`` (module docs).

    Raises
    ------
    NumericalError
        :math:`I - A_c` is singular (a controller pole at :math:`s = 1`, i.e. :math:`z = \infty`).
    """
    k = Kc.order
    N = np.eye(k) - Kc.A
    if k and np.min(np.abs(1.0 - np.linalg.eigvals(Kc.A))) <= 1e-10:
        raise NumericalError("the controller has a pole at s = 1 (z = ∞); it has no discrete counterpart")
    NinvB = np.linalg.solve(N, Kc.B) if k else np.zeros((0, Kc.ny))
    CNinv = np.linalg.solve(N.T, Kc.C.T).T if k else np.zeros((Kc.nu, 0))
    Ad = np.linalg.solve(N, np.eye(k) + Kc.A) if k else np.zeros((0, 0))
    return Controller(
        Ad, math.sqrt(2) * NinvB, math.sqrt(2) * CNinv, Kc.D + Kc.C @ NinvB, name=name or Kc.name, dt=dt
    )


def discrete_hifoo(
    P: GeneralizedPlant, order: int, dt: float, delay: int = 1, weight_method: str = "matched", **options
) -> HinfDesign:
    r"""Fixed-order discrete H∞ synthesis at rate ``1/dt`` (``sb.hifoo(P, order, dt=…)``).

    :math:`P` is sampled (:func:`sampled_generalized_plant` with ``weight_method``: the beam
    exactly, the delay as states),
    mapped to :math:`P_c` (:func:`cayley_plant`), designed on by the continuous
    :func:`smartbeam_rs.hifoo` (``options`` passed on; ``init``, if given, a discrete
    controller at ``dt``), and the controller mapped back (:func:`controller_from_cayley`).
    The result is certified by the discrete norm of :math:`F_l(P_d, K_d)`:
    ``closed_loop_norm`` is that value and must agree with the objective reached;
    ``info["discrete"]`` holds ``dt``, ``delay``, the loop's spectral radius and the
    continuous-side norm.
    """
    from .fixed_order import hifoo

    start = time.perf_counter()
    dt = positive_number("dt", dt)
    delay = integer("delay", delay, minimum=0)
    Pd = sampled_generalized_plant(P, dt, delay, weight_method)
    if options.get("init") is not None:
        init = as_controller(options["init"], "init")
        if not math.isclose(init.dt, dt, rel_tol=1e-12):
            raise InputError(f"init: with dt, a discrete controller at dt = {dt:g} s, got dt = {init.dt:g}")
        Ac, Bc, Cc, Dc = _cayley(init.A, init.B, init.C, init.D)
        options["init"] = Controller(Ac, Bc, Cc, Dc, name=init.name)
    design = hifoo(cayley_plant(Pd), order, **options)
    Kd = controller_from_cayley(design.controller, dt, name=f"hifoo order {order} at {1 / dt:g} Hz")
    A, B, C, D = discrete_closed_loop(Pd, Kd)
    rho = spectral_radius(A)
    norm = hinf_norm((A, B, C, D), dt=dt).value
    if not (rho < 1 and certifies(norm, design.gamma)):
        raise NumericalError(
            f"hifoo: the discrete order-{order} controller does not certify: spectral radius {rho:.6g}, "
            f"discrete ‖T_zw‖∞ = {norm:.6g} against the objective {design.gamma:.6g} "
            f"(tolerance {CERTIFY_TOL:g} relative)"
        )
    info = dict(design.info)
    info["discrete"] = {
        "dt": dt,
        "delay": delay,
        "weight_method": weight_method,
        "spectral_radius": rho,
        "continuous_norm": design.closed_loop_norm,
        "controller_spectral_radius": spectral_radius(Kd.A),
    }
    info["message"] = f"stabilising discrete order-{order} controller at {1 / dt:g} Hz, ‖T_zw‖∞ = {norm:.6g}"
    return dataclasses.replace(
        design,
        controller=Kd,
        closed_loop_norm=norm,
        info=info,
        plant=Pd,
        design_time=time.perf_counter() - start,
    )


@dataclass(frozen=True, eq=False)
class SampleRateStudy:
    """How one controller behaves when run at each of several sample rates.

    Attributes
    ----------
    rates : ndarray
        Sample rates (Hz).
    stable : ndarray of bool
        Whether the sampled-data loop is stable at that rate.
    spectral_radius : ndarray
        Spectral radius of the sampled-data loop's state matrix (plant ZOH at the rate,
        the delay, the discretized controller).
    norm : ndarray
        Discrete-time :math:`\\|T_{zw}\\|_\\infty` of the weighted loop (``inf`` if unstable).
    reduction : ndarray
        Free-end RMS displacement reduction (%) from a simulation under ``load`` (NaN when
        unstable or without a load).
    max_voltage : ndarray
        Largest actuator voltage of that simulation (V).
    controller : str
    method : str
        How a continuous controller was discretized (``"own"`` for a discrete one).
    delay : int
    warnings : tuple of str
        What was flagged before any simulation.
    """

    rates: np.ndarray
    stable: np.ndarray
    spectral_radius: np.ndarray
    norm: np.ndarray
    reduction: np.ndarray
    max_voltage: np.ndarray
    controller: str
    method: str
    delay: int
    weight_method: str = "matched"
    warnings: tuple = ()

    def rows(self) -> list[dict]:
        """One dict per rate."""
        keys = ("rates", "stable", "spectral_radius", "norm", "reduction", "max_voltage")
        columns = [getattr(self, k) for k in keys]
        return [dict(zip(keys, values, strict=True)) for values in zip(*columns, strict=True)]

    def to_markdown(self) -> str:
        """The table: one row per rate."""
        lines = [
            f"{self.controller} ({self.method}, delay {self.delay}; norm with {self.weight_method} weights)",
            "",
            "| rate (kHz) | stable | spectral radius | discrete ‖T_zw‖∞ | free-end RMS reduction (%) "
            "| max abs u (V) |",
            "| --- | --- | --- | --- | --- | --- |",
        ]
        for r in self.rows():
            reduction = "—" if np.isnan(r["reduction"]) else f"{r['reduction']:.1f}"
            voltage = "—" if np.isnan(r["max_voltage"]) else f"{r['max_voltage']:.0f}"
            lines.append(
                f"| {r['rates'] / 1e3:g} | {'yes' if r['stable'] else 'no'} | {r['spectral_radius']:.6g} "
                f"| {r['norm']:.4g} | {reduction} | {voltage} |"
            )
        return "\n".join(lines)

    def figure(self, path: str | Path) -> Path:
        """Spectral radius and RMS reduction against the rate, saved as PNG at ``path``."""
        from .report.figures import plot_sample_rate_study

        return plot_sample_rate_study({self.controller: self}, path)


def _controller_flags(K: Controller, rates) -> list[str]:
    """Warnings about a controller about to be sampled: unstable poles, poles above the
    Nyquist frequency of the slowest rates (continuous controllers)."""
    flags = []
    poles = np.linalg.eigvals(K.A) if K.order else np.zeros(0)
    if K.dt:
        bad = poles[np.abs(poles) >= 1]
        if bad.size:
            flags.append(f"controller {K.name!r} is unstable: poles {_list(bad)} on or outside |z| = 1")
        return flags
    bad = poles[poles.real >= 0]
    if bad.size:
        flags.append(f"controller {K.name!r} is unstable: poles {_list(bad)} rad/s in the right half plane")
    for fs in rates:
        fast = poles[np.abs(poles) > math.pi * fs]
        if fast.size:
            flags.append(
                f"controller {K.name!r} has {fast.size} poles above the Nyquist frequency of {fs:g} Hz "
                f"(π·fs = {math.pi * fs:.4g} rad/s): {_list(fast)} rad/s"
            )
    return flags


def _list(poles, most: int = 4) -> str:
    poles = sorted(poles, key=lambda p: -abs(p))
    shown = ", ".join(f"{p.real:.3g}{p.imag:+.3g}j" if p.imag else f"{p.real:.3g}" for p in poles[:most])
    return shown + (f" … ({len(poles)} in all)" if len(poles) > most else "")


#: The columns of one rate of a :class:`SampleRateStudy`, in the order of :func:`_rate_entries`.
_ENTRY_FIELDS = ("spectral_radius", "norm", "reduction", "max_voltage")


@dataclass(frozen=True, eq=False)
class _RateStudy:
    """What every rate of :func:`sample_rate_study` needs (plain picklable data)."""

    plant: Plant
    controller: Controller
    weighted: GeneralizedPlant
    method: str
    delay: int
    weight_method: str
    load: Load | None
    duration: float
    v_max: float
    node: int


def _rate_entries(item) -> list[tuple[float, float, float, float]]:
    """``(head, rates)`` → per rate ``(spectral radius, discrete norm, reduction %, max |V|)``
    (``inf`` norm when the sampled loop is unstable, ``nan`` where nothing was simulated):
    the work item of :func:`sample_rate_study`."""
    from .simulate import reduction, simulate

    study, rates = item
    plant, K, delay = study.plant, study.controller, study.delay
    entries = []
    for fs in rates:
        Kd = K if K.dt else discretize(K, fs, study.method)
        rho = spectral_radius(sampled_loop_matrix(plant, Kd, delay))
        if not rho < 1:
            entries.append((rho, np.inf, np.nan, np.nan))
            continue
        Pd = sampled_generalized_plant(study.weighted, 1 / fs, delay, study.weight_method)
        norm = hinf_norm(discrete_closed_loop(Pd, Kd), dt=1 / fs).value
        red = volts = np.nan
        if study.load is not None:
            open_loop = simulate(plant, None, study.load, study.duration, 1 / fs)
            try:
                closed = simulate(
                    plant, Kd, study.load, study.duration, 1 / fs, v_max=study.v_max, delay=delay
                )
            except NumericalError:
                pass
            else:
                red = reduction(open_loop, closed, node=study.node, metric="rms")
                volts = float(np.max(np.abs(closed.voltage)))
        entries.append((rho, norm, red, volts))
    return entries


def sample_rate_study(
    plant: Plant,
    controller,
    rates=DEFAULT_RATES,
    load: Load | None = None,
    method: str = "tustin",
    delay: int = 1,
    weights=None,
    v_max: float = 500.0,
    node: int = -1,
    t_final: float | None = None,
    weight_method: str = "matched",
    executor: Executor | None = None,
    progress=None,
) -> SampleRateStudy:
    r"""Run ``controller`` at each rate: stability, discrete norm and a simulation.

    For each rate :math:`f_s`: the controller discretized by ``method``
    (:func:`smartbeam_rs.discretize`; a discrete controller is taken as it is, at its own
    rate), the sampled-data loop's spectral radius (:func:`sampled_loop_matrix`), the
    discrete :math:`\|T_{zw}\|_\infty` of the weighted loop (the generalized plant sampled by
    :func:`sampled_generalized_plant`, its weights by ``weight_method``) and, if the loop is
    stable and ``load`` is given, the free-end RMS reduction and the largest voltage of
    :func:`smartbeam_rs.simulate` with step :math:`1/f_s` (the plant integrated exactly
    between samples). Before any of it,
    a ``UserWarning`` names the controller's unstable poles and those above the Nyquist
    frequency :math:`\pi f_s`.

    Parameters
    ----------
    plant : Plant
    controller : Controller, HinfDesign, control.StateSpace, …
        Continuous (sampled at every rate) or discrete (its own rate only).
    rates : sequence of float
        Sample rates (Hz).
    load : Load, optional
        The load of the simulations (e.g. ``sb.loads.wind(fe)``); none: no simulation.
    method : {"tustin", "zoh", "matched"}
    delay : int
        Computation delay in samples.
    weights : Weights or GeneralizedPlant, optional
        For the norm: the weights (default: :func:`smartbeam_rs.generalized_plant`'s), or
        the continuous weighted plant itself.
    v_max : float
        Actuator limit of the simulations (V).
    node : int
        Node of the RMS reduction (default the free end).
    t_final : float, optional
        Length of the simulations (s); default the load's last sample time.
    weight_method : {"matched", "zoh"}
        How the weights of the norm are discretized (:func:`sampled_generalized_plant`).
    executor : concurrent.futures.Executor, optional
        Runs the rates as work items of this executor (e.g. a Dask cluster's
        ``distributed.Client(...).get_executor()``; plain picklable data, one rate each);
        default: threads on this machine's cores (the norms and simulations run in Rust,
        which releases the interpreter). The table does not depend on where they ran.
    progress : None, True or callable(done, total)
        ``True`` draws a progress bar on standard error; a callable is called with the
        number of rates done and their count.

    Returns
    -------
    SampleRateStudy

    Raises
    ------
    InputError
        Bad rates, a discrete controller asked for another rate, a controller that does
        not fit the plant.
    """
    from .weights import generalized_plant

    if not isinstance(plant, Plant):
        raise InputError(f"plant: expected a smartbeam_rs.Plant, got {type(plant).__name__}")
    K = as_controller(controller)
    if (K.nu, K.ny) != (plant.nu, plant.ny):
        raise InputError(
            f"controller: maps {K.ny} → {K.nu}, the plant has {plant.ny} outputs and {plant.nu} inputs"
        )
    rates = np.atleast_1d(np.asarray(rates, dtype=float))
    if rates.ndim != 1 or rates.size == 0 or not np.all(np.isfinite(rates) & (rates > 0)):
        raise InputError(f"rates: expected positive sample rates (Hz), got {rates}")
    if K.dt and not np.allclose(rates, 1 / K.dt, rtol=1e-12):
        raise InputError(f"rates: a discrete controller runs at its own rate {1 / K.dt:g} Hz, got {rates}")
    delay = integer("delay", delay, minimum=0)
    _check_weight_method(weight_method)
    if load is not None and not isinstance(load, Load):
        raise InputError(f"load: expected a smartbeam_rs.Load or None, got {type(load).__name__}")
    duration = 0.0
    if load is not None:
        duration = float(load.t[-1]) if t_final is None else positive_number("t_final", t_final)
    flags = _controller_flags(K, rates)
    for flag in flags:
        warnings.warn(flag, UserWarning, stacklevel=2)
    P = weights if isinstance(weights, GeneralizedPlant) else generalized_plant(plant, weights)
    head = _RateStudy(plant, K, P, method, delay, weight_method, load, duration, v_max, node)
    report = as_callback(progress, "sample rates")
    entries = run_chunks(_rate_entries, head, list(rates), executor, 1, report)
    stable = np.array([e[0] < 1 for e in entries], dtype=bool)
    out = {k: np.array([e[j] for e in entries]) for j, k in enumerate(_ENTRY_FIELDS)}
    return SampleRateStudy(
        rates=rates,
        stable=stable,
        controller=K.name,
        method="own" if K.dt else method,
        delay=delay,
        weight_method=weight_method,
        warnings=tuple(flags),
        **out,
    )
