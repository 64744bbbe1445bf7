"""Compiled rollouts: an agent stepping its own copy of a grid world, run by run (AIF (T = 1) and DPEFE on the sparse
engine, the tabular agents).

A batch step of the runner costs about 0.2 ms of Python and numpy calls whatever the number of runs, so a batch
whose last runs are long (AIF's episodes that time out) spends most of its time stepping one or two runs at that
cost. Here each run is advanced alone, step after step, in one compiled loop: act (:func:`one_step_one`,
:func:`action_softmax_row`, the run's next uniform), the environment's move and observation (the rules of
:func:`dpefe._src.kernels.grid.step_copies`, two uniforms of the copy's stream), perception and learning
(:func:`observe_one`), the agent's bookkeeping rules (:mod:`dpefe._src.kernels.rules`, which the agents' batch
methods call too), and the episode's tally. Each loop takes the agent's compiled state and the world as named
records (:mod:`dpefe._src.kernels.records`). A run's trajectory depends only on its own seed, so advancing runs
one by one gives the rows the runner's batch steps give, number for number; the tests check it.

A run stops, with its status, when its episode ends (after that step, which is complete), when its agent's or its
copy's drawn-ahead uniforms run out (before a step), when its count update needs more slots than the table has
(after the action and the move: the caller makes the observation step), or after ``budget`` steps.
"""

from __future__ import annotations

import math

from numba import njit

from .actions import action_softmax_row
from .beliefs import observe_one, observe_scratch, one_step_one, one_step_scratch, plan_efe_one
from .grid import move_copy
from .records import RANDOM
from .rules import (
    action_precision_one,
    learn_desirability_one,
    learn_goal_one,
    learns_step_one,
    note_drift_one,
    restart_plan_one,
)
from .streams import sample_row
from .tabular import epsilon_greedy_one, q_learn_one

__all__ = [
    "advance_aif_grid",
    "advance_dpefe_grid",
    "advance_tabular_grid",
    "BUDGET",
    "ENDED",
    "AGENT_STREAM",
    "ENV_STREAM",
    "GROW",
    "PLAN",
]

#: Why a run stopped (PLAN: at a decision, after its plan clock was set, with a stale plan to recompute).
BUDGET, ENDED, AGENT_STREAM, ENV_STREAM, GROW, PLAN = 0, 1, 2, 3, 4, 5


@njit(cache=True, nogil=True)
def advance_aif_grid(rows, budget, agent, world, tally, out):  # pragma: no cover - compiled
    """Advance each run of ``rows`` by up to ``budget`` steps, in place (without the GIL: the caller may step
    disjoint sets of runs in parallel threads).

    Args:
        agent: AIF (T = 1)'s :class:`~dpefe._src.kernels.records.AIFState`.
        world: the copies' :class:`~dpefe._src.kernels.records.GridWorld`.
        tally: the episodes' :class:`~dpefe._src.kernels.records.Tally`.
        out: ``(status, taken, need)`` ``[k]`` (:class:`~dpefe._src.kernels.records.Stops`): why each run stopped,
            the steps it took and (``GROW``) the slots its count update needs.
    """
    S = agent.belief.values.shape[1]
    scratch = (
        one_step_scratch(S, agent.desirability.c.shape[1]),
        observe_scratch(S, agent.perception.counts.indices.shape[-1]),
        agent.log_E.copy(),
        agent.log_E.copy(),
    )
    _advance_aif_rows(rows, budget, agent, world, tally, out, scratch)


#: The step loops below are compiled without numba's reference counting (``_nrt=False``). With it, each inlined
#: helper counted every array of the records it was handed, about 400 atomic updates an AIF (T = 1) step (12% of
#: its time); the loops allocate nothing, so the count has nothing to guard. Their callers allocate the scratch.
@njit(cache=True, _nrt=False)
def _advance_aif_rows(rows, budget, agent, world, tally, out, scratch):  # pragma: no cover - compiled
    """:func:`advance_aif_grid` with its scratch."""
    status, taken, need = out
    for i in range(rows.size):
        status[i], taken[i], need[i] = _advance_aif_one(rows[i], budget, agent, world, tally, scratch)


@njit(cache=True, inline="always")
def _advance_aif_one(n, budget, agent, world, tally, scratch):  # pragma: no cover - compiled
    """Advance run ``n``: ``(status, steps taken, slots needed)``."""
    rule = agent.rule
    a_buf, a_next = agent.stream
    e_buf, e_next = world.stream
    truncated = world.copies.truncated
    efe_scratch, obs_scratch, G, p = scratch
    t = agent.counters.t
    for k in range(budget):
        if a_next[n] + 1 > a_buf.shape[1]:
            return AGENT_STREAM, k, 0
        if e_next[n] + 2 > e_buf.shape[1]:
            return ENV_STREAM, k, 0
        # act (AIFT1Agent._action_probabilities, ActiveInferenceAgent.act)
        one_step_one(n, agent.belief, agent.perception.model, agent.perception.likelihood, agent.desirability.c,
                     rule.terms, efe_scratch, G)  # fmt: skip
        action_softmax_row(agent.log_E, action_precision_one(t[n], rule.precision), G, p)
        u = sample_row(p, a_buf[n, a_next[n]])
        a_next[n] += 1
        tally.actions[n] = u
        o, r, end = _grid_step(n, u, world)
        tally.rewards[n] = r
        # perceive and learn (SparseEngine.observe, ActiveInferenceAgent.observe)
        learning = rule.learn and learns_step_one(rule.learn_timeout, end, truncated[n])
        width = _perceive(n, u, o, learning, agent, obs_scratch)
        if width > 0:
            return GROW, k, width
        exp_r = _exp_reward(r, world.rules)
        learn_desirability_one(n, o, r, end, exp_r, agent.desirability, agent.counters.total_steps, rule.z)
        # the runner's tally
        tally.steps[n] += 1
        tally.score[n] += r
        if end or truncated[n]:
            return ENDED, k + 1, 0
    return BUDGET, budget, 0


@njit(cache=True, inline="always")
def _perceive(n, u, o, learning, agent, scratch):  # pragma: no cover - compiled
    """Run ``n``'s perception and (``learning``) learning (:func:`observe_one`), its drift and model version
    (:func:`~dpefe._src.kernels.rules.note_drift_one`) and step counters; the slots its count update needs (0:
    done)."""
    width, change = observe_one(n, u, o, learning, agent.belief, agent.perception, scratch)
    if width > 0:
        return width
    counters, drift = agent.counters, agent.rule.drift
    if drift.note_change:
        note_drift_one(n, change, counters, drift.tolerance)
    counters.t[n] += 1
    counters.total_steps[n] += 1
    return 0


@njit(cache=True, inline="always")
def _grid_step(n, u, world):  # pragma: no cover - compiled
    """Copy ``n``'s step under action ``u`` with its next two uniforms (:meth:`GridCopies.step`,
    :func:`dpefe._src.kernels.grid.step_copies`, the vector env's time-out): ``(observation, reward, terminated)``;
    the copy's state is written in place."""
    copies, rules = world.copies, world.rules
    e_buf, e_next = world.stream
    j = e_next[n]
    o, end = move_copy(rules.tables, rules.on_observation, copies, n, u, e_buf[n, j], e_buf[n, j + 1])
    e_next[n] = j + 2
    copies.elapsed[n] += 1
    if rules.max_steps > 0 and copies.elapsed[n] >= rules.max_steps:
        copies.truncated[n] = True
    return o, (rules.goal_reward if end else rules.step_penalty), end


@njit(cache=True, inline="always")
def _exp_reward(r, rules):  # pragma: no cover - compiled
    """``exp(r)`` as numpy computes it, for the rewards a grid world gives (and 0)."""
    if r == 0.0:
        return 1.0
    if r == rules.goal_reward:
        return rules.exp_goal
    if r == rules.step_penalty:
        return rules.exp_penalty
    return math.exp(r)


@njit(cache=True, nogil=True)
def advance_tabular_grid(rows, budget, agent, world, tally, out):  # pragma: no cover - compiled
    """:func:`advance_aif_grid` for the random agent and Q-learning or Dyna-Q (``agent`` a
    :class:`~dpefe._src.kernels.records.TabularState`)."""
    status, taken, need = out
    for i in range(rows.size):
        status[i], taken[i], need[i] = _advance_tabular_one(rows[i], budget, agent, world, tally)


@njit(cache=True, _nrt=False)  # as _advance_aif_rows
def _advance_tabular_one(n, budget, agent, world, tally):  # pragma: no cover - compiled
    """Advance run ``n`` of a tabular agent (:class:`~dpefe._src.agents.baselines.QLearningAgent`,
    :class:`~dpefe._src.agents.baselines.RandomAgent`): ``(status, steps taken, 0)``."""
    rule, Q, obs = agent.rule, agent.Q, agent.obs
    a_buf, a_next = agent.stream
    e_buf, e_next = world.stream
    truncated = world.copies.truncated
    U = world.rules.tables[1].shape[1]
    draws = 1 if agent.kind == RANDOM else 2 + rule.replays
    for k in range(budget):
        if a_next[n] + draws > a_buf.shape[1]:
            return AGENT_STREAM, k, 0
        if e_next[n] + 2 > e_buf.shape[1]:
            return ENV_STREAM, k, 0
        j = a_next[n]
        if agent.kind == RANDOM:
            u = min(int(a_buf[n, j] * U), U - 1)
        else:
            u = epsilon_greedy_one(Q[n, obs[n]], a_buf[n, j], a_buf[n, j + 1], rule.epsilon, rule.random_ties)
        a_next[n] = j + draws
        tally.actions[n] = u
        o, r, end = _grid_step(n, u, world)
        tally.rewards[n] = r
        if agent.kind != RANDOM:
            q_learn_one(Q, n, (obs[n], u, r, o, end), rule, agent.model, a_buf[n, j + 2 : j + draws])
            obs[n] = o
        tally.steps[n] += 1
        tally.score[n] += r
        if end or truncated[n]:
            return ENDED, k + 1, 0
    return BUDGET, budget, 0


@njit(cache=True, nogil=True)
def advance_dpefe_grid(rows, budget, agent, deciding, world, tally, out):  # pragma: no cover - compiled
    """:func:`advance_aif_grid` for DPEFE between its plans (``agent`` a
    :class:`~dpefe._src.kernels.records.DPEFEState`): a run stops with ``PLAN`` at a decision whose plan is stale
    (its clock already set; the caller plans and the next call takes the decision). ``deciding [N]`` marks the runs
    stopped so (the rollout's own)."""
    S = agent.belief.values.shape[1]
    scratch = (observe_scratch(S, agent.perception.counts.indices.shape[-1]), agent.log_E.copy(), agent.log_E.copy())
    _advance_dpefe_rows(rows, budget, agent, deciding, world, tally, out, scratch)


@njit(cache=True, _nrt=False)  # as _advance_aif_rows
def _advance_dpefe_rows(rows, budget, agent, deciding, world, tally, out, scratch):  # pragma: no cover - compiled
    """:func:`advance_dpefe_grid` with its scratch."""
    status, taken, need = out
    for i in range(rows.size):
        status[i], taken[i], need[i] = _advance_dpefe_one(rows[i], budget, agent, deciding, world, tally, scratch)


@njit(cache=True, inline="always")
def _advance_dpefe_one(n, budget, agent, deciding, world, tally, scratch):  # pragma: no cover - compiled
    """Advance DPEFE run ``n``: ``(status, steps taken, slots needed)``."""
    rule, plans = agent.rule, agent.plans
    G, clock = plans.G, plans.clock
    version = agent.counters.model_version
    a_buf, a_next = agent.stream
    e_buf, e_next = world.stream
    truncated = world.copies.truncated
    obs_scratch, values, p = scratch
    T, U = rule.replan.horizon, G.shape[2]
    for k in range(budget):
        if a_next[n] + 1 > a_buf.shape[1]:
            return AGENT_STREAM, k, 0
        if e_next[n] + 2 > e_buf.shape[1]:
            return ENV_STREAM, k, 0
        # act (DPEFEAgent._action_probabilities, ActiveInferenceAgent.act); a run stopped at its decision to be
        # planned takes it now, its clock already set
        if deciding[n]:
            deciding[n] = False
        elif restart_plan_one(n, plans, version, rule.replan):
            deciding[n] = True
            return PLAN, k, 0
        plan_efe_one(n, agent.belief, G[n, min(clock[n], T - 1)], values)
        action_softmax_row(agent.log_E, rule.alpha, values, p)
        if clock[n] >= T:
            for u in range(U):
                p[u] = 1.0 / U
        u = sample_row(p, a_buf[n, a_next[n]])
        a_next[n] += 1
        tally.actions[n] = u
        clock[n] += 1
        o, r, end = _grid_step(n, u, world)
        tally.rewards[n] = r
        learning = rule.learn and learns_step_one(rule.learn_timeout, end, truncated[n])
        width = _perceive(n, u, o, learning, agent, obs_scratch)
        if width > 0:
            return GROW, k, width
        if rule.goal.learns:
            learn_goal_one(n, o, r, end, agent.goal, version, rule.goal)
        tally.steps[n] += 1
        tally.score[n] += r
        if end or truncated[n]:
            return ENDED, k + 1, 0
    return BUDGET, budget, 0
