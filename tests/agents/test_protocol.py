"""The batched protocol (reset / act / observe / end_episode with ``rows``) for every agent of ``AGENTS``.

Every agent is built with :func:`dpefe.experiments.agents.build_agent` on the paper's 11x11 maze, deterministic
and stochastic, and, where the agent has one, with the ``reference`` preset too.
"""

from __future__ import annotations

import numpy as np
import pytest

from dpefe import AGENTS, ConfigError, DPEFEAgent, GridWorldVectorEnv, RunSeeds, paper_task
from dpefe._src.experiments.agents import build_agent
from dpefe._src.experiments.runner import run_seeds

from .conftest import Recorder, assert_rows_equal, learner, row_state

#: Short episodes keep the protocol tests fast; the rules are the paper's.
MAX_STEPS = 40
TASKS = {
    "deterministic": paper_task("maze-11x11", max_steps=MAX_STEPS),
    "stochastic": paper_task("maze-11x11", stochastic=True, max_steps=MAX_STEPS),
}
#: Sophisticated inference's tree over noisy observations grows fast; depth 2 keeps it to a fraction of a second.
OPTIONS = {("si", "stochastic"): {"horizon": 2}}
NO_REFERENCE = ("caif", "si", "si-dpefe")

CASES = [
    pytest.param(name, variant, preset, id=f"{name}-{variant}-{preset}")
    for name in AGENTS
    for variant in TASKS
    for preset in ("paper", "reference")
    if not (preset == "reference" and name in NO_REFERENCE)
]


def make(name, variant, preset, seeds):
    return build_agent(name, TASKS[variant], seeds, preset=preset, **OPTIONS.get((name, variant), {}))


def run(name, variant, preset, seeds, episodes=3):
    """``run_seeds`` with a recorder around each batch's agent: the results and the recorders."""
    recorders: list[Recorder] = []

    def make_agent(agent_seeds):
        recorders.append(Recorder(make(name, variant, preset, agent_seeds)))
        return recorders[-1]

    results = run_seeds(lambda n: GridWorldVectorEnv(TASKS[variant], n), make_agent, seeds, episodes=episodes)
    return results, recorders


def test_agents_registry_names_every_class():
    assert list(AGENTS) == ["dpefe", "aif-t1", "caif", "si", "si-dpefe", "q-learning", "dyna-q", "random"]
    for name, cls in AGENTS.items():
        assert cls.name == name and cls.summary


@pytest.mark.parametrize(("name", "variant", "preset"), CASES)
def test_act_returns_in_range_ints_for_a_row_subset(name, variant, preset):
    task = TASKS[variant]
    agent = make(name, variant, preset, [10, 11, 12])
    env = GridWorldVectorEnv(task, 3)
    obs, _ = env.reset(seed=[0, 1, 2])
    agent.reset(obs)
    for rows in (np.array([0, 2]), np.array([1]), np.array([True, False, True]), np.array([], dtype=int), None):
        actions = agent.act(rows)
        k = 3 if rows is None else int(np.count_nonzero(rows)) if rows.dtype == bool else rows.size
        assert actions.shape == (k,)
        assert np.issubdtype(actions.dtype, np.integer)
        assert np.all((actions >= 0) & (actions < task.num_actions))


@pytest.mark.parametrize(("name", "variant", "preset"), CASES)
def test_same_seed_same_rollout(name, variant, preset):
    (res_a, rec_a), (res_b, rec_b) = run(name, variant, preset, [5, 6]), run(name, variant, preset, [5, 6])
    assert [r.episodes for r in res_a] == [r.episodes for r in res_b]
    assert rec_a[0].actions == rec_b[0].actions
    assert rec_a[0].observations == rec_b[0].observations
    # Different seeds act differently (so the comparison above can fail).
    assert rec_a[0].actions[0] != rec_a[0].actions[1]


@pytest.mark.parametrize(("name", "variant", "preset"), CASES)
def test_run_is_the_same_alone_and_in_a_batch(name, variant, preset):
    alone, rec_alone = run(name, variant, preset, [3])
    batch, rec_batch = run(name, variant, preset, [1, 2, 3, 4])
    assert alone[0].seed == batch[2].seed == 3
    assert alone[0].episodes == batch[2].episodes
    assert rec_alone[0].actions[0] == rec_batch[0].actions[2]
    assert rec_alone[0].observations[0] == rec_batch[0].observations[2]
    # The agent's whole per-row state (counts, tables, beliefs, random streams) ends the same.
    a, b = row_state(rec_alone[0].inner), row_state(rec_batch[0].inner)
    assert a.keys() == b.keys()
    for key in a:
        if key == "random.generators":
            assert a[key][0] == b[key][2]
        else:
            np.testing.assert_array_equal(a[key][0], b[key][2], err_msg=key)
    assert rec_batch[0].actions[2] != rec_batch[0].actions[1]


@pytest.mark.parametrize(("name", "variant", "preset"), CASES)
@pytest.mark.parametrize("named", [[1], [0, 2]], ids=["row1", "rows02"])
def test_rows_not_named_are_untouched(name, variant, preset, named):
    check_rows_untouched(make(name, variant, preset, [20, 21, 22]), TASKS[variant], named)


@pytest.mark.parametrize(
    ("prior", "options"),
    [
        ({}, {"refresh": "episode", "replan": "model-change"}),
        ({"a": 1.0}, {"replan": "episode", "beyond_horizon": "random", "horizon": 3}),
        ({"d": 1.0}, {"learning_rate": 0.5}),
        ({}, {"refresh": "episode", "engine": "dense"}),
    ],
    ids=["refresh-episode", "learned-A", "learned-D", "dense-engine"],
)
@pytest.mark.parametrize("named", [[1], [0, 2]], ids=["row1", "rows02"])
def test_rows_not_named_are_untouched_with_learned_A_D_and_episode_refresh(prior, options, named):
    task = TASKS["stochastic"]
    model = learner(task.num_states, task.num_actions, A=None if prior else task.likelihood(), **prior)
    seeds = [RunSeeds(s).agent for s in (20, 21, 22)]
    check_rows_untouched(DPEFEAgent(model, seeds=seeds, **{"horizon": 10, **options}), task, named)


def check_rows_untouched(agent, task, named):
    env = GridWorldVectorEnv(task, 3)
    obs, _ = env.reset(seed=[0, 1, 2])
    agent.reset(obs)
    # A few ordinary steps of every row, so that counts, tables and beliefs are not at their initial values.
    for _ in range(3):
        actions = agent.act()
        obs, rewards, term, trunc, _ = env.step(actions)
        agent.observe(actions, obs, rewards, term, trunc)
    others = [r for r in range(3) if r not in named]
    rows = np.array(named)
    before = row_state(agent)
    rng = np.random.default_rng(0)
    k = rows.size
    agent.reset(rng.integers(0, task.num_observations, k), rows)
    for step in range(4):
        actions = agent.act(rows)
        next_obs = rng.integers(0, task.num_observations, k)
        ended = np.full(k, step == 3)
        rewards = np.where(ended, task.goal_reward, task.step_penalty)
        agent.observe(actions, next_obs, rewards, ended, np.zeros(k, dtype=bool), rows)
    agent.end_episode(rows)
    # A boolean mask names rows too.
    mask = np.zeros(3, dtype=bool)
    mask[rows] = True
    agent.reset(rng.integers(0, task.num_observations, k), mask)
    agent.act(mask)
    after = row_state(agent)
    assert_rows_equal(before, after, others, changed_rows=named)


# ---------------------------------------------------------------------------- bad hyperparameters


BAD = [
    ("dpefe", {"alpha": -1.0}, "alpha"),
    ("aif-t1", {"alpha": -0.5}, "alpha"),
    ("caif", {"alpha": -2.0}, "alpha"),
    ("si", {"alpha": -2.0}, "alpha"),
    ("dpefe", {"horizon": 0}, "horizon"),
    ("caif", {"horizon": 0}, "horizon"),
    ("si", {"horizon": 0}, "horizon"),
    ("dpefe", {"horizon": 2.5}, "horizon"),
    ("dpefe", {"horizon": True}, "horizon"),
    ("q-learning", {"epsilon": 1.5}, "epsilon"),
    ("dyna-q", {"epsilon": 1.5}, "epsilon"),
    ("q-learning", {"epsilon": -0.1}, "epsilon"),
    ("q-learning", {"step_size": 2.0}, "step_size"),
    ("q-learning", {"tie_break": "last"}, "tie_break"),
    ("dyna-q", {"planning_steps": -1}, "planning_steps"),
    ("dyna-q", {"planning_steps": 1.5}, "planning_steps"),
    ("dpefe", {"replan": "sometimes"}, "replan"),
    ("dpefe", {"beyond_horizon": "stop"}, "beyond_horizon"),
    ("dpefe", {"refresh": "never"}, "refresh"),
    ("dpefe", {"gamma": -1.0}, "gamma"),
    ("dpefe", {"epsilon": 0.0}, "epsilon"),
    ("dpefe", {"learning_rate": -1.0}, "learning_rate"),
    ("dpefe", {"replan_tolerance": -1e-3}, "replan_tolerance"),
    ("aif-t1", {"e": -1.0}, "e"),
    ("aif-t1", {"preference_map": "exp"}, "preference_map"),
    ("aif-t1", {"initial_alpha_steps": -1}, "initial_alpha_steps"),
    ("si", {"action_threshold": 1.5}, "action_threshold"),
    ("random", {"horizon": 3}, "horizon"),
    ("q-learning", {"horizon": 3}, "horizon"),
    ("q-learning", {"no_such_option": 1}, "no_such_option"),
    ("dpefe", {"horizn": 3}, "horizn"),
]


@pytest.mark.parametrize(
    ("name", "options", "field"), BAD, ids=[f"{n}-{f}-{o[f] if f in o else 'x'}" for n, o, f in BAD]
)
def test_bad_hyperparameters_are_refused_naming_the_field(name, options, field):
    with pytest.raises(ConfigError) as info:
        build_agent(name, TASKS["deterministic"], [0], **options)
    assert info.value.field == field
    assert str(info.value).startswith(f"{field}: ")


@pytest.mark.parametrize(
    ("name", "options", "field"),
    [
        ("dpefe", {"alpha": -1.0}, "alpha"),
        ("dpefe", {"replan": "often"}, "replan"),
        ("q-learning", {"epsilon": 2}, "epsilon"),
    ],
)
def test_bad_hyperparameters_are_refused_with_the_reference_preset_too(name, options, field):
    with pytest.raises(ConfigError) as info:
        build_agent(name, TASKS["deterministic"], [0], preset="reference", **options)
    assert info.value.field == field


def test_unknown_replan_lists_the_choices():
    with pytest.raises(ConfigError, match="'receding', 'model-change', 'episode'"):
        build_agent("dpefe", TASKS["deterministic"], [0], replan="sometimes")


@pytest.mark.parametrize(
    ("name", "preset", "field"),
    [
        ("dqn", "paper", "agent"),
        ("dpefe", "best", "preset"),
        ("caif", "reference", "preset"),
        ("si", "reference", "preset"),
        ("si-dpefe", "reference", "preset"),
    ],
)
def test_build_agent_refuses_unknown_agent_or_preset(name, preset, field):
    with pytest.raises(ConfigError) as info:
        build_agent(name, TASKS["deterministic"], [0], preset=preset)
    assert info.value.field == field
    if field == "agent":
        assert "dpefe" in str(info.value)  # the known names are listed


def test_build_agent_holds_one_run_per_seed_with_the_task_sizes():
    for name in AGENTS:
        agent = build_agent(name, TASKS["stochastic"], [0, 1, 2])
        assert agent.num_runs == 3
        assert agent.num_obs == 50 and agent.num_actions == 4
    # The paper preset gives the planners the true likelihood of the stochastic task, A = I otherwise.
    dpefe = build_agent("dpefe", TASKS["stochastic"], [0])
    np.testing.assert_array_equal(dpefe.A, TASKS["stochastic"].likelihood())
    np.testing.assert_array_equal(build_agent("dpefe", TASKS["deterministic"], [0]).A, np.eye(50))
