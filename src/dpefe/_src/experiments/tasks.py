"""The tasks an experiment runs on, by name: the paper's mazes, the T-maze, Gymnasium ids and your own model.

=====================  ===============================================================================
``env``                the task
=====================  ===============================================================================
``maze-11x11`` ...     a grid world of the paper (:class:`~dpefe.GridTask`; ``stochastic``, ``noise``, ...)
``tmaze``              the T-maze (:mod:`dpefe._src.envs.tmaze`; options ``validity``, ``precision``)
``gym:ID``             a Gymnasium id with discrete spaces (:class:`~dpefe._src.envs.gym_tasks.GymTask`; options
                       go to ``gymnasium.make``, plus ``precision``)
``model:FILE.npz``     your own POMDP (arrays ``A``, ``B``, ``D``, ``C`` or ``log_C``, ``goals``, optional
                       ``terminal`` and ``rewards``), simulated as the world (:class:`~dpefe.TabularTask`)
a ``TabularTask``      the same from Python
=====================  ===============================================================================

Every task offers what the runner and the agents need (:class:`~dpefe._src.envs.task.Task`).
"""

from __future__ import annotations

import functools
import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .. import checks
from ..envs.maze import MAZE_NAMES
from ..envs.task import Task
from ..errors import ConfigError
from ..model import GenerativeModel

__all__ = ["make_task", "is_maze", "load_model_task", "ENV_KINDS", "env_names"]

#: The kinds of ``env`` besides the mazes (``MAZE_NAMES``), each with one line on it: the one list that
#: ``--env``'s help, ``dpefe list`` and the refusal of an unknown ``env`` read.
ENV_KINDS: dict[str, str] = {
    "tmaze": "the T-maze: a hidden context, a cue of --env-option validity=V (default 1)",
    "gym:ID": "a Gymnasium id with discrete spaces (FrozenLake-v1, CliffWalking-v1, Taxi-v4, MiniGrid-...)",
    "model:FILE.npz": "your own POMDP from the arrays of FILE.npz (A, B, D, C or log_C, goals, ...)",
}


def env_names() -> str:
    """Every kind of ``env``, the mazes first: ``maze-11x11, ..., tmaze, gym:ID, model:FILE.npz``."""
    return ", ".join((*MAZE_NAMES, *ENV_KINDS))


def is_maze(env: object) -> bool:
    return isinstance(env, str) and env in MAZE_NAMES


def check_env(env: object) -> None:
    """Refuse an ``env`` that names no task (one line naming the field)."""
    from ..envs.tabular import TabularTask

    if isinstance(env, TabularTask) or is_maze(env) or env == "tmaze":
        return
    if isinstance(env, str) and (env.startswith("gym:") and len(env) > 4 or env.startswith("model:")):
        return
    raise ConfigError("env", f"unknown environment {env!r}; known: {env_names()} or a TabularTask")


def make_task(env: object, options: Mapping[str, Any], *, max_steps: int | None) -> Task:
    """The task ``env`` names (not a maze: :meth:`Experiment.task` builds those), with its ``options``."""
    from ..envs.tabular import TabularTask

    if isinstance(env, TabularTask):
        if options:
            raise ConfigError("env_options", "a TabularTask takes no options")
        return env if max_steps is None else _with_max_steps(env, max_steps)
    version = None
    if isinstance(env, str) and env.startswith("model:"):  # a file edited in place is a new task
        try:
            stat = Path(env.removeprefix("model:")).stat()
            version = (stat.st_mtime_ns, stat.st_size)
        except OSError:
            pass  # load_model_task says what is wrong with the path
    return _named_task(str(env), json.dumps(dict(options), sort_keys=True), max_steps, version)


@functools.lru_cache(maxsize=32)
def _named_task(env: str, options_json: str, max_steps: int | None, version: object = None) -> Task:
    """Tasks are built once per process (a Gymnasium id reads its ``P`` once); ``version`` tells a model file's
    contents apart."""
    options = json.loads(options_json)
    if env == "tmaze":
        from ..envs.tmaze import tmaze_task

        unknown = set(options) - {"validity", "precision"}
        if unknown:
            raise ConfigError(f"env_options.{sorted(unknown)[0]}", "not an option of tmaze (validity, precision)")
        return tmaze_task(**options, **({} if max_steps is None else {"max_steps": max_steps}))
    if env.startswith("gym:"):
        from ..envs.gym_tasks import GymTask

        return GymTask(env[4:], options, max_steps=max_steps)
    if options:
        raise ConfigError("env_options", f"{env} takes no options")
    return load_model_task(env.removeprefix("model:"), max_steps=max_steps)


def _with_max_steps(task: Any, max_steps: int) -> Any:
    import dataclasses

    return dataclasses.replace(task, max_steps=checks.whole_number("max_steps", max_steps, low=1, high=10**9))


def load_model_task(path: str | Path, *, max_steps: int | None = None) -> Task:
    """A :class:`~dpefe.TabularTask` from an ``.npz`` file of arrays ``A``, ``B``, ``D`` (optional), ``C`` or
    ``log_C`` (optional), ``goals`` (state indices), optional ``terminal`` (default: the goals), ``rewards``
    ``[S]`` (default: 1 at a goal) and ``max_steps`` (default 100)."""
    import zipfile

    from ..envs.tabular import TabularTask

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
        raise ConfigError("max_steps", f"the model file {path} holds max_steps {stored.tolist()!r}, not a whole number")
    steps = checks.whole_number("max_steps", max_steps if max_steps is not None else stored.item(), low=1, high=10**9)
    terminal = arrays.get("terminal")
    return TabularTask.create(
        model,
        goals=arrays.get("goals", np.zeros(0, dtype=int)).tolist(),
        terminal=None if terminal is None else terminal.tolist(),
        rewards=arrays.get("rewards"),
        max_steps=steps,
        name=path.stem,
    )
