"""The protocol every agent follows, for one run or a batch of N independent runs.

An agent holds ``N`` runs (rows). The runner (or a user) drives it with four calls, each naming the rows it is
about with an index array (``None`` means every row):

1. :meth:`Agent.reset` ``(observations, rows)`` — a new episode starts in ``rows`` with these first observations;
2. :meth:`Agent.act` ``(rows) -> actions`` — choose an action in each of ``rows``;
3. :meth:`Agent.observe` ``(actions, observations, rewards, terminated, truncated, rows)`` — take in the outcome
   of the actions just chosen;
4. :meth:`Agent.end_episode` ``(rows)`` — the episode is over in ``rows`` (end-of-trial learning happens here).

All arrays have one entry per row named. A run's randomness comes only from its own stream
(:class:`dpefe.streams.UniformStreams`), seeded from that run's seed, so a run behaves the same in any batch.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from typing import ClassVar

import numpy as np

from ..errors import ConfigError
from ..streams import SeedLike, UniformStreams, as_rows

__all__ = ["Agent", "check_positive", "check_probability"]


def check_positive(field: str, value: float, *, allow_zero: bool = False) -> float:
    """``value`` as a float, or :class:`ConfigError` naming ``field`` if it is not finite and positive."""
    v = float(value)
    if not np.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        raise ConfigError(field, f"expected a finite number {'>=' if allow_zero else '>'} 0, got {value!r}")
    return v


def check_probability(field: str, value: float) -> float:
    """``value`` as a float in ``[0, 1]``, or :class:`ConfigError` naming ``field``."""
    v = float(value)
    if not 0.0 <= v <= 1.0:
        raise ConfigError(field, f"expected a probability in [0, 1], got {value!r}")
    return v


class Agent(ABC):
    """Base class of all agents: N runs, each with its own random stream.

    Args:
        num_states: number of observations the agent can receive (for an MDP, the states).
        num_actions: number of actions ``U``.
        seeds: one seed per run; the batch size ``N`` is ``len(seeds)``.
    """

    #: The agent's command-line name (``dpefe run --agent NAME``).
    name: ClassVar[str] = ""
    #: One line for ``dpefe list``.
    summary: ClassVar[str] = ""

    def __init__(self, num_obs: int, num_actions: int, *, seeds: Sequence[SeedLike]) -> None:
        if int(num_obs) < 1:
            raise ConfigError("num_obs", f"expected at least 1 observation, got {num_obs!r}")
        if int(num_actions) < 1:
            raise ConfigError("num_actions", f"expected at least 1 action, got {num_actions!r}")
        if len(seeds) < 1:
            raise ConfigError("seeds", "expected at least one seed (one run)")
        self.num_obs = int(num_obs)
        self.num_actions = int(num_actions)
        self.num_runs = len(seeds)
        self.random = UniformStreams(seeds)

    def rows(self, rows: np.ndarray | None) -> np.ndarray:
        """Row indices from ``None`` (all), a boolean mask or indices."""
        return as_rows(rows, self.num_runs)

    @abstractmethod
    def reset(self, observations: np.ndarray, rows: np.ndarray | None = None) -> None:
        """A new episode starts in ``rows`` with first ``observations`` ``[k]``."""

    @abstractmethod
    def act(self, rows: np.ndarray | None = None) -> np.ndarray:
        """Choose an action in each of ``rows``: ``[k]`` ints."""

    @abstractmethod
    def observe(
        self,
        actions: np.ndarray,
        observations: np.ndarray,
        rewards: np.ndarray,
        terminated: np.ndarray,
        truncated: np.ndarray,
        rows: np.ndarray | None = None,
    ) -> None:
        """Take in the outcome of the ``actions`` just chosen in ``rows`` (all arrays ``[k]``)."""

    def end_episode(self, rows: np.ndarray | None = None) -> None:  # noqa: B027 - optional hook
        """The episode is over in ``rows``; agents that learn at the end of a trial do it here."""
