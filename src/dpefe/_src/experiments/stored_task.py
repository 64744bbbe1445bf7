"""The task of a stored experiment, rebuilt from the configuration the store keeps, and its optimum.

The store keeps each experiment's task settings (:meth:`~dpefe._src.experiments.config.Experiment.task_config`):
a maze's every setting, and for the other tasks their name, options, time-out and a ``content`` digest of their
numbers. A task rebuilt from them is the one that ran when its digest is the stored one; a model file or a task
given in Python (stored by name only) cannot be rebuilt, and neither can a task whose numbers have changed since
(another Gymnasium version, say).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from ..envs.optimum import Optimum, task_optimum
from ..envs.task import Task
from .store import ResultsStore

__all__ = ["stored_task", "stored_optimum"]


def stored_task(config: Mapping[str, Any]) -> Task | None:
    """The task an experiment ran, from its stored configuration ``config``, or None where it cannot be rebuilt
    (see the module docstring)."""
    from ..envs.kinds import make_task
    from ..envs.maze import MAZE_NAMES

    env = config.get("env")
    try:
        if env in MAZE_NAMES:
            return _maze_task(config)
        options = {**(config.get("options") or {})}
        if "precision" in config:
            options.setdefault("precision", config["precision"])
        task = make_task(env, options, max_steps=config.get("max_steps"))
    except (KeyError, ValueError, TypeError, ImportError):  # a setting missing, a name it cannot build (a file's)
        return None
    return task if task.describe().get("content") == config.get("content") else None


def _maze_task(config: Mapping[str, Any]) -> Task:
    from ..envs.grid import GridTask
    from ..envs.maze import load_maze

    variant = config["variant"]
    return GridTask(
        load_maze(config["env"]),
        config["goal"],
        stochastic=variant != "deterministic",
        noise="paper" if variant == "deterministic" else variant,
        goal_reward=config["goal_reward"],
        step_penalty=config["step_penalty"],
        max_steps=config["max_steps"],
        goal_change_every=config.get("goal_change_every"),
        slip=config["slip"],
        observation_noise=config["observation_noise"],
    )


def stored_optimum(store: ResultsStore, experiment: str) -> Optimum | None:
    """The optimum (:func:`~dpefe._src.envs.optimum.task_optimum`) of the task ``experiment`` ran, or None where
    the task has no exact model or cannot be rebuilt."""
    task = stored_task(store.experiment_config(experiment) or {})
    return None if task is None else task_optimum(task)
