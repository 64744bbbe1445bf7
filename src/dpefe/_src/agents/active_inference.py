"""What every active-inference agent shares: perception, Dirichlet learning, preferences, action sampling.

An :class:`ActiveInferenceAgent` is built from one :class:`~dpefe.GenerativeModel`, whose parts say what the agent
knows and what it learns:

=====  ===================================================  ====================================================
part   known                                                learned
=====  ===================================================  ====================================================
``A``  an array, a sparse matrix or :class:`FullyObserved`  a :class:`Dirichlet` prior (dense engine)
``B``  an array or sparse slices                            a :class:`Dirichlet` prior, e.g. ``Dirichlet.flat``
``C``  ``C`` / ``log_C``                                    none given: uniform until the goal is first reached,
                                                            then one-hot at the goal's observation (Algorithm 1)
``D``  an array (default uniform)                           a :class:`Dirichlet`, updated with each first belief
=====  ===================================================  ====================================================

A goal that moves is either *told* (:meth:`ActiveInferenceAgent.tell_goal`: the preference follows it) or
*discovered*: an agent that learned its goal from reaching it stops preferring it once it has seen that outcome
``goal_doubt`` times in one episode without the episode ending (the goal is no longer there), and learns the
new goal when it reaches it.

Each run gets its own copy of the learned parts. Per step (Algorithm 1): the prior ``B[:, :, u] @ qs`` and the
observation give the posterior (eq. 8); ``b[:, :, u] += lr * outer(qs_t, qs_{t-1})`` and
``a += lr * outer(onehot(o_t), qs_t)`` (eq. 11, eq. 13), where ``u`` is the action taken. The means
follow the counts after every step (``refresh="step"``, the default) or at the end of each episode
(``refresh="episode"``, as Algorithm 1 writes it). The default departs from Algorithm 1 on purpose: an agent
acting on a plan with means frozen until the episode ends bumps, in a deterministic maze, into the same unknown
wall for the rest of the episode (a time-out), because nothing it sees changes its plan.

The work is done by an engine (:mod:`dpefe._src.agents.engines`): compiled kernels on column tables (the sparse
engine), or numpy on dense arrays. Subclasses supply :meth:`ActiveInferenceAgent._action_probabilities`.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Sequence
from typing import ClassVar

import numpy as np

from .. import checks
from ..checks import Choice
from ..efe import PredictionNovelty
from ..errors import ConfigError
from ..kernels.records import Counters, DriftRule, GoalRule, GoalState
from ..maths import log_stable, onehot, softmax
from ..model import Dirichlet, FullyObserved, GenerativeModel
from ..planning.inputs import learns, novelty_scale
from ..planning.terms import FirstStep, belief_terms
from ..seeds import SeedLike
from .engines import Engine, make_engine
from .protocol import Agent, AgentConfig, Decision

__all__ = ["ActiveInferenceAgent", "ActiveInferenceConfig", "Refresh", "Engine"]


class Refresh(Choice):
    """When the means ``A``, ``B`` follow the Dirichlet counts."""

    #: At the end of each episode, as in Algorithm 1 (counts still grow every step).
    EPISODE = "episode"
    #: After every step.
    STEP = "step"


@dataclasses.dataclass(frozen=True, kw_only=True)
class ActiveInferenceConfig(AgentConfig):
    """Settings shared by the active-inference agents.

    Attributes:
        learning_rate: scales every count update (default 1).
        refresh: ``"step"`` (default) or ``"episode"`` (Algorithm 1); see the module docstring.
        replan_tolerance: the model counts as changed (planners recompute) once the means have moved, summed over
            refreshes since the last change, by more than this (default 1e-3; 0: any move). A change of ``C``
            always counts.
        belief_tolerance: belief entries at or below this are set to 0 (sparse engine) or left out of
            predictions and count updates (dense engine), so a step costs ``O(support)`` not ``O(S)`` (default
            1e-12; 0: exact). With ``m = S * belief_tolerance``, the L1 distance to exact arithmetic obeys
            ``eps_t <= 2 max(l) (delta_t + m) / Z + 2 m``: ``l`` the floored likelihood row of the observation,
            ``Z`` its evidence under the exact prediction, ``delta_t`` the distance of the two predictions (at most
            ``eps_{t-1}`` for a known ``B``). An observation the prediction explains keeps it at the order of
            ``m``; a surprising one (small ``Z``) can amplify it to the whole belief (docs/agents.md).
        alpha: action precision, ``P(u) = softmax(log E - alpha * G(u))`` (the paper's footnote to eq. 31).
        engine: ``"auto"`` (default: compiled kernels on sparse tables when the model allows it), ``"sparse"``
            or ``"dense"`` (numpy on dense arrays, ``S * S * U`` numbers per run).
        goal_doubt: an agent that learned its goal by reaching it stops preferring it after seeing that outcome
            this many times in one episode without the episode ending (default 3, so that a noisy observation
            of the goal is not taken for a moved goal; 0: never).
        novelty: the weight ``eta >= 0`` of the novelty, the expected information gain about the learned ``A``
            and ``B`` (their Dirichlet counts), in the expected free energy the agent plans with:
            ``G = risk + ambiguity - eta (novelty_A + novelty_B)`` (default 0: none; 1 is pymdp's
            ``use_param_info_gain=True``). A positive weight needs a learned ``A`` or ``B``.
        learn_terminal: on a terminated step, learn the state reached as absorbing (one count of it staying put
            under every action), as Gymnasium's terminal states are; a learned ``B`` otherwise never sees what
            follows a terminal state. Default False, Algorithm 1 as in the paper (``build_agent`` sets it for
            tasks other than the mazes).
        learn_timeout: learn the transition of a step that times out (truncated without terminating), as of
            any other (default True). False: as the published loop, which stops at its time-out without handing
            the last observation to the agent: that step adds no count (the belief still follows it, and the
            episode ends there).
    """

    learning_rate: float = 1.0
    refresh: Refresh = Refresh.STEP
    replan_tolerance: float = 1e-3
    belief_tolerance: float = 1e-12
    alpha: float = 1.0
    engine: Engine = Engine.AUTO
    goal_doubt: int = 3
    novelty: float = 0.0
    learn_terminal: bool = False
    learn_timeout: bool = True

    def __post_init__(self) -> None:
        checks.settle(self, "learning_rate", checks.positive("learning_rate", self.learning_rate))
        checks.settle(self, "refresh", checks.choice("refresh", self.refresh, Refresh))
        checks.settle(
            self, "replan_tolerance", checks.positive("replan_tolerance", self.replan_tolerance, allow_zero=True)
        )
        checks.settle(
            self, "belief_tolerance", checks.probability("belief_tolerance", self.belief_tolerance, below_one=True)
        )
        checks.settle(self, "alpha", checks.precision("alpha", self.alpha))
        checks.settle(self, "engine", checks.choice("engine", self.engine, Engine))
        checks.settle(self, "goal_doubt", checks.whole_number("goal_doubt", self.goal_doubt))
        checks.settle(self, "learn_terminal", checks.flag("learn_terminal", self.learn_terminal))
        checks.settle(self, "learn_timeout", checks.flag("learn_timeout", self.learn_timeout))
        checks.settle(self, "novelty", checks.positive("novelty", self.novelty, allow_zero=True))


class ActiveInferenceAgent(Agent):
    """Perception, learning and preferences for N runs; the planner is the subclass's.

    Args:
        model: the generative model (see the module docstring); a batch axis ``N`` gives each run its own prior.
        seeds: one seed per run (``N = len(seeds)``).
        config: the settings (the subclass's config class); ``**options`` replace its fields.
    """

    Config = ActiveInferenceConfig
    can_be_told = True
    #: The engine ``engine="auto"`` picks when the model allows the sparse one.
    auto_engine: ClassVar[Engine] = Engine.SPARSE

    def __init__(
        self, model: GenerativeModel, *, seeds: Sequence[SeedLike], config: AgentConfig | None = None, **options
    ) -> None:
        if not isinstance(model, GenerativeModel):
            raise ConfigError("model", f"expected a GenerativeModel, got {type(model).__name__}")
        self.config = self.Config.build(config, options, owner=type(self).__name__)
        novelty_scale(self.config.novelty, learned=learns(model), owner=type(self).__name__)
        super().__init__(model.num_obs, model.num_actions, seeds=seeds)
        N, S = self.num_runs, model.num_states
        if model.batch_shape not in ((), (N,)):
            raise ConfigError("model", f"has batch axes {model.batch_shape}; expected none or ({N},), one per run")
        self.num_states = S
        self.prior = model
        cfg = self.config
        self.engine = make_engine(
            model,
            N,
            cfg.engine,
            refresh_each_step=cfg.refresh is Refresh.STEP,
            lr=cfg.learning_rate,
            tol=cfg.belief_tolerance,
            auto=self.auto_engine,
        )
        self.learns_goal = model.log_C is None
        self._learned_goal = np.full(N, -1, dtype=np.intp)  # the outcome a run learned as its goal (-1: none)
        self._doubt = np.zeros(N, dtype=np.int64)  # visits this episode to the learned goal that did not end it
        log_C = np.full(self.num_obs, -np.log(self.num_obs)) if model.log_C is None else model.log_C
        self.log_C = np.array(np.broadcast_to(log_C, (N, self.num_obs)), dtype=float)
        self.d = None
        if isinstance(model.D, Dirichlet):
            self.d = np.array(np.broadcast_to(model.D.dense_counts(), (N, S)), dtype=float)
        self.D = None if self.d is not None else np.broadcast_to(model.D, (N, S))
        self.log_E = log_stable(model.E)
        self.t = np.zeros(N, dtype=np.int64)  # steps taken in the current episode
        self.total_steps = np.zeros(N, dtype=np.int64)
        #: Bumped whenever a run's model (A, B or C) changes; planners cache on it.
        self.model_version = np.zeros(N, dtype=np.int64)
        self._drift = np.zeros(N)  # how far the means moved since model_version last changed

    # ---------------------------------------------------------------- state

    @property
    def qs(self) -> np.ndarray:
        """Beliefs ``[N, S]`` (read-only view)."""
        return self.engine.qs

    @property
    def C(self) -> np.ndarray:
        """Preferences ``[N, O]``, ``softmax(log C)``."""
        return softmax(self.log_C, axis=-1)

    @property
    def A(self) -> np.ndarray:
        """The likelihood the runs perceive with: ``[O, S]`` (known) or ``[N, O, S]`` (learned means)."""
        return self.engine.A

    @property
    def B(self) -> np.ndarray:
        """The transition means the runs perceive and plan with: ``[S, S, U]`` (known) or ``[N, S, S, U]``, dense
        (the sparse engine forms them on request: ``S * S * U`` numbers per run)."""
        return self.engine.B

    @property
    def a(self) -> np.ndarray | None:
        """Dirichlet counts of ``A`` ``[N, O, S]``, or None when ``A`` is known."""
        return self.engine.a

    @property
    def b(self) -> np.ndarray | None:
        """Dirichlet counts of ``B`` ``[N, S, S, U]`` (dense), or None when ``B`` is known."""
        return self.engine.b

    @property
    def nbytes(self) -> int:
        """Bytes of the arrays the agent holds for its runs (engine, preferences, per-run state)."""
        own = (self.log_C, self.t, self.total_steps, self.model_version, self._drift, self._learned_goal, self._doubt)
        return self.engine.nbytes + sum(x.nbytes for x in own) + (0 if self.d is None else self.d.nbytes)

    def log_preferences(self, rows: np.ndarray) -> np.ndarray:
        """``log C`` of every run ``[N, O]``, up to a constant per run (the rows ``rows`` are current)."""
        return self.log_C

    def set_preferences(self, C: np.ndarray, rows: np.ndarray | None = None) -> None:
        """Give ``rows`` a new preference ``C [O]`` (e.g. when told where a moved goal is)."""
        rows = self.rows(rows)
        C_ = checks.distribution("C", C, ndim=1)
        if C_.shape != (self.num_obs,):
            raise ConfigError("C", f"expected shape [{self.num_obs}], got {C_.shape}")
        self.log_C[rows] = log_stable(C_)
        self.model_version[rows] += 1

    def tell_goal(self, goals: np.ndarray, rows: np.ndarray | None = None) -> None:
        """A told goal change: the preference of ``rows`` follows the goal to the outcomes ``goals [k]``.

        A run's most preferred outcome swaps its ``log C`` with the new goal's, so a one-hot ``C`` or a
        ``softmax(100 * onehot)`` moves whole; a run with no preference yet (uniform ``C``) prefers the goal one-hot.
        From then on the agent is given its goals: it no longer learns or doubts them.
        """
        rows = self.rows(rows)
        goals = self._indices("goals", goals, rows.size, self.num_obs)
        self.learns_goal = False
        self._learned_goal[rows] = -1
        log_C = self.log_C[rows]
        best = np.argmax(log_C, axis=1)
        moved = best != goals
        flat = log_C.max(axis=1) == log_C.min(axis=1)
        r = np.arange(rows.size)
        swap = moved & ~flat
        log_C[r[swap], best[swap]], log_C[r[swap], goals[swap]] = (
            log_C[r[swap], goals[swap]],
            log_C[r[swap], best[swap]],
        )
        log_C[flat] = log_stable(onehot(goals[flat], self.num_obs))
        changed = rows[moved | flat]
        if changed.size:
            self.log_C[rows] = log_C
            self.model_version[changed] += 1

    @property
    def counters(self) -> Counters:
        """The step counters, drift and model version of every run (the agent's arrays)."""
        return Counters(self.t, self.total_steps, self._drift, self.model_version)

    @property
    def goal(self) -> GoalState:
        """The log-preferences and the goal each run learned (the agent's arrays)."""
        return GoalState(self.log_C, self._learned_goal, self._doubt)

    @property
    def goal_rule(self) -> GoalRule:
        """How the agent learns its goal (:func:`dpefe._src.kernels.rules.learn_goal_one`); it stops learning once
        told its goals."""
        return self._goal_rule if self.learns_goal else self._goal_rule._replace(learns=False)

    @functools.cached_property
    def _goal_rule(self) -> GoalRule:
        uniform, floor = -np.log(self.num_obs), log_stable(np.zeros(1))[0]  # C uniform; log C of other outcomes
        return GoalRule(True, int(self.config.goal_doubt), float(uniform), float(floor))

    @functools.cached_property
    def drift_rule(self) -> DriftRule:
        """When the learned model counts as changed (:func:`dpefe._src.kernels.rules.note_drift_one`): its drift is
        noted after every step when the means follow the counts each step."""
        return DriftRule(self.engine.refresh_each_step and learns(self.prior), float(self.config.replan_tolerance))

    def _note_change(self, rows: np.ndarray, change: np.ndarray) -> None:
        """Add ``change`` (the largest move of a mean this refresh) to each row's drift since its model version
        last changed; a row whose drift passes ``replan_tolerance`` gets a new version (its plans are stale)."""
        from ..kernels.rules import note_drift

        note_drift(rows, np.asarray(change, dtype=float), self.counters, self.drift_rule.tolerance)

    # ---------------------------------------------------------------- protocol

    def reset(self, observations: np.ndarray, rows: np.ndarray | None = None) -> None:
        """A new episode in ``rows``: each belief becomes the posterior of the first observation ``[k]`` under the
        prior ``D`` (eq. 8; a learned ``D`` then counts that belief)."""
        rows = self.rows(rows)
        obs = self._indices("observations", observations, rows.size, self.num_obs)
        D = self.D[rows] if self.d is None else self.d[rows] / self.d[rows].sum(axis=1, keepdims=True)
        change = self.engine.reset(rows, obs, D)
        if change is not None:
            self._note_change(rows, change)
        if self.d is not None:
            self.d[rows] += self.config.learning_rate * self.engine.qs[rows]
        self.t[rows] = 0
        self._doubt[rows] = 0
        self._start_episode(rows, obs)

    def act(self, rows: np.ndarray | None = None) -> np.ndarray:
        """One action ``[k]`` per row, drawn from the planner's distribution (:meth:`explain` says what it weighs)
        with one uniform of the row's own stream."""
        from ..kernels.streams import sample_rows  # numba is imported on first use

        rows = self.rows(rows)
        p = self._action_probabilities(rows)
        actions = np.empty(rows.size, dtype=np.intp)
        sample_rows(p, self.random.draw(rows), actions)
        self._after_act(rows, actions)
        return actions

    def explain(self, rows: np.ndarray | None = None) -> Decision:
        """The next decision of ``rows`` (:class:`~dpefe._src.agents.protocol.Decision`): the action distribution
        :meth:`act` draws from, each action's expected free energy and its first step's terms, one run at a time
        (for looking at a decision, not for speed: the plan's values are formed a second time)."""
        rows = self.rows(rows)
        p = self._action_probabilities(rows)
        efe, horizon = self._action_efe(rows)
        terms = np.full((3, rows.size, self.num_actions), np.nan)
        log_C = self.log_preferences(rows)
        for i, n in enumerate(rows):
            if horizon[i] > 0:
                terms[:, i] = self._first_step(int(n), log_C[n])
        risk, ambiguity, novelty = terms
        future = efe - (risk + ambiguity - novelty)
        return Decision(p, efe, risk, ambiguity, novelty, future, horizon)

    def _action_efe(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(G [k, U], horizon [k])``: each action's expected free energy as the agent acts on it, and the
        decisions its plan looks ahead (0 and NaN where a row acts without a plan); called after
        :meth:`_action_probabilities`, whose plan it reads."""
        raise NotImplementedError

    def _first_step(self, n: int, log_C: np.ndarray) -> FirstStep:
        """The first step's terms of run ``n``'s actions (the forward planners' form; DPEFE's differs)."""
        return self._belief_first_step(n, log_C)

    def _belief_first_step(self, n: int, log_C: np.ndarray) -> FirstStep:
        """The first step's terms of run ``n``'s actions under its belief, on its model as the forward planners
        read it (:meth:`run_models`; :func:`~dpefe._src.planning.terms.belief_terms`)."""
        ((_, _, A, step, novelty),) = self.run_models(np.array([n]))
        return belief_terms(A, step, log_C, self.qs[n], ambiguity=self._ambiguity, novelty=novelty)

    def run_models(self, rows: np.ndarray):
        """For each of ``rows`` (position ``i``, run ``n``), that run's model as the forward planners read it: yields
        ``(i, n, A, step, novelty)`` with the dense mean ``A [O, S]`` (None for ``A = I``), the transitions as the
        engine holds them (:meth:`~dpefe._src.agents.engines.SparseEngine.transition_step`: sparse for a sparse model,
        made once for a known one) and the :class:`~dpefe._src.efe.PredictionNovelty` of the agent's ``novelty``
        weight (None without; it reads the dense means)."""
        identity = isinstance(self.prior.A, FullyObserved)
        engine = self.engine
        for i, n in enumerate(rows):
            a_total, b_total = engine.dense_totals(int(n))
            novelty = None
            if self.config.novelty and (a_total is not None or b_total is not None):
                A, B = engine.dense_model(int(n))
                novelty = PredictionNovelty.of(self.config.novelty, A, a_total, B, b_total)
            A = None if identity else engine.likelihood_mean(int(n))
            yield i, n, A, engine.transition_step(int(n)), novelty

    @property
    def _ambiguity(self) -> bool:
        return bool(getattr(self.config, "ambiguity", True))

    def observe(self, actions, observations, rewards, terminated, truncated, rows=None) -> None:
        """Perceive the step's outcome in ``rows`` (arrays ``[k]``): the belief follows the action and the
        observation (eq. 8), the counts of the learned parts grow (eq. 11, eq. 13; not for a timed-out step with
        ``learn_timeout=False``), and the preference is learned (Algorithm 1, or Z-learning for AIF)."""
        from ..kernels.rules import learned_steps

        rows = self.rows(rows)
        k = rows.size
        actions = self._indices("actions", actions, k, self.num_actions)
        obs = self._indices("observations", observations, k, self.num_obs)
        rewards = np.asarray(rewards, dtype=float).reshape(-1)
        terminated = np.asarray(terminated, dtype=bool).reshape(-1)
        truncated = np.asarray(truncated, dtype=bool).reshape(-1)
        if truncated.size != k:  # one flag for every row
            truncated = np.ascontiguousarray(np.broadcast_to(truncated, (k,)))
        learned = np.empty(k, dtype=bool)
        learned_steps(bool(self.config.learn_timeout), terminated, truncated, learned)
        if learned.all():
            self._perceive(rows, actions, obs)
        else:
            self._perceive(rows[learned], actions[learned], obs[learned])
            self._perceive(rows[~learned], actions[~learned], obs[~learned], learn=False)
        self.t[rows] += 1
        self.total_steps[rows] += 1
        self._learn_preferences(rows, obs, rewards, terminated)
        if self.config.learn_terminal and terminated.any():
            self._learn_absorbing(rows[terminated], obs[terminated])

    def _learn_absorbing(self, rows: np.ndarray, obs: np.ndarray) -> None:
        """``learn_terminal``: the terminal state of ``rows`` stays put under every action, learned as one count
        each (the belief, at the terminal observation, is updated as after a step that stays)."""
        for u in range(self.num_actions):
            self._perceive(rows, np.full(rows.size, u, dtype=np.intp), obs)

    def _perceive(self, rows: np.ndarray, actions: np.ndarray, obs: np.ndarray, *, learn: bool = True) -> None:
        """The engine's perception (and ``learn``: learning) of one step of ``rows``; their drift."""
        if rows.size:
            change = self.engine.observe(rows, actions, obs, learn=learn)
            if change is not None:
                self._note_change(rows, change)

    def end_episode(self, rows: np.ndarray | None = None) -> None:
        """The episode ended in ``rows``: with ``refresh="episode"`` the means follow the counts now."""
        rows = self.rows(rows)
        change = self.engine.end_episode(rows)
        if change is not None:
            self._note_change(rows, change)

    # ---------------------------------------------------------------- hooks

    def _learn_preferences(
        self, rows: np.ndarray, obs: np.ndarray, rewards: np.ndarray, terminated: np.ndarray
    ) -> None:
        """Algorithm 1 (:func:`dpefe._src.kernels.rules.learn_goal_one`): on reaching the goal (a terminal step with
        a positive reward), ``C = onehot(o_goal)``; a learned goal seen ``goal_doubt`` times in an episode without
        it ending is forgotten (``C`` uniform)."""
        from ..kernels.rules import learn_goal

        if self.learns_goal:
            learn_goal(rows, obs, rewards, terminated, self.goal, self.model_version, self.goal_rule)

    def _start_episode(self, rows: np.ndarray, obs: np.ndarray) -> None:
        """Called by :meth:`reset` after the first belief of an episode is set."""

    def _after_act(self, rows: np.ndarray, actions: np.ndarray) -> None:
        """Called by :meth:`act` with the sampled actions."""

    def _action_probabilities(self, rows: np.ndarray) -> np.ndarray:
        """``[k, U]`` distribution over actions for ``rows``, from the current beliefs."""
        raise NotImplementedError

    def _softmax_actions(self, efe: np.ndarray, alpha: np.ndarray | None = None) -> np.ndarray:
        """``softmax(log E - alpha * G)`` for ``G [k, U]`` (eq. 31 with the action precision ``alpha``, one
        per row or the config's)."""
        from ..kernels.actions import action_softmax  # numba is imported on first use

        efe = np.ascontiguousarray(efe, dtype=float)
        scale = np.full(efe.shape[0], float(self.config.alpha)) if alpha is None else np.asarray(alpha, dtype=float)
        out = np.empty_like(efe)
        action_softmax(self.log_E, scale, efe, out)
        return out
