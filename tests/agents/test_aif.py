"""AIF (T = 1): Z-learning of the preference C (the module's documented rule and the reference rule), the
initial action precision, and C that may not be given.

The documented rule (``dpefe.agents.aif``): after each transition ``o_t -> o_{t+1}``

    c(o_t) <- (1 - eta) c(o_t) + eta exp(r_t) c(o_{t+1}),    eta = e / (e + t)

with ``t`` the run's step count (never reset; it includes the step just taken, so the first transition of a run
has ``t = 1``), ``r_t`` the reward that came with ``o_t`` (0 for an episode's first observation), ``c`` starting
at 1, and on an episode's terminal step ``c(o_T) = exp(r_T)`` set first.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.special import xlogy

from dpefe import AIFT1Agent, ConfigError, paper_task
from dpefe._src.experiments.agents import build_agent
from dpefe._src.maths import softmax

from .conftest import learner, spy

E = 2.0  # a small e, so that eta changes visibly from step to step


def eta(t, e=E):
    return e / (e + t)


def feed(agent, episodes):
    """Drive one run through ``episodes``: each a start observation and (action, obs, reward, terminated) steps."""
    for start, steps in episodes:
        agent.reset(np.array([start]))
        for u, o, r, done in steps:
            agent.observe(np.array([u]), np.array([o]), np.array([r]), np.array([done]), np.array([False]))
        agent.end_episode()


# Two episodes on 3 observations; the goal is 2 (reward 1), every other step costs 0.5.
EPISODES = [
    (0, [(0, 1, -0.5, False), (0, 2, 1.0, True)]),
    (0, [(0, 1, -0.5, False), (1, 1, -0.5, False), (0, 2, 1.0, True)]),
]


def hand_desirability():
    c = [1.0, 1.0, 1.0]
    # Episode 1, t = 1: o 0 -> 1; r_0 = 0 (first observation).
    c[0] = (1 - eta(1)) * c[0] + eta(1) * math.exp(0.0) * c[1]
    # t = 2: o 1 -> 2, terminal with r = 1: c(2) = e^1 first; r_1 = -0.5 came with o = 1.
    c[2] = math.exp(1.0)
    c[1] = (1 - eta(2)) * c[1] + eta(2) * math.exp(-0.5) * c[2]
    # Episode 2 (the step count goes on), t = 3: o 0 -> 1, r_0 = 0 again at the episode's first observation.
    c[0] = (1 - eta(3)) * c[0] + eta(3) * math.exp(0.0) * c[1]
    # t = 4: o 1 -> 1 (stayed), r_1 = -0.5.
    c[1] = (1 - eta(4)) * c[1] + eta(4) * math.exp(-0.5) * c[1]
    # t = 5: o 1 -> 2, terminal: c(2) = e^1 again, then c(1) with r_1 = -0.5.
    c[2] = math.exp(1.0)
    c[1] = (1 - eta(5)) * c[1] + eta(5) * math.exp(-0.5) * c[2]
    return np.array(c)


@pytest.mark.parametrize("preference_map", ["softmax", "normalise"])
def test_z_learning_on_a_hand_worked_sequence(preference_map):
    agent = AIFT1Agent(learner(3, 2), seeds=[0], e=E, preference_map=preference_map)
    np.testing.assert_array_equal(agent.c[0], np.ones(3))
    np.testing.assert_allclose(agent.C[0], np.full(3, 1 / 3))
    feed(agent, EPISODES)
    c = hand_desirability()
    np.testing.assert_allclose(agent.c[0], c, rtol=1e-12)
    expected_C = softmax(c) if preference_map == "softmax" else c / c.sum()
    np.testing.assert_allclose(agent.C[0], expected_C, rtol=1e-12)
    assert agent.total_steps[0] == 5


def test_z_learning_after_the_first_step_only():
    # The smallest case, step by step: after one transition only c(o_0) moved.
    agent = AIFT1Agent(learner(3, 2), seeds=[0], e=E)
    agent.reset(np.array([1]))
    agent.observe([0], [2], [3.0], [True], [False])
    c = np.ones(3)
    c[2] = math.exp(3.0)
    c[1] = (1 - eta(1)) * 1.0 + eta(1) * math.exp(0.0) * c[2]
    np.testing.assert_allclose(agent.c[0], c, rtol=1e-12)


def test_z_learning_rows_are_independent():
    agent = AIFT1Agent(learner(3, 2), seeds=[0, 1], e=E)
    other = AIFT1Agent(learner(3, 2), seeds=[0], e=E)
    agent.reset(np.array([0, 2]))
    other.reset(np.array([0]))
    for u, o, r, done in EPISODES[0][1]:
        agent.observe([u], [o], [r], [done], [False], rows=np.array([0]))
        other.observe([u], [o], [r], [done], [False])
    np.testing.assert_allclose(agent.c[0], other.c[0], rtol=0)
    np.testing.assert_array_equal(agent.c[1], np.ones(3))  # row 1 never stepped


def hand_reference_desirability(e=E):
    c = np.full(3, 1 / 3)
    # Episode 1, t = 1: 0 -> 1, no goal: c(0) <- (1 - eta) c(0) + eta c(1) (r = 0); then + 1e-16 everywhere.
    c[0] = (1 - eta(1, e)) * c[0] + eta(1, e) * c[1]
    c += 1e-16
    # t = 2: 1 -> 2 reaches the goal (r = 1): c(goal) = exp(1), c(1) = eta exp(1); + 1e-16. The published
    # agent's exp(r), not the parameter e (which only sets eta).
    c[2] = np.e
    c[1] = eta(2, e) * np.e
    c += 1e-16
    # Episode 2, t = 3: 0 -> 1; t = 4: 1 -> 1; t = 5: 1 -> 2 at the goal.
    c[0] = (1 - eta(3, e)) * c[0] + eta(3, e) * c[1]
    c += 1e-16
    c[1] = (1 - eta(4, e)) * c[1] + eta(4, e) * c[1]
    c += 1e-16
    c[2] = np.e
    c[1] = eta(5, e) * np.e
    c += 1e-16
    return c


def test_reference_rule_on_a_hand_worked_sequence():
    agent = AIFT1Agent.reference(3, 2, seeds=[0], e=E)
    np.testing.assert_allclose(agent.c[0], np.full(3, 1 / 3))
    # The reference rule sees only whether the goal was reached (a positive reward), not its size.
    episodes = [(s, [(u, o, 10.0 if r > 0 else -1e-3, d) for u, o, r, d in steps]) for s, steps in EPISODES]
    feed(agent, episodes)
    c = hand_reference_desirability()
    np.testing.assert_allclose(agent.c[0], c, rtol=1e-12)
    np.testing.assert_allclose(agent.C[0], c / c.sum(), rtol=1e-12)


def test_reference_settings():
    agent = AIFT1Agent.reference(50, 4, seeds=[0])
    cfg = agent.config
    assert cfg.e == 12000.0 and cfg.alpha == 1.0
    assert cfg.initial_alpha == 1024.0 and cfg.initial_alpha_steps == 100
    assert cfg.preference_map.value == "normalise" and cfg.reference_rule and cfg.learning_rate == 1e10
    np.testing.assert_allclose(agent.b, 1 / 50 + 1e-16)
    built = build_agent("aif-t1", paper_task("maze-11x11"), [0], preset="reference")
    assert built.config.e == 12000.0 and built.config.reference_rule
    assert build_agent("aif-t1", paper_task("maze-31x31"), [0], preset="reference").config.e == 80000.0


def one_step_G(B, qs, C):
    """``G(u) = KL(B[:, :, u] @ qs || C)`` (A = I: no ambiguity), by hand."""
    qo = np.einsum("jiu,i->uj", B, qs)
    return np.sum(xlogy(qo, qo), axis=1) - qo @ np.log(C)


def test_initial_alpha_for_the_first_steps_of_each_episode_then_alpha():
    # 0 -u0-> 1 -u0-> 2 -u0-> 0 (a cycle) and u1 stays: the two actions lead to different observations.
    B = np.zeros((3, 3, 2))
    for s in range(3):
        B[(s + 1) % 3, s, 0] = 1.0
        B[s, s, 1] = 1.0
    agent = spy(AIFT1Agent)(learner(3, 2, B=B), seeds=[0], e=E, initial_alpha=8.0, initial_alpha_steps=2, alpha=0.5)
    feed(agent, [(1, [(0, 2, 1.5, True)])])  # learn a preference for 2
    assert agent.c[0, 2] > agent.c[0, 0]
    for _ in range(2):  # two episodes: the initial precision comes back in each
        agent.reset(np.array([0]))
        for t in range(4):
            C = agent.C[0].copy()  # C moves with every step; the agent acts on the current one
            agent.act()
            assert agent.t[0] == t
            G = one_step_G(B, agent.last_qs[0], C)
            alpha, other = (8.0, 0.5) if t < 2 else (0.5, 8.0)
            np.testing.assert_allclose(agent.last_p[0], softmax(-alpha * G), rtol=1e-9)
            assert not np.allclose(agent.last_p[0], softmax(-other * G), atol=1e-3)
            agent.observe([1], [0], [-0.1], [False], [False])
        agent.end_episode()


def test_C_cannot_be_given():
    with pytest.raises(ConfigError) as info:
        AIFT1Agent(learner(3, 2, C=np.full(3, 1 / 3)), seeds=[0])
    assert info.value.field == "C"
    with pytest.raises(ConfigError) as info:
        build_agent("aif-t1", paper_task("maze-11x11"), [0], C=np.full(50, 1 / 50))
    assert info.value.field == "C"  # not an option: the preference is part of the model


@pytest.mark.parametrize("engine", ["sparse", "dense"])
def test_a_timed_out_step_is_perceived_but_not_learned_without_learn_timeout(engine):
    """``learn_timeout=False`` (the reference preset): the step that times out an episode adds no count to ``B``,
    though ``c`` still learns from it; a step that terminates at the time-out is learned as any other."""
    agents = {flag: AIFT1Agent(learner(3, 2), seeds=[0, 1], e=E, engine=engine, learn_timeout=flag)
              for flag in (True, False)}  # fmt: skip
    for agent in agents.values():
        agent.reset(np.array([0, 0]))
        agent.observe([0, 0], [1, 1], [-0.5, -0.5], [False, False], [False, False])
        before = agent.b.copy()
        # run 0 times out on 1 -> 2; run 1 reaches the goal on the same step (terminated wins)
        agent.observe([1, 1], [2, 2], [-0.5, 1.0], [False, True], [True, True])
        agent.end_episode()
    learned, skipped = agents[True], agents[False]
    np.testing.assert_array_equal(skipped.b[0], before[0])  # the timed-out step: no count
    assert skipped.b[0].sum() == learned.b[0].sum() - 1.0
    np.testing.assert_array_equal(skipped.b[1], learned.b[1])  # the terminated one: learned
    np.testing.assert_array_equal(skipped.c, learned.c)  # c learns from both
    np.testing.assert_array_equal(skipped.total_steps, learned.total_steps)
