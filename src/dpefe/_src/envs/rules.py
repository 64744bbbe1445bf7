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
from dataclasses import KW_ONLY, dataclass
from typing import NamedTuple

import numpy as np
import scipy.sparse as sp

from .. import checks
from ..checks import Choice
from ..errors import ConfigError
from ..model import Dirichlet, FullyObserved, GenerativeModel
from ..seeds import sample_categorical
from .maze import MAZE_NAMES, Maze, load_maze

__all__ = [
    "NORTH",
    "SOUTH",
    "EAST",
    "WEST",
    "ACTION_NAMES",
    "Noise",
    "Variant",
    "PAPER_GOAL_CHANGE_EVERY",
    "GridTask",
    "OutcomeTables",
    "outcome_tables",
    "paper_task",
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


@dataclass(frozen=True)
class GridTask:
    """A grid-world task: a maze, a goal, and the noise, reward and time-out settings (see the module doc).

    Attributes:
        maze: the maze; states are its free cells.
        goal: the goal's state (free-cell index).
        stochastic: ``False`` for the deterministic, fully observed MDP; ``True`` for the noisy POMDP.
        noise: ``"paper"`` (default) or ``"reference"`` (the published code's behaviour); used when
            stochastic.
        goal_reward: reward of the step that reaches the goal.
        step_penalty: reward of every other step (a small negative number in the paper).
        max_steps: time-out; an episode is truncated after this many steps.
        goal_change_every: ``K``: the goal moves every ``K`` episodes; ``None``: it never moves.
        slip: transition noise, the probability of not making the intended move.
        observation_noise: paper noise only: the probability of observing a neighbour instead of the true
            cell.
    """

    maze: Maze
    goal: int
    _: KW_ONLY
    stochastic: bool = False
    noise: Noise = Noise.PAPER
    goal_reward: float = 10.0
    step_penalty: float
    max_steps: int
    goal_change_every: int | None = None
    slip: float = 0.25
    observation_noise: float = 0.25

    def __post_init__(self) -> None:
        if not isinstance(self.maze, Maze):
            raise ConfigError("maze", f"expected a Maze, got {type(self.maze).__name__}")
        s = self.maze.num_states
        if not checks.is_whole(self.goal) or not 0 <= self.goal < s:
            raise ConfigError(
                "goal",
                f"expected a free-cell index in 0..{s - 1} of maze '{self.maze.name}', got {self.goal!r}",
            )
        fields = {
            "goal": int(self.goal),
            "stochastic": checks.flag("stochastic", self.stochastic),
            "noise": checks.choice("noise", self.noise, Noise),
            "goal_reward": checks.real_number("goal_reward", self.goal_reward),
            "step_penalty": checks.real_number("step_penalty", self.step_penalty),
            "max_steps": checks.whole_number("max_steps", self.max_steps, low=1, high=10**9),
            "slip": checks.probability("slip", self.slip, below_one=True),
            "observation_noise": checks.probability("observation_noise", self.observation_noise, below_one=True),
        }
        if self.goal_change_every is not None:
            fields["goal_change_every"] = checks.whole_number("goal_change_every", self.goal_change_every, low=1)
            if s < 2:
                raise ConfigError("goal_change_every", "the goal cannot move in a maze with one free cell")
        for name, value in fields.items():
            object.__setattr__(self, name, value)

    @property
    def num_states(self) -> int:
        """``S``, the number of free cells."""
        return self.maze.num_states

    @property
    def num_observations(self) -> int:
        """``O = S``: an observation is a free cell."""
        return self.maze.num_states

    @property
    def num_actions(self) -> int:
        """``U = 4``."""
        return NUM_ACTIONS

    @property
    def variant(self) -> Variant:
        """The rules in force."""
        return Variant(self.noise.value) if self.stochastic else Variant.DETERMINISTIC

    # -- as a task of the runner ------------------------------------------------------------------------

    #: Agents learn ``B`` (the paper's agents) unless given the true model.
    default_model = "learned"
    #: The paper's agents learn their preference when they first reach the goal.
    log_C = None

    @property
    def name(self) -> str:
        return self.maze.name

    def true_model(self) -> GenerativeModel:
        """The agents' true model: ``A`` (sparse; ``A = I`` when deterministic or in the reference noise model,
        whose observation depends on the action), ``B`` as sparse slices, no preference (it is learned)."""
        return GenerativeModel.create(self._known_likelihood(), self.transition_slices())

    def learned_model(self, epsilon: float) -> GenerativeModel:
        """The paper preset's model: ``A`` as in :meth:`true_model`, ``B`` a flat Dirichlet prior of ``epsilon``
        per entry (stored sparse), the preference to be learned, ``D`` uniform."""
        S, U = self.num_states, self.num_actions
        return GenerativeModel.create(self._known_likelihood(), Dirichlet.flat((S, S, U), epsilon))

    def _known_likelihood(self) -> sp.csr_array | FullyObserved:
        return sp.csr_array(self.likelihood()) if self.variant is Variant.PAPER else FullyObserved(self.num_states)

    def make_vector_env(self, num_envs: int):  # noqa: ANN201
        """``num_envs`` copies (a :class:`~dpefe.GridWorldVectorEnv`)."""
        from .vector import GridWorldVectorEnv

        return GridWorldVectorEnv(self, num_envs)

    def describe(self) -> dict:
        """The task's settings, as stored with an experiment."""
        return {
            "env": self.maze.name,
            "variant": str(self.variant),
            "goal": self.goal,
            "goal_reward": self.goal_reward,
            "step_penalty": self.step_penalty,
            "max_steps": self.max_steps,
            "goal_change_every": self.goal_change_every,
            "slip": self.slip,
            "observation_noise": self.observation_noise,
        }

    def transition_slices(self) -> list[sp.csr_array]:
        """The true ``B`` as ``U`` sparse slices ``B[:, :, u]`` ``[S, S]``: ``O(S)`` memory, for any maze size."""
        t = outcome_tables(self)
        s = self.num_states
        K = t.move_s.shape[2]
        cols = np.repeat(np.arange(s), K)
        return [
            sp.csr_array((t.move_p[:, u].ravel(), (t.move_s[:, u].ravel(), cols)), shape=(s, s))
            for u in range(NUM_ACTIONS)
        ]

    def sparse_likelihood(self) -> sp.csr_array:
        """The true ``A [O, S]`` as a sparse matrix (see :meth:`likelihood`)."""
        if self.variant is Variant.REFERENCE:
            return sp.csr_array(self.likelihood())  # raises, naming the noise model
        t = outcome_tables(self)
        s = self.num_states
        K = t.start_obs_s.shape[1]
        return sp.csr_array((t.start_obs_p.ravel(), (t.start_obs_s.ravel(), np.repeat(np.arange(s), K))), shape=(s, s))

    def transition_matrix(self) -> np.ndarray:
        """The true ``B [S, S, U]``: ``B[s_next, s, u] = P(s_next | s, u)``; columns sum to 1 (new array)."""
        t = outcome_tables(self)
        s = self.num_states
        B = np.zeros((s, s, NUM_ACTIONS))
        np.add.at(B, (t.move_s, np.arange(s)[:, None, None], np.arange(NUM_ACTIONS)[None, :, None]), t.move_p)
        return B

    def likelihood(self) -> np.ndarray:
        """The true ``A [O, S]``, ``A[o, s] = P(o | s)`` (``O = S``); the identity when deterministic.

        Raises:
            ConfigError: ``field="noise"`` in the reference noise model, whose observation depends on the
                action.
        """
        if self.variant is Variant.REFERENCE:
            raise ConfigError(
                "noise",
                "the reference noise model has no action-independent A: its observation is a second sample "
                "of the transition row P(. | s_new, u); use observation_kernel() [O, S, U] instead",
            )
        t = outcome_tables(self)
        s = self.num_states
        A = np.zeros((s, s))
        np.add.at(A, (t.start_obs_s, np.arange(s)[:, None]), t.start_obs_p)
        return A

    def observation_kernel(self) -> np.ndarray:
        """``[O, S, U]``: ``P(o | s_new, u)``, the observation after a move with ``u`` into ``s_new``.

        ``A`` for every ``u`` in the deterministic and paper variants; ``B`` in the reference variant. Neither
        includes the paper variant's exact observation of the goal on the step that reaches it.
        """
        if self.variant is Variant.REFERENCE:
            return self.transition_matrix()
        return np.repeat(self.likelihood()[:, :, None], NUM_ACTIONS, axis=2)

    def initial_prior(self) -> np.ndarray:
        """The true ``D [S]``: uniform over the free cells but ``goal`` (``[1.]`` for a one-cell maze)."""
        s = self.num_states
        if s == 1:
            return np.ones(1)
        D = np.full(s, 1.0 / (s - 1))
        D[self.goal] = 0.0
        return D


# -- precomputed outcome tables ------------------------------------------------------------------------------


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


class _PaperDefaults(NamedTuple):
    goal: int
    step_penalty: float
    max_steps: int


_PAPER_DEFAULTS = {
    "maze-11x11": _PaperDefaults(goal=37, step_penalty=-1e-3, max_steps=10_000),
    "maze-21x21": _PaperDefaults(goal=185, step_penalty=-0.5e-3, max_steps=20_000),
    "maze-31x31": _PaperDefaults(goal=369, step_penalty=-0.25e-3, max_steps=40_000),
}
#: The published code's 21x21 goal-change runs (the published code): step penalty and time-out.
_REFERENCE_21_GOAL_CHANGE = _PaperDefaults(goal=185, step_penalty=-1e-3, max_steps=10_000)


def paper_task(
    maze: str | Maze = "maze-11x11",
    *,
    stochastic: bool = False,
    noise: Noise | str = Noise.PAPER,
    goal: int | None = None,
    goal_change_every: int | None = None,
    step_penalty: float | None = None,
    max_steps: int | None = None,
) -> GridTask:
    """The paper's task on one of its mazes, with its goal, step penalty and time-out unless given.

    ======  ====  ============  =========
    maze    goal  step penalty  time-out
    ======  ====  ============  =========
    11x11   37    -1e-3         10000
    21x21   185   -0.5e-3       20000
    31x31   369   -0.25e-3      40000
    ======  ====  ============  =========

    With ``noise="reference"`` and a goal change on the 21x21 maze, the defaults are those of the published
    code's goal-change runs: step penalty -1e-3, time-out 10000. The paper's goal-change period is
    ``PAPER_GOAL_CHANGE_EVERY`` (10). A custom :class:`Maze` needs ``goal``, ``step_penalty`` and
    ``max_steps``.
    """
    m = maze if isinstance(maze, Maze) else load_maze(maze)
    if m.name in MAZE_NAMES and m == load_maze(m.name):
        defaults = _PAPER_DEFAULTS[m.name]
        if (
            checks.choice("noise", noise, Noise) is Noise.REFERENCE
            and goal_change_every is not None
            and m.name == "maze-21x21"
        ):
            defaults = _REFERENCE_21_GOAL_CHANGE
        goal = defaults.goal if goal is None else goal
        step_penalty = defaults.step_penalty if step_penalty is None else step_penalty
        max_steps = defaults.max_steps if max_steps is None else max_steps
    missing = [k for k, v in (("goal", goal), ("step_penalty", step_penalty), ("max_steps", max_steps)) if v is None]
    if missing:
        raise ConfigError(missing[0], f"maze '{m.name}' is not one of the paper's: give {', '.join(missing)}")
    return GridTask(
        m,
        goal,  # type: ignore[arg-type]
        stochastic=stochastic,
        noise=noise,
        step_penalty=step_penalty,  # type: ignore[arg-type]
        max_steps=max_steps,  # type: ignore[arg-type]
        goal_change_every=goal_change_every,
    )
