"""Trust cases from Python (issue 23), table by table: an experiment, an agent, a planner, a task or a store given
what it cannot use answers with one of the package's errors, in one line naming the field, and nothing is written.
"""

from __future__ import annotations

import sqlite3

import numpy as np
import pytest

import dpefe
from dpefe import (
    ConfigError,
    Dirichlet,
    Experiment,
    GenerativeModel,
    InputError,
    IntractableError,
    ResultsStore,
    build_agent,
    caif_efe,
    dp_efe,
    export_csv,
    one_step_efe,
    paper_task,
    run_experiment,
    si_efe,
    write_report,
)

from .conftest import tiny_model, trust


def refused_in_one_line(call, field: str, *, error: type[Exception] = InputError) -> Exception:
    """``call()`` raises ``error`` (one of the package's) whose one-line message starts with ``field``."""
    with pytest.raises(error) as caught:
        call()
    message = str(caught.value)
    assert "\n" not in message, message
    assert getattr(caught.value, "field", None) == field or message.startswith(f"{field}: "), message
    return caught.value


# ---------------------------------------------------------------------------------------- experiments

EXPERIMENTS = {
    "seeds 0": ({"seeds": 0}, "seeds"),
    "seeds -1": ({"seeds": -1}, "seeds"),
    "seeds 1.5": ({"seeds": 1.5}, "seeds"),
    "seeds True": ({"seeds": True}, "seeds"),
    "seeds '3'": ({"seeds": "3"}, "seeds"),
    "seed_start -1": ({"seed_start": -1}, "seed_start"),
    "episodes 0": ({"episodes": 0}, "episodes"),
    "episodes nan": ({"episodes": float("nan")}, "episodes"),
    "max_steps 0": ({"max_steps": 0}, "max_steps"),
    "max_steps 2**63": ({"max_steps": 2**63}, "max_steps"),
    "max_steps 2.5": ({"max_steps": 2.5}, "max_steps"),
    "horizon 0": ({"horizon": 0}, "horizon"),
    "horizon -4": ({"horizon": -4}, "horizon"),
    "batch_size 0": ({"batch_size": 0}, "batch_size"),
    "goal_change_every 0": ({"goal_change_every": 0}, "goal_change_every"),
    "step_penalty nan": ({"step_penalty": float("nan")}, "step_penalty"),
    "step_penalty inf": ({"step_penalty": float("inf")}, "step_penalty"),
    "stochastic 'no'": ({"stochastic": "no"}, "stochastic"),
    "stochastic 1": ({"stochastic": 1}, "stochastic"),
    "keep_preferences None": ({"keep_preferences": None}, "keep_preferences"),
    "agent unknown": ({"agents": ("dpefe", "nosuch")}, "agents"),
    "agent twice": ({"agents": ("dpefe", "dpefe")}, "agents"),
    "no agent": ({"agents": ()}, "agents"),
    "env unknown": ({"env": "maze-9x9"}, "env"),
    "env a number": ({"env": 7}, "env"),
    "preset unknown": ({"preset": "published"}, "preset"),
    "noise unknown": ({"noise": "loud"}, "noise"),
    "model unknown": ({"model": "oracle"}, "model"),
    "option of an agent not run": ({"options": {"caif": {"horizon": 2}}}, "options.caif"),
    "option unknown": ({"options": {"dpefe": {"nonsense": 1}}}, "dpefe.nonsense"),
    "alpha negative": ({"options": {"dpefe": {"alpha": -1.0}}}, "dpefe.alpha"),
    "alpha nan": ({"options": {"dpefe": {"alpha": float("nan")}}}, "dpefe.alpha"),
    "prior_count 0": ({"options": {"dpefe": {"prior_count": 0.0}}}, "dpefe.prior_count"),
    "prior_count subnormal": ({"options": {"dpefe": {"prior_count": 1e-310}}}, "dpefe.prior_count"),
    "old name epsilon": ({"options": {"dpefe": {"epsilon": 1.0}}}, "dpefe.epsilon"),
    "exploration above 1": (
        {"agents": ("q-learning",), "options": {"q-learning": {"epsilon": 1.5}}},
        "q-learning.epsilon",
    ),
    "sweep of no value": ({"sweep": {"dpefe.alpha": ()}}, "sweep.dpefe.alpha"),
    "sweep of an unknown agent": ({"sweep": {"caif.horizon": (1, 2)}}, "sweep.caif.horizon"),
    "tmaze validity 2": ({"env": "tmaze", "env_options": {"validity": 2.0}}, "validity"),
    "maze with options": ({"env_options": {"validity": 0.5}}, "env_options"),
}


@trust("one line")
@pytest.mark.parametrize("case", list(EXPERIMENTS))
def test_an_experiment_that_cannot_run_is_refused_before_the_store_is_made(case, tmp_path):
    fields, field = EXPERIMENTS[case]

    def attempt():
        experiment = Experiment(name="x", **fields)
        run_experiment(experiment, ResultsStore(tmp_path), backend="serial")

    error = refused_in_one_line(attempt, field)
    assert field.split(".")[-1] in str(error)
    assert not (tmp_path / "results.sqlite").exists() or ResultsStore(tmp_path).runs() == []


# ---------------------------------------------------------------------------------------- agents

TASK = paper_task("maze-11x11")
AGENT_OPTIONS = [
    ("dpefe", {"alpha": "high"}, "alpha"),
    ("dpefe", {"alpha": float("inf")}, "alpha"),
    ("dpefe", {"gamma": -1.0}, "gamma"),
    ("dpefe", {"horizon": 0}, "horizon"),
    ("dpefe", {"horizon": 2.5}, "horizon"),
    ("dpefe", {"ambiguity": "no"}, "ambiguity"),
    ("dpefe", {"ambiguity": 0}, "ambiguity"),
    ("dpefe", {"learn_timeout": 1}, "learn_timeout"),
    ("dpefe", {"engine": "gpu"}, "engine"),
    ("dpefe", {"prior_count": float("nan")}, "prior_count"),
    ("dpefe", {"prior_count": -1.0}, "prior_count"),
    ("dpefe", {"prior_count": 1e301}, "prior_count"),
    ("dpefe", {"epsilon": 0.1}, "epsilon"),
    ("aif-t1", {"e": -1.0}, "e"),
    ("aif-t1", {"e": float("nan")}, "e"),
    ("aif-t1", {"horizon": 3}, "horizon"),
    ("si", {"horizon": 0}, "horizon"),
    ("si", {"prune": "yes"}, "prune"),
    ("caif", {"horizon": -1}, "horizon"),
    ("q-learning", {"epsilon": -0.5}, "epsilon"),
    ("q-learning", {"epsilon": "0.1"}, "epsilon"),
    ("q-learning", {"prior_count": 1.0}, "prior_count"),
    ("dyna-q", {"epsilon": float("nan")}, "epsilon"),
    ("random", {"alpha": 1.0}, "alpha"),
    ("nosuch", {}, "agent"),
]


@trust("one line")
@pytest.mark.parametrize("name, options, field", AGENT_OPTIONS, ids=[f"{n}-{f}" for n, _, f in AGENT_OPTIONS])
def test_build_agent_refuses_an_option_it_cannot_use_by_name(name, options, field):
    error = refused_in_one_line(lambda: build_agent(name, TASK, [0], **options), field)
    assert isinstance(error, ConfigError | InputError)


@trust("valid")
@pytest.mark.parametrize(
    "name, options",
    [
        ("q-learning", {"epsilon": 0.2}),
        ("dyna-q", {"epsilon": 0.0}),
        ("dpefe", {"prior_count": 1.0}),
        ("dpefe", {"prior_count": 1e300}),
        ("aif-t1", {"prior_count": 2.3e-308}),
        ("dpefe", {"ambiguity": np.bool_(False)}),
        ("dpefe", {"horizon": None}),  # None: the preset's value, as an unset --horizon
    ],
)
def test_build_agent_takes_each_valid_option_under_its_one_name(name, options):
    agent = build_agent(name, TASK, [0, 1], **options)
    assert agent is not None


# ---------------------------------------------------------------------------------------- planners

A, B, C, D = tiny_model()
PLANNERS = {
    "dp_efe": lambda **kw: dp_efe(A, B, C, kw.pop("horizon", 3), **kw),
    "si_efe": lambda **kw: si_efe(A, B, C, D, kw.pop("horizon", 2), **kw),
    "caif_efe": lambda **kw: caif_efe(A, B, C, D, kw.pop("horizon", 2), **kw),
    "one_step_efe": lambda **kw: one_step_efe(A, B, C, D, **kw),
}
NUMERIC = [
    ("horizon", 0),
    ("horizon", -1),
    ("horizon", 1.5),
    ("horizon", True),
    ("horizon", "3"),
    ("novelty", float("nan")),
    ("novelty", -1.0),
    ("novelty", float("inf")),
]


PLANNER_NUMBERS = [
    (planner, field, value)
    for planner in PLANNERS
    for field, value in NUMERIC
    if not (planner == "one_step_efe" and field == "horizon")  # it has none
]


@trust("one line")
@pytest.mark.parametrize(
    "planner, field, value", PLANNER_NUMBERS, ids=[f"{p}-{f}={v!r}" for p, f, v in PLANNER_NUMBERS]
)
def test_a_planner_refuses_a_number_it_cannot_use(planner, field, value):
    refused_in_one_line(lambda: PLANNERS[planner](**{field: value}), field)


MODELS = {  # what is replaced, by what, and the field the refusal names
    "A nan": ("A", np.full((4, 4), np.nan), "A"),
    "A negative": ("A", -np.eye(4), "A"),
    "A columns sum to 4": ("A", np.ones((4, 4)), "A"),
    "A of 3 states": ("A", np.eye(3), "B"),  # B's states are checked against A's
    "B zeros": ("B", np.zeros((4, 4, 2)), "B"),
    "B inf": ("B", np.full((4, 4, 2), np.inf), "B"),
    "C nan": ("C", np.full(4, np.nan), "C"),
    "C negative": ("C", np.array([0.5, 0.5, 0.5, -0.5]), "C"),
}


@trust("one line")
@pytest.mark.parametrize("planner", list(PLANNERS))
@pytest.mark.parametrize("case", list(MODELS))
def test_a_planner_refuses_a_model_that_is_not_one(planner, case):
    what, array, field = MODELS[case]
    arrays = {"A": A, "B": B, "C": C}
    arrays[what] = array
    calls = {
        "dp_efe": lambda: dp_efe(arrays["A"], arrays["B"], arrays["C"], 2),
        "si_efe": lambda: si_efe(arrays["A"], arrays["B"], arrays["C"], D, 2),
        "caif_efe": lambda: caif_efe(arrays["A"], arrays["B"], arrays["C"], D, 2),
        "one_step_efe": lambda: one_step_efe(arrays["A"], arrays["B"], arrays["C"], D),
    }
    refused_in_one_line(calls[planner], field)


@trust("bounds")
@pytest.mark.parametrize(
    "call",
    [
        lambda: dp_efe(A, B, log_C=np.zeros((10**4, A.shape[0])), horizon=10**5),
        lambda: dp_efe(A, B, log_C=np.zeros((2**20, A.shape[0])), horizon=10**4),
        lambda: caif_efe(A, B, C, D, 40),
        lambda: si_efe(A, B, C, D, 40, prune=False),
    ],
    ids=[
        "dp_efe T = 1e5, 1e4 plans",
        "dp_efe T = 1e4, 2**20 plans",
        "caif_efe 2**40 policies",
        "unpruned si_efe T = 40",
    ],  # fmt: skip
)
def test_work_that_cannot_fit_is_intractable_with_its_size(call):
    with pytest.raises(IntractableError) as caught:
        call()
    assert "\n" not in str(caught.value) and any(unit in str(caught.value) for unit in ("B", "nodes", "policies"))


# ---------------------------------------------------------------------------------------- priors

COUNTS = {
    "subnormal": 1e-310,
    "smallest subnormal": 5e-324,
    "zero": 0.0,
    "negative": -1.0,
    "huge": 1e301,
    "inf": float("inf"),
    "nan": float("nan"),
}


@trust("one line")
@pytest.mark.parametrize("count", list(COUNTS))
@pytest.mark.parametrize("where", ["flat", "from_counts dense", "from_counts sparse"])
def test_a_dirichlet_count_the_kernels_cannot_hold_is_refused_by_name(where, count):
    value = COUNTS[count]
    calls = {
        "flat": (lambda: Dirichlet.flat((4, 4, 2), value), "epsilon"),
        "from_counts dense": (lambda: Dirichlet.from_counts(np.full((4, 4, 2), value), ndim=3), "counts"),
        "from_counts sparse": (
            lambda: Dirichlet.from_counts(np.full((4, 4, 2), value), ndim=3, sparse=True),
            "counts",
        ),
    }
    call, field = calls[where]
    refused_in_one_line(call, field)


# ---------------------------------------------------------------------------------------- tasks

TASKS = [
    (lambda: paper_task("maze-9x9"), "maze"),
    (lambda: paper_task("maze-11x11", goal=10**6), "goal"),
    (lambda: paper_task("maze-11x11", goal=-1), "goal"),
    (lambda: paper_task("maze-11x11", noise="loud"), "noise"),
    (lambda: paper_task("maze-11x11", stochastic="yes"), "stochastic"),
    (lambda: paper_task("maze-11x11", step_penalty=float("nan")), "step_penalty"),
    (lambda: paper_task("maze-11x11", goal_change_every=0), "goal_change_every"),
    (lambda: paper_task("maze-11x11", max_steps=0), "max_steps"),
    (lambda: dpefe.GymTask("FrozenLake-v1", {"is_slippery": "maybe"}), "env_options.is_slippery"),
    (lambda: dpefe.GymTask("FrozenLake-v1", {"map_name": "9x9"}), "env_options"),
    (lambda: dpefe.GymTask("FrozenLake-v1", {"nope": 1}), "env_options"),
    (lambda: dpefe.GymTask("CartPole-v1"), "env"),
    (lambda: dpefe.GymTask("NoSuchEnv-v0"), "env"),
    (lambda: dpefe.GymTask("FrozenLake-v1", max_steps=0), "max_steps"),
    (lambda: dpefe.tmaze_task(validity=1.5), "validity"),
    (lambda: dpefe.tmaze_task(validity="high"), "validity"),
]


@trust("one line")
@pytest.mark.parametrize("index", range(len(TASKS)))
def test_a_task_that_cannot_be_made_is_refused_by_name(index):
    call, field = TASKS[index]
    refused_in_one_line(call, field)


@trust("one line")
@pytest.mark.parametrize(
    "make",
    [
        lambda: GenerativeModel.create(np.eye(4), np.stack([np.eye(4)] * 2, -1), D=np.full(4, 0.3)),
        lambda: GenerativeModel.create(np.eye(4), np.stack([np.eye(4)] * 2, -1), D=-np.full(4, 0.25)),
        lambda: GenerativeModel.create(np.eye(4), np.stack([np.eye(4)] * 2, -1), D=np.full(3, 1 / 3)),
        lambda: GenerativeModel.create(np.eye(4), np.stack([np.eye(4)] * 2, -1), log_C=np.full(4, np.nan)),
        lambda: GenerativeModel.create(np.eye(4) + 0j, np.stack([np.eye(4)] * 2, -1)),
        lambda: GenerativeModel.create(np.eye(4, dtype=bool), np.stack([np.eye(4)] * 2, -1)),
        lambda: GenerativeModel.create(np.eye(4), np.stack([np.eye(4)] * 2, -1)[:, :3]),
        lambda: GenerativeModel.create(np.eye(4), np.eye(4)),
    ],
    ids=["D sums to 1.2", "D negative", "D of 3 states", "log_C nan", "A complex", "A bool", "B ragged", "B 2-D"],
)
def test_a_generative_model_that_is_not_one_is_refused(make):
    with pytest.raises(InputError) as caught:
        make()
    assert "\n" not in str(caught.value)


# ---------------------------------------------------------------------------------------- stores and outputs


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """A small finished store."""
    root = tmp_path_factory.mktemp("store")
    run_experiment(
        Experiment(name="small", agents=("random",), seeds=2, episodes=2), ResultsStore(root), backend="serial"
    )
    return root


def _damage(store_dir, how: str) -> None:
    path = store_dir / "results.sqlite"
    if how == "garbage":
        path.write_bytes(b"this is not a database" * 100)
    elif how == "truncated":
        path.write_bytes(path.read_bytes()[:1500])
    elif how == "malformed page":
        data = bytearray(path.read_bytes())
        data[4096 + 8 : 4096 + 400] = b"\xff" * 392
        path.write_bytes(bytes(data))
    else:  # damaged JSON in one table
        with sqlite3.connect(path) as db:
            db.execute(f"UPDATE {how} SET config = '{{not json'")


DAMAGES = ["garbage", "truncated", "malformed page", "experiments", "agents", "runs"]
READERS = {
    "runs": lambda s: s.runs(),
    "experiments": lambda s: [s.agents(name) for name in s.experiments()],
    "resume": lambda s: run_experiment(
        Experiment(name="small", agents=("random",), seeds=2, episodes=2), s, backend="serial"
    ),
    "export": lambda s: export_csv(s, s.path.parent / "out.csv"),
}


#: The readers that read what each damage spoils (a damaged page may lie where a reader never looks).
SPOILED = {
    "garbage": set(READERS),
    "truncated": set(READERS),
    "malformed page": set(),
    "experiments": {"resume"},
    "agents": {"experiments", "resume"},
    "runs": {"runs"},
}


@trust("one line")
@pytest.mark.parametrize("reader", list(READERS))
@pytest.mark.parametrize("how", DAMAGES)
def test_a_damaged_store_is_one_error_for_every_reader_that_reads_the_damage(finished, tmp_path, how, reader):
    """Every reader of what is spoiled refuses in one line naming the file; a reader that does not read it
    answers (and never with another exception)."""
    import shutil

    shutil.copy(finished / "results.sqlite", tmp_path / "results.sqlite")
    _damage(tmp_path, how)
    try:
        READERS[reader](ResultsStore(tmp_path))
    except InputError as caught:
        assert "\n" not in str(caught) and "results.sqlite" in str(caught)
    else:
        assert reader not in SPOILED[how], f"{reader} read a store with {how} without a word"


TARGETS = ["the store", "another database", "a directory", "a symlink", "a FIFO", "a device"]


def _target(kind: str, store_dir, tmp_path):
    import os

    if kind == "the store":
        return store_dir / "results.sqlite"
    if kind == "another database":
        path = tmp_path / "other.db"
        sqlite3.connect(path).execute("CREATE TABLE t (x)").connection.close()
        return path
    if kind == "a directory":
        (tmp_path / "dir").mkdir()
        return tmp_path / "dir"
    if kind == "a symlink":
        (tmp_path / "real.csv").write_text("kept\n")
        os.symlink(tmp_path / "real.csv", tmp_path / "link.csv")
        return tmp_path / "link.csv"
    if kind == "a FIFO":
        os.mkfifo(tmp_path / "fifo")
        return tmp_path / "fifo"
    return "/dev/null"


@trust("overwrite")
@pytest.mark.parametrize("writer", ["export_csv", "write_report"])
@pytest.mark.parametrize("kind", TARGETS)
def test_no_python_output_replaces_what_it_must_not(finished, tmp_path, writer, kind):
    store = ResultsStore(finished)
    before = (finished / "results.sqlite").read_bytes()
    target = _target(kind, finished, tmp_path)
    calls = {
        "export_csv": lambda: export_csv(store, target),
        "write_report": lambda: write_report(store, target, {}, title="t"),
    }
    with pytest.raises(InputError) as caught:
        calls[writer]()
    assert "\n" not in str(caught.value)
    assert (finished / "results.sqlite").read_bytes() == before
    if kind == "a symlink":
        assert (tmp_path / "real.csv").read_text() == "kept\n"


@trust("bounds")
def test_every_planner_keeps_to_one_memory_rule_half_the_memory_available(monkeypatch):
    """dp_efe's plans, like the enumerating and searching planners, may take half the memory available, not all."""
    from dpefe._src.planning import memory

    B2 = np.stack([np.eye(3)] * 2, axis=-1)
    need = 8.0 * 1 * 10 * 2 * 3  # G [1, 10, 2, 3]
    monkeypatch.setattr(memory, "available_memory", lambda: int(1.5 * need))  # room for it, but not twice
    with pytest.raises(IntractableError, match=r"more than the limit of .* \(half the memory available\)"):
        dp_efe(np.eye(3), B2, np.full(3, 1 / 3), 10)
    monkeypatch.setattr(memory, "available_memory", lambda: int(2.5 * need))
    assert dp_efe(np.eye(3), B2, np.full(3, 1 / 3), 10).shape[-1] == 3
    assert memory.resolve_memory_limit(None) == 2.5 * need / 2
