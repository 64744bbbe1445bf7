"""Baselines: tabular Q-learning, Dyna-Q and a random agent, batched over runs.

Q-learning (Watkins 1992), for the transition ``(o, u, r, o')``::

    Q[o, u] += step_size * (r + discount * (1 - terminal) * max_u' Q[o', u'] - Q[o, u])

A truncated (timed-out) step is not terminal: it bootstraps. With ``terminal_bootstrap=True`` terminal steps
bootstrap too, as in the published code. Actions are epsilon-greedy; greedy ties are broken uniformly at random
(``tie_break="random"``) or towards the lowest action index (``"first"``, numpy's ``argmax``, the published code).

Dyna-Q (Sutton 1990; Peng & Williams 1993) adds a model holding the last outcome ``(r, o', terminal)`` of every
``(o, u)`` tried, and after each real step replays ``planning_steps`` transitions drawn uniformly from the pairs
tried so far (the one just written included), each with the Q-learning update.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Sequence

import numpy as np

from .. import checks
from ..checks import Choice
from ..kernels.records import Q_LEARNING, RANDOM, QRule, Stream, TabularState
from ..seeds import SeedLike
from .protocol import Agent, AgentConfig, Decision

__all__ = ["QLearningAgent", "QLearningConfig", "DynaQAgent", "DynaQConfig", "RandomAgent", "TieBreak"]


class TieBreak(Choice):
    """How a greedy choice between actions of equal value is made."""

    #: Uniformly at random among the tied actions.
    RANDOM = "random"
    #: The lowest action index (numpy's ``argmax``, the published code).
    FIRST = "first"


@dataclasses.dataclass(frozen=True, kw_only=True)
class QLearningConfig(AgentConfig):
    """Settings of :class:`QLearningAgent`.

    Attributes:
        epsilon: exploration probability (default 0.1).
        step_size: learning rate of the update (default 0.5).
        discount: ``gamma`` of the target (default 1, episodic tasks).
        initial_q: initial value of every ``Q[o, u]`` (default 0).
        terminal_bootstrap: bootstrap through terminal steps (default False; the published code does).
        tie_break: ``"random"`` (default) or ``"first"``.
    """

    epsilon: float = 0.1
    step_size: float = 0.5
    discount: float = 1.0
    initial_q: float = 0.0
    terminal_bootstrap: bool = False
    tie_break: TieBreak = TieBreak.RANDOM

    def __post_init__(self) -> None:
        fields = {
            "epsilon": checks.probability("epsilon", self.epsilon),
            "step_size": checks.probability("step_size", self.step_size),
            "discount": checks.probability("discount", self.discount),
            "initial_q": checks.real_number("initial_q", self.initial_q),
            "terminal_bootstrap": checks.flag("terminal_bootstrap", self.terminal_bootstrap),
            "tie_break": checks.choice("tie_break", self.tie_break, TieBreak),
        }
        for name, value in fields.items():
            checks.settle(self, name, value)

    @classmethod
    def reference(cls, **options) -> QLearningConfig:
        """The published code's settings: epsilon 0.1, step size 0.5, discount 1, ``Q = 0``, no terminal
        handling, greedy ties to the lowest action index."""
        return cls.build(cls(terminal_bootstrap=True, tie_break=TieBreak.FIRST), options, owner=cls.__name__)


#: The most replays per real step of Dyna-Q (each draws one uniform per run per step).
MAX_PLANNING_STEPS = 500


@dataclasses.dataclass(frozen=True, kw_only=True)
class DynaQConfig(QLearningConfig):
    """Settings of :class:`DynaQAgent` (besides those of :class:`QLearningConfig`).

    Attributes:
        planning_steps: ``n``, model transitions replayed after each real step (default 10, at most 500).
    """

    planning_steps: int = 10

    def __post_init__(self) -> None:
        super().__post_init__()
        steps = checks.whole_number("planning_steps", self.planning_steps, high=MAX_PLANNING_STEPS)
        checks.settle(self, "planning_steps", steps)


class QLearningAgent(Agent):
    """Tabular epsilon-greedy Q-learning for N runs.

    Args:
        num_obs: observations (the agent treats each as a state).
        num_actions: ``U``.
        seeds: one seed per run.
        config: a :class:`QLearningConfig`; ``**options`` replace its fields.
    """

    name = "q-learning"
    summary = "Q-learning: tabular, epsilon-greedy, model-free (Watkins 1992)"
    Config = QLearningConfig
    config: QLearningConfig

    def __init__(
        self,
        num_obs: int,
        num_actions: int,
        *,
        seeds: Sequence[SeedLike],
        config: QLearningConfig | None = None,
        **options,
    ) -> None:
        self.config = self.Config.build(config, options, owner=type(self).__name__)
        super().__init__(num_obs, num_actions, seeds=seeds)
        self.Q = np.full((self.num_runs, self.num_obs, self.num_actions), self.config.initial_q)
        self.obs = np.zeros(self.num_runs, dtype=np.intp)
        self._no_draws = np.zeros((self.num_runs, 0))
        self._no_model = no_model()

    @classmethod
    def reference(cls, num_obs: int, num_actions: int, *, seeds: Sequence[SeedLike], **options):
        """The published code's agent (:meth:`QLearningConfig.reference`)."""
        return cls(num_obs, num_actions, seeds=seeds, config=cls.Config.reference(**options))

    def reset(self, observations: np.ndarray, rows: np.ndarray | None = None) -> None:
        """A new episode in ``rows`` starts at the observations ``[k]``."""
        rows = self.rows(rows)
        self.obs[rows] = self._indices("observations", observations, rows.size, self.num_obs)

    @functools.cached_property
    def rule(self) -> QRule:
        """The settings the compiled steps read (:class:`~dpefe._src.kernels.records.QRule`)."""
        cfg = self.config
        return QRule(
            float(cfg.epsilon), cfg.tie_break is TieBreak.RANDOM, bool(cfg.terminal_bootstrap), float(cfg.step_size),
            float(cfg.discount), int(getattr(cfg, "planning_steps", 0)),
        )  # fmt: skip

    def compiled_state(self) -> TabularState:
        """What the compiled rollout reads and updates in place (:class:`~dpefe._src.kernels.records.TabularState`)."""
        return TabularState(Q_LEARNING, self.Q, self.obs, self.rule, self.replay_model(), Stream(*self.random.arrays))

    def act(self, rows: np.ndarray | None = None) -> np.ndarray:
        """An epsilon-greedy action ``[k]`` per row at its observation (two uniforms of the row's stream: explore
        or not, and the tie)."""
        from ..kernels.tabular import epsilon_greedy  # numba is imported on first use

        rows = self.rows(rows)
        out = np.empty(rows.size, dtype=np.intp)
        epsilon_greedy(self.Q, self.obs, rows, self.random.draw(rows, size=2), self.rule, out)
        return out

    def explain(self, rows: np.ndarray | None = None) -> Decision:
        """The epsilon-greedy distribution at each row's observation and the values ``Q[o, u]`` it is greedy in:
        ``epsilon / U`` on every action plus ``1 - epsilon`` on the greedy one (shared among ties with
        ``tie_break="random"``, on the first of them otherwise)."""
        rows = self.rows(rows)
        q = self.Q[rows, self.obs[rows]]
        best = q == q.max(axis=1, keepdims=True)
        if self.config.tie_break is TieBreak.FIRST:
            best = np.arange(self.num_actions) == np.argmax(q, axis=1)[:, None]
        eps = self.config.epsilon
        p = eps / self.num_actions + (1.0 - eps) * best / best.sum(axis=1, keepdims=True)
        return Decision(p, values=q.copy())

    def observe(self, actions, observations, rewards, terminated, truncated, rows=None) -> None:
        """The Q-learning update of each row's step (``Q[o, u] += step_size * (r + discount * max Q[o'] -
        Q[o, u])``, no bootstrap past a terminal step unless ``terminal_bootstrap``), then Dyna-Q's replays."""
        rows = self.rows(rows)
        k = rows.size
        actions = self._indices("actions", actions, k, self.num_actions)
        next_obs = self._indices("observations", observations, k, self.num_obs)
        rewards = np.asarray(rewards, dtype=float).reshape(-1)
        terminated = np.asarray(terminated, dtype=bool).reshape(-1)
        from ..kernels.tabular import q_learn

        steps = (self.obs[rows], actions, rewards, next_obs, terminated)
        q_learn(self.Q, rows, steps, self.rule, self.replay_model(), self._replay_draws(rows))
        self.obs[rows] = next_obs

    def replay_model(self) -> tuple:
        """The last-outcome model (Dyna-Q); tables with no rows for Q-learning."""
        return self._no_model

    def _replay_draws(self, rows: np.ndarray) -> np.ndarray:
        return self._no_draws[: rows.size]


def no_model() -> tuple[np.ndarray, ...]:
    """The last-outcome model of an agent without one (Q-learning): the Dyna-Q tables with no rows."""
    return (
        np.zeros((0, 1, 1), dtype=np.intp), np.zeros((0, 1, 1)), np.zeros((0, 1, 1), dtype=bool),
        np.zeros((0, 1), dtype=np.intp), np.zeros(0, dtype=np.intp),
    )  # fmt: skip


class DynaQAgent(QLearningAgent):
    """Dyna-Q: Q-learning plus ``planning_steps`` replays per real step from a last-outcome model.

    Args: as :class:`QLearningAgent`, with a :class:`DynaQConfig`.
    """

    name = "dyna-q"
    summary = "Dyna-Q: Q-learning plus n = 10 replays per step from a learned last-outcome model"
    Config = DynaQConfig
    config: DynaQConfig

    def __init__(
        self,
        num_obs: int,
        num_actions: int,
        *,
        seeds: Sequence[SeedLike],
        config: DynaQConfig | None = None,
        **options,
    ) -> None:
        super().__init__(num_obs, num_actions, seeds=seeds, config=config, **options)
        N, O, U = self.num_runs, self.num_obs, self.num_actions
        self.model_next = np.full((N, O, U), -1, dtype=np.intp)
        self.model_reward = np.zeros((N, O, U))
        self.model_terminal = np.zeros((N, O, U), dtype=bool)
        # Pairs tried so far, in the order first tried: pair = o * U + u.
        self._tried = np.zeros((N, O * U), dtype=np.intp)
        self.num_tried = np.zeros(N, dtype=np.intp)

    def replay_model(self) -> tuple:
        return (self.model_next, self.model_reward, self.model_terminal, self._tried, self.num_tried)

    def _replay_draws(self, rows: np.ndarray) -> np.ndarray:
        n = self.config.planning_steps
        return self.random.draw(rows, size=n) if n else np.zeros((rows.size, 0))


class RandomAgent(Agent):
    """Uniformly random actions, for N runs (it has no settings: ``config`` and options must be empty)."""

    name = "random"
    summary = "Random: uniformly random actions (the baseline every learner must beat)"

    def __init__(
        self, num_obs: int, num_actions: int, *, seeds: Sequence[SeedLike], config: AgentConfig | None = None, **options
    ) -> None:
        self.config = self.Config.build(config, options, owner=type(self).__name__)
        super().__init__(num_obs, num_actions, seeds=seeds)

    def reset(self, observations: np.ndarray, rows: np.ndarray | None = None) -> None:
        """Nothing to reset; the observations ``[k]`` are checked."""
        rows = self.rows(rows)
        self._indices("observations", observations, rows.size, self.num_obs)

    def compiled_state(self) -> TabularState:
        """What the compiled rollout reads and updates in place (:class:`~dpefe._src.kernels.records.TabularState`;
        no Q table)."""
        rule = QRule(0.0, False, False, 0.0, 0.0, 0)
        no_q = np.zeros((0, 1, 1)), np.zeros(0, dtype=np.intp)
        return TabularState(RANDOM, *no_q, rule, no_model(), Stream(*self.random.arrays))

    def act(self, rows: np.ndarray | None = None) -> np.ndarray:
        """A uniformly random action ``[k]`` per row (one uniform of the row's stream)."""
        u = self.random.draw(self.rows(rows))
        return np.minimum((u * self.num_actions).astype(np.intp), self.num_actions - 1)

    def explain(self, rows: np.ndarray | None = None) -> Decision:
        """Uniform over the actions."""
        rows = self.rows(rows)
        return Decision(np.full((rows.size, self.num_actions), 1.0 / self.num_actions))

    def observe(self, actions, observations, rewards, terminated, truncated, rows=None) -> None:
        """Nothing is learned."""
