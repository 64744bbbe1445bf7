"""The single-copy Gymnasium env and the registered ids."""

from __future__ import annotations

import importlib
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.wrappers import TimeLimit

import dpefe.envs
from dpefe import ENV_IDS, NORTH, ConfigError, GridTask, GridWorldEnv, GridWorldVectorEnv, InputError, Maze, paper_task

TIMEOUTS = {"11x11": 10_000, "21x21": 20_000, "31x31": 40_000}


def test_the_expected_ids_are_registered() -> None:
    for size in TIMEOUTS:
        for variant in ("", "-Stochastic", "-Reference", "-Stochastic-GoalChange", "-Reference-GoalChange"):
            assert f"dpefe/Maze{size}{variant}-v0" in ENV_IDS
    assert "dpefe/TMaze-v0" in ENV_IDS
    assert len([i for i in ENV_IDS if "Maze" in i and "TMaze" not in i]) == 15
    assert all(i in gymnasium.registry for i in ENV_IDS)


def test_registration_is_idempotent() -> None:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        importlib.reload(dpefe.envs)
    assert not caught, [str(w.message) for w in caught]
    assert dpefe.envs.ENV_IDS == ENV_IDS


MAZE_IDS = [i for i in ENV_IDS if i.startswith("dpefe/Maze")]


@pytest.mark.parametrize("env_id", [*MAZE_IDS, "dpefe/TMaze-v0"])
def test_check_env_passes_without_warnings(env_id: str) -> None:
    env = gymnasium.make(env_id)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped)
    assert not caught, [str(w.message) for w in caught]


@pytest.mark.parametrize("env_id", MAZE_IDS)
def test_make_gives_the_paper_task_with_its_time_out(env_id: str) -> None:
    env = gymnasium.make(env_id)
    size = env_id.split("Maze")[1].split("-")[0]
    reference_21_goal_change = env_id == "dpefe/Maze21x21-Reference-GoalChange-v0"
    assert env.spec.max_episode_steps == (10_000 if reference_21_goal_change else TIMEOUTS[size])
    task = env.unwrapped.task
    assert task.maze.name == f"maze-{size}"
    assert task.stochastic == ("Stochastic" in env_id or "Reference" in env_id)
    assert task.noise == ("reference" if "Reference" in env_id else "paper")
    assert task.goal_change_every == (10 if "GoalChange" in env_id else None)
    obs, info = env.reset(seed=0)
    assert obs in env.observation_space and info["goal"] == task.goal


def test_the_time_out_truncates() -> None:
    env = gymnasium.make("dpefe/Maze11x11-v0", max_episode_steps=5)
    env.reset(seed=0)
    for t in range(1, 6):
        _, reward, terminated, truncated, _ = env.step(NORTH)  # the goal (7, 7) cannot be entered going North
        assert not terminated and truncated == (t == 5)
        assert reward == -1e-3


def test_seed_s_gives_the_trajectory_of_a_vector_copy_with_seed_s() -> None:
    task = paper_task(stochastic=True, max_steps=20, goal_change_every=2)
    single = TimeLimit(GridWorldEnv(task=task), max_episode_steps=20)
    vector = GridWorldVectorEnv(task, 3)
    actions = np.random.default_rng(1).integers(0, 4, 300)
    obs, info = single.reset(seed=12)
    vobs, vinfo = vector.reset(seed=10)  # copy 2 gets seed 12
    assert obs == vobs[2] and info["state"] == vinfo["state"][2]
    episodes = 0
    for a in actions:
        obs, rew, term, trunc, info = single.step(int(a))
        vobs, vrew, vterm, vtrunc, vinfo = vector.step(np.array([0, 1, a]))
        assert (obs, rew, term, trunc) == (vobs[2], vrew[2], vterm[2], vtrunc[2])
        assert (info["state"], info["goal"]) == (vinfo["state"][2], vinfo["goal"][2])
        if vterm.any() or vtrunc.any():
            mask = vterm | vtrunc
            vobs, vinfo = vector.reset(options={"reset_mask": mask})
        if term or trunc:
            episodes += 1
            obs, info = single.reset()
            assert (obs, info["state"], info["goal"]) == (vobs[2], vinfo["state"][2], vinfo["goal"][2])
    assert episodes >= 5


def test_an_unseeded_first_reset_reports_its_seed() -> None:
    env = GridWorldEnv(stochastic=True)
    obs, info = env.reset()
    seed = env.np_random_seed
    twin = GridWorldEnv(stochastic=True)
    assert twin.reset(seed=seed) == (obs, info)
    for a in [0, 1, 2, 3, 2, 2, 1]:
        assert env.step(a) == twin.step(a)


def test_types_of_returned_values() -> None:
    env = GridWorldEnv(stochastic=True)
    obs, info = env.reset(seed=0)
    assert type(obs) is int and set(info) == {"goal", "state", "episode"}
    obs, reward, terminated, truncated, info = env.step(np.int64(2))
    assert type(obs) is int and type(reward) is float and type(terminated) is bool and truncated is False


def test_truth_properties() -> None:
    env = GridWorldEnv("21x21", stochastic=True)
    task = env.task
    np.testing.assert_array_equal(env.A, task.likelihood())
    np.testing.assert_array_equal(env.B, task.transition_matrix())
    np.testing.assert_array_equal(env.D, task.initial_prior())
    np.testing.assert_array_equal(env.observation_kernel, task.observation_kernel())
    assert env.observation_space.n == 209 and env.action_space.n == 4
    with pytest.raises(ConfigError) as e:
        _ = GridWorldEnv(stochastic=True, noise="reference").A
    assert e.value.field == "noise"


def test_ansi_render() -> None:
    env = GridWorldEnv(render_mode="ansi")
    picture = env.render()
    assert picture.count("G") == 1 and "A" not in picture  # before the first reset: the maze and the goal
    _, info = env.reset(seed=3)
    lines = env.render().splitlines()
    assert len(lines) == 11 and all(len(line) == 11 for line in lines)
    maze = env.task.maze
    r, c = maze.cell_of(info["state"])
    assert lines[r][c] == "A"
    gr, gc = maze.cell_of(info["goal"])
    assert lines[gr][gc] == "G"
    assert lines[0] == "#" * 11
    assert sum(line.count(".") for line in lines) == 48
    with warnings.catch_warnings(record=True):
        warnings.simplefilter("always")
        assert GridWorldEnv().render() is None


def test_reaching_the_goal_ends_the_episode_and_freezes_the_env() -> None:
    task = GridTask(Maze.from_text("0 0 0\n"), 2, step_penalty=-0.5, max_steps=10)
    env = GridWorldEnv(task=task, render_mode="ansi")
    env.reset(seed=0)
    total, terminated = 0.0, False
    while not terminated:
        obs, reward, terminated, _, info = env.step(2)
        total += reward
    assert obs == 2 and reward == 10.0 and env.render() == "..@\n"
    assert env.step(0) == (2, 0.0, True, False, info)


def test_bad_arguments_are_refused() -> None:
    with pytest.raises(ConfigError) as e:
        GridWorldEnv(task=paper_task(), stochastic=True)
    assert e.value.field == "task"
    with pytest.raises(ConfigError) as e:
        GridWorldEnv(task="maze-11x11")  # type: ignore[arg-type]
    assert e.value.field == "task"
    with pytest.raises(ConfigError) as e:
        GridWorldEnv(render_mode="human")
    assert e.value.field == "render_mode"
    with pytest.raises(ConfigError) as e:
        GridWorldEnv("maze-5x5")
    assert e.value.field == "maze"
    env = GridWorldEnv()
    with pytest.raises(InputError) as e:
        env.step(0)
    assert e.value.field == "reset"
    with pytest.raises(ConfigError) as e:
        env.reset(seed=-3)
    assert e.value.field == "seed"
    env.reset(seed=0)
    for action in (4, -1, 1.0, True, "N"):
        with pytest.raises(InputError) as e:
            env.step(action)  # type: ignore[arg-type]
        assert e.value.field == "action"
