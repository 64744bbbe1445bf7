"""The SI-DPEFE agent: it acts on si_dpefe_efe at its belief, is the DPEFE agent at depth 0 and the SI agent at
depth T, makes its DPEFE table as the DPEFE agent does (once per episode by default), and checks its options."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from dpefe import ConfigError, Dirichlet, DPEFEAgent, GenerativeModel, SIAgent, paper_task
from dpefe._src.agents import AGENTS
from dpefe._src.agents.si_dpefe import SIDPEFEAgent
from dpefe._src.experiments.agents import build_agent
from dpefe._src.maths import softmax
from dpefe._src.planning.si_dpefe import si_dpefe_efe

from .conftest import learner, spy, step_loop

NOISY = paper_task("maze-11x11", stochastic=True, max_steps=40)
S, U = NOISY.num_states, NOISY.num_actions
GOAL_C = np.eye(S)[NOISY.goal] * 0.9 + 0.1 / S


def model(**kw):
    """The paper's POMDP prior (true sparse A, flat B) with a known goal preference."""
    base = learner(S, U, A=sp.csr_array(NOISY.likelihood()), epsilon=1e-3, **kw)
    return GenerativeModel.create(base.A, base.B, GOAL_C)


def test_it_is_registered_with_its_command_line_name_and_defaults():
    assert AGENTS["si-dpefe"] is SIDPEFEAgent
    agent = build_agent("si-dpefe", NOISY, [0, 1])
    cfg = agent.config
    assert (cfg.horizon, cfg.depth, cfg.prune, cfg.replan) == (80, 2, True, "episode")
    assert type(agent.engine).__name__ == "SparseEngine"
    with pytest.raises(ConfigError) as info:
        build_agent("si-dpefe", NOISY, [0], preset="reference")
    assert info.value.field == "preset"


@pytest.mark.parametrize(
    ("options", "field"),
    [
        ({"depth": -1}, "depth"),
        ({"depth": 11, "horizon": 10}, "depth"),
        ({"depth": 1.5}, "depth"),
        ({"prune": "yes"}, "prune"),
        ({"action_threshold": 1.0}, "action_threshold"),
        ({"novelty": -1.0}, "novelty"),
        ({"horizon": 0}, "horizon"),
        ({"replan": "sometimes"}, "replan"),
        ({"depht": 2}, "depht"),
    ],
)
def test_bad_options_are_refused_naming_the_field(options, field):
    with pytest.raises(ConfigError) as info:
        SIDPEFEAgent(model(), seeds=[0], **options)
    assert info.value.field == field


@pytest.mark.parametrize("novelty", [0.0, 1.0])
def test_it_acts_on_the_search_with_dpefe_leaves(novelty):
    """Receding plans on a model that replans on any change: every decision is ``si_dpefe_efe(model, qs, T,
    depth=K)`` of the run's current model (its counts). Without pruning: which of two equally likely outcomes the
    pruning keeps depends on rounding, and the model of the counts rounds differently from the agent's table."""
    T, K, alpha = 12, 2, 3.0
    options = dict(replan="receding", replan_tolerance=0.0, prune=False, novelty=novelty)
    agent = spy(SIDPEFEAgent)(model(), seeds=[0, 1], horizon=T, depth=K, alpha=alpha, **options)

    def expected(a):
        out = []
        for n in range(a.num_runs):
            counts = GenerativeModel.create(a.prior.A, Dirichlet.from_counts(a.b[n], ndim=3), GOAL_C)
            G = si_dpefe_efe(counts, a.qs[n], T, depth=K, prune=False, novelty=novelty)
            out.append(softmax(a.log_E - alpha * G))
        return np.stack(out)

    want, got = [], []
    record = dict(before_act=lambda a: want.append(expected(a)), after_act=lambda a, u: got.append(a.last_p))
    step_loop(agent, NOISY, steps=15, **record)
    for w, g in zip(want, got, strict=True):
        np.testing.assert_allclose(g, w, rtol=1e-9, atol=1e-12)
    assert agent.qs.max(axis=1).min() < 0.99  # spread beliefs: the tree had observations to weigh


def run_pair(first, second, steps=60):
    """Step two agents (same seeds) on the same maze; their action distributions at every step."""
    out = []
    for agent in (first, second):
        dists = []
        step_loop(agent, NOISY, steps=steps, after_act=lambda a, u, dists=dists: dists.append(a.last_p))
        out.append(dists)
    return out


@pytest.mark.parametrize("replan", ["episode", "receding"])
def test_depth_zero_is_the_dpefe_agent(replan):
    options = dict(horizon=20, alpha=2.0, replan=replan)
    ours = spy(SIDPEFEAgent)(model(), seeds=[3, 4], depth=0, **options)
    theirs = spy(DPEFEAgent)(model(), seeds=[3, 4], **options)
    for a, b in zip(*run_pair(ours, theirs), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(ours.plans_computed, theirs.plans_computed)


def test_depth_T_with_receding_plans_is_the_si_agent():
    options = dict(horizon=2, alpha=2.0, engine="dense")
    ours = spy(SIDPEFEAgent)(model(), seeds=[5], depth=2, replan="receding", **options)
    theirs = spy(SIAgent)(model(), seeds=[5], **options)
    for a, b in zip(*run_pair(ours, theirs, steps=30), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-12)


def test_the_table_is_made_once_per_episode_by_default():
    agent = SIDPEFEAgent(model(), seeds=[0, 1], horizon=15)
    result = step_loop(agent, NOISY, steps=30)
    # One plan per episode started (a plan that runs out after 15 steps starts another).
    assert np.all(agent.plans_computed >= result["episodes"])
    assert np.all(agent.plans_computed <= result["episodes"] + 30 // 15)
