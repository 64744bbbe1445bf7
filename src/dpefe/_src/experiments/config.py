"""An experiment: the task, the agents and their settings, the seeds and episodes; and the units it runs.

An :class:`Experiment` is what ``dpefe run`` runs, whether it comes from the catalogue (``paper/...``), from a
TOML file or from command-line options. It expands into :class:`Unit` s, one per agent and point of its sweep,
each run for every seed. Every field is checked where it is set; a bad one raises :class:`ConfigError` naming it.

A TOML file holds the same fields (see ``docs/experiments.md``)::

    name = "my-maze"
    env = "maze-21x21"
    stochastic = true
    agents = ["dpefe", "q-learning"]
    seeds = 20
    episodes = 50

    [options.dpefe]          # any option of the agent's config
    alpha = 16

    [sweep]                  # a grid over options: one unit per point
    "aif-t1.e" = [1000, 10000, 100000]
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

from .. import checks
from ..checks import Choice
from ..envs.kinds import EnvKind, env_kind, make_task, name_of_env
from ..envs.rules import Noise
from ..envs.task import Task
from ..errors import ConfigError
from .agents import PLANNING_AGENTS, ModelKind, Preset

__all__ = ["Experiment", "Unit", "GoalChange", "ModelKind", "parse_setting", "load_toml"]

T = TypeVar("T")


class GoalChange(Choice):
    """How agents with a preference learn of a moved goal (agents without one find it from their rewards)."""

    #: The agent's ``C`` follows the goal, as in the published code (the paper's "C fixed before a trial").
    TOLD = "told"
    #: The agent must find the new goal: it stops preferring a goal that is no longer there and learns the new one.
    DISCOVERED = "discovered"


@dataclass(frozen=True)
class Unit:
    """One agent at one point of its sweep, run for every seed of the experiment.

    Attributes:
        label: its name in the store and the figures (``agent`` itself, or e.g. ``"aif-t1 e=1000"``).
        agent: the agent's command-line name.
        options: its settings beyond the preset's.
    """

    label: str
    agent: str
    options: Mapping[str, Any]


@dataclass(frozen=True)
class Experiment:
    """One experiment.

    Attributes:
        name: its name in the store (default: from the task, e.g. ``maze-11x11-deterministic``).
        description: one line for ``dpefe list`` and the report.
        env: the task (:mod:`dpefe._src.envs.kinds`): a maze (``maze-11x11``, ``maze-21x21``,
            ``maze-31x31``), ``tmaze``, ``gym:ID``, ``model:FILE.npz``, or a :class:`~dpefe.TabularTask`.
        env_options: the task's options (not for the mazes), e.g. ``{"map_name": "8x8"}`` for
            ``gym:FrozenLake-v1`` or ``{"validity": 0.9}`` for ``tmaze``.
        model: ``"true"`` or ``"learned"``, what the agents with a generative model get (None: the task's default,
            learned for the mazes, true for the others when they have one).
        stochastic: the noisy POMDP variant instead of the deterministic MDP (mazes).
        noise: ``"paper"`` or ``"reference"`` (with ``stochastic``).
        goal_change_every: the goal moves every K episodes (None: never; mazes).
        goal_change: ``"discovered"`` (default) or ``"told"``, for the agents with a preference.
        step_penalty, max_steps: the task's step penalty and time-out (None: the paper's for the maze).
        agents: agent command-line names.
        options: per agent, settings beyond the preset's (``{"dpefe": {"alpha": 16}}``).
        sweep: ``{"agent.option": [values]}``, a grid over options; each point is a unit of its own.
        preset: ``"paper"`` or ``"reference"`` agent settings.
        seeds, seed_start: the runs' seeds are ``seed_start .. seed_start + seeds - 1``.
        episodes: episodes per run.
        horizon: planning horizon of the agents that plan over one (None: their default).
        batch_size: runs stepped together (None: as the backend chooses).
        keep_preferences: store each run's final preference ``C`` (for the learned-``C`` figure).
    """

    name: str | None = None
    description: str = ""
    env: Any = "maze-11x11"
    env_options: Mapping[str, Any] = field(default_factory=dict)
    model: ModelKind | None = None
    stochastic: bool = False
    noise: Noise = Noise.PAPER
    goal_change_every: int | None = None
    goal_change: GoalChange = GoalChange.DISCOVERED
    step_penalty: float | None = None
    max_steps: int | None = None
    agents: tuple[str, ...] = ("dpefe",)
    options: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    sweep: Mapping[str, tuple[Any, ...]] = field(default_factory=dict)
    preset: Preset = Preset.PAPER
    seeds: int = 5
    seed_start: int = 0
    episodes: int = 20
    horizon: int | None = None
    batch_size: int | None = None
    keep_preferences: bool = False

    def __post_init__(self) -> None:
        from ..agents import AGENTS

        if self.name is not None and (not isinstance(self.name, str) or not self.name.strip()):
            raise ConfigError("name", f"expected a non-empty string, got {self.name!r}")
        if not isinstance(self.description, str):
            raise ConfigError("description", f"expected a string, got {self.description!r}")
        kind = env_kind(self.env)
        checks.settle(self, "env_options", _check_env_options(self.env_options, self.env, kind))
        if self.model is not None:  # TOML and --set read model=true as a boolean
            checks.settle(
                self, "model", checks.choice("model", "true" if self.model is True else self.model, ModelKind)
            )
        checks.settle(self, "stochastic", checks.flag("stochastic", self.stochastic))
        checks.settle(self, "noise", checks.choice("noise", self.noise, Noise))
        if self.noise is Noise.REFERENCE and not self.stochastic:
            raise ConfigError("noise", "the reference noise model is a stochastic variant: set stochastic too")
        if self.goal_change_every is not None:
            checks.settle(
                self, "goal_change_every", checks.whole_number("goal_change_every", self.goal_change_every, low=1)
            )
        checks.settle(self, "goal_change", checks.choice("goal_change", self.goal_change, GoalChange))
        if self.step_penalty is not None:
            checks.settle(self, "step_penalty", checks.real_number("step_penalty", self.step_penalty))
        if self.max_steps is not None:
            checks.settle(self, "max_steps", checks.whole_number("max_steps", self.max_steps, low=1, high=10**9))
        agents = (self.agents,) if isinstance(self.agents, str) else self.agents
        if not isinstance(agents, Sequence) or not agents:
            raise ConfigError("agents", "expected a non-empty list of agent names")
        for a in agents:
            if a not in AGENTS:
                raise ConfigError("agents", f"unknown agent {a!r}; known: {', '.join(AGENTS)}")
        if len(set(agents)) != len(agents):
            raise ConfigError("agents", f"an agent is named twice in {list(agents)}")
        checks.settle(self, "agents", tuple(agents))
        checks.settle(self, "options", _check_options(self.options, self.agents))
        checks.settle(self, "sweep", _check_sweep(self.sweep, self.agents))
        checks.settle(self, "preset", checks.choice("preset", self.preset, Preset))
        checks.settle(self, "seeds", checks.whole_number("seeds", self.seeds, low=1, high=10**6))
        checks.settle(
            self, "seed_start", checks.whole_number("seed_start", self.seed_start, high=2**63 - 1 - self.seeds)
        )
        checks.settle(self, "episodes", checks.whole_number("episodes", self.episodes, low=1, high=10**6))
        if self.horizon is not None:
            checks.settle(self, "horizon", checks.horizon(self.horizon))
            if not any(a in PLANNING_AGENTS for a in self.agents):
                raise ConfigError(
                    "horizon",
                    f"none of {', '.join(self.agents)} plans over a horizon ({', '.join(PLANNING_AGENTS)} do)",
                )
        if self.batch_size is not None:
            checks.settle(self, "batch_size", checks.whole_number("batch_size", self.batch_size, low=1))
        checks.settle(self, "keep_preferences", checks.flag("keep_preferences", self.keep_preferences))
        self._check_task_fields(kind)

    def _check_task_fields(self, kind: EnvKind) -> None:
        """The task's fields that ``kind`` is not built from keep their defaults; the reference preset needs a kind
        the published code has agents for."""
        given = {
            "stochastic": self.stochastic, "noise": self.noise is not Noise.PAPER,
            "goal_change_every": self.goal_change_every is not None, "step_penalty": self.step_penalty is not None,
        }  # fmt: skip
        for name, set_ in given.items():
            if set_ and name not in kind.settings:
                raise ConfigError(name, f"is a setting of the mazes, not of {name_of_env(self.env)}")
        if self.preset is Preset.REFERENCE and not kind.reference_preset:
            raise ConfigError("preset", "the reference preset is the published code's agents on the mazes")

    # ---------------------------------------------------------------- building

    @classmethod
    def from_mapping(cls, mapping: Mapping[str, Any], *, required: Sequence[str] = ()) -> Experiment:
        """An experiment from a TOML-like mapping of its fields; unknown fields, and ``required`` ones that are
        missing, are refused by name."""
        if not isinstance(mapping, Mapping):
            raise ConfigError("experiment", f"expected a table of fields, got {type(mapping).__name__}")
        known = {f.name for f in dataclasses.fields(cls)}
        for key in mapping:
            if key not in known:
                raise ConfigError(str(key), f"not a field of an experiment; its fields are {', '.join(sorted(known))}")
        for key in required:
            if key not in mapping:
                raise ConfigError(key, "missing: an experiment file must give it")
        values = dict(mapping)
        if isinstance(values.get("agents"), list):
            values["agents"] = tuple(values["agents"])
        return cls(**values)

    def with_settings(self, settings: Sequence[str], **replaced: Any) -> Experiment:
        """This experiment with the fields ``replaced``, then the ``field=value`` or ``agent.option=value``
        settings (``--set``) applied, built and checked once."""
        fields = {**self.to_mapping(), **replaced}
        options = {a: dict(o) for a, o in self.options.items()}
        env_options = dict(self.env_options)
        for text in settings:
            key, value = parse_setting(text)
            if key.startswith("env_options."):
                env_options[key.removeprefix("env_options.")] = value
            elif "." in key:
                agent, option = key.split(".", 1)
                if agent not in self.agents:
                    raise ConfigError(key, f"{agent!r} is not an agent of this experiment ({', '.join(self.agents)})")
                options.setdefault(agent, {})[option] = value
            else:
                fields[key] = value
        fields["options"] = options
        fields["env_options"] = env_options
        return Experiment.from_mapping(fields)

    def to_mapping(self) -> dict[str, Any]:
        """The fields as plain values (JSON- and TOML-ready but a task object given as ``env``; ``None`` fields
        left out)."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if value is None:
                continue
            if f.name == "env":
                out["env"] = value
                continue
            if isinstance(value, Choice):
                value = value.value
            elif isinstance(value, tuple):
                value = list(value)
            elif isinstance(value, Mapping):
                value = json.loads(json.dumps(value, default=list))
            out[f.name] = value
        return out

    # ---------------------------------------------------------------- what it runs

    def task(self) -> Task:
        """The task (:class:`~dpefe._src.envs.task.Task`: a :class:`~dpefe.GridTask` for a maze), built by
        :func:`~dpefe._src.envs.kinds.make_task`.

        Built once per experiment and kept (a pickled experiment carries it to the workers): a model file is read
        once, so the rows come from the arrays whose digest the store keeps, even if the file changes mid-run. To
        read an edited file, make a new ``Experiment`` (each ``dpefe run`` does).
        """
        return self.resolved("task", self._build_task)

    def resolved(self, key: str, make: Callable[[], T]) -> T:
        """What ``make()`` returns, made once per experiment and kept under ``key`` (pickled with the experiment,
        so the workers receive it resolved; ``dataclasses.replace`` starts afresh)."""
        memo = self.__dict__.setdefault("_resolved", {})
        if key not in memo:
            memo[key] = make()
        return memo[key]

    def _build_task(self) -> Task:
        settings = {name: getattr(self, name) for name in env_kind(self.env).settings}
        return make_task(self.env, self.env_options, max_steps=self.max_steps, **settings)

    @property
    def model_kind(self) -> ModelKind:
        """What the agents with a model get: ``model``, or the task's default."""
        return self.model or ModelKind(self.task().default_model)

    @property
    def label(self) -> str:
        """The experiment's name in the store."""
        if self.name:
            return self.name
        return self.task().label + ("" if self.model is None else f"-{self.model.value}-model")

    def seed_list(self) -> range:
        return range(self.seed_start, self.seed_start + self.seeds)

    def units(self) -> list[Unit]:
        """One unit per agent and point of its sweep, in the order of ``agents``."""
        out = []
        for agent in self.agents:
            base = dict(self.options.get(agent, {}))
            if self.horizon is not None and agent in PLANNING_AGENTS:
                base.setdefault("horizon", self.horizon)
            swept = {k.split(".", 1)[1]: v for k, v in self.sweep.items() if k.split(".", 1)[0] == agent}
            if not swept:
                out.append(Unit(agent, agent, base))
                continue
            for point in itertools.product(*swept.values()):
                chosen = dict(zip(swept, point, strict=True))
                label = agent + " " + " ".join(f"{k}={_short(v)}" for k, v in chosen.items())
                out.append(Unit(label, agent, {**base, **chosen}))
        return out

    def told(self, agent: str) -> bool:
        """Whether ``agent`` is told the goal (a told experiment and an agent with a preference)."""
        from ..agents import AGENTS

        return self.goal_change is GoalChange.TOLD and AGENTS[agent].can_be_told

    def task_config(self) -> dict[str, Any]:
        """The task and episode settings, as stored with the experiment."""
        task = self.task()
        config = {**task.describe(), "goal_change": self.goal_change.value, "episodes": self.episodes}
        if self.model_kind.value != task.default_model or not task.fully_described:
            config["model"] = self.model_kind.value
        if not task.fully_described:  # its describe() holds a digest of its numbers; the options name them
            config.setdefault("options", json.loads(json.dumps(dict(self.env_options), sort_keys=True)))
        return config

    def unit_config(self, unit: Unit) -> dict[str, Any]:
        """A unit's resolved settings, as stored with each of its runs."""
        from ..version import behaviour

        return {
            "agent": unit.agent,
            "preset": self.preset.value,
            "options": json.loads(json.dumps(dict(unit.options))),
            "goal": "told" if self.told(unit.agent) else "discovered",
            "behaviour": behaviour(unit.agent),
        }


def parse_setting(text: str) -> tuple[str, Any]:
    """``"key=value"`` as ``(key, value)``, the value read as TOML (``16``, ``1e-3``, ``true``, ``[1, 2]``) or
    else as a string (``receding``)."""
    tomllib = _toml()
    key, sep, raw = str(text).partition("=")
    key = key.strip()
    if not sep or not key or not raw.strip():
        raise ConfigError("set", f"expected FIELD=VALUE or AGENT.OPTION=VALUE, got {text!r}")
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    return key, value


def _toml():
    """The standard library's TOML reader (``tomli`` before Python 3.11)."""
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        import tomli as tomllib
    return tomllib


def load_toml(path: str | Path) -> list[Experiment]:
    """The experiment of a TOML file (its fields at the top level); the file's name is its default name."""
    path = Path(path)
    tomllib = _toml()
    try:
        mapping = tomllib.loads(path.read_text())
    except OSError as exc:
        raise ConfigError("experiment", f"cannot read {path}: {exc.strerror}") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError("experiment", f"{path} is not valid TOML: {str(exc).splitlines()[0]}") from None
    mapping.setdefault("name", path.stem)
    return [Experiment.from_mapping(mapping, required=("agents",))]


def _check_env_options(options: object, env: object, kind: EnvKind) -> dict[str, Any]:
    if not isinstance(options, Mapping):
        raise ConfigError("env_options", f"expected a table of the task's options, got {options!r}")
    kind.check_options(env, options)
    for key, value in options.items():
        _check_value(f"env_options.{key}", value)
    return dict(options)


def _check_options(options: object, agents: tuple[str, ...]) -> dict[str, dict[str, Any]]:
    if not isinstance(options, Mapping):
        raise ConfigError("options", f"expected a table per agent, got {options!r}")
    out = {}
    for agent, table in options.items():
        if agent not in agents:
            raise ConfigError(f"options.{agent}", f"{agent!r} is not an agent of this experiment ({', '.join(agents)})")
        if not isinstance(table, Mapping):
            raise ConfigError(f"options.{agent}", f"expected a table of options, got {table!r}")
        for key, value in table.items():
            _check_value(f"{agent}.{key}", value)
        out[agent] = dict(table)
    return out


def _check_sweep(sweep: object, agents: tuple[str, ...]) -> dict[str, tuple[Any, ...]]:
    if not isinstance(sweep, Mapping):
        raise ConfigError("sweep", f"expected a table of 'agent.option' = [values], got {sweep!r}")
    out = {}
    for key, values in sweep.items():
        agent, dot, option = str(key).partition(".")
        if not dot or agent not in agents or not option:
            raise ConfigError(f"sweep.{key}", f"expected 'agent.option' with an agent of {', '.join(agents)}")
        if isinstance(values, str | bytes) or not isinstance(values, Sequence) or not values:
            raise ConfigError(f"sweep.{key}", f"expected a non-empty list of values, got {values!r}")
        for v in values:
            _check_value(f"sweep.{key}", v)
        out[str(key)] = tuple(values)
    for agent in agents:
        points = math.prod(len(v) for k, v in out.items() if k.partition(".")[0] == agent)
        if points > MAX_SWEEP_POINTS:
            raise ConfigError(
                "sweep",
                f"{agent} sweeps {points:,} points, more than {MAX_SWEEP_POINTS:,} (each a unit of its own, run for "
                "every seed and stored); split the sweep into experiments",
            )
    return out


#: The most points one agent's sweep may have: each is a unit, registered in the store and run for every seed.
MAX_SWEEP_POINTS = 10_000


def _check_value(field_name: str, value: object) -> None:
    if isinstance(value, float) and not math.isfinite(value):
        raise ConfigError(field_name, f"expected a finite value, got {value!r}")
    if not isinstance(value, bool | int | float | str | None):
        raise ConfigError(field_name, f"expected a number, a string or true/false, got {value!r}")


def _short(value: object) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)
