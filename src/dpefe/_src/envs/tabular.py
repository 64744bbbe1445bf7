"""Your own POMDP as the world: a :class:`TabularTask` simulates the model it is given, so one set of arrays is both
the agents' model and the environment they act in.

The world samples ``s_0 ~ D``, ``o_t ~ A[:, s_t]`` and ``s_{t+1} ~ B[:, s_t, u_t]``. Entering state ``s`` pays
``rewards[s]``; entering a ``terminal`` state ends the episode, and entering a ``goal`` state counts as success
(``reached_goal`` in the store). An episode is truncated after ``max_steps`` steps.

Each copy draws 2 uniforms per reset (start state, first observation) and 2 per step (next state, observation)
from its own stream, so its trajectory depends only on its seed, its actions and its resets.

The same arrays in an ``.npz`` file make a task too (:meth:`TabularTask.from_file`, ``--env model:FILE.npz``).

A task may carry a picture of its world (:class:`~dpefe._src.envs.picture.TaskPicture`, the T-maze's arms and
cue); without one its states are drawn as a block of cells (:meth:`TabularTask.drawing`).
"""

from __future__ import annotations

import zipfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
import scipy.sparse as sp

from .. import checks
from ..digest import content_digest
from ..errors import ConfigError, InputError, ModelError
from ..model import Dirichlet, FullyObserved, GenerativeModel
from ..seeds import UniformStreams, sample_categorical
from ..tables import ColumnTable
from .engine import check_seed, restart_streams
from .picture import TaskPicture, states_picture
from .task import TaskBeyondThePaper
from .vector import CopiesVectorEnv

__all__ = ["TabularTask", "TabularCopies", "TabularVectorEnv", "TabularEnv"]


@dataclass(frozen=True, eq=False)
class TabularTask(TaskBeyondThePaper):
    """A POMDP task given by arrays; build it with :meth:`create`.

    Attributes:
        model: the true model (``A, B, D``; its ``log_C``, if any, is the preference agents are given).
        rewards: ``[S]`` reward of entering each state.
        terminal: ``[S]`` bool, states whose entry ends the episode.
        goals: ``[S]`` bool, states whose entry is a success.
        max_steps: the time-out.
        name: the task's name in the store.
        picture: how its world is drawn (None: its states as a block of cells); not part of the simulation.
    """

    model: GenerativeModel
    rewards: np.ndarray
    terminal: np.ndarray
    goals: np.ndarray
    max_steps: int
    name: str = "custom"
    picture: TaskPicture | None = None

    @classmethod
    def create(
        cls,
        model: GenerativeModel,
        *,
        goals: Sequence[int] = (),
        terminal: Sequence[int] | None = None,
        rewards: object | None = None,
        max_steps: int = 100,
        name: str = "custom",
        picture: TaskPicture | None = None,
    ) -> TabularTask:
        """A task simulating ``model`` (unbatched, with known ``A`` and ``B``).

        Args:
            goals: the states whose entry is a success.
            terminal: the states whose entry ends the episode (default: the goals).
            rewards: ``[S]`` reward of entering each state (default: 1 for a goal, 0 elsewhere).
            max_steps: the time-out.
            picture: how the world is drawn (states in cells, names; None: its states as a block of cells).
        """
        if not isinstance(model, GenerativeModel):
            raise ConfigError("model", f"expected a GenerativeModel, got {type(model).__name__}")
        if model.batch_shape:
            raise ModelError("model", f"the world is one model; got batch axes {model.batch_shape}")
        if isinstance(model.A, Dirichlet) or isinstance(model.B, Dirichlet) or isinstance(model.D, Dirichlet):
            raise ModelError("model", "the world needs known A, B and D, not Dirichlet counts")
        S = model.num_states
        goal_mask = _state_mask("goals", goals, S)
        terminal_mask = goal_mask.copy() if terminal is None else _state_mask("terminal", terminal, S)
        if rewards is None:
            reward = goal_mask.astype(float)
        else:
            try:
                reward = np.array(rewards, dtype=float)
            except (TypeError, ValueError):
                raise ModelError("rewards", f"expected {S} numbers [S], got {rewards!r}") from None
            if reward.shape != (S,) or not np.all(np.isfinite(reward)):
                raise ModelError("rewards", f"expected {S} finite rewards [S], got shape {reward.shape}")
        steps = checks.whole_number("max_steps", max_steps, low=1, high=10**9)
        if picture is not None and (not isinstance(picture, TaskPicture) or len(picture.cells) != S):
            raise ConfigError("picture", f"expected a TaskPicture placing the {S} states, got {picture!r}")
        for x in (goal_mask, terminal_mask, reward):
            x.setflags(write=False)
        return cls(model, reward, terminal_mask, goal_mask, steps, str(name), picture)

    @classmethod
    def from_file(cls, path: str | Path, *, max_steps: int | None = None) -> TabularTask:
        """A task from an ``.npz`` file of arrays ``A``, ``B``, ``D`` (optional), ``C`` or ``log_C`` (optional),
        ``goals`` (state indices), optional ``terminal`` (default: the goals), ``rewards`` ``[S]`` (default: 1 at a
        goal) and ``max_steps`` (default 100, unless ``max_steps`` is given); the task is named after the file's stem.
        """
        path = Path(path)
        try:
            loaded = np.load(path, allow_pickle=False)
            if not isinstance(loaded, np.lib.npyio.NpzFile):
                raise ValueError("it holds one array, not an .npz archive of named arrays")
            with loaded as data:
                arrays = {k: data[k] for k in data.files}
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
            raise ConfigError("env", f"cannot read the model file {path}: {str(exc) or type(exc).__name__}") from None
        known = {"A", "B", "C", "log_C", "D", "E", "goals", "terminal", "rewards", "max_steps"}
        unknown = sorted(set(arrays) - known)
        if unknown or "A" not in arrays or "B" not in arrays:
            problem = f"holds an unknown array {unknown[0]!r}" if unknown else "needs arrays A and B"
            raise ConfigError("env", f"the model file {path} {problem} (arrays: {', '.join(sorted(known))})")
        for name in ("A", "B"):
            if arrays[name].size == 0:
                raise ConfigError("env", f"the model file {path} holds an empty {name} (shape {arrays[name].shape})")
        model = GenerativeModel.create(
            arrays["A"], arrays["B"], arrays.get("C"), arrays.get("D"), arrays.get("E"), log_C=arrays.get("log_C")
        )
        stored = arrays.get("max_steps", np.array(100))
        if stored.ndim != 0 or not checks.is_whole(stored.item()):
            raise ConfigError(
                "max_steps", f"the model file {path} holds max_steps {stored.tolist()!r}, not a whole number"
            )
        steps = checks.whole_number("max_steps", stored.item() if max_steps is None else max_steps, low=1, high=10**9)
        terminal = arrays.get("terminal")
        return cls.create(
            model,
            goals=arrays.get("goals", np.zeros(0, dtype=int)).tolist(),
            terminal=None if terminal is None else terminal.tolist(),
            rewards=arrays.get("rewards"),
            max_steps=steps,
            name=path.stem,
        )

    @property
    def num_states(self) -> int:
        return self.model.num_states

    @property
    def num_observations(self) -> int:
        return self.model.num_obs

    @property
    def num_actions(self) -> int:
        return self.model.num_actions

    #: Agents get the true model unless told to learn ``B``.
    default_model = "true"

    def true_model(self) -> GenerativeModel:
        """The model the world simulates (with its preference)."""
        return self.model

    def learned_model(self, epsilon: float) -> GenerativeModel:
        """The true ``A``, ``C`` and ``D`` with ``B`` a flat Dirichlet prior of ``epsilon`` per entry."""
        m = self.model
        B = Dirichlet.flat((m.num_states, m.num_states, m.num_actions), epsilon)
        return GenerativeModel.create(m.A, B, D=m.D, E=m.E, log_C=m.log_C)

    def drawing(self) -> TaskPicture:
        """The picture of the world: the task's own, else its states as a block of cells in index order (goals
        green, the other terminal states red)."""
        return self.picture if self.picture is not None else states_picture(self.goals, self.terminal & ~self.goals)

    def make_vector_env(self, num_envs: int) -> TabularVectorEnv:
        """``num_envs`` copies of the task."""
        return TabularVectorEnv(self, num_envs)

    def describe(self) -> dict[str, Any]:
        """The task's settings, as stored with an experiment, with a digest of its arrays (``content``): two
        tasks of one name with other numbers are told apart."""
        return {
            "env": self.name,
            "states": self.num_states,
            "observations": self.num_observations,
            "actions": self.num_actions,
            "goals": np.flatnonzero(self.goals).tolist(),
            "terminal": np.flatnonzero(self.terminal).tolist(),
            "max_steps": self.max_steps,
            "content": content_digest(self.model, self.rewards, self.terminal, self.goals),
        }


def _state_mask(field: str, states: Sequence[int], S: int) -> np.ndarray:
    mask = np.zeros(S, dtype=bool)
    for s in states:
        if not checks.is_whole(s) or not 0 <= s < S:
            raise ConfigError(field, f"expected state indices in 0..{S - 1}, got {s!r}")
        mask[int(s)] = True
    return mask


def _slots(columns: object, num_rows: int) -> tuple[np.ndarray, np.ndarray]:
    """The nonzeros of every column of a stochastic matrix, as ``(idx [*cols, W], p [*cols, W])`` (zero-padded)."""
    if isinstance(columns, ColumnTable):
        if np.any(columns.base > 0):
            raise ModelError("B", "the world needs a known B, not a Dirichlet mean")
        return columns.idx[0].astype(np.int64), columns.val[0] / columns.total[0][..., None]
    dense = columns.toarray() if sp.issparse(columns) else np.asarray(columns, dtype=float)
    table = ColumnTable.from_dense(dense[None], background=False)
    return table.idx[0].astype(np.int64), table.val[0]


class TabularCopies:
    """The state of N copies of a :class:`TabularTask` (see the module docstring for the draws)."""

    def __init__(self, task: TabularTask, n: int) -> None:
        m = task.model
        self.task, self.n = task, n
        self._b_idx, self._b_p = _slots(m.B, m.num_states)  # [S, U, W]
        self._observed = isinstance(m.A, FullyObserved)
        if not self._observed:
            self._a_idx, self._a_p = _slots(m.A, m.num_obs)  # [S, W]
        self._D = np.asarray(m.D, dtype=float)
        self.streams: UniformStreams | None = None
        self.seeds: list[int | None] = [None] * n
        self.state = np.zeros(n, dtype=np.int64)
        self.observation = np.zeros(n, dtype=np.int64)
        self.elapsed = np.zeros(n, dtype=np.int64)
        self.terminated = np.zeros(n, dtype=bool)
        self.truncated = np.zeros(n, dtype=bool)
        self.success = np.zeros(n, dtype=bool)

    def _observe(self, states: np.ndarray, u: np.ndarray) -> np.ndarray:
        if self._observed:
            return states.copy()
        return self._a_idx[states, sample_categorical(self._a_p[states], u)]

    def reset(self, rows: np.ndarray, seeds: Sequence[int | None]) -> None:
        """New episodes in copies ``rows``; ``seeds`` (``None``: continue the stream) restart a copy's stream."""
        restart_streams(self, rows, seeds)
        u = self.streams.draw(rows, size=2)
        self.state[rows] = sample_categorical(np.broadcast_to(self._D, (rows.size, self._D.size)), u[:, 0])
        self.observation[rows] = self._observe(self.state[rows], u[:, 1])
        for flags in (self.elapsed, self.terminated, self.truncated, self.success):
            flags[rows] = 0

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Step the copies that have not ended: ``(rewards [N], stepped [N])``; ended copies are frozen."""
        if self.streams is None:
            raise InputError("reset", "call reset() before step()")
        stepped = ~(self.terminated | self.truncated)
        active = np.flatnonzero(stepped)
        rewards = np.zeros(self.n)
        if active.size:
            u = self.streams.draw(active, size=2)
            s, a = self.state[active], actions[active]
            s_next = self._b_idx[s, a, sample_categorical(self._b_p[s, a], u[:, 0])]
            self.state[active] = s_next
            self.observation[active] = self._observe(s_next, u[:, 1])
            self.elapsed[active] += 1
            rewards[active] = self.task.rewards[s_next]
            self.terminated[active] = self.task.terminal[s_next]
            self.success[active] = self.task.goals[s_next]
        return rewards, stepped

    def info(self) -> dict[str, np.ndarray]:
        """``state`` (the true states) and ``success``."""
        return {"state": self.state.copy(), "success": self.success.copy()}


class TabularVectorEnv(CopiesVectorEnv):
    """``num_envs`` copies of a :class:`TabularTask` (see :class:`~dpefe._src.envs.vector.CopiesVectorEnv`)."""

    def __init__(self, task: TabularTask, num_envs: int) -> None:
        if not isinstance(task, TabularTask):
            raise ConfigError("task", f"expected a TabularTask, got {type(task).__name__}")
        n = checks.whole_number("num_envs", num_envs, low=1)
        self.task = task
        super().__init__(TabularCopies(task, n), n, task.num_observations, task.num_actions, task.max_steps)


class TabularEnv(gymnasium.Env[int, int]):
    """One copy of a :class:`TabularTask` as a ``gymnasium.Env``: the same draws as a vector copy with its seed.
    It has no time limit of its own (a registered id adds one).

    Args:
        task: the task.
        render_mode: ``None`` or ``"rgb_array"``: :meth:`render` gives ``[H, W, 3]`` uint8, the task's picture
            (:meth:`TabularTask.drawing`) with the agent as a blue disc in its state's cell.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 2}

    def __init__(self, task: TabularTask, *, render_mode: str | None = None) -> None:
        if not isinstance(task, TabularTask):
            raise ConfigError("task", f"expected a TabularTask, got {type(task).__name__}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ConfigError("render_mode", f"expected None or 'rgb_array', got {render_mode!r}")
        self.task = task
        self.render_mode = render_mode
        self._picture = task.drawing() if render_mode is not None else None
        self._copies = TabularCopies(task, 1)
        self.observation_space = gymnasium.spaces.Discrete(task.num_observations)
        self.action_space = gymnasium.spaces.Discrete(task.num_actions)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[int, dict[str, Any]]:
        seed = check_seed(seed)
        super().reset(seed=seed)
        if seed is None and self._copies.streams is None:
            seed = self.np_random_seed
        self._copies.reset(np.arange(1), [seed])
        return int(self._copies.observation[0]), self._info()

    def step(self, action: int) -> tuple[int, float, bool, bool, dict[str, Any]]:
        if isinstance(action, np.ndarray) and action.shape == ():
            action = action.item()
        U = self.task.num_actions
        if not checks.is_whole(action) or not 0 <= action < U:
            raise InputError("action", f"expected an integer in 0..{U - 1}, got {action!r}")
        c = self._copies
        rewards, _ = c.step(np.array([action], dtype=np.intp))
        return int(c.observation[0]), float(rewards[0]), bool(c.terminated[0]), False, self._info()

    def render(self) -> np.ndarray | None:  # type: ignore[override]
        """``[H, W, 3]`` uint8, the world with the agent in its true state's cell (before the first reset: the world
        alone); ``None`` without a render mode."""
        if self._picture is None:
            gymnasium.logger.warn("render() was called without a render_mode; use render_mode='rgb_array'")
            return None
        return self._picture.image(int(self._copies.state[0]) if self._copies.streams is not None else None)

    def _info(self) -> dict[str, Any]:
        return {"state": int(self._copies.state[0]), "success": bool(self._copies.success[0])}
