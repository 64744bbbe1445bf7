"""Pictures of a task's world as RGB arrays (``[H, W, 3]`` uint8, Gymnasium's ``render_mode="rgb_array"``), drawn
with numpy: the world is a small grid of coloured cells, each state sits in one cell, and the agent is a disc in
the cell of its state.

A :class:`TaskPicture` says how: the cells' colours (one set per scene, so that a hidden context can be drawn, as
the T-maze's paying arm), the cell of each state, and the names of the cells, states, observations and actions
that figures print. :func:`maze_picture` is the grid worlds' (walls, free cells and the goal);
:func:`states_picture` draws any task's states as a square block of cells.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .. import checks
from ..errors import ConfigError
from .maze import Maze

__all__ = [
    "TaskPicture",
    "maze_picture",
    "states_picture",
    "WALL",
    "FREE",
    "BORDER",
    "GOAL",
    "FAILURE",
    "CUE",
    "AGENT",
    "hex_colour",
]

#: The colours of the pictures (RGB), those of the figures' mazes.
WALL, FREE, BORDER = (90, 90, 90), (247, 247, 247), (200, 200, 200)
GOAL, FAILURE, CUE, AGENT = (120, 198, 121), (239, 138, 98), (253, 208, 99), (31, 119, 180)
#: The side of a cell in pixels: the picture's longer side is about this, and a cell at least 8 pixels.
_PICTURE_PIXELS = 384


def hex_colour(rgb: Sequence[int]) -> str:
    """``(r, g, b)`` as ``"#rrggbb"`` (for matplotlib)."""
    return "#" + "".join(f"{int(x):02x}" for x in rgb)


@dataclass(frozen=True, eq=False)
class TaskPicture:
    """How a task's world is drawn: each state in a cell of a ``rows x cols`` grid.

    Attributes:
        scenes: ``[K, rows, cols, 3]`` uint8, the cells' colours in each of ``K`` scenes.
        scene: ``[S]`` the scene drawn while the world is in each state.
        cells: ``[S, 2]`` the ``(row, col)`` of each state's cell (states may share one: the T-maze's contexts).
        labels: ``[rows, cols]`` the name written in each cell by figures (``""``: none), or None.
        state_names, observation_names, action_names: ``[S]``, ``[O]``, ``[U]`` names for figures, or None (the
            indices).
    """

    scenes: np.ndarray
    scene: np.ndarray
    cells: np.ndarray
    labels: np.ndarray | None = None
    state_names: tuple[str, ...] | None = None
    observation_names: tuple[str, ...] | None = None
    action_names: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        scenes = np.asarray(self.scenes)
        if scenes.ndim != 4 or scenes.shape[-1] != 3 or scenes.dtype != np.uint8 or 0 in scenes.shape:
            raise ConfigError("scenes", f"expected uint8 colours [K, rows, cols, 3], got {scenes.dtype} {scenes.shape}")
        cells, scene = np.asarray(self.cells), np.asarray(self.scene)
        rows, cols = scenes.shape[1:3]
        if cells.ndim != 2 or cells.shape[1] != 2 or scene.shape != (cells.shape[0],):
            raise ConfigError("cells", f"expected cells [S, 2] and scene [S], got {cells.shape} and {scene.shape}")
        inside = (cells >= 0).all() and (cells[:, 0] < rows).all() and (cells[:, 1] < cols).all()
        if not inside or not ((scene >= 0) & (scene < scenes.shape[0])).all():
            raise ConfigError("cells", f"every state needs a cell of the {rows}x{cols} grid and one of its scenes")
        if self.labels is not None and np.shape(self.labels) != (rows, cols):
            raise ConfigError("labels", f"expected [rows, cols] = ({rows}, {cols}), got {np.shape(self.labels)}")
        if self.state_names is not None and len(self.state_names) != cells.shape[0]:
            raise ConfigError("state_names", f"expected {cells.shape[0]} names, got {len(self.state_names)}")
        for name, value in (("scenes", scenes), ("scene", scene.astype(np.int64)), ("cells", cells.astype(np.int64))):
            value = np.array(value)
            value.setflags(write=False)
            checks.settle(self, name, value)

    @property
    def shape(self) -> tuple[int, int]:
        """``(rows, cols)`` of the grid."""
        return int(self.scenes.shape[1]), int(self.scenes.shape[2])

    def colours(self, state: int | None) -> np.ndarray:
        """``[rows, cols, 3]`` uint8, the cells' colours while the world is in ``state`` (None: the first scene)."""
        return self.scenes[0 if state is None else int(self.scene[state])]

    def image(self, state: int | None, *, cell: int | None = None) -> np.ndarray:
        """``[rows * cell, cols * cell, 3]`` uint8: the world in ``state`` with the agent as a disc in its cell
        (None: no agent), cells ``cell`` pixels wide (default: the longer side about 384 pixels) with a 1-pixel
        border."""
        rows, cols = self.shape
        cell = max(8, _PICTURE_PIXELS // max(rows, cols)) if cell is None else int(cell)
        image = np.repeat(np.repeat(self.colours(state), cell, axis=0), cell, axis=1)
        image[::cell, :], image[-1, :] = BORDER, BORDER
        image[:, ::cell], image[:, -1] = BORDER, BORDER
        if state is not None:
            r, c = self.cells[state]
            y, x = np.mgrid[0:cell, 0:cell] + 0.5 - cell / 2
            block = image[r * cell : (r + 1) * cell, c * cell : (c + 1) * cell]
            block[y**2 + x**2 <= (0.35 * cell) ** 2] = AGENT
        return image


def maze_picture(maze: Maze, goal: int | None, *, action_names: tuple[str, ...] | None = None) -> TaskPicture:
    """A grid world: walls and free cells, the ``goal`` state's cell green; state ``s`` in its free cell."""
    colours = np.empty((*maze.shape, 3), dtype=np.uint8)
    colours[maze.walls], colours[~maze.walls] = WALL, FREE
    if goal is not None:
        colours[maze.cell_of(int(goal))] = GOAL
    cells = maze.free_cells
    return TaskPicture(colours[None], np.zeros(len(cells), dtype=np.int64), cells, action_names=action_names)


def states_picture(goals: np.ndarray, failures: np.ndarray) -> TaskPicture:
    """Any task's ``S`` states as a block of ``ceil(sqrt(S))`` columns in index order: ``goals [S]`` (bool) green,
    ``failures [S]`` (bool) red, the other states light, the unused cells of the last row as walls."""
    S = len(goals)
    cols = int(np.ceil(np.sqrt(S)))
    rows = -(-S // cols)
    colours = np.empty((rows * cols, 3), dtype=np.uint8)
    colours[:] = WALL
    colours[:S] = FREE
    colours[:S][np.asarray(failures, dtype=bool)] = FAILURE
    colours[:S][np.asarray(goals, dtype=bool)] = GOAL
    cells = np.stack(np.divmod(np.arange(S), cols), axis=1)
    return TaskPicture(colours.reshape(1, rows, cols, 3), np.zeros(S, dtype=np.int64), cells)
