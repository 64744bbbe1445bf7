"""The configuration of one ``dpefe run``: the task, the agents, the preset, the seeds and the episodes."""

from __future__ import annotations

from dataclasses import dataclass, field

from .. import checks
from ..envs.maze import MAZE_NAMES
from ..envs.rules import GridTask, Noise, paper_task
from ..errors import ConfigError
from .agents import PLANNING_AGENTS, Preset

__all__ = ["RunConfig"]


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
    noise: Noise = Noise.PAPER
    goal_change_every: int | None = None
    agents: tuple[str, ...] = ("dpefe",)
    preset: Preset = Preset.PAPER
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
        object.__setattr__(self, "noise", checks.choice("noise", self.noise, Noise))
        object.__setattr__(self, "preset", checks.choice("preset", self.preset, Preset))
        checks.whole_number("seeds", self.seeds, low=1)
        checks.whole_number("episodes", self.episodes, low=1)
        checks.whole_number("seed_start", self.seed_start, high=2**63 - 1 - self.seeds)
        if self.horizon is not None:
            checks.horizon(self.horizon)
        if self.batch_size is not None:
            checks.whole_number("batch_size", self.batch_size, low=1)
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
