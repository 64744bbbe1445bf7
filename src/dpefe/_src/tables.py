"""Column tables: the columns of a stochastic matrix, or of Dirichlet counts, as a flat background plus sparse slots.

A :class:`ColumnTable` holds ``R`` matrices (one per run, or one shared), each with ``num_rows`` entries per column
and columns indexed by ``cols`` (``(S, U)`` for ``B[:, s, u]``, ``(S,)`` for ``A[:, s]``). Column ``c`` of matrix
``r`` is::

    M[i, c] = (base[r, c] + val[r, c, w]) / total[r, c]     where idx[r, c, w] == i for a slot w < fill[r, c]
    M[i, c] = base[r, c] / total[r, c]                      for every other entry i

For a known sparse matrix ``base = 0`` and ``total = 1``: the slots are its nonzeros. For Dirichlet counts with a
flat prior ``epsilon`` (Algorithm 1), ``base = epsilon`` (plus any count added to every entry), ``val`` the counts
on top of it and ``total = num_rows * base + sum(val)``, so ``M`` is the Dirichlet mean. The slot width ``W`` is
the same for every column; it grows (:meth:`ColumnTable.grow`) when a column needs more. Memory is
``O(R * cols * W)``, never ``O(num_rows * cols)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .kernels.records import TableArrays

__all__ = ["ColumnTable"]

_IDX = np.int32

#: The most entries of a dense input that :meth:`ColumnTable.from_dense` converts at once (64 MB of float64).
_CHUNK_ENTRIES = 8_000_000


@dataclass(eq=False)
class ColumnTable:
    """See the module docstring. Arrays: ``base, total [R, *cols]``, ``fill [R, *cols]`` int32,
    ``idx [R, *cols, W]`` int32 and ``val [R, *cols, W]``."""

    num_rows: int
    base: np.ndarray
    total: np.ndarray
    fill: np.ndarray
    idx: np.ndarray
    val: np.ndarray

    # -- construction ------------------------------------------------------------------------------------

    @classmethod
    def flat(cls, num_rows: int, cols: tuple[int, ...], runs: int, epsilon: float, width: int = 4) -> ColumnTable:
        """``runs`` flat Dirichlet priors: ``epsilon`` on every entry, no slots used."""
        shape = (runs, *cols)
        return cls(
            num_rows,
            np.full(shape, float(epsilon)),
            np.full(shape, num_rows * float(epsilon)),
            np.zeros(shape, dtype=_IDX),
            np.zeros((*shape, width), dtype=_IDX),
            np.zeros((*shape, width)),
        )

    @classmethod
    def from_dense(cls, M: np.ndarray, *, background: bool) -> ColumnTable:
        """The table of dense matrices ``M [R, num_rows, *cols]``: each column's minimum as background (with
        ``background``, else 0) and the entries above it in slots; ``total = 1``. The runs are converted a few at a
        time, so the temporaries stay near :data:`_CHUNK_ENTRIES` entries beside ``M`` and the table."""
        M = np.asarray(M, dtype=float)
        R, n = M.shape[0], M.shape[1]
        cols = M.shape[2:]
        C = int(np.prod(cols, dtype=np.int64))
        step = max(1, _CHUNK_ENTRIES // max(1, C * n))
        chunks = [(lo, min(R, lo + step)) for lo in range(0, R, step)]

        def residual(lo: int, hi: int) -> tuple[np.ndarray, np.ndarray]:  # [k, C, n] above the background [k, C]
            flat = np.moveaxis(M[lo:hi], 1, -1).reshape(hi - lo, C, n)
            floor = flat.min(axis=-1) if background else np.zeros(flat.shape[:2])
            return flat - floor[..., None], floor

        base = np.empty((R, C))
        fill = np.empty((R, C), dtype=np.int64)
        for lo, hi in chunks:
            above, base[lo:hi] = residual(lo, hi)
            fill[lo:hi] = (above > 0).sum(axis=-1)
        width = max(1, int(fill.max(initial=0)))
        idx = np.empty((R, C, width), dtype=_IDX)
        val = np.empty((R, C, width))
        for lo, hi in chunks:
            above, _ = residual(lo, hi)
            # The nonzeros of each column first, in index order: a stable sort of "is zero".
            order = np.argsort(~(above > 0), axis=-1, kind="stable")[..., :width]
            part = np.take_along_axis(above, order, axis=-1)
            part[np.arange(width) >= fill[lo:hi, :, None]] = 0.0
            idx[lo:hi], val[lo:hi] = order, part
        return cls(
            n,
            base.reshape(R, *cols),
            np.ones((R, *cols)),
            fill.reshape(R, *cols).astype(_IDX),
            idx.reshape(R, *cols, width),
            val.reshape(R, *cols, width),
        )

    @classmethod
    def from_slices(cls, slices: list[sp.csr_array]) -> ColumnTable:
        """The table of one known sparse ``B`` given as ``U`` slices ``B[:, :, u]`` ``[S, S]``: ``R = 1``, no
        background, ``O(nnz)``."""
        S, U = slices[0].shape[0], len(slices)
        cscs = [sp.csc_array(b) for b in slices]
        for b in cscs:
            b.sort_indices()
        fill = np.stack([np.diff(b.indptr) for b in cscs], axis=1)  # [S, U]
        width = max(1, int(fill.max(initial=0)))
        idx = np.zeros((1, S, U, width), dtype=_IDX)
        val = np.zeros((1, S, U, width))
        for u, b in enumerate(cscs):
            col = np.repeat(np.arange(S), np.diff(b.indptr))
            slot = np.arange(b.indices.size) - b.indptr[col]
            idx[0, col, u, slot] = b.indices
            val[0, col, u, slot] = b.data
        return cls(S, np.zeros((1, S, U)), np.ones((1, S, U)), fill[None].astype(_IDX), idx, val)

    # -- shape and views ---------------------------------------------------------------------------------

    @property
    def arrays(self) -> TableArrays:
        """The table's arrays as the compiled kernels take them (the same arrays, updated in place)."""
        return TableArrays(self.base, self.total, self.fill, self.idx, self.val)

    @property
    def runs(self) -> int:
        return self.base.shape[0]

    @property
    def cols(self) -> tuple[int, ...]:
        return self.base.shape[1:]

    @property
    def width(self) -> int:
        return self.idx.shape[-1]

    @property
    def nbytes(self) -> int:
        return sum(a.nbytes for a in (self.base, self.total, self.fill, self.idx, self.val))

    @property
    def nnz(self) -> int:
        """Number of slots in use, over all matrices."""
        return int(self.fill.sum())

    def select(self, rows: np.ndarray) -> ColumnTable:
        """The matrices ``rows`` (a copy)."""
        return ColumnTable(self.num_rows, *(a[rows] for a in (self.base, self.total, self.fill, self.idx, self.val)))

    def copy(self) -> ColumnTable:
        return self.select(np.arange(self.runs))

    def assign(self, rows: np.ndarray, other: ColumnTable) -> None:
        """Matrices ``rows`` become those of ``other`` (whose width may differ; this table grows if needed)."""
        if other.width > self.width:
            self.grow(other.width)
        for name in ("base", "total", "fill"):
            getattr(self, name)[rows] = getattr(other, name)
        w = other.width
        self.idx[rows, ..., :w] = other.idx
        self.val[rows, ..., :w] = other.val
        self.val[rows, ..., w:] = 0.0

    def grow(self, width: int) -> None:
        """Make room for ``width`` slots per column (never shrinks)."""
        if width <= self.width:
            return
        extra = width - self.width
        pad = [(0, 0)] * (self.idx.ndim - 1) + [(0, extra)]
        self.idx = np.pad(self.idx, pad)
        self.val = np.pad(self.val, pad)

    # -- dense conversion (tests, small models) ----------------------------------------------------------

    def mean(self) -> np.ndarray:
        """The matrices as dense arrays ``[R, num_rows, *cols]`` (``O(R * num_rows * cols)`` memory)."""
        R, C = self.runs, int(np.prod(self.cols, dtype=np.int64))
        out = np.repeat((self.base / self.total).reshape(R, C, 1), self.num_rows, axis=2)
        idx = self.idx.reshape(R, C, -1)
        val = (self.val / self.total[..., None]).reshape(R, C, -1)
        used = np.arange(self.width) < self.fill.reshape(R, C, 1)
        r, c, w = np.nonzero(used)
        np.add.at(out, (r, c, idx[r, c, w]), val[r, c, w])
        return np.moveaxis(out.reshape(R, *self.cols, self.num_rows), -1, 1)

    def counts(self) -> np.ndarray:
        """Dirichlet counts as dense arrays ``[R, num_rows, *cols]``: ``base`` on every entry plus the slots."""
        R, C = self.runs, int(np.prod(self.cols, dtype=np.int64))
        out = np.repeat(self.base.reshape(R, C, 1), self.num_rows, axis=2)
        used = np.arange(self.width) < self.fill.reshape(R, C, 1)
        r, c, w = np.nonzero(used)
        np.add.at(out, (r, c, self.idx.reshape(R, C, -1)[r, c, w]), self.val.reshape(R, C, -1)[r, c, w])
        return np.moveaxis(out.reshape(R, *self.cols, self.num_rows), -1, 1)
