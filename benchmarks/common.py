"""What the benchmark sections share: repeated timing, medians with their spread, tables, the machine."""

from __future__ import annotations

import os
import platform
import statistics
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from dpefe._src.timing import wall_seconds


@dataclass(frozen=True)
class Measure:
    """Repeated measurements of one figure: the median and the smallest and largest value."""

    values: tuple[float, ...]

    @property
    def median(self) -> float:
        return statistics.median(self.values)

    def text(self, fmt: str = "{:,.0f}") -> str:
        """``median [min-max]`` (the spread left out for one value)."""
        m = fmt.format(self.median)
        if len(self.values) < 2:
            return m
        return f"{m} [{fmt.format(min(self.values))}-{fmt.format(max(self.values))}]"


def seconds(fn: Callable[[], object], repeats: int, *, warmup: int = 1) -> Measure:
    """Wall seconds of ``fn()``, ``repeats`` times after ``warmup`` untimed calls."""
    return Measure(wall_seconds(fn, repeats, warmup=warmup))


def scaled(m: Measure, factor: float) -> Measure:
    return Measure(tuple(v * factor for v in m.values))


def ratio(a: float, b: float) -> str:
    """``a / b`` as ``12.3x`` (or ``-`` when either is missing)."""
    if not (np.isfinite(a) and np.isfinite(b)) or b == 0:
        return "-"
    r = a / b
    return f"{r:,.0f}x" if r >= 100 else f"{r:,.1f}x" if r >= 10 else f"{r:.2f}x"


def table(title: str, header: Sequence[str], rows: Sequence[Sequence[object]]) -> str:
    """A plain-text table with a title line."""
    cells = [[str(c) for c in header]] + [[str(c) for c in r] for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(header))]
    lines = [f"\n== {title}"]
    for j, r in enumerate(cells):
        lines.append("  ".join(c.rjust(w) if i else c.ljust(w) for i, (c, w) in enumerate(zip(r, widths, strict=True))))
        if j == 0:
            lines.append("  ".join("-" * w for w in widths))
    return "\n".join(lines)


def machine() -> str:
    """One paragraph describing the machine and the numerical stack."""
    import numba
    import scipy

    try:
        blas = np.show_config(mode="dicts")["Build Dependencies"]["blas"]
        blas_text = f"{blas.get('name', '?')} {blas.get('version', '')}".strip()
    except Exception:  # older numpy reports no dict
        blas_text = "?"
    return (
        f"machine: {platform.platform()}, {os.cpu_count()} cpus; python {platform.python_version()}, "
        f"numpy {np.__version__} ({blas_text}), scipy {scipy.__version__}, numba {numba.__version__}"
    )
