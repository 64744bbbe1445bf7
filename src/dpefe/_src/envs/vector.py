"""N independent copies of a task stepped at once (Gymnasium's vector-env API, autoreset disabled).

:class:`CopiesVectorEnv` is the API over an engine holding the state of N copies (:class:`Copies`): the grid
worlds' :class:`~dpefe._src.envs.engine.GridCopies`, the tabular POMDPs' and Gymnasium environments' copies. A
copy's trajectory depends only on its own seed, actions and resets, never on the other copies of the batch.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, Protocol

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from .. import checks
from ..errors import ConfigError, InputError
from .engine import GridCopies, TrueModel, check_seed
from .maze import Maze
from .rules import NUM_ACTIONS

if TYPE_CHECKING:
    from .grid import GridTask

__all__ = ["CopiesVectorEnv", "Copies", "GridWorldVectorEnv", "parse_seeds"]


class Copies(Protocol):
    """The state of N copies an engine steps: ``observation, terminated, truncated, success, elapsed [N]``."""

    observation: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    elapsed: np.ndarray
    seeds: list[int | None]

    def reset(self, rows: np.ndarray, seeds: Sequence[int | None]) -> None: ...

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...

    def info(self) -> dict[str, np.ndarray]: ...


class CopiesVectorEnv(gymnasium.vector.VectorEnv):
    """``num_envs`` independent copies of a task, stepped together.

    Autoreset is disabled (``metadata["autoreset_mode"] = AutoresetMode.DISABLED``): reset the copies that
    ended with ``reset(options={"reset_mask": mask})``. A copy that ended and is stepped again without a reset
    is frozen: its observation and state stay, its reward is 0, its ``terminated``/``truncated`` flags stay
    ``True``, and it draws no random number (``info["stepped"]`` says which copies moved), so a runner can
    keep stepping a batch whose copies finish at different times.

    Seeds (``reset(seed=...)``): ``None`` continues each copy's stream (copies never seeded get fresh
    entropy); an ``int`` ``s`` seeds copy ``i`` with ``s + i``; a list gives one seed (or ``None``) per copy.
    With a ``reset_mask`` only the masked copies reset, and only their seeds are used.

    ``info`` holds the engine's entries (e.g. ``"state" [N]``, the true states, for analysis and tests, not for
    agents), ``"elapsed_steps" [N]``, ``"success" [N]`` (the episode reached its goal) and after a step
    ``"stepped" [N]``. Observations ``[N]`` int64, actions ``[N]`` ints; rewards ``[N]`` float64.
    """

    #: Ended copies stay as they are until reset (the runner need not reset the copies of finished runs).
    freezes_ended_copies = True

    def __init__(self, copies: Copies, num_envs: int, num_obs: int, num_actions: int, max_steps: int | None) -> None:
        self.num_envs = num_envs
        self.copies = copies
        self.max_steps = max_steps
        self.metadata = {"autoreset_mode": AutoresetMode.DISABLED, "render_modes": []}
        self.render_mode = None
        self.single_observation_space = spaces.Discrete(num_obs)
        self.single_action_space = spaces.Discrete(num_actions)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)

    @property
    def seeds(self) -> tuple[int | None, ...]:
        """The seed each copy was last restarted with (``None`` before the first reset)."""
        return tuple(self.copies.seeds)

    def reset(
        self,
        *,
        seed: int | Sequence[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset all copies, or those of ``options["reset_mask"]`` (bool ``[N]``): ``(obs [N], info)``."""
        n = self.num_envs
        seeds = parse_seeds(seed, n)
        if options is not None and not isinstance(options, dict):
            raise ConfigError("options", f"expected a dict or None, got {type(options).__name__}")
        if options is not None and "reset_mask" in options:
            rows = np.flatnonzero(_check_reset_mask(options["reset_mask"], n))
        else:
            rows = np.arange(n)
            if checks.is_whole(seed):
                super().reset(seed=int(seed))  # type: ignore[call-overload]
        self.copies.reset(rows, [seeds[r] for r in rows])
        return self.copies.observation.copy(), self._info()

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Step with ``actions [N]``: ``(obs, rewards, terminated, truncated, info)``, arrays ``[N]``.

        ``truncated`` is set when a copy's step count in its episode reaches the time-out (it may be set
        together with ``terminated``).
        """
        c = self.copies
        a = np.asarray(actions)
        if a.shape != (self.num_envs,) or not np.issubdtype(a.dtype, np.integer):
            raise InputError(
                "actions",
                f"expected {self.num_envs} integer actions [N], got shape {a.shape} dtype {a.dtype}",
            )
        U = self.single_action_space.n
        if a.min() < 0 or a.max() >= U:
            raise InputError("actions", f"expected actions in 0..{U - 1}, got {a.min()}..{a.max()}")
        rewards, stepped = c.step(a.astype(np.intp, copy=False))
        if self.max_steps is not None:
            c.truncated |= stepped & (c.elapsed >= self.max_steps)
        info = self._info()
        info["stepped"] = stepped
        return c.observation.copy(), rewards, c.terminated.copy(), c.truncated.copy(), info

    def _info(self) -> dict[str, Any]:
        return {**self.copies.info(), "elapsed_steps": self.copies.elapsed.copy()}

    def close_extras(self, **kwargs: Any) -> None:
        close = getattr(self.copies, "close", None)
        if close is not None:
            close()


class GridWorldVectorEnv(TrueModel, CopiesVectorEnv):
    """``num_envs`` independent copies of a :class:`~dpefe.GridTask`, stepped together (see
    :class:`CopiesVectorEnv`).

    A seeded copy restarts from scratch: stream, episode counter (0) and goal (the task's). ``info`` holds
    ``"goal" [N]`` (each copy's current goal), ``"state" [N]`` (the true positions), ``"episode" [N]`` (episode
    index since the copy was seeded), ``"elapsed_steps" [N]``, ``"success" [N]`` and after a step ``"stepped"``.
    ``truncated`` is set when a copy's step count in its episode reaches ``task.max_steps``.
    """

    def __init__(self, task: GridTask, num_envs: int) -> None:
        if not isinstance(getattr(task, "maze", None), Maze):  # what the copies need: a task on a maze
            raise ConfigError("task", f"expected a GridTask, got {type(task).__name__}")
        n = checks.whole_number("num_envs", num_envs, low=1)
        self._task = task
        super().__init__(GridCopies(task, n), n, task.num_observations, NUM_ACTIONS, task.max_steps)

    def __repr__(self) -> str:
        task = self._task
        return f"GridWorldVectorEnv({task.maze.name!r}, variant={task.variant!r}, num_envs={self.num_envs})"


def parse_seeds(seed: object, n: int) -> list[int | None]:
    """One seed (or ``None``) per copy from ``reset(seed=...)``: None, an int ``s`` (copy ``i`` gets ``s + i``)
    or a list of ``n``."""
    if seed is None:
        return [None] * n
    if checks.is_whole(seed):
        base = check_seed(seed)
        return [base + i for i in range(n)]  # type: ignore[operator]
    if isinstance(seed, list | tuple | np.ndarray):
        if len(seed) != n:
            raise ConfigError("seed", f"a list of seeds must have num_envs={n} entries, got {len(seed)}")
        return [check_seed(s) for s in seed]
    raise ConfigError("seed", f"expected None, an int or a list of {n} seeds, got {type(seed).__name__}")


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
