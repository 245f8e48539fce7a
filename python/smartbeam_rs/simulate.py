r"""Closed-loop time simulation of the beam (paper §5–§7, Figures 4–6, 15–19).

The loop is run as a sampled-data system with step :math:`h`: at :math:`t_k = kh`,

.. math::

    y_k = C x_k + n_k, \qquad u_k = \operatorname{sat}(C_K x_{K,k} + D_K y_k), \qquad
    |u_{k,i}| \le v_{max,i},

then plant and controller advance one step with :math:`u_k`, :math:`d_k` (the load
sample in force at :math:`t_k`) and :math:`y_k` held:

.. math::

    x_{k+1} = \Phi x_k + \Gamma_u u_k + \Gamma_d d_k, \qquad
    x_{K,k+1} = \Phi_K x_{K,k} + \Gamma_K y_k .

``method="zoh"`` takes the exact maps of the held-input step
(:math:`\Phi = e^{Ah}`, :math:`\Gamma = \int_0^h e^{As}ds\,[B\ G]`; exact at any :math:`h`
for piecewise-constant inputs — the paper plant's fastest mode, ≈ 44 kHz, does not
limit the step); ``method="rk4"`` takes one classical Runge–Kutta step (stable for
the paper plant only below :math:`h \approx 10^{-5}` s; refused up front when its
closed-loop step matrix is unstable). The core runs in Rust
(:class:`smartbeam_rs._core.ClosedLoop`) in chunks, so long runs can show progress
and be interrupted with Ctrl-C between chunks; the NumPy twin is
:func:`smartbeam_rs.reference.sim.simulate`.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from . import _core
from ._validate import integer, positive_number, real_array, real_vector
from .controller import Controller, as_controller
from .errors import InputError
from .loads import Load
from .noise import Noise
from .plant import Plant

_METHODS = ("zoh", "rk4")
#: :func:`simulate` also integrates the whole loop as one system (not :func:`simulate_batch`).
_SIMULATE_METHODS = (*_METHODS, "continuous")
_STEP_FORMS = ("auto", "dense")
_QUANTITIES = ("displacement", "rotation", "voltage", "y")
#: Steps per call into the Rust core (≈ 10–50 ms for the paper loop).
CHUNK_STEPS = 1 << 17
#: Most steps a run can count (the core counts in 64 bits; keeps ``n_steps + 1`` countable).
MAX_STEPS = 2**64 - 2


@dataclass(frozen=True, eq=False)
class SimResult:
    """The kept samples of a run, at times ``t``.

    Attributes
    ----------
    t : ndarray, shape (nt,)
        Sample times (s): ``k·dt`` for ``k = 0, decimate, 2·decimate, …``.
    displacement, rotation : ndarray, shape (nt, n_nodes)
        Nodal displacements (m) and rotations (rad), from ``plant.displacement_map``
        and ``plant.rotation_map``.
    voltage : ndarray, shape (nt, n_actuators)
        Actuator voltages :math:`u_k` after saturation (V).
    y : ndarray, shape (nt, n_outputs)
        Measurements :math:`y_k`, noise included.
    state : ndarray, shape (nt, n_states + controller order), optional
        ``[x; x_K]``, only with ``store_state=True``.
    node_positions : ndarray, shape (n_nodes,)
        Abscissae of the nodes (m).
    dt : float
        Integration step (s).
    method : str
    controller : str
        Name of the controller (``"open loop"`` without one).
    step_form : tuple of str, optional
        Coordinates the plant and the controller ran in, ``"modal"`` or ``"dense"``
        (see :func:`simulate`); ``None`` for a result not made by it.
    """

    t: np.ndarray
    displacement: np.ndarray
    rotation: np.ndarray
    voltage: np.ndarray
    y: np.ndarray
    state: np.ndarray | None
    node_positions: np.ndarray
    dt: float
    method: str
    controller: str
    step_form: tuple[str, str] | None = None

    def _column(self, quantity: str, node: int | None) -> np.ndarray:
        if quantity not in _QUANTITIES:
            raise InputError(f"quantity: must be one of {_QUANTITIES}, got {quantity!r}")
        data = getattr(self, quantity)
        if data.shape[1] == 0:
            raise InputError(f"quantity: this run has no {quantity} channels")
        if node is None:
            return data
        node = integer("node", node)
        if not -data.shape[1] <= node < data.shape[1]:
            raise InputError(f"node: {quantity} has {data.shape[1]} channels, got index {node}")
        return data[:, node]

    def peak(self, node: int | None = -1, quantity: str = "displacement") -> float:
        """Largest :math:`|\\cdot|` over time of one channel (``node=None``: over all).

        Parameters
        ----------
        node : int or None
            Node index for displacement/rotation (``-1`` is the tip), actuator index
            for voltage, output index for y.
        quantity : {"displacement", "rotation", "voltage", "y"}
        """
        return float(np.max(np.abs(self._column(quantity, node))))

    def rms(self, node: int | None = -1, quantity: str = "displacement") -> float:
        """Root mean square over the samples of one channel (``node=None``: over all)."""
        return float(np.sqrt(np.mean(self._column(quantity, node) ** 2)))

    def __repr__(self) -> str:
        return (
            f"SimResult(controller={self.controller!r}, method={self.method!r}, dt={self.dt:g}, "
            f"samples={self.t.size}, t_end={self.t[-1]:g} s)"
        )


def reduction(
    open_loop: SimResult,
    closed_loop: SimResult,
    node: int | None = -1,
    metric: str = "peak",
    quantity: str = "displacement",
) -> float:
    """Vibration reduction in percent, :math:`100\\,(1 - m_{closed}/m_{open})`.

    Parameters
    ----------
    open_loop, closed_loop : SimResult
        The same load without and with control.
    node : int or None
        As in :meth:`SimResult.peak`.
    metric : {"peak", "rms"}
    quantity : {"displacement", "rotation", "y"}

    Returns
    -------
    float
        Percent (100 = vibration removed, negative = amplified).
    """
    if metric not in ("peak", "rms"):
        raise InputError(f"metric: must be 'peak' or 'rms', got {metric!r}")
    reference = getattr(open_loop, metric)(node=node, quantity=quantity)
    if reference == 0:
        raise InputError("open_loop: the uncontrolled response is identically zero")
    return 100.0 * (1.0 - getattr(closed_loop, metric)(node=node, quantity=quantity) / reference)


def _limits(v_max, m: int) -> np.ndarray:
    if v_max is None:
        return np.full(m, np.inf)
    values = real_array("v_max", v_max, what="limit or array of limits")
    if values.ndim == 0:
        values = np.full(m, float(values))
    values = values.reshape(-1)
    if values.size != m:
        raise InputError(f"v_max: expected a scalar or {m} limits, got {values.size}")
    if np.any(np.isnan(values)) or np.any(values <= 0):
        raise InputError(f"v_max: limits must be > 0 (inf for none), got {values}")
    return values


def _step_count(t_final: float, dt: float) -> int:
    """:math:`N = \\lceil t_{final}/h \\rceil` (at least 1), refused beyond what the core counts."""
    ratio = t_final / dt
    if not ratio <= MAX_STEPS:
        raise InputError(
            f"t_final: t_final / dt = {ratio:.3g} steps, more than a run can count ({MAX_STEPS:.3g}); "
            "use a larger dt or a shorter t_final"
        )
    return max(1, math.ceil(ratio - 1e-9))


def _progress_printer() -> Callable[[int, int], None]:
    def show(done: int, total: int) -> None:
        width = 30
        filled = int(width * done / total)
        end = "\n" if done == total else ""
        sys.stderr.write(
            f"\rsimulate [{'#' * filled}{'.' * (width - filled)}] {100 * done / total:5.1f} %{end}"
        )
        sys.stderr.flush()

    return show


def simulate(
    plant: Plant,
    controller,
    load: Load,
    t_final: float,
    dt: float,
    noise: Noise | None = None,
    v_max=500.0,
    method: str = "zoh",
    decimate: int = 1,
    store_state: bool = False,
    progress=None,
    x0=None,
    step_form: str = "auto",
    delay: int = 1,
    adc_bits: int | None = None,
    dac_bits: int | None = None,
    adc_range=None,
) -> SimResult:
    r"""Simulate the beam under ``load`` with ``controller`` in the loop.

    Parameters
    ----------
    plant : Plant
    controller : Controller, control.StateSpace, (A, B, C, D), gain matrix, or None
        Coerced by :func:`smartbeam_rs.controller.as_controller`; ``u = K(s)·y`` (LFT
        sign, no implicit minus). ``None`` is the uncontrolled beam (``u = 0``).
    load : Load
        Nodal forces, ``load.n_dof == plant.nd``; must start at
        ``t <= 0`` and have samples up to the last step.
    t_final : float
        End time (s); the run has :math:`N = \lceil t_{final}/h \rceil` steps.
    dt : float
        Step :math:`h` (s).
    noise : Noise, optional
        Measurement noise (``Noise.paper()`` for §5's).
    v_max : float, array_like or None
        Actuator limit(s) (V), elementwise; ``None``/``inf`` for none. Default 500 V.
    method : {"zoh", "rk4", "continuous"}
        How each step of ``dt`` is taken. ``"zoh"`` (default) and ``"rk4"``: the plant's and
        the controller's one-step maps with the command :math:`u_k` held over the step — a
        sampled-data loop at :math:`1/h`, accurate while the controller's poles are well
        below it (the paper's designs). ``"continuous"``: plant and controller integrated as
        one system (``rust/src/sim/joint.rs``), the actuators that are not saturated at the
        step's start fed back continuously, the saturated ones held at their limit: the exact
        solution of the continuous loop (noise and load held over the step) whatever its
        poles — for controllers faster than :math:`1/h` (near-optimal H∞ designs reach
        :math:`10^8` rad/s), which the held command can destabilise; dense maps, no
        ``progress``, one map per saturation pattern met.
    decimate : int
        Keep every ``decimate``-th sample (memory: a 10⁷-step run of the paper loop
        keeps 16 numbers per sample). The kept samples are reserved up front; a run
        whose samples cannot be allocated is refused before any work, with their
        number, their size and a decimation that fits.
    store_state : bool
        Also keep ``[x; x_K]`` (large for long runs).
    progress : bool or callable, optional
        ``True`` draws a bar on stderr; a callable gets ``(steps_done, n_steps)``
        after each chunk.
    x0 : array_like, optional
        Initial plant state (default zero).
    step_form : {"auto", "dense"}
        Coordinates of the step loop. ``"auto"`` runs the plant and the controller each
        in block-diagonal (modal) coordinates :math:`z = V^{-1}x`,
        :math:`z_{k+1} = \Lambda z_k + V^{-1}\Gamma w_k`, when the eigenvector basis of
        its step matrix is well conditioned (:math:`\kappa_2(V) \le 10^5`; the same loop
        in exact arithmetic, :math:`O(n)` instead of :math:`O(n^2)` per step), and the
        dense :math:`\Phi` otherwise; ``"dense"`` always uses the dense maps.
        ``SimResult.step_form`` reports the choice.
    delay : int, default 1
        For a discrete controller (``controller.dt > 0``): the computation delay in whole
        controller samples between sampling ``y`` and applying ``u`` (0: at once).
    adc_bits, dac_bits : int, optional
        For a discrete controller: resolution of the measurement converter (over
        ``±adc_range``) and of the voltage converter (over ``±v_max``, which must then be
        finite); ``None`` passes the values through.
    adc_range : float or array_like, optional
        Full scale of the measurement converter per output (required with ``adc_bits``).

    **Discrete controllers** run as a sampled-data loop (the Rust kernel
    ``rust/src/sim/sampled.rs``, twin :func:`smartbeam_rs.reference.sim.simulate_sampled`):
    the plant is integrated exactly (ZOH) at ``dt``; every ``controller.dt`` (a whole
    number :math:`r` of steps) the controller samples :math:`y_j = Q_{adc}(Cx + n)`,
    updates, and its command :math:`Q_{dac}(\operatorname{sat}(C_K\xi_j + D_K y_j))` is
    held on the actuators from sample :math:`j + \delta` on; with :math:`b` bits over
    :math:`\pm R`, :math:`Q(v) = q\,\mathrm{clip}(\lfloor v/q + 1/2\rfloor, -2^{b-1},
    2^{b-1} - 1)`, :math:`q = 2R/2^b`. ``method``, ``step_form`` and ``progress`` do not
    apply (one call, dense maps); the recorded ``y`` is the measurement the controller
    holds.

    **Memory.** The kept samples' arrays of a result that was dropped are reused by later
    runs (``rust/src/sim/buffers.rs``: buffers of 256 KiB and more, 64 MiB at most in all),
    so that a study's runs write into memory already mapped rather than fault in fresh
    pages; a result still alive never shares memory with another.

    Returns
    -------
    SimResult

    Raises
    ------
    InputError
        Mismatched dimensions, ``dt <= 0``, a load that is NaN or shorter than the
        run, an unknown method or step form, RK4 unstable at this ``dt``, more than
        ``MAX_STEPS`` steps, kept samples that cannot be allocated, a discrete
        controller whose ``dt`` is not a whole number of steps, converters without a
        discrete controller — all before any work.
    NumericalError
        The loop diverged (non-finite state).

    Examples
    --------
    >>> import smartbeam_rs as sb
    >>> fe = sb.Beam.paper().assemble()
    >>> load = sb.loads.wind(fe, duration=0.1, dt=1e-4)
    >>> open_loop = sb.simulate(fe.plant(), None, load, t_final=0.1, dt=1e-5)
    >>> print(f"{open_loop.peak(node=-1):.3g} m")
    1.18e-05 m
    """
    controller, limits, n_steps, dt = _loop_arguments(
        plant, controller, load, t_final, dt, noise, v_max, method, step_form, _SIMULATE_METHODS
    )
    decimate = integer("decimate", decimate, minimum=1)
    # A decimation beyond the run keeps sample 0 alone, as n_steps + 1 does (and fits the core's integers).
    decimate = min(decimate, n_steps + 1)
    if x0 is not None:
        x0 = real_vector("x0", x0, plant.n_states)
    if controller.dt > 0:
        ratio = _controller_ratio(controller.dt, dt)
        sampled = _sampled_arguments(plant, limits, delay, adc_bits, dac_bits, adc_range)
    elif (adc_bits, dac_bits, adc_range) != (None, None, None):
        raise InputError(
            "adc_bits: converters are simulated with a discrete controller (controller.dt > 0); "
            "discretize it first (sb.discretize)"
        )
    if progress is True:
        progress = _progress_printer()
    elif progress is not None and progress is not False and not callable(progress):
        raise InputError(f"progress: expected None, a bool or a callable, got {type(progress).__name__}")

    # The loop, as both kernels take it.
    spec = dict(
        a=plant.A,
        b=plant.B,
        g=plant.G,
        c=plant.C,
        ak=controller.A,
        bk=controller.B,
        ck=controller.C,
        dk=controller.D,
        v_max=limits,
        dt=dt,
        noise=None if noise is None else (noise.relative, noise.absolute, noise.seed),
        load_t=load.t,
        load_forces=load.forces,
        displacement_map=plant.displacement_map,
        rotation_map=plant.rotation_map,
        state=bool(store_state),
        decimate=decimate,
        n_steps=n_steps,
        x0=x0,
    )
    if controller.dt > 0:
        kept = _core.whole_loop(**spec, sampled=(ratio, *sampled))
        return _result(plant, controller, kept, decimate, dt, "zoh", ("dense", "dense"), store_state)
    if method == "continuous":
        kept = _core.whole_loop(**spec)
        return _result(plant, controller, kept, decimate, dt, method, ("dense", "dense"), store_state)
    loop = _core.ClosedLoop(**spec, method=method, voltage=True, measured=True, step_form=step_form)
    while loop.steps_done < n_steps:
        loop.run(CHUNK_STEPS)
        if progress:
            progress(loop.steps_done, n_steps)
    return _result(plant, controller, loop.finish(), decimate, dt, method, loop.forms, store_state)


def checked_method(method, methods=_SIMULATE_METHODS) -> str:
    """``method``, if one of ``methods`` (default those of :func:`simulate`), else an InputError."""
    if method not in methods:
        raise InputError(f"method: must be one of {methods}, got {method!r}")
    return method


def _loop_arguments(plant, controller, load, t_final, dt, noise, v_max, method, step_form, methods=_METHODS):
    """The checked arguments :func:`simulate` and :func:`simulate_batch` share:
    ``(controller, limits, n_steps, dt)``; ``method`` one of ``methods``."""
    if not isinstance(plant, Plant):
        raise InputError(f"plant: expected a smartbeam_rs.Plant, got {type(plant).__name__}")
    m, p = plant.nu, plant.ny
    if controller is None:
        controller = Controller.static(np.zeros((m, p)), name="open loop")
    controller = as_controller(controller)
    if controller.ny != p or controller.nu != m:
        raise InputError(
            f"controller: maps {controller.ny} measurements to "
            f"{controller.nu} voltages, "
            f"but the plant has {p} outputs and {m} actuators"
        )
    if not isinstance(load, Load):
        raise InputError(f"load: expected a smartbeam_rs.Load, got {type(load).__name__}")
    if load.n_dof != plant.nd:
        raise InputError(f"load: has {load.n_dof} force channels, the plant takes {plant.nd} (its G)")
    t_final = positive_number("t_final", t_final)
    dt = positive_number("dt", dt)
    if noise is not None and not isinstance(noise, Noise):
        raise InputError(f"noise: expected a smartbeam_rs.Noise or None, got {type(noise).__name__}")
    checked_method(method, methods)
    if step_form not in _STEP_FORMS:
        raise InputError(f"step_form: must be one of {_STEP_FORMS}, got {step_form!r}")
    return controller, _limits(v_max, m), _step_count(t_final, dt), dt


def _result(plant, controller, kept, decimate, dt, method, step_form, store_state) -> SimResult:
    """The :class:`SimResult` of the kept samples ``(displacement, rotation, voltage, y, state)``."""
    displacement, rotation, voltage, y, state = kept
    t = np.arange(0, decimate * displacement.shape[0], decimate, dtype=float)  # exact integers
    t *= dt  # in place: one array for the sample times of a long run
    return SimResult(
        t=t,
        displacement=displacement,
        rotation=rotation,
        voltage=voltage,
        y=y,
        state=state if store_state else None,
        node_positions=plant.node_positions,
        dt=dt,
        method=method,
        controller=controller.name,
        step_form=step_form,
    )


def _controller_ratio(controller_dt: float, dt: float) -> int:
    """Simulation steps per controller sample, ``controller_dt / dt`` as a whole number."""
    ratio = controller_dt / dt
    whole = round(ratio)
    if whole < 1 or abs(ratio - whole) > 1e-9 * ratio:
        raise InputError(
            f"dt: the controller's sample time {controller_dt:g} s must be a whole multiple of "
            f"dt = {dt:g} s (ratio {ratio:.6g})"
        )
    return whole


def _sampled_arguments(plant: Plant, limits, delay, adc_bits, dac_bits, adc_range) -> tuple:
    """The ``(delay, adc, dac_bits)`` of the sampled-data kernel, checked."""
    delay = integer("delay", delay, minimum=0)
    adc = None
    if adc_bits is not None:
        adc_bits = integer("adc_bits", adc_bits, minimum=1)
        if adc_range is None:
            raise InputError("adc_range: the measurement converter's full scale is needed with adc_bits")
        ranges = real_array("adc_range", adc_range, what="range or array of ranges")
        ranges = np.broadcast_to(ranges, (plant.ny,)) if ranges.ndim == 0 else ranges.reshape(-1)
        if ranges.size != plant.ny or not np.all(np.isfinite(ranges) & (ranges > 0)):
            raise InputError(f"adc_range: expected {plant.ny} finite ranges > 0, got {ranges}")
        adc = (adc_bits, np.ascontiguousarray(ranges, dtype=float))
    elif adc_range is not None:
        raise InputError("adc_range: given without adc_bits")
    if dac_bits is not None:
        dac_bits = integer("dac_bits", dac_bits, minimum=1)
        if not np.all(np.isfinite(limits)):
            raise InputError("dac_bits: the voltage converter's range is v_max, which must be finite")
    return delay, adc, dac_bits
