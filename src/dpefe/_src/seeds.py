"""Seeds and random streams: every random number of the package comes from here.

A run has one seed. :class:`RunSeeds` derives from it independent, *named* children, each a
``numpy.random.SeedSequence`` with a fixed spawn key:

=========  =========  ===============================================================================
child      spawn key  used for
=========  =========  ===============================================================================
``env``    ``0``      the environment's copy of the run (starts, slips, noisy observations, goals)
``agent``  ``1``      the agent's stream (actions, replays)
``prior``  ``2``      a random prior of the agent's model (the published DPEFE's random ``B``)
=========  =========  ===============================================================================

``env`` and ``agent`` are ``SeedSequence(seed).spawn(2)``; a child never depends on which others are used.

A batch holds N independent runs. Each row draws from its own ``numpy.random.Generator``, so a run's results do
not depend on which other runs share its batch. :class:`UniformStreams` keeps, for every row, a block of uniforms
drawn ahead from that row's generator and hands them out in order; every random choice (starts, slips, noisy
observations, actions, replays) is made from these uniforms by inverse-CDF sampling
(:func:`sample_categorical`), so a row consumes exactly the same sequence whatever batch it runs in.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .errors import ConfigError

__all__ = ["RunSeeds", "SeedLike", "UniformStreams", "stream_block", "sample_categorical", "as_rows", "CHILDREN"]

SeedLike = int | np.random.SeedSequence

#: Spawn key of each named child of a run's seed.
CHILDREN: dict[str, int] = {"env": 0, "agent": 1, "prior": 2}


class RunSeeds:
    """The named, independent seeds of one run (see the module docstring).

    Args:
        seed: the run's seed (an int >= 0 or a ``SeedSequence``).
    """

    __slots__ = ("seed", "root")

    def __init__(self, seed: SeedLike) -> None:
        self.seed = seed
        self.root = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(int(seed))

    def child(self, name: str) -> np.random.SeedSequence:
        """The child ``name`` (one of :data:`CHILDREN`)."""
        if name not in CHILDREN:
            raise ConfigError("seed child", f"unknown child {name!r}; known: {', '.join(CHILDREN)}")
        root = self.root
        return np.random.SeedSequence(
            root.entropy, spawn_key=(*root.spawn_key, CHILDREN[name]), pool_size=root.pool_size
        )

    @property
    def env(self) -> np.random.SeedSequence:
        return self.child("env")

    @property
    def agent(self) -> np.random.SeedSequence:
        return self.child("agent")

    @property
    def prior(self) -> np.random.SeedSequence:
        return self.child("prior")

    @property
    def env_int(self) -> int:
        """``env`` as one 32-bit integer, for environments whose ``reset(seed=...)`` takes an int."""
        return int(self.env.generate_state(1, dtype=np.uint32)[0])

    def __repr__(self) -> str:
        return f"RunSeeds({self.seed!r})"


def as_rows(rows: np.ndarray | None, n: int) -> np.ndarray:
    """Row indices ``[k]`` (``intp``) from ``None`` (all rows), a boolean mask ``[n]`` or an index array."""
    if rows is None:
        return np.arange(n)
    rows = np.asarray(rows)
    if rows.dtype == bool:
        if rows.shape != (n,):
            raise ConfigError("rows", f"a row mask must have shape ({n},), got {rows.shape}")
        return np.flatnonzero(rows)
    if rows.size and not np.issubdtype(rows.dtype, np.integer):
        raise ConfigError("rows", f"expected row indices (integers) or a boolean mask, got dtype {rows.dtype}")
    rows = rows.astype(np.intp, copy=False).reshape(-1)
    if rows.size and (rows.min() < 0 or rows.max() >= n):
        raise ConfigError("rows", f"row indices must lie in 0..{n - 1}")
    return rows


#: Bounds of a stream's block (numbers drawn ahead per row) and the numbers all its rows may hold ahead together
#: (8 MB): a compiled rollout returns to Python when a run's block runs out, so a longer block is fewer returns.
MIN_BLOCK, MAX_BLOCK, BUFFERED_NUMBERS = 512, 8192, 2**20


def stream_block(rows: int) -> int:
    """Numbers each of ``rows`` streams draws ahead: :data:`MAX_BLOCK` for up to 128 rows, shrinking so that all
    rows hold :data:`BUFFERED_NUMBERS` together, and at least :data:`MIN_BLOCK`."""
    return int(min(MAX_BLOCK, max(MIN_BLOCK, BUFFERED_NUMBERS // max(1, rows))))


class UniformStreams:
    """N independent streams of ``U[0, 1)`` numbers, one ``Generator`` per row, drawn ahead in blocks.

    Args:
        seeds: one seed (int or ``SeedSequence``) per row.
        block: how many numbers each row draws ahead at a time; by default :func:`stream_block` of the rows. A row
            hands out the same numbers whatever its block: the block sets only how often it is refilled.
    """

    def __init__(self, seeds: Sequence[SeedLike], *, block: int | None = None) -> None:
        if len(seeds) == 0:
            raise ConfigError("seeds", "at least one row is needed")
        self._generators = [np.random.default_rng(s) for s in seeds]
        self._block = stream_block(len(seeds)) if block is None else int(block)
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

    @property
    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """``(buffer [N, block], next [N])``: the drawn-ahead numbers and each row's next one, for compiled code
        that takes numbers itself (it must advance ``next`` and leave a row that runs short to :meth:`refill`)."""
        return self._buffer, self._next

    def refill(self, rows: np.ndarray) -> None:
        """Draw a full block ahead for ``rows``, keeping their unused numbers first (the stream is unchanged)."""
        for r in np.asarray(rows, dtype=np.intp).reshape(-1):
            self._refill(int(r))

    def _refill(self, r: int) -> None:
        """Row ``r`` keeps its unused numbers and draws the rest of a block after them."""
        row, kept = self._buffer[r], self._block - self._next[r]
        row[:kept] = row[self._next[r] :]
        self._generators[r].random(out=row[kept:])
        self._next[r] = 0

    def draw(self, rows: np.ndarray | None = None, size: int | None = None) -> np.ndarray:
        """The next uniform of each row in ``rows`` (all rows by default): shape ``[k]``, or ``[k, size]``.

        ``rows`` as for :func:`as_rows`; an ``intp`` index array is taken as it is (the hot path).
        """
        if not (isinstance(rows, np.ndarray) and rows.dtype == np.intp):
            rows = as_rows(rows, self.n)
        k = 1 if size is None else int(size)
        if k > self._block:
            raise ConfigError("size", f"at most {self._block} numbers per draw, got {k}")
        from .kernels.streams import take_uniforms  # numba is imported on first use

        out = np.empty((rows.size, k))
        start = 0
        while True:
            short = take_uniforms(self._buffer, self._next, rows, k, start, out)
            if short < 0:
                return out[:, 0] if size is None else out
            self._refill(int(rows[short]))
            start = short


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
