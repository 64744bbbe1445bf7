"""What ``dpefe run`` asks for, resolved into experiments in one construction each: a named experiment of the
paper, a TOML file, or a task and agents; the command line's fields and ``--set`` settings applied to each."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from ..errors import ConfigError
from .catalogue import CATALOGUE, paper_experiments
from .config import Experiment, load_toml

__all__ = ["requested_experiments"]


def requested_experiments(
    experiment: str | None,
    *,
    task: Mapping[str, Any],
    fields: Mapping[str, Any],
    settings: Sequence[str] = (),
) -> list[Experiment]:
    """The experiments asked for.

    Args:
        experiment: ``paper/NAME``, a TOML file, or None for a task and agents given by ``task``.
        task: the task and agents given (``env``, ``stochastic``, ``noise``, ``goal_change_every``, ``agents``,
            ``model``, ``env_options``; the options of an option given by name, e.g. ``"goal-change"``, are
            refused with a named experiment, which fixes its task).
        fields: fields replacing each experiment's (``preset``, ``seeds``, ``episodes``, ``name``, ...).
        settings: ``field=value`` or ``agent.option=value`` settings (``--set``), applied after ``fields``.
    Raises:
        ConfigError: naming the option or field.
    """
    if experiment is None:
        given = {"env": "maze-11x11", "stochastic": False, "noise": "paper", "agents": ("dpefe",), **task}
        experiments = [Experiment.from_mapping(given)]
    elif task:
        option = next(iter(task))
        raise ConfigError(option, f"is fixed by {experiment}; use --set to change a field")
    elif experiment in CATALOGUE:
        experiments = paper_experiments(experiment, fields.get("preset") or "paper")
    elif experiment.endswith(".toml") or Path(experiment).is_file():
        experiments = load_toml(experiment)
    else:
        raise ConfigError("experiment", f"{experiment!r} is neither a named experiment nor a TOML file")
    if "name" in fields and len(experiments) > 1:
        raise ConfigError("name", f"{experiment} holds {len(experiments)} experiments; --name names one")
    return [e.with_settings(settings, **fields) for e in experiments]
