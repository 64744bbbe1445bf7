"""The runner: steps a batch of N runs (one agent, N seeds) through their episodes, together.

A batch is one vector environment of N copies and one agent holding N runs. Each run's randomness comes from its
own seed (:class:`~dpefe._src.seeds.RunSeeds`: the environment's copy is seeded from the ``env`` child, the agent
from the others), so a run yields the same rows whatever batch it is in. Episodes end at different steps in
different runs: a run that ends an episode is reset alone (``reset_mask``) while the others go on, and a run that
has done all its episodes leaves the batch.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence

import numpy as np

from ..agents.protocol import Agent
from ..agents.rollouts import compiled_rollout
from ..envs.vector import GridWorldVectorEnv
from ..errors import ConfigError, raise_pending_stop
from ..seeds import RunSeeds
from .results import EpisodeRow, RunResult

__all__ = ["run_batch", "run_seeds", "RunResult", "Watch"]


#: Seconds between two calls of ``on_steps``.
HEARTBEAT = 0.5


def run_batch(
    env,
    agent: Agent,
    *,
    seeds: Sequence[int],
    env_seeds: Sequence[int],
    episodes: int,
    tell_goals: bool = False,
    keep_preferences: bool = False,
    on_run: Callable[[RunResult], None] | None = None,
    on_steps: Callable[[int], None] | None = None,
    on_rows: Callable[[list[tuple[int, EpisodeRow]]], None] | None = None,
    compiled: bool = True,
    watch: Watch | None = None,
) -> list[RunResult]:
    """Run ``episodes`` episodes in each of the ``N`` runs of ``agent`` on the N copies of ``env``.

    Args:
        env: a vector environment with autoreset disabled (``reset(seed=..., options={"reset_mask": m})``,
            ``step(actions) -> (obs, rewards, terminated, truncated, info)``); ``info["goal"]`` is optional, and
            ``info["success"]`` says which episodes reached their goal (without it: a terminal step with a
            positive reward).
        agent: an agent holding ``N`` runs.
        seeds: the runs' seeds (for the results); env_seeds: the copies' seeds.
        episodes: episodes per run.
        tell_goals: tell the agent each episode's goal (``info["goal"]``) before it starts (a told goal change).
        keep_preferences: put the agent's final ``C`` of each run in its result.
        on_run, on_steps, on_rows: called with each run's result as soon as it is finished, about every
            :data:`HEARTBEAT` s with the agent-steps taken since, and with the rows of the episodes just finished
            as ``(seed, row)`` pairs.
        compiled: advance the runs in a compiled rollout where the agent and the environment have one
            (:mod:`dpefe._src.agents.rollouts`; the same rows, faster); False: always batch steps.
        watch: told of every episode start, decision and step (:class:`Watch`, as :func:`dpefe.trace`; batch steps).
    Returns the results in the order of ``seeds``.
    """
    from .. import checks

    compiled, episodes = checks.flag("compiled", compiled), checks.whole_number("episodes", episodes, low=1)
    watch = watch or _UNWATCHED
    env, info = _start(env, agent, env_seeds, tell_goals, watch)
    tally = _Tally(seeds, info, on_run, agent if keep_preferences else None)
    active, actions = np.arange(len(seeds)), np.zeros(len(seeds), dtype=np.int64)
    heartbeat = _Heartbeat(on_steps)
    on_grid = compiled and watch is _UNWATCHED and type(env) is GridWorldVectorEnv  # a subclass may change any step
    rollout = compiled_rollout(env, agent, tally=tally, heartbeat=heartbeat, actions=actions) if on_grid else None
    while active.size:
        if rollout is not None:
            ended, outcome = rollout.advance(active)
        else:
            ended, outcome = _batch_step(env, agent, active, actions, tally, heartbeat, watch)
        if ended.size:
            agent.end_episode(ended)
            finished, again = tally.end(ended, outcome, episodes)
            if on_rows is not None:
                on_rows([(int(seeds[n]), tally.history[n][-1]) for n in ended])
            if again.size:
                _restart(env, agent, tally, again, tell_goals, watch)
            active = np.setdiff1d(active, finished, assume_unique=True) if finished.size else active
    heartbeat.flush()
    return tally.results()


class Watch:
    """What :func:`run_batch` tells a watcher (every method does nothing here; :func:`dpefe.trace` records)."""

    def started(self, rows: np.ndarray, observations: np.ndarray, info: dict) -> None:
        """New episodes began in ``rows`` (of the agent's runs) with these first observations ``[N]`` and info."""

    def deciding(self, agent: Agent, rows: np.ndarray) -> None:
        """``agent`` is about to act in ``rows``."""

    def stepped(self, rows: np.ndarray, actions, observations, rewards, terminated, truncated, info: dict) -> None:
        """The runs ``rows`` took ``actions [N]`` and the env answered (arrays ``[N]``, of every copy)."""


_UNWATCHED = Watch()


def _batch_step(env, agent: Agent, active: np.ndarray, actions: np.ndarray, tally: _Tally, heartbeat: _Heartbeat,
                watch: Watch = _UNWATCHED):  # fmt: skip
    """One step of every run of ``active``: ``(runs whose episode ended, (success, terminated, truncated) [N])``."""
    heartbeat.add(active.size)
    watch.deciding(agent, active)
    actions[active] = agent.act(active)
    obs, rewards, terminated, truncated, info = env.step(actions)
    watch.stepped(active, actions, obs, rewards, terminated, truncated, info)
    if active.size == actions.size:  # no gathers: every run stepped
        agent.observe(actions, obs, rewards, terminated, truncated, active)
        tally.step(slice(None), rewards)
        ended = np.flatnonzero(terminated | truncated)
    else:
        agent.observe(actions[active], obs[active], rewards[active], terminated[active], truncated[active], active)
        tally.step(active, rewards[active])
        ended = active[terminated[active] | truncated[active]]
    if ended.size == 0:
        return ended, ()
    success = info["success"] if "success" in info else terminated & (rewards > 0)
    return ended, (success, terminated, truncated)


def _start(env, agent: Agent, env_seeds: Sequence[int], tell_goals: bool, watch: Watch = _UNWATCHED):
    """The first episode of every copy and run: ``(env, info)``. A vector env that resets copies by itself is
    refused (the runner resets each copy when its run wants to); one that does not freeze ended copies is
    wrapped in :class:`FreezeEnded`."""
    from gymnasium.vector import AutoresetMode

    mode = getattr(env, "metadata", {}).get("autoreset_mode", AutoresetMode.DISABLED)
    if mode not in (AutoresetMode.DISABLED, AutoresetMode.DISABLED.value):
        raise ConfigError(
            "env",
            f"the vector env resets its copies itself (autoreset_mode {mode}); make it with "
            "vector_kwargs={'autoreset_mode': gymnasium.vector.AutoresetMode.DISABLED}",
        )
    if not getattr(env, "freezes_ended_copies", False):
        env = FreezeEnded(env)
    obs, info = env.reset(seed=list(env_seeds))
    if tell_goals:
        agent.tell_goal(np.asarray(info["goal"]))
    agent.reset(obs)
    watch.started(np.arange(agent.num_runs), obs, info)
    return env, info


class FreezeEnded:
    """A vector env with autoreset disabled whose ended copies must be reset before the next step (Gymnasium's
    ``SyncVectorEnv``, say), given the runner's semantics: a copy that ended stays as it was, with reward 0 and
    its flags set, until it is reset. Its env is reset behind the scenes before each step; only copies whose runs
    are done are ever stepped so, so the draws this takes change no row."""

    freezes_ended_copies = True

    def __init__(self, env) -> None:
        self.env, self.num_envs = env, env.num_envs
        self.ended = np.zeros(self.num_envs, dtype=bool)
        self.last: tuple[np.ndarray, ...] = ()

    def reset(self, *, seed=None, options=None):
        rows = np.ones(self.num_envs, dtype=bool) if not options else options["reset_mask"].copy()
        obs, info = self.env.reset(seed=seed, options=options)  # Gymnasium pops the mask from the options
        self.ended[rows] = False
        return obs, info

    def step(self, actions: np.ndarray):
        held = self.ended.copy()
        if held.any():
            self.env.reset(options={"reset_mask": held})
        obs, rewards, terminated, truncated, info = (np.array(x) if i < 4 else x for i, x in enumerate(
            self.env.step(actions)))  # fmt: skip
        if held.any():
            for now, before in zip((obs, terminated, truncated), self.last, strict=True):
                now[held] = before[held]
            rewards[held] = 0.0
        self.ended |= terminated | truncated
        self.last = (obs.copy(), terminated.copy(), truncated.copy())
        return obs, rewards, terminated, truncated, info

    def close(self) -> None:
        self.env.close()


def _restart(env, agent: Agent, tally: _Tally, rows: np.ndarray, tell_goals: bool, watch: Watch = _UNWATCHED) -> None:
    """New episodes in the copies and runs ``rows`` (the goal told first, if goals are told)."""
    mask = np.zeros(agent.num_runs, dtype=bool)
    mask[rows] = True
    obs, info = env.reset(options={"reset_mask": mask})
    tally.started(rows, info)
    if tell_goals:
        agent.tell_goal(np.asarray(info["goal"])[rows], rows)
    agent.reset(obs[rows], rows)
    watch.started(rows, obs, info)


class _Heartbeat:
    """Counts agent-steps and hands them to ``report`` about every :data:`HEARTBEAT` seconds."""

    def __init__(self, report: Callable[[int], None] | None) -> None:
        self.report, self.unreported, self.next = report, 0, time.perf_counter() + HEARTBEAT

    def add(self, steps: int) -> None:
        raise_pending_stop()
        self.unreported += steps
        if self.report is not None and time.perf_counter() > self.next:
            self.flush()
            self.next = time.perf_counter() + HEARTBEAT

    def flush(self) -> None:
        if self.report is not None and self.unreported:
            self.report(self.unreported)
        self.unreported = 0


class _Tally:
    """The episodes of a batch of runs as they happen: steps and score of the episode under way, its goal and
    start, the episodes done; a run's result is handed to ``on_run`` as soon as it has all its episodes."""

    def __init__(
        self, seeds: Sequence[int], info: dict, on_run: Callable[[RunResult], None] | None, keep: Agent | None
    ) -> None:
        N = len(seeds)
        self.seeds, self.on_run, self.keep = seeds, on_run, keep
        self.clock, self.share = time.perf_counter(), 0.0  # the share of the wall time of a run still running
        self.goal = np.array(info.get("goal", np.full(N, -1)))
        self.start = np.array(info.get("state", np.full(N, -1)))
        self.steps = np.zeros(N, dtype=np.int64)
        self.score = np.zeros(N)
        self.done = np.zeros(N, dtype=np.int64)
        self.total = np.zeros(N, dtype=np.int64)
        self.history: list[list[EpisodeRow]] = [[] for _ in range(N)]
        self._results: dict[int, RunResult] = {}

    def step(self, rows, rewards: np.ndarray) -> None:
        self.steps[rows] += 1
        self.score[rows] += rewards

    def end(self, ended: np.ndarray, outcome: tuple[np.ndarray, ...], episodes: int) -> tuple[np.ndarray, np.ndarray]:
        """Record the episodes that ended in ``ended`` (``outcome``: success, terminated, truncated, ``[N]``
        each); ``(runs finished, runs to reset)``."""
        success, terminated, truncated = outcome
        for n in ended:
            row = EpisodeRow(
                int(self.done[n]), int(self.steps[n]), float(self.score[n]), bool(success[n]), int(self.goal[n]),
                int(self.start[n]), bool(terminated[n]), bool(truncated[n]),
            )  # fmt: skip
            self.history[n].append(row)
        self.done[ended] += 1
        self.total[ended] += self.steps[ended]
        self.steps[ended] = 0
        self.score[ended] = 0.0
        finished = ended[self.done[ended] >= episodes]
        if finished.size:
            now = time.perf_counter()
            self.share += (now - self.clock) / (len(self.seeds) - len(self._results))
            self.clock = now
        for n in finished:
            C = None if self.keep is None else np.array(self.keep.C[n])  # type: ignore[attr-defined]
            self._results[n] = RunResult(int(self.seeds[n]), self.history[n], self.share, int(self.total[n]), C)
            if self.on_run is not None:
                self.on_run(self._results[n])
        return finished, ended[self.done[ended] < episodes]

    def started(self, rows: np.ndarray, info: dict) -> None:
        """New episodes began in ``rows``: their goals and start states."""
        self.goal[rows] = np.asarray(info.get("goal", self.goal))[rows]
        self.start[rows] = np.asarray(info.get("state", self.start))[rows]

    def results(self) -> list[RunResult]:
        return [self._results[n] for n in range(len(self.seeds))]


def run_seeds(
    make_env: Callable[[int], object],
    make_agent: Callable[[list[int]], Agent],
    seeds: Sequence[int],
    *,
    episodes: int,
    batch_size: int | None = None,
    **options: object,
) -> list[RunResult]:
    """Run every seed, ``batch_size`` seeds at a time (default: all in one batch).

    Args:
        make_env: ``num_envs -> vector environment``.
        make_agent: ``run seeds -> agent`` holding one run per seed (seeding each from the run's
            :class:`~dpefe._src.seeds.RunSeeds`, as :func:`~dpefe._src.experiments.agents.build_agent` does).
        seeds: run seeds.
        episodes: episodes per run.
        batch_size: runs stepped together.
        options: passed on to :func:`run_batch` (``tell_goals``, ``on_run``, ``on_steps``, ...).
    """
    from .. import checks

    episodes = checks.whole_number("episodes", episodes, low=1)
    seeds = [int(s) for s in checks.seed_list(seeds)]
    size = len(seeds) if batch_size is None else checks.whole_number("batch_size", batch_size, low=1)
    out: list[RunResult] = []
    for i in range(0, len(seeds), size):
        batch = seeds[i : i + size]
        env = make_env(len(batch))
        agent = make_agent(batch)
        out.extend(
            run_batch(
                env,
                agent,
                seeds=batch,
                env_seeds=[RunSeeds(s).env_int for s in batch],
                episodes=episodes,
                **options,  # type: ignore[arg-type]
            )
        )
        close = getattr(env, "close", None)
        if close is not None:
            close()
    return out
