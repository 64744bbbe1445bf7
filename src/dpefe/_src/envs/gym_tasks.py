"""Any Gymnasium environment with discrete observations and actions as a task (``dpefe run --env gym:ID``).

The model
    An environment that publishes its dynamics as the toy-text table ``P[s][a] = [(p, s', r, terminated), ...]``
    (FrozenLake, CliffWalking, Taxi, the MiniGrid wrapper) has a true model: ``B[s', s, u] = sum p`` over the
    table's entries, every terminal state absorbing (``B[:, s, u] = onehot(s)``: a state entered by a terminating
    transition), ``A = I`` (the observation is the state) and ``D`` the environment's ``initial_state_distrib``
    (uniform without one). ``model="learned"`` keeps ``A`` and ``D`` and learns ``B`` from a flat Dirichlet prior.
    An environment without ``P`` has no true model; agents learn theirs.

Preferences (the goal rule)
    The goals are the states entered by the terminating transitions with the highest reward among terminating
    transitions (FrozenLake's goal, not its holes; CliffWalking's and Taxi's only terminal states, although
    their rewards are negative but one); the other terminal states are failures (FrozenLake's holes). The agents'
    preference is ``log C = +precision`` at the goals, ``-precision`` at the failures and 0 elsewhere
    (default precision 4). Without ``P`` agents learn their preference by reaching a terminal state with a
    positive reward.

Success
    An episode reached its goal when it ended by entering a goal state (``reached_goal`` in the store); without
    ``P``, when it terminated with a positive reward. ``terminated`` and ``truncated`` are kept apart.

Time-out
    ``max_steps`` (default: the id's ``max_episode_steps``, else 1000) truncates an episode.

MiniGrid ids (``gym:MiniGrid-Empty-8x8-v0``, which means the registered ``dpefe/MiniGrid-Empty-8x8-v0``) go through
:class:`~dpefe._src.envs.minigrid.MiniGridDiscrete`, which makes the agent's pose the discrete state and publishes
``P`` (see ``docs/minigrid.md``). The model is read from the outermost wrapper that has it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from functools import cached_property
from typing import Any

import numpy as np
import scipy.sparse as sp

from .. import checks
from ..digest import content_digest
from ..errors import ConfigError, InputError
from ..model import Dirichlet, FullyObserved, GenerativeModel
from .task import TaskBeyondThePaper
from .vector import CopiesVectorEnv

__all__ = ["GymTask", "GymCopies", "DynamicsTable", "dynamics_table"]

#: ``log C`` of a goal state (and minus it at a failure) under the goal rule.
DEFAULT_PRECISION = 4.0
#: The time-out of an id without ``max_episode_steps``.
DEFAULT_MAX_STEPS = 1000
#: What an environment (or a wrapper of it) may publish: its dynamics and its initial-state distribution.
_PUBLISHED = ("P", "initial_state_distrib")


class DynamicsTable:
    """A toy-text table ``P`` as arrays: ``B`` as ``U`` sparse slices ``[S, S]`` (terminal states absorbing),
    ``terminal [S]``, ``goals [S]`` and ``failures [S]`` (bool), and ``rewards [S, U]``, the expected reward of a
    step with ``u`` from ``s`` (0 from a terminal state)."""

    def __init__(
        self,
        slices: list[sp.csr_array],
        terminal: np.ndarray,
        goals: np.ndarray,
        failures: np.ndarray,
        rewards: np.ndarray,
    ):
        self.slices, self.terminal, self.goals, self.failures = slices, terminal, goals, failures
        self.rewards = rewards


def dynamics_table(P: Mapping, num_states: int, num_actions: int) -> DynamicsTable:
    """Read ``P[s][a] = [(p, s', r, terminated), ...]`` (see the module docstring)."""
    rows, cols, acts, probs, ends = [], [], [], [], []
    rewards = np.zeros((num_states, num_actions))
    for s in range(num_states):
        for u in range(num_actions):
            try:
                entries = P[s][u]
            except (KeyError, IndexError, TypeError):
                raise ConfigError("P", f"the environment's P has no entry for state {s}, action {u}") from None
            for p, s_next, r, terminated in entries:
                rows.append(int(s_next))
                cols.append(s)
                acts.append(u)
                probs.append(float(p))
                ends.append((int(s_next), float(r)) if terminated else None)
                rewards[s, u] += float(p) * float(r)
    terminal = np.zeros(num_states, dtype=bool)
    terminal[[e[0] for e in ends if e is not None]] = True
    rewards[terminal] = 0.0
    goals, failures = _goals_and_failures(ends, cols, num_states)
    rows_, cols_, acts_, probs_ = (np.array(x) for x in (rows, cols, acts, probs))
    keep = ~terminal[cols_]
    slices = []
    for u in range(num_actions):
        here = keep & (acts_ == u)
        r = np.concatenate([rows_[here], np.flatnonzero(terminal)])
        c = np.concatenate([cols_[here], np.flatnonzero(terminal)])
        p = np.concatenate([probs_[here], np.ones(int(terminal.sum()))])
        slices.append(sp.csr_array((p, (r, c)), shape=(num_states, num_states)))
    return DynamicsTable(slices, terminal, goals, failures, rewards)


def _goals_and_failures(ends: list, sources: list[int], num_states: int) -> tuple[np.ndarray, np.ndarray]:
    """The states entered (from another state) by the terminating transitions of the highest reward, and those
    entered by the other terminating transitions; a terminal state's own absorbing loop counts for neither."""
    entered = [(s_next, r) for (e, s) in zip(ends, sources, strict=True) if e is not None for s_next, r in [e]
               if s_next != s]  # fmt: skip
    goals = np.zeros(num_states, dtype=bool)
    failures = np.zeros(num_states, dtype=bool)
    if entered:
        best = max(r for _, r in entered)
        goals[[s for s, r in entered if r == best]] = True
        failures[[s for s, r in entered if r != best]] = True
    return goals, failures & ~goals


class GymTask(TaskBeyondThePaper):
    """A Gymnasium id as a task.

    Args:
        env_id: a registered id (``"FrozenLake-v1"``, ``"MiniGrid-Empty-8x8-v0"``, ...).
        options: keyword arguments of ``gymnasium.make`` (``map_name="8x8"``, ``is_slippery=False``), plus
            ``precision``, the preference of the goal rule.
        max_steps: the time-out (default: the id's, else :data:`DEFAULT_MAX_STEPS`).
    """

    def __init__(self, env_id: str, options: Mapping[str, Any] | None = None, *, max_steps: int | None = None):
        options = dict(options or {})
        self.env_id = str(env_id)
        self.precision = checks.positive("precision", options.pop("precision", DEFAULT_PRECISION))
        self.make_options = options
        env = self._make(None)
        try:
            spec_steps = getattr(env.spec, "max_episode_steps", None)
            self.num_states, self.num_actions = _discrete_spaces(self.env_id, env)
            P, initial = (env.get_wrapper_attr(a) if env.has_wrapper_attr(a) else None for a in _PUBLISHED)
            self.table = None if P is None else dynamics_table(P, self.num_states, self.num_actions)
        finally:
            env.close()
        steps = max_steps if max_steps is not None else spec_steps or DEFAULT_MAX_STEPS
        self.max_steps = checks.whole_number("max_steps", steps, low=1, high=10**9)
        self._initial = None if initial is None else np.asarray(initial, dtype=float) / np.sum(initial)
        self.name = "gym:" + self.env_id + "".join(f"-{k}={v}" for k, v in sorted(options.items()))

    def _make(self, max_steps: int | None):
        """One environment (a MiniGrid id wrapped into a discrete one)."""
        import gymnasium

        from .registration import register_envs

        register_envs()
        kwargs = dict(self.make_options)
        if max_steps is not None:
            kwargs["max_episode_steps"] = max_steps
        wrapped = "dpefe/" + self.env_id
        env_id = wrapped if wrapped in gymnasium.registry else self.env_id
        try:
            spec = gymnasium.spec(env_id)
        except gymnasium.error.Error as exc:
            raise ConfigError("env", f"gym:{self.env_id}: {str(exc).splitlines()[0]}") from None
        _check_flags(spec, self.make_options)
        try:
            return gymnasium.make(env_id, **kwargs)
        except gymnasium.error.Error as exc:
            raise ConfigError("env", f"gym:{self.env_id}: {str(exc).splitlines()[0]}") from None
        except TypeError as exc:
            raise ConfigError("env_options", f"gym:{self.env_id} does not take these options: {exc}") from None
        except (KeyError, ValueError, IndexError) as exc:  # a value the environment cannot build from
            options = ", ".join(f"{k}={v!r}" for k, v in self.make_options.items())
            raise ConfigError("env_options", f"gym:{self.env_id} cannot be made with {options} ({exc!r})") from None

    # ---------------------------------------------------------------- the task

    @property
    def num_observations(self) -> int:
        return self.num_states

    @property
    def default_model(self) -> str:
        """``"true"`` when the environment publishes ``P``, else ``"learned"``."""
        return "learned" if self.table is None else "true"

    @cached_property
    def log_C(self) -> np.ndarray | None:
        """The goal rule's ``log C [O]`` (None without ``P``: agents learn their preference)."""
        if self.table is None:
            return None
        return self.precision * (self.table.goals.astype(float) - self.table.failures.astype(float))

    @property
    def D(self) -> np.ndarray:
        return np.full(self.num_states, 1.0 / self.num_states) if self._initial is None else self._initial

    def true_model(self) -> GenerativeModel:
        """``A = I``, ``B`` from ``P``, the goal rule's ``C``, ``D``."""
        if self.table is None:
            raise ConfigError("model", f"gym:{self.env_id} publishes no P, so it has no true model; use learned")
        return GenerativeModel.create(FullyObserved(self.num_states), self.table.slices, D=self.D, log_C=self.log_C)

    def learned_model(self, epsilon: float) -> GenerativeModel:
        """``A = I``, ``B`` a flat Dirichlet prior of ``epsilon`` per entry, the goal rule's ``C``, ``D``."""
        S, U = self.num_states, self.num_actions
        return GenerativeModel.create(FullyObserved(S), Dirichlet.flat((S, S, U), epsilon), D=self.D, log_C=self.log_C)

    def make_vector_env(self, num_envs: int) -> CopiesVectorEnv:
        """``num_envs`` copies, autoreset disabled (see :class:`GymCopies`)."""
        n = checks.whole_number("num_envs", num_envs, low=1)
        goals = None if self.table is None else self.table.goals
        copies = GymCopies([self._make(self.max_steps) for _ in range(n)], goals)
        return CopiesVectorEnv(copies, n, self.num_states, self.num_actions, self.max_steps)

    def describe(self) -> dict[str, Any]:
        """The task's settings, as stored with an experiment: the id and options given to ``gymnasium.make``, its
        version, and a digest of the dynamics read from ``P`` (``content``)."""
        import gymnasium

        table = self.table
        return {
            "env": "gym:" + self.env_id,
            "options": dict(self.make_options),
            "states": self.num_states,
            "actions": self.num_actions,
            "max_steps": self.max_steps,
            "precision": self.precision,
            "goals": None if table is None else np.flatnonzero(table.goals).tolist(),
            "failures": None if table is None else np.flatnonzero(table.failures).tolist(),
            "gymnasium": gymnasium.__version__,
            "content": None if table is None else content_digest(table.slices, table.terminal, table.goals),
        }


def _check_flags(spec, options: Mapping[str, Any]) -> None:  # a gymnasium EnvSpec
    """Refuse a non-boolean value for an option whose default is a boolean (``is_slippery=maybe`` would be taken
    as true): the default is the spec's, else the environment constructor's."""
    import inspect

    from gymnasium.envs.registration import load_env_creator

    try:
        creator = spec.entry_point if callable(spec.entry_point) else load_env_creator(spec.entry_point)
        parameters = inspect.signature(creator).parameters
    except (ImportError, AttributeError, ValueError, TypeError):  # no signature to read: gymnasium judges the rest
        parameters = {}
    for key, value in options.items():
        default = spec.kwargs.get(key, getattr(parameters.get(key), "default", None))
        if isinstance(default, bool):
            checks.flag(f"env_options.{key}", value)


def _discrete_spaces(env_id: str, env) -> tuple[int, int]:
    from gymnasium import spaces

    for name, space in (("an observation", env.observation_space), ("an action", env.action_space)):
        if not isinstance(space, spaces.Discrete) or int(space.start) != 0:
            raise ConfigError("env", f"gym:{env_id} has {name} space {space}; dpefe needs Discrete(n) spaces")
    return int(env.observation_space.n), int(env.action_space.n)


class GymCopies:
    """N Gymnasium environments stepped as copies of one task: a copy that ended is not stepped again until it is
    reset, so each copy's draws come from its own seed alone.

    Args:
        envs: the environments (each with its own time limit).
        goals: ``[S]`` bool, the goal states (None: success is a terminal step with a positive reward).
    """

    def __init__(self, envs: Sequence, goals: np.ndarray | None) -> None:
        n = len(envs)
        self.envs, self.goals, self.n = list(envs), goals, n
        self.seeds: list[int | None] = [None] * n
        self.observation = np.zeros(n, dtype=np.int64)
        self.elapsed = np.zeros(n, dtype=np.int64)
        self.terminated = np.zeros(n, dtype=bool)
        self.truncated = np.zeros(n, dtype=bool)
        self.success = np.zeros(n, dtype=bool)
        self._started = False

    def reset(self, rows: np.ndarray, seeds: Sequence[int | None]) -> None:
        if not self._started and rows.size != self.n:
            raise InputError("reset_mask", "the first reset must reset every copy (call reset() without a mask)")
        self._started = True
        for r, seed in zip(rows, seeds, strict=True):
            obs, _ = self.envs[r].reset(seed=seed)
            if seed is not None:
                self.seeds[r] = seed
            self.observation[r] = int(obs)
        for flags in (self.elapsed, self.terminated, self.truncated, self.success):
            flags[rows] = 0

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if not self._started:
            raise InputError("reset", "call reset() before step()")
        stepped = ~(self.terminated | self.truncated)
        rewards = np.zeros(self.n)
        for r in np.flatnonzero(stepped):
            obs, reward, terminated, truncated, _ = self.envs[r].step(int(actions[r]))
            self.observation[r], rewards[r] = int(obs), float(reward)
            self.terminated[r], self.truncated[r] = bool(terminated), bool(truncated)
            self.elapsed[r] += 1
            if terminated:
                self.success[r] = bool(self.goals[int(obs)]) if self.goals is not None else reward > 0
        return rewards, stepped

    def info(self) -> dict[str, np.ndarray]:
        """``state`` (the observation: these tasks are fully observed) and ``success``."""
        return {"state": self.observation.copy(), "success": self.success.copy()}

    def close(self) -> None:
        for env in self.envs:
            env.close()
