"""Gymnasium ids as tasks: the model read from ``P``, the goal rule, success, and N copies stepped as one."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest

from dpefe import ConfigError
from dpefe._src.agents import QLearningAgent, RandomAgent
from dpefe._src.envs.gym_tasks import GymTask
from dpefe._src.experiments.runner import run_batch, run_seeds
from dpefe._src.seeds import RunSeeds

TOY_TEXT = [
    ("FrozenLake-v1", {}),
    ("FrozenLake-v1", {"is_slippery": False}),
    ("FrozenLake-v1", {"map_name": "8x8"}),
    ("FrozenLake8x8-v1", {"is_slippery": False}),
    ("CliffWalking-v1", {}),
    ("Taxi-v4", {}),
]


def _P(env_id: str, options: dict) -> dict:
    env = gymnasium.make(env_id, **options)
    P = env.unwrapped.P
    env.close()
    return P


@pytest.mark.parametrize(("env_id", "options"), TOY_TEXT)
def test_the_model_is_P_with_terminal_states_absorbing(env_id, options):
    task = GymTask(env_id, options)
    P = _P(env_id, options)
    B = task.true_model().dense_B()
    S, U = task.num_states, task.num_actions
    terminal = {s2 for s in P for u in P[s] for _, s2, _, t in P[s][u] if t}
    for s in range(S):
        for u in range(U):
            expected = np.zeros(S)
            if s in terminal:
                expected[s] = 1.0
            else:
                for p, s2, _, _ in P[s][u]:
                    expected[s2] += p
            assert np.array_equal(B[:, s, u], expected), (s, u)
    assert set(np.flatnonzero(task.table.terminal)) == terminal


def test_the_goal_rule_finds_each_tasks_goal():
    lake = GymTask("FrozenLake-v1")
    assert np.flatnonzero(lake.table.goals).tolist() == [15]
    assert np.flatnonzero(lake.table.failures).tolist() == [5, 7, 11, 12]  # the holes
    assert lake.log_C[15] == 4.0 and lake.log_C[5] == -4.0 and lake.log_C[0] == 0.0
    cliff = GymTask("CliffWalking-v1", {"precision": 2.5})
    assert np.flatnonzero(cliff.table.goals).tolist() == [47]  # its rewards are -1 there too
    assert cliff.log_C[47] == 2.5 and not cliff.table.failures.any()
    taxi = GymTask("Taxi-v4")
    goals = np.flatnonzero(taxi.table.goals)
    env = gymnasium.make("Taxi-v4").unwrapped
    for g in goals:  # the passenger is at its destination
        _, _, passenger, destination = env.decode(int(g))
        assert passenger == destination
    assert goals.size == 4


def _run(task, seeds, batch_size, agent_cls=QLearningAgent):
    def make_agent(batch):
        return agent_cls(task.num_observations, task.num_actions, seeds=[RunSeeds(s).agent for s in batch])

    results = run_seeds(task.make_vector_env, make_agent, seeds, episodes=15, batch_size=batch_size)
    return [(r.seed, r.episodes) for r in results]


@pytest.mark.parametrize(("env_id", "max_steps"), [("FrozenLake-v1", 8), ("CliffWalking-v1", 60)])
def test_n_copies_give_the_rows_of_one_copy_at_a_time(env_id, max_steps):
    task = GymTask(env_id, max_steps=max_steps)
    together = _run(task, range(5), None)
    alone = _run(task, range(5), 1)
    assert together == alone
    rows = [e for _, episodes in together for e in episodes]
    assert any(e.truncated for e in rows) and any(e.terminated for e in rows)
    for e in rows:
        assert e.terminated or e.truncated
        assert not e.reached_goal or e.terminated


def test_success_is_the_goal_reached_not_a_terminal_step():
    lake = GymTask("FrozenLake-v1", {"is_slippery": False})
    rows = [e for _, eps in _run(lake, range(8), None, RandomAgent) for e in eps]
    holes = [e for e in rows if e.terminated and not e.reached_goal]
    assert holes and all(e.score == 0.0 for e in holes)
    assert all(e.score == 1.0 for e in rows if e.reached_goal)
    cliff = GymTask("CliffWalking-v1", {"is_slippery": False}, max_steps=20)
    env = cliff.make_vector_env(1)
    env.reset(seed=0)
    for action in [0] + [1] * 11 + [2]:  # up, right along the cliff's edge, down onto the goal
        _, reward, terminated, _, info = env.step(np.array([action]))
    assert terminated[0] and reward[0] == -1.0 and info["success"][0]


def test_a_gymnasium_sync_vector_env_without_autoreset_gives_the_same_rows():
    task = GymTask("FrozenLake-v1", max_steps=40)
    seeds = list(range(4))

    def rows(env):
        agent = QLearningAgent(16, 4, seeds=[RunSeeds(s).agent for s in seeds])
        env_seeds = [RunSeeds(s).env_int for s in seeds]
        return [r.episodes for r in run_batch(env, agent, seeds=seeds, env_seeds=env_seeds, episodes=10)]

    sync = gymnasium.vector.SyncVectorEnv(
        [lambda: gymnasium.make("FrozenLake-v1", max_episode_steps=40)] * 4,
        autoreset_mode=gymnasium.vector.AutoresetMode.DISABLED,
    )
    ours = rows(task.make_vector_env(4))
    theirs = rows(sync)
    assert [[(e.steps, e.score, e.terminated, e.truncated) for e in r] for r in ours] == [
        [(e.steps, e.score, e.terminated, e.truncated) for e in r] for r in theirs
    ]
    autoreset = gymnasium.vector.SyncVectorEnv([lambda: gymnasium.make("FrozenLake-v1")] * 4)
    with pytest.raises(ConfigError, match="autoreset"):
        rows(autoreset)


def test_bad_tasks_are_refused_in_one_line():
    with pytest.raises(ConfigError, match="env: gym:NoSuchEnv-v0"):
        GymTask("NoSuchEnv-v0")
    with pytest.raises(ConfigError, match="Discrete"):
        GymTask("CartPole-v1")
    with pytest.raises(ConfigError, match="env_options"):
        GymTask("FrozenLake-v1", {"no_such_option": 1})
    with pytest.raises(ConfigError, match="precision"):
        GymTask("FrozenLake-v1", {"precision": -1})


def test_a_minigrid_task_is_a_discrete_task_with_a_model():
    pytest.importorskip("minigrid")
    task = GymTask("MiniGrid-Empty-5x5-v0")
    assert (task.num_states, task.num_actions, task.default_model) == (36, 3, "true")
    assert task.table.goals.any()
    rows = [e for _, eps in _run(task, range(2), None, RandomAgent) for e in eps]
    assert all(e.terminated == e.reached_goal for e in rows)
