"""The single-copy Gymnasium environment of a grid-world task.

It runs the same rules and the same random draws as one copy of :class:`~dpefe.envs.GridWorldVectorEnv`:
``reset(seed=s)`` here gives the trajectory of a vector copy seeded with ``s``. The environment has no time limit
of its own; the registered ids (``dpefe/Maze11x11-v0`` ...) add the paper's time-outs with Gymnasium's
``TimeLimit``.
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from .. import checks
from ..errors import ConfigError, InputError
from .engine import GridCopies, TrueModel, check_seed
from .grid import GridTask, paper_task
from .maze import Maze
from .picture import maze_picture
from .rules import NUM_ACTIONS, Noise

__all__ = ["GridWorldEnv"]

_PAPER_ARGUMENTS = {
    "maze": "maze-11x11",
    "stochastic": False,
    "noise": Noise.PAPER,
    "goal": None,
    "goal_change_every": None,
    "step_penalty": None,
    "max_steps": None,
}


class GridWorldEnv(TrueModel, gymnasium.Env[int, int]):
    """A grid-world task as a ``gymnasium.Env``: observations ``Discrete(S)``, actions ``Discrete(4)``.

    Args:
        maze, stochastic, noise, goal, goal_change_every, step_penalty, max_steps: as :func:`paper_task`.
        task: a ready :class:`GridTask` instead (then give none of the arguments above).
        render_mode: ``None``, ``"ansi"`` (a text picture: ``#`` wall, ``.`` free, ``G`` goal, ``A`` agent,
            ``@`` agent on the goal) or ``"rgb_array"`` (``[H, W, 3]`` uint8: walls dark grey, free cells light,
            the goal green, the agent a blue disc; :func:`~dpefe._src.envs.picture.maze_picture`).

    ``task.max_steps`` is not enforced here (the registered time limit is). ``info`` holds ``"goal"``,
    ``"state"`` (the true position, for analysis and tests, not for agents) and ``"episode"``. Stepping after
    the episode ended, without a reset, leaves everything as it is and returns reward 0 (as a frozen vector
    copy).
    """

    metadata = {"render_modes": ["ansi", "rgb_array"], "render_fps": 4}

    def __init__(
        self,
        maze: str | Maze = "maze-11x11",
        *,
        stochastic: bool = False,
        noise: Noise | str = Noise.PAPER,
        goal: int | None = None,
        goal_change_every: int | None = None,
        step_penalty: float | None = None,
        max_steps: int | None = None,
        task: GridTask | None = None,
        render_mode: str | None = None,
    ) -> None:
        given = {
            "maze": maze,
            "stochastic": stochastic,
            "noise": noise,
            "goal": goal,
            "goal_change_every": goal_change_every,
            "step_penalty": step_penalty,
            "max_steps": max_steps,
        }
        if task is None:
            task = paper_task(**given)  # type: ignore[arg-type]
        elif not isinstance(task, GridTask):
            raise ConfigError("task", f"expected a GridTask, got {type(task).__name__}")
        else:
            extra = [k for k, v in given.items() if v != _PAPER_ARGUMENTS[k]]
            if extra:
                raise ConfigError("task", f"give either a task or paper_task arguments, not both (got {extra[0]})")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ConfigError("render_mode", f"expected None, 'ansi' or 'rgb_array', got {render_mode!r}")
        self._task = task
        self._copies = GridCopies(task, 1)
        self.render_mode = render_mode
        self.observation_space = spaces.Discrete(task.num_observations)
        self.action_space = spaces.Discrete(NUM_ACTIONS)

    # -- the API ------------------------------------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[int, dict[str, Any]]:
        """Start an episode; a seed restarts the random stream, the episode counter and the goal."""
        seed = check_seed(seed)
        super().reset(seed=seed)
        if seed is None and not self._copies.started:
            # an unseeded first reset uses Gymnasium's random seed, which env.np_random_seed reports
            seed = self.np_random_seed
        self._copies.reset(np.arange(1), [seed])
        return int(self._copies.observation[0]), self._info()

    def step(self, action: int) -> tuple[int, float, bool, bool, dict[str, Any]]:
        """One step: ``(observation, reward, terminated, truncated=False, info)``."""
        c = self._copies
        if isinstance(action, np.ndarray) and action.shape == ():
            action = action.item()
        if not checks.is_whole(action) or not 0 <= action < NUM_ACTIONS:
            raise InputError("action", f"expected an integer in 0..{NUM_ACTIONS - 1}, got {action!r}")
        rewards, _ = c.step(np.array([action], dtype=np.intp))
        return int(c.observation[0]), float(rewards[0]), bool(c.terminated[0]), False, self._info()

    def render(self) -> str | np.ndarray | None:  # type: ignore[override]
        """The picture of the maze, goal and agent in the render mode: ``"ansi"`` text, ``"rgb_array"``
        ``[H, W, 3]`` uint8 (row 0 at the top); ``None`` without a render mode. Before the first reset: the maze and
        the goal without the agent."""
        if self.render_mode is None:
            gymnasium.logger.warn("render() was called without a render_mode; use render_mode='ansi' or 'rgb_array'")
            return None
        maze = self._task.maze
        c = self._copies
        goal = int(c.goal[0]) if c.started else self._task.goal
        here = int(c.position[0]) if c.started else None
        if self.render_mode == "rgb_array":
            return maze_picture(maze, goal).image(here)
        grid = np.where(maze.walls, "#", ".").astype("<U1")
        grid[maze.cell_of(goal)] = "G"
        if here is not None:
            grid[maze.cell_of(here)] = "@" if here == goal else "A"
        return "\n".join("".join(row) for row in grid) + "\n"

    def _info(self) -> dict[str, Any]:
        c = self._copies
        return {"goal": int(c.goal[0]), "state": int(c.position[0]), "episode": int(c.episode[0])}
