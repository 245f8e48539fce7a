r"""Robust stability margin of a design: the largest uncertainty box the closed loop survives.

For a beam, a controller :math:`u = K(s)\,y` and an :class:`~smartbeam_rs.Uncertainty`, the
stability margin is

.. math::

    k_{\max} = \sup\{k \ge 0 : \text{the loop is stable for every beam in } \texttt{unc.scaled}(k)\}.

**The uncertain beam as an LFT.** The nodal model :math:`M\ddot q + D\dot q + Kq = Fu`,
:math:`y = C_q q` is affine in the Beam fields of :data:`~smartbeam_rs.beam.AFFINE_FIELDS`
(:meth:`FEModel.parts`): with normalised :math:`\delta_i \in [-1, 1]` and the half-width
:math:`r_i` of field :math:`p_i`,

.. math::

    M(\delta) = M_0 + \sum_i \delta_i r_i \frac{\partial M}{\partial p_i}, \qquad
    K(\delta) = K_0 + \sum_i \delta_i r_i \frac{\partial K}{\partial p_i}, \qquad
    F(\delta),\ C_q(\delta) \text{ likewise,}

so :func:`~smartbeam_rs.uncertain_lft.second_order_model` pulls the :math:`\delta_i` out
exactly, each a repeated real scalar block of the size of the rank of its part (8 for a
density or a modulus of the paper beam), and closing the loop gives the :math:`M(s)` of a
mixed μ analysis (:func:`~smartbeam_rs.mu.mu_sweep`). With :math:`\mu` computed over the
frequencies,

.. math::

    \text{lower} = 1 / \sup_\omega \bar\mu(M(j\omega)) \;\le\; k_{\max} \;\le\; \text{upper},

the lower end certified by the D–G scalings of the upper bound :math:`\bar\mu` (on the
frequencies examined: a grid, the lightly damped poles' frequencies, 0, a golden-section
refinement of the peak, and the frequency where the destabilising ray's pole crosses the axis,
where a real μ's spike reaches :math:`1/k`), the upper end by a beam of ``unc.scaled(upper)``
whose closed loop — built by the public pipeline, ``assemble → plant → loop`` — has an
eigenvalue in the closed right half-plane (:attr:`StabilityMargin.spectral_abscissa` ≥ 0).
That beam is searched
along rays from the nominal point — to the corners of the box, along its axes, and along
μ's lower-bound perturbation :math:`\Delta^\star` at the peak — scanned, then bisected on the
scale. Each μ upper-bound descent stops once below :math:`1/\text{upper}` (such a frequency
cannot hold the supremum), so the curve is tight only near its peak.

**Damping.** Rayleigh damping :math:`D = \alpha M + \beta K` follows :math:`M(\delta)` and
:math:`K(\delta)` affinely: the LFT is exact. Modal damping
:math:`D = M\Phi\,2Z\Omega\,\Phi^T M` is not a rational function of :math:`M` and :math:`K`
(it is :math:`2\zeta M^{1/2}(M^{-1/2}KM^{-1/2})^{1/2}M^{1/2}`), so the LFT **linearises** it:
:math:`D(\delta) = D_0 + \sum_i \delta_i r_i\,\partial D/\partial p_i` (a central difference
of the assembled modal damping, :data:`MODAL_STEP`), scaled by :math:`\zeta/\zeta_0` when
``"damping"`` is uncertain (exact in :math:`\zeta` alone). The lower bound is then certified
for that model, not for the beams, whose modal damping moves exactly
(:attr:`StabilityMargin.certified` is ``False``; on the paper loop the two differ by about
1e-5 in :math:`k`, and the model's lower bound can exceed the beams' upper one by that
much); the upper bound is always a real beam. :attr:`StabilityMargin.notes` says so. (The
first version froze :math:`D_0`: an error of first order in :math:`\delta`, 2e-4 in
:math:`k` for the paper loop under an uncertain host modulus, against 1.4e-5 linearised.)

**Asymmetric ranges** (``"damping": (0.005, 0.02)`` about 0.01) are covered symmetrically:
the LFT's :math:`r_i` is the larger side, so its box at scale :math:`k` contains
``unc.scaled(k)`` and the lower bound stays valid (conservative by up to the ratio of the
sides); the destabilising beam's scale is measured on the side it lies on.

**The matrix-level form** of the authors' later work, :math:`M = M_0(1 + m\delta_M)`,
:math:`D = D_0(1 + d\delta_D)`, :math:`K = K_0(1 + k\delta_K)`
(:func:`matrix_stability_margin`), is exact for either damping: it is the beam with both
densities scaled by :math:`a = 1 + m\delta_M`, both moduli by :math:`b = 1 + k\delta_K`,
:math:`d_{31}, g_{31}` by :math:`1/b` (so that :math:`F`, :math:`S` stay put) and the modal
ratio by :math:`(1 + d\delta_D)/\sqrt{ab}` (Rayleigh: :math:`\alpha/a`, :math:`\beta/b`
times :math:`1 + d\delta_D`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ._validate import integer, positive_number
from .analysis import loop_matrix
from .beam import AFFINE_FIELDS, Beam, ModalDamping, RayleighDamping
from .controller import Controller, as_controller
from .errors import InputError
from .loop_stack import LoopStack
from .mu import LIGHT_DAMPING, _descend_from, _refine_peak, mu
from .norms import frequency_response
from .plant import design_outputs
from .uncertain_lft import UncertainModel, relative_mdk_model, second_order_model
from .uncertainty import DAMPING, Uncertainty

#: Bisection on the scale stops at this relative width.
BISECTION_RTOL = 1e-6
#: The ray search for an unstable beam looks up to this scale, in this many steps, then bisects.
RAY_LIMIT, RAY_STEPS = 4.0, 16
#: Frequencies about each lightly damped pole: ``Im λ + c·|Re λ|`` for these ``c``.
STENCIL = np.array([-8.0, -4.0, -2.0, -1.0, -0.5, 0.0, 0.5, 1.0, 2.0, 4.0, 8.0])


@dataclass(frozen=True, eq=False)
class StabilityMargin:
    r"""Bounds on the largest box ``unc.scaled(k)`` over which the loop stays stable.

    Attributes
    ----------
    lower : float
        :math:`1/\sup_\omega\bar\mu`: stable on ``unc.scaled(k)`` for every ``k < lower``
        (see the module notes for what is certified).
    upper : float
        The scale of :attr:`destabilizing` (``inf`` when no unstable beam was found).
    frequency : float
        Where the μ upper bound peaks (rad/s), the frequency that limits :attr:`lower`.
    destabilizing : Beam or None
        A beam of ``unc.scaled(upper)`` whose closed loop is unstable.
    spectral_abscissa : float
        :math:`\max\operatorname{Re}\lambda` of that beam's closed loop (≥ 0), NaN without one.
    fields : tuple of str
        The uncertain parameters, in the order of :attr:`coordinates`.
    coordinates : ndarray or None
        The destabilising beam's normalised coordinates (in the box of scale 1).
    omega : ndarray
        The frequencies examined (rad/s, ascending).
    mu_upper : ndarray
        The certified μ upper bound at each (each descent stops once below ``1/upper``, which
        cannot hold the supremum, so away from the peak the curve is valid but not tight).
    crossing_frequency : float or None
        Where the destabilising ray's rightmost pole crosses the imaginary axis (rad/s:
        :math:`|\operatorname{Im}\lambda|`, interpolated between the last stable and the first
        unstable scale of the bisection); μ is always examined there.
    notes : tuple of str
        What the lower bound is certified for (linearised modal damping, symmetric cover), and
        where real μ's discontinuity bites (at the peak, the ε-complexified lower bound above
        the real one: :class:`~smartbeam_rs.mu.MuBounds`).
    certified : bool
        Whether :attr:`lower` is certified for the beams themselves: the LFT is exact for them
        (Rayleigh damping, or fields that leave a modal damping matrix alone). ``False`` for a
        modal-damping beam with an uncertain modulus or density, whose LFT carries the damping
        linearised: :attr:`lower` then bounds that model, and may exceed :attr:`upper` by the
        model's error (on the paper loop, about 1e-5 relative).
    """

    lower: float
    upper: float
    frequency: float
    destabilizing: Beam | None
    spectral_abscissa: float
    fields: tuple
    coordinates: np.ndarray | None
    omega: np.ndarray
    mu_upper: np.ndarray
    crossing_frequency: float | None
    notes: tuple
    certified: bool = True

    @property
    def gap(self) -> float:
        """``(upper − lower) / lower``."""
        return (self.upper - self.lower) / self.lower if self.lower > 0 else math.inf

    def figure(self, path, title: str = "Robust stability: μ against frequency"):
        """The μ upper bound against frequency, ``1/upper`` and the crossing marked; its path."""
        from .report.figures import plot_mu_bounds

        level = 1.0 / self.upper if self.upper > 0 else None
        return plot_mu_bounds(self.omega, self.mu_upper, level, self.crossing_frequency, title, path)


@dataclass(frozen=True, eq=False)
class _Problem:
    """An uncertain loop and the beams it stands for."""

    model: UncertainModel
    beam_of: Callable  # normalised δ (LFT units) -> Beam (InputError outside the fields' domain)
    scale_of: Callable  # normalised δ -> the smallest k with that beam in unc.scaled(k)
    coordinates_of: Callable  # normalised δ -> coordinates in the box of scale 1
    notes: tuple
    exact: bool = True  # the LFT is the beams' (no linearised modal damping)


#: The fields that move a modal damping matrix (through the modes' frequencies and shapes).
MODAL_MOVING = ("density", "piezo_density", "youngs_modulus", "piezo_youngs_modulus")
#: :attr:`StabilityMargin.notes` entry of a beam whose modal damping the LFT linearises.
MODAL_NOTE = (
    "modal damping enters the LFT linearised about the nominal beam (it is not a rational function "
    "of M and K): the lower bound is certified for that model, not for the beams, whose modal damping "
    "moves exactly (the destabilising beam is one of them)"
)
#: Relative step of the central difference of a modal damping matrix in one field.
MODAL_STEP = 1e-4


def _modal_damping_slope(beam: Beam, field: str, nominal: float) -> np.ndarray:
    r""":math:`\partial D/\partial p` of a modal damping matrix in the field ``p`` at the nominal
    beam, by a central difference of relative step :data:`MODAL_STEP` (error :math:`O(h^2)`)."""
    step = MODAL_STEP * nominal
    up, down = (beam.replace(**{field: nominal + s}).assemble().D for s in (step, -step))
    return (np.asarray(up, dtype=float) - np.asarray(down, dtype=float)) / (2.0 * step)


def _nodal(beam: Beam, outputs):
    fe = beam.assemble()
    plant = fe.plant(outputs=outputs)
    parts = fe.parts()
    M0, K0, D0, F0 = (np.asarray(x, dtype=float) for x in (fe.M, fe.K, fe.D, fe.F))
    return fe, plant, parts, M0, K0, D0, F0, plant.C[:, : fe.n_dof]


def uncertain_model(beam: Beam, unc: Uncertainty, outputs="displacement") -> UncertainModel:
    r"""The nodal model of ``beam`` with the fields of ``unc`` as normalised real parameters.

    Parameter :math:`\delta_i \in [-1, 1]` moves field :math:`i` by :math:`\delta_i r_i`, with
    :math:`r_i` the larger side of its range (the symmetric cover; see the module notes, also
    for the linearised modal damping).

    Parameters
    ----------
    beam : Beam
        The nominal beam (its nodal plant, ``fe.plant(outputs=outputs)``).
    unc : Uncertainty
        Fields among :data:`~smartbeam_rs.beam.AFFINE_FIELDS` and ``"damping"``.
    outputs
        As in :meth:`FEModel.plant`.

    Returns
    -------
    UncertainModel
        Parameters named after the fields; :meth:`UncertainModel.evaluate` at
        :math:`\delta` is the plant ``(A, B, C, D)`` of that beam (exactly for Rayleigh damping).

    Raises
    ------
    InputError
        A field the matrices are not linear in, a one-sided patch with an uncertain modulus,
        uncertain damping at a zero ratio.
    """
    return _field_problem(beam, unc, outputs).model


def _field_problem(beam: Beam, unc: Uncertainty, outputs) -> _Problem:
    if not isinstance(unc, Uncertainty):
        raise InputError(f"unc: expected a smartbeam_rs.Uncertainty, got {type(unc).__name__}")
    ranges = unc.ranges(beam)
    exact = tuple(AFFINE_FIELDS) + (DAMPING,)
    for r in ranges:
        if r.field not in exact:
            raise InputError(
                f"unc: the stability margin needs fields the FE matrices are linear in "
                f"({', '.join(exact)}); {r.field!r} is not"
            )
    fe, plant, parts, M0, K0, D0, F0, Cq = _nodal(beam, outputs)
    damping = beam.damping
    sensor = plant.output_kind == "sensor"
    terms, notes = {}, []
    widths = [max(r.high - r.nominal, r.nominal - r.low) for r in ranges]
    for r, width in zip(ranges, widths, strict=True):
        if r.field == DAMPING:
            if r.nominal == 0:
                raise InputError("unc: uncertain damping needs a nonzero nominal ratio (D₀ = 0 is frozen)")
            terms[r.field] = {"damping": D0 * (width / r.nominal)}
            continue
        try:
            per_unit = parts.sensitivity(r.field)
        except InputError as error:
            raise InputError(f"unc: {str(error).removeprefix('name: ')}") from None
        term = {}
        if "M" in per_unit:
            term["mass"] = width * per_unit["M"]
        if "K" in per_unit:
            term["stiffness"] = width * per_unit["K"]
        if "F" in per_unit:
            term["inputs"] = width * np.asarray(per_unit["F"])
        if "S" in per_unit and sensor:
            term["displacement_outputs"] = width * np.asarray(per_unit["S"])
        if isinstance(damping, RayleighDamping):
            extra = damping.alpha * term.get("mass", 0.0) + damping.beta * term.get("stiffness", 0.0)
            if np.any(extra):
                term["damping"] = extra
        elif isinstance(damping, ModalDamping) and r.field in MODAL_MOVING:
            term["damping"] = width * _modal_damping_slope(beam, r.field, r.nominal)
        if any(np.any(v) for v in term.values()):
            terms[r.field] = term
        else:
            raise InputError(f"unc: {r.field!r} changes nothing in this beam's plant")
    linearised = isinstance(damping, ModalDamping) and any(r.field in MODAL_MOVING for r in ranges)
    if linearised:
        notes.append(MODAL_NOTE)
    if not all(r.symmetric for r in ranges):
        notes.append(
            "asymmetric ranges are covered symmetrically (the larger side): the lower bound is conservative"
        )
    model = second_order_model(M0, D0, K0, F0, Cq, terms=terms)

    def beam_of(delta) -> Beam:
        values = {r.field: r.nominal + d * w for r, d, w in zip(ranges, delta, widths, strict=True)}
        if DAMPING in values:
            values[DAMPING] = ModalDamping(values[DAMPING])
        return beam.replace(**values)

    def sides(delta):
        return np.array(
            [
                (r.high - r.nominal) if d >= 0 else (r.nominal - r.low)
                for r, d in zip(ranges, delta, strict=True)
            ]
        )

    def scale_of(delta) -> float:
        moved = np.abs(np.asarray(delta)) * widths
        side = sides(delta)
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(moved == 0, 0.0, moved / side)
        return float(ratio.max())

    def coordinates_of(delta) -> np.ndarray:
        side = sides(delta) / unc.scale if unc.scale > 0 else sides(delta)
        return np.asarray(delta) * widths / side

    return _Problem(model, beam_of, scale_of, coordinates_of, tuple(notes), exact=not linearised)


def stability_margin(
    beam: Beam,
    controller,
    unc: Uncertainty,
    *,
    outputs=None,
    n_points: int = 30,
    max_iterations: int = 60,
    seed: int = 0,
    peak_ray: bool = True,
) -> StabilityMargin:
    r"""Bounds on the largest scale :math:`k` with the loop stable on every beam of ``unc.scaled(k)``.

    See the module notes for the LFT, what the bounds certify, the damping and asymmetric ranges.

    Parameters
    ----------
    beam : Beam
        The nominal beam; the loop is closed around its nodal plant.
    controller : Controller, HinfDesign, or anything :func:`~smartbeam_rs.as_controller` takes
        ``u = K(s) y``.
    unc : Uncertainty
        Fields among :data:`~smartbeam_rs.beam.AFFINE_FIELDS` and ``"damping"``.
    outputs
        The controller's measurements, as in :meth:`FEModel.plant`; default those the design
        was made on when ``controller`` is a design (its generalized plant's ``outputs``; a bare
        :class:`~smartbeam_rs.Controller` does not know them), else ``"displacement"``.
    n_points, max_iterations, seed
        Of the μ sweep: log-spaced grid points (a stencil of :data:`STENCIL` about each lightly
        damped pole, 0 and the crossing frequency are added), D–G iterations per frequency (more
        tighten :attr:`~StabilityMargin.lower`), seed of the lower bound at the peak.
    peak_ray : bool
        Also search for a destabilising beam along μ's lower-bound perturbation at the peak
        (the lower bound's polish dominates the cost for large repeated blocks; without it the
        search uses the corner and axis rays only, and :attr:`~StabilityMargin.lower` is unchanged).

    Returns
    -------
    StabilityMargin

    Raises
    ------
    InputError
        Bad arguments, a field the matrices are not linear in, a controller that does not fit
        the plant, or an unstable nominal loop (before any μ computation).

    Examples
    --------
    A two-element beam with Rayleigh damping (the LFT is exact), ±25 % on E and ρ:

    >>> import smartbeam_rs as sb
    >>> beam = sb.Beam.paper().replace(n_elements=2, patches=(0, 1), damping=sb.RayleighDamping(5.0, 2e-6))
    >>> plant = beam.assemble().plant()
    >>> design = sb.hinfsyn(sb.generalized_plant(plant, sb.Weights.for_plant(plant)))
    >>> unc = sb.Uncertainty({"youngs_modulus": 0.25, "density": 0.25})
    >>> sm = sb.stability_margin(beam, design, unc, n_points=8, max_iterations=20)
    >>> bool(sm.lower <= sm.upper), bool(sm.spectral_abscissa >= 0)
    (True, True)
    """
    if not isinstance(beam, Beam):
        raise InputError(f"beam: expected a smartbeam_rs.Beam, got {type(beam).__name__}")
    outputs = design_outputs(controller, outputs)
    problem = _field_problem(beam, unc, outputs)
    return _margin(beam, controller, problem, unc.fields, outputs, n_points, max_iterations, seed, peak_ray)


def matrix_stability_margin(
    beam: Beam,
    controller,
    mass: float = 0.25,
    damping: float = 0.25,
    stiffness: float = 0.25,
    *,
    outputs=None,
    n_points: int = 30,
    max_iterations: int = 60,
    seed: int = 0,
) -> StabilityMargin:
    r"""The stability margin under the authors' matrix-level uncertainty
    :math:`M = M_0(1 + m\delta_M)`, :math:`D = D_0(1 + d\delta_D)`, :math:`K = K_0(1 + k\delta_K)`.

    The scale :math:`k` multiplies the three relative widths (``mass``, ``damping``,
    ``stiffness``); the LFT is exact for either damping and the destabilising model is a beam
    (see the module notes). :attr:`StabilityMargin.fields` are ``"mass"``, ``"damping"``,
    ``"stiffness"`` (those with a nonzero width).

    Parameters
    ----------
    beam, controller, outputs, n_points, max_iterations, seed
        As in :func:`stability_margin`.
    mass, damping, stiffness : float
        The relative half-widths :math:`m, d, k` in ``[0, 1)``.

    Returns
    -------
    StabilityMargin

    Raises
    ------
    InputError
        As :func:`stability_margin`; a width outside ``[0, 1)``, all widths zero, or a
        one-sided patch (the stiffness is then not proportional to the moduli).
    """
    if not isinstance(beam, Beam):
        raise InputError(f"beam: expected a smartbeam_rs.Beam, got {type(beam).__name__}")
    outputs = design_outputs(controller, outputs)
    problem = _matrix_problem(beam, mass, damping, stiffness, outputs)
    return _margin(beam, controller, problem, problem.model.names, outputs, n_points, max_iterations, seed)


def _matrix_problem(beam: Beam, mass, damping, stiffness, outputs) -> _Problem:
    for name, width in (("mass", mass), ("damping", damping), ("stiffness", stiffness)):
        if positive_number(name, width, allow_zero=True) >= 1:
            raise InputError(
                f"{name}: a relative half-width must be in [0, 1) (±100 % reaches zero), got {width}"
            )
    fe, plant, parts, M0, K0, D0, F0, Cq = _nodal(beam, outputs)
    if not parts.stiffness_affine:
        raise InputError(
            "beam: a one-sided patch moves the neutral axis, so K is not proportional to the moduli"
        )
    model = relative_mdk_model(M0, D0, K0, F0, Cq, m=mass, d=damping, k=stiffness)
    widths = {"mass": float(mass), "damping": float(damping), "stiffness": float(stiffness)}
    names = model.names

    def beam_of(delta) -> Beam:
        d = dict(zip(names, delta, strict=True))
        a = 1.0 + widths["mass"] * d.get("mass", 0.0)
        b = 1.0 + widths["stiffness"] * d.get("stiffness", 0.0)
        c = 1.0 + widths["damping"] * d.get("damping", 0.0)
        if min(a, b, c) <= 0:
            raise InputError(f"delta: the scales {a:.3g}, {c:.3g}, {b:.3g} of M, D, K must be positive")
        new_damping: ModalDamping | RayleighDamping
        if isinstance(beam.damping, ModalDamping):
            new_damping = ModalDamping(beam.damping.zeta * c / math.sqrt(a * b))
        else:
            new_damping = RayleighDamping(beam.damping.alpha * c / a, beam.damping.beta * c / b)
        return beam.replace(
            density=a * beam.density,
            piezo_density=a * beam.piezo_density,
            youngs_modulus=b * beam.youngs_modulus,
            piezo_youngs_modulus=b * beam.piezo_youngs_modulus,
            piezo_d31=beam.piezo_d31 / b,
            piezo_g31=beam.piezo_g31 / b,
            damping=new_damping,
        )

    def scale_of(delta) -> float:
        return float(np.max(np.abs(delta)))

    return _Problem(model, beam_of, scale_of, lambda d: np.asarray(d, dtype=float), ())


def _margin(
    beam, controller, problem: _Problem, fields, outputs, n_points, max_iterations, seed, peak_ray=True
):
    n_points = integer("n_points", n_points, minimum=2)
    max_iterations = integer("max_iterations", max_iterations, minimum=0)
    seed = integer("seed", seed, minimum=0)
    K = as_controller(controller)
    plant = beam.assemble().plant(outputs=outputs)
    alpha = _abscissa(plant, K)
    if alpha >= 0:
        raise InputError(
            f"controller: the nominal closed loop is unstable (spectral abscissa {alpha:.4g} 1/s, closed "
            f"around the {outputs!r} measurements; a controller designed on others needs outputs=...); "
            "its stability margin is not defined"
        )
    stack = LoopStack.build(beam, K, None, outputs, None)

    def abscissae(deltas) -> np.ndarray:
        """The loop's spectral abscissa at each δ (NaN outside the fields' domain)."""
        out = np.full(len(deltas), np.nan)
        beams, index = [], []
        for k, delta in enumerate(deltas):
            try:
                beams.append(problem.beam_of(delta))
                index.append(k)
            except InputError:
                continue  # a non-positive value: the ray left the domain
        if beams and stack is not None and all(stack.covers(b) for b in beams):
            out[index] = stack.abscissae(beams)
        elif beams:
            out[index] = [_abscissa(b.assemble().plant(outputs=outputs), K) for b in beams]
        return out

    lft = problem.model.lft().close(K, control=range(plant.nu), measured=range(plant.ny))
    system, structure = lft.delta_loop(), lft.structure
    p = len(fields)
    corners = [2.0 * np.array(c, dtype=float) - 1.0 for c in np.ndindex(*(2,) * p)]
    rays = corners + list(np.vstack([np.eye(p), -np.eye(p)]))
    found = _destabilizing(problem, abscissae, K, outputs, rays)
    level = 1.0 / problem.scale_of(found[0]) if found else 0.0
    omega = _frequencies(system[0], n_points, found[3] if found else None)
    upper = _upper_sweep(system, structure, omega, level, max_iterations)
    k = int(np.argmax([b.value for b in upper.values()]))
    peak_frequency = sorted(upper)[k]
    # At the peak, μ's lower bound (its perturbation is a ray to search) and the check of real
    # μ's continuity (the ε-complexified lower bound); the upper bound is the sweep's.
    at_peak = (
        mu(frequency_response(system, [peak_frequency])[0], structure, seed=seed, max_iterations=0)
        if peak_ray
        else None
    )
    lower_bound = None if at_peak is None else at_peak.lower
    notes = problem.notes
    if at_peak is not None and at_peak.discontinuous:
        notes += (
            f"at the μ peak ({peak_frequency:.4g} rad/s) {at_peak.note}: the power-iteration lower "
            "bound there (the peak ray's seed) is fragile; the D–G upper bound, and so .lower, is not",
        )
    if lower_bound is not None and lower_bound.delta is not None:
        star = np.diag(lower_bound.delta).real[np.cumsum((0,) + lft.sizes[:-1])]
        if np.any(star):
            better = _destabilizing(problem, abscissae, K, outputs, [star / np.max(np.abs(star))])
            if better and (not found or problem.scale_of(better[0]) < problem.scale_of(found[0])):
                found = better
    if found is not None and found[3] not in upper:
        # The peak ray's beam may cross elsewhere: μ is examined where the reported beam crosses.
        upper[found[3]] = _upper_at(system, structure, found[3], level, max_iterations, None)
    omegas = np.array(sorted(upper))
    values = np.array([upper[w].value for w in omegas])
    peak = float(values.max())
    if found is None:
        upper_margin, bad, abscissa, coordinates, crossing = math.inf, None, math.nan, None, None
    else:
        delta, bad, abscissa, crossing = found
        upper_margin, coordinates = problem.scale_of(delta), problem.coordinates_of(delta)
    return StabilityMargin(
        lower=1.0 / peak if peak > 0 else math.inf,
        upper=upper_margin,
        frequency=float(omegas[int(np.argmax(values))]),
        destabilizing=bad,
        spectral_abscissa=abscissa,
        fields=tuple(fields),
        coordinates=coordinates,
        omega=omegas,
        mu_upper=values,
        crossing_frequency=crossing,
        notes=notes,
        certified=problem.exact,
    )


def _abscissa(plant, K: Controller) -> float:
    A = loop_matrix(plant, K)
    return float(np.max(np.linalg.eigvals(A).real)) if A.size else -math.inf


def _frequencies(A: np.ndarray, n_points: int, crossing: float | None) -> np.ndarray:
    """A log grid over the loop's poles, a stencil about each lightly damped pole, 0 and the crossing."""
    poles = np.linalg.eigvals(A)
    mags = np.abs(poles[poles != 0])
    grid = np.logspace(math.log10(0.1 * mags.min()), math.log10(10 * mags.max()), n_points)
    light = poles[(poles.imag > 0) & (-poles.real < LIGHT_DAMPING * np.abs(poles))]
    stencil = (light.imag[:, None] + np.abs(light.real)[:, None] * STENCIL[None, :]).ravel()
    extra = [0.0] + ([crossing] if crossing is not None else [])
    points = np.concatenate([extra, grid, stencil[stencil > 0]])
    return np.unique(points)


def _upper_sweep(system, structure, omega: np.ndarray, level: float, max_iterations: int) -> dict:
    """μ upper bounds at ``omega``, each descent stopped once below ``level``, the peak refined."""
    responses = frequency_response(system, omega)
    bounds, previous = {}, None
    for w, M in zip(omega, responses, strict=True):
        previous = _descend_from(M, structure, previous, level, max_iterations)
        bounds[float(w)] = previous

    points = {w: (b, None) for w, b in bounds.items()}
    _refine_peak(
        points, lambda w, start: (_upper_at(system, structure, w, level, max_iterations, start), None)
    )
    return {w: b for w, (b, _) in points.items()}


def _upper_at(system, structure, w: float, level: float, max_iterations: int, start):
    """The μ upper bound at one frequency ``w``, its descent from ``start`` stopped below ``level``."""
    return _descend_from(frequency_response(system, [w])[0], structure, start, level, max_iterations)


def _destabilizing(problem: _Problem, abscissae, K, outputs, directions):
    """The least-scale unstable beam found along ``directions`` (rays from the nominal point):
    ``(delta, beam, spectral abscissa, crossing frequency)`` or None; the crossing frequency is
    where the rightmost pole crosses the axis on the ray (interpolated between the bisection's
    stable and unstable ends).

    Each ray is scanned at :data:`RAY_STEPS` scales up to :data:`RAY_LIMIT` (stopping where
    it leaves the fields' domain), then bisected between its last stable and first unstable
    point; all rays move together, their loops evaluated as one stack."""
    directions = [np.asarray(d, dtype=float) for d in directions]
    directions = [d for d in directions if problem.scale_of(d) > 0]
    if not directions:
        return None
    limits = np.array([RAY_LIMIT / problem.scale_of(d) for d in directions])
    steps = np.linspace(0.0, 1.0, RAY_STEPS + 1)[1:]
    alpha = abscissae([t * limit * d for d, limit in zip(directions, limits, strict=True) for t in steps])
    alpha = alpha.reshape(len(directions), RAY_STEPS)
    lo, hi = [], []
    for k, row in enumerate(alpha):
        inside = np.cumprod(~np.isnan(row)).astype(bool)  # up to where the ray leaves the domain
        hits = np.flatnonzero(inside & (row >= 0))
        if hits.size:
            lo.append(0.0 if hits[0] == 0 else steps[hits[0] - 1] * limits[k])
            hi.append(steps[hits[0]] * limits[k])
        else:
            lo.append(math.nan)
            hi.append(math.nan)
    active = [k for k in range(len(directions)) if not math.isnan(hi[k])]
    if not active:
        return None
    while True:
        pending = [k for k in active if hi[k] - lo[k] > BISECTION_RTOL * hi[k]]
        if not pending:
            break
        mids = [0.5 * (lo[k] + hi[k]) for k in pending]
        values = abscissae([m * directions[k] for m, k in zip(mids, pending, strict=True)])
        for k, m, a in zip(pending, mids, values, strict=True):
            if a >= 0:
                hi[k] = m
            else:
                lo[k] = m
    best = min(active, key=lambda k: problem.scale_of(hi[k] * directions[k]))
    delta = hi[best] * directions[best]
    bad = problem.beam_of(delta)
    alpha_hi, omega_hi = _rightmost(bad, K, outputs)
    crossing = omega_hi
    if lo[best] > 0:
        # The pole crosses the axis between the bisection's ends: where it does (linear in the
        # scale), μ reaches 1/k on the crossing ray, while at the unstable end's |Im λ| a real
        # μ's spike may already have fallen below 1/upper.
        alpha_lo, omega_lo = _rightmost(problem.beam_of(lo[best] * directions[best]), K, outputs)
        if alpha_lo < 0 <= alpha_hi and abs(omega_lo - omega_hi) <= 1e-3 * max(omega_hi, 1.0):
            crossing = omega_lo + (omega_hi - omega_lo) * (-alpha_lo) / (alpha_hi - alpha_lo)
    return delta, bad, alpha_hi, crossing


def _rightmost(beam: Beam, K: Controller, outputs) -> tuple[float, float]:
    """``(Re λ, |Im λ|)`` of the rightmost pole of ``beam``'s loop with ``K``."""
    poles = np.linalg.eigvals(loop_matrix(beam.assemble().plant(outputs=outputs), K))
    rightmost = poles[int(np.argmax(poles.real))]
    return float(rightmost.real), abs(float(rightmost.imag))
