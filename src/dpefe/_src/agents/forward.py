"""Agents that plan forward from their current belief at every step: classical and sophisticated inference.

- :class:`CAIFAgent` enumerates all ``U**T`` policies (:func:`dpefe.caif_efe`), forms
  ``Q(pi) = softmax(-gamma G(pi))`` and acts on the marginal of the first action:
  ``P(u) = softmax(log E + alpha * log sum_{pi: pi_1 = u} Q(pi))``.
- :class:`SIAgent` searches the tree of actions and observations (:func:`dpefe.si_efe`) and acts with
  ``P(u) = softmax(log E - alpha * G(u))``.

Both share perception, learning and preferences with every active-inference agent
(:class:`~dpefe._src.agents.active_inference.ActiveInferenceAgent`); their cost per step is the planner's, which is
why the paper replaces them with DPEFE. They plan run by run, on each run's model as its engine holds it
(:class:`~dpefe._src.planning.transitions.TransitionStep`): on the sparse engine, the automatic choice when the
likelihood is known, a prediction costs the entries the model holds (a flat background and sparse slots for a
learned ``B``), and a known model is read once, not at every decision.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import numpy as np

from .. import checks
from ..maths import log_stable, softmax
from ..model import GenerativeModel
from ..planning.classical import (
    check_enumeration_fits,
    enumerate_policies,
    first_action_efe,
    first_action_marginal,
    policy_posterior,
)
from ..planning.sophisticated import SearchSettings, search
from ..seeds import SeedLike
from ..threads import small_products
from .active_inference import ActiveInferenceAgent, ActiveInferenceConfig

__all__ = ["CAIFAgent", "CAIFConfig", "SIAgent", "SIConfig", "SearchOptions"]


@dataclasses.dataclass(frozen=True, kw_only=True)
class _ForwardConfig(ActiveInferenceConfig):
    horizon: int = 1
    gamma: float = 1.0
    ambiguity: bool = True

    def __post_init__(self) -> None:
        super().__post_init__()
        checks.settle(self, "horizon", checks.horizon(self.horizon))
        checks.settle(self, "gamma", checks.precision("gamma", self.gamma))
        checks.settle(self, "ambiguity", checks.flag("ambiguity", self.ambiguity))


@dataclasses.dataclass(frozen=True, kw_only=True)
class CAIFConfig(_ForwardConfig):
    """Settings of :class:`CAIFAgent` (besides those of :class:`ActiveInferenceConfig`).

    Attributes:
        horizon: ``T``, the policy length (default 4: 256 policies with 4 actions).
        gamma: policy precision in ``Q(pi) = softmax(-gamma G(pi))`` (default 1).
        ambiguity: include the expected-ambiguity term (default True).
        memory_limit: bytes the enumeration may use (default half the available memory); a larger horizon is
            refused when the agent is made, with the policy count and the estimate, unless ``force``.
        force: enumerate even beyond ``memory_limit``.
    """

    horizon: int = 4
    memory_limit: float | None = None
    force: bool = False

    def __post_init__(self) -> None:
        super().__post_init__()
        checks.settle(self, "memory_limit", checks.memory_limit(self.memory_limit))
        checks.settle(self, "force", checks.flag("force", self.force))


_SEARCH = SearchSettings._field_defaults


@dataclasses.dataclass(frozen=True, kw_only=True)
class SearchOptions:
    """How an agent's tree search is pruned and bounded (the fields of :class:`SearchSettings` besides ``gamma``
    and ``ambiguity``, which the agent's config has too).

    Attributes:
        prune: prune the search (default True): future actions with ``Q(u | o) < action_threshold`` and
            observations with ``Q(o | u) < observation_threshold`` are not expanded (both default 1/16).
        memory_limit, force: as for :class:`CAIFConfig`, per search.
    """

    prune: bool = _SEARCH["prune"]
    action_threshold: float = _SEARCH["action_threshold"]
    observation_threshold: float = _SEARCH["observation_threshold"]
    memory_limit: float | None = None
    force: bool = False

    def settings(self) -> SearchSettings:
        """The search's settings, checked."""
        return SearchSettings(**{name: getattr(self, name) for name in SearchSettings._fields}).checked()


@dataclasses.dataclass(frozen=True, kw_only=True)
class SIConfig(SearchOptions, _ForwardConfig):
    """Settings of :class:`SIAgent` (besides those of :class:`ActiveInferenceConfig` and :class:`SearchOptions`).

    Attributes:
        horizon: ``T``, search depth (default 3).
        gamma: precision of ``Q(u | o) = softmax(-gamma G)`` inside the search (default 1).
        ambiguity: include the expected-ambiguity term (default True).
    """

    horizon: int = 3

    def __post_init__(self) -> None:
        super().__post_init__()
        self.settings()


class _ForwardPlanner(ActiveInferenceAgent):
    """Plans, for each run, from that run's belief with that run's model as its engine holds it
    (:meth:`~dpefe._src.agents.active_inference.ActiveInferenceAgent.run_models`): on the sparse engine (the
    automatic choice when the model allows it, as for DPEFE) each prediction costs the entries the model holds, not
    ``S * S``."""


class CAIFAgent(_ForwardPlanner):
    """Classical active inference: policy enumeration over a horizon (eq. 16).

    Args:
        model: the generative model (see :class:`ActiveInferenceAgent`).
        seeds: one seed per run.
        config: a :class:`CAIFConfig`; ``**options`` replace its fields.
    """

    name = "caif"
    summary = "CAIF: classical active inference, enumerating all U**T policies (default T = 4)"
    Config = CAIFConfig
    config: CAIFConfig

    def __init__(
        self, model: GenerativeModel, *, seeds: Sequence[SeedLike], config: CAIFConfig | None = None, **options
    ) -> None:
        super().__init__(model, seeds=seeds, config=config, **options)
        cfg = self.config
        check_enumeration_fits(
            self.num_states, self.num_obs, self.num_actions, cfg.horizon, memory_limit=cfg.memory_limit, force=cfg.force
        )

    def _action_probabilities(self, rows: np.ndarray) -> np.ndarray:
        cfg = self.config
        p = np.empty((rows.size, self.num_actions))
        for i, policies, G in self._policies(rows):
            marginal = first_action_marginal(policies, policy_posterior(G, gamma=cfg.gamma), self.num_actions)
            p[i] = softmax(self.log_E + cfg.alpha * log_stable(marginal))
        return p

    def _action_efe(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Each first action's expected free energy: the soft minimum of its policies'
        (:func:`~dpefe._src.planning.classical.first_action_efe`)."""
        efe = np.empty((rows.size, self.num_actions))
        for i, policies, G in self._policies(rows):
            efe[i] = first_action_efe(policies, G, self.num_actions, gamma=self.config.gamma)
        return efe, np.full(rows.size, self.config.horizon)

    def _policies(self, rows: np.ndarray):
        """``(i, policies [P, T], G [P])`` of each of ``rows`` (position ``i``), enumerated from its belief."""
        cfg = self.config
        with small_products():
            for i, n, A, B, novelty in self.run_models(rows):
                policies, G = enumerate_policies(
                    A, B, self.log_C[n], self.qs[n], cfg.horizon, ambiguity=cfg.ambiguity, novelty=novelty
                )
                yield i, policies, G


class SIAgent(_ForwardPlanner):
    """Sophisticated inference: recursive tree search over actions and observations (eqs. 25-26).

    Args:
        model: the generative model (see :class:`ActiveInferenceAgent`).
        seeds: one seed per run.
        config: an :class:`SIConfig`; ``**options`` replace its fields.
    """

    name = "si"
    summary = "SI: sophisticated inference, tree search over actions and observations with pruning (T = 3)"
    Config = SIConfig
    config: SIConfig

    def __init__(
        self, model: GenerativeModel, *, seeds: Sequence[SeedLike], config: SIConfig | None = None, **options
    ) -> None:
        super().__init__(model, seeds=seeds, config=config, **options)
        self._settings = self.config.settings()

    def _action_probabilities(self, rows: np.ndarray) -> np.ndarray:
        return self._softmax_actions(self._action_efe(rows)[0])

    def _action_efe(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The search's value of each root action."""
        efe = np.empty((rows.size, self.num_actions))
        T = self.config.horizon
        with small_products():
            for i, n, A, B, novelty in self.run_models(rows):
                efe[i] = search(A, B, self.log_C[n], self.qs[n], T, self._settings, novelty=novelty).G_root
        return efe, np.full(rows.size, T)
