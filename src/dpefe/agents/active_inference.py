"""What every active-inference agent shares: perception, Dirichlet learning, preferences, action sampling.

An :class:`ActiveInferenceAgent` holds, for each of its N runs, a belief ``qs [S]`` and a generative model whose
parts are either known (fixed arrays shared by all runs) or learned (Dirichlet counts, one set per run):

=====  ====================================  =================================================================
part   known                                 learned
=====  ====================================  =================================================================
``A``  ``A=`` (default: identity, O = S)     ``a=`` prior counts (array or flat scalar), plus ``epsilon``
``B``  ``B=``                                ``b=`` prior counts; the default when ``B`` is not given is a flat
                                             prior of ``epsilon`` per entry (Algorithm 1)
``C``  ``C=``                                default: uniform until the goal is first reached, then one-hot at
                                             the goal's observation (Algorithm 1); subclasses may learn it
``D``  ``D=`` (default uniform)              ``d=`` prior counts, updated with the first belief of each episode
=====  ====================================  =================================================================

Per step (Algorithm 1): the prior ``B[:, :, u] @ qs`` and the observation give the posterior (eq:beliefspomdp);
``b[:, :, u] += lr * outer(qs_t, qs_{t-1})`` and ``a += lr * outer(onehot(o_t), qs_t)`` (eq:learning,
eq:liklihood), where ``u`` is the action taken. The means ``A``, ``B`` are refreshed from the counts after every
step (``refresh="step"``, the default) or at the end of each episode (``refresh="episode"``, as Algorithm 1 writes
it). The default differs from Algorithm 1 on purpose: an agent that acts on a plan and keeps its means fixed until
the episode ends will, in a deterministic maze, bump into the same unknown wall for the rest of the episode (a
time-out), because nothing it sees changes its plan. A step refresh recomputes only the columns the step touched.

Subclasses supply :meth:`ActiveInferenceAgent._action_probabilities`, the planner's distribution over actions.
"""

from __future__ import annotations

from collections.abc import Sequence
from enum import Enum

import numpy as np

from ..errors import ConfigError
from ..inference import infer_states, predict_states, support_groups
from ..learning import add_likelihood_counts, add_transition_counts
from ..maths import dirichlet_mean, log_stable, onehot, softmax
from ..model import check_counts, check_distribution
from ..streams import SeedLike, sample_categorical
from .base import Agent, check_positive

__all__ = ["ActiveInferenceAgent", "Refresh", "parse_choice"]


class Refresh(str, Enum):
    """When the means ``A``, ``B`` are recomputed from the Dirichlet counts."""

    #: At the end of each episode, as in Algorithm 1 (counts still grow every step).
    EPISODE = "episode"
    #: After every step.
    STEP = "step"


def parse_choice(field: str, value: object, choices: type[Enum]) -> Enum:
    """``value`` as a member of the enum ``choices``, or :class:`ConfigError` listing the allowed values."""
    if isinstance(value, choices):
        return value
    try:
        return choices(value)
    except ValueError:
        allowed = ", ".join(repr(c.value) for c in choices)
        raise ConfigError(field, f"expected one of {allowed}, got {value!r}") from None


def _counts(name: str, value: object, shape: tuple[int, ...], runs: int, epsilon: float) -> np.ndarray:
    """Prior counts ``[runs, *shape]`` from a flat scalar, one array of ``shape`` shared by all runs, or one
    array per run, plus ``epsilon`` (Algorithm 1)."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        if not np.isfinite(arr) or arr < 0:
            raise ConfigError(name, f"expected a flat prior count >= 0, got {value!r}")
        return np.full((runs, *shape), float(arr) + epsilon)
    arr = check_counts(name, arr + epsilon, ndim=len(shape))
    if arr.shape not in (shape, (runs, *shape)):
        raise ConfigError(name, f"expected prior counts of shape {shape} or {(runs, *shape)}, got {arr.shape}")
    return np.broadcast_to(arr, (runs, *shape)).copy()


class ActiveInferenceAgent(Agent):
    """Perception, learning and preferences for N runs; the planner is the subclass's.

    Args:
        num_states: ``S``, hidden states.
        num_actions: ``U``.
        seeds: one seed per run (``N = len(seeds)``).
        num_obs: ``O`` (default ``S``).
        A: known likelihood ``[O, S]``; default identity (a fully observed MDP) unless ``a`` is given.
        a: prior counts of ``A`` (``[O, S]`` or a flat scalar); when given, ``A`` is learned.
        B: known transitions ``[S, S, U]``; when given (and ``b`` is not), ``B`` is fixed.
        b: prior counts of ``B`` (``[S, S, U]`` or a flat scalar); default flat ``0`` when ``B`` is not given.
        C: known preference over observations ``[O]``; default learned (see the module docstring).
        D: known initial-state prior ``[S]``; default uniform.
        d: prior counts of ``D``; when given, ``D`` is learned from the first belief of every episode.
        E: prior over actions ``[U]``; default uniform. It enters action selection as ``log E``.
        epsilon: the small count added to every learned prior (Algorithm 1).
        learning_rate: scales every count update.
        refresh: ``"step"`` (default) or ``"episode"`` (Algorithm 1); see the module docstring.
        replan_tolerance: the model counts as changed (so planners recompute) once the entries of ``A`` or ``B``
            have moved, summed over refreshes since the last change, by more than this (default 1e-3; 0: any move).
            A change of ``C`` always counts.
        belief_tolerance: belief entries at or below this are left out of predictions and count updates
            (:func:`dpefe.inference.belief_support`), so a step costs ``O(S * support)``, not ``O(S^2)``, while
            counts and priors change by at most about ``S`` times this (default 1e-12; 0: exact).
        alpha: action precision, ``P(u) = softmax(log E - alpha * G(u))`` (the paper's footnote to eq:actdist).
    """

    def __init__(
        self,
        num_states: int,
        num_actions: int,
        *,
        seeds: Sequence[SeedLike],
        num_obs: int | None = None,
        A: np.ndarray | None = None,
        a: np.ndarray | float | None = None,
        B: np.ndarray | None = None,
        b: np.ndarray | float | None = None,
        C: np.ndarray | None = None,
        D: np.ndarray | None = None,
        d: np.ndarray | float | None = None,
        E: np.ndarray | None = None,
        epsilon: float = 1e-8,
        learning_rate: float = 1.0,
        refresh: Refresh | str = Refresh.STEP,
        replan_tolerance: float = 1e-3,
        belief_tolerance: float = 1e-12,
        alpha: float = 1.0,
    ) -> None:
        S, U = int(num_states), int(num_actions)
        O = S if num_obs is None else int(num_obs)
        super().__init__(O, U, seeds=seeds)
        N = self.num_runs
        if S < 1:
            raise ConfigError("num_states", f"expected at least 1 state, got {num_states!r}")
        self.num_states = S
        self.epsilon = check_positive("epsilon", epsilon)
        self.learning_rate = check_positive("learning_rate", learning_rate)
        self.refresh = parse_choice("refresh", refresh, Refresh)
        self.replan_tolerance = check_positive("replan_tolerance", replan_tolerance, allow_zero=True)
        self.belief_tolerance = check_positive("belief_tolerance", belief_tolerance, allow_zero=True)
        self.alpha = check_positive("alpha", alpha, allow_zero=True)

        # Likelihood.
        self.a = None if a is None else _counts("a", a, (O, S), N, self.epsilon)
        if self.a is not None:
            self.A = dirichlet_mean(self.a, axis=-2)
        elif A is not None:
            self.A = check_distribution("A", A, axis=0, ndim=2)
        elif O == S:
            self.A = np.eye(S)
        else:
            raise ConfigError("A", f"needed when observations ({O}) and states ({S}) differ")
        if self.A.shape[-2:] != (O, S):
            raise ConfigError("A", f"expected shape [{O}, {S}], got {self.A.shape}")

        # Transitions.
        if b is None and B is None:
            b = 0.0
        self.b = None if b is None else _counts("b", b, (S, S, U), N, self.epsilon)
        if self.b is not None:
            self.B = dirichlet_mean(self.b, axis=-3)
        else:
            self.B = check_distribution("B", B, axis=0, ndim=3)
            if self.B.shape != (S, S, U):
                raise ConfigError("B", f"expected shape [{S}, {S}, {U}], got {self.B.shape}")

        # Preferences, initial state, actions.
        self.learns_goal = C is None
        C_ = np.full(O, 1.0 / O) if C is None else check_distribution("C", C, axis=0, ndim=1)
        if C_.shape != (O,):
            raise ConfigError("C", f"expected shape [{O}], got {C_.shape}")
        self.C = np.tile(C_, (N, 1))
        self.d = None if d is None else _counts("d", d, (S,), N, self.epsilon)
        D_ = np.full(S, 1.0 / S) if D is None else check_distribution("D", D, axis=0, ndim=1)
        if D_.shape != (S,):
            raise ConfigError("D", f"expected shape [{S}], got {D_.shape}")
        self.D = dirichlet_mean(self.d, axis=-1) if self.d is not None else np.tile(D_, (N, 1))
        E_ = np.full(U, 1.0 / U) if E is None else check_distribution("E", E, axis=0, ndim=1)
        if E_.shape != (U,):
            raise ConfigError("E", f"expected shape [{U}], got {E_.shape}")
        self.log_E = log_stable(E_)

        self.qs = np.tile(self.D[0] if self.D.ndim == 2 else self.D, (N, 1))
        self.t = np.zeros(N, dtype=np.int64)  # steps taken in the current episode
        self.total_steps = np.zeros(N, dtype=np.int64)
        #: Bumped whenever a run's model (A, B or C) changes; planners cache on it.
        self.model_version = np.zeros(N, dtype=np.int64)
        self._drift = np.zeros(N)  # how far the means moved since model_version last changed

    # ---------------------------------------------------------------- model access

    def likelihood(self, rows: np.ndarray) -> np.ndarray:
        """``A`` for ``rows``: ``[O, S]`` when known (shared), ``[k, O, S]`` when learned."""
        return self.A if self.a is None else self.A[rows]

    def transitions(self, rows: np.ndarray) -> np.ndarray:
        """``B`` for ``rows``: ``[S, S, U]`` when known (shared), ``[k, S, S, U]`` when learned."""
        return self.B if self.b is None else self.B[rows]

    def set_preferences(self, C: np.ndarray, rows: np.ndarray | None = None) -> None:
        """Give ``rows`` a new preference ``C [O]`` (e.g. when told where a moved goal is)."""
        rows = self.rows(rows)
        C_ = check_distribution("C", C, axis=0, ndim=1)
        self.C[rows] = C_
        self.model_version[rows] += 1

    def _refresh_means(self, rows: np.ndarray) -> None:
        """Recompute every mean of ``rows`` from the counts (end of an episode)."""
        if rows.size == 0:
            return
        change = np.zeros(rows.size)
        if self.b is not None:
            new = dirichlet_mean(self.b[rows], axis=-3)
            change = np.maximum(change, np.abs(new - self.B[rows]).max(axis=(1, 2, 3)))
            self.B[rows] = new
        if self.a is not None:
            new = dirichlet_mean(self.a[rows], axis=-2)
            change = np.maximum(change, np.abs(new - self.A[rows]).max(axis=(1, 2)))
            self.A[rows] = new
        self._note_change(rows, change)

    def _note_change(self, rows: np.ndarray, change: np.ndarray) -> None:
        """Add ``change`` (the largest move of a mean this refresh) to each row's drift since its model version
        last changed; a row whose drift passes ``replan_tolerance`` gets a new version (its plans are stale)."""
        self._drift[rows] += change
        moved = rows[self._drift[rows] > self.replan_tolerance]
        self.model_version[moved] += 1
        self._drift[moved] = 0.0

    def _refresh_step(self, rows: np.ndarray, qs_prev: np.ndarray, qs: np.ndarray, actions: np.ndarray) -> None:
        """Recompute the columns one step's counts touched: ``B[:, s, u]`` for ``s`` in the support of ``qs_prev``
        and ``A[:, s]`` for ``s`` in the support of ``qs``."""
        change = np.zeros(rows.size)
        if self.b is not None:
            for part, (cols,) in support_groups([qs_prev], self.belief_tolerance):
                r, u = rows[part, None], actions[part, None]
                new = dirichlet_mean(self.b[r, :, cols, u], axis=-1)  # [k, K, S']
                change[part] = np.abs(new - self.B[r, :, cols, u]).max(axis=(1, 2))
                self.B[r, :, cols, u] = new
        if self.a is not None:
            for part, (cols,) in support_groups([qs], self.belief_tolerance):
                r = rows[part, None]
                new = dirichlet_mean(self.a[r, :, cols], axis=-1)  # [k, K, O]
                change[part] = np.maximum(change[part], np.abs(new - self.A[r, :, cols]).max(axis=(1, 2)))
                self.A[r, :, cols] = new
        self._note_change(rows, change)

    # ---------------------------------------------------------------- protocol

    def reset(self, observations: np.ndarray, rows: np.ndarray | None = None) -> None:
        rows = self.rows(rows)
        obs = np.asarray(observations, dtype=np.intp).reshape(-1)
        if self.d is not None:
            self.D[rows] = dirichlet_mean(self.d[rows], axis=-1)
        qs = infer_states(self.D[rows], self.likelihood(rows), obs)
        if self.a is not None:
            add_likelihood_counts(self.a, rows, obs, qs, lr=self.learning_rate)
        if self.d is not None:
            self.d[rows] += self.learning_rate * qs
        self.qs[rows] = qs
        self.t[rows] = 0
        self._start_episode(rows)

    def act(self, rows: np.ndarray | None = None) -> np.ndarray:
        rows = self.rows(rows)
        p = self._action_probabilities(rows)
        actions = sample_categorical(p, self.random.draw(rows))
        self._after_act(rows, actions)
        return actions

    def observe(
        self,
        actions: np.ndarray,
        observations: np.ndarray,
        rewards: np.ndarray,
        terminated: np.ndarray,
        truncated: np.ndarray,
        rows: np.ndarray | None = None,
    ) -> None:
        rows = self.rows(rows)
        actions = np.asarray(actions, dtype=np.intp).reshape(-1)
        obs = np.asarray(observations, dtype=np.intp).reshape(-1)
        qs_prev = self.qs[rows]
        prior = predict_states(self.transitions(rows), qs_prev, actions, tol=self.belief_tolerance)
        qs = infer_states(prior, self.likelihood(rows), obs)
        if self.b is not None:
            add_transition_counts(self.b, rows, qs_prev, qs, actions, lr=self.learning_rate, tol=self.belief_tolerance)
        if self.a is not None:
            add_likelihood_counts(self.a, rows, obs, qs, lr=self.learning_rate)
        if self.refresh is Refresh.STEP:
            self._refresh_step(rows, qs_prev, qs, actions)
        self.qs[rows] = qs
        self.t[rows] += 1
        self.total_steps[rows] += 1
        self._learn_preferences(
            rows,
            obs,
            np.asarray(rewards, dtype=float).reshape(-1),
            np.asarray(terminated, dtype=bool).reshape(-1),
        )

    def end_episode(self, rows: np.ndarray | None = None) -> None:
        rows = self.rows(rows)
        if self.refresh is Refresh.EPISODE:
            self._refresh_means(rows)

    # ---------------------------------------------------------------- hooks

    def _learn_preferences(
        self, rows: np.ndarray, obs: np.ndarray, rewards: np.ndarray, terminated: np.ndarray
    ) -> None:
        """Algorithm 1: on reaching the goal (a terminal step with a positive reward), ``C = onehot(o_goal)``."""
        if not self.learns_goal:
            return
        reached = terminated & (rewards > 0)
        if not np.any(reached):
            return
        r, o = rows[reached], obs[reached]
        new = self.C[r, o] < 1.0
        if np.any(new):
            self.C[r[new]] = onehot(o[new], self.num_obs)
            self.model_version[r[new]] += 1

    def _start_episode(self, rows: np.ndarray) -> None:
        """Called by :meth:`reset` after the first belief of an episode is set."""

    def _after_act(self, rows: np.ndarray, actions: np.ndarray) -> None:
        """Called by :meth:`act` with the sampled actions."""

    def _action_probabilities(self, rows: np.ndarray) -> np.ndarray:
        """``[k, U]`` distribution over actions for ``rows``, from the current beliefs."""
        raise NotImplementedError

    def _softmax_actions(self, efe: np.ndarray) -> np.ndarray:
        """``softmax(log E - alpha * G)`` for ``G [k, U]`` (eq:actdist with the action precision ``alpha``)."""
        return softmax(self.log_E - self.alpha * efe, axis=-1)
