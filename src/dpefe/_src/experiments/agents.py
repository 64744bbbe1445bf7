"""Building an agent for a task, by command-line name, preset and model kind.

Agents with a generative model get the task's true model (``model="true"``) or its learned-model prior
(``"learned"``: ``B`` from a flat Dirichlet prior); the task gives the preference where it has one. On the mazes:

Presets (:class:`Preset`):

- ``"paper"`` (default): the paper's agents with this package's defaults. DPEFE and AIF (T = 1) learn ``B`` from a
  flat Dirichlet prior (``prior_count`` = 1e-8 per entry, stored sparse); in the stochastic paper variant they know the
  true likelihood ``A`` (the paper gives its agents no prior about ``B``, ``C`` and ``D`` only); elsewhere
  ``A = I``. DPEFE learns ``C`` on first reaching the goal.
- ``"reference"``: the published code's agents, e.g. DPEFE told the goal from the start, one plan per episode,
  ``alpha = 1024``; Q-learning without terminal handling.

Each run's seed gives the agent's stream (its ``agent`` child) and any random prior (its ``prior`` child),
through :class:`~dpefe._src.seeds.RunSeeds`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

from .. import checks
from ..agents import AGENTS, AIFT1Agent, CAIFAgent, DPEFEAgent, SIAgent, SIDPEFEAgent
from ..agents.active_inference import ActiveInferenceAgent
from ..agents.protocol import Agent
from ..checks import Choice
from ..envs.task import ReferenceMaze, Task
from ..errors import ConfigError
from ..model import GenerativeModel
from ..seeds import RunSeeds, SeedLike

__all__ = [
    "build_agent", "Preset", "ModelKind", "REFERENCE_E", "PLANNING_AGENTS", "paper_prior", "FLAT_PRIOR",
    "reference_learns_timeout",
]  # fmt: skip


class ModelKind(Choice):
    """What the agents with a generative model are given (``--model``)."""

    #: The task's true ``A``, ``B`` (and preference, where the task has one).
    TRUE = "true"
    #: ``B`` learned from a flat Dirichlet prior (the paper's agents).
    LEARNED = "learned"


class Preset(Choice):
    """Which settings :func:`build_agent` gives an agent."""

    PAPER = "paper"
    REFERENCE = "reference"


#: The flat Dirichlet count of every entry of a learned ``B`` (Algorithm 1's epsilon) in the paper preset.
FLAT_PRIOR = 1e-8
#: The published runs' Z-learning parameter ``e`` of AIF (T = 1), by maze (21x21 used 20000-40000).
REFERENCE_E = {"maze-11x11": 12000.0, "maze-21x21": 30000.0, "maze-31x31": 80000.0}
_REFERENCE_E_GOAL_CHANGE = {"maze-21x21": 40000.0, "maze-31x31": 40000.0}


def reference_learns_timeout(agent: str, task: Task) -> bool:
    """Whether the published script of ``agent`` on ``task`` (one the published code has agents for: its
    ``reference_maze``) hands a timed-out episode's last step to the agent.

    The published environment truncates on step ``limit + 1`` and every script loops a fixed number of steps, so
    the last step of a time-out is learned only where the loop runs past the limit: DPEFE on the 11x11 mazes
    (15,000 steps against 10,000) and both agents on the 21x21 goal-change maze (whose environment, made anew at
    each goal change, falls back to a limit of 10,000). Elsewhere the loop stops at the limit (docs/agents.md).
    """
    maze = task.reference_maze
    if maze.goal_change_every:
        return maze.name == "maze-21x21"
    return agent == DPEFEAgent.name and maze.name == "maze-11x11"


#: Agents that plan over a horizon (``horizon=``, ``dpefe run --horizon``).
PLANNING_AGENTS = tuple(cls.name for cls in (DPEFEAgent, CAIFAgent, SIAgent, SIDPEFEAgent))


def paper_prior(task: Task, *, epsilon: float = FLAT_PRIOR) -> GenerativeModel:
    """The paper preset's model of ``task``: ``A`` known (the true sparse ``A`` in the paper's POMDP, else
    ``A = I``), ``B`` a flat Dirichlet prior of ``epsilon`` per entry, ``C`` to be learned, ``D`` uniform."""
    return task.learned_model(epsilon)


def build_agent(
    name: str,
    task: Task,
    seeds: Sequence[SeedLike],
    *,
    preset: Preset | str = Preset.PAPER,
    model: ModelKind | str | None = None,
    **options: object,
) -> Agent:
    """An agent named ``name`` (see ``AGENTS``) holding one run per seed, for ``task``.

    Args:
        seeds: the runs' seeds (see the module docstring).
        preset: ``"paper"`` or ``"reference"`` (the mazes only).
        model: ``"true"`` or ``"learned"`` (None: the task's ``default_model``).
        options: the agent's settings (e.g. ``horizon=40``, or ``epsilon=0.2``, the exploration rate of Q-learning
            and Dyna-Q), replacing the preset's; active-inference agents also take ``prior_count``, the flat
            Dirichlet count of each entry of a learned ``B``. An option given as None is left at the preset's
            value (as an unset ``--horizon`` is).

    Raises:
        ConfigError: for an unknown agent or preset, or an option the agent does not take.
    """
    if name not in AGENTS:
        raise ConfigError("agent", f"unknown agent {name!r}; known: {', '.join(AGENTS)}")
    preset = checks.choice("preset", preset, Preset)
    cls = AGENTS[name]
    runs = [RunSeeds(s) for s in checks.seed_list(seeds)]
    agent_seeds = [r.agent for r in runs]
    options = {k: v for k, v in options.items() if v is not None}
    model_based = issubclass(cls, ActiveInferenceAgent)
    if "epsilon" in options and model_based:
        raise ConfigError("epsilon", "renamed prior_count: the flat Dirichlet count of each entry of a learned B "
                          "(epsilon is the exploration rate of q-learning and dyna-q)")  # fmt: skip
    if "prior_count" in options and not model_based:
        raise ConfigError("prior_count", f"not an option of {cls.__name__} (it has no generative model)")
    kind = checks.choice("model", model or task.default_model, ModelKind)
    if preset is Preset.REFERENCE:
        if task.reference_maze is None or kind is ModelKind.TRUE:
            raise ConfigError("preset", "the reference preset is the published code's agents on the mazes")
        return _reference(cls, task, task.reference_maze, runs, options)
    if issubclass(cls, ActiveInferenceAgent):
        count = checks.dirichlet_count("prior_count", options.pop("prior_count", FLAT_PRIOR))
        prior = task.true_model() if kind is ModelKind.TRUE else task.learned_model(count)
        if cls is AIFT1Agent and prior.log_C is not None:  # it learns its preference from the rewards (eq. 36)
            prior = dataclasses.replace(prior, log_C=None)
        options.setdefault("learn_terminal", task.learn_terminal)
        return cls(prior, seeds=agent_seeds, **options)
    return cls(task.num_observations, task.num_actions, seeds=agent_seeds, **options)


def _reference(cls: type[Agent], task: Task, maze: ReferenceMaze, runs: list[RunSeeds], options: dict) -> Agent:
    S, U = task.num_states, task.num_actions
    agent_seeds = [r.agent for r in runs]
    if "prior_count" in options:
        raise ConfigError("prior_count", "the reference preset fixes the prior; use --preset paper to set it")
    if cls in (DPEFEAgent, AIFT1Agent):
        options.setdefault("learn_timeout", reference_learns_timeout(cls.name, task))
    if cls is DPEFEAgent:
        return DPEFEAgent.reference(
            S, U, seeds=agent_seeds, goal=maze.goal, prior_seeds=[r.prior for r in runs], **options
        )
    if cls is AIFT1Agent:
        table = _REFERENCE_E_GOAL_CHANGE if maze.goal_change_every else REFERENCE_E
        options.setdefault("e", table.get(maze.name, REFERENCE_E["maze-11x11"]))
        return AIFT1Agent.reference(S, U, seeds=agent_seeds, **options)
    if cls in (CAIFAgent, SIAgent):
        raise ConfigError("preset", f"the published code has no {cls.name!r} agent; use --preset paper")
    reference = getattr(cls, "reference", None)
    if reference is None:
        return cls(task.num_observations, U, seeds=agent_seeds, **options)
    return reference(task.num_observations, U, seeds=agent_seeds, **options)
