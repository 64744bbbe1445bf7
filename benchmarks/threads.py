"""The thread policy (:mod:`dpefe._src.threads`): each parallel call at the sizes users run, and the work users
wait for, on one thread, on two and as the policy chooses, on a quiet machine and beside a busy process.

A busy machine is this one with a second process spinning (``python -c "while 1: pass"``), started by the bench.
The columns give the median seconds of each count and the policy's ratio to the best of them: the policy's goal
is to stay within 1.3x of the best on both machines. The break-even (:data:`~dpefe._src.threads.PARALLEL_WORK`)
is the size from which two threads gain on both.
"""

from __future__ import annotations

import contextlib
import itertools
import statistics
import subprocess
import sys
import time
from collections.abc import Callable, Iterator

import numba
import numpy as np

import dpefe
from dpefe import GridWorldVectorEnv, build_agent, paper_task, run_batch

from .common import table

COUNTS = (1, 2, None)  # one thread, two, the policy


@contextlib.contextmanager
def busy_process() -> Iterator[None]:
    """A second process spinning on one core while the block runs."""
    spinner = subprocess.Popen([sys.executable, "-c", "while 1: pass"])
    try:
        yield
    finally:
        spinner.kill()
        spinner.wait()


def _interleaved(fn: Callable[[], object], repeats: int) -> dict[int | None, float]:
    """Median seconds of ``fn()`` at each count of :data:`COUNTS`, the counts taken in turn, in every order (a
    drift of the machine's speed falls on all of them alike); each timed call follows an untimed one at its own
    count, as in a run that keeps its count."""
    times: dict[int | None, list[float]] = {c: [] for c in COUNTS}
    orders = list(itertools.permutations(COUNTS))
    try:
        for r in range(repeats):
            for count in orders[r % len(orders)]:
                dpefe.set_threads(count)
                fn()
                start = time.perf_counter()
                fn()
                times[count].append(time.perf_counter() - start)
    finally:
        dpefe.set_threads(None)
    return {c: statistics.median(t) for c, t in times.items()}


def _sparse_agent(name: str, runs: int):
    """``runs`` runs of ``name`` on the 31x31 stochastic maze after 20 steps (beliefs spread by the slips)."""
    task = paper_task("maze-31x31", stochastic=True)
    agent = build_agent(name, task, list(range(runs)))
    env = GridWorldVectorEnv(task, runs)
    obs, _ = env.reset(seed=list(range(runs)))
    agent.reset(obs)
    for _ in range(20):
        a = agent.act()
        obs, r, term, trunc, _ = env.step(a)
        agent.observe(a, obs, r, term, trunc)
    return agent, env


def _calls(quick: bool) -> list[tuple[str, Callable[[], object]]]:
    """(label, one call) for each parallel call at sizes users run."""
    calls = []
    agent, _ = _sparse_agent("dpefe", 100)
    planner, cfg, G = agent.engine.planner, agent.config, agent.plans.G
    for k in (1, 2, 4, 100):
        rows = np.arange(k)
        calls.append((f"DPEFE plan, T = 80, {k} run(s)", lambda rows=rows: planner.plan(
            rows, agent.log_C[rows], agent.horizon, cfg.gamma, cfg.ambiguity, G)))  # fmt: skip
    for runs in (10, 100) if quick else (10, 100, 1000):
        aif, env = _sparse_agent("aif-t1", runs)
        rows = np.arange(runs)
        actions = np.zeros(runs, dtype=np.intp)
        obs = env.copies.observation.copy()
        perceive = lambda e=aif.engine, r=rows, a=actions, o=obs: e.observe(r, a, o)  # noqa: E731
        calls.append((f"perception step, {runs} runs", perceive))
        calls.append((f"AIF (T = 1) act, {runs} runs", lambda g=aif, r=rows: g.act(r)))
    return calls


def _work(quick: bool) -> list[tuple[str, Callable[[], object]]]:
    """(label, what a user waits for): the README's plan, a serial run, AIF's batch steps."""
    task = paper_task("maze-31x31", stochastic=True)
    C = np.zeros(task.num_states)
    C[task.goal] = 1.0
    slices, A = task.transition_slices(), dpefe.FullyObserved(task.num_states)
    small = paper_task("maze-11x11", stochastic=True)
    seeds = list(range(4))
    episodes = 5 if quick else 20

    def serial_run() -> None:
        for name in ("dpefe", "aif-t1"):
            run_batch(GridWorldVectorEnv(small, len(seeds)), build_agent(name, small, seeds), seeds=seeds,
                      env_seeds=seeds, episodes=episodes)  # fmt: skip

    stepper_agent, stepper_env = _sparse_agent("aif-t1", 100)

    def aif_steps() -> None:
        for _ in range(50):
            a = stepper_agent.act()
            obs, r, term, trunc, _ = stepper_env.step(a)
            stepper_agent.observe(a, obs, r, term, trunc)

    return [
        ("README's dp_efe (470 states, T = 80)", lambda: dpefe.dp_efe(A, slices, C, 80)),
        (f"serial run, 11x11, DPEFE and AIF, 4 seeds x {episodes} episodes", serial_run),
        ("AIF (T = 1) batch steps, 100 runs x 50 steps", aif_steps),
    ]


def _rows(cases, repeats: int) -> list[list[str]]:
    rows = []
    for label, fn in cases:
        fn()  # compile
        ms = {c: t * 1e3 for c, t in _interleaved(fn, repeats).items()}
        best = min(ms[1], ms[2])
        rows.append([label, f"{ms[1]:.3f}", f"{ms[2]:.3f}", f"{ms[None]:.3f}", f"{ms[None] / best:.2f}x"])
    return rows


def threads(quick: bool) -> list[str]:
    if numba.config.NUMBA_NUM_THREADS < 2:
        return ["\n== the thread policy: skipped (numba has one thread here)"]
    repeats = 6 if quick else 18
    header = ["call", "1 thread (ms)", "2 threads (ms)", "policy (ms)", "policy / best"]
    out = []
    for quiet in (True, False):
        cases = _calls(quick) + _work(quick)
        machine = "quiet machine" if quiet else "beside a busy process"
        with contextlib.nullcontext() if quiet else busy_process():
            rows = _rows(cases, repeats)
        out.append(table(f"the thread policy, {machine} (median of {repeats})", header, rows))
    return out
