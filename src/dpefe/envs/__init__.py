"""The paper's grid worlds: mazes, task rules, a Gymnasium env and a numpy vector env.

The three mazes are the files published with the paper's code: 11x11 with 50 free cells (the paper's "100
states, 50 valid"), 21x21 with 209 (the paper says 204) and 31x31 with 470 (the paper says 497).

Importing this package registers, once, the Gymnasium ids ``dpefe/Maze{11x11,21x21,31x31}{variant}-v0`` with
the variants ``""`` (deterministic, fully observed), ``"-Stochastic"`` (paper noise), ``"-Reference"`` (the
published code's noise), ``"-Stochastic-GoalChange"`` and ``"-Reference-GoalChange"`` (the goal moves every 10
episodes); each has the maze's time-out as ``max_episode_steps``. The list is ``ENV_IDS``.
"""

from __future__ import annotations

from typing import Any

import gymnasium

from .gridworld import (
    ACTION_NAMES,
    EAST,
    NORTH,
    PAPER_GOAL_CHANGE_EVERY,
    SOUTH,
    WEST,
    GridTask,
    paper_task,
)
from .gym_env import GridWorldEnv
from .maze import MAZE_NAMES, Maze, load_maze
from .vector import GridWorldVectorEnv

__all__ = [
    "Maze",
    "load_maze",
    "MAZE_NAMES",
    "GridTask",
    "paper_task",
    "GridWorldEnv",
    "GridWorldVectorEnv",
    "ACTION_NAMES",
    "NORTH",
    "SOUTH",
    "EAST",
    "WEST",
    "make_vector_env",
    "ENV_IDS",
]

_ENTRY_POINT = "dpefe.envs.gym_env:GridWorldEnv"
_VARIANTS: tuple[tuple[str, dict[str, Any]], ...] = (
    ("", {}),
    ("-Stochastic", {"stochastic": True}),
    ("-Reference", {"stochastic": True, "noise": "reference"}),
    ("-Stochastic-GoalChange", {"stochastic": True, "goal_change_every": PAPER_GOAL_CHANGE_EVERY}),
    (
        "-Reference-GoalChange",
        {"stochastic": True, "noise": "reference", "goal_change_every": PAPER_GOAL_CHANGE_EVERY},
    ),
)


def make_vector_env(maze: str | Maze, num_envs: int, **paper_task_kwargs: Any) -> GridWorldVectorEnv:
    """``GridWorldVectorEnv(paper_task(maze, **paper_task_kwargs), num_envs)``."""
    return GridWorldVectorEnv(paper_task(maze, **paper_task_kwargs), num_envs)


def _register() -> tuple[str, ...]:
    ids = []
    for name in MAZE_NAMES:
        size = name.removeprefix("maze-")
        for suffix, kwargs in _VARIANTS:
            env_id = f"dpefe/Maze{size}{suffix}-v0"
            ids.append(env_id)
            if env_id not in gymnasium.registry:
                gymnasium.register(
                    id=env_id,
                    entry_point=_ENTRY_POINT,
                    max_episode_steps=paper_task(name, **kwargs).max_steps,
                    kwargs={"maze": name, **kwargs},
                )
    return tuple(ids)


#: The registered Gymnasium ids.
ENV_IDS: tuple[str, ...] = _register()
