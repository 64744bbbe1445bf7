"""Faults of the results store and the command line: foreign, corrupted or read-only stores, validation before
anything is written, and two ``dpefe run`` on one folder (issue 9)."""

from __future__ import annotations

import os
import sqlite3
import subprocess
import sys

import pytest

from dpefe._src import cli
from dpefe._src.errors import ConfigError
from dpefe._src.experiments import store as store_module
from dpefe._src.experiments.store import STORE_NAME, ResultsStore

RUN = ["run", "--agent", "random", "--seeds", "2", "--episodes", "1", "--backend", "serial", "--quiet"]


def _dpefe(capsys, *argv: str) -> tuple[int, str]:
    status = cli.main([*argv])
    return status, capsys.readouterr().err.strip()


def _tables(path) -> list:
    db = sqlite3.connect(path)
    try:
        return sorted(db.execute("SELECT name, sql FROM sqlite_master").fetchall())
    finally:
        db.close()


@pytest.mark.parametrize("schema", ["CREATE TABLE runs (x)", "CREATE TABLE t (a); INSERT INTO t VALUES (1)"])
def test_another_programs_sqlite_file_is_refused_and_left_as_it_was(tmp_path, capsys, schema):
    path = tmp_path / STORE_NAME
    db = sqlite3.connect(path)
    db.executescript(schema)
    db.commit()
    db.close()
    before = _tables(path)
    status, err = _dpefe(capsys, *RUN, "--out", str(tmp_path))
    assert status == 2 and len(err.splitlines()) == 1 and err.startswith("dpefe: error: out: ")
    assert _tables(path) == before


@pytest.mark.parametrize("content", [b"SQLite format 3\x00" + b"\xff" * 4000, b"\x00" * 100, os.urandom(5000)])
def test_a_corrupted_store_is_refused_in_one_line(tmp_path, capsys, content):
    (tmp_path / STORE_NAME).write_bytes(content)
    status, err = _dpefe(capsys, *RUN, "--out", str(tmp_path))
    assert status == 2 and len(err.splitlines()) == 1 and "out: " in err
    assert (tmp_path / STORE_NAME).read_bytes() == content


def test_a_read_only_store_gives_one_line_and_keeps_its_results(tmp_path, capsys, monkeypatch):
    assert _dpefe(capsys, *RUN, "--seeds", "1", "--out", str(tmp_path))[0] == 0
    before = ResultsStore(tmp_path).episodes()
    connect = sqlite3.connect

    def read_only(path, **kwargs):  # what SQLite does on a read-only file, even for root
        return connect(f"file:{path}?mode=ro", uri=True, **kwargs) if str(path) != ":memory:" else connect(path)

    monkeypatch.setattr(store_module.sqlite3, "connect", read_only)
    status, err = _dpefe(capsys, *RUN, "--out", str(tmp_path))
    assert status == 2 and len(err.splitlines()) == 1 and "readonly" in err
    monkeypatch.undo()
    assert ResultsStore(tmp_path).episodes() == before


def test_a_store_whose_creation_fails_part_way_holds_no_part_of_its_schema(tmp_path, monkeypatch):
    def fail(db):  # the columns added since the tables' first form, after the tables are created
        raise sqlite3.OperationalError("disk I/O error")

    monkeypatch.setattr(store_module, "_missing_columns", fail)
    with pytest.raises(ConfigError, match="disk I/O error"):
        ResultsStore(tmp_path)
    assert _tables(tmp_path / STORE_NAME) == []  # all of the schema or none: a run killed there left the first form
    monkeypatch.undo()
    store = ResultsStore(tmp_path)
    db = sqlite3.connect(store.path)
    try:
        assert store.episodes() == [] and not store_module._schema_incomplete(db)
    finally:
        db.close()


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only directories")
def test_a_read_only_directory_gives_one_line(tmp_path, capsys):
    tmp_path.chmod(0o555)
    try:
        status, err = _dpefe(capsys, *RUN, "--out", str(tmp_path / "runs"))
    finally:
        tmp_path.chmod(0o755)
    assert status == 2 and len(err.splitlines()) == 1


@pytest.mark.parametrize(
    "bad",
    [
        ["--agent", "dpefe", "--set", "dpefe.alpha=-1"], ["--env", "model:missing.npz"],
        ["--agent", "dpefe", "--set", "dpefe.horizon=0"], ["--noise", "reference"], ["--seeds", str(10**12)],
    ],
)  # fmt: skip
def test_a_refused_command_writes_nothing(tmp_path, capsys, bad):
    status, err = _dpefe(capsys, *RUN, *bad, "--out", str(tmp_path / "out"))
    assert status == 2 and len(err.splitlines()) == 1
    assert not (tmp_path / "out").exists()


def test_an_experiment_registered_but_never_run_takes_corrected_settings(tmp_path, capsys):
    store = ResultsStore(tmp_path)  # as if killed after registering, before its first run finished
    store.register_experiment("exp", {"episodes": 20})
    store.register_agent("exp", "dpefe", {"options": {"horizon": 5}})
    store.mark_running("exp", "dpefe", [0], {})
    store.register_experiment("exp", {"episodes": 30})
    store.register_agent("exp", "dpefe", {"options": {"horizon": 9}})
    assert store.experiment_config("exp") == {"episodes": 30}


def _concurrent(tmp_path, rounds: int) -> None:
    out = tmp_path / "shared"
    argv = [sys.executable, "-m", "dpefe._src.cli", *RUN, "--seeds", "3", "--out", str(out)]
    for _ in range(rounds):
        procs = [subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True) for _ in "ab"]
        errs = [p.communicate(timeout=120)[1] for p in procs]
        assert [p.returncode for p in procs] == [0, 0], errs
    rows = ResultsStore(out).episodes()
    keys = [(r[0], r[1], r[2], r[3]) for r in rows]
    assert len(keys) == len(set(keys)) == 3  # three seeds, one episode each, none twice
    assert {r["status"] for r in ResultsStore(out).runs()} == {"finished"}


def test_two_runs_on_one_folder_do_not_corrupt_it(tmp_path):
    _concurrent(tmp_path, rounds=1)


@pytest.mark.faults
def test_many_pairs_of_runs_on_one_folder(tmp_path):
    _concurrent(tmp_path, rounds=int(os.environ.get("DPEFE_FAULT_ROUNDS", "3")))


def test_a_run_whose_episodes_were_deleted_is_run_again(tmp_path):
    import sqlite3

    from dpefe._src.experiments.config import Experiment
    from dpefe._src.experiments.orchestration import run_experiment
    from dpefe._src.experiments.store import ResultsStore

    experiment = Experiment(agents=("random",), seeds=3, episodes=4, max_steps=50)
    store = ResultsStore(tmp_path)
    run_experiment(experiment, store, backend="serial")
    whole = store.episodes()
    with sqlite3.connect(store.path) as db:
        db.execute("DELETE FROM episodes WHERE seed = 1 AND episode = 2")
    assert store.finished_seeds(experiment.label, "random") == {0, 2}
    outcome = run_experiment(experiment, store, backend="serial")
    assert [r.seed for r in outcome.made["random"]] == [1]
    assert store.episodes() == whole


def test_the_published_dense_prior_is_refused_before_it_is_allocated():
    from dpefe import DPEFEAgent, IntractableError

    with pytest.raises(IntractableError) as info:
        DPEFEAgent.reference(200_000, 4, seeds=[0, 1], goal=3, prior_seeds=[0, 1])
    assert info.value.field == "num_states" and "dense random prior" in str(info.value)


def _importing_numpy(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/maps") as f:
            return "_multiarray_umath" in f.read()
    except OSError:
        return False


@pytest.mark.parametrize("delay", [0.0, 0.1, 0.25, 0.5, 0.75, 1.0, 1.5])
def test_ctrl_c_at_any_moment_ends_in_one_line(tmp_path, delay):
    """A Ctrl-C sent to the command ``delay`` seconds after it began importing numpy (before that, Python itself
    is starting, and no code of the command runs yet) ends in one line with status 130, within 5 s.

    Not yet for a terminal's Ctrl-C to the whole process group: a pool worker hit while it imports ``dpefe``
    can still print its own traceback."""
    import signal
    import subprocess
    import sys
    import time

    script = "import sys, dpefe_cli; sys.exit(dpefe_cli.main())"
    argv = ["run", "--agent", "random", "--seeds", "4", "--episodes", "50", "--out", str(tmp_path), "--quiet"]
    # A run of about a minute, still running when the signal comes; SIGINT at its default, as a terminal starts
    # a command, even when these tests run in the background (which starts them with SIGINT ignored).
    process = subprocess.Popen(
        [sys.executable, "-c", script, *argv, "--env", "maze-31x31"],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )  # fmt: skip
    deadline = time.time() + 30
    while not _importing_numpy(process.pid) and process.poll() is None and time.time() < deadline:
        time.sleep(0.002)
    time.sleep(delay)
    assert process.poll() is None, "the command ended before the signal"
    sent = time.perf_counter()
    process.send_signal(signal.SIGINT)
    err = process.communicate(timeout=60)[1].strip().splitlines()
    assert process.returncode == 130 and len(err) == 1 and err[0].startswith("dpefe: interrupted"), err
    assert time.perf_counter() - sent < 5  # the workers were stopped, not waited for
