r"""Measurement noise (paper §5).

Each measurement gets :math:`n_{k,i} = (\rho\,|y_{k,i}| + \alpha)\,r_{k,i}`,
:math:`r_{k,i} \sim U[-1, 1)`. The draws come from xoshiro256** seeded by splitmix64
(see :mod:`smartbeam_rs.reference.sim`), in the order step by step, output by output,
so a run is reproducible from its seed.

:meth:`Noise.paper` is our reading of §5 ("within a probability interval of ±1 %",
"amplitude … of the order of 5·10⁻⁵"): ±1 % of the signal on top of a floor of ±1 % of
the 5·10⁻⁵ m reference amplitude. Why the literal absolute ±5·10⁻⁵ m cannot be what the
paper simulated is argued in ``docs/modelling.md`` ("Sensor noise").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import _core
from ._validate import integer, positive_number, real_matrix
from .errors import InputError

#: §5 noise: "within ±1 %" — the share of the signal (and of the reference amplitude).
PAPER_NOISE_RELATIVE = 0.01
#: §5 noise amplitude "of the order of 5·10⁻⁵" (m), the reference the ±1 % floor is taken of.
PAPER_NOISE_REFERENCE = 5e-5
#: Absolute noise floor of :meth:`Noise.paper`: ±1 % of the reference, 5·10⁻⁷ m.
PAPER_NOISE_FLOOR = 5e-7  # PAPER_NOISE_RELATIVE · PAPER_NOISE_REFERENCE, rounded

__all__ = ["PAPER_NOISE", "PAPER_NOISE_FLOOR", "PAPER_NOISE_REFERENCE", "PAPER_NOISE_RELATIVE", "Noise"]


@dataclass(frozen=True)
class Noise:
    """Uniform measurement noise ``n = (relative·|y| + absolute)·r``, ``r ~ U[-1, 1)``.

    The defaults are :meth:`Noise.paper`; ``Noise(relative=0.01, absolute=5e-5)`` is the
    literal reading of §5 (see ``docs/modelling.md``).

    Parameters
    ----------
    relative : float
        Share of the noise-free signal (0.01 is ±1 %).
    absolute : float
        Amplitude in output units (m for displacement outputs).
    seed : int
        Seed of the xoshiro256** stream, ``0 <= seed < 2**64``.

    Examples
    --------
    >>> Noise.paper()
    Noise(relative=0.01, absolute=5e-07, seed=0)
    """

    relative: float = PAPER_NOISE_RELATIVE
    absolute: float = PAPER_NOISE_FLOOR
    seed: int = 0

    def __post_init__(self):
        object.__setattr__(self, "relative", positive_number("relative", self.relative, allow_zero=True))
        object.__setattr__(self, "absolute", positive_number("absolute", self.absolute, allow_zero=True))
        seed = integer("seed", self.seed, minimum=0)
        if seed >= 2**64:
            raise InputError(f"seed: must be below 2**64, got {seed}")
        object.__setattr__(self, "seed", seed)

    @classmethod
    def paper(cls, seed: int = 0) -> Noise:
        """The paper's noise (§5) as we read it: ±1 % of the signal, floor ±5·10⁻⁷ m.

        The floor is ±1 % of the §5 amplitude 5·10⁻⁵ m (:data:`PAPER_NOISE_FLOOR`);
        ``docs/modelling.md`` argues why the literal absolute ±5·10⁻⁵ m cannot be what the
        paper simulated. Use ``Noise(relative=0.01, absolute=5e-5)`` for that reading.
        """
        return cls(relative=PAPER_NOISE_RELATIVE, absolute=PAPER_NOISE_FLOOR, seed=seed)

    def draws(self, count: int) -> np.ndarray:
        """The first ``count`` uniform draws ``r`` of the stream (in simulation order)."""
        return _core.noise_stream(self.seed, integer("count", count, minimum=0))

    def apply(self, y) -> np.ndarray:
        """``y`` (shape (nt, p), noise-free) plus the noise a simulation would add to it."""
        y = real_matrix("y", y)
        r = self.draws(y.size).reshape(y.shape)
        return y + (self.relative * np.abs(y) + self.absolute) * r


#: The paper's measurement noise (§5): the default of the studies that simulate
#: (:func:`~smartbeam_rs.monte_carlo`, :func:`~smartbeam_rs.placement_study`,
#: :func:`~smartbeam_rs.assess_controller`), where ``None`` means none, as for ``simulate``.
PAPER_NOISE = Noise.paper()
