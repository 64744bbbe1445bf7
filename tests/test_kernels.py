"""The compiled kernels against the numpy rules they transcribe, bit for bit where the arithmetic is the same:
inverse-CDF sampling, the grid world's step, and the tabular Q-learning and Dyna-Q updates; to 1e-12 where it is
not: the digamma function and the novelty of Dirichlet columns stored as a background plus slots."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.special import digamma as scipy_digamma

from dpefe import DynaQAgent, QLearningAgent, paper_task
from dpefe._src.efe import novelty_weights
from dpefe._src.envs.rules import outcome_tables, step_cells
from dpefe._src.kernels.grid import step_copies
from dpefe._src.kernels.novelty import column_novelty, digamma
from dpefe._src.kernels.records import CopyState
from dpefe._src.kernels.streams import sample_rows
from dpefe._src.kernels.vexp import EXP_NEG_LIMIT, exp_neg
from dpefe._src.seeds import sample_categorical
from dpefe._src.tables import ColumnTable


def test_compiled_sampling_is_numpys_inverse_cdf():
    rng = np.random.default_rng(0)
    p = rng.random((5000, 7)) * (rng.random((5000, 7)) < 0.6)
    p[:, 3] += 1e-3
    u = rng.random(5000)
    u[:10] = 0.0
    out = np.empty(5000, dtype=np.intp)
    sample_rows(p, u, out)
    np.testing.assert_array_equal(out, sample_categorical(p, u))


@pytest.mark.parametrize(
    "variant", [{}, {"stochastic": True}, {"stochastic": True, "noise": "reference"}], ids=["det", "paper", "ref"]
)
def test_the_compiled_grid_step_is_the_numpy_rule(variant):
    task = paper_task("maze-21x21", **variant)
    t = outcome_tables(task)
    rng = np.random.default_rng(1)
    N = 2000
    pos = rng.integers(task.num_states, size=N)
    actions = rng.integers(4, size=N)
    goals = rng.integers(task.num_states, size=N)
    goals[:200] = pos[:200]  # some copies start on their goal's neighbourhood: termination is exercised
    u = rng.random((N, 2))
    want = step_cells(task, pos, actions, u[:, 0], u[:, 1], goals)
    position, observation, terminated = pos.copy(), np.zeros(N, dtype=np.int64), np.zeros(N, dtype=bool)
    tables = tuple(np.ascontiguousarray(x) for x in (t.move_p, t.move_s, t.obs_p, t.obs_s))
    state = CopyState(position, observation, goals, terminated, np.zeros(N, dtype=bool), np.zeros(N, dtype=np.int64))
    step_copies(tables, bool(t.terminate_on_observation), np.arange(N), actions, u, state)
    np.testing.assert_array_equal(position, want[0])
    np.testing.assert_array_equal(observation, want[1])
    np.testing.assert_array_equal(terminated, want[2])
    assert terminated.any()


def numpy_q_step(Q, obs, actions, rewards, next_obs, terminal, step_size, discount):
    """The Q-learning update of every row at once, as numpy writes it."""
    rows = np.arange(Q.shape[0])
    target = rewards + discount * np.where(terminal, 0.0, Q[rows, next_obs].max(axis=-1))
    Q[rows, obs, actions] += step_size * (target - Q[rows, obs, actions])


def numpy_greedy(Q, obs, u, epsilon, random_ties):
    rows = np.arange(Q.shape[0])
    q = Q[rows, obs]
    if random_ties:
        best = q == q.max(axis=-1, keepdims=True)
        count = best.sum(axis=-1)
        pick = np.minimum((u[:, 1] * count).astype(np.intp), count - 1)
        greedy = np.argmax(np.cumsum(best, axis=-1) > pick[:, None], axis=-1)
    else:
        greedy = np.argmax(q, axis=-1)
    explore = u[:, 0] < epsilon
    scaled = np.where(explore, u[:, 0] / max(epsilon, 1e-300), 0.0)
    random_action = np.minimum((scaled * Q.shape[2]).astype(np.intp), Q.shape[2] - 1)
    return np.where(explore, random_action, greedy)


@pytest.mark.parametrize("tie_break", ["random", "first"])
@pytest.mark.parametrize("bootstrap", [False, True])
def test_compiled_q_learning_is_the_numpy_update(tie_break, bootstrap):
    rng = np.random.default_rng(2)
    N, O, U = 50, 6, 4
    agent = QLearningAgent(O, U, seeds=list(range(N)), epsilon=0.3, tie_break=tie_break, terminal_bootstrap=bootstrap)
    agent.Q[:] = rng.integers(0, 3, size=(N, O, U)).astype(float)  # ties on purpose
    Q = agent.Q.copy()
    obs = rng.integers(O, size=N)
    agent.reset(obs)
    for _ in range(30):
        u = agent.random._buffer[np.arange(N)[:, None], agent.random._next[:, None] + np.arange(2)].copy()
        actions = agent.act()
        np.testing.assert_array_equal(actions, numpy_greedy(Q, obs, u, 0.3, tie_break == "random"))
        nxt = rng.integers(O, size=N)
        rewards = rng.normal(size=N)
        term = rng.random(N) < 0.2
        agent.observe(actions, nxt, rewards, term, np.zeros(N, dtype=bool))
        numpy_q_step(Q, obs, actions, rewards, nxt, term & (not bootstrap), 0.5, 1.0)
        np.testing.assert_array_equal(agent.Q, Q)
        obs = nxt


def test_compiled_dyna_q_replays_are_the_numpy_loop():
    rng = np.random.default_rng(3)
    N, O, U, n = 20, 5, 3, 4
    agent = DynaQAgent(O, U, seeds=list(range(N)), planning_steps=n, epsilon=1.0)
    Q = agent.Q.copy()
    model_next = np.full((N, O, U), -1)
    model_reward = np.zeros((N, O, U))
    model_term = np.zeros((N, O, U), dtype=bool)
    tried = [[] for _ in range(N)]
    obs = rng.integers(O, size=N)
    agent.reset(obs)
    rows = np.arange(N)
    for _ in range(40):
        actions = agent.act()
        nxt, rewards, term = rng.integers(O, size=N), rng.normal(size=N), rng.random(N) < 0.1
        draws = agent.random._buffer[rows[:, None], agent.random._next[:, None] + np.arange(n)].copy()
        agent.observe(actions, nxt, rewards, term, np.zeros(N, dtype=bool))
        numpy_q_step(Q, obs, actions, rewards, nxt, term, 0.5, 1.0)
        for i in range(N):
            if model_next[i, obs[i], actions[i]] < 0:
                tried[i].append(obs[i] * U + actions[i])
        model_next[rows, obs, actions], model_reward[rows, obs, actions], model_term[rows, obs, actions] = (
            nxt,
            rewards,
            term,
        )
        for j in range(n):
            k = np.array([len(t) for t in tried])
            pair = np.array([tried[i][min(int(draws[i, j] * k[i]), k[i] - 1)] for i in range(N)])
            o, a = pair // U, pair % U
            numpy_q_step(Q, o, a, model_reward[rows, o, a], model_next[rows, o, a], model_term[rows, o, a], 0.5, 1.0)
        np.testing.assert_allclose(agent.Q, Q, rtol=0, atol=0)
        obs = nxt


def test_compiled_digamma_is_scipys():
    x = np.concatenate([np.logspace(-16, 12, 400), np.linspace(0.5, 30.0, 300), [1.0, 2.0, 9.999, 10.0, 10.001]])
    got = np.array([digamma(v) for v in x])
    want = scipy_digamma(x)
    np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-13)


@pytest.mark.parametrize("base", [0.0, 1e-8, 0.7])
def test_compiled_column_novelty_is_the_dense_sum_of_weights(base):
    """A table of counts (a background ``base`` plus slots) and the same counts dense: ``sum_i m_i W_i`` per
    column agrees to 1e-12."""
    rng = np.random.default_rng(5)
    n, S, U = 9, 6, 3
    counts = np.full((1, n, S, U), base)
    extra = rng.random((1, n, S, U)) * 5 * (rng.random((1, n, S, U)) < 0.4)
    extra[0, rng.integers(n, size=(S, U)), np.arange(S)[:, None], np.arange(U)] += 1.0  # no empty column
    counts += extra
    table = ColumnTable.from_dense(counts, background=True)
    table.total = table.base * n + table.val.sum(axis=-1)
    total = counts.sum(axis=1, keepdims=True)
    want = np.sum(counts / total * novelty_weights(counts / total, total), axis=1)[0]  # [S, U]
    got = np.array(
        [
            [column_novelty(table.base[0, s, u], table.total[0, s, u], table.fill[0, s, u], table.val[0, s, u], n)
             for u in range(U)]
            for s in range(S)
        ]
    )  # fmt: skip
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
    assert want.min() > 0


def test_the_vectorised_exp_is_libms_to_one_unit_in_the_last_place():
    rng = np.random.default_rng(7)
    d = np.concatenate([rng.random(20_000) * EXP_NEG_LIMIT, rng.random(5_000) * 1e-3, rng.random(5_000) * 40])
    d = np.concatenate([d, [0.0, -0.0, 5e-324, 1e-300, np.log(2.0), 0.5 * np.log(2.0), 707.999]])
    out, bits = np.empty_like(d), np.empty(d.size, dtype=np.int64)
    exp_neg(d, out, bits)
    want = np.array([math.exp(-x) for x in d])
    assert np.all(np.abs(out - want) <= np.spacing(want))
    assert out[-7] == 1.0 and out[-6] == 1.0  # exp(0) exactly: a tie weighs 1
    beyond = np.array([EXP_NEG_LIMIT, 745.0, 1e6, np.inf, np.nan, -1.0])
    out = np.full(beyond.size, np.nan)
    exp_neg(beyond, out, np.empty(beyond.size, dtype=np.int64))
    assert np.all(out == 0.0)
