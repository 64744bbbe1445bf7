"""Wall-clock timing of a call, shared by the complexity measurement and the benchmarks."""

from __future__ import annotations

import time
from collections.abc import Callable

__all__ = ["wall_seconds"]


def wall_seconds(fn: Callable[[], object], repeats: int, *, warmup: int = 1) -> tuple[float, ...]:
    """Wall seconds of ``fn()``, ``repeats`` times after ``warmup`` untimed calls."""
    for _ in range(warmup):
        fn()
    values = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        values.append(time.perf_counter() - start)
    return tuple(values)
