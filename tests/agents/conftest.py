"""Shared helpers of the agent tests: a pass-through recorder, a spy on action distributions, a step loop and a
snapshot of an agent's per-row state.

None of these replaces any computation of an agent: the recorder forwards every call to the real agent, the spy
subclass calls the real ``_action_probabilities`` and only keeps a copy of its result.
"""

from __future__ import annotations

import copy
from collections.abc import Callable

import numpy as np

from dpefe import Agent, GridWorldVectorEnv
from dpefe._src.envs.grid import GridTask
from dpefe._src.tables import ColumnTable


class Recorder(Agent):
    """Forwards the protocol to ``inner`` and records, per row, the actions it chose and what it observed."""

    def __init__(self, inner: Agent, after_observe: Callable[[Agent, np.ndarray], None] | None = None) -> None:
        # No super().__init__: the recorder owns no random stream; the inner agent does all the work.
        self.inner = inner
        self.num_runs = inner.num_runs
        self.num_obs = inner.num_obs
        self.num_actions = inner.num_actions
        self.after_observe = after_observe
        self.actions: list[list[int]] = [[] for _ in range(inner.num_runs)]
        self.observations: list[list[int]] = [[] for _ in range(inner.num_runs)]

    def reset(self, observations, rows=None):
        rows = self.inner.rows(rows)
        for n, o in zip(rows, np.asarray(observations).reshape(-1), strict=True):
            self.observations[n].append(int(o))
        self.inner.reset(observations, rows)

    def act(self, rows=None):
        rows = self.inner.rows(rows)
        actions = self.inner.act(rows)
        for n, u in zip(rows, actions, strict=True):
            self.actions[n].append(int(u))
        return actions

    def observe(self, actions, observations, rewards, terminated, truncated, rows=None):
        rows = self.inner.rows(rows)
        for n, o in zip(rows, np.asarray(observations).reshape(-1), strict=True):
            self.observations[n].append(int(o))
        self.inner.observe(actions, observations, rewards, terminated, truncated, rows)
        if self.after_observe is not None:
            self.after_observe(self.inner, rows)

    def end_episode(self, rows=None):
        self.inner.end_episode(rows)


_SPIES: dict[type, type] = {}


def spy(cls: type) -> type:
    """A subclass of the active-inference agent class ``cls`` that keeps a copy of the last action distribution
    it sampled from (``last_p [k, U]``) and the rows and beliefs it was computed for."""
    if cls not in _SPIES:

        def _action_probabilities(self, rows):
            p = super(sub, self)._action_probabilities(rows)
            self.last_p = np.array(p, copy=True)
            self.last_rows = np.array(rows, copy=True)
            self.last_qs = np.array(self.qs[rows], copy=True)
            self.history.append((np.array(self.t[rows], copy=True), self.last_qs, self.last_p))
            return p

        def __init__(self, *args, **kwargs):
            self.history = []
            cls.__init__(self, *args, **kwargs)

        sub = type(f"Spy{cls.__name__}", (cls,), {"_action_probabilities": _action_probabilities, "__init__": __init__})
        _SPIES[cls] = sub
    return _SPIES[cls]


def step_loop(
    agent: Agent,
    task: GridTask,
    *,
    steps: int,
    env_seed: int = 0,
    before_act: Callable[[Agent], None] | None = None,
    after_act: Callable[[Agent, np.ndarray], None] | None = None,
) -> dict[str, list]:
    """Drive ``agent`` (all its rows) for ``steps`` steps on copies of ``task``, resetting copies whose episode
    ended (after ``end_episode``). Returns the per-row transitions ``(obs, action, next_obs, reward, terminated,
    truncated)`` and the number of episodes started per row."""
    n = agent.num_runs
    env = GridWorldVectorEnv(task, n)
    obs, _ = env.reset(seed=[env_seed + i for i in range(n)])
    agent.reset(obs)
    transitions: list[list[tuple]] = [[] for _ in range(n)]
    episodes = np.ones(n, dtype=np.int64)
    for _ in range(steps):
        if before_act is not None:
            before_act(agent)
        actions = agent.act()
        if after_act is not None:
            after_act(agent, actions)
        nxt, rewards, term, trunc, _ = env.step(actions)
        agent.observe(actions, nxt, rewards, term, trunc)
        for i in range(n):
            transitions[i].append((int(obs[i]), int(actions[i]), int(nxt[i]), float(rewards[i]), term[i], trunc[i]))
        obs = nxt
        ended = term | trunc
        if ended.any():
            agent.end_episode(np.flatnonzero(ended))
            obs, _ = env.reset(options={"reset_mask": ended})
            agent.reset(obs[ended], np.flatnonzero(ended))
            episodes[ended] += 1
    return {"transitions": transitions, "episodes": episodes}


#: Arrays shared by all rows whose first axis may have the batch's length by coincidence (``[U]``).
SHARED = frozenset({"log_E"})


def row_state(agent: Agent) -> dict[str, object]:
    """Every per-row array of ``agent`` (attributes whose first axis is the batch), its random streams
    included, as a deep copy: ``{name: array [N, ...]}`` plus the generators' states."""
    n = agent.num_runs
    out: dict[str, object] = {}
    holders = [(agent, ""), (agent.random, "random.")]
    engine = getattr(agent, "engine", None)
    if engine is not None:  # beliefs and counts live in the engine, counts in column tables
        holders.append((engine, "engine."))
        for key, table in vars(engine).items():
            if isinstance(table, ColumnTable) and table.runs == n:  # compared densely: slots may grow
                out[f"engine.{key}.counts"] = table.counts()
                out[f"engine.{key}.mean"] = table.mean()
    for holder, prefix in holders:
        for name, value in vars(holder).items():
            if name in SHARED:
                continue
            if isinstance(value, np.ndarray) and value.ndim >= 1 and value.shape[0] == n:
                out[prefix + name] = value.copy()
    out["random.generators"] = [copy.deepcopy(g.bit_generator.state) for g in agent.random._generators]
    return out


def assert_rows_equal(before: dict, after: dict, rows, *, changed_rows=None) -> None:
    """The entries of ``rows`` of every per-row array are the same in ``before`` and ``after``; if
    ``changed_rows`` is given, something of each of those rows changed (so the snapshot can see a change)."""
    for name in before:
        if name == "random.generators":
            for r in rows:
                assert before[name][r] == after[name][r], f"{name}[{r}] changed"
            continue
        for r in rows:
            np.testing.assert_array_equal(before[name][r], after[name][r], err_msg=f"{name}[{r}] changed")
    for r in changed_rows if changed_rows is not None else ():
        moved = [
            name
            for name in before
            if name != "random.generators" and not np.array_equal(before[name][r], after[name][r])
        ]
        assert moved, f"nothing of row {r} changed, so the snapshot cannot tell"


def learner(S, U, *, A=None, B=None, b=0.0, C=None, D=None, d=None, a=None, epsilon=1e-8, sparse=True):
    """A model as Algorithm 1's agents start: ``A`` known (identity by default) or learned from counts ``a``;
    ``B`` known, or learned from a flat prior of ``b + epsilon`` per entry; ``C``, ``D`` known or learned."""
    from dpefe import Dirichlet, FullyObserved, GenerativeModel

    if a is not None:
        O = np.shape(a)[0] if np.ndim(a) else S
        A = Dirichlet.from_counts(np.broadcast_to(np.asarray(a, dtype=float) + epsilon, (O, S)), ndim=2)
    elif A is None:
        A = FullyObserved(S)
    if B is None:
        B = Dirichlet.flat((S, S, U), float(b) + epsilon, sparse=sparse)
    if d is not None:
        D = Dirichlet.from_counts(np.broadcast_to(np.asarray(d, dtype=float) + epsilon, (S,)), ndim=1)
    return GenerativeModel.create(A, B, C, D)
