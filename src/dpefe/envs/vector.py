"""N independent copies of a grid-world task stepped at once with numpy (Gymnasium's vector-env API).

Each copy owns one row of a :class:`~dpefe.streams.UniformStreams`, seeded from that copy's own seed, and
draws a fixed number of uniforms per reset (3: goal change, start cell, first observation) and per step (2:
move, observation). A copy's trajectory therefore depends only on its own seed and its own actions and resets,
never on the other copies of the batch.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from ..errors import ConfigError, InputError
from ..streams import UniformStreams
from .gridworld import (
    NUM_ACTIONS,
    GridTask,
    _is_int,
    sample_new_goals,
    sample_start_cells,
    start_observations,
    step_cells,
)

__all__ = ["GridWorldVectorEnv"]

#: Uniforms each copy draws per reset and per step.
_RESET_DRAWS, _STEP_DRAWS = 3, 2


def check_seed(seed: object) -> int | None:
    """``None`` or a non-negative integer seed (as ``int``); ConfigError(``"seed"``) otherwise."""
    if seed is None:
        return None
    if not _is_int(seed) or seed < 0:  # type: ignore[operator]
        raise ConfigError("seed", f"expected None or an integer >= 0, got {seed!r}")
    return int(seed)  # type: ignore[call-overload]


def _fresh_seed() -> int:
    """A seed from the operating system's entropy (for copies reset without a seed and never seeded)."""
    return int(np.random.SeedSequence().entropy)  # type: ignore[arg-type]


class TrueModel:
    """The truth an environment exposes for model-based agents and tests: its task and ``A``, ``B``, ``D``."""

    _task: GridTask

    @property
    def task(self) -> GridTask:
        """The rules (its ``goal`` is the initial goal; the current one is ``info["goal"]``)."""
        return self._task

    @property
    def A(self) -> np.ndarray:  # noqa: N802
        """True likelihood ``[O, S]`` (raises ConfigError in the reference noise model)."""
        return self._task.likelihood()

    @property
    def B(self) -> np.ndarray:  # noqa: N802
        """True transitions ``[S, S, U]``."""
        return self._task.transition_matrix()

    @property
    def D(self) -> np.ndarray:  # noqa: N802
        """True initial-state prior ``[S]`` for the task's goal (starts avoid the current goal)."""
        return self._task.initial_prior()

    @property
    def observation_kernel(self) -> np.ndarray:
        """``[O, S, U]``: ``P(o | s_new, u)``."""
        return self._task.observation_kernel()


class GridCopies:
    """The state of N copies of a task: positions, goals, episode counters, step counts, random streams.

    No time limit: the caller truncates (``truncated``) and may freeze copies. Shared by the vector and the
    single-copy environments, so both follow the same rules with the same draws.
    """

    def __init__(self, task: GridTask, n: int) -> None:
        self.task = task
        self.n = n
        self.streams: UniformStreams | None = None
        self.seeds: list[int | None] = [None] * n
        self.position = np.zeros(n, dtype=np.int64)
        self.observation = np.zeros(n, dtype=np.int64)
        self.goal = np.full(n, task.goal, dtype=np.int64)
        self.episode = np.full(n, -1, dtype=np.int64)
        self.elapsed = np.zeros(n, dtype=np.int64)
        self.terminated = np.zeros(n, dtype=bool)
        self.truncated = np.zeros(n, dtype=bool)

    @property
    def started(self) -> bool:
        return self.streams is not None

    def reset(self, rows: np.ndarray, seeds: Sequence[int | None]) -> None:
        """Start a new episode in copies ``rows [k]`` (sorted, distinct); ``seeds [k]`` (``None``: continue).

        A copy with a seed (or never seeded) restarts from scratch: its stream is reseeded, its episode
        counter restarts at 0 and its goal is the task's. Otherwise its stream and episode counter continue.
        """
        task = self.task
        if self.streams is None and rows.size != self.n:
            raise InputError("reset_mask", "the first reset must reset every copy (call reset() without a mask)")
        fresh = self.streams is None
        restart = [i for i, s in enumerate(seeds) if s is not None or fresh]
        if restart:
            restart_rows = rows[restart]
            restart_seeds = [_fresh_seed() if seeds[i] is None else seeds[i] for i in restart]
            if self.streams is None:
                self.streams = UniformStreams(restart_seeds)  # all rows, in order
            else:
                self.streams.reseed(restart_rows, restart_seeds)
            for r, s in zip(restart_rows, restart_seeds, strict=True):
                self.seeds[r] = s
            self.episode[restart_rows] = -1
            self.goal[restart_rows] = task.goal
        self.episode[rows] += 1
        u = self.streams.draw(rows, size=_RESET_DRAWS)
        if task.goal_change_every is not None:
            ep = self.episode[rows]
            change = (ep > 0) & (ep % task.goal_change_every == 0)
            if change.any():
                self.goal[rows[change]] = sample_new_goals(task, self.goal[rows[change]], u[change, 0])
        self.position[rows] = sample_start_cells(task, self.goal[rows], u[:, 1])
        self.observation[rows] = start_observations(task, self.position[rows], u[:, 2])
        self.elapsed[rows] = 0
        self.terminated[rows] = False
        self.truncated[rows] = False

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Step the copies that have not ended with ``actions [N]``; ``(rewards [N], stepped [N] bool)``.

        Copies that ended (terminated or truncated) and were not reset are frozen: no change, no draw,
        reward 0.
        """
        if self.streams is None:
            raise InputError("reset", "call reset() before step()")
        task = self.task
        active = np.flatnonzero(~(self.terminated | self.truncated))
        rewards = np.zeros(self.n)
        stepped = np.zeros(self.n, dtype=bool)
        if active.size:
            u = self.streams.draw(active, size=_STEP_DRAWS)
            nxt, obs, term = step_cells(
                task, self.position[active], actions[active], u[:, 0], u[:, 1], self.goal[active]
            )
            self.position[active] = nxt
            self.observation[active] = obs
            self.terminated[active] = term
            self.elapsed[active] += 1
            rewards[active] = np.where(term, task.goal_reward, task.step_penalty)
            stepped[active] = True
        return rewards, stepped


class GridWorldVectorEnv(TrueModel, gymnasium.vector.VectorEnv):
    """``num_envs`` independent copies of a :class:`~dpefe.envs.gridworld.GridTask`, stepped with numpy.

    Autoreset is disabled (``metadata["autoreset_mode"] = AutoresetMode.DISABLED``): reset the copies that
    ended with ``reset(options={"reset_mask": mask})``. A copy that ended and is stepped again without a reset
    is frozen: its observation and state stay, its reward is 0, its ``terminated``/``truncated`` flags stay
    ``True``, and it draws no random number (``info["stepped"]`` says which copies moved), so a runner can
    keep stepping a batch whose copies finish at different times.

    Seeds (``reset(seed=...)``): ``None`` continues each copy's stream (copies never seeded get fresh
    entropy); an ``int`` ``s`` seeds copy ``i`` with ``s + i``; a list gives one seed (or ``None``) per copy.
    A seeded copy restarts from scratch: stream, episode counter (0) and goal (the task's). With a
    ``reset_mask`` only the masked copies reset, and only their seeds are used.

    ``info`` holds ``"goal" [N]`` (each copy's current goal), ``"state" [N]`` (the true positions, for
    analysis and tests, not for agents), ``"episode" [N]`` (episode index since the copy was seeded),
    ``"elapsed_steps" [N]``, and after a step ``"stepped" [N]``.

    Observations ``[N]`` int64 in ``0..S-1``, actions ``[N]`` int in ``0..3``; rewards ``[N]`` float64.
    """

    def __init__(self, task: GridTask, num_envs: int) -> None:
        if not isinstance(task, GridTask):
            raise ConfigError("task", f"expected a GridTask, got {type(task).__name__}")
        if not _is_int(num_envs) or num_envs < 1:
            raise ConfigError("num_envs", f"expected an integer >= 1, got {num_envs!r}")
        self.num_envs = int(num_envs)
        self._task = task
        self._copies = GridCopies(task, self.num_envs)
        self.metadata = {"autoreset_mode": AutoresetMode.DISABLED, "render_modes": []}
        self.render_mode = None
        self.single_observation_space = spaces.Discrete(task.num_observations)
        self.single_action_space = spaces.Discrete(NUM_ACTIONS)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)

    @property
    def seeds(self) -> tuple[int | None, ...]:
        """The seed each copy was last restarted with (``None`` before the first reset)."""
        return tuple(self._copies.seeds)

    # -- the API ------------------------------------------------------------------------------------------

    def reset(
        self,
        *,
        seed: int | Sequence[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset all copies, or those of ``options["reset_mask"]`` (bool ``[N]``): ``(obs [N], info)``."""
        n = self.num_envs
        if seed is None:
            seeds: list[int | None] = [None] * n
        elif _is_int(seed):
            base = check_seed(seed)
            seeds = [base + i for i in range(n)]  # type: ignore[operator]
        elif isinstance(seed, list | tuple | np.ndarray):
            if len(seed) != n:
                raise ConfigError("seed", f"a list of seeds must have num_envs={n} entries, got {len(seed)}")
            seeds = [check_seed(s) for s in seed]
        else:
            raise ConfigError("seed", f"expected None, an int or a list of {n} seeds, got {type(seed).__name__}")
        if options is not None and not isinstance(options, dict):
            raise ConfigError("options", f"expected a dict or None, got {type(options).__name__}")
        if options is not None and "reset_mask" in options:
            rows = np.flatnonzero(_check_reset_mask(options["reset_mask"], n))
        else:
            rows = np.arange(n)
            if _is_int(seed):
                super().reset(seed=int(seed))  # type: ignore[call-overload]
        self._copies.reset(rows, [seeds[r] for r in rows])
        return self._copies.observation.copy(), self._info()

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Step with ``actions [N]``: ``(obs, rewards, terminated, truncated, info)``, arrays ``[N]``.

        ``truncated`` is set when a copy's step count in its episode reaches ``task.max_steps`` (it may be set
        together with ``terminated``).
        """
        c = self._copies
        a = np.asarray(actions)
        if a.shape != (self.num_envs,) or not np.issubdtype(a.dtype, np.integer):
            raise InputError(
                "actions",
                f"expected {self.num_envs} integer actions [N], got shape {a.shape} dtype {a.dtype}",
            )
        if a.min() < 0 or a.max() >= NUM_ACTIONS:
            raise InputError("actions", f"expected actions in 0..{NUM_ACTIONS - 1}, got {a.min()}..{a.max()}")
        rewards, stepped = c.step(a.astype(np.intp, copy=False))
        c.truncated |= stepped & (c.elapsed >= self._task.max_steps)
        info = self._info()
        info["stepped"] = stepped
        return c.observation.copy(), rewards, c.terminated.copy(), c.truncated.copy(), info

    def _info(self) -> dict[str, Any]:
        c = self._copies
        return {
            "goal": c.goal.copy(),
            "state": c.position.copy(),
            "episode": c.episode.copy(),
            "elapsed_steps": c.elapsed.copy(),
        }

    def __repr__(self) -> str:
        task = self._task
        return f"GridWorldVectorEnv({task.maze.name!r}, variant={task.variant!r}, num_envs={self.num_envs})"


def _check_reset_mask(mask: object, n: int) -> np.ndarray:
    """Gymnasium's checks of ``options["reset_mask"]``: a bool ndarray ``[n]`` with at least one ``True``."""
    if not isinstance(mask, np.ndarray):
        raise TypeError(f"`options['reset_mask']` must be a numpy array, got {type(mask)}")
    if mask.shape != (n,):
        raise ConfigError("reset_mask", f"`options['reset_mask']` must have shape `({n},)`, got {mask.shape}")
    if mask.dtype != np.bool_:
        raise TypeError(f"`options['reset_mask']` must have `dtype=np.bool_`, got {mask.dtype}")
    if not mask.any():
        raise ConfigError("reset_mask", "`options['reset_mask']` must contain at least one True value")
    return mask
