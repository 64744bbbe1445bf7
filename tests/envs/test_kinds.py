"""The kinds of env, listed once and built by one factory; every task built declares what ``Task`` asks of it."""

from __future__ import annotations

import numpy as np
import pytest

from dpefe import ConfigError, TabularTask, paper_task, tmaze_model
from dpefe._src.envs.kinds import ENV_KINDS, GIVEN_TASK, env_kind, make_task
from dpefe._src.envs.task import Task

#: Every attribute and method the protocol declares.
PROTOCOL = sorted({*Task.__annotations__, *(n for n in vars(Task) if not n.startswith("_"))})


def _every_kind(tmp_path) -> list[tuple[object, dict]]:
    model = tmaze_model()
    path = tmp_path / "tmaze.npz"
    np.savez(path, A=model.dense_A(), B=model.dense_B(), D=model.D, log_C=model.log_C, goals=[4], max_steps=4)
    given = TabularTask.create(model, goals=[4], max_steps=4)
    return [
        ("maze-11x11", {}),
        ("tmaze", {"validity": 0.9}),
        ("gym:FrozenLake-v1", {"is_slippery": False}),
        (f"model:{path}", {}),
        (given, {}),
    ]


def test_every_kind_builds_a_task_that_declares_what_the_protocol_asks(tmp_path):
    kinds = set()
    for env, options in _every_kind(tmp_path):
        kind = env_kind(env)
        task = make_task(env, options)
        kinds.add(kind)
        assert [name for name in PROTOCOL if not hasattr(task, name)] == [], env
        assert (task.reference_maze is not None) is kind.reference_preset, env
        assert task.label.startswith(task.name)
    assert kinds == {*ENV_KINDS, GIVEN_TASK}


def test_a_maze_is_built_by_the_factory_from_its_settings():
    built = make_task("maze-21x21", {}, max_steps=50, stochastic=True, noise="reference", goal_change_every=10)
    assert built == paper_task("maze-21x21", stochastic=True, noise="reference", goal_change_every=10, max_steps=50)
    assert built.label == "maze-21x21-reference-goal-change-10"
    assert built.reference_maze == ("maze-21x21", 185, 10)


@pytest.mark.parametrize(
    ("env", "options", "field"),
    [
        ("maze-11x11", {"validity": 1}, "env_options"),
        ("tmaze", {"colour": 1}, "env_options.colour"),
        ("model:corridor.npz", {"x": 1}, "env_options"),
    ],
)
def test_a_kind_refuses_an_option_it_does_not_take_by_name(env, options, field):
    with pytest.raises(ConfigError) as info:
        env_kind(env).check_options(env, options)
    assert info.value.field == field


@pytest.mark.parametrize("env", ["maze-9x9", "gym:", "tmaze2", 7])
def test_an_env_of_no_kind_is_refused_naming_every_kind(env):
    with pytest.raises(ConfigError, match="unknown environment") as info:
        env_kind(env)
    assert all(name in str(info.value) for kind in ENV_KINDS for name in kind.names)
