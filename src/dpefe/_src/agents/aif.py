"""AIF (T = 1): one-step active inference whose preference ``C`` is learned by Z-learning (section 6).

After each transition ``o_t -> o_{t+1}`` (eq. 35, eq. 36, eq. 37)::

    c(o_t) <- (1 - eta_t) c(o_t) + eta_t exp(r_t) c(o_{t+1}),     eta_t = e / (e + t)

Here ``t`` counts the run's steps (it is never reset, as in Z-learning) and ``r_t`` is the reward that came with
``o_t`` (the stream ``(o_t, r_t)`` of the paper's introduction; 0 for an episode's first observation), so ``c`` is
the desirability of being at an observation, its reward included. An episode's terminal observation has a known
desirability, ``c(o_T) = exp(r_T)`` (nothing follows it), set before ``c(o_{T-1})`` is updated. ``c`` starts at 1
(``exp(0)``: nothing known), and ``C = softmax(c)`` (the paper) or ``C = c / sum(c)`` (the published code).

The agent acts on the one-step expected free energy at its belief (:func:`dpefe.one_step_efe`, compiled on column
tables by the sparse engine), which is what classical, sophisticated and DP active inference compute at ``T = 1``.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Sequence

import numpy as np

from .. import checks
from ..checks import Choice
from ..errors import ConfigError
from ..kernels.records import AIFRule, AIFState, Desirability, EFETerms, PrecisionRule, Stream, ZRule
from ..maths import softmax
from ..model import Dirichlet, FullyObserved, GenerativeModel
from ..seeds import SeedLike
from .active_inference import ActiveInferenceAgent, ActiveInferenceConfig, Refresh

__all__ = ["AIFT1Agent", "AIFConfig", "PreferenceMap"]


class PreferenceMap(Choice):
    """How desirabilities ``c`` become the preference ``C``."""

    #: ``C = softmax(c)`` (the paper). The planner uses ``log C = c - logsumexp(c)`` exactly, so no preference
    #: is lost to the log floor however peaked ``C`` is.
    SOFTMAX = "softmax"
    #: ``C = c / sum(c)`` (the published code).
    NORMALISE = "normalise"


@dataclasses.dataclass(frozen=True, kw_only=True)
class AIFConfig(ActiveInferenceConfig):
    """Settings of :class:`AIFT1Agent` (besides those of :class:`ActiveInferenceConfig`).

    Attributes:
        e: the learning-rate parameter of ``eta_t = e / (e + t)`` (default 12000; the paper uses values > 10000).
        preference_map: ``"softmax"`` (default) or ``"normalise"``.
        ambiguity: include the expected-ambiguity term (default True).
        initial_alpha, initial_alpha_steps: act with precision ``initial_alpha`` for the first
            ``initial_alpha_steps`` steps of each episode, then with ``alpha`` (default: no such phase).
        reference_rule: the published code's form of the update (see :meth:`AIFT1Agent.reference`).
    """

    e: float = 12000.0
    preference_map: PreferenceMap = PreferenceMap.SOFTMAX
    ambiguity: bool = True
    initial_alpha: float | None = None
    initial_alpha_steps: int = 0
    reference_rule: bool = False

    def __post_init__(self) -> None:
        super().__post_init__()
        checks.settle(self, "e", checks.positive("e", self.e, allow_zero=True))
        checks.settle(self, "preference_map", checks.choice("preference_map", self.preference_map, PreferenceMap))
        checks.settle(self, "ambiguity", checks.flag("ambiguity", self.ambiguity))
        if self.initial_alpha is not None:
            checks.settle(self, "initial_alpha", checks.precision("initial_alpha", self.initial_alpha))
        checks.settle(self, "initial_alpha_steps", checks.whole_number("initial_alpha_steps", self.initial_alpha_steps))
        checks.settle(self, "reference_rule", checks.flag("reference_rule", self.reference_rule))


class AIFT1Agent(ActiveInferenceAgent):
    """AIF (T = 1) with learned preferences.

    Args:
        model: the generative model, without a preference (``C`` is learned).
        seeds: one seed per run.
        config: an :class:`AIFConfig`; ``**options`` replace its fields.
    """

    name = "aif-t1"
    summary = "AIF (T = 1): one-step active inference with preferences C learned by Z-learning"
    Config = AIFConfig
    config: AIFConfig
    can_be_told = False

    def __init__(
        self, model: GenerativeModel, *, seeds: Sequence[SeedLike], config: AIFConfig | None = None, **options
    ) -> None:
        if isinstance(model, GenerativeModel) and model.log_C is not None:
            raise ConfigError("C", "AIF (T = 1) learns its preference; use the DPEFE agent for a known C")
        super().__init__(model, seeds=seeds, config=config, **options)
        self.learns_goal = False
        O = self.num_obs
        self.c = np.full((self.num_runs, O), 1.0 / O if self.config.reference_rule else 1.0)
        self._last_obs = np.zeros(self.num_runs, dtype=np.intp)
        self._last_exp_reward = np.ones(self.num_runs)  # exp of the last step's reward (exp(0) at an episode's start)

    @classmethod
    def reference(
        cls, num_states: int, num_actions: int, *, seeds: Sequence[SeedLike], e: float = 12000.0, **options
    ) -> AIFT1Agent:
        """The published code's AIF (T = 1) agent.

        ``A = I``; flat ``B`` counts (``1/S`` each) learned with rate ``1e10`` (in effect maximum likelihood) and
        refreshed every step; ``alpha = 1024`` for the first 100 steps of an episode, then 1; ``r = 1`` on reaching
        the goal and 0 otherwise; ``eta`` counts every step of the run; on reaching the goal ``c(goal) = exp(1)``
        (``exp(r)`` with ``r = 1``; not the parameter ``e``) and ``c(o_t) = eta exp(1)``; ``1e-16`` is added to
        ``c`` after every update; ``C = c / sum(c)``; ``c`` starts at ``1/S``; the step that times out an episode
        updates ``c`` but not ``B`` (``learn_timeout=False``: the published loop ends there without the agent's
        last step; ``build_agent`` sets it per experiment, as the published scripts do,
        :func:`~dpefe._src.experiments.agents.reference_learns_timeout`). The published runs used ``e`` = 12000
        (11x11), 20000-40000 (21x21), 80000 (31x31) and 40000 (31x31 with goal change).

        The belief tolerance is 1e-16, the log floor: with a learning rate of 1e10 a belief entry ``q`` teaches
        ``1e10 q`` counts, so entries far below the default 1e-12 still move rarely visited columns
        (``docs/agents.md`` gives the measured effect).
        """
        S = checks.whole_number("num_states", num_states, low=1)
        U = checks.whole_number("num_actions", num_actions, low=1)
        model = GenerativeModel.create(FullyObserved(S), Dirichlet.flat((S, S, U), 1.0 / S + 1e-16))
        settings: dict[str, object] = dict(
            learning_rate=1e10,
            refresh=Refresh.STEP,
            alpha=1.0,
            initial_alpha=1024.0,
            initial_alpha_steps=100,
            preference_map=PreferenceMap.NORMALISE,
            reference_rule=True,
            e=e,
            belief_tolerance=1e-16,
            learn_timeout=False,
        )
        settings.update(options)
        return cls(model, seeds=seeds, **settings)

    @property
    def C(self) -> np.ndarray:
        """Preferences ``[N, O]`` from the desirabilities ``c``."""
        if self.config.preference_map is PreferenceMap.SOFTMAX:
            return softmax(self.c, axis=-1)
        return self.c / self.c.sum(axis=-1, keepdims=True)

    def log_preferences(self, rows: np.ndarray) -> np.ndarray:
        """``log C`` up to a constant per row, ``[N, O]`` (rows other than ``rows`` unspecified): ``c`` itself
        (softmax map) or ``log c`` (normalise map)."""
        if self.config.preference_map is PreferenceMap.SOFTMAX:
            return self.c
        out = np.empty_like(self.c)
        out[rows] = np.log(self.c[rows])
        return out

    @property
    def nbytes(self) -> int:
        return super().nbytes + self.c.nbytes

    def set_preferences(self, C: np.ndarray, rows: np.ndarray | None = None) -> None:
        raise ConfigError("C", "AIF (T = 1) learns its preference; it cannot be told one")

    def tell_goal(self, goals: np.ndarray, rows: np.ndarray | None = None) -> None:
        raise ConfigError("goal_change", "AIF (T = 1) learns its preference; it cannot be told a goal")

    def reset(self, observations: np.ndarray, rows: np.ndarray | None = None) -> None:
        rows = self.rows(rows)
        super().reset(observations, rows)
        self._last_obs[rows] = np.asarray(observations, dtype=np.intp).reshape(-1)
        self._last_exp_reward[rows] = 1.0

    @property
    def desirability(self) -> Desirability:
        """The Z-learning state of every run (the agent's arrays)."""
        return Desirability(self.c, self._last_obs, self._last_exp_reward)

    @functools.cached_property
    def z_rule(self) -> ZRule:
        """The Z-learning rule's settings (:func:`dpefe._src.kernels.rules.learn_desirability_one`)."""
        cfg = self.config
        return ZRule(float(cfg.e), bool(cfg.reference_rule), float(np.exp(np.ones(1))[0]))

    @functools.cached_property
    def precision_rule(self) -> PrecisionRule:
        """The action precision of each step (:func:`dpefe._src.kernels.rules.action_precision_one`)."""
        cfg = self.config
        initial = -1.0 if cfg.initial_alpha is None else float(cfg.initial_alpha)
        return PrecisionRule(float(cfg.alpha), initial, int(cfg.initial_alpha_steps))

    def compiled_state(self) -> AIFState:
        """What the compiled rollout reads and updates in place (:class:`~dpefe._src.kernels.records.AIFState`;
        the sparse engine's)."""
        cfg, engine = self.config, self.engine
        learn = engine.counts is not None
        rule = AIFRule(
            learn, self.precision_rule,
            EFETerms(bool(cfg.ambiguity), float(cfg.novelty) if learn else 0.0,
                     cfg.preference_map is PreferenceMap.NORMALISE),
            bool(cfg.learn_timeout), self.drift_rule, self.z_rule,
        )  # fmt: skip
        log_E = np.ascontiguousarray(self.log_E, dtype=float)
        stream = Stream(*self.random.arrays)
        return AIFState(engine.belief, engine.perception, self.counters, self.desirability, log_E, rule, stream)

    def _action_probabilities(self, rows: np.ndarray) -> np.ndarray:
        from ..kernels.rules import action_precisions

        efe, _ = self._action_efe(rows)
        alpha = np.empty(rows.size)
        action_precisions(self.t[rows], self.precision_rule, alpha)
        return self._softmax_actions(efe, alpha)

    def _action_efe(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The one-step expected free energy at each row's belief."""
        cfg = self.config
        normalise = cfg.preference_map is PreferenceMap.NORMALISE  # log C = log c, taken in the kernel
        efe = self.engine.one_step_efe(rows, self.c, cfg.ambiguity, cfg.novelty, log_of_c=normalise)
        return efe, np.ones(rows.size, dtype=np.int64)

    def _learn_preferences(
        self, rows: np.ndarray, obs: np.ndarray, rewards: np.ndarray, terminated: np.ndarray
    ) -> None:
        """Z-learning of ``c`` (eq. 35-37, :func:`dpefe._src.kernels.rules.learn_desirability_one`)."""
        from ..kernels.rules import learn_desirability

        exp_r = np.exp(rewards)
        learn_desirability(rows, obs, rewards, terminated, exp_r, self.desirability, self.total_steps, self.z_rule)
