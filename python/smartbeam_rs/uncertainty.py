r"""Parametric uncertainty of a beam: a box of Beam fields.

An :class:`Uncertainty` names Beam fields and their ranges. A float is a relative
half-width about the beam's nominal value, a pair an absolute range that must contain it:

.. math::

    p_i \in [\,p_i^0 (1 - w_i),\; p_i^0 (1 + w_i)\,] \quad\text{or}\quad
    p_i \in [\,\ell_i,\; h_i\,] \ni p_i^0 .

``"damping"`` is the modal damping ratio :math:`\zeta` of a beam with
:class:`~smartbeam_rs.ModalDamping`. The parameters are independent and uniform in the box.
:meth:`Uncertainty.scaled` shrinks or grows the box about the nominal point by a factor
:math:`k`: :math:`[p^0 - k(p^0 - \ell),\; p^0 + k(h - p^0)]`, so ``scaled(0)`` is the
nominal beam and ``scaled(1)`` the box itself.

Every point of the box is described by normalised coordinates
:math:`\delta_i \in [-1, 1]`, :math:`p_i = p_i^0 + \delta_i\,(h_i - p_i^0)` for
:math:`\delta_i \ge 0` and :math:`p_i^0 + \delta_i\,(p_i^0 - \ell_i)` below (affine on
each side; affine everywhere when the range is symmetric about the nominal value).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import numbers
from dataclasses import dataclass

import numpy as np

from ._validate import integer, positive_number
from .beam import Beam, ModalDamping
from .errors import InputError

#: The pseudo-field of the modal damping ratio.
DAMPING = "damping"


#: The box of the paper authors' later work: ±25 % on both moduli and both densities, modal
#: damping ratios 0.5–2 % (:meth:`Uncertainty.paper`).
PAPER_BOX: dict = {
    "youngs_modulus": 0.25,
    "density": 0.25,
    "piezo_youngs_modulus": 0.25,
    "piezo_density": 0.25,
    DAMPING: (0.005, 0.02),
}


@dataclass(frozen=True)
class Range:
    """The range of one uncertain field for a given beam: ``low <= nominal <= high``."""

    field: str
    low: float
    nominal: float
    high: float

    def value(self, delta: float) -> float:
        """The field's value at normalised coordinate ``delta`` in ``[-1, 1]``."""
        if delta >= 0:
            return self.nominal + delta * (self.high - self.nominal)
        return self.nominal + delta * (self.nominal - self.low)

    @property
    def symmetric(self) -> bool:
        """Whether the nominal value is the centre of the range (to rounding)."""
        return math.isclose(self.high - self.nominal, self.nominal - self.low, rel_tol=1e-12)


class Uncertainty:
    """A box of uncertain Beam fields (see the module notes).

    Parameters
    ----------
    spec : dict
        ``{field: half_width}`` (relative, ``0 <= w < 1``) or ``{field: (low, high)}``
        (absolute). Fields: any of :meth:`Beam.numeric_fields` and ``"damping"``.
    scale : float
        Factor applied to every range about the nominal value (see :meth:`scaled`).

    Raises
    ------
    InputError
        An unknown field, a half-width outside ``[0, 1)`` (it would make the field
        non-positive), a range with ``low > high`` or ``low <= 0``, an empty spec, or a
        negative scale.

    Examples
    --------
    >>> import smartbeam_rs as sb
    >>> unc = sb.Uncertainty({"youngs_modulus": 0.25, "damping": (0.005, 0.02)})
    >>> [round(b.youngs_modulus / 1e9, 1) for b in unc.sample(sb.Beam.paper(), n=3, seed=0)]
    [160.3, 115.6, 173.5]
    """

    def __init__(self, spec: dict, scale: float = 1.0):
        if not isinstance(spec, dict) or not spec:
            raise InputError(f"spec: expected a non-empty dict of field ranges, got {spec!r}")
        known = set(Beam.numeric_fields()) | {DAMPING}
        checked: dict[str, float | tuple[float, float]] = {}
        for field, value in spec.items():
            if field not in known:
                why = (
                    "is a Beam field, but not a continuous physical parameter"
                    if field in {f.name for f in dataclasses.fields(Beam)}
                    else "is not a Beam field"
                )
                raise InputError(
                    f"spec: unknown field {field!r}: it {why} (uncertain fields: {', '.join(sorted(known))})"
                )
            checked[field] = _checked_range(field, value)
        self._spec = checked
        self._scale = positive_number("scale", scale, allow_zero=True)

    @classmethod
    def paper(cls) -> Uncertainty:
        """The paper authors' box (:data:`PAPER_BOX`): ±25 % on both moduli and both
        densities, modal damping ratios 0.5–2 %.

        Examples
        --------
        >>> import smartbeam_rs as sb
        >>> sb.Uncertainty.paper().fields
        ('youngs_modulus', 'density', 'piezo_youngs_modulus', 'piezo_density', 'damping')
        """
        return cls(dict(PAPER_BOX))

    @property
    def fields(self) -> tuple[str, ...]:
        """The uncertain fields, in the order of :meth:`sample`'s columns."""
        return tuple(self._spec)

    @property
    def scale(self) -> float:
        """The factor applied to the ranges (1 for the box as given)."""
        return self._scale

    @property
    def spec(self) -> dict:
        """The ranges as given (before :attr:`scale`)."""
        return dict(self._spec)

    def scaled(self, k: float) -> Uncertainty:
        """The box shrunk (``k < 1``) or grown (``k > 1``) about the nominal point.

        Raises
        ------
        InputError
            ``k`` negative; or (when ranges are applied to a beam) a field pushed to a
            non-positive value.
        """
        k = positive_number("k", k, allow_zero=True)
        return Uncertainty(self._spec, self._scale * k)

    def ranges(self, beam: Beam) -> list[Range]:
        """The range of every uncertain field for ``beam`` (its nominal values).

        Raises
        ------
        InputError
            ``beam`` is not a Beam, ``"damping"`` on a beam without modal damping, a
            pair range that does not contain the nominal value, or a scaled range that
            reaches a non-positive value.
        """
        if not isinstance(beam, Beam):
            raise InputError(f"beam: expected a smartbeam_rs.Beam, got {type(beam).__name__}")
        out = []
        for field, value in self._spec.items():
            nominal = _nominal(beam, field)
            if isinstance(value, tuple):
                low, high = value
                if not low <= nominal <= high:
                    raise InputError(
                        f"{field}: the range ({low:g}, {high:g}) does not contain the beam's "
                        f"value {nominal:g}"
                    )
            else:
                low, high = nominal * (1.0 - value), nominal * (1.0 + value)
            k = self._scale
            low, high = nominal - k * (nominal - low), nominal + k * (high - nominal)
            if low <= 0 or (field == DAMPING and high >= 1.0):
                bound = "in (0, 1)" if field == DAMPING else "> 0"
                raise InputError(
                    f"{field}: scaled by {k:g} the range reaches {low if low <= 0 else high:g}; "
                    f"the field must stay {bound}"
                )
            out.append(Range(field, low, nominal, high))
        return out

    def beam_at(self, beam: Beam, delta) -> Beam:
        """The beam at normalised coordinates ``delta`` (one per field, in ``[-1, 1]``)."""
        delta = np.asarray(delta, dtype=float).reshape(-1)
        ranges = self.ranges(beam)
        if delta.size != len(ranges):
            raise InputError(f"delta: expected {len(ranges)} coordinates, got {delta.size}")
        if not np.all(np.isfinite(delta)) or np.any(np.abs(delta) > 1.0 + 1e-12):
            raise InputError(f"delta: every coordinate must be in [-1, 1], got {delta}")
        return _replace(beam, {r.field: r.value(float(d)) for r, d in zip(ranges, delta, strict=True)})

    def coordinates(self, beam: Beam, sample: Beam) -> np.ndarray:
        """The normalised coordinates of ``sample`` in this box about ``beam``."""
        return self.coordinates_of(beam, [sample])[0]

    def coordinates_of(self, beam: Beam, samples) -> np.ndarray:
        r"""The normalised coordinates of each of ``samples``, shape ``(len(samples), p)``:
        :math:`(v - v_0)/(v_{hi} - v_0)` above the nominal value :math:`v_0`,
        :math:`(v - v_0)/(v_0 - v_{lo})` below it (0 for a field of zero width)."""
        ranges = self.ranges(beam)
        values = np.array([[_nominal(b, r.field) for r in ranges] for b in samples], dtype=float)
        values = values.reshape(len(samples), len(ranges))
        nominal = np.array([r.nominal for r in ranges])
        side = np.where(
            values >= nominal,
            np.array([r.high - r.nominal for r in ranges]),
            np.array([r.nominal - r.low for r in ranges]),
        )
        return np.where(side == 0, 0.0, (values - nominal) / np.where(side == 0, 1.0, side))

    def sample(self, beam: Beam, n: int, seed: int = 0) -> list[Beam]:
        """``n`` beams, every uncertain field independent and uniform in its range.

        Reproducible: the same ``(beam, n, seed)`` gives the same beams, and the first
        ``m`` of ``n`` samples are those of ``sample(beam, m, seed)``.
        """
        n = integer("n", n, minimum=1)
        seed = integer("seed", seed, minimum=0)
        ranges = self.ranges(beam)
        u = np.random.default_rng(seed).uniform(size=(n, len(ranges)))
        low = np.array([r.low for r in ranges])
        span = np.array([r.high - r.low for r in ranges])
        fields = [r.field for r in ranges]
        # Every value lies in its checked range: the copies skip the per-value checks.
        return [_inside(beam, dict(zip(fields, row, strict=True))) for row in (low + u * span).tolist()]

    def grid(self, beam: Beam, points: int = 3) -> list[Beam]:
        """The beams of a full factorial grid of ``points`` values per field (ends included).

        ``points = 3`` gives the corners, the centre and the mid-edges of the box
        (:math:`3^p` beams); ``points = 2`` the corners only.
        """
        points = integer("points", points, minimum=2)
        ranges = self.ranges(beam)
        axes = [np.linspace(r.low, r.high, points) for r in ranges]
        return [
            _replace(beam, {r.field: float(v) for r, v in zip(ranges, values, strict=True)})
            for values in itertools.product(*axes)
        ]

    def __eq__(self, other) -> bool:
        return isinstance(other, Uncertainty) and (self._spec, self._scale) == (other._spec, other._scale)

    def __hash__(self) -> int:
        return hash((tuple(self._spec.items()), self._scale))

    def __repr__(self) -> str:
        parts = ", ".join(f"{k!r}: {v!r}" for k, v in self._spec.items())
        suffix = f", scale={self._scale:g}" if self._scale != 1.0 else ""
        return f"Uncertainty({{{parts}}}{suffix})"


def _checked_range(field: str, value) -> float | tuple[float, float]:
    if isinstance(value, (tuple, list)):
        if len(value) != 2:
            raise InputError(f"{field}: a range is a pair (low, high), got {value!r}")
        low = positive_number(field, value[0])
        high = positive_number(field, value[1])
        if low > high:
            raise InputError(f"{field}: low {low:g} is above high {high:g}")
        if field == DAMPING and high >= 1.0:
            raise InputError(f"{field}: a damping ratio must be < 1, got {high:g}")
        return (low, high)
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise InputError(f"{field}: expected a relative half-width or a (low, high) pair, got {value!r}")
    width = positive_number(field, value, allow_zero=True)
    if width >= 1.0:
        raise InputError(
            f"{field}: a relative half-width of {width:g} makes the field non-positive (must be < 1)"
        )
    return width


def _nominal(beam: Beam, field: str) -> float:
    if field == DAMPING:
        if not isinstance(beam.damping, ModalDamping):
            raise InputError(
                "damping: uncertain 'damping' is the modal ratio; this beam has "
                f"{type(beam.damping).__name__}"
            )
        return beam.damping.zeta
    return float(getattr(beam, field))


def _inside(beam: Beam, values: dict) -> Beam:
    """``beam`` with the fields ``values`` (floats), each inside its range of a box that
    :meth:`Uncertainty.ranges` checked: positive, a damping ratio in (0, 1)."""
    return beam._with_checked({name: ModalDamping(v) if name == DAMPING else v for name, v in values.items()})


def _replace(beam: Beam, values: dict) -> Beam:
    changes = dict(values)
    if DAMPING in changes:
        changes[DAMPING] = ModalDamping(changes[DAMPING])
    return beam.replace(**changes)
