"""One step of N copies of a grid-world task (compiled); the rules are :func:`dpefe._src.envs.rules.step_cells`."""

from __future__ import annotations

from numba import njit

from .streams import sample_row

__all__ = ["step_copies", "move_copy"]


@njit(cache=True)
def step_copies(tables, on_observation, rows, actions, u, copies):  # pragma: no cover - compiled
    """Move copies ``rows`` with ``actions[rows]`` and the uniforms ``u [k, 2]`` (move, observation), in place.

    ``tables = (move_p, move_s, obs_p, obs_s)`` ``[S, U, K]``; ``on_observation``: the goal is tested on the
    observation (reference noise) rather than on the next state, which is then observed exactly; ``copies`` a
    :class:`~dpefe._src.kernels.records.CopyState`.
    """
    for i in range(rows.size):
        n = rows[i]
        move_copy(tables, on_observation, copies, n, actions[n], u[i, 0], u[i, 1])


@njit(cache=True, inline="always")
def move_copy(tables, on_observation, copies, n, a, u_move, u_obs):  # pragma: no cover - compiled
    """Copy ``n``'s move under action ``a`` with the uniforms ``u_move``, ``u_obs``, in place (the rules of
    :func:`step_copies`); returns ``(observation, terminated)``."""
    move_p, move_s, obs_p, obs_s = tables
    position, observation, goal, terminated = copies.position, copies.observation, copies.goal, copies.terminated
    s = position[n]
    nxt = move_s[s, a, sample_row(move_p[s, a], u_move)]
    o = obs_s[nxt, a, sample_row(obs_p[nxt, a], u_obs)]
    if on_observation:
        end = o == goal[n]
    else:
        end = nxt == goal[n]
        if end:
            o = nxt
    position[n] = nxt
    observation[n] = o
    terminated[n] = end
    return o, end
