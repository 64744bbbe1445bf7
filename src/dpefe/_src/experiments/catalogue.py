"""The paper's simulations as named experiments (``dpefe run paper/stoch-21x21``, ``dpefe list``).

Each name gives one or more :class:`~dpefe._src.experiments.config.Experiment` s with the paper's settings: the
agents Q-learning, Dyna-Q, DPEFE (T = 80), AIF (T = 1) and random, 100 seeds, 50 episodes, the maze's step penalty
and time-out, 25 % / 25 % noise in the stochastic variants. With ``preset="reference"`` the agents are the
published code's and the stochastic variants use its noise model. In the goal-change runs the agents with a
preference are *told* the moved goal, as the paper ("C fixed before a trial") and the published code do; the
others find it from their rewards. ``paper/complexity`` measures planners instead of running agents
(:mod:`dpefe._src.experiments.complexity`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from ..envs.rules import PAPER_GOAL_CHANGE_EVERY, Noise
from ..errors import ConfigError
from .agents import Preset
from .config import Experiment, GoalChange

__all__ = ["CATALOGUE", "Entry", "paper_experiments", "COMPLEXITY"]

#: The agents the paper compares, in the order of its figures.
PAPER_AGENTS = ("dpefe", "dyna-q", "q-learning", "aif-t1", "random")
#: The values of AIF (T = 1)'s ``e`` in the sweep of the paper's appendix figure.
E_VALUES = (100.0, 1000.0, 10000.0, 30000.0, 100000.0)
#: The catalogue name of the complexity measurement.
COMPLEXITY = "paper/complexity"


@dataclass(frozen=True)
class Entry:
    """One named simulation of the paper: what it shows, and its experiments for a preset."""

    name: str
    description: str
    build: Callable[[Preset], list[Experiment]]


def _maze(
    name: str,
    env: str,
    *,
    stochastic: bool,
    goal_change: bool = False,
    agents: tuple[str, ...] = PAPER_AGENTS,
    **fields: object,
) -> Callable[[Preset], list[Experiment]]:
    def build(preset: Preset) -> list[Experiment]:
        reference = preset is Preset.REFERENCE and stochastic
        return [
            Experiment(
                name=name,
                env=env,
                stochastic=stochastic,
                noise=Noise.REFERENCE if reference else Noise.PAPER,
                goal_change_every=PAPER_GOAL_CHANGE_EVERY if goal_change else None,
                goal_change=GoalChange.TOLD if goal_change else GoalChange.DISCOVERED,
                agents=agents,
                preset=preset,
                seeds=100,
                episodes=50,
                **fields,  # type: ignore[arg-type]
            )
        ]

    return build


def _e_sweep(preset: Preset) -> list[Experiment]:
    return [
        exp
        for env, short in (("maze-11x11", "11x11"), ("maze-21x21", "21x21"))
        for exp in _maze(
            f"paper/e-sweep/stoch-{short}", env, stochastic=True, agents=("aif-t1",), sweep={"aif-t1.e": E_VALUES}
        )(preset)
    ]


_ENTRIES = (
    Entry("paper/det-11x11", "deterministic 11x11 maze (fig. perf_agents_100 A)",
          _maze("paper/det-11x11", "maze-11x11", stochastic=False)),
    Entry("paper/stoch-11x11", "stochastic 11x11 maze, a POMDP (fig. perf_agents_100 B)",
          _maze("paper/stoch-11x11", "maze-11x11", stochastic=True)),
    Entry("paper/stoch-21x21", "stochastic 21x21 maze (fig. perf_agents A)",
          _maze("paper/stoch-21x21", "maze-21x21", stochastic=True)),
    Entry("paper/stoch-21x21-goal-change", "stochastic 21x21 maze, goal moved every 10 episodes (fig. perf_agents B)",
          _maze("paper/stoch-21x21-goal-change", "maze-21x21", stochastic=True, goal_change=True)),
    Entry("paper/stoch-31x31", "stochastic 31x31 maze",
          _maze("paper/stoch-31x31", "maze-31x31", stochastic=True)),
    Entry("paper/stoch-31x31-goal-change", "stochastic 31x31 maze, goal moved every 10 episodes",
          _maze("paper/stoch-31x31-goal-change", "maze-31x31", stochastic=True, goal_change=True)),
    Entry("paper/e-sweep", "AIF (T = 1) against its learning-rate parameter e, stochastic 11x11 and 21x21 "
          "(fig. eta_opt)", _e_sweep),
    Entry("paper/learned-c", "the preference C learned by AIF (T = 1) in 50 episodes beside DPEFE's sparse C, "
          "deterministic 11x11 (fig. learned_c)",
          _maze("paper/learned-c", "maze-11x11", stochastic=False, agents=("dpefe", "aif-t1"),
                keep_preferences=True)),
    Entry(COMPLEXITY, "planning time against the horizon T and card(S), measured and in analytic order "
          "(fig. c_complexity, table egcompcomplex)", lambda preset: []),
)  # fmt: skip

#: Every named simulation of the paper, by name.
CATALOGUE: dict[str, Entry] = {e.name: e for e in _ENTRIES}


def paper_experiments(name: str, preset: Preset | str = Preset.PAPER) -> list[Experiment]:
    """The experiments of the named simulation ``name`` (see :data:`CATALOGUE`) for ``preset``."""
    from .. import checks

    if name not in CATALOGUE:
        raise ConfigError("experiment", f"unknown experiment {name!r}; known: {', '.join(CATALOGUE)}")
    return CATALOGUE[name].build(checks.choice("preset", preset, Preset))
