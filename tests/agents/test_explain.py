"""``Agent.explain``: what the next act weighs. It changes no decision; its parts add up to the expected free energy
the agent acts on; at a horizon of one decision the rest of the plan is nothing; the tabular agents' distribution
is the epsilon-greedy one worked by hand."""

import numpy as np
import pytest

import dpefe
from dpefe import AGENTS, GridWorldVectorEnv, build_agent, paper_task
from dpefe._src.errors import ConfigError
from dpefe._src.maths import softmax
from dpefe._src.planning.one_step import one_step_efe

from .conftest import step_loop

TASK = paper_task("maze-11x11", stochastic=True)
SEEDS = [4, 9]


def _steps(agent, steps, before_act=None):
    """``steps`` steps of every run (:func:`step_loop`, episodes restarted as the runner does); the actions."""
    transitions = step_loop(agent, TASK, steps=steps, before_act=before_act)["transitions"]
    return np.array([[t[1] for t in row] for row in transitions])


def _explaining(agent):
    if hasattr(agent, "keep_plan_terms"):
        agent.keep_plan_terms = True
    return agent


@pytest.mark.parametrize("name", sorted(AGENTS))
def test_explaining_every_decision_changes_none(name):
    plain = _steps(build_agent(name, TASK, SEEDS), 60)
    decisions = []
    explained = _steps(_explaining(build_agent(name, TASK, SEEDS)), 60,
                       before_act=lambda agent: decisions.append(agent.explain()))  # fmt: skip
    assert np.array_equal(plain, explained)
    for d in decisions:
        assert d.probabilities.shape == (2, 4)
        assert np.allclose(d.probabilities.sum(axis=1), 1.0)


@pytest.mark.parametrize("name", ["dpefe", "aif-t1", "si", "caif", "si-dpefe"])
def test_the_terms_add_up_to_the_expected_free_energy_the_agent_acts_on(name):
    decisions = []
    agent = _explaining(build_agent(name, TASK, SEEDS, horizon=2) if name == "caif" else build_agent(name, TASK, SEEDS))
    _steps(agent, 40, before_act=lambda agent: decisions.append(agent.explain()))
    alpha = agent.config.alpha * (agent.config.gamma if name == "caif" else 1.0)
    for d in decisions:
        planned = d.horizon > 0
        total = d.risk + d.ambiguity - d.novelty + d.future
        assert np.allclose(total[planned], d.efe[planned], rtol=0, atol=1e-9)
        assert np.all(np.isfinite(d.risk[planned])) and np.all(d.ambiguity[planned] >= 0)
        # the distribution act draws from is the one of eq. 31 on these values (CAIF's: on the soft minimum)
        expected = softmax(agent.log_E - alpha * d.efe[planned], axis=-1)
        assert np.allclose(d.probabilities[planned], expected, atol=1e-9)


@pytest.mark.parametrize("name", ["dpefe", "si", "caif"])
def test_at_a_horizon_of_one_decision_the_expected_free_energy_is_the_first_step(name):
    decisions = []
    agent = _explaining(build_agent(name, TASK, SEEDS, horizon=1))
    _steps(agent, 30, before_act=lambda agent: decisions.append(agent.explain()))
    for d in decisions[1:]:
        assert np.all(d.horizon == 1)
        assert np.allclose(d.future, 0.0, atol=1e-9)


def test_aif_explains_the_one_step_efe_of_its_model():
    agent = build_agent("aif-t1", TASK, SEEDS)
    checked = []

    def check(agent):
        d = agent.explain()
        for n in range(2):
            A, B = agent.engine.dense_model(n)
            G = one_step_efe(A, B, log_C=agent.log_preferences(np.arange(2))[n], qs=np.asarray(agent.qs[n]))
            assert np.allclose(d.efe[n], G, atol=1e-9) and np.allclose(d.future[n], 0.0, atol=1e-9)
        checked.append(d)

    _steps(agent, 25, before_act=check)
    assert len(checked) == 25


def test_a_dpefe_plan_on_a_model_that_learns_is_explained_only_if_its_terms_were_kept():
    agent = build_agent("dpefe", TASK, SEEDS)
    _steps(agent, 3)
    with pytest.raises(ConfigError, match="keep_plan_terms"):
        agent.explain()
    maze = paper_task("maze-11x11")
    C = np.zeros(maze.num_states)
    C[maze.goal] = 1.0
    model = dpefe.GenerativeModel.create(dpefe.FullyObserved(maze.num_states), maze.transition_slices(), C)
    known = dpefe.DPEFEAgent(model, seeds=SEEDS)
    obs, _ = GridWorldVectorEnv(maze, 2).reset(seed=SEEDS)
    known.reset(obs)
    d = known.explain()  # a known model and a known goal: the plan's model is the current one
    assert np.allclose(d.risk + d.ambiguity - d.novelty + d.future, d.efe, atol=1e-9)


def test_a_spent_dpefe_plan_that_acts_at_random_has_no_expected_free_energy():
    agent = dpefe.DPEFEAgent.reference(TASK.num_states, 4, seeds=SEEDS, goal=TASK.goal, horizon=3)
    agent.keep_plan_terms = True
    decisions = []
    _steps(agent, 6, before_act=lambda agent: decisions.append(agent.explain()))
    late = decisions[4]
    assert np.all(late.horizon == 0) and np.all(np.isnan(late.efe))
    assert np.allclose(late.probabilities, 0.25)
    assert list(decisions[0].horizon) == [3, 3]


@pytest.mark.parametrize("tie_break, expected", [("random", [0.025, 0.475, 0.475, 0.025]),
                                                 ("first", [0.025, 0.925, 0.025, 0.025])])  # fmt: skip
def test_q_learnings_distribution_is_epsilon_greedy_worked_by_hand(tie_break, expected):
    agent = dpefe.QLearningAgent(3, 4, seeds=[0], epsilon=0.1, tie_break=tie_break)
    agent.reset(np.array([2]))
    agent.Q[0, 2] = [1.0, 3.0, 3.0, 0.0]
    d = agent.explain()
    assert d.probabilities[0] == pytest.approx(expected)
    assert list(d.values[0]) == [1.0, 3.0, 3.0, 0.0]
    assert d.efe is None and d.horizon is None


def test_a_random_agents_distribution_is_uniform_and_a_users_agent_does_not_say():
    assert np.allclose(dpefe.RandomAgent(3, 5, seeds=[0, 1]).explain().probabilities, 0.2)

    class Mine(dpefe.Agent):
        def reset(self, observations, rows=None): ...
        def act(self, rows=None):
            return np.zeros(self.rows(rows).size, dtype=int)  # noqa: E704

        def observe(self, actions, observations, rewards, terminated, truncated, rows=None): ...

    with pytest.raises(NotImplementedError, match="Mine"):
        Mine(2, 2, seeds=[0]).explain()
