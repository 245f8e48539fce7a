"""Progress reporting for long runs: timed stages and a text progress bar.

Everything writes to a text stream (standard error by default) so that standard
output stays clean for results. A ``Progress`` object is also the callback that
long kernels accept (``progress(done, total)``).
"""

from __future__ import annotations

import sys
import time
from contextlib import contextmanager
from typing import TextIO


class Progress:
    """A one-line progress bar, callable as ``progress(done, total)``.

    Parameters
    ----------
    label : str
        Text in front of the bar.
    stream : file-like, optional
        Where to draw (default ``sys.stderr``); nothing is drawn when it is not a
        terminal except the final line, so logs stay short.
    """

    def __init__(self, label: str, stream: TextIO | None = None, width: int = 28):
        self.label = label
        self.stream = sys.stderr if stream is None else stream
        self.width = width
        self._last = -1.0
        self._interactive = bool(getattr(self.stream, "isatty", lambda: False)())

    def __call__(self, done: float, total: float) -> None:
        fraction = 1.0 if total <= 0 else min(max(done / total, 0.0), 1.0)
        if not self._interactive or fraction - self._last < 0.01 and fraction < 1.0:
            return
        self._last = fraction
        filled = int(round(fraction * self.width))
        bar = "#" * filled + "." * (self.width - filled)
        self.stream.write(f"\r  {self.label:<34} [{bar}] {fraction:6.1%}")
        if fraction >= 1.0:
            self.stream.write("\n")
        self.stream.flush()


def as_callback(progress, label: str):
    """The callback a long function reports to: ``None`` (quiet), a :class:`Progress` bar
    on standard error for ``True``, or the caller's ``callable(done, total)``.

    Raises
    ------
    InputError
        Anything else.
    """
    if progress is None or progress is False:
        return None
    if progress is True:
        return Progress(label)
    if not callable(progress):
        from .errors import InputError

        raise InputError(f"progress: must be None, a bool or a callable(done, total), got {progress!r}")
    return progress


class Stages:
    """Numbered, timed stages of a pipeline, printed as they start and end.

    Examples
    --------
    >>> import sys
    >>> stages = Stages(total=2, stream=sys.stdout)
    >>> with stages.stage("assemble the beam"):  # doctest: +ELLIPSIS
    ...     fe = None
    [1/2] assemble the beam ... ... s
    """

    def __init__(self, total: int, stream: TextIO | None = None):
        self.total = total
        self.stream = sys.stderr if stream is None else stream
        self.count = 0
        self.times: dict[str, float] = {}

    @contextmanager
    def stage(self, name: str):
        """Time the enclosed block as the next stage, recording it in :attr:`times`."""
        self.count += 1
        self.stream.write(f"[{self.count}/{self.total}] {name} ...\n")
        self.stream.flush()
        start = time.perf_counter()
        yield
        elapsed = time.perf_counter() - start
        self.times[name] = elapsed
        self.stream.write(f"      {name}: {elapsed:.2f} s\n")
        self.stream.flush()

    def progress(self, label: str) -> Progress:
        """A progress bar drawn on the same stream."""
        return Progress(label, self.stream)
