"""The report and the CSV export, built from a small real store; the CLI commands around them."""

import csv

import numpy as np
import pytest

from dpefe import Experiment
from dpefe._src.cli import main
from dpefe._src.experiments.export import EPISODE_COLUMNS, SUMMARY_COLUMNS, export_csv
from dpefe._src.experiments.orchestration import run_experiments
from dpefe._src.experiments.report import cost_table, judge_claims, score_table, write_report
from dpefe._src.experiments.store import ResultsStore
from dpefe._src.experiments.summary import summarise

AGENTS = ("dpefe", "dyna-q", "q-learning", "aif-t1")


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    store = ResultsStore(tmp_path_factory.mktemp("store"))
    fixed = Experiment(name="fixed", agents=AGENTS, seeds=3, episodes=12, max_steps=300, horizon=30)
    moving = Experiment(
        name="moving", agents=AGENTS, seeds=3, episodes=12, max_steps=300, horizon=30, goal_change_every=10,
        goal_change="told",
    )  # fmt: skip
    run_experiments([fixed, moving], store)
    return store


def test_the_table_gives_episodes_1_10_11_last_and_the_last_ten_with_standard_errors(store):
    table = score_table(store).splitlines()
    assert len(table) == 2 + 2 * len(AGENTS)
    (s,) = [s for s in summarise(store, "fixed") if s.agent == "dyna-q"]
    row = next(line for line in table if line.startswith("| fixed | dyna-q |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    per_seed = s.score[:, 9]
    assert cells[4] == f"{per_seed.mean():.3f} ± {per_seed.std(ddof=1) / np.sqrt(3):.3f}"
    last10 = s.score[:, 2:].mean(axis=1)
    assert cells[7].startswith(f"{last10.mean():.3f} ± {last10.std(ddof=1) / np.sqrt(3):.3f}")


def test_the_cost_table_adds_up_the_runs_steps_and_seconds(store):
    lines = cost_table(store).splitlines()
    assert len(lines) == 2 + 2 * len(AGENTS) + 1
    runs = [r for r in store.runs("moving") if r["agent"] == "aif-t1"]
    row = next(line for line in lines if line.startswith("| moving | aif-t1 |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    steps, seconds = sum(r["steps"] for r in runs), sum(r["seconds"] for r in runs)
    shown = f"{seconds:,.0f}" if seconds >= 100 else f"{seconds:.3g}"  # never "0" for a fraction of a second
    assert cells[2:] == ["3", f"{steps:,}", shown, f"{steps / seconds:,.0f}"] and float(shown) > 0
    everything = store.runs()
    assert lines[-1].startswith(f"| all | | {len(everything)} | {sum(r['steps'] for r in everything):,} |")


def test_claims_are_judged_only_on_the_paper_experiments(store):
    # "fixed" and "moving" are not experiments of the paper: no claim is measured on them
    assert [c.held for c in judge_claims(store)] == [None] * 4
    assert [c.held for c in judge_claims(store, extension=True)] == [None] * 4


def test_the_report_holds_table_costs_figures_and_settings(store, tmp_path):
    figure = tmp_path / "figures" / "fixed-performance.png"
    figure.parent.mkdir()
    figure.write_bytes(b"png")
    path = write_report(store, tmp_path / "report.md", {"fixed": [figure]}, title="Small")
    text = path.read_text()
    assert text.startswith("# Small")
    assert "## The paper's claims" not in text and "## Ours against the published" not in text  # not the paper's
    assert "## Computation" in text and cost_table(store) in text
    assert "![fixed-performance](figures/fixed-performance.png)" in text
    assert "goal moves every 10 episodes (told)" in text and "dpefe: paper preset, horizon=30; moved goal told" in text
    assert "q-learning: paper preset, preset defaults; moved goal discovered" in text
    assert "## Unfinished runs" not in text  # every run finished


def test_export_writes_every_episode_and_the_summary(store, tmp_path):
    episodes, summary = export_csv(store, tmp_path / "out.csv")
    with open(episodes) as f:
        rows = list(csv.reader(f))
    assert tuple(rows[0]) == EPISODE_COLUMNS and len(rows) - 1 == len(store.episodes())
    assert {r[3] for r in rows[1:]} == {str(e) for e in range(1, 13)}  # counted from 1, as the summary and report
    with open(summary) as f:
        table = list(csv.DictReader(f))
    assert len(table) == 2 * len(AGENTS) * 12
    first = next(r for r in table if r["experiment"] == "moving" and r["agent"] == "dpefe" and r["episode"] == "1")
    (s,) = [s for s in summarise(store, "moving") if s.agent == "dpefe"]
    assert float(first["mean_score"]) == pytest.approx(s.mean_score[0]) and first["seeds"] == "3"


def test_the_export_gives_each_swept_option_a_column_and_one_numbering(tmp_path):
    sweep = Experiment(
        name="sweep", env="gym:FrozenLake-v1", agents=("q-learning", "random"), seeds=2, episodes=3,
        sweep={"q-learning.epsilon": (0.05, 0.5), "q-learning.tie_break": ("first",)},
    )  # fmt: skip
    store = ResultsStore(tmp_path / "store")
    run_experiments([sweep], store)
    episodes, summary = export_csv(store, tmp_path / "out.csv")
    with open(episodes) as f:
        header, *rows = list(csv.reader(f))
    assert tuple(header) == EPISODE_COLUMNS + ("epsilon", "tie_break")
    assert [int(r[3]) for r in rows] == [row[3] + 1 for row in store.episodes()]
    swept = {r[1]: tuple(r[-2:]) for r in rows}
    assert swept == {"q-learning epsilon=0.05 tie_break=first": ("0.05", "first"),
                     "q-learning epsilon=0.5 tie_break=first": ("0.5", "first"), "random": ("", "")}  # fmt: skip
    with open(summary) as f:
        table = list(csv.DictReader(f))
    assert list(table[0]) == [*SUMMARY_COLUMNS, "epsilon", "tie_break"]
    for r in table:  # episode k of the summary is the mean of the episodes numbered k
        scores = [float(e[5]) for e in rows if e[1] == r["agent"] and e[3] == r["episode"]]
        assert float(r["mean_score"]) == pytest.approx(np.mean(scores)) and int(r["seeds"]) == len(scores) == 2
        assert (r["epsilon"], r["tie_break"]) == swept[r["agent"]]
    assert {r["episode"] for r in table} == {"1", "2", "3"}


def test_the_export_and_report_commands(store, tmp_path, capsys):
    directory = str(store.path.parent)
    assert main(["export", directory, "--csv", str(tmp_path / "e.csv")]) == 0
    assert (tmp_path / "e-summary.csv").is_file()
    assert main(["report", directory]) == 0
    assert (store.path.parent / "report.md").is_file()
    assert (store.path.parent / "figures" / "fixed-performance.png").is_file()
    assert main(["export", str(tmp_path / "none"), "--csv", str(tmp_path / "x.csv")]) == 2
    assert "store: " in capsys.readouterr().err


@pytest.mark.parametrize(
    "argv, field",
    [
        (["run", "paper/det-11x11", "--env", "maze-21x21"], "env"),
        (["run", "paper/det-12x12"], "experiment"),
        (["run", "paper/det-11x11", "--set", "dpefe.alpah=3"], "dpefe.alpah"),
        (["run", "paper/e-sweep", "--name", "x"], "name"),
        (["run", "--agent", "random", "--backend", "process", "--address", "auto"], "address"),
        (["run", "--agent", "random", "--noise", "reference"], "noise"),
    ],
)
def test_bad_run_commands_exit_2_naming_the_field(tmp_path, capsys, argv, field):
    assert main([*argv, "--out", str(tmp_path), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"dpefe: error: {field}")


def test_a_named_experiment_runs_shrunk_from_the_command_line(tmp_path, capsys):
    argv = ["run", "paper/stoch-21x21-goal-change", "--seeds", "2", "--episodes", "2", "--set", "max_steps=100"]
    assert main([*argv, "--out", str(tmp_path), "--quiet", "--backend", "serial"]) == 0
    out = capsys.readouterr().out
    assert "experiment paper/stoch-21x21-goal-change" in out and "2 seeds x 2 episodes" in out
    rows = ResultsStore(tmp_path).episodes("paper/stoch-21x21-goal-change")
    assert len(rows) == 5 * 2 * 2 and max(r[4] for r in rows) <= 100
