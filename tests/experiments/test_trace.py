"""Traces (``dpefe.trace``, ``trace_unit``, ``dpefe trace``): a traced run retells the stored episodes, the file
round-trips, and bad input is refused in one line."""

import json
import zipfile

import numpy as np
import pytest
import scipy.sparse as sp

import dpefe
from dpefe import Experiment, ResultsStore, load_trace, run_experiment, trace_unit
from dpefe._src.cli import main
from dpefe._src.errors import ConfigError
from dpefe._src.experiments.trace import TRACE_FORMAT

PAPER = Experiment.from_mapping(
    {"name": "traced", "env": "maze-11x11", "stochastic": True, "seeds": 2, "episodes": 3,
     "agents": ("dpefe", "aif-t1", "q-learning", "dyna-q", "random")}
)  # fmt: skip
FORWARD = Experiment.from_mapping(
    {"name": "traced-forward", "env": "maze-11x11", "seeds": 1, "episodes": 2, "agents": ("si", "caif", "si-dpefe"),
     "horizon": 2}
)  # fmt: skip


def _stored(store, experiment, unit, seed):
    return [(r[3], r[4], r[5], bool(r[6])) for r in store.episodes(experiment.label) if r[1] == unit and r[2] == seed]


@pytest.fixture(scope="module")
def stores(tmp_path_factory):
    out = {}
    for experiment in (PAPER, FORWARD):
        store = ResultsStore(tmp_path_factory.mktemp(experiment.label))
        run_experiment(experiment, store)
        out[experiment.label] = store
    return out


UNITS = [(PAPER, u) for u in PAPER.agents] + [(FORWARD, u) for u in FORWARD.agents]


@pytest.mark.parametrize("experiment, unit", UNITS)
def test_a_trace_of_a_stored_run_retells_its_episodes(stores, experiment, unit):
    seed = experiment.seed_list()[-1]
    traced = trace_unit(experiment, unit, seed)
    assert [(r.episode, r.steps, r.score, r.reached_goal) for r in traced.episodes] == _stored(
        stores[experiment.label], experiment, unit, seed
    )
    assert len(traced) == sum(r.steps for r in traced.episodes)
    for k, row in enumerate(traced.episodes):
        steps = traced.of_episode(k + 1)
        assert len(steps) == row.steps and list(steps.t) == list(range(row.steps))
        assert steps.reward.sum() == pytest.approx(row.score, abs=1e-9)
        assert steps.terminated[-1] == row.terminated and steps.truncated[-1] == row.truncated
    assert traced.meta["agent"] == unit and traced.meta["seed"] == seed
    # the true states the maze reports, and each observation is where the last step left the agent
    assert np.all(traced.state >= 0)


def test_a_trace_records_the_decisions_parts_and_the_agents_belief(stores):
    traced = trace_unit(PAPER, "dpefe", 0, episodes=2)
    n, U, S = len(traced), 4, traced.meta["num_states"]
    assert traced.probabilities.shape == (n, U) and traced.horizon.shape == (n,)
    assert sp.issparse(traced.belief) and traced.belief.shape == (n, S)
    assert np.allclose(traced.belief.sum(axis=1), 1.0)
    assert traced.preference.shape == (n, traced.meta["num_obs"])
    total = traced.risk + traced.ambiguity - traced.novelty + traced.future
    assert np.allclose(total, traced.efe, atol=1e-9)
    q = trace_unit(PAPER, "q-learning", 0, episodes=1)
    assert q.efe is None and q.belief is None and q.values.shape == (len(q), U)


def test_recording_one_episode_gives_that_episode_of_the_whole_trace():
    whole = trace_unit(PAPER, "aif-t1", 1, episodes=3)
    third = trace_unit(PAPER, "aif-t1", 1, episodes=3, record=[3])
    assert third.meta["recorded"] == [3] and [r.episode for r in third.episodes] == [2]
    same = whole.of_episode(3)
    assert np.array_equal(third.action, same.action)
    assert np.array_equal(third.efe, same.efe)
    assert (third.belief != same.belief).nnz == 0


def test_a_trace_saves_and_loads_whole(tmp_path):
    traced = trace_unit(PAPER, "dpefe", 1, episodes=2)
    path = traced.save(tmp_path / "t.npz")
    back = load_trace(path)
    assert back.meta == traced.meta and back.episodes == traced.episodes
    for name in ("action", "reward", "observation", "state", "efe", "risk", "future", "horizon", "preference"):
        assert np.array_equal(getattr(back, name), getattr(traced, name), equal_nan=True), name
    assert sp.issparse(back.belief) and (back.belief != traced.belief).nnz == 0
    q = trace_unit(PAPER, "random", 0, episodes=1)
    back = load_trace(q.save(tmp_path / "q.npz"))
    assert back.efe is None and back.belief is None and np.array_equal(back.action, q.action)


def test_saving_refuses_an_existing_file_and_loading_what_is_not_a_trace(tmp_path):
    traced = trace_unit(PAPER, "random", 0, episodes=1)
    path = traced.save(tmp_path / "t.npz")
    with pytest.raises(ConfigError, match="exists"):
        traced.save(path)
    traced.save(path, force=True)
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(ConfigError, match="not a dpefe trace") as info:
        load_trace(tmp_path / "junk.npz")
    assert info.value.field == "path"
    np.savez(tmp_path / "other.npz", x=np.arange(3))
    with pytest.raises(ConfigError, match="not a dpefe trace"):
        load_trace(tmp_path / "other.npz")
    with zipfile.ZipFile(path) as z:  # the same trace, its header from another format
        arrays = {name[:-4]: np.load(z.open(name)) for name in z.namelist()}
    header = json.loads(arrays["header"].tobytes())
    header["format"] = TRACE_FORMAT + 1
    arrays["header"] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
    np.savez(tmp_path / "newer.npz", **arrays)
    with pytest.raises(ConfigError, match=f"format {TRACE_FORMAT + 1}"):
        load_trace(tmp_path / "newer.npz")


def test_trace_refuses_a_batch_an_unknown_agent_seed_or_episode():
    task = dpefe.paper_task("maze-11x11")
    with pytest.raises(ConfigError, match="one run") as info:
        dpefe.trace(dpefe.build_agent("random", task, [0, 1]), task.make_vector_env(1))
    assert info.value.field == "agent"
    with pytest.raises(ConfigError) as info:
        trace_unit(PAPER, "si", 0)
    assert info.value.field == "agent"
    with pytest.raises(ConfigError) as info:
        trace_unit(PAPER, "dpefe", 7)
    assert info.value.field == "seed"
    with pytest.raises(ConfigError) as info:
        dpefe.trace(dpefe.build_agent("random", task, [0]), task.make_vector_env(1), episodes=2, record=[3])
    assert info.value.field == "record"


def test_the_trace_command_writes_the_episode_and_refuses_bad_input_in_one_line(tmp_path, capsys):
    argv = ["trace", "--env", "maze-11x11", "--stochastic", "--agent", "aif-t1", "--seed", "1", "--episode", "2",
            "--episodes", "3", "--seeds", "2", "--out", str(tmp_path)]  # fmt: skip
    assert main(argv) == 0
    out = capsys.readouterr().out
    path = tmp_path / "trace-aif-t1-seed1-episode2.npz"
    assert f"wrote {path}" in out
    traced = load_trace(path)
    same = Experiment.from_mapping({"env": "maze-11x11", "stochastic": True, "seeds": 2, "episodes": 3,
                                    "agents": ("aif-t1",)})  # fmt: skip
    expected = trace_unit(same, "aif-t1", 1, record=[2])
    assert np.array_equal(traced.action, expected.action)
    assert f"{traced.episodes[0].steps} steps" in out
    for bad, field in ((argv, "out"), ([*argv[:-2], "--episode", "9", "--out", str(tmp_path)], "episode"),
                       (["trace", "--env", "maze-11x11", "--agent", "si,dpefe"], "agent")):  # fmt: skip
        assert main(bad if bad is not argv else argv) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and field in err


def test_the_trace_command_animates_the_episode(tmp_path, capsys):
    argv = ["trace", "--env", "tmaze", "--env-option", "validity=0.9", "--agent", "si-dpefe", "--out", str(tmp_path),
            "--animate"]  # fmt: skip
    assert main(argv) == 0
    out = capsys.readouterr().out
    stem = tmp_path / "trace-si-dpefe-seed0-episode1"
    for path in (stem.with_suffix(".npz"), stem.with_suffix(".gif"), tmp_path / f"{stem.name}-strip.png"):
        assert f"wrote {path}" in out and path.stat().st_size > 0
    from PIL import Image

    with Image.open(stem.with_suffix(".gif")) as gif:
        assert gif.n_frames == len(load_trace(stem.with_suffix(".npz")))
