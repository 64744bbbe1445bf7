"""Tabular Q-learning and Dyna-Q for a batch of runs (compiled); the rules are those of
:mod:`dpefe._src.agents.baselines`, one run after another, with the settings of a
:class:`~dpefe._src.kernels.records.QRule`."""

from __future__ import annotations

from numba import njit

__all__ = ["epsilon_greedy", "epsilon_greedy_one", "q_learn", "q_learn_one"]


@njit(cache=True)
def epsilon_greedy(Q, obs, rows, u, rule, out):  # pragma: no cover - compiled
    """``out[i]``: for run ``n = rows[i]``, :func:`epsilon_greedy_one` of ``Q[n, obs[n]]`` with ``u[i]``."""
    for i in range(rows.size):
        n = rows[i]
        out[i] = epsilon_greedy_one(Q[n, obs[n]], u[i, 0], u[i, 1], rule.epsilon, rule.random_ties)


@njit(cache=True, inline="always")
def epsilon_greedy_one(q, u0, u1, epsilon, random_ties):  # pragma: no cover - compiled
    """A uniformly random action when ``u0 < epsilon`` (the draw, rescaled to ``[0, 1)``, picks it), else the
    action of largest ``q [U]``, ties broken by ``u1`` (``random_ties``) or towards the lowest index."""
    U = q.shape[0]
    if u0 < epsilon:
        return min(int(u0 / max(epsilon, 1e-300) * U), U - 1)
    best = q[0]
    for a in range(1, U):
        best = max(best, q[a])
    if not random_ties:
        for a in range(U):
            if q[a] == best:
                return a
    count = 0
    for a in range(U):
        if q[a] == best:
            count += 1
    pick = min(int(u1 * count), count - 1)
    for a in range(U):
        if q[a] == best:
            if pick == 0:
                return a
            pick -= 1
    return U - 1


@njit(cache=True, inline="always")
def _update(Q, n, o, a, r, nxt, terminal, rule):  # pragma: no cover - compiled
    """``Q[n, o, a] += step_size * (r + discount * (1 - terminal) * max Q[n, nxt] - Q[n, o, a])``."""
    step_size, discount = rule.step_size, rule.discount
    future = 0.0
    if not terminal:
        future = Q[n, nxt, 0]
        for b in range(1, Q.shape[2]):
            future = max(future, Q[n, nxt, b])
    target = r + discount * future
    Q[n, o, a] += step_size * (target - Q[n, o, a])


@njit(cache=True)
def q_learn(Q, rows, steps, rule, model, draws):  # pragma: no cover - compiled
    """The Q-learning update of each run's transition ``steps = (obs, actions, rewards, next_obs, terminated)``
    ``[k]`` (terminal steps do not bootstrap unless ``rule.bootstrap``), then, for Dyna-Q (``model`` given,
    ``draws [k, n]``: ``n`` replays per run), the last-outcome model update and the ``n`` replays of pairs drawn
    uniformly from those tried so far.

    ``model = (next, reward, terminal, tried, num_tried)``: ``[N, O, U]`` tables (``next`` -1 when untried) and
    the pairs ``o * U + a`` in the order first tried; tables with no rows for Q-learning.
    """
    obs, actions, rewards, next_obs, terminated = steps
    for i in range(rows.size):
        q_learn_one(Q, rows[i], (obs[i], actions[i], rewards[i], next_obs[i], terminated[i]), rule, model, draws[i])


@njit(cache=True, inline="always")
def q_learn_one(Q, n, step, rule, model, draws):  # pragma: no cover - compiled
    """:func:`q_learn` of run ``n``'s transition ``step = (o, a, r, nxt, terminated)``, replays drawn by
    ``draws [n]``."""
    o, a, r, nxt, terminated = step
    bootstrap = rule.bootstrap
    U = Q.shape[2]
    m_next, m_reward, m_terminal, tried, num_tried = model
    _update(Q, n, o, a, r, nxt, terminated and not bootstrap, rule)
    if m_next.shape[0] == 0:  # Q-learning: no model
        return
    if m_next[n, o, a] < 0:
        tried[n, num_tried[n]] = o * U + a
        num_tried[n] += 1
    m_next[n, o, a] = nxt
    m_reward[n, o, a] = r
    m_terminal[n, o, a] = terminated
    for j in range(draws.shape[0]):
        pick = min(int(draws[j] * num_tried[n]), num_tried[n] - 1)
        pair = tried[n, pick]
        po, pa = pair // U, pair % U
        end = m_terminal[n, po, pa] and not bootstrap
        _update(Q, n, po, pa, m_reward[n, po, pa], m_next[n, po, pa], end, rule)
