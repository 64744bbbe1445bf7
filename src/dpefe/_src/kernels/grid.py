"""One step of N copies of a grid-world task (compiled); the rules are :func:`dpefe._src.envs.rules.step_cells`."""

from __future__ import annotations

from numba import njit

from .streams import sample_row

__all__ = ["step_copies"]


@njit(cache=True)
def step_copies(tables, on_observation, rows, actions, u, position, observation, goal, terminated):  # pragma: no cover
    """Move copies ``rows`` with ``actions[rows]`` and the uniforms ``u [k, 2]`` (move, observation), in place.

    ``tables = (move_p, move_s, obs_p, obs_s)`` ``[S, U, K]``; ``on_observation``: the goal is tested on the
    observation (reference noise) rather than on the next state, which is then observed exactly.
    """
    move_p, move_s, obs_p, obs_s = tables
    for i in range(rows.size):
        n = rows[i]
        a = actions[n]
        s = position[n]
        nxt = move_s[s, a, sample_row(move_p[s, a], u[i, 0])]
        o = obs_s[nxt, a, sample_row(obs_p[nxt, a], u[i, 1])]
        if on_observation:
            end = o == goal[n]
        else:
            end = nxt == goal[n]
            if end:
                o = nxt
        position[n] = nxt
        observation[n] = o
        terminated[n] = end
