"""Pure functions on arrays: stable logarithm, softmax, KL divergence, entropy, Dirichlet mean.

Distributions lie along ``axis`` (default the last); every function broadcasts over the other axes.
"""

from __future__ import annotations

import numpy as np
from scipy.special import xlogy

__all__ = [
    "LOG_FLOOR",
    "log_stable",
    "softmax",
    "kl_divergence",
    "entropy",
    "dirichlet_mean",
    "onehot",
]

#: Probabilities are floored at this value before a logarithm is taken, so ``log(0)`` never occurs.
LOG_FLOOR = 1e-16


def log_stable(x: np.ndarray) -> np.ndarray:
    """``log(max(x, LOG_FLOOR))``, elementwise."""
    return np.log(np.maximum(x, LOG_FLOOR))


def softmax(x: np.ndarray, axis: int = -1) -> np.ndarray:
    """``exp(x) / sum(exp(x))`` along ``axis``, computed after subtracting the maximum.

    Entries equal to ``+inf`` are not allowed; entries equal to ``-inf`` get probability 0 (at least one entry
    along ``axis`` must be finite).
    """
    x = np.asarray(x, dtype=float)
    shifted = x - np.max(x, axis=axis, keepdims=True)
    e = np.exp(shifted)
    return e / np.sum(e, axis=axis, keepdims=True)


def entropy(p: np.ndarray, axis: int = -1) -> np.ndarray:
    """Shannon entropy ``-sum p log p`` along ``axis`` (with ``0 log 0 = 0``), in nats."""
    return -np.sum(xlogy(p, p), axis=axis)


def kl_divergence(p: np.ndarray, q: np.ndarray, axis: int = -1) -> np.ndarray:
    """``KL(p || q) = sum p (log p - log q)`` along ``axis``; ``0 log 0 = 0`` and ``q`` is floored at LOG_FLOOR.

    ``q`` may contain zeros (a sparse preference ``C``): the divergence is then large but finite.
    """
    return np.sum(xlogy(p, p) - p * log_stable(q), axis=axis)


def dirichlet_mean(counts: np.ndarray, axis: int = 0) -> np.ndarray:
    """Mean of a Dirichlet distribution with concentration ``counts`` along ``axis``: ``counts / sum(counts)``.

    Every sum along ``axis`` must be positive (add a small prior to counts that may be all zero). Each sum is taken
    over a contiguous copy of its entries, so its rounding does not depend on the other axes (a run's mean is the
    same alone or in a batch).
    """
    counts = np.asarray(counts, dtype=float)
    total = np.ascontiguousarray(np.moveaxis(counts, axis, -1)).sum(axis=-1)
    return counts / np.expand_dims(total, axis)


def onehot(index: np.ndarray | int, size: int) -> np.ndarray:
    """One-hot vectors: ``onehot(i, n)[..., j] = (i[...] == j)``, shape ``[*i.shape, n]``."""
    index = np.asarray(index)
    return (index[..., None] == np.arange(size)).astype(float)
