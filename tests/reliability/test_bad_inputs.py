"""Every public entry point refuses bad input with one ``ValueError`` subclass that names the field (issue 9)."""

from __future__ import annotations

import numpy as np
import pytest

import dpefe
from dpefe import (
    AIFT1Agent,
    CAIFAgent,
    Dirichlet,
    DPEFEAgent,
    DynaQAgent,
    FullyObserved,
    GenerativeModel,
    QLearningAgent,
    RandomAgent,
    SIAgent,
    SIDPEFEAgent,
    caif_efe,
    dp_efe,
    efe_at_belief,
    load_maze,
    one_step_efe,
    paper_task,
    si_dpefe_efe,
    si_efe,
)

from .conftest import S, U, assert_refused, tiny_model

A, B, C, D = tiny_model()
G = dp_efe(A, B, C, horizon=3)
M = GenerativeModel.create(A, B, C, D)

PLANNERS = {
    "dp_efe": lambda A=A, B=B, C=C, **kw: dp_efe(A, B, C, horizon=kw.pop("horizon", 3), **kw),
    "si_efe": lambda A=A, B=B, C=C, qs=D, **kw: si_efe(A, B, C, qs, horizon=kw.pop("horizon", 2), **kw),
    "si_dpefe_efe": lambda A=A, B=B, C=C, qs=D, **kw: si_dpefe_efe(A, B, C, qs, horizon=kw.pop("horizon", 3), **kw),
    "caif_efe": lambda A=A, B=B, C=C, qs=D, **kw: caif_efe(A, B, C, qs, horizon=kw.pop("horizon", 2), **kw),
    "one_step_efe": lambda A=A, B=B, C=C, qs=D, **kw: one_step_efe(A, B, C, qs, **kw),
}
BAD_ARRAYS = {
    "A": [A + 0j, A.astype(bool), A * np.nan, -A, A * 2, np.full(A.shape, "x"), A[0]],
    "B": [B + 0j, B * np.inf, B * 2, -B, B[:2], B[..., 0]],
    "C": [C + 0j, C * np.nan, -C, C[:2], np.array(["a"] * S)],
}


@pytest.mark.parametrize("planner", list(PLANNERS))
@pytest.mark.parametrize("field,index", [(f, i) for f, vs in BAD_ARRAYS.items() for i in range(len(vs))])
def test_planners_refuse_bad_arrays(planner, field, index):
    assert_refused(lambda: PLANNERS[planner](**{field: BAD_ARRAYS[field][index]}), field)


BAD_QS = [D + 0j, -D, D * 2, np.ones(S + 1) / (S + 1), D * np.nan, D.astype(bool)]


@pytest.mark.parametrize("planner", ["si_efe", "si_dpefe_efe", "caif_efe", "one_step_efe"])
@pytest.mark.parametrize("index", range(len(BAD_QS)))
def test_planners_refuse_a_bad_belief(planner, index):
    assert_refused(lambda: PLANNERS[planner](qs=BAD_QS[index]), "qs")


BAD_SETTINGS = [
    ("horizon", 0), ("horizon", 1.5), ("horizon", True), ("horizon", "3"), ("horizon", -1),
    ("gamma", -1.0), ("gamma", "x"), ("gamma", float("nan")), ("gamma", float("inf")), ("gamma", 1j),
]  # fmt: skip


def test_a_model_whose_arrays_disagree_names_one_of_them():
    err = assert_refused(lambda: dp_efe(A[:, :2], B, C, horizon=3), "B")
    assert "A has 2" in err.problem


@pytest.mark.parametrize("planner", ["dp_efe", "si_efe", "si_dpefe_efe", "caif_efe"])
@pytest.mark.parametrize("field,value", BAD_SETTINGS)
def test_planners_refuse_bad_settings(planner, field, value):
    if planner == "caif_efe" and field == "gamma":  # CAIF's gamma is that of the posterior over its policies
        assert_refused(lambda: dpefe.policy_posterior(np.zeros((3, 2)), gamma=value), field)
    else:
        assert_refused(lambda: PLANNERS[planner](**{field: value}), field)


@pytest.mark.parametrize("log_C", [np.array([0.0, -1e308, 0.0, 0.0]), np.array([0, np.inf, 0, 0]), np.zeros(S) + 1j])
def test_dp_efe_refuses_a_log_preference_that_would_give_nan_plans(log_C):
    assert_refused(lambda: dp_efe(A, B, log_C=log_C, horizon=3), "log_C")


@pytest.mark.parametrize(
    "args,field",
    [
        ((G, D, 3), "step"), ((G, D, 5), "step"), ((G, D, -1), "step"), ((G, D, 1.5), "step"), ((G, D, True), "step"),
        ((G, D, "1"), "step"), ((G, D, np.array([1.0])), "step"), ((G, D, np.array([3])), "step"),
        ((G, -D, 0), "qs"), ((G, np.ones(S), 0), "qs"), ((G, D[:2] * 2, 0), "qs"), ((G, D + 0j, 0), "qs"),
        ((G + 0j, D, 0), "G"), ((G * np.nan, D, 0), "G"), ((G[0], D, 0), "G"), ((np.full(G.shape, "x"), D, 0), "G"),
    ],
)  # fmt: skip
def test_efe_at_belief_refuses_bad_input(args, field):
    assert_refused(lambda: efe_at_belief(*args), field)


@pytest.mark.parametrize(
    "args,kwargs,field",
    [
        ((A + 0j, B, C), {}, "A"), ((A, B + 0j, C), {}, "B"), ((A, B, C + 0j), {}, "C"), ((A, B, C, D + 0j), {}, "D"),
        ((A, B, C, D, np.array([0.5, 0.6])), {}, "E"), ((A, B[:3, :3]), {}, "B"),
        ((np.stack([A] * 2), np.stack([B] * 3), C), {}, "batch"),
        ((np.stack([A] * 2), B, np.stack([C] * 3)), {}, "batch"),
        ((A, B, np.stack([C] * 2), np.stack([D] * 3)), {}, "batch"),
    ],
)  # fmt: skip
def test_generative_model_refuses_bad_arrays(args, kwargs, field):
    assert_refused(lambda: GenerativeModel.create(*args, **kwargs), field)


@pytest.mark.parametrize(
    "call,field",
    [
        (lambda: Dirichlet.from_counts(-np.ones((S, S, U)), ndim=3, field="b"), "b"),
        (lambda: Dirichlet.from_counts(np.ones((S, S, U)) + 0j, ndim=3, field="b"), "b"),
        (lambda: Dirichlet.from_counts(np.zeros((S, S, U)), ndim=3, field="b"), "b"),
        (lambda: Dirichlet.from_counts(np.ones((S, S, U)), ndim=5, field="b"), "b"),
        (lambda: Dirichlet.from_counts(np.full((S, S, U), np.nan), ndim=3, field="b"), "b"),
        (lambda: FullyObserved(1.5), "num_states"), (lambda: FullyObserved(True), "num_states"),
        (lambda: FullyObserved("50"), "num_states"), (lambda: FullyObserved(0), "num_states"),
    ],
)  # fmt: skip
def test_dirichlet_and_fully_observed_refuse_bad_input(call, field):
    assert_refused(call, field)


MODEL_AGENTS = [DPEFEAgent, CAIFAgent, SIAgent, SIDPEFEAgent]
AGENT_OPTIONS = [
    ("seeds", {"seeds": 3}), ("seeds", {"seeds": []}), ("seeds", {"seeds": [-1]}), ("seeds", {"seeds": "01"}),
    ("seeds", {"seeds": [1.5]}), ("gamma", {"gamma": "x"}), ("alpha", {"alpha": float("nan")}),
    ("alpha", {"alpha": -1}), ("horizon", {"horizon": 0}), ("horizon", {"horizon": 1.5}), ("bogus", {"bogus": 1}),
]  # fmt: skip


@pytest.mark.parametrize("agent", MODEL_AGENTS, ids=lambda a: a.__name__)
@pytest.mark.parametrize("field,options", AGENT_OPTIONS)
def test_model_agents_refuse_bad_options(agent, field, options):
    options = {"seeds": [0], **options}
    assert_refused(lambda: agent(M, **options), field)


@pytest.mark.parametrize("agent", [*MODEL_AGENTS, AIFT1Agent], ids=lambda a: a.__name__)
def test_model_agents_refuse_a_model_that_is_not_a_generative_model(agent):
    assert_refused(lambda: agent(A, seeds=[0]), "model")


@pytest.mark.parametrize("agent", [QLearningAgent, DynaQAgent, RandomAgent], ids=lambda a: a.__name__)
@pytest.mark.parametrize(
    "args,options,field",
    [
        ((1.5, U), {}, "num_obs"), ((True, U), {}, "num_obs"), (("50", U), {}, "num_obs"), ((0, U), {}, "num_obs"),
        ((S, 2.0), {}, "num_actions"), ((S, 0), {}, "num_actions"), ((S, U), {"seeds": 3}, "seeds"),
        ((S, U), {"gamma": "x"}, "gamma"),
    ],
)  # fmt: skip
def test_tabular_agents_refuse_bad_sizes_and_options(agent, args, options, field):
    options = {"seeds": [0], **options}
    assert_refused(lambda: agent(*args, **options), field)


@pytest.mark.parametrize(
    "options,field",
    [({"planning_steps": 600}, "planning_steps"), ({"planning_steps": -1}, "planning_steps"),
     ({"epsilon": 1.5}, "epsilon"), ({"step_size": "x"}, "step_size")],
)  # fmt: skip
def test_dyna_q_refuses_bad_settings(options, field):
    assert_refused(lambda: DynaQAgent(S, U, seeds=[0], **options), field)


@pytest.mark.parametrize("value", [1.5, True, "50", 0, -1])
@pytest.mark.parametrize("field", ["num_states", "num_actions"])
def test_reference_agents_refuse_bad_sizes(field, value):
    sizes = {"num_states": S, "num_actions": U, field: value}
    assert_refused(lambda: DPEFEAgent.reference(sizes["num_states"], sizes["num_actions"], seeds=[0], goal=0), field)
    assert_refused(lambda: AIFT1Agent.reference(sizes["num_states"], sizes["num_actions"], seeds=[0]), field)


@pytest.mark.parametrize("goal", [-1, S, 1.5, True, "0"])
def test_the_reference_dpefe_agent_refuses_a_goal_outside_the_states(goal):
    assert_refused(lambda: DPEFEAgent.reference(S, U, seeds=[0], goal=goal), "goal")


@pytest.mark.parametrize(
    "call,field",
    [
        (lambda: load_maze("nope"), "maze"), (lambda: paper_task("nope"), "maze"),
        (lambda: paper_task(stochastic="yes"), "stochastic"), (lambda: paper_task(noise="loud"), "noise"),
        (lambda: paper_task(goal_change_every=0), "goal_change_every"),
    ],
)  # fmt: skip
def test_tasks_refuse_bad_input(call, field):
    assert_refused(call, field)


@pytest.mark.parametrize(
    "kwargs,field",
    [({"maze": "nope"}, "maze"), ({"goal": -1}, "goal"), ({"max_steps": 0}, "max_steps"), ({"noise": "x"}, "noise")],
)
def test_grid_world_env_refuses_bad_input(kwargs, field):
    from dpefe.envs import GridWorldEnv

    assert_refused(lambda: GridWorldEnv(**kwargs), field)


@pytest.mark.parametrize(
    "fields,field",
    [
        ({"seeds": 0}, "seeds"), ({"seeds": 10**12}, "seeds"), ({"seed_start": 2**63}, "seed_start"),
        ({"seed_start": -1}, "seed_start"), ({"episodes": 0}, "episodes"), ({"horizon": 10**7}, "horizon"),
        ({"env": "nope"}, "env"), ({"agents": ("nope",)}, "agents"), ({"noise": "reference"}, "noise"),
        ({"bogus": 1}, "bogus"), ({"stochastic": "yes"}, "stochastic"),
    ],
)  # fmt: skip
def test_experiments_refuse_bad_fields(fields, field):
    assert_refused(lambda: dpefe.Experiment.from_mapping({"name": "x", **fields}), field)


@pytest.mark.parametrize(
    "text,field",
    [
        ("seeds = 0\n", "seeds"),
        ("bogus = 1\n", "bogus"),
        ("seeds = [\n", "experiment"),
        ("episodes = 'ten'\n", "episodes"),
    ],
)
def test_toml_files_refuse_bad_fields(tmp_path, text, field):
    from dpefe._src.experiments.config import load_toml

    path = tmp_path / "bad.toml"
    path.write_text('agents = ["dpefe"]\n' + text)
    assert_refused(lambda: load_toml(path), field)
