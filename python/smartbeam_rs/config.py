"""Run configuration of ``smartbeam reproduce`` and friends.

The embedded default is the paper's case. A TOML file may override any value;
its tables and keys must exist in the default, with the same types (an integer
is accepted where a float is expected), and values are checked for range where a
range is physical. Errors name the offending key as ``section.key``.

Example override file::

    [beam]
    n_elements = 8
    damping = 0.02

    [simulation]
    t_final = 0.5

    [hifoo]
    starts = 2

``loads.sine_frequency = 0`` (the default) drives the beam at its first natural
frequency.
"""

from __future__ import annotations

import copy
import tomllib
from pathlib import Path

from .errors import InputError

#: The paper's case (Table 1 beam, §5 loads and noise, §6–7 designs).
DEFAULTS: dict = {
    "beam": {
        "length": 0.3,
        "width": 0.04,
        "thickness": 0.0096,
        "density": 1600.0,
        "youngs_modulus": 1.5e11,
        "piezo_d31": 254e-12,
        "piezo_g31": 11.5e-3,
        "piezo_youngs_modulus": 1.5e11,
        "piezo_width": 0.04,
        "piezo_thickness": 0.0002,
        "piezo_density": 7600.0,
        "n_elements": 4,
        "damping": 0.01,
    },
    "simulation": {
        "t_final": 0.5,
        "dt": 1e-5,
        "v_max": 500.0,
        "method": "zoh",
    },
    "loads": {
        "step_amplitude": 1.0,
        "sine_amplitude": 1.0,
        "sine_frequency": 0.0,
        "wind_mean_speed": 10.0,
        "wind_turbulence_intensity": 0.2,
        "wind_spectrum": "kaimal",
        "wind_seed": 0,
    },
    "noise": {
        "relative": 0.01,
        "absolute": 5e-7,  # Noise.paper(): ±1 % of the 5e-5 m amplitude (see loads.py)
        "seed": 0,
    },
    "lqr": {
        "max_displacement": 0.00316228,
        "max_voltage": 100.0,
    },
    "hifoo": {
        "order": 2,
        "starts": 3,
        "seed": 0,
        "max_time": 25.0,
    },
}

#: Values whose lower bound is physical: ``key -> (bound, inclusive)``.
_LOWER_BOUNDS = {
    "simulation.t_final": (0.0, False),
    "simulation.dt": (0.0, False),
    "simulation.v_max": (0.0, False),
    "loads.sine_frequency": (0.0, True),
    "loads.wind_mean_speed": (0.0, True),
    "loads.wind_turbulence_intensity": (0.0, True),
    "noise.relative": (0.0, True),
    "noise.absolute": (0.0, True),
    "lqr.max_displacement": (0.0, False),
    "lqr.max_voltage": (0.0, False),
    "hifoo.order": (0, True),
    "hifoo.starts": (1, True),
    "hifoo.max_time": (0.0, False),
}

_CHOICES = {
    "simulation.method": ("zoh", "rk4"),
    "loads.wind_spectrum": ("kaimal", "von_karman"),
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
    if path is None:
        return config
    path = Path(path)
    try:
        overrides = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise InputError(f"config: cannot read {path}: {exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"config: {path} is not valid TOML ({exc})") from None
    merge_overrides(config, overrides)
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
    if isinstance(default, bool) or isinstance(value, bool):
        if type(default) is not type(value):
            raise InputError(f"config: '{name}' must be {type(default).__name__}, got {value!r}")
        return value
    if isinstance(default, float) and isinstance(value, int):
        value = float(value)
    if type(value) is not type(default):
        raise InputError(f"config: '{name}' must be {type(default).__name__}, got {value!r}")
    if name in _CHOICES and value not in _CHOICES[name]:
        raise InputError(f"config: '{name}' must be one of {_CHOICES[name]}, got {value!r}")
    if name in _LOWER_BOUNDS:
        bound, inclusive = _LOWER_BOUNDS[name]
        if value < bound or (value == bound and not inclusive):
            relation = ">=" if inclusive else ">"
            raise InputError(f"config: '{name}' must be {relation} {bound}, got {value!r}")
    return value
