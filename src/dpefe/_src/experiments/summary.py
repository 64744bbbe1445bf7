"""Summaries of a results store: per-episode statistics of each agent over its seeds."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import RunConfig
from .store import ResultsStore

__all__ = ["AgentSummary", "summarise"]


@dataclass(frozen=True)
class AgentSummary:
    """Per-episode statistics of one agent over its seeds (arrays of length ``episodes``)."""

    agent: str
    seeds: int
    mean_score: np.ndarray
    std_score: np.ndarray
    mean_steps: np.ndarray
    goal_rate: np.ndarray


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
