"""The kinds of task an experiment names by its ``env``, listed once (:data:`ENV_KINDS`), and the one factory that
builds each of them (:func:`make_task`).

=====================  ===============================================================================
``env``                the task
=====================  ===============================================================================
``maze-11x11`` ...     a grid world of the paper (:class:`~dpefe.GridTask`; ``stochastic``, ``noise``, ...)
``tmaze``              the T-maze (:mod:`dpefe._src.envs.tmaze`; options ``validity``, ``precision``)
``gym:ID``             a Gymnasium id with discrete spaces (:class:`~dpefe.GymTask`; options go to
                       ``gymnasium.make``, plus ``precision``)
``model:FILE.npz``     your own POMDP (arrays ``A``, ``B``, ``D``, ``C`` or ``log_C``, ``goals``, optional
                       ``terminal`` and ``rewards``), simulated as the world (:meth:`~dpefe.TabularTask.from_file`)
a ``TabularTask``      the same from Python (:data:`GIVEN_TASK`)
=====================  ===============================================================================

Each kind (:class:`EnvKind`) says what an experiment may set of it (the settings and options its task is built
from, whether the reference preset applies) and builds its task. ``--env``'s help, ``dpefe list`` and the refusal
of an unknown ``env`` read :data:`ENV_KINDS`.
"""

from __future__ import annotations

import dataclasses
import functools
import json
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .. import checks
from ..errors import ConfigError
from .maze import MAZE_NAMES
from .task import Task

__all__ = ["EnvKind", "ENV_KINDS", "GIVEN_TASK", "env_kind", "env_names", "name_of_env", "make_task"]


@dataclass(frozen=True)
class EnvKind:
    """One kind of ``env``.

    Attributes:
        names: how ``env`` names it, as ``--env``'s help and ``dpefe list`` show it (``"gym:ID"`` stands for
            ``prefix`` and an id).
        summary: one line on it, for ``dpefe list``.
        build: ``build(env, options, max_steps, **settings) -> Task``, the task of ``env`` (``max_steps`` None:
            the task's own time-out).
        prefix: for a family of names, what starts each (``"gym:"``: ``env`` is the prefix and an id after it);
            None: ``env`` is one of ``names``.
        settings: the keyword arguments of ``build`` besides ``max_steps`` (the mazes' ``stochastic``, ``noise``,
            ``goal_change_every``, ``step_penalty``); an experiment passes its fields of these names, which the
            other kinds leave at their defaults.
        options: the ``env_options`` it takes (None: any, judged when the task is built).
        reference_preset: whether the published code has agents for it (``preset="reference"``).
        details: one line on one of ``names``, after ``summary`` in ``dpefe list`` (the mazes: their paper settings).
    """

    names: tuple[str, ...]
    summary: str
    build: Callable[..., Task]
    prefix: str | None = None
    settings: tuple[str, ...] = ()
    options: tuple[str, ...] | None = ()
    reference_preset: bool = False
    details: Callable[[str], str] | None = None

    def matches(self, env: str) -> bool:
        """Whether ``env`` names a task of this kind."""
        if self.prefix is None:
            return env in self.names
        return env.startswith(self.prefix) and len(env) > len(self.prefix)

    def line(self, name: str) -> str:
        """One line on ``name``, one of ``names``, as ``dpefe list`` prints it."""
        return self.summary if self.details is None else f"{self.summary}: {self.details(name)}"

    def check_options(self, env: object, options: Mapping[str, Any]) -> None:
        """Refuse, naming it, an option in ``options`` that ``env``, of this kind, does not take."""
        if self.options is None:
            return
        unknown = sorted(set(options) - set(self.options))
        if not unknown:
            return
        if not self.options:
            instead = f" (use {', '.join(self.settings)})" if self.settings else ""
            raise ConfigError("env_options", f"{name_of_env(env)} takes no options{instead}")
        known = ", ".join(self.options)
        raise ConfigError(f"env_options.{unknown[0]}", f"not an option of {name_of_env(env)} ({known})")


def make_task(env: object, options: Mapping[str, Any], *, max_steps: int | None = None, **settings: Any) -> Task:
    """The task of ``env`` (a name of :data:`ENV_KINDS`, or a :class:`~dpefe.TabularTask`), built by its kind from
    its ``options`` (as :meth:`EnvKind.check_options` passes them; an experiment checks them when it is made), the
    ``settings`` it is built from (:attr:`EnvKind.settings`, e.g. ``stochastic=True`` for a maze) and the time-out
    ``max_steps`` (None: the task's own)."""
    return env_kind(env).build(env, options, max_steps, **settings)


def env_kind(env: object) -> EnvKind:
    """The kind of ``env``: the entry of :data:`ENV_KINDS` that names it, or :data:`GIVEN_TASK` for a
    :class:`~dpefe.TabularTask`.

    Raises:
        ConfigError: ``field="env"`` for anything else, listing the kinds.
    """
    if isinstance(env, str):
        for kind in ENV_KINDS:
            if kind.matches(env):
                return kind
    else:
        from .tabular import TabularTask  # imports gymnasium, so not when the command line starts

        if isinstance(env, TabularTask):
            return GIVEN_TASK
    raise ConfigError("env", f"unknown environment {env!r}; known: {env_names()} or a TabularTask")


def env_names() -> str:
    """Every name of :data:`ENV_KINDS`, in its order: ``maze-11x11, ..., tmaze, gym:ID, model:FILE.npz``."""
    return ", ".join(name for kind in ENV_KINDS for name in kind.names)


def name_of_env(env: object) -> str:
    """``env`` as messages name it: the name itself, or ``"a TabularTask"``."""
    return env if isinstance(env, str) else f"a {type(env).__name__}"


# ------------------------------------------------------------------------------------------- builders


def _built_once(build: Callable[[str, dict, int | None], Task]) -> Callable[..., Task]:
    """``build(env, options, max_steps)``, made once per process for each ``env``, ``options``, ``max_steps`` and
    ``version`` (a Gymnasium id reads its ``P`` once; ``version`` tells a model file's contents apart)."""

    @functools.lru_cache(maxsize=32)
    def cached(env: str, options_json: str, max_steps: int | None, version: object) -> Task:
        return build(env, json.loads(options_json), max_steps)

    @functools.wraps(build)
    def built(env: str, options: Mapping[str, Any], max_steps: int | None, *, version: object = None) -> Task:
        return cached(env, json.dumps(dict(options), sort_keys=True), max_steps, version)

    return built


def _maze(env: str, options: Mapping[str, Any], max_steps: int | None, **settings: Any) -> Task:
    from .grid import paper_task

    return paper_task(env, max_steps=max_steps, **settings)


def _maze_details(name: str) -> str:
    from .grid import paper_task

    t = paper_task(name)
    return f"{t.num_states} free cells, goal {t.goal}, step penalty {t.step_penalty:g}, time-out {t.max_steps}"


@_built_once
def _tmaze(env: str, options: dict, max_steps: int | None) -> Task:
    from .tmaze import tmaze_task

    return tmaze_task(**options, **({} if max_steps is None else {"max_steps": max_steps}))


@_built_once
def _gym(env: str, options: dict, max_steps: int | None) -> Task:
    from .gym_tasks import GymTask

    return GymTask(env.removeprefix("gym:"), options, max_steps=max_steps)


def _model_file(env: str, options: Mapping[str, Any], max_steps: int | None) -> Task:
    """The file read once per process for each of its versions: a file edited in place is a new task."""
    path = Path(env.removeprefix("model:"))
    try:
        stat = path.stat()
        version = (stat.st_mtime_ns, stat.st_size)
    except OSError:
        version = None  # TabularTask.from_file says what is wrong with the path
    return _read_model_file(env, options, max_steps, version=version)


@_built_once
def _read_model_file(env: str, options: dict, max_steps: int | None) -> Task:
    from .tabular import TabularTask

    return TabularTask.from_file(env.removeprefix("model:"), max_steps=max_steps)


def _given_task(env: Any, options: Mapping[str, Any], max_steps: int | None) -> Task:
    """A :class:`~dpefe.TabularTask` as given, or with the time-out ``max_steps``."""
    if max_steps is None:
        return env
    return dataclasses.replace(env, max_steps=checks.whole_number("max_steps", max_steps, low=1, high=10**9))


#: The kinds of ``env``, the mazes first: the one list that ``--env``'s help, ``dpefe list`` and the refusal of an
#: unknown ``env`` read.
ENV_KINDS: tuple[EnvKind, ...] = (
    EnvKind(
        MAZE_NAMES,
        "a grid world of the paper",
        _maze,
        settings=("stochastic", "noise", "goal_change_every", "step_penalty"),
        reference_preset=True,
        details=_maze_details,
    ),
    EnvKind(
        ("tmaze",),
        "the T-maze: a hidden context, a cue of --env-option validity=V (default 1)",
        _tmaze,
        options=("validity", "precision"),
    ),
    EnvKind(
        ("gym:ID",),
        "a Gymnasium id with discrete spaces (FrozenLake-v1, CliffWalking-v1, Taxi-v4, MiniGrid-...)",
        _gym,
        prefix="gym:",
        options=None,
    ),
    EnvKind(
        ("model:FILE.npz",),
        "your own POMDP from the arrays of FILE.npz (A, B, D, C or log_C, goals, ...)",
        _model_file,
        prefix="model:",
    ),
)

#: The kind of a :class:`~dpefe.TabularTask` given as ``env`` in Python.
GIVEN_TASK = EnvKind((), "your own POMDP as the world, given in Python", _given_task)
