import sqlite3
import subprocess
import sys
from importlib.metadata import entry_points

import pytest

from dpefe import AGENTS
from dpefe._src.cli import main


def run_cli(capsys, *argv):
    status = main(list(argv))
    out = capsys.readouterr()
    return status, out.out, out.err


def test_run_prints_a_per_episode_summary_and_writes_the_store(tmp_path, capsys):
    status, out, _ = run_cli(
        capsys,
        "run",
        "--env",
        "maze-11x11",
        "--agent",
        "dpefe,random",
        "--seeds",
        "2",
        "--episodes",
        "3",
        "--horizon",
        "30",
        "--out",
        str(tmp_path),
        "--quiet",
    )
    assert status == 0
    assert "experiment maze-11x11-deterministic" in out
    lines = out.splitlines()
    header = next(i for i, line in enumerate(lines) if line.startswith("episode"))
    assert "dpefe score" in lines[header] and "random score" in lines[header]
    assert [line.split()[0] for line in lines[header + 2 : header + 5]] == ["1", "2", "3"]
    with sqlite3.connect(tmp_path / "results.sqlite") as db:
        rows = db.execute(
            "SELECT experiment, agent, seed, episode, steps, score, reached_goal FROM episodes ORDER BY agent, seed"
        ).fetchall()
    assert len(rows) == 2 * 2 * 3
    assert {r[1] for r in rows} == {"dpefe", "random"}
    assert {r[0] for r in rows} == {"maze-11x11-deterministic"}
    assert all(r[6] in (0, 1) and r[4] >= 1 for r in rows)


def test_run_again_resumes_and_says_so(tmp_path, capsys):
    args = ("run", "--agent", "random", "--seeds", "2", "--episodes", "2", "--out", str(tmp_path), "--quiet")
    assert run_cli(capsys, *args)[0] == 0
    status, out, _ = run_cli(capsys, *args)
    assert status == 0 and "2 of 2 runs already in the store" in out


def test_stochastic_reference_variant_and_preset_run(tmp_path, capsys):
    status, out, _ = run_cli(
        capsys,
        "run",
        "--agent",
        "dyna-q",
        "--stochastic",
        "--noise",
        "reference",
        "--preset",
        "reference",
        "--seeds",
        "1",
        "--episodes",
        "2",
        "--out",
        str(tmp_path),
        "--quiet",
    )
    assert status == 0 and "maze-11x11-reference" in out and "(reference preset)" in out


@pytest.mark.parametrize(
    "argv, field",
    [
        (["run", "--seeds", "0"], "--seeds"),
        (["run", "--agent", "alphazero"], "--agent"),
        (["run", "--env", "maze-5x5"], "env: unknown environment"),
        (["run", "--episodes", "many"], "--episodes"),
        (["run", "--agent", "q-learning", "--horizon", "5"], "horizon"),
        (["run", "--agent", "caif", "--preset", "reference"], "preset"),
    ],
)
def test_bad_input_exits_2_with_one_line_naming_the_field(tmp_path, capsys, argv, field):
    try:  # argparse's own errors leave through SystemExit, ours through the return value
        status = main([*argv, "--out", str(tmp_path), "--quiet"])
    except SystemExit as exc:
        status = exc.code
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2
    assert field in err[-1] and err[-1].startswith(("dpefe: error:", "dpefe run: error:"))
    assert not (tmp_path / "results.sqlite").exists() or argv[1] != "--seeds"


def test_argparse_errors_exit_with_status_2():
    result = subprocess.run(
        [sys.executable, "-m", "dpefe", "run", "--seeds", "0"], capture_output=True, text=True, timeout=60
    )
    assert result.returncode == 2
    assert result.stderr.strip().splitlines()[-1].startswith("dpefe run: error: argument --seeds")


def test_a_non_database_out_is_refused_and_kept(tmp_path, capsys):
    target = tmp_path / "results.sqlite"
    target.write_text("precious notes")
    status, _, err = run_cli(
        capsys, "run", "--agent", "random", "--seeds", "1", "--episodes", "1", "--out", str(tmp_path), "--quiet"
    )
    assert status == 2 and err.count("\n") == 1 and "out:" in err
    assert target.read_text() == "precious notes"


def test_list_shows_every_agent_with_one_line(capsys):
    status, out, _ = run_cli(capsys, "list")
    assert status == 0
    for name, cls in AGENTS.items():
        assert any(line.split()[:1] == [name] and cls.summary in line for line in out.splitlines())
    assert "maze-31x31" in out and "470 free cells" in out


def test_help_of_the_command_and_each_subcommand_says_what_it_does():
    for argv, phrase in (
        (["--help"], "run a named experiment"),
        (["--help"], "run every simulation of the paper"),
        (["export", "--help"], "per-episode summary"),
        (["report", "--help"], "write DIR/report.md"),
        (["reproduce", "--help"], "Resumable"),
        (["run", "--help"], "resumes"),
        (["list", "--help"], "List the agents"),
    ):
        result = subprocess.run([sys.executable, "-m", "dpefe", *argv], capture_output=True, text=True, timeout=60)
        assert result.returncode == 0 and phrase in result.stdout.replace("\n", " ")


def test_the_console_script_is_installed():
    (script,) = [e for e in entry_points(group="console_scripts") if e.name == "dpefe"]
    assert script.value == "dpefe_cli:main"  # outside the package: a Ctrl-C while dpefe imports is caught
    assert callable(script.load())


def test_the_kinds_of_environment_are_one_list_that_help_list_and_refusals_read(capsys):
    from dpefe import MAZE_NAMES
    from dpefe._src.envs.kinds import ENV_KINDS

    kinds = [name for kind in ENV_KINDS for name in kind.names]
    assert set(MAZE_NAMES) <= set(kinds)  # the mazes are one more kind
    with pytest.raises(SystemExit):
        main(["run", "--help"])
    help_text = " ".join(capsys.readouterr().out.split())
    assert main(["list"]) == 0
    listed = capsys.readouterr().out
    assert main(["run", "--env", "maze-9x9", "--quiet"]) == 2
    refusal = capsys.readouterr().err
    for kind in kinds:
        assert kind in help_text and f"  {kind} " in listed and kind in refusal, kind
    assert all(kind.summary in listed for kind in ENV_KINDS)
