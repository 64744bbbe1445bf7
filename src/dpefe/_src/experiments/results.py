"""The records a run yields: each episode's row (:class:`EpisodeRow`) and the finished run (:class:`RunResult`),
as the runner returns them and the results store writes them."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["EpisodeRow", "RunResult"]


@dataclass(frozen=True)
class EpisodeRow:
    """One episode of one run."""

    episode: int
    steps: int
    score: float
    reached_goal: bool
    goal: int | None = None
    start: int | None = None
    terminated: bool | None = None
    truncated: bool | None = None


@dataclass(frozen=True)
class RunResult:
    """One finished run: its episodes, its share of the batch's wall time (each stretch of the batch's wall time
    split evenly among the runs still running then, so that a batch's runs add up to its wall time), its
    agent-steps and (if kept) the agent's final preference ``C [O]``."""

    seed: int
    episodes: list[EpisodeRow]
    seconds: float
    steps: int = 0
    preferences: np.ndarray | None = None
