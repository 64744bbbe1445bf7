"""Running an experiment: every (agent, seed) of a :class:`~dpefe._src.experiments.config.RunConfig` not yet
finished in the store, a batch of seeds at a time, each run written as soon as it finishes."""

from __future__ import annotations

from collections.abc import Callable

from ..envs.vector import GridWorldVectorEnv
from .agents import build_agent
from .config import RunConfig
from .runner import RunResult, run_seeds
from .store import ResultsStore

__all__ = ["run_experiment"]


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
