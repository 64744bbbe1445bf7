"""Pictures of a traced episode: the GIF and the frame strip are whole images with the frames they should have, long
episodes are subsampled, a file there before is replaced whole or left as it was, and every kind of agent draws."""

from __future__ import annotations

import resource
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from dpefe import ConfigError, GridTask, GymTask, Maze
from dpefe._src.envs.tmaze import tmaze_task
from dpefe._src.experiments.agents import build_agent
from dpefe._src.experiments.animation import frame_steps, frame_strip, write_animation
from dpefe._src.experiments.files import SQLITE_HEADER
from dpefe._src.experiments.trace import trace

DPI = 40  # small pictures keep the tests quick


@pytest.fixture(scope="module")
def tiny_maze() -> GridTask:
    maze = Maze.from_text("0 0 0 1\n1 0 1 0\n0 0 0 0\n", name="tiny")
    return GridTask(maze, maze.num_states - 1, stochastic=True, step_penalty=-0.01, max_steps=12)


def _trace(agent: str, task, *, episodes: int = 1, record=None):
    return trace(build_agent(agent, task, [0]), task.make_vector_env(1), episodes=episodes, record=record, env_seed=3,
                 seed=0)  # fmt: skip


@pytest.fixture(scope="module")
def dpefe_trace(tiny_maze):
    return _trace("dpefe", tiny_maze)


@pytest.fixture(scope="module")
def tmaze_trace():
    return _trace("si-dpefe", tmaze_task(0.9))


def _gif_frames(path: Path) -> list[np.ndarray]:
    with Image.open(path) as image:
        assert image.format == "GIF"
        frames = []
        for k in range(image.n_frames):
            image.seek(k)
            frames.append(np.asarray(image.convert("RGB")))
    return frames


def test_frame_steps_keep_the_first_and_the_last_and_at_most_max_frames() -> None:
    np.testing.assert_array_equal(frame_steps(5), np.arange(5))
    np.testing.assert_array_equal(frame_steps(1), [0])
    np.testing.assert_array_equal(frame_steps(7, 2), [0, 6])
    steps = frame_steps(2000, 200)
    assert steps.size == 200 and steps[0] == 0 and steps[-1] == 1999
    assert set(np.diff(steps)) <= {10, 11}  # evenly spaced: 1999 / 199 = 10.05
    with pytest.raises(ConfigError) as e:
        frame_steps(10, 1)
    assert e.value.field == "max_frames"


def test_the_gif_has_one_frame_per_decision_shown(tmp_path, tiny_maze, dpefe_trace) -> None:
    n = len(dpefe_trace)
    assert n > 6
    path = write_animation(dpefe_trace, tiny_maze, tmp_path / "episode.gif", max_frames=6, dpi=DPI)
    frames = _gif_frames(path)
    assert len(frames) == 6 == frame_steps(n, 6).size
    assert len({f.shape for f in frames}) == 1 and frames[0].shape[0] == round(3.4 * DPI)
    assert not np.array_equal(frames[0], frames[-1])
    everything = write_animation(dpefe_trace, tiny_maze, tmp_path / "all.gif", dpi=DPI)
    assert len(_gif_frames(everything)) == n  # a short episode: every decision
    assert sorted(p.name for p in tmp_path.iterdir()) == ["all.gif", "episode.gif"]  # no temporary file left


def test_the_strip_is_a_png_of_its_frames_one_under_the_other(tmp_path, tiny_maze, dpefe_trace) -> None:
    import matplotlib.image

    path = frame_strip(dpefe_trace, tiny_maze, tmp_path / "strip.png", frames=3, dpi=DPI)
    with Image.open(path) as image:
        assert image.format == "PNG"
    pixels = matplotlib.image.imread(path)
    assert pixels.shape[0] == round(3 * 3.4 * DPI) and pixels.shape[1] > pixels.shape[0] / 3
    assert pixels[..., :3].std() > 0.1  # drawn, not blank


def test_a_file_there_before_is_replaced_whole(tmp_path, tmaze_trace) -> None:
    task = tmaze_task(0.9)
    path = tmp_path / "episode.gif"
    path.write_bytes(b"an older picture")
    write_animation(tmaze_trace, task, path, dpi=DPI)
    first = path.read_bytes()
    assert first.startswith(b"GIF89a") and len(_gif_frames(path)) == len(tmaze_trace)
    write_animation(tmaze_trace, task, path, dpi=DPI)
    assert path.read_bytes() == first  # the same trace draws the same bytes
    store = tmp_path / "results.sqlite"
    store.write_bytes(SQLITE_HEADER + b"rows")
    with pytest.raises(ConfigError) as e:
        frame_strip(tmaze_trace, task, store, dpi=DPI)
    assert e.value.field == "out" and store.read_bytes() == SQLITE_HEADER + b"rows"


def test_a_write_that_fails_half_way_leaves_the_file_there_before(tmp_path, tmaze_trace) -> None:
    """The disk fills for real: the writing process may not grow a file past 2 kB (``RLIMIT_FSIZE``), less than
    the GIF needs, so the write fails while the GIF is being written."""
    tmaze_trace.save(tmp_path / "trace.npz")
    path = tmp_path / "episode.gif"
    path.write_bytes(b"an older picture")
    code = (
        "import sys; from dpefe import load_trace; from dpefe._src.envs.tmaze import tmaze_task; "
        "from dpefe._src.experiments.animation import write_animation; "
        f"write_animation(load_trace(sys.argv[1]), tmaze_task(0.9), sys.argv[2], dpi={DPI})"
    )

    def limited() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (2048, resource.RLIM_INFINITY))

    done = subprocess.run([sys.executable, "-c", code, str(tmp_path / "trace.npz"), str(path)], capture_output=True,
                          text=True, timeout=120, preexec_fn=limited)  # fmt: skip
    assert done.returncode != 0 and "ConfigError" in done.stderr and "is unchanged" in done.stderr, done.stderr
    assert path.read_bytes() == b"an older picture"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["episode.gif", "trace.npz"]


@pytest.mark.parametrize("agent", ["q-learning", "random"])
def test_agents_without_expected_free_energy_or_beliefs_draw(tmp_path, tiny_maze, agent) -> None:
    traced = _trace(agent, tiny_maze)
    assert traced.efe is None and traced.belief is None
    assert (traced.values is not None) == (agent == "q-learning")
    strip = frame_strip(traced, tiny_maze, tmp_path / "strip.png", frames=2, dpi=DPI)
    with Image.open(strip) as image:
        assert image.size[1] == round(2 * 3.4 * DPI)
    assert len(_gif_frames(write_animation(traced, tiny_maze, tmp_path / "a.gif", max_frames=3, dpi=DPI))) == 3


def test_a_task_without_a_picture_draws_its_belief_as_bars(tmp_path) -> None:
    task = GymTask("FrozenLake-v1", {"map_name": "8x8", "is_slippery": False}, max_steps=8)
    traced = _trace("dpefe", task)
    assert traced.belief is not None
    strip = frame_strip(traced, task, tmp_path / "strip.png", frames=2, dpi=DPI)
    with Image.open(strip) as image:
        assert image.format == "PNG"


def test_traces_that_do_not_fit_are_refused(tmp_path, tiny_maze, tmaze_trace) -> None:
    with pytest.raises(ConfigError) as e:
        write_animation(tmaze_trace, tiny_maze, tmp_path / "a.gif")
    assert e.value.field == "task"
    two = _trace("random", tiny_maze, episodes=2)
    with pytest.raises(ConfigError) as e:
        frame_strip(two, tiny_maze, tmp_path / "strip.png")
    assert e.value.field == "trace" and "of_episode" in str(e.value)
    frame_strip(two.of_episode(2), tiny_maze, tmp_path / "strip.png", frames=2, dpi=DPI)
    assert not (tmp_path / "a.gif").exists()
