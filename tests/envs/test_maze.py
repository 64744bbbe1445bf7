"""Mazes: parsing, the numbering of free cells, the shipped mazes."""

from __future__ import annotations

import numpy as np
import pytest

from dpefe import MAZE_NAMES, ConfigError, GridTask, Maze, load_maze

SMALL = """
1 1 1 1
1 0 0 1
1 1 0 1
1 1 1 1
"""


@pytest.mark.parametrize(("name", "count"), [("maze-11x11", 50), ("maze-21x21", 209), ("maze-31x31", 470)])
def test_shipped_mazes_have_the_published_free_cell_counts(name: str, count: int) -> None:
    maze = load_maze(name)
    size = int(name.split("x")[-1])
    assert maze.shape == (size, size)
    assert maze.num_states == count
    assert maze.name == name
    # the published mazes have a wall border
    assert maze.walls[0].all() and maze.walls[-1].all() and maze.walls[:, 0].all() and maze.walls[:, -1].all()


def test_short_names_and_caching() -> None:
    assert load_maze("11x11") is load_maze("maze-11x11")
    assert load_maze("21X21").name == "maze-21x21"
    assert MAZE_NAMES == ("maze-11x11", "maze-21x21", "maze-31x31")


def test_unknown_maze_name_is_refused() -> None:
    with pytest.raises(ConfigError) as e:
        load_maze("maze-99x99")
    assert e.value.field == "maze"
    assert "maze-11x11" in str(e.value)


def test_free_cells_are_numbered_in_row_major_order() -> None:
    maze = Maze.from_text(SMALL, name="small")
    assert maze.num_states == 3
    np.testing.assert_array_equal(maze.free_cells, [[1, 1], [1, 2], [2, 2]])
    expected = np.full((4, 4), -1)
    expected[1, 1], expected[1, 2], expected[2, 2] = 0, 1, 2
    np.testing.assert_array_equal(maze.state_index, expected)
    big = load_maze("maze-11x11")
    cells = big.free_cells
    order = np.lexsort((cells[:, 1], cells[:, 0]))
    np.testing.assert_array_equal(order, np.arange(big.num_states))
    assert big.state_of(1, 1) == 0 and big.state_of(1, 2) == 1


def test_state_of_and_cell_of_round_trip() -> None:
    maze = load_maze("maze-21x21")
    for s in range(maze.num_states):
        assert maze.state_of(*maze.cell_of(s)) == s
    for row, col in maze.free_cells:
        assert maze.cell_of(maze.state_of(int(row), int(col))) == (row, col)


def test_state_of_refuses_walls_and_outside_cells() -> None:
    maze = load_maze("maze-11x11")
    for cell in [(0, 0), (2, 2), (-1, 3), (11, 1), (1, 11)]:
        with pytest.raises(ConfigError) as e:
            maze.state_of(*cell)
        assert e.value.field == "cell"
    for bad in (-1, 50):
        with pytest.raises(ConfigError) as e:
            maze.cell_of(bad)
        assert e.value.field == "state"


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ("0 0\n0\n", "ragged"),
        ("0 1\n0 2\n", "'2'"),
        ("0 x\n", "'x'"),
        ("", "no rows"),
        ("\n  \n", "no rows"),
        ("1 1\n1 1\n", "no free cell"),
    ],
)
def test_bad_maze_text_is_refused(text: str, words: str) -> None:
    with pytest.raises(ConfigError) as e:
        Maze.from_text(text)
    assert e.value.field == "maze"
    assert words in str(e.value)


def test_bad_walls_arrays_are_refused() -> None:
    for walls in (np.zeros(3), np.zeros((0, 3)), np.array([[0, 2]]), np.ones((2, 2), dtype=bool)):
        with pytest.raises(ConfigError) as e:
            Maze(walls)
        assert e.value.field == "walls"


def test_from_file_names_the_maze_after_the_file(tmp_path) -> None:
    path = tmp_path / "corridor.txt"
    path.write_text("0 0 0\n")
    maze = Maze.from_file(path)
    assert maze.name == "corridor" and maze.num_states == 3
    with pytest.raises(ConfigError) as e:
        Maze.from_file(tmp_path / "missing.txt")
    assert e.value.field == "path"


def test_a_maze_is_immutable_and_hashable() -> None:
    a = Maze.from_text(SMALL, name="small")
    b = Maze(np.array(a.walls), name="small")
    assert a == b and hash(a) == hash(b)
    assert a != Maze(a.walls, name="other")
    with pytest.raises(ValueError):
        a.walls[1, 1] = True
    assert load_maze("11x11").to_text().split() == Maze.from_text(load_maze("11x11").to_text()).to_text().split()


def test_a_maze_with_a_single_free_cell_works() -> None:
    maze = Maze.from_text("1 1 1\n1 0 1\n1 1 1\n", name="one")
    assert maze.num_states == 1
    assert maze.state_of(1, 1) == 0 and maze.cell_of(0) == (1, 1)
    for stochastic, noise in [(False, "paper"), (True, "paper"), (True, "reference")]:
        task = GridTask(maze, 0, stochastic=stochastic, noise=noise, step_penalty=-1.0, max_steps=5)
        B = task.transition_matrix()
        assert B.shape == (1, 1, 4)
        np.testing.assert_array_equal(B, np.ones((1, 1, 4)))
        np.testing.assert_array_equal(task.observation_kernel(), np.ones((1, 1, 4)))
        np.testing.assert_array_equal(task.initial_prior(), [1.0])
