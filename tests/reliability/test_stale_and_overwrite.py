"""Nothing stale returned as new, nothing destroyed: a rerun into the same store with one setting changed (one task
option, one array entry, one agent option) gets a refusal naming the field, never the old rows; no output replaces
the store, another database, a directory, a link or a device; a damaged store is one line, not a traceback."""

from __future__ import annotations

import json
import os
import sqlite3

import numpy as np
import pytest

from dpefe import ConfigError, GenerativeModel
from dpefe._src.cli import main
from dpefe._src.experiments.export import export_csv
from dpefe._src.experiments.report import write_report
from dpefe._src.experiments.store import ResultsStore

from .conftest import trust

QUICK = ["--seeds", "2", "--episodes", "2", "--backend", "serial", "--quiet"]


def run(capsys, out, *argv):
    code = main(["run", *argv, *QUICK, "--out", str(out)])
    captured = capsys.readouterr()
    return code, captured.out, captured.err.strip()


def corridor(path, slip=0.0):
    """A corridor of 5 states as a model file; ``slip``: the right step fails (stays) with this probability."""
    S = 5
    B = np.zeros((S, S, 2))
    for s in range(S):
        B[max(s - 1, 0), s, 0] = 1.0
        B[min(s + 1, S - 1), s, 1] += 1.0 - slip
        B[s, s, 1] += slip
    B[:, S - 1, :] = 0.0
    B[S - 1, S - 1, :] = 1.0
    D = np.zeros(S)
    D[0] = 1.0
    m = GenerativeModel.create(np.eye(S), B, D=D)
    np.savez(path, A=m.dense_A(), B=m.dense_B(), D=m.D, goals=[S - 1], max_steps=20)


def refused(code, err, *fields):
    """One line, exit 2, naming each differing field."""
    lines = err.splitlines()
    return (
        code == 2
        and len(lines) == 1
        and "was run with another configuration" in lines[0]
        and all(f in lines[0] for f in fields)
    )


@trust("stale", "cli")
def test_a_maze_rerun_with_another_step_penalty_or_agent_option_is_refused(tmp_path, capsys):
    out = tmp_path / "maze"
    base = ["--agent", "random,q-learning", "--set", "max_steps=50"]
    assert run(capsys, out, *base)[0] == 0
    code, _, err = run(capsys, out, *base, "--set", "step_penalty=-0.002")
    assert refused(code, err, "step_penalty: stored -0.001, now -0.002")
    code, _, err = run(capsys, out, *base, "--set", "q-learning.step_size=0.25")
    assert refused(code, err, "options.step_size")
    code, text, _ = run(capsys, out, *base)  # the same settings resume: nothing to run, the same rows
    assert code == 0 and "2 seeds" in text


@trust("stale", "cli")
def test_a_tmaze_rerun_with_another_validity_is_refused(tmp_path, capsys):
    out = tmp_path / "tmaze"
    assert run(capsys, out, "--env", "tmaze", "--env-option", "validity=0.5", "--agent", "random")[0] == 0
    code, _, err = run(capsys, out, "--env", "tmaze", "--env-option", "validity=1.0", "--agent", "random")
    assert refused(code, err, "options.validity: stored 0.5, now 1.0", "content")


@trust("stale", "cli")
def test_a_model_file_edited_in_place_is_a_new_task(tmp_path, capsys):
    path, out = tmp_path / "corridor.npz", tmp_path / "model"
    corridor(path)
    argv = ["--env", f"model:{path}", "--agent", "random"]
    assert run(capsys, out, *argv)[0] == 0
    corridor(path, slip=0.45)  # the same name, one column changed
    code, _, err = run(capsys, out, *argv)
    assert refused(code, err, "content: stored")
    corridor(path)  # put back as it was: the stored runs are those of this file again
    assert run(capsys, out, *argv)[0] == 0


@trust("stale", "cli")
def test_a_gymnasium_rerun_with_another_option_gets_new_rows_or_a_refusal(tmp_path, capsys):
    out = tmp_path / "gym"
    argv = ["--env", "gym:FrozenLake-v1", "--agent", "random"]
    assert run(capsys, out, *argv, "--env-option", "is_slippery=true")[0] == 0
    # by default the options are in the experiment's name: a new experiment, new rows
    assert run(capsys, out, *argv, "--env-option", "is_slippery=false")[0] == 0
    names = ResultsStore(out).experiments()
    assert names == ["gym:FrozenLake-v1-is_slippery=True", "gym:FrozenLake-v1-is_slippery=False"]
    # under one name given twice: refused
    assert run(capsys, out, *argv, "--env-option", "is_slippery=true", "--name", "lake")[0] == 0
    code, _, err = run(capsys, out, *argv, "--env-option", "is_slippery=false", "--name", "lake")
    assert refused(code, err, "options.is_slippery: stored True, now False", "content")


@trust("stale", "cli")
def test_a_store_made_before_the_behaviour_version_cannot_prove_its_runs_equal(tmp_path, capsys):
    out = tmp_path / "old"
    assert run(capsys, out, "--agent", "random", "--set", "max_steps=30")[0] == 0
    with sqlite3.connect(out / "results.sqlite") as db:  # as an older dpefe stored it: no behaviour, no options
        for agent, config in db.execute("SELECT agent, config FROM agents").fetchall():
            old = {k: v for k, v in json.loads(config).items() if k != "behaviour"}
            db.execute("UPDATE agents SET config = ? WHERE agent = ?", (json.dumps(old), agent))
    code, _, err = run(capsys, out, "--agent", "random", "--set", "max_steps=30")
    assert refused(code, err, "behaviour not stored (made by an older dpefe, so the runs cannot be proven equal)")


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    directory = tmp_path_factory.mktemp("store")
    assert main(["run", "--agent", "random", *QUICK, "--set", "max_steps=30", "--out", str(directory)]) == 0
    return ResultsStore(directory)


def targets(tmp_path, store):
    """Targets that must never be replaced without --force (None: never, even with it)."""
    other = tmp_path / "other.sqlite"
    sqlite3.connect(other).execute("CREATE TABLE t (x)").connection.close()
    folder = tmp_path / "folder"
    folder.mkdir()
    link = tmp_path / "link.csv"
    link.symlink_to(tmp_path / "elsewhere.csv")
    fifo = tmp_path / "fifo.csv"
    os.mkfifo(fifo)
    return {
        "the store": (store.path, "is the results store", False),
        "another SQLite file": (other, "is a SQLite database", True),
        "a directory": (folder, "is a directory", False),
        "a symlink": (link, "is a symbolic link", False),
        "a FIFO": (fifo, "is a FIFO", False),
        "a character device": ("/dev/null", "is a character device", False),
        "an empty name": ("", "empty", False),
    }


@trust("overwrite", "cli")
@pytest.mark.parametrize(
    "kind",
    ["the store", "another SQLite file", "a directory", "a symlink", "a FIFO", "a character device", "an empty name"],
)
def test_export_and_report_refuse_targets_they_must_not_replace(store, tmp_path, kind, capsys):
    path, words, forcible = targets(tmp_path, store)[kind]
    before = store.path.read_bytes()
    with pytest.raises(ConfigError, match=words):
        export_csv(store, path)
    with pytest.raises(ConfigError, match=words):
        write_report(store, path, {}, title="t")
    code = main(["export", str(store.path.parent), "--csv", str(path)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and words in err[0]
    assert store.path.read_bytes() == before  # the store is untouched
    if forcible:
        export_csv(store, path, force=True)  # an explicit force replaces another database
        assert path.read_text().startswith("experiment,agent,seed")
    elif kind != "an empty name":
        with pytest.raises(ConfigError, match=words):
            export_csv(store, path, force=True)
    assert not os.path.islink(path) or kind == "a symlink"


@trust("overwrite", "python")
def test_a_regular_file_is_replaced_whole(store, tmp_path):
    path = tmp_path / "episodes.csv"
    path.write_text("old")
    export_csv(store, path)
    assert path.read_text().startswith("experiment,agent,seed")


@trust("one line", "cli")
def test_a_damaged_store_is_one_line_not_a_traceback(store, tmp_path, capsys):
    broken = tmp_path / "broken"
    broken.mkdir()
    data = bytearray(store.path.read_bytes())
    data[4096:8192] = b"\xff" * 4096  # a malformed page
    (broken / "results.sqlite").write_bytes(bytes(data))
    for argv in (["report", str(broken)], ["export", str(broken), "--csv", str(tmp_path / "x.csv")]):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("dpefe: error: ")


@trust("one line", "cli")
def test_a_store_with_damaged_json_is_one_line(store, tmp_path, capsys):
    damaged = tmp_path / "json"
    damaged.mkdir()
    (damaged / "results.sqlite").write_bytes(store.path.read_bytes())
    with sqlite3.connect(damaged / "results.sqlite") as db:
        db.execute("UPDATE experiments SET config = '{not json'")
        db.execute("UPDATE agents SET config = '[1, 2'")
    for argv in (
        ["report", str(damaged)],
        ["export", str(damaged), "--csv", str(tmp_path / "y.csv")],
        ["run", "--agent", "random", *QUICK, "--set", "max_steps=30", "--out", str(damaged)],
    ):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "damaged configuration" in err[0]


@trust("valid", "cli")
def test_the_exploration_rate_and_the_prior_count_each_have_one_name(tmp_path, capsys):
    from dpefe import paper_task
    from dpefe._src.experiments.agents import build_agent

    task = paper_task("maze-11x11")
    assert build_agent("q-learning", task, [0], epsilon=0.2).config.epsilon == 0.2
    assert build_agent("dyna-q", task, [0], epsilon=0.3).config.epsilon == 0.3
    dpefe = build_agent("dpefe", task, [0], prior_count=1e-3)
    np.testing.assert_allclose(dpefe.b[0, :, 0, 0], 1e-3)
    with pytest.raises(ConfigError, match="epsilon: renamed prior_count"):
        build_agent("dpefe", task, [0], epsilon=1e-3)
    with pytest.raises(ConfigError, match="prior_count: not an option of QLearningAgent"):
        build_agent("q-learning", task, [0], prior_count=1e-3)
    code, text, err = run(capsys, tmp_path, "--agent", "q-learning", "--set", "q-learning.epsilon=0.2",
                          "--set", "max_steps=20")  # fmt: skip
    assert code == 0 and err == ""
    code, _, err = run(capsys, tmp_path / "b", "--agent", "dpefe", "--set", "dpefe.epsilon=0.2")
    assert code == 2 and "renamed prior_count" in err and len(err.splitlines()) == 1


def _model_files(tmp_path):
    """Model files that cannot be a task, each with the words of its refusal."""
    good = tmp_path / "good.npz"
    corridor(good)
    data = good.read_bytes()
    files = {}
    (tmp_path / "empty.npz").write_bytes(b"")
    files["empty"] = (tmp_path / "empty.npz", "cannot read the model file")
    (tmp_path / "truncated.npz").write_bytes(data[: len(data) // 2])
    files["truncated"] = (tmp_path / "truncated.npz", "cannot read the model file")
    flipped = bytearray(data)
    flipped[200] ^= 0xFF  # inside the first array's bytes: its CRC fails
    (tmp_path / "crc.npz").write_bytes(bytes(flipped))
    files["bad CRC"] = (tmp_path / "crc.npz", "cannot read the model file")
    np.save(tmp_path / "plain.npy", np.eye(3))
    files["a plain .npy"] = (tmp_path / "plain.npy", "not an .npz archive")
    np.savez(tmp_path / "zero.npz", A=np.zeros((0, 0)), B=np.zeros((0, 0, 1)), goals=[])
    files["0 states"] = (tmp_path / "zero.npz", "holds an empty A")
    with np.load(good) as arrays:
        np.savez(tmp_path / "steps.npz", **{**dict(arrays), "max_steps": 2.5})
    files["fractional max_steps"] = (tmp_path / "steps.npz", "not a whole number")
    return files


@trust("one line", "cli")
@pytest.mark.parametrize("kind", ["empty", "truncated", "bad CRC", "a plain .npy", "0 states", "fractional max_steps"])
def test_a_model_file_that_cannot_be_a_task_is_one_line(tmp_path, capsys, kind):
    path, words = _model_files(tmp_path)[kind]
    code, _, err = run(capsys, tmp_path / "out", "--env", f"model:{path}", "--agent", "random")
    assert code == 2 and len(err.splitlines()) == 1 and words in err and err.startswith("dpefe: error: ")


@trust("one line", "python")
@pytest.mark.parametrize(
    "call, words",
    [
        (lambda: GenerativeModel.create(np.zeros((0, 0)), np.zeros((0, 0, 1))), "A: expected at least one"),
        (lambda: GenerativeModel.create(np.eye(3), np.zeros((3, 3, 0))), "B: expected at least one action"),
        (lambda: __import__("dpefe").Dirichlet.flat((3, 3, 2), 1e-310), "epsilon: expected a count in"),
        (lambda: __import__("dpefe").Dirichlet.flat((3, 3, 2), 5e-324), "epsilon: expected a count in"),
        (lambda: __import__("dpefe").Dirichlet.flat((3, 3, 2), 1e301), "epsilon: expected a count in"),
        (lambda: __import__("dpefe").Dirichlet.flat((3, 3, 2), 1.0, runs=0), "runs: expected a whole number"),
        (lambda: __import__("dpefe").Dirichlet.from_counts(np.full((3, 3, 2), 1e-310), ndim=3), "no subnormal"),
        (lambda: __import__("dpefe").paper_task("maze-11x11", max_steps=2**63), "max_steps: expected a whole number"),
    ],
)
def test_degenerate_models_priors_and_time_outs_are_refused_by_name(call, words):
    with pytest.raises(ValueError, match=words) as err:
        call()
    assert "\n" not in str(err.value)


@trust("one line", "python")
def test_a_horizon_whose_plans_cannot_fit_is_intractable_with_the_bytes():
    from dpefe import IntractableError, dp_efe

    B = np.stack([np.eye(3)] * 2, axis=-1)
    log_C = np.zeros((10**4, 3))  # 10,000 preferences planned at once
    with pytest.raises(IntractableError, match=r"horizon: the plans G \[10000, 100000, 2, 3\] .* need 44.7 GiB"):
        dp_efe(np.eye(3), B, log_C=log_C, horizon=10**5)


@trust("one line", "cli")
def test_a_gymnasium_option_the_environment_cannot_build_from_is_one_line(tmp_path, capsys):
    code, _, err = run(capsys, tmp_path, "--env", "gym:FrozenLake-v1", "--env-option", "map_name=9x9")
    assert (
        code == 2
        and err == "dpefe: error: env_options: gym:FrozenLake-v1 cannot be made with map_name='9x9' (KeyError('9x9'))"
    )


@trust("one line", "cli")
@pytest.mark.parametrize(
    "address, words",
    [
        ("127.0.0.1:1", "cannot reach the Ray cluster at '127.0.0.1:1': Connection refused"),
        ("ray://127.0.0.1:1", "cannot reach the Ray cluster at 'ray://127.0.0.1:1': Connection refused"),
        ("localhost:port", "expected HOST:PORT with a port number, got 'localhost:port'"),
        ("no-such-host.invalid:6379", "cannot reach the Ray cluster at 'no-such-host.invalid:6379'"),
    ],
)
def test_a_ray_address_that_cannot_be_joined_is_one_line_before_anything_is_stored(tmp_path, capsys, address, words):
    """Where nothing answers, Ray would retry for minutes; the address is tried first, before the store is made."""
    argv = ["run", "--agent", "random", "--seeds", "1", "--episodes", "1", "--quiet", "--out", str(tmp_path)]
    code = main([*argv, "--backend", "ray", "--address", address])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and err.startswith(f"dpefe: error: address: {words}"), err
    assert not (tmp_path / "results.sqlite").exists()


@trust("one line", "cli")
def test_no_cluster_at_auto_is_one_line_and_leaves_no_run_marked_running(tmp_path, capsys):
    pytest.importorskip("ray")
    argv = ["run", "--agent", "random", "--seeds", "2", "--episodes", "1", "--quiet", "--out", str(tmp_path)]
    code = main([*argv, "--backend", "ray", "--address", "auto"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and "cannot join the Ray cluster at 'auto'" in err, err
    runs = ResultsStore(tmp_path).runs()
    assert {r["status"] for r in runs} == {"stopped"} and all("cannot join" in r["error"] for r in runs)


@trust("bounds", "cli")
def test_a_sweep_too_large_to_run_is_refused_at_once(tmp_path, capsys):
    import time

    from dpefe._src.experiments.config import MAX_SWEEP_POINTS

    toml = tmp_path / "huge.toml"
    grid = ", ".join(str(0.001 * (i + 1)) for i in range(1000))
    toml.write_text(
        f'agents = ["q-learning"]\n[sweep]\n"q-learning.epsilon" = [{grid}]\n"q-learning.step_size" = [{grid}]\n'
    )
    start = time.perf_counter()
    code = main(["run", str(toml), "--out", str(tmp_path / "out"), "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and f"1,000,000 points, more than {MAX_SWEEP_POINTS:,}" in err[0]
    assert time.perf_counter() - start < 10


@trust("overwrite", "cli")
@pytest.mark.parametrize("target", [".", "/", ""])
def test_an_export_to_a_name_that_is_no_file_is_one_line(store, capsys, target):
    assert main(["export", str(store.path.parent), "--csv", target]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("dpefe: error: csv: ")


@trust("one line", "cli")
def test_a_reader_that_stops_early_ends_the_command_quietly(tmp_path):
    """``dpefe run ... | head``: the summary no longer has a reader; no traceback, status 141 (128 + SIGPIPE), and
    the runs were stored before the summary was printed."""
    import subprocess
    import sys

    argv = ["run", "--agent", "random", "--seeds", "2", "--episodes", "3000", "--set", "max_steps=5"]
    argv += ["--backend", "serial", "--quiet", "--out", str(tmp_path)]
    script = "import sys, dpefe_cli; sys.exit(dpefe_cli.main())"
    process = subprocess.Popen([sys.executable, "-c", script, *argv], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    process.stdout.readline()
    process.stdout.close()  # the reader goes away; the summary of 3000 episodes does not fit in the pipe
    err = process.stderr.read().decode()
    assert process.wait(timeout=120) == 141 and err == ""
    assert len(ResultsStore(tmp_path).episodes()) == 2 * 3000
