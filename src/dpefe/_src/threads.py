"""How many threads a compiled call uses, and stepping disjoint sets of runs in parallel threads.

**The thread policy.** A parallel call pays for its threads whatever its size: they must all start and meet at its
end, and on a busy machine a thread the system has set aside holds the others up for a whole time slice. So each
call that can run in parallel gives its work, the time it would take on one thread estimated from its size
(:func:`call_threads`): below :data:`PARALLEL_WORK` it runs on one thread, above it on as many as it has parts,
up to the threads allowed. The threads allowed are numba's count in the calling thread (``NUMBA_NUM_THREADS``,
``numba.set_num_threads``; the pool workers set one), or :func:`set_threads`'s ``n``, which fixes every call's
count whatever its size, as ``NUMBA_NUM_THREADS`` set in the environment does.

**Chunks of runs in threads.** A compiled rollout (:mod:`dpefe._src.kernels.rollout`) advances each run alone, so
its runs can be split into chunks stepped at once. numba's parallel loops cannot take the named records those loops
read (records of records), so the chunks run in Python threads instead (:func:`in_parallel`), the first in the
calling thread. A run's numbers do not depend on its chunk.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor, wait
from itertools import pairwise

import numpy as np

from .errors import ConfigError

__all__ = [
    "PARALLEL_WORK",
    "call_threads",
    "get_threads",
    "in_parallel",
    "one_thread_per_process",
    "set_threads",
    "small_products",
    "threads_for",
]

#: Seconds of one thread's work from which a call runs in parallel. Measured (``dpefe bench threads``) on 2 cores:
#: below about 1 ms, two threads were slower than one on a busy machine and gained less than 1.3x on a quiet one.
PARALLEL_WORK = 1e-3

_fixed: int | None = None  # set_threads(n)
_blas = None  # threadpoolctl's controller of this process's BLAS, once made
_pool: tuple[int, int, ThreadPoolExecutor] | None = None  # (process id, workers, pool)


def set_threads(n: int | None) -> None:
    """Fix the threads of every compiled call at ``n`` (at most numba's ``NUMBA_NUM_THREADS``), or ``None``: each
    call chooses by its work (the default; ``NUMBA_NUM_THREADS`` set in the environment fixes the count too)."""
    global _fixed
    if n is None:
        _fixed = None
        return
    from numba import config

    if isinstance(n, bool) or not isinstance(n, int | np.integer) or not 1 <= n <= config.NUMBA_NUM_THREADS:
        raise ConfigError("threads", f"expected a whole number in 1..{config.NUMBA_NUM_THREADS} or None, got {n!r}")
    _fixed = int(n)


def one_thread_per_process() -> None:
    """A pool worker's threads: one for numba (fixed, whatever the work) and one for BLAS, since the pool's
    processes already use the cores (threads on top would only compete with the other workers)."""
    from numba import set_num_threads
    from threadpoolctl import threadpool_limits

    set_threads(1)
    set_num_threads(1)
    threadpool_limits(1, user_api="blas")


def get_threads() -> int | None:
    """The count :func:`set_threads` (or ``NUMBA_NUM_THREADS`` in the environment) fixed, or ``None``: by the work."""
    if _fixed is not None:
        return _fixed
    env = os.environ.get("NUMBA_NUM_THREADS", "").strip()
    return int(env) if env.isdigit() and int(env) > 0 else None


def call_threads(parts: int, seconds: float) -> int:
    """Threads for a call of ``parts`` independent parts that would take ``seconds`` on one thread: 1 below
    :data:`PARALLEL_WORK`, else one per part up to the threads allowed (a fixed count: that count, up to the
    parts)."""
    from numba import get_num_threads

    fixed = get_threads()
    if fixed is not None:
        return max(1, min(parts, fixed))
    if parts < 2 or seconds < PARALLEL_WORK:
        return 1
    return max(1, min(parts, get_num_threads()))


@contextlib.contextmanager
def threads_for(parts: int, seconds: float) -> Iterator[int]:
    """numba's thread count for the calls inside, :func:`call_threads` of ``(parts, seconds)``; restored after."""
    from numba import config, get_num_threads, set_num_threads

    n, before = min(call_threads(parts, seconds), config.NUMBA_NUM_THREADS), get_num_threads()
    if n == before:
        yield n
        return
    set_num_threads(n)
    try:
        yield n
    finally:
        set_num_threads(before)


@contextlib.contextmanager
def small_products() -> Iterator[None]:
    """BLAS on one thread for numpy code of many small products (the forward planners' searches), unless
    :func:`set_threads` fixed more: BLAS's own threads made a ``[4, 470] @ [470, 470]`` product 16 ms instead of
    0.15 ms beside a busy process."""
    global _blas
    fixed = get_threads()
    if fixed is not None and fixed > 1:
        yield
        return
    if _blas is None:
        from threadpoolctl import ThreadpoolController

        _blas = ThreadpoolController()
    with _blas.limit(limits=1, user_api="blas"):
        yield


def in_parallel(step: Callable[[np.ndarray, tuple], None], rows: np.ndarray, out: tuple, seconds: float) -> None:
    """Call ``step(rows[lo:hi], part)`` for chunks of ``rows`` at once, ``part`` the same slices of each array of
    ``out``, as many chunks as :func:`call_threads` gives for ``seconds`` of one thread's work; return when every
    chunk is done (an error in one is raised here)."""
    chunks = call_threads(rows.size, seconds)
    if chunks <= 1:  # one run, little work, or one thread (the pool workers): no slices, no pool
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
