"""SI with DPEFE leaves against DPEFE: planning time per decision on the 21x21 stochastic maze (paper A, 209
states), T = 80, a tree of depth 2.

DPEFE makes one table per plan (``dp_efe``) and reads it at the belief per decision (eq. 34). SI-DPEFE makes the
same table and searches a tree of depth 2 from the belief per decision, its leaves reading the table. Both are
timed on the true model (sparse ``A`` and ``B``) with the belief of an agent that has walked the maze, and inside
the ``si-dpefe`` agent after it has learned ``B`` from the paper's flat prior (one run; the table as the sparse
engine makes it, the search on the run's model as dense arrays, which the agent forms per decision).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from dpefe import GenerativeModel, dp_efe, efe_at_belief, paper_task
from dpefe._src.planning.si_dpefe import si_dpefe_search

from .common import ratio, scaled, seconds, table
from .planning import goal_preference
from .stepping import Stepper

HORIZON, DEPTH = 80, 2


def _ms(m) -> str:
    return scaled(m, 1e3).text("{:,.3f}")


def si_dpefe(quick: bool) -> list[str]:
    task = paper_task("maze-21x21", stochastic=True)
    S, T, K = task.num_states, HORIZON, DEPTH
    stepper = Stepper(task, "si-dpefe", 1)
    stepper.advance(200 if quick else 1000)
    agent = stepper.agent
    qs = agent.qs[0].copy()
    repeats = 5 if quick else 21
    true_model = GenerativeModel.create(
        sp.csr_array(task.likelihood()), task.transition_slices(), goal_preference(S, task.goal)
    )
    G = dp_efe(true_model, T)
    tree = si_dpefe_search(true_model, qs, T, depth=K, dp_plan=G)
    plan = seconds(lambda: dp_efe(true_model, T), repeats)
    read = seconds(lambda: efe_at_belief(G, qs, 0), repeats)
    search = seconds(lambda: si_dpefe_search(true_model, qs, T, depth=K, dp_plan=G), repeats)
    both = seconds(lambda: si_dpefe_search(true_model, qs, T, depth=K), repeats)
    rows = [
        ["DPEFE: one table (dp_efe, T = 80)", _ms(plan), "1.00x"],
        ["DPEFE: a decision from the table (eq. 34)", _ms(read), ratio(read.median, plan.median)],
        ["SI-DPEFE: a decision, the depth-2 search given the table", _ms(search), ratio(search.median, plan.median)],
        ["SI-DPEFE: a decision with its own table (receding)", _ms(both), ratio(both.median, plan.median)],
    ]
    title = (
        f"SI-DPEFE (depth {K}) against DPEFE, 21x21 stochastic maze, true sparse model, T = {T}; belief on "
        f"{np.count_nonzero(qs)} states, tree of {tree.nodes_per_depth} nodes per depth; ms"
    )
    out = [table(title, ["planning", "ms", "vs one table"], rows)]
    return out + [_in_the_agent(agent, stepper.timer.inner, repeats)]


def _in_the_agent(agent, planner, repeats: int) -> str:
    """The same figures inside the agent, on its learned model (one run)."""
    rows_ = np.array([0])
    steps = np.zeros(1, dtype=np.int64)
    cfg = agent.config
    G = np.empty((1, HORIZON, agent.num_actions, agent.num_states))
    plan = seconds(lambda: planner.plan(rows_, agent.log_C[rows_], HORIZON, cfg.gamma, cfg.ambiguity, G), repeats)
    agent.plan(rows_)
    read = seconds(lambda: agent.engine.plan_efe(rows_, agent.plans.G, steps), repeats)
    dense = seconds(lambda: agent.engine.dense_model(0), repeats)
    search = seconds(lambda: agent._plan_values(rows_, steps), repeats)
    rows = [
        ["DPEFE: one table (compiled, column table)", _ms(plan), "1.00x"],
        ["DPEFE: a decision from the table (compiled)", _ms(read), ratio(read.median, plan.median)],
        ["SI-DPEFE: a decision (dense model + depth-2 search)", _ms(search), ratio(search.median, plan.median)],
        ["  of which the run's model as dense arrays", _ms(dense), ratio(dense.median, plan.median)],
    ]
    title = (
        f"the same inside the si-dpefe agent after {agent.total_steps[0]:,} steps of learning B from a flat prior "
        f"(paper preset, one run); belief on {np.count_nonzero(agent.qs[0])} states; ms"
    )
    return table(title, ["planning", "ms", "vs one table"], rows)
