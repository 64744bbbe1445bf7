"""The rules of the paper's grid-world tasks: moves, noise, observations, rewards, goals.

States are the free cells of a :class:`~dpefe.Maze` (row-major order); observations are free cells
too (``O = S``). Actions: ``NORTH = 0`` (row - 1), ``SOUTH = 1`` (row + 1), ``EAST = 2`` (col + 1),
``WEST = 3`` (col - 1).

Deterministic variant (``stochastic=False``)
    The intended move; a move into a wall or outside the grid stays put. The observation is the state
    (``A = I``). ``noise`` is then irrelevant (both noise models share this variant).

Paper noise model (``stochastic=True, noise="paper"``, the default)
    *Transitions.* The intended move with probability ``1 - slip`` (0.75); each of the two perpendicular moves
    with ``slip / 2`` (0.125): North and South slip to East or West, East and West slip to North or South. A
    move into a wall or outside the grid stays put; the probabilities of moves with equal outcomes add (from a
    corridor's dead end, say, "stay" collects the mass of every blocked move).

    *Observations* (a POMDP): the true cell with probability ``1 - observation_noise`` (0.75), otherwise one
    of the free 4-neighbour cells of the true cell, uniformly (each ``observation_noise / k`` for ``k`` free
    neighbours). A cell with no free neighbour is observed exactly. This is ``A [S, S]``; it does not depend
    on the goal.

    *Exception at the goal:* the step whose true next cell is the goal ends the episode and emits the goal
    cell's own observation exactly, so reaching the goal is observable, as its reward is.

Reference noise model (``stochastic=True, noise="reference"``, the published code's behaviour, the published code)
    *Transitions.* The intended target with ``1 - slip`` (0.75); each of the two cells diagonal to the
    intended target with ``slip / 2`` (0.125): North ``(r-1, c-1), (r-1, c+1)``; South
    ``(r+1, c-1), (r+1, c+1)``; East ``(r-1, c+1), (r+1, c+1)``; West ``(r-1, c-1), (r+1, c-1)``. Any
    coordinate below 1 is clamped to 1 *before* the wall check (so some slips toward row 0 / column 0 become
    straight or sideways moves); a target that is a wall (or outside the grid) stays put. Meant for mazes with
    a wall border, as the published ones.

    *Observations.* After the move to ``s_new`` a second sample is drawn from the same transition row
    ``P(. | s_new, u)`` and returned as the observation. Reaching the goal (termination and reward) is tested
    on that *observation*; the true position stays ``s_new``. There is no action-independent ``A`` in this
    mode: :meth:`GridTask.observation_kernel` gives ``P(o | s_new, u)`` ``[O, S, U]`` (equal to ``B``) and
    :meth:`GridTask.likelihood` raises. ``observation_noise`` is unused. The first observation of an episode
    is the start cell itself.

Episodes
    The start cell is uniform over the free cells other than the current goal (the goal itself only when it is
    the only free cell). The reward is ``goal_reward`` on the step that reaches the goal (no step penalty on
    that step) and ``step_penalty`` on every other step. An episode is truncated after ``max_steps`` steps (by
    the vector env or by the registered time limit). With ``goal_change_every = K``, the reset that starts
    episode number ``k K`` (``k >= 1``, episodes counted from 0) moves the goal to a uniformly random free
    cell other than the current one.

All random choices are inverse-CDF samples (:func:`dpefe._src.seeds.sample_categorical`) of uniforms that the
caller draws from :class:`dpefe._src.seeds.UniformStreams`; the rules here are pure functions of those uniforms.
"""

from __future__ import annotations

import functools
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from ..checks import Choice
from ..seeds import sample_categorical
from .maze import Maze

if TYPE_CHECKING:
    from .grid import GridTask

__all__ = [
    "NORTH",
    "SOUTH",
    "EAST",
    "WEST",
    "ACTION_NAMES",
    "Noise",
    "Variant",
    "PAPER_GOAL_CHANGE_EVERY",
    "OutcomeTables",
    "outcome_tables",
    "step_cells",
    "sample_start_cells",
    "sample_new_goals",
    "start_observations",
]

NORTH, SOUTH, EAST, WEST = 0, 1, 2, 3
#: Names of the actions, indexed by action.
ACTION_NAMES: tuple[str, ...] = ("North", "South", "East", "West")


class Noise(Choice):
    """The noise model of the stochastic variant (see the module docstring)."""

    PAPER = "paper"
    REFERENCE = "reference"


class Variant(Choice):
    """The rules in force: the deterministic MDP, or the stochastic POMDP with one of the noise models."""

    DETERMINISTIC = "deterministic"
    PAPER = "paper"
    REFERENCE = "reference"


#: The paper's goal-change period (episodes).
PAPER_GOAL_CHANGE_EVERY = 10

NUM_ACTIONS = 4
#: ``(d_row, d_col)`` of each action.
_DELTAS = np.array([[-1, 0], [1, 0], [0, 1], [0, -1]], dtype=np.int64)
#: Paper noise: [intended, perpendicular, perpendicular] of each action.
_PAPER_MOVES = (
    (NORTH, EAST, WEST),
    (SOUTH, EAST, WEST),
    (EAST, NORTH, SOUTH),
    (WEST, NORTH, SOUTH),
)
#: Reference noise: offsets of [intended target, diagonal, diagonal] of each action, ``[U, 3, 2]``.
_REFERENCE_OFFSETS = np.array(
    [
        [[-1, 0], [-1, -1], [-1, 1]],
        [[1, 0], [1, -1], [1, 1]],
        [[0, 1], [-1, 1], [1, 1]],
        [[0, -1], [-1, -1], [1, -1]],
    ],
    dtype=np.int64,
)


class OutcomeTables(NamedTuple):
    """Per-(s, u) outcome tables of a task; ``K`` and ``Ko`` are small (at most 5)."""

    move_p: np.ndarray  # [S, U, K] probabilities of the K outcomes of moving with u from s
    move_s: np.ndarray  # [S, U, K] their next states
    obs_p: np.ndarray  # [S, U, Ko] probabilities of the observations after moving with u into s
    obs_s: np.ndarray  # [S, U, Ko] the observations
    start_obs_p: np.ndarray  # [S, Ko] probabilities of the first observation of an episode started in s
    start_obs_s: np.ndarray  # [S, Ko]
    terminate_on_observation: bool  # reference: the goal is tested on the observation, not on the state


def _resolve(maze: Maze, cells: np.ndarray, blocked: np.ndarray) -> np.ndarray:
    """State of each target cell ``cells [..., 2]``; ``blocked [...]`` at a wall or outside the grid."""
    rows, cols = maze.shape
    r, c = cells[..., 0], cells[..., 1]
    inside = (r >= 0) & (r < rows) & (c >= 0) & (c < cols)
    state = maze.state_index[np.clip(r, 0, rows - 1), np.clip(c, 0, cols - 1)]
    return np.where(inside & (state >= 0), state, blocked)


def _readonly(*arrays: np.ndarray) -> None:
    for a in arrays:
        a.setflags(write=False)


@functools.lru_cache(maxsize=64)
def outcome_tables(task: GridTask) -> OutcomeTables:
    """The per-(s, u) outcome tables of ``task`` (cached, read-only)."""
    maze = task.maze
    n = maze.num_states
    cells = maze.free_cells  # [S, 2]
    here = np.arange(n, dtype=np.int64)
    stay = np.broadcast_to(here[:, None, None], (n, NUM_ACTIONS, 3))
    p3 = np.array([1.0 - task.slip, task.slip / 2, task.slip / 2])

    if task.variant is Variant.DETERMINISTIC:
        move_s = _resolve(maze, cells[:, None, None, :] + _DELTAS[None, :, None, :], here[:, None, None])
        move_p = np.ones((n, NUM_ACTIONS, 1))
    elif task.variant is Variant.PAPER:
        offsets = _DELTAS[np.array(_PAPER_MOVES)]  # [U, 3, 2]
        move_s = _resolve(maze, cells[:, None, None, :] + offsets[None], stay)
        move_p = np.broadcast_to(p3, (n, NUM_ACTIONS, 3)).copy()
    else:
        # coordinates below 1 are clamped to 1 before the wall check
        targets = np.maximum(cells[:, None, None, :] + _REFERENCE_OFFSETS[None], 1)
        move_s = _resolve(maze, targets, stay)
        move_p = np.broadcast_to(p3, (n, NUM_ACTIONS, 3)).copy()
    move_s = np.ascontiguousarray(move_s, dtype=np.int64)

    if task.variant is Variant.PAPER:
        # the 4-neighbours [S, 4] of each cell, -1 where there is none
        neighbours = _resolve(maze, cells[:, None, :] + _DELTAS[None], np.full((n, 1), -1))
        free = neighbours >= 0
        k = free.sum(axis=1, keepdims=True)
        q = np.where(k > 0, task.observation_noise, 0.0)
        start_obs_s = np.concatenate([here[:, None], np.where(free, neighbours, here[:, None])], axis=1)
        start_obs_p = np.concatenate([1.0 - q, np.where(free, q / np.maximum(k, 1), 0.0)], axis=1)
    else:
        start_obs_s = here[:, None].copy()
        start_obs_p = np.ones((n, 1))

    if task.variant is Variant.REFERENCE:
        obs_p, obs_s = move_p, move_s
    else:
        ko = start_obs_s.shape[1]
        obs_p = np.broadcast_to(start_obs_p[:, None, :], (n, NUM_ACTIONS, ko))
        obs_s = np.broadcast_to(start_obs_s[:, None, :], (n, NUM_ACTIONS, ko))
    _readonly(move_p, move_s, start_obs_p, start_obs_s)
    return OutcomeTables(move_p, move_s, obs_p, obs_s, start_obs_p, start_obs_s, task.variant is Variant.REFERENCE)


# -- the rules as pure, vectorised functions -----------------------------------------------------------------


def step_cells(
    task: GridTask,
    positions: np.ndarray,
    actions: np.ndarray,
    u_move: np.ndarray,
    u_obs: np.ndarray,
    goals: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One step of N independent copies of ``task``.

    Args:
        task: the rules.
        positions: ``[N]`` int, the true states before the step.
        actions: ``[N]`` int in ``0..3``.
        u_move: ``[N]`` uniforms in ``[0, 1)`` for the transition.
        u_obs: ``[N]`` uniforms in ``[0, 1)`` for the observation (unused by the deterministic variant).
        goals: ``[N]`` int, each copy's current goal.
    Returns:
        ``(next_positions [N], observations [N], terminated [N] bool)``; ``terminated`` marks the copies that
        reached their goal on this step (tested on the observation in the reference variant).

    The arguments are not checked (this is the hot path): the environments check them.
    """
    t = outcome_tables(task)
    nxt = t.move_s[positions, actions, sample_categorical(t.move_p[positions, actions], u_move)]
    obs = t.obs_s[nxt, actions, sample_categorical(t.obs_p[nxt, actions], u_obs)]
    if t.terminate_on_observation:
        terminated = obs == goals
    else:
        terminated = nxt == goals
        obs = np.where(terminated, nxt, obs)
    return nxt, obs, terminated


def _uniform_other_cell(num_states: int, exclude: np.ndarray, u: np.ndarray) -> np.ndarray:
    """``[N]`` cells uniform over ``0..num_states-1`` but ``exclude [N]`` (``0`` if it is the only cell)."""
    exclude = np.asarray(exclude, dtype=np.int64)
    if num_states == 1:
        return np.zeros(exclude.shape, dtype=np.int64)
    weights = np.ones((exclude.size, num_states))
    weights[np.arange(exclude.size), exclude.reshape(-1)] = 0.0
    return sample_categorical(weights, np.asarray(u).reshape(-1)).reshape(exclude.shape).astype(np.int64)


def sample_start_cells(task: GridTask, goals: np.ndarray, u: np.ndarray) -> np.ndarray:
    """``[N]`` start states, uniform over the free cells other than each copy's ``goals [N]`` (``u [N]``)."""
    return _uniform_other_cell(task.num_states, goals, u)


def sample_new_goals(task: GridTask, goals: np.ndarray, u: np.ndarray) -> np.ndarray:
    """``[N]`` new goals, uniform over the free cells other than the current ``goals [N]`` (``u [N]``)."""
    return _uniform_other_cell(task.num_states, goals, u)


def start_observations(task: GridTask, positions: np.ndarray, u: np.ndarray) -> np.ndarray:
    """``[N]`` first observations of episodes started in ``positions [N]``: samples of ``A`` (``u [N]``).

    The start cell itself in the deterministic and reference variants.
    """
    t = outcome_tables(task)
    return t.start_obs_s[positions, sample_categorical(t.start_obs_p[positions], u)]


# -- the paper's settings ------------------------------------------------------------------------------------
