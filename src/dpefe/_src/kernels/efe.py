"""The risk and ambiguity of a state distribution that is a flat background plus sparse entries (compiled).

A distribution ``p [S]`` here is ``p[s] = x0`` for every state but ``n`` entries ``p[idx[j]] = x0 + scale * val[j]``
(a column of a :class:`~dpefe._src.tables.ColumnTable`, or a predicted belief), handed over as
``dist = (x0, idx, val, n, scale)``; the likelihood is a :class:`~dpefe._src.kernels.records.SharedLikelihood`.
Its outcome distribution is ``qo = A @ p`` and (eq. 27, the dense version is :mod:`dpefe._src.efe`)::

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
def risk_identity(dist, S, lc, sum_lc):  # pragma: no cover - compiled
    """``KL(p || C)`` for ``A = I`` (see the module docstring); ``sum_lc = sum_o log C_o``."""
    x0, idx, val, n, scale = dist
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
def risk_csc(dist, likelihood, lc, r_lc, scratch):  # pragma: no cover - compiled
    """``KL(A @ p || C)`` for a known ``A`` (see the module docstring), from its columns, row sums ``r = A @ 1``
    and ``[sum r, sum f(r)]``; ``r_lc = r . log C``; ``scratch = (q, mark, touched)``: ``q``, ``mark`` (``[O]``,
    zero) and ``touched`` (``[O]``), left zero.
    """
    x0, idx, val, n, scale = dist
    q, mark, touched = scratch
    indptr, indices, data = likelihood.col_indptr, likelihood.col_indices, likelihood.col_data
    rsum, log_r, stats = likelihood.row_sums, likelihood.log_row_sums, likelihood.sums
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
def ambiguity(dist, h, sum_h):  # pragma: no cover - compiled
    """``sum_s p[s] H(A[:, s])`` with ``h = H(A)`` ``[S]`` and ``sum_h = sum(h)``."""
    x0, idx, val, n, scale = dist
    a = x0 * sum_h
    for j in range(n):
        a += scale * val[j] * h[idx[j]]
    return a


@njit(cache=True, inline="always")
def preference_sums(lc, likelihood):  # pragma: no cover - compiled
    """``(sum_o log C_o, r . log C)`` of log-preferences ``lc [O]``, which the risks above take: the first for
    ``A = I`` (kind 0), the second for a known ``A`` (kind 1, with row sums ``r``); the other is 0."""
    if likelihood.kind == 1:
        return 0.0, np.dot(likelihood.row_sums, lc)
    return lc.sum(), 0.0


@njit(cache=True, inline="always")
def state_efe(dist, S, likelihood, lc, sums, with_ambiguity, scratch):  # pragma: no cover - compiled
    """Risk (``A = I`` for kind 0, else the known ``A``) plus, ``with_ambiguity``, the ambiguity of the
    background-plus-entries distribution ``dist`` (module docstring); ``sums`` from :func:`preference_sums`,
    ``scratch`` that of :func:`risk_csc`."""
    if likelihood.kind == 0:
        g = risk_identity(dist, S, lc, sums[0])
    else:
        g = risk_csc(dist, likelihood, lc, sums[1], scratch)
    if with_ambiguity:
        g += ambiguity(dist, likelihood.entropy, likelihood.entropy_sum)
    return g
