"""Risk, ambiguity and novelty, the terms of every expected free energy of the package (dense arrays).

For a predicted state distribution ``p [..., S]`` and its outcome distribution ``qo = A @ p``
(eq. 27, eq. 16, eqs. 25-26)::

    risk      = KL(qo || C) = sum_o qo log qo - qo log C
    ambiguity = E_p H[A[:, s]] = p @ H(A)

``log C`` may be unnormalised (pymdp's convention): an additive constant shifts the risk of every distribution
alike, so no choice depends on it. Classical inference sums these terms along a policy, sophisticated inference
along each branch of its tree, and DPEFE takes them for each column ``B[:, s, u]`` as its immediate term. The same
terms on sparse distributions (a background plus a few entries) are compiled in :mod:`dpefe._src.kernels.efe`.

**Novelty** is the expected information gain about the Dirichlet parameters ``a`` of ``A`` and ``b`` of ``B``
(when they are learned), which the expected free energy subtracts with a weight ``eta >= 0``::

    G = risk + ambiguity - eta (novelty_A + novelty_B)
    novelty_A = qo . (W(a) @ p)                    for the predicted states p and outcomes qo = A @ p
    novelty_B = p . (W(b)[:, :, u] @ q)            for p = B[:, :, u] @ q, the belief q before the step
    W(a)[o, s] = log a0 - log a + psi(a + 1) - psi(a0 + 1)     (a = a[o, s], a0 = sum_o a[o, s]; 0 where a = 0)

``W`` is exact: ``sum_o m_o W[o]``, with the mean ``m`` of a column, is the mutual information between one draw
from the column and its parameters. pymdp's ``spm_wnorm(a) * (a > 0)`` is ``-W``; SPM's ``spm_wnorm``,
``(1/a0 - 1/a) / 2``, is the large-count limit of ``-W`` (docs/equations.md). A known ``A`` or ``B`` has no
novelty.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.special import digamma, xlogy

from .maths import entropy

__all__ = ["risk", "state_efe", "column_efe", "novelty_weights", "column_novelty", "PredictionNovelty"]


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


def novelty_weights(mean: np.ndarray, total: np.ndarray) -> np.ndarray:
    """``W = log a0 - log a + psi(a + 1) - psi(a0 + 1)`` of Dirichlet counts ``a = mean * total`` (0 where
    ``a = 0``), the per-entry novelty of the module docstring.

    Args:
        mean: the mean of the counts, ``A [..., O, S]`` or ``B [..., S, S, U]``.
        total: the column totals ``a0``, broadcast against ``mean`` (``[..., 1, S]`` or ``[..., 1, S, U]``).
    Returns:
        The shape of ``mean``.
    """
    counts = mean * total
    positive = counts > 0
    safe_mean = np.where(positive, mean, 1.0)
    w = digamma(counts + 1.0) - digamma(total + 1.0) - np.log(safe_mean)
    return np.where(positive, w, 0.0)


def column_novelty(A: np.ndarray | None, W_a: np.ndarray | None, B: np.ndarray, W_b: np.ndarray | None) -> np.ndarray:
    """Novelty of every column ``p = B[:, s, u]`` (a point belief ``q`` on ``s``): ``[..., U, S]``, DPEFE's
    immediate novelty. ``novelty_B[u, s] = sum_s' B[s', s, u] W_b[s', s, u]`` and
    ``novelty_A[u, s] = (A p) . (W_a p)``.

    Args:
        A: ``[..., O, S]`` (or None for ``A = I``); W_a: its :func:`novelty_weights`, or None when ``A`` is known.
        B: ``[..., S, S, U]``; W_b: its :func:`novelty_weights`, or None when ``B`` is known.
    """
    g = np.zeros(B.shape[:-3] + (B.shape[-1], B.shape[-2]))
    if W_b is not None:
        g = g + np.swapaxes(np.sum(B * W_b, axis=-3), -1, -2)
    if W_a is not None:
        step = np.moveaxis(B, -1, -3)  # [..., U, S', S]
        g = g + np.sum((A[..., None, :, :] @ step) * (W_a[..., None, :, :] @ step), axis=-2)
    return g


class PredictionNovelty(NamedTuple):
    """The novelty of predictions, as the forward planners (CAIF, SI, the one-step EFE) take it: the weight
    ``scale``; a learned ``A [O, S]`` with its weights ``W_a``; the weights ``W_b`` of a learned ``B`` in the form
    of the planners' transition step, ``[S, U * S]`` with ``W_b[s, u * S + s'] = W(b)[s', s, u]``. None for a
    known part."""

    scale: float
    A: np.ndarray | None
    W_a: np.ndarray | None
    W_b: np.ndarray | None

    @classmethod
    def of(
        cls, scale: float, A: np.ndarray | None, a_total: np.ndarray | None, B: np.ndarray, b_total: np.ndarray | None
    ) -> PredictionNovelty | None:
        """From the means ``A [O, S]``, ``B [S, S, U]`` and the column totals ``a_total [S]``, ``b_total [S, U]``
        of the learned ones (None for a known part); None when ``scale`` is 0 or nothing is learned."""
        if scale == 0 or (a_total is None and b_total is None):
            return None
        W_a = None if a_total is None else novelty_weights(A, a_total[None])
        W_b = None
        if b_total is not None:
            S, U = B.shape[1], B.shape[2]
            W_b = np.ascontiguousarray(novelty_weights(B, b_total[None]).transpose(1, 2, 0).reshape(S, U * S))
        return cls(float(scale), None if a_total is None else A, W_a, W_b)

    def __call__(self, beliefs: np.ndarray, q_next: np.ndarray) -> np.ndarray:
        """``scale * (novelty_A + novelty_B)`` of the predictions from every belief ``beliefs [M, S]`` under every
        action, ``q_next [M * U, S]`` (row ``m * U + u``): ``[M * U]``."""
        g = np.zeros(q_next.shape[0])
        if self.W_a is not None:
            g = g + np.sum((q_next @ self.A.T) * (q_next @ self.W_a.T), axis=1)
        if self.W_b is not None:
            g = g + np.sum(q_next * (beliefs @ self.W_b).reshape(q_next.shape), axis=1)
        return self.scale * g
