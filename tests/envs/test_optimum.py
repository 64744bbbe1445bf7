"""The optimum of a task by finite-horizon value iteration: against values worked by hand on tiny tasks, against a
naive loop over the rules, and against shortest paths found by breadth-first search."""

from collections import deque

import numpy as np
import pytest
import scipy.sparse as sp

from dpefe import ConfigError, GenerativeModel, TabularTask, load_maze, paper_task, tmaze_task
from dpefe._src.envs.gym_tasks import GymTask
from dpefe._src.envs.optimum import optimal_values, task_optimum


def _chain(max_steps: int, slip: float = 0.5) -> TabularTask:
    """States 0 -> 1 -> 2: action 0 stays, action 1 moves right with probability 1 - slip (else stays); entering
    2, terminal, is the goal and pays 1; the episode starts in 0."""
    B = np.zeros((3, 3, 2))
    for s in range(3):
        B[s, s, 0] = 1.0
        B[min(s + 1, 2), s, 1] += 1.0 - slip
        B[s, s, 1] += slip
    model = GenerativeModel.create(np.eye(3), B, D=np.eye(3)[0])
    return TabularTask.create(model, goals=[2], max_steps=max_steps)


# P(at least 2 moves in T tries of probability 1/2): 0, 1/4, 1/2, 11/16
@pytest.mark.parametrize("T, best", [(1, 0.0), (2, 0.25), (3, 0.5), (4, 11 / 16)])
def test_a_slippery_chain_gives_the_chance_of_two_moves_within_the_time_out(T, best):
    optimum = task_optimum(_chain(T))
    assert optimum.success == pytest.approx(best, abs=1e-15)
    assert optimum.expected_return == pytest.approx(best, abs=1e-15)  # 1 at the goal, 0 elsewhere
    assert optimum.horizon == T and optimum.state_observed


def test_a_deterministic_chain_needs_two_steps_to_pay():
    for T, best in ((1, 0.0), (2, 1.0), (50, 1.0)):
        assert task_optimum(_chain(T, slip=0.0)).success == best


def test_the_best_return_and_the_best_success_are_maximised_apart():
    # from 0: action 0 reaches the goal (pays 10) or a harmless failure, 1/2 each: return 5, success 0.5;
    # action 1 reaches the goal with 0.9 or a failure paying -100 with 0.1: return 9 - 10 = -1, success 0.9
    B = np.zeros((4, 4, 2))
    B[[1, 2], 0, 0] = 0.5
    B[[1, 3], 0, 1] = 0.9, 0.1
    for s in (1, 2, 3):
        B[s, s, :] = 1.0
    model = GenerativeModel.create(np.eye(4), B, D=np.eye(4)[0])
    task = TabularTask.create(model, goals=[1], terminal=[1, 2, 3], rewards=[0, 10, 0, -100], max_steps=5)
    optimum = task_optimum(task)
    assert optimum.expected_return == pytest.approx(5.0) and optimum.success == pytest.approx(0.9)


def _toggle(max_steps: int) -> TabularTask:
    """Two states, action 1 toggles, action 0 stays; state 1 is a goal that ends nothing (paying 1 on entry)."""
    B = np.zeros((2, 2, 2))
    B[[0, 1], [0, 1], 0] = 1.0
    B[[1, 0], [0, 1], 1] = 1.0
    model = GenerativeModel.create(np.eye(2), B, D=np.eye(2)[0])
    return TabularTask.create(model, goals=[1], terminal=[], max_steps=max_steps)


@pytest.mark.parametrize("T", [1, 2, 5])
def test_a_goal_that_ends_nothing_counts_where_the_time_out_leaves_the_episode(T):
    optimum = task_optimum(_toggle(T))
    assert optimum.success == 1.0 and optimum.expected_return == T  # toggle once, then stay: 1 a step
    env = _toggle(T).make_vector_env(1)
    env.reset(seed=0)
    for t in range(T):
        _, _, terminated, truncated, info = env.step(np.array([1 if t == 0 else 0]))
    assert truncated[0] and not terminated[0] and info["success"][0]  # what the store records as reached_goal


def _naive(B, rewards, terminal, goals, D, T):
    """The recursion of the module docstring as loops over the rules of a TabularTask."""
    S, _, U = B.shape
    V = [0.0] * S
    W = [float(goals[s] and not terminal[s]) for s in range(S)]
    for _ in range(T):
        V_new, W_new = [], []
        for s in range(S):
            returns, wins = [], []
            for u in range(U):
                r = w = 0.0
                for s2 in range(S):
                    p = B[s2, s, u]
                    r += p * (rewards[s2] + (0.0 if terminal[s2] else V[s2]))
                    w += p * (float(goals[s2]) if terminal[s2] else W[s2])
                returns.append(r)
                wins.append(w)
            V_new.append(max(returns))
            W_new.append(max(wins))
        V, W = V_new, W_new
    return sum(d * v for d, v in zip(D, V, strict=True)), sum(d * w for d, w in zip(D, W, strict=True))


@pytest.mark.parametrize("seed", range(4))
def test_random_tabular_tasks_match_a_naive_loop(seed):
    rng = np.random.default_rng(seed)
    S, U, T = 6, 3, int(rng.integers(1, 9))
    B = rng.dirichlet(np.full(S, 0.4), size=(S, U)).transpose(2, 0, 1)  # [S', S, U]
    D = rng.dirichlet(np.ones(S))
    rewards = rng.normal(size=S)
    terminal, goals = [4, 5], [2, 4]  # 2: a goal that does not end the episode
    model = GenerativeModel.create(np.eye(S), B, D=D)
    task = TabularTask.create(model, goals=goals, terminal=terminal, rewards=rewards, max_steps=T)
    term, goal = np.isin(range(S), terminal), np.isin(range(S), goals)
    best, success = _naive(B, rewards, term, goal, D, T)
    optimum = task_optimum(task)
    assert optimum.expected_return == pytest.approx(best, rel=1e-12)
    assert optimum.success == pytest.approx(success, rel=1e-12)
    slices = [sp.csr_array(B[:, :, u]) for u in range(U)]  # the same task with B as sparse slices
    sparse = TabularTask.create(GenerativeModel.create(np.eye(S), slices, D=D), goals=goals, terminal=terminal,
                                rewards=rewards, max_steps=T)  # fmt: skip
    assert task_optimum(sparse).expected_return == pytest.approx(best, rel=1e-12)


def test_frozenlake_matches_a_naive_loop_over_its_p():
    import gymnasium

    env = gymnasium.make("FrozenLake-v1")
    P, D = env.unwrapped.P, env.unwrapped.initial_state_distrib
    S, U, T = 16, 4, env.spec.max_episode_steps
    V, W = np.zeros(S), np.zeros(S)
    for _ in range(T):
        V = np.array([max(sum(p * (r + (0 if done else V[s2])) for p, s2, r, done in P[s][u]) for u in range(U))
                      for s in range(S)])  # fmt: skip
        W = np.array([max(sum(p * (float(r > 0) if done else W[s2]) for p, s2, r, done in P[s][u]) for u in range(U))
                      for s in range(S)])  # fmt: skip
    optimum = task_optimum(GymTask("FrozenLake-v1"))
    assert optimum.horizon == 100
    assert optimum.expected_return == pytest.approx(D @ V, rel=1e-12)
    assert optimum.success == pytest.approx(D @ W, rel=1e-12)


def test_deterministic_gymnasium_tasks_give_their_shortest_paths():
    cliff = task_optimum(GymTask("CliffWalking-v1"))
    assert cliff.expected_return == -13.0 and cliff.success == 1.0  # up, 11 steps right, down: -1 each
    # FrozenLake 4x4 without slipping: the goal is 6 moves away, so a time-out of 5 steps binds
    assert task_optimum(GymTask("FrozenLake-v1", {"is_slippery": False}, max_steps=5)).success == 0.0
    assert task_optimum(GymTask("FrozenLake-v1", {"is_slippery": False}, max_steps=6)).success == 1.0


def _distances(maze, goal: int) -> np.ndarray:
    """Moves from each free cell to ``goal`` (breadth-first search over the 4-neighbours)."""
    cells = {tuple(c): s for s, c in enumerate(maze.free_cells.tolist())}
    far = np.full(maze.num_states, -1)
    far[goal] = 0
    queue = deque([goal])
    while queue:
        s = queue.popleft()
        r, c = maze.free_cells[s]
        for nxt in ((r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)):
            t = cells.get(nxt)
            if t is not None and far[t] < 0:
                far[t] = far[s] + 1
                queue.append(t)
    return far


@pytest.mark.parametrize("max_steps", [10_000, 12, 5])
def test_the_deterministic_maze_gives_its_shortest_paths_within_the_time_out(max_steps):
    task = paper_task("maze-11x11", max_steps=max_steps)
    d = np.delete(_distances(task.maze, task.goal), task.goal)  # the start is uniform over the other cells
    reached = d <= max_steps
    returns = np.where(reached, task.goal_reward + task.step_penalty * (d - 1), task.step_penalty * max_steps)
    optimum = task_optimum(task)
    assert optimum.success == pytest.approx(reached.mean(), abs=1e-12)
    assert optimum.expected_return == pytest.approx(returns.mean(), rel=1e-12)
    assert optimum.state_observed and (max_steps > 5 or optimum.success < 1)


def test_the_reference_noise_ends_an_episode_on_observing_the_goal():
    task = paper_task(load_maze("maze-11x11"), stochastic=True, noise="reference", max_steps=15)
    B, goal, S = task.transition_matrix(), task.goal, task.num_states
    V, W = np.zeros(S), np.zeros(S)
    for _ in range(task.max_steps):  # the observation is a second draw of the move: it ends with B[goal, s', u]
        end = B[goal]  # [S', U]
        step = task.goal_reward * end + (task.step_penalty + V[:, None]) * (1 - end)
        V = np.einsum("isu,iu->su", B, step).max(axis=1)
        W = np.einsum("isu,iu->su", B, end + (1 - end) * W[:, None]).max(axis=1)
    optimum = task_optimum(task)
    D = task.initial_prior()
    assert optimum.expected_return == pytest.approx(D @ V, rel=1e-12)
    assert optimum.success == pytest.approx(D @ W, rel=1e-12) and not optimum.state_observed


def test_tasks_without_an_exact_model_have_no_optimum_and_hidden_states_are_said():
    assert task_optimum(paper_task("maze-11x11", goal_change_every=10)) is None  # the optimum depends on the goal
    tmaze = task_optimum(tmaze_task(0.9))
    assert (tmaze.expected_return, tmaze.success, tmaze.state_observed) == (1.0, 1.0, False)  # seen: go to it
    assert not task_optimum(paper_task("maze-11x11", stochastic=True)).state_observed


def test_optimal_values_refuse_a_reward_without_a_matrix_per_action():
    with pytest.raises(ConfigError, match="reward"):
        optimal_values(np.zeros((3, 2)), [np.eye(3)], 4)
    with pytest.raises(ConfigError, match="horizon"):
        optimal_values(np.zeros((3, 1)), [np.eye(3)], 0)
