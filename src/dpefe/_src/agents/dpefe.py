"""The DPEFE agent (Algorithm 1).

DPEFE plans with :func:`dpefe.dp_efe` (a table ``G[k, u, s]`` for every state) and acts with
``P(u) = softmax(log E - alpha * sum_s qs[s] G[k, u, s])`` (eq. 34). Because the table is a pure function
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
``replan_tolerance``, or when ``C`` changed. ``docs/agents.md`` gives the measured effect of each policy.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Sequence

import numpy as np

from .. import checks
from ..checks import Choice
from ..errors import ConfigError
from ..kernels.records import (
    EPISODE,
    MODEL_CHANGE,
    RECEDING,
    DPEFEPlans,
    DPEFERule,
    DPEFEState,
    ReplanRule,
    Stream,
)
from ..maths import softmax
from ..model import Dirichlet, FullyObserved, GenerativeModel
from ..planning.dp import refuse_unaffordable_plans
from ..planning.inputs import learns
from ..planning.terms import FirstStep, column_terms, state_terms
from ..seeds import RunSeeds, SeedLike
from .active_inference import ActiveInferenceAgent, ActiveInferenceConfig, Refresh

__all__ = ["DPEFEAgent", "DPEFEConfig", "Replan", "BeyondHorizon", "random_transition_prior"]


class Replan(Choice):
    """Which decision of the current plan the DPEFE agent reads, and when a new plan starts."""

    RECEDING = "receding"
    MODEL_CHANGE = "model-change"
    EPISODE = "episode"


class BeyondHorizon(Choice):
    """What a DPEFE agent following a plan does once it has taken all ``T`` planned decisions."""

    REPLAN = "replan"
    RANDOM = "random"


#: The most bytes a dense copy of one run's ``B`` may take to explain a DPEFE plan (:meth:`DPEFEAgent.explain`).
DENSE_TERMS_BYTES = 2**30

#: The compiled rule's codes of the replan modes.
_REPLAN_MODES = {Replan.RECEDING: RECEDING, Replan.MODEL_CHANGE: MODEL_CHANGE, Replan.EPISODE: EPISODE}


@dataclasses.dataclass(frozen=True, kw_only=True)
class DPEFEConfig(ActiveInferenceConfig):
    """Settings of :class:`DPEFEAgent` (besides those of :class:`ActiveInferenceConfig`).

    Attributes:
        horizon: ``T``, decisions planned (default 80, the paper's).
        gamma: precision of the action distribution inside the plan (default 1).
        ambiguity: include the expected-ambiguity term (default True).
        replan: ``"episode"`` (default), ``"model-change"`` or ``"receding"`` (see the module docstring).
        beyond_horizon: ``"replan"`` (default) or ``"random"``.
    """

    horizon: int = 80
    gamma: float = 1.0
    ambiguity: bool = True
    replan: Replan = Replan.EPISODE
    beyond_horizon: BeyondHorizon = BeyondHorizon.REPLAN

    def __post_init__(self) -> None:
        super().__post_init__()
        checks.settle(self, "horizon", checks.horizon(self.horizon))
        checks.settle(self, "gamma", checks.precision("gamma", self.gamma))
        checks.settle(self, "ambiguity", checks.flag("ambiguity", self.ambiguity))
        checks.settle(self, "replan", checks.choice("replan", self.replan, Replan))
        checks.settle(self, "beyond_horizon", checks.choice("beyond_horizon", self.beyond_horizon, BeyondHorizon))


def random_transition_prior(prior_seeds: Sequence[SeedLike], num_states: int, num_actions: int) -> np.ndarray:
    """Random Dirichlet counts ``[N, S, S, U]``, each column normalised to total 1 (the published DPEFE prior),
    run ``n``'s drawn from ``prior_seeds[n]`` alone, so it does not depend on the batch.

    Raises:
        IntractableError: (field ``num_states``) when the ``N S S U`` counts, with one run's draw beside them, would
            need more than half the memory available now.
    """
    from ..errors import IntractableError
    from ..planning.memory import format_bytes, resolve_memory_limit

    N, S, U = len(prior_seeds), num_states, num_actions
    need, limit = 8.0 * (N + 1) * S * S * U, resolve_memory_limit(None)
    if need > limit:
        raise IntractableError(
            "num_states",
            f"the published DPEFE's dense random prior of {N} runs x {S} x {S} x {U} needs {format_bytes(need)}, "
            f"more than the limit of {format_bytes(limit)}; use fewer runs per batch or the paper preset's sparse "
            "flat prior",
        )
    out = np.empty((N, S, S, U))
    for n, seed in enumerate(prior_seeds):
        counts = np.random.default_rng(seed).random((num_states, num_states, num_actions))
        out[n] = counts / counts.sum(axis=0, keepdims=True)
    return out


class DPEFEAgent(ActiveInferenceAgent):
    """Active inference with expected free energy by dynamic programming (Algorithm 1).

    Args:
        model: the generative model; its learned parts are priors (see :class:`ActiveInferenceAgent`).
        seeds: one seed per run.
        config: a :class:`DPEFEConfig`; ``**options`` replace its fields (``horizon=40``, ...).
    """

    name = "dpefe"
    summary = "DPEFE: expected free energy by backward induction over a horizon (default T = 80), learned B"
    Config = DPEFEConfig
    config: DPEFEConfig

    def __init__(
        self, model: GenerativeModel, *, seeds: Sequence[SeedLike], config: DPEFEConfig | None = None, **options
    ) -> None:
        super().__init__(model, seeds=seeds, config=config, **options)
        N = self.num_runs
        refuse_unaffordable_plans(N, self.horizon, self.num_actions, self.num_states)
        self._G: np.ndarray | None = None  # [N, T, U, S], allocated at the first plan
        self._plan_version = np.full(N, -1, dtype=np.int64)  # model_version the table was computed on
        self._clock = np.zeros(N, dtype=np.int64)  # decisions taken since the followed plan started
        self._episode_start = np.ones(N, dtype=bool)
        self._plan_terms: np.ndarray | None = None  # [N, 3, U, S] when keep_plan_terms
        #: Number of times each run's table was computed (for tests and benchmarks).
        self.plans_computed = np.zeros(N, dtype=np.int64)

    @classmethod
    def reference(
        cls, num_states: int, num_actions: int, *, seeds: Sequence[SeedLike], goal: int, prior_seeds=None, **options
    ) -> DPEFEAgent:
        """The published code's DPEFE agent.

        ``A = I``; a random prior ``B`` (columns normalised, total count 1 per ``(s, u)``, drawn from
        ``prior_seeds``, by default the ``prior`` child of each seed, :class:`~dpefe.RunSeeds`) learned with rate 1
        and refreshed every step;
        ``C = softmax(100 * onehot(goal))``, known from the start (the prior is held as a column table, each column's
        least count as its background, so the sparse engine steps it in ``O(S)``: 7.5 times the dense engine's
        rate on the 31x31 maze, with the same rows); ``gamma = 1``; ``alpha = 1024``; one plan per
        episode of 79 decisions (the published ``N = 80`` counts time points), then uniformly random actions; the
        step that times out an episode is not learned (``learn_timeout=False``: the published loop ends there
        without handing the agent its last observation; ``build_agent`` sets it per experiment, as the published
        scripts do, :func:`~dpefe._src.experiments.agents.reference_learns_timeout`).
        """
        S = checks.whole_number("num_states", num_states, low=1)
        U = checks.whole_number("num_actions", num_actions, low=1)
        goal = checks.whole_number("goal", goal, high=S - 1)
        seeds = checks.seed_list(seeds)
        if prior_seeds is None:
            prior_seeds = [RunSeeds(s).prior for s in seeds]
        prior = random_transition_prior(checks.seed_list(prior_seeds), S, U)
        prior += 1e-16  # in place: the prior of 100 runs on the 31x31 maze is 700 MB
        logits = np.zeros(S)
        logits[goal] = 100.0
        model = GenerativeModel.create(
            FullyObserved(S), Dirichlet.from_counts(prior, ndim=3, field="b", sparse=True), softmax(logits)
        )
        settings: dict[str, object] = dict(
            learning_rate=1.0,
            refresh=Refresh.STEP,
            alpha=1024.0,
            gamma=1.0,
            horizon=79,
            replan=Replan.EPISODE,
            beyond_horizon=BeyondHorizon.RANDOM,
            learn_timeout=False,
        )
        settings.update(options)
        return cls(model, seeds=seeds, **settings)

    # ---------------------------------------------------------------- planning

    @property
    def horizon(self) -> int:
        """``T``, the decisions a plan holds (the config's ``horizon``)."""
        return self.config.horizon

    def plan(self, rows: np.ndarray | None = None) -> np.ndarray:
        """The current tables ``G [k, T, U, S]`` of ``rows``, recomputed where the model changed since."""
        rows = self.rows(rows)
        self.refresh_plans(rows)
        return self._G[rows]

    @property
    def plans(self) -> DPEFEPlans:
        """The plans (allocated on first use) and where each run is in the plan it follows (the agent's arrays)."""
        if self._G is None:
            self._G = np.zeros((self.num_runs, self.horizon, self.num_actions, self.num_states))
        return DPEFEPlans(self._G, self._plan_version, self._clock, self._episode_start)

    @functools.cached_property
    def replan_rule(self) -> ReplanRule:
        """When a followed plan restarts and is recomputed (:func:`dpefe._src.kernels.rules.restart_plan_one`)."""
        cfg = self.config
        return ReplanRule(self.horizon, _REPLAN_MODES[cfg.replan], cfg.beyond_horizon is BeyondHorizon.RANDOM)

    def compiled_state(self) -> DPEFEState:
        """What the compiled rollout reads and updates in place between plans
        (:class:`~dpefe._src.kernels.records.DPEFEState`; the sparse engine's)."""
        cfg, engine = self.config, self.engine
        learn = engine.counts is not None
        rule = DPEFERule(learn, float(cfg.alpha), bool(cfg.learn_timeout), self.drift_rule, self.goal_rule,
                         self.replan_rule)  # fmt: skip
        log_E = np.ascontiguousarray(self.log_E, dtype=float)
        return DPEFEState(
            engine.belief, engine.perception, self.counters, self.goal, self.plans, log_E, rule,
            Stream(*self.random.arrays),
        )  # fmt: skip

    def refresh_plans(self, rows: np.ndarray) -> None:
        """Plan again the runs ``rows`` whose plan was made on an older model (allocating the plans first)."""
        G = self.plans.G
        stale = rows[self._plan_version[rows] != self.model_version[rows]]
        if stale.size:
            cfg = self.config
            planner = self.engine.planner
            planner.plan(stale, self.log_C[stale], self.horizon, cfg.gamma, cfg.ambiguity, G, novelty=cfg.novelty)
            self._plan_version[stale] = self.model_version[stale]
            self.plans_computed[stale] += 1
            if self._plan_terms is not None:
                for n in stale:
                    self._plan_terms[n] = self._column_terms(int(n), self.log_C[n])

    def _start_episode(self, rows: np.ndarray, obs: np.ndarray) -> None:
        self._episode_start[rows] = True

    def _action_probabilities(self, rows: np.ndarray) -> np.ndarray:
        from ..kernels.rules import restart_plans

        replan = np.empty(rows.size, dtype=bool)
        restart_plans(rows, self.plans, self.model_version, self.replan_rule, replan)
        self.refresh_plans(rows[replan])
        efe, left = self._action_efe(rows)
        spent = left == 0
        efe[spent] = 0.0  # a spent plan under beyond_horizon="random": uniform, set below
        p = self._softmax_actions(efe)
        p[spent] = 1.0 / self.num_actions
        return p

    def _action_efe(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The followed plan's values at each row's decision (NaN once a plan is spent and the agent acts at
        random); its horizon is the decisions left in the plan."""
        T, clock = self.horizon, self._clock[rows]
        efe = self._plan_values(rows, np.minimum(clock, T - 1))
        efe[clock >= T] = np.nan
        return efe, np.maximum(T - clock, 0)

    def _first_step(self, n: int, log_C: np.ndarray) -> FirstStep:
        return self._plan_first_step(n, log_C)

    def _plan_first_step(self, n: int, log_C: np.ndarray) -> FirstStep:
        """DPEFE's first step (eq. 34): the immediate terms of the model the plan was made on, averaged under
        the belief. Refused (``keep_plan_terms``) for a model that learns unless the plan's terms were kept."""
        kept = None if self._plan_terms is None else self._plan_terms[n]
        if kept is not None and not np.isnan(kept[0, 0, 0]):
            return state_terms(FirstStep(*kept), self.qs[n])
        if learns(self.prior) or self.learns_goal:
            raise ConfigError(
                "keep_plan_terms",
                f"{type(self).__name__} follows a plan made on an earlier model; set keep_plan_terms = True before "
                "it plans to explain its decisions (dpefe.trace does)",
            )
        return state_terms(self._column_terms(n, log_C), self.qs[n])

    @property
    def keep_plan_terms(self) -> bool:
        """Whether each plan keeps its first step's terms, ``[3, U, S]`` a run (risk, ambiguity, novelty of every
        column, on the model the plan is made on), so that :meth:`explain` splits a followed plan's values
        exactly; set before the plans it should explain are made (default False: nothing kept). Keeping them
        changes no decision."""
        return self._plan_terms is not None

    @keep_plan_terms.setter
    def keep_plan_terms(self, keep: bool) -> None:
        keep = checks.flag("keep_plan_terms", keep)
        if keep and self._plan_terms is None:
            self._plan_terms = np.full((self.num_runs, 3, self.num_actions, self.num_states), np.nan)
        elif not keep:
            self._plan_terms = None

    def _column_terms(self, n: int, log_C: np.ndarray) -> FirstStep:
        """Run ``n``'s column terms (:func:`~dpefe._src.planning.terms.column_terms`), on dense copies of its
        model: refused (``keep_plan_terms``) beyond :data:`DENSE_TERMS_BYTES`."""
        need = 8.0 * self.num_states**2 * self.num_actions
        if need > DENSE_TERMS_BYTES:
            raise ConfigError(
                "keep_plan_terms",
                f"explaining a DPEFE plan forms its model densely, {need / 2**30:.1f} GiB for {self.num_states} "
                f"states; it is done up to {DENSE_TERMS_BYTES / 2**30:.0f} GiB",
            )
        A, B = self.engine.dense_model(n)
        A = None if isinstance(self.prior.A, FullyObserved) else A
        a_total, b_total = self.engine.dense_totals(n)
        cfg = self.config
        return column_terms(A, B, log_C, ambiguity=cfg.ambiguity, novelty=cfg.novelty, a_total=a_total,
                            b_total=b_total)  # fmt: skip

    def _plan_values(self, rows: np.ndarray, steps: np.ndarray) -> np.ndarray:
        """``[k, U]``: the expected free energy of each action at decision ``steps[i]`` of the plan of
        ``rows[i]``, under its belief, ``sum_s qs[s] G[k, u, s]`` (eq. 34)."""
        return self.engine.plan_efe(rows, self._G, steps)

    def _after_act(self, rows: np.ndarray, actions: np.ndarray) -> None:
        self._clock[rows] += 1

    @property
    def nbytes(self) -> int:
        """Bytes of the arrays the agent holds for its runs, its plans ``G [N, T, U, S]`` included."""
        return super().nbytes + (0 if self._G is None else self._G.nbytes)
