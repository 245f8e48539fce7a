r"""How a controller fares on a plant, and the paper's own order-2 HIFOO controller (§7.3).

§7.3 prints the controller :math:`(A_K, B_K, C_K, D_K)` that HIFOO returned for the
paper's beam. :func:`paper_controller` holds those numbers; :func:`assess_controller`
closes any controller around a plant and reports its stability margins and, under given
loads, the free-end reductions and peak voltages (to set beside the paper's "7 V").

**Sign convention.** The text writes the controller as :math:`u = C_K x_K + D_K y`
(eqs. 29, 39: :math:`u = K y`, the LFT convention of this package). Closed around
our plant of the paper's beam (``Beam.paper().assemble().plant()``, nodal displacements
in m, volts), both signs are stable, but only :math:`u = -K y` behaves like the paper
reports:

=====================================  ===================  ===================
on the paper plant (0.5 s, dt 1e-5)    :math:`u = +K y`     :math:`u = -K y`
=====================================  ===================  ===================
closed-loop spectral abscissa (1/s)    −6.18                −5.07
stable for :math:`u = k K y`, k in      (−1.96, 1.27)        (−1.27, 1.96) of −K
constant 1 N: free-end RMS reduction    −258 % (amplified)   +36 %
wind: free-end RMS reduction, max |V|   −257 %, 41 V         +31 %, 6.4 V
sine at the first mode: RMS reduction   +30 %                −53 %
=====================================  ===================  ===================

(open loop: spectral abscissa −10.18 1/s, the first mode at 1 % damping). With the
printed sign the controller's large low-frequency gain (‖D_K − C_K A_K⁻¹ B_K‖ ≈ 1.7·10⁶
V/m) is positive feedback on the quasi-static deflection; with the opposite sign it
reduces the step and wind responses and drives at most 6.4 V under wind, the paper's
"7 V". So the numbers were obtained with :math:`u = -K y` in our polarity (a positive
voltage bends the beam the way a positive tip force does, as the paper's own actuator
couple :math:`[0, -1, 0, 1]^T` does), and :func:`paper_controller` returns the controller
in that sign, :math:`(A_K, B_K, -C_K, -D_K)`, ready for ``u = K y``. That it amplifies
the resonant (sine) response shows it was not designed for our noise model and weights —
the paper's are unpublished.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ._validate import positive_number
from .controller import Controller, as_controller
from .errors import InputError
from .noise import PAPER_NOISE

#: §7.3 of the paper, as printed.
PAPER_A_K = np.array([[728.1, -5034.0], [207.5, -1408.0]])
PAPER_B_K = np.array([[212.8, 811.6, 1716.0, 2810.0], [-164.9, -637.2, -1348.0, -2207.0]])
PAPER_C_K = np.array([[1557.0, -916.7], [1013.0, -592.3], [517.0, -297.9], [144.3, -82.59]])
PAPER_D_K = np.array(
    [
        [36.1, 136.6, 287.1, 468.3],
        [23.5, 87.69, 186.5, 303.0],
        [12.12, 44.12, 93.39, 154.3],
        [4.204, 12.53, 26.92, 43.51],
    ]
)


def paper_controller(as_printed: bool = False) -> Controller:
    """The paper's order-2 HIFOO controller (§7.3), for ``u = K y``.

    Parameters
    ----------
    as_printed : bool
        ``False`` (default): :math:`(A_K, B_K, -C_K, -D_K)`, the sign that reproduces the
        paper's behaviour on our plant (see the module docs for the evidence).
        ``True``: the matrices exactly as printed, i.e. the text's :math:`u = C_K x_K + D_K y`.

    Returns
    -------
    Controller
        Order 2, 4 measurements (the nodal displacements of the paper's beam, m) to 4
        voltages.

    Examples
    --------
    >>> K = paper_controller()
    >>> K.order, K.n_inputs, K.n_outputs
    (2, 4, 4)
    """
    sign = 1.0 if as_printed else -1.0
    name = "paper HIFOO order 2 (§7.3" + (", as printed)" if as_printed else ", u = -K y)")
    return Controller(PAPER_A_K, PAPER_B_K, sign * PAPER_C_K, sign * PAPER_D_K, name=name)


@dataclass(frozen=True)
class LoadOutcome:
    """Free-end reductions (%) against the open loop and the peak voltage (V) under one load."""

    peak_reduction: float
    rms_reduction: float
    max_voltage: float


@dataclass(frozen=True, eq=False)
class ControllerAssessment:
    """What :func:`assess_controller` found.

    Attributes
    ----------
    name : str
        The controller's name.
    spectral_abscissa, open_loop_abscissa : float
        Largest real part of the closed-loop poles (plant and controller, ``u = K y``)
        and of the plant's (1/s).
    gain_margin : tuple of float
        ``(lower, upper)``: the loop ``u = k K y`` is stable for every ``k`` strictly
        between them (``lower < 1 < upper``; ``upper`` is the classical gain-margin
        factor, a negative ``lower`` means even the reversed sign is stable down to
        ``k = lower``; ``±inf`` beyond ``±GAIN_SCAN``). ``(nan, nan)`` when the loop is
        unstable at ``k = 1``.
    loads : dict
        ``{load name: LoadOutcome}``.
    """

    name: str
    spectral_abscissa: float
    open_loop_abscissa: float
    gain_margin: tuple[float, float]
    loads: dict = field(default_factory=dict)

    @property
    def stable(self) -> bool:
        """Whether the closed loop is stable."""
        return self.spectral_abscissa < 0

    def to_markdown(self) -> str:
        """The outcome per load as a Markdown table."""
        lines = [
            f"{self.name}: closed-loop spectral abscissa {self.spectral_abscissa:.4g} 1/s "
            f"(open loop {self.open_loop_abscissa:.4g}), stable for u = k·K·y with "
            f"{self.gain_margin[0]:.4g} < k < {self.gain_margin[1]:.4g}",
            "",
            "| load | free-end peak reduction (%) | free-end RMS reduction (%) | max voltage (V) |",
            "| --- | --- | --- | --- |",
        ]
        lines += [
            f"| {name} | {o.peak_reduction:.1f} | {o.rms_reduction:.1f} | {o.max_voltage:.1f} |"
            for name, o in self.loads.items()
        ]
        return "\n".join(lines)


#: The gain margin is searched for ``|k| <= GAIN_SCAN``.
GAIN_SCAN = 1e6


def assess_controller(
    plant,
    controller,
    loads=None,
    t_final: float | None = None,
    dt: float = 1e-5,
    noise=PAPER_NOISE,
    v_max=500.0,
) -> ControllerAssessment:
    r"""Stability margins of ``plant`` with ``u = K(s) y``, and its response to ``loads``.

    The closed loop :math:`u = k K y` has
    :math:`A_{cl}(k) = \begin{bmatrix} A + k B D_K C & k B C_K \\ B_K C & A_K \end{bmatrix}`;
    its spectral abscissa at :math:`k = 1` is the stability margin (in 1/s), and the
    interval of :math:`k` around 1 where it stays negative is found by a log-spaced scan of
    :math:`|k|` (400 points per decade range, up to :data:`GAIN_SCAN`) refined by
    bisection to :math:`10^{-6}` relative.

    Parameters
    ----------
    plant : Plant
    controller : Controller or anything :func:`~smartbeam_rs.as_controller` takes
    loads : dict of Load, optional
        ``{name: Load}``; each is simulated open and closed loop (:func:`~smartbeam_rs.simulate`)
        for the free-end reductions (node ``plant.tip_node``) and the peak voltage.
    t_final : float, optional
        Simulated time (s); default each load's last sample.
    dt : float
        Simulation step (s).
    noise : Noise or None
        Default :meth:`~smartbeam_rs.Noise.paper`; ``None``: none, as for
        :func:`~smartbeam_rs.simulate`.
    v_max : float
        Actuator limit (V).

    Returns
    -------
    ControllerAssessment

    Raises
    ------
    InputError
        The controller does not fit the plant; bad simulation arguments.

    Examples
    --------
    >>> import smartbeam_rs as sb
    >>> plant = sb.Beam.paper().assemble().plant()
    >>> sb.assess_controller(plant, sb.paper_controller()).stable
    True
    """
    from .simulate import reduction, simulate

    K = as_controller(controller)
    if (K.n_inputs, K.n_outputs) != (plant.n_outputs, plant.n_inputs):
        raise InputError(
            f"controller: must map {plant.n_outputs} measurements to {plant.n_inputs} voltages, "
            f"got {K.n_inputs} → {K.n_outputs}"
        )
    A, B, C = (np.asarray(getattr(plant, name), dtype=float) for name in ("A", "B", "C"))
    fixed = np.block([[A, np.zeros((A.shape[0], K.order))], [K.B @ C, K.A]])
    gained = np.block([[B @ K.D @ C, B @ K.C], [np.zeros((K.order, A.shape[0] + K.order))]])

    def abscissa(k: float) -> float:
        return float(np.max(np.linalg.eigvals(fixed + k * gained).real))

    alpha = abscissa(1.0)
    margin = (np.nan, np.nan) if alpha >= 0 else (_stable_until(abscissa, -1.0), _stable_until(abscissa, 1.0))
    outcomes = {}
    for name, load in (loads or {}).items():
        horizon = float(load.t[-1]) if t_final is None else positive_number("t_final", t_final)
        open_loop, closed_loop = (
            simulate(plant, k, load, horizon, dt, noise=noise, v_max=v_max) for k in (None, K)
        )
        outcomes[name] = LoadOutcome(
            peak_reduction=reduction(open_loop, closed_loop, node=plant.tip_node, metric="peak"),
            rms_reduction=reduction(open_loop, closed_loop, node=plant.tip_node, metric="rms"),
            max_voltage=float(np.max(np.abs(closed_loop.voltage))),
        )
    return ControllerAssessment(
        name=K.name,
        spectral_abscissa=alpha,
        open_loop_abscissa=float(np.max(np.linalg.eigvals(A).real)),
        gain_margin=margin,
        loads=outcomes,
    )


def _stable_until(abscissa, direction: float) -> float:
    """The first ``k`` from 1 towards ``direction·∞`` where the loop loses stability."""
    if direction > 0:
        grid = np.logspace(0, np.log10(GAIN_SCAN), 400)[1:]
    else:
        grid = np.concatenate([1.0 - np.logspace(-6, 0, 200), -np.logspace(-6, np.log10(GAIN_SCAN), 400)])
    stable_k = 1.0
    for k in grid:
        if abscissa(k) >= 0:
            lo, hi = stable_k, k
            while abs(hi - lo) > 1e-6 * max(abs(lo), abs(hi), 1e-6):
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if abscissa(mid) < 0 else (lo, mid)
            return 0.5 * (lo + hi)
        stable_k = k
    return direction * np.inf
