"""Experiments on every kind of task: the T-maze, Gymnasium ids, your own model (in Python or an .npz file)."""

from __future__ import annotations

import numpy as np
import pytest

from dpefe import ConfigError, GenerativeModel
from dpefe._src.cli import main
from dpefe._src.envs.tabular import TabularTask
from dpefe._src.experiments.config import Experiment
from dpefe._src.experiments.orchestration import run_experiment
from dpefe._src.experiments.store import ResultsStore
from dpefe._src.experiments.summary import summarise


def _chain(S: int = 6) -> GenerativeModel:
    """A corridor of S states: action 1 steps right (absorbing at the end), action 0 steps left; A = I."""
    B = np.zeros((S, S, 2))
    for s in range(S):
        B[max(s - 1, 0), s, 0] = 1.0
        B[min(s + 1, S - 1), s, 1] = 1.0
    B[:, S - 1, :] = 0.0
    B[S - 1, S - 1, :] = 1.0
    log_C = np.zeros(S)
    log_C[S - 1] = 3.0
    D = np.zeros(S)
    D[0] = 1.0
    return GenerativeModel.create(np.eye(S), B, D=D, log_C=log_C)


def test_your_own_model_runs_through_the_runner_and_the_store(tmp_path):
    task = TabularTask.create(_chain(), goals=[5], max_steps=30, name="corridor")
    experiment = Experiment(
        env=task, agents=("dpefe", "random"), options={"dpefe": {"alpha": 64}}, seeds=3, episodes=4, horizon=8
    )
    store = ResultsStore(tmp_path)
    run_experiment(experiment, store, backend="serial")
    dpefe, random = summarise(store, "corridor")
    assert np.all(dpefe.steps == 5) and np.all(dpefe.reached)  # the shortest path, every time
    assert random.steps.mean() > 5
    config = store.experiment_config("corridor")
    assert config["goals"] == [5] and config["env"] == "corridor"
    rows = store.episodes("corridor", "dpefe")
    assert all(r[9] == 1 and r[10] == 0 for r in rows)  # terminated, not truncated


def test_a_model_file_runs_from_the_command_line(tmp_path, capsys):
    m = _chain()
    path = tmp_path / "corridor.npz"
    np.savez(path, A=m.dense_A(), B=m.dense_B(), D=m.D, log_C=m.log_C, goals=[5], max_steps=30)
    out = tmp_path / "runs"
    argv = ["run", "--env", f"model:{path}", "--agent", "dpefe", "--seeds", "2", "--episodes", "3", "--set"]
    argv += ["dpefe.alpha=64"]
    assert main([*argv, "--out", str(out), "--backend", "serial", "--quiet"]) == 0
    assert "reached the goal 100%" in capsys.readouterr().out
    np.savez(tmp_path / "bad.npz", A=m.dense_A())
    assert main(["run", "--env", f"model:{tmp_path / 'bad.npz'}", "--out", str(out)]) == 2
    assert "needs arrays A and B" in capsys.readouterr().err


def test_the_tmaze_and_a_gym_task_run_on_the_process_backend(tmp_path):
    store = ResultsStore(tmp_path)
    tmaze = Experiment(env="tmaze", env_options={"validity": 0.9}, agents=("si", "random"), seeds=4, episodes=3)
    run_experiment(tmaze.with_settings(["si.horizon=2"]), store, backend="process", workers=2)
    si, random = summarise(store, "tmaze")
    assert si.reached.mean() > random.reached.mean()
    lake = Experiment(env="gym:FrozenLake-v1", env_options={"is_slippery": False}, agents=("dpefe",), seeds=2,
                      episodes=3, model="true", options={"dpefe": {"alpha": 64}})  # fmt: skip
    run_experiment(lake, store, backend="process", workers=2)
    (dpefe,) = summarise(store, lake.label)
    assert np.all(dpefe.reached) and np.all(dpefe.steps == 6)


def test_learned_and_true_models_are_separate_experiments():
    true = Experiment(env="gym:CliffWalking-v1", model="true")
    learned = Experiment(env="gym:CliffWalking-v1", model="learned")
    default = Experiment(env="gym:CliffWalking-v1")
    assert true.label != learned.label
    assert default.model_kind.value == "true" and default.task_config()["model"] == "true"
    assert "model" not in Experiment(env="maze-11x11").task_config()  # as the stores written before it
    assert learned.task_config()["model"] == "learned"


@pytest.mark.parametrize(
    ("fields", "field"),
    [
        ({"env": "gym:FrozenLake-v1", "stochastic": True}, "stochastic"),
        ({"env": "tmaze", "goal_change_every": 2}, "goal_change_every"),
        ({"env": "maze-11x11", "env_options": {"validity": 1}}, "env_options"),
        ({"env": "nowhere"}, "env"),
        ({"env": "tmaze", "preset": "reference"}, "preset"),
        ({"env": "tmaze", "model": "guessed"}, "model"),
        ({"env": "tmaze", "env_options": {"colour": 1}}, "env_options.colour"),
    ],
)
def test_bad_task_fields_are_refused_by_name(fields, field):
    with pytest.raises(ConfigError) as info:
        Experiment.from_mapping({"agents": ["dpefe"], **fields}).task()
    assert info.value.field == field


def test_the_command_line_takes_env_options_and_the_model(tmp_path, capsys):
    argv = ["run", "--env", "gym:FrozenLake-v1", "--env-option", "is_slippery=false", "--model", "learned"]
    argv += ["--agent", "q-learning", "--seeds", "2", "--episodes", "2", "--out", str(tmp_path), "--quiet"]
    assert main([*argv, "--backend", "serial"]) == 0
    out = capsys.readouterr().out
    assert "gym:FrozenLake-v1-is_slippery=False-learned-model" in out
    assert main(["run", "--env", "gym:FrozenLake-v1", "--stochastic", "--out", str(tmp_path)]) == 2
    assert "stochastic: is a setting of the mazes" in capsys.readouterr().err


def test_report_draws_a_task_figure_with_both_models(tmp_path):
    from dpefe._src.experiments.figures import draw_all

    store = ResultsStore(tmp_path)
    for model in ("true", "learned"):
        experiment = Experiment(env="gym:CliffWalking-v1", model=model, agents=("q-learning", "random"), seeds=2,
                                episodes=3, max_steps=50)  # fmt: skip
        run_experiment(experiment, store, backend="serial")
    figures = draw_all(store, tmp_path / "figures", mazes={})
    paths = figures["tasks:gym:CliffWalking-v1"]
    png = next(p for p in paths if p.suffix == ".png")
    assert png.stat().st_size > 10_000 and ":" not in png.name
    svg = next(p for p in paths if p.suffix == ".svg").read_text()
    assert svg.count("success rate") == 2 and "learned-model" in svg


def test_a_learned_model_learns_the_terminal_states_as_absorbing():
    from dpefe._src.envs.gym_tasks import GymTask
    from dpefe._src.experiments.agents import build_agent

    task = GymTask("FrozenLake-v1", {"is_slippery": False})
    agent = build_agent("dpefe", task, [0], model="learned", horizon=10)
    assert agent.config.learn_terminal
    agent.reset(np.array([0]))
    for action, state in ((1, 4), (1, 8), (2, 9), (2, 10), (1, 14)):  # down, down, right, right, down: no hole
        agent.observe([action], [state], [0.0], [False], [False])
    agent.observe([2], [15], [1.0], [True], [False])  # the goal, terminal
    b = agent.b[0]
    assert np.all(b[15, 15, :] >= 1.0)  # every action stays at the goal, once each
    paper = build_agent("dpefe", task, [0], model="learned", learn_terminal=False)
    assert not paper.config.learn_terminal
