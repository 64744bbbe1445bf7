"""Agent steps: agent-steps per second of every agent of the paper on the 11x11 and 31x31 stochastic mazes (100
runs stepped together, paper preset), memory per run, and whole DPEFE episodes from a flat prior.

A step is one ``act``, one environment step and one ``observe`` of every run (episodes that end are reset, as the
runner does). DPEFE's planning is timed apart (its planner is wrapped by a timer) and left out of the "planning
excluded" rate. Baselines measured in the same run: the dense engine (numpy on dense arrays, the previous path)
for the active-inference agents, and one run at a time for the others.
"""

from __future__ import annotations

import time

import numpy as np

from dpefe import GridWorldVectorEnv, build_agent, paper_task, run_batch

from .common import Measure, ratio, table

AGENTS = ("random", "q-learning", "dyna-q", "aif-t1", "dpefe")
ACTIVE = ("aif-t1", "dpefe")


class PlanTimer:
    """Stands in for an agent's planner, timing every plan."""

    def __init__(self, agent) -> None:
        self.inner = agent.engine.planner
        agent.engine.planner = self
        self.seconds = 0.0
        self.calls = 0

    def plan(self, *args, **kwargs) -> None:
        start = time.perf_counter()
        self.inner.plan(*args, **kwargs)
        self.seconds += time.perf_counter() - start
        self.calls += 1

    @property
    def nbytes(self) -> int:
        return self.inner.nbytes


class Stepper:
    """``runs`` runs of agent ``name`` on ``task``, stepped as the runner steps them."""

    def __init__(self, task, name: str, runs: int, *, engine: str | None = None, preset: str = "paper") -> None:
        options = {"engine": engine} if engine else {}
        self.agent = build_agent(name, task, list(range(runs)), preset=preset, **options)
        self.env = GridWorldVectorEnv(task, runs)
        self.runs = runs
        self.timer = PlanTimer(self.agent) if hasattr(self.agent, "plans_computed") else None
        obs, _ = self.env.reset(seed=list(range(runs)))
        self.agent.reset(obs)

    def advance(self, steps: int) -> tuple[float, float]:
        """Step ``steps`` times; ``(wall seconds, seconds spent planning)``."""
        agent, env = self.agent, self.env
        planned = self.timer.seconds if self.timer else 0.0
        start = time.perf_counter()
        for _ in range(steps):
            actions = agent.act()
            obs, rewards, term, trunc, _ = env.step(actions)
            agent.observe(actions, obs, rewards, term, trunc)
            ended = term | trunc
            if ended.any():
                rows = np.flatnonzero(ended)
                agent.end_episode(rows)
                obs, _ = env.reset(options={"reset_mask": ended})
                agent.reset(obs[rows], rows)
        wall = time.perf_counter() - start
        return wall, (self.timer.seconds - planned if self.timer else 0.0)

    def rates(self, steps: int, repeats: int) -> tuple[Measure, Measure]:
        """Agent-steps per second ``(planning excluded, planning included)`` over ``repeats`` stretches."""
        self.advance(max(20, steps // 10))  # compile, first plans
        excluded, included = [], []
        for _ in range(repeats):
            wall, plan = self.advance(steps)
            excluded.append(self.runs * steps / (wall - plan))
            included.append(self.runs * steps / wall)
        return Measure(tuple(excluded)), Measure(tuple(included))


def stepping(quick: bool) -> list[str]:
    runs, steps, repeats = 100, (300 if quick else 2000), 3
    small, large = paper_task("maze-11x11", stochastic=True), paper_task("maze-31x31", stochastic=True)
    rows, results = [], {}
    for name in AGENTS:
        r11, _ = Stepper(small, name, runs).rates(steps, repeats)
        r31, with_plans = Stepper(large, name, runs).rates(steps, repeats)
        if name in ACTIVE:
            dense_steps = 5 if quick else 20
            base, _ = Stepper(large, name, runs, engine="dense").rates(dense_steps, 2)
            baseline = f"dense engine {base.text()}"
        else:
            base, _ = Stepper(large, name, 1).rates(steps * 5, repeats)
            baseline = f"one run at a time {base.text()}"
        results[name] = r31
        incl = with_plans.text() if name == "dpefe" else ""
        growth = ratio(r11.median, r31.median)
        rows.append([name, r11.text(), r31.text(), growth, incl, baseline, ratio(r31.median, base.median)])
    header = ["agent", "11x11", "31x31", "step cost 31/11", "31x31 incl. plans", "baseline (31x31)", "speed-up"]
    title = (
        f"agent-steps per second, {runs} runs stepped together, stochastic mazes, paper preset, planning excluded "
        f"(median [min-max] of {repeats} stretches of {steps} steps)"
    )
    return [table(title, header, rows)]


def memory(quick: bool) -> list[str]:
    task = paper_task("maze-31x31", stochastic=True)
    runs = 100
    lines = []
    rows = []
    for name in ACTIVE:
        sparse = Stepper(task, name, runs)
        sparse.advance(200 if quick else 1000)
        per_run = sparse.agent.nbytes / runs
        dense = Stepper(task, name, 2, engine="dense")
        dense.advance(5)
        dense_per_run = dense.agent.nbytes / 2
        slots = sparse.agent.engine.counts.width
        rows.append(
            [
                name,
                f"{per_run / 2**20:.2f}",
                f"{runs * per_run / 2**20:.0f}",
                f"{dense_per_run / 2**20:.1f}",
                f"{runs * dense_per_run / 2**20:,.0f}",
                ratio(dense_per_run, per_run),
                slots,
            ]
        )
    header = ["agent", "MiB per run", f"MiB for {runs} runs", "dense: per run", f"dense: {runs} runs", "saved", "slots"]
    lines.append(
        table("memory of the arrays an agent holds, 31x31 stochastic maze (after its first steps)", header, rows)
    )
    return lines


def whole_episodes(quick: bool) -> list[str]:
    """DPEFE from a flat prior through whole episodes on the 31x31 maze, re-plans included."""
    task = paper_task("maze-31x31", stochastic=True)
    runs, episodes = 100, (1 if quick else 3)
    warm = paper_task("maze-11x11", stochastic=True, max_steps=50)
    run_batch(
        GridWorldVectorEnv(warm, 2), build_agent("dpefe", warm, [0, 1]), seeds=[0, 1], env_seeds=[0, 1], episodes=1
    )
    agent = build_agent("dpefe", task, list(range(runs)))
    timer = PlanTimer(agent)
    start = time.perf_counter()
    results = run_batch(
        GridWorldVectorEnv(task, runs), agent, seeds=list(range(runs)), env_seeds=list(range(runs)), episodes=episodes
    )
    wall = time.perf_counter() - start
    steps = sum(e.steps for r in results for e in r.episodes)
    rows = [
        [
            f"{runs} x {episodes}",
            f"{steps:,}",
            f"{wall:.1f}",
            f"{steps / wall:,.0f}",
            f"{timer.calls} calls, {int(agent.plans_computed.sum()):,} plans",
            f"{timer.seconds / wall:.0%}",
            f"{timer.seconds / agent.plans_computed.sum() * 1e3:.2f}",
        ]
    ]
    header = ["runs x episodes", "agent-steps", "seconds", "agent-steps/s", "planning", "share", "ms per plan"]
    return [
        table("DPEFE through whole episodes from a flat prior, 31x31 stochastic maze, re-plans included", header, rows)
    ]


ROLLOUT_AGENTS = ("random", "q-learning", "dyna-q", "aif-t1")


def _runner_rate(task, name: str, runs: int, episodes: int, compiled: bool) -> tuple[float, int]:
    """Agent-steps per second of :func:`run_batch` for ``runs`` runs of ``episodes`` episodes: ``(rate, steps)``."""
    seeds = list(range(runs))
    agent = build_agent(name, task, seeds)
    env = GridWorldVectorEnv(task, runs)
    start = time.perf_counter()
    results = run_batch(env, agent, seeds=seeds, env_seeds=seeds, episodes=episodes, compiled=compiled)
    wall = time.perf_counter() - start
    steps = sum(r.steps for r in results)
    return steps / wall, steps


def rollouts(quick: bool) -> list[str]:
    """The runner's own path: whole episodes through the compiled rollouts against batch steps, 100 runs together
    and one run alone (the last run of a batch, whose steps pay the batch step's fixed cost alone)."""
    task = paper_task("maze-31x31", stochastic=True, max_steps=2000 if quick else 10_000)
    warm = paper_task("maze-11x11", stochastic=True, max_steps=50)
    episodes, repeats = (2, 1) if quick else (3, 3)
    rows = []
    for name in ROLLOUT_AGENTS:
        _runner_rate(warm, name, 2, 1, True)  # compile
        line = [name]
        for runs in (100, 1):
            many = episodes * (4 if runs == 1 else 1)
            fast = Measure(tuple(_runner_rate(task, name, runs, many, True)[0] for _ in range(repeats)))
            slow, steps = _runner_rate(task, name, runs, many if runs == 1 else 1, False)
            line += [fast.text(), f"{slow:,.0f}", ratio(fast.median, slow)]
        rows.append(line)
    header = ["agent", "100 runs: compiled", "batch steps", "speed-up", "1 run: compiled", "batch steps", "speed-up"]
    title = (
        "the runner's agent-steps per second, whole episodes on the 31x31 stochastic maze (paper preset, time-out "
        f"{task.max_steps}), compiled rollouts against batch steps measured in the same run (median [min-max] of "
        f"{repeats})"
    )
    return [table(title, header, rows)]
