"""DPEFE on column tables (compiled): the immediate term and the backward recursion (eq:eq.rec.pl).

A transition table (:class:`~dpefe._src.tables.ColumnTable` with columns ``(S, U)``) gives, for run ``r``,
``B[s', s, u] = x0[s, u] + val[s, u, w] / total[s, u]`` at its slots and ``x0 = base / total`` elsewhere, so
``sum_s' B[s', s, u] v[s'] = x0 sum(v) + sum_w val v[idx] / total`` costs ``O(S U + nnz)``. ``rows[i]`` names the
table row of the ``i``-th plan (0 for a table shared by every run).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .efe import ambiguity, risk_csc, risk_identity

__all__ = ["immediate_efe", "backward_induction"]


@njit(cache=True)
def immediate_efe(table, rows, lc, a_kind, a_csc, h, with_ambiguity, out):  # pragma: no cover - compiled
    """``out[i, u, s] = risk + ambiguity`` of ``B[:, s, u]`` of table row ``rows[i]`` (``G[T-1]``).

    Args:
        table: ``(base, total, fill, idx, val)`` arrays of the table.
        lc: ``[k, O]`` log-preferences of each plan.
        a_kind: 0 for ``A = I``, 1 for a known ``A`` given as ``a_csc`` (:func:`~dpefe._src.kernels.efe.risk_csc`).
        h: ``[S]`` entropy of each column of ``A`` (zeros for ``A = I``).
    """
    base, total, fill, idx, val = table
    S, U = base.shape[1], base.shape[2]
    rsum = a_csc[3]
    O = lc.shape[1]
    q = np.zeros(O)
    mark = np.zeros(O, dtype=np.int8)
    touched = np.zeros(O, dtype=np.int64)
    sum_h = h.sum()
    for i in range(rows.size):
        r = rows[i]
        lci = lc[i]
        sum_lc = lci.sum()
        r_lc = np.dot(rsum, lci) if a_kind == 1 else 0.0
        for s in range(S):
            for u in range(U):
                inv = 1.0 / total[r, s, u]
                x0 = base[r, s, u] * inv
                n = fill[r, s, u]
                ids = idx[r, s, u]
                vs = val[r, s, u]
                if a_kind == 0:
                    g = risk_identity(x0, ids, vs, n, inv, S, lci, sum_lc)
                else:
                    g = risk_csc(x0, ids, vs, n, inv, a_csc, lci, r_lc, q, mark, touched)
                if with_ambiguity:
                    g += ambiguity(x0, ids, vs, n, inv, h, sum_h)
                out[i, u, s] = g


@njit(cache=True)
def backward_induction(table, rows, immediate, horizon, gamma, G, out_rows):  # pragma: no cover - compiled
    """The recursion of eq:eq.rec.pl for each plan ``i``, written to ``G[out_rows[i]]`` ``[T, U, S]``::

    G[T-1] = immediate[i]
    G[k, u, s] = immediate[i, u, s] + sum_s' B[s', s, u] V_{k+1}[s']
    V_{k+1}[s'] = sum_u' softmax(-gamma G[k+1, :, s'])[u'] G[k+1, u', s']
    """
    base, total, fill, idx, val = table
    S, U = base.shape[1], base.shape[2]
    v = np.empty(S)
    x0 = np.empty((S, U))
    inv = np.empty((S, U))
    w = np.empty(U)
    for i in range(rows.size):
        r = rows[i]
        g_out = G[out_rows[i]]
        for s in range(S):
            for u in range(U):
                inv[s, u] = 1.0 / total[r, s, u]
                x0[s, u] = base[r, s, u] * inv[s, u]
        for u in range(U):
            for s in range(S):
                g_out[horizon - 1, u, s] = immediate[i, u, s]
        for k in range(horizon - 2, -1, -1):
            later = g_out[k + 1]
            vsum = 0.0
            for s in range(S):  # V_{k+1}[s] = E_{Q(u|s)} G[k+1, u, s], Q = softmax(-gamma G)
                m = later[0, s]
                for u in range(1, U):
                    m = min(m, later[u, s])
                num = 0.0
                den = 0.0
                for u in range(U):
                    w[u] = math.exp(-gamma * (later[u, s] - m))
                    den += w[u]
                    num += w[u] * later[u, s]
                v[s] = num / den
                vsum += v[s]
            for s in range(S):
                for u in range(U):
                    acc = x0[s, u] * vsum
                    ids = idx[r, s, u]
                    vs = val[r, s, u]
                    a = 0.0
                    for j in range(fill[r, s, u]):
                        a += vs[j] * v[ids[j]]
                    g_out[k, u, s] = immediate[i, u, s] + acc + a * inv[s, u]
