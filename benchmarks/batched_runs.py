"""Agent-steps per second of the runner, one run at a time against N runs stepped as one batch.

    python benchmarks/batched_runs.py [--maze maze-11x11] [--runs 64] [--episodes 3] [--agents random,q-learning,...]

For each agent it runs the same seeds twice — one batch of N runs, and N batches of one run — and prints the
median agent-steps per second of each and their ratio (medians over --repeats, measured in this run). It also
checks that both ways gave the same episodes, as they must. Nothing here asserts a time.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time

import numpy as np
from dpefe.experiments.agents import build_agent
from dpefe.experiments.runner import run_seeds

from dpefe.envs import GridWorldVectorEnv, paper_task


def measure(agent: str, task, seeds: list[int], episodes: int, batch_size: int) -> tuple[float, int, list]:
    start = time.perf_counter()
    results = run_seeds(
        lambda n: GridWorldVectorEnv(task, n),
        lambda s: build_agent(agent, task, s),
        seeds,
        episodes=episodes,
        batch_size=batch_size,
    )
    seconds = time.perf_counter() - start
    steps = sum(e.steps for r in results for e in r.episodes)
    return seconds, steps, [r.episodes for r in results]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--maze", default="maze-11x11")
    parser.add_argument("--stochastic", action="store_true")
    parser.add_argument("--runs", type=int, default=64)
    parser.add_argument("--episodes", type=int, default=3)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--agents", default="random,q-learning,dyna-q,dpefe,aif-t1")
    args = parser.parse_args()

    task = paper_task(args.maze, stochastic=args.stochastic)
    print(
        f"machine: {platform.platform()}, {platform.machine()}, {os.cpu_count()} CPUs, "
        f"Python {platform.python_version()}, numpy {np.__version__}"
    )
    print(
        f"task: {args.maze} ({task.variant}), {args.runs} runs x {args.episodes} episodes, median of {args.repeats}\n"
    )
    print(f"{'agent':<12} {'steps':>9} {'one at a time':>16} {'one batch':>14} {'ratio':>7}  same episodes")
    seeds = list(range(args.runs))
    for agent in args.agents.split(","):
        single, batched, same = [], [], True
        for _ in range(args.repeats):
            s1, n1, e1 = measure(agent, task, seeds, args.episodes, batch_size=1)
            sN, nN, eN = measure(agent, task, seeds, args.episodes, batch_size=args.runs)
            single.append(n1 / s1)
            batched.append(nN / sN)
            same &= e1 == eN
        one, many = statistics.median(single), statistics.median(batched)
        print(f"{agent:<12} {n1:>9} {one:>12.0f} /s {many:>10.0f} /s {many / one:>6.1f}x  {'yes' if same else 'NO'}")


if __name__ == "__main__":
    main()
