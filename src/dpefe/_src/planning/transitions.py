"""The transitions as the forward planners (CAIF, SI) apply them: every belief through every action in one product.

``advance(beliefs [M, S]) -> [M * U, S]``, row ``m * U + u`` being ``B[:, :, u] @ beliefs[m]`` (eq. 10). A
:class:`TransitionStep` holds ``B`` as a flat value per column plus a residual, the form of a column table
(:mod:`dpefe._src.tables`)::

    B[s', s, u] = flat[s, u] + residual[s, u * S + s']

so that ``advance(q) = (q @ flat)`` on every next state ``+ q @ residual``. A dense ``B`` has no flat part and a
dense residual (one matrix product, as before); a known sparse ``B`` (a table of a known model, as sparse slices are
held) a sparse residual of its nonzeros; a learned table its flat Dirichlet background and the sparse slots of its
counts, so that no product costs more than the entries the model really holds.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import scipy.sparse as sp

from ..tables import ColumnTable

__all__ = ["TransitionStep", "DENSE_SHARE"]

#: A dense ``B`` with at most this share of nonzero entries is applied as a sparse matrix. Measured on 500 states
#: and 6 actions (2 cores): the sparse product of 100 beliefs took 0.15x the dense one at a share of 0.01, 0.4x at
#: 0.2 and 1.07x at 0.4 (of 1 and 10 beliefs, at most 0.17x).
DENSE_SHARE = 0.25


class TransitionStep(NamedTuple):
    """``B [S, S, U]`` as ``flat [S, U]`` (None: 0) plus ``residual [S, U * S]`` (a dense array, or sparse CSR held
    transposed as ``residual_t [U * S, S]``), see the module docstring."""

    num_states: int
    num_actions: int
    flat: np.ndarray | None
    residual: np.ndarray | sp.csr_array

    @classmethod
    def dense(cls, B: np.ndarray, *, find_sparsity: bool = True) -> TransitionStep:
        """A dense ``B [S, S, U]``: with ``find_sparsity``, sparse when at most :data:`DENSE_SHARE` of its entries
        are nonzero (finding it costs more than one small plan: for a step kept and reused)."""
        S, U = B.shape[1], B.shape[2]
        step = B.transpose(1, 2, 0).reshape(S, U * S)  # step[s, u * S + s'] = B[s', s, u]
        if find_sparsity and np.count_nonzero(B) <= DENSE_SHARE * B.size:
            return cls(S, U, None, sp.csr_array(step.T))
        return cls(S, U, None, np.ascontiguousarray(step))

    @classmethod
    def table(cls, table: ColumnTable, r: int) -> TransitionStep:
        """Matrix ``r`` of a column table of ``B`` (``cols (S, U)``): its background ``base / total`` as the flat
        part, its slots ``val / total`` as the sparse residual."""
        S, U = table.cols
        base, total, fill = table.base[r], table.total[r], table.fill[r]
        used = np.arange(table.width) < fill[..., None]  # [S, U, W]
        s, u, w = np.nonzero(used)
        rows = u.astype(np.int64) * S + table.idx[r][s, u, w]  # row u * S + s' of residual_t
        values = table.val[r][s, u, w] / total[s, u]
        residual_t = sp.csr_array((values, (rows, s)), shape=(U * S, S))  # duplicates summed
        flat = base / total
        return cls(S, U, flat if np.any(flat) else None, residual_t)

    def advance(self, beliefs: np.ndarray) -> np.ndarray:
        """``[M * U, S]``: every belief of ``beliefs [M, S]`` through every action (row ``m * U + u``)."""
        S, U, M = self.num_states, self.num_actions, beliefs.shape[0]
        if isinstance(self.residual, np.ndarray):
            out = beliefs @ self.residual
        else:
            out = (self.residual @ beliefs.T).T  # residual_t [U * S, S] @ [S, M]
        out = np.ascontiguousarray(out).reshape(M, U, S)
        if self.flat is not None:
            out += (beliefs @ self.flat)[:, :, None]
        return out.reshape(M * U, S)

    def mean(self) -> np.ndarray:
        """``B [S, S, U]`` as a dense array (to inspect or test a step)."""
        S, U = self.num_states, self.num_actions
        step = self.residual if isinstance(self.residual, np.ndarray) else self.residual.T.toarray()
        B = np.ascontiguousarray(step.reshape(S, U, S).transpose(2, 0, 1))
        return B if self.flat is None else B + self.flat[None]
