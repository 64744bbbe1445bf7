"""Pictures of one traced episode: an animation (GIF, :func:`write_animation`) and a strip of a few of its frames
(PNG, :func:`frame_strip`).

A frame is one decision of a :class:`~dpefe.Trace`, drawn in panels side by side under a title line (experiment,
agent, seed; episode, step, action, reward, horizon left):

- **world**: the task's picture (:mod:`dpefe._src.envs.picture`; a maze's walls, free cells and the episode's goal
  in green; the T-maze's arms, the paying one green, and its cue) with the agent at its true state (blue disc) and
  its path so far; on a maze, the cell observed (black cross) where it is not the true one. A task without a
  picture (a Gymnasium id) has no world panel; its true state is marked in the belief panel.
- **belief** ``q(s)``: on a maze a heat map over its cells on a log colour scale (``1e-4 .. 1``; a belief of exactly
  0 is left light, one below ``1e-4`` drawn as ``1e-4``), the true state circled; elsewhere bars over the states,
  the true state's marked with a triangle.
- **preference** ``C(o)`` (the maze's observations are its cells): the same, on a log colour scale fixed over the
  episode (bars elsewhere).
- **decision**: per action its expected free energy ``G`` and its terms ``risk + ambiguity - novelty + future``
  (the first step's terms and the rest of the plan, :mod:`dpefe._src.planning.terms`) as bars side by side with
  their total (black), on a symmetric log scale fixed over the episode; under each action its probability and
  ``G``; the action taken shaded. For agents without expected free energy: the action values (Q-learning, Dyna-Q)
  or the action distribution (random).

An agent without a belief (the Q-learners, random) has no belief and preference panels.

Long episodes are subsampled: an animation shows at most ``max_frames`` (default 200) decisions, evenly spaced,
always the first and the last (:func:`frame_steps`), so that its time and size are bounded whatever the episode's
length (200 frames of the 31x31 maze: about 40 s, 2 MB, and 1.5 MB of memory per frame while the GIF is
written; docs/tracing.md). Figures are drawn on :class:`matplotlib.figure.Figure` objects with the Agg canvas,
never pyplot; each file is written under a temporary name in its directory and then moved into place, so that a
file there before is replaced whole or not at all.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import scipy.sparse as sp

from .. import checks
from ..envs.grid import GridTask
from ..envs.picture import AGENT, WALL, TaskPicture, hex_colour, maze_picture
from ..envs.rules import ACTION_NAMES
from ..envs.tabular import TabularTask
from ..errors import ConfigError
from .files import replacing
from .trace import Trace

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure, SubFigure

__all__ = ["write_animation", "frame_strip", "frame_steps", "MAX_FRAMES", "BELIEF_FLOOR"]

#: The most frames an animation shows (see :func:`frame_steps`).
MAX_FRAMES = 200
#: The lowest belief the heat maps tell apart; smaller nonzero beliefs are drawn in its colour.
BELIEF_FLOOR = 1e-4
#: The EFE terms as the decision panel draws them: (field, sign, label, colour); they add up to ``efe``.
_TERMS = (
    ("risk", 1.0, "risk", "#d62728"),
    ("ambiguity", 1.0, "ambiguity", "#ff7f0e"),
    ("novelty", -1.0, "\u2212novelty", "#2ca02c"),
    ("future", 1.0, "future", "#9467bd"),
)
_STYLE = {
    "font.size": 9,
    "axes.titlesize": 10,
    "axes.titlelocation": "left",
    "legend.fontsize": 8,
    "xtick.labelsize": 8,
    "ytick.labelsize": 8,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "legend.frameon": False,
}
#: The height of a frame, in inches; panels are as wide as their content needs, the frame at least _MIN_WIDTH.
_FRAME_HEIGHT, _MIN_WIDTH = 3.4, 7.0
#: Characters of the title line an inch holds; a longer title is broken in two.
_TITLE_CHARS_PER_INCH = 12
#: Above this many states (or observations), the bars are drawn as one filled outline.
_MOST_BARS = 60


def frame_steps(n: int, max_frames: int = MAX_FRAMES) -> np.ndarray:
    """The decisions (``0..n-1``) a picture of ``n`` decisions shows: all of them when ``n <= max_frames``, else
    ``max_frames`` evenly spaced ones, the first and the last among them. Returns ``[F]`` int, increasing."""
    n = checks.whole_number("n", n, low=1)
    max_frames = checks.whole_number("max_frames", max_frames, low=2)
    return np.unique(np.round(np.linspace(0, n - 1, min(n, max_frames))).astype(np.int64))


def write_animation(
    trace: Trace, task: Any, path: str | Path, *, max_frames: int = MAX_FRAMES, fps: float = 4.0, dpi: int = 80
) -> Path:
    """Write an animated GIF of the one episode of ``trace`` on ``task`` to ``path`` (replaced whole, atomically)
    with matplotlib's ``PillowWriter``, a frame per decision shown (at most ``max_frames``, evenly spaced, the
    first and the last always; :func:`frame_steps`), ``fps`` frames a second. Returns the path written.

    Args:
        trace: a trace of one episode (``trace.of_episode(k)`` picks one of several).
        task: the task traced (``experiment.task()``): a :class:`~dpefe.GridTask`, a
            :class:`~dpefe.TabularTask` or any other task (drawn without a world panel).
    Raises:
        ConfigError: for a trace of other than one episode, one of another task's size, or a path that cannot be
            written (a file there before is then unchanged).
    """
    from matplotlib.animation import PillowWriter

    _check(trace, task)
    steps = frame_steps(len(trace), max_frames)
    fps = checks.positive("fps", fps)
    path = Path(path)
    with _style():
        fig = _new_figure(_Frame.width(trace, task))
        frame = _Frame(fig, trace, task)
        writer = PillowWriter(fps=fps)
        # PillowWriter names the image format by the file's extension, which the temporary name hides
        with replacing(path, field="out") as tmp, tempfile.TemporaryDirectory(dir=tmp.parent, prefix=tmp.name) as work:
            gif = Path(work) / "animation.gif"
            frame.show(int(steps[0]))
            fig.draw_without_rendering()  # the panels stay where the first frame's layout puts them
            fig.set_layout_engine(None)
            with writer.saving(fig, str(gif), dpi):
                for i in steps:
                    frame.show(int(i))
                    writer.grab_frame()
            os.replace(gif, tmp)
    return path


def frame_strip(trace: Trace, task: Any, path: str | Path, *, frames: int = 4, dpi: int = 120) -> Path:
    """Write a PNG of ``frames`` frames of the one episode of ``trace`` on ``task`` (evenly spaced, the first and
    the last among them; fewer in a shorter episode), one under the other, to ``path`` (replaced whole,
    atomically). Returns the path written. Raises as :func:`write_animation`."""
    _check(trace, task)
    steps = frame_steps(len(trace), checks.whole_number("frames", frames, low=2))
    path = Path(path)
    with _style():
        fig = _new_figure(_Frame.width(trace, task), rows=len(steps))
        rows = [fig] if len(steps) == 1 else fig.subfigures(len(steps), 1)
        for row, i in zip(rows, steps, strict=True):
            _Frame(row, trace, task).show(int(i))
        with replacing(path, field="out") as tmp:
            fig.savefig(tmp, format="png", dpi=dpi)
    return path


def _check(trace: Trace, task: Any) -> None:
    if not isinstance(trace, Trace):
        raise ConfigError("trace", f"expected a Trace, got {type(trace).__name__}")
    recorded = list(trace.meta.get("recorded", []))
    if len(recorded) != 1 or len(trace) == 0:
        raise ConfigError("trace", f"expected the decisions of one episode, got episodes {recorded} "
                          f"({len(trace)} decisions); trace.of_episode(k) picks one")  # fmt: skip
    sizes = {"num_states": task.num_states, "num_actions": task.num_actions}
    for key, size in sizes.items():
        if trace.meta.get(key, size) != size:
            raise ConfigError("task", f"the trace has {key} {trace.meta[key]}; the task {task.name} has {size}")
    if np.any(trace.state >= task.num_states) or np.any(trace.action >= task.num_actions):
        raise ConfigError("task", f"the trace's states or actions are outside those of the task {task.name}")


def _style():
    import matplotlib

    return matplotlib.rc_context(_STYLE)


def _new_figure(width: float, *, rows: int = 1) -> Figure:
    from matplotlib.figure import Figure

    return Figure(figsize=(width, _FRAME_HEIGHT * rows), layout="constrained")


def _row(values: np.ndarray | sp.csr_array, i: int) -> np.ndarray:
    """Row ``i`` of a dense or sparse ``[n, K]`` array, dense ``[K]``."""
    if sp.issparse(values):
        return values[[i]].toarray()[0]
    return np.asarray(values[i], dtype=float)


def _picture(task: Any, goal: int | None) -> TaskPicture | None:
    if isinstance(task, GridTask):
        return maze_picture(task.maze, task.goal if goal is None else goal, action_names=ACTION_NAMES)
    if isinstance(task, TabularTask):
        return task.drawing()
    return None


class _Frame:
    """The panels of one frame on a figure (or a subfigure of a strip); :meth:`show` draws decision ``i``."""

    def __init__(self, fig: Figure | SubFigure, trace: Trace, task: Any) -> None:
        self.fig, self.trace, self.task_name = fig, trace, task.name
        row = trace.episodes[0] if trace.episodes else None
        self.picture = _picture(task, None if row is None else row.goal)
        self.maze = task.maze if isinstance(task, GridTask) else None
        names = None if self.picture is None else self.picture.action_names
        self.action_names = names or tuple(str(u) for u in range(task.num_actions))
        kinds = self.kinds(trace, task)
        axes = fig.subplots(1, len(kinds), width_ratios=[w for _, w in kinds], squeeze=False)[0]
        self.panels = [_PANELS[kind](self, ax) for (kind, _), ax in zip(kinds, axes, strict=True)]
        self.title = fig.suptitle("", x=0.01, ha="left", fontsize=10)
        # every frame has the lines of the longest title, the last decision's: the layout holds for all
        longest = sum(len(part) + 3 for part in self._title_parts(len(trace) - 1))
        self.two_lines = longest > _TITLE_CHARS_PER_INCH * fig.get_figure(root=True).get_figwidth()

    @staticmethod
    def kinds(trace: Trace, task: Any) -> list[tuple[str, float]]:
        """The panels and their widths (inches) for ``trace`` on ``task``."""
        on_maze = isinstance(task, GridTask)
        rows, cols = task.maze.shape if on_maze else (1, 1)
        square = 2.7 * min(1.0, cols / rows)
        kinds = [] if _picture(task, None) is None else [("world", square if on_maze else 3.0)]
        if trace.belief is not None:
            many = max(task.num_states, task.num_observations) > 12
            kinds += [("belief", square + 0.7), ("preference", square + 0.7)] if on_maze else [
                ("belief", 4.2 if many else 3.4), ("preference", 4.2 if many else 3.0)]  # fmt: skip
        return [*kinds, ("decision", 1.2 + 0.75 * task.num_actions)]

    @classmethod
    def width(cls, trace: Trace, task: Any) -> float:
        """The frame's width in inches: its panels', and room for the title line."""
        return max(sum(w for _, w in cls.kinds(trace, task)) + 0.3, _MIN_WIDTH)

    def show(self, i: int) -> None:
        for panel in self.panels:
            panel.show(i)
        parts = self._title_parts(i)
        self.title.set_text(parts[0] + ":  " + ",  ".join(parts[1:4]) + (",\n" if self.two_lines else ",  ")
                            + ",  ".join(parts[4:]))  # fmt: skip

    def _title_parts(self, i: int) -> list[str]:
        t, meta = self.trace, self.trace.meta
        who = f"{meta.get('experiment', self.task_name)} \u00b7 {meta.get('unit', meta.get('agent', ''))}"
        parts = [f"{who} \u00b7 seed {meta.get('seed', -1)}", f"episode {int(t.episode[i])}",
                 f"step {int(t.t[i]) + 1} of {len(t)}", f"action {self.action_names[int(t.action[i])]}",
                 f"reward {float(t.reward[i]):+.3g}"]  # fmt: skip
        if t.horizon is not None:
            parts.append(f"horizon left {int(t.horizon[i])}")
        if i == len(t) - 1 and t.episodes:
            row = t.episodes[0]
            parts.append(f"then the episode ends: {'goal reached' if row.reached_goal else 'goal not reached'}, "
                         f"score {row.score:.3g}")  # fmt: skip
        return parts


class _World:
    """The task's picture with the agent at its true state, its path so far and (on a maze) the observed cell."""

    def __init__(self, frame: _Frame, ax: Axes) -> None:
        self.frame, self.ax = frame, ax
        picture = frame.picture
        rows, cols = picture.shape
        self.image = ax.imshow(picture.colours(None), interpolation="nearest")
        ax.hlines(np.arange(-0.5, rows), -0.5, cols - 0.5, colors="#c8c8c8", linewidth=0.4)
        ax.vlines(np.arange(-0.5, cols), -0.5, rows - 0.5, colors="#c8c8c8", linewidth=0.4)
        if picture.labels is not None:
            for (r, c), text in np.ndenumerate(picture.labels):
                if text:
                    ax.text(c, r - 0.42, text, ha="center", va="top", fontsize=8, color="0.25")
        size = max(4.5, 120.0 / max(rows, cols))
        (self.path,) = ax.plot([], [], color=hex_colour(AGENT), alpha=0.6, linewidth=max(1.2, size / 4))
        (self.seen,) = ax.plot([], [], "x", color="black", markersize=size * 0.8, markeredgewidth=1.2)
        (self.agent,) = ax.plot([], [], "o", color=hex_colour(AGENT), markersize=size, markeredgecolor="white")
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_xlim(-0.5, cols - 0.5)
        ax.set_ylim(rows - 0.5, -0.5)
        for side in ax.spines.values():
            side.set_visible(False)
        ax.set_title("world (blue: agent" + (", \u00d7: observed)" if frame.maze is not None else ")"))

    def show(self, i: int) -> None:
        t, picture = self.frame.trace, self.frame.picture
        state = int(t.state[i])
        known = state >= 0
        self.image.set_data(picture.colours(state if known else None))
        visited = t.state[: i + 1]
        r, c = picture.cells[visited[visited >= 0]].T if known else (np.zeros(0), np.zeros(0))
        self.path.set_data(c, r)
        self.agent.set_data(c[-1:], r[-1:])
        observed = int(t.observation[i])
        if self.frame.maze is not None and observed != state:
            orow, ocol = picture.cells[observed]
            self.seen.set_data([ocol], [orow])
        else:
            self.seen.set_data([], [])


class _MazeHeat:
    """A belief or preference heat map over a maze's cells (walls dark grey), on a log colour scale."""

    def __init__(self, frame: _Frame, ax: Axes, field: str) -> None:
        import matplotlib
        from matplotlib.colors import ListedColormap, LogNorm

        self.frame, self.ax, self.field = frame, ax, field
        maze = frame.maze
        values = getattr(frame.trace, field)
        if field == "belief":
            low, high, cmap = BELIEF_FLOOR, 1.0, "viridis"
        else:
            high = float(np.max(values))
            positive = values[values > 0]
            low = max(float(positive.min()) if positive.size else high, high * 1e-6, 1e-300)
            high, cmap = max(high, low * 10), "YlOrRd"
        self.low = low
        colours = matplotlib.colormaps[cmap].with_extremes(under="#f7f7f7")
        ax.imshow(np.where(maze.walls, 1.0, np.nan), cmap=ListedColormap([hex_colour(WALL)]), vmin=0, vmax=1,
                  interpolation="nearest")  # fmt: skip
        self.grid = np.full(maze.shape, np.nan)
        self.image = ax.imshow(self.grid, cmap=colours, norm=LogNorm(vmin=low, vmax=high), interpolation="nearest")
        size = max(4.5, 120.0 / max(maze.shape))
        (self.truth,) = ax.plot([], [], "o", markersize=size * 1.3, markerfacecolor="none", markeredgecolor="white",
                                markeredgewidth=1.2)  # fmt: skip
        ax.set_xticks([])
        ax.set_yticks([])
        for side in ax.spines.values():
            side.set_visible(False)
        bar = frame.fig.colorbar(self.image, ax=ax, shrink=0.85, pad=0.02, extend="min")
        bar.ax.minorticks_off()
        bar.ax.yaxis.set_major_formatter(_plain_powers)
        bar.set_label("q(s), log scale (light: 0)" if field == "belief" else "C(o), log scale", fontsize=8)
        ax.set_title(_panel_title(field, None))

    def show(self, i: int) -> None:
        values = _row(getattr(self.frame.trace, self.field), i)
        # exact zeros fall below the scale (drawn light); tiny beliefs are drawn at its floor
        shown = np.where(values > 0, np.maximum(values, self.low), self.low / 10)
        rows, cols = self.frame.maze.free_cells.T
        self.grid[rows, cols] = shown
        self.image.set_data(self.grid)
        self.ax.set_title(_panel_title(self.field, values))
        state = int(self.frame.trace.state[i])
        if self.field == "belief" and state >= 0:
            r, c = self.frame.maze.cell_of(state)
            self.truth.set_data([c], [r])
        else:
            self.truth.set_data([], [])


class _Bars:
    """A belief over states or a preference over observations as bars (the true state's marked with a triangle);
    above ``_MOST_BARS`` of them, as one filled outline."""

    def __init__(self, frame: _Frame, ax: Axes, field: str) -> None:
        self.frame, self.ax, self.field = frame, ax, field
        values = getattr(frame.trace, field)
        picture = frame.picture
        names = None
        if picture is not None:
            names = picture.state_names if field == "belief" else picture.observation_names
        k = values.shape[1]
        colour = "#1f77b4" if field == "belief" else "#b5651d"
        if k <= _MOST_BARS:
            self.bars = ax.bar(np.arange(k), np.zeros(k), color=colour, width=0.8)
        else:
            self.bars = ax.stairs(np.zeros(k), np.arange(k + 1) - 0.5, fill=True, color=colour)
        (self.truth,) = ax.plot([], [], "v", color="black", markersize=6)
        top = 1.1 * (1.0 if field == "belief" else float(np.max(values)))  # room for the true state's mark
        ax.set_ylim(0, top or 1.0)
        ax.set_xlim(-0.6, k - 0.4)
        ax.grid(True, axis="y", alpha=0.3)
        if names is not None and k <= 30:
            ax.set_xticks(np.arange(k), names, rotation=40, ha="right", rotation_mode="anchor", fontsize=7)
        else:
            ax.set_xlabel("state" if field == "belief" else "observation")
        ax.set_title(_panel_title(field, None, mark="\u25bc"))

    def show(self, i: int) -> None:
        from matplotlib.container import BarContainer

        values = _row(getattr(self.frame.trace, self.field), i)
        self.ax.set_title(_panel_title(self.field, values, mark="\u25bc"))
        if isinstance(self.bars, BarContainer):
            for bar, v in zip(self.bars, values, strict=True):
                bar.set_height(v)
        else:
            self.bars.set_data(values)
        state = int(self.frame.trace.state[i])
        if self.field == "belief" and state >= 0:
            self.truth.set_data([state], [values[state] + 0.04 * self.ax.get_ylim()[1]])
        else:
            self.truth.set_data([], [])


class _Decision:
    """Per action: the EFE terms and their total, or the action values, or the action distribution."""

    def __init__(self, frame: _Frame, ax: Axes) -> None:
        self.frame, self.ax = frame, ax
        t = frame.trace
        U = len(frame.action_names)
        self.kind = "efe" if t.efe is not None else "values" if t.values is not None else "probabilities"
        x = np.arange(U)
        self.shade = [ax.axvspan(u - 0.48, u + 0.48, color="#fff2b2", zorder=0, visible=False) for u in range(U)]
        if self.kind == "efe":
            width = 0.8 / (len(_TERMS) + 1)
            offsets = (np.arange(len(_TERMS) + 1) - len(_TERMS) / 2) * width
            self.bars = [ax.bar(x + dx, np.zeros(U), width, color=colour, label=label)
                         for dx, (_, _, label, colour) in zip(offsets, _TERMS, strict=False)]  # fmt: skip
            self.bars.append(ax.bar(x + offsets[-1], np.zeros(U), width, color="black", label="efe (total)"))
            ax.set_yscale("symlog", linthresh=1.0)
            ax.minorticks_off()
            ax.yaxis.set_major_formatter(lambda v, _: f"{v:g}")
            ax.legend(loc="upper center", ncols=5, fontsize=7, bbox_to_anchor=(0.5, -0.3), handlelength=1.0,
                      columnspacing=0.8)  # fmt: skip
            ax.set_title("expected free energy by action (nats, symlog)")
        else:
            self.bars = [ax.bar(x, np.zeros(U), 0.6, color="#1f77b4")]
            label = "action value Q(o, u)" if self.kind == "values" else "p(u)"
            ax.set_ylabel(label)
            ax.set_title("action values" if self.kind == "values" else "action distribution")
        ax.axhline(0.0, color="0.4", linewidth=0.6)
        ax.grid(True, axis="y", alpha=0.3)
        ax.set_xlim(-0.5, U - 0.5)
        box = {"facecolor": "white", "edgecolor": "0.6", "boxstyle": "round"}
        self.note = ax.text(0.5, 0.5, "", transform=ax.transAxes, ha="center", va="center", bbox=box, visible=False)
        ax.set_ylim(*self.limits())

    def limits(self) -> tuple[float, float]:
        """The y-axis of the whole episode, so that bars compare across frames and the layout holds for all."""
        every = np.concatenate([np.ravel(h) for h in self.heights(slice(None))] + [np.zeros(1)])
        low, high = float(np.min(every[np.isfinite(every)])), float(np.max(every[np.isfinite(every)]))
        if high <= low:
            return low - 1.0, high + 1.0
        if self.kind == "efe":  # half as far again as the farthest bar, on the symmetric log scale
            return 1.5 * min(low, 0.0), 1.5 * max(high, 0.0)
        pad = 0.08 * (high - low)
        return low - pad, high + pad

    def heights(self, i: int | slice) -> list[np.ndarray]:
        """The bars' heights at decision ``i`` (``[U]`` each; ``[n, U]`` for a slice), in the order drawn."""
        t = self.frame.trace
        if self.kind == "efe":
            terms = [sign * np.asarray(getattr(t, name)[i], dtype=float) for name, sign, _, _ in _TERMS]
            return [*terms, np.asarray(t.efe[i], dtype=float)]
        return [np.asarray((t.values if self.kind == "values" else t.probabilities)[i], dtype=float)]

    def show(self, i: int) -> None:
        t = self.frame.trace
        heights = self.heights(i)
        planless = self.kind == "efe" and bool(np.all(np.isnan(heights[-1])))
        for bars, h in zip(self.bars, heights, strict=True):
            for bar, v in zip(bars, np.nan_to_num(h), strict=True):
                bar.set_height(v)
        for u, shade in enumerate(self.shade):
            shade.set_visible(u == int(t.action[i]))
        self.note.set_text("acted without a plan" if planless else "")
        self.note.set_visible(planless)
        labels = [f"{name}\np = {q:.2f}" for name, q in zip(self.frame.action_names, t.probabilities[i], strict=True)]
        if self.kind == "efe" and not planless:
            labels = [f"{text}\nG = {g:.4g}" for text, g in zip(labels, heights[-1], strict=True)]
        self.ax.set_xticks(np.arange(len(labels)), labels)


def _panel_title(field: str, values: np.ndarray | None, *, mark: str = "circle") -> str:
    """The title of a belief or preference panel; a preference equal everywhere says so."""
    if field == "belief":
        return f"belief q(s) ({mark}: true state)"
    uniform = values is not None and np.ptp(values) <= 1e-12 * np.max(values)
    return "preference C(o): uniform" if uniform else "preference C(o)"


def _plain_powers(v: float, _: int) -> str:
    """A power of ten as ``1e-4`` (no mathtext, which is slow to lay out on every frame)."""
    return f"1e{round(np.log10(v)):d}" if v > 0 else f"{v:g}"


_PANELS = {
    "world": _World,
    "belief": lambda frame, ax: (_MazeHeat if frame.maze is not None else _Bars)(frame, ax, "belief"),
    "preference": lambda frame, ax: (_MazeHeat if frame.maze is not None else _Bars)(frame, ax, "preference"),
    "decision": _Decision,
}
