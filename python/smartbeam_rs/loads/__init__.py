"""Loads on the beam (paper §5): the nodal force histories ``d(t)`` of eq. 6.

A :class:`Load` is a sampled nodal force history, in N on the displacement DOFs and N·m on
the rotation DOFs of the free nodes, held constant from each sample to the next.

* :func:`step`, :func:`sine`, :func:`impulse` — deterministic loads
  (:mod:`smartbeam_rs.loads.deterministic`);
* :func:`wind`, :func:`wind_spectrum` — wind pressure from seeded synthetic gusts (eq. 13;
  :mod:`smartbeam_rs.loads.gusts`);
* :func:`from_csv` — the same from a measured record (:mod:`smartbeam_rs.loads.records`).

Measurement noise is not a load: see :mod:`smartbeam_rs.noise`.
"""

from .deterministic import impulse, sine, step
from .gusts import AIR_DENSITY, DRAG_COEFFICIENT, wind, wind_spectrum
from .load import Load
from .records import from_csv

__all__ = [
    "AIR_DENSITY",
    "DRAG_COEFFICIENT",
    "Load",
    "from_csv",
    "impulse",
    "sine",
    "step",
    "wind",
    "wind_spectrum",
]
