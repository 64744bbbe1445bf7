"""The rules of the grid-world tasks: true B, A, D against hand-derived values, a naive loop and samples."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dpefe import EAST, MAZE_NAMES, NORTH, SOUTH, WEST, ConfigError, GridTask, Maze, load_maze, paper_task
from dpefe._src.envs.rules import sample_new_goals, sample_start_cells, start_observations, step_cells

MAZE = load_maze("maze-11x11")
VARIANTS = [(False, "paper"), (True, "paper"), (True, "reference")]
DELTA = {NORTH: (-1, 0), SOUTH: (1, 0), EAST: (0, 1), WEST: (0, -1)}


def column(dist: np.ndarray, maze: Maze = MAZE) -> dict[tuple[int, int], float]:
    """A distribution over states as ``{cell: probability}`` of its non-zero entries."""
    return {maze.cell_of(int(s)): float(dist[s]) for s in np.flatnonzero(dist)}


def b_column(task: GridTask, cell: tuple[int, int], action: int) -> dict[tuple[int, int], float]:
    return column(task.transition_matrix()[:, task.maze.state_of(*cell), action], task.maze)


def assert_column(actual: dict, expected: dict) -> None:
    assert set(actual) == set(expected), (actual, expected)
    for k, p in expected.items():
        assert actual[k] == pytest.approx(p, abs=1e-12), (k, actual, expected)


# -- naive per-cell implementation of both noise models (an independent check of the vectorised tables) ------


def naive_B(maze: Maze, variant: str, slip: float = 0.25) -> np.ndarray:
    rows, cols = maze.shape
    S = maze.num_states
    B = np.zeros((S, S, 4))

    def target(s: int, r: int, c: int) -> int:
        if 0 <= r < rows and 0 <= c < cols and not maze.walls[r, c]:
            return maze.state_of(r, c)
        return s

    perpendicular = {NORTH: (EAST, WEST), SOUTH: (EAST, WEST), EAST: (NORTH, SOUTH), WEST: (NORTH, SOUTH)}
    for s in range(S):
        r, c = maze.cell_of(s)
        for u, (dr, dc) in DELTA.items():
            if variant == "deterministic":
                B[target(s, r + dr, c + dc), s, u] += 1.0
            elif variant == "paper":
                B[target(s, r + dr, c + dc), s, u] += 1 - slip
                for v in perpendicular[u]:
                    B[target(s, r + DELTA[v][0], c + DELTA[v][1]), s, u] += slip / 2
            else:
                tr, tc = r + dr, c + dc
                if dr == 0:  # East/West: diagonals above and below the target
                    diagonals = [(tr - 1, tc), (tr + 1, tc)]
                else:  # North/South: diagonals left and right of the target
                    diagonals = [(tr, tc - 1), (tr, tc + 1)]
                for (rr, cc), p in [((tr, tc), 1 - slip)] + [(d, slip / 2) for d in diagonals]:
                    B[target(s, max(rr, 1), max(cc, 1)), s, u] += p
    return B


def naive_A(maze: Maze, q: float = 0.25) -> np.ndarray:
    S = maze.num_states
    A = np.zeros((S, S))
    for s in range(S):
        r, c = maze.cell_of(s)
        rows, cols = maze.shape
        nbrs = [
            maze.state_of(r + dr, c + dc)
            for dr, dc in DELTA.values()
            if 0 <= r + dr < rows and 0 <= c + dc < cols and not maze.walls[r + dr, c + dc]
        ]
        if not nbrs:
            A[s, s] = 1.0
            continue
        A[s, s] = 1 - q
        for n in nbrs:
            A[n, s] += q / len(nbrs)
    return A


@pytest.mark.parametrize("name", MAZE_NAMES)
def test_vectorised_model_equals_a_naive_loop(name: str) -> None:
    maze = load_maze(name)
    for stochastic, noise in VARIANTS:
        task = paper_task(name, stochastic=stochastic, noise=noise)
        np.testing.assert_allclose(task.transition_matrix(), naive_B(maze, task.variant), atol=1e-12)
    task = paper_task(name, stochastic=True)
    np.testing.assert_allclose(task.likelihood(), naive_A(maze), atol=1e-12)
    np.testing.assert_array_equal(paper_task(name).likelihood(), np.eye(maze.num_states))


# -- invariants ----------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", MAZE_NAMES)
@pytest.mark.parametrize(("stochastic", "noise"), VARIANTS)
def test_true_model_is_a_set_of_distributions(name: str, stochastic: bool, noise: str) -> None:
    task = paper_task(name, stochastic=stochastic, noise=noise)
    S = task.num_states
    B = task.transition_matrix()
    assert B.shape == (S, S, 4) and (B >= 0).all()
    np.testing.assert_allclose(B.sum(axis=0), 1.0)
    K = task.observation_kernel()
    assert K.shape == (S, S, 4)
    np.testing.assert_allclose(K.sum(axis=0), 1.0)
    if task.variant == "reference":
        np.testing.assert_array_equal(K, B)
    else:
        A = task.likelihood()
        assert A.shape == (S, S)
        np.testing.assert_allclose(A.sum(axis=0), 1.0)
        for u in range(4):
            np.testing.assert_array_equal(K[..., u], A)
    D = task.initial_prior()
    assert D.shape == (S,) and D.sum() == pytest.approx(1.0)
    assert D[task.goal] == 0.0
    np.testing.assert_allclose(np.delete(D, task.goal), 1.0 / (S - 1))
    if not stochastic:
        assert set(np.unique(B)) == {0.0, 1.0}
        np.testing.assert_array_equal(task.likelihood(), np.eye(S))


def test_reference_mode_has_no_action_independent_likelihood() -> None:
    task = paper_task(stochastic=True, noise="reference")
    with pytest.raises(ConfigError) as e:
        task.likelihood()
    assert e.value.field == "noise"
    assert "observation_kernel" in str(e.value)
    # the deterministic variant is shared by both noise models
    np.testing.assert_array_equal(paper_task(noise="reference").likelihood(), np.eye(50))


def test_zero_noise_is_the_deterministic_variant() -> None:
    det = paper_task()
    for noise in ("paper", "reference"):
        quiet = GridTask(
            MAZE,
            37,
            stochastic=True,
            noise=noise,
            slip=0.0,
            observation_noise=0.0,
            step_penalty=-1e-3,
            max_steps=10,
        )
        np.testing.assert_array_equal(quiet.transition_matrix(), det.transition_matrix())
        # the reference observation is a second move, even without noise
        expected = det.transition_matrix() if noise == "reference" else det.observation_kernel()
        np.testing.assert_array_equal(quiet.observation_kernel(), expected)


# -- hand-derived values on the 11x11 maze -------------------------------------------------------------------


def test_deterministic_moves_at_hand_picked_cells() -> None:
    task = paper_task()
    # (1, 1) is the top-left corner: walls to the North and the West
    assert b_column(task, (1, 1), NORTH) == {(1, 1): 1.0}
    assert b_column(task, (1, 1), WEST) == {(1, 1): 1.0}
    assert b_column(task, (1, 1), EAST) == {(1, 2): 1.0}
    assert b_column(task, (1, 1), SOUTH) == {(2, 1): 1.0}
    # (2, 7) is a vertical corridor cell: walls East and West
    assert b_column(task, (2, 7), EAST) == {(2, 7): 1.0}
    assert b_column(task, (2, 7), WEST) == {(2, 7): 1.0}
    assert b_column(task, (2, 7), NORTH) == {(1, 7): 1.0}
    assert b_column(task, (2, 7), SOUTH) == {(3, 7): 1.0}


def test_paper_noise_columns_by_hand() -> None:
    task = paper_task(stochastic=True)
    # East from (1,1): intended (1,2); slips North (wall: stay) and South (2,1)
    assert_column(b_column(task, (1, 1), EAST), {(1, 2): 0.75, (1, 1): 0.125, (2, 1): 0.125})
    # North from (1,1): intended is a wall (stay), slips East (1,2) and West (wall: stay); equal outcomes add
    assert_column(b_column(task, (1, 1), NORTH), {(1, 1): 0.875, (1, 2): 0.125})
    # South from (3,3): intended (4,3); slips East (3,4) and West (3,2)
    assert_column(b_column(task, (3, 3), SOUTH), {(4, 3): 0.75, (3, 4): 0.125, (3, 2): 0.125})
    # South from (2,7): intended (3,7); both slips hit walls
    assert_column(b_column(task, (2, 7), SOUTH), {(3, 7): 0.75, (2, 7): 0.25})
    A = task.likelihood()
    # (1,1) has free neighbours (1,2) and (2,1)
    assert_column(column(A[:, MAZE.state_of(1, 1)]), {(1, 1): 0.75, (1, 2): 0.125, (2, 1): 0.125})
    # (3,3) has free neighbours South (4,3), East (3,4), West (3,2)
    assert_column(column(A[:, MAZE.state_of(3, 3)]), {(3, 3): 0.75, (4, 3): 1 / 12, (3, 4): 1 / 12, (3, 2): 1 / 12})


def test_reference_noise_columns_by_hand() -> None:
    task = paper_task(stochastic=True, noise="reference")
    # East from (1,1): target (1,2); diagonals (0,2) -> clamped to (1,2), and (2,2) a wall (stay)
    assert_column(b_column(task, (1, 1), EAST), {(1, 2): 0.875, (1, 1): 0.125})
    # North from (1,1): target (0,1) -> clamped to (1,1) (stay); diagonals (0,0) -> (1,1), (0,2) -> (1,2)
    assert_column(b_column(task, (1, 1), NORTH), {(1, 1): 0.875, (1, 2): 0.125})
    # West from (3,1): target (3,0) -> (3,1) stay; diagonals (2,0) -> (2,1), (4,0) -> (4,1)
    assert_column(b_column(task, (3, 1), WEST), {(3, 1): 0.75, (2, 1): 0.125, (4, 1): 0.125})
    # South from (3,3): target (4,3); diagonals (4,2), (4,4) are walls
    assert_column(b_column(task, (3, 3), SOUTH), {(4, 3): 0.75, (3, 3): 0.25})
    # South from (2,7): target (3,7); diagonals (3,6) free, (3,8) a wall
    assert_column(b_column(task, (2, 7), SOUTH), {(3, 7): 0.75, (3, 6): 0.125, (2, 7): 0.125})


def test_a_cell_without_free_neighbours_is_observed_exactly() -> None:
    maze = Maze.from_text("0 1 0\n1 1 1\n0 1 0\n")
    task = GridTask(maze, 0, stochastic=True, step_penalty=-1.0, max_steps=5)
    np.testing.assert_array_equal(task.likelihood(), np.eye(4))
    np.testing.assert_array_equal(task.transition_matrix(), np.broadcast_to(np.eye(4)[:, :, None], (4, 4, 4)))


# -- sampling: frequencies within sampling error -------------------------------------------------------------

N = 20_000


def assert_frequencies(samples: np.ndarray, p: np.ndarray, n: int) -> None:
    """Frequencies of ``samples`` within 5 standard errors of ``p``, and nothing outside its support."""
    freq = np.bincount(samples, minlength=p.size) / n
    se = np.sqrt(p * (1 - p) / n)
    assert np.all(freq[p == 0] == 0), "a sample outside the support"
    assert np.all(np.abs(freq - p) <= 5 * se + 1e-12), (freq[p > 0], p[p > 0])


def uniforms(seed: int, n: int = N) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    return rng.random(n), rng.random(n)


@pytest.mark.parametrize(("cell", "action"), [((1, 1), EAST), ((3, 3), SOUTH), ((5, 4), NORTH)])
def test_paper_noise_sampling_frequencies(cell: tuple[int, int], action: int) -> None:
    task = paper_task(stochastic=True, goal=MAZE.state_of(9, 7))  # far from the cells used here
    s = MAZE.state_of(*cell)
    B, A = task.transition_matrix(), task.likelihood()
    u_move, u_obs = uniforms(1)
    nxt, obs, term = step_cells(task, np.full(N, s), np.full(N, action), u_move, u_obs, np.full(N, task.goal))
    assert not term.any()
    assert_frequencies(nxt, B[:, s, action], N)
    assert_frequencies(obs, A @ B[:, s, action], N)
    # conditionally on the most frequent next state, the observation follows that state's column of A
    top = int(np.argmax(B[:, s, action]))
    assert_frequencies(obs[nxt == top], A[:, top], int((nxt == top).sum()))


@pytest.mark.parametrize(("cell", "action"), [((1, 1), EAST), ((2, 7), SOUTH), ((3, 1), WEST)])
def test_reference_noise_sampling_frequencies(cell: tuple[int, int], action: int) -> None:
    task = paper_task(stochastic=True, noise="reference", goal=MAZE.state_of(9, 7))
    s = MAZE.state_of(*cell)
    B, K = task.transition_matrix(), task.observation_kernel()
    u_move, u_obs = uniforms(2)
    nxt, obs, term = step_cells(task, np.full(N, s), np.full(N, action), u_move, u_obs, np.full(N, task.goal))
    assert not term.any()
    assert_frequencies(nxt, B[:, s, action], N)
    # the observation is a second sample of the transition row of the new state
    assert_frequencies(obs, K[:, :, action] @ B[:, s, action], N)
    top = int(np.argmax(B[:, s, action]))
    assert_frequencies(obs[nxt == top], B[:, top, action], int((nxt == top).sum()))


def test_paper_mode_observes_the_goal_exactly_when_it_is_reached() -> None:
    goal = MAZE.state_of(1, 2)
    task = paper_task(stochastic=True, goal=goal)
    s = MAZE.state_of(1, 1)
    u_move, u_obs = uniforms(3)
    nxt, obs, term = step_cells(task, np.full(N, s), np.full(N, EAST), u_move, u_obs, np.full(N, goal))
    np.testing.assert_array_equal(term, nxt == goal)
    assert (obs[term] == goal).all()
    p = 0.75
    assert abs(term.mean() - p) <= 5 * math.sqrt(p * (1 - p) / N)
    # off the goal (at (1,1) or (2,1)), the observation is noisy, as A says
    A = task.likelihood()
    assert set(nxt[~term]) == {s, MAZE.state_of(2, 1)}
    assert (A[obs[~term], nxt[~term]] > 0).all()
    assert (obs[~term] != nxt[~term]).any()


def test_reference_mode_tests_the_goal_on_the_observation() -> None:
    goal = MAZE.state_of(1, 3)
    task = paper_task(stochastic=True, noise="reference", goal=goal)
    s = MAZE.state_of(1, 1)
    u_move, u_obs = uniforms(4)
    nxt, obs, term = step_cells(task, np.full(N, s), np.full(N, EAST), u_move, u_obs, np.full(N, goal))
    # East from (1,1) reaches (1,2) w.p. 0.875 or stays; the goal (1,3) is never the true next state...
    assert set(np.unique(nxt)) == {s, MAZE.state_of(1, 2)}
    # ... but it is observed, from (1,2), w.p. 0.875, and reaching the goal is tested on that observation
    np.testing.assert_array_equal(term, obs == goal)
    p = 0.875 * 0.875
    assert abs(term.mean() - p) <= 5 * math.sqrt(p * (1 - p) / N)


def test_deterministic_step_ignores_the_uniforms() -> None:
    task = paper_task()
    s = np.arange(50).repeat(4)
    a = np.tile(np.arange(4), 50)
    B = task.transition_matrix()
    u1, u2 = uniforms(5, s.size)
    nxt, obs, term = step_cells(task, s, a, u1, u2, np.full(s.size, task.goal))
    np.testing.assert_array_equal(nxt, B[:, s, a].argmax(axis=0))
    np.testing.assert_array_equal(obs, nxt)
    np.testing.assert_array_equal(term, nxt == task.goal)


def test_start_cells_and_new_goals_are_uniform_over_the_other_cells() -> None:
    task = paper_task()
    S = task.num_states
    u = (np.arange(S - 1) + 0.5) / (S - 1)  # one uniform in each of S - 1 equal bins
    for goal in (0, 37, S - 1):
        goals = np.full(S - 1, goal)
        np.testing.assert_array_equal(np.sort(sample_start_cells(task, goals, u)), np.delete(np.arange(S), goal))
        np.testing.assert_array_equal(np.sort(sample_new_goals(task, goals, u)), np.delete(np.arange(S), goal))


def test_first_observation_follows_A() -> None:
    task = paper_task(stochastic=True)
    s = MAZE.state_of(3, 3)
    n = 1200
    u = (np.arange(n) + 0.5) / n
    obs = start_observations(task, np.full(n, s), u)
    np.testing.assert_allclose(np.bincount(obs, minlength=50) / n, task.likelihood()[:, s], atol=1 / n)
    for variant in (paper_task(), paper_task(stochastic=True, noise="reference")):
        np.testing.assert_array_equal(start_observations(variant, np.arange(50), np.full(50, 0.99)), np.arange(50))


# -- configuration -------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({"goal": 50}, "goal"),
        ({"goal": -1}, "goal"),
        ({"goal": True}, "goal"),
        ({"goal": 1.0}, "goal"),
        ({"noise": "gaussian"}, "noise"),
        ({"stochastic": "yes"}, "stochastic"),
        ({"slip": 1.0}, "slip"),
        ({"slip": -0.1}, "slip"),
        ({"observation_noise": 1.5}, "observation_noise"),
        ({"max_steps": 0}, "max_steps"),
        ({"max_steps": 2.5}, "max_steps"),
        ({"goal_change_every": 0}, "goal_change_every"),
        ({"step_penalty": float("nan")}, "step_penalty"),
        ({"goal_reward": float("inf")}, "goal_reward"),
        ({"maze": "maze-11x11"}, "maze"),
    ],
)
def test_bad_task_fields_are_refused(changes: dict, field: str) -> None:
    kwargs = {"maze": MAZE, "goal": 37, "step_penalty": -1e-3, "max_steps": 100, **changes}
    with pytest.raises(ConfigError) as e:
        GridTask(**kwargs)
    assert e.value.field == field


def test_goal_change_needs_two_free_cells() -> None:
    with pytest.raises(ConfigError) as e:
        GridTask(Maze.from_text("0"), 0, step_penalty=0.0, max_steps=1, goal_change_every=1)
    assert e.value.field == "goal_change_every"


@pytest.mark.parametrize(
    ("name", "goal", "penalty", "timeout"),
    [
        ("maze-11x11", 37, -1e-3, 10_000),
        ("maze-21x21", 185, -0.5e-3, 20_000),
        ("maze-31x31", 369, -0.25e-3, 40_000),
    ],
)
def test_paper_task_defaults(name: str, goal: int, penalty: float, timeout: int) -> None:
    task = paper_task(name)
    assert (task.goal, task.step_penalty, task.max_steps) == (goal, penalty, timeout)
    assert task.goal_reward == 10.0 and not task.stochastic and task.goal_change_every is None
    assert paper_task(name, goal=3, step_penalty=-1.0, max_steps=7).goal == 3


def test_paper_task_reference_goal_change_on_21x21_uses_the_published_settings() -> None:
    task = paper_task("21x21", stochastic=True, noise="reference", goal_change_every=10)
    assert (task.step_penalty, task.max_steps) == (-1e-3, 10_000)
    task = paper_task("21x21", stochastic=True, goal_change_every=10)
    assert (task.step_penalty, task.max_steps) == (-0.5e-3, 20_000)


def test_paper_task_on_a_custom_maze_needs_its_settings() -> None:
    maze = Maze.from_text("0 0 0\n")
    with pytest.raises(ConfigError) as e:
        paper_task(maze)
    assert e.value.field == "goal"
    task = paper_task(maze, goal=2, step_penalty=-0.1, max_steps=9)
    assert task.goal == 2 and task.maze is maze


def test_tasks_are_values() -> None:
    assert paper_task(stochastic=True) == paper_task(stochastic=True)
    assert hash(paper_task(stochastic=True)) == hash(paper_task(stochastic=True))
    assert paper_task(stochastic=True) != paper_task(stochastic=True, noise="reference")
    with pytest.raises(AttributeError):
        paper_task().goal = 3  # type: ignore[misc]


@pytest.mark.parametrize("variant", [{}, {"stochastic": True}, {"stochastic": True, "noise": "reference"}])
def test_sparse_forms_of_the_true_model_equal_the_dense_ones(variant):
    task = paper_task("maze-21x21", **variant)
    B = task.transition_matrix()
    for u, b in enumerate(task.transition_slices()):
        np.testing.assert_array_equal(b.toarray(), B[:, :, u])
    if task.variant == "reference":
        with pytest.raises(ConfigError, match="noise"):
            task.sparse_likelihood()
    else:
        np.testing.assert_array_equal(task.sparse_likelihood().toarray(), task.likelihood())
