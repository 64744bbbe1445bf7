"""The engine both grid-world environments run on: the state of N copies of a task and their steps.

Each copy owns one row of a :class:`~dpefe._src.seeds.UniformStreams`, seeded from that copy's own seed, and draws
a fixed number of uniforms per reset (3: goal change, start cell, first observation) and per step (2: move,
observation). A copy's trajectory therefore depends only on its own seed and its own actions and resets, never on
the other copies of the batch. Steps run as a compiled kernel (:mod:`dpefe._src.kernels.grid`) of the rules of
:func:`dpefe._src.envs.rules.step_cells`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from .. import checks
from ..errors import InputError
from ..kernels.records import CopyState
from ..seeds import UniformStreams
from .rules import outcome_tables, sample_new_goals, sample_start_cells, start_observations

if TYPE_CHECKING:
    from .grid import GridTask

__all__ = ["GridCopies", "TrueModel", "check_seed", "restart_streams"]

#: Uniforms each copy draws per reset and per step.
RESET_DRAWS, STEP_DRAWS = 3, 2


def check_seed(seed: object) -> int | None:
    """``None`` or a whole number ``>= 0`` (as ``int``); ConfigError(``"seed"``) otherwise."""
    if seed is None:
        return None
    return checks.whole_number("seed", seed)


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
    def A(self) -> np.ndarray:
        """True likelihood ``[O, S]`` (raises ConfigError in the reference noise model)."""
        return self._task.likelihood()

    @property
    def B(self) -> np.ndarray:
        """True transitions ``[S, S, U]``."""
        return self._task.transition_matrix()

    @property
    def D(self) -> np.ndarray:
        """True initial-state prior ``[S]`` for the task's goal (starts avoid the current goal)."""
        return self._task.initial_prior()

    @property
    def observation_kernel(self) -> np.ndarray:
        """``[O, S, U]``: ``P(o | s_new, u)``."""
        return self._task.observation_kernel()


def restart_streams(copies, rows: np.ndarray, seeds: Sequence[int | None]) -> np.ndarray:
    """The stream part of a reset of ``rows`` of ``copies`` (an engine with ``streams``, ``seeds`` and ``n``): a
    copy with a seed, or every copy at the first reset (which must reset them all), restarts its stream from that
    seed (fresh entropy for ``None``); the others continue. Returns the rows restarted."""
    if copies.streams is None and rows.size != copies.n:
        raise InputError("reset_mask", "the first reset must reset every copy (call reset() without a mask)")
    fresh = copies.streams is None
    restart = [i for i, s in enumerate(seeds) if s is not None or fresh]
    restart_rows = rows[restart]
    if restart:
        restart_seeds = [_fresh_seed() if seeds[i] is None else seeds[i] for i in restart]
        if copies.streams is None:
            copies.streams = UniformStreams(restart_seeds)  # all rows, in order
        else:
            copies.streams.reseed(restart_rows, restart_seeds)
        for r, s in zip(restart_rows, restart_seeds, strict=True):
            copies.seeds[r] = s
    return restart_rows


class GridCopies:
    """The state of N copies of a task: positions, goals, episode counters, step counts, random streams.

    No time limit: the caller truncates (``truncated``) and may freeze copies. Shared by the vector and the
    single-copy environments, so both follow the same rules with the same draws.
    """

    def __init__(self, task: GridTask, n: int) -> None:
        t = outcome_tables(task)
        self.tables = tuple(np.ascontiguousarray(x) for x in (t.move_p, t.move_s, t.obs_p, t.obs_s))
        self.on_observation = bool(t.terminate_on_observation)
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

    @property
    def state(self) -> CopyState:
        """The copies' arrays, which the compiled steps update in place."""
        return CopyState(self.position, self.observation, self.goal, self.terminated, self.truncated, self.elapsed)

    def reset(self, rows: np.ndarray, seeds: Sequence[int | None]) -> None:
        """Start a new episode in copies ``rows [k]`` (sorted, distinct); ``seeds [k]`` (``None``: continue).

        A copy with a seed (or never seeded) restarts from scratch: its stream is reseeded, its episode
        counter restarts at 0 and its goal is the task's. Otherwise its stream and episode counter continue.
        """
        task = self.task
        restarted = restart_streams(self, rows, seeds)
        self.episode[restarted] = -1
        self.goal[restarted] = task.goal
        self.episode[rows] += 1
        u = self.streams.draw(rows, size=RESET_DRAWS)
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
        stepped = ~(self.terminated | self.truncated)
        active = np.flatnonzero(stepped)
        rewards = np.zeros(self.n)
        if active.size:
            from ..kernels.grid import step_copies  # numba is imported on first use

            u = self.streams.draw(active, size=STEP_DRAWS)
            step_copies(self.tables, self.on_observation, active, actions, u, self.state)
            self.elapsed[active] += 1
            task = self.task
            rewards[active] = np.where(self.terminated[active], task.goal_reward, task.step_penalty)
        return rewards, stepped

    def info(self) -> dict[str, np.ndarray]:
        """``goal``, ``state`` (true positions), ``episode`` and ``success`` (an episode ends only at the goal)."""
        return {
            "goal": self.goal.copy(),
            "state": self.position.copy(),
            "episode": self.episode.copy(),
            "success": self.terminated.copy(),
        }
