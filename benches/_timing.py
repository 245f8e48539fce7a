"""Timing helper shared by the benchmark scripts."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence


def best_time(function: Callable[[], object], repeat: int = 5, min_time: float = 0.2) -> float:
    """Best wall time of one call (s): ``repeat`` rounds, each looping for at least ``min_time``."""
    best = float("inf")
    for _ in range(repeat):
        calls, start = 0, time.perf_counter()
        while True:
            function()
            calls += 1
            elapsed = time.perf_counter() - start
            if elapsed >= min_time:
                break
        best = min(best, elapsed / calls)
    return best


def interleaved_best_times(
    functions: Sequence[Callable[[], object]], budget: float = 2.0, min_calls: int = 5
) -> tuple[list[float], list[object]]:
    """Best wall time of one call (s) of each function, and each one's last result.

    The functions are called in turn, one call each per round, for ``budget`` seconds
    and at least ``min_calls`` rounds, so that a slow spell of a shared machine slows
    all of them alike and their ratio stays fair.
    """
    best = [float("inf")] * len(functions)
    results: list[object] = [None] * len(functions)
    start, rounds = time.perf_counter(), 0
    while rounds < min_calls or time.perf_counter() - start < budget:
        for k, function in enumerate(functions):
            t0 = time.perf_counter()
            results[k] = function()
            best[k] = min(best[k], time.perf_counter() - t0)
        rounds += 1
    return best, results
