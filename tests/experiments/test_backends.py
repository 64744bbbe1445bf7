"""Backends give identical rows; a killed run resumes with nothing lost, partial or duplicated."""

import os
import signal
import sqlite3
import subprocess
import sys
import time

import pytest

from dpefe import Experiment
from dpefe._src.experiments.orchestration import run_experiment
from dpefe._src.experiments.store import ResultsStore

SMALL = Experiment(
    name="small",
    agents=("dpefe", "q-learning", "aif-t1", "random"),
    stochastic=True,
    goal_change_every=2,
    goal_change="told",
    seeds=3,
    episodes=3,
    max_steps=150,
    horizon=10,
)


def _rows(path):
    with sqlite3.connect(path) as db:
        return db.execute("SELECT * FROM episodes ORDER BY experiment, agent, seed, episode").fetchall()


@pytest.fixture(scope="module")
def serial_rows(tmp_path_factory):
    store = ResultsStore(tmp_path_factory.mktemp("serial"))
    run_experiment(SMALL, store, backend="serial")
    return _rows(store.path)


def test_the_process_pool_gives_the_serial_rows(tmp_path, serial_rows):
    store = ResultsStore(tmp_path)
    steps = []
    from dpefe._src.experiments.backends import Progress

    run_experiment(SMALL, store, backend="process", workers=2, progress=Progress(steps=steps.append))
    assert _rows(store.path) == serial_rows and len(serial_rows) == 4 * 3 * 3
    assert sum(steps) == sum(r[4] for r in serial_rows)  # every agent-step was reported back
    assert {r["status"] for r in store.runs()} == {"finished"}


def test_ray_on_a_local_instance_gives_the_serial_rows(tmp_path, serial_rows):
    pytest.importorskip("ray")
    store = ResultsStore(tmp_path)
    run_experiment(SMALL, store, backend="ray", workers=2)
    assert _rows(store.path) == serial_rows


def test_a_failing_batch_is_marked_failed_and_the_others_are_kept(tmp_path, monkeypatch):
    from dpefe._src.errors import ExperimentFailed
    from dpefe._src.experiments import backends

    real = backends.run_batch_of

    def flaky(batch, progress=None):
        if batch.unit.agent == "q-learning":
            raise MemoryError("no room for the Q table")
        return real(batch, progress)

    monkeypatch.setattr(backends, "run_batch_of", flaky)
    store = ResultsStore(tmp_path)
    exp = Experiment(name="f", agents=("random", "q-learning"), seeds=2, episodes=1, max_steps=50)
    with pytest.raises(ExperimentFailed, match="q-learning"):
        run_experiment(exp, store, backend="serial")
    status = {(r["agent"], r["seed"]): (r["status"], r["error"]) for r in store.runs("f")}
    assert status[("random", 0)] == ("finished", None)
    assert status[("q-learning", 1)] == ("failed", "MemoryError: no room for the Q table")
    assert store.finished_seeds("f", "q-learning") == set()


def _command(out):
    return [
        sys.executable, "-m", "dpefe", "run", "--agent", "random,q-learning", "--env", "maze-21x21",
        "--seeds", "12", "--episodes", "4", "--batch-size", "2", "--backend", "serial", "--out", str(out), "--quiet",
    ]  # fmt: skip


def _finished(path):
    try:
        with sqlite3.connect(path, timeout=10) as db:
            return db.execute("SELECT COUNT(*) FROM runs WHERE status = 'finished'").fetchone()[0]
    except sqlite3.OperationalError:
        return 0


def test_a_killed_run_resumes_with_nothing_lost_partial_or_duplicated(tmp_path):
    whole = tmp_path / "whole"
    subprocess.run(_command(whole), check=True, capture_output=True, timeout=600)
    expected = _rows(whole / "results.sqlite")
    killed = tmp_path / "killed"
    for _round in range(2):
        proc = subprocess.Popen(_command(killed), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        deadline = time.time() + 300
        before = _finished(killed / "results.sqlite")
        while _finished(killed / "results.sqlite") <= before and time.time() < deadline and proc.poll() is None:
            time.sleep(0.05)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        with sqlite3.connect(killed / "results.sqlite") as db:
            partial = db.execute(
                "SELECT agent, seed, COUNT(*) FROM episodes GROUP BY agent, seed HAVING COUNT(*) != 4"
            ).fetchall()
            orphans = db.execute(
                "SELECT COUNT(*) FROM episodes e WHERE NOT EXISTS (SELECT 1 FROM runs r WHERE r.agent = e.agent "
                "AND r.seed = e.seed AND r.status = 'finished')"
            ).fetchone()[0]
        assert partial == [] and orphans == 0
    subprocess.run(_command(killed), check=True, capture_output=True, timeout=600)
    assert _rows(killed / "results.sqlite") == expected  # complete, and no duplicates (the key is unique)


def test_the_schedule_starts_the_costliest_unit_and_then_takes_each_units_batches_in_turn():
    from dpefe._src.experiments.backends import Backend
    from dpefe._src.experiments.orchestration import plan_batches, schedule

    small = Experiment(env="maze-11x11", agents=("random",), seeds=40, episodes=2, name="small")
    large = Experiment(env="maze-31x31", agents=("dpefe", "q-learning"), seeds=40, episodes=2, name="large")
    batches = []
    for exp in (small, large):
        batches += plan_batches(exp, [(u, list(range(40))) for u in exp.units()], Backend.PROCESS, 2)
    order = [(b.experiment.label, b.unit.label, b.seeds[0]) for b in schedule(batches)]
    assert order == [
        ("large", "dpefe", 0), ("large", "q-learning", 0), ("small", "random", 0),
        ("large", "dpefe", 20), ("large", "q-learning", 20), ("small", "random", 20),
    ]  # fmt: skip
    assert sorted(map(id, schedule(batches))) == sorted(map(id, batches))  # every batch once
