"""DPEFE on column tables (compiled): the immediate term and the backward recursion (eq. 32).

A transition table (:class:`~dpefe._src.tables.ColumnTable` with columns ``(S, U)``) gives, for run ``r``,
``B[s', s, u] = x0[s, u] + val[s, u, w] / total[s, u]`` at its slots and ``x0 = base / total`` elsewhere, so
``sum_s' B[s', s, u] v[s'] = x0 sum(v) + sum_w val v[idx] / total`` costs ``O(S U + nnz)``. ``rows[i]`` names the
table row of the ``i``-th plan (0 for a table shared by every run).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from .efe import preference_sums, state_efe
from .novelty import column_novelty
from .vexp import exp_neg

__all__ = ["immediate_efe", "backward_induction"]


@njit(cache=True, parallel=True)
def immediate_efe(table, rows, lc, likelihood, terms, memo, out):  # pragma: no cover - compiled
    """``out[i, u, s] = risk + ambiguity - novelty * novelty_B`` of ``B[:, s, u]`` of table row ``rows[i]``
    (``G[T-1]``); the plans run in parallel.

    Args:
        table: the table's :class:`~dpefe._src.kernels.records.TableArrays`.
        lc: ``[k, O]`` log-preferences of each plan.
        likelihood: a :class:`~dpefe._src.kernels.records.SharedLikelihood`.
        terms: an :class:`~dpefe._src.kernels.records.EFETerms`: the ambiguity, and the weight of the novelty of
            each column (:func:`~dpefe._src.kernels.novelty.column_novelty`; the table then holds Dirichlet
            counts), 0 for none.
        memo: the terms of each table row's last plan and the columns they came from (the arrays of
            :class:`~dpefe._src.planning.dp._TermMemo`), or empty arrays for none. A column equal to its copy
            there, under the same ``lc``, ambiguity and novelty, takes its term from the memo: the same numbers,
            as a term is a pure function of them. ``rows`` must then differ from each other (each plan rewrites
            its row's memo).
    """
    O = lc.shape[1]
    keep = memo[0].size > 0
    for i in prange(rows.size):
        scratch = (np.zeros(O), np.zeros(O, dtype=np.int8), np.zeros(O, dtype=np.int64))
        _immediate_one(table, rows[i], lc[i], likelihood, terms, memo, scratch, out[i])
        if keep:
            _remember(rows[i], lc[i], terms, table, out[i], memo)


@njit(cache=True, _nrt=False)  # no reference counts (see kernels.rollout): each column's calls counted their arrays
def _immediate_one(table, r, lci, likelihood, terms, memo, scratch, out):  # pragma: no cover - compiled
    """:func:`immediate_efe` of table row ``r`` under ``lci [O]`` into ``out [U, S]``; ``scratch`` the zero
    arrays ``(q, mark, touched)`` of :func:`~dpefe._src.kernels.efe.risk_csc`, left zero."""
    base, total, fill, idx, val = table
    m_valid, m_key, m_lc, m_term = memo[0], memo[1], memo[2], memo[8]
    with_ambiguity, novelty = terms.ambiguity, terms.novelty
    S, U = base.shape[1], base.shape[2]
    sums = preference_sums(lci, likelihood)
    same = memo[0].size > 0 and m_valid[r] and m_key[r, 0] == with_ambiguity and m_key[r, 1] == novelty
    if same:
        for o in range(lci.size):
            if m_lc[r, o] != lci[o]:
                same = False
                break
    for s in range(S):
        for u in range(U):
            if same and _column_as_memo(r, s, u, table, memo):
                out[u, s] = m_term[r, u, s]
                continue
            inv = 1.0 / total[r, s, u]
            x0 = base[r, s, u] * inv
            ids, vs = idx[r, s, u], val[r, s, u]
            g = state_efe((x0, ids, vs, fill[r, s, u], inv), S, likelihood, lci, sums, with_ambiguity, scratch)
            if novelty > 0.0:
                g -= novelty * column_novelty(base[r, s, u], total[r, s, u], fill[r, s, u], vs, S)
            out[u, s] = g


@njit(cache=True, inline="always")
def _column_as_memo(r, s, u, table, memo):  # pragma: no cover - compiled
    """Whether column ``(s, u)`` of table row ``r`` equals its copy in ``memo``, slot by slot."""
    base, total, fill, idx, val = table
    m_base, m_total, m_start, m_idx, m_val = memo[3], memo[4], memo[5], memo[6], memo[7]
    c = s * base.shape[2] + u
    lo, hi = m_start[r, c], m_start[r, c + 1]
    if base[r, s, u] != m_base[r, c] or total[r, s, u] != m_total[r, c] or fill[r, s, u] != hi - lo:
        return False
    for j in range(hi - lo):
        if idx[r, s, u, j] != m_idx[r, lo + j] or val[r, s, u, j] != m_val[r, lo + j]:
            return False
    return True


@njit(cache=True, _nrt=False)  # not inlined: inlined in the prange body, its last stores were lost (numba 0.68)
def _remember(r, lci, key, table, terms, memo):  # pragma: no cover - compiled
    """Copy table row ``r``'s columns (their slots one after another), ``lci``, the key ``(ambiguity, novelty)``
    of ``key`` (:class:`~dpefe._src.kernels.records.EFETerms`) and the plan's ``terms [U, S]`` into ``memo``."""
    base, total, fill, idx, val = table
    m_valid, m_key, m_lc, m_base, m_total, m_start, m_idx, m_val, m_term = memo
    S, U = base.shape[1], base.shape[2]
    n = 0
    for s in range(S):
        for u in range(U):
            c = s * U + u
            m_base[r, c] = base[r, s, u]
            m_total[r, c] = total[r, s, u]
            m_start[r, c] = n
            for j in range(fill[r, s, u]):
                m_idx[r, n] = idx[r, s, u, j]
                m_val[r, n] = val[r, s, u, j]
                n += 1
            m_term[r, u, s] = terms[u, s]
    m_start[r, S * U] = n
    for o in range(lci.size):
        m_lc[r, o] = lci[o]
    m_key[r, 0] = key.ambiguity
    m_key[r, 1] = key.novelty
    m_valid[r] = True


@njit(cache=True, parallel=True)
def backward_induction(table, rows, immediate, horizon, gamma, G, out_rows):  # pragma: no cover - compiled
    """The recursion of eq. 32 for each plan ``i``, written to ``G[out_rows[i]]`` ``[T, U, S]``::

        G[T-1] = immediate[i]
        G[k, u, s] = immediate[i, u, s] + sum_s' B[s', s, u] V_{k+1}[s']
        V_{k+1}[s'] = sum_u' softmax(-gamma G[k+1, :, s'])[u'] G[k+1, u', s']

    The plans run in parallel; each first copies its run's slots into one contiguous list (divided by their
    column's total), which the ``T - 1`` steps then read.
    """
    base, total, fill, idx, val = table
    S, U = base.shape[1], base.shape[2]
    for i in prange(rows.size):
        r = rows[i]
        x0 = np.empty((U, S))
        start = np.empty(U * S + 1, dtype=np.int64)
        n = 0
        for u in range(U):
            for s in range(S):
                n += fill[r, s, u]
        cidx = np.empty(n, dtype=np.int64)
        cval = np.empty(n)
        n = 0
        for u in range(U):
            for s in range(S):
                inv = 1.0 / total[r, s, u]
                x0[u, s] = base[r, s, u] * inv
                start[u * S + s] = n
                for j in range(fill[r, s, u]):
                    cidx[n] = idx[r, s, u, j]
                    cval[n] = val[r, s, u, j] * inv
                    n += 1
        start[U * S] = n
        _recursion(immediate[i], x0, start, cidx, cval, horizon, gamma, G[out_rows[i]])


@njit(cache=True, inline="always")
def _recursion(immediate, x0, start, cidx, cval, horizon, gamma, G):  # pragma: no cover - compiled
    """eq. 32 on one run's compacted table: ``G [T, U, S]`` from ``immediate [U, S]``."""
    U, S = immediate.shape
    v = np.empty(S)
    scratch = (
        np.empty(S),
        np.empty(S, dtype=np.int64),
        np.empty((U - 1) * S),
        np.empty((U - 1) * S),
        np.empty((U - 1) * S, dtype=np.int64),
        np.empty((U - 1) * S),
        np.empty(S),
        np.empty(S),
    )
    G[horizon - 1] = immediate
    one = np.uint64(1)
    for k in range(horizon - 2, -1, -1):
        vsum = _expected_values(G[k + 1], gamma, v, scratch)
        now = G[k]
        for u in range(U):
            for s in range(S):
                c = np.uint64(u * S + s)  # unsigned indices: numba wraps signed ones, half of these products' time
                a = 0.0
                for j in range(np.uint64(start[c]), np.uint64(start[c + one])):
                    a += cval[j] * v[np.uint64(cidx[j])]
                now[u, s] = immediate[u, s] + x0[u, s] * vsum + a


@njit(cache=True, inline="always")
def _expected_values(later, gamma, v, scratch):  # pragma: no cover - compiled
    """``v[s] = E_{Q(u|s)} later[u, s]`` with ``Q = softmax(-gamma later[:, s])`` for ``later [U, S]``; returns
    ``sum(v)``.

    Each state's expectation is its best action's value plus the weighted others,
    ``(m + sum_{u != best} w_u later[u, s]) / (1 + sum_{u != best} w_u)`` with ``w_u = exp(-gamma (later[u, s] - m))``
    (a tie weighs exactly 1). The others' weights of a step, ``(U - 1) S`` of them, are computed in one vectorised
    pass (:func:`exp_neg`); those beyond :data:`~dpefe._src.kernels.vexp.EXP_NEG_LIMIT` (below 3.3e-308) are 0.
    """
    U, S = later.shape
    m, best, d, w, bits, others, num, den = scratch
    for s in range(S):
        m[s] = later[0, s]
        best[s] = 0
    for u in range(1, U):
        for s in range(S):
            x = later[u, s]
            lower = x < m[s]
            m[s] = x if lower else m[s]
            best[s] = u if lower else best[s]
    for k in range(U - 1):  # the k-th other action of state s is k, or k + 1 from its best on
        for s in range(S):
            at_k, after_k = later[k, s], later[k + 1, s]  # both loaded: a conditional load does not vectorise
            x = after_k if k >= best[s] else at_k
            others[k * S + s] = x
            d[k * S + s] = gamma * (x - m[s])
    exp_neg(d, w, bits)
    for s in range(S):
        num[s] = m[s]
        den[s] = 1.0
    for k in range(U - 1):  # the actions outside, the states inside: the states vectorise
        for s in range(S):
            wk = w[k * S + s]
            den[s] += wk
            num[s] += wk * others[k * S + s] if wk > 0.0 else 0.0
    vsum = 0.0
    for s in range(S):
        v[s] = num[s] / den[s]
        vsum += v[s]
    return vsum
