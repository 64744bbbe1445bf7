"""The best a task allows: finite-horizon value iteration on its exact model, within its time-out.

An episode of a task with an exact model is a finite-horizon MDP over its true states. A step with action ``u``
from state ``s`` moves to ``s'`` with probability ``B[s', s, u]``, pays a reward, and may end the episode (on
entering a terminal state; in the grid worlds' reference noise model, on observing the goal); the time-out ``T``
(``max_steps``) truncates the episode after ``T`` steps. Write, for one step,

- ``r[s, u]``: its expected reward;
- ``K[s', s, u]``: the probability that it moves to ``s'`` and the episode goes on (``B`` less the mass that ends
  the episode);
- ``g[s, u]``: the probability that it ends the episode with a success;
- ``f[s']``: 1 where an episode cut by the time-out in ``s'`` counts as a success (a
  :class:`~dpefe.TabularTask`'s goals that are not terminal), else 0.

The best expected return ``V_t(s)`` and the best success probability ``W_t(s)`` with ``t`` steps left are

    V_0(s) = 0,       V_t(s) = max_u [ r[s, u] + sum_s' K[s', s, u] V_{t-1}(s') ]
    W_0(s) = f[s],    W_t(s) = max_u [ g[s, u] + sum_s' K[s', s, u] W_{t-1}(s') ]

and the optimum from the start is ``D . V_T`` and ``D . W_T`` (the episode's first step is taken from the start
state whatever it is). Each is maximised on its own: the policy of the best return need not be the one of the
best success probability. The recursion stops early once ``V_t = V_{t-1}`` exactly, after which every later
``V_t`` is the same.

The values are those of an agent that sees the state. Where the task hides it (a likelihood ``A`` other than the
identity: the T-maze, the stochastic mazes' paper noise, the reference noise model's noisy observation of the
move), no agent can do better, and an agent may do worse: :attr:`Optimum.state_observed` says which.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
import scipy.sparse as sp

from .. import checks
from ..errors import ConfigError
from ..model import FullyObserved
from ..tables import ColumnTable
from .task import Task

__all__ = ["Optimum", "optimal_values", "task_optimum"]


class Optimum(NamedTuple):
    """The best a task allows within its time-out, from its start distribution.

    Attributes:
        expected_return: the best expected total reward of an episode (None where the task's model does not give
            its rewards: MiniGrid, whose reward falls with the step count).
        success: the best probability that an episode ends in success (the store's ``reached_goal``).
        horizon: the time-out ``T`` it is computed within.
        state_observed: whether the agents see the state (``A = I``); if not, the values bound what they can reach.
    """

    expected_return: float | None
    success: float
    horizon: int
    state_observed: bool


class _Steps(NamedTuple):
    """One task as the module docstring writes it: ``B`` as ``U`` slices ``[S', S]``, ``ends [S', U]`` (the
    probability that a step with ``u`` into ``s'`` ends the episode), ``reward [S, U]`` (None: not given by the
    model), ``wins [S']`` (an episode ended on entering ``s'`` is a success), ``f [S]``, ``D [S]``."""

    B: list[sp.csr_array]
    ends: np.ndarray
    reward: np.ndarray | None
    wins: np.ndarray
    f: np.ndarray
    D: np.ndarray
    state_observed: bool


def optimal_values(
    reward: np.ndarray, going_on: Sequence[object], horizon: int, *, final: np.ndarray | None = None
) -> np.ndarray:
    """``V_T [S]`` of the module docstring's recursion: the best expected sum of ``reward`` over ``horizon`` steps.

    Args:
        reward: ``r [S, U]``, the expected reward of a step with ``u`` from ``s``.
        going_on: ``K``, ``U`` matrices ``K[:, :, u]`` ``[S', S]`` (dense or sparse): the probability that the step
            moves to ``s'`` and the episode goes on.
        horizon: ``T``, the number of steps (the time-out).
        final: ``V_0 [S]``, the value of the state an episode is cut in by the time-out (default 0).
    """
    r = np.asarray(reward, dtype=float)
    T = checks.whole_number("horizon", horizon, low=1, high=10**9)
    if r.ndim != 2 or len(going_on) != r.shape[1]:
        raise ConfigError("reward", f"expected [S, U] with one going-on matrix per action, got {r.shape}")
    back = [sp.csr_array(sp.csr_array(k).T) for k in going_on]  # K[:, :, u].T, [S, S']
    V = np.zeros(r.shape[0]) if final is None else np.asarray(final, dtype=float)
    for _ in range(T):
        nxt = np.max(r + np.stack([k @ V for k in back], axis=1), axis=1)
        if np.array_equal(nxt, V):
            break
        V = nxt
    return V


def task_optimum(task: Task) -> Optimum | None:
    """The best expected return and success probability of ``task`` within its time-out, from its start
    distribution (see the module docstring), or None where the task has no exact model (a Gymnasium id without
    ``P``, a grid world whose goal moves)."""
    steps = _steps(task)
    if steps is None:
        return None
    K = [sp.csr_array(b.multiply(1.0 - steps.ends[:, [u]])) for u, b in enumerate(steps.B)]
    wins = np.stack([b.T @ (steps.ends[:, u] * steps.wins) for u, b in enumerate(steps.B)], axis=1)
    T = task.max_steps
    best = None if steps.reward is None else float(steps.D @ optimal_values(steps.reward, K, T))
    success = float(steps.D @ optimal_values(wins, K, T, final=steps.f))
    return Optimum(best, success, T, steps.state_observed)


def _steps(task: Task) -> _Steps | None:
    from .grid import GridTask
    from .gym_tasks import GymTask
    from .tabular import TabularTask

    if isinstance(task, TabularTask):
        return _tabular_steps(task)
    if isinstance(task, GridTask):
        return None if task.goal_change_every else _grid_steps(task)
    if isinstance(task, GymTask):
        return None if task.table is None else _gym_steps(task)
    return None


def _tabular_steps(task) -> _Steps:  # a TabularTask
    m = task.model
    B = _slices(m)
    ends = np.repeat(task.terminal.astype(float)[:, None], m.num_actions, axis=1)
    reward = np.stack([b.T @ task.rewards for b in B], axis=1)
    f = (task.goals & ~task.terminal).astype(float)
    observed = isinstance(m.A, FullyObserved) or _is_identity(m.dense_A())
    return _Steps(B, ends, reward, task.goals.astype(float), f, np.asarray(m.D, dtype=float), observed)


def _grid_steps(task) -> _Steps:  # a GridTask with a fixed goal
    from .rules import Variant

    B = task.transition_slices()
    S = task.num_states
    if task.variant is Variant.REFERENCE:  # it ends when the observation, a second draw of the move, is the goal
        ends = np.stack([b[[task.goal], :].toarray().ravel() for b in B], axis=1)
    else:
        ends = np.zeros((S, len(B)))
        ends[task.goal] = 1.0
    p_end = np.stack([b.T @ ends[:, u] for u, b in enumerate(B)], axis=1)
    reward = task.goal_reward * p_end + task.step_penalty * (1.0 - p_end)
    observed = task.variant is Variant.DETERMINISTIC
    return _Steps(B, ends, reward, np.ones(S), np.zeros(S), task.initial_prior(), observed)


def _gym_steps(task) -> _Steps:  # a GymTask with P
    from .minigrid import MINIGRID_IDS

    table = task.table
    ends = np.repeat(table.terminal.astype(float)[:, None], task.num_actions, axis=1)
    minigrid = "dpefe/" + task.env_id.removeprefix("dpefe/") in MINIGRID_IDS  # P's reward at the goal is 1
    reward = None if minigrid else table.rewards
    S = task.num_states
    return _Steps(list(table.slices), ends, reward, table.goals.astype(float), np.zeros(S), task.D, True)


def _slices(model) -> list[sp.csr_array]:  # a GenerativeModel with a known B
    """The model's ``B`` as ``U`` sparse slices ``[S', S]``: from its slots where it is a sparse table without a
    background (``O(nnz)``), else from the dense ``B``."""
    B = model.B
    if not isinstance(B, ColumnTable) or np.any(B.base > 0):
        dense = model.dense_B()
        return [sp.csr_array(dense[:, :, u]) for u in range(dense.shape[2])]
    S, U = B.cols
    used = np.arange(B.width) < B.fill[0][..., None]  # [S, U, W]
    out = []
    for u in range(U):
        s, w = np.nonzero(used[:, u])
        out.append(sp.csr_array((B.val[0, s, u, w] / B.total[0, s, u], (B.idx[0, s, u, w], s)), shape=(S, S)))
    return out


def _is_identity(A: np.ndarray) -> bool:
    return A.shape[0] == A.shape[1] and np.array_equal(A, np.eye(A.shape[0]))
