"""The runner: steps a batch of N runs (one agent, N seeds) through their episodes, together.

A batch is one vector environment of N copies and one agent holding N runs. Each run's randomness comes from its
own seed (:class:`~dpefe._src.seeds.RunSeeds`: the environment's copy is seeded from the ``env`` child, the agent
from the others), so a run yields the same rows whatever batch it is in. Episodes end at different steps in
different runs: a run that ends an episode is reset alone (``reset_mask``) while the others go on, and a run that
has done all its episodes leaves the batch.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from ..agents.protocol import Agent
from ..seeds import RunSeeds
from .store import EpisodeRow

__all__ = ["run_batch", "run_seeds", "RunResult"]


@dataclass(frozen=True)
class RunResult:
    """The episodes of one finished run."""

    seed: int
    episodes: list[EpisodeRow]
    seconds: float


def run_batch(
    env,
    agent: Agent,
    *,
    seeds: Sequence[int],
    env_seeds: Sequence[int],
    episodes: int,
    on_run: Callable[[RunResult], None] | None = None,
    on_episodes: Callable[[int], None] | None = None,
) -> list[RunResult]:
    """Run ``episodes`` episodes in each of the ``N`` runs of ``agent`` on the N copies of ``env``.

    Args:
        env: a vector environment with autoreset disabled (``reset(seed=..., options={"reset_mask": m})``,
            ``step(actions) -> (obs, rewards, terminated, truncated, info)``, ``info["goal"]`` optional).
        agent: an agent holding ``N`` runs.
        seeds: the runs' seeds (for the results); env_seeds: the copies' seeds.
        episodes: episodes per run.
        on_run: called with each run's result as soon as the run is finished.
        on_episodes: called with the number of episodes just finished (for progress bars).
    Returns:
        The results in the order of ``seeds``.
    """
    N = len(seeds)
    start = time.perf_counter()
    obs, info = env.reset(seed=list(env_seeds))
    goal = np.array(info.get("goal", np.full(N, -1)))
    start_state = np.array(info.get("state", np.full(N, -1)))
    agent.reset(obs)
    steps = np.zeros(N, dtype=np.int64)
    score = np.zeros(N)
    done_episodes = np.zeros(N, dtype=np.int64)
    history: list[list[EpisodeRow]] = [[] for _ in range(N)]
    results: dict[int, RunResult] = {}
    active = np.arange(N)
    actions = np.zeros(N, dtype=np.int64)
    while active.size:
        everyone = active.size == N
        actions[active] = agent.act(active)
        obs, rewards, terminated, truncated, info = env.step(actions)
        if everyone:  # no gathers: every run stepped
            agent.observe(actions, obs, rewards, terminated, truncated, active)
            steps += 1
            score += rewards
            ended = np.flatnonzero(terminated | truncated)
        else:
            agent.observe(actions[active], obs[active], rewards[active], terminated[active], truncated[active], active)
            steps[active] += 1
            score[active] += rewards[active]
            ended = active[terminated[active] | truncated[active]]
        if ended.size == 0:
            continue
        agent.end_episode(ended)
        for n in ended:
            history[n].append(
                EpisodeRow(
                    int(done_episodes[n]),
                    int(steps[n]),
                    float(score[n]),
                    bool(terminated[n]),
                    int(goal[n]),
                    int(start_state[n]),
                )
            )
        done_episodes[ended] += 1
        steps[ended] = 0
        score[ended] = 0.0
        if on_episodes is not None:
            on_episodes(int(ended.size))
        finished = ended[done_episodes[ended] >= episodes]
        for n in finished:
            results[n] = RunResult(int(seeds[n]), history[n], (time.perf_counter() - start) / N)
            if on_run is not None:
                on_run(results[n])
        again = ended[done_episodes[ended] < episodes]
        if again.size:
            mask = np.zeros(N, dtype=bool)
            mask[again] = True
            obs, info = env.reset(options={"reset_mask": mask})
            goal[again] = np.asarray(info.get("goal", goal))[again]
            start_state[again] = np.asarray(info.get("state", start_state))[again]
            agent.reset(obs[again], again)
        if finished.size:
            active = np.setdiff1d(active, finished, assume_unique=True)
    return [results[n] for n in range(N)]


def run_seeds(
    make_env: Callable[[int], object],
    make_agent: Callable[[list[int]], Agent],
    seeds: Sequence[int],
    *,
    episodes: int,
    batch_size: int | None = None,
    on_run: Callable[[RunResult], None] | None = None,
    on_episodes: Callable[[int], None] | None = None,
) -> list[RunResult]:
    """Run every seed, ``batch_size`` seeds at a time (default: all in one batch).

    Args:
        make_env: ``num_envs -> vector environment``.
        make_agent: ``run seeds -> agent`` holding one run per seed (seeding each from the run's
            :class:`~dpefe._src.seeds.RunSeeds`, as :func:`~dpefe._src.experiments.agents.build_agent` does).
        seeds: run seeds.
        episodes: episodes per run.
        batch_size: runs stepped together.
    """
    seeds = [int(s) for s in seeds]
    size = max(1, len(seeds) if batch_size is None else int(batch_size))
    out: list[RunResult] = []
    for i in range(0, len(seeds), size):
        batch = seeds[i : i + size]
        env = make_env(len(batch))
        agent = make_agent(batch)
        out.extend(
            run_batch(
                env,
                agent,
                seeds=batch,
                env_seeds=[RunSeeds(s).env_int for s in batch],
                episodes=episodes,
                on_run=on_run,
                on_episodes=on_episodes,
            )
        )
        close = getattr(env, "close", None)
        if close is not None:
            close()
    return out
