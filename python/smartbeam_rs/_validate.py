"""Argument checks shared by every public function.

Each helper takes the argument's public name so that the message of the
:class:`~smartbeam_rs.errors.InputError` it raises starts with that name.
"""

from __future__ import annotations

import math
import numbers
import os

import numpy as np

from .errors import InputError


def real_array(name: str, value, *, what: str = "real array", copy: bool = True) -> np.ndarray:
    """Return ``value`` as a float array of any shape (entries not checked for finiteness).

    Booleans, integers and floats of any width are converted; a complex array is taken as
    real when every imaginary part is exactly zero and refused otherwise (the package
    models real systems only: casting would silently drop the imaginary parts); strings,
    dates and other non-numeric entries are refused. With ``copy=False`` a float64 array
    is returned as is. ``what`` names the expected value in the message.
    """

    def unreadable(exc: Exception) -> InputError:
        return InputError(f"{name}: cannot be read as a {what} ({exc})")

    try:
        array = np.asarray(value)
    except (TypeError, ValueError, OverflowError) as exc:
        raise unreadable(exc) from None
    if array.dtype.kind == "c":
        imaginary = np.nonzero(array.imag)
        if imaginary[0].size:
            where = tuple(int(axis[0]) for axis in imaginary)
            raise InputError(
                f"{name}: has complex entries ({complex(array[where])} at index {where}); expected a {what}"
            )
        array = array.real
    elif array.dtype.kind not in "biufO":
        raise InputError(f"{name}: expected a {what}, got entries of type {array.dtype}")
    try:
        return np.array(array, dtype=float) if copy else np.asarray(array, dtype=float)
    except (TypeError, ValueError, OverflowError) as exc:
        raise unreadable(exc) from None


def real_matrix(
    name: str,
    value,
    shape: tuple[int | None, int | None] | None = None,
    *,
    copy: bool = True,
    finite: bool = True,
) -> np.ndarray:
    """Return ``value`` as a finite 2-D float array, checking its shape.

    ``shape`` entries that are ``None`` are not checked. A 1-D input is rejected
    (ambiguous between a row and a column) unless ``shape`` fixes one side to 1.
    With ``copy=False`` a float64 array is returned as is (no copy), for callers
    that only read it; ``finite=False`` skips the finiteness test (for callers that
    hand the array to a kernel which checks it itself). Entries are read as by
    :func:`real_array` (complex entries with a nonzero imaginary part are refused).
    """
    array = real_array(name, value, what="real matrix", copy=copy)
    if array.ndim == 1 and shape is not None:
        if shape[1] == 1:
            array = array[:, None]
        elif shape[0] == 1:
            array = array[None, :]
    if array.ndim != 2:
        raise InputError(f"{name}: must be a 2-D matrix, got an array of shape {array.shape}")
    if shape is not None:
        for axis, expected in enumerate(shape):
            if expected is not None and array.shape[axis] != expected:
                raise InputError(f"{name}: expected shape {_shape_text(shape)}, got {array.shape}")
    if finite and not np.isfinite(array).all():
        raise InputError(f"{name}: contains NaN or infinite entries")
    return array


def real_vector(name: str, value, length: int | None = None) -> np.ndarray:
    """Return ``value`` as a finite 1-D float array of the given length (read as by :func:`real_array`)."""
    array = real_array(name, value, what="real vector")
    if array.ndim != 1:
        raise InputError(f"{name}: must be 1-D, got an array of shape {array.shape}")
    if length is not None and array.shape[0] != length:
        raise InputError(f"{name}: expected length {length}, got {array.shape[0]}")
    if not np.isfinite(array).all():
        raise InputError(f"{name}: contains NaN or infinite entries")
    return array


def positive_number(name: str, value, *, allow_zero: bool = False) -> float:
    """Return ``value`` as a float, checking that it is finite and > 0 (or ≥ 0)."""
    if type(value) is not float and (isinstance(value, bool) or not isinstance(value, numbers.Real)):
        raise InputError(f"{name}: must be a real number, got {type(value).__name__}")
    try:
        number = float(value)
    except OverflowError:
        number = math.inf
    if not math.isfinite(number) or number < 0 or (number == 0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise InputError(f"{name}: must be finite and {bound}, got {value!r}")
    return number


def integer(name: str, value, *, minimum: int | None = None) -> int:
    """Return ``value`` as an int, checking its type and lower bound."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise InputError(f"{name}: must be an integer, got {type(value).__name__}")
    number = int(value)
    if minimum is not None and number < minimum:
        raise InputError(f"{name}: must be >= {minimum}, got {number}")
    return number


def plant_matrices(plant, need_c: bool = False):
    """``(A, B, C)`` of a plant-like object (``C`` only with ``need_c``), validated; names ``plant.*``."""
    try:
        A = real_matrix("plant.A", plant.A)
        B = real_matrix("plant.B", plant.B, (A.shape[0], None))
        C = real_matrix("plant.C", plant.C, (None, A.shape[0])) if need_c else None
    except AttributeError:
        raise InputError(
            f"plant: expected a Plant (or an object with A, B, C), got {type(plant).__name__}"
        ) from None
    if A.shape[0] != A.shape[1]:
        raise InputError(f"plant.A: must be square, got shape {A.shape}")
    return A, B, C


def symmetric_matrix(name: str, value, size: int, *, definite: bool) -> np.ndarray:
    """A symmetric ``size × size`` matrix, positive definite (``definite``) or semidefinite."""
    M = real_matrix(name, value, (size, size))
    scale = max(np.max(np.abs(M), initial=0.0), np.finfo(float).tiny)
    if np.max(np.abs(M - M.T), initial=0.0) > 1e-10 * scale:
        raise InputError(f"{name}: must be symmetric")
    M = 0.5 * (M + M.T)
    low = np.min(np.linalg.eigvalsh(M)) if size else np.inf  # (the empty matrix is definite)
    if definite and low <= 1e-14 * scale:
        raise InputError(f"{name}: must be positive definite (smallest eigenvalue {low:.3e})")
    if not definite and low < -1e-12 * scale:
        raise InputError(f"{name}: must be positive semidefinite (smallest eigenvalue {low:.3e})")
    return M


def format_values(values) -> str:
    """The first six of ``values`` (eigenvalues, poles) for an error message."""
    return ", ".join(f"{complex(v):.4g}" for v in np.asarray(values)[:6])


def _shape_text(shape: tuple[int | None, int | None]) -> str:
    return "(" + ", ".join("any" if s is None else str(s) for s in shape) + ")"


def available_memory() -> int:
    """Bytes of memory a new allocation can use: ``MemAvailable`` of ``/proc/meminfo``
    where there is one, else the physical memory (``sysconf``), else 2**63; at most the
    process's address-space limit (``ulimit -v``) when one is set."""
    available = 2**63
    try:
        with open("/proc/meminfo", encoding="ascii") as info:
            available = next(int(line.split()[1]) * 1024 for line in info if line.startswith("MemAvailable:"))
    except (OSError, ValueError, IndexError, StopIteration):
        try:
            available = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
        except (AttributeError, ValueError, OSError):
            pass
    try:
        import resource

        limit = resource.getrlimit(resource.RLIMIT_AS)[0]
    except (ImportError, OSError, ValueError):  # not on every platform
        return available
    return available if limit == resource.RLIM_INFINITY else min(available, limit)


def byte_size(count: float) -> str:
    """``count`` bytes in a readable unit (``"1.2 GB"``)."""
    for unit in ("B", "kB", "MB", "GB", "TB", "PB"):
        if count < 1000 or unit == "PB":
            return f"{count:.3g} {unit}"
        count /= 1000
    raise AssertionError("unreachable")


def fits_in_memory(name: str, items: float, bytes_per_item: float, what: str, hint: str) -> None:
    """Refuse (naming ``name``) an allocation of ``items × bytes_per_item`` bytes that exceeds
    the available memory: ``what`` says what would be allocated, ``hint`` how to avoid it."""
    need = items * bytes_per_item
    available = available_memory()
    if not need <= available:  # also refuses a NaN or infinite size
        raise InputError(
            f"{name}: {what} would need {byte_size(need)}, more than the {byte_size(available)} of "
            f"available memory; {hint}"
        )
