"""Your own POMDP as the world (TabularTask) and the T-maze built on it: the simulation against its own A, B, D."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
import scipy.sparse as sp

from dpefe import ConfigError, GenerativeModel, ModelError
from dpefe._src.envs.tabular import TabularEnv, TabularTask
from dpefe._src.envs.tmaze import TMAZE_OBSERVATIONS, tmaze_model, tmaze_task


def _random_model(rng, S=5, O=4, U=3):
    A = rng.dirichlet(np.ones(O) * 0.5, size=S).T
    B = np.moveaxis(rng.dirichlet(np.ones(S) * 0.5, size=(S, U)), -1, 0)
    D = rng.dirichlet(np.ones(S))
    return GenerativeModel.create(A, B, D=D)


def _frequencies(counts: np.ndarray) -> np.ndarray:
    return counts / counts.sum(axis=0, keepdims=True)


def test_the_world_draws_from_its_own_A_B_and_D():
    rng = np.random.default_rng(0)
    model = _random_model(rng)
    task = TabularTask.create(model, max_steps=10**6)
    n = 4000
    env = task.make_vector_env(n)
    obs, info = env.reset(seed=1)
    S, O, U = model.num_states, model.num_obs, model.num_actions
    first = np.bincount(info["state"], minlength=S) / n
    assert np.max(np.abs(first - model.D)) < 4 * np.sqrt(0.25 / n)
    moves, seen = np.zeros((S, S, U)), np.zeros((O, S))
    np.add.at(seen, (obs, info["state"]), 1)
    for _ in range(6):
        s, a = info["state"], rng.integers(U, size=n)
        obs, _, _, _, info = env.step(a)
        np.add.at(moves, (info["state"], s, a), 1)
        np.add.at(seen, (obs, info["state"]), 1)
    B, A = model.dense_B(), model.dense_A()
    assert np.all(moves[B == 0] == 0) and np.all(seen[A == 0] == 0)
    enough = moves.sum(axis=0) > 400
    assert np.max(np.abs(_frequencies(moves)[:, enough] - B[:, enough])) < 0.1
    assert np.max(np.abs(_frequencies(seen) - A)) < 0.05


def test_copies_depend_on_their_own_seed_only():
    model = _random_model(np.random.default_rng(1))
    task = TabularTask.create(model, goals=[2], max_steps=5)
    many = task.make_vector_env(3)
    many.reset(seed=[7, 8, 9])
    one = TabularEnv(task)
    first = one.reset(seed=8)[0]
    actions = np.random.default_rng(2).integers(3, size=(12, 3))
    trail_many, trail_one = [int(many.copies.observation[1])], [first]
    for a in actions:
        trail_many.append(int(many.step(a)[0][1]))
    for a in actions[:, 1]:
        obs, _, terminated, _, _ = one.step(int(a))
        if terminated:
            break
        trail_one.append(obs)
    assert trail_many[: len(trail_one)] == trail_one


def test_the_tmaze_env_follows_its_own_A_and_B():
    for validity in (1.0, 0.9, 0.6):
        task = tmaze_task(validity)
        model, A, B = task.model, task.model.dense_A(), task.model.dense_B()
        n = 3000
        env = task.make_vector_env(n)
        obs, info = env.reset(seed=0)
        assert np.all(obs == 0) and np.all(info["state"] < 2)
        assert abs(np.mean(info["state"]) - 0.5) < 0.05
        obs, reward, terminated, _, info = env.step(np.ones(n, dtype=int))  # to the cue
        assert np.all(info["state"] // 2 == 1) and not terminated.any()
        context = info["state"] % 2
        says_context = obs == 1 + context
        assert abs(np.mean(says_context) - validity) < 4 * np.sqrt(0.25 / n)
        np.testing.assert_array_equal(A[:, 2 + 0], [0, validity, 1 - validity, 0, 0, 0, 0])
        arm = np.where(obs == 1, 2, 3)  # follow the cue
        obs, reward, terminated, _, info = env.step(arm)
        assert terminated.all()
        won = info["success"]
        np.testing.assert_array_equal(won, arm - 2 == context)
        np.testing.assert_array_equal(reward, np.where(won, 1.0, -1.0))
        np.testing.assert_array_equal(obs, np.where(arm == 2, 3, 5) + ~won)
        assert [TMAZE_OBSERVATIONS[o] for o in (3, 4)] == ["left-won", "left-lost"]
        for s in (4, 5, 6, 7):  # the arms are absorbing
            assert np.all(B[s, s, :] == 1.0)
        assert model.log_C[3] == 3.0 and model.log_C[4] == -3.0


def test_the_tmaze_is_a_gymnasium_id():
    import dpefe.envs  # noqa: F401  (registers the ids)

    env = gymnasium.make("dpefe/TMaze-v0", validity=0.8)
    obs, _ = env.reset(seed=3)
    assert obs == 0 and env.spec.max_episode_steps == 4
    for _ in range(4):
        obs, _, terminated, truncated, _ = env.step(0)
    assert truncated and not terminated


def test_information_is_worth_seeking_in_the_tmaze():
    from dpefe import dp_efe, efe_at_belief, si_efe

    model = tmaze_model(0.9)
    G_si = si_efe(model, model.D, 2, prune=False)
    assert np.argmin(G_si) == 1  # the cue first
    G_dp = efe_at_belief(dp_efe(model, 2), model.D, 0)
    assert G_dp[0] == pytest.approx(G_dp[1], abs=1e-12)  # cue and centre alike


def test_bad_worlds_are_refused_in_one_line():
    model = _random_model(np.random.default_rng(3))
    with pytest.raises(ConfigError, match="goals"):
        TabularTask.create(model, goals=[9])
    with pytest.raises(ModelError, match="rewards"):
        TabularTask.create(model, rewards=[1.0, 2.0])
    with pytest.raises(ConfigError, match="max_steps"):
        TabularTask.create(model, max_steps=0)
    from dpefe import Dirichlet

    learned = GenerativeModel.create(model.A, Dirichlet.flat((5, 5, 3)))
    with pytest.raises(ModelError, match="known A, B and D"):
        TabularTask.create(learned)
    with pytest.raises(ConfigError, match="validity"):
        tmaze_model(0.3)


def test_a_sparse_world_needs_no_dense_matrix():
    S = 2000
    shift = [sp.csr_array((np.ones(S), ((np.arange(S) + k) % S, np.arange(S))), shape=(S, S)) for k in (1, -1)]
    from dpefe import FullyObserved

    task = TabularTask.create(GenerativeModel.create(FullyObserved(S), shift), goals=[S // 2], max_steps=10)
    env = task.make_vector_env(2)
    obs, _ = env.reset(seed=0)
    after, *_ = env.step(np.array([0, 1]))
    np.testing.assert_array_equal(after, [(obs[0] + 1) % S, (obs[1] - 1) % S])
