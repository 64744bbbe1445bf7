"""Experiments: the catalogue, TOML files, --set, sweeps, told and discovered goal changes, the runs table."""

import dataclasses

import numpy as np
import pytest

from dpefe import CATALOGUE, ConfigError, DPEFEAgent, Experiment, GridWorldVectorEnv, paper_experiments, paper_task
from dpefe._src.experiments.agents import build_agent, paper_prior
from dpefe._src.experiments.config import load_toml, parse_setting
from dpefe._src.experiments.orchestration import run_experiment
from dpefe._src.experiments.runner import run_batch
from dpefe._src.experiments.store import ResultsStore
from dpefe._src.seeds import RunSeeds
from dpefe._src.version import BEHAVIOUR, __version__


@pytest.mark.parametrize("preset", ["paper", "reference"])
def test_every_paper_experiment_has_the_papers_settings(preset):
    names = [n for n in CATALOGUE if n != "paper/complexity"]
    assert len(names) == 8
    for name in names:
        for exp in paper_experiments(name, preset):
            assert exp.seeds == 100 and exp.episodes == 50 and exp.preset == preset
            task = exp.task()
            assert task.step_penalty < 0 and task.max_steps in (10000, 20000, 40000)
            if exp.stochastic:
                assert str(exp.noise) == ("reference" if preset == "reference" else "paper")
            if "goal-change" in name:
                assert exp.goal_change_every == 10 and exp.told("dpefe") and not exp.told("q-learning")
            else:
                assert exp.goal_change_every is None
    assert paper_experiments("paper/complexity") == []
    (sweep_11, sweep_21) = paper_experiments("paper/e-sweep")
    assert [u.label for u in sweep_11.units()][:2] == ["aif-t1 e=100", "aif-t1 e=1000"]
    assert sweep_21.env == "maze-21x21"


def test_an_unknown_experiment_is_refused_with_the_known_ones():
    with pytest.raises(ConfigError) as err:
        paper_experiments("paper/det-12x12")
    assert err.value.field == "experiment" and "paper/det-11x11" in str(err.value)


def test_a_toml_file_gives_every_field(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text(
        'env = "maze-21x21"\nstochastic = true\nagents = ["dpefe", "aif-t1"]\nseeds = 7\nepisodes = 9\n'
        'goal_change_every = 3\ngoal_change = "told"\nstep_penalty = -0.002\nmax_steps = 500\n'
        '[options.dpefe]\nalpha = 16\nreplan = "receding"\n[sweep]\n"aif-t1.e" = [10.0, 20.0]\n'
    )
    (exp,) = load_toml(path)
    assert exp.label == "mine" and exp.seeds == 7 and exp.episodes == 9 and exp.env == "maze-21x21"
    assert exp.task().step_penalty == -0.002 and exp.task().max_steps == 500
    units = exp.units()
    assert [u.label for u in units] == ["dpefe", "aif-t1 e=10", "aif-t1 e=20"]
    assert units[0].options == {"alpha": 16, "replan": "receding"} and units[2].options == {"e": 20.0}


@pytest.mark.parametrize(
    "text, field",
    [
        ('agents = ["dpefe"]\nsed = 3\n', "sed"),
        ('agents = ["dpefe"]\nseeds = "3"\n', "seeds"),
        ('agents = ["dpefe"]\nseeds = 2.5\n', "seeds"),
        ("seeds = 3\n", "agents"),
        ('agents = ["dpefe"]\nstochastic = 1\n', "stochastic"),
        ('agents = ["dpefe"]\n[options.random]\nx = 1\n', "options.random"),
        ('agents = ["dpefe"]\n[sweep]\n"dpefe.alpha" = 3\n', "sweep.dpefe.alpha"),
        ('agents = ["dpefe"\n', "experiment"),
    ],
)
def test_bad_toml_is_refused_in_one_line_naming_the_field(tmp_path, text, field):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ConfigError) as err:
        load_toml(path)
    assert err.value.field == field and "\n" not in str(err.value)


def test_settings_set_fields_and_agent_options():
    exp = Experiment(agents=("dpefe", "q-learning"))
    changed = exp.with_settings(["dpefe.alpha=16", "episodes=3", "q-learning.epsilon=0.2", "dpefe.replan=receding"])
    assert changed.episodes == 3
    assert changed.options == {"dpefe": {"alpha": 16, "replan": "receding"}, "q-learning": {"epsilon": 0.2}}
    assert parse_setting("x=[1, 2]") == ("x", [1, 2]) and parse_setting("x=true") == ("x", True)


@pytest.mark.parametrize(
    "setting, field",
    [
        ("dpefe.alpah=16", "dpefe.alpah"),
        ("dpefe.alpha=fast", "dpefe.alpha"),
        ("dpefe.horizon=0", "dpefe.horizon"),
        ("random.x=1", "random.x"),
        ("episods=3", "episods"),
        ("episodes=0", "episodes"),
        ("episodes", "set"),
    ],
)
def test_bad_settings_are_refused_naming_the_field(tmp_path, setting, field):
    store = ResultsStore(tmp_path)
    with pytest.raises(ConfigError) as err:
        exp = Experiment(agents=("dpefe",), seeds=1, episodes=1).with_settings([setting])
        run_experiment(exp, store)
    assert err.value.field == field
    assert store.experiments() == []  # nothing registered


def test_a_sweep_runs_one_unit_per_point_and_stores_each(tmp_path):
    store = ResultsStore(tmp_path)
    exp = Experiment(
        agents=("aif-t1",), seeds=2, episodes=2, max_steps=200, sweep={"aif-t1.e": [10.0, 1000.0]}, name="sw"
    )
    run_experiment(exp, store)
    assert [a for a, _ in store.agents("sw")] == ["aif-t1 e=10", "aif-t1 e=1000"]
    assert {(r["agent"], r["config"]["options"]["e"]) for r in store.runs("sw")} == {
        ("aif-t1 e=10", 10.0),
        ("aif-t1 e=1000", 1000.0),
    }


def test_the_runs_table_records_config_version_status_and_timings(tmp_path):
    store = ResultsStore(tmp_path)
    exp = Experiment(agents=("q-learning",), seeds=2, episodes=3, max_steps=300, name="e")
    run_experiment(exp, store)
    runs = store.runs("e")
    assert [r["seed"] for r in runs] == [0, 1]
    for r in runs:
        assert r["status"] == "finished" and r["version"] == __version__ and r["episodes"] == 3
        expected = {"agent": "q-learning", "preset": "paper", "options": {}, "goal": "discovered"}
        assert r["config"] == {**expected, "behaviour": BEHAVIOUR}
        steps = sum(e[4] for e in store.episodes("e", "q-learning") if e[2] == r["seed"])
        assert r["steps"] == steps and r["seconds"] > 0 and r["started"] <= r["finished"]


def _goal_change_batch(told, agent="dpefe", episodes=4):
    task = paper_task("maze-11x11", goal_change_every=1, max_steps=3000)
    env = GridWorldVectorEnv(task, 2)
    agent = build_agent(agent, task, [0, 1], horizon=30)
    results = run_batch(
        env, agent, seeds=[0, 1], env_seeds=[RunSeeds(s).env_int for s in (0, 1)], episodes=episodes,
        tell_goals=told,
    )  # fmt: skip
    return task, env, agent, results


def test_a_told_agent_prefers_each_new_goal_from_the_episodes_start():
    task, env, agent, results = _goal_change_batch(True)
    goals = [[e.goal for e in r.episodes] for r in results]
    assert all(len(set(g)) > 1 for g in goals)  # the goal did move
    assert all(e.reached_goal for r in results for e in r.episodes[1:])
    np.testing.assert_array_equal(np.argmax(agent.log_C, axis=1), [r.episodes[-1].goal for r in results])
    assert not agent.learns_goal


def test_told_goal_swaps_a_peaked_preference_and_refuses_agents_without_one():
    task = paper_task("maze-11x11")
    agent = DPEFEAgent.reference(task.num_states, 4, seeds=[0, 1], goal=task.goal)
    before = agent.log_C[0].copy()
    agent.tell_goal(np.array([3, task.goal]))
    assert agent.log_C[0, 3] == before[task.goal] and agent.log_C[0, task.goal] == before[3]
    np.testing.assert_array_equal(agent.log_C[1], before)
    for name in ("aif-t1", "q-learning", "random"):
        with pytest.raises(ConfigError) as err:
            build_agent(name, task, [0]).tell_goal(np.array([3]))
        assert err.value.field == "goal_change"


def test_a_discovering_agent_forgets_a_goal_that_is_not_there_any_more():
    task = paper_task("maze-11x11")
    agent = DPEFEAgent(paper_prior(task), seeds=[0], horizon=10, goal_doubt=3)
    agent.reset(np.array([5]))
    agent.observe([0], [task.goal], [10.0], [True], [False])  # reached the goal: C learned one-hot
    assert np.argmax(agent.log_C[0]) == task.goal
    agent.reset(np.array([5]))
    for _ in range(3):  # the goal moved: its cell is seen, the episode goes on
        assert np.argmax(agent.log_C[0]) == task.goal and np.ptp(agent.log_C[0]) > 0
        agent.observe([0], [task.goal], [-1e-3], [False], [False])
    assert np.ptp(agent.log_C[0]) == 0.0  # uniform: no preference left
    agent.observe([0], [7], [10.0], [True], [False])  # the new goal
    assert np.argmax(agent.log_C[0]) == 7


def test_discovered_goal_changes_are_found_again_without_time_outs():
    task, env, agent, results = _goal_change_batch(False, episodes=6)
    assert all(e.reached_goal for r in results for e in r.episodes[2:])


def test_a_shrunk_paper_experiment_runs_and_resumes(tmp_path):
    store = ResultsStore(tmp_path)
    exp = dataclasses.replace(paper_experiments("paper/learned-c")[0], seeds=2, episodes=2)
    run_experiment(exp, store)
    prefs = store.preferences("paper/learned-c", "aif-t1")
    assert sorted(prefs) == [0, 1] and all(p.shape == (50,) and abs(p.sum() - 1) < 1e-9 for p in prefs.values())
    again = run_experiment(exp, store)
    assert again.made == {} and again.already == {"dpefe": 2, "aif-t1": 2}


def test_a_request_is_resolved_into_experiments_with_its_fields_and_settings_applied():
    from dpefe import ConfigError
    from dpefe._src.experiments.request import requested_experiments

    (one,) = requested_experiments(
        None,
        task={"env": "tmaze", "agents": ("dpefe", "random")},
        fields={"seeds": 3, "name": "cue"},
        settings=["episodes=4", "dpefe.alpha=16"],
    )
    assert (one.env, one.agents, one.seeds, one.name, one.episodes) == ("tmaze", ("dpefe", "random"), 3, "cue", 4)
    assert one.options["dpefe"]["alpha"] == 16
    named = requested_experiments("paper/stoch-21x21", task={}, fields={"seeds": 2})
    assert named and all(e.seeds == 2 for e in named)
    with pytest.raises(ConfigError, match="stochastic: is fixed by paper/stoch-21x21"):
        requested_experiments("paper/stoch-21x21", task={"stochastic": True}, fields={})
    with pytest.raises(ConfigError, match="experiment: 'paper/none' is neither"):
        requested_experiments("paper/none", task={}, fields={})


def test_an_agent_with_a_revision_stores_it_and_the_others_the_behaviour_alone(tmp_path):
    from dpefe._src.version import REVISIONS, behaviour

    store = ResultsStore(tmp_path)
    exp = Experiment(agents=("q-learning", "si"), seeds=1, episodes=1, max_steps=30, horizon=1, name="rev")
    run_experiment(exp, store)
    stored = {r["agent"]: r["config"]["behaviour"] for r in store.runs("rev")}
    assert stored == {"q-learning": BEHAVIOUR, "si": f"{BEHAVIOUR}.{REVISIONS['si']}"}
    assert behaviour("dpefe") == BEHAVIOUR
