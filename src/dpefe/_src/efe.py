"""Risk and ambiguity, the two terms of every expected free energy of the package (dense arrays).

For a predicted state distribution ``p [..., S]`` and its outcome distribution ``qo = A @ p``
(eq. 27, eq. 16, eqs. 25-26)::

    risk      = KL(qo || C) = sum_o qo log qo - qo log C
    ambiguity = E_p H[A[:, s]] = p @ H(A)

``log C`` may be unnormalised (pymdp's convention): an additive constant shifts the risk of every distribution
alike, so no choice depends on it. Classical inference sums these terms along a policy, sophisticated inference
along each branch of its tree, and DPEFE takes them for each column ``B[:, s, u]`` as its immediate term. The same
terms on sparse distributions (a background plus a few entries) are compiled in :mod:`dpefe._src.kernels.efe`.
"""

from __future__ import annotations

import numpy as np
from scipy.special import xlogy

from .maths import entropy

__all__ = ["risk", "state_efe", "column_efe"]


def risk(qo: np.ndarray, log_C: np.ndarray, *, axis: int = -1) -> np.ndarray:
    """``KL(qo || C) = sum_o qo log qo - qo log C`` along ``axis`` (the outcomes), ``log_C`` broadcast to ``qo``."""
    return np.sum(xlogy(qo, qo) - qo * log_C, axis=axis)


def state_efe(p: np.ndarray, A: np.ndarray | None, log_C: np.ndarray, *, h_A: np.ndarray | None = None) -> np.ndarray:
    """Risk plus ambiguity of predicted state distributions ``p [..., S]``: ``[...]``.

    Args:
        p: ``[..., S]`` predicted beliefs; ``[N, ..., S]`` when ``A``, ``log_C`` or ``h_A`` are per run.
        A: ``[O, S]`` or ``[N, O, S]`` likelihood; None for ``A = I`` (then ``qo = p``).
        log_C: ``[O]`` or ``[N, O]`` log-preferences.
        h_A: ``[S]`` or ``[N, S]`` entropies ``H(A[:, s])`` for the ambiguity term; None leaves it out.
    """
    if A is None:
        qo = p
    elif A.ndim == 3:
        qo = np.einsum("nos,n...s->n...o", A, p)
    else:
        qo = p @ A.T
    g = risk(qo, _per_run(np.asarray(log_C), p.ndim))
    if h_A is not None:
        g = g + np.sum(p * _per_run(h_A, p.ndim), axis=-1)
    return g


def _per_run(x: np.ndarray, ndim: int) -> np.ndarray:
    """``x [N, K]`` as ``[N, 1, ..., K]`` to broadcast against an ``ndim``-axis array ``[N, ..., K]``."""
    return x.reshape(x.shape[0], *(1,) * (ndim - 2), x.shape[-1]) if x.ndim == 2 else x


def column_efe(A: np.ndarray | None, B: np.ndarray, log_C: np.ndarray, *, ambiguity: bool = True) -> np.ndarray:
    """Risk plus ambiguity of every column ``B[:, s, u]``: ``[..., U, S]``, DPEFE's ``G[T-1]``.

    The cross term of the risk, ``sum_o qo log C = B[:, s, u] . (A^T log C)``, and the ambiguity,
    ``B[:, s, u] . H(A)``, are one product with ``B`` each; only ``sum_o qo log qo`` needs the outcomes ``qo``.

    Args:
        A: ``[..., O, S]``, or None for ``A = I``.
        B: ``[..., S, S, U]``.
        log_C: ``[..., O]``.
    """
    if A is None:
        entropy_part = np.sum(xlogy(B, B), axis=-3)  # [..., S, U]
        weights = log_C
    else:
        qo = A[..., None, :, :] @ np.moveaxis(B, -1, -3)  # qo[..., u, o, s]: the outcome of u from s
        entropy_part = np.swapaxes(np.sum(xlogy(qo, qo), axis=-2), -1, -2)
        weights = np.einsum("...os,...o->...s", A, log_C)
        if ambiguity:
            weights = weights - entropy(A, axis=-2)
    g = entropy_part - np.einsum("...jsu,...j->...su", B, weights)
    return np.swapaxes(g, -1, -2)
