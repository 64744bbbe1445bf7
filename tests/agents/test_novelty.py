"""The novelty option of the learning agents: it is checked, it reaches their planners (each agent's action
distribution is that of the planning function with ``novelty`` on the model of its counts), and the sparse and dense
engines compute the same novelty step by step."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from dpefe import (
    AIFT1Agent,
    CAIFAgent,
    ConfigError,
    Dirichlet,
    DPEFEAgent,
    FullyObserved,
    GenerativeModel,
    SIAgent,
    caif_efe,
    dp_efe,
    one_step_efe,
    paper_task,
    si_efe,
)
from dpefe._src.agents.si_dpefe import SIDPEFEAgent
from dpefe._src.maths import log_stable, softmax
from dpefe._src.planning.classical import first_action_marginal, policy_posterior

from .conftest import learner, spy, step_loop
from .test_engines import compare, drive, pair, random_likelihood, random_world

LEARNERS = [DPEFEAgent, AIFT1Agent, CAIFAgent, SIAgent, SIDPEFEAgent]
NOISY = paper_task("maze-11x11", stochastic=True, max_steps=30)
S, U = NOISY.num_states, NOISY.num_actions
GOAL_C = np.eye(S)[NOISY.goal] * 0.9 + 0.1 / S


@pytest.mark.parametrize("cls", LEARNERS, ids=lambda c: c.name)
@pytest.mark.parametrize("bad", [-1.0, np.nan, True, "1"])
def test_a_bad_novelty_weight_is_refused(cls, bad):
    with pytest.raises(ConfigError) as info:
        cls(learner(S, U), seeds=[0], novelty=bad)
    assert info.value.field == "novelty"


@pytest.mark.parametrize("cls", LEARNERS, ids=lambda c: c.name)
def test_novelty_needs_something_learned(cls):
    C = None if cls is AIFT1Agent else GOAL_C
    known = GenerativeModel.create(FullyObserved(S), NOISY.transition_matrix(), C)
    with pytest.raises(ConfigError, match="learned A or B") as info:
        cls(known, seeds=[0], novelty=1.0)
    assert info.value.field == "novelty"
    assert cls(learner(S, U), seeds=[0], novelty=0.5).config.novelty == 0.5


def counts_model(agent, n):
    """Run ``n``'s model as the Dirichlet counts it learned (the means refreshed every step), with its ``log C``."""
    A = agent.prior.A if agent.a is None else Dirichlet.from_counts(agent.a[n], ndim=2)
    return GenerativeModel.create(A, Dirichlet.from_counts(agent.b[n], ndim=3), log_C=agent.log_preferences([n])[n])


def planner_of(cls, eta, **options):
    """The action distribution agent ``cls`` should sample from in run ``n``, computed by the planning functions."""

    def dpefe(agent, n):
        G = dp_efe(counts_model(agent, n), options["horizon"], novelty=eta)
        return softmax(agent.log_E - agent.config.alpha * (G[0] @ agent.qs[n]))

    def aif(agent, n):
        G = one_step_efe(counts_model(agent, n), agent.qs[n], novelty=eta)
        return softmax(agent.log_E - agent.config.alpha * G)

    def caif(agent, n):
        policies, G = caif_efe(counts_model(agent, n), agent.qs[n], options["horizon"], novelty=eta)
        marginal = first_action_marginal(policies, policy_posterior(G), U)
        return softmax(agent.log_E + agent.config.alpha * log_stable(marginal))

    def si(agent, n):
        G = si_efe(counts_model(agent, n), agent.qs[n], options["horizon"], novelty=eta)
        return softmax(agent.log_E - agent.config.alpha * G)

    return {DPEFEAgent: dpefe, AIFT1Agent: aif, CAIFAgent: caif, SIAgent: si}[cls]


CASES = [
    (DPEFEAgent, {"horizon": 6, "replan": "receding", "replan_tolerance": 0.0}),
    (AIFT1Agent, {}),
    (CAIFAgent, {"horizon": 2}),
    (SIAgent, {"horizon": 2}),
]


@pytest.mark.parametrize(("cls", "options"), CASES, ids=[c.name for c, _ in CASES])
@pytest.mark.parametrize("learn_A", [False, True], ids=["A-known", "A-learned"])
def test_each_agent_acts_on_its_planner_with_novelty(cls, options, learn_A):
    eta = 2.0
    A = NOISY.likelihood()
    model = learner(S, U, a=A * 5 if learn_A else None, A=None if learn_A else sp.csr_array(A), epsilon=1e-3)
    if cls is not AIFT1Agent:
        model = GenerativeModel.create(model.A, model.B, GOAL_C)
    agent = spy(cls)(model, seeds=[0, 1], novelty=eta, alpha=3.0, **options)
    planner = planner_of(cls, eta, **options)
    expected, observed = [], []
    step_loop(
        agent,
        NOISY,
        steps=12,
        before_act=lambda a: expected.append(np.stack([planner(a, n) for n in range(a.num_runs)])),
        after_act=lambda a, u: observed.append(a.last_p),
    )
    for e, o in zip(expected, observed, strict=True):
        np.testing.assert_allclose(o, e, rtol=1e-9, atol=1e-12)
    without = planner_of(cls, 0.0, **options)(agent, 0)
    assert np.abs(planner(agent, 0) - without).max() > 1e-3  # the novelty moved the action distribution


@pytest.mark.parametrize("cls", [DPEFEAgent, AIFT1Agent], ids=["dpefe", "aif-t1"])
@pytest.mark.parametrize("spread", [0.0, 0.3], ids=["fully-observed", "noisy-A"])
@pytest.mark.parametrize("refresh", ["step", "episode"])
def test_the_sparse_and_dense_engines_give_the_same_novelty(cls, spread, refresh):
    rng = np.random.default_rng(5)
    S_, U_ = 12, 3
    A = random_likelihood(rng, S_, spread)
    B_true = random_world(rng, S_, U_)
    A_model = FullyObserved(S_) if spread == 0 else sp.csr_array(A)
    C = None if cls is AIFT1Agent else np.eye(S_)[3] * 0.9 + 0.1 / S_
    model = GenerativeModel.create(A_model, Dirichlet.flat((S_, S_, U_), 1e-3), C)
    options = {"horizon": 6, "replan": "receding"} if cls is DPEFEAgent else {}
    agents = pair(cls, model, refresh=refresh, alpha=2.0, novelty=0.5, **options)
    drive(agents, B_true, A, 150, np.random.default_rng(6), goal=3, check=compare)
