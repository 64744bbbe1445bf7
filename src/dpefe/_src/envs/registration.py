"""The Gymnasium ids of the grid worlds, registered when :mod:`dpefe.envs` is imported.

``dpefe/Maze{11x11,21x21,31x31}{variant}-v0`` with the variants ``""`` (deterministic, fully observed),
``"-Stochastic"`` (paper noise), ``"-Reference"`` (the published code's noise), ``"-Stochastic-GoalChange"`` and
``"-Reference-GoalChange"`` (the goal moves every 10 episodes); each has the maze's time-out as
``max_episode_steps``, and ``gymnasium.make_vec`` gives the numpy vector env (``vector_entry_point``).
``dpefe/TMaze-v0`` is the T-maze (kwargs ``validity``, ``precision``; 4 steps), and ``dpefe/MiniGrid-...`` the
MiniGrid tasks as discrete ones (when minigrid is installed; see :mod:`dpefe._src.envs.minigrid`).
"""

from __future__ import annotations

from typing import Any

import gymnasium

from .grid import paper_task
from .maze import MAZE_NAMES, Maze
from .rules import PAPER_GOAL_CHANGE_EVERY, Noise
from .vector import GridWorldVectorEnv

__all__ = ["register_envs", "make_vector_env"]

_VARIANTS: tuple[tuple[str, dict[str, Any]], ...] = (
    ("", {}),
    ("-Stochastic", {"stochastic": True}),
    ("-Reference", {"stochastic": True, "noise": Noise.REFERENCE.value}),
    ("-Stochastic-GoalChange", {"stochastic": True, "goal_change_every": PAPER_GOAL_CHANGE_EVERY}),
    (
        "-Reference-GoalChange",
        {"stochastic": True, "noise": Noise.REFERENCE.value, "goal_change_every": PAPER_GOAL_CHANGE_EVERY},
    ),
)


def make_vector_env(
    maze: str | Maze = "maze-11x11", num_envs: int = 1, *, max_episode_steps: int | None = None, **task: Any
) -> GridWorldVectorEnv:
    """``num_envs`` copies of ``paper_task(maze, **task)``, truncated after ``max_episode_steps`` (or ``max_steps``;
    default the maze's time-out); the ``vector_entry_point`` of the registered ids."""
    if max_episode_steps is not None:
        task["max_steps"] = max_episode_steps
    return GridWorldVectorEnv(paper_task(maze, **task), num_envs)


def make_tmaze(validity: float = 1.0, precision: float = 3.0, render_mode: str | None = None):
    """One copy of the T-maze (the entry point of ``dpefe/TMaze-v0``); the time limit is the registry's."""
    from .tabular import TabularEnv
    from .tmaze import tmaze_task

    return TabularEnv(tmaze_task(validity, precision=precision), render_mode=render_mode)


def register_envs() -> tuple[str, ...]:
    """Register every id (once) and return them."""
    from .minigrid import register_minigrid_envs

    if "dpefe/TMaze-v0" not in gymnasium.registry:
        gymnasium.register(
            id="dpefe/TMaze-v0", entry_point="dpefe._src.envs.registration:make_tmaze", max_episode_steps=4
        )
    ids = ["dpefe/TMaze-v0", *register_minigrid_envs()]
    for name in MAZE_NAMES:
        size = name.removeprefix("maze-")
        for suffix, kwargs in _VARIANTS:
            env_id = f"dpefe/Maze{size}{suffix}-v0"
            ids.append(env_id)
            if env_id not in gymnasium.registry:
                gymnasium.register(
                    id=env_id,
                    entry_point="dpefe._src.envs.gym_env:GridWorldEnv",
                    vector_entry_point="dpefe._src.envs.registration:make_vector_env",
                    max_episode_steps=paper_task(name, **kwargs).max_steps,
                    kwargs={"maze": name, **kwargs},
                )
    return tuple(ids)
