"""Perception: belief updating in a POMDP (eq:beliefspomdp, eq:prior).

``qs_t = softmax(log(B[:, :, u_{t-1}] @ qs_{t-1}) + log A[o_t, :])``, with ``D`` as the prior at the first step.
Logarithms are floored (:data:`dpefe.maths.LOG_FLOOR`), so an observation the model thinks impossible still gives
a distribution.
"""

from __future__ import annotations

import numpy as np

from .maths import log_stable, softmax

__all__ = ["predict_states", "predict_all_actions", "infer_states", "likelihood_of"]


def likelihood_of(A: np.ndarray, obs: np.ndarray | int) -> np.ndarray:
    """Rows ``A[o, :]`` of the likelihood for observations ``obs``.

    Args:
        A: ``[O, S]``, or ``[N, O, S]`` with one likelihood per run.
        obs: ``[...]`` observation indices (``[N]`` when ``A`` has a batch axis).
    Returns:
        ``[..., S]``.
    """
    obs = np.asarray(obs)
    if A.ndim == 2:
        return A[obs, :]
    return np.take_along_axis(A, obs[..., None, None], axis=-2)[..., 0, :]


def predict_states(B: np.ndarray, qs: np.ndarray, action: np.ndarray | int) -> np.ndarray:
    """Prior over the next state, ``B[:, :, u] @ qs`` (eq:prior).

    Args:
        B: ``[S, S, U]``, or ``[N, S, S, U]`` with one model per run.
        qs: ``[S]`` or ``[N, S]`` belief.
        action: ``u``, an int or ``[N]`` ints.
    Returns:
        ``[S]`` or ``[N, S]``.
    """
    action = np.asarray(action)
    if qs.ndim == 1:
        return B[..., int(action)] @ qs
    if B.ndim == 3:
        return np.einsum("jin,ni->nj", B[:, :, action], qs)
    rows = np.arange(qs.shape[0])
    return np.einsum("nji,ni->nj", B[rows, :, :, action], qs)


def predict_all_actions(B: np.ndarray, qs: np.ndarray, *, tol: float = 0.0) -> np.ndarray:
    """Prior over the next state under every action, ``B[:, :, u] @ qs`` for all ``u``.

    Args:
        B: ``[S, S, U]`` shared by all rows, or ``[N, S, S, U]`` one per row.
        qs: ``[N, S]`` beliefs.
        tol: belief entries ``<= tol`` are skipped (0 keeps all); with concentrated beliefs this makes the cost
            ``O(S U support)`` per row instead of ``O(S^2 U)``, and changes the result by at most ``tol`` per entry.
    Returns:
        ``[N, U, S]``.
    """
    out = np.empty((qs.shape[0], B.shape[-1], B.shape[-3]))
    for n in range(qs.shape[0]):
        Bn = B if B.ndim == 3 else B[n]
        support = np.flatnonzero(qs[n] > tol) if tol > 0 else slice(None)
        out[n] = np.tensordot(qs[n, support], Bn[:, support, :], axes=([0], [1])).T
    return out


def infer_states(prior: np.ndarray, A: np.ndarray, obs: np.ndarray | int) -> np.ndarray:
    """Posterior belief ``softmax(log prior + log A[o, :])`` (eq:beliefspomdp).

    Args:
        prior: ``[..., S]`` — ``D`` at the first step, :func:`predict_states` afterwards.
        A: ``[O, S]`` or ``[N, O, S]``.
        obs: ``[...]`` observation indices.
    Returns:
        ``[..., S]``, a distribution in every row.
    """
    return softmax(log_stable(prior) + log_stable(likelihood_of(A, obs)), axis=-1)
