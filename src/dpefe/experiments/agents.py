"""Building an agent for a grid-world task, by command-line name and preset.

Presets:

- ``"paper"`` (default): the paper's agents with this package's defaults — DPEFE and AIF (T = 1) learn ``B`` from
  a flat prior; in the stochastic paper variant they know the true likelihood ``A`` (the paper gives its agents no
  prior about ``B``, ``C`` and ``D`` only); elsewhere ``A = I``. DPEFE learns ``C`` on first reaching the goal.
- ``"reference"``: the published code's agents (SPEC §3), e.g. DPEFE told the goal from the start, one plan per
  episode, ``alpha = 1024``; Q-learning without terminal handling.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..agents import AGENTS, AIFT1Agent, CAIFAgent, DPEFEAgent, SIAgent
from ..agents.base import Agent
from ..envs.gridworld import GridTask
from ..errors import ConfigError

__all__ = ["build_agent", "PRESETS", "REFERENCE_E", "PLANNING_AGENTS"]

PRESETS = ("paper", "reference")

#: The published runs' Z-learning parameter ``e`` of AIF (T = 1), by maze (SPEC §3; 21x21 used 20000-40000).
REFERENCE_E = {"maze-11x11": 12000.0, "maze-21x21": 30000.0, "maze-31x31": 80000.0}
_REFERENCE_E_GOAL_CHANGE = {"maze-21x21": 40000.0, "maze-31x31": 40000.0}

_PLANNERS = (DPEFEAgent, AIFT1Agent, CAIFAgent, SIAgent)
#: Agents that plan over a horizon (``horizon=``, ``dpefe run --horizon``).
PLANNING_AGENTS = tuple(cls.name for cls in (DPEFEAgent, CAIFAgent, SIAgent))


def build_agent(
    name: str,
    task: GridTask,
    seeds: Sequence[int | np.random.SeedSequence],
    *,
    preset: str = "paper",
    **options: object,
) -> Agent:
    """An agent named ``name`` (see :data:`dpefe.agents.AGENTS`) holding one run per seed, for ``task``.

    ``options`` override the preset's keyword arguments (e.g. ``horizon=40``).

    Raises:
        ConfigError: for an unknown agent or preset, or an option the agent does not take.
    """
    if name not in AGENTS:
        raise ConfigError("agent", f"unknown agent {name!r}; known: {', '.join(AGENTS)}")
    if preset not in PRESETS:
        raise ConfigError("preset", f"unknown preset {preset!r}; known: {', '.join(PRESETS)}")
    cls = AGENTS[name]
    S, U = task.num_states, task.num_actions
    options = {k: v for k, v in options.items() if v is not None}
    if "horizon" in options and name not in PLANNING_AGENTS:
        raise ConfigError("horizon", f"agent {name!r} does not take a planning horizon")
    try:
        if preset == "reference":
            return _reference(cls, task, seeds, options)
        if issubclass(cls, _PLANNERS):
            if task.variant == "paper":
                options.setdefault("A", task.likelihood())
            return cls(S, U, seeds=seeds, num_obs=task.num_observations, **options)
        return cls(task.num_observations, U, seeds=seeds, **options)
    except TypeError as exc:  # an option the agent's constructor does not know
        raise ConfigError("options", f"agent {name!r}: {exc}") from None


def _reference(cls: type[Agent], task: GridTask, seeds, options: dict) -> Agent:
    S, U = task.num_states, task.num_actions
    if cls is DPEFEAgent:
        return DPEFEAgent.reference(S, U, seeds=seeds, goal=task.goal, **options)
    if cls is AIFT1Agent:
        table = _REFERENCE_E_GOAL_CHANGE if task.goal_change_every else REFERENCE_E
        options.setdefault("e", table.get(task.maze.name, REFERENCE_E["maze-11x11"]))
        return AIFT1Agent.reference(S, U, seeds=seeds, **options)
    if cls in (CAIFAgent, SIAgent):
        raise ConfigError("preset", f"the published code has no {cls.name!r} agent; use --preset paper")
    reference = getattr(cls, "reference", None)
    if reference is None:
        return cls(task.num_observations, U, seeds=seeds, **options)
    return reference(task.num_observations, U, seeds=seeds, **options)
