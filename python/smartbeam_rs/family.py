r"""Plant families: the generalized plants of the beams of an uncertainty box.

A multi-model design (:func:`~smartbeam_rs.hifoo` on a list of plants) asks one controller to
hold for every beam of a set; :func:`plant_family` builds that set from an
:class:`~smartbeam_rs.Uncertainty` box with normalised coordinates
:math:`\delta \in [-1, 1]^p`: the full factorial grid :math:`\delta_i \in
\{-1, -1 + 2/(k-1), \dots, 1\}` (:math:`k^p` beams), the corners and the centre
(:math:`2^p + 1`), or seeded uniform samples. Every beam gets the same weights, so the
plants differ only by the beam and one weighted norm compares them.
"""

from __future__ import annotations

import itertools
from typing import cast

import numpy as np

from ._validate import integer
from .beam import Beam
from .errors import InputError
from .uncertainty import Uncertainty
from .weights import Weights, generalized_plant


def plant_family(
    beam: Beam,
    unc: Uncertainty,
    weights: Weights | None = None,
    grid: int | str = 3,
    n: int | None = None,
    seed: int = 0,
    *,
    outputs="displacement",
    n_modes: int | None = None,
) -> list:
    r"""The generalized plants of points of an uncertainty box: a grid with the nominal beam, or samples.

    Parameters
    ----------
    beam : Beam
        The nominal beam.
    unc : Uncertainty
        The box.
    weights : Weights, optional
        The weights of every plant. Default: :meth:`Weights.paper` sized for the nominal
        beam's plant (the same for all, so that the norms compare).
    grid : int or ``"corners"``
        ``k >= 2``: the full factorial grid of ``k`` values per field, ends included
        (:math:`k^p` beams; ``3`` gives the corners, mid-edges, face centres and centre);
        ``"corners"``: the :math:`2^p` corners and the centre.
    n : int, optional
        Instead of a grid, ``n`` seeded uniform samples of the box: the beams of
        :meth:`Uncertainty.sample` ``(beam, n, seed)``, the same as a :func:`monte_carlo` of
        that seed draws first (the nominal beam is not added).
    seed : int
        Seed of the samples.
    outputs, n_modes
        How each beam's plant is built, as for :meth:`FEModel.plant`.

    Returns
    -------
    list of GeneralizedPlant
        For a grid, the nominal beam's plant first (the centre of a grid is the nominal point
        and is not repeated), then the grid points in lexicographic order of :math:`\delta`:
        ``k^p`` plants for an odd ``k`` (``k^p + 1`` for an even one, whose grid misses the
        centre), ``2^p + 1`` for the corners; or the ``n`` samples' plants, in their order.

    Raises
    ------
    InputError
        ``beam`` or ``unc`` of the wrong type, a bad ``grid``/``n``/``seed``, a box the beam
        does not fit (see :class:`Uncertainty`), or weights that do not fit the plants.

    Examples
    --------
    >>> import smartbeam_rs as sb
    >>> unc = sb.Uncertainty({"youngs_modulus": 0.25, "density": 0.25})
    >>> plants = sb.plant_family(sb.Beam.paper(), unc, grid=3)
    >>> len(plants), plants[0].n_states
    (9, 36)
    """
    if not isinstance(beam, Beam):
        raise InputError(f"beam: expected a smartbeam_rs.Beam, got {type(beam).__name__}")
    if not isinstance(unc, Uncertainty):
        raise InputError(f"unc: expected a smartbeam_rs.Uncertainty, got {type(unc).__name__}")
    if weights is not None and not isinstance(weights, Weights):
        raise InputError(f"weights: expected a Weights or None, got {type(weights).__name__}")
    p = len(unc.fields)
    if n is not None:
        others = unc.sample(beam, integer("n", n, minimum=1), integer("seed", seed, minimum=0))
    else:
        unc.ranges(beam)
        others = [unc.beam_at(beam, d) for d in _grid_points(grid, p) if np.any(d != 0)]

    def plant_of(b: Beam):
        return b.assemble().plant(n_modes=n_modes, outputs=outputs)

    nominal = generalized_plant(plant_of(beam), weights)
    common = cast(Weights, nominal.weights)  # generalized_plant keeps the weights it used
    family = [generalized_plant(plant_of(b), common) for b in others]
    return family if n is not None else [nominal, *family]


def _grid_points(grid, p: int) -> list[np.ndarray]:
    """Normalised coordinates of the grid (see :func:`plant_family`)."""
    if isinstance(grid, str):
        if grid != "corners":
            raise InputError(f"grid: expected a number of points per field (>= 2) or 'corners', got {grid!r}")
        return [np.zeros(p), *(np.array(c, dtype=float) for c in itertools.product((-1.0, 1.0), repeat=p))]
    k = integer("grid", grid, minimum=2)
    axis = np.linspace(-1.0, 1.0, k)
    axis[np.isclose(axis, 0.0, atol=1e-15)] = 0.0
    return [np.array(c) for c in itertools.product(axis, repeat=p)]
