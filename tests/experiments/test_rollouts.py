"""The compiled rollouts (AIF (T = 1), DPEFE, Q-learning, Dyna-Q and the random agent on a grid world, advanced run by
run) give the runner's batch steps' numbers.

Each case runs the same seeds twice, through batch steps (``compiled=False``) and through the compiled rollout,
and compares every episode row and the agents' whole state at the end (beliefs, counts, desirabilities, step
counters, model versions, plans, Q tables, the random streams' next numbers) for equality, not closeness: the rollout
calls the same compiled functions in the same order. A spy on the compiled loops records why runs stopped, so each
case shows which of the rollout's exits it took (an episode's end, uniforms running out, a table growing, the step
budget).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from dpefe import ConfigError, GridWorldVectorEnv, build_agent, paper_task, run_batch
from dpefe._src import seeds as streams
from dpefe._src import threads as thread_policy
from dpefe._src.agents import rollouts
from dpefe._src.agents.aif import AIFT1Agent
from dpefe._src.agents.baselines import QLearningAgent
from dpefe._src.agents.dpefe import DPEFEAgent
from dpefe._src.kernels import rollout as kernel
from dpefe._src.seeds import RunSeeds

SEEDS = [3, 8, 21, 40, 77]


def _state(agent) -> dict[str, np.ndarray]:
    """Every array of the agent's compiled state (beliefs, tables, counters, desirabilities, goals, plans, Q tables,
    Dyna-Q's model; the random streams as their next numbers), by its path in the record."""
    out = {"stream": _upcoming(agent.random)}
    if not isinstance(agent, QLearningAgent | AIFT1Agent | DPEFEAgent):
        return out
    out.update(_arrays(agent.compiled_state()._replace(stream=())))
    if isinstance(agent, DPEFEAgent):
        out["plans_computed"] = agent.plans_computed
    return out


def _arrays(record, prefix: str = "") -> dict[str, np.ndarray]:
    if isinstance(record, np.ndarray):
        return {prefix: record}
    if not isinstance(record, tuple):
        return {}
    names = getattr(record, "_fields", range(len(record)))
    return {
        k: v for name, part in zip(names, record, strict=True) for k, v in _arrays(part, f"{prefix}.{name}").items()
    }


def _upcoming(streams) -> np.ndarray:
    """The next 900 numbers of every row of ``streams`` (drawn: call it last)."""
    return np.concatenate([streams.draw(np.arange(streams.n), size=300) for _ in range(3)], axis=1)


class Exits:
    """Spies on the compiled loops: the statuses their runs stopped with."""

    def __init__(self, monkeypatch) -> None:
        self.seen: set[int] = set()
        monkeypatch.setattr(streams, "MAX_BLOCK", streams.MIN_BLOCK)  # short runs run out of their numbers too
        for name in ("advance_aif_grid", "advance_dpefe_grid", "advance_tabular_grid"):
            monkeypatch.setattr(kernel, name, self._spy(getattr(kernel, name)))

    def _spy(self, inner):
        def spy(*args):
            inner(*args)
            self.seen.update(int(s) for s in args[-1][0])

        return spy


def _both(task, episodes, *, agent="aif-t1", preset="paper", seeds=SEEDS, tell_goals=False, **options):
    runs = {}
    for compiled in (False, True):
        made = build_agent(agent, task, seeds, preset=preset, **options)
        env = GridWorldVectorEnv(task, len(seeds))
        results = run_batch(
            env, made, seeds=seeds, env_seeds=[RunSeeds(s).env_int for s in seeds], episodes=episodes,
            compiled=compiled, keep_preferences=agent in ("aif-t1", "dpefe"), tell_goals=tell_goals,
        )  # fmt: skip
        runs[compiled] = results, made, env
    return runs[False], runs[True]


def _assert_same(batched, compiled) -> None:
    (rows_b, agent_b, env_b), (rows_c, agent_c, env_c) = batched, compiled
    assert [r.seed for r in rows_b] == [r.seed for r in rows_c]
    for b, c in zip(rows_b, rows_c, strict=True):
        assert b.episodes == c.episodes
        assert b.steps == c.steps
        if b.preferences is not None:
            np.testing.assert_array_equal(b.preferences, c.preferences)
    state_b, state_c = _state(agent_b), _state(agent_c)
    for name, env in (("b", env_b), ("c", env_c)):
        copies = env.copies
        state = state_b if name == "b" else state_c
        state.update({f"env.{k}": getattr(copies, k) for k in ("position", "observation", "goal", "elapsed")})
        state["env.stream"] = _upcoming(copies.streams)
    assert state_b.keys() == state_c.keys()
    for name in state_b:
        np.testing.assert_array_equal(state_b[name], state_c[name], err_msg=name)


CASES = {
    "stochastic 11x11, paper preset": (dict(maze="maze-11x11", stochastic=True, max_steps=400), 6, {}),
    "stochastic 11x11, reference preset": (
        dict(maze="maze-11x11", stochastic=True, max_steps=400),
        6,
        {"preset": "reference"},
    ),
    "deterministic 11x11, paper preset": (dict(maze="maze-11x11"), 6, {}),
    "goal change every 2 episodes, 21x21": (
        dict(maze="maze-21x21", stochastic=True, goal_change_every=2, max_steps=300),
        5,
        {},
    ),
    "time-outs of 60 steps": (dict(maze="maze-11x11", stochastic=True, max_steps=60), 8, {}),
    "time-outs of 40 steps, reference preset (the timed-out step not learned)": (
        dict(maze="maze-11x11", stochastic=True, max_steps=40),
        8,
        {"preset": "reference"},
    ),
    "DPEFE, time-outs of 40 steps, reference preset": (
        dict(maze="maze-11x11", stochastic=True, max_steps=40),
        8,
        {"agent": "dpefe", "preset": "reference"},
    ),
    "refreshed each episode, with novelty": (
        dict(maze="maze-11x11", stochastic=True),
        5,
        {"refresh": "episode", "novelty": 0.5},
    ),
    "no ambiguity, a precision schedule, e = 100": (
        dict(maze="maze-11x11", stochastic=True),
        5,
        {"ambiguity": False, "initial_alpha": 16.0, "initial_alpha_steps": 30, "alpha": 2.0, "e": 100.0},
    ),  # fmt: skip
    "known transitions": (dict(maze="maze-11x11", stochastic=True), 4, {"model": "true"}),
    "Q-learning, 21x21 with goal change": (
        dict(maze="maze-21x21", stochastic=True, goal_change_every=3, max_steps=300),
        9,
        {"agent": "q-learning"},
    ),
    "Q-learning, reference preset": (
        dict(maze="maze-11x11", stochastic=True),
        8,
        {"agent": "q-learning", "preset": "reference"},
    ),
    "Dyna-Q, 21x21": (dict(maze="maze-21x21", stochastic=True), 6, {"agent": "dyna-q"}),
    "Dyna-Q with 40 replays, first-index ties": (
        dict(maze="maze-11x11"),
        6,
        {"agent": "dyna-q", "planning_steps": 40, "tie_break": "first"},
    ),
    "DPEFE, stochastic 11x11 (a plan every 80 steps)": (
        dict(maze="maze-11x11", stochastic=True, max_steps=400),
        5,
        {"agent": "dpefe"},
    ),
    "DPEFE re-planning when the model changes, gamma 4": (
        dict(maze="maze-11x11", stochastic=True, max_steps=300),
        4,
        {"agent": "dpefe", "replan": "model-change", "gamma": 4.0, "horizon": 20},
    ),  # fmt: skip
    "DPEFE receding, refreshed each episode": (
        dict(maze="maze-11x11", max_steps=200),
        4,
        {"agent": "dpefe", "replan": "receding", "refresh": "episode", "horizon": 12},
    ),  # fmt: skip
    "DPEFE, reference preset (one plan per episode, then random)": (
        dict(maze="maze-11x11", stochastic=True, max_steps=400),
        5,
        {"agent": "dpefe", "preset": "reference"},
    ),
    "DPEFE, goal discovered after it moves (goal doubt)": (
        dict(maze="maze-11x11", stochastic=True, goal_change_every=2, max_steps=300),
        6,
        {"agent": "dpefe"},
    ),
    "DPEFE told the moved goal": (
        dict(maze="maze-11x11", stochastic=True, goal_change_every=2, max_steps=300),
        6,
        {"agent": "dpefe", "tell_goals": True},
    ),  # fmt: skip
    "random, time-outs of 500 steps": (dict(maze="maze-21x21", stochastic=True, max_steps=500), 4, {"agent": "random"}),
}


@pytest.mark.parametrize("case", list(CASES))
def test_the_compiled_rollout_gives_the_batch_steps_numbers(case, monkeypatch):
    spec, episodes, options = CASES[case]
    spec = dict(spec)
    task = paper_task(spec.pop("maze"), **spec)
    exits = Exits(monkeypatch)
    batched, compiled = _both(task, episodes, **options)
    _assert_same(batched, compiled)
    assert kernel.ENDED in exits.seen and kernel.ENV_STREAM in exits.seen  # it ran, episodes ended, streams refilled


@pytest.mark.parametrize("agent", ["aif-t1", "dyna-q", "dpefe"])
def test_every_exit_of_the_compiled_loop_is_taken_and_changes_no_number(agent, monkeypatch):
    monkeypatch.setattr(rollouts, "STEPS_PER_CALL", 40)  # budgets of 16 steps
    task = paper_task("maze-21x21", stochastic=True, max_steps=400)
    exits = Exits(monkeypatch)
    batched, compiled = _both(task, 4, agent=agent)
    _assert_same(batched, compiled)
    expected = {kernel.BUDGET, kernel.ENDED, kernel.AGENT_STREAM, kernel.ENV_STREAM}
    expected |= {kernel.GROW} if agent != "dyna-q" else set()  # tabular agents never grow
    assert exits.seen == (expected | {kernel.PLAN} if agent == "dpefe" else expected)


def test_a_run_is_the_same_alone_and_in_a_batch_on_the_compiled_rollout():
    task = paper_task("maze-11x11", stochastic=True, goal_change_every=2, max_steps=300)
    _, (alone, _, _) = _both(task, 5, seeds=[21])
    _, (batch, _, _) = _both(task, 5)
    assert alone[0].episodes == batch[SEEDS.index(21)].episodes


@pytest.mark.parametrize("agent", ["random", "dpefe"])
def test_the_rows_do_not_depend_on_how_many_numbers_the_streams_draw_ahead(agent, monkeypatch):
    """A stream's block sets how often a compiled run returns for numbers, never which numbers it gets."""
    task = paper_task("maze-11x11", stochastic=True, max_steps=300)
    results = {}
    for block in (streams.MIN_BLOCK, 4096):
        monkeypatch.setattr(streams, "MAX_BLOCK", block)
        results[block] = _both(task, 4, agent=agent)[1]
        assert results[block][1].random.arrays[0].shape[1] == block
    _assert_same(results[streams.MIN_BLOCK], results[4096])


@pytest.mark.parametrize("agent", ["aif-t1", "dpefe", "dyna-q"])
def test_the_rows_do_not_depend_on_how_many_threads_step_the_runs(agent, monkeypatch):
    """The compiled rollout steps chunks of runs in threads, as many as the thread policy gives (and the compiled
    parallel calls run on that many, up to numba's): one thread and three give the same rows and state."""
    task = paper_task("maze-11x11", stochastic=True, max_steps=200)
    results = {}
    for threads in (1, 3):
        monkeypatch.setattr(thread_policy, "call_threads", lambda parts, seconds, n=threads: min(parts, n))
        made = build_agent(agent, task, SEEDS, preset="paper")
        env = GridWorldVectorEnv(task, len(SEEDS))
        rows = run_batch(env, made, seeds=SEEDS, env_seeds=[RunSeeds(s).env_int for s in SEEDS], episodes=4)
        results[threads] = rows, made, env
    _assert_same(results[1], results[3])


def test_in_parallel_steps_every_run_once_in_chunks_and_raises_a_chunks_error(monkeypatch):
    from dpefe._src.kernels.records import Stops
    from dpefe._src.threads import in_parallel

    monkeypatch.setattr(thread_policy, "call_threads", lambda parts, seconds: min(parts, 3))
    rows = np.arange(10, 17)
    out = Stops(*(np.zeros(rows.size, dtype=np.int64) for _ in range(3)))
    seen = []

    def step(part, stops):
        seen.append(part.tolist())
        stops.status[:] = part
        stops.taken[:] = len(seen)

    in_parallel(step, rows, out, 1.0)
    assert sorted(seen) == [[10, 11], [12, 13], [14, 15, 16]]
    np.testing.assert_array_equal(out.status, rows)
    assert set(out.taken) == {1, 2, 3}

    def fails(part, stops):
        if part[0] == 14:
            raise ValueError("chunk 14")

    with pytest.raises(ValueError, match="chunk 14"):
        in_parallel(fails, rows, out, 1.0)


def test_only_the_pairs_with_a_compiled_rollout_get_one():
    task = paper_task("maze-11x11", stochastic=True)
    env = GridWorldVectorEnv(task, 2)
    make = lambda agent: rollouts.compiled_rollout(env, agent, tally=None, heartbeat=None, actions=None)  # noqa: E731
    assert isinstance(make(build_agent("aif-t1", task, [0, 1])), rollouts.AIFGridRollout)
    assert make(build_agent("aif-t1", task, [0, 1], engine="dense")) is None
    assert isinstance(make(build_agent("dpefe", task, [0, 1])), rollouts.DPEFEGridRollout)
    assert make(build_agent("caif", task, [0, 1], horizon=2)) is None
    for name in ("q-learning", "dyna-q", "random"):
        assert isinstance(make(build_agent(name, task, [0, 1])), rollouts.TabularGridRollout)

    class Tweaked(AIFT1Agent):  # a subclass may change any step, so it is stepped by the runner
        pass

    assert make(Tweaked(dataclasses.replace(task.learned_model(1e-8), log_C=None), seeds=[0, 1])) is None


def test_a_compiled_flag_that_is_not_a_bool_is_refused_in_one_line():
    task = paper_task("maze-11x11", max_steps=20)
    agent = build_agent("random", task, [0])
    with pytest.raises(ConfigError, match="compiled") as caught:
        run_batch(GridWorldVectorEnv(task, 1), agent, seeds=[0], env_seeds=[0], episodes=1, compiled="yes")
    assert caught.value.field == "compiled" and "\n" not in str(caught.value)
