"""Exceptions raised by smartbeam_rs.

Both are created by the Rust core, so an error raised inside a Rust kernel and one
raised by Python-side validation are the same class. They are declared in this module
(``InputError.__module__ == "smartbeam_rs.errors"``), so they pickle by reference: an
error raised in a worker process (``concurrent.futures``, Dask) arrives in the parent as
the same class with the same message.

``InputError``
    Subclass of :class:`ValueError`: an argument is malformed (shape, NaN, range,
    a patch outside the beam, an unstable plant where stability is needed). The
    message starts with the argument's name.
``NumericalError``
    Subclass of :class:`ArithmeticError`: a computation could not be carried out
    reliably (a Riccati equation without a stabilising solution, a failed
    eigenvalue decomposition).
"""

from ._core import InputError, NumericalError

__all__ = ["InputError", "NumericalError"]
