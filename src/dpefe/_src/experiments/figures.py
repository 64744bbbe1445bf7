"""The paper's figures, drawn from a results store with matplotlib.

Each ``*_figure`` function reads only the store (:class:`~dpefe._src.experiments.store.ResultsStore`), draws one
figure and writes it into ``out_dir`` as PNG (150 dpi) and SVG, each file written under a temporary name and moved
into place, so a reader never sees half a figure; it returns the paths written. :func:`draw_all` draws every
figure a store can support.

Figures are drawn on :class:`matplotlib.figure.Figure` objects, which render with the Agg canvas without pyplot:
nothing changes the process's matplotlib backend and no figure stays open after saving. matplotlib is imported
by the functions only, so that ``import dpefe`` does not load it.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterable, Mapping
from contextlib import AbstractContextManager
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from ..errors import ConfigError
from .catalogue import COMPLEXITY
from .files import replacing
from .store import ResultsStore
from .stored_task import stored_optimum
from .summary import LAST_EPISODES, AgentSummary, last_episodes, summarise, swept_values

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from ..envs.maze import Maze
    from ..envs.optimum import Optimum

__all__ = [
    "performance_data",
    "performance_figure",
    "e_sweep_data",
    "e_sweep_figure",
    "learned_c_figure",
    "complexity_figure",
    "maze_figure",
    "task_data",
    "task_figure",
    "SweepPoint",
    "sweep_data",
    "sweep_figure",
    "draw_all",
    "COLOURS",
    "colours",
    "display_name",
]

#: One fixed colour per agent (and planner, by its lower-case name).
COLOURS: dict[str, str] = {
    "dpefe": "#1f77b4",
    "dyna-q": "#ff7f0e",
    "q-learning": "#2ca02c",
    "aif-t1": "#d62728",
    "random": "#7f7f7f",
    "caif": "#9467bd",
    "si": "#8c564b",
    "si-dpefe": "#e377c2",
}
#: Colours of the labels not in :data:`COLOURS` (points of a sweep, mazes), in order of appearance.
FALLBACK_COLOURS = ("#17becf", "#e377c2", "#bcbd22", "#393b79", "#637939", "#843c39", "#7b4173", "#3182bd")
_NAMES = {"dpefe": "DPEFE", "dyna-q": "Dyna-Q", "q-learning": "Q-learning", "aif-t1": "AIF (T = 1)", "random": "random",
          "caif": "CAIF", "si": "SI", "si-dpefe": "SI + DPEFE leaves"}  # fmt: skip
#: The paper's sizes for the analytic orders of the complexity figure.
PAPER_S, PAPER_U, PAPER_T = 100, 4, 80
_E_SWEEP = "paper/e-sweep"
_WALL, _FREE, _BORDER = "#5a5a5a", "#f7f7f7", "#c8c8c8"
_STYLE = {
    "font.size": 10,
    "axes.titlesize": 11,
    "axes.labelsize": 10,
    "legend.fontsize": 9,
    "xtick.labelsize": 9,
    "ytick.labelsize": 9,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "grid.linewidth": 0.6,
    "legend.frameon": False,
    "svg.hashsalt": "dpefe",
}


def display_name(label: str) -> str:
    """A unit label as the figures print it: ``"aif-t1 e=1000"`` becomes ``"AIF (T = 1) e=1000"``."""
    head, _, rest = label.partition(" ")
    return (_NAMES.get(head, head) + " " + rest).strip()


def colours(labels: Iterable[str]) -> dict[str, str]:
    """A colour for each label: an agent's (or planner's) own, else the next free fallback colour."""
    labels = list(labels)
    taken = {COLOURS[x.lower()] for x in labels if x.lower() in COLOURS}
    spare = iter([c for c in FALLBACK_COLOURS if c not in taken] * (1 + len(labels) // len(FALLBACK_COLOURS)))
    return {x: COLOURS.get(x.lower()) or next(spare) for x in labels}


def _stem(experiment: str) -> str:
    """A file name for ``experiment``: "/" and ":" (``paper/...``, ``gym:...``) as "_"."""
    return experiment.replace("/", "_").replace(":", "_")


def _style() -> AbstractContextManager:
    import matplotlib

    return matplotlib.rc_context(_STYLE)


def _new_figure(width: float, height: float, **kwargs: Any) -> Figure:
    from matplotlib.figure import Figure

    return Figure(figsize=(width, height), layout="constrained", **kwargs)


def _save(fig: Figure, out_dir: str | Path, stem: str) -> list[Path]:
    """Write ``fig`` as ``stem.png`` (150 dpi) and ``stem.svg`` into ``out_dir``, each atomically (a temporary
    name of its own in the same directory, then renamed), with the permissions of a file made there (umask); a
    full disk raises one ``ConfigError`` and leaves the figure there before as it was."""
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError("out", f"cannot create the figures directory {out}: {exc.strerror or exc}") from None
    paths = []
    for fmt in ("png", "svg"):
        with replacing(out / f"{stem}.{fmt}", field="out") as tmp:
            fig.savefig(tmp, format=fmt, dpi=150, metadata={"Date": None} if fmt == "svg" else None)
        paths.append(out / f"{stem}.{fmt}")
    return paths


def _seeds_text(summaries: Iterable[AgentSummary]) -> str:
    return _count_text(sorted({s.seeds for s in summaries}))


def _count_text(counts: list[int]) -> str:
    if not counts:
        return "no runs"
    n = str(counts[0]) if len(counts) == 1 else f"{counts[0]}-{counts[-1]}"
    return f"{n} seed{'s' if counts[-1] != 1 else ''}"


# ---------------------------------------------------------------------------------------------- performance


def performance_data(store: ResultsStore, experiment: str) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Per agent label of ``experiment``: ``(episode, mean, se)``, the episodes numbered from 1, the mean total
    score per episode over seeds and its standard error (tables ``agents`` and ``episodes``, via
    :func:`~dpefe._src.experiments.summary.summarise`)."""
    return _performance_data(summarise(store, experiment))


def _performance_data(summaries: Iterable[AgentSummary]) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    return {s.agent: (np.arange(1, s.score.shape[1] + 1), s.mean_score, s.se_score) for s in summaries}


def published_curves(experiment: str) -> dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Per agent of the paper experiment ``experiment``: the published code's ``(episode, mean, se)`` per episode,
    ``se = std / sqrt(runs)`` (:mod:`dpefe._src.experiments.published`); empty for any other experiment."""
    from .published import published_scores

    return {
        agent: (np.arange(1, p.episodes + 1), p.mean, p.std / np.sqrt(p.runs))
        for agent, p in published_scores().get(experiment, {}).items()
    }


def _draw_performance(store: ResultsStore, experiment: str) -> Figure:
    summaries = summarise(store, experiment)
    data = _performance_data(summaries)
    fig = _new_figure(7.5, 4.2)
    ax = fig.add_subplot()
    published = published_curves(experiment)
    for label, colour in colours(data).items():
        x, mean, se = data[label]
        ax.fill_between(x, mean - se, mean + se, color=colour, alpha=0.2, linewidth=0)
        ax.plot(x, mean, color=colour, linewidth=1.6, label=display_name(label), gid=label)
        if label in published:
            px, pmean, pse = published[label]
            ax.fill_between(px, pmean - pse, pmean + pse, color=colour, alpha=0.08, linewidth=0)
            ax.plot(px, pmean, color=colour, linewidth=1.1, linestyle="--", gid=f"published:{label}")
    if published.keys() & data.keys():
        ax.plot(
            [], [], color="0.3", linewidth=1.1, linestyle="--", label="published code\n(saved scores)", gid="published"
        )
    n = max((len(x) for x, _, _ in data.values()), default=0)
    every = (store.experiment_config(experiment) or {}).get("goal_change_every")
    if every:
        for k, episode in enumerate(range(every + 1, n + 1, every)):
            ax.axvline(
                episode, color="0.45", linestyle=":", linewidth=1, zorder=0, label="goal moves" if k == 0 else None
            )
    _integer_episodes(ax, n)
    ax.set_xlabel("episode")
    ax.set_ylabel("total score per episode\n(mean over seeds, band: ± 1 s.e.)")
    ax.set_title(f"{experiment} ({_seeds_text(summaries)})")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0)
    return fig


def _integer_episodes(ax: Axes, n: int) -> None:
    from matplotlib.ticker import MaxNLocator

    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    if n:
        ax.set_xlim(1, max(n, 2))


def performance_figure(store: ResultsStore, experiment: str, out_dir: str | Path) -> list[Path]:
    """The performance curves of ``experiment``: for each agent label, the mean total score per episode over
    seeds against the episode (from 1), with a band of ± one standard error; faint dotted lines where the goal
    moves (every ``goal_change_every`` episodes of the experiment's config); for a paper experiment, the published
    code's mean per episode, dashed in the agent's colour, with its band (:func:`published_curves`). From the tables
    ``experiments``, ``agents`` and ``episodes``; written as ``<experiment>-performance`` ("/" as "_")."""
    with _style():
        return _save(_draw_performance(store, experiment), out_dir, _stem(experiment) + "-performance")


# ---------------------------------------------------------------------------------------------- e sweep


def _e_value(label: str) -> float | None:
    match = re.search(r"\be=([-+0-9.eE]+)", label)
    try:
        return float(match.group(1)) if match else None
    except ValueError:
        return None


def e_sweep_data(store: ResultsStore, experiment: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple[int, int]]:
    """``(e, mean, se, (first, last))`` of ``experiment``: for each unit labelled ``... e=<value>``, sorted by
    ``e``, the mean score of episodes 41-50 (of the last 10 when there are fewer than 50) and its standard error
    over seeds (tables ``agents`` and ``episodes``)."""
    points = []
    window = (1, 1)
    for s in summarise(store, experiment):
        e = _e_value(s.agent)
        if e is None:
            continue
        n = s.score.shape[1]
        window = (41, 50) if n >= 50 else (max(1, n - 9), n)
        points.append((e, *s.window(*window)))
    points.sort()
    e, mean, se = (np.array([p[i] for p in points], dtype=float) for i in range(3))
    return e, mean, se, window


def e_sweep_figure(store: ResultsStore, experiments: Iterable[str], out_dir: str | Path) -> list[Path]:
    """AIF (T = 1) against its parameter ``e``: for each experiment (a line labelled by its maze), the mean
    score of episodes 41-50 (the last 10 if fewer) with standard-error bars over seeds against ``e`` on a log
    axis, one point per unit labelled ``... e=<value>``. From the tables ``experiments``, ``agents`` and
    ``episodes``; written as ``e-sweep``."""
    experiments = list(experiments)
    with _style():
        fig = _new_figure(6.4, 4.8)
        ax = fig.add_subplot()
        windows, seeds = set(), []
        for experiment, colour in colours(experiments).items():
            e, mean, se, window = e_sweep_data(store, experiment)
            if not e.size:
                continue
            windows.add(window)
            seeds += summarise(store, experiment)
            config = store.experiment_config(experiment) or {}
            variant = {"paper": "stochastic", "reference": "stochastic, reference noise"}.get(config.get("variant"))
            label = f"{config.get('env', experiment)}" + (f" ({variant})" if variant else "")
            ax.errorbar(
                e,
                mean,
                yerr=se,
                color=colour,
                marker="o",
                markersize=5,
                capsize=3,
                linewidth=1.6,
                label=label,
                gid=experiment,
            )
        ax.set_xscale("log")
        span = " / ".join(f"{a}-{b}" for a, b in sorted(windows)) or "41-50"
        ax.set_xlabel(r"$e$, the learning-rate parameter of AIF (T = 1) in $\eta_t = e\,/\,(e + t)$ (log scale)")
        ax.set_ylabel(f"mean total score of episodes {span}\n(error bars: ± 1 s.e. over seeds)")
        ax.set_title(f"AIF (T = 1) against e ({_seeds_text(seeds)})")
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.13), ncols=min(len(experiments), 3))
        return _save(fig, out_dir, "e-sweep")


# ---------------------------------------------------------------------------------------------- mazes


def _draw_maze(ax: Axes, maze: Maze, *, values: np.ndarray | None = None, goal: int | None = None, **image: Any):
    """Draw ``maze`` on ``ax``, row 0 at the top: walls dark grey, free cells light or coloured by ``values [S]``
    (keywords ``cmap``, ``norm`` for ``imshow``); the goal state marked. Returns the free cells' image."""
    from matplotlib.colors import ListedColormap

    rows, cols = maze.shape
    grid = np.full(maze.shape, np.nan)
    grid[~maze.walls] = 0.0 if values is None else values
    ax.imshow(np.where(maze.walls, 1.0, np.nan), cmap=ListedColormap([_WALL]), vmin=0, vmax=1, interpolation="nearest")
    if values is None:
        image = {"cmap": ListedColormap([_FREE]), "vmin": 0, "vmax": 1}
    shown = ax.imshow(grid, interpolation="nearest", **image)
    width = 0.4 if max(rows, cols) <= 21 else 0.25
    ax.hlines(np.arange(0.5, rows - 1), -0.5, cols - 0.5, colors=_BORDER, linewidth=width)
    ax.vlines(np.arange(0.5, cols - 1), -0.5, rows - 0.5, colors=_BORDER, linewidth=width)
    ax.grid(False)
    ax.set_xticks([])
    ax.set_yticks([])
    for side in ax.spines.values():
        side.set_visible(False)
    if goal is not None:
        r, c = maze.cell_of(int(goal))
        size = max(6.0, 160.0 / max(rows, cols))
        ax.plot(
            c,
            r,
            marker="*",
            markersize=size,
            color="#e41a1c",
            markeredgecolor="black",
            markeredgewidth=0.6,
            linestyle="none",
            label="goal",
        )
    return shown


def maze_figure(maze: Maze, out_dir: str | Path, *, goal: int | None = None) -> list[Path]:
    """A picture of ``maze``: walls dark grey, free cells light, row 0 at the top, and the ``goal`` state (a free
    cell's index in row-major order) marked with a star. Needs no store; written as ``<maze.name>``."""
    with _style():
        rows, cols = maze.shape
        fig = _new_figure(5.0, 5.0 * rows / cols + 0.6)
        ax = fig.add_subplot()
        _draw_maze(ax, maze, goal=goal)
        where = "" if goal is None else f"\ngoal (star): state {goal}, cell (row, col) = {maze.cell_of(int(goal))}"
        ax.set_title(f"{maze.name}: {rows} x {cols} cells, {maze.num_states} free{where}")
        return _save(fig, out_dir, maze.name)


# ---------------------------------------------------------------------------------------------- learned C


def _preference_panel(fig: Figure, ax: Axes, maze: Maze, C: np.ndarray | None, goal: int | None, title: str) -> None:
    from matplotlib.colors import LogNorm

    ax.set_title(title, loc="left")
    if C is None:
        _draw_maze(ax, maze, goal=goal)
        ax.text(
            0.5,
            0.5,
            "no stored preferences",
            transform=ax.transAxes,
            ha="center",
            va="center",
            fontsize=11,
            bbox={"facecolor": "white", "edgecolor": "0.5", "boxstyle": "round"},
        )
        return
    if C.size != maze.num_states:
        raise ValueError(f"a preference over {C.size} states does not fit {maze.name} ({maze.num_states} free cells)")
    positive, top = C[C > 0], float(C.max())
    floor = max(min(float(positive.min()) if positive.size else 1.0, top * 1e-3), 1e-300)
    shown = _draw_maze(
        ax,
        maze,
        values=np.maximum(C, floor),
        goal=goal,
        cmap="viridis",
        norm=LogNorm(vmin=floor, vmax=max(top, floor * 10)),
    )
    bar = fig.colorbar(shown, ax=ax, shrink=0.85, pad=0.02)
    _decade_ticks(bar, floor, max(top, floor * 10))
    zeros = f"; C = 0 drawn as {floor:.0e}" if np.any(C < floor) else ""
    bar.set_label(f"mean C over seeds, log scale\n(lighter = more preferred{zeros})")


def _decade_ticks(bar: Any, low: float, high: float) -> None:
    """Colourbar ticks at every 1, 2, 5, 10, 20, ... decades between ``low`` and ``high`` (at most 7)."""
    first, last = int(np.ceil(np.log10(low) - 1e-9)), int(np.floor(np.log10(high) + 1e-9))
    step = next(s for s in (1, 2, 5, 10, 20, 25, 50, 100) if (last - first) / s <= 6)
    bar.set_ticks([10.0**k for k in range(last, first - 1, -1) if k % step == 0])
    bar.ax.minorticks_off()


def learned_c_figure(store: ResultsStore, experiment: str, out_dir: str | Path, *, maze: Maze) -> list[Path]:
    """The learned-C figure: A, DPEFE's sparse preference ``C`` and B, AIF (T = 1)'s learned ``C``, each the
    mean over seeds of the stored final ``C`` (table ``preferences``, agents ``dpefe`` and ``aif-t1``), drawn on
    ``maze`` (free cells coloured on a log scale, walls dark grey, the goal of the experiment's config starred).
    An agent without stored preferences gets a note instead. Written as ``<experiment>-learned-c``."""
    goal = (store.experiment_config(experiment) or {}).get("goal")
    panels = (("dpefe", "A   DPEFE: sparse C"), ("aif-t1", "B   AIF (T = 1): learned C"))
    with _style():
        rows, cols = maze.shape
        fig = _new_figure(11.0, 4.6 * rows / cols + 0.8)
        seeds = []
        for i, (agent, title) in enumerate(panels):
            stored = store.preferences(experiment, agent)
            seeds.append(len(stored))
            C = np.mean(list(stored.values()), axis=0) if stored else None
            _preference_panel(fig, fig.add_subplot(1, 2, i + 1), maze, C, goal, title)
        counts = " / ".join(f"{display_name(a)}: {_count_text([n])}" for (a, _), n in zip(panels, seeds, strict=True))
        fig.suptitle(f"{experiment}: final preference C on {maze.name} ({counts}; star: goal)")
        return _save(fig, out_dir, _stem(experiment) + "-learned-c")


# ---------------------------------------------------------------------------------------------- complexity


def _measured(rows: Iterable[tuple], axis: str) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    out: dict[str, list[tuple[int, float]]] = {}
    for planner, row_axis, x, seconds in rows:
        if row_axis == axis and seconds is not None and seconds > 0:
            out.setdefault(planner, []).append((x, seconds))
    return {p: (np.array([x for x, _ in v]), np.array([s for _, s in v])) for p, v in out.items()}


def _sparse_ticks(ax: Axes, x: np.ndarray) -> None:
    """Log x axis with plain-number ticks at the measured values, at least a factor 1.25 apart."""
    from matplotlib.ticker import FixedLocator, NullLocator, ScalarFormatter

    ticks: list[float] = []
    for value in np.unique(x):
        if not ticks or value >= 1.25 * ticks[-1]:
            ticks.append(float(value))
    ax.set_xscale("log")
    ax.xaxis.set_major_locator(FixedLocator(ticks))
    ax.xaxis.set_major_formatter(ScalarFormatter())
    ax.xaxis.set_minor_locator(NullLocator())


def _horizon_panel(ax: Axes, measured: dict[str, tuple[np.ndarray, np.ndarray]]) -> str:
    colour = colours([*measured, "aif-t1"])
    for planner, (x, seconds) in measured.items():
        ax.plot(x, seconds, marker="o", markersize=4, linewidth=1.6, color=colour[planner], label=f"{planner} measured")
    ax.set_yscale("log")
    _sparse_ticks(ax, np.concatenate([x for x, _ in measured.values()]))
    title = ""
    if "DPEFE" in measured:
        x0, y0 = measured["DPEFE"][0][0], measured["DPEFE"][1][0]
        T = np.arange(x0, max(x.max() for x, _ in measured.values()) + 1, dtype=float)
        S, U, k = PAPER_S, PAPER_U, y0 / (PAPER_S * PAPER_U * x0)
        orders = (
            ("CAIF", r"CAIF $O(S\,U^T)$", S * U**T),
            ("SI", r"SI $O((S\,U)^T)$", (S * U) ** T),
            ("DPEFE", r"DPEFE $O(S\,U\,T)$", S * U * T),
            ("aif-t1", r"AIF (T = 1) $O(S\,U)$", np.full(T.shape, float(S * U))),
        )
        for key, label, ops in orders:
            ax.plot(T, k * ops, linestyle="--", linewidth=1.2, color=colour.get(key, COLOURS["aif-t1"]), label=label)
        low = min(min(s.min() for _, s in measured.values()), k * S * U)
        ax.set_ylim(low / 5, max(s.max() for _, s in measured.values()) * 50)
        title = f"dashed: analytic order for S = {S}, U = {U},\nscaled to DPEFE measured at T = {x0}"
    ax.set_xlabel("horizon T (time steps, log scale)")
    ax.set_ylabel("seconds per planning decision (log scale)")
    ax.set_title("A   against the horizon T", loc="left")
    return title


def _states_panel(ax: Axes, measured: dict[str, tuple[np.ndarray, np.ndarray]]) -> str:
    colour = colours(measured)
    for planner, (x, seconds) in measured.items():
        ax.plot(x, seconds, marker="o", markersize=4, linewidth=1.6, color=colour[planner], label=f"{planner} measured")
    title = ""
    if "DPEFE" in measured:
        x, seconds = measured["DPEFE"]
        S = np.geomspace(x.min(), x.max(), 50)
        k = float(np.exp(np.median(np.log(seconds / (x * PAPER_U * PAPER_T)))))
        ax.plot(
            S,
            k * S * PAPER_U * PAPER_T,
            linestyle="--",
            linewidth=1.2,
            color=COLOURS["dpefe"],
            label=r"DPEFE $O(S\,U\,T)$",
        )
        title = f"dashed: analytic order for U = {PAPER_U}, T = {PAPER_T},\nscaled to the median measured ratio"
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("card(S), number of states (log scale)")
    ax.set_ylabel("seconds per planning decision (log scale)")
    ax.set_title(f"B   against card(S), T = {PAPER_T}", loc="left")
    return title


def _two_column_legend(ax: Axes, title: str) -> None:
    """A legend below ``ax``: the measured lines in the first column, the analytic (dashed) ones in the second."""
    from matplotlib.lines import Line2D

    handles, labels = ax.get_legend_handles_labels()
    columns = [
        [(h, t) for h, t in zip(handles, labels, strict=True) if (h.get_linestyle() == "--") == dashed]
        for dashed in (False, True)
    ]
    rows = max(len(c) for c in columns)
    blank = (Line2D([], [], linestyle="none"), " ")
    entries = [e for c in columns if c for e in c + [blank] * (rows - len(c))]
    ax.legend(
        *zip(*entries, strict=True),
        loc="upper center",
        bbox_to_anchor=(0.5, -0.16),
        ncols=2,
        fontsize=8,
        title=title or None,
        title_fontsize=8,
    )


def complexity_figure(store: ResultsStore, experiment: str, out_dir: str | Path) -> list[Path]:
    """The complexity figure (fig. c_complexity), from the table ``timings`` of ``experiment``: A, the measured
    seconds per planning decision of each planner against the horizon T (rows of axis ``horizon``; a row
    without seconds, not measurable, is left out) on a log axis, with the analytic orders of CAIF, SI, DPEFE and
    AIF (T = 1) for S = 100, U = 4 as dashed lines, scaled by one constant to meet the measured DPEFE point at
    the smallest T; B, the measured seconds against card(S) (axis ``states``) on log-log axes with DPEFE's
    O(S U T) for U = 4, T = 80, scaled by the median ratio of the measured seconds to it. Written as
    ``complexity`` (``<experiment>-complexity`` for an experiment other than ``paper/complexity``)."""
    rows = store.timings(experiment)
    with _style():
        fig = _new_figure(12.0, 5.6)
        axes = fig.subplots(1, 2)
        for ax, axis, draw in ((axes[0], "horizon", _horizon_panel), (axes[1], "states", _states_panel)):
            measured = _measured(rows, axis)
            if measured:
                _two_column_legend(ax, draw(ax, measured))
            else:
                ax.text(0.5, 0.5, f"no timings along {axis}", transform=ax.transAxes, ha="center", va="center")
                ax.set_axis_off()
        fig.suptitle(f"{experiment}: planning time")
        return _save(fig, out_dir, "complexity" if experiment == COMPLEXITY else _stem(experiment) + "-complexity")


# ---------------------------------------------------------------------------------------------- tasks and sweeps

#: Episodes of the running means of the task figures.
TASK_WINDOW = 10
_DASHES = ("-", "--", "-.", ":", (0, (5, 1.5)), (0, (3, 1, 1, 1, 1, 1)))
_MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*")


def _distinct(k: int) -> dict[str, Any]:
    """Line ``k``'s own dash pattern and hollow marker, so that lines that coincide stay apart in the legend and
    show both their markers."""
    return {"linestyle": _DASHES[k % len(_DASHES)], "marker": _MARKERS[k % len(_MARKERS)], "fillstyle": "none"}


def _markevery(k: int, count: int, n: int) -> tuple[int, int]:
    """``markevery`` of line ``k`` of ``count`` over ``n`` points: a marker every ``max(count, n // 8)`` points,
    each line's shifted so that no two lines mark one point."""
    every = max(count, n // 8, 1)
    return (k * every // max(count, 1), every)


def _running_mean(x: np.ndarray, window: int) -> np.ndarray:
    """``[R, E]``: each row's mean over its last ``window`` entries (fewer at the start), NaNs left out."""
    valid = ~np.isnan(x)
    total = np.pad(np.cumsum(np.where(valid, x, 0.0), axis=1), ((0, 0), (1, 0)))
    count = np.pad(np.cumsum(valid, axis=1), ((0, 0), (1, 0)))
    hi = np.arange(1, x.shape[1] + 1)
    lo = np.maximum(hi - window, 0)
    n = count[:, hi] - count[:, lo]
    return np.where(n > 0, (total[:, hi] - total[:, lo]) / np.maximum(n, 1), np.nan)


def _mean_se(per_seed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean over seeds of ``per_seed [R, E]`` and its standard error (0 where one seed has a value)."""
    n = np.sum(~np.isnan(per_seed), axis=0)
    mean = np.nansum(per_seed, axis=0) / np.maximum(n, 1)
    square = np.nansum((per_seed - mean) ** 2, axis=0)
    se = np.where(n > 1, np.sqrt(square / np.maximum(n - 1, 1) / np.maximum(n, 1)), 0.0)
    return np.where(n > 0, mean, np.nan), se


def task_data(store: ResultsStore, experiment: str) -> dict[str, dict[str, tuple[np.ndarray, np.ndarray]]]:
    """Per agent label of ``experiment``: ``{"success": (mean, se), "return": (mean, se)}``, arrays ``[episodes]``:
    each seed's running mean over its last :data:`TASK_WINDOW` episodes of its success (``reached_goal``) and
    its total score, then their mean over seeds and its standard error."""
    return {
        s.agent: {
            "success": _mean_se(_running_mean(s.reached, TASK_WINDOW)),
            "return": _mean_se(_running_mean(s.score, TASK_WINDOW)),
        }
        for s in summarise(store, experiment)
    }


def _optimum_line(ax: Axes, value: float, optimum: Optimum) -> None:
    """The optimum as a horizontal line on ``ax``, its value printed at the right end."""
    what = "optimum" if optimum.state_observed else "bound: the optimum if the state were seen"
    ax.axhline(
        value,
        color="black",
        linewidth=1.0,
        zorder=1.5,
        gid="optimum",
        label=f"{what}\n(value iteration, time-out {optimum.horizon:,} steps)",
    )
    ax.annotate(
        f"{value:.4g}",
        (1.0, value),
        xycoords=("axes fraction", "data"),
        ha="right",
        va="bottom",
        fontsize=8,
        color="0.1",
    )


def _figure_legend(fig: Figure, axes: Iterable[Axes], *, below: bool = False) -> None:
    """One legend outside the axes, right of them (``below``: under them), with each label of ``axes`` once: the
    lines with error bars first, the optimum last."""
    from matplotlib.container import Container

    def rank(handle: Any) -> int:
        return 0 if isinstance(handle, Container) else 2 if handle.get_gid() == "optimum" else 1

    entries: dict[str, Any] = {}
    for ax in axes:
        for handle, label in zip(*ax.get_legend_handles_labels(), strict=True):
            entries.setdefault(label, handle)
    entries = dict(sorted(entries.items(), key=lambda entry: rank(entry[1])))
    if not entries:
        return
    if below:
        columns = max(1, min(len(entries), int(fig.get_figwidth() // 3.2)))
        fig.legend(entries.values(), entries.keys(), loc="outside lower center", ncols=columns)
    else:
        fig.legend(entries.values(), entries.keys(), loc="outside right upper")


def _draw_tasks(store: ResultsStore, names: list[str]) -> Figure:
    fig = _new_figure(11.0, 3.3 * max(len(names), 1))
    axes = fig.subplots(max(len(names), 1), 2, squeeze=False, sharey="col")
    for row, name in zip(axes, names, strict=False):
        data = task_data(store, name)
        colour = colours(data)
        for k, (label, series) in enumerate(data.items()):
            for ax, key in zip(row, ("success", "return"), strict=True):
                mean, se = series[key]
                x = np.arange(1, mean.size + 1)
                ax.fill_between(x, mean - se, mean + se, color=colour[label], alpha=0.15, linewidth=0)
                ax.plot(
                    x,
                    mean,
                    color=colour[label],
                    linewidth=1.4,
                    alpha=0.9,
                    markersize=5,
                    gid=label,
                    label=display_name(label),
                    markevery=_markevery(k, len(data), mean.size),
                    **_distinct(k),
                )
        optimum = stored_optimum(store, name)
        if optimum is not None:
            _optimum_line(row[0], optimum.success, optimum)
            if optimum.expected_return is not None:
                _optimum_line(row[1], optimum.expected_return, optimum)
        row[0].set_ylabel("success rate (band: ± 1 s.e.)")
        row[1].set_ylabel("return (band: ± 1 s.e.)")
        for ax in row:
            ax.set_title(f"{name} ({_seeds_text(summarise(store, name))})", fontsize=9)
            ax.set_xlabel(f"episode (running mean over the last {TASK_WINDOW})")
            _integer_episodes(ax, max((len(s["return"][0]) for s in data.values()), default=0))
    axes[0][0].set_ylim(-0.02, 1.02)
    _figure_legend(fig, axes.ravel())
    return fig


def task_figure(store: ResultsStore, experiments: Iterable[str], out_dir: str | Path, stem: str) -> list[Path]:
    """Success rate (the goal reached) and return (total score) per episode of each agent, one row per experiment
    (e.g. the true and the learned model of one task), each column on one y scale (:func:`task_data`: running
    means over the last 10 episodes, a band of ± 1 standard error over seeds); each agent has its own dash pattern
    and markers, so that agents whose lines coincide stay told apart. Where the task has an exact model, its
    optimum within the time-out (:func:`~dpefe._src.envs.optimum.task_optimum`, the task rebuilt from its stored
    configuration) is a horizontal line on each column. Written as ``<stem>-tasks``."""
    names = [e for e in experiments if summarise(store, e)]
    with _style():
        return _save(_draw_tasks(store, names), out_dir, _stem(stem) + "-tasks")


class SweepPoint(NamedTuple):
    """One unit of a sweep: its ``label``, its ``agent``, its swept ``values`` (``{"e": 1000.0}``; empty for a unit
    that sweeps nothing), the ``mean`` score of the episodes ``window`` (1-based, inclusive: the last 10) over its
    ``seeds`` and its standard error ``se``."""

    label: str
    agent: str
    values: dict[str, Any]
    mean: float
    se: float
    window: tuple[int, int]
    seeds: int


def sweep_data(store: ResultsStore, experiment: str) -> list[SweepPoint]:
    """Every unit of ``experiment`` as a :class:`SweepPoint`: its swept values
    (:func:`~dpefe._src.experiments.summary.swept_values`) and the mean over seeds of each seed's mean score over
    its last 10 episodes, the report's window (:func:`~dpefe._src.experiments.summary.last_episodes`)."""
    swept = swept_values(store, experiment)
    out = []
    for s in summarise(store, experiment):
        window = last_episodes(s.episodes)
        agent = s.agent.split(" ")[0]
        out.append(SweepPoint(s.agent, agent, swept.get(s.agent, {}), *s.window(*window), window, s.seeds))
    return out


def _is_number(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _sweep_axis(ax: Axes, field: str, values: list[Any]) -> tuple[Callable[[Any], float], bool]:
    """Set up ``ax``'s x axis for ``values`` of ``field``: numbers on a numeric axis (log where they are positive
    and span a decade or more), anything else as categories in order. Returns where each value goes and whether
    the axis holds categories."""
    ax.set_xlabel(field)
    if all(_is_number(v) for v in values):
        x = np.unique(np.array(values, dtype=float))
        if x[0] > 0 and x[-1] >= 10 * x[0]:
            _sparse_ticks(ax, x)
            ax.set_xlabel(f"{field} (log scale)")
        elif x.size <= 12:
            ax.set_xticks(x)
        return float, False
    categories = list(dict.fromkeys(str(v) for v in values))
    ax.set_xticks(range(len(categories)), categories)
    ax.set_xlim(-0.5, len(categories) - 0.5)
    return (lambda v: float(categories.index(str(v)))), True


def _line_key(point: SweepPoint, field: str) -> str:
    """The line of ``point`` in the panel of ``field``: its agent and the values of its other swept options."""
    others = [f"{k}={v:g}" if _is_number(v) else f"{k}={v}" for k, v in point.values.items() if k != field]
    return " ".join([point.agent, *others])


def _sweep_panel(ax: Axes, field: str, points: list[SweepPoint], colour: dict[str, str], order: dict[str, int]) -> None:
    """The lines of the units that sweep ``field`` (``order`` numbers each line, for its style), and a horizontal
    band per unit that sweeps nothing."""
    lines: dict[str, list[SweepPoint]] = {}
    for p in points:
        if field in p.values:
            lines.setdefault(_line_key(p, field), []).append(p)
    where, categorical = _sweep_axis(ax, field, [p.values[field] for ps in lines.values() for p in ps])
    for k, (key, ps) in enumerate(lines.items()):
        ps = sorted(ps, key=lambda p: where(p.values[field]))
        shift = 0.06 * (k - (len(lines) - 1) / 2) if categorical else 0.0  # error bars side by side
        ax.errorbar(
            [where(p.values[field]) + shift for p in ps],
            [p.mean for p in ps],
            yerr=[p.se for p in ps],
            color=colour[key],
            capsize=3,
            linewidth=1.5,
            markersize=6,
            alpha=0.9,
            label=display_name(key),
            gid=key,
            **_distinct(order[key]),
        )
    for p in points:
        if not p.values:
            ax.axhspan(p.mean - p.se, p.mean + p.se, color=colour[p.label], alpha=0.12, linewidth=0)
            ax.axhline(p.mean, color=colour[p.label], linestyle=":", linewidth=1.4, gid=p.label,
                       label=f"{display_name(p.label)} (sweeps nothing; band: ± 1 s.e.)")  # fmt: skip


def _draw_sweep(store: ResultsStore, experiment: str) -> Figure:
    points = sweep_data(store, experiment)
    fields = list(dict.fromkeys(k for p in points for k in p.values))
    if not fields:
        raise ConfigError("experiment", f"{experiment!r} has no swept unit with finished runs to draw")
    keys = dict.fromkeys(_line_key(p, f) for f in fields for p in points if f in p.values)
    order = {key: k for k, key in enumerate(keys)}
    colour = colours([*keys, *(p.label for p in points if not p.values)])
    optimum = stored_optimum(store, experiment)
    fig = _new_figure(max(6.4, 5.2 * len(fields)), 5.4)
    axes = fig.subplots(1, len(fields), squeeze=False, sharey=True)[0]
    for ax, field in zip(axes, fields, strict=True):
        _sweep_panel(ax, field, points, colour, order)
        if optimum is not None and optimum.expected_return is not None:
            _optimum_line(ax, optimum.expected_return, optimum)
    span = " / ".join(f"{a}-{b}" for a, b in sorted({p.window for p in points}))
    axes[0].set_ylabel(
        f"mean total score of episodes {span}\n(the last {LAST_EPISODES}; error bars: ± 1 s.e. over seeds)"
    )
    fig.suptitle(f"{experiment}: score against the swept values ({_seeds_text(points)})")
    _figure_legend(fig, axes, below=True)
    return fig


def sweep_figure(store: ResultsStore, experiment: str, out_dir: str | Path) -> list[Path]:
    """The score of each unit of the sweep ``experiment`` against its swept value (:func:`sweep_data`: the mean of
    its last 10 episodes, the report's window, with error bars of ± 1 standard error over seeds), one panel per
    swept option and one line per agent (and values of its other swept options); numbers on a numeric axis (log
    where they span a decade), other values as categories; a unit that sweeps nothing as a horizontal band, and
    the task's optimum return (:func:`task_figure`) as a line. Written as ``<experiment>-sweep``.

    Raises:
        ConfigError: ``field="experiment"`` where no swept unit of ``experiment`` has finished runs.
    """
    with _style():
        return _save(_draw_sweep(store, experiment), out_dir, _stem(experiment) + "-sweep")


# ---------------------------------------------------------------------------------------------- all


def draw_all(
    store: ResultsStore, out_dir: str | Path, *, mazes: Mapping[str, tuple[Maze, int | None]]
) -> dict[str, list[Path]]:
    """Every figure ``store`` supports, into ``out_dir``: ``performance:<experiment>`` for each experiment with
    episodes (not the e sweeps, ``paper/e-sweep...``), ``e-sweep`` if there are e sweeps, ``sweep:<experiment>`` for
    each other experiment with swept units (:func:`sweep_figure`), ``learned-c:<experiment>`` for each experiment
    named ``...learned-c`` with stored preferences (on ``mazes[env]``, else the packaged maze),
    ``complexity:<experiment>`` for each experiment with timings, ``tasks:<task>`` for the experiments on other
    tasks (grouped by task), and ``maze:<name>`` for each entry ``name -> (maze, goal)`` of ``mazes``.
    Returns ``{figure key: paths written}``."""
    from ..envs.maze import MAZE_NAMES, load_maze

    out: dict[str, list[Path]] = {}
    names = store.experiments()
    run = [n for n in names if store.episodes(n)]
    sweeps = [n for n in run if n.startswith(_E_SWEEP)]
    for name in run:
        if not name.startswith(_E_SWEEP):
            out[f"performance:{name}"] = performance_figure(store, name, out_dir)
    if sweeps:
        out["e-sweep"] = e_sweep_figure(store, sweeps, out_dir)
    for name in run:
        if not name.startswith(_E_SWEEP) and any(p.values for p in sweep_data(store, name)):
            out[f"sweep:{name}"] = sweep_figure(store, name, out_dir)
    for name in names:
        env = (store.experiment_config(name) or {}).get("env")
        has_c = any(store.preferences(name, agent) for agent in ("dpefe", "aif-t1"))
        if name.endswith("learned-c") and has_c and (env in mazes or env in MAZE_NAMES):
            maze = mazes[env][0] if env in mazes else load_maze(env)
            out[f"learned-c:{name}"] = learned_c_figure(store, name, out_dir, maze=maze)
    for name in dict.fromkeys([*names, COMPLEXITY]):
        if store.timings(name):
            out[f"complexity:{name}"] = complexity_figure(store, name, out_dir)
    for task, group in _task_groups(store, run).items():
        out[f"tasks:{task}"] = task_figure(store, group, out_dir, task)
    for name, (maze, goal) in mazes.items():
        out[f"maze:{name}"] = maze_figure(maze, out_dir, goal=goal)
    return out


def _task_groups(store: ResultsStore, names: Iterable[str]) -> dict[str, list[str]]:
    """The experiments on tasks other than the mazes, grouped by task (their true- and learned-model runs)."""
    from ..envs.maze import MAZE_NAMES

    groups: dict[str, list[str]] = {}
    for name in names:
        env = (store.experiment_config(name) or {}).get("env")
        if env is not None and env not in MAZE_NAMES:
            task = re.sub(r"-(true|learned)-model$", "", name)
            groups.setdefault(task, []).append(name)
    return groups
