"""Traces: one run followed step by step, with what its agent believed, expected and chose.

:func:`trace` runs one agent run through its episodes with the runner itself (:func:`~dpefe.run_batch`, batch
steps), so a traced run takes the actions and scores the runner gives it, and records at every decision:

- the observation the decision was made on, the true state where the environment says it (``info["state"]``),
  the action, the reward and the end flags;
- the belief ``qs [S]`` (sparse rows where the agent's engine is sparse) and the preference ``C [O]``;
- the agent's :class:`~dpefe._src.agents.protocol.Decision`: the action distribution, each action's expected free
  energy and its terms ``efe = risk + ambiguity - novelty + future``, the plan's horizon left, or the tabular
  agents' action values.

:func:`trace_unit` traces a run of an experiment's agent with the seeds the runner gives that run, so a trace of a
stored run retells the stored episodes. A :class:`Trace` saves to one ``.npz`` file and loads back
(:meth:`Trace.save`, :func:`load_trace`).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np
import scipy.sparse as sp

from ..agents.engines import SparseEngine
from ..agents.protocol import Agent, Decision
from ..errors import ConfigError
from ..seeds import RunSeeds
from .files import refuse_to_replace, replacing
from .results import EpisodeRow
from .runner import Watch, run_batch

__all__ = ["Trace", "trace", "trace_unit", "load_trace", "TRACE_FORMAT"]

#: The version of the ``.npz`` layout :meth:`Trace.save` writes; a file of another is refused.
TRACE_FORMAT = 1

#: The per-decision arrays of a :class:`Trace` that any agent has, in order.
_STEP_FIELDS = ("episode", "t", "observation", "state", "action", "reward", "terminated", "truncated")
#: The :class:`~dpefe._src.agents.protocol.Decision` fields a trace keeps (when the agent gives them).
_DECISION_FIELDS = Decision._fields


@dataclass(frozen=True)
class Trace:
    """The decisions of one run, ``n`` of them, in order (a row per decision).

    Attributes:
        meta: what was traced: ``agent``, ``seed``, ``env_seed``, ``task``, ``num_states``, ``num_obs``,
            ``num_actions``, the ``recorded`` episodes (1-based) and the dpefe version.
        episode: ``[n]`` the episode (1-based); t: ``[n]`` the step within it (0-based).
        observation: ``[n]`` the observation the decision was made on; state: ``[n]`` the true state then (-1 where
            the environment does not say).
        action, reward, terminated, truncated: ``[n]`` the action taken and what followed it.
        belief: ``[n, S]`` the belief the decision was made on: a ``scipy.sparse.csr_array`` where the agent's
            engine is sparse, else dense; None for agents without one.
        preference: ``[n, O]`` the preference ``C`` at the decision; None for agents without one.
        probabilities, efe, risk, ambiguity, novelty, future, values: ``[n, U]``; horizon: ``[n]``: the
            :class:`~dpefe._src.agents.protocol.Decision` of each step (None where the agent has no such part).
        episodes: the recorded episodes' rows (steps, score, goal reached), as the runner stores them.
    """

    meta: dict[str, Any]
    episode: np.ndarray
    t: np.ndarray
    observation: np.ndarray
    state: np.ndarray
    action: np.ndarray
    reward: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    belief: np.ndarray | sp.csr_array | None = None
    preference: np.ndarray | None = None
    probabilities: np.ndarray | None = None
    efe: np.ndarray | None = None
    risk: np.ndarray | None = None
    ambiguity: np.ndarray | None = None
    novelty: np.ndarray | None = None
    future: np.ndarray | None = None
    horizon: np.ndarray | None = None
    values: np.ndarray | None = None
    episodes: list[EpisodeRow] = field(default_factory=list)

    def __len__(self) -> int:
        return int(self.action.size)

    def of_episode(self, episode: int) -> Trace:
        """The decisions of one recorded ``episode`` (1-based)."""
        if episode not in self.meta["recorded"]:
            raise ConfigError("episode", f"episode {episode} is not in the trace; it holds {self.meta['recorded']}")
        keep = np.flatnonzero(self.episode == episode)
        parts = {f.name: getattr(self, f.name) for f in fields(self) if f.name not in ("meta", "episodes")}
        parts = {k: None if v is None else v[keep] for k, v in parts.items()}
        rows = [r for r in self.episodes if r.episode + 1 == episode]
        return Trace(meta={**self.meta, "recorded": [episode]}, episodes=rows, **parts)

    def save(self, path: str | Path, *, force: bool = False) -> Path:
        """Write the trace to ``path`` (one ``.npz``, compressed), atomically; an existing file is refused unless
        ``force``. Returns the path written."""
        from .. import checks

        force = checks.flag("force", force)
        path = refuse_to_replace(path, field="out", force=force, new_only=True)
        arrays: dict[str, np.ndarray] = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in ("meta", "episodes") or value is None:
                continue
            if sp.issparse(value):
                csr = sp.csr_array(value)
                arrays.update({f"{f.name}.data": csr.data, f"{f.name}.indices": csr.indices,
                               f"{f.name}.indptr": csr.indptr})  # fmt: skip
            else:
                arrays[f.name] = np.asarray(value)
        rows = [[r.episode, r.steps, r.score, r.reached_goal, r.goal, r.start, r.terminated, r.truncated]
                for r in self.episodes]  # fmt: skip
        header = {"format": TRACE_FORMAT, "meta": self.meta, "episodes": rows}
        arrays["header"] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
        with replacing(path, field="out", force=True) as tmp, open(tmp, "wb") as f:
            np.savez_compressed(f, **arrays)
        return path


def load_trace(path: str | Path) -> Trace:
    """A :class:`Trace` saved by :meth:`Trace.save`; a file that is not one, or of another format, is refused
    with one ``ConfigError`` naming ``path``."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
        header = json.loads(arrays.pop("header").tobytes().decode())
    except (OSError, ValueError, KeyError) as exc:
        raise ConfigError("path", f"{path} is not a dpefe trace ({type(exc).__name__}: {exc})") from None
    if header.get("format") != TRACE_FORMAT:
        found = header.get("format")
        raise ConfigError("path", f"{path} is a trace of format {found}; this dpefe reads format {TRACE_FORMAT}")
    meta = header["meta"]
    parts: dict[str, Any] = {}
    for name in list(arrays):
        if name.endswith(".data"):
            base = name[: -len(".data")]
            shape = (arrays[f"{base}.indptr"].size - 1, meta["num_states"])
            parts[base] = sp.csr_array((arrays.pop(name), arrays.pop(f"{base}.indices"), arrays.pop(f"{base}.indptr")),
                                       shape=shape)  # fmt: skip
    parts.update(arrays)
    episodes = [EpisodeRow(*row) for row in header["episodes"]]
    return Trace(meta=meta, episodes=episodes, **parts)


class _Recorder(Watch):
    """Records run 0 of a one-run batch at the decisions of the ``record``ed episodes (1-based)."""

    def __init__(self, agent: Agent, record: set[int] | None) -> None:
        self.agent, self.record = agent, record
        self.episode, self.t = 0, 0
        self.observation, self.state = -1, -1
        self.rows: dict[str, list] = {name: [] for name in _STEP_FIELDS}
        self.beliefs: list[tuple[np.ndarray, np.ndarray]] = []  # each belief's support and values
        self.preferences: list[np.ndarray] = []
        self.decisions: dict[str, list] = {name: [] for name in _DECISION_FIELDS}
        self.sparse = isinstance(getattr(agent, "engine", None), SparseEngine)

    def recording(self) -> bool:
        return self.record is None or self.episode in self.record

    def started(self, rows, observations, info) -> None:
        self.episode += 1
        self.t = 0
        self.observation = int(np.asarray(observations)[0])
        self.state = int(np.asarray(info.get("state", [-1]))[0])

    def deciding(self, agent, rows) -> None:
        if not self.recording():
            return
        decision = agent.explain(rows)
        for name in _DECISION_FIELDS:
            value = getattr(decision, name)
            self.decisions[name].append(None if value is None else np.array(value[0]))
        qs = getattr(agent, "qs", None)
        if qs is not None:
            q = np.asarray(qs[0])
            support = np.flatnonzero(q)
            self.beliefs.append((support, q[support]))
            self.preferences.append(np.array(agent.C[0]))

    def stepped(self, rows, actions, observations, rewards, terminated, truncated, info) -> None:
        if self.recording():
            values = (self.episode, self.t, self.observation, self.state, int(actions[0]), float(rewards[0]),
                      bool(terminated[0]), bool(truncated[0]))  # fmt: skip
            for name, value in zip(_STEP_FIELDS, values, strict=True):
                self.rows[name].append(value)
        self.t += 1
        self.observation = int(np.asarray(observations)[0])
        self.state = int(np.asarray(info.get("state", [-1]))[0])

    def trace(self, meta: dict[str, Any], episodes: list[EpisodeRow]) -> Trace:
        parts: dict[str, Any] = {name: np.array(values) for name, values in self.rows.items()}
        for name, values in self.decisions.items():
            parts[name] = None if not values or values[0] is None else np.stack(values)
        if self.beliefs:
            S = int(getattr(self.agent, "num_states", self.agent.num_obs))
            indptr = np.concatenate([[0], np.cumsum([idx.size for idx, _ in self.beliefs])])
            indices = np.concatenate([idx for idx, _ in self.beliefs]).astype(np.int32)
            data = np.concatenate([v for _, v in self.beliefs])
            beliefs = sp.csr_array((data, indices, indptr), shape=(len(self.beliefs), S))
            parts["belief"] = beliefs if self.sparse else beliefs.toarray()
            parts["preference"] = np.stack(self.preferences)
        return Trace(meta=meta, episodes=episodes, **parts)


def trace(
    agent: Agent,
    env,
    *,
    episodes: int = 1,
    env_seed: int = 0,
    record: Sequence[int] | None = None,
    tell_goals: bool = False,
    seed: int | None = None,
) -> Trace:
    """Run ``episodes`` episodes of a one-run ``agent`` on the one-copy vector ``env`` (as :func:`~dpefe.run_batch`
    does, with batch steps) and record the decisions of the ``record``ed episodes (1-based; default all).

    Args:
        agent: an agent holding one run; a DPEFE agent is set to keep its plans' terms
            (:attr:`~dpefe.DPEFEAgent.keep_plan_terms`), which changes none of its decisions.
        env: a vector environment with one copy (``task.make_vector_env(1)``).
        env_seed: the copy's seed (the runner's is ``RunSeeds(seed).env_int``).
        tell_goals: tell the agent each episode's goal (a told goal change), as the runner does.
        seed: the run's seed, for the record (default: unknown, -1).
    Raises:
        ConfigError: for an agent of more than one run, an env of more than one copy, or a recorded episode out of
            ``1..episodes``.
    """
    from .. import checks

    episodes = checks.whole_number("episodes", episodes, low=1)
    if agent.num_runs != 1:
        raise ConfigError("agent", f"a trace follows one run; the agent holds {agent.num_runs}")
    if getattr(env, "num_envs", 1) != 1:
        raise ConfigError("env", f"a trace follows one run; the env has {env.num_envs} copies")
    wanted = None
    if record is not None:
        wanted = {checks.whole_number("record", e, low=1, high=episodes) for e in record}
    if hasattr(agent, "keep_plan_terms"):
        agent.keep_plan_terms = True
    recorder = _Recorder(agent, wanted)
    result = run_batch(env, agent, seeds=[-1 if seed is None else int(seed)], env_seeds=[int(env_seed)],
                       episodes=episodes, tell_goals=tell_goals, watch=recorder)[0]  # fmt: skip
    meta = {
        "agent": agent.name or type(agent).__name__,
        "seed": -1 if seed is None else int(seed),
        "env_seed": int(env_seed),
        "num_obs": agent.num_obs,
        "num_states": int(getattr(agent, "num_states", agent.num_obs)),
        "num_actions": agent.num_actions,
        "recorded": sorted(wanted) if wanted is not None else list(range(1, episodes + 1)),
        "dpefe": _version(),
    }
    rows = [r for r in result.episodes if wanted is None or r.episode + 1 in wanted]
    return recorder.trace(meta, rows)


def trace_unit(
    experiment, agent: str, seed: int, *, episodes: int | None = None, record: Sequence[int] | None = None
) -> Trace:
    """The run ``seed`` of ``experiment``'s agent ``agent`` (a unit label, e.g. ``"dpefe"`` or
    ``"aif-t1 e=1000"``), traced with the runner's seeds, so its episodes are the stored ones.

    Args:
        experiment: a :class:`~dpefe.Experiment`.
        episodes: episodes to run (default the experiment's); record: which to record (default all).
    """
    from .agents import build_agent

    units = {u.label: u for u in experiment.units()}
    if agent not in units:
        raise ConfigError("agent", f"{agent!r} is not an agent of {experiment.label}; its agents: {', '.join(units)}")
    unit = units[agent]
    if seed not in experiment.seed_list():
        raise ConfigError("seed", f"{seed} is not a seed of {experiment.label} ({experiment.seeds} seeds)")
    task = experiment.task()
    runner_agent = build_agent(unit.agent, task, [seed], preset=experiment.preset, model=experiment.model,
                               **unit.options)  # fmt: skip
    env = task.make_vector_env(1)
    try:
        out = trace(
            runner_agent,
            env,
            episodes=experiment.episodes if episodes is None else episodes,
            env_seed=RunSeeds(seed).env_int,
            record=record,
            tell_goals=experiment.told(unit.agent),
            seed=seed,
        )
    finally:
        env.close()
    out.meta.update(experiment=experiment.label, unit=agent, task=task.name)
    return out


def _version() -> str:
    from ..version import __version__

    return __version__
