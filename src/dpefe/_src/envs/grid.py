"""The paper's grid-world task, :class:`GridTask`, and its factory :func:`paper_task`: a maze, a goal, and the
noise, reward and time-out settings. The rules the task follows (moves, noise, observations, goals) are in
:mod:`.rules`; the task builds its models and its vector environment from them."""

from __future__ import annotations

from dataclasses import KW_ONLY, dataclass
from typing import NamedTuple

import numpy as np
import scipy.sparse as sp

from .. import checks
from ..errors import ConfigError
from ..model import Dirichlet, FullyObserved, GenerativeModel
from .maze import MAZE_NAMES, Maze, load_maze
from .rules import NUM_ACTIONS, Noise, Variant, outcome_tables
from .task import ReferenceMaze

__all__ = ["GridTask", "paper_task"]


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
            checks.settle(self, name, value)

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
    #: The paper's agents do not learn the goal as absorbing (Algorithm 1).
    learn_terminal = False
    #: :meth:`describe` names every setting.
    fully_described = True

    @property
    def name(self) -> str:
        return self.maze.name

    @property
    def label(self) -> str:
        """``maze-11x11-deterministic``, ``maze-21x21-paper-goal-change-10``, ...: the maze, the rules in force and
        the goal change."""
        moves = f"-goal-change-{self.goal_change_every}" if self.goal_change_every else ""
        return f"{self.maze.name}-{self.variant}{moves}"

    @property
    def reference_maze(self) -> ReferenceMaze:
        """The maze's name, the goal and the goal change, as the published code's agents are set up with them."""
        return ReferenceMaze(self.maze.name, self.goal, self.goal_change_every)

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

    def make_vector_env(self, num_envs: int):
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
