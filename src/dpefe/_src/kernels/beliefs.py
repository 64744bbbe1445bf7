"""Agent steps on sparse models (compiled): belief prediction, the observation update, count updates, the one-step
expected free energy (with the novelty of a learned ``B``) and the expected free energy of a plan under a belief.

The dense versions are :mod:`dpefe._src.inference`, :mod:`dpefe._src.learning` and :mod:`dpefe._src.efe`; the
tests check that both give the same numbers.

**Beliefs** of N runs (:class:`~dpefe._src.kernels.records.SparseBelief`): ``qs [N, S]`` (every entry's value),
and for each run the states listed in ``supp[n, :nsupp[n]]`` and a background ``bg[n]``: every state not listed
has ``qs[n, s] == bg[n]``. The
background is 0 unless the last observation update left a significant mass on every state (then it is the
common value of the unlisted states). Entries at or below the belief tolerance are set to 0 and the others
renormalised, so a step costs ``O(support * slots)``, not ``O(S)``.

**Transitions** are column tables (:mod:`dpefe._src.tables`, as
:class:`~dpefe._src.kernels.records.TableArrays` ``(base, total, fill, idx, val)``); a table with one matrix is
shared by every run. **Likelihoods** (:class:`~dpefe._src.kernels.records.SharedLikelihood`) are ``A = I``
(kind 0) or a known ``A`` given by its rows (CSR: ``indptr, indices, data``) for the observation update and its
columns (CSC plus row sums) for the risk. Perception reads a :class:`~dpefe._src.kernels.records.Perception`.

Perception (eq. 10, eq. 8), with the floored logarithms of the dense path, ``f = LOG_FLOOR``::

    prior[s'] = sum_s qs[s] B[s', s, u]       = bgP + acc[s']   (acc sparse)
    post[s]   = max(prior[s], f) max(A[o, s], f) / Z

Outside the states touched by ``acc`` and the row ``A[o, :]``, ``prior = bgP`` and ``A = 0``, so every such state
has the same weight ``max(bgP, f) f``; ``Z`` includes them all.

Learning (eq. 11): ``b[:, s, u] += lr qs_prev[s] post`` for every ``s`` in the previous belief; a posterior
background adds to the column's background count, its listed states to their slots.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ..maths import LOG_FLOOR
from .efe import preference_sums, state_efe
from .novelty import digamma, entry_weight
from .records import Perception

__all__ = [
    "observe",
    "observe_one",
    "observe_scratch",
    "reset",
    "one_step_efe",
    "one_step_one",
    "plan_efe_one",
    "one_step_scratch",
    "plan_efe",
    "table_change",
]


@njit(cache=True, inline="always")
def _predict(n, u, belief, table, r, acc, mark, touched):  # pragma: no cover - compiled
    """``prior = B[:, :, u] @ qs[n]`` as ``bgP + acc`` at ``touched[:nt]`` (``table`` a :class:`TableArrays`, ``r``
    its matrix): returns ``(bgP, nt)``."""
    qs, supp, nsupp, bg = belief
    base, total, fill, idx, val = table
    S = qs.shape[1]
    dense = bg[n] > 0.0
    count = S if dense else nsupp[n]
    bgp = 0.0
    nt = 0
    for i in range(count):
        s = i if dense else supp[n, i]
        w = qs[n, s]
        inv = 1.0 / total[r, s, u]
        bgp += w * base[r, s, u] * inv
        wi = w * inv
        for j in range(fill[r, s, u]):
            t = np.uint64(idx[r, s, u, j])  # unsigned: no negative-index wraparound
            if mark[t] == 0:
                mark[t] = 1
                touched[nt] = t
                nt += 1
            acc[t] += wi * val[r, s, u, j]
    return bgp, nt


@njit(cache=True, inline="always")
def _posterior(o, bgp, nt, likelihood, tol, scratch):  # pragma: no cover - compiled
    """The observation update of a prediction ``(bgp, acc at touched[:nt])`` with observation ``o``.

    Appends the states of the row ``A[o, :]`` to ``touched``; writes each candidate's posterior to ``post[t]``.
    Returns ``(number of candidates, background of the posterior)`` (0 when it is at most ``tol``). ``scratch``
    from :func:`observe_scratch`.
    """
    acc, post, aval, mark, touched = scratch[0], scratch[1], scratch[2], scratch[3], scratch[4]
    S = acc.shape[0]
    a_kind = likelihood.kind
    indptr, indices, data = likelihood.row_indptr, likelihood.row_indices, likelihood.row_data
    if a_kind == 0:
        first, last = 0, 1
    else:
        first, last = indptr[o], indptr[o + 1]
    for k in range(first, last):
        t = o if a_kind == 0 else indices[k]
        if mark[t] == 0:
            mark[t] = 1
            touched[nt] = t
            nt += 1
        aval[t] = 1.0 if a_kind == 0 else data[k]
    w_out = max(bgp, LOG_FLOOR) * LOG_FLOOR
    Z = (S - nt) * w_out
    for i in range(nt):
        t = touched[i]
        w = max(bgp + acc[t], LOG_FLOOR) * max(aval[t], LOG_FLOOR)
        post[t] = w
        Z += w
    for i in range(nt):
        post[touched[i]] /= Z
    background = w_out / Z
    return nt, (background if background > tol and nt < S else 0.0)


@njit(cache=True, inline="always")
def _missing_slots(c_fill, c_idx, keep, post_states):  # pragma: no cover - compiled
    """How many of ``post_states[:keep]`` have no slot in a column (``c_fill`` slots ``c_idx``)."""
    missing = 0
    for j in range(keep):
        t = post_states[j]
        found = False
        for w in range(c_fill):
            if c_idx[w] == t:
                found = True
                break
        if not found:
            missing += 1
    return missing


@njit(cache=True, inline="always")
def _learn_column(counts, n, s, u, weight, posterior, inc):  # pragma: no cover - compiled
    """``b[:, s, u] += weight * post`` in place, ``posterior = (background, keep, states, values)`` (the listed
    states ``states[:keep]``); returns the largest change of the column's mean."""
    base, total, fill, idx, val = counts
    post_bg, keep, post_states, post_vals = posterior
    S = post_states.shape[0]
    t0, b0 = total[n, s, u], base[n, s, u]
    f1 = fill[n, s, u]
    mass = S * post_bg
    for j in range(keep):
        t = post_states[j]
        add = weight * (post_vals[j] - post_bg)
        mass += post_vals[j] - post_bg
        slot = -1
        for w in range(f1):
            if idx[n, s, u, w] == t:
                slot = w
                break
        if slot < 0:
            slot = f1
            idx[n, s, u, slot] = t
            val[n, s, u, slot] = 0.0
            f1 += 1
        inc[slot] += add
    b1 = b0 + weight * post_bg
    t1 = t0 + weight * mass
    change = abs(b1 / t1 - b0 / t0) if f1 < S else 0.0  # the entries without a slot
    for w in range(f1):
        v0 = val[n, s, u, w]
        v1 = v0 + inc[w]
        inc[w] = 0.0
        change = max(change, abs((b1 + v1) / t1 - (b0 + v0) / t0))
        val[n, s, u, w] = v1
    base[n, s, u] = b1
    total[n, s, u] = t1
    fill[n, s, u] = f1
    return change


@njit(cache=True, parallel=True)
def observe(batch, todo, belief, model, counts, likelihood, step, out):  # pragma: no cover - compiled
    """One step of perception and learning for the runs ``rows[todo]`` (module docstring), in place.

    ``todo`` (positions into the step's arrays and ``change``) is split into ``len(stop)`` chunks, stepped in
    parallel.

    Args:
        batch: ``(rows, actions, obs)`` ``[k]``, the step of each run.
        belief: a :class:`SparseBelief`.
        model, counts: the transitions the runs perceive with (:class:`TableArrays`, ``R = 1``: shared) and the
            counts they learn into (the same arrays when ``B`` is known); likelihood: a :class:`SharedLikelihood`.
        step: ``(learn, rate, tol)``: whether the step adds to the counts, the learning rate, the belief tolerance.
        out: ``(change, stop, need)``: ``change [k]`` is set to each run's largest change of a mean; ``stop``,
            ``need`` ``[chunks]``: a chunk that meets a run whose count update needs more slots per column than
            the counts have stops there, before changing it: ``stop`` is that run's index in ``todo`` (else -1)
            and ``need`` the slots it needs.
    """
    chunks = out[1].size
    for c in prange(chunks):
        lo, hi = c * todo.size // chunks, (c + 1) * todo.size // chunks
        scratch = observe_scratch(belief.values.shape[1], counts.indices.shape[-1])
        # Unpacked here and stored one array at a time: a parallel loop of numba 0.68 loses the stores of a tuple
        # assignment to arrays unpacked from a tuple.
        learn, rate, tol = step
        perception = Perception(model, counts, rate, tol, likelihood)
        at, width = _observe_rows(batch, todo, (lo, hi), learn, belief, perception, out[0], scratch)
        out[1][c] = at
        out[2][c] = width


@njit(cache=True, _nrt=False)  # without reference counts, as the rollouts (kernels.rollout)
def _observe_rows(batch, todo, span, learn, belief, perception, change, scratch):  # pragma: no cover - compiled
    """:func:`observe` for the positions ``todo[lo:hi]``, ``span = (lo, hi)``; ``(-1, 0)`` when done, else
    ``(position in todo, slots needed)``."""
    rows, actions, obs = batch
    lo, hi = span
    for p in range(lo, hi):
        i = todo[p]
        width, change[i] = observe_one(rows[i], actions[i], obs[i], learn, belief, perception, scratch)
        if width > 0:
            return p, width
    return -1, 0


@njit(cache=True)
def observe_scratch(S, width):  # pragma: no cover - compiled
    """The scratch arrays of :func:`observe_one` for ``S`` states and tables of ``width`` slots (left zero)."""
    return (
        np.zeros(S), np.zeros(S), np.zeros(S), np.zeros(S, dtype=np.int8), np.zeros(S, dtype=np.int64),
        np.zeros(S, dtype=np.int64), np.zeros(S), np.zeros(width + S),
    )  # fmt: skip


@njit(cache=True, inline="always")
def observe_one(n, u, o, learn, belief, perception, scratch):  # pragma: no cover - compiled
    """Perception and, ``learn``, learning of run ``n`` after action ``u`` and observation ``o`` (:func:`observe`).

    Returns ``(0, change)`` with the largest change of a mean, or ``(slots needed, 0)`` when the count update
    needs more slots per column than the counts have (nothing is changed then). ``scratch`` from
    :func:`observe_scratch` (for at least the table's width).
    """
    qs = belief.values
    S = qs.shape[1]
    model, counts = perception.model, perception.counts
    acc, post, aval, mark, touched, post_states, post_vals, inc = scratch
    r = 0 if model.base.shape[0] == 1 else n
    bgp, nt = _predict(n, u, belief, model, r, acc, mark, touched)
    nt, post_bg = _posterior(o, bgp, nt, perception.likelihood, perception.tol, scratch)
    tol = perception.tol
    keep = 0
    mass = (S - nt) * post_bg
    for j in range(nt):
        t = touched[j]
        v = post[t] if post[t] > tol else 0.0
        if post_bg > 0.0 or v > 0.0:  # with a background, a candidate set to 0 must be listed
            post_states[keep] = t
            post_vals[keep] = v
            mass += v
            keep += 1
        acc[t] = 0.0
        aval[t] = 0.0
        mark[t] = 0
    for j in range(keep):  # the entries set to 0 leave their mass to the others
        post_vals[j] /= mass
    post_bg /= mass
    posterior = (post_bg, keep, post_states, post_vals)
    change = 0.0
    if learn:
        width = _width_needed(counts, n, u, belief, keep, post_states)
        if width > counts.indices.shape[-1]:
            return width, 0.0
        supp, nsupp, bg = belief.support, belief.count, belief.background
        dense = bg[n] > 0.0
        for m in range(S if dense else nsupp[n]):
            s = m if dense else supp[n, m]
            c = _learn_column(counts, n, s, u, perception.rate * qs[n, s], posterior, inc)
            change = max(change, c)
    _write_belief(n, belief, posterior)
    return 0, change


@njit(cache=True, inline="always")
def _width_needed(counts, n, u, belief, keep, post_states):  # pragma: no cover - compiled
    """The slots per column the count update of run ``n`` needs (at least the table's width)."""
    fill, idx = counts.fill, counts.indices
    supp, nsupp, bg = belief.support, belief.count, belief.background
    width = idx.shape[-1]
    need = width
    dense = bg[n] > 0.0
    for m in range(belief.values.shape[1] if dense else nsupp[n]):
        s = m if dense else supp[n, m]
        f = fill[n, s, u]
        if f + keep > width:
            need = max(need, f + _missing_slots(f, idx[n, s, u], keep, post_states))
    return need


@njit(cache=True, inline="always")
def _write_belief(n, belief, posterior):  # pragma: no cover - compiled
    """Run ``n``'s belief becomes ``posterior = (background, keep, states, values)``."""
    qs, supp, nsupp, bg = belief
    post_bg, keep, post_states, post_vals = posterior
    S = qs.shape[1]
    if bg[n] > 0.0 or post_bg > 0.0:
        for s in range(S):
            qs[n, s] = post_bg
    else:
        for m in range(nsupp[n]):
            qs[n, supp[n, m]] = 0.0
    for j in range(keep):
        qs[n, post_states[j]] = post_vals[j]
        supp[n, j] = post_states[j]
    nsupp[n] = keep
    bg[n] = post_bg


@njit(cache=True, parallel=True)
def one_step_efe(rows, belief, model, likelihood, lc, terms, threads, out):  # pragma: no cover - compiled
    """``out[i, u] = risk + ambiguity - novelty * novelty_B`` of ``B[:, :, u] @ qs[rows[i]]`` (AIF, T = 1; eq. 16
    at T = 1).

    ``model`` the transitions (:class:`TableArrays`; Dirichlet counts when ``terms.novelty`` is positive);
    ``likelihood`` a :class:`SharedLikelihood`; ``lc [N, O]`` log-preferences of every run (constants per run
    shift every action alike), or with ``terms.log_of_c`` positive values whose logarithms they are; ``terms``
    an :class:`EFETerms` (the novelty of ``B``: :func:`_transition_novelty`). The rows are split into ``threads``
    chunks, computed in parallel.
    """
    chunks = max(1, min(rows.size, threads))
    for c in prange(chunks):
        lo, hi = c * rows.size // chunks, (c + 1) * rows.size // chunks
        scratch = one_step_scratch(belief.values.shape[1], lc.shape[1])
        _one_step_rows(rows[lo:hi], belief, model, likelihood, lc, terms, scratch, out[lo:hi])


@njit(cache=True, _nrt=False)  # as _observe_rows
def _one_step_rows(rows, belief, model, likelihood, lc, terms, scratch, out):  # pragma: no cover - compiled
    """:func:`one_step_efe` for ``rows``."""
    for i in range(rows.size):
        one_step_one(rows[i], belief, model, likelihood, lc, terms, scratch, out[i])


@njit(cache=True)
def one_step_scratch(S, O):  # pragma: no cover - compiled
    """The scratch arrays of :func:`one_step_one` for ``S`` states and ``O`` outcomes (left zero)."""
    return (
        np.zeros(S), np.zeros(S, dtype=np.int8), np.zeros(S, dtype=np.int64), np.zeros(S), np.zeros(S),
        np.zeros(O), np.zeros(O, dtype=np.int8), np.zeros(O, dtype=np.int64), np.zeros(O),
    )  # fmt: skip


@njit(cache=True, inline="always")
def one_step_one(n, belief, model, likelihood, lc, terms, scratch, out):  # pragma: no cover - compiled
    """:func:`one_step_efe` of run ``n`` into ``out [U]``; ``scratch`` from :func:`one_step_scratch`."""
    S = belief.values.shape[1]
    U = model.base.shape[2]
    r = 0 if model.base.shape[0] == 1 else n
    novelty = terms.novelty
    acc, mark, touched, vals, acc_w, q, omark, otouched, logs = scratch
    if terms.log_of_c:
        for o in range(lc.shape[1]):
            logs[o] = math.log(lc[n, o])
        lci = logs
    else:
        lci = lc[n]
    sums = preference_sums(lci, likelihood)
    for u in range(U):
        bgp, nt = _predict(n, u, belief, model, r, acc, mark, touched)
        gain = 0.0
        if novelty > 0.0:
            gain = _transition_novelty(n, u, belief, model, r, (bgp, nt, acc, touched), acc_w)
        for j in range(nt):
            t = touched[j]
            vals[j] = acc[t]
            acc[t] = 0.0
            mark[t] = 0
        g = state_efe((bgp, touched, vals, nt, 1.0), S, likelihood, lci, sums, terms.ambiguity, (q, omark, otouched))
        out[u] = g - novelty * gain


@njit(cache=True, inline="always")
def _transition_novelty(n, u, belief, counts, r, prediction, acc_w):  # pragma: no cover - compiled
    """``novelty_B = p . (W(b)[:, :, u] @ q)`` of run ``n``'s belief ``q`` under action ``u``, with its prediction
    ``p = B[:, :, u] @ q = bgp + acc`` at ``touched[:nt]`` (``prediction = (bgp, nt, acc, touched)``, from
    :func:`_predict` on the table of ``counts``).

    ``W(b)[:, :, u] @ q`` is, like ``p``, a background ``bgw`` plus entries ``acc_w`` at the same states (the
    slots of the belief's columns), so the product costs ``O(support * slots)``; ``acc_w`` (``[S]``, zero) is
    scratch, left zero. ``W`` as in :mod:`dpefe._src.kernels.novelty`.
    """
    qs, supp, nsupp, bg = belief
    base, total, fill, idx, val = counts
    bgp, nt, acc, touched = prediction
    S = qs.shape[1]
    dense = bg[n] > 0.0
    bgw = 0.0
    for i in range(S if dense else nsupp[n]):
        s = i if dense else supp[n, i]
        w = qs[n, s]
        b0 = base[r, s, u]
        log_t = math.log(total[r, s, u])
        psi_t = digamma(total[r, s, u] + 1.0)
        w_base = entry_weight(b0, log_t, psi_t)
        bgw += w * w_base
        for j in range(fill[r, s, u]):
            acc_w[idx[r, s, u, j]] += w * (entry_weight(b0 + val[r, s, u, j], log_t, psi_t) - w_base)
    gain = S * bgp * bgw
    for i in range(nt):
        t = touched[i]
        gain += (bgp + acc[t]) * acc_w[t] + bgw * acc[t]
        acc_w[t] = 0.0
    return gain


@njit(cache=True)
def plan_efe(rows, belief, G, step, out):  # pragma: no cover - compiled
    """``out[i, u] = sum_s qs[n, s] G[n, k, u, s]`` for ``n = rows[i]``, ``k = step[i]`` (eq. 34)."""
    for i in range(rows.size):
        plan_efe_one(rows[i], belief, G[rows[i], step[i]], out[i])


@njit(cache=True, inline="always")
def plan_efe_one(n, belief, g, out):  # pragma: no cover - compiled
    """``out[u] = sum_s qs[n, s] g[u, s]`` for run ``n``'s belief and a plan's step ``g [U, S]`` (eq. 34), over
    the belief's support (every state when it has a background)."""
    qs, supp, nsupp, bg = belief
    S = qs.shape[1]
    dense = bg[n] > 0.0
    for u in range(g.shape[0]):
        a = 0.0
        for m in range(S if dense else nsupp[n]):
            s = m if dense else supp[n, m]
            a += qs[n, s] * g[u, s]
        out[u] = a


@njit(cache=True)
def reset(rows, obs, prior, likelihood, tol, belief):  # pragma: no cover - compiled
    """The first belief of an episode: ``post = max(prior, f) max(A[o, :], f) / Z`` from a dense ``prior [k, S]``
    (``D``), with entries at or below ``tol`` set to 0 and the others renormalised; ``O(S)`` per run."""
    qs, supp, nsupp, bg = belief
    S = qs.shape[1]
    a_kind = likelihood.kind
    indptr, indices, data = likelihood.row_indptr, likelihood.row_indices, likelihood.row_data
    w = np.empty(S)
    for i in range(rows.size):
        n, o = rows[i], obs[i]
        for s in range(S):
            w[s] = max(prior[i, s], LOG_FLOOR) * LOG_FLOOR
        if a_kind == 0:
            w[o] = max(prior[i, o], LOG_FLOOR)
        else:
            for k in range(indptr[o], indptr[o + 1]):
                s = indices[k]
                w[s] = max(prior[i, s], LOG_FLOOR) * max(data[k], LOG_FLOOR)
        total = w.sum()
        Z = 0.0
        for s in range(S):
            if w[s] / total > tol:
                Z += w[s]
        keep = 0
        for s in range(S):
            if w[s] / total > tol:
                qs[n, s] = w[s] / Z
                supp[n, keep] = s
                keep += 1
            else:
                qs[n, s] = 0.0
        nsupp[n] = keep
        bg[n] = 0.0


@njit(cache=True)
def table_change(live, snapshot, rows, S):  # pragma: no cover - compiled
    """``out[i]``: the largest difference between the means of two tables of run ``rows[i]`` whose slots of
    ``snapshot`` are a subset of those of ``live`` (the counts only grow); ``O(S U W^2)``."""
    lb, lt, lf, li, lv = live
    sb, st, sf, si, sv = snapshot
    U = lb.shape[2]
    out = np.zeros(rows.size)
    for i in range(rows.size):
        n = rows[i]
        worst = 0.0
        for s in range(lb.shape[1]):
            for u in range(U):
                x_live = lb[n, s, u] / lt[n, s, u]
                x_snap = sb[n, s, u] / st[n, s, u]
                if lf[n, s, u] < S:
                    worst = max(worst, abs(x_live - x_snap))
                for w in range(lf[n, s, u]):
                    t = li[n, s, u, w]
                    old = x_snap
                    for v in range(sf[n, s, u]):
                        if si[n, s, u, v] == t:
                            old = (sb[n, s, u] + sv[n, s, u, v]) / st[n, s, u]
                            break
                    worst = max(worst, abs((lb[n, s, u] + lv[n, s, u, w]) / lt[n, s, u] - old))
        out[i] = worst
    return out
