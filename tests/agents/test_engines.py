"""The sparse engine (column tables, compiled kernels) against the dense engine (numpy on dense arrays): the same
beliefs, counts, means and action distributions to 1e-9, step by step, on random models and on the mazes.

With ``belief_tolerance=0`` both engines compute exactly (the sparse one keeps a belief's background); with the
default tolerance both set the same belief entries to 0. Every number agrees to 1e-9, action distributions to 1e-9
of the scale of ``alpha log C`` (AIF's ``log C = c`` reaches e^10, where a mean that moved by 1e-13, a rounding
difference, moves ``G`` by 1e-9)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from dpefe import (
    AIFT1Agent,
    Dirichlet,
    DPEFEAgent,
    FullyObserved,
    GenerativeModel,
    GridWorldVectorEnv,
    paper_task,
)

from .conftest import spy

TOL = 1e-9


def random_likelihood(rng, S, spread):
    """A known ``A [S, S]``: each state seen as itself with 1 - spread, else as one of two other states."""
    A = np.eye(S) * (1 - spread)
    for s in range(S):
        others = rng.choice(np.delete(np.arange(S), s), size=2, replace=False)
        A[others, s] += spread / 2
    return A


def random_world(rng, S, U):
    """A true sparse ``B``: every (s, u) leads to one of up to three states."""
    B = np.zeros((S, S, U))
    for s in range(S):
        for u in range(U):
            nxt = rng.choice(S, size=3, replace=False)
            B[nxt, s, u] = rng.dirichlet(np.ones(3))
    return B


def drive(agents, B_true, A_true, steps, rng, *, goal=None, check):
    """Step every agent (one run each, same seed) on the same trajectory of a small POMDP and call ``check``."""
    S = B_true.shape[0]
    s = int(rng.integers(S))
    o = int(rng.choice(S, p=A_true[:, s]))
    for a in agents:
        a.reset(np.array([o]))
    for t in range(steps):
        actions = [a.act() for a in agents]
        check(agents, t)
        u = int(actions[0][0])
        assert all(int(x[0]) == u for x in actions), f"actions differ at step {t}"
        s = int(rng.choice(S, p=B_true[:, s, u]))
        o = int(rng.choice(S, p=A_true[:, s]))
        done = goal is not None and s == goal
        for a in agents:
            a.observe([u], [o], [10.0 if done else -0.01], [done], [False])
        if done:
            s = int(rng.integers(S))
            o = int(rng.choice(S, p=A_true[:, s]))
            for a in agents:
                a.end_episode()
                a.reset(np.array([o]))


def compare(agents, t):
    sparse, dense = agents
    np.testing.assert_allclose(sparse.qs, dense.qs, rtol=0, atol=TOL, err_msg=f"beliefs, step {t}")
    scale = 1.0
    if sparse.config.belief_tolerance > 0:
        log_c = dense.log_preferences(np.arange(dense.num_runs))
        scale += sparse.config.alpha * float(np.abs(log_c).max())
    np.testing.assert_allclose(sparse.last_p, dense.last_p, rtol=0, atol=TOL * scale, err_msg=f"actions, step {t}")
    if sparse.b is not None:
        np.testing.assert_allclose(sparse.b, dense.b, rtol=TOL, atol=TOL, err_msg=f"counts, step {t}")
        np.testing.assert_allclose(sparse.B, dense.B, rtol=0, atol=TOL, err_msg=f"means, step {t}")


def pair(cls, model, **options):
    return [spy(cls)(model, seeds=[7], engine=engine, **options) for engine in ("sparse", "dense")]


@pytest.mark.parametrize("cls", [DPEFEAgent, AIFT1Agent], ids=["dpefe", "aif-t1"])
@pytest.mark.parametrize("spread", [0.0, 0.3], ids=["fully-observed", "noisy-A"])
@pytest.mark.parametrize("refresh", ["step", "episode"])
@pytest.mark.parametrize("tol", [0.0, 1e-12], ids=["exact", "tolerance"])
def test_learning_B_from_a_flat_prior_on_a_random_pomdp(cls, spread, refresh, tol):
    rng = np.random.default_rng(1)
    S, U = 12, 3
    A = random_likelihood(rng, S, spread)
    B_true = random_world(rng, S, U)
    A_model = FullyObserved(S) if spread == 0 else sp.csr_array(A)
    C = None if cls is AIFT1Agent else np.eye(S)[3] * 0.9 + 0.1 / S
    model = GenerativeModel.create(A_model, Dirichlet.flat((S, S, U), 1e-3), C)
    options = {"horizon": 6, "replan": "receding"} if cls is DPEFEAgent else {}
    agents = pair(cls, model, refresh=refresh, alpha=2.0, belief_tolerance=tol, **options)
    drive(agents, B_true, A, 150, np.random.default_rng(2), goal=3, check=compare)


@pytest.mark.parametrize("cls", [DPEFEAgent, AIFT1Agent], ids=["dpefe", "aif-t1"])
@pytest.mark.parametrize("tol", [0.0, 1e-12], ids=["exact", "tolerance"])
def test_a_known_sparse_B_and_a_learned_D(cls, tol):
    rng = np.random.default_rng(3)
    S, U = 10, 2
    B_true = random_world(rng, S, U)
    A = random_likelihood(rng, S, 0.2)
    D = Dirichlet.from_counts(np.full(S, 0.5), ndim=1)
    C = None if cls is AIFT1Agent else np.eye(S)[0] * 0.5 + 0.5 / S
    slices = [sp.csr_array(B_true[:, :, u]) for u in range(U)]
    model = GenerativeModel.create(sp.csr_array(A), slices, C, D)
    options = {"horizon": 4} if cls is DPEFEAgent else {}
    agents = pair(cls, model, belief_tolerance=tol, **options)
    drive(agents, B_true, A, 120, np.random.default_rng(4), goal=0, check=compare)
    np.testing.assert_allclose(agents[0].d, agents[1].d, rtol=1e-12)


@pytest.mark.parametrize("variant", ["deterministic", "stochastic"])
@pytest.mark.parametrize("name", ["dpefe", "aif-t1"])
@pytest.mark.parametrize("tol", [0.0, 1e-12], ids=["exact", "tolerance"])
def test_the_paper_agents_on_the_11x11_maze(variant, name, tol):
    """Every step of two runs of the paper preset on the maze, with the same seeds, in both engines."""
    from dpefe import build_agent

    task = paper_task("maze-11x11", stochastic=variant == "stochastic", max_steps=150)
    cls = spy(type(build_agent(name, task, [0])))
    model = build_agent(name, task, [0]).prior
    options = {"horizon": 40} if name == "dpefe" else {}
    options["belief_tolerance"] = tol
    agents = [cls(model, seeds=[11, 12], engine=engine, **options) for engine in ("sparse", "dense")]
    envs = [GridWorldVectorEnv(task, 2) for _ in agents]
    obs = [env.reset(seed=[5, 6])[0] for env in envs]
    for agent, o in zip(agents, obs, strict=True):
        agent.reset(o)
    for t in range(400):
        actions = [agent.act() for agent in agents]
        np.testing.assert_array_equal(actions[0], actions[1], err_msg=f"step {t}")
        compare(agents, t)
        for agent, env in zip(agents, envs, strict=True):
            o, r, term, trunc, _ = env.step(actions[0])
            agent.observe(actions[0], o, r, term, trunc)
            ended = term | trunc
            if ended.any():
                rows = np.flatnonzero(ended)
                agent.end_episode(rows)
                o, _ = env.reset(options={"reset_mask": ended})
                agent.reset(o[rows], rows)


def test_the_sparse_engine_holds_no_dense_model():
    task = paper_task("maze-31x31", stochastic=True)
    from dpefe import build_agent

    agent = build_agent("dpefe", task, list(range(10)))
    S, U = task.num_states, task.num_actions
    dense_bytes = 10 * S * S * U * 8
    assert agent.engine.nbytes < dense_bytes / 20
