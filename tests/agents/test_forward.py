"""The forward planners (CAIF, SI): their action distributions against the planning functions, CAIF's refusal of
an intractable horizon, and the equivalence of every scheme at T = 1 (the paper's section on learning C)."""

from __future__ import annotations

import numpy as np
import pytest

from dpefe import AIFT1Agent, CAIFAgent, DPEFEAgent, IntractableError, SIAgent, paper_task
from dpefe._src.experiments.agents import build_agent
from dpefe._src.maths import log_stable, softmax
from dpefe._src.planning.classical import caif_efe, first_action_marginal, policy_posterior
from dpefe._src.planning.sophisticated import si_efe

from .conftest import learner, spy, step_loop

NOISY = paper_task("maze-11x11", stochastic=True, max_steps=30)
MAZE = paper_task("maze-11x11", max_steps=30)
S, U = MAZE.num_states, MAZE.num_actions


def model_of(agent, n):
    """Run ``n``'s current ``A [O, S]`` and ``B [S, S, U]``."""
    A, B = agent.A, agent.B
    return (A if A.ndim == 2 else A[n]), (B if B.ndim == 3 else B[n])


def expect_before_act(expected, planner):
    """A ``before_act`` hook: the distribution each row should sample from, computed from its belief and model."""

    def hook(agent):
        expected.append(np.stack([planner(agent, n, *model_of(agent, n)) for n in range(agent.num_runs)]))

    return hook


def test_caif_acts_on_the_first_action_marginal_of_the_policy_posterior():
    T, gamma, alpha = 3, 0.5, 2.0

    def planner(agent, n, A, B):
        policies, G = caif_efe(A, B, agent.C[n], agent.qs[n], T)
        marginal = first_action_marginal(policies, policy_posterior(G, gamma=gamma), U)
        return softmax(agent.log_E + alpha * log_stable(marginal))

    expected: list[np.ndarray] = []
    observed: list[np.ndarray] = []
    agent = spy(CAIFAgent)(learner(S, U, A=NOISY.likelihood()), seeds=[0, 1], horizon=T, gamma=gamma, alpha=alpha)
    step_loop(
        agent,
        NOISY,
        steps=25,
        before_act=expect_before_act(expected, planner),
        after_act=lambda a, u: observed.append(a.last_p),
    )
    assert len(observed) == 25
    for e, o in zip(expected, observed, strict=True):
        np.testing.assert_allclose(o, e, rtol=1e-10, atol=1e-14)
    # Learned B per row and spread beliefs: the check covered non-trivial cases.
    assert agent.qs.max(axis=1).min() < 0.99
    assert max(float(np.ptp(o)) for o in observed) > 0.05


def test_si_acts_on_the_tree_search_efe():
    T, gamma, alpha = 2, 2.0, 3.0

    def planner(agent, n, A, B):
        G = si_efe(A, B, agent.C[n], agent.qs[n], T, gamma=gamma, prune=True)
        return softmax(agent.log_E - alpha * G)

    expected: list[np.ndarray] = []
    observed: list[np.ndarray] = []
    agent = spy(SIAgent)(learner(S, U, A=NOISY.likelihood()), seeds=[0, 1], horizon=T, gamma=gamma, alpha=alpha)
    step_loop(
        agent,
        NOISY,
        steps=25,
        before_act=expect_before_act(expected, planner),
        after_act=lambda a, u: observed.append(a.last_p),
    )
    for e, o in zip(expected, observed, strict=True):
        np.testing.assert_allclose(o, e, rtol=1e-10, atol=1e-14)
    assert max(float(np.ptp(o)) for o in observed) > 0.05


def test_the_paper_preset_builds_the_same_forward_agents():
    caif = build_agent("caif", NOISY, [0])
    si = build_agent("si", NOISY, [0])
    assert caif.config.horizon == 4 and si.config.horizon == 3
    np.testing.assert_array_equal(caif.A, NOISY.likelihood())
    cfg = si.config
    assert cfg.prune and cfg.action_threshold == 1 / 16 and cfg.observation_threshold == 1 / 16


@pytest.mark.parametrize("horizon", [20, 30])
def test_caif_refuses_an_intractable_horizon_naming_the_policy_count(horizon):
    with pytest.raises(IntractableError) as info:
        CAIFAgent(learner(S, U), seeds=[0], horizon=horizon)
    assert info.value.field == "horizon"
    assert f"{U**horizon:,}" in str(info.value)
    # force=True builds it (acting would still be the user's problem).
    assert CAIFAgent(learner(S, U), seeds=[0], horizon=horizon, force=True).config.horizon == horizon


def test_caif_refuses_beyond_its_memory_limit():
    with pytest.raises(IntractableError, match=f"{4**6:,}"):
        build_agent("caif", MAZE, [0], horizon=6, memory_limit=1e5)
    agent = build_agent("caif", MAZE, [0], horizon=2, memory_limit=1e5)
    agent.reset(np.array([0]))
    assert agent.act().shape == (1,)


def test_all_schemes_agree_at_horizon_one_for_a_point_belief():
    """CAIF, SI, DPEFE and AIF (T = 1) at T = 1 with A = I, the true B, one C and one alpha (the paper's
    "algorithmically equivalent"); C is the one AIF learned on a walk to the goal. The normalising map keeps every
    entry of C well above the log floor, so AIF's exact ``log c`` and the others' ``log C`` agree up to a constant."""
    B, alpha = MAZE.transition_matrix(), 4.0
    aif = spy(AIFT1Agent)(learner(S, U, B=B), seeds=[0], e=5.0, alpha=alpha, preference_map="normalise")
    # Teach it with walks of two steps into the goal from every cell two moves away.
    goal = MAZE.goal
    for s1, u1 in zip(*np.nonzero(B[goal] > 0), strict=True):
        for s2, u2 in zip(*np.nonzero(B[s1] > 0), strict=True):
            if goal not in (s1, s2) and s1 != s2:
                aif.reset(np.array([s2]))
                aif.observe([u2], [s1], [-1e-3], [False], [False])
                aif.observe([u1], [goal], [10.0], [True], [False])
    C = aif.C[0].copy()
    assert C.max() > 2 * C.min()  # a preference was learned
    others = [
        spy(CAIFAgent)(learner(S, U, B=B, C=C), seeds=[0], horizon=1, alpha=alpha),
        spy(SIAgent)(learner(S, U, B=B, C=C), seeds=[0], horizon=1, alpha=alpha),
        spy(DPEFEAgent)(learner(S, U, B=B, C=C), seeds=[0], horizon=1, alpha=alpha),
    ]
    spread = 0.0
    for s in range(S):
        dists = []
        for agent in [aif, *others]:
            agent.reset(np.array([s]))
            assert agent.qs[0, s] > 1 - 1e-12  # a point belief
            agent.act()
            dists.append(agent.last_p[0])
        for d in dists[1:]:
            np.testing.assert_allclose(d, dists[0], rtol=1e-9, atol=1e-12)
        spread = max(spread, float(np.ptp(dists[0])))
    assert spread > 0.05  # the distributions are not all uniform
