"""The protocol every agent follows, for one run or a batch of N independent runs, and agents' settings.

An agent holds ``N`` runs (rows). The runner (or a user) drives it with four calls, each naming the rows it is
about with an index array (``None`` means every row):

1. :meth:`Agent.reset` ``(observations, rows)``: a new episode starts in ``rows`` with these first observations;
2. :meth:`Agent.act` ``(rows) -> actions``: choose an action in each of ``rows``;
3. :meth:`Agent.observe` ``(actions, observations, rewards, terminated, truncated, rows)``: take in the outcome
   of the actions just chosen;
4. :meth:`Agent.end_episode` ``(rows)``: the episode is over in ``rows`` (end-of-trial learning happens here).

:meth:`Agent.explain` ``(rows) -> Decision`` says, before an :meth:`Agent.act`, what that act will weigh: the action
distribution and, for the active-inference agents, each action's expected free energy and its terms.

All arrays have one entry per row named. A run's randomness comes only from its own stream
(:class:`dpefe._src.seeds.UniformStreams`), seeded from that run's seed, so a run behaves the same in any batch.

Each agent class takes its hyperparameters as one frozen config dataclass (:class:`AgentConfig` subclasses),
given whole (``config=``) or as keyword options of the constructor, checked against the class's config: a
misspelt option is refused under the name of the class called.
"""

from __future__ import annotations

import dataclasses
from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, ClassVar, NamedTuple, TypeVar

import numpy as np

from .. import checks
from ..errors import ConfigError
from ..seeds import SeedLike, UniformStreams, as_rows

__all__ = ["Agent", "AgentConfig", "Decision"]

Cfg = TypeVar("Cfg", bound="AgentConfig")


@dataclasses.dataclass(frozen=True, kw_only=True)
class AgentConfig:
    """Base of the agents' settings. Subclasses add fields with defaults and check them in ``__post_init__``."""

    @classmethod
    def build(cls: type[Cfg], config: Cfg | None, options: Mapping[str, Any], *, owner: str) -> Cfg:
        """``config`` (default: the defaults) with ``options`` replacing fields; unknown options are refused
        under ``owner`` (the agent class called)."""
        if config is not None and not isinstance(config, cls):
            raise ConfigError("config", f"{owner} takes a {cls.__name__}, got {type(config).__name__}")
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(options) - names)
        if unknown:
            raise ConfigError(unknown[0], f"not an option of {owner}; its options are {', '.join(sorted(names))}")
        base = config if config is not None else cls()
        return dataclasses.replace(base, **options) if options else base


class Decision(NamedTuple):
    """What an agent weighs at one decision of ``k`` rows (:meth:`Agent.explain`); None where the agent has no such
    quantity. The active-inference agents' expected free energy of each action splits into its first step's terms
    and the rest of the plan (:mod:`dpefe._src.planning.terms`)::

        efe = risk + ambiguity - novelty + future

    Attributes:
        probabilities: ``[k, U]`` the distribution the next action is drawn from.
        efe: ``[k, U]`` each action's expected free energy as the agent acts on it (NaN in a row that acts
            without a plan: a DPEFE plan spent with ``beyond_horizon="random"``).
        risk, ambiguity, novelty, future: ``[k, U]`` its terms (``novelty`` weighted by the agent's ``eta``).
        horizon: ``[k]`` decisions the plan looks ahead from this one, this one included (0: no plan).
        values: ``[k, U]`` the action values of the tabular agents (``Q[o, u]`` at the current observation).
    """

    probabilities: np.ndarray
    efe: np.ndarray | None = None
    risk: np.ndarray | None = None
    ambiguity: np.ndarray | None = None
    novelty: np.ndarray | None = None
    future: np.ndarray | None = None
    horizon: np.ndarray | None = None
    values: np.ndarray | None = None


class Agent(ABC):
    """Base class of all agents: N runs, each with its own random stream.

    Args:
        num_obs: number of observations the agent can receive (for an MDP, the states).
        num_actions: number of actions ``U``.
        seeds: one seed per run; the batch size ``N`` is ``len(seeds)``.
    """

    #: The agent's command-line name (``dpefe run --agent NAME``).
    name: ClassVar[str] = ""
    #: One line for ``dpefe list``.
    summary: ClassVar[str] = ""
    #: The agent's settings class.
    Config: ClassVar[type[AgentConfig]] = AgentConfig
    #: Whether :meth:`tell_goal` gives the agent a moved goal (agents with a preference ``C`` over outcomes);
    #: the others find a moved goal from their rewards.
    can_be_told: ClassVar[bool] = False

    def __init__(self, num_obs: int, num_actions: int, *, seeds: Sequence[SeedLike]) -> None:
        self.num_obs = checks.whole_number("num_obs", num_obs, low=1)
        self.num_actions = checks.whole_number("num_actions", num_actions, low=1)
        seeds = checks.seed_list(seeds)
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

    def explain(self, rows: np.ndarray | None = None) -> Decision:
        """What the next :meth:`act` of ``rows`` will weigh (:class:`Decision`), without drawing from the runs'
        streams: the actions ``act`` then takes are those it would have taken without this call. An agent that
        plans brings its plans up to date as ``act`` would. An agent that does not say (a user's own, by default)
        raises ``NotImplementedError``."""
        raise NotImplementedError(f"{type(self).__name__} does not explain its decisions")

    def end_episode(self, rows: np.ndarray | None = None) -> None:  # noqa: B027 - optional hook
        """The episode is over in ``rows``; agents that learn at the end of a trial do it here."""

    def tell_goal(self, goals: np.ndarray, rows: np.ndarray | None = None) -> None:
        """The goal of ``rows`` is now the outcome ``goals [k]`` (a told goal change; see :attr:`can_be_told`)."""
        raise ConfigError("goal_change", f"{type(self).__name__} has no preference to be told a goal")

    def save(self, path: str | Path, *, force: bool = False) -> Path:
        """Write the agent, with everything its runs hold (counts, preferences, beliefs, plans, step counters,
        random streams), to ``path``; :func:`dpefe.load_agent` reads it back, and the loaded agent continues as
        this one would. The file (``docs/agents.md``) is written whole or not at all; an existing ``path`` is
        replaced only with ``force``. Returns the path."""
        from .saving import save_agent

        return save_agent(self, path, force=force)

    def _indices(self, name: str, values: np.ndarray, k: int, high: int) -> np.ndarray:
        """``values`` as ``k`` integers in ``0..high-1``, or ConfigError naming ``name``."""
        arr = np.asarray(values)
        if arr.size != k or (arr.size and not np.issubdtype(arr.dtype, np.integer)):
            raise ConfigError(name, f"expected {k} integer entries (one per row), got {arr.dtype} {arr.shape}")
        arr = arr.astype(np.intp, copy=False).reshape(-1)
        if arr.size and (arr.min() < 0 or arr.max() >= high):
            raise ConfigError(name, f"expected values in 0..{high - 1}, got {arr.min()}..{arr.max()}")
        return arr
