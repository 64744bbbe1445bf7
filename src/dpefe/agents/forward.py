"""Agents that plan forward from their current belief at every step: classical and sophisticated inference.

- :class:`CAIFAgent` enumerates all ``U**T`` policies (:func:`dpefe.planning.classical.caif_efe`), forms
  ``Q(pi) = softmax(-gamma G(pi))`` and acts on the marginal of the first action:
  ``P(u) = softmax(log E + alpha * log sum_{pi: pi_1 = u} Q(pi))``.
- :class:`SIAgent` searches the tree of actions and observations (:func:`dpefe.planning.sophisticated.si_efe`)
  and acts with ``P(u) = softmax(log E - alpha * G(u))``.

Both share perception, learning and preferences with every active-inference agent
(:class:`~dpefe.agents.active_inference.ActiveInferenceAgent`); their cost per step is the planner's, which is
why the paper replaces them with DPEFE.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..maths import log_stable, softmax
from ..planning.classical import caif_efe, check_enumeration_fits, first_action_marginal, policy_posterior
from ..planning.sophisticated import si_efe
from ..streams import SeedLike
from .active_inference import ActiveInferenceAgent
from .base import check_positive, check_probability
from .dpefe import check_horizon

__all__ = ["CAIFAgent", "SIAgent"]


class _ForwardPlanner(ActiveInferenceAgent):
    """Plans, for each run, from that run's belief with that run's model."""

    def _models(self, rows: np.ndarray):
        A, B = self.likelihood(rows), self.transitions(rows)
        for i, n in enumerate(rows):
            yield i, n, (A if A.ndim == 2 else A[i]), (B if B.ndim == 3 else B[i])


class CAIFAgent(_ForwardPlanner):
    """Classical active inference: policy enumeration over a horizon (eq:EFE_CAI_eqn).

    Args (besides those of :class:`ActiveInferenceAgent`):
        horizon: ``T``, the policy length (default 4: 256 policies with 4 actions).
        gamma: policy precision in ``Q(pi) = softmax(-gamma G(pi))`` (default 1).
        ambiguity: include the expected-ambiguity term (default True).
        memory_limit: bytes the enumeration may use (default half the available memory); a larger horizon is
            refused when the agent is made, with the policy count and the estimate, unless ``force``.
    """

    name = "caif"
    summary = "CAIF: classical active inference, enumerating all U**T policies (default T = 4)"

    def __init__(
        self,
        num_states: int,
        num_actions: int,
        *,
        seeds: Sequence[SeedLike],
        horizon: int = 4,
        gamma: float = 1.0,
        ambiguity: bool = True,
        memory_limit: float | None = None,
        force: bool = False,
        **model: object,
    ) -> None:
        super().__init__(num_states, num_actions, seeds=seeds, **model)
        self.horizon = check_horizon(horizon)
        self.gamma = check_positive("gamma", gamma, allow_zero=True)
        self.ambiguity = bool(ambiguity)
        self.memory_limit = memory_limit
        self.force = bool(force)
        check_enumeration_fits(
            self.num_states, self.num_obs, self.num_actions, self.horizon, memory_limit=memory_limit, force=force
        )

    def _action_probabilities(self, rows: np.ndarray) -> np.ndarray:
        p = np.empty((rows.size, self.num_actions))
        for i, n, A, B in self._models(rows):
            policies, G = caif_efe(
                A,
                B,
                self.C[n],
                self.qs[n],
                self.horizon,
                ambiguity=self.ambiguity,
                memory_limit=self.memory_limit,
                force=self.force,
            )
            marginal = first_action_marginal(policies, policy_posterior(G, gamma=self.gamma), self.num_actions)
            p[i] = softmax(self.log_E + self.alpha * log_stable(marginal))
        return p


class SIAgent(_ForwardPlanner):
    """Sophisticated inference: recursive tree search over actions and observations (eq:SIAF_equation_3).

    Args (besides those of :class:`ActiveInferenceAgent`):
        horizon: ``T``, search depth (default 3).
        gamma: precision of ``Q(u | o) = softmax(-gamma G)`` inside the search (default 1).
        ambiguity: include the expected-ambiguity term (default True).
        prune: prune the search (default True): future actions with ``Q(u | o) < action_threshold`` and
            observations with ``Q(o | u) < observation_threshold`` are not expanded (both default 1/16).
    """

    name = "si"
    summary = "SI: sophisticated inference, tree search over actions and observations with pruning (T = 3)"

    def __init__(
        self,
        num_states: int,
        num_actions: int,
        *,
        seeds: Sequence[SeedLike],
        horizon: int = 3,
        gamma: float = 1.0,
        ambiguity: bool = True,
        prune: bool = True,
        action_threshold: float = 1 / 16,
        observation_threshold: float = 1 / 16,
        **model: object,
    ) -> None:
        super().__init__(num_states, num_actions, seeds=seeds, **model)
        self.horizon = check_horizon(horizon)
        self.gamma = check_positive("gamma", gamma, allow_zero=True)
        self.ambiguity = bool(ambiguity)
        self.prune = bool(prune)
        self.action_threshold = check_probability("action_threshold", action_threshold)
        self.observation_threshold = check_probability("observation_threshold", observation_threshold)

    def _action_probabilities(self, rows: np.ndarray) -> np.ndarray:
        efe = np.empty((rows.size, self.num_actions))
        for i, n, A, B in self._models(rows):
            efe[i] = si_efe(
                A,
                B,
                self.C[n],
                self.qs[n],
                self.horizon,
                gamma=self.gamma,
                ambiguity=self.ambiguity,
                prune=self.prune,
                action_threshold=self.action_threshold,
                observation_threshold=self.observation_threshold,
            )
        return self._softmax_actions(efe)
