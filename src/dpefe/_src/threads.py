"""Stepping disjoint sets of runs in parallel threads, for compiled loops that release the GIL.

A compiled rollout (:mod:`dpefe._src.kernels.rollout`) advances each run alone, so its runs can be split into
chunks stepped at once. numba's parallel loops cannot take the named records those loops read (records of records),
so the chunks run in Python threads instead, as many as numba's thread count (``numba.set_num_threads``,
``NUMBA_NUM_THREADS``); the first in the calling thread. A run's numbers do not depend on its chunk.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor, wait
from itertools import pairwise

import numpy as np

__all__ = ["in_parallel"]

_pool: tuple[int, int, ThreadPoolExecutor] | None = None  # (process id, workers, pool)


def in_parallel(step: Callable[[np.ndarray, tuple], None], rows: np.ndarray, out: tuple) -> None:
    """Call ``step(rows[lo:hi], part)`` for chunks of ``rows`` at once, ``part`` the same slices of each array of
    ``out``; return when every chunk is done (an error in one is raised here)."""
    from numba import get_num_threads

    chunks = min(rows.size, get_num_threads())
    if chunks <= 1:  # one run, or one thread (the pool workers): no slices, no pool
        step(rows, out)
        return
    bounds = np.arange(chunks + 1) * rows.size // chunks
    parts = [(rows[lo:hi], type(out)(*(x[lo:hi] for x in out))) for lo, hi in pairwise(bounds)]
    futures = [_threads(chunks - 1).submit(step, *part) for part in parts[1:]]
    try:
        step(*parts[0])
    finally:
        wait(futures)  # no chunk left writing the arrays once this returns or raises (a Ctrl-C waits too)
    for future in futures:
        future.result()  # the first chunk's error, if any, was raised above


def _threads(workers: int) -> ThreadPoolExecutor:
    """This process's pool of at least ``workers`` threads (a pool made before a fork has no threads after it);
    called from the thread that steps the runs."""
    global _pool
    if _pool is None or _pool[0] != os.getpid() or _pool[1] < workers:
        if _pool is not None and _pool[0] == os.getpid():
            _pool[2].shutdown(wait=False)  # idle: in_parallel waits for its chunks
        _pool = (os.getpid(), workers, ThreadPoolExecutor(workers, thread_name_prefix="dpefe-chunk"))
    return _pool[2]
