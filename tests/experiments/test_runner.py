import numpy as np
import pytest

from dpefe import ConfigError, Experiment, GridWorldVectorEnv, paper_task, run_experiment, summarise
from dpefe._src.experiments.agents import build_agent
from dpefe._src.experiments.runner import run_seeds
from dpefe._src.experiments.store import ResultsStore

TASK = paper_task("maze-11x11", max_steps=300)


def _run(agent, seeds, episodes=3, batch_size=None, task=TASK):
    return run_seeds(
        lambda n: GridWorldVectorEnv(task, n),
        lambda s: build_agent(agent, task, s),
        seeds,
        episodes=episodes,
        batch_size=batch_size,
    )


def test_every_run_gets_its_episodes_with_consistent_scores():
    results = _run("random", [0, 1, 2], episodes=4)
    assert [r.seed for r in results] == [0, 1, 2]
    for r in results:
        assert [e.episode for e in r.episodes] == [0, 1, 2, 3]
        for e in r.episodes:
            assert 1 <= e.steps <= TASK.max_steps
            assert e.start != TASK.goal and e.goal == TASK.goal
            penalties = (e.steps - 1 if e.reached_goal else e.steps) * TASK.step_penalty
            assert e.score == pytest.approx(penalties + (TASK.goal_reward if e.reached_goal else 0.0))
            assert e.reached_goal or e.steps == TASK.max_steps  # an episode ends at the goal or at the time-out


def test_a_run_is_the_same_whatever_its_batch_and_batch_size():
    alone = _run("q-learning", [5], episodes=5)[0]
    batched = _run("q-learning", [3, 4, 5, 6], episodes=5)[2]
    split = _run("q-learning", [4, 5, 6], episodes=5, batch_size=2)[1]
    assert alone.episodes == batched.episodes == split.episodes


def test_a_run_gets_its_share_of_the_batch_wall_time(monkeypatch):
    """Each stretch of wall time is split among the runs still running: runs done at t = 3 (one of three) and
    t = 5 (the other two) get 3/3 = 1 and 1 + 2/2 = 2 seconds, 5 in all."""
    from dpefe._src.experiments import runner

    clock = iter([0.0, 3.0, 5.0])
    monkeypatch.setattr(runner.time, "perf_counter", lambda: next(clock))
    tally = runner._Tally([10, 11, 12], {}, None, None)
    done = np.ones(3, dtype=bool)
    tally.end(np.array([1]), (done, done, ~done), episodes=1)
    tally.end(np.array([0, 2]), (done, done, ~done), episodes=1)
    assert {r.seed: r.seconds for r in tally.results()} == {10: 2.0, 11: 1.0, 12: 2.0}


def test_the_runs_of_a_batch_add_up_to_its_wall_time():
    import time

    from dpefe import run_batch

    seeds = [0, 1, 2, 3]
    for _ in range(2):  # the first compiles
        agent = build_agent("dpefe", TASK, seeds)
        begin = time.perf_counter()
        results = run_batch(GridWorldVectorEnv(TASK, 4), agent, seeds=seeds, env_seeds=seeds, episodes=3)
        wall = time.perf_counter() - begin
    assert 0 < min(r.seconds for r in results) and sum(r.seconds for r in results) <= wall


def test_different_seeds_give_different_runs():
    a, b = _run("random", [0, 1], episodes=3)
    assert [e.start for e in a.episodes] != [e.start for e in b.episodes] or a.episodes != b.episodes


def test_an_experiment_resumes_from_the_runs_in_the_store(tmp_path):
    store = ResultsStore(tmp_path)
    first = Experiment(agents=("random", "q-learning"), seeds=2, episodes=3)
    made = run_experiment(first, store).made
    assert {a: [r.seed for r in runs] for a, runs in made.items()} == {"random": [0, 1], "q-learning": [0, 1]}
    before = store.episodes(first.label)
    more = Experiment(agents=("random", "q-learning"), seeds=4, episodes=3)
    made = run_experiment(more, store).made
    assert {a: [r.seed for r in runs] for a, runs in made.items()} == {"random": [2, 3], "q-learning": [2, 3]}
    after = store.episodes(more.label)
    assert set(before) <= set(after) and len(after) == 2 * 4 * 3
    again = run_experiment(more, store)
    assert again.made == {} and again.already == {"random": 4, "q-learning": 4}


def test_summary_reads_means_over_seeds_from_the_store(tmp_path):
    store = ResultsStore(tmp_path)
    config = Experiment(agents=("random",), seeds=3, episodes=2)
    run_experiment(config, store)
    (summary,) = summarise(store, config.label)
    rows = store.episodes(config.label, "random")
    for e in range(2):
        steps = [r[4] for r in rows if r[3] == e]
        assert summary.mean_steps[e] == pytest.approx(np.mean(steps))
    assert summary.seeds == 3


def test_a_changed_configuration_under_the_same_name_is_refused_and_nothing_is_lost(tmp_path):
    store = ResultsStore(tmp_path)
    run_experiment(Experiment(agents=("random",), seeds=1, episodes=2), store)
    kept = store.episodes()
    with pytest.raises(ConfigError):
        run_experiment(Experiment(agents=("random",), seeds=1, episodes=3), store)
    with pytest.raises(ConfigError):
        run_experiment(Experiment(agents=("dpefe",), seeds=1, episodes=2, horizon=0), store)
    assert store.episodes() == kept


@pytest.mark.parametrize(
    "field, kwargs",
    [
        ("env", {"env": "maze-5x5"}),
        ("seeds", {"seeds": 0}),
        ("episodes", {"episodes": -1}),
        ("preset", {"preset": "fast"}),
        ("horizon", {"horizon": 0}),
        ("agents", {"agents": ()}),
        ("agents", {"agents": ("dpefe", "dpefe")}),
        ("noise", {"noise": "reference"}),
        ("goal_change", {"goal_change": "whispered"}),
        ("options.random", {"agents": ("dpefe",), "options": {"random": {}}}),
        ("sweep.dpefe", {"sweep": {"dpefe": [1]}}),
        ("sweep.dpefe.alpha", {"sweep": {"dpefe.alpha": []}}),
    ],
)
def test_bad_run_configuration_names_the_field(field, kwargs):
    with pytest.raises(ConfigError) as err:
        Experiment(**kwargs)
    assert err.value.field == field
