"""Argument checks, in one place: every function returns the checked value in its canonical type or raises a
:class:`~dpefe.ConfigError` (a setting) or :class:`~dpefe.ModelError` (an array of a model) naming the field.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from enum import Enum
from typing import TypeVar

import numpy as np

from .errors import ConfigError, ModelError

__all__ = [
    "SUM_TOLERANCE",
    "Choice",
    "is_whole",
    "is_real",
    "whole_number",
    "real_number",
    "positive",
    "probability",
    "flag",
    "choice",
    "horizon",
    "precision",
    "memory_limit",
    "seed_list",
    "real_array",
    "number_array",
    "distribution",
    "counts",
]

#: Tolerance on ``sum == 1`` for a probability vector.
SUM_TOLERANCE = 1e-6


class Choice(str, Enum):
    """Base of the package's str-Enums choosing a behaviour: a member equals, prints and serialises as its value."""

    def __str__(self) -> str:
        return self.value

    def __format__(self, spec: str) -> str:
        return format(self.value, spec)


E = TypeVar("E", bound=Enum)


def is_whole(x: object) -> bool:
    """``x`` is an integer (Python or numpy), not a bool."""
    return isinstance(x, int | np.integer) and not isinstance(x, bool | np.bool_)


def is_real(x: object) -> bool:
    """``x`` is a real number (Python or numpy int or float), not a bool."""
    return isinstance(x, int | float | np.integer | np.floating) and not isinstance(x, bool | np.bool_)


def whole_number(field: str, value: object, *, low: int = 0, high: int | None = None) -> int:
    """``value`` as an ``int`` in ``low..high``."""
    if not is_whole(value) or value < low or (high is not None and value > high):  # type: ignore[operator]
        span = f">= {low}" if high is None else f"in {low}..{high}"
        raise ConfigError(field, f"expected a whole number {span}, got {value!r}")
    return int(value)  # type: ignore[call-overload]


def real_number(field: str, value: object) -> float:
    """``value`` as a finite ``float``."""
    if not is_real(value) or not math.isfinite(value):  # type: ignore[arg-type]
        raise ConfigError(field, f"expected a finite number, got {value!r}")
    return float(value)  # type: ignore[arg-type]


def positive(field: str, value: object, *, allow_zero: bool = False) -> float:
    """``value`` as a finite ``float`` that is ``> 0`` (or ``>= 0`` with ``allow_zero``)."""
    if not is_real(value) or not math.isfinite(value) or value < 0 or (value == 0 and not allow_zero):  # type: ignore
        raise ConfigError(field, f"expected a finite number {'>=' if allow_zero else '>'} 0, got {value!r}")
    return float(value)  # type: ignore[arg-type]


def probability(field: str, value: object, *, below_one: bool = False) -> float:
    """``value`` as a ``float`` in ``[0, 1]`` (``[0, 1)`` with ``below_one``)."""
    ok = is_real(value) and 0.0 <= value <= 1.0 and not (below_one and value == 1.0)  # type: ignore[operator]
    if not ok:
        raise ConfigError(field, f"expected a probability in [0, {'1)' if below_one else '1]'}, got {value!r}")
    return float(value)  # type: ignore[arg-type]


def flag(field: str, value: object) -> bool:
    """``value`` as a ``bool`` (Python or numpy)."""
    if not isinstance(value, bool | np.bool_):
        raise ConfigError(field, f"expected True or False, got {value!r}")
    return bool(value)


def choice(field: str, value: object, choices: type[E]) -> E:
    """``value`` as a member of the str-Enum ``choices`` (a member or its value)."""
    if isinstance(value, choices):
        return value
    try:
        return choices(value)
    except ValueError:
        allowed = ", ".join(repr(c.value) for c in choices)
        raise ConfigError(field, f"expected one of {allowed}, got {value!r}") from None


#: The longest planning horizon (the experiments' bound since their first version, now every planner's too).
MAX_HORIZON = 10**5


def horizon(value: object) -> int:
    """A planning horizon ``1 <= T <= MAX_HORIZON``: the one rule of every planner, agent and experiment (plans of
    a shorter horizon that cannot fit in memory are refused by their planner, with the bytes)."""
    return whole_number("horizon", value, low=1, high=MAX_HORIZON)


def precision(field: str, value: object) -> float:
    """A precision (inverse temperature) ``>= 0``: ``gamma``, ``alpha``."""
    return positive(field, value, allow_zero=True)


def memory_limit(value: object) -> float | None:
    """``None`` or a number of bytes ``> 0``."""
    if value is None:
        return None
    if not is_real(value) or not value > 0 or not math.isfinite(value):  # type: ignore[operator]
        raise ConfigError("memory_limit", f"expected a number of bytes > 0 or None, got {value!r}")
    return float(value)  # type: ignore[arg-type]


def seed_list(value: object) -> list:
    """One seed per run: a non-empty sequence of ints >= 0 or ``numpy.random.SeedSequence``\\ s."""
    if isinstance(value, str | bytes) or not isinstance(value, Sequence | range | np.ndarray):
        raise ConfigError("seeds", f"expected a sequence of seeds (one per run), got {type(value).__name__}")
    seeds = list(value)
    if not seeds:
        raise ConfigError("seeds", "expected at least one seed (one run)")
    for s in seeds:
        if not isinstance(s, np.random.SeedSequence) and not (is_whole(s) and s >= 0):
            raise ConfigError("seeds", f"expected whole numbers >= 0 or SeedSequences, got {s!r}")
    return seeds


# -- arrays -------------------------------------------------------------------------------------------------


def real_array(field: str, value: object, *, ndim: int) -> np.ndarray:
    """``value`` as a float array of at least ``ndim`` axes of finite real numbers (no complex, bool or object)."""
    try:
        raw = np.asarray(value)
        if np.iscomplexobj(raw):
            raise ModelError(field, "expected real numbers, got complex values")
        if raw.dtype == bool:
            raise ModelError(field, "expected numbers, got booleans (use a float array)")
        arr = raw.astype(float, copy=False)
    except (TypeError, ValueError) as exc:
        if isinstance(exc, ModelError):
            raise
        raise ModelError(field, f"expected an array of numbers ({str(exc).splitlines()[0]})") from None
    if arr.ndim < ndim:
        raise ModelError(field, f"expected {ndim} axes (plus optional batch axes), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = "NaN" if np.any(np.isnan(arr)) else "inf"
        raise ModelError(field, f"contains {bad}; every entry must be a finite number")
    return arr


def number_array(field: str, value: object, *, ndim: int) -> np.ndarray:
    """``value`` as a float array of at least ``ndim`` axes, finite and non-negative."""
    arr = real_array(field, value, ndim=ndim)
    if np.any(arr < 0):
        raise ModelError(field, f"contains negative entries (smallest {arr.min():.3g}); expected values >= 0")
    return arr


def distribution(field: str, value: object, *, ndim: int) -> np.ndarray:
    """``value`` as a float array whose slices along the first of its ``ndim`` trailing axes are distributions
    (``ndim = 1``: the entries of a vector; 2: the columns of a matrix; 3: the columns ``[:, s, u]``)."""
    arr = number_array(field, value, ndim=ndim)
    sums = arr.sum(axis=arr.ndim - ndim)
    worst = float(np.max(np.abs(sums - 1.0))) if sums.size else 0.0
    if worst > SUM_TOLERANCE:
        what = "entries" if ndim == 1 else "columns"
        raise ModelError(field, f"{what} must sum to 1 (largest deviation {worst:.3g})")
    return arr


#: The range of a Dirichlet count: a positive count below the smallest normal float (a subnormal) loses its
#: precision and its reciprocal overflows; one above 1e300 overflows the sums a learner forms.
COUNT_RANGE = (float(np.finfo(float).tiny), 1e300)


def dirichlet_count(field: str, value: object) -> float:
    """A flat Dirichlet count: a number in :data:`COUNT_RANGE`."""
    count = real_number(field, value)
    low, high = COUNT_RANGE
    if not low <= count <= high:
        raise ConfigError(field, f"expected a count in [{low:.3g}, {high:.3g}], got {value!r}")
    return count


def counts(field: str, value: object, *, ndim: int) -> np.ndarray:
    """Dirichlet counts: finite, non-negative, every column (first of the ``ndim`` trailing axes) summing to > 0,
    and no entry outside 0 or :data:`COUNT_RANGE` (no subnormal, nothing above 1e300)."""
    arr = number_array(field, value, ndim=ndim)
    low, high = COUNT_RANGE
    if np.any(((arr > 0) & (arr < low)) | (arr > high)):
        raise ModelError(field, f"expected counts of 0 or in [{low:.3g}, {high:.3g}] (no subnormal numbers)")
    if np.any(arr.sum(axis=arr.ndim - ndim) <= 0):
        raise ModelError(field, "every column needs a positive total count (add a small prior)")
    return arr


def settle(obj: object, name: str, value: object) -> None:
    """Store the checked ``value`` of field ``name`` on a frozen dataclass, from its ``__post_init__``."""
    object.__setattr__(obj, name, value)
