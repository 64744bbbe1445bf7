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

from collections.abc import Sequence

import numpy as np

from ..errors import ConfigError
from ..streams import SeedLike
from .base import Agent, check_probability

__all__ = ["QLearningAgent", "DynaQAgent", "RandomAgent", "q_learning_target"]


def q_learning_target(Q_next: np.ndarray, rewards: np.ndarray, terminal: np.ndarray, discount: float) -> np.ndarray:
    """``r + discount * (1 - terminal) * max_u Q_next[u]`` for ``Q_next [k, U]``."""
    return rewards + discount * np.where(terminal, 0.0, Q_next.max(axis=-1))


def _greedy(Q: np.ndarray, u: np.ndarray, random_ties: bool) -> np.ndarray:
    """The action of largest ``Q [k, U]``; ties broken by the uniform ``u [k]`` or towards the lowest index."""
    if not random_ties:
        return np.argmax(Q, axis=-1)
    best = Q == Q.max(axis=-1, keepdims=True)
    count = best.sum(axis=-1)
    pick = np.minimum((u * count).astype(np.intp), count - 1)  # which of the tied actions
    return np.argmax(np.cumsum(best, axis=-1) > pick[:, None], axis=-1)


class QLearningAgent(Agent):
    """Tabular epsilon-greedy Q-learning for N runs.

    Args:
        num_obs: observations (the agent treats each as a state).
        num_actions: ``U``.
        seeds: one seed per run.
        epsilon: exploration probability (default 0.1).
        step_size: learning rate of the update (default 0.5).
        discount: ``gamma`` of the target (default 1, episodic tasks).
        initial_q: initial value of every ``Q[o, u]`` (default 0).
        terminal_bootstrap: bootstrap through terminal steps (default False; the published code does).
        tie_break: ``"random"`` (default) or ``"first"``.
    """

    name = "q-learning"
    summary = "Q-learning: tabular, epsilon-greedy, model-free (Watkins 1992)"

    def __init__(
        self,
        num_obs: int,
        num_actions: int,
        *,
        seeds: Sequence[SeedLike],
        epsilon: float = 0.1,
        step_size: float = 0.5,
        discount: float = 1.0,
        initial_q: float = 0.0,
        terminal_bootstrap: bool = False,
        tie_break: str = "random",
    ) -> None:
        super().__init__(num_obs, num_actions, seeds=seeds)
        self.epsilon = check_probability("epsilon", epsilon)
        self.step_size = check_probability("step_size", step_size)
        self.discount = check_probability("discount", discount)
        if not np.isfinite(initial_q):
            raise ConfigError("initial_q", f"expected a finite number, got {initial_q!r}")
        if tie_break not in ("random", "first"):
            raise ConfigError("tie_break", f"expected 'random' or 'first', got {tie_break!r}")
        self.random_ties = tie_break == "random"
        self.terminal_bootstrap = bool(terminal_bootstrap)
        self.Q = np.full((self.num_runs, self.num_obs, self.num_actions), float(initial_q))
        self.obs = np.zeros(self.num_runs, dtype=np.intp)

    @classmethod
    def reference(cls, num_obs: int, num_actions: int, *, seeds: Sequence[SeedLike], **overrides: object):
        """The published code's settings: epsilon 0.1, step size 0.5, discount 1, ``Q = 0``, no terminal handling,
        greedy ties to the lowest action index."""
        settings: dict[str, object] = dict(
            epsilon=0.1,
            step_size=0.5,
            discount=1.0,
            initial_q=0.0,
            terminal_bootstrap=True,
            tie_break="first",
        )
        settings.update(overrides)
        return cls(num_obs, num_actions, seeds=seeds, **settings)

    def reset(self, observations: np.ndarray, rows: np.ndarray | None = None) -> None:
        self.obs[self.rows(rows)] = np.asarray(observations, dtype=np.intp).reshape(-1)

    def act(self, rows: np.ndarray | None = None) -> np.ndarray:
        rows = self.rows(rows)
        u = self.random.draw(rows, size=2)
        greedy = _greedy(self.Q[rows, self.obs[rows]], u[:, 1], self.random_ties)
        explore = u[:, 0] < self.epsilon
        # The exploring draw, rescaled from [0, epsilon) to [0, 1), picks the random action.
        scaled = np.where(explore, u[:, 0] / max(self.epsilon, 1e-300), 0.0)
        random_action = np.minimum((scaled * self.num_actions).astype(np.intp), self.num_actions - 1)
        return np.where(explore, random_action, greedy)

    def _update(self, rows, obs, actions, rewards, next_obs, terminal) -> None:
        terminal = terminal & (not self.terminal_bootstrap)
        target = q_learning_target(self.Q[rows, next_obs], rewards, terminal, self.discount)
        self.Q[rows, obs, actions] += self.step_size * (target - self.Q[rows, obs, actions])

    def observe(self, actions, observations, rewards, terminated, truncated, rows=None) -> None:
        rows = self.rows(rows)
        actions = np.asarray(actions, dtype=np.intp).reshape(-1)
        next_obs = np.asarray(observations, dtype=np.intp).reshape(-1)
        rewards = np.asarray(rewards, dtype=float).reshape(-1)
        terminated = np.asarray(terminated, dtype=bool).reshape(-1)
        self._update(rows, self.obs[rows], actions, rewards, next_obs, terminated)
        self._learn_model(rows, self.obs[rows], actions, rewards, next_obs, terminated)
        self.obs[rows] = next_obs

    def _learn_model(self, rows, obs, actions, rewards, next_obs, terminated) -> None:
        """Hook for model-based variants (Dyna-Q)."""


class DynaQAgent(QLearningAgent):
    """Dyna-Q: Q-learning plus ``planning_steps`` replays per real step from a last-outcome model.

    Args (besides those of :class:`QLearningAgent`):
        planning_steps: ``n``, model transitions replayed after each real step (default 10).
    """

    name = "dyna-q"
    summary = "Dyna-Q: Q-learning plus n = 10 replays per step from a learned last-outcome model"

    def __init__(
        self,
        num_obs: int,
        num_actions: int,
        *,
        seeds: Sequence[SeedLike],
        planning_steps: int = 10,
        **settings: object,
    ) -> None:
        super().__init__(num_obs, num_actions, seeds=seeds, **settings)
        if isinstance(planning_steps, bool) or int(planning_steps) != planning_steps or planning_steps < 0:
            raise ConfigError("planning_steps", f"expected a whole number >= 0, got {planning_steps!r}")
        self.planning_steps = int(planning_steps)
        N, O, U = self.num_runs, self.num_obs, self.num_actions
        self.model_next = np.full((N, O, U), -1, dtype=np.intp)
        self.model_reward = np.zeros((N, O, U))
        self.model_terminal = np.zeros((N, O, U), dtype=bool)
        # Pairs tried so far, in the order first tried: pair = o * U + u.
        self._tried = np.zeros((N, O * U), dtype=np.intp)
        self.num_tried = np.zeros(N, dtype=np.intp)

    @classmethod
    def reference(cls, num_obs: int, num_actions: int, *, seeds: Sequence[SeedLike], **overrides: object):
        """The published code's settings (those of Q-learning) with 10 replays per real step."""
        settings: dict[str, object] = dict(planning_steps=10)
        settings.update(overrides)
        return super().reference(num_obs, num_actions, seeds=seeds, **settings)

    def _learn_model(self, rows, obs, actions, rewards, next_obs, terminated) -> None:
        new = self.model_next[rows, obs, actions] < 0
        fresh = rows[new]
        self._tried[fresh, self.num_tried[fresh]] = obs[new] * self.num_actions + actions[new]
        self.num_tried[fresh] += 1
        self.model_next[rows, obs, actions] = next_obs
        self.model_reward[rows, obs, actions] = rewards
        self.model_terminal[rows, obs, actions] = terminated
        if self.planning_steps == 0:
            return
        draws = self.random.draw(rows, size=self.planning_steps)
        for j in range(self.planning_steps):
            pick = np.minimum((draws[:, j] * self.num_tried[rows]).astype(np.intp), self.num_tried[rows] - 1)
            pair = self._tried[rows, pick]
            o, u = pair // self.num_actions, pair % self.num_actions
            self._update(
                rows,
                o,
                u,
                self.model_reward[rows, o, u],
                self.model_next[rows, o, u],
                self.model_terminal[rows, o, u],
            )


class RandomAgent(Agent):
    """Uniformly random actions, for N runs."""

    name = "random"
    summary = "Random: uniformly random actions (the baseline every learner must beat)"

    def reset(self, observations: np.ndarray, rows: np.ndarray | None = None) -> None:
        pass

    def act(self, rows: np.ndarray | None = None) -> np.ndarray:
        u = self.random.draw(self.rows(rows))
        return np.minimum((u * self.num_actions).astype(np.intp), self.num_actions - 1)

    def observe(self, actions, observations, rewards, terminated, truncated, rows=None) -> None:
        pass
