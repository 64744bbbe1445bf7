"""AIF (T = 1): one-step active inference whose preference ``C`` is learned by Z-learning (section 6).

After each transition ``o_t -> o_{t+1}`` (eq:z_learning_rule, eq:learning_C, eq:learning_rule_c)::

    c(o_t) <- (1 - eta_t) c(o_t) + eta_t exp(r_t) c(o_{t+1}),     eta_t = e / (e + t)

Here ``t`` counts the run's steps (it is never reset, as in Z-learning) and ``r_t`` is the reward that came with
``o_t`` (the stream ``(o_t, r_t)`` of the paper's introduction; 0 for an episode's first observation), so ``c`` is
the desirability of being at an observation, its reward included. An episode's terminal observation has a known
desirability, ``c(o_T) = exp(r_T)`` (nothing follows it), set before ``c(o_{T-1})`` is updated. ``c`` starts at 1
(``exp(0)``: nothing known), and ``C = softmax(c)`` (the paper) or ``C = c / sum(c)`` (the published code).

The agent acts on the one-step expected free energy at its belief (:mod:`dpefe.planning.one_step`), which is what
classical, sophisticated and DP active inference all compute at ``T = 1``.
"""

from __future__ import annotations

from collections.abc import Sequence
from enum import Enum

import numpy as np

from ..errors import ConfigError
from ..inference import predict_all_actions
from ..learning import update_desirability, z_learning_rate
from ..maths import softmax
from ..planning.one_step import one_step_efe_at_belief
from ..streams import SeedLike
from .active_inference import ActiveInferenceAgent, parse_choice
from .base import check_positive

__all__ = ["AIFT1Agent", "PreferenceMap"]


class PreferenceMap(str, Enum):
    """How desirabilities ``c`` become the preference ``C``."""

    #: ``C = softmax(c)`` (the paper). The planner uses ``log C = c - logsumexp(c)`` exactly, so no preference
    #: is lost to the log floor however peaked ``C`` is.
    SOFTMAX = "softmax"
    #: ``C = c / sum(c)`` (the published code).
    NORMALISE = "normalise"


class AIFT1Agent(ActiveInferenceAgent):
    """AIF (T = 1) with learned preferences.

    Args (besides those of :class:`ActiveInferenceAgent`; ``C`` is learned and may not be given):
        e: the learning-rate parameter of ``eta_t = e / (e + t)`` (default 12000; the paper uses values > 10000).
        preference_map: ``"softmax"`` (default) or ``"normalise"``.
        ambiguity: include the expected-ambiguity term (default True).
        initial_alpha, initial_alpha_steps: act with precision ``initial_alpha`` for the first
            ``initial_alpha_steps`` steps of each episode, then with ``alpha`` (default: no such phase).
        reference_rule: the published code's form of the update (see :meth:`reference`).
    """

    name = "aif-t1"
    summary = "AIF (T = 1): one-step active inference with preferences C learned by Z-learning"

    def __init__(
        self,
        num_states: int,
        num_actions: int,
        *,
        seeds: Sequence[SeedLike],
        e: float = 12000.0,
        preference_map: PreferenceMap | str = PreferenceMap.SOFTMAX,
        ambiguity: bool = True,
        initial_alpha: float | None = None,
        initial_alpha_steps: int = 0,
        reference_rule: bool = False,
        **model: object,
    ) -> None:
        if model.get("C") is not None:
            raise ConfigError("C", "AIF (T = 1) learns its preference; use the DPEFE agent for a known C")
        super().__init__(num_states, num_actions, seeds=seeds, **model)
        self.learns_goal = False
        self.e = check_positive("e", e, allow_zero=True)
        self.preference_map = parse_choice("preference_map", preference_map, PreferenceMap)
        self.ambiguity = bool(ambiguity)
        self.initial_alpha = None if initial_alpha is None else check_positive("initial_alpha", initial_alpha)
        if int(initial_alpha_steps) < 0:
            raise ConfigError("initial_alpha_steps", f"expected a whole number >= 0, got {initial_alpha_steps!r}")
        self.initial_alpha_steps = int(initial_alpha_steps)
        self.reference_rule = bool(reference_rule)
        self.c = np.full((self.num_runs, self.num_obs), 1.0 / self.num_obs if reference_rule else 1.0)
        self._update_C(np.arange(self.num_runs))
        self._last_obs = np.zeros(self.num_runs, dtype=np.intp)
        self._last_reward = np.zeros(self.num_runs)

    @classmethod
    def reference(
        cls,
        num_states: int,
        num_actions: int,
        *,
        seeds: Sequence[SeedLike],
        e: float = 12000.0,
        **overrides: object,
    ) -> AIFT1Agent:
        """The published code's AIF (T = 1) agent (SPEC §3).

        ``A = I``; flat ``B`` counts (``1/S`` each) learned with rate ``1e10`` (in effect maximum likelihood) and
        refreshed every step; ``alpha = 1024`` for the first 100 steps of an episode, then 1; ``r = 1`` on reaching
        the goal and 0 otherwise; ``eta`` counts every step of the run; on reaching the goal ``c(goal) = e`` and
        ``c(o_t) = eta e``; ``1e-16`` is added to ``c`` after every update; ``C = c / sum(c)``; ``c`` starts at
        ``1/S``. The published runs used ``e`` = 12000 (11x11), 20000-40000 (21x21), 80000 (31x31) and 40000
        (31x31 with goal change).
        """
        settings: dict[str, object] = dict(
            b=1.0 / num_states,
            epsilon=1e-16,
            learning_rate=1e10,
            refresh="step",
            alpha=1.0,
            initial_alpha=1024.0,
            initial_alpha_steps=100,
            preference_map=PreferenceMap.NORMALISE,
            reference_rule=True,
            e=e,
        )
        settings.update(overrides)
        return cls(num_states, num_actions, seeds=seeds, **settings)

    def _update_C(self, rows: np.ndarray) -> None:
        c = self.c[rows]
        if self.preference_map is PreferenceMap.SOFTMAX:
            self.C[rows] = softmax(c, axis=-1)
        else:
            self.C[rows] = c / c.sum(axis=-1, keepdims=True)
        self.model_version[rows] += 1

    def log_preferences(self, rows: np.ndarray) -> np.ndarray:
        """``log C`` for ``rows`` up to a constant per row: ``c`` (softmax map) or ``log c`` (normalise map)."""
        return self.c[rows] if self.preference_map is PreferenceMap.SOFTMAX else np.log(self.c[rows])

    def reset(self, observations: np.ndarray, rows: np.ndarray | None = None) -> None:
        rows = self.rows(rows)
        super().reset(observations, rows)
        self._last_obs[rows] = np.asarray(observations, dtype=np.intp).reshape(-1)
        self._last_reward[rows] = 0.0

    def _action_probabilities(self, rows: np.ndarray) -> np.ndarray:
        qs_next = predict_all_actions(self.transitions(rows), self.qs[rows], tol=self.belief_tolerance)
        efe = one_step_efe_at_belief(
            self.likelihood(rows), qs_next, self.log_preferences(rows), ambiguity=self.ambiguity
        )
        if self.initial_alpha is None:
            return self._softmax_actions(efe)
        alpha = np.where(self.t[rows] < self.initial_alpha_steps, self.initial_alpha, self.alpha)
        return softmax(self.log_E - alpha[:, None] * efe, axis=-1)

    def _learn_preferences(
        self, rows: np.ndarray, obs: np.ndarray, rewards: np.ndarray, terminated: np.ndarray
    ) -> None:
        prev = self._last_obs[rows]
        eta = z_learning_rate(self.e, self.total_steps[rows])
        c = self.c[rows]
        if self.reference_rule:
            goal = rewards > 0
            c = update_desirability(c, prev, obs, goal.astype(float), eta)
            hit = np.flatnonzero(goal)
            c[hit, obs[hit]] = self.e
            c[hit, prev[hit]] = eta[hit] * self.e
            c += 1e-16
        else:
            ended = np.flatnonzero(terminated)
            c[ended, obs[ended]] = np.exp(rewards[ended])
            c = update_desirability(c, prev, obs, self._last_reward[rows], eta)
        self.c[rows] = c
        self._update_C(rows)
        self._last_obs[rows] = obs
        self._last_reward[rows] = rewards
