"""Summaries of a results store: per-episode statistics of each agent (unit) over its seeds."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from .store import ResultsStore

__all__ = ["AgentSummary", "summarise", "swept_values", "last_episodes", "LAST_EPISODES"]

#: The report's window of the last episodes: a run's score at its end is its mean over them.
LAST_EPISODES = 10


@dataclass(frozen=True)
class AgentSummary:
    """Per-episode statistics of one agent over its seeds (arrays of length ``episodes``).

    ``score [seeds, episodes]`` holds every run's scores (NaN where a run has no such episode).
    """

    agent: str
    seeds: int
    score: np.ndarray
    steps: np.ndarray
    reached: np.ndarray

    @property
    def episodes(self) -> int:
        return int(self.score.shape[1])

    @property
    def mean_score(self) -> np.ndarray:
        return np.nanmean(self.score, axis=0)

    @property
    def se_score(self) -> np.ndarray:
        """Standard error of the mean score per episode over seeds."""
        n = np.sum(~np.isnan(self.score), axis=0)
        return np.nanstd(self.score, axis=0, ddof=1) / np.sqrt(n) if self.seeds > 1 else np.zeros(n.shape)

    @property
    def mean_steps(self) -> np.ndarray:
        return np.nanmean(self.steps, axis=0)

    @property
    def goal_rate(self) -> np.ndarray:
        return np.nanmean(self.reached, axis=0)

    def window(self, first: int, last: int) -> tuple[float, float]:
        """Mean score over episodes ``first..last`` (1-based, inclusive) and its standard error over seeds."""
        per_seed = np.nanmean(self.score[:, first - 1 : last], axis=1)
        se = float(np.std(per_seed, ddof=1) / np.sqrt(per_seed.size)) if per_seed.size > 1 else 0.0
        return float(np.mean(per_seed)), se


def summarise(
    store: ResultsStore, experiment: str, *, agents: Iterable[str] | None = None, seeds: Iterable[int] | None = None
) -> list[AgentSummary]:
    """Per-episode scores, steps and goal rates of each agent of ``experiment`` in ``store`` (every agent
    registered, or ``agents``; every seed stored, or ``seeds``)."""
    names = [a for a, _ in store.agents(experiment)] if agents is None else list(agents)
    keep = None if seeds is None else set(seeds)
    out = []
    for agent in names:
        rows = [r for r in store.episodes(experiment, agent) if keep is None or r[2] in keep]
        if not rows:
            continue
        index = {s: i for i, s in enumerate(sorted({r[2] for r in rows}))}
        episodes = 1 + max(r[3] for r in rows)
        score = np.full((len(index), episodes), np.nan)
        steps, reached = score.copy(), score.copy()
        for _, _, seed, episode, n_steps, sc, goal, *_ in rows:
            i = index[seed]
            score[i, episode], steps[i, episode], reached[i, episode] = sc, n_steps, goal
        out.append(AgentSummary(agent, len(index), score, steps, reached))
    return out


def last_episodes(episodes: int) -> tuple[int, int]:
    """The window of the last :data:`LAST_EPISODES` episodes of ``episodes``, 1-based and inclusive (all of them
    when there are fewer)."""
    return max(1, episodes - LAST_EPISODES + 1), episodes


def swept_values(store: ResultsStore, experiment: str) -> dict[str, dict[str, Any]]:
    """Per unit label of ``experiment``: its swept options and their values (``{"e": 1000.0}`` for the unit
    ``"aif-t1 e=1000"``; empty for a unit that sweeps nothing), read from the options stored with the unit for the
    names its label gives (:meth:`~dpefe._src.experiments.config.Experiment.units`)."""
    out = {}
    for label, config in store.agents(experiment):
        options = config.get("options") or {}
        names = [word.partition("=")[0] for word in label.split(" ")[1:] if "=" in word]
        out[label] = {name: options[name] for name in names if name in options}
    return out
