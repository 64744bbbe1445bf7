"""The MiniGrid wrapper: its model against the real env, its spaces, seeds, shortest paths and refusals."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
import warnings
from collections import deque

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from dpefe._src.envs import minigrid as mg
from dpefe._src.errors import ConfigError, InputError

pytest.importorskip("minigrid")

TASKS = [(name, seed) for name, (_, seed) in mg._TASKS.items()]


def wrap(name: str, layout_seed: int | None = None) -> mg.MiniGridDiscrete:
    return mg.make_minigrid_discrete(name, layout_seed=layout_seed)


def value_iteration(P: mg.Transitions, gamma: float = 0.9, sweeps: int = 100) -> np.ndarray:
    """Q ``[S, U]`` of the deterministic model P by repeated Bellman backups."""
    S = len(P)
    V = np.zeros(S)
    for _ in range(sweeps):
        Q = np.array([[sum(p * (r + gamma * (1 - done) * V[t]) for p, t, r, done in P[s][u]) for u in P[s]] for s in P])
        V = Q.max(axis=1)
    return Q


def greedy_path(P: mg.Transitions, Q: np.ndarray, s: int, limit: int = 1000) -> list[int]:
    actions = []
    while len(actions) < limit:
        u = int(Q[s].argmax())
        _, s, r, done = P[s][u][0]
        actions.append(u)
        if done:
            return actions if r == 1.0 else []
    return []


def bfs_steps(P: mg.Transitions, start: int) -> int:
    """The fewest steps from ``start`` to a transition with reward 1, by breadth-first search."""
    seen, queue = {start}, deque([(start, 0)])
    while queue:
        s, n = queue.popleft()
        for u in P[s]:
            _, t, r, done = P[s][u][0]
            if r == 1.0:
                return n + 1
            if not done and t not in seen:
                seen.add(t)
                queue.append((t, n + 1))
    return -1


@pytest.mark.parametrize(("name", "layout_seed"), TASKS)
def test_P_matches_stepping_the_real_env_for_every_pose_and_action(name: str, layout_seed: int | None) -> None:
    env = wrap(name, layout_seed)
    env.reset(seed=0)
    base = env.unwrapped
    kinds = {(x, y): base.grid.get(x, y) for x in range(base.width) for y in range(base.height)}
    for s, (x, y, d) in enumerate(env.poses):
        cell = kinds[(int(x), int(y))]
        assert cell is None or cell.type != "wall"
        if s in env.terminal_states:
            assert cell.type in ("goal", "lava")
            assert all(env.P[s][u] == [(1.0, s, 0.0, True)] for u in range(3))
            continue
        for u in range(3):
            base.agent_pos, base.agent_dir, base.step_count = (int(x), int(y)), int(d), 0
            state, reward, terminated, truncated, info = env.step(u)
            [(p, s_next, r, done)] = env.P[s][u]
            assert (p, s_next, done, truncated) == (1.0, state, terminated, False)
            assert info["state"] == state and info["success"] == (r == 1.0)
            assert reward == (1 - 0.9 / base.max_steps if r == 1.0 else 0.0)
    assert set(env.goal_states) <= set(env.terminal_states)
    assert {kinds[(int(x), int(y))].type for x, y, _ in env.poses[list(env.goal_states)]} == {"goal"}


def test_empty_8x8_numbers_its_poses_in_reading_order() -> None:
    env = wrap("MiniGrid-Empty-8x8-v0")
    assert env.observation_space == gymnasium.spaces.Discrete(144)
    assert env.action_space == gymnasium.spaces.Discrete(3)
    assert env.poses[:5].tolist() == [[1, 1, 0], [1, 1, 1], [1, 1, 2], [1, 1, 3], [2, 1, 0]]
    assert env.poses[24].tolist() == [1, 2, 0]
    assert env.state_of(6, 6, 3) == 143 and env.goal_states == (140, 141, 142, 143)
    assert env.terminal_states == env.goal_states
    assert env.initial_state_distrib is not None and env.initial_state_distrib.argmax() == env.state_of(1, 1, 0)


def test_lava_tasks_have_lava_terminal_states() -> None:
    env = wrap("MiniGrid-DistShift1-v0")
    assert len(env.terminal_states) > len(env.goal_states)
    s = env.state_of(2, 1, 0)
    assert env.P[s][mg.FORWARD] == [(1.0, env.state_of(3, 1, 0), 0.0, True)]


def test_reset_and_step_return_states_in_the_spaces() -> None:
    env = wrap("MiniGrid-Empty-5x5-v0")
    state, info = env.reset(seed=3)
    assert env.observation_space.contains(state) and info["state"] == state
    for n in range(1, 101):
        state, reward, terminated, truncated, info = env.step(mg.LEFT)
        assert env.observation_space.contains(state) and isinstance(reward, float)
        assert (terminated, truncated, info["success"]) == (False, n == 100, False)


@pytest.mark.parametrize("env_id", ["dpefe/MiniGrid-Empty-8x8-v0", "dpefe/MiniGrid-FourRooms-v0"])
def test_check_env_passes_and_the_spec_remakes_the_env(env_id: str) -> None:
    mg.register_minigrid_envs()
    env = gymnasium.make(env_id)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env, skip_render_check=True)
    caught = [str(w.message) for w in caught if "different from the unwrapped version" not in str(w.message)]
    assert not caught, caught
    again = gymnasium.make(env.spec)
    assert again.spec.id == env_id and rollout(again, 1) == rollout(env, 1)


def rollout(env: mg.MiniGridDiscrete, seed: int, n: int = 60) -> list[tuple]:
    rng = np.random.default_rng(seed)
    state, _ = env.reset(seed=seed)
    steps = [state]
    for u in rng.integers(0, 3, n):
        state, reward, terminated, truncated, _ = env.step(int(u))
        steps.append((state, reward, terminated, truncated))
        if terminated or truncated:
            break
    return steps


def test_seeds_give_identical_trajectories() -> None:
    for seed in range(4):
        assert rollout(wrap("MiniGrid-Empty-Random-6x6-v0"), seed) == rollout(
            wrap("MiniGrid-Empty-Random-6x6-v0"), seed
        )
    starts = {rollout(wrap("MiniGrid-Empty-Random-6x6-v0"), seed)[0] for seed in range(8)}
    assert len(starts) > 1
    assert wrap("MiniGrid-Empty-Random-6x6-v0").initial_state_distrib is None


def test_a_layout_seed_fixes_the_layout_start_and_goal() -> None:
    a, b, c = wrap("MiniGrid-FourRooms-v0", 0), wrap("MiniGrid-FourRooms-v0", 0), wrap("MiniGrid-FourRooms-v0", 1)
    assert a.P == b.P and a.P != c.P
    assert rollout(a, 5) == rollout(b, 5) and rollout(a, 5)[0] == rollout(a, 6)[0]
    assert a.observation_space.n == 4 * 260


def test_value_iteration_on_P_reaches_the_goal_of_empty_8x8_in_11_steps() -> None:
    env = wrap("MiniGrid-Empty-8x8-v0")
    start, _ = env.reset(seed=0)
    actions = greedy_path(env.P, value_iteration(env.P), start)
    assert len(actions) == 11 == bfs_steps(env.P, start)
    for u in actions:
        state, reward, terminated, truncated, info = env.step(u)
    assert terminated and info["success"] and not truncated
    assert state in env.goal_states and reward == pytest.approx(1 - 0.9 * 11 / 256)


def test_value_iteration_on_P_finds_a_shortest_path_in_four_rooms() -> None:
    env = wrap("MiniGrid-FourRooms-v0", 0)
    start, _ = env.reset()
    actions = greedy_path(env.P, value_iteration(env.P), start)
    assert 0 < len(actions) == bfs_steps(env.P, start)


@pytest.mark.parametrize(
    ("make", "field"),
    [
        (lambda: wrap("MiniGrid-DoorKey-5x5-v0"), "env"),
        (lambda: wrap("MiniGrid-FourRooms-v0"), "layout_seed"),
        (lambda: wrap("MiniGrid-FourRooms-v0", -1), "layout_seed"),
        (lambda: mg.MiniGridDiscrete(gymnasium.make("FrozenLake-v1")), "env"),
        (lambda: mg.make_minigrid_discrete("MiniGrid-Nowhere-v0"), "minigrid_id"),
    ],
)
def test_refused_tasks_raise_config_error(make, field: str) -> None:
    with pytest.raises(ConfigError) as caught:
        make()
    assert caught.value.field == field


def test_bad_actions_poses_and_seeds_raise() -> None:
    env = wrap("MiniGrid-Empty-5x5-v0")
    env.reset(seed=0)
    for field, call in [("action", lambda: env.step(3)), ("pose", lambda: env.state_of(0, 0, 0))]:
        with pytest.raises(InputError) as caught:
            call()
        assert caught.value.field == field
    with pytest.raises(ConfigError, match="seed"):
        env.reset(seed=-1)


def test_a_missing_minigrid_raises_config_error_and_registers_nothing(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "minigrid", None)
    with pytest.raises(ConfigError, match=r"pip install 'dpefe\[minigrid\]'"):
        mg.make_minigrid_discrete("MiniGrid-Empty-8x8-v0")
    monkeypatch.setattr(importlib.util, "find_spec", lambda name: None)
    assert mg.register_minigrid_envs() == ()


def test_registered_ids_make_the_wrapped_task_with_minigrids_time_limit() -> None:
    assert mg.register_minigrid_envs() == mg.MINIGRID_IDS
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert mg.register_minigrid_envs() == mg.MINIGRID_IDS
    assert not caught
    for env_id in mg.MINIGRID_IDS:
        env = gymnasium.make(env_id)
        assert env.spec.max_episode_steps == env.unwrapped.max_steps
        model = env.get_wrapper_attr("P")
        assert len(model) == env.observation_space.n and getattr(env, "P", None) is None
    env = gymnasium.make("dpefe/MiniGrid-FourRooms-v0", layout_seed=2)
    assert env.get_wrapper_attr("P") == wrap("MiniGrid-FourRooms-v0", 2).P


def test_registering_does_not_import_minigrid() -> None:
    code = "import sys, dpefe._src.envs.minigrid as m; m.register_minigrid_envs(); print('minigrid' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["False"]
