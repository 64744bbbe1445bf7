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


def _delivered(episodes):
    """``(experiment, unit, seed, episode, ...)`` rows as the store's ``episodes()`` gives them."""
    return sorted(
        (e.experiment, e.unit, e.seed, e.row.episode, e.row.steps, e.row.score, int(e.row.reached_goal), e.row.goal,
         e.row.start, int(e.row.terminated), int(e.row.truncated))
        for e in episodes
    )  # fmt: skip


@pytest.mark.parametrize("backend", ["serial", "process"])
def test_callbacks_receive_every_stored_episode_once_and_in_order(tmp_path, backend):
    store, received = ResultsStore(tmp_path), []
    run_experiment(SMALL, store, backend=backend, workers=2, callbacks=[received.append])
    assert _delivered(received) == store.episodes()  # every episode once, as stored
    runs = {}
    for e in received:
        runs.setdefault((e.unit, e.seed), []).append(e.row.episode)
        assert e.agent == e.unit and e.experiment == "small"
    assert all(order == [0, 1, 2] for order in runs.values()) and len(runs) == 4 * 3


def test_serial_callbacks_receive_each_episode_before_its_run_is_stored(tmp_path):
    store, stored_then = ResultsStore(tmp_path), []
    run_experiment(SMALL, store, backend="serial", callbacks=[lambda e: stored_then.append(
        e.seed in store.finished_seeds(e.experiment, e.unit))])  # fmt: skip
    assert len(stored_then) == 36 and not any(stored_then)


def test_pool_callbacks_receive_episodes_while_their_batch_runs(tmp_path):
    store, first = ResultsStore(tmp_path), []
    exp = Experiment(name="long", agents=("random",), env="maze-21x21", seeds=2, episodes=300, batch_size=2)

    def note(episode) -> None:
        if not first:
            first.append((episode.row.episode, [r["status"] for r in store.runs("long")]))

    run_experiment(exp, store, backend="process", workers=2, callbacks=[note])
    assert first == [(0, ["running", "running"])]  # the first episode came while its batch ran


@pytest.mark.parametrize("backend", ["serial", "process"])
def test_a_callback_that_raises_stops_the_run_keeps_the_stored_rows_and_reaches_the_caller(tmp_path, backend):
    exp = Experiment(name="stop", agents=("random", "q-learning"), seeds=4, episodes=2, max_steps=50, batch_size=1)
    seen = []

    def full(episode) -> None:
        seen.append(episode)
        if len(seen) == 5:
            raise RuntimeError("the log is full")

    store = ResultsStore(tmp_path / "stopped")
    with pytest.raises(RuntimeError, match="the log is full"):
        run_experiment(exp, store, backend=backend, workers=2, callbacks=[full])
    runs = store.runs("stop")
    status = {(r["agent"], r["seed"]): (r["status"], r["error"]) for r in runs}
    assert {s for s, _ in status.values()} <= {"finished", "stopped"} and "stopped" in {s for s, _ in status.values()}
    assert all(e == "RuntimeError: the log is full" for s, e in status.values() if s == "stopped")
    finished = {k for k, (s, _) in status.items() if s == "finished"}
    assert {tuple(r[1:3]) for r in store.episodes("stop")} == finished  # only finished runs have rows
    assert all(len(store.episodes("stop", a)) == 2 * len([k for k in finished if k[0] == a]) for a in exp.agents)
    if backend == "serial":  # the units' batches in turn, two episodes each: the 5th is random seed 1's first
        assert finished == {("random", 0), ("q-learning", 0)}
    run_experiment(exp, store, backend=backend, workers=2)  # resumed: as if never stopped
    whole = ResultsStore(tmp_path / "whole")
    run_experiment(exp, whole, backend="serial")
    assert store.episodes() == whole.episodes()


def test_ray_callbacks_receive_every_stored_episode_once(tmp_path):
    pytest.importorskip("ray")
    store, received = ResultsStore(tmp_path), []
    run_experiment(SMALL, store, backend="ray", workers=2, callbacks=[received.append])
    assert _delivered(received) == store.episodes()


@pytest.mark.parametrize(
    ("options", "field"),
    [({"callbacks": print}, "callbacks"), ({"callbacks": [print, 3]}, "callbacks"), ({"progress": "yes"}, "progress")],
)
def test_bad_callbacks_or_progress_are_refused_before_anything_is_stored(tmp_path, options, field):
    from dpefe import ConfigError

    store = ResultsStore(tmp_path)
    with pytest.raises(ConfigError, match=f"^{field}: "):
        run_experiment(SMALL, store, backend="serial", **options)
    assert store.experiments() == []
