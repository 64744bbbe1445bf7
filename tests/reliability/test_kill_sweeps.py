"""A sweep killed with SIGKILL at random moments and resumed each time ends with the rows of an uninterrupted run,
on every backend; a killed command leaves no worker behind; SIGTERM stops a command as a Ctrl-C does; a Ray worker
killed mid-task is retried and its runs written once (issue 9).

The rounds behind the ``faults`` marker take ``DPEFE_FAULT_ROUNDS`` kills (3 by default, as CI runs them; the
issue's figure is 20) at moments drawn from ``DPEFE_FAULT_SEED`` (default 0).
"""

from __future__ import annotations

import contextlib
import os
import random
import signal
import sqlite3
import subprocess
import sys
import time

import pytest

from .conftest import trust

SWEEP = """
env = "maze-11x11"
stochastic = true
agents = ["q-learning", "aif-t1"]
seeds = 6
episodes = 4
max_steps = 400

[sweep]
"aif-t1.e" = [100.0, 1000.0]
"""


def _command(toml, out, backend: str) -> list[str]:
    return [
        sys.executable, "-m", "dpefe", "run", str(toml), "--batch-size", "2", "--backend", backend, "--workers", "2",
        "--out", str(out), "--quiet",
    ]  # fmt: skip


def _rows(path) -> list:
    with sqlite3.connect(path) as db:
        return db.execute("SELECT * FROM episodes ORDER BY experiment, agent, seed, episode").fetchall()


def _rows_if_any(path) -> list:
    """The rows of the store at ``path``, opened read-only (so that it is not created), or [] without one."""
    try:
        db = sqlite3.connect(f"file:{path}?mode=ro", uri=True, timeout=30)
    except sqlite3.OperationalError:
        return []
    try:
        return db.execute("SELECT * FROM episodes").fetchall()
    except sqlite3.OperationalError:  # its tables not made yet
        return []
    finally:
        db.close()


def _consistent(path, episodes: int = 4) -> None:
    """No run is partly written (each has ``episodes`` rows) and no episode belongs to a run that is not finished."""
    if not path.exists():
        return
    with sqlite3.connect(path, timeout=30) as db:
        if not db.execute("SELECT 1 FROM sqlite_master WHERE name = 'episodes'").fetchone():
            return
        partial = db.execute(
            "SELECT agent, seed, COUNT(*) FROM episodes GROUP BY experiment, agent, seed HAVING COUNT(*) != ?",
            (episodes,),
        ).fetchall()
        orphans = db.execute(
            "SELECT COUNT(*) FROM episodes e WHERE NOT EXISTS (SELECT 1 FROM runs r WHERE r.experiment = e.experiment "
            "AND r.agent = e.agent AND r.seed = e.seed AND r.status = 'finished')"
        ).fetchone()[0]
    assert partial == [] and orphans == 0, (partial, orphans)


def _descendants(pid: int) -> set[int]:
    """The processes whose parent chain leads to ``pid`` (from /proc)."""
    parents = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as f:
                    parents[int(entry)] = int(f.read().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
    found, frontier = set(), {pid}
    while frontier:
        frontier = {p for p, parent in parents.items() if parent in frontier} - found
        found |= frontier
    return found


def _running(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/status") as f:
            return "zombie" not in f.read().lower()
    except OSError:
        return False


def _wait_gone(pids: set[int], seconds: float) -> set[int]:
    deadline = time.time() + seconds
    while time.time() < deadline and any(_running(p) for p in pids):
        time.sleep(0.05)
    return {p for p in pids if _running(p)}


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    """The sweep's file, and its rows and duration uninterrupted on the serial backend."""
    root = tmp_path_factory.mktemp("sweep")
    toml = root / "sweep.toml"
    toml.write_text(SWEEP)
    start = time.perf_counter()
    subprocess.run(_command(toml, root / "whole", "serial"), check=True, capture_output=True, timeout=600)
    return toml, _rows(root / "whole" / "results.sqlite"), time.perf_counter() - start


def _kill_and_resume(tmp_path, sweep, backend: str, rounds: int, tally) -> None:
    toml, expected, window = sweep
    if backend == "ray":
        pytest.importorskip("ray")
    out = tmp_path / backend
    if backend != "serial":  # the uninterrupted duration on this backend sets the window of the kills
        start = time.perf_counter()
        subprocess.run(_command(toml, tmp_path / "timed", backend), check=True, capture_output=True, timeout=600)
        window = time.perf_counter() - start
        assert _rows(tmp_path / "timed" / "results.sqlite") == expected  # the same rows as the serial backend
        tally(f"rows compared, {backend} against serial", len(expected))
    moments = random.Random(int(os.environ.get("DPEFE_FAULT_SEED", "0")))
    for _round in range(rounds):
        proc = subprocess.Popen(_command(toml, out, backend), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        time.sleep(moments.uniform(0.0, window / 2))  # within the first half: most rounds leave work for the next
        family = _descendants(proc.pid)
        unfinished = proc.poll() is None and len(_rows_if_any(out / "results.sqlite")) < len(expected)
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        _consistent(out / "results.sqlite")
        if backend == "process":  # the workers notice their parent is gone and exit
            assert _wait_gone(family, 10) == set()
            tally("worker processes that exited with their SIGKILLed parent", len(family))
        tally(f"SIGKILLs injected, {backend}")
        tally(f"SIGKILLs that landed while runs were left to do, {backend}", int(unfinished))
    subprocess.run(_command(toml, out, backend), check=True, capture_output=True, timeout=600)
    assert _rows(out / "results.sqlite") == expected  # complete, identical, nothing twice (the key is unique)
    tally(f"rows compared after kills and a resume, {backend}", len(expected))


@pytest.mark.parametrize("backend", ["serial", "process"])
def test_a_sweep_killed_once_and_resumed_gives_the_uninterrupted_rows(tmp_path, sweep, backend, tally):
    _kill_and_resume(tmp_path, sweep, backend, rounds=1, tally=tally)


@pytest.mark.faults
@pytest.mark.parametrize("backend", ["serial", "process", "ray"])
def test_a_sweep_killed_at_random_moments_and_resumed_gives_the_uninterrupted_rows(tmp_path, sweep, backend, tally):
    _kill_and_resume(tmp_path, sweep, backend, rounds=int(os.environ.get("DPEFE_FAULT_ROUNDS", "3")), tally=tally)


def test_sigterm_stops_the_command_and_its_workers_in_one_line(tmp_path, sweep):
    toml, _, _ = sweep
    proc = subprocess.Popen(
        [*_command(toml, tmp_path, "process"), "--set", "episodes=40"],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    deadline = time.time() + 60
    while len(_descendants(proc.pid)) < 3 and time.time() < deadline:  # the pool's workers have started
        time.sleep(0.05)
    family = _descendants(proc.pid)
    sent = time.perf_counter()
    proc.send_signal(signal.SIGTERM)
    err = proc.communicate(timeout=60)[1].strip().splitlines()
    assert proc.returncode == 143 and len(err) == 1 and err[0].startswith("dpefe: terminated"), err
    assert time.perf_counter() - sent < 5  # the workers were stopped, not waited for
    assert _wait_gone(family, 10) == set()
    _consistent(tmp_path / "results.sqlite", episodes=40)


# -------------------------------------------------- SIGTERM and Ctrl-C on every backend, at every stage (issue 23)

#: What `dpefe` runs, started as from a terminal, with Python's own Ctrl-C handler: a test run started with SIGINT
#: ignored (a background job of a non-interactive shell) hands that on, and the command keeps an ignored signal
#: ignored, as `nohup` asks.
CONSOLE_SCRIPT = [
    sys.executable, "-c",
    "import signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); import dpefe_cli; "
    "sys.exit(dpefe_cli.main())",
]  # fmt: skip
STATUS = {signal.SIGTERM: (143, "terminated"), signal.SIGINT: (130, "interrupted")}


def _command_lines() -> dict[int, bytes]:
    """Each process's command line, from /proc."""
    lines = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            with contextlib.suppress(OSError):
                with open(f"/proc/{entry}/cmdline", "rb") as f:
                    lines[int(entry)] = f.read()
    return lines


def _ray_processes() -> set[int]:
    """Live processes of Ray (its workers, raylet, GCS and agents)."""
    return {
        pid
        for pid, line in _command_lines().items()
        if (line.startswith(b"ray::") or b"raylet" in line or b"gcs_server" in line) and _running(pid)
    }


def _stop(tmp_path, toml, backend: str, number: int, when) -> tuple[subprocess.CompletedProcess, set[int]]:
    """Start the sweep (40 episodes a run) in its own session, wait until ``when(pid)`` holds, send ``number`` to the
    command, and return its outcome and the processes of its own (Ray's among them) it left behind: its
    descendants when the signal was sent, still alive 15 s after it ended (other Ray processes on the machine, an
    orphan of an earlier SIGKILL trial say, are not its own)."""
    argv = [*CONSOLE_SCRIPT, *_command(toml, tmp_path, backend)[3:], "--set", "episodes=40"]
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, start_new_session=True)
    deadline = time.time() + 120
    while not when(proc.pid) and proc.poll() is None and time.time() < deadline:
        time.sleep(0.02)
    assert proc.poll() is None, "the command ended before the signal"
    family = _descendants(proc.pid)
    proc.send_signal(number)
    err = proc.communicate(timeout=120)[1]
    return subprocess.CompletedProcess(argv, proc.returncode, "", err), _wait_gone(family, 15)


def _runs_in_flight(out):
    def started(pid: int) -> bool:
        with contextlib.suppress(sqlite3.Error):
            db = sqlite3.connect(f"file:{out / 'results.sqlite'}?mode=ro", uri=True, timeout=1)
            try:
                return bool(db.execute("SELECT 1 FROM runs WHERE status = 'running' LIMIT 1").fetchone())
            finally:
                db.close()
        return False

    return started


@trust("signals", "cli")
@pytest.mark.parametrize("number", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
@pytest.mark.parametrize("backend", ["serial", "process", "ray"])
def test_a_signal_while_runs_are_in_flight_ends_in_one_line_and_marks_them_stopped(
    tmp_path, sweep, backend, number, tally
):
    if backend == "ray":
        pytest.importorskip("ray")
    toml, _, _ = sweep
    done, left = _stop(tmp_path, toml, backend, number, _runs_in_flight(tmp_path))
    status, word = STATUS[number]
    lines = done.stderr.strip().splitlines()
    assert done.returncode == status and len(lines) == 1 and lines[0].startswith(f"dpefe: {word};"), lines
    assert left == set(), f"processes of the command left running: {sorted(left)}"
    _consistent(tmp_path / "results.sqlite", episodes=40)
    with sqlite3.connect(tmp_path / "results.sqlite") as db:
        statuses = dict(db.execute("SELECT status, COUNT(*) FROM runs GROUP BY status").fetchall())
        reasons = {r for (r,) in db.execute("SELECT error FROM runs WHERE status = 'stopped'")}
    assert "running" not in statuses and statuses.get("stopped", 0) > 0 and reasons == {word}, statuses
    report = subprocess.run(
        [sys.executable, "-m", "dpefe", "report", str(tmp_path)], capture_output=True, text=True, timeout=300
    )
    assert report.returncode == 0, report.stderr
    assert f"stopped ({word})" in (tmp_path / "report.md").read_text()
    tally(f"{signal.Signals(number).name} while runs were in flight, {backend}: one line, runs marked stopped")


def _ray_starting(pid: int) -> bool:
    """The command's Ray instance is being started: its GCS server is up (``ray.init`` has more to do)."""
    return any(p in _ray_processes() for p in _descendants(pid))


@trust("signals", "cli")
@pytest.mark.parametrize("number", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_a_signal_while_ray_starts_ends_in_one_line_and_leaves_no_ray_process(tmp_path, sweep, number, tally):
    pytest.importorskip("ray")
    toml, _, _ = sweep
    done, left = _stop(tmp_path, toml, "ray", number, _ray_starting)
    status, word = STATUS[number]
    lines = done.stderr.strip().splitlines()
    assert done.returncode == status and len(lines) == 1 and lines[0].startswith(f"dpefe: {word}"), lines
    assert left == set(), f"processes of the command left running: {sorted(left)}"
    tally(f"{signal.Signals(number).name} while Ray was starting: one line, no Ray process left")


@trust("signals", "cli")
@pytest.mark.parametrize("number", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
@pytest.mark.parametrize("moment", [0.05, 0.2, 0.5])
def test_a_signal_in_the_first_moments_ends_in_one_line(tmp_path, sweep, number, moment, tally):
    """While the console script imports the package: held until the import ends, then one line."""
    toml, _, _ = sweep
    proc = subprocess.Popen(
        [*CONSOLE_SCRIPT, *_command(toml, tmp_path, "serial")[3:]],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    time.sleep(moment)
    proc.send_signal(number)
    lines = proc.communicate(timeout=120)[1].strip().splitlines()
    status, word = STATUS[number]
    if proc.returncode == -number:  # sent before the interpreter ran a line of the script: the default action
        pytest.skip("the signal arrived before Python started")
    assert proc.returncode == status and len(lines) == 1 and lines[0].startswith(f"dpefe: {word}"), lines
    tally(f"{signal.Signals(number).name} in the first {moment} s: one line")


def test_a_ray_worker_killed_mid_task_is_retried_and_its_runs_written_once(tmp_path, tally):
    pytest.importorskip("ray")
    from dpefe import Experiment
    from dpefe._src.experiments.orchestration import run_experiment
    from dpefe._src.experiments.store import ResultsStore

    experiment = Experiment(name="retry", agents=("random",), env="maze-21x21", seeds=2, episodes=300, batch_size=2)
    whole = ResultsStore(tmp_path / "serial")
    run_experiment(experiment, whole, backend="serial")
    killed = []

    def kill_a_worker(n: int) -> None:  # progress arrives while the task runs: kill its worker once
        if killed:
            return
        for pid in _ray_task_workers():
            os.kill(pid, signal.SIGKILL)
            killed.append(pid)

    from dpefe._src.experiments.backends import Progress

    store = ResultsStore(tmp_path / "ray")
    run_experiment(experiment, store, backend="ray", workers=1, progress=Progress(episodes=kill_a_worker))
    assert killed, "no Ray worker was found running the task"
    assert _rows(store.path) == _rows(whole.path)
    runs = store.runs("retry")
    assert len(runs) == 2 and {r["status"] for r in runs} == {"finished"}
    tally("Ray workers killed mid-task and retried", len(killed))


def _ray_task_workers() -> list[int]:
    """The pids of Ray worker processes executing a batch (their title names the task)."""
    return [pid for pid, title in _command_lines().items() if title.startswith(b"ray::_ray_work")]


@pytest.mark.parametrize("workers", [1, 3])
def test_the_rows_do_not_depend_on_the_number_of_processes(tmp_path, sweep, workers, tally):
    toml, expected, _ = sweep
    argv = _command(toml, tmp_path, "process")
    argv[argv.index("--workers") + 1] = str(workers)
    subprocess.run(argv, check=True, capture_output=True, timeout=600)
    assert _rows(tmp_path / "results.sqlite") == expected
    tally(f"rows compared, {workers} worker process(es) against serial", len(expected))


@pytest.fixture
def dropped_sigterm():
    """A SIGTERM raised inside a callback from C (as numba's compiler calls Python back), whose exception Python
    prints as unraisable and drops; the record of the signal is cleared afterwards."""
    import ctypes

    from dpefe._src import errors

    callback = ctypes.CFUNCTYPE(None)(lambda: errors.raise_terminated(signal.SIGTERM, None))
    yield callback
    errors._sigterm_received.clear()
    errors._dropped_stops.clear()


@trust("signals", "python")
def test_a_sigterm_python_drops_in_a_callback_from_c_stops_the_runner_where_it_next_looks(dropped_sigterm, capsys):
    from dpefe._src import cli
    from dpefe._src.errors import Terminated
    from dpefe._src.experiments.runner import _Heartbeat

    heartbeat = _Heartbeat(None)
    with pytest.raises(Terminated), cli._sigterm_unwinds():
        dropped_sigterm()  # returns: the exception was dropped
        heartbeat.add(1)
    assert "Exception ignored" not in capsys.readouterr().err


@trust("signals", "python")
def test_a_sigterm_python_drops_after_the_last_step_still_ends_the_command_as_terminated(dropped_sigterm):
    from dpefe._src import cli

    def handler(args):
        dropped_sigterm()
        return 0

    parser = cli.build_parser()
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(cli, "build_parser", lambda: _Only(parser, handler))
        assert cli.main(["list"]) == 143


class _Only:
    """A parser whose command runs ``handler``."""

    def __init__(self, parser, handler) -> None:
        self.parser, self.handler = parser, handler

    def parse_args(self, argv):
        args = self.parser.parse_args(argv)
        args.handler = self.handler
        return args
