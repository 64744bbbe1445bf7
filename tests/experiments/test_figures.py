import dataclasses
import subprocess
import sys

import numpy as np
import pytest

from dpefe import ConfigError, load_maze
from dpefe._src.experiments import figures
from dpefe._src.experiments.catalogue import COMPLEXITY, paper_experiments
from dpefe._src.experiments.orchestration import run_experiment
from dpefe._src.experiments.results import EpisodeRow
from dpefe._src.experiments.store import ResultsStore
from dpefe._src.experiments.summary import summarise

MAZE = load_maze("maze-11x11")
TIMINGS = [
    ("DPEFE", "horizon", 1, 1e-4),
    ("DPEFE", "horizon", 10, 8e-4),
    ("DPEFE", "horizon", 80, 6e-3),
    ("CAIF", "horizon", 1, 2e-4),
    ("CAIF", "horizon", 4, 5e-2),
    ("CAIF", "horizon", 10, None),
    ("SI", "horizon", 1, 3e-4),
    ("SI", "horizon", 10, None),
    ("DPEFE", "states", 50, 1e-3),
    ("DPEFE", "states", 470, 1e-2),
]


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    """A store of real runs (time-out 2000 steps): det-11x11 (3 seeds x 4 episodes), learned-c (2 x 3), the 11x11
    e sweep (2 x 2, e = 100 and 10000); and complexity timings."""
    store = ResultsStore(tmp_path_factory.mktemp("store"))
    det = dataclasses.replace(paper_experiments("paper/det-11x11")[0], seeds=3, episodes=4, max_steps=2000)
    learned = dataclasses.replace(paper_experiments("paper/learned-c")[0], seeds=2, episodes=3, max_steps=2000)
    sweep = dataclasses.replace(
        paper_experiments("paper/e-sweep")[0], seeds=2, episodes=2, max_steps=2000, sweep={"aif-t1.e": (100.0, 1e4)}
    )
    for exp in (det, learned, sweep):
        run_experiment(exp, store)
    store.write_timings(COMPLEXITY, TIMINGS)
    return store


def _check_files(paths, stem):
    from matplotlib.image import imread

    assert [p.name for p in paths] == [f"{stem}.png", f"{stem}.svg"]
    for p in paths:
        assert p.is_file() and p.stat().st_size > 0
    image = imread(paths[0])
    assert image.ndim == 3 and image.shape[2] in (3, 4)
    assert np.ptp(image[..., :3]) > 0, "the PNG is one flat colour"
    assert paths[1].read_text().lstrip().startswith("<?xml")
    assert not list(paths[0].parent.glob(".*.part")), "a temporary file was left behind"
    plain = paths[0].parent / "plain-file"
    plain.write_text("")
    assert {p.stat().st_mode for p in paths} == {plain.stat().st_mode}, "not the permissions of a file made there"
    plain.unlink()


def test_importing_the_module_does_not_import_matplotlib():
    code = "import sys, dpefe._src.experiments.figures; print('matplotlib' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["False"]


def test_performance_data_is_the_summary_of_the_store(store):
    data = figures.performance_data(store, "paper/det-11x11")
    summaries = summarise(store, "paper/det-11x11")
    assert list(data) == [s.agent for s in summaries] == ["dpefe", "dyna-q", "q-learning", "aif-t1", "random"]
    for s in summaries:
        episode, mean, se = data[s.agent]
        np.testing.assert_array_equal(episode, [1, 2, 3, 4])
        np.testing.assert_allclose(mean, s.mean_score)
        np.testing.assert_allclose(se, s.se_score)
        assert np.all(se > 0)


def test_the_performance_figure_has_one_line_per_agent_with_the_mean_scores(store, tmp_path):
    fig = figures._draw_performance(store, "paper/det-11x11")
    (ax,) = fig.axes
    lines = {line.get_gid(): line for line in ax.get_lines()}
    data = figures.performance_data(store, "paper/det-11x11")
    # ours, the published code's dashed beside each (a paper experiment), and the legend's entry for them
    assert set(lines) == set(data) | {f"published:{label}" for label in data} | {"published"}
    for label, (episode, mean, _) in data.items():
        np.testing.assert_array_equal(lines[label].get_xdata(), episode)
        np.testing.assert_allclose(lines[label].get_ydata(), mean)
        assert lines[label].get_color() == figures.colours(data)[label]
    assert "3 seeds" in ax.get_title() and "paper/det-11x11" in ax.get_title()
    assert "s.e." in ax.get_ylabel()
    paths = figures.performance_figure(store, "paper/det-11x11", tmp_path)
    _check_files(paths, "paper_det-11x11-performance")


def test_goal_changes_are_marked_at_episodes_k_times_every_plus_one(tmp_path):
    store = ResultsStore(tmp_path)
    store.register_experiment("moving", {"env": "maze-11x11", "goal_change_every": 2, "episodes": 6})
    store.register_agent("moving", "dpefe", {})
    for seed in (0, 1):
        rows = [EpisodeRow(e, 10, 9.0 + e + seed, True, 37, 0) for e in range(6)]
        store.write_run("moving", "dpefe", seed, rows, seconds=1.0)
    (ax,) = figures._draw_performance(store, "moving").axes
    marks = [line.get_xdata()[0] for line in ax.get_lines() if line.get_gid() is None]
    assert marks == [3, 5]


def test_the_e_sweep_figure_plots_the_window_means_against_e(store, tmp_path):
    e, mean, se, window = figures.e_sweep_data(store, "paper/e-sweep/stoch-11x11")
    np.testing.assert_array_equal(e, [100.0, 10000.0])
    assert window == (1, 2)
    by_label = {s.agent: s for s in summarise(store, "paper/e-sweep/stoch-11x11")}
    for i, label in enumerate(["aif-t1 e=100", "aif-t1 e=10000"]):
        assert (mean[i], se[i]) == pytest.approx(by_label[label].window(1, 2))
    _check_files(figures.e_sweep_figure(store, ["paper/e-sweep/stoch-11x11"], tmp_path), "e-sweep")


def test_the_e_sweep_window_is_episodes_41_to_50_when_there_are_50(tmp_path):
    store = ResultsStore(tmp_path)
    store.register_experiment("sweep", {"env": "maze-21x21", "episodes": 60})
    for label, e in (("aif-t1 e=1000", 1000.0), ("aif-t1 e=30000", 30000.0), ("dpefe", None)):
        store.register_agent("sweep", label, {})
        for seed in (0, 1, 2):
            rows = [EpisodeRow(k, 10, float(k) + seed + (e or 0.0), True) for k in range(60)]
            store.write_run("sweep", label, seed, rows, seconds=1.0)
    e, mean, se, window = figures.e_sweep_data(store, "sweep")
    assert window == (41, 50)
    np.testing.assert_array_equal(e, [1000.0, 30000.0])
    np.testing.assert_allclose(mean, [44.5 + 1 + 1000.0, 44.5 + 1 + 30000.0])
    np.testing.assert_allclose(se, np.std([0, 1, 2], ddof=1) / np.sqrt(3))


def test_the_learned_c_figure_draws_both_preferences_on_the_maze(store, tmp_path):
    paths = figures.learned_c_figure(store, "paper/learned-c", tmp_path, maze=MAZE)
    _check_files(paths, "paper_learned-c-learned-c")
    assert "no stored preferences" not in paths[1].read_text()


def test_an_agent_without_preferences_gets_a_note_instead_of_a_panel(tmp_path):
    store = ResultsStore(tmp_path / "store")
    store.register_experiment("paper/learned-c", {"env": "maze-11x11", "goal": 37})
    C = np.full(MAZE.num_states, 1e-16)
    C[37] = 1.0
    store.write_run("paper/learned-c", "dpefe", 0, [EpisodeRow(0, 5, 9.9, True)], seconds=1.0, preferences=C)
    paths = figures.learned_c_figure(store, "paper/learned-c", tmp_path, maze=MAZE)
    _check_files(paths, "paper_learned-c-learned-c")
    assert "no stored preferences" in paths[1].read_text()
    with pytest.raises(ValueError, match="does not fit"):
        figures.learned_c_figure(store, "paper/learned-c", tmp_path, maze=load_maze("maze-21x21"))


def test_the_complexity_figure_leaves_out_what_was_not_measurable(store, tmp_path):
    measured = figures._measured(store.timings(COMPLEXITY), "horizon")
    assert sorted(measured) == ["CAIF", "DPEFE", "SI"]
    np.testing.assert_array_equal(measured["CAIF"][0], [1, 4])
    np.testing.assert_array_equal(measured["SI"][0], [1])
    np.testing.assert_array_equal(figures._measured(store.timings(COMPLEXITY), "states")["DPEFE"][0], [50, 470])
    _check_files(figures.complexity_figure(store, COMPLEXITY, tmp_path), "complexity")


def test_the_maze_picture_has_row_0_at_the_top(tmp_path):
    from matplotlib.figure import Figure

    ax = Figure().add_subplot()
    figures._draw_maze(ax, MAZE, goal=37)
    assert ax.yaxis_inverted()
    (goal,) = [line for line in ax.get_lines() if line.get_label() == "goal"]
    assert (goal.get_ydata()[0], goal.get_xdata()[0]) == MAZE.cell_of(37)
    walls = np.ma.filled(ax.get_images()[0].get_array(), np.nan)
    np.testing.assert_array_equal(walls == 1.0, MAZE.walls)
    _check_files(figures.maze_figure(MAZE, tmp_path, goal=37), "maze-11x11")


def test_colours_are_fixed_per_agent_and_distinct_for_sweep_points():
    a = figures.colours(["random", "dpefe"])
    b = figures.colours(["dpefe", "aif-t1 e=100", "aif-t1 e=1000", "DPEFE"])
    assert a["dpefe"] == b["dpefe"] == b["DPEFE"] == figures.COLOURS["dpefe"]
    assert len({b["dpefe"], b["aif-t1 e=100"], b["aif-t1 e=1000"]}) == 3
    assert figures.display_name("aif-t1 e=1000") == "AIF (T = 1) e=1000"


def test_draw_all_draws_what_the_store_supports(store, tmp_path):
    mazes = {"maze-11x11": (MAZE, 37)}
    out = figures.draw_all(store, tmp_path, mazes=mazes)
    assert sorted(out) == [
        "complexity:paper/complexity",
        "e-sweep",
        "learned-c:paper/learned-c",
        "maze:maze-11x11",
        "performance:paper/det-11x11",
        "performance:paper/learned-c",
    ]
    for paths in out.values():
        assert all(p.is_file() for p in paths)
    empty = figures.draw_all(ResultsStore(tmp_path / "empty"), tmp_path / "figs", mazes=mazes)
    assert list(empty) == ["maze:maze-11x11"]


def test_a_failed_save_leaves_the_previous_figure_and_no_temporary_file(tmp_path, monkeypatch):
    from matplotlib.figure import Figure

    (tmp_path / "old.png").write_bytes(b"previous")

    def broken(self, path, **kwargs):
        open(path, "wb").write(b"half a fig")
        raise OSError("disk full")

    monkeypatch.setattr(Figure, "savefig", broken)
    with pytest.raises(ConfigError, match=r"^out: cannot write .*old\.png \(disk full\)"):  # one line, no traceback
        figures._save(Figure(), tmp_path, "old")
    assert (tmp_path / "old.png").read_bytes() == b"previous"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["old.png"]
