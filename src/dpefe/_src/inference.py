"""Perception: belief updating in a POMDP (eq. 8, eq. 10).

``qs_t = softmax(log(B[:, :, u_{t-1}] @ qs_{t-1}) + log A[o_t, :])``, with ``D`` as the prior at the first step.
Logarithms are floored (:data:`dpefe.LOG_FLOOR`), so an observation the model thinks impossible still gives
a distribution.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .maths import log_stable, softmax

__all__ = [
    "SUPPORT_CAP",
    "belief_support",
    "support_groups",
    "predict_states",
    "predict_all_actions",
    "infer_states",
    "likelihood_of",
    "truncate",
]


def likelihood_of(A: np.ndarray, obs: np.ndarray | int, models: np.ndarray | None = None) -> np.ndarray:
    """Rows ``A[o, :]`` of the likelihood for observations ``obs``.

    Args:
        A: ``[O, S]``, or ``[M, O, S]`` with one likelihood per run.
        obs: ``[...]`` observation indices (``[k]`` when ``A`` has a batch axis).
        models: ``[k]``, the likelihood of each observation when ``A`` is batched (default ``0..k-1``).
    Returns:
        ``[..., S]``.
    """
    obs = np.asarray(obs)
    if A.ndim == 2:
        return A[obs, :]
    models = np.arange(obs.shape[0]) if models is None else models
    return A[models, obs, :]


#: Beliefs are handled through their ``SUPPORT_CAP`` largest entries when every other entry is negligible.
SUPPORT_CAP = 16


def belief_support(qs: np.ndarray, tol: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """The entries of beliefs ``qs [N, S]`` worth computing with: ``(idx [N, K], full [N])``.

    With ``tol > 0``, ``idx`` holds ``K = SUPPORT_CAP`` entries of each row: those above ``tol`` in index order,
    then others in index order; ``full`` marks the rows with more than ``K`` entries above ``tol``, which must be
    computed with every entry. With ``tol <= 0`` (or ``S <= K``) every entry is kept. The choice depends on the row
    alone (a stable order, no ties broken by a partition), so a run's numbers do not depend on its batch.
    """
    N, S = qs.shape
    if tol <= 0 or S <= SUPPORT_CAP:
        return np.broadcast_to(np.arange(S), (N, S)), np.zeros(N, dtype=bool)
    above = qs > tol
    idx = np.argsort(~above, axis=1, kind="stable")[:, :SUPPORT_CAP]
    return idx, np.sum(above, axis=1) > SUPPORT_CAP


def support_groups(beliefs: Sequence[np.ndarray], tol: float):
    """Split the rows of beliefs ``[N, S]`` (one or more, e.g. before and after a step) into those computed on their
    supports and those computed with every entry (a row is in the second group when any of its beliefs has more
    than ``SUPPORT_CAP`` entries above ``tol``). Yields ``(rows [k], [idx [k, K] per belief])`` for each non-empty
    group (for no rows at all, one empty group)."""
    supports = [belief_support(q, tol) for q in beliefs]
    full = np.logical_or.reduce([f for _, f in supports])
    narrow = np.flatnonzero(~full)
    if narrow.size or not np.any(full):
        yield narrow, [idx[narrow] for idx, _ in supports]
    if np.any(full):
        wide = np.flatnonzero(full)
        every = np.broadcast_to(np.arange(beliefs[0].shape[1]), (wide.size, beliefs[0].shape[1]))
        yield wide, [every] * len(beliefs)


def _on_support(compute, qs: np.ndarray, tol: float) -> np.ndarray:
    """``compute(rows, idx)`` for each group of :func:`support_groups`, gathered into one array in row order."""
    out = None
    for rows, (idx,) in support_groups([qs], tol):
        part = compute(rows, idx)
        if out is None:
            out = np.empty((qs.shape[0],) + part.shape[1:])
        out[rows] = part
    return out


def predict_states(
    B: np.ndarray,
    qs: np.ndarray,
    action: np.ndarray | int,
    *,
    models: np.ndarray | None = None,
    tol: float = 0.0,
) -> np.ndarray:
    """Prior over the next state, ``B[:, :, u] @ qs`` (eq. 10).

    Args:
        B: ``[S, S, U]``, or ``[M, S, S, U]`` with one model per run.
        qs: ``[S]`` or ``[k, S]`` belief.
        action: ``u``, an int or ``[k]`` ints.
        models: ``[k]``, the model of each belief when ``B`` is batched (default ``0..k-1``); only the columns
            needed are read.
        tol: belief entries ``<= tol`` may be skipped (:func:`belief_support`); 0 keeps all.
    Returns:
        ``[S]`` or ``[k, S]``.
    """
    if qs.ndim == 1:
        return B[..., int(action)] @ qs
    action = np.asarray(action)
    models = np.arange(qs.shape[0]) if models is None else models

    def compute(rows: np.ndarray, idx: np.ndarray) -> np.ndarray:
        w, u = np.take_along_axis(qs[rows], idx, axis=1), action[rows, None]
        if B.ndim == 3:
            return np.einsum("snk,nk->ns", B[:, idx, u], w)
        return np.einsum("nks,nk->ns", B[models[rows, None], :, idx, u], w)

    return _on_support(compute, qs, tol)


def predict_all_actions(
    B: np.ndarray, qs: np.ndarray, *, models: np.ndarray | None = None, tol: float = 0.0
) -> np.ndarray:
    """Prior over the next state under every action, ``B[:, :, u] @ qs`` for all ``u``.

    Args:
        B: ``[S, S, U]`` shared by all rows, or ``[M, S, S, U]`` one per run.
        qs: ``[k, S]`` beliefs.
        models: ``[k]``, the model of each belief when ``B`` is batched (default ``0..k-1``).
        tol: belief entries ``<= tol`` may be skipped (:func:`belief_support`); 0 keeps all.
    Returns:
        ``[k, U, S]``.
    """
    models = np.arange(qs.shape[0]) if models is None else models

    def compute(rows: np.ndarray, idx: np.ndarray) -> np.ndarray:
        w = np.take_along_axis(qs[rows], idx, axis=1)
        if B.ndim == 3:
            return np.einsum("snku,nk->nus", B[:, idx, :], w)
        return np.einsum("nksu,nk->nus", B[models[rows, None], :, idx, :], w)

    return _on_support(compute, qs, tol)


def infer_states(
    prior: np.ndarray, A: np.ndarray, obs: np.ndarray | int, *, models: np.ndarray | None = None
) -> np.ndarray:
    """Posterior belief ``softmax(log prior + log A[o, :])`` (eq. 8).

    Args:
        prior: ``[..., S]``: ``D`` at the first step, :func:`predict_states` afterwards.
        A: ``[O, S]`` or ``[M, O, S]``.
        obs: ``[...]`` observation indices.
        models: ``[k]``, the likelihood of each row when ``A`` is batched (default ``0..k-1``).
    Returns:
        ``[..., S]``, a distribution in every row.
    """
    return softmax(log_stable(prior) + log_stable(likelihood_of(A, obs, models)), axis=-1)


def truncate(qs: np.ndarray, tol: float) -> np.ndarray:
    """Beliefs ``qs [..., S]`` with every entry at or below ``tol`` set to 0 and the rest renormalised (the
    belief tolerance of the agents; ``tol = 0`` returns ``qs`` as it is)."""
    if tol <= 0:
        return qs
    kept = np.where(qs > tol, qs, 0.0)
    return kept / kept.sum(axis=-1, keepdims=True)
