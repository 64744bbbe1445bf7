"""Compiled rollouts: an agent stepping its own copy of a grid world, run by run (AIF (T = 1) and DPEFE on the sparse
engine, the tabular agents).

A batch step of the runner costs about 0.2 ms of Python and numpy calls whatever the number of runs, so a batch
whose last runs are long (AIF's episodes that time out) spends most of its time stepping one or two runs at that
cost. Here each run is advanced alone, step after step, in one compiled loop: act (:func:`one_step_one`,
:func:`action_softmax_row`, the run's next uniform), the environment's move and observation (the rules of
:func:`dpefe._src.kernels.grid.step_copies`, two uniforms of the copy's stream), perception and learning
(:func:`observe_one`), the agent's bookkeeping and Z-learning of ``c`` (:mod:`dpefe._src.agents.aif`), and the
episode's tally. A run's trajectory depends only on its own seed, so advancing runs one by one gives the rows the
runner's batch steps give, number for number; the tests check it.

A run stops, with its status, when its episode ends (after that step, which is complete), when its agent's or its
copy's drawn-ahead uniforms run out (before a step), when its count update needs more slots than the table has
(after the action and the move: the caller makes the observation step), or after ``budget`` steps.
"""

from __future__ import annotations

import math

from numba import njit, prange

from .actions import action_softmax_row
from .beliefs import observe_one, observe_scratch, one_step_one, one_step_scratch, plan_efe_one
from .grid import move_copy
from .streams import sample_row
from .tabular import epsilon_greedy_one, q_learn_one

__all__ = [
    "advance_aif_grid",
    "advance_tabular_grid",
    "RANDOM",
    "Q_LEARNING",
    "BUDGET",
    "ENDED",
    "AGENT_STREAM",
    "ENV_STREAM",
    "GROW",
    "PLAN",
    "advance_dpefe_grid",
]

#: Why a run stopped (PLAN: at a decision, after its plan clock was set, with a stale plan to recompute).
BUDGET, ENDED, AGENT_STREAM, ENV_STREAM, GROW, PLAN = 0, 1, 2, 3, 4, 5


@njit(cache=True, parallel=True)
def advance_aif_grid(rows, budget, threads, belief, model, counts, runs, settings, log_E, a_rows, lik_csc, lik_h,
                     agent_stream, env, tables, world, env_stream, tally, out):  # fmt: skip  # pragma: no cover
    """Advance each run of ``rows`` by up to ``budget`` steps, in ``threads`` parallel chunks, in place.

    Args:
        belief, model, counts: the engine's belief and tables (:mod:`dpefe._src.kernels.beliefs`; ``counts`` is
            ``model`` when ``B`` is known).
        runs: ``(t, total_steps, drift, version, c, last_obs, last_reward)``, the agent's per-run arrays.
        settings: ``(learn, lr, a_kind, tol, lik_kind, ambiguity, novelty, alpha, initial_alpha,
            initial_alpha_steps, note_change, replan_tolerance, log_of_c, reference_rule, e, exp_one, sum_h,
            learn_timeout)``; ``initial_alpha < 0`` for none, ``exp_one = exp(1)`` as numpy computes it;
            ``learn_timeout`` False: a step that times out is not learned (the published loop).
        log_E: ``[U]``; a_rows, lik_csc, lik_h: the likelihood as the engine holds it.
        agent_stream, env_stream: ``(buffer [N, block], next [N])`` of the agent's and the copies' uniforms.
        env: ``(position, observation, goal, terminated, truncated, elapsed)`` of the copies; tables:
            ``(move_p, move_s, obs_p, obs_s)``.
        world: ``(on_observation, max_steps, goal_reward, step_penalty, exp_goal, exp_penalty)``; ``max_steps`` 0
            for none; ``exp_*`` the exponentials of the rewards as numpy computes them.
        tally: ``(steps, score, actions, rewards)`` ``[N]``: the episode's steps and score, and each run's last
            action and reward.
        out: ``(status, taken, need)`` ``[k]``: why each run stopped, the steps it took and (``GROW``) the slots
            its count update needs.
    """
    chunks = max(1, min(rows.size, threads))
    S = belief[0].shape[1]
    for c in prange(chunks):
        scratch = (
            one_step_scratch(S, runs[4].shape[1]),
            observe_scratch(S, counts[3].shape[-1]),
            log_E.copy(),
            log_E.copy(),
        )
        _advance_rows(rows, c * rows.size // chunks, (c + 1) * rows.size // chunks, budget, belief, model, counts,
                      runs, settings, log_E, a_rows, lik_csc, lik_h, agent_stream, env, tables, world, env_stream,
                      tally, out, scratch)  # fmt: skip


#: The step loops below are compiled without numba's reference counting (``_nrt=False``). With it, each inlined
#: helper counted every array of the tuples it was handed, about 400 atomic updates an AIF (T = 1) step (12% of
#: its time); the loops allocate nothing, so the count has nothing to guard. Their callers allocate the scratch.
@njit(cache=True, _nrt=False)
def _advance_rows(rows, lo, hi, budget, belief, model, counts, runs, settings, log_E, a_rows, lik_csc, lik_h,
                  agent_stream, env, tables, world, env_stream, tally, out, scratch):  # fmt: skip  # pragma: no cover
    """:func:`advance_aif_grid` for ``rows[lo:hi]``."""
    arrays = (belief, model, counts, runs, log_E, a_rows, lik_csc, lik_h)
    for i in range(lo, hi):
        out[0][i], out[1][i], out[2][i] = _advance_one(
            rows[i], budget, arrays, settings, agent_stream, env, tables, world, env_stream, tally, scratch
        )


@njit(cache=True, inline="always")
def _advance_one(n, budget, arrays, settings, agent_stream, env, tables, world, env_stream, tally, scratch):  # noqa: E501  # pragma: no cover
    """Advance run ``n``: ``(status, steps taken, slots needed)``."""
    belief, model, counts, runs, log_E, a_rows, lik_csc, lik_h = arrays
    t, total_steps, drift, version, c, last_obs, last_reward = runs
    (learn, lr, a_kind, tol, lik_kind, ambiguity, novelty, alpha, initial_alpha, initial_alpha_steps, note_change,
     replan_tolerance, log_of_c, reference_rule, e, exp_one, sum_h, learn_timeout) = settings  # fmt: skip
    a_buf, a_next = agent_stream
    e_buf, e_next = env_stream
    truncated = env[4]
    _, _, goal_reward, step_penalty, exp_goal, exp_penalty = world
    steps, score, actions, rewards = tally
    efe_scratch, obs_scratch, G, p = scratch
    for k in range(budget):
        if a_next[n] + 1 > a_buf.shape[1]:
            return AGENT_STREAM, k, 0
        if e_next[n] + 2 > e_buf.shape[1]:
            return ENV_STREAM, k, 0
        # act (AIFT1Agent._action_probabilities, ActiveInferenceAgent.act)
        one_step_one(n, belief, model, c, log_of_c, lik_kind, lik_csc, lik_h, sum_h, ambiguity, novelty,
                     efe_scratch, G)  # fmt: skip
        scale = initial_alpha if initial_alpha >= 0.0 and t[n] < initial_alpha_steps else alpha
        action_softmax_row(log_E, scale, G, p)
        u = sample_row(p, a_buf[n, a_next[n]])
        a_next[n] += 1
        actions[n] = u
        o, r, end = _grid_step(n, u, env, tables, world, env_stream)
        rewards[n] = r
        # perceive and learn (SparseEngine.observe, ActiveInferenceAgent.observe)
        learning = learn and (learn_timeout or end or not truncated[n])
        width = _perceive(n, u, o, belief, model, learning, counts, lr, a_kind, a_rows, tol, obs_scratch,
                          note_change, replan_tolerance, drift, version, t, total_steps)  # fmt: skip
        if width > 0:
            return GROW, k, width
        _learn_desirability(n, o, r, end, c, last_obs, last_reward, total_steps, e, reference_rule, exp_one,
                            goal_reward, step_penalty, exp_goal, exp_penalty)  # fmt: skip
        # the runner's tally
        steps[n] += 1
        score[n] += r
        if end or truncated[n]:
            return ENDED, k + 1, 0
    return BUDGET, budget, 0


@njit(cache=True, inline="always")
def _perceive(n, u, o, belief, model, learn, counts, lr, a_kind, a_rows, tol, scratch, note_change, replan_tolerance,
              drift, version, t, total_steps):  # fmt: skip  # pragma: no cover - compiled
    """Run ``n``'s perception and learning (:func:`observe_one`), its drift and model version
    (ActiveInferenceAgent._note_change) and step counters; the slots its count update needs (0: done)."""
    width, change = observe_one(n, u, o, belief, model, learn, counts, lr, a_kind, a_rows, tol, scratch)
    if width > 0:
        return width
    if note_change:
        drift[n] += change
        if drift[n] > replan_tolerance:
            version[n] += 1
            drift[n] = 0.0
    t[n] += 1
    total_steps[n] += 1
    return 0


@njit(cache=True, inline="always")
def _grid_step(n, u, env, tables, world, env_stream):  # pragma: no cover - compiled
    """Copy ``n``'s step under action ``u`` with its next two uniforms (:meth:`GridCopies.step`,
    :func:`dpefe._src.kernels.grid.step_copies`, the vector env's time-out): ``(observation, reward, terminated)``;
    the copy's state is written in place."""
    position, observation, goal, terminated, truncated, elapsed = env
    on_observation, max_steps, goal_reward, step_penalty, _, _ = world
    e_buf, e_next = env_stream
    j = e_next[n]
    o, end = move_copy(tables, on_observation, n, u, e_buf[n, j], e_buf[n, j + 1], position, observation, goal,
                       terminated)  # fmt: skip
    e_next[n] = j + 2
    elapsed[n] += 1
    if max_steps > 0 and elapsed[n] >= max_steps:
        truncated[n] = True
    return o, (goal_reward if end else step_penalty), end


#: The tabular agents of :func:`advance_tabular_grid`.
RANDOM, Q_LEARNING = 0, 1


@njit(cache=True, parallel=True)
def advance_tabular_grid(rows, budget, threads, kind, Q, obs, settings, model, agent_stream, env, tables, world,
                         env_stream, tally, out):  # fmt: skip  # pragma: no cover
    """:func:`advance_aif_grid` for the random agent (``kind`` RANDOM; ``Q``, ``obs`` and ``model`` unused) and
    Q-learning or Dyna-Q (``Q_LEARNING``; ``model`` as :func:`dpefe._src.kernels.tabular.q_learn` takes it, with
    no rows for Q-learning); ``settings = (epsilon, random_ties, bootstrap, step_size, discount, replays)``."""
    chunks = max(1, min(rows.size, threads))
    for c in prange(chunks):
        for i in range(c * rows.size // chunks, (c + 1) * rows.size // chunks):
            out[0][i], out[1][i], out[2][i] = _advance_tabular_one(
                rows[i], budget, kind, Q, obs, settings, model, agent_stream, env, tables, world, env_stream, tally
            )


@njit(cache=True, _nrt=False)  # as _advance_rows
def _advance_tabular_one(n, budget, kind, Q, obs, settings, model, agent_stream, env, tables, world, env_stream,
                         tally):  # fmt: skip  # pragma: no cover
    """Advance run ``n`` of a tabular agent (:class:`~dpefe._src.agents.baselines.QLearningAgent`,
    :class:`~dpefe._src.agents.baselines.RandomAgent`): ``(status, steps taken, 0)``."""
    epsilon, random_ties, bootstrap, step_size, discount, replays = settings
    a_buf, a_next = agent_stream
    truncated = env[4]
    steps, score, actions, rewards = tally
    U = tables[1].shape[1]
    draws = 1 if kind == RANDOM else 2 + replays
    for k in range(budget):
        if a_next[n] + draws > a_buf.shape[1]:
            return AGENT_STREAM, k, 0
        if env_stream[1][n] + 2 > env_stream[0].shape[1]:
            return ENV_STREAM, k, 0
        j = a_next[n]
        if kind == RANDOM:
            u = min(int(a_buf[n, j] * U), U - 1)
        else:
            u = epsilon_greedy_one(Q[n, obs[n]], a_buf[n, j], a_buf[n, j + 1], epsilon, random_ties)
        a_next[n] = j + draws
        actions[n] = u
        o, r, end = _grid_step(n, u, env, tables, world, env_stream)
        rewards[n] = r
        if kind != RANDOM:
            q_learn_one(Q, n, obs[n], u, r, o, end, bootstrap, step_size, discount, model, a_buf[n, j + 2 : j + draws])
            obs[n] = o
        steps[n] += 1
        score[n] += r
        if end or truncated[n]:
            return ENDED, k + 1, 0
    return BUDGET, budget, 0


@njit(cache=True, inline="always")
def _learn_desirability(n, o, r, end, c, last_obs, last_reward, total_steps, e, reference_rule, exp_one, goal_reward,
                        step_penalty, exp_goal, exp_penalty):  # fmt: skip  # pragma: no cover - compiled
    """AIFT1Agent._learn_preferences for run ``n`` (eq. 35-37)."""
    prev = last_obs[n]
    eta = e / (e + float(total_steps[n]))
    if reference_rule:
        hit = r > 0.0
        c[n, prev] = (1 - eta) * c[n, prev] + eta * (exp_one if hit else 1.0) * c[n, o]
        if hit:  # the goal's known desirability exp(r), r = 1
            c[n, o] = exp_one
            c[n, prev] = eta * exp_one
        for m in range(c.shape[1]):
            c[n, m] += 1e-16
    else:
        if end:
            c[n, o] = _exp_reward(r, goal_reward, step_penalty, exp_goal, exp_penalty)
        last = _exp_reward(last_reward[n], goal_reward, step_penalty, exp_goal, exp_penalty)
        c[n, prev] = (1 - eta) * c[n, prev] + eta * last * c[n, o]
    last_obs[n] = o
    last_reward[n] = r


@njit(cache=True, inline="always")
def _exp_reward(r, goal_reward, step_penalty, exp_goal, exp_penalty):  # pragma: no cover - compiled
    """``exp(r)`` as numpy computes it, for the rewards a grid world gives (and 0)."""
    if r == 0.0:
        return 1.0
    if r == goal_reward:
        return exp_goal
    if r == step_penalty:
        return exp_penalty
    return math.exp(r)


#: DPEFE's replan modes and what it does beyond the horizon (:class:`~dpefe._src.agents.dpefe.Replan`,
#: :class:`~dpefe._src.agents.dpefe.BeyondHorizon`).
RECEDING, MODEL_CHANGE, EPISODE = 0, 1, 2


@njit(cache=True, parallel=True)
def advance_dpefe_grid(rows, budget, threads, belief, model, counts, runs, plans, settings, log_E, a_rows, agent_stream,
                       env, tables, world, env_stream, tally, out):  # fmt: skip  # pragma: no cover
    """:func:`advance_aif_grid` for DPEFE between its plans: a run stops with ``PLAN`` at a decision whose plan is
    stale (its clock already set; the caller plans and the next call takes the decision).

    Args:
        runs: ``(t, total_steps, drift, version, log_C, learned_goal, doubt)``, the agent's per-run arrays.
        plans: ``(G [N, T, U, S], plan_version, clock, episode_start, deciding)``; ``deciding`` marks the runs
            stopped with ``PLAN`` (rollout-owned).
        settings: ``(learn, lr, a_kind, tol, alpha, note_change, replan_tolerance, replan, random_beyond,
            learn_timeout, learns_goal, goal_doubt, uniform_log_c, log_floor)``: ``replan`` one of RECEDING,
            MODEL_CHANGE, EPISODE; ``uniform_log_c = -log O`` and ``log_floor = log(1e-16)`` as numpy computes
            them; ``learn_timeout`` as :func:`advance_aif_grid` takes it.
    """
    chunks = max(1, min(rows.size, threads))
    S = belief[0].shape[1]
    for c in prange(chunks):
        scratch = (observe_scratch(S, counts[3].shape[-1]), log_E.copy(), log_E.copy())
        _advance_dpefe_rows(rows, c * rows.size // chunks, (c + 1) * rows.size // chunks, budget, belief, model,
                            counts, runs, plans, settings, log_E, a_rows, agent_stream, env, tables, world,
                            env_stream, tally, out, scratch)  # fmt: skip


@njit(cache=True, _nrt=False)
def _advance_dpefe_rows(rows, lo, hi, budget, belief, model, counts, runs, plans, settings, log_E, a_rows,
                        agent_stream, env, tables, world, env_stream, tally, out, scratch):  # fmt: skip  # noqa: E501  # pragma: no cover
    """:func:`advance_dpefe_grid` for ``rows[lo:hi]`` (without reference counts, as :func:`_advance_rows`)."""
    for i in range(lo, hi):
        out[0][i], out[1][i], out[2][i] = _advance_dpefe_one(
            rows[i], budget, belief, model, counts, runs, plans, settings, log_E, a_rows, agent_stream, env, tables,
            world, env_stream, tally, scratch,
        )  # fmt: skip


@njit(cache=True, inline="always")
def _advance_dpefe_one(n, budget, belief, model, counts, runs, plans, settings, log_E, a_rows, agent_stream, env,
                       tables, world, env_stream, tally, scratch):  # fmt: skip  # pragma: no cover
    """Advance DPEFE run ``n``: ``(status, steps taken, slots needed)``."""
    t, total_steps, drift, version, log_C, learned_goal, doubt = runs
    G, clock = plans[0], plans[2]
    (learn, lr, a_kind, tol, alpha, note_change, replan_tolerance, replan, random_beyond, learn_timeout, learns_goal,
     goal_doubt, uniform_log_c, log_floor) = settings  # fmt: skip
    a_buf, a_next = agent_stream
    truncated = env[4]
    steps, score, actions, rewards = tally
    obs_scratch, values, p = scratch
    T, U = G.shape[1], G.shape[2]
    for k in range(budget):
        if a_next[n] + 1 > a_buf.shape[1]:
            return AGENT_STREAM, k, 0
        if env_stream[1][n] + 2 > env_stream[0].shape[1]:
            return ENV_STREAM, k, 0
        if _plan_is_stale(n, T, plans, version, replan, random_beyond):
            return PLAN, k, 0
        plan_efe_one(n, belief, G[n, min(clock[n], T - 1)], values)
        action_softmax_row(log_E, alpha, values, p)
        if clock[n] >= T:
            for u in range(U):
                p[u] = 1.0 / U
        u = sample_row(p, a_buf[n, a_next[n]])
        a_next[n] += 1
        actions[n] = u
        clock[n] += 1
        o, r, end = _grid_step(n, u, env, tables, world, env_stream)
        rewards[n] = r
        learning = learn and (learn_timeout or end or not truncated[n])
        width = _perceive(n, u, o, belief, model, learning, counts, lr, a_kind, a_rows, tol, obs_scratch,
                          note_change, replan_tolerance, drift, version, t, total_steps)  # fmt: skip
        if width > 0:
            return GROW, k, width
        if learns_goal:
            _learn_goal(n, o, r, end, log_C, learned_goal, doubt, version, goal_doubt, uniform_log_c, log_floor)
        steps[n] += 1
        score[n] += r
        if end or truncated[n]:
            return ENDED, k + 1, 0
    return BUDGET, budget, 0


@njit(cache=True, inline="always")
def _plan_is_stale(n, T, plans, version, replan, random_beyond):  # pragma: no cover - compiled
    """DPEFEAgent._action_probabilities for run ``n`` up to its plan: set where the plan restarts (its clock) and
    say whether the plan must be recomputed first (the run is then marked ``deciding``, and the next call takes
    the decision without setting the clock again)."""
    G, plan_version, clock, episode_start, deciding = plans
    if deciding[n]:
        deciding[n] = False
        return False
    follow_on = clock[n] >= T and not random_beyond
    stale = plan_version[n] != version[n]
    if replan == RECEDING:
        restart = True
    elif replan == MODEL_CHANGE:
        restart = episode_start[n] or stale or follow_on
    else:
        restart = episode_start[n] or follow_on
    if restart:
        clock[n] = 0
    episode_start[n] = False
    if stale and (replan != EPISODE or restart):
        deciding[n] = True
        return True
    return False


@njit(cache=True, inline="always")
def _learn_goal(n, o, r, end, log_C, learned_goal, doubt, version, goal_doubt, uniform_log_c, log_floor):  # noqa: E501  # pragma: no cover
    """ActiveInferenceAgent._learn_preferences for run ``n`` (Algorithm 1: ``C = onehot(goal)`` on reaching it;
    a learned goal seen ``goal_doubt`` times in an episode without it ending is forgotten)."""
    if goal_doubt > 0 and not end and o == learned_goal[n]:
        doubt[n] += 1
        if doubt[n] >= goal_doubt:
            for m in range(log_C.shape[1]):
                log_C[n, m] = uniform_log_c
            learned_goal[n] = -1
            version[n] += 1
    if end and r > 0.0 and learned_goal[n] != o:
        for m in range(log_C.shape[1]):
            log_C[n, m] = log_floor
        log_C[n, o] = 0.0
        learned_goal[n] = o
        version[n] += 1
