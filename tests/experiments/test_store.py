import sqlite3

import pytest

from dpefe import ConfigError
from dpefe._src.experiments.results import EpisodeRow
from dpefe._src.experiments.store import STORE_NAME, ResultsStore


def _rows(n):
    return [EpisodeRow(e, 10 + e, 9.9 - e / 100, e % 2 == 0, 37, e) for e in range(n)]


def test_directory_gets_results_sqlite_with_the_documented_schema(tmp_path):
    store = ResultsStore(tmp_path / "out")
    assert store.path == tmp_path / "out" / STORE_NAME
    with sqlite3.connect(store.path) as db:
        columns = {r[1]: r[2] for r in db.execute("PRAGMA table_info(episodes)")}
    expected = {
        "experiment": "TEXT",
        "agent": "TEXT",
        "seed": "INTEGER",
        "episode": "INTEGER",
        "steps": "INTEGER",
        "score": "REAL",
        "reached_goal": "INTEGER",
    }
    assert expected.items() <= columns.items()


def test_a_run_is_written_and_read_back(tmp_path):
    store = ResultsStore(tmp_path)
    store.write_run("exp", "dpefe", 3, _rows(4), seconds=1.5)
    rows = store.episodes("exp", "dpefe")
    assert [r[3] for r in rows] == [0, 1, 2, 3]
    assert rows[1][:8] == ("exp", "dpefe", 3, 1, 11, pytest.approx(9.89), 0, 37)
    assert store.finished_seeds("exp", "dpefe") == {3}
    assert store.finished_seeds("exp", "q-learning") == set()


def test_a_failing_run_leaves_nothing_behind(tmp_path):
    store = ResultsStore(tmp_path)
    store.write_run("exp", "dpefe", 0, _rows(2), seconds=1.0)

    def broken():
        yield from _rows(3)
        raise RuntimeError("interrupted")

    with pytest.raises(RuntimeError):
        store.write_run("exp", "dpefe", 1, broken(), seconds=1.0)
    assert store.finished_seeds("exp", "dpefe") == {0}
    assert {r[2] for r in store.episodes("exp")} == {0}


def test_an_experiment_name_keeps_its_configuration(tmp_path):
    store = ResultsStore(tmp_path)
    store.register_experiment("exp", {"env": "maze-11x11", "episodes": 20})
    store.register_experiment("exp", {"episodes": 20, "env": "maze-11x11"})  # same config, any key order
    store.write_run("exp", "dpefe", 0, _rows(2), seconds=1.0)  # a finished run fixes the configuration
    with pytest.raises(ConfigError) as err:
        store.register_experiment("exp", {"env": "maze-11x11", "episodes": 30})
    assert err.value.field == "experiment" and "another configuration" in str(err.value)
    assert store.experiment_config("exp") == {"env": "maze-11x11", "episodes": 20}


def test_an_agent_keeps_its_configuration_within_an_experiment(tmp_path):
    store = ResultsStore(tmp_path)
    store.register_agent("exp", "dpefe", {"preset": "paper", "options": {}})
    store.register_agent("exp", "random", {"preset": "reference", "options": {}})
    store.write_run("exp", "dpefe", 0, _rows(2), seconds=1.0)
    with pytest.raises(ConfigError) as err:
        store.register_agent("exp", "dpefe", {"preset": "paper", "options": {"horizon": 10}})
    assert err.value.field == "agent"


def test_a_file_that_is_not_a_database_is_refused_in_one_line(tmp_path):
    bad = tmp_path / STORE_NAME
    bad.write_text("not sqlite at all " * 100)
    with pytest.raises(ConfigError) as err:
        ResultsStore(tmp_path)
    assert err.value.field == "out" and "\n" not in str(err.value)
    assert bad.read_text().startswith("not sqlite")  # nothing overwritten
