"""The forward planners' transitions (TransitionStep): every form (dense, sparse, a table with a flat
background) moves beliefs as the dense product does, and SI and CAIF on them give the dense path's numbers."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from dpefe import Dirichlet, GridWorldVectorEnv, build_agent, paper_task
from dpefe._src.planning.classical import enumerate_policies
from dpefe._src.planning.sophisticated import SearchSettings, search
from dpefe._src.planning.transitions import TransitionStep
from dpefe._src.tables import ColumnTable


def sparse_B(rng, S: int, U: int, per_column: int = 2) -> np.ndarray:
    """A random ``B [S, S, U]`` with ``per_column`` next states per column."""
    B = np.zeros((S, S, U))
    for s in range(S):
        for u in range(U):
            nxt = rng.choice(S, size=per_column, replace=False)
            B[nxt, s, u] = rng.dirichlet(np.ones(per_column))
    return B


def learned_table(rng, S: int, U: int) -> ColumnTable:
    """A Dirichlet table: a flat prior (1e-3 on every entry) plus counts on a few next states of each column."""
    counts = np.full((S, S, U), 1e-3) + sparse_B(rng, S, U, 3) * rng.integers(1, 20, size=(1, S, U))
    return Dirichlet.from_counts(counts[None], ndim=3, sparse=True).table


def by_loops(B: np.ndarray, beliefs: np.ndarray) -> np.ndarray:
    """``[M * U, S]``: row ``m * U + u`` is ``sum_s B[:, s, u] q_m[s]``, one entry at a time."""
    S, U = B.shape[1], B.shape[2]
    out = np.zeros((beliefs.shape[0] * U, S))
    for m, q in enumerate(beliefs):
        for u in range(U):
            for s in range(S):
                out[m * U + u] += B[:, s, u] * q[s]
    return out


@pytest.fixture
def rng():
    return np.random.default_rng(7)


def test_every_form_moves_beliefs_as_the_loops_do(rng):
    S, U = 25, 3
    beliefs = rng.dirichlet(np.ones(S), size=4)
    B = sparse_B(rng, S, U)
    table = learned_table(rng, S, U)
    dense_mean = table.mean()[0]
    forms = {
        "sparse from dense": (TransitionStep.dense(B), B),
        "dense": (TransitionStep.dense(rng.dirichlet(np.ones(S), size=(S, U)).transpose(2, 0, 1)), None),
        "learned table": (TransitionStep.table(table, 0), dense_mean),
    }
    forms["dense"] = (forms["dense"][0], forms["dense"][0].mean())
    assert isinstance(forms["dense"][0].residual, np.ndarray)
    assert sp.issparse(forms["sparse from dense"][0].residual) and sp.issparse(forms["learned table"][0].residual)
    assert forms["learned table"][0].flat is not None  # the flat prior is the background, not S * S entries
    for name, (step, mean) in forms.items():
        np.testing.assert_allclose(step.advance(beliefs), by_loops(mean, beliefs), rtol=0, atol=1e-14, err_msg=name)
        np.testing.assert_allclose(step.mean(), mean, rtol=0, atol=1e-15, err_msg=name)


def test_a_dense_B_moves_beliefs_by_the_same_product_as_before(rng):
    S, U = 20, 4
    B = rng.dirichlet(np.ones(S), size=(S, U)).transpose(2, 0, 1)
    beliefs = rng.dirichlet(np.ones(S), size=5)
    before = (beliefs @ np.ascontiguousarray(B.transpose(1, 2, 0).reshape(S, U * S))).reshape(-1, S)
    np.testing.assert_array_equal(TransitionStep.dense(B).advance(beliefs), before)


@pytest.mark.parametrize("observed", ["A = I", "noisy A"])
@pytest.mark.parametrize("prune", [True, False])
def test_si_and_caif_on_a_learned_table_give_the_dense_paths_numbers(rng, observed, prune):
    S, U, T = 18, 3, 3
    table = learned_table(rng, S, U)
    B = table.mean()[0]
    A = None if observed == "A = I" else rng.dirichlet(np.ones(S) * 0.3, size=S).T
    O = S
    log_c = np.log(rng.dirichlet(np.ones(O)))
    qs = rng.dirichlet(np.ones(S))
    settings = SearchSettings(gamma=2.0, prune=prune, memory_limit=2**30)
    dense = search(A, B, log_c, qs, T, settings)
    sparse = search(A, TransitionStep.table(table, 0), log_c, qs, T, settings)
    np.testing.assert_allclose(sparse.G_root, dense.G_root, rtol=0, atol=1e-9)
    assert sparse.nodes_per_depth == dense.nodes_per_depth
    caif_dense = enumerate_policies(A, B, log_c, qs, T, ambiguity=True)
    caif_sparse = enumerate_policies(A, TransitionStep.table(table, 0), log_c, qs, T, ambiguity=True)
    np.testing.assert_allclose(caif_sparse.G, caif_dense.G, rtol=0, atol=1e-9)


def test_the_identity_likelihood_is_read_without_its_matrix(rng):
    """A = I (None) gives the numbers of the explicit identity matrix, whose logarithm is never formed."""
    S, U = 15, 4
    B = sparse_B(rng, S, U, 3)
    log_c, qs = np.log(rng.dirichlet(np.ones(S))), rng.dirichlet(np.ones(S))
    settings = SearchSettings(prune=False, memory_limit=2**30)
    implicit = search(None, B, log_c, qs, 3, settings).G_root
    explicit = search(np.eye(S), B, log_c, qs, 3, settings).G_root
    np.testing.assert_allclose(implicit, explicit, rtol=0, atol=1e-12)


@pytest.mark.parametrize("agent", ["si", "caif"])
@pytest.mark.parametrize("model", ["true", "learned"])
def test_the_forward_agents_act_alike_on_the_sparse_and_the_dense_engine(agent, model):
    """Given the same steps, the two engines' action distributions agree to 1e-9 at every decision. (SI without
    pruning: a threshold is a step function, and beliefs equal to 3e-16 flipped one action's pruning.)"""
    task = paper_task("maze-11x11", stochastic=True)
    seeds = [0, 1, 2]
    options = {"horizon": 2, **({"model": "learned"} if model == "learned" else {})}
    options |= {"prune": False} if agent == "si" else {}
    sparse = build_agent(agent, task, seeds, engine="sparse", **options)
    dense = build_agent(agent, task, seeds, engine="dense", **options)
    env = GridWorldVectorEnv(task, len(seeds))
    obs, _ = env.reset(seed=seeds)
    sparse.reset(obs)
    dense.reset(obs)
    rows = np.arange(len(seeds))
    for _ in range(25):
        np.testing.assert_allclose(
            sparse._action_probabilities(rows), dense._action_probabilities(rows), rtol=0, atol=1e-9
        )
        actions = sparse.act()
        obs, rewards, term, trunc, _ = env.step(actions)
        for a in (sparse, dense):
            a.observe(actions, obs, rewards, term, trunc)
