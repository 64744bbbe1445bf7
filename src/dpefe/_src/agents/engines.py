"""Engines: where an active-inference agent's beliefs and counts live, and the steps that change them.

Both engines hold N runs and do the same maths (perception eq. 10 and eq. 8, learning eq. 11 and
eq. 13, the one-step expected free energy with the novelty of what is learned, the value of a DPEFE plan under a
belief); the tests check that they agree. The novelty of a learned part is that of the counts its means were
last refreshed from (the counts of the last episode with ``refresh="episode"``).

- :class:`SparseEngine`: transitions as column tables (a Dirichlet state is a flat background plus the counted
  entries), beliefs as their support, compiled kernels (:mod:`dpefe._src.kernels.beliefs`). A step costs
  ``O(support * slots)``; memory is ``O(N S U W)``. It needs a likelihood shared by every run (known ``A``).
- :class:`DenseEngine`: numpy on dense arrays (``S * S * U`` numbers per run when ``B`` is learned); it also
  learns ``A`` and takes dense, per-run Dirichlet priors (the published DPEFE's random prior).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import scipy.sparse as sp

from ..checks import Choice
from ..efe import novelty_weights, state_efe
from ..errors import ConfigError
from ..inference import infer_states, predict_all_actions, predict_states, support_groups, truncate
from ..kernels.records import EFETerms, Perception, SharedLikelihood, SparseBelief
from ..learning import add_likelihood_counts, add_transition_counts
from ..maths import dirichlet_mean, entropy
from ..model import Dirichlet, FullyObserved, GenerativeModel
from ..planning.dp import TablePlanner, _DensePlanner
from ..planning.inputs import shared_likelihood
from ..planning.transitions import TransitionStep
from ..tables import ColumnTable
from ..threads import threads_for

__all__ = ["Engine", "SparseEngine", "DenseEngine", "make_engine"]

#: One thread's seconds for a run's perception step, and for one action's expected free energy at ``T = 1`` (a few
#: states in the belief; ``dpefe bench threads``), from which :func:`dpefe._src.threads.call_threads` decides.
OBSERVE_SECONDS, EFE_SECONDS = 1.5e-6, 1e-6


class Engine(Choice):
    """Which engine an active-inference agent runs on."""

    #: The sparse engine when the model allows it (a known likelihood), else the dense one.
    AUTO = "auto"
    SPARSE = "sparse"
    DENSE = "dense"


def make_engine(
    model: GenerativeModel,
    runs: int,
    engine: Engine,
    *,
    refresh_each_step: bool,
    lr: float,
    tol: float,
    auto: Engine = Engine.SPARSE,
) -> SparseEngine | DenseEngine:
    """The engine for ``runs`` runs of ``model`` (means refreshed after every step or at the end of episodes);
    ``engine="auto"`` takes ``auto`` when the model allows it."""
    sparse_ok = shared_likelihood(model.A, model.num_states) is not None
    if engine is Engine.SPARSE and not sparse_ok:
        raise ConfigError("engine", "the sparse engine needs a likelihood A known and shared by every run")
    automatic = engine is Engine.AUTO and auto is Engine.SPARSE and sparse_ok and _sparse_prior(model.B)
    use_sparse = engine is Engine.SPARSE or automatic
    cls = SparseEngine if use_sparse else DenseEngine
    return cls(model, runs, refresh_each_step=refresh_each_step, lr=lr, tol=tol)


def _sparse_prior(B: object) -> bool:
    """A ``B`` the sparse engine holds well: known, or a Dirichlet stored as a table."""
    return not isinstance(B, Dirichlet) or B.sparse


def _per_run_table(table: ColumnTable, runs: int) -> ColumnTable:
    """``runs`` copies of a one-matrix table, or a copy of a table with one matrix per run."""
    if table.runs == runs:
        return table.copy()
    if table.runs != 1:
        raise ConfigError("B", f"the prior has {table.runs} runs but the agent {runs}")
    return table.select(np.zeros(runs, dtype=np.intp))


class SparseEngine:
    """Beliefs as supports and transitions as column tables, stepped by compiled kernels (module docstring)."""

    def __init__(self, model: GenerativeModel, runs: int, *, refresh_each_step: bool, lr: float, tol: float):
        S = model.num_states
        self.lr, self.tol = float(lr), float(tol)
        self.likelihood = shared_likelihood(model.A, S)
        self.counts = self._counts(model.B, runs)
        if self.counts is None:
            B = model.B
            self.model = B if isinstance(B, ColumnTable) else ColumnTable.from_dense(_runs_first(B), background=True)
        else:
            self.model = self.counts if refresh_each_step else self.counts.copy()
        self.refresh_each_step = refresh_each_step
        self._steps: dict[int, TransitionStep] = {}  # a known model's, by table row
        self._A: np.ndarray | None = None  # the dense likelihood, once made
        self.qs = np.zeros((runs, S))
        self.supp = np.zeros((runs, S), dtype=np.int32)
        self.nsupp = np.zeros(runs, dtype=np.int32)
        self.bg = np.zeros(runs)
        self.planner = TablePlanner(self.model, self.likelihood, dirichlet=self.counts is not None, memo=True)

    @staticmethod
    def _counts(B: object, runs: int) -> ColumnTable | None:
        if not isinstance(B, Dirichlet):
            return None
        prior = B if B.sparse else Dirichlet.from_counts(B.counts, ndim=3, sparse=True)
        return _per_run_table(prior.table, runs)

    @property
    def belief(self) -> SparseBelief:
        """The runs' beliefs as the kernels take them (the engine's arrays, updated in place)."""
        return SparseBelief(self.qs, self.supp, self.nsupp, self.bg)

    @property
    def perception(self) -> Perception:
        """What perception reads: the model, and the counts it learns into (the model's arrays when ``B`` is
        known)."""
        counts = self.counts if self.counts is not None else self.model
        return Perception(self.model.arrays, counts.arrays, self.lr, self.tol, self.likelihood)

    def reset(self, rows: np.ndarray, obs: np.ndarray, prior: np.ndarray) -> None:
        from ..kernels import beliefs

        beliefs.reset(rows, obs, np.ascontiguousarray(prior), self.likelihood, self.tol, self.belief)

    def observe(
        self, rows: np.ndarray, actions: np.ndarray, obs: np.ndarray, *, learn: bool = True
    ) -> np.ndarray | None:
        """Perceive and (``learn``) learn; the largest change of each row's means (None when they did not move).

        The rows are stepped in parallel chunks; a chunk stops at a run whose count update needs more slots per
        column than the table has, and those runs are stepped again once the table has grown.
        """
        from ..kernels import beliefs

        learn = learn and self.counts is not None
        counts = self.counts if learn else self.model
        change = np.zeros(rows.size)
        todo = np.arange(rows.size)
        while todo.size:
            with threads_for(todo.size, todo.size * OBSERVE_SECONDS) as chunks:
                stop = np.full(chunks, -1, dtype=np.int64)
                need = np.zeros(chunks, dtype=np.int64)
                beliefs.observe(
                    (rows, actions, obs), todo, self.belief, self.model.arrays, counts.arrays, self.likelihood,
                    (learn, self.lr, self.tol), (change, stop, need),
                )  # fmt: skip
            stopped = stop >= 0
            if not stopped.any():
                break
            bounds = np.arange(chunks + 1) * todo.size // chunks
            todo = np.concatenate([todo[stop[c] : bounds[c + 1]] for c in np.flatnonzero(stopped)])
            counts.grow(max(int(need.max()), counts.width + max(4, counts.width // 4)))
        return change if learn and self.refresh_each_step else None

    def end_episode(self, rows: np.ndarray) -> np.ndarray | None:
        from ..kernels import beliefs

        if self.counts is None or self.refresh_each_step:
            return None
        change = beliefs.table_change(self.counts.arrays, self.model.arrays, rows, self.model.num_rows)
        self.model.assign(rows, self.counts.select(rows))
        return change

    def one_step_efe(
        self, rows: np.ndarray, log_c: np.ndarray, ambiguity: bool, novelty: float = 0.0, *, log_of_c: bool = False
    ) -> np.ndarray:
        """``G [k, U]``: risk plus ambiguity of each action's predicted belief, minus ``novelty`` times the novelty
        of a learned ``B``; ``log_c [N, O]`` (every run), or with ``log_of_c`` the positive values whose logarithms
        are the log-preferences."""
        from ..kernels import beliefs

        out = np.empty((rows.size, self.model.cols[1]))
        lc = np.ascontiguousarray(log_c, dtype=float)
        terms = EFETerms(bool(ambiguity), float(novelty) if self.counts is not None else 0.0, bool(log_of_c))
        with threads_for(rows.size, rows.size * self.model.cols[1] * EFE_SECONDS) as threads:
            beliefs.one_step_efe(rows, self.belief, self.model.arrays, self.likelihood, lc, terms, threads, out)
        return out

    def plan_efe(self, rows: np.ndarray, G: np.ndarray, steps: np.ndarray) -> np.ndarray:
        from ..kernels import beliefs

        out = np.empty((rows.size, G.shape[2]))
        beliefs.plan_efe(rows, self.belief, G, steps.astype(np.int64, copy=False), out)
        return out

    def dense_model(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """``(A [O, S], B [S, S, U])`` of run ``n`` as dense arrays (for the forward planners' novelty)."""
        t = self.model.select(np.array([0 if self.model.runs == 1 else n]))
        return self.A, t.mean()[0]

    def likelihood_mean(self, n: int) -> np.ndarray:
        """``A [O, S]`` of every run (known and shared), made once."""
        if self._A is None:
            self._A = self.A
        return self._A

    def transition_step(self, n: int) -> TransitionStep:
        """Run ``n``'s transitions as the forward planners apply them, read from its table (a known table's made
        once)."""
        r = 0 if self.model.runs == 1 else int(n)
        if self.counts is not None:
            return TransitionStep.table(self.model, r)
        if r not in self._steps:
            self._steps[r] = TransitionStep.table(self.model, r)
        return self._steps[r]

    def dense_totals(self, n: int) -> tuple[None, np.ndarray | None]:
        """The column totals of run ``n``'s counts, ``(a_total, b_total [S, U])``, None for a known part (for the
        novelty of the forward planners)."""
        return None, None if self.counts is None else self.model.total[n]

    @property
    def A(self) -> np.ndarray:
        """The likelihood ``[O, S]`` as a dense array."""
        return _dense_likelihood(self.likelihood, self.model.num_rows)

    @property
    def B(self) -> np.ndarray:
        """The means the runs perceive and plan with, dense: ``[S, S, U]`` (known, shared) or ``[N, S, S, U]``."""
        M = self.model.mean()
        return M[0] if self.counts is None and self.model.runs == 1 else M

    @property
    def a(self) -> None:
        return None

    @property
    def b(self) -> np.ndarray | None:
        """The Dirichlet counts of ``B`` as a dense array ``[N, S, S, U]`` (None when ``B`` is known)."""
        return None if self.counts is None else self.counts.counts()

    @property
    def nbytes(self) -> int:
        tables = {id(t): t.nbytes for t in (self.model, self.counts) if t is not None}
        return sum(tables.values()) + sum(a.nbytes for a in self.belief) + self.planner.nbytes


class _MemoryOrder(NamedTuple):
    """An array with its axes in the order they lie in memory (C-ordered), and that order (:meth:`restore` gives
    the array back with its own strides, whatever the pickle protocol)."""

    array: np.ndarray
    axes: tuple[int, ...]

    @classmethod
    def of(cls, x: np.ndarray) -> _MemoryOrder:
        axes = tuple(int(i) for i in np.argsort([-abs(s) for s in x.strides], kind="stable"))
        return cls(x.transpose(axes), axes)

    def restore(self) -> np.ndarray:
        return self.array.transpose(np.argsort(self.axes))


def _runs_first(B: np.ndarray) -> np.ndarray:
    return B[None] if B.ndim == 3 else B


def _dense_likelihood(likelihood: SharedLikelihood, S: int) -> np.ndarray:
    if likelihood.kind == 0:
        return np.eye(S)
    indptr, indices, data = likelihood.row_indptr, likelihood.row_indices, likelihood.row_data
    return sp.csr_array((data, indices, indptr), shape=(indptr.size - 1, S)).toarray()


def _column_totals(counts: np.ndarray, axis: int) -> np.ndarray:
    """The sums of ``counts`` along its column axis, each a sum of one contiguous block, so that a run's totals
    do not depend on the batch it is in (numpy may reduce along a strided axis in another order)."""
    return np.ascontiguousarray(np.moveaxis(counts, axis, -1)).sum(axis=-1)


class DenseEngine:
    """Beliefs and means as dense arrays, stepped with numpy (module docstring)."""

    def __init__(self, model: GenerativeModel, runs: int, *, refresh_each_step: bool, lr: float, tol: float):
        self.lr, self.tol = float(lr), float(tol)
        self.refresh_each_step = refresh_each_step
        O, S, U = model.num_obs, model.num_states, model.num_actions
        self.a = self._counts(model.A, runs, (O, S))
        self.A = dirichlet_mean(self.a, axis=-2) if self.a is not None else model.dense_A()
        self.b = self._counts(model.B, runs, (S, S, U))
        self.B = dirichlet_mean(self.b, axis=-3) if self.b is not None else model.dense_B()
        # The column totals of the counts the means were last refreshed from (their novelty): [N, S], [N, S, U].
        self.a_total = None if self.a is None else _column_totals(self.a, -2)
        self.b_total = None if self.b is None else _column_totals(self.b, -3)
        self._steps: dict[int, TransitionStep] = {}  # a known B's, by run (0: shared)
        self.qs = np.zeros((runs, S))
        self.fully_observed = isinstance(model.A, FullyObserved)
        self.planner = self._planner()

    def _planner(self) -> _DensePlanner:
        """The DPEFE planner on the engine's own arrays (a known ``B`` seen by every run, not copied)."""
        B_runs = self.B if self.B.ndim == 4 else np.broadcast_to(self.B, (self.qs.shape[0], *self.B.shape))
        A = None if self.fully_observed else self.A
        return _DensePlanner(A, B_runs, a_total=self.a_total, b_total=self.b_total)

    def __getstate__(self) -> dict:
        """The engine for pickle: without its planner, which holds nothing of its own (pickled, its view of a known
        ``B`` would be written once per run), and each array not C-ordered in the order of its axes in memory
        (pickle before protocol 5 writes every array C-ordered, and numpy's sums over an array laid out otherwise
        round otherwise: a plan would move in its last bits)."""
        return {
            key: _MemoryOrder.of(value) if isinstance(value, np.ndarray) and not value.flags.c_contiguous else value
            for key, value in self.__dict__.items()
            if key != "planner"
        }

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update({k: v.restore() if isinstance(v, _MemoryOrder) else v for k, v in state.items()})
        self.planner = self._planner()

    @staticmethod
    def _counts(part: object, runs: int, shape: tuple[int, ...]) -> np.ndarray | None:
        if not isinstance(part, Dirichlet):
            return None
        return np.array(np.broadcast_to(part.dense_counts(), (runs, *shape)), dtype=float)

    def reset(self, rows: np.ndarray, obs: np.ndarray, prior: np.ndarray) -> np.ndarray | None:
        """The first belief of an episode; a learned ``A`` counts its observation (and, refreshed each step,
        its touched columns are refreshed: the largest change of each row's means, else None)."""
        qs = truncate(infer_states(prior, self.A, obs, models=rows if self.A.ndim == 3 else None), self.tol)
        self.qs[rows] = qs
        if self.a is None:
            return None
        add_likelihood_counts(self.a, rows, obs, qs, lr=self.lr)
        if not self.refresh_each_step:
            return None
        change = np.zeros(rows.size)
        self._refresh_likelihood(rows, qs, change)
        return change

    def observe(
        self, rows: np.ndarray, actions: np.ndarray, obs: np.ndarray, *, learn: bool = True
    ) -> np.ndarray | None:
        qs_prev = self.qs[rows]
        prior = predict_states(self.B, qs_prev, actions, models=rows, tol=self.tol)
        qs = truncate(infer_states(prior, self.A, obs, models=rows if self.A.ndim == 3 else None), self.tol)
        self.qs[rows] = qs
        if not learn:
            return None
        if self.b is not None:
            add_transition_counts(self.b, rows, qs_prev, qs, actions, lr=self.lr, tol=self.tol)
        if self.a is not None:
            add_likelihood_counts(self.a, rows, obs, qs, lr=self.lr)
        if self.refresh_each_step and (self.a is not None or self.b is not None):
            return self._refresh_columns(rows, qs_prev, qs, actions)
        return None

    def _refresh_columns(self, rows, qs_prev, qs, actions) -> np.ndarray:
        """Recompute the columns one step's counts touched, ``B[:, s, u]`` for ``s`` with ``qs_prev[s] > 0`` and
        ``A[:, s]`` for ``s`` with ``qs[s] > 0``; the largest change of each row's means."""
        change = np.zeros(rows.size)
        if self.b is not None:
            for part, (cols,) in support_groups([qs_prev], self.tol):
                r, u = rows[part, None], actions[part, None]
                touched = (np.take_along_axis(qs_prev[part], cols, axis=1) > 0)[..., None]
                old = self.B[r, :, cols, u]  # [k, K, S']
                counts = self.b[r, :, cols, u]
                new = np.where(touched, dirichlet_mean(counts, axis=-1), old)
                change[part] = np.abs(new - old).max(axis=(1, 2))
                self.B[r, :, cols, u] = new
                self.b_total[r, cols, u] = np.where(touched[..., 0], counts.sum(axis=-1), self.b_total[r, cols, u])
        if self.a is not None:
            self._refresh_likelihood(rows, qs, change)
        return change

    def _refresh_likelihood(self, rows: np.ndarray, qs: np.ndarray, change: np.ndarray) -> None:
        """Recompute ``A[:, s]`` for ``s`` with ``qs[s] > 0``; raise ``change`` to each row's largest move."""
        for part, (cols,) in support_groups([qs], self.tol):
            r = rows[part, None]
            touched = (np.take_along_axis(qs[part], cols, axis=1) > 0)[..., None]
            old = self.A[r, :, cols]  # [k, K, O]
            counts = self.a[r, :, cols]
            new = np.where(touched, dirichlet_mean(counts, axis=-1), old)
            change[part] = np.maximum(change[part], np.abs(new - old).max(axis=(1, 2)))
            self.A[r, :, cols] = new
            self.a_total[r, cols] = np.where(touched[..., 0], counts.sum(axis=-1), self.a_total[r, cols])

    def end_episode(self, rows: np.ndarray) -> np.ndarray | None:
        if self.refresh_each_step or (self.a is None and self.b is None):
            return None
        change = np.zeros(rows.size)
        if self.b is not None:
            new = dirichlet_mean(self.b[rows], axis=-3)
            change = np.maximum(change, np.abs(new - self.B[rows]).max(axis=(1, 2, 3)))
            self.B[rows] = new
            self.b_total[rows] = _column_totals(self.b[rows], -3)
        if self.a is not None:
            new = dirichlet_mean(self.a[rows], axis=-2)
            change = np.maximum(change, np.abs(new - self.A[rows]).max(axis=(1, 2)))
            self.A[rows] = new
            self.a_total[rows] = _column_totals(self.a[rows], -2)
        return change

    def one_step_efe(
        self, rows: np.ndarray, log_c: np.ndarray, ambiguity: bool, novelty: float = 0.0, *, log_of_c: bool = False
    ) -> np.ndarray:
        qs_next = predict_all_actions(self.B, self.qs[rows], models=rows, tol=self.tol)  # [k, U, S]
        A = self.A[rows] if self.A.ndim == 3 else self.A
        h = entropy(A, axis=-2) if ambiguity else None
        G = state_efe(qs_next, A, np.log(log_c[rows]) if log_of_c else log_c[rows], h_A=h)
        if novelty > 0:
            G = G - novelty * self._one_step_novelty(rows, qs_next)
        return G

    def _one_step_novelty(self, rows: np.ndarray, qs_next: np.ndarray) -> np.ndarray:
        """``novelty_A + novelty_B`` of each row's prediction ``qs_next [k, U, S]`` under each action: ``[k, U]``;
        ``W(b)`` only on the columns of the beliefs' supports."""
        g = np.zeros(qs_next.shape[:2])
        if self.a is not None:
            A = self.A[rows]
            W_a = novelty_weights(A, self.a_total[rows][:, None, :])
            g += np.sum(np.einsum("kos,kus->kuo", A, qs_next) * np.einsum("kos,kus->kuo", W_a, qs_next), axis=-1)
        if self.b is not None:
            qs = self.qs[rows]
            for part, (cols,) in support_groups([qs], self.tol):
                r = rows[part, None]
                W_b = novelty_weights(self.B[r, :, cols, :], self.b_total[r, cols, :][:, :, None, :])  # [k, K, S', U]
                w = np.take_along_axis(qs[part], cols, axis=1)
                g[part] += np.einsum("kjsu,kj,kus->ku", W_b, w, qs_next[part])
        return g

    def plan_efe(self, rows: np.ndarray, G: np.ndarray, steps: np.ndarray) -> np.ndarray:
        g_k = G[rows, steps]  # [k, U, S]
        return np.einsum("kus,ks->ku", g_k, self.qs[rows])

    def dense_model(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        A = self.A[n] if self.A.ndim == 3 else self.A
        B = self.B[n] if self.B.ndim == 4 else self.B
        return A, B

    def likelihood_mean(self, n: int) -> np.ndarray:
        """``A [O, S]`` of run ``n`` (the engine's array)."""
        return self.A[n] if self.A.ndim == 3 else self.A

    def transition_step(self, n: int) -> TransitionStep:
        """Run ``n``'s transitions as the forward planners apply them (sparse when ``B`` is; a known ``B``'s made
        once)."""
        r = int(n) if self.B.ndim == 4 else 0
        B = self.B[r] if self.B.ndim == 4 else self.B
        if self.b is not None:  # a Dirichlet mean: every entry positive
            return TransitionStep.dense(B, find_sparsity=False)
        if r not in self._steps:
            self._steps[r] = TransitionStep.dense(B)
        return self._steps[r]

    def dense_totals(self, n: int) -> tuple[np.ndarray | None, np.ndarray | None]:
        """The column totals of run ``n``'s counts, ``(a_total [S], b_total [S, U])``, None for a known part."""
        return (None if self.a is None else self.a_total[n]), (None if self.b is None else self.b_total[n])

    @property
    def nbytes(self) -> int:
        arrays = (self.a, self.A, self.a_total, self.b, self.B, self.b_total, self.qs)
        return sum(x.nbytes for x in arrays if x is not None)
