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


def chunk_bounds(total: int, chunk_size: int, workers: int) -> list[int]:
    r"""Where consecutive chunks of ``total`` items start and end (``bounds[k]:bounds[k+1]``).

    Guided scheduling: a chunk holds :math:`\min(c, \lceil r / 2w \rceil)` of the ``r`` items
    left, with ``c = chunk_size`` and ``w = workers``, but at least :math:`\lceil c / 16 \rceil`
    (a chunk has a fixed cost). While :math:`r \ge 2wc` that is ``c``; the last
    :math:`2wc` items come in shrinking chunks, so that when a worker takes the last one the
    others have at most about that much left. ``workers = 1``: chunks of ``c``.
    """
    bounds = [0]
    smallest = -(-chunk_size // 16)
    while bounds[-1] < total:
        left = total - bounds[-1]
        size = chunk_size if workers == 1 else min(chunk_size, max(smallest, -(-left // (2 * workers))))
        bounds.append(bounds[-1] + min(size, left))
    return bounds


def run_chunks(
    function, head, items: list, executor, chunk_size: int, report, local=ThreadPoolExecutor
) -> list:
    """``function((head, chunk))`` for consecutive chunks of ``chunk_size`` items, concatenated.

    ``executor=None`` runs them on a ``local`` pool (class) of this machine's cores: threads
    where the work is in the Rust kernels, which release the interpreter, a
    ``ProcessPoolExecutor`` where it is Python's. ``report(done, total)`` is called as chunks
    finish, in order.
    Pending chunks are cancelled if one fails or the caller is interrupted.

    On the local pool the chunks shrink towards the end (:func:`chunk_bounds`), so that the
    workers finish together instead of one running the last full chunk alone; an
    ``executor``'s work items are all of ``chunk_size`` (the last one the rest).
    """
    own = executor is None
    workers = os.cpu_count() or 1
    bounds = chunk_bounds(len(items), chunk_size, workers if own else 1)
    chunks = [items[lo:hi] for lo, hi in zip(bounds[:-1], bounds[1:], strict=True)]
    pool = local(max_workers=workers) if own else executor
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
