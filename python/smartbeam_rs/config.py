"""Run configuration of ``smartbeam reproduce`` and friends.

The embedded default is the paper's case. A TOML file (UTF-8) may override any value;
its tables and keys must exist in the default, with the same types (an integer is
accepted where a float is expected). Every float must be finite (``simulation.v_max``
may be ``inf``: no actuator limit), seeds lie in ``[0, 2**64)``, and values are checked
for range where a range is physical. Errors name the offending key as ``section.key``;
the pipeline (:mod:`smartbeam_rs.reproduce`) also builds the beam, the loads and the
noise before any design, and names the key behind any error they raise.

Example override file::

    [beam]
    n_elements = 8
    damping = 0.02

    [simulation]
    t_final = 0.5

    [hifoo]
    starts = 2

    [robustness]
    uncertainty = { youngs_modulus = 0.1, damping = [0.005, 0.02] }
    samples = 200

``loads.sine_frequency = 0`` (the default) drives the beam at its first natural
frequency. ``robustness.uncertainty`` replaces the default box as a whole: a number is a
relative half-width about the beam's value, a pair an absolute range
(:class:`~smartbeam_rs.Uncertainty`).
"""

from __future__ import annotations

import copy
import inspect
import math
import tomllib
from pathlib import Path
from typing import cast

import numpy as np

from .errors import InputError
from .uncertainty import PAPER_BOX


def _defaults_of(function, **names: str) -> dict:
    """``{key: default of parameter}`` for ``key=parameter`` pairs of ``function``."""
    parameters = inspect.signature(function).parameters
    return {key: parameters[name].default for key, name in names.items()}


#: The loads a run can simulate (``loads.cases`` picks among them, in this order).
LOAD_CASES = ("constant", "sinusoidal", "wind", "impulse")


def _paper_case() -> dict:
    """The paper's case, read off the objects that own each value (nothing re-typed)."""
    from . import loads
    from .beam import Beam, ModalDamping
    from .fixed_order import hifoo
    from .lqr import bryson_weights
    from .noise import Noise
    from .plant import plant_from_fe
    from .simulate import simulate
    from .weights import Weights

    beam = Beam.paper()
    noise = Noise.paper()
    return {
        "beam": {
            **{name: getattr(beam, name) for name in Beam.numeric_fields()},
            "n_elements": beam.n_elements,
            "damping": cast(ModalDamping, beam.damping).zeta,  # Beam.paper() damps each mode alike
            **_defaults_of(Beam, boundary="boundary"),
            "patches": "all",  # Beam.paper(): a sensor/actuator pair on every element
        },
        "plant": {
            **_defaults_of(plant_from_fe, outputs="outputs"),
            "n_modes": 0,  # 0: the full nodal plant (eqs. 6-7); r > 0: the first r modes
        },
        "weights": {
            "kind": "paper",  # Weights.paper() sized for the plant, or "for_plant"
            **_defaults_of(Weights.for_plant, target="target"),
            "band": 0.0,  # Weights.for_plant's band (Hz); 0 selects its default
        },
        "designs": {
            "paper_controller": True,  # also evaluate the paper's own order-2 controller (§7.3)
        },
        "simulation": {
            # the paper's horizon and step (§5: 0.5 s at 10 µs)
            "t_final": 0.5,
            "dt": 1e-5,
            **_defaults_of(simulate, v_max="v_max", method="method"),
        },
        "loads": {
            "cases": list(LOAD_CASES[:3]),  # the paper's three loads (§5)
            **_defaults_of(loads.step, step_amplitude="amplitude"),
            **_defaults_of(loads.sine, sine_amplitude="amplitude"),
            "sine_frequency": 0.0,  # 0 selects the beam's first natural frequency
            **_defaults_of(
                loads.wind,
                wind_mean_speed="mean_speed",
                wind_turbulence_intensity="turbulence_intensity",
                wind_spectrum="spectrum",
                wind_seed="seed",
            ),
            **_defaults_of(loads.impulse, impulse="impulse", impulse_width="width"),
        },
        "noise": {"relative": noise.relative, "absolute": noise.absolute, "seed": noise.seed},
        "lqr": _defaults_of(bryson_weights, max_displacement="max_displacement", max_voltage="max_voltage"),
        "hifoo": {
            **_defaults_of(hifoo, order="order", starts="starts", seed="seed"),
            "max_time": 25.0,  # the run's budget for the fixed-order search (hifoo has none)
        },
        "robustness": {
            # the paper authors' later box: ±25 % on the moduli and densities, 0.5–2 % damping
            "uncertainty": {f: list(v) if isinstance(v, tuple) else v for f, v in PAPER_BOX.items()},
            "samples": 300,  # Monte Carlo samples per controller
            "seed": 0,
            "loads": [],  # loads of loads.cases simulated on every sample (none: norms only)
            "worst_case": True,
            "worst_case_starts": 3,  # local maximisations of the worst-case search
            "stability_margin": True,
            "mu_points": 4,  # the μ sweep's log-spaced grid (poles' stencils are added)
            "mu_iterations": 1,  # D–G iterations per frequency (more tighten the lower bound, slowly)
            "mu_peak_ray": False,  # also seek a destabilising beam along μ's peak perturbation (slow)
        },
    }


#: The paper's case (Table 1 beam, §5 loads and noise, §6–7 designs).
DEFAULTS: dict = _paper_case()

#: Values whose lower bound is physical: ``key -> (bound, inclusive)``.
_LOWER_BOUNDS = {
    "simulation.t_final": (0.0, False),
    "simulation.dt": (0.0, False),
    "simulation.v_max": (0.0, False),
    "loads.sine_frequency": (0.0, True),
    "loads.wind_mean_speed": (0.0, False),
    "loads.wind_turbulence_intensity": (0.0, True),
    "loads.wind_seed": (0, True),
    "noise.relative": (0.0, True),
    "noise.absolute": (0.0, True),
    "noise.seed": (0, True),
    "lqr.max_displacement": (0.0, False),
    "lqr.max_voltage": (0.0, False),
    "hifoo.order": (0, True),
    "hifoo.seed": (0, True),
    "hifoo.starts": (1, True),
    "hifoo.max_time": (0.0, False),
    "plant.n_modes": (0, True),
    "weights.target": (0.0, False),
    "weights.band": (0.0, True),
    "loads.impulse_width": (0.0, False),
    "robustness.samples": (1, True),
    "robustness.seed": (0, True),
    "robustness.worst_case_starts": (1, True),
    "robustness.mu_points": (2, True),
    "robustness.mu_iterations": (0, True),
}

#: Float values that may be infinite (every other float must be finite).
_MAY_BE_INFINITE = {"simulation.v_max"}  # no actuator limit

#: Seeds are 64-bit unsigned integers (xoshiro256**'s splitmix64 seed, NumPy's generators).
_SEEDS = ("loads.wind_seed", "noise.seed", "hifoo.seed", "robustness.seed")

_CHOICES = {
    "simulation.method": ("zoh", "rk4", "continuous"),
    "loads.wind_spectrum": ("kaimal", "von_karman"),
    "weights.kind": ("paper", "for_plant"),
}


def load_config(path: str | Path | None = None, quick: bool = False) -> dict:
    """The default configuration, overridden by the TOML file at ``path``.

    Parameters
    ----------
    path : path-like, optional
        TOML file of overrides.
    quick : bool
        Shorten the run (short simulations, one HIFOO start, a small time budget)
        for smoke tests; applied before the file's overrides.

    Returns
    -------
    dict
        A fresh nested dictionary shaped like :data:`DEFAULTS`.

    Raises
    ------
    InputError
        Unreadable file, invalid TOML, unknown section or key, wrong type or an
        impossible value; the message names ``section.key``.
    """
    config = copy.deepcopy(DEFAULTS)
    if quick:
        config["simulation"]["t_final"] = 0.05
        config["hifoo"].update(starts=1, max_time=10.0)
        config["robustness"].update(samples=50, worst_case_starts=1, stability_margin=False)
    if path is None:
        return config
    path = Path(path)
    try:
        overrides = tomllib.loads(path.read_text(encoding="utf-8-sig"))
    except OSError as exc:
        raise InputError(f"config: cannot read {path}: {exc.strerror}") from None
    except UnicodeDecodeError as exc:
        raise InputError(
            f"config: {path} is not UTF-8 text (byte 0x{exc.object[exc.start]:02x} at offset {exc.start}); "
            "TOML files are UTF-8: save it as UTF-8"
        ) from None
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"config: {path} is not valid TOML ({exc})") from None
    merge_overrides(config, overrides)
    return config


def check_config(config) -> dict:
    """Check a whole configuration (e.g. one built in code) as :func:`load_config` checks a
    file: the sections and keys of :data:`DEFAULTS`, each value of its type and range.

    Returns
    -------
    dict
        ``config`` itself.

    Raises
    ------
    InputError
        A missing or unknown section or key, a wrong type or an impossible value; the
        message names ``section.key``.
    """
    if not isinstance(config, dict):
        raise InputError(f"config: expected a dict shaped like DEFAULTS, got {type(config).__name__}")
    for section, values in DEFAULTS.items():
        if not isinstance(config.get(section), dict):
            raise InputError(f"config: missing section [{section}]")
        missing = [key for key in values if key not in config[section]]
        if missing:
            raise InputError(f"config: missing key '{section}.{missing[0]}'")
    merge_overrides(copy.deepcopy(DEFAULTS), config)
    return config


def merge_overrides(config: dict, overrides: dict) -> None:
    """Check ``overrides`` against ``config`` and apply them in place."""
    for section, values in overrides.items():
        if section not in config:
            raise InputError(f"config: unknown section [{section}] (known: {', '.join(config)})")
        if not isinstance(values, dict):
            raise InputError(f"config: [{section}] must be a table, got {type(values).__name__}")
        for key, value in values.items():
            name = f"{section}.{key}"
            if key not in config[section]:
                known = ", ".join(config[section])
                raise InputError(f"config: unknown key '{name}' (known in [{section}]: {known})")
            config[section][key] = _checked(name, config[section][key], value)


def _checked(name: str, default, value):
    if isinstance(value, np.generic):  # a NumPy scalar in a configuration built in code
        value = value.item()
    if name in _FLEXIBLE:
        return _FLEXIBLE[name](name, value)
    if isinstance(default, bool) or isinstance(value, bool):
        if type(default) is not type(value):
            raise InputError(f"config: '{name}' must be {type(default).__name__}, got {value!r}")
        return value
    if isinstance(default, float) and isinstance(value, int):
        value = float(value)
    if type(value) is not type(default):
        raise InputError(f"config: '{name}' must be {type(default).__name__}, got {value!r}")
    if isinstance(value, float) and not (math.isfinite(value) or (name in _MAY_BE_INFINITE and value > 0)):
        raise InputError(f"config: '{name}' must be finite, got {value!r}")
    if name in _SEEDS and isinstance(value, int) and value >= 2**64:
        raise InputError(f"config: '{name}' must be below 2**64, got {value}")
    if name in _CHOICES and value not in _CHOICES[name]:
        raise InputError(f"config: '{name}' must be one of {_CHOICES[name]}, got {value!r}")
    if name in _LOWER_BOUNDS:
        bound, inclusive = _LOWER_BOUNDS[name]
        if value < bound or (value == bound and not inclusive):
            relation = ">=" if inclusive else ">"
            raise InputError(f"config: '{name}' must be {relation} {bound}, got {value!r}")
    return value


def _patches(name: str, value):
    """``"all"``, a list of element indices, or a list of patch tables (:class:`Patch` fields)."""
    from .beam import Patch

    if value == "all":
        return value
    if not isinstance(value, list):
        raise InputError(
            f"config: '{name}' must be \"all\" or a list of element indices or patch tables, got {value!r}"
        )
    fields = set(Patch.__dataclass_fields__)
    out = []
    for i, item in enumerate(value):
        if isinstance(item, bool) or not isinstance(item, (int, dict)):
            raise InputError(f"config: '{name}[{i}]' must be an element index or a table, got {item!r}")
        if isinstance(item, dict):
            unknown = sorted(set(item) - fields)
            if unknown:
                raise InputError(
                    f"config: '{name}[{i}]' has unknown key '{unknown[0]}' "
                    f"(known: {', '.join(sorted(fields))})"
                )
            try:
                Patch(**item)
            except (InputError, TypeError) as exc:
                raise InputError(f"config: {name}[{i}].{exc}") from None
        out.append(item)
    return out


def _outputs(name: str, value):
    """A measurement kind, or a list of sensor positions (m)."""
    from .plant import OUTPUT_KINDS

    if isinstance(value, str):
        if value not in OUTPUT_KINDS:
            raise InputError(
                f"config: '{name}' must be one of {OUTPUT_KINDS} or a list of positions, got {value!r}"
            )
        return value
    if (
        isinstance(value, list)
        and value
        and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value)
    ):
        return [float(v) for v in value]
    raise InputError(
        f"config: '{name}' must be one of {OUTPUT_KINDS} or a non-empty list of positions (m), got {value!r}"
    )


def _cases(name: str, value, allow_empty: bool = False):
    """A non-empty (or, with ``allow_empty``, any) list of distinct load names of :data:`LOAD_CASES`."""
    if (
        not isinstance(value, list)
        or not (value or allow_empty)
        or any(v not in LOAD_CASES for v in value)
        or len(set(value)) < len(value)
    ):
        size = "a" if allow_empty else "a non-empty"
        raise InputError(
            f"config: '{name}' must be {size} list of distinct loads among {LOAD_CASES}, got {value!r}"
        )
    return [case for case in LOAD_CASES if case in value]


def _uncertainty(name: str, value):
    """A non-empty table of uncertain fields, each a relative half-width or a ``[low, high]``
    pair, as :class:`~smartbeam_rs.Uncertainty` takes them (checked by it)."""
    if not isinstance(value, dict) or not value:
        raise InputError(
            f"config: '{name}' must be a non-empty table of fields, e.g. {{ density = 0.25 }}, got {value!r}"
        )
    table = {
        field: [_plain(x) for x in item] if isinstance(item, (list, tuple)) else _plain(item)
        for field, item in value.items()
    }
    uncertainty_box(table, name=name)
    return {
        field: [float(x) for x in item] if isinstance(item, list) else float(item)
        for field, item in table.items()
    }


def _plain(value):
    return value.item() if isinstance(value, np.generic) else value


def uncertainty_box(table: dict, beam=None, name: str = "robustness.uncertainty"):
    """The :class:`~smartbeam_rs.Uncertainty` of a configuration table (pairs as lists), its
    ranges checked against ``beam`` when given (a pair that does not contain the beam's value,
    damping on a beam without modal damping); errors name ``name.field``.

    Raises
    ------
    InputError
        An invalid box.
    """
    from .uncertainty import Uncertainty

    try:
        unc = Uncertainty({field: tuple(v) if isinstance(v, list) else v for field, v in table.items()})
        if beam is not None:
            unc.ranges(beam)
    except InputError as exc:
        message = str(exc)
        if message.startswith("spec: "):
            raise InputError(f"config: {name}: {message.removeprefix('spec: ')}") from None
        raise InputError(f"config: {name}.{message}") from None
    return unc


#: Keys whose values are not plain scalars: ``key -> checker(name, value) -> value``.
_FLEXIBLE = {
    "beam.patches": _patches,
    "plant.outputs": _outputs,
    "loads.cases": _cases,
    "robustness.uncertainty": _uncertainty,
    "robustness.loads": lambda name, value: _cases(name, value, allow_empty=True),
}
