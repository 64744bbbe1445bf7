"""DPEFE: expected free energy by backward induction (the paper's section 5, Algorithm 2).

With ``risk[u, s] = KL(A @ B[:, s, u] || C)`` and ``amb[u, s] = sum_s' B[s', s, u] H(A[:, s'])``
(eq. 27, eqs. 29-30)::

    G[T-1, u, s] = risk[u, s] + amb[u, s]
    Q_k(u | s)   = softmax_u(-gamma * G[k, :, s])                                     (eq. 31)
    G[k, u, s]   = risk[u, s] + amb[u, s]
                   + sum_s' B[s', s, u] * sum_u' Q_{k+1}(u' | s') * G[k+1, u', s']    (eq. 32)

``G[0]`` is the first decision of a horizon-``T`` plan and ``G[T-1]`` the last. With a learned ``A`` or ``B`` and
a novelty weight ``eta > 0``, the immediate term of every column is ``risk + amb - eta * novelty[u, s]``, the
information gain about their parameters from the step ``s -> B[:, s, u]`` (:mod:`dpefe._src.efe`); the recursion
is unchanged.

A plan is prepared (the transition operator and the immediate term ``G[T-1]``), then solved by the recursion.
Two operators give ``v -> sum_s' B[s', s, u] v[s']``:

- dense products, ``O(U S^2)`` per step;
- a column table (:mod:`dpefe._src.tables`), ``O(U S + nnz)`` per step, compiled: the form of known sparse
  dynamics, of ``B`` learned from a flat Dirichlet prior (a background plus the counted entries), and of a dense
  ``B`` whose columns are their minimum plus a sparse residual (found automatically, ``exploit_structure``).

So a plan costs ``O(T U (S + nnz))`` with the paper's sparse dynamics, against ``O(S U^T)`` for policy
enumeration. In a batch, each run takes the operator its own ``B`` calls for, so a run's numbers never depend on
its batch.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .. import checks
from ..efe import column_efe, column_novelty, novelty_weights
from ..errors import ConfigError, IntractableError, ModelError
from ..kernels.records import EFETerms
from ..model import Dirichlet, GenerativeModel
from ..tables import ColumnTable
from ..threads import threads_for
from .inputs import (
    SharedLikelihood,
    column_totals,
    learns,
    model_and_args,
    novelty_scale,
    preferences,
    shared_likelihood,
)

__all__ = [
    "dp_efe",
    "efe_at_belief",
    "TablePlanner",
    "backward_recursion",
    "refuse_unaffordable_plans",
    "SPARSE_SHARE",
    "SPARSE_MIN_STATES",
]

#: A dense ``B`` is planned as a table when at most this share of each column's entries exceed its minimum ...
SPARSE_SHARE = 0.2
#: ... and it has at least this many states (below, dense products are as fast).
SPARSE_MIN_STATES = 64
#: Dense plans are made this many bytes of ``B`` at a time.
_CHUNK_BYTES = 2**26
#: One thread's seconds per column ``(s, u)`` of a sparse plan: its immediate term, and each step of the recursion
#: (a few slots a column; ``dpefe bench threads``), from which :func:`dpefe._src.threads.call_threads` decides.
IMMEDIATE_SECONDS, STEP_SECONDS = 1e-7, 6e-9


def dp_efe(
    A: object,
    B: object = None,
    C: object = None,
    horizon: int | None = None,
    *,
    gamma: float = 1.0,
    ambiguity: bool = True,
    log_C: object = None,
    exploit_structure: bool = True,
    novelty: float = 0.0,
) -> np.ndarray:
    """Expected free energy of every action in every state, for every decision of a horizon-``T`` plan.

    Called as ``dp_efe(A, B, C, T)`` on arrays or ``dp_efe(model, T)`` on a :class:`~dpefe.GenerativeModel`.

    Args:
        A: ``[..., O, S]`` likelihood, a scipy sparse ``[O, S]`` matrix or :class:`~dpefe.FullyObserved`; or the
            model.
        B: ``[..., S, S, U]`` transitions ``B[s', s, u]``, a list of ``U`` scipy sparse ``[S, S]`` slices, or a
            :class:`~dpefe.Dirichlet` state (planned on its mean).
        C: ``[..., O]`` preference over observations; zeros are allowed (logs are floored).
        horizon: ``1 <= T <= 10**5``, the number of decisions planned.
        gamma: precision of the action distribution inside the plan, ``Q_k(u | s) = softmax(-gamma G[k, :, s])``.
        ambiguity: include the expected-ambiguity term (the paper's derivation drops it; with ``A = I`` it is 0).
        log_C: instead of ``C``, its logarithm ``[..., O]`` (e.g. pymdp's unnormalised log-preferences).
        exploit_structure: plan a dense ``B`` whose residual is sparse as a table (default); False multiplies
            densely. Both give the same ``G`` up to rounding.
        novelty: the weight ``eta >= 0`` of the novelty of a learned ``A`` or ``B`` (a :class:`~dpefe.Dirichlet`):
            each column's immediate term loses ``eta * (novelty_A + novelty_B)`` (module docstring); 0 (default)
            leaves it out. A known part has no novelty.

    Returns:
        ``G`` of shape ``[..., T, U, S]``; ``G[..., 0, :, :]`` is the first decision.

    Raises:
        ModelError: for arrays of the wrong shape, with NaN/inf or negative entries, or not normalised.
        ConfigError: for a horizon below 1, a negative ``gamma`` or ``novelty``, or a positive ``novelty`` for a
            model that learns neither ``A`` nor ``B``.
    """
    model, args = model_and_args(A, (B, C), {"horizon": horizon}, planner="dp_efe", log_C=log_C)
    T = checks.horizon(args["horizon"])
    gamma = checks.precision("gamma", gamma)
    log_c = preferences(model, "dp_efe")
    ambiguity = checks.flag("ambiguity", ambiguity)
    exploit_structure = checks.flag("exploit_structure", exploit_structure)
    novelty = novelty_scale(novelty, learned=learns(model), owner="dp_efe")
    batch = np.broadcast_shapes(model.batch_shape, log_c.shape[:-1])
    R = int(np.prod(batch, dtype=np.int64))
    refuse_unaffordable_plans(R, T, model.num_actions, model.num_states)
    G = np.empty((R, T, model.num_actions, model.num_states))
    lc = np.ascontiguousarray(np.broadcast_to(log_c, batch + log_c.shape[-1:]).reshape(R, -1))
    for rows, plan in _plans(model, batch, exploit_structure):
        plan(rows, lc[rows], T, gamma, ambiguity, G, novelty=novelty)
    return G.reshape(batch + G.shape[1:])


#: ``plan(rows, log_C, T, gamma, ambiguity, G, *, novelty)`` writes the plans of runs ``rows`` to ``G[rows]``.
Plan = Callable[..., None]


def refuse_unaffordable_plans(R: int, T: int, U: int, S: int) -> None:
    """One :class:`IntractableError` naming the bytes when the plans ``G [R, T, U, S]`` need more than the
    planners' memory limit (half the memory available now, as for every planner): dp_efe's and a DPEFE agent's."""
    from .memory import format_bytes, resolve_memory_limit

    need, limit = 8.0 * R * T * U * S, resolve_memory_limit(None)
    if need > limit:
        raise IntractableError(
            "horizon",
            f"the plans G [{R}, {T}, {U}, {S}] of horizon {T} need {format_bytes(need)}, more than the limit of "
            f"{format_bytes(limit)} (half the memory available); use a shorter horizon",
        )


def _plans(model: GenerativeModel, batch: tuple[int, ...], exploit_structure: bool) -> list[tuple[np.ndarray, Plan]]:
    """Prepare the operator of every run: ``[(rows, plan)]`` (see :data:`Plan`)."""
    R = int(np.prod(batch, dtype=np.int64))
    everyone = np.arange(R)
    likelihood = shared_likelihood(model.A, model.num_states)
    B = model.B
    if likelihood is not None and isinstance(B, Dirichlet) and B.sparse:
        return [(everyone, TablePlanner(B.table, likelihood, dirichlet=True).plan)]
    if likelihood is not None and isinstance(B, ColumnTable):
        return [(everyone, TablePlanner(B, likelihood).plan)]
    own_B, b_total = _own_transitions(model, batch)  # [1 or R, S, S, U], [1 or R, S, U] or None
    A, a_total = _own_likelihood(model, likelihood, batch)
    per_run = (R, *own_B.shape[1:])
    dense = _DensePlanner(
        A,
        np.broadcast_to(own_B, per_run),
        a_total=a_total,
        b_total=None if b_total is None else np.broadcast_to(b_total, (R, *b_total.shape[1:])),
    )
    if not exploit_structure or likelihood is None or model.num_states < SPARSE_MIN_STATES:
        return [(everyone, dense.plan)]
    structured = _residual_share(own_B) <= SPARSE_SHARE  # [R] or [1] for a B shared by every run
    if own_B.shape[0] == 1:
        if not structured[0]:
            return [(everyone, dense.plan)]
        return [(everyone, _structured_planner(own_B, b_total, likelihood).plan)]
    plans = []
    if structured.any():
        rows = np.flatnonzero(structured)
        planner = _structured_planner(own_B[rows], None if b_total is None else b_total[rows], likelihood)
        plans.append((rows, _with_table_rows(planner, rows)))
    if not structured.all():
        plans.append((np.flatnonzero(~structured), dense.plan))
    return plans


def _own_transitions(model: GenerativeModel, batch: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray | None]:
    """``B`` as dense means ``[1 or R, S, S, U]`` (1 for a ``B`` shared by every run) and, for a learned ``B``,
    the column totals of its counts ``[1 or R, S, U]`` (else None)."""
    B = model.dense_B()
    own_B = B[None] if B.ndim == 3 else _flatten_runs(B, batch, 3)
    total = column_totals(model.B)
    if total is not None:
        total = total[None] if total.ndim == 2 else _flatten_runs(total, batch, 2)
    return own_B, total


def _own_likelihood(model: GenerativeModel, likelihood: SharedLikelihood | None, batch: tuple[int, ...]):
    """``A`` for the dense products, ``[O, S]`` or ``[R, O, S]`` (None for ``A = I``), and for a learned ``A`` the
    column totals of its counts, ``[S]`` or ``[R, S]`` (else None)."""
    if likelihood is not None and likelihood.kind == 0:
        return None, None
    A, total = model.dense_A(), column_totals(model.A)
    if A.ndim > 2:
        A = _flatten_runs(A, batch, 2)
    if total is not None and total.ndim > 1:
        total = _flatten_runs(total, batch, 1)
    return A, total


def _structured_planner(B: np.ndarray, b_total: np.ndarray | None, likelihood: SharedLikelihood) -> TablePlanner:
    """A table planner of dense means ``B [R, S, S, U]`` (each column's minimum as its background), holding the
    counts ``B * b_total`` when ``b_total [R, S, U]`` is given (a learned ``B``, so that it has a novelty)."""
    table = ColumnTable.from_dense(B, background=True)
    if b_total is None:
        return TablePlanner(table, likelihood)
    table.base = table.base * b_total
    table.val = table.val * b_total[..., None]
    table.total = np.array(b_total, dtype=float)
    return TablePlanner(table, likelihood, dirichlet=True)


def _flatten_runs(x: np.ndarray, batch: tuple[int, ...], ndim: int) -> np.ndarray:
    """``x [..., *model axes]`` broadcast to ``batch`` and flattened to one run axis: ``[R, *model axes]``."""
    tail = x.shape[x.ndim - ndim :]
    return np.broadcast_to(x, batch + tail).reshape(-1, *tail)


def _residual_share(B: np.ndarray) -> np.ndarray:
    """Share of each run's entries of ``B [R, S, S, U]`` above their column's minimum: ``[R]``."""
    return np.count_nonzero(B > B.min(axis=1, keepdims=True), axis=(1, 2, 3)) / B[0].size


def _with_table_rows(planner: TablePlanner, rows: np.ndarray) -> Plan:
    """A plan of ``planner`` whose table holds only the runs ``rows`` (in order)."""
    position = np.empty(rows.max() + 1, dtype=np.int64)
    position[rows] = np.arange(rows.size)

    def plan(rows_, log_c, T, gamma, ambiguity, G, *, novelty=0.0):
        planner.plan(rows_, log_c, T, gamma, ambiguity, G, novelty=novelty, table_rows=position[rows_])

    return plan


class TablePlanner:
    """DPEFE on a column table of transitions (:mod:`dpefe._src.kernels.plan`), with a likelihood shared by every
    run. An agent keeps one and plans its stale runs with it, in place. ``dirichlet``: the table holds the
    Dirichlet counts of a learned ``B`` (whose novelty a plan may take), not a known ``B``.

    ``memo``: keep each table row's immediate terms and a copy of the columns they came from, so that a later
    plan of the row recomputes only the columns that changed (between two plans of a learning agent a few
    percent of them do). The plans are the same numbers either way; the memo costs a copy of the slots in use.
    """

    def __init__(
        self, table: ColumnTable, likelihood: SharedLikelihood, *, dirichlet: bool = False, memo: bool = False
    ) -> None:
        if len(table.cols) != 2:
            raise ModelError("B", f"a transition table has columns (S, U), got {table.cols}")
        self.table = table
        self.likelihood = likelihood
        self.dirichlet = dirichlet
        self._memo = _TermMemo() if memo else None

    @property
    def nbytes(self) -> int:
        """Bytes held by the memo (the table is the caller's)."""
        return 0 if self._memo is None else self._memo.nbytes

    def plan(
        self,
        rows: np.ndarray,
        log_c: np.ndarray,
        T: int,
        gamma: float,
        ambiguity: bool,
        G: np.ndarray,
        *,
        novelty: float = 0.0,
        table_rows: np.ndarray | None = None,
    ) -> None:
        """Write the plans of runs ``rows`` (``log_c [R, O]``, ``R`` runs) to ``G[rows]`` ``[., T, U, S]``.

        ``novelty`` weighs the novelty of a learned ``B`` (ignored for a known one, which has none);
        ``table_rows`` names each run's matrix in the table (default: ``rows``, or 0 for a shared table).
        """
        from ..kernels.plan import backward_induction, immediate_efe

        t, lik = self.table, self.likelihood
        if table_rows is None:
            table_rows = np.zeros(rows.size, dtype=np.int64) if t.runs == 1 else rows
        arrays = t.arrays
        table_rows = np.ascontiguousarray(table_rows, dtype=np.int64)
        immediate = np.empty((rows.size, *t.cols[::-1]))
        lc = np.ascontiguousarray(log_c, dtype=float)
        eta = float(novelty) if self.dirichlet else 0.0
        distinct = np.unique(table_rows).size == table_rows.size  # each plan rewrites its row's memo
        memo = self._memo.arrays(t, table_rows, lc.shape[1]) if self._memo is not None and distinct else _NO_MEMO
        S, U = t.cols
        with threads_for(rows.size, rows.size * S * U * (IMMEDIATE_SECONDS + T * STEP_SECONDS)):
            immediate_efe(arrays, table_rows, lc, lik, EFETerms(bool(ambiguity), eta, False), memo, immediate)
            backward_induction(arrays, table_rows, immediate, int(T), float(gamma), G, np.asarray(rows, np.int64))


class _TermMemo:
    """The arrays of :func:`dpefe._src.kernels.plan.immediate_efe`'s memo for a table ``[R, S, U]``: per row, whether
    it holds a plan, its ``(ambiguity, novelty)`` and ``log C``, and its columns' ``base``, ``total`` and slots
    (one after another from ``start``) with their terms ``[U, S]``."""

    def __init__(self) -> None:
        self._arrays: tuple[np.ndarray, ...] | None = None

    @property
    def nbytes(self) -> int:
        return 0 if self._arrays is None else sum(a.nbytes for a in self._arrays)

    def arrays(self, table: ColumnTable, rows: np.ndarray, num_obs: int) -> tuple[np.ndarray, ...]:
        """The memo, with room for the slots of the table rows ``rows``."""
        R, (S, U) = table.runs, table.cols
        if self._arrays is None:
            C = S * U
            self._arrays = (
                np.zeros(R, dtype=bool), np.zeros((R, 2)), np.zeros((R, num_obs)), np.zeros((R, C)),
                np.zeros((R, C)), np.zeros((R, C + 1), dtype=np.int64), np.zeros((R, 0), dtype=table.idx.dtype),
                np.zeros((R, 0)), np.zeros((R, U, S)),
            )  # fmt: skip
        need = int(table.fill[rows].sum(axis=(1, 2)).max(initial=0))
        room = self._arrays[6].shape[1]
        if need > room:
            extra = max(need, room + room // 4) - room
            *head, idx, val, term = self._arrays
            pad = ((0, 0), (0, extra))
            self._arrays = (*head, np.pad(idx, pad), np.pad(val, pad), term)
        return self._arrays


#: No memo (:class:`TablePlanner`).
_NO_MEMO = (
    np.zeros(0, dtype=bool), np.zeros((0, 2)), np.zeros((0, 0)), np.zeros((0, 0)), np.zeros((0, 0)),
    np.zeros((0, 0), dtype=np.int64), np.zeros((0, 0), dtype=np.int32), np.zeros((0, 0)), np.zeros((0, 0, 0)),
)  # fmt: skip


class _DensePlanner:
    """DPEFE by dense products: ``A [O, S]`` (None for ``A = I``) or ``[R, O, S]``, ``B [R, S, S, U]``; for a learned
    part, the column totals of the counts whose mean it is (for its novelty): ``a_total [S]`` or ``[R, S]``,
    ``b_total [R, S, U]``."""

    def __init__(self, A: np.ndarray | None, B: np.ndarray, *, a_total=None, b_total=None) -> None:
        self.A = A
        self.B = B
        self.a_total = a_total
        self.b_total = b_total

    def plan(self, rows, log_c, T, gamma, ambiguity, G, *, novelty=0.0) -> None:
        S, U = self.B.shape[-2:]
        chunk = max(1, _CHUNK_BYTES // (8 * S * S * U))  # runs planned together: bounded temporaries
        for i in range(0, rows.size, chunk):
            part = rows[i : i + chunk]
            run = _as_slice(part)  # a view, not a copy, for consecutive runs
            B = self.B[run]
            A = self.A if self.A is None or self.A.ndim == 2 else self.A[run]
            step = np.ascontiguousarray(np.moveaxis(B, -1, -3).swapaxes(-1, -2))  # [R, U, S, S']

            def expected_next(v: np.ndarray, step=step) -> np.ndarray:  # sum_s' B[s', s, u] v[s']: [R, U, S]
                return (step @ v[:, None, :, None])[..., 0]

            immediate = column_efe(A, B, log_c[i : i + chunk], ambiguity=ambiguity)
            if novelty > 0:
                immediate = immediate - novelty * self._novelty(run, A, B)
            G[part] = backward_recursion(expected_next, immediate, T, gamma)

    def _novelty(self, run, A: np.ndarray | None, B: np.ndarray) -> np.ndarray:
        """The novelty of every column of the runs ``run`` (``A``, ``B`` their means): ``[R, U, S]`` (``R`` runs)."""
        W_a = W_b = None
        if self.a_total is not None:
            a_total = self.a_total if self.a_total.ndim == 1 else self.a_total[run]
            W_a = novelty_weights(A, a_total[..., None, :])
        if self.b_total is not None:
            W_b = novelty_weights(B, self.b_total[run][..., None, :, :])
        return column_novelty(A, W_a, B, W_b)


def _as_slice(rows: np.ndarray) -> np.ndarray | slice:
    """``rows`` as a slice when they are consecutive, else as they are."""
    if rows.size and rows[-1] - rows[0] == rows.size - 1 and np.all(np.diff(rows) == 1):
        return slice(int(rows[0]), int(rows[-1]) + 1)
    return rows


def backward_recursion(
    expected_next: Callable[[np.ndarray], np.ndarray], immediate: np.ndarray, T: int, gamma: float
) -> np.ndarray:
    """eq. 32: ``G[T-1] = immediate``; ``G[k] = immediate + expected_next(V_{k+1})`` with
    ``V_{k+1}[s] = sum_u softmax(-gamma G[k+1, :, s])[u] G[k+1, u, s]``.

    Args:
        expected_next: ``v [..., S] -> sum_s' B[s', s, u] v[s']`` ``[..., U, S]``.
        immediate: ``[..., U, S]`` risk plus ambiguity of every column.
    Returns:
        ``G [..., T, U, S]``.
    """
    G = np.empty(immediate.shape[:-2] + (T,) + immediate.shape[-2:])
    G[..., T - 1, :, :] = immediate
    for k in range(T - 2, -1, -1):
        G[..., k, :, :] = immediate + expected_next(_expected_value(G[..., k + 1, :, :], gamma))
    return G


def _expected_value(g: np.ndarray, gamma: float) -> np.ndarray:
    """``sum_u softmax(-gamma g)[u] g[u]`` over the action axis of ``g [..., U, S]``: ``[..., S]``."""
    w = np.exp(-gamma * (g - g.min(axis=-2, keepdims=True)))
    return np.sum(w * g, axis=-2) / np.sum(w, axis=-2)


def efe_at_belief(G: np.ndarray, qs: np.ndarray, step: int | np.ndarray) -> np.ndarray:
    """Expected free energy of each action under a belief: ``sum_s qs[s] G[k, u, s]`` (eq. 34).

    Args:
        G: ``[..., T, U, S]`` from :func:`dp_efe`.
        qs: ``[..., S]`` belief over states (a distribution).
        step: decision index ``k`` in ``0..T-1`` (an int, or ``[...]`` ints, one per batch row).
    Returns:
        ``[..., U]``.
    """
    G = checks.real_array("G", G, ndim=3)
    T, S = G.shape[-3], G.shape[-1]
    qs = checks.distribution("qs", qs, ndim=1)
    if qs.shape[-1] != S:
        raise ModelError("qs", f"has {qs.shape[-1]} states but G has {S}")
    if isinstance(step, np.ndarray) and step.ndim > 0:
        if not np.issubdtype(step.dtype, np.integer) or step.min() < 0 or step.max() >= T:
            raise ConfigError("step", f"expected decision indices in 0..{T - 1}")
        g_k = np.take_along_axis(G, step[..., None, None, None], axis=-3)[..., 0, :, :]
    else:
        g_k = G[..., checks.whole_number("step", step, high=T - 1), :, :]
    return np.einsum("...us,...s->...u", g_k, qs)
