"""The time left (hand-derived values and a simulated run), the bar, and the callback examples on a real store."""

import csv
import importlib.util
import itertools
import struct
from pathlib import Path

import numpy as np
import pytest

from dpefe import EpisodeRow, Experiment, ResultsStore
from dpefe._src.experiments.progress import STREAK, Chain, Estimate, TimeLeft, Work, describe, makespan

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def _row(episode: int, steps: int) -> EpisodeRow:
    return EpisodeRow(episode, steps, -0.001 * steps, False)


def test_makespan_lays_the_batches_not_started_on_the_first_worker_free():
    # workers free at 1 and 3: the 2 s batch runs 1-3, the next 3-5, the 5 s one 3-8
    assert makespan([3.0, 1.0], [2.0, 2.0, 5.0], workers=2) == 8.0
    assert makespan([], [1.0, 2.0, 3.0], workers=1) == 6.0  # serial: one after the other
    assert makespan([4.0], [1.0, 1.0], workers=3) == 4.0  # two idle workers take the two
    assert makespan([], [], workers=2) == 0.0


SMALL = Work(("small", "a"), "a", runs=2, episodes=2, max_steps=100, states=10)


def _one_episode_each(t: TimeLeft) -> None:
    """Batch 0 started at 0 s, 200 agent-steps by 2 s (100 per second); seed 0 ended its first episode in 60
    steps, seed 1 in 80."""
    t.started(0, 0.0)
    t.stepped(0, 200, 2.0)
    t.finished(0, [(0, _row(0, 60)), (1, _row(0, 80))])


def test_a_running_batch_has_its_runs_mean_episodes_left_at_its_measured_rate():
    t = TimeLeft([SMALL], workers=1, start=0.0)
    _one_episode_each(t)
    # each run has one episode left, of 70 steps (the mean of episode 0's); the 60 steps taken since are in them:
    # 140 - 60 = 80 steps at 100 per second, 0.8 s from the report at 2 s
    e = t.estimate(2.5)
    assert e.seconds_left == pytest.approx(0.3)
    assert not e.rough and (e.episodes, e.total_episodes, e.steps, e.elapsed) == (2, 4, 200, 2.5)
    assert e.done == pytest.approx(2.5 / 2.8)


def test_an_episode_longer_than_expected_keeps_a_tenth_of_its_length():
    t = TimeLeft([SMALL], workers=1, start=0.0)
    _one_episode_each(t)
    t.stepped(0, 300, 5.0)  # 360 steps into episodes of 70 expected: 0.1 * 140 = 14 steps left, 0.1 s at 100/s
    assert t.estimate(5.0).seconds_left == pytest.approx(14 / (500 / 5.0))


def _by_every_path(chain: Chain, k: int, state: int | None) -> float:
    """The expected agent-steps of episodes ``k`` on, summed over every sequence of their outcomes (timed out or
    not) from ``state``, the last finished episode's (None: a new run)."""
    E, total = len(chain.cost), 0.0
    for outcomes in itertools.product((False, True), repeat=E - k):
        chance, steps, last = 1.0, 0.0, state
        for j, timed_out in enumerate(outcomes):
            now = min((last or 0) + 1, STREAK) if timed_out else 0
            chance *= chain.first[now] if last is None else chain.moves[last, now]
            steps += chain.cost[k + j, now]
            last = now
        total += chance * steps
    return total


def test_a_chains_episodes_ahead_are_the_expectation_over_every_path():
    rng = np.random.default_rng(3)
    S = STREAK + 1
    timed_out, start = rng.uniform(size=S), rng.uniform()
    moves = np.zeros((S, S))
    moves[:, 0] = 1 - timed_out
    moves[np.arange(S), np.minimum(np.arange(S) + 1, STREAK)] += timed_out
    chain = Chain(moves, np.eye(S)[0] * (1 - start) + np.eye(S)[1] * start, rng.uniform(1, 100, size=(6, S)))
    ahead = chain.ahead()
    assert ahead[0] == pytest.approx([_by_every_path(chain, 0, None)] * S)
    for k in range(1, 7):
        assert ahead[k] == pytest.approx([_by_every_path(chain, k, s) for s in range(S)])
    assert chain.profile().sum() == pytest.approx(ahead[0][0])


STUCK = Work(("e", "a"), "a", runs=3, episodes=6, max_steps=100, states=10)


def _two_short_one_stuck(t: TimeLeft) -> None:
    """The first three episodes of seeds 0 and 2 short (10 steps), of seed 1 timed out (100): 360 steps by 3 s."""
    t.started(0, 0.0)
    rows = [(seed, _row(e, 100 if seed == 1 else 10)) for seed in range(3) for e in range(3)]
    t.finished(0, rows)
    t.stepped(0, 360, 3.0)


def test_a_units_chain_counts_its_runs_moves_each_with_one_more_shared_as_in_the_state_before():
    t = TimeLeft([STUCK], workers=1, start=0.0)
    _two_short_one_stuck(t)
    chain = t._units[STUCK.unit].chain()
    # a third of the episodes timed out; after a short episode: 4 short of 4 (+ a third of a time-out); after
    # one, two, three time-outs in a row: 1 time-out of 1, 1 of 1, none yet (each + the state before's chance)
    timed_out = [1 / 15, (1 + 1 / 15) / 2, (1 + 8 / 15) / 2, 23 / 30]
    assert chain.moves[:, 0] == pytest.approx(1 - np.array(timed_out))
    assert [chain.moves[s, min(s + 1, STREAK)] for s in range(STREAK + 1)] == pytest.approx(timed_out)
    assert chain.first == pytest.approx([2 / 3, 1 / 3, 0, 0])  # 1 first episode of 3 timed out (+ a third)
    assert chain.cost == pytest.approx(np.array([[10.0] + [100.0] * STREAK] * 6))  # episodes 3-5: 0-2's mean


def test_a_run_stuck_at_its_time_outs_is_expected_to_go_on_at_them_a_while():
    t = TimeLeft([STUCK], workers=1, start=0.0)
    _two_short_one_stuck(t)
    chain = t._units[STUCK.unit].chain()
    stuck, short = _by_every_path(chain, 3, STREAK), _by_every_path(chain, 3, 0)  # seed 1: 3 time-outs in a row
    assert stuck > 1.5 * 120 and short < 0.5 * 120  # by each episode's mean (40), 120 steps each
    assert t.estimate(3.0).seconds_left == pytest.approx((stuck + 2 * short) / 120)  # nothing under way


def test_a_running_batch_goes_at_its_latest_rate():
    t = TimeLeft([Work(("e", "a"), "a", runs=1, episodes=2, max_steps=10**6, states=10)], workers=1, start=0.0)
    t.started(0, 0.0)
    for second in range(1, 31):  # 1000 steps a second for 20 s, then 500 (its runs ending, say)
        t.stepped(0, 1000 if second <= 20 else 500, float(second))
    t.finished(0, [(0, _row(0, 20_000))])
    # the second episode, of 20,000 steps as the first, is 5,000 steps in: 15,000 at the latest 10 s' 500/s
    assert t.estimate(30.0).seconds_left == pytest.approx(30.0)  # at the whole run's 833/s, 18 s


def test_a_unit_not_started_borrows_the_same_agents_episodes_scaled_by_the_time_out_and_its_rate():
    large = Work(("large", "a"), "a", runs=2, episodes=2, max_steps=400, states=100)
    t = TimeLeft([SMALL, large], workers=1, start=0.0)
    _one_episode_each(t)
    # large: episodes of 70 * 400 / 100 = 280 steps, 2 runs x 2 episodes = 1120 steps at a's 100/s: 11.2 s after
    # small's 0.3 s
    e = t.estimate(2.5)
    assert e.seconds_left == pytest.approx(0.3 + 11.2) and e.rough


def test_a_unit_of_an_agent_without_data_takes_the_mean_share_of_its_time_out_and_the_median_rate():
    other = Work(("small", "b"), "b", runs=1, episodes=3, max_steps=50, states=10)
    t = TimeLeft([SMALL, other], workers=1, start=0.0)
    _one_episode_each(t)
    # a's episodes take 70 % of the time-out: b's 3 episodes of 35 steps at a's 100/s, 1.05 s after 0.3 s
    assert t.estimate(2.5).seconds_left == pytest.approx(0.3 + 1.05)


def test_a_started_batch_without_a_finished_episode_is_at_least_as_far_as_its_steps():
    other = Work(("small", "b"), "b", runs=1, episodes=3, max_steps=50, states=10)
    t = TimeLeft([SMALL, other], workers=2, start=0.0)
    _one_episode_each(t)
    t.started(1, 0.0)
    t.stepped(1, 40, 2.0)  # 40 steps into its first episode, where 35 were borrowed: the first takes 40
    # b: episodes of 40, 35, 35 = 110 steps, less the 40 taken but for a tenth of the first: 74 steps at its own
    # 20/s, 3.7 s from 2 s; a ends 0.3 s from 2.5 s on the other worker
    e = t.estimate(2.5)
    assert e.seconds_left == pytest.approx(3.2) and e.rough


def test_nothing_measured_yet_is_estimating_and_an_ended_batch_counts_its_steps_once():
    t = TimeLeft([SMALL], workers=1, start=0.0)
    t.started(0, 0.0)
    t.stepped(0, 30, 0.5)  # half a second: no rate yet
    e = t.estimate(0.5)
    assert e.seconds_left is None and e.rough and e.done == 0.0
    t.finished(0, [(s, _row(k, 50)) for s in (0, 1) for k in (0, 1)])
    t.ended(0, 2.0, steps=200)
    t.stepped(0, 30, 2.1)  # a report that arrives after its batch: ignored
    e = t.estimate(2.5)
    assert (e.seconds_left, e.steps, e.episodes, e.done) == (0.0, 200, 4, 1.0)


def _simulated_run(work: list[Work], share: dict[str, float], rate: dict[str, float], workers: int, every=0.5):
    """A run in simulated time, reported to a :class:`TimeLeft` as the backends report: each batch's runs step
    together, every episode of agent ``x`` taking ``share[x]`` of its time-out, ``rate[x]`` agent-steps a second,
    batches starting in order on the first worker free, steps reported every ``every`` seconds. The estimates
    every ``every`` seconds and the time the run ended."""
    events, free = [], [0.0] * workers
    for i, w in enumerate(work):
        start = min(free)
        length = share[w.agent] * w.max_steps
        duration = w.runs * w.episodes * length / rate[w.agent]
        free[free.index(start)] = start + duration
        events.append((start, 0, i, "started", None))
        for k in range(1, int(duration / every) + 1):
            events.append((start + k * every, 1, i, "stepped", rate[w.agent] * every))
        for e in range(w.episodes):
            rows = [(s, _row(e, int(length))) for s in range(w.runs)]
            events.append((start + (e + 1) * duration / w.episodes, 2, i, "finished", rows))
        events.append((start + duration, 3, i, "ended", None))
    end = max(free)
    t = TimeLeft(work, workers=workers, start=0.0)
    estimates, clock = [], every
    for when, _, i, kind, payload in sorted(events, key=lambda e: e[:3]):
        while clock <= when:
            estimates.append(t.estimate(clock))
            clock += every
        if kind == "started":
            t.started(i, when)
        elif kind == "stepped":
            t.stepped(i, int(payload), when)
        elif kind == "finished":
            t.finished(i, payload)
        else:
            t.ended(i, when)
    return estimates, end


def test_on_a_simulated_run_the_estimate_holds_from_the_time_every_agent_has_data():
    work = [
        Work(("large", agent), agent, runs=4, episodes=5, max_steps=4000, states=900) for agent in ("slow", "fast")
    ] + [Work(("small", agent), agent, runs=4, episodes=5, max_steps=1000, states=100) for agent in ("slow", "fast")]
    share, rate = {"slow": 0.2, "fast": 1.0}, {"slow": 2000.0, "fast": 50000.0}
    # on 2 workers: large slow 0-8 s; large fast 0-1.6 s, then small slow 1.6-3.6 s, small fast 3.6-4 s. Each
    # agent has a finished episode and a rate from 1.6 s (large slow's first episode) on; the small units borrow
    # theirs (exactly: the same share of the time-out, the same rate) until they have their own
    estimates, end = _simulated_run(work, share, rate, workers=2)
    assert end == 8.0
    ours, by_episodes = [], []
    for e in estimates:
        if e.elapsed > 1.6:
            true_left = end - e.elapsed
            ours.append(abs(e.seconds_left - true_left))
            by_episodes.append(abs(e.elapsed * (e.total_episodes - e.episodes) / e.episodes - true_left))
    assert max(ours) < 0.6  # a report's half second
    assert np.mean(ours) < np.mean(by_episodes) / 5
    assert any(e.rough for e in estimates if e.elapsed > 1.6) and not estimates[-1].rough


def test_describe_says_the_time_left_and_whether_it_is_rough():
    e = Estimate(elapsed=125.0, episodes=1234, total_episodes=5000, steps=6_500_000, seconds_left=340.0, rough=True)
    assert describe(e) == "roughly 05:40 left, 1,234/5,000 ep, 6,500,000 agent-steps (52,000/s)"
    e = Estimate(elapsed=125.0, episodes=1, total_episodes=2, steps=0, seconds_left=3725.0, rough=False)
    assert describe(e).startswith("about 1:02:05 left, 1/2 ep")
    assert describe(Estimate(0.0, 0, 2, 0, None, True)).startswith("time left: estimating, 0/2 ep")


TINY = Experiment(name="tiny", agents=("random", "q-learning"), seeds=2, episodes=3, max_steps=60)


def test_progress_true_shows_the_bar_on_standard_error(tmp_path, capsys):
    from dpefe import run_experiment

    run_experiment(TINY, ResultsStore(tmp_path), backend="serial", progress=True)
    err = capsys.readouterr().err
    assert "tiny: " in err and "/12 ep" in err and "agent-steps" in err and " left" in err


def test_the_bar_names_one_experiment_or_counts_several(tmp_path, capsys):
    from dpefe._src.experiments.orchestration import run_experiments

    other = Experiment(name="other", agents=("random",), seeds=1, episodes=2, max_steps=60)
    run_experiments([TINY, other], ResultsStore(tmp_path), backend="serial", progress=True)
    err = capsys.readouterr().err  # the batches of both run mixed: the bar must not name the last one planned
    assert "2 experiments: " in err and "/14 ep" in err and "other: " not in err and "tiny: " not in err


def _example(name: str):
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _stored(store: ResultsStore):
    """``(experiment, unit, seed, episode) -> (steps, score, reached_goal)`` of every stored episode."""
    return {tuple(r[:4]): (r[4], r[5], bool(r[6])) for r in store.episodes()}


def test_the_csv_example_logs_every_stored_episode_once(tmp_path):
    path = _example("csv_logger").log_to_csv(TINY, tmp_path, backend="serial")
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    logged = {(r["experiment"], r["unit"], int(r["seed"]), int(r["episode"]) - 1):  # the store counts from 0
              (int(r["steps"]), float(r["score"]), r["reached_goal"] == "1") for r in rows}  # fmt: skip
    assert len(rows) == 12 and logged == _stored(ResultsStore(tmp_path))
    assert [p.name for p in tmp_path.iterdir() if p.name.endswith(".part")] == []  # renamed into place
    with pytest.raises(FileExistsError):
        _example("csv_logger").CSVLog(path)  # an existing log is refused, not replaced


def _tfrecords(path: Path):
    """The records of a TensorBoard event file (TFRecord: length, its CRC, the data, its CRC)."""
    data, at = path.read_bytes(), 0
    while at < len(data):
        (length,) = struct.unpack("<Q", data[at : at + 8])
        yield data[at + 12 : at + 12 + length]
        at += 12 + length + 4


def test_the_tensorboard_example_logs_every_stored_episode(tmp_path):
    pytest.importorskip("tensorboardX")
    from tensorboardX.proto.event_pb2 import Event

    _example("tensorboard_logger").log_to_tensorboard(TINY, tmp_path / "logs", backend="serial")
    scalars = {}
    for file in (tmp_path / "logs").rglob("events.out.tfevents.*"):
        experiment, unit, seed = file.parent.relative_to(tmp_path / "logs").parts
        for record in _tfrecords(file):
            event = Event.FromString(record)
            for value in event.summary.value:
                scalars[(experiment, unit, int(seed.removeprefix("seed-")), event.step, value.tag)] = value.simple_value
    stored = _stored(ResultsStore(tmp_path / "logs"))
    assert len(scalars) == 3 * len(stored) == 36
    for (experiment, unit, seed, episode), (steps, score, reached) in stored.items():
        key = (experiment, unit, seed, episode + 1)  # TensorBoard's step counts episodes from 1, the store from 0
        assert scalars[(*key, "episode/steps")] == steps
        assert scalars[(*key, "episode/score")] == pytest.approx(score, rel=1e-6)  # stored as float32
        assert scalars[(*key, "episode/reached_goal")] == float(reached)
    assert np.isfinite(list(scalars.values())).all()
