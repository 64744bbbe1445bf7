"""The vector env: spaces, seeding, reset_mask, truncation, rewards, goal changes, independence of copies."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv

from dpefe import EAST, WEST, ConfigError, GridTask, GridWorldVectorEnv, InputError, Maze, make_vector_env, paper_task

CORRIDOR = Maze.from_text("0 0 0 0 0 0\n", name="corridor")


def corridor_task(**kwargs) -> GridTask:
    settings = {"goal": 5, "step_penalty": -0.5, "max_steps": 3, **kwargs}
    return GridTask(CORRIDOR, settings.pop("goal"), **settings)


def run(env: GridWorldVectorEnv, seed, steps: int, action_seed: int) -> list[tuple]:
    """Step ``env`` with random actions, resetting the copies that ended; the full record of every call."""
    rng = np.random.default_rng(action_seed)
    obs, info = env.reset(seed=seed)
    record = [("reset", obs, info["state"], info["goal"])]
    for _ in range(steps):
        obs, rew, term, trunc, info = env.step(rng.integers(0, 4, env.num_envs))
        record.append(("step", obs, rew, term, trunc, info["state"], info["goal"]))
        ended = term | trunc
        if ended.any():
            obs, info = env.reset(options={"reset_mask": ended})
            record.append(("reset", obs, info["state"], info["goal"], ended))
    return record


def assert_same_record(a: list[tuple], b: list[tuple]) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        assert x[0] == y[0]
        for u, v in zip(x[1:], y[1:], strict=True):
            np.testing.assert_array_equal(u, v)


def test_spaces_and_metadata() -> None:
    env = make_vector_env("maze-11x11", 3, stochastic=True)
    assert isinstance(env, VectorEnv)
    assert env.num_envs == 3
    assert env.metadata["autoreset_mode"] == AutoresetMode.DISABLED
    assert env.single_observation_space == spaces.Discrete(50)
    assert env.single_action_space == spaces.Discrete(4)
    assert env.observation_space == spaces.MultiDiscrete([50, 50, 50])
    assert env.action_space == spaces.MultiDiscrete([4, 4, 4])
    obs, info = env.reset(seed=0)
    assert obs.shape == (3,) and obs.dtype == np.int64 and obs in env.observation_space
    assert set(info) >= {"goal", "state"}
    np.testing.assert_array_equal(info["goal"], [37, 37, 37])
    obs, rew, term, trunc, info = env.step(env.action_space.sample())
    assert obs.dtype == np.int64 and rew.dtype == np.float64 and term.dtype == bool and trunc.dtype == bool


def test_the_truth_is_the_task_s() -> None:
    task = paper_task(stochastic=True)
    env = GridWorldVectorEnv(task, 2)
    np.testing.assert_array_equal(env.A, task.likelihood())
    np.testing.assert_array_equal(env.B, task.transition_matrix())
    np.testing.assert_array_equal(env.D, task.initial_prior())
    np.testing.assert_array_equal(env.observation_kernel, task.observation_kernel())
    assert env.task is task
    ref = make_vector_env("11x11", 2, stochastic=True, noise="reference")
    with pytest.raises(ConfigError) as e:
        _ = ref.A
    assert e.value.field == "noise"
    np.testing.assert_array_equal(ref.observation_kernel, ref.B)


def test_starts_are_never_the_goal_and_cover_the_other_cells() -> None:
    env = make_vector_env("11x11", 2000)
    obs, info = env.reset(seed=1)
    np.testing.assert_array_equal(obs, info["state"])  # deterministic variant: A = I
    assert not (info["state"] == 37).any()
    assert set(info["state"]) == set(range(50)) - {37}


@pytest.mark.parametrize("noise", ["paper", "reference"])
def test_same_seed_same_trajectory(noise: str) -> None:
    task = paper_task(stochastic=True, noise=noise, max_steps=12, goal_change_every=2)
    a = run(GridWorldVectorEnv(task, 4), 5, 120, action_seed=9)
    b = run(GridWorldVectorEnv(task, 4), 5, 120, action_seed=9)
    assert_same_record(a, b)
    c = run(GridWorldVectorEnv(task, 4), 6, 120, action_seed=9)
    assert any(not np.array_equal(x[1], y[1]) for x, y in zip(a, c, strict=False))


@pytest.mark.parametrize("noise", ["paper", "reference"])
def test_a_copy_s_trajectory_does_not_depend_on_its_batch(noise: str) -> None:
    task = paper_task(stochastic=True, noise=noise, max_steps=15, goal_change_every=2)
    steps = 200
    actions = np.random.default_rng(3).integers(0, 4, steps)

    def copy_record(n: int, seed, index: int) -> list[tuple]:
        env = GridWorldVectorEnv(task, n)
        others = np.random.default_rng(n)
        obs, info = env.reset(seed=seed)
        record = [(obs[index], info["state"][index], info["goal"][index])]
        for t in range(steps):
            a = others.integers(0, 4, n)
            a[index] = actions[t]
            obs, rew, term, trunc, info = env.step(a)
            record.append((obs[index], rew[index], term[index], trunc[index], info["state"][index]))
            ended = term | trunc
            if ended.any():
                obs, info = env.reset(options={"reset_mask": ended})
                if ended[index]:
                    record.append((obs[index], info["state"][index], info["goal"][index]))
        return record

    alone = copy_record(1, [7], 0)
    assert_same_record_rows(alone, copy_record(5, [1, 2, 7, 4, 5], 2))
    assert_same_record_rows(alone, copy_record(5, 7, 0))  # an int seed s seeds copy i with s + i
    assert_same_record_rows(alone, copy_record(5, 5, 2))
    assert sum(len(r) == 3 for r in alone) > 5  # several episodes, some with a changed goal


def assert_same_record_rows(a: list[tuple], b: list[tuple]) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        assert x == y


def test_reset_mask_resets_only_the_masked_copies_and_continues_their_streams() -> None:
    task = paper_task(stochastic=True)
    env, twin = GridWorldVectorEnv(task, 4), GridWorldVectorEnv(task, 4)
    env.reset(seed=0)
    twin.reset(seed=0)
    for _ in range(3):
        before = env.step(np.array([0, 1, 2, 3]))
        twin.step(np.array([0, 1, 2, 3]))
    mask = np.array([True, False, True, False])
    obs, info = env.reset(options={"reset_mask": mask})
    np.testing.assert_array_equal(obs[~mask], before[0][~mask])
    np.testing.assert_array_equal(info["state"][~mask], before[4]["state"][~mask])
    np.testing.assert_array_equal(info["elapsed_steps"], [0, 3, 0, 3])
    np.testing.assert_array_equal(info["episode"], [1, 0, 1, 0])
    # the masked copies' streams continued: a full reset of the twin gives them the same starts
    twin_obs, twin_info = twin.reset()
    np.testing.assert_array_equal(obs[mask], twin_obs[mask])
    np.testing.assert_array_equal(info["state"][mask], twin_info["state"][mask])
    # seeds given with a mask apply to the masked copies only, which restart from scratch
    fresh_obs, fresh_info = GridWorldVectorEnv(task, 1).reset(seed=11)
    obs, info = env.reset(seed=[99, 98, 11, 97], options={"reset_mask": np.array([False, False, True, False])})
    assert obs[2] == fresh_obs[0] and info["state"][2] == fresh_info["state"][0]
    np.testing.assert_array_equal(info["episode"], [1, 0, 0, 0])
    assert env.seeds[2] == 11 and env.seeds[1] == 1


def test_reset_mask_is_validated_as_gymnasium_does() -> None:
    env = make_vector_env("11x11", 3)
    with pytest.raises(InputError) as e:
        env.reset(options={"reset_mask": np.array([True, False, False])})  # before the first full reset
    assert e.value.field == "reset_mask"
    env.reset(seed=0)
    with pytest.raises(TypeError):
        env.reset(options={"reset_mask": [True, False, True]})
    with pytest.raises(TypeError):
        env.reset(options={"reset_mask": np.array([1, 0, 1])})
    with pytest.raises(ValueError):
        env.reset(options={"reset_mask": np.array([True, False])})
    with pytest.raises(ValueError):
        env.reset(options={"reset_mask": np.zeros(3, dtype=bool)})
    options = {"reset_mask": np.array([True, False, False])}
    env.reset(options=options)
    assert "reset_mask" in options  # the caller's dict is not changed


def test_bad_seeds_and_actions_are_refused() -> None:
    env = make_vector_env("11x11", 2)
    with pytest.raises(InputError) as e:
        env.step(np.array([0, 0]))
    assert e.value.field == "reset"
    for seed in (-1, [1], [1, -2], 1.5, "7"):
        with pytest.raises(ConfigError) as e:
            env.reset(seed=seed)  # type: ignore[arg-type]
        assert e.value.field == "seed"
    env.reset(seed=0)
    for actions in (np.array([0]), np.array([0, 4]), np.array([-1, 0]), np.array([0.0, 1.0])):
        with pytest.raises(InputError) as e:
            env.step(actions)
        assert e.value.field == "actions"
    for bad in ({"task": "maze"}, {"num_envs": 0}):
        with pytest.raises(ConfigError) as e:
            GridWorldVectorEnv(**{"task": paper_task(), "num_envs": 2, **bad})
        assert e.value.field == next(iter(bad))


def test_truncation_at_max_steps_then_frozen_until_reset() -> None:
    env = GridWorldVectorEnv(corridor_task(), 6)  # goal at the East end; WEST never reaches it
    obs0, info0 = env.reset(seed=0)
    west = np.full(6, WEST)
    for t in range(1, 4):
        obs, rew, term, trunc, info = env.step(west)
        np.testing.assert_array_equal(rew, -0.5)
        assert not term.any()
        assert trunc.all() == (t == 3) and trunc.any() == (t == 3)
    np.testing.assert_array_equal(obs, np.maximum(obs0 - 3, 0))
    # an ended copy that is stepped again is frozen: no move, reward 0, flags kept
    obs2, rew2, term2, trunc2, info2 = env.step(np.full(6, EAST))
    np.testing.assert_array_equal(obs2, obs)
    np.testing.assert_array_equal(rew2, 0.0)
    assert trunc2.all() and not term2.any() and not info2["stepped"].any()
    np.testing.assert_array_equal(info2["elapsed_steps"], 3)
    obs, info = env.reset(options={"reset_mask": np.ones(6, dtype=bool)})
    np.testing.assert_array_equal(info["elapsed_steps"], 0)
    _, _, _, trunc, info = env.step(west)
    assert not trunc.any() and info["stepped"].all()


def test_goal_reward_and_termination() -> None:
    task = corridor_task(max_steps=100)
    env = GridWorldVectorEnv(task, 50)
    obs, info = env.reset(seed=3)
    start = info["state"].copy()
    returns = np.zeros(50)
    steps = np.zeros(50, dtype=int)
    done = np.zeros(50, dtype=bool)
    for _ in range(6):
        obs, rew, term, trunc, info = env.step(np.full(50, EAST))
        live = info["stepped"]
        returns[live] += rew[live]
        steps[live] += 1
        np.testing.assert_array_equal(rew[live], np.where(term[live], 10.0, -0.5))
        assert (obs[term] == 5).all() and (info["state"][term] == 5).all()
        assert not trunc.any()
        done |= term
    assert done.all()
    np.testing.assert_array_equal(steps, 5 - start)  # the shortest path: one step per cell
    np.testing.assert_allclose(returns, 10.0 - 0.5 * (steps - 1))


def test_stochastic_termination_is_observed() -> None:
    env = make_vector_env("11x11", 300, stochastic=True, max_steps=50)
    env.reset(seed=4)
    rng = np.random.default_rng(0)
    seen = 0
    for _ in range(50):
        obs, rew, term, trunc, info = env.step(rng.integers(0, 4, 300))
        live = info["stepped"]
        seen += int((term & live).sum())
        assert (obs[term & live] == 37).all() and (info["state"][term & live] == 37).all()
        np.testing.assert_array_equal(rew[live], np.where(term[live], 10.0, -1e-3))
    assert seen > 0


@pytest.mark.parametrize("noise", ["paper", "reference"])
def test_goal_changes_every_k_episodes(noise: str) -> None:
    K = 3
    env = make_vector_env("11x11", 40, stochastic=True, noise=noise, goal_change_every=K)
    goals, starts = [], []
    for episode in range(3 * K + 1):
        obs, info = env.reset(seed=2 if episode == 0 else None)
        np.testing.assert_array_equal(info["episode"], episode)
        goals.append(info["goal"])
        starts.append(info["state"])
    goals, starts = np.array(goals), np.array(starts)
    assert ((goals >= 0) & (goals < 50)).all()
    assert (starts != goals).all()
    np.testing.assert_array_equal(goals[:K], 37)
    for e in range(1, 3 * K + 1):
        if e % K == 0:
            assert (goals[e] != goals[e - 1]).all()
        else:
            np.testing.assert_array_equal(goals[e], goals[e - 1])
    assert len(set(goals[K])) > 5  # copies draw their own new goals
    # a seeded reset restarts the copy's history: episode 0, the task's goal
    _, info = env.reset(seed=2)
    np.testing.assert_array_equal(info["goal"], 37)
    np.testing.assert_array_equal(info["episode"], 0)


def test_the_one_cell_maze_terminates_at_once() -> None:
    task = GridTask(Maze.from_text("1 1 1\n1 0 1\n1 1 1\n"), 0, stochastic=True, step_penalty=-1.0, max_steps=4)
    env = GridWorldVectorEnv(task, 2)
    obs, _ = env.reset(seed=0)
    np.testing.assert_array_equal(obs, 0)
    obs, rew, term, trunc, _ = env.step(np.array([0, 3]))
    assert term.all() and not trunc.any()
    np.testing.assert_array_equal(rew, 10.0)


def test_make_vec_returns_the_vector_env_with_the_registered_time_out():
    import gymnasium

    import dpefe.envs

    env = gymnasium.make_vec("dpefe/Maze11x11-Stochastic-v0", num_envs=3)
    assert isinstance(env.unwrapped if hasattr(env, "unwrapped") else env, dpefe.envs.GridWorldVectorEnv)
    assert env.num_envs == 3
    assert env.unwrapped.task.max_steps == paper_task("maze-11x11").max_steps
    assert env.unwrapped.task.variant == "paper"
    obs, _ = env.reset(seed=0)
    assert obs.shape == (3,)
