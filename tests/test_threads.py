"""The thread policy: one thread for small calls, one per part up to the allowed count for large ones, a fixed count
from set_threads or NUMBA_NUM_THREADS; and every count gives the same numbers."""

from __future__ import annotations

import numba
import numpy as np
import pytest

import dpefe
from dpefe import ConfigError, build_agent, paper_task
from dpefe._src import threads
from dpefe._src.threads import PARALLEL_WORK, call_threads, threads_for


@pytest.fixture(autouse=True)
def by_work(monkeypatch):
    """Each test starts with the default policy, whatever the environment of the test run says."""
    monkeypatch.delenv("NUMBA_NUM_THREADS", raising=False)
    dpefe.set_threads(None)
    yield
    dpefe.set_threads(None)


def test_a_call_below_the_break_even_or_of_one_part_runs_on_one_thread(monkeypatch):
    monkeypatch.setattr(numba, "get_num_threads", lambda: 8)
    assert call_threads(100, PARALLEL_WORK / 2) == 1
    assert call_threads(1, 100 * PARALLEL_WORK) == 1
    assert call_threads(0, 100 * PARALLEL_WORK) == 1


def test_a_large_call_takes_one_thread_per_part_up_to_numbas_count(monkeypatch):
    monkeypatch.setattr(numba, "get_num_threads", lambda: 8)
    assert call_threads(3, PARALLEL_WORK) == 3
    assert call_threads(100, 10 * PARALLEL_WORK) == 8
    monkeypatch.setattr(numba, "get_num_threads", lambda: 1)  # a pool worker
    assert call_threads(100, 10 * PARALLEL_WORK) == 1


def test_set_threads_fixes_every_calls_count_whatever_its_size():
    dpefe.set_threads(1)
    assert dpefe.get_threads() == 1
    assert call_threads(100, 100 * PARALLEL_WORK) == 1
    if numba.config.NUMBA_NUM_THREADS >= 2:
        dpefe.set_threads(2)
        assert call_threads(100, PARALLEL_WORK / 100) == 2
        assert call_threads(1, PARALLEL_WORK / 100) == 1  # never more threads than parts
    dpefe.set_threads(None)
    assert dpefe.get_threads() is None


def test_numba_num_threads_in_the_environment_fixes_the_count_and_set_threads_overrides_it(monkeypatch):
    monkeypatch.setenv("NUMBA_NUM_THREADS", "1")
    assert dpefe.get_threads() == 1
    assert call_threads(100, 100 * PARALLEL_WORK) == 1
    if numba.config.NUMBA_NUM_THREADS >= 2:
        dpefe.set_threads(2)
        assert call_threads(100, PARALLEL_WORK / 100) == 2


@pytest.mark.parametrize("n", [0, -1, 1.5, True, "2", 10_000])
def test_set_threads_refuses_what_is_not_a_thread_count(n):
    with pytest.raises(ConfigError, match="threads"):
        dpefe.set_threads(n)
    assert dpefe.get_threads() is None


def test_threads_for_sets_numbas_count_inside_and_restores_it():
    before = numba.get_num_threads()
    with threads_for(100, PARALLEL_WORK / 10) as n:
        assert n == 1 == numba.get_num_threads()
    assert numba.get_num_threads() == before
    with pytest.raises(RuntimeError):
        with threads_for(100, PARALLEL_WORK / 10):
            raise RuntimeError
    assert numba.get_num_threads() == before


def _steps(agent_name: str, runs: int, steps: int) -> dict[str, np.ndarray]:
    """``steps`` batch steps of ``runs`` runs on the 21x21 stochastic maze: the actions and the agent's beliefs."""
    from dpefe import GridWorldVectorEnv

    task = paper_task("maze-21x21", stochastic=True)
    agent = build_agent(agent_name, task, list(range(runs)))
    env = GridWorldVectorEnv(task, runs)
    obs, _ = env.reset(seed=list(range(runs)))
    agent.reset(obs)
    actions = []
    for _ in range(steps):
        a = agent.act()
        obs, rewards, term, trunc, _ = env.step(a)
        agent.observe(a, obs, rewards, term, trunc)
        actions.append(a)
    out = {"actions": np.array(actions), "qs": agent.engine.qs.copy()}
    if agent_name == "dpefe":
        out["G"] = agent.plans.G.copy()
    return out


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs two numba threads")
@pytest.mark.parametrize("agent", ["aif-t1", "dpefe"])
def test_one_thread_and_two_give_the_same_numbers(agent):
    """Perception, the one-step EFE and the plans, every parallel call forced onto one thread and onto two."""
    dpefe.set_threads(1)
    one = _steps(agent, 40, 30)
    dpefe.set_threads(2)
    two = _steps(agent, 40, 30)
    assert one.keys() == two.keys()
    for name in one:
        np.testing.assert_array_equal(one[name], two[name], err_msg=name)


def test_the_readme_plan_of_one_run_is_planned_on_one_thread(monkeypatch):
    """One plan has one part: its call must not start numba's threads (on a busy machine they cost it 8x)."""
    seen = []
    real = threads.call_threads
    monkeypatch.setattr(threads, "call_threads", lambda parts, seconds: seen.append(real(parts, seconds)) or seen[-1])
    task = paper_task("maze-31x31", stochastic=True)
    C = np.zeros(task.num_states)
    C[task.goal] = 1.0
    dpefe.dp_efe(dpefe.FullyObserved(task.num_states), task.transition_slices(), C, 80)
    assert seen == [1]
