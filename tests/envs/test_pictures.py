"""Pictures of the worlds as RGB arrays: ``render_mode="rgb_array"`` of the grid worlds and of the tabular tasks (the
T-maze's arms and cue, any other task's states as a block of cells), and the TaskPicture they are drawn from."""

from __future__ import annotations

import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import dpefe.envs  # noqa: F401  (registers the ids)
from dpefe import ConfigError, GenerativeModel, GridWorldEnv
from dpefe._src.envs.picture import AGENT, CUE, FAILURE, FREE, GOAL, WALL, TaskPicture
from dpefe._src.envs.tabular import TabularEnv, TabularTask
from dpefe._src.envs.tmaze import tmaze_task

#: What each character of the ``"ansi"`` picture is drawn as in the ``"rgb_array"`` one (at the cell's centre).
ANSI_COLOURS = {"#": WALL, ".": FREE, "G": GOAL, "A": AGENT, "@": AGENT}


def _centres(image: np.ndarray, rows: int, cols: int) -> np.ndarray:
    """``[rows, cols, 3]``: the colour at the centre of every cell of ``image``."""
    cell = image.shape[0] // rows
    assert image.shape == (rows * cell, cols * cell, 3)
    return image[cell // 2 :: cell, cell // 2 :: cell]


@pytest.mark.parametrize("env_id", ["dpefe/Maze11x11-Stochastic-v0", "dpefe/TMaze-v0"])
def test_check_env_passes_in_the_rgb_array_mode(env_id: str) -> None:
    env = gymnasium.make(env_id, render_mode="rgb_array")
    assert "rgb_array" in env.metadata["render_modes"] and env.metadata["render_fps"] > 0
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    assert not caught, [str(w.message) for w in caught]


def test_the_maze_picture_shows_what_the_text_picture_shows() -> None:
    text_env, image_env = GridWorldEnv(render_mode="ansi"), GridWorldEnv(render_mode="rgb_array")
    before = image_env.render()
    assert before.dtype == np.uint8 and before.shape == (11 * 34, 11 * 34, 3)  # cells of 384 // 11 pixels
    assert not np.all(before == AGENT, axis=-1).any()  # no agent before the first reset
    for env in (text_env, image_env):
        env.reset(seed=5)
    for action in [0, 2, 2, 1, 3, 2, 0, 0]:
        for env in (text_env, image_env):
            _, _, _, _, info = env.step(action)
        expected = np.array([[ANSI_COLOURS[ch] for ch in line] for line in text_env.render().splitlines()])
        np.testing.assert_array_equal(_centres(image_env.render(), 11, 11), expected)


def test_the_agent_is_one_disc_inside_its_cell() -> None:
    env = GridWorldEnv("maze-21x21", render_mode="rgb_array")
    _, info = env.reset(seed=2)
    image = env.render()
    cell = 384 // 21
    r, c = env.task.maze.cell_of(info["state"])
    rows, cols = np.nonzero(np.all(image == AGENT, axis=-1))
    assert set(rows // cell) == {r} and set(cols // cell) == {c}
    assert rows.size == pytest.approx(np.pi * (0.35 * cell) ** 2, rel=0.15)


def test_the_tmaze_picture_shows_the_agent_the_cue_and_the_paying_arm() -> None:
    env = gymnasium.make("dpefe/TMaze-v0", render_mode="rgb_array")
    for seed in range(6):
        _, info = env.reset(seed=seed)
        context = info["state"] % 2
        paying, other = (GOAL, FAILURE) if context == 0 else (FAILURE, GOAL)
        image = env.render()
        assert image.shape == (2 * 128, 3 * 128, 3) and image.dtype == np.uint8
        expected = np.array([[paying, AGENT, other], [WALL, CUE, WALL]])  # the agent at the centre
        np.testing.assert_array_equal(_centres(image, 2, 3), expected)
        env.step(1)  # to the cue
        expected = np.array([[paying, FREE, other], [WALL, AGENT, WALL]])
        np.testing.assert_array_equal(_centres(env.render(), 2, 3), expected)


def test_a_task_without_a_picture_is_drawn_as_a_block_of_its_states() -> None:
    B = np.zeros((5, 5, 1))
    B[[1, 2, 3, 4, 4], [0, 1, 2, 3, 4], 0] = 1.0  # a chain 0 -> 1 -> ... -> 4
    task = TabularTask.create(GenerativeModel.create(np.eye(5), B, D=np.eye(5)[0]), goals=[4], terminal=[3, 4])
    env = TabularEnv(task, render_mode="rgb_array")
    env.reset(seed=0)
    expected = np.array([[AGENT, FREE, FREE], [FAILURE, GOAL, WALL]])  # 3 columns (ceil(sqrt(5))), 2 rows
    np.testing.assert_array_equal(_centres(env.render(), 2, 3), expected)
    env.step(0)
    env.step(0)
    np.testing.assert_array_equal(_centres(env.render(), 2, 3)[0], [FREE, FREE, AGENT])


def test_bad_render_modes_and_pictures_are_refused() -> None:
    task = tmaze_task()
    with pytest.raises(ConfigError) as e:
        TabularEnv(task, render_mode="human")
    assert e.value.field == "render_mode" and "rgb_array" in str(e.value)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert TabularEnv(task).render() is None
    assert caught
    with pytest.raises(ConfigError) as e:
        TabularTask.create(task.model, picture=TaskPicture(np.zeros((1, 1, 2, 3), np.uint8), [0, 0], [[0, 0], [0, 1]]))
    assert e.value.field == "picture"  # two states placed; the T-maze has 8
    with pytest.raises(ConfigError) as e:
        TaskPicture(np.zeros((1, 1, 2, 3), np.uint8), [0], [[1, 0]])  # a cell outside the 1 x 2 grid
    assert e.value.field == "cells"
    with pytest.raises(ConfigError) as e:
        TaskPicture(np.zeros((1, 2, 3)), [0], [[0, 0]])
    assert e.value.field == "scenes"
