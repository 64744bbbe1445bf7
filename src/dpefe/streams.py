"""Independent random streams for a batch of runs.

A batch holds N independent runs. Each run (row) draws from its own ``numpy.random.Generator``, seeded from that
run's own seed, so a run's results do not depend on which other runs share its batch. Drawing from N generators
one by one in every step would cost a Python loop per step; :class:`UniformStreams` instead keeps, for every row, a
block of uniforms drawn ahead from that row's generator, and hands them out in order with array indexing.
Every random choice in the package (starts, slips, noisy observations, actions, replays) is made from these
uniforms, so a row consumes exactly the same sequence whatever batch it runs in.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["UniformStreams", "sample_categorical", "spawn_seeds", "as_rows"]

SeedLike = int | np.random.SeedSequence


def spawn_seeds(seed: SeedLike, n: int) -> list[np.random.SeedSequence]:
    """``n`` independent child seeds of ``seed`` (``SeedSequence.spawn``)."""
    ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    return ss.spawn(n)


def as_rows(rows: np.ndarray | None, n: int) -> np.ndarray:
    """Row indices ``[k]`` from ``None`` (all rows), a boolean mask ``[n]`` or an index array."""
    if rows is None:
        return np.arange(n)
    rows = np.asarray(rows)
    if rows.dtype == bool:
        if rows.shape != (n,):
            raise ValueError(f"row mask has shape {rows.shape}, expected ({n},)")
        return np.flatnonzero(rows)
    return rows.astype(np.intp, copy=False).reshape(-1)


class UniformStreams:
    """N independent streams of ``U[0, 1)`` numbers, one ``Generator`` per row, drawn ahead in blocks.

    Args:
        seeds: one seed (int or ``SeedSequence``) per row.
        block: how many numbers each row draws ahead at a time.
    """

    def __init__(self, seeds: Sequence[SeedLike], *, block: int = 512) -> None:
        if len(seeds) == 0:
            raise ValueError("seeds: at least one row is needed")
        self._generators = [np.random.default_rng(s) for s in seeds]
        self._block = int(block)
        self._buffer = np.stack([g.random(self._block) for g in self._generators])
        self._next = np.zeros(len(seeds), dtype=np.intp)

    @property
    def n(self) -> int:
        """Number of rows."""
        return len(self._generators)

    def reseed(self, rows: np.ndarray, seeds: Sequence[SeedLike]) -> None:
        """Restart the streams of ``rows`` from new ``seeds`` (one per row)."""
        rows = as_rows(rows, self.n)
        for r, s in zip(rows, seeds, strict=True):
            self._generators[r] = np.random.default_rng(s)
            self._buffer[r] = self._generators[r].random(self._block)
            self._next[r] = 0

    def draw(self, rows: np.ndarray | None = None, size: int | None = None) -> np.ndarray:
        """The next uniform of each row in ``rows`` (all rows by default): shape ``[k]``, or ``[k, size]``."""
        rows = as_rows(rows, self.n)
        k = 1 if size is None else int(size)
        if k > self._block:
            raise ValueError(f"size: at most {self._block} numbers per draw, got {k}")
        short = rows[self._next[rows] + k > self._block]
        for r in short:
            rest = self._buffer[r, self._next[r] :]
            fresh = self._generators[r].random(self._block - rest.size)
            self._buffer[r] = np.concatenate([rest, fresh])
            self._next[r] = 0
        start = self._next[rows]
        if size is None:
            out = self._buffer[rows, start]
        else:
            out = self._buffer[rows[:, None], start[:, None] + np.arange(k)]
        self._next[rows] = start + k
        return out


def sample_categorical(p: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Inverse-CDF samples: for each row ``i`` the index ``j`` with ``cumsum(p[i])[j-1] <= u[i] * sum < cumsum[j]``.

    Args:
        p: ``[..., K]`` non-negative weights (need not be normalised).
        u: ``[...]`` uniforms in ``[0, 1)``.
    Returns:
        ``[...]`` integer indices in ``0..K-1``; an index with zero weight is never returned.
    """
    c = np.cumsum(p, axis=-1)
    target = np.asarray(u)[..., None] * c[..., -1:]
    idx = np.sum(c <= target, axis=-1)
    return np.minimum(idx, p.shape[-1] - 1)
