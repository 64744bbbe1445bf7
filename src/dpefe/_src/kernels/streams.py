"""Handing out drawn-ahead uniforms (:class:`dpefe._src.seeds.UniformStreams`) and inverse-CDF sampling."""

from __future__ import annotations

from numba import njit

__all__ = ["take_uniforms", "sample_row", "sample_rows"]


@njit(cache=True)
def take_uniforms(buffer, nxt, rows, k, start, out):  # pragma: no cover - compiled
    """``out[i] = buffer[rows[i], nxt : nxt + k]`` for ``i >= start``, advancing each row's ``nxt``.

    Returns -1 when done, or the first ``i`` whose row has fewer than ``k`` numbers left (nothing of that row is
    taken; the caller refills it and calls again from ``i``).
    """
    block = buffer.shape[1]
    for i in range(start, rows.size):
        r = rows[i]
        j = nxt[r]
        if j + k > block:
            return i
        for m in range(k):
            out[i, m] = buffer[r, j + m]
        nxt[r] = j + k
    return -1


@njit(cache=True, inline="always")
def sample_row(p, u):  # pragma: no cover - compiled
    """Inverse-CDF sample of the weights ``p [K]`` with the uniform ``u``: as ``seeds.sample_categorical``."""
    K = p.shape[0]
    total = 0.0
    for j in range(K):
        total += p[j]
    target = u * total
    c = 0.0
    idx = 0
    for j in range(K):
        c += p[j]
        if c <= target:
            idx += 1
    return min(idx, K - 1)


@njit(cache=True)
def sample_rows(p, u, out):  # pragma: no cover - compiled
    """``out[i] = sample_row(p[i], u[i])`` for every row of ``p [k, K]``."""
    for i in range(p.shape[0]):
        out[i] = sample_row(p[i], u[i])
