"""The RL baselines: Q-learning's update and terminal handling, epsilon-greedy and tie breaking, Dyna-Q's model and
replays, and the random agent."""

from __future__ import annotations

import numpy as np
import pytest

from dpefe import DynaQAgent, GridWorldVectorEnv, QLearningAgent, RandomAgent, paper_task
from dpefe._src.experiments.agents import build_agent
from dpefe._src.experiments.runner import run_batch, run_seeds

MAZE = paper_task("maze-11x11", max_steps=300)


def step(agent, u, o_next, r, *, terminated=False, truncated=False, rows=None):
    agent.observe(np.array([u]), np.array([o_next]), np.array([r]), np.array([terminated]), np.array([truncated]), rows)


def sigma(p, n):
    return np.sqrt(p * (1 - p) / n)


# ---------------------------------------------------------------------------- Q-learning


def test_q_learning_update_on_a_hand_worked_transition():
    agent = QLearningAgent(3, 2, seeds=[0], step_size=0.5, discount=0.9)
    agent.Q[0] = [[1.0, 2.0], [0.5, -1.0], [3.0, 4.0]]
    agent.reset(np.array([1]))
    step(agent, 0, 2, -0.25)
    # Q[1, 0] += 0.5 * (-0.25 + 0.9 * max(3, 4) - 0.5)
    expected = np.array([[1.0, 2.0], [0.5 + 0.5 * (-0.25 + 0.9 * 4.0 - 0.5), -1.0], [3.0, 4.0]])
    np.testing.assert_allclose(agent.Q[0], expected, rtol=1e-15)
    # The agent now stands at 2: the next update is of Q[2, u].
    step(agent, 1, 0, 1.0)
    expected[2, 1] = 4.0 + 0.5 * (1.0 + 0.9 * 2.0 - 4.0)
    np.testing.assert_allclose(agent.Q[0], expected, rtol=1e-15)


@pytest.mark.parametrize(
    ("terminated", "truncated", "bootstraps"),
    [(True, False, False), (False, True, True), (True, True, False), (False, False, True)],
)
def test_terminal_steps_do_not_bootstrap_truncated_ones_do(terminated, truncated, bootstraps):
    agent = QLearningAgent(3, 2, seeds=[0], step_size=0.5, discount=0.9)
    agent.Q[0, 2] = [6.0, 2.0]
    agent.reset(np.array([0]))
    step(agent, 1, 2, 1.0, terminated=terminated, truncated=truncated)
    target = 1.0 + (0.9 * 6.0 if bootstraps else 0.0)
    assert agent.Q[0, 0, 1] == pytest.approx(0.5 * target, rel=1e-15)


def test_reference_preset_bootstraps_through_terminal_steps():
    agent = build_agent("q-learning", MAZE, [0], preset="reference")
    cfg = agent.config
    assert cfg.terminal_bootstrap and cfg.tie_break.value == "first"
    assert (cfg.epsilon, cfg.step_size, cfg.discount) == (0.1, 0.5, 1.0)
    agent.Q[0, 5] = [0.0, 3.0, 0.0, 0.0]
    agent.reset(np.array([4]))
    step(agent, 2, 5, 10.0, terminated=True)
    assert agent.Q[0, 4, 2] == pytest.approx(0.5 * (10.0 + 1.0 * 3.0))
    # The paper preset does not.
    agent = build_agent("q-learning", MAZE, [0])
    agent.Q[0, 5] = [0.0, 3.0, 0.0, 0.0]
    agent.reset(np.array([4]))
    step(agent, 2, 5, 10.0, terminated=True)
    assert agent.Q[0, 4, 2] == pytest.approx(0.5 * 10.0)


@pytest.mark.parametrize("epsilon", [0.1, 0.3, 1.0])
def test_epsilon_greedy_frequencies(epsilon):
    runs, acts, U = 4000, 5, 4
    agent = QLearningAgent(2, U, seeds=list(range(runs)), epsilon=epsilon)
    agent.Q[:, 1] = [0.0, 0.0, 1.0, 0.0]  # greedy action 2 at observation 1
    agent.reset(np.ones(runs, dtype=int))
    actions = np.concatenate([agent.act() for _ in range(acts)])
    n = actions.size
    freq = np.bincount(actions, minlength=U) / n
    p_greedy = 1 - epsilon + epsilon / U
    assert abs(freq[2] - p_greedy) < 5 * sigma(p_greedy, n) + 1e-12, freq
    for u in (0, 1, 3):
        assert abs(freq[u] - epsilon / U) < 5 * sigma(epsilon / U, n) + 1e-12, freq


def test_greedy_ties_broken_uniformly_or_to_the_first():
    runs, U = 2000, 4
    rand = QLearningAgent(1, U, seeds=list(range(runs)), epsilon=0.0, tie_break="random")
    first = QLearningAgent(1, U, seeds=list(range(runs)), epsilon=0.0, tie_break="first")
    for agent in (rand, first):
        agent.reset(np.zeros(runs, dtype=int))
    # All four tied.
    a = np.concatenate([rand.act() for _ in range(5)])
    freq = np.bincount(a, minlength=U) / a.size
    assert np.all(np.abs(freq - 0.25) < 5 * sigma(0.25, a.size)), freq
    assert np.all(first.act() == 0)
    # Two tied (1 and 3): only those, half each.
    for agent in (rand, first):
        agent.Q[:, 0] = [0.0, 2.0, -1.0, 2.0]
    a = np.concatenate([rand.act() for _ in range(5)])
    assert set(np.unique(a)) == {1, 3}
    assert abs(np.mean(a == 1) - 0.5) < 5 * sigma(0.5, a.size)
    assert np.all(first.act() == 1)


def test_epsilon_zero_is_greedy():
    agent = QLearningAgent(3, 4, seeds=list(range(50)), epsilon=0.0)
    agent.Q[:, 2] = [0.0, 0.0, 0.0, 5.0]
    agent.reset(np.full(50, 2))
    assert np.all(agent.act() == 3)


# ---------------------------------------------------------------------------- Dyna-Q


def test_dyna_q_model_holds_the_last_outcome_of_each_pair():
    agent = DynaQAgent(3, 2, seeds=[0], planning_steps=0)
    assert np.all(agent.model_next == -1)
    agent.reset(np.array([0]))
    step(agent, 1, 2, 0.5)
    assert (agent.model_next[0, 0, 1], agent.model_reward[0, 0, 1], agent.model_terminal[0, 0, 1]) == (2, 0.5, False)
    agent.reset(np.array([0]))
    step(agent, 1, 1, -2.0, terminated=True)  # the same pair again, another outcome: the model keeps the last
    assert (agent.model_next[0, 0, 1], agent.model_reward[0, 0, 1], agent.model_terminal[0, 0, 1]) == (1, -2.0, True)
    assert agent.num_tried[0] == 1
    step(agent, 0, 0, 0.0)  # from 1 (where the agent was left)
    assert agent.model_next[0, 1, 0] == 0 and agent.num_tried[0] == 2
    tried = {divmod(int(p), 2) for p in agent._tried[0, : agent.num_tried[0]]}
    assert tried == {(0, 1), (1, 0)}


def test_dyna_q_replays_only_pairs_it_tried():
    agent = DynaQAgent(MAZE.num_states, 4, seeds=[0, 1], planning_steps=10, initial_q=5.0)
    run_batch(GridWorldVectorEnv(MAZE, 2), agent, seeds=[0, 1], env_seeds=[40, 41], episodes=2)
    for n in range(2):
        tried = agent.model_next[n] >= 0
        assert 0 < tried.sum() < tried.size
        # Every pair never tried keeps its initial value: no replay touched it.
        assert np.all(agent.Q[n][~tried] == 5.0)
        assert np.any(agent.Q[n][tried] != 5.0)


def test_dyna_q_one_replay_of_the_only_pair_tried():
    agent = DynaQAgent(3, 2, seeds=[0], planning_steps=1, step_size=0.5, discount=0.9)
    agent.Q[0, 2] = [2.0, 0.0]
    agent.reset(np.array([0]))
    step(agent, 1, 2, 1.0)
    # Real step: Q[0, 1] = 0 + 0.5 * (1 + 0.9 * 2 - 0) = 1.4; the one replay can only be (0, 1) again:
    # Q[0, 1] = 1.4 + 0.5 * (1 + 0.9 * 2 - 1.4) = 2.1.
    assert agent.Q[0, 0, 1] == pytest.approx(2.1, rel=1e-15)
    np.testing.assert_array_equal(agent.Q[0, [0, 1, 2]], [[0.0, agent.Q[0, 0, 1]], [0.0, 0.0], [2.0, 0.0]])


def test_dyna_q_replay_of_a_terminal_outcome_does_not_bootstrap():
    agent = DynaQAgent(3, 2, seeds=[0], planning_steps=1, step_size=0.5, discount=0.9)
    agent.Q[0, 2] = [2.0, 0.0]
    agent.reset(np.array([0]))
    step(agent, 1, 2, 1.0, terminated=True)
    # 0.5 * 1 = 0.5, then 0.5 + 0.5 * (1 - 0.5) = 0.75.
    assert agent.Q[0, 0, 1] == pytest.approx(0.75, rel=1e-15)


def test_dyna_q_without_planning_steps_is_q_learning():
    made: dict[str, list] = {"q-learning": [], "dyna-q": []}

    def maker(name, **options):
        def make(seeds):
            made[name].append(build_agent(name, MAZE, seeds, **options))
            return made[name][-1]

        return make

    def env(n):
        return GridWorldVectorEnv(MAZE, n)

    q = run_seeds(env, maker("q-learning"), [0, 1, 2], episodes=4)
    d = run_seeds(env, maker("dyna-q", planning_steps=0), [0, 1, 2], episodes=4)
    assert [r.episodes for r in q] == [r.episodes for r in d]
    np.testing.assert_array_equal(made["q-learning"][0].Q, made["dyna-q"][0].Q)
    assert np.any(made["q-learning"][0].Q != 0)
    # With replays it differs.
    d10 = run_seeds(env, maker("dyna-q", planning_steps=10), [0, 1, 2], episodes=4)
    assert [r.episodes for r in d10] != [r.episodes for r in q]


# ---------------------------------------------------------------------------- random


def test_random_agent_is_uniform():
    runs, U = 2000, 4
    agent = RandomAgent(1, U, seeds=list(range(runs)))
    agent.reset(np.zeros(runs, dtype=int))
    a = np.concatenate([agent.act() for _ in range(5)])
    freq = np.bincount(a, minlength=U) / a.size
    assert np.all(np.abs(freq - 0.25) < 5 * sigma(0.25, a.size)), freq
    # Consecutive actions of one run are not correlated (pairs uniform over U * U).
    pairs = np.bincount(a[:runs] * U + a[runs : 2 * runs], minlength=U * U) / runs
    assert np.all(np.abs(pairs - 1 / 16) < 5 * sigma(1 / 16, runs)), pairs
