"""Novelty, the expected information gain about Dirichlet parameters, of columns stored as a background plus slots
(compiled).

A Dirichlet column with counts ``a_i`` and total ``a0 = sum_i a_i`` has the mean ``m_i = a_i / a0`` and, for the
next outcome drawn from it (the dense version is :func:`dpefe._src.efe.novelty_weights`)::

    w_i     = log a0 - log a_i + psi(a_i + 1) - psi(a0 + 1)      (0 where a_i = 0)
    novelty = sum_i m_i w_i

A column of a :class:`~dpefe._src.tables.ColumnTable` of counts has ``a_i = base`` for every entry but its slots,
where ``a_i = base + val[w]``, so its novelty costs ``O(slots)``: the entries without a slot share one term.
"""

from __future__ import annotations

import math

from numba import njit

__all__ = ["digamma", "entry_weight", "column_novelty"]


@njit(cache=True, inline="always")
def digamma(x):  # pragma: no cover - compiled
    """``psi(x)`` for ``x > 0``: the recurrence ``psi(x) = psi(x + 1) - 1/x`` up to ``x >= 10``, then the asymptotic
    series to the ``x^-14`` term (error below 1e-15)."""
    shift = 0.0
    while x < 10.0:
        shift -= 1.0 / x
        x += 1.0
    f = 1.0 / (x * x)
    tail = 1 / 240 + f * (-1 / 132 + f * (691 / 32760 - f / 12))
    series = f * (-1 / 12 + f * (1 / 120 + f * (-1 / 252 + f * tail)))
    return shift + math.log(x) - 0.5 / x + series


@njit(cache=True, inline="always")
def entry_weight(a, log_total, psi_total):  # pragma: no cover - compiled
    """``w = log a0 - log a + psi(a + 1) - psi(a0 + 1)`` of one count ``a`` (0 for ``a = 0``), given
    ``log a0`` and ``psi(a0 + 1)``."""
    if a <= 0.0:
        return 0.0
    return log_total - math.log(a) + digamma(a + 1.0) - psi_total


@njit(cache=True, inline="always")
def column_novelty(base, total, fill, val, num_rows):  # pragma: no cover - compiled
    """``sum_i m_i w_i`` of a column of counts: ``base`` on every one of ``num_rows`` entries, plus ``val[:fill]``
    on its slots; ``total`` is the sum of all its counts."""
    log_t = math.log(total)
    psi_t = digamma(total + 1.0)
    g = 0.0
    if base > 0.0 and fill < num_rows:
        g = (num_rows - fill) * base / total * entry_weight(base, log_t, psi_t)
    for j in range(fill):
        a = base + val[j]
        g += a / total * entry_weight(a, log_t, psi_t)
    return g
