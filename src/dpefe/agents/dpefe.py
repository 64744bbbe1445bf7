"""The DPEFE agent (Algorithm 1).

DPEFE plans with :func:`dpefe.planning.dp.dp_efe` — a table ``G[k, u, s]`` for every state — and acts with
``P(u) = softmax(log E - alpha * sum_s qs[s] G[k, u, s])`` (eq:action_sampling). Because the table is a pure function
of the model (``A``, ``B``, ``C``), it is recomputed only when the model changed; the re-planning policy decides
which decision index ``k`` the agent reads:

- ``replan="episode"`` (default): one plan per episode, made on the model as it is when the episode starts and
  followed step by step (``k`` = steps into the episode), as Algorithm 1 and the published code do;
- ``replan="model-change"``: a plan starts at each episode and whenever the model changed, and is followed
  (``k`` = steps since it started) until the next change;
- ``replan="receding"``: every step is the first decision of a horizon-``T`` plan made on the current model
  (``k = 0``; the table is recomputed whenever the model changed).

When a followed plan runs out (``k == T``), ``beyond_horizon="replan"`` (default) starts a new one on the model as
it is then and ``beyond_horizon="random"`` takes uniformly random actions until the episode ends (the published
code). A model "changed" when one of its means moved, in total since the last plan, by more than the agent's
``replan_tolerance``, or when ``C`` changed.

Measured on the 11x11 maze (5 seeds x 30 episodes, mean steps of the last 10 episodes; time for all of it):
deterministic, episode 19.4 (0.8 s) against model-change 20.5 (1.4 s) and receding 30.9 (1.7 s); stochastic,
episode 36.3 (7.8 s) against model-change 32.4 (68 s). Per-episode plans learn as well and cost a fraction, which is
why they are the default.
"""

from __future__ import annotations

from collections.abc import Sequence
from enum import Enum

import numpy as np

from ..errors import ConfigError
from ..maths import log_stable, softmax
from ..planning.dp import dp_efe, efe_at_belief
from ..streams import SeedLike
from .active_inference import ActiveInferenceAgent, parse_choice
from .base import check_positive

__all__ = ["DPEFEAgent", "Replan", "BeyondHorizon", "random_transition_prior", "check_horizon"]


class Replan(str, Enum):
    """Which decision of the current plan the DPEFE agent reads, and when a new plan starts."""

    RECEDING = "receding"
    MODEL_CHANGE = "model-change"
    EPISODE = "episode"


class BeyondHorizon(str, Enum):
    """What a DPEFE agent following a plan does once it has taken all ``T`` planned decisions."""

    REPLAN = "replan"
    RANDOM = "random"


def check_horizon(horizon: int) -> int:
    if isinstance(horizon, bool) or not isinstance(horizon, int | np.integer) or horizon < 1:
        raise ConfigError("horizon", f"expected a whole number >= 1, got {horizon!r}")
    return int(horizon)


def random_transition_prior(seeds: Sequence[SeedLike], num_states: int, num_actions: int) -> np.ndarray:
    """Random Dirichlet counts ``[N, S, S, U]``, each column normalised to total 1 (the published DPEFE prior).

    Each run's prior comes from a child of its own seed, so it does not depend on the batch.
    """
    out = np.empty((len(seeds), num_states, num_states, num_actions))
    for n, seed in enumerate(seeds):
        ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
        prior_seed = np.random.SeedSequence(ss.entropy, spawn_key=(*ss.spawn_key, 2**31 - 1))
        counts = np.random.default_rng(prior_seed).random((num_states, num_states, num_actions))
        out[n] = counts / counts.sum(axis=0, keepdims=True)
    return out


class DPEFEAgent(ActiveInferenceAgent):
    """Active inference with expected free energy by dynamic programming (Algorithm 1).

    Args (besides those of :class:`ActiveInferenceAgent`):
        horizon: ``T``, decisions planned (default 80, the paper's).
        gamma: precision of the action distribution inside the plan (default 1).
        ambiguity: include the expected-ambiguity term (default True).
        replan: ``"episode"`` (default), ``"model-change"`` or ``"receding"`` (see the module docstring).
        beyond_horizon: ``"replan"`` (default) or ``"random"``.
    """

    name = "dpefe"
    summary = "DPEFE: expected free energy by backward induction over a horizon (default T = 80), learned B"

    def __init__(
        self,
        num_states: int,
        num_actions: int,
        *,
        seeds: Sequence[SeedLike],
        horizon: int = 80,
        gamma: float = 1.0,
        ambiguity: bool = True,
        replan: Replan | str = Replan.EPISODE,
        beyond_horizon: BeyondHorizon | str = BeyondHorizon.REPLAN,
        **model: object,
    ) -> None:
        super().__init__(num_states, num_actions, seeds=seeds, **model)
        self.horizon = check_horizon(horizon)
        self.gamma = check_positive("gamma", gamma, allow_zero=True)
        self.ambiguity = bool(ambiguity)
        self.replan = parse_choice("replan", replan, Replan)
        self.beyond_horizon = parse_choice("beyond_horizon", beyond_horizon, BeyondHorizon)
        N = self.num_runs
        self._G: np.ndarray | None = None  # [N, T, U, S], allocated at the first plan
        self._plan_version = np.full(N, -1, dtype=np.int64)  # model_version the table was computed on
        self._clock = np.zeros(N, dtype=np.int64)  # decisions taken since the followed plan started
        self._episode_start = np.ones(N, dtype=bool)
        #: Number of times each run's table was computed (for tests and benchmarks).
        self.plans_computed = np.zeros(N, dtype=np.int64)

    @classmethod
    def reference(
        cls, num_states: int, num_actions: int, *, seeds: Sequence[SeedLike], goal: int, **overrides: object
    ) -> DPEFEAgent:
        """The published code's DPEFE agent (SPEC §3).

        ``A = I``; a random prior ``B`` (columns normalised, total count 1 per ``(s, u)``) learned with rate 1 and
        refreshed every step; ``C = softmax(100 * onehot(goal))``, known from the start; ``gamma = 1``;
        ``alpha = 1024``; one plan per episode of 79 decisions (the published ``N = 80`` counts time points),
        then uniformly random actions.
        """
        logits = np.zeros(num_states)
        logits[goal] = 100.0
        settings: dict[str, object] = dict(
            b=random_transition_prior(seeds, num_states, num_actions),
            epsilon=1e-16,
            learning_rate=1.0,
            refresh="step",
            C=softmax(logits),
            alpha=1024.0,
            gamma=1.0,
            horizon=79,
            replan=Replan.EPISODE,
            beyond_horizon=BeyondHorizon.RANDOM,
        )
        settings.update(overrides)
        return cls(num_states, num_actions, seeds=seeds, **settings)

    # ---------------------------------------------------------------- planning

    def plan(self, rows: np.ndarray | None = None) -> np.ndarray:
        """The current table ``G [k, T, U, S]`` of ``rows``, recomputed where the model changed since."""
        rows = self.rows(rows)
        stale = rows[self._plan_version[rows] != self.model_version[rows]]
        if self._G is None:
            self._G = np.zeros((self.num_runs, self.horizon, self.num_actions, self.num_states))
        if stale.size:
            self._G[stale] = dp_efe(
                self.likelihood(stale),
                self.transitions(stale),
                None,
                self.horizon,
                log_C=log_stable(self.C[stale]),
                gamma=self.gamma,
                ambiguity=self.ambiguity,
            )
            self._plan_version[stale] = self.model_version[stale]
            self.plans_computed[stale] += 1
        return self._G[rows]

    def _start_episode(self, rows: np.ndarray) -> None:
        self._episode_start[rows] = True

    def _action_probabilities(self, rows: np.ndarray) -> np.ndarray:
        T = self.horizon
        changed = self._plan_version[rows] != self.model_version[rows]
        exhausted = self._clock[rows] >= T
        follow_on = exhausted & (self.beyond_horizon is BeyondHorizon.REPLAN)
        if self.replan is Replan.RECEDING:
            restart = np.ones(rows.size, dtype=bool)
        elif self.replan is Replan.MODEL_CHANGE:
            restart = self._episode_start[rows] | changed | follow_on
        else:
            restart = self._episode_start[rows] | follow_on
        self._clock[rows[restart]] = 0
        self._episode_start[rows] = False

        # Under "episode", a table is only recomputed when a plan starts, never within it.
        planned = rows if self.replan is not Replan.EPISODE else rows[restart]
        self.plan(planned)
        k = np.minimum(self._clock[rows], T - 1)
        efe = efe_at_belief(self._G[rows], self.qs[rows], k)
        p = self._softmax_actions(efe)
        random = self._clock[rows] >= T
        p[random] = 1.0 / self.num_actions
        return p

    def _after_act(self, rows: np.ndarray, actions: np.ndarray) -> None:
        self._clock[rows] += 1
