"""Mazes: a grid of walls and free cells, and the numbering of the free cells as states.

A maze is a boolean array ``walls [rows, cols]`` (``True`` = wall). Its states are its free cells, numbered
``0..S-1`` in row-major order (row by row, left to right), which is the numbering of the paper's published
code.

The paper's three mazes ship as package data (``1`` wall, ``0`` free cell, whitespace-separated):

============  ==========  =====================================================
name          free cells  the paper's wording
============  ==========  =====================================================
maze-11x11    50          "100 states, 50 valid"
maze-21x21    209         the paper says 204
maze-31x31    470         the paper says 497
============  ==========  =====================================================

The counts are those of the files published with the paper's code, which its simulations used.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from functools import cached_property
from importlib import resources
from pathlib import Path

import numpy as np

from .. import checks
from ..errors import ConfigError

__all__ = ["Maze", "load_maze", "MAZE_NAMES"]

#: The names of the mazes shipped with the package (``load_maze`` also accepts ``"11x11"`` etc.).
MAZE_NAMES: tuple[str, ...] = ("maze-11x11", "maze-21x21", "maze-31x31")


def _readonly(x: np.ndarray) -> np.ndarray:
    x.setflags(write=False)
    return x


@dataclass(frozen=True, eq=False, repr=False)
class Maze:
    """A maze: ``walls [rows, cols]`` bool (``True`` = wall) and a ``name``.

    States are the free cells in row-major order. The array is copied and made read-only, so a ``Maze`` is
    immutable and hashable (equal when the names and the walls are equal).
    """

    walls: np.ndarray
    name: str = "custom"

    def __post_init__(self) -> None:
        walls = np.asarray(self.walls)
        if walls.ndim != 2 or walls.size == 0:
            raise ConfigError("walls", f"expected a non-empty 2-D array [rows, cols], got shape {walls.shape}")
        if walls.dtype != bool:
            if not np.issubdtype(walls.dtype, np.number) or not np.all((walls == 0) | (walls == 1)):
                raise ConfigError("walls", "expected booleans or 0/1 values (1 = wall, 0 = free cell)")
        walls = _readonly(np.array(walls, dtype=bool))
        if walls.all():
            raise ConfigError("walls", f"maze '{self.name}' has no free cell")
        checks.settle(self, "walls", walls)
        checks.settle(self, "name", str(self.name))
        checks.settle(self, "_hash", hash((self.name, walls.shape, walls.tobytes())))

    # -- construction -------------------------------------------------------------------------------------

    @classmethod
    def from_text(cls, text: str, name: str = "custom") -> Maze:
        """Parse whitespace-separated ``0``/``1`` rows (``1`` wall, ``0`` free); blank lines are ignored."""
        rows: list[list[bool]] = []
        for lineno, line in enumerate(text.splitlines(), start=1):
            tokens = line.split()
            if not tokens:
                continue
            bad = [t for t in tokens if t not in ("0", "1")]
            if bad:
                raise ConfigError(
                    "maze", f"'{name}' line {lineno}: expected only 0 (free) and 1 (wall), found {bad[0]!r}"
                )
            if rows and len(tokens) != len(rows[0]):
                raise ConfigError(
                    "maze",
                    f"'{name}' line {lineno}: ragged rows, {len(tokens)} cells where the first row has {len(rows[0])}",
                )
            rows.append([t == "1" for t in tokens])
        if not rows:
            raise ConfigError("maze", f"'{name}': no rows of 0/1 cells")
        walls = np.array(rows, dtype=bool)
        if walls.all():
            raise ConfigError("maze", f"'{name}' has no free cell (every cell is 1)")
        return cls(walls, name)

    @classmethod
    def from_file(cls, path: str | Path) -> Maze:
        """Read a maze file (see :meth:`from_text`); the maze is named after the file's stem."""
        path = Path(path)
        try:
            text = path.read_text()
        except OSError as e:
            raise ConfigError("path", f"cannot read maze file {str(path)!r}: {e.strerror or e}") from e
        return cls.from_text(text, name=path.stem)

    # -- geometry -----------------------------------------------------------------------------------------

    @property
    def shape(self) -> tuple[int, int]:
        """``(rows, cols)`` of the grid."""
        return self.walls.shape  # type: ignore[return-value]

    @property
    def num_states(self) -> int:
        """``S``, the number of free cells."""
        return int(self.free_cells.shape[0])

    @cached_property
    def free_cells(self) -> np.ndarray:
        """``[S, 2]`` int: ``(row, col)`` of every free cell in row-major order (state ``s`` is row ``s``)."""
        return _readonly(np.argwhere(~self.walls).astype(np.int64))

    @cached_property
    def state_index(self) -> np.ndarray:
        """``[rows, cols]`` int: the state of each free cell, ``-1`` at walls."""
        index = np.full(self.shape, -1, dtype=np.int64)
        index[~self.walls] = np.arange(self.num_states)
        return _readonly(index)

    def state_of(self, row: int, col: int) -> int:
        """The state (free-cell index) of cell ``(row, col)``; ConfigError for a wall or a cell outside."""
        rows, cols = self.shape
        if not (0 <= row < rows and 0 <= col < cols):
            raise ConfigError("cell", f"({row}, {col}) is outside the {rows}x{cols} maze '{self.name}'")
        s = int(self.state_index[row, col])
        if s < 0:
            raise ConfigError("cell", f"({row}, {col}) is a wall of maze '{self.name}'")
        return s

    def cell_of(self, state: int) -> tuple[int, int]:
        """``(row, col)`` of ``state``; ConfigError unless ``0 <= state < S``."""
        if not 0 <= state < self.num_states:
            raise ConfigError("state", f"{state} is not in 0..{self.num_states - 1} (maze '{self.name}')")
        row, col = self.free_cells[state]
        return int(row), int(col)

    # -- value semantics ----------------------------------------------------------------------------------

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Maze):
            return NotImplemented
        return self.name == other.name and np.array_equal(self.walls, other.walls)

    def __hash__(self) -> int:
        return self._hash  # type: ignore[attr-defined]

    def __repr__(self) -> str:
        return f"Maze(name={self.name!r}, shape={self.shape}, num_states={self.num_states})"

    def to_text(self) -> str:
        """The maze in the file format (``1`` wall, ``0`` free), one row per line."""
        return "\n".join(" ".join("1" if w else "0" for w in row) for row in self.walls) + "\n"


def _canonical_name(name: str) -> str:
    key = str(name).strip().lower()
    if key.endswith(".txt"):
        key = key[:-4]
    if not key.startswith("maze-"):
        key = "maze-" + key
    return key


@functools.cache
def _load(name: str) -> Maze:
    text = resources.files("dpefe._src.envs").joinpath("mazes", f"{name}.txt").read_text()
    return Maze.from_text(text, name=name)


def load_maze(name: str) -> Maze:
    """One of the paper's mazes: ``"maze-11x11"``, ``"maze-21x21"``, ``"maze-31x31"`` (or ``"11x11"`` ...).

    Raises:
        ConfigError: ``field="maze"`` for an unknown name.
    """
    if not isinstance(name, str):
        raise ConfigError("maze", f"expected a maze name (str), got {type(name).__name__}")
    key = _canonical_name(name)
    if key not in MAZE_NAMES:
        raise ConfigError("maze", f"unknown maze {name!r}; known: {', '.join(MAZE_NAMES)}")
    return _load(key)
