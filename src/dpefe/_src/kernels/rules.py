"""The active-inference agents' bookkeeping rules (compiled), written once: the agents' batch methods call the
batch forms here and the compiled rollouts (:mod:`dpefe._src.kernels.rollout`) the one-run forms.

- :func:`note_drift_one`: a learned model's drift and version (a plan made on an older version is stale);
- :func:`learn_goal_one`: a goal learned by reaching it, and forgotten when it is seen without ending the episode
  (Algorithm 1);
- :func:`learn_desirability_one`: AIF (T = 1)'s Z-learning of the desirabilities ``c`` (eq. 35-37);
- :func:`restart_plan_one`: where DPEFE's followed plan restarts, and whether it must be recomputed first;
- :func:`action_precision_one`: AIF (T = 1)'s action precision, higher for an episode's first steps;
- :func:`learns_step_one`: whether a step's transition is learned (not a time-out's, in the published loop).

Each batch form loops over ``rows`` (distinct runs) in order; a run's rule reads and writes only that run's state,
so the batch gives the numbers of the one-run form.
"""

from __future__ import annotations

from numba import njit

from .records import EPISODE, MODEL_CHANGE, RECEDING

__all__ = [
    "note_drift",
    "note_drift_one",
    "learn_goal",
    "learn_goal_one",
    "learn_desirability",
    "learn_desirability_one",
    "restart_plans",
    "restart_plan_one",
    "action_precisions",
    "action_precision_one",
    "learned_steps",
    "learns_step_one",
]


@njit(cache=True, inline="always")
def note_drift_one(n, change, counters, tolerance):  # pragma: no cover - compiled
    """Add ``change`` (the largest move of a mean this refresh) to run ``n``'s drift since its model version last
    changed; past ``tolerance`` the run gets a new version (its plans are stale) and its drift restarts at 0."""
    drift, version = counters.drift, counters.model_version
    drift[n] += change
    if drift[n] > tolerance:
        version[n] += 1
        drift[n] = 0.0


@njit(cache=True)
def note_drift(rows, change, counters, tolerance):  # pragma: no cover - compiled
    """:func:`note_drift_one` of each run ``rows[i]`` with ``change[i]``."""
    for i in range(rows.size):
        note_drift_one(rows[i], change[i], counters, tolerance)


@njit(cache=True, inline="always")
def learn_goal_one(n, o, r, end, goal, version, rule):  # pragma: no cover - compiled
    """Algorithm 1 for run ``n`` after outcome ``o`` with reward ``r`` (``end``: the episode terminated there):
    on reaching the goal (a terminal step with a positive reward) ``C = onehot(o)``; a learned goal seen
    ``rule.doubt`` times in an episode without it ending is forgotten (``C`` uniform). Either change bumps
    ``version[n]``. ``goal`` a :class:`~dpefe._src.kernels.records.GoalState`."""
    log_C, learned, doubt = goal.log_C, goal.learned_goal, goal.doubt
    if rule.doubt > 0 and not end and o == learned[n]:
        doubt[n] += 1
        if doubt[n] >= rule.doubt:
            for m in range(log_C.shape[1]):
                log_C[n, m] = rule.uniform_log_c
            learned[n] = -1
            version[n] += 1
    if end and r > 0.0 and learned[n] != o:
        for m in range(log_C.shape[1]):
            log_C[n, m] = rule.log_floor
        log_C[n, o] = 0.0
        learned[n] = o
        version[n] += 1


@njit(cache=True)
def learn_goal(rows, obs, rewards, terminated, goal, version, rule):  # pragma: no cover - compiled
    """:func:`learn_goal_one` of each run ``rows[i]`` with ``(obs, rewards, terminated)[i]``."""
    for i in range(rows.size):
        learn_goal_one(rows[i], obs[i], rewards[i], terminated[i], goal, version, rule)


@njit(cache=True, inline="always")
def learn_desirability_one(n, o, r, end, exp_r, desirability, total_steps, rule):  # pragma: no cover - compiled
    """Z-learning for run ``n`` after outcome ``o`` with reward ``r`` (eq. 35-37; :mod:`dpefe._src.agents.aif`)::

        c(o_t) <- (1 - eta_t) c(o_t) + eta_t exp(r_t) c(o_{t+1}),     eta_t = e / (e + t)

    ``t = total_steps[n]``, the run's steps (this one counted); ``exp_r = exp(r)`` as the caller computes it, kept
    for the next update as ``last_exp_reward``. A terminal outcome's desirability is known, ``exp(r)``. The
    reference rule (the published code) takes the reward as 1 at the goal (``r > 0``) and 0 elsewhere, sets
    ``c(goal) = exp(1)`` and ``c(o_t) = eta exp(1)`` on reaching it, and adds 1e-16 to every ``c`` after each
    update. ``desirability`` a :class:`~dpefe._src.kernels.records.Desirability`, ``rule`` a
    :class:`~dpefe._src.kernels.records.ZRule`."""
    c, last_obs, last_exp = desirability
    prev = last_obs[n]
    eta = rule.e / (rule.e + float(total_steps[n]))
    if rule.reference:
        hit = r > 0.0
        c[n, prev] = (1 - eta) * c[n, prev] + eta * (rule.exp_one if hit else 1.0) * c[n, o]
        if hit:
            c[n, o] = rule.exp_one
            c[n, prev] = eta * rule.exp_one
        for m in range(c.shape[1]):
            c[n, m] += 1e-16
    else:
        if end:
            c[n, o] = exp_r
        c[n, prev] = (1 - eta) * c[n, prev] + eta * last_exp[n] * c[n, o]
    last_obs[n] = o
    last_exp[n] = exp_r


@njit(cache=True)
def learn_desirability(rows, obs, rewards, terminated, exp_r, desirability, total_steps, rule):  # pragma: no cover
    """:func:`learn_desirability_one` of each run ``rows[i]`` with ``(obs, rewards, terminated, exp_r)[i]``."""
    for i in range(rows.size):
        learn_desirability_one(rows[i], obs[i], rewards[i], terminated[i], exp_r[i], desirability, total_steps, rule)


@njit(cache=True, inline="always")
def restart_plan_one(n, plans, version, rule):  # pragma: no cover - compiled
    """At run ``n``'s decision: restart its followed plan where the rule says (its clock set to 0) and say whether
    the plan must be recomputed first (it was made on an older model version).

    A plan restarts at every decision (``RECEDING``), at an episode's start, when the model changed
    (``MODEL_CHANGE`` only) or when a followed plan is spent and the rule is to plan again (not
    ``random_beyond``). Under ``EPISODE`` a plan is recomputed only when it restarts, never within it.
    ``plans`` a :class:`~dpefe._src.kernels.records.DPEFEPlans`; ``rule`` a
    :class:`~dpefe._src.kernels.records.ReplanRule`."""
    clock = plans.clock
    follow_on = clock[n] >= rule.horizon and not rule.random_beyond
    stale = plans.version[n] != version[n]
    if rule.mode == RECEDING:
        restart = True
    elif rule.mode == MODEL_CHANGE:
        restart = plans.episode_start[n] or stale or follow_on
    else:
        restart = plans.episode_start[n] or follow_on
    if restart:
        clock[n] = 0
    plans.episode_start[n] = False
    return stale and (rule.mode != EPISODE or restart)


@njit(cache=True)
def restart_plans(rows, plans, version, rule, replan):  # pragma: no cover - compiled
    """:func:`restart_plan_one` of each run ``rows[i]``; ``replan[i]``: its plan must be recomputed first."""
    for i in range(rows.size):
        replan[i] = restart_plan_one(rows[i], plans, version, rule)


@njit(cache=True, inline="always")
def action_precision_one(t, rule):  # pragma: no cover - compiled
    """The action precision of a step ``t`` steps into its episode: ``rule.initial_alpha`` for the first
    ``rule.initial_steps`` steps (when it is set, ``>= 0``), else ``rule.alpha``
    (:class:`~dpefe._src.kernels.records.PrecisionRule`)."""
    return rule.initial_alpha if rule.initial_alpha >= 0.0 and t < rule.initial_steps else rule.alpha


@njit(cache=True)
def action_precisions(t, rule, out):  # pragma: no cover - compiled
    """``out[i]``: :func:`action_precision_one` of ``t[i]``."""
    for i in range(t.size):
        out[i] = action_precision_one(t[i], rule)


@njit(cache=True, inline="always")
def learns_step_one(learn_timeout, terminated, truncated):  # pragma: no cover - compiled
    """Whether a step's transition is learned: always with ``learn_timeout``; else not when it timed out (truncated
    without terminating: the published loop ends there without handing the agent its last observation)."""
    return learn_timeout or terminated or not truncated


@njit(cache=True)
def learned_steps(learn_timeout, terminated, truncated, out):  # pragma: no cover - compiled
    """``out[i]``: :func:`learns_step_one` of ``terminated[i]``, ``truncated[i]``."""
    for i in range(terminated.size):
        out[i] = learns_step_one(learn_timeout, terminated[i], truncated[i])
