"""Saved agents: every agent, saved after it has stepped, planned and learned, loads as it was and continues with
the actions, beliefs and counts of the original on the same environment steps (so do a pickled and a deep-copied
agent, on either engine, with novelty, with a learned ``A``); a file of another format or behaviour version, a
truncated or damaged one, or one that is not an agent file is refused, and an existing file is replaced only with
``force``."""

from __future__ import annotations

import copy
import hashlib
import json
import pickle
import subprocess
import sys

import numpy as np
import pytest

import dpefe
from dpefe import AGENTS, ConfigError, GenerativeModel, GymTask, build_agent, load_agent, paper_task
from dpefe._src.agents.saving import MAGIC
from dpefe._src.seeds import RunSeeds
from dpefe._src.version import BEHAVIOUR, behaviour

from .conftest import assert_rows_equal, learner, row_state

#: The 11x11 stochastic maze, timed out after 25 steps so that episodes end and restart before and after the save.
MAZE = paper_task("maze-11x11", stochastic=True, max_steps=25)
SEEDS = [3, 4, 5]
ENV_SEEDS = [30, 31, 32]
ACTIVE_INFERENCE = ["dpefe", "aif-t1", "caif", "si", "si-dpefe"]


def started(agent, task, copies: int):
    """``copies`` vector envs of ``task``, seeded alike, reset, and ``agent`` reset at their first observations:
    ``(envs, observations)``."""
    envs = [task.make_vector_env(agent.num_runs) for _ in range(copies)]
    obs = [env.reset(seed=ENV_SEEDS)[0] for env in envs][0]
    agent.reset(obs)
    return envs, obs


def drive(agent, envs, obs, steps: int):
    """Step ``agent`` ``steps`` times, each action given to every env of ``envs`` (copies seeded alike, which must
    answer alike), ending and restarting episodes as the runner does (``end_episode``, then ``reset`` of the
    ended rows). Returns ``(actions [steps, N], observations [N], episodes ended)``."""
    actions, ended_total = [], 0
    for _ in range(steps):
        u = agent.act()
        outcomes = [env.step(u) for env in envs]
        for other in outcomes[1:]:
            for mine, theirs in zip(outcomes[0][:4], other[:4], strict=True):
                np.testing.assert_array_equal(mine, theirs)
        obs, rewards, terminated, truncated, _ = outcomes[0]
        agent.observe(u, obs, rewards, terminated, truncated)
        actions.append(np.array(u))
        ended = terminated | truncated
        if ended.any():
            rows = np.flatnonzero(ended)
            agent.end_episode(rows)
            obs = np.where(ended, [env.reset(options={"reset_mask": ended.copy()})[0] for env in envs][0], obs)
            agent.reset(obs[rows], rows)
            ended_total += rows.size
    return np.array(actions), obs, ended_total


def assert_same_state(agent, other) -> None:
    """Every per-run array of the two agents (beliefs, counts, plans, counters, random streams) is equal."""
    mine, theirs = row_state(agent), row_state(other)
    assert mine.keys() == theirs.keys()
    assert_rows_equal(mine, theirs, range(agent.num_runs))
    if hasattr(agent, "qs"):
        np.testing.assert_array_equal(other.qs, agent.qs)


def continues_alike(agent, task, clone_of, steps_before=40, steps_after=60):
    """Step ``agent`` ``steps_before`` steps, clone it with ``clone_of``, then step both ``steps_after`` more steps
    on two env copies seeded alike: the clone's actions and state are the original's. Returns the clone."""
    envs, obs = started(agent, task, 2)
    _, obs, ended_before = drive(agent, envs, obs, steps_before)
    clone = clone_of(agent)
    assert type(clone) is type(agent) and clone is not agent
    assert_same_state(agent, clone)
    original, _, ended_after = drive(agent, envs[:1], obs, steps_after)
    again, _, _ = drive(clone, envs[1:], obs, steps_after)
    np.testing.assert_array_equal(again, original)
    assert_same_state(agent, clone)
    return clone, ended_before, ended_after


def saved_and_loaded(agent, directory):
    return load_agent(agent.save(directory / "agent.dpefe"))


def round_trip(agent, protocol=pickle.DEFAULT_PROTOCOL):
    return pickle.loads(pickle.dumps(agent, protocol=protocol))


@pytest.mark.parametrize("name", list(AGENTS))
def test_without_its_saved_state_an_agent_of_the_same_seeds_acts_otherwise(name):
    """The control of the tests below: what is saved decides the actions."""
    agent = build_agent(name, MAZE, SEEDS)
    envs, obs = started(agent, MAZE, 2)
    _, obs, _ = drive(agent, envs, obs, 40)
    fresh = build_agent(name, MAZE, SEEDS)
    fresh.reset(obs)
    original, _, _ = drive(agent, envs[:1], obs, 60)
    other, _, _ = drive(fresh, envs[1:], obs, 60)
    assert not np.array_equal(original, other)


def learned_likelihood(name: str, **options):
    """Agent ``name`` on a model that learns ``A`` (Dirichlet counts of the maze's noisy likelihood) and ``B``
    (a flat prior), with the goal known (AIF learns its own): the dense engine."""
    S, U = MAZE.num_states, MAZE.num_actions
    model = learner(S, U, a=MAZE.likelihood() * 5, A=None, epsilon=1e-3)
    if name != "aif-t1":
        model = GenerativeModel.create(model.A, model.B, np.eye(S)[MAZE.goal] * 0.9 + 0.1 / S)
    return AGENTS[name](model, seeds=[RunSeeds(s).agent for s in SEEDS], **options)


VARIANTS = (
    [(name, {}) for name in AGENTS]
    + [(name, {"engine": "dense"}) for name in ACTIVE_INFERENCE]
    + [(name, {"novelty": 1.0}) for name in ACTIVE_INFERENCE]
    + [(name, {"novelty": 1.0, "engine": "dense"}) for name in ACTIVE_INFERENCE]
    + [(name, {"learned_A": True, "novelty": 1.0}) for name in ACTIVE_INFERENCE]
)


#: How an agent is cloned: saved to a file and loaded (pickle protocol 5 inside, which keeps each array's layout),
#: pickled with protocol 4 (which writes every array C-ordered), deep-copied.
CLONES = ("saved", "pickle-4", "deepcopy")


@pytest.mark.parametrize(
    ("name", "options"), VARIANTS, ids=[f"{n}-{'-'.join(map(str, o)) or 'default'}" for n, o in VARIANTS]
)
@pytest.mark.parametrize("clone", CLONES)
def test_a_saved_pickled_or_copied_agent_continues_as_the_original(name, options, clone, tmp_path):
    options = dict(options)
    if options.pop("learned_A", False):
        agent = learned_likelihood(name, **options)
        assert agent.a is not None
    else:
        agent = build_agent(name, MAZE, SEEDS, **options)
    if "engine" in options:
        assert type(agent.engine).__name__.lower().startswith(options["engine"])
    clone_of = {
        "saved": lambda agent: saved_and_loaded(agent, tmp_path),
        "pickle-4": lambda agent: round_trip(agent, 4),
        "deepcopy": copy.deepcopy,
    }[clone]

    def after_planning(agent):
        if name in ("dpefe", "si-dpefe"):
            assert agent.plans_computed.min() >= 1  # every run has planned
        return clone_of(agent)

    _, ended_before, ended_after = continues_alike(agent, MAZE, after_planning)
    assert ended_before and ended_after  # episodes ended and restarted on both sides of the clone


def test_a_pickled_dense_engine_plans_on_its_own_arrays():
    known = round_trip(build_agent("dpefe", MAZE, SEEDS, model="true", engine="dense")).engine
    assert known.B.ndim == 3  # one B for every run: the planner sees it, without a copy per run
    assert np.shares_memory(known.planner.B, known.B) and known.planner.B.strides[0] == 0
    learned = round_trip(build_agent("dpefe", MAZE, SEEDS, engine="dense")).engine
    assert learned.planner.B is learned.B and learned.planner.b_total is learned.b_total  # learning reaches it
    engine = learned_likelihood("dpefe").engine
    assert not engine.A.flags.c_contiguous  # the layout dirichlet_mean gives, which the sums below it follow
    again = round_trip(engine, 4)
    for key, value in vars(engine).items():
        if isinstance(value, np.ndarray):
            assert getattr(again, key).strides == value.strides, key


@pytest.mark.parametrize("name", ["dpefe", "dyna-q"])
def test_an_agent_on_a_gymnasium_task_continues_as_the_original(name, tmp_path):
    lake = GymTask("FrozenLake-v1")
    agent = build_agent(name, lake, SEEDS)
    _, ended_before, ended_after = continues_alike(agent, lake, lambda a: saved_and_loaded(a, tmp_path))
    assert ended_before and ended_after


def test_an_agent_loaded_in_another_process_continues_as_the_original(tmp_path):
    agent = build_agent("dpefe", MAZE, SEEDS)
    envs, obs = started(agent, MAZE, 1)
    _, obs, _ = drive(agent, envs, obs, 40)
    agent.save(tmp_path / "agent.dpefe")
    (tmp_path / "env.pickle").write_bytes(pickle.dumps((envs[0], obs)))
    code = (
        "import json, pickle, numpy as np, dpefe\n"
        f"agent = dpefe.load_agent({str(tmp_path / 'agent.dpefe')!r})\n"
        f"env, obs = pickle.loads(open({str(tmp_path / 'env.pickle')!r}, 'rb').read())\n"
        "actions = []\n"
        "for _ in range(30):\n"
        "    u = agent.act(); obs, r, te, tr, _ = env.step(u); agent.observe(u, obs, r, te, tr)\n"
        "    actions.append(u.tolist()); ended = te | tr\n"
        "    if ended.any():\n"
        "        rows = np.flatnonzero(ended); agent.end_episode(rows)\n"
        "        obs = env.reset(options={'reset_mask': ended.copy()})[0]; agent.reset(obs[rows], rows)\n"
        "print(json.dumps(actions))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    original, _, _ = drive(agent, envs, obs, 30)
    np.testing.assert_array_equal(np.array(json.loads(out)), original)


# ---------------------------------------------------------------- the file


def saved(tmp_path, name="q-learning"):
    """An agent that has stepped, and the file it was saved to: ``(agent, path)``."""
    agent = build_agent(name, MAZE, SEEDS)
    envs, obs = started(agent, MAZE, 1)
    drive(agent, envs, obs, 5)
    return agent, agent.save(tmp_path / f"{name}.dpefe")


def parts(path):
    """``(header, payload)`` of an agent file, read as the docs describe it."""
    with open(path, "rb") as f:
        assert f.readline() == b"dpefe-agent\n"
        return json.loads(f.readline()), f.read()


def write(path, header, payload):
    path.write_bytes(MAGIC + json.dumps(header).encode() + b"\n" + payload)


def refusal(path) -> str:
    """The one-line message of the ConfigError (field ``path``) that loading ``path`` raises."""
    with pytest.raises(ConfigError) as info:
        load_agent(path)
    assert info.value.field == "path"
    assert "\n" not in str(info.value)
    return info.value.problem


@pytest.mark.parametrize("name", ["si", "dyna-q"])
def test_the_file_is_a_magic_line_a_header_and_the_pickled_agent(name, tmp_path):
    agent, path = saved(tmp_path, name)
    header, payload = parts(path)
    cls = type(agent)
    assert header == {
        "format": 1,
        "dpefe": dpefe.__version__,
        "behaviour": behaviour(name),
        "agent": name,
        "class": f"{cls.__module__}.{cls.__qualname__}",
        "runs": 3,
        "payload_bytes": len(payload),
        "payload_sha256": hashlib.sha256(payload).hexdigest(),
    }
    assert_same_state(agent, pickle.loads(payload))
    assert [p.name for p in tmp_path.iterdir()] == [path.name]  # no temporary file left beside it


def test_a_file_of_another_format_version_is_refused(tmp_path):
    _, path = saved(tmp_path)
    header, payload = parts(path)
    write(path, {**header, "format": 2}, payload)
    assert refusal(path).endswith("is in agent file format 2; this dpefe reads format 1")


def test_a_file_of_another_behaviour_version_is_refused(tmp_path):
    _, path = saved(tmp_path)
    header, payload = parts(path)
    write(path, {**header, "behaviour": BEHAVIOUR - 1}, payload)
    problem = refusal(path)
    assert f"behaviour version {BEHAVIOUR - 1}" in problem and f"is version {BEHAVIOUR}" in problem


@pytest.mark.parametrize("keep", ["magic", "header", "payload", "all-but-one"])
def test_a_truncated_file_is_refused(keep, tmp_path):
    _, path = saved(tmp_path)
    data = path.read_bytes()
    header_end = data.index(b"\n", len(MAGIC)) + 1
    cut = {"magic": 5, "header": len(MAGIC) + 10, "payload": (header_end + len(data)) // 2, "all-but-one": -1}
    path.write_bytes(data[: cut[keep]])
    assert "is truncated" in refusal(path)


@pytest.mark.parametrize("change", ["flipped-byte", "appended-byte"])
def test_a_damaged_payload_is_refused(change, tmp_path):
    _, path = saved(tmp_path)
    data = bytearray(path.read_bytes())
    if change == "flipped-byte":
        data[-100] ^= 0xFF
    else:
        data += b"\0"
    path.write_bytes(bytes(data))
    assert "is damaged" in refusal(path)


def test_a_file_that_is_not_an_agent_file_is_refused(tmp_path):
    agent, path = saved(tmp_path)
    for name, data in {
        "empty": b"",
        "text": b"a line of text\n",
        "sqlite": b"SQLite format 3\x00" + bytes(100),
        "bare-pickle": pickle.dumps(agent),
        "no-header-line": MAGIC + b"x" * 70_000,
    }.items():
        (tmp_path / name).write_bytes(data)
        assert "is not a dpefe agent file (" in refusal(tmp_path / name), name
    header, payload = parts(path)
    write(tmp_path / "no-header", {"format": 1}, payload)
    assert "its header lacks dpefe, behaviour, agent, class, runs" in refusal(tmp_path / "no-header")
    (tmp_path / "list-header").write_bytes(MAGIC + b"[1, 2]\n" + payload)
    assert "its header is not a JSON object" in refusal(tmp_path / "list-header")
    other = pickle.dumps({"Q": agent.Q})
    write(path, {**header, "payload_bytes": len(other), "payload_sha256": hashlib.sha256(other).hexdigest()}, other)
    assert "holds a builtins.dict, not the dpefe._src.agents.baselines.QLearningAgent" in refusal(path)
    assert "cannot read" in refusal(tmp_path / "missing")
    assert "cannot read" in refusal(tmp_path)  # a directory


def test_an_existing_file_is_replaced_only_with_force(tmp_path):
    agent, path = saved(tmp_path)
    before = path.read_bytes()
    envs, obs = started(agent, MAZE, 1)
    drive(agent, envs, obs, 5)
    with pytest.raises(ConfigError, match="exists; give force=True to replace it") as info:
        agent.save(path)
    assert info.value.field == "path"
    assert path.read_bytes() == before
    assert agent.save(path, force=True) == path
    assert_same_state(agent, load_agent(path))
    (tmp_path / "folder").mkdir()
    with pytest.raises(ConfigError, match="is a directory; it is not replaced") as info:
        agent.save(tmp_path / "folder", force=True)
    assert info.value.field == "path"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["folder", path.name]


class Unpicklable(dpefe.RandomAgent):
    """A user's agent holding something pickle cannot write."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.hook = lambda: None


def test_an_agent_that_cannot_be_pickled_leaves_no_file(tmp_path):
    agent = Unpicklable(4, 2, seeds=[0])
    with pytest.raises(ConfigError, match="Unpicklable cannot be pickled") as info:
        agent.save(tmp_path / "agent.dpefe")
    assert info.value.field == "agent"
    assert list(tmp_path.iterdir()) == []
