"""Behaviour on the paper's deterministic 11x11 maze (slow: seconds, run by default).

1. DPEFE with learned B and T = 80 (the paper preset) has learned the maze after 15 episodes: it reaches the goal
   in each of the last 5 of 20 episodes, on paths no longer than twice the shortest on average.
2. Every learner beats the random agent: fewer steps per episode over the last 10 of 30 episodes.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from scipy.sparse.csgraph import shortest_path

from dpefe import GridWorldVectorEnv, paper_task
from dpefe._src.experiments.agents import build_agent
from dpefe._src.experiments.runner import run_seeds

pytestmark = pytest.mark.slow

TASK = paper_task("maze-11x11")


def distances_to_goal(task):
    """Shortest number of moves from every free cell to the goal, on the graph of the true moves."""
    B = task.transition_matrix()
    adjacency = (B.sum(axis=2).T > 0).astype(float)  # adjacency[s, s'] = some action moves s to s'
    np.fill_diagonal(adjacency, 0.0)
    return shortest_path(adjacency, directed=True, unweighted=True)[:, task.goal]


def run(name, seeds, episodes, **options):
    return run_seeds(
        lambda n: GridWorldVectorEnv(TASK, n),
        lambda agent_seeds: build_agent(name, TASK, agent_seeds, **options),
        seeds,
        episodes=episodes,
    )


def test_distances_to_goal_are_those_of_the_maze():
    dist = distances_to_goal(TASK)
    assert dist[TASK.goal] == 0 and np.all(np.isfinite(dist))
    assert dist.max() == 32  # the farthest free cell of the published 11x11 maze


def test_dpefe_learns_near_shortest_paths_on_the_deterministic_maze():
    dist = distances_to_goal(TASK)
    results = run("dpefe", [0, 1, 2], episodes=20)
    for r in results:
        last = r.episodes[-5:]
        steps = [e.steps for e in last]
        shortest = [int(dist[e.start]) for e in last]
        ratio = np.mean(steps) / np.mean(shortest)
        print(f"dpefe seed {r.seed}: last 5 steps {steps}, shortest {shortest}, ratio {ratio:.2f}")
        assert all(e.reached_goal for e in last), (r.seed, [(e.steps, e.reached_goal) for e in last])
        assert ratio <= 2.0, (r.seed, steps, shortest, ratio)


def test_every_learner_beats_the_random_agent():
    seeds, episodes, window = [0, 1, 2, 3, 4], 30, 10
    means, seconds = {}, {}
    for name in ("random", "q-learning", "dyna-q", "dpefe", "aif-t1"):
        start = time.perf_counter()
        results = run(name, seeds, episodes)
        seconds[name] = time.perf_counter() - start
        means[name] = float(np.mean([e.steps for r in results for e in r.episodes[-window:]]))
    report = ", ".join(f"{k} {v:.1f} steps ({seconds[k]:.1f} s)" for k, v in means.items())
    print(f"mean steps over the last {window} of {episodes} episodes, {len(seeds)} seeds: {report}")
    for name in ("q-learning", "dyna-q", "dpefe", "aif-t1"):
        assert means[name] < means["random"], report
