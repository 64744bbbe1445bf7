"""Column tables (a background per column plus sparse slots) against the dense matrices they stand for, and DPEFE
planned from them against dense products: shared and per-run tables, Dirichlet states, large sparse grids."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from dpefe import Dirichlet, FullyObserved, GridTask, Maze, dp_efe, efe_at_belief
from dpefe._src.planning.dp import TablePlanner
from dpefe._src.planning.inputs import shared_likelihood
from dpefe._src.tables import ColumnTable


def random_counts(rng, S, U, R=None, share=0.2):
    shape = (S, S, U) if R is None else (R, S, S, U)
    return np.where(rng.random(shape) < share, rng.random(shape) * 5, 0.0) + 1e-3


def test_a_table_from_dense_matrices_gives_them_back():
    rng = np.random.default_rng(0)
    M = random_counts(rng, 7, 3, R=2)
    M /= M.sum(axis=1, keepdims=True)
    t = ColumnTable.from_dense(M, background=True)
    np.testing.assert_allclose(t.mean(), M, rtol=1e-14)
    assert t.runs == 2 and t.cols == (7, 3) and np.all(t.base > 0)
    plain = ColumnTable.from_dense(M, background=False)
    np.testing.assert_allclose(plain.mean(), M, rtol=1e-14)
    assert np.all(plain.base == 0) and plain.width == 7


def test_a_table_from_dense_matrices_is_the_same_converted_run_by_run(monkeypatch):
    from dpefe._src import tables

    rng = np.random.default_rng(4)
    M = random_counts(rng, 6, 2, R=5)
    M[3, :, 4, 1] = rng.random(6) + 1.0  # the widest column is in a later chunk
    whole = ColumnTable.from_dense(M, background=True)
    monkeypatch.setattr(tables, "_CHUNK_ENTRIES", 6 * 6 * 2 * 2)  # two runs at a time
    chunked = ColumnTable.from_dense(M, background=True)
    assert whole.width == chunked.width == 5
    for name in ("base", "total", "fill", "idx", "val"):
        np.testing.assert_array_equal(getattr(chunked, name), getattr(whole, name))


def test_a_table_from_sparse_slices_holds_only_their_nonzeros():
    rng = np.random.default_rng(1)
    S, U = 9, 2
    B = np.where(rng.random((S, S, U)) < 0.3, rng.random((S, S, U)), 0.0)
    B[0] += 1e-9
    B /= B.sum(axis=0)
    t = ColumnTable.from_slices([sp.csr_array(B[:, :, u]) for u in range(U)])
    assert t.nnz == np.count_nonzero(B) and t.runs == 1
    np.testing.assert_allclose(t.mean()[0], B, rtol=1e-15)


def test_growing_selecting_and_assigning_keep_every_matrix():
    rng = np.random.default_rng(2)
    d = Dirichlet.from_counts(random_counts(rng, 6, 2, R=3), ndim=3, sparse=True)
    t = d.table
    before = t.counts()
    t.grow(t.width + 5)
    np.testing.assert_allclose(t.counts(), before, rtol=1e-15)
    part = t.select(np.array([2, 0]))
    np.testing.assert_allclose(part.counts(), before[[2, 0]], rtol=1e-15)
    other = ColumnTable.flat(6, (6, 2), 2, 0.5)
    t.assign(np.array([0, 1]), other)
    np.testing.assert_allclose(t.counts()[:2], 0.5)
    np.testing.assert_allclose(t.counts()[2], before[2], rtol=1e-15)


@pytest.mark.parametrize("likelihood", ["identity", "sparse", "dense"])
@pytest.mark.parametrize("ambiguity", [True, False])
def test_planning_a_dirichlet_table_equals_dense_products_of_its_mean(likelihood, ambiguity):
    rng = np.random.default_rng(3)
    S, U, R = 11, 3, 4
    counts = random_counts(rng, S, U, R=R)
    d = Dirichlet.from_counts(counts, ndim=3, sparse=True)
    A = np.where(rng.random((S, S)) < 0.3, rng.random((S, S)), 0.0) + np.eye(S)
    A /= A.sum(axis=0)
    A_in = {"identity": FullyObserved(S), "sparse": sp.csr_array(A), "dense": A}[likelihood]
    A_dense = np.eye(S) if likelihood == "identity" else A
    C = rng.dirichlet(np.ones(S), size=R)
    G = dp_efe(A_in, d, C, 6, ambiguity=ambiguity)
    want = dp_efe(
        A_dense, counts / counts.sum(axis=1, keepdims=True), C, 6, ambiguity=ambiguity, exploit_structure=False
    )
    np.testing.assert_allclose(G, want, rtol=1e-12, atol=1e-12)


def test_a_planner_writes_only_the_rows_it_plans_and_reads_each_runs_own_table():
    rng = np.random.default_rng(4)
    S, U, R, T = 8, 2, 5, 4
    counts = random_counts(rng, S, U, R=R)
    table = Dirichlet.from_counts(counts, ndim=3, sparse=True).table
    planner = TablePlanner(table, shared_likelihood(FullyObserved(S), S))
    log_c = np.log(rng.dirichlet(np.ones(S), size=R))
    G = np.full((R, T, U, S), np.nan)
    rows = np.array([3, 1])
    planner.plan(rows, log_c[rows], T, 1.0, True, G)
    assert np.all(np.isnan(G[[0, 2, 4]]))
    for n in rows:
        want = dp_efe(np.eye(S), counts[n] / counts[n].sum(axis=0), None, T, log_C=log_c[n], exploit_structure=False)
        np.testing.assert_allclose(G[n], want, rtol=1e-12, atol=1e-12)


def test_a_batch_of_runs_with_and_without_sparse_residuals_is_planned_as_each_alone():
    rng = np.random.default_rng(5)
    S, U = 70, 2
    sparse_B = random_counts(rng, S, U, share=0.05)
    dense_B = rng.random((S, S, U)) + 0.1
    B = np.stack([sparse_B, dense_B, sparse_B * 2 + 1e-3])
    B /= B.sum(axis=1, keepdims=True)
    C = rng.dirichlet(np.ones(S))
    G = dp_efe(np.eye(S), B, C, 5)
    for n in range(3):
        np.testing.assert_array_equal(G[n], dp_efe(np.eye(S), B[n], C, 5))


def test_a_large_open_grid_is_planned_from_sparse_slices_towards_its_goal():
    side, T = 151, 30
    grid = Maze(np.zeros((side, side), dtype=bool), name="open")
    center = grid.state_of(side // 2, side // 2)
    task = GridTask(grid, center, step_penalty=-1e-3, max_steps=10**6)
    S = task.num_states
    C = np.zeros(S)
    C[center] = 1.0
    G = dp_efe(FullyObserved(S), task.transition_slices(), C, T)
    assert G.shape == (T, 4, S) and np.all(np.isfinite(G))
    # From a cell within reach, the first decision's best action moves one step closer to the goal.
    rows, cols = grid.free_cells[:, 0], grid.free_cells[:, 1]
    distance = np.abs(rows - side // 2) + np.abs(cols - side // 2)
    deltas = np.array([[-1, 0], [1, 0], [0, 1], [0, -1]])
    rng = np.random.default_rng(6)
    for s in rng.choice(np.flatnonzero((distance > 0) & (distance < T)), size=200, replace=False):
        u = int(np.argmin(efe_at_belief(G, _point(S, s), 0)))
        r, c = grid.free_cells[s] + deltas[u]
        assert abs(r - side // 2) + abs(c - side // 2) == distance[s] - 1


def _point(S, s):
    q = np.zeros(S)
    q[s] = 1.0
    return q


def _fresh_plan(table, lik, rows, log_c, T, ambiguity, novelty):
    G = np.empty((table.runs, T, *table.cols[::-1]))
    TablePlanner(table, lik, dirichlet=True).plan(rows, log_c, T, 1.0, ambiguity, G, novelty=novelty)
    return G[rows]


def test_a_planner_with_a_memo_recomputes_exactly_the_columns_that_changed():
    rng = np.random.default_rng(11)
    S, U, R, T = 9, 3, 4, 5
    counts = random_counts(rng, S, U, R=R)
    table = Dirichlet.from_counts(counts, ndim=3, sparse=True).table
    A = 0.8 * np.eye(S) + 0.2 * np.roll(np.eye(S), 1, axis=0)  # a known, noisy likelihood
    lik = shared_likelihood(A, S)
    memo = TablePlanner(table, lik, dirichlet=True, memo=True)
    log_c = np.log(rng.dirichlet(np.ones(S), size=R))
    G = np.empty((R, T, U, S))

    def check(rows, ambiguity=True, novelty=0.0):
        memo.plan(rows, log_c[rows], T, 1.0, ambiguity, G, novelty=novelty)
        np.testing.assert_array_equal(G[rows], _fresh_plan(table, lik, rows, log_c[rows], T, ambiguity, novelty))
        if novelty == 0.0:  # against dense products
            for n in rows:
                want = dp_efe(A, table.mean()[n], None, T, log_C=log_c[n], exploit_structure=False, ambiguity=ambiguity)
                np.testing.assert_allclose(G[n], want, rtol=1e-12, atol=1e-12)

    everyone = np.arange(R)
    check(everyone)
    table.val[1, 2, 0, 0] += 0.5  # one count
    table.total[1, 2, 0] += 0.5
    check(everyone)
    s, u = np.argwhere(table.fill[2] >= 2)[0]  # counts moved between two slots: the same total
    table.val[2, s, u, 0] += table.val[2, s, u, 1] / 2
    table.val[2, s, u, 1] /= 2
    check(np.array([2, 0]))
    table.idx[2, s, u, [0, 1]] = table.idx[2, s, u, [1, 0]]  # and between two states
    check(np.array([2, 0]))
    table.base[3, 0, 2] += 0.25  # the background of a column
    table.total[3, 0, 2] += 0.25 * S
    check(everyone)
    f = table.fill[0, 5, 1]  # a new slot
    if f == table.width:
        table.grow(table.width + 1)
    table.idx[0, 5, 1, f] = next(i for i in range(S) if i not in table.idx[0, 5, 1, :f])
    table.val[0, 5, 1, f] = 2.0
    table.fill[0, 5, 1] += 1
    table.total[0, 5, 1] += 2.0
    check(everyone)
    table.grow(table.width + 3)  # the same columns, wider
    check(everyone)
    other = Dirichlet.from_counts(random_counts(rng, S, U, R=2), ndim=3, sparse=True).table
    table.assign(np.array([1, 3]), other)  # whole runs replaced
    check(everyone)
    log_c[2] = np.log(rng.dirichlet(np.ones(S)))  # a new preference
    check(everyone)
    check(everyone, ambiguity=False)
    check(everyone, novelty=0.5)
    check(everyone, novelty=0.5)
    check(np.array([0, 0]))  # the same row twice: planned without the memo
    assert memo.nbytes > 0


def test_a_planner_with_a_memo_takes_an_unchanged_column_from_it():
    rng = np.random.default_rng(12)
    S, U, T = 6, 2, 3
    table = Dirichlet.from_counts(random_counts(rng, S, U, R=1), ndim=3, sparse=True).table
    planner = TablePlanner(table, shared_likelihood(FullyObserved(S), S), dirichlet=True, memo=True)
    log_c = np.log(rng.dirichlet(np.ones(S)))[None]
    G = np.empty((1, T, U, S))
    rows = np.array([0])
    planner.plan(rows, log_c, T, 1.0, True, G)
    terms = planner._memo._arrays[-1]
    np.testing.assert_array_equal(terms[0], G[0, T - 1])
    terms[0, 1, 4] = 123.0  # column (s = 4, u = 1) as it stands: the memo is trusted
    terms[0, 0, 2] = 456.0
    table.val[0, 2, 0, 0] += 1.0  # column (s = 2, u = 0) changes: recomputed
    table.total[0, 2, 0] += 1.0
    planner.plan(rows, log_c, T, 1.0, True, G)
    assert G[0, T - 1, 1, 4] == 123.0
    assert G[0, T - 1, 0, 2] != 456.0
