"""Trust cases from the command line (issue 23): every bad input is exit status 2 and one line naming what is
wrong, before the store is made; a rerun with one setting or one array entry changed is refused naming it, never
answered with the old rows; a damaged store is one line from every command."""

from __future__ import annotations

import shutil
import sqlite3

import numpy as np
import pytest

from dpefe import GenerativeModel
from dpefe._src.cli import main

from .conftest import trust

QUICK = ["--seeds", "1", "--episodes", "1", "--backend", "serial", "--quiet"]


def command(capsys, *argv) -> tuple[int, str]:
    """Exit status and standard error of ``dpefe ARGV`` (argparse's own exits included)."""
    try:
        code = main(list(argv))
    except SystemExit as exc:  # argparse: --help, or a malformed command line
        code = exc.code
    return code, capsys.readouterr().err.strip()


# ------------------------------------------------------------------------- bad input: exit 2, one line

RUN = {  # extra arguments of `dpefe run`, and words of the one line
    "alpha not a number": (["--set", "dpefe.alpha=abc"], "dpefe.alpha: expected a finite number >= 0"),
    "alpha negative": (["--set", "dpefe.alpha=-1"], "dpefe.alpha: expected a finite number >= 0"),
    "alpha nan": (["--set", "dpefe.alpha=nan"], "dpefe.alpha: expected a finite value"),
    "alpha inf": (["--set", "dpefe.alpha=inf"], "dpefe.alpha: expected a finite value"),
    "gamma negative": (["--set", "dpefe.gamma=-2"], "dpefe.gamma"),
    "option unknown": (["--set", "dpefe.nonsense=1"], "dpefe.nonsense: not an option of DPEFEAgent"),
    "field unknown": (["--set", "nonsense=1"], "nonsense: not a field of an experiment"),
    "flag 'yes'": (["--set", "dpefe.learn_timeout=yes"], "dpefe.learn_timeout: expected True or False"),
    "flag 0": (["--set", "dpefe.learn_timeout=0"], "dpefe.learn_timeout: expected True or False"),
    "flag 'no'": (["--set", "dpefe.ambiguity=no"], "dpefe.ambiguity: expected True or False"),
    "old prior name": (["--set", "dpefe.epsilon=1"], "dpefe.epsilon: renamed prior_count"),
    "prior 0": (["--set", "dpefe.prior_count=0"], "dpefe.prior_count: expected a count in"),
    "prior subnormal": (["--set", "dpefe.prior_count=1e-320"], "dpefe.prior_count: expected a count in"),
    "prior huge": (["--set", "dpefe.prior_count=1e301"], "dpefe.prior_count: expected a count in"),
    "exploration above 1": (
        ["--agent", "q-learning", "--set", "q-learning.epsilon=2"],
        "q-learning.epsilon: expected a probability in [0, 1]",
    ),
    "exploration negative": (
        ["--agent", "q-learning", "--set", "q-learning.epsilon=-0.1"],
        "q-learning.epsilon: expected a probability in [0, 1]",
    ),
    "exploration nan": (["--agent", "dyna-q", "--set", "dyna-q.epsilon=nan"], "dyna-q.epsilon: expected a finite"),
    "prior of a model-free agent": (
        ["--agent", "q-learning", "--set", "q-learning.prior_count=1"],
        "q-learning.prior_count: not an option of QLearningAgent (it has no generative model)",
    ),
    "e negative": (["--agent", "aif-t1", "--set", "aif-t1.e=-5"], "aif-t1.e: expected a finite number >= 0"),
    "set without a field": (["--set", "=3"], "set: expected FIELD=VALUE"),
    "set without a value": (["--set", "episodes"], "set: expected FIELD=VALUE"),
    "episodes 0": (["--set", "episodes=0"], "episodes: expected a whole number in 1..1000000"),
    "seeds 0": (["--set", "seeds=0"], "seeds: expected a whole number in 1..1000000"),
    "max_steps 0": (["--set", "max_steps=0"], "max_steps: expected a whole number in 1..1000000000"),
    "max_steps 1e10": (["--set", "max_steps=1e10"], "max_steps: expected a whole number in 1..1000000000"),
    "max_steps 2.5": (["--set", "max_steps=2.5"], "max_steps: expected a whole number"),
    "--seeds 0": (["--seeds", "0"], "argument --seeds: expected a whole number >= 1, got 0"),
    "--episodes -1": (["--episodes", "-1"], "argument --episodes: expected a whole number >= 1"),
    "--batch-size 0": (["--batch-size", "0"], "argument --batch-size: expected a whole number >= 1"),
    "--workers 0": (["--workers", "0"], "argument --workers: expected a whole number >= 1"),
    "--workers 100000": (["--workers", "100000"], "workers: expected a whole number in 1..4096"),
    "--address without ray": (["--address", "localhost:6379"], "address: is an option of the ray backend"),
    "--horizon 0": (["--horizon", "0"], "argument --horizon: expected a whole number >= 1"),
    "--horizon x": (["--horizon", "x"], "argument --horizon: expected a whole number, got 'x'"),
    "--goal-change 0": (["--goal-change", "0"], "argument --goal-change: expected a whole number >= 1"),
    "--seed-start -1": (["--seed-start", "-1"], "argument --seed-start: expected a whole number >= 0"),
    "--seed-start 1e30": (["--seed-start", "1e30"], "argument --seed-start: expected a whole number"),
    "--backend gpu": (["--backend", "gpu"], "argument --backend: invalid choice: 'gpu'"),
    "--model oracle": (["--model", "oracle"], "argument --model: invalid choice"),
    "--preset published": (["--preset", "published"], "argument --preset: invalid choice"),
    "--noise without --stochastic": (["--noise", "reference"], "noise: the reference noise model is a stochastic"),
    "--stochastic on the T-maze": (["--env", "tmaze", "--stochastic"], "stochastic: is a setting of the mazes"),
    "unknown maze": (["--env", "maze-9x9"], "env: unknown environment 'maze-9x9'"),
    "unknown Gymnasium id": (["--env", "gym:NoSuchEnv-v0"], "env: gym:NoSuchEnv-v0: Environment `NoSuchEnv`"),
    "continuous Gymnasium env": (["--env", "gym:CartPole-v1"], "env: gym:CartPole-v1 has an observation space"),
    "model file missing": (["--env", "model:/no/such.npz"], "env: cannot read the model file /no/such.npz"),
    "validity above 1": (["--env", "tmaze", "--env-option", "validity=1.5"], "validity: expected a probability"),
    "validity a word": (["--env", "tmaze", "--env-option", "validity=abc"], "validity: expected a probability"),
    "T-maze option unknown": (["--env", "tmaze", "--env-option", "x=1"], "env_options.x: not an option of tmaze"),
    "maze options": (["--env-option", "x=1"], "env_options: maze-11x11 takes no options"),
    "map that does not exist": (
        ["--env", "gym:FrozenLake-v1", "--env-option", "map_name=9x9"],
        "env_options: gym:FrozenLake-v1 cannot be made with map_name='9x9'",
    ),
    "Gymnasium flag 'maybe'": (
        ["--env", "gym:FrozenLake-v1", "--env-option", "is_slippery=maybe"],
        "env_options.is_slippery: expected True or False, got 'maybe'",
    ),
    "Gymnasium option unknown": (
        ["--env", "gym:FrozenLake-v1", "--env-option", "nope=1"],
        "env_options: gym:FrozenLake-v1 does not take these options",
    ),
    "env option without a value": (["--env", "tmaze", "--env-option", "validity"], "expected FIELD=VALUE"),
    "unknown agent": (["--agent", "nosuch"], "argument --agent: unknown agent 'nosuch'"),
    "empty agent": (["--agent", ""], "argument --agent: unknown agent ''"),
    "agent twice": (["--agent", "dpefe,dpefe"], "agents: an agent is named twice"),
    "empty name": (["--name", ""], "name: expected a non-empty string"),
    "empty --out": (["--out", ""], "argument --out: expected a directory, got an empty name"),
    "--out inside a file": (["--out", "/dev/null/x"], "out: cannot create the results directory /dev/null/x"),
    "unknown experiment": (["paper/nosuch"], "experiment: 'paper/nosuch' is neither a named experiment"),
    "TOML missing": (["/no/such.toml"], "experiment: cannot read /no/such.toml"),
    "sweep too large": (["--agent", "dpefe"], None),  # replaced below: a TOML of 1,000 x 1,000 points
}


@trust("one line", "cli")
@pytest.mark.parametrize("case", list(RUN))
def test_a_bad_run_is_exit_2_and_one_line_with_nothing_stored(case, tmp_path, capsys):
    extra, words = RUN[case]
    if words is None:
        toml = tmp_path / "sweep.toml"
        grid = ", ".join(str(0.001 * (i + 1)) for i in range(1000))
        toml.write_text(f'agents = ["dpefe"]\n[sweep]\n"dpefe.alpha" = [{grid}]\n"dpefe.gamma" = [{grid}]\n')
        extra, words = [str(toml)], "sweep: dpefe sweeps 1,000,000 points, more than 10,000"
    out = ["--out", str(tmp_path / "out")] if "--out" not in extra else []
    code, err = command(capsys, "run", *QUICK, *out, *extra)
    lines = err.splitlines()
    assert code == 2 and len(lines) == 1 and lines[0].startswith("dpefe"), lines
    assert words in lines[0], lines[0]
    assert not (tmp_path / "out" / "results.sqlite").exists()


OTHER = {
    "report of no store": (["report", "{tmp}/nothere"], "holds no results.sqlite"),
    "export of no store": (["export", "{tmp}/nothere", "--csv", "{tmp}/x.csv"], "holds no results.sqlite"),
    "export without --csv": (["export", "{tmp}"], "the following arguments are required: --csv"),
    "report of an empty name": (["report", ""], "argument DIR: expected a directory, got an empty name"),
    "report beside no store": (["report", "{tmp}", "--beside", "{tmp}/none"], "holds no results.sqlite"),
    "unknown command": (["fly"], "argument COMMAND: invalid choice: 'fly'"),
    "unknown option": (["list", "--loud"], "unrecognized arguments: --loud"),
    "bench option unknown": (["bench", "--nosuch"], "unrecognized arguments: --nosuch"),
    "reproduce preset unknown": (["reproduce", "--preset", "x"], "argument --preset: invalid choice"),
    "reproduce --out empty": (["reproduce", "--out", ""], "argument --out: expected a directory"),
}


@trust("one line", "cli")
@pytest.mark.parametrize("case", list(OTHER))
def test_a_bad_command_is_exit_2_and_one_line(case, tmp_path, capsys):
    argv, words = OTHER[case]
    code, err = command(capsys, *(a.replace("{tmp}", str(tmp_path)) for a in argv))
    lines = err.splitlines()
    assert code == 2 and len(lines) == 1 and lines[0].startswith("dpefe") and words in lines[0], lines


# ------------------------------------------------------------------------- stale results, per task kind


def refused(code: int, err: str, *words: str) -> bool:
    lines = err.splitlines()
    return (
        code == 2 and len(lines) == 1 and "was run with another configuration" in err and all(w in err for w in words)
    )


def _corridor_B(S: int = 5) -> np.ndarray:
    """``B [S, S, 2]`` of a corridor: action 0 steps left, action 1 right, the last state absorbing."""
    B = np.zeros((S, S, 2))
    for s in range(S):
        B[max(s - 1, 0), s, 0] = 1.0
        B[min(s + 1, S - 1), s, 1] = 1.0
    B[:, S - 1, :] = 0.0
    B[S - 1, S - 1, :] = 1.0
    return B


def corridor(path, **edit) -> None:
    """A corridor of 5 states as a model file, with ``edit`` replacing any of its arrays."""
    D = np.zeros(5)
    D[0] = 1.0
    m = GenerativeModel.create(np.eye(5), _corridor_B(), D=D)
    arrays = {"A": m.dense_A(), "B": m.dense_B(), "D": m.D, "goals": [4], "max_steps": 20}
    np.savez(path, **{**arrays, **edit})


def _edited_B():
    B = _corridor_B()
    B[:, 1, 1] = [0.0, 0.5, 0.5, 0.0, 0.0]  # one column: the right step from state 1 slips half the time
    return B


def _noisy_A():
    A = np.eye(5)
    A[:, 2] = [0.0, 0.1, 0.8, 0.1, 0.0]
    return A


MODEL_EDITS = {
    "one column of B": {"B": _edited_B()},
    "one column of A": {"A": _noisy_A()},
    "the start D": {"D": np.full(5, 0.2)},
    "the goals": {"goals": [3]},
    "the time-out": {"max_steps": 9},
}


@trust("stale", "cli")
@pytest.mark.parametrize("edit", list(MODEL_EDITS))
def test_a_model_file_with_one_array_changed_is_refused_not_answered_with_old_rows(edit, tmp_path, capsys):
    path, out = tmp_path / "corridor.npz", str(tmp_path / "out")
    corridor(path)
    argv = ["run", *QUICK, "--out", out, "--env", f"model:{path}", "--agent", "random"]
    assert command(capsys, *argv)[0] == 0
    corridor(path, **MODEL_EDITS[edit])
    code, err = command(capsys, *argv)
    assert refused(code, err, "max_steps: stored 20, now 9" if edit == "the time-out" else "content: stored"), err


MAZE_CHANGES = {
    "stochastic": ["--stochastic"],
    "the noise model": ["--stochastic", "--noise", "reference"],
    "the time-out": ["--set", "max_steps=31"],
    "the goal change": ["--goal-change", "5"],
    "the preset": ["--preset", "reference"],
    "an agent option": ["--set", "q-learning.step_size=0.3"],
    "the exploration rate": ["--set", "q-learning.epsilon=0.3"],
    "the horizon": ["--agent", "dpefe", "--horizon", "7"],
}


@trust("stale", "cli")
@pytest.mark.parametrize("change", list(MAZE_CHANGES))
def test_a_maze_rerun_with_one_setting_changed_under_one_name_is_refused(change, tmp_path, capsys):
    out = str(tmp_path / "out")
    agents = "dpefe" if "--horizon" in MAZE_CHANGES[change] else "q-learning"
    base = ["run", *QUICK, "--out", out, "--name", "maze", "--set", "max_steps=30", "--agent", agents]
    assert command(capsys, *base)[0] == 0
    code, err = command(capsys, *base, *MAZE_CHANGES[change])
    assert refused(code, err), err


@trust("stale", "cli")
@pytest.mark.parametrize(
    "first, second",
    [("map_name=4x4", "map_name=8x8"), ("is_slippery=true", "is_slippery=false"), ("success_rate=0.5", None)],
    ids=["map", "slippery", "success rate"],
)
def test_a_gymnasium_rerun_with_one_option_changed_under_one_name_is_refused(first, second, tmp_path, capsys):
    out = str(tmp_path / "out")
    base = ["run", *QUICK, "--out", out, "--name", "lake", "--env", "gym:FrozenLake-v1", "--agent", "random"]
    if second is None:  # an option added where there was none
        first, second = None, first
    assert command(capsys, *base, *(["--env-option", first] if first else []))[0] == 0
    code, err = command(capsys, *base, "--env-option", second)
    assert refused(code, err, "content"), err


@trust("stale", "cli")
@pytest.mark.parametrize("validity", ["0.9", "1.0", "0.75"])
def test_a_tmaze_rerun_with_another_validity_under_one_name_is_refused(validity, tmp_path, capsys):
    out = str(tmp_path / "out")
    base = ["run", *QUICK, "--out", out, "--env", "tmaze", "--agent", "random", "--name", "t"]
    assert command(capsys, *base, "--env-option", "validity=0.5")[0] == 0
    code, err = command(capsys, *base, "--env-option", f"validity={validity}")
    assert refused(code, err, f"options.validity: stored 0.5, now {float(validity)}"), err


# ------------------------------------------------------------------------- damaged stores, every command


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    root = tmp_path_factory.mktemp("finished")
    main(["run", *QUICK, "--out", str(root), "--agent", "random", "--name", "small"])
    return root


def _damage(path, how: str) -> None:
    if how == "garbage":
        path.write_bytes(b"not a database at all " * 200)
    elif how == "truncated":
        path.write_bytes(path.read_bytes()[:1500])
    else:
        with sqlite3.connect(path) as db:
            db.execute(f"UPDATE {how} SET config = '{{not json'")


COMMANDS = {
    "run (resume)": ["run", *QUICK, "--out", "{dir}", "--agent", "random", "--name", "small"],
    "report": ["report", "{dir}"],
    "export": ["export", "{dir}", "--csv", "{dir}/episodes.csv"],
}


DAMAGED = [  # export reads the episodes, not the stored configurations
    (how, name)
    for how in ("garbage", "truncated", "experiments", "agents")
    for name in COMMANDS
    if not (how in ("experiments", "agents") and name == "export")
]


@trust("one line", "cli")
@pytest.mark.parametrize("how, name", DAMAGED, ids=[f"{h}-{n}" for h, n in DAMAGED])
def test_a_damaged_store_is_one_line_from_every_command_that_reads_the_damage(finished, tmp_path, capsys, how, name):
    shutil.copy(finished / "results.sqlite", tmp_path / "results.sqlite")
    _damage(tmp_path / "results.sqlite", how)
    code, err = command(capsys, *(a.replace("{dir}", str(tmp_path)) for a in COMMANDS[name]))
    lines = err.splitlines()
    assert code == 2 and len(lines) == 1 and "results.sqlite" in lines[0], lines
