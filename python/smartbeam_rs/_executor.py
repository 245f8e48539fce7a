"""Sweeps in chunks on any ``concurrent.futures.Executor``.

A study (:func:`~smartbeam_rs.monte_carlo`, :func:`~smartbeam_rs.placement_study`) is a list of
independent items evaluated by a module-level function of ``(head, chunk)``: the head holds
what every item needs, both are plain picklable data, so a thread pool, a process pool or a
Dask cluster (``distributed.Client(...).get_executor()``) can run the chunks, and the results
come back in the items' order whatever ran them.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor


def run_chunks(
    function, head, items: list, executor, chunk_size: int, report, local=ThreadPoolExecutor
) -> list:
    """``function((head, chunk))`` for consecutive chunks of ``chunk_size`` items, concatenated.

    ``executor=None`` runs them on a ``local`` pool (class) of this machine's cores: threads
    where the work is in the Rust kernels, which release the interpreter, a
    ``ProcessPoolExecutor`` where it is Python's. ``report(done, total)`` is called as chunks
    finish, in order.
    Pending chunks are cancelled if one fails or the caller is interrupted.
    """
    chunks = [items[i : i + chunk_size] for i in range(0, len(items), chunk_size)]
    own = executor is None
    pool = local(max_workers=os.cpu_count() or 1) if own else executor
    futures: list = []
    try:
        futures = [pool.submit(function, (head, chunk)) for chunk in chunks]
        results: list = []
        for future in futures:
            results.extend(future.result())
            if report is not None:
                report(len(results), len(items))
    except BaseException:
        for future in futures:
            future.cancel()
        raise
    finally:
        if own:
            pool.shutdown(wait=True, cancel_futures=True)
    return results
