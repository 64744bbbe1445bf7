"""Tabular Q-learning and Dyna-Q for a batch of runs (compiled); the rules are those of
:mod:`dpefe._src.agents.baselines`, one run after another."""

from __future__ import annotations

from numba import njit

__all__ = ["epsilon_greedy", "q_learn"]


@njit(cache=True)
def epsilon_greedy(Q, obs, rows, u, epsilon, random_ties, out):  # pragma: no cover - compiled
    """``out[i]``: for run ``n = rows[i]``, a uniformly random action when ``u[i, 0] < epsilon`` (the draw,
    rescaled to ``[0, 1)``, picks it), else the action of largest ``Q[n, obs[n]]``, ties broken by ``u[i, 1]``
    (``random_ties``) or towards the lowest index."""
    U = Q.shape[2]
    for i in range(rows.size):
        n = rows[i]
        q = Q[n, obs[n]]
        if u[i, 0] < epsilon:
            out[i] = min(int(u[i, 0] / max(epsilon, 1e-300) * U), U - 1)
            continue
        best = q[0]
        for a in range(1, U):
            best = max(best, q[a])
        if not random_ties:
            for a in range(U):
                if q[a] == best:
                    out[i] = a
                    break
            continue
        count = 0
        for a in range(U):
            if q[a] == best:
                count += 1
        pick = min(int(u[i, 1] * count), count - 1)
        for a in range(U):
            if q[a] == best:
                if pick == 0:
                    out[i] = a
                    break
                pick -= 1


@njit(cache=True, inline="always")
def _update(Q, n, o, a, r, nxt, terminal, step_size, discount):  # pragma: no cover - compiled
    """``Q[n, o, a] += step_size * (r + discount * (1 - terminal) * max Q[n, nxt] - Q[n, o, a])``."""
    future = 0.0
    if not terminal:
        future = Q[n, nxt, 0]
        for b in range(1, Q.shape[2]):
            future = max(future, Q[n, nxt, b])
    target = r + discount * future
    Q[n, o, a] += step_size * (target - Q[n, o, a])


@njit(cache=True)
def q_learn(Q, rows, obs, actions, rewards, next_obs, terminated, bootstrap, step_size, discount, model, draws):  # noqa: E501  # pragma: no cover
    """The Q-learning update of each run's transition (terminal steps do not bootstrap unless ``bootstrap``), then,
    for Dyna-Q (``model`` given, ``draws [k, n]``: ``n`` replays per run), the last-outcome model update and
    the ``n`` replays of pairs drawn uniformly from those tried so far.

    ``model = (next, reward, terminal, tried, num_tried)``: ``[N, O, U]`` tables (``next`` -1 when untried) and
    the pairs ``o * U + a`` in the order first tried; tables with no rows for Q-learning.
    """
    U = Q.shape[2]
    m_next, m_reward, m_terminal, tried, num_tried = model
    for i in range(rows.size):
        n, o, a = rows[i], obs[i], actions[i]
        _update(Q, n, o, a, rewards[i], next_obs[i], terminated[i] and not bootstrap, step_size, discount)
        if m_next.shape[0] == 0:  # Q-learning: no model
            continue
        if m_next[n, o, a] < 0:
            tried[n, num_tried[n]] = o * U + a
            num_tried[n] += 1
        m_next[n, o, a] = next_obs[i]
        m_reward[n, o, a] = rewards[i]
        m_terminal[n, o, a] = terminated[i]
        for j in range(draws.shape[1]):
            pick = min(int(draws[i, j] * num_tried[n]), num_tried[n] - 1)
            pair = tried[n, pick]
            po, pa = pair // U, pair % U
            end = m_terminal[n, po, pa] and not bootstrap
            _update(Q, n, po, pa, m_reward[n, po, pa], m_next[n, po, pa], end, step_size, discount)
