"""Running agents on a grid-world task for N seeds, resumably, into a results store.

A :class:`RunConfig` names the task (maze, variant, goal change), the agents, the preset, the seeds and the
episodes. :func:`run_experiment` runs every (agent, seed) not already finished in the store, a batch of seeds at a
time, and writes each run as soon as it finishes; :func:`summarise` reads the store back.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..envs import MAZE_NAMES, GridWorldVectorEnv, paper_task
from ..envs.gridworld import GridTask
from ..errors import ConfigError
from .agents import PLANNING_AGENTS, PRESETS, build_agent
from .runner import RunResult, run_seeds
from .store import ResultsStore

__all__ = ["RunConfig", "AgentSummary", "run_experiment", "summarise"]


@dataclass(frozen=True)
class RunConfig:
    """One ``dpefe run``.

    Attributes:
        env: maze name (``maze-11x11``, ``maze-21x21``, ``maze-31x31``).
        stochastic: the noisy POMDP variant instead of the deterministic MDP.
        noise: ``"paper"`` or ``"reference"`` noise model (with ``stochastic``).
        goal_change_every: move the goal every K episodes (None: never).
        agents: agent command-line names.
        preset: ``"paper"`` or ``"reference"`` agent settings.
        seeds: number of runs per agent; their seeds are ``seed_start .. seed_start + seeds - 1``.
        seed_start: the first seed.
        episodes: episodes per run.
        horizon: planning horizon of the agents that plan over one (:data:`PLANNING_AGENTS`; None: their default).
        batch_size: runs stepped together (None: all seeds of an agent in one batch).
        name: experiment name in the store (None: derived from the task).
    """

    env: str = "maze-11x11"
    stochastic: bool = False
    noise: str = "paper"
    goal_change_every: int | None = None
    agents: tuple[str, ...] = ("dpefe",)
    preset: str = "paper"
    seeds: int = 5
    seed_start: int = 0
    episodes: int = 20
    horizon: int | None = None
    batch_size: int | None = None
    name: str | None = None
    agent_options: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.env not in MAZE_NAMES:
            raise ConfigError("env", f"unknown environment {self.env!r}; known: {', '.join(MAZE_NAMES)}")
        if self.preset not in PRESETS:
            raise ConfigError("preset", f"unknown preset {self.preset!r}; known: {', '.join(PRESETS)}")
        for field_name, low in (("seeds", 1), ("episodes", 1), ("seed_start", 0)):
            value = getattr(self, field_name)
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                raise ConfigError(field_name, f"expected a whole number >= {low}, got {value!r}")
        if self.horizon is not None and (not isinstance(self.horizon, int) or self.horizon < 1):
            raise ConfigError("horizon", f"expected a whole number >= 1, got {self.horizon!r}")
        if self.batch_size is not None and (not isinstance(self.batch_size, int) or self.batch_size < 1):
            raise ConfigError("batch_size", f"expected a whole number >= 1, got {self.batch_size!r}")
        if not self.agents:
            raise ConfigError("agent", "expected at least one agent")
        if self.horizon is not None and not any(a in PLANNING_AGENTS for a in self.agents):
            raise ConfigError(
                "horizon", f"none of {', '.join(self.agents)} plans over a horizon ({', '.join(PLANNING_AGENTS)} do)"
            )

    def task(self) -> GridTask:
        """The grid-world task this run is on."""
        return paper_task(
            self.env, stochastic=self.stochastic, noise=self.noise, goal_change_every=self.goal_change_every
        )

    @property
    def experiment(self) -> str:
        """The experiment's name in the store."""
        if self.name:
            return self.name
        task = self.task()
        name = f"{self.env}-{task.variant}"
        return name + (f"-goal-change-{self.goal_change_every}" if self.goal_change_every else "")

    def seed_list(self) -> list[int]:
        return list(range(self.seed_start, self.seed_start + self.seeds))

    def task_config(self) -> dict:
        task = self.task()
        return {
            "env": self.env,
            "variant": task.variant,
            "goal": task.goal,
            "goal_reward": task.goal_reward,
            "step_penalty": task.step_penalty,
            "max_steps": task.max_steps,
            "goal_change_every": task.goal_change_every,
            "slip": task.slip,
            "observation_noise": task.observation_noise,
            "episodes": self.episodes,
        }

    def agent_config(self, agent: str) -> dict:
        options = dict(self.agent_options)
        if self.horizon is not None and agent in PLANNING_AGENTS:
            options["horizon"] = self.horizon
        return {"preset": self.preset, "options": options}


@dataclass(frozen=True)
class AgentSummary:
    """Per-episode statistics of one agent over its seeds (arrays of length ``episodes``)."""

    agent: str
    seeds: int
    mean_score: np.ndarray
    std_score: np.ndarray
    mean_steps: np.ndarray
    goal_rate: np.ndarray


def run_experiment(
    config: RunConfig,
    store: ResultsStore,
    *,
    on_episodes: Callable[[int], None] | None = None,
    on_agent: Callable[[str, int], None] | None = None,
) -> dict[str, list[RunResult]]:
    """Run every (agent, seed) of ``config`` not yet finished in ``store``; return the runs made now.

    Args:
        on_episodes: called with the number of episodes just finished (progress).
        on_agent: called with each agent's name and the number of runs it still has to make, before they start.
    """
    task = config.task()
    store.register_experiment(config.experiment, config.task_config())
    for agent in config.agents:  # check every agent and its options before running any
        store.register_agent(config.experiment, agent, config.agent_config(agent))
        build_agent(agent, task, [0], preset=config.preset, **config.agent_config(agent)["options"])
    made: dict[str, list[RunResult]] = {}
    for agent in config.agents:
        done = store.finished_seeds(config.experiment, agent)
        todo = [s for s in config.seed_list() if s not in done]
        if on_agent is not None:
            on_agent(agent, len(todo))
        options = config.agent_config(agent)["options"]

        def write(result: RunResult, agent: str = agent) -> None:
            store.write_run(
                config.experiment,
                agent,
                result.seed,
                result.episodes,
                seconds=result.seconds,
                preset=config.preset,
            )

        made[agent] = run_seeds(
            lambda n: GridWorldVectorEnv(task, n),
            lambda seeds, agent=agent, options=options: build_agent(
                agent, task, seeds, preset=config.preset, **options
            ),
            todo,
            episodes=config.episodes,
            batch_size=config.batch_size,
            on_run=write,
            on_episodes=on_episodes,
        )
    return made


def summarise(store: ResultsStore, config: RunConfig) -> list[AgentSummary]:
    """Per-episode mean and spread of each agent of ``config`` over its seeds, read from ``store``."""
    seeds = set(config.seed_list())
    out = []
    for agent in config.agents:
        rows = [r for r in store.episodes(config.experiment, agent) if r[2] in seeds and r[3] < config.episodes]
        if not rows:
            continue
        n_seeds = len({r[2] for r in rows})
        score = np.full((n_seeds, config.episodes), np.nan)
        steps = np.full_like(score, np.nan)
        goal = np.full_like(score, np.nan)
        index = {s: i for i, s in enumerate(sorted({r[2] for r in rows}))}
        for _, _, seed, episode, n_steps, sc, reached, *_ in rows:
            score[index[seed], episode] = sc
            steps[index[seed], episode] = n_steps
            goal[index[seed], episode] = reached
        out.append(
            AgentSummary(
                agent,
                n_seeds,
                np.nanmean(score, axis=0),
                np.nanstd(score, axis=0),
                np.nanmean(steps, axis=0),
                np.nanmean(goal, axis=0),
            )
        )
    return out
