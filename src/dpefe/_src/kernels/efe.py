"""The risk and ambiguity of a state distribution that is a flat background plus sparse entries (compiled).

A distribution ``p [S]`` here is ``p[s] = x0`` for every state but ``n`` entries ``p[idx[j]] = x0 + scale * val[j]``
(a column of a :class:`~dpefe._src.tables.ColumnTable`, or a predicted belief). Its outcome distribution is
``qo = A @ p`` and (eq. 27, the dense version is :mod:`dpefe._src.efe`)::

    risk      = KL(qo || C) = sum_o qo log qo - qo log C
    ambiguity = sum_s p[s] H(A[:, s])

With ``A = I``: ``qo = p``. With a known ``A`` (CSC arrays), ``qo = x0 r + Q`` where ``r = A @ 1`` and
``Q = A @ (scale * val)`` is sparse, so ``sum_o f(qo_o)`` (``f(x) = x log x``) is the background's closed form
``x0 log(x0) sum(r) + x0 sum f(r)`` plus ``f(x0 r_o + Q_o) - f(x0 r_o)`` over the nonzeros of ``Q``, and
``sum_o qo_o log C_o = x0 (r . log C) + Q . log C``. Either way the cost is ``O(n)`` (times the nonzeros of a
column of ``A``), not ``O(S)``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["xlogx", "risk_identity", "risk_csc", "ambiguity", "preference_sums", "state_efe"]


@njit(cache=True, inline="always")
def xlogx(x):  # pragma: no cover - compiled
    """``x log x`` with ``0 log 0 = 0``."""
    return x * math.log(x) if x > 0.0 else 0.0


@njit(cache=True, inline="always")
def risk_identity(x0, idx, val, n, scale, S, lc, sum_lc):  # pragma: no cover - compiled
    """``KL(p || C)`` for ``A = I`` (see the module docstring); ``sum_lc = sum_o log C_o``."""
    r = 0.0
    lc_entries = 0.0
    for j in range(n):
        m = x0 + scale * val[j]
        o = idx[j]
        r += xlogx(m) - m * lc[o]
        lc_entries += lc[o]
    if x0 > 0.0:
        r += (S - n) * xlogx(x0) - x0 * (sum_lc - lc_entries)
    return r


@njit(cache=True, inline="always")
def risk_csc(x0, idx, val, n, scale, a_csc, lc, r_lc, q, mark, touched):  # pragma: no cover - compiled
    """``KL(A @ p || C)`` for a known ``A`` (see the module docstring).

    ``a_csc = (indptr, indices, data, r, log r, [sum r, sum f(r)])`` with ``r = A @ 1`` (``log r`` 0 where
    ``r = 0``); ``r_lc = r . log C``; ``q``, ``mark`` (``[O]``, zero) and ``touched`` (``[O]``) are scratch, left
    zero.
    """
    indptr, indices, data, rsum, log_r, stats = a_csc
    nt = 0
    one = np.uint64(1)
    for j in range(n):
        w = scale * val[j]
        s = np.uint64(idx[j])  # unsigned indices: no negative-index wraparound on every access
        for k in range(np.uint64(indptr[s]), np.uint64(indptr[s + one])):
            o = np.uint64(indices[k])
            if mark[o] == 0:
                mark[o] = 1
                touched[nt] = o
                nt += 1
            q[o] += w * data[k]
    ent = 0.0
    cross = 0.0
    log_x0 = 0.0
    if x0 > 0.0:
        log_x0 = math.log(x0)
        ent = x0 * log_x0 * stats[0] + x0 * stats[1]
        cross = x0 * r_lc
    for t in range(nt):
        o = touched[t]
        b = x0 * rsum[o]
        background = b * (log_x0 + log_r[o]) if b > 0.0 else 0.0  # f(x0 r_o) without a logarithm
        ent += xlogx(b + q[o]) - background
        cross += q[o] * lc[o]
        q[o] = 0.0
        mark[o] = 0
    return ent - cross


@njit(cache=True, inline="always")
def ambiguity(x0, idx, val, n, scale, h, sum_h):  # pragma: no cover - compiled
    """``sum_s p[s] H(A[:, s])`` with ``h = H(A)`` ``[S]`` and ``sum_h = sum(h)``."""
    a = x0 * sum_h
    for j in range(n):
        a += scale * val[j] * h[idx[j]]
    return a


@njit(cache=True, inline="always")
def preference_sums(lc, rsum, a_kind):  # pragma: no cover - compiled
    """``(sum_o log C_o, r . log C)`` of log-preferences ``lc [O]``, which the risks above take: the first for
    ``A = I`` (``a_kind`` 0), the second for a known ``A`` (``a_kind`` 1, with row sums ``rsum``); the other is 0."""
    if a_kind == 1:
        return 0.0, np.dot(rsum, lc)
    return lc.sum(), 0.0


@njit(cache=True, inline="always")
def state_efe(x0, idx, val, n, scale, S, a_kind, a_csc, lc, sums, h, sum_h, with_ambiguity, q, mark, touched):  # noqa: E501  # pragma: no cover
    """Risk (``A = I`` for ``a_kind`` 0, else the known ``A`` of ``a_csc``) plus, ``with_ambiguity``, the ambiguity
    of the background-plus-entries distribution (module docstring); ``sums`` from :func:`preference_sums`."""
    if a_kind == 0:
        g = risk_identity(x0, idx, val, n, scale, S, lc, sums[0])
    else:
        g = risk_csc(x0, idx, val, n, scale, a_csc, lc, sums[1], q, mark, touched)
    if with_ambiguity:
        g += ambiguity(x0, idx, val, n, scale, h, sum_h)
    return g
