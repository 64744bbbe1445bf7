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


# ---------------------------------------------------------------------------------------------- tasks and sweeps

FROZEN = "gym:FrozenLake-v1"


@pytest.fixture(scope="module")
def gym_store(tmp_path_factory):
    """Real runs on FrozenLake 4x4 (slippery): Q-learning and random with the true and the learned model (3 seeds x
    12 episodes), a sweep of Q-learning's epsilon beside random (2 x 4), and Q-learning on a corridor given in
    Python, which the store cannot rebuild (2 x 3)."""
    from dpefe import Experiment, GenerativeModel, TabularTask

    store = ResultsStore(tmp_path_factory.mktemp("gym"))
    agents = ("q-learning", "random")
    experiments = [Experiment(env=FROZEN, model=m, agents=agents, seeds=3, episodes=12) for m in (None, "learned")]
    experiments.append(
        Experiment(name="sweep-log", env=FROZEN, agents=agents, seeds=2, episodes=4,
                   sweep={"q-learning.epsilon": (0.01, 0.5)})
    )  # fmt: skip
    B = np.zeros((4, 4, 2))
    for s in range(4):
        B[max(s - 1, 0), s, 0] += 1.0
        B[min(s + 1, 3), s, 1] += 1.0
    corridor = TabularTask.create(GenerativeModel.create(np.eye(4), B, D=np.eye(4)[0]), goals=[3], name="corridor")
    experiments.append(Experiment(name="corridor", env=corridor, agents=("q-learning",), seeds=2, episodes=3))
    for experiment in experiments:
        run_experiment(experiment, store)
    return store


def _naive_running(x, window=10):
    """Per seed the mean of its last ``window`` episodes, then the mean and standard error over seeds."""
    per_seed = np.array([[row[max(0, e - window + 1) : e + 1].mean() for e in range(row.size)] for row in x])
    return per_seed.mean(axis=0), per_seed.std(axis=0, ddof=1) / np.sqrt(len(x))


def _lines(ax):
    return {line.get_gid(): line for line in ax.get_lines()}


def test_the_task_figure_draws_bands_the_optimum_and_one_scale_per_column(gym_store, tmp_path):
    from dpefe._src.envs.gym_tasks import GymTask
    from dpefe._src.envs.optimum import task_optimum

    names = [FROZEN, f"{FROZEN}-learned-model"]
    fig = figures._draw_tasks(gym_store, names)
    axes = np.array(fig.axes).reshape(2, 2)
    optimum = task_optimum(GymTask("FrozenLake-v1"))
    for row, name in zip(axes, names, strict=True):
        summaries = summarise(gym_store, name)
        for ax, attribute, best in ((row[0], "reached", optimum.success), (row[1], "score", optimum.expected_return)):
            lines = _lines(ax)
            np.testing.assert_array_equal(lines["optimum"].get_ydata(), [best, best])
            for s in summaries:
                mean, se = _naive_running(getattr(s, attribute))
                np.testing.assert_allclose(lines[s.agent].get_ydata(), mean)
                key = "success" if attribute == "reached" else "return"
                np.testing.assert_allclose(figures.task_data(gym_store, name)[s.agent][key][1], se)
            assert len(ax.collections) == len(summaries)  # a band per agent
    for column in (0, 1):
        assert axes[0][column].get_ylim() == axes[1][column].get_ylim()
    assert axes[0][0].get_ylim() == (-0.02, 1.02)
    (legend,) = fig.legends
    assert [t.get_text() for t in legend.get_texts()][:2] == ["Q-learning", "random"]
    _check_files(figures.task_figure(gym_store, names, tmp_path, FROZEN), "gym_FrozenLake-v1-tasks")


def _hand_store(path, config, units, episodes=16):
    """A store of one experiment ``"hand"`` with ``config`` and ``units``: ``label -> (options, scores(seed, k))``."""
    store = ResultsStore(path)
    store.register_experiment("hand", config)
    for label, (options, score) in units.items():
        store.register_agent("hand", label, {"agent": label.split(" ")[0], "options": options})
        for seed in (0, 1, 2):
            rows = [EpisodeRow(k, 5, score(seed, k), score(seed, k) > 0) for k in range(episodes)]
            store.write_run("hand", label, seed, rows, seconds=1.0)
    return store


def _frozen_config():
    from dpefe import Experiment

    return Experiment(env=FROZEN, agents=("q-learning",)).task_config()


def test_agents_whose_lines_coincide_stay_told_apart(tmp_path):
    same = lambda seed, k: float((seed + k) % 3 == 0)  # noqa: E731
    store = _hand_store(tmp_path, _frozen_config(), {"q-learning": ({}, same), "random": ({}, same)})
    fig = figures._draw_tasks(store, ["hand"])
    for ax in fig.axes:
        a, b = _lines(ax)["q-learning"], _lines(ax)["random"]
        np.testing.assert_array_equal(a.get_ydata(), b.get_ydata())  # one line over the other
        assert (a.get_linestyle(), a.get_marker()) != (b.get_linestyle(), b.get_marker())
        marked = [
            set(range(len(line.get_xdata()))[line.get_markevery()[0] :: line.get_markevery()[1]]) for line in (a, b)
        ]
        assert marked[0] and marked[1] and not marked[0] & marked[1], "both lines mark the same episodes"
    handles = fig.legends[0].legend_handles
    assert len({(h.get_linestyle(), h.get_marker()) for h in handles[:2]}) == 2


def test_no_optimum_is_drawn_where_the_task_cannot_be_rebuilt(gym_store, tmp_path):
    from dpefe._src.experiments.stored_task import stored_optimum

    assert stored_optimum(gym_store, "corridor") is None  # a task given in Python is stored by its name only
    assert all("optimum" not in _lines(ax) for ax in figures._draw_tasks(gym_store, ["corridor"]).axes)
    changed = {**_frozen_config(), "content": "another digest"}  # the numbers the experiment ran are not these
    store = _hand_store(tmp_path, changed, {"q-learning": ({}, lambda seed, k: 1.0)})
    assert stored_optimum(store, "hand") is None
    _check_files(figures.task_figure(gym_store, ["corridor"], tmp_path, "corridor"), "corridor-tasks")


def test_the_sweep_figure_plots_the_last_ten_episodes_against_a_log_axis(gym_store, tmp_path):
    from dpefe._src.envs.gym_tasks import GymTask
    from dpefe._src.envs.optimum import task_optimum

    points = figures.sweep_data(gym_store, "sweep-log")
    by_label = {s.agent: s for s in summarise(gym_store, "sweep-log")}
    assert [p.label for p in points] == list(by_label) == ["q-learning epsilon=0.01", "q-learning epsilon=0.5",
                                                            "random"]  # fmt: skip
    for p in points:
        assert (p.mean, p.se) == pytest.approx(by_label[p.label].window(1, 4)) and p.window == (1, 4)
    assert [p.values for p in points] == [{"epsilon": 0.01}, {"epsilon": 0.5}, {}]
    (ax,) = figures._draw_sweep(gym_store, "sweep-log").axes
    assert ax.get_xscale() == "log" and "episodes 1-4" in ax.get_ylabel() and "s.e." in ax.get_ylabel()
    (bars,) = ax.containers
    x, y = (np.asarray(data, float) for data in bars.lines[0].get_data())  # errorbar keeps object arrays
    np.testing.assert_array_equal(x, [0.01, 0.5])
    np.testing.assert_allclose(y, [points[0].mean, points[1].mean])
    lines = _lines(ax)
    assert lines["random"].get_ydata()[0] == points[2].mean  # a unit that sweeps nothing: a level
    best = task_optimum(GymTask("FrozenLake-v1")).expected_return
    np.testing.assert_array_equal(lines["optimum"].get_ydata(), [best, best])
    _check_files(figures.sweep_figure(gym_store, "sweep-log", tmp_path), "sweep-log-sweep")


def test_sweep_values_other_than_numbers_are_categories_and_close_numbers_a_linear_axis(tmp_path):
    units = {
        f"q-learning epsilon={e:g} tie_break={t}": ({"epsilon": e, "tie_break": t}, lambda seed, k, e=e: e * k + seed)
        for e in (0.1, 0.3) for t in ("random", "first")
    }  # fmt: skip
    store = _hand_store(tmp_path / "store", {"env": "custom"}, units, episodes=30)
    epsilon, tie_break = figures._draw_sweep(store, "hand").axes
    assert epsilon.get_xscale() == "linear" and list(epsilon.get_xticks()) == [0.1, 0.3]
    assert [t.get_text() for t in tie_break.get_xticklabels()] == ["random", "first"]
    assert {c.get_label() for c in tie_break.containers} == {"Q-learning epsilon=0.1", "Q-learning epsilon=0.3"}
    for bars in tie_break.containers:  # side by side, each at its category (0, 1) and a small shift
        assert np.all(np.abs(np.asarray(bars.lines[0].get_xdata(), float) - [0, 1]) < 0.1)
    assert "episodes 21-30" in epsilon.get_ylabel()
    # episode k (from 0) scores e k + seed: each seed's mean of episodes 21-30 is 24.5 e + seed, their mean adds 1
    (first,) = [c for c in epsilon.containers if c.get_label() == "Q-learning tie_break=random"]
    np.testing.assert_allclose(np.asarray(first.lines[0].get_ydata(), float), [24.5 * 0.1 + 1, 24.5 * 0.3 + 1])
    assert "optimum" not in _lines(epsilon)  # "custom" names no task


def test_an_experiment_without_a_swept_unit_has_no_sweep_figure(tmp_path):
    store = _hand_store(tmp_path / "store", {"env": "custom"}, {"random": ({}, lambda seed, k: 0.0)})
    with pytest.raises(ConfigError, match="^experiment: 'hand' has no swept unit"):
        figures.sweep_figure(store, "hand", tmp_path)
    assert sorted(figures.draw_all(store, tmp_path / "figures", mazes={})) == ["performance:hand", "tasks:hand"]


def test_the_report_draws_the_sweep_and_the_task_figures(gym_store):
    from dpefe._src.cli import main

    assert main(["report", str(gym_store.path.parent)]) == 0
    drawn = {p.name for p in (gym_store.path.parent / "figures").glob("*.png")}
    assert {"sweep-log-sweep.png", "gym_FrozenLake-v1-tasks.png", "corridor-tasks.png"} <= drawn
    assert [name for name in drawn if name.endswith("-sweep.png")] == ["sweep-log-sweep.png"]  # the one sweep
    assert "![sweep-log-sweep](figures/sweep-log-sweep.png)" in (gym_store.path.parent / "report.md").read_text()
