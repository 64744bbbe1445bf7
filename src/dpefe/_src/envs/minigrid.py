"""MiniGrid tasks as discrete, tabular Gymnasium environments that publish their exact model.

:class:`MiniGridDiscrete` wraps a MiniGrid environment whose grid holds only empty, floor, wall, goal and lava
cells. Its observation is the agent's pose, numbered

    ``s = 4 * c + d``

where ``c`` counts the cells the agent can stand on (every cell but walls) in reading order (row ``y`` from the
top, then column ``x`` from the left) and ``d`` is MiniGrid's direction (0 east, 1 south, 2 west, 3 north);
``poses[s] = (x, y, d)``. Its actions are MiniGrid's first three: 0 turn left, 1 turn right, 2 forward.

It publishes the toy-text model ``P[s][u] = [(1.0, s_next, r, terminated)]``, built from the grid: entering a
goal cell gives ``r = 1.0`` (the undiscounted value of success: MiniGrid's own reward, passed through by
``step``, is ``1 - 0.9 * step_count / max_steps``) and ends the episode, entering lava ends it with ``r = 0``, and
goal and lava poses are absorbing (``P[s][u] = [(1.0, s, 0.0, True)]``, as FrozenLake's holes and goal).

A wrapper's ``unwrapped`` is the inner MiniGrid env, so the model is the wrapper's own attribute: read it as
``env.get_wrapper_attr("P")``, which finds it through ``gymnasium.make``'s wrappers and also finds a toy-text
env's ``env.unwrapped.P``.
"""

from __future__ import annotations

import copy
import importlib.util
from types import ModuleType
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.utils import RecordConstructorArgs, seeding

from .. import checks
from ..errors import ConfigError, InputError

__all__ = [
    "LEFT",
    "RIGHT",
    "FORWARD",
    "MINIGRID_IDS",
    "MiniGridDiscrete",
    "make_minigrid_discrete",
    "register_minigrid_envs",
]

LEFT, RIGHT, FORWARD = 0, 1, 2
NUM_ACTIONS = 3

_WALL, _FREE, _GOAL, _LAVA = 0, 1, 2, 3
_KINDS = {"wall": _WALL, "empty": _FREE, "floor": _FREE, "goal": _GOAL, "lava": _LAVA}
_DIR_TO_VEC = ((1, 0), (0, 1), (-1, 0), (0, -1))
_PROBE_SEEDS = 8

#: MiniGrid id -> (MiniGrid's ``max_steps``, the ``layout_seed`` of the registered id).
_TASKS: dict[str, tuple[int, int | None]] = {
    "MiniGrid-Empty-5x5-v0": (100, None),
    "MiniGrid-Empty-6x6-v0": (144, None),
    "MiniGrid-Empty-8x8-v0": (256, None),
    "MiniGrid-Empty-16x16-v0": (1024, None),
    "MiniGrid-Empty-Random-5x5-v0": (100, None),
    "MiniGrid-Empty-Random-6x6-v0": (144, None),
    "MiniGrid-DistShift1-v0": (252, None),
    "MiniGrid-DistShift2-v0": (252, None),
    "MiniGrid-LavaGapS5-v0": (100, 0),
    "MiniGrid-LavaGapS6-v0": (144, 0),
    "MiniGrid-LavaGapS7-v0": (196, 0),
    "MiniGrid-FourRooms-v0": (100, 0),
}

#: The ids :func:`register_minigrid_envs` registers: ``dpefe/`` and the MiniGrid id.
MINIGRID_IDS: tuple[str, ...] = tuple(f"dpefe/{name}" for name in _TASKS)

Transitions = dict[int, dict[int, list[tuple[float, int, float, bool]]]]


def _require_minigrid() -> ModuleType:
    """The ``minigrid`` package, or ConfigError(``"minigrid"``) saying how to install it."""
    try:
        import minigrid
    except ImportError as error:
        raise ConfigError("minigrid", "not installed: pip install 'dpefe[minigrid]'") from error
    return minigrid


def _read_layout(base: Any, name: str) -> np.ndarray:
    """The kind (wall, free, goal, lava) of every cell of ``base.grid``: ``[height, width]``."""
    kinds = np.full((base.height, base.width), _WALL, dtype=np.int8)
    for y in range(base.height):
        for x in range(base.width):
            cell = base.grid.get(x, y)
            kind = "empty" if cell is None else cell.type
            if kind not in _KINDS:
                raise ConfigError(
                    "env",
                    f"{name} has a {kind} at ({x}, {y}); only empty, floor, wall, goal and lava cells are handled",
                )
            kinds[y, x] = _KINDS[kind]
    return kinds


def _probe(env: gymnasium.Env, layout_seed: int | None, name: str) -> tuple[np.ndarray, np.ndarray, tuple | None]:
    """Reset a copy of ``env`` (with ``layout_seed``, or with the seeds ``0 .. 7`` to check that the layout is
    fixed): the cell kinds ``[height, width]``, the grid's encoding ``[width, height, 3]`` and the start pose
    ``(x, y, d)`` if every reset gave the same one (else ``None``)."""
    probe = copy.deepcopy(env)
    seeds = range(_PROBE_SEEDS) if layout_seed is None else [layout_seed]
    kinds, encoded, starts = None, None, set()
    for seed in seeds:
        probe.reset(seed=seed)
        base = probe.unwrapped
        if kinds is None:
            kinds, encoded = _read_layout(base, name), base.grid.encode()
        elif not np.array_equal(base.grid.encode(), encoded):
            raise ConfigError("layout_seed", f"{name} changes its layout between resets; give layout_seed=<int>")
        starts.add((int(base.agent_pos[0]), int(base.agent_pos[1]), int(base.agent_dir)))
    probe.close()
    return kinds, encoded, (starts.pop() if len(starts) == 1 else None)  # type: ignore[return-value]


def _poses(kinds: np.ndarray) -> np.ndarray:
    """Every pose ``(x, y, d)`` on a non-wall cell, in state order: ``[S, 3]``, ``S = 4 * cells``."""
    ys, xs = np.nonzero(kinds != _WALL)
    cells = np.repeat(np.stack([xs, ys], axis=1), 4, axis=0)
    return np.column_stack([cells, np.tile(np.arange(4), len(xs))]).astype(np.intp)


def _transitions(kinds: np.ndarray, poses: np.ndarray) -> Transitions:
    """The toy-text model ``P[s][u] = [(1.0, s_next, r, terminated)]`` of the layout ``kinds [height, width]``
    over the ``poses [S, 3]``."""
    index = {(int(x), int(y)): s for s, (x, y, d) in enumerate(poses) if d == 0}
    P: Transitions = {}
    for s, pose in enumerate(poses):
        x, y, d = (int(v) for v in pose)
        if kinds[y, x] in (_GOAL, _LAVA):
            P[s] = {u: [(1.0, s, 0.0, True)] for u in range(NUM_ACTIONS)}
            continue
        here = s - d
        dx, dy = _DIR_TO_VEC[d]
        ahead = index.get((x + dx, y + dy))
        if ahead is None:
            forward = (1.0, s, 0.0, False)
        else:
            kind = kinds[y + dy, x + dx]
            forward = (1.0, ahead + d, 1.0 if kind == _GOAL else 0.0, bool(kind in (_GOAL, _LAVA)))
        P[s] = {
            LEFT: [(1.0, here + (d - 1) % 4, 0.0, False)],
            RIGHT: [(1.0, here + (d + 1) % 4, 0.0, False)],
            FORWARD: [forward],
        }
    return P


class MiniGridDiscrete(gymnasium.Wrapper[int, int, Any, Any], RecordConstructorArgs):
    """A MiniGrid task with observations ``Discrete(S)`` (the agent's pose) and actions ``Discrete(3)``.

    Args:
        env: a MiniGrid environment (``gymnasium.make("MiniGrid-Empty-8x8-v0")``) whose grid holds only empty,
            floor, wall, goal and lava cells; others (doors, keys, balls, boxes) raise ConfigError(``"env"``).
        layout_seed: ``None`` for a task whose layout is the same at every reset (checked on eight seeds, else
            ConfigError(``"layout_seed"``)); a whole number to fix one layout of a task that draws it per reset
            (FourRooms, LavaGap): every episode is then ``env.reset(seed=layout_seed)``, the same layout, goal and
            start pose, and the seed given to ``reset`` changes nothing the agent sees.

    Attributes:
        P: the model ``P[s][u] = [(1.0, s_next, r, terminated)]`` (see the module's docstring).
        poses: ``[S, 3]``, the pose ``(x, y, d)`` of every state.
        goal_states, terminal_states: the states on a goal cell; on a goal or lava cell.
        initial_state_distrib: ``[S]``, one-hot on the start pose when every reset starts there, else ``None``
            (Empty-Random draws it).

    ``reset`` and ``step`` pass MiniGrid's reward, ``terminated`` and ``truncated`` through. ``info`` holds
    MiniGrid's, ``"state"`` (the pose's index) and, after each step, ``"success"``: True on the step that enters
    a goal cell, False otherwise. What is dropped: the image, the mission string and the actions pickup, drop,
    toggle and done, none of which changes the pose on a grid without objects.
    """

    def __init__(self, env: gymnasium.Env, *, layout_seed: int | None = None) -> None:
        _require_minigrid()
        from minigrid.minigrid_env import MiniGridEnv

        if not isinstance(env, gymnasium.Env) or not isinstance(env.unwrapped, MiniGridEnv):
            raise ConfigError("env", f"expected a MiniGrid environment, got {type(env).__name__}")
        RecordConstructorArgs.__init__(self, layout_seed=layout_seed)
        gymnasium.Wrapper.__init__(self, env)
        self.layout_seed = None if layout_seed is None else checks.whole_number("layout_seed", layout_seed)
        spec = env.unwrapped.spec
        name = spec.id if spec is not None else type(env.unwrapped).__name__
        kinds, self._encoded, start = _probe(env, self.layout_seed, name)
        self._kinds = kinds
        self.poses = _poses(kinds)
        self._state_of = {(int(x), int(y), int(d)): s for s, (x, y, d) in enumerate(self.poses)}
        self.P = _transitions(kinds, self.poses)
        on = kinds[self.poses[:, 1], self.poses[:, 0]]
        self.goal_states = tuple(int(s) for s in np.flatnonzero(on == _GOAL))
        self.terminal_states = tuple(int(s) for s in np.flatnonzero((on == _GOAL) | (on == _LAVA)))
        self.initial_state_distrib = None
        if start is not None:
            self.initial_state_distrib = np.zeros(len(self.poses))
            self.initial_state_distrib[self._state_of[start]] = 1.0
        self.observation_space = spaces.Discrete(len(self.poses))
        self.action_space = spaces.Discrete(NUM_ACTIONS)

    def state_of(self, x: int, y: int, direction: int) -> int:
        """The state of the pose ``(x, y, direction)``; InputError(``"pose"``) if the agent cannot stand there."""
        pose = (int(x), int(y), int(direction))
        if pose not in self._state_of:
            raise InputError("pose", f"expected (x, y, direction) on a non-wall cell with direction 0..3, got {pose}")
        return self._state_of[pose]

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[int, dict[str, Any]]:
        """Start an episode: ``(state, info)``. With a ``layout_seed``, MiniGrid builds the layout from it and its
        ``np_random`` is then the one ``seed`` gives (or the previous one), unused by the tasks handled here."""
        if seed is not None:
            seed = checks.whole_number("seed", seed)
        if self.layout_seed is None:
            _, info = self.env.reset(seed=seed, options=options)
        else:
            base = self.env.unwrapped
            rng = base.np_random if seed is None else seeding.np_random(seed)[0]
            _, info = self.env.reset(seed=self.layout_seed, options=options)
            base.np_random = rng
        if not np.array_equal(self.env.unwrapped.grid.encode(), self._encoded):
            raise ConfigError("layout_seed", "the MiniGrid layout changed between resets; give layout_seed=<int>")
        state = self._state()
        return state, {**info, "state": state}

    def step(self, action: int) -> tuple[int, float, bool, bool, dict[str, Any]]:
        """One MiniGrid step: ``(state, reward, terminated, truncated, info)``."""
        if isinstance(action, np.ndarray) and action.shape == ():
            action = action.item()
        if not checks.is_whole(action) or not 0 <= action < NUM_ACTIONS:
            raise InputError("action", f"expected 0 (left), 1 (right) or 2 (forward), got {action!r}")
        _, reward, terminated, truncated, info = self.env.step(int(action))
        state = self._state()
        x, y, _ = self.poses[state]
        success = bool(terminated and self._kinds[y, x] == _GOAL)
        return state, float(reward), bool(terminated), bool(truncated), {**info, "state": state, "success": success}

    def _state(self) -> int:
        """The state of the inner env's current pose."""
        base = self.env.unwrapped
        return self._state_of[(int(base.agent_pos[0]), int(base.agent_pos[1]), int(base.agent_dir))]


def make_minigrid_discrete(minigrid_id: str, *, layout_seed: int | None = None, **kwargs: Any) -> MiniGridDiscrete:
    """``MiniGridDiscrete(gymnasium.make(minigrid_id, **kwargs), layout_seed=layout_seed)``, the entry point of
    the registered ids; ``kwargs`` go to MiniGrid (``render_mode``, ``max_steps``, ...)."""
    _require_minigrid()
    if minigrid_id not in gymnasium.registry:
        raise ConfigError("minigrid_id", f"expected a registered MiniGrid id, got {minigrid_id!r}")
    return MiniGridDiscrete(gymnasium.make(minigrid_id, disable_env_checker=True, **kwargs), layout_seed=layout_seed)


def register_minigrid_envs() -> tuple[str, ...]:
    """Register :data:`MINIGRID_IDS` (once), each with MiniGrid's ``max_steps`` as ``max_episode_steps``, and
    return them; without ``minigrid`` installed, register nothing and return ``()``. Imports no minigrid."""
    if importlib.util.find_spec("minigrid") is None:
        return ()
    for minigrid_id, (max_steps, layout_seed) in _TASKS.items():
        env_id = f"dpefe/{minigrid_id}"
        if env_id not in gymnasium.registry:
            gymnasium.register(
                id=env_id,
                entry_point="dpefe._src.envs.minigrid:make_minigrid_discrete",
                max_episode_steps=max_steps,
                kwargs={"minigrid_id": minigrid_id, "layout_seed": layout_seed},
            )
    return MINIGRID_IDS
