"""The DPEFE agent (Algorithm 1): perception, Dirichlet learning of B, refresh of the means, learning C on reaching
the goal, the re-planning policies and the reference preset."""

from __future__ import annotations

import numpy as np
import pytest

from dpefe import DPEFEAgent, GridWorldVectorEnv, RunSeeds, paper_task
from dpefe._src.agents.dpefe import random_transition_prior
from dpefe._src.experiments.agents import build_agent
from dpefe._src.experiments.runner import run_batch
from dpefe._src.maths import log_stable, softmax

from .conftest import Recorder, learner, spy, step_loop

MAZE = paper_task("maze-11x11", max_steps=200)
NOISY = paper_task("maze-11x11", stochastic=True, max_steps=200)
S, U = MAZE.num_states, MAZE.num_actions
EPS = 1e-8  # the agent's default Dirichlet epsilon


def onehot(i, n):
    v = np.zeros(n)
    v[i] = 1.0
    return v


def dense_preference(seed=0):
    """A known C with a different preference for every cell, so every decision index of a plan differs."""
    return softmax(np.random.default_rng(seed).normal(size=S))


# ---------------------------------------------------------------------------- perception


def test_beliefs_stay_distributions_in_the_noisy_maze():
    checked = []

    def check(agent, rows):
        qs = agent.qs[rows]
        assert np.all(np.isfinite(qs)) and np.all(qs >= 0)
        np.testing.assert_allclose(qs.sum(axis=1), 1.0, rtol=0, atol=1e-12)
        checked.append(rows.size)

    agent = Recorder(build_agent("dpefe", NOISY, [0, 1], horizon=20), check)
    run_batch(GridWorldVectorEnv(NOISY, 2), agent, seeds=[0, 1], env_seeds=[7, 8], episodes=2)
    assert sum(checked) >= 300
    # The noisy task's beliefs are not point masses: perception really combined prior and likelihood.
    assert agent.inner.qs.max(axis=1).min() < 0.999


def test_with_identity_likelihood_the_posterior_is_on_the_observed_state():
    def check(agent, rows):
        obs = np.array([rec.observations[n][-1] for n in rows])
        assert np.all(agent.qs[rows, obs] > 1 - 1e-6)

    rec = Recorder(build_agent("dpefe", MAZE, [0, 1], horizon=20), None)
    rec.after_observe = check
    run_batch(GridWorldVectorEnv(MAZE, 2), rec, seeds=[0, 1], env_seeds=[3, 4], episodes=2)
    # First beliefs of an episode too.
    agent = build_agent("dpefe", MAZE, [0])
    agent.reset(np.array([17]))
    assert agent.qs[0, 17] > 1 - 1e-6


def test_identity_likelihood_overrides_a_surprising_transition():
    # Learned B says 0 -u0-> 1 for sure (one count); observing 2 instead still puts the belief on 2.
    agent = DPEFEAgent(learner(3, 2), seeds=[0], horizon=2)
    agent.reset(np.array([0]))
    agent.observe([0], [1], [0.0], [False], [False])
    agent.reset(np.array([0]))
    agent.observe([0], [2], [0.0], [False], [False])
    assert agent.qs[0, 2] > 1 - 1e-6


# ---------------------------------------------------------------------------- learning B


def hand_counts(start, steps, lr, S=3, U=2):
    """Flat prior (epsilon) plus ``lr * outer(onehot(o_t), onehot(o_{t-1}))`` in the slice of the action taken."""
    b = np.full((S, S, U), EPS)
    prev = start
    for action, obs in steps:
        b[obs, prev, action] += lr
        prev = obs
    return b


STEPS = [(1, 1), (0, 1), (1, 2), (1, 2), (0, 0), (1, 1), (0, 1)]  # (action taken, next observation)


@pytest.mark.parametrize("lr", [1.0, 0.5])
def test_transition_counts_on_a_hand_made_sequence(lr):
    agent = DPEFEAgent(learner(3, 2), seeds=[0], horizon=2, learning_rate=lr)
    agent.reset(np.array([0]))
    for action, obs in STEPS:
        agent.observe(np.array([action]), np.array([obs]), np.array([-0.1]), np.array([False]), np.array([False]))
    expected = hand_counts(0, STEPS, lr)
    np.testing.assert_allclose(agent.b[0], expected, rtol=0, atol=1e-9)
    # The counts are in the slice of the action taken: 0 -u1-> 1 was seen twice, 0 -u0-> 1 never.
    assert agent.b[0, 1, 0, 1] == pytest.approx(2 * lr + EPS) and agent.b[0, 1, 0, 0] == pytest.approx(EPS)
    # Beliefs are point masses up to the log floor (1e-16), whose residues weigh ~1e-8 against epsilon-sized counts.
    np.testing.assert_allclose(agent.B[0], expected / expected.sum(axis=0, keepdims=True), rtol=0, atol=1e-7)


def test_counts_of_one_row_follow_its_own_actions_in_a_batch():
    agent = DPEFEAgent(learner(3, 2), seeds=[0, 1], horizon=2)
    agent.reset(np.array([0, 2]))
    other = [(0, 2), (0, 2), (1, 0)]
    for (u0, o0), (u1, o1) in zip(STEPS[:3], other, strict=True):
        agent.observe(np.array([u0, u1]), np.array([o0, o1]), np.zeros(2), np.zeros(2, bool), np.zeros(2, bool))
    np.testing.assert_allclose(agent.b[0], hand_counts(0, STEPS[:3], 1.0), rtol=0, atol=1e-9)
    np.testing.assert_allclose(agent.b[1], hand_counts(2, other, 1.0), rtol=0, atol=1e-9)


def test_refresh_step_updates_B_after_every_step():
    agent = DPEFEAgent(learner(3, 2), seeds=[0], horizon=2, refresh="step")
    agent.reset(np.array([0]))
    agent.observe([1], [2], [0.0], [False], [False])
    np.testing.assert_allclose(agent.B[0], agent.b[0] / agent.b[0].sum(axis=0), rtol=1e-12, atol=0)
    assert agent.B[0, 2, 0, 1] > 1 - 1e-6


def test_refresh_episode_keeps_B_until_the_episode_ends():
    agent = DPEFEAgent(learner(3, 2), seeds=[0], horizon=2, refresh="episode")
    agent.reset(np.array([0]))
    flat = agent.B.copy()
    np.testing.assert_allclose(flat, 1 / 3)
    agent.observe([1], [2], [0.0], [False], [False])
    agent.observe([0], [1], [0.0], [False], [False])
    np.testing.assert_array_equal(agent.B, flat)  # counts grew, the means did not move
    assert agent.b[0, 2, 0, 1] == pytest.approx(1 + EPS)
    agent.end_episode()
    np.testing.assert_allclose(agent.B[0], agent.b[0] / agent.b[0].sum(axis=0), rtol=1e-12, atol=0)
    assert agent.B[0, 2, 0, 1] > 1 - 1e-6 and agent.B[0, 1, 2, 0] > 1 - 1e-6


# ---------------------------------------------------------------------------- learning C


def test_C_becomes_one_hot_on_the_first_terminal_step_with_a_positive_reward():
    agent = DPEFEAgent(learner(3, 2), seeds=[0, 1], horizon=2)
    uniform = np.full(3, 1 / 3)
    agent.reset(np.array([0, 0]))
    # A positive reward on a non-terminal step, and a terminal step with a reward <= 0, teach nothing.
    agent.observe([0, 0], [1, 1], [5.0, 5.0], [False, False], [False, False])
    agent.observe([0, 0], [2, 2], [0.0, -1.0], [True, True], [False, False])
    np.testing.assert_allclose(agent.C, [uniform, uniform], rtol=1e-15)
    # Only the row that reached the goal learns it.
    agent.reset(np.array([0, 0]))
    version = agent.model_version.copy()
    agent.observe([1, 1], [2, 1], [10.0, -1e-3], [True, False], [False, False])
    np.testing.assert_allclose(agent.C, [onehot(2, 3), uniform], rtol=0, atol=1e-15)  # log C floored at 1e-16
    assert agent.model_version[0] > version[0]
    # Reaching the same goal again changes nothing (the model version stays).
    agent.reset(np.array([0, 0]))
    version = agent.model_version.copy()
    agent.observe([1, 1], [2, 1], [10.0, -1e-3], [True, False], [False, False])
    np.testing.assert_allclose(agent.C[0], onehot(2, 3), rtol=0, atol=1e-15)
    assert agent.model_version[0] == version[0]


def test_a_known_C_is_never_learned():
    C = np.array([0.2, 0.3, 0.5])
    agent = DPEFEAgent(learner(3, 2, C=C), seeds=[0], horizon=2)
    agent.reset(np.array([0]))
    log_C = agent.log_C.copy()
    agent.observe([1], [1], [10.0], [True], [False])
    np.testing.assert_array_equal(agent.log_C, log_C)
    np.testing.assert_allclose(agent.C[0], C, rtol=1e-15)


# ---------------------------------------------------------------------------- re-planning


@pytest.mark.parametrize("replan", ["receding", "model-change", "episode"])
def test_a_known_model_is_planned_once_for_the_whole_run(replan):
    agent = DPEFEAgent(
        learner(S, U, B=MAZE.transition_matrix(), C=onehot(MAZE.goal, S)), seeds=[0, 1], horizon=30, replan=replan
    )
    results = run_batch(GridWorldVectorEnv(MAZE, 2), agent, seeds=[0, 1], env_seeds=[1, 2], episodes=4)
    steps = sum(e.steps for r in results for e in r.episodes)
    assert steps > 20
    np.testing.assert_array_equal(agent.plans_computed, [1, 1])
    assert np.all(agent.model_version == 0)


@pytest.mark.parametrize("beyond", ["random", "replan"])
def test_episode_replan_follows_decision_t_of_the_plan_at_step_t(beyond):
    T, alpha = 5, 3.0
    cls = spy(DPEFEAgent)
    agent = cls(
        learner(S, U, B=MAZE.transition_matrix(), C=dense_preference()),
        seeds=[0, 1],
        horizon=T,
        alpha=alpha,
        replan="episode",
        beyond_horizon=beyond,
    )
    step_loop(agent, MAZE, steps=3 * T + 2, env_seed=5)
    G = agent.plan()  # the known model never changes: this is the table the agent followed
    assert agent.plans_computed.tolist() == [1, 1]
    used_other_index = 0
    for t, qs, p in agent.history:
        for i in range(2):
            k = int(t[i])
            if k >= T and beyond == "random":
                np.testing.assert_allclose(p[i], np.full(U, 1 / U), rtol=0, atol=1e-15)
                continue
            k = k % T
            expected = softmax(-alpha * qs[i] @ G[i, k].T)
            np.testing.assert_allclose(p[i], expected, rtol=1e-10, atol=1e-12)
            if k > 0 and not np.allclose(p[i], softmax(-alpha * qs[i] @ G[i, 0].T), atol=1e-3):
                used_other_index += 1
    assert used_other_index > 0  # the decision index matters, so the test can tell G[t] from G[0]
    assert any(int(t[0]) >= T for t, _, _ in agent.history)


def test_receding_always_reads_the_first_decision():
    T, alpha = 5, 3.0
    cls = spy(DPEFEAgent)
    agent = cls(
        learner(S, U, B=MAZE.transition_matrix(), C=dense_preference()),
        seeds=[0],
        horizon=T,
        alpha=alpha,
        replan="receding",
    )
    step_loop(agent, MAZE, steps=2 * T, env_seed=5)
    G = agent.plan()
    for _, qs, p in agent.history:
        np.testing.assert_allclose(p[0], softmax(-alpha * qs[0] @ G[0, 0].T), rtol=1e-10, atol=1e-12)
    assert agent.plans_computed.tolist() == [1]


def test_a_change_of_C_restarts_the_plan_under_model_change_but_not_under_episode():
    T, alpha = 6, 3.0
    new_C = dense_preference(seed=1)
    probs = {}
    for replan in ("model-change", "episode"):
        cls = spy(DPEFEAgent)
        agent = cls(
            learner(S, U, B=MAZE.transition_matrix(), C=dense_preference()),
            seeds=[0],
            horizon=T,
            alpha=alpha,
            replan=replan,
        )
        agent.reset(np.array([12]))
        for _ in range(2):
            u = agent.act()
            agent.observe(u, [12], [-1e-3], [False], [False])  # stays put: the same belief every step
        old_G = agent.plan().copy() if replan == "episode" else None
        agent.set_preferences(new_C)
        agent.act()
        probs[replan] = agent.last_p[0]
        qs = agent.last_qs[0]
        if replan == "model-change":
            G = agent.plan()  # recomputed on the new C; a new plan starts at decision 0
            np.testing.assert_allclose(probs[replan], softmax(-alpha * qs @ G[0, 0].T), rtol=1e-10)
            assert agent.plans_computed[0] == 2
        else:
            # The episode's plan goes on at decision 2 and is not refreshed within the episode.
            np.testing.assert_allclose(probs[replan], softmax(-alpha * qs @ old_G[0, 2].T), rtol=1e-10)
            assert agent.plans_computed[0] == 1
            agent.reset(np.array([12]))
            agent.act()
            assert agent.plans_computed[0] == 2
    assert not np.allclose(probs["model-change"], probs["episode"], atol=1e-3)


def test_beyond_horizon_random_is_uniform_after_T_steps():
    T, alpha = 4, 3.0
    cls = spy(DPEFEAgent)
    agent = cls(
        learner(S, U, B=MAZE.transition_matrix(), C=dense_preference()),
        seeds=[0],
        horizon=T,
        alpha=alpha,
        replan="episode",
        beyond_horizon="random",
    )
    agent.reset(np.array([12]))
    for _ in range(T + 6):
        u = agent.act()
        agent.observe(u, [12], [-1e-3], [False], [False])  # held in place: the same belief at every step
    G = agent.plan()
    assert [int(t[0]) for t, _, _ in agent.history] == list(range(T + 6))
    for t, qs, p in agent.history:
        if t[0] < T:
            np.testing.assert_allclose(p[0], softmax(-alpha * qs[0] @ G[0, t[0]].T), rtol=1e-10)
            assert not np.allclose(p[0], 1 / U, atol=1e-3)
        else:
            np.testing.assert_array_equal(p[0], np.full(U, 1 / U))
    # The next episode follows a plan again.
    agent.reset(np.array([12]))
    agent.act()
    assert not np.allclose(agent.last_p[0], 1 / U, atol=1e-3)


def test_plans_with_learned_B_are_bounded_by_first_visits_of_state_action_pairs():
    # A first visit of (s, u) moves the column B[:, s, u] from flat to (almost) one-hot: a model change. A later
    # visit moves it by about S * epsilon / n^2, far below the default tolerance 1e-3: no change, no new plan.
    # So the plans are: the first one, one after each first visit, and one after C is learned at the goal.
    agent = build_agent("dpefe", MAZE, [0, 1], horizon=40, refresh="step", replan="receding")
    out = step_loop(agent, MAZE, steps=400, env_seed=11)
    for n in range(2):
        pairs = len({(o, u) for o, u, *_ in out["transitions"][n]})
        episodes = int(out["episodes"][n])
        plans = int(agent.plans_computed[n])
        assert pairs <= plans <= pairs + 2 <= pairs + episodes + 1, (plans, pairs, episodes)
        assert plans < 400 / 2  # far fewer plans than steps
    # With tolerance 0 every step changes the model, so the receding agent plans at every step.
    agent0 = build_agent("dpefe", MAZE, [0, 1], horizon=40, refresh="step", replan="receding", replan_tolerance=0.0)
    step_loop(agent0, MAZE, steps=120, env_seed=11)
    np.testing.assert_array_equal(agent0.plans_computed, [120, 120])


# ---------------------------------------------------------------------------- the reference preset


def test_reference_settings():
    agent = DPEFEAgent.reference(S, U, seeds=[0, 1], goal=MAZE.goal)
    cfg = agent.config
    assert cfg.alpha == 1024.0 and cfg.horizon == 79 and cfg.gamma == 1.0
    assert cfg.replan.value == "episode" and cfg.beyond_horizon.value == "random"
    assert cfg.refresh.value == "step" and cfg.learning_rate == 1.0
    logits = np.zeros(S)
    logits[MAZE.goal] = 100.0
    np.testing.assert_allclose(agent.log_C, np.tile(log_stable(softmax(logits)), (2, 1)), rtol=1e-12, atol=0)
    assert not agent.learns_goal
    np.testing.assert_array_equal(agent.A, np.eye(S))
    # A random prior b: total count 1 in every column (s, u), not flat, and B is its mean.
    np.testing.assert_allclose(agent.b.sum(axis=1), 1.0, rtol=0, atol=1e-12)
    assert agent.b.std() > 0.005
    np.testing.assert_allclose(agent.B, agent.b, rtol=1e-12)
    # build_agent's reference preset is this agent, told the task's goal.
    built = build_agent("dpefe", MAZE, [0, 1], preset="reference")
    np.testing.assert_array_equal(built.b, agent.b)
    np.testing.assert_array_equal(built.C, agent.C)


def test_reference_priors_differ_between_seeds_but_not_between_batches():
    alone = DPEFEAgent.reference(S, U, seeds=[3], goal=MAZE.goal)
    batch = DPEFEAgent.reference(S, U, seeds=[1, 2, 3, 4], goal=MAZE.goal)
    np.testing.assert_array_equal(alone.b[0], batch.b[2])
    for i in range(4):
        for j in range(i):
            assert not np.allclose(batch.b[i], batch.b[j])
    # The same with the runner's seeds (the prior child of each run's seed).
    ss = [RunSeeds(s).prior for s in (1, 2, 3, 4)]
    np.testing.assert_array_equal(random_transition_prior(ss[2:3], S, U)[0], random_transition_prior(ss, S, U)[2])
    assert not np.allclose(random_transition_prior(ss[:1], S, U), random_transition_prior(ss[1:2], S, U))


def test_small_moves_of_the_model_add_up_to_a_change():
    # Column B[:, 0, 0] starts at [1/2, 1/2] (flat prior 1) and after n visits of 0 -> 0 is [(1+n)/(2+n), ...]:
    # the moves are 1/6, 1/12, 1/20, ... each below the tolerance 0.2, but the first two add up to 1/4 > 0.2.
    agent = DPEFEAgent(learner(2, 1, b=1.0, epsilon=1e-16, C=np.array([0.5, 0.5])), seeds=[0], replan_tolerance=0.2)
    agent.reset(np.array([0]))
    versions = []
    for _ in range(4):
        agent.observe(np.array([0]), np.array([0]), np.array([0.0]), np.array([False]), np.array([False]))
        versions.append(int(agent.model_version[0]))
    np.testing.assert_allclose(agent.B[0, :, 0, 0], [5 / 6, 1 / 6])
    assert versions == [0, 1, 1, 1]  # 1/6 + 1/12 > 0.2 at the second step; then 1/20 + 1/30 is not yet


@pytest.mark.parametrize("horizon", [0, -3, 2.5, True, 10**5 + 1])
def test_one_horizon_rule_for_the_experiment_the_agents_and_dp_efe(horizon):
    """The horizon is checked by one rule (a whole number ``1 <= T <= 10**5``) wherever it is given."""
    from dpefe import CAIFAgent, ConfigError, Experiment, dp_efe
    from dpefe._src.agents.dpefe import DPEFEConfig

    for make in (
        lambda: Experiment(agents=("dpefe",), horizon=horizon),
        lambda: DPEFEConfig(horizon=horizon),
        lambda: CAIFAgent.Config(horizon=horizon),
        lambda: dp_efe(np.eye(2), np.stack([np.eye(2)] * 2, axis=-1), np.full(2, 0.5), horizon),
    ):
        with pytest.raises(ConfigError, match="horizon"):
            make()


def test_a_dpefe_agent_whose_plans_cannot_fit_is_refused_with_the_bytes_as_dp_efe_is():
    from dpefe import IntractableError, dp_efe

    task = paper_task("maze-11x11")
    seeds = list(range(10**4))
    with pytest.raises(IntractableError, match=r"horizon: the plans G \[10000, 100000, 4, 50\] .* need"):
        build_agent("dpefe", task, seeds, horizon=10**5)
    B = np.stack([np.eye(50)] * 4, axis=-1)
    with pytest.raises(IntractableError, match=r"horizon: the plans G \[10000, 100000, 4, 50\] .* need"):
        dp_efe(np.eye(50), B, log_C=np.zeros((10**4, 50)), horizon=10**5)
