"""Following a run as it happens, in the calling process: the record a callback receives for each finished episode
(:class:`FinishedEpisode`), the time the run has left (:class:`TimeLeft`, fed with what its batches report, and
given the time by its caller) and the bar that shows it (:class:`ProgressBar`).

The time left weighs each batch still to end by its expected agent-steps and the rate its unit steps at:

- a unit's episodes are a chain (:class:`Chain`): whether a run's episode times out depends on how many of its
  last ones did in a row (the chances counted on the unit's runs), a timed-out episode costs what the unit's
  timed-out episodes cost, a short one what the unit's short episodes of that index cost (an index no short
  episode has reached taking the mean of the latest reached); so a run stuck at its time-outs is expected to go
  on at them a while, and a run that has learned to stay quick;
- a unit none of whose episodes has ended takes the episodes of the same agent on the experiment nearest in size
  (states), scaled by the ratio of the two time-outs; where no run of that agent has finished an episode, every
  episode takes the mean share of its time-out of the units that have, or else the whole time-out; a running
  batch's own agent-steps are a floor (each run is at least that far into its first episode);
- a unit's rate is its batches' agent-steps over the seconds they have run (including building the agent); a unit
  not measured yet takes the rate of the same agent on the experiment nearest in size, or else the median rate of
  the units measured;
- the batches then end on the workers in the order they start (:func:`makespan`): each running batch after its
  remaining agent-steps at its rate, each batch not started on the first worker free.

Until every unit still running or to run has its own episodes and rate, the estimate is *rough*.
"""

from __future__ import annotations

import heapq
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .results import EpisodeRow

__all__ = ["FinishedEpisode", "Work", "Estimate", "Chain", "TimeLeft", "makespan", "describe", "ProgressBar"]

#: The shortest stretch (seconds) over which a batch's rate is taken as measured.
MIN_SPAN = 1.0

#: The seconds a running batch's rate is taken over (its latest): a batch slows as its runs end.
RATE_WINDOW = 10.0

#: The share of its expected length that an episode already longer than expected is still given.
OVERRUN = 0.1

#: The latest episode indices whose short episodes an index without one takes the mean of.
RECENT = 5

#: The time-outs in a row that a run's state tells apart (:class:`Chain`): one, two, ..., this many or more.
STREAK = 3


@dataclass(frozen=True)
class FinishedEpisode:
    """One episode just finished, as each callback of :func:`~dpefe.run_experiment` receives it: in the calling
    process, each episode once, a run's episodes in order; from inside the batch on the serial backend, within a
    quarter of a second of the episode's end on the others (a batch's last may come as it returns, just after its
    runs are stored).

    Attributes:
        experiment: the experiment's label (its name in the store).
        unit: the unit's label: the agent's name, or the agent and its sweep point (``"aif-t1 e=1000"``).
        agent: the agent's name.
        seed: the run's seed.
        row: the episode as the store keeps it (``row.episode`` counts from 0 there).
    """

    experiment: str
    unit: str
    agent: str
    seed: int
    row: EpisodeRow

    @property
    def episode(self) -> int:
        """The episode's number, counted from 1 as in the report, the figures and the CSV export."""
        return self.row.episode + 1


@dataclass(frozen=True)
class Work:
    """A batch as the estimate sees it: its unit ``(experiment, unit label)``, its agent, its runs, their episodes,
    and its task's time-out (agent-steps per episode at most) and number of states."""

    unit: tuple[str, str]
    agent: str
    runs: int
    episodes: int
    max_steps: int
    states: int


@dataclass(frozen=True)
class Estimate:
    """Where a run stands: seconds since it began, episodes finished of all, agent-steps taken, and the seconds
    it has left (None: nothing measured yet); ``rough`` while some unit to run has no measures of its own."""

    elapsed: float
    episodes: int
    total_episodes: int
    steps: int
    seconds_left: float | None
    rough: bool

    @property
    def done(self) -> float:
        """The share of the run done: of its estimated time, or (no estimate yet) of its episodes."""
        if self.seconds_left is not None and self.elapsed + self.seconds_left > 0:
            return self.elapsed / (self.elapsed + self.seconds_left)
        return self.episodes / self.total_episodes if self.total_episodes else 0.0


def makespan(running: Sequence[float], pending: Sequence[float], workers: int) -> float:
    """Seconds until the last batch ends: the running batches end after their remaining seconds ``running``, and
    the batches not started (``pending``, their seconds, in the order they start) each start on the first worker
    free of ``workers``."""
    free = sorted(running) + [0.0] * max(0, workers - len(running))
    heapq.heapify(free)
    end = max(free, default=0.0)
    for seconds in pending:
        t = heapq.heappop(free) + seconds
        heapq.heappush(free, t)
        end = max(end, t)
    return end


@dataclass
class _Batch:
    started: float | None = None
    ended: bool = False
    steps: int = 0
    reported: float = 0.0  # when it last reported
    row_steps: int = 0  # the agent-steps of its finished episodes
    episodes: dict[int, int] = field(default_factory=dict)  # seed -> episodes finished
    marks: list[tuple[float, int]] = field(default_factory=list)  # (time, steps) of its reports, the latest

    def report(self, now: float, steps: int) -> None:
        if self.started is None:
            self.started, self.marks = now, [(now, 0)]
        self.steps += steps
        self.reported = now
        self.marks.append((now, self.steps))
        while len(self.marks) > 2 and self.marks[1][0] <= now - RATE_WINDOW:
            del self.marks[0]

    def rate(self) -> float | None:
        """Its agent-steps a second since it started; None until measured over :data:`MIN_SPAN` (or ended)."""
        if self.started is None or self.steps == 0:
            return None
        span = self.reported - self.started
        if span <= 0 or (span < MIN_SPAN and not self.ended):
            return None
        return self.steps / span

    def recent_rate(self) -> float | None:
        """Its agent-steps a second over about its latest :data:`RATE_WINDOW` seconds; None as :meth:`rate`."""
        if self.rate() is None or not self.marks:
            return self.rate()
        since, steps = self.marks[0]
        span = self.reported - since
        return (self.steps - steps) / span if span >= MIN_SPAN and self.steps > steps else self.rate()


@dataclass(frozen=True)
class Chain:
    """A unit's episodes as its runs go through them, each episode in a state: 0 short, ``s`` the ``s``-th time-out
    in a row (:data:`STREAK`: that many or more).

    Attributes:
        moves: ``[S, S]``, the chance of the next episode's state given the last one's (``S = STREAK + 1``).
        first: ``[S]``, the chance of the first episode's state.
        cost: ``[E, S]``, the agent-steps of episode ``e`` in each state.
    """

    moves: np.ndarray
    first: np.ndarray
    cost: np.ndarray

    @classmethod
    def flat(cls, steps: np.ndarray) -> Chain:
        """Episodes of ``steps [E]`` agent-steps each, never timed out."""
        moves, first = np.zeros((STREAK + 1, STREAK + 1)), np.eye(STREAK + 1)[0]
        moves[:, 0] = 1.0
        return cls(moves, first, np.repeat(steps[:, None], STREAK + 1, axis=1))

    def ahead(self) -> np.ndarray:
        """``[E + 1, S]``: the expected agent-steps of episodes ``k, k + 1, ...`` given episode ``k - 1``'s state
        (row 0: of a new run, the same in each; row ``E``: none left)."""
        E = len(self.cost)
        ahead = np.zeros((E + 1, len(self.first)))
        for k in range(E - 1, 0, -1):
            ahead[k] = self.moves @ (self.cost[k] + ahead[k + 1])
        ahead[0] = self.first @ (self.cost[0] + ahead[1])
        return ahead

    def profile(self) -> np.ndarray:
        """``[E]``: a new run's expected agent-steps in each episode."""
        state, out = self.first, np.empty(len(self.cost))
        for e, cost in enumerate(self.cost):
            out[e] = state @ cost
            state = state @ self.moves
        return out


class _Unit:
    """The finished episodes of one unit, counted as :class:`Chain` fits them: each run's last state, the moves
    between states, the first episodes' states, and the agent-steps of the short episodes by index and of the
    timed-out ones."""

    def __init__(self, episodes: int, max_steps: int) -> None:
        self.episodes, self.max_steps = episodes, max_steps
        self.last: dict[int, int] = {}  # seed -> the state of its last finished episode
        self.moves = np.zeros((STREAK + 1, 2))  # [state, short or timed out]: the next episodes after each state
        self.first = np.zeros(2)  # [short or timed out]: the first episodes
        self.short_sum, self.short_n = np.zeros(episodes), np.zeros(episodes)
        self.long_sum = self.long_n = 0
        self._chain: Chain | None = None

    def add(self, seed: int, row: EpisodeRow) -> None:
        timed_out = row.steps >= self.max_steps if row.truncated is None else bool(row.truncated)
        was = self.last.get(seed)
        if was is None:
            self.first[int(timed_out)] += 1
        else:
            self.moves[was, int(timed_out)] += 1
        self.last[seed] = min((was or 0) + 1, STREAK) if timed_out else 0
        if timed_out:
            self.long_sum, self.long_n = self.long_sum + row.steps, self.long_n + 1
        else:
            self.short_sum[row.episode] += row.steps
            self.short_n[row.episode] += 1
        self._chain = None

    def chain(self) -> Chain | None:
        """The chain fitted on the finished episodes, each chance of a time-out counted with one more outcome
        shared as in the state before (state 0: as in all episodes), so that a state seen little moves much as the
        one before it does; None: no episode has ended."""
        if self._chain is None and self.last:
            S = STREAK + 1
            share = self.long_n / (self.long_n + self.short_n.sum())  # of all episodes, timed out
            timed_out, before = np.empty(S), share  # the chance of a time-out after each state
            for state in range(S):
                timed_out[state] = before = (self.moves[state, 1] + before) / (self.moves[state].sum() + 1)
            chances = np.zeros((S, S))
            chances[:, 0] = 1 - timed_out
            chances[np.arange(S), np.minimum(np.arange(S) + 1, STREAK)] += timed_out
            start = (self.first[1] + share) / (self.first.sum() + 1)
            cost = np.empty((self.episodes, S))
            cost[:, 0] = _filled(self.short_sum, self.short_n, self.max_steps)
            cost[:, 1:] = self.long_sum / self.long_n if self.long_n else self.max_steps
            self._chain = Chain(chances, np.eye(S)[0] * (1 - start) + np.eye(S)[1] * start, cost)
        return self._chain


def _filled(sums: np.ndarray, counts: np.ndarray, empty: float) -> np.ndarray:
    """The means ``sums / counts`` by index, an index without a count taking the mean over the latest
    :data:`RECENT` indices with one before it (or else the first :data:`RECENT` after it, or else ``empty``)."""
    seen = np.flatnonzero(counts)
    out = np.full(len(sums), float(empty))
    for e in range(len(sums)):
        if counts[e]:
            out[e] = sums[e] / counts[e]
        elif seen.size:
            before = seen[seen < e][-RECENT:]
            near = before if before.size else seen[:RECENT]
            out[e] = sums[near].sum() / counts[near].sum()
    return out


class TimeLeft:
    """The time a run has left, from what its batches report (the module's docstring says how).

    Args:
        work: the batches, in the order they start.
        workers: how many batches run at once (more, if more are seen running).
        start: when the run began, on the clock of every ``now`` given.
    """

    def __init__(self, work: Sequence[Work], *, workers: int, start: float) -> None:
        self.work, self.workers, self.start = list(work), max(1, workers), start
        self._batches = [_Batch() for _ in self.work]
        self._units = {w.unit: _Unit(w.episodes, w.max_steps) for w in self.work}
        self._unit_work = {w.unit: w for w in self.work}  # a unit's batches differ in runs alone
        self.total_episodes = sum(w.runs * w.episodes for w in self.work)
        self.episodes = self.steps = 0

    def started(self, i: int, now: float) -> None:
        """Batch ``i`` has started."""
        b = self._batches[i]
        b.started, b.reported, b.marks = now, now, [(now, b.steps)]

    def stepped(self, i: int, steps: int, now: float) -> None:
        """Batch ``i`` has taken ``steps`` more agent-steps."""
        b = self._batches[i]
        if b.ended:
            return
        b.report(now, steps)
        self.steps += steps

    def finished(self, i: int, rows: Sequence[tuple[int, EpisodeRow]]) -> None:
        """Episodes of batch ``i`` have finished: ``(seed, row)`` each, every episode once."""
        b, unit = self._batches[i], self._units[self.work[i].unit]
        for seed, row in rows:
            b.episodes[seed] = b.episodes.get(seed, 0) + 1
            b.row_steps += row.steps
            unit.add(seed, row)
        self.episodes += len(rows)

    def ended(self, i: int, now: float, steps: int | None = None) -> None:
        """Batch ``i`` has ended (its runs returned, or it failed); ``steps``: all its agent-steps, if known."""
        b = self._batches[i]
        if b.ended:
            return
        if steps is not None:
            self.steps += steps - b.steps
            b.steps = steps
        if b.started is None:
            b.started = now
        b.reported, b.ended = now, True

    def estimate(self, now: float) -> Estimate:
        """Where the run stands at ``now``."""
        live = {w.unit for w, b in zip(self.work, self._batches, strict=True) if not b.ended}
        own = {key: unit.chain() for key, unit in self._units.items()}
        own_rates, floors = self._measures()
        chains = {key: own[key] or Chain.flat(self._borrowed_profile(key, own, floors[key])) for key in live}
        rates = {key: own_rates[key] or self._borrowed_rate(key, own_rates) for key in live}
        rough = any(own[key] is None or own_rates[key] is None for key in live)
        running, pending, known = [], [], all(rates[key] is not None for key in live)
        aheads = {key: chain.ahead() for key, chain in chains.items()} if known else {}
        for w, b in zip(self.work, self._batches, strict=True):
            if b.ended or not known:
                continue
            rate = b.recent_rate() or rates[w.unit]
            if b.started is None:
                pending.append(w.runs * float(chains[w.unit].first @ aheads[w.unit][0]) / rate)
            else:
                left = self._steps_left(w, b, chains[w.unit], aheads[w.unit])
                running.append(max(left / rate - (now - b.reported), 0.0))
        left = makespan(running, pending, max(self.workers, len(running))) if known else None
        elapsed = now - self.start
        return Estimate(elapsed, self.episodes, self.total_episodes, self.steps, left, rough or not known)

    def _measures(self) -> tuple[dict[tuple[str, str], float | None], dict[tuple[str, str], float]]:
        """Each unit's measured rate (None: not measured) and the mean agent-steps its runs have taken."""
        steps, seconds, taken, runs = (dict.fromkeys(self._units, 0.0) for _ in range(4))
        for w, b in zip(self.work, self._batches, strict=True):
            if b.started is not None:
                taken[w.unit] += b.steps
                runs[w.unit] += w.runs
            rate = b.rate()
            if rate is not None:
                steps[w.unit] += b.steps
                seconds[w.unit] += b.steps / rate
        rates = {key: steps[key] / seconds[key] if seconds[key] else None for key in self._units}
        return rates, {key: taken[key] / runs[key] if runs[key] else 0.0 for key in self._units}

    def _nearest(self, key: tuple[str, str], candidates: dict[tuple[str, str], Any]) -> tuple[Work, Any] | None:
        """The unit of the same agent as ``key``'s nearest in states with a value in ``candidates`` (not None)."""
        w, best = self._unit_work[key], None
        for other in self._unit_work.values():
            value = candidates.get(other.unit)
            if value is None or other.agent != w.agent or other.unit == key:
                continue
            distance = abs(math.log(max(other.states, 1) / max(w.states, 1)))
            if best is None or distance < best[0]:
                best = (distance, other, value)
        return None if best is None else (best[1], best[2])

    def _borrowed_profile(
        self, key: tuple[str, str], chains: dict[tuple[str, str], Chain | None], floor: float
    ) -> np.ndarray:
        """``key``'s agent-steps per episode ``[E]`` from other units (its runs' own ``floor`` for the first)."""
        w, nearest = self._unit_work[key], self._nearest(key, chains)
        if nearest is not None:
            other, chain = nearest
            profile = chain.profile()
            taken = profile[np.minimum(np.arange(w.episodes), len(profile) - 1)]
            borrowed = np.minimum(taken * (w.max_steps / other.max_steps), w.max_steps)
        else:
            shares = [float(c.profile().mean()) / self._unit_work[k].max_steps for k, c in chains.items() if c]
            borrowed = np.full(w.episodes, (np.mean(shares) if shares else 1.0) * w.max_steps)
        borrowed[0] = min(max(borrowed[0], floor), w.max_steps)
        return borrowed

    def _borrowed_rate(self, key: tuple[str, str], rates: dict[tuple[str, str], float | None]) -> float | None:
        nearest = self._nearest(key, rates)
        if nearest is not None:
            return float(nearest[1])
        measured = [r for r in rates.values() if r is not None]
        return float(np.median(measured)) if measured else None

    def _steps_left(self, w: Work, b: _Batch, chain: Chain, ahead: np.ndarray) -> float:
        """The agent-steps batch ``b`` has left: each run's expected episodes from the one under way on (``ahead``:
        :meth:`Chain.ahead`), less the steps taken in the episodes under way (each episode under way keeps at
        least :data:`OVERRUN` of its length)."""
        fresh = w.runs - len(b.episodes)
        total, current = fresh * float(chain.first @ ahead[0]), fresh * float(chain.first @ chain.cost[0])
        for seed, k in b.episodes.items():
            state = self._units[w.unit].last[seed]
            total += ahead[k][state]
            if k < w.episodes:
                current += chain.moves[state] @ chain.cost[k]
        in_progress = max(b.steps - b.row_steps, 0)
        return max(total - in_progress, total - (1 - OVERRUN) * current)


def describe(estimate: Estimate) -> str:
    """The bar's text after the time taken: the time left, episodes, agent-steps and their rate."""
    from tqdm import tqdm

    rate = estimate.steps / estimate.elapsed if estimate.elapsed > 0 else 0.0
    if estimate.seconds_left is None:
        left = "time left: estimating"
    else:
        left = f"{'roughly' if estimate.rough else 'about'} {tqdm.format_interval(estimate.seconds_left)} left"
    return (
        f"{left}, {estimate.episodes:,}/{estimate.total_episodes:,} ep, {estimate.steps:,} agent-steps ({rate:,.0f}/s)"
    )


class ProgressBar:
    """A bar on standard error (tqdm) filled by the share of the run done (:attr:`Estimate.done`), then the time
    taken and :func:`describe`'s text; it is cleared when closed."""

    def __init__(self, label: str) -> None:
        from tqdm import tqdm

        self.bar = tqdm(total=1.0, desc=label, file=sys.stderr, leave=False, dynamic_ncols=True,
                        bar_format="{desc}: {percentage:3.0f}%|{bar}| {elapsed} elapsed{postfix}")  # fmt: skip

    def show(self, estimate: Estimate) -> None:
        self.bar.n = min(estimate.done, 1.0)
        self.bar.set_postfix_str(describe(estimate), refresh=False)
        self.bar.refresh()

    def close(self) -> None:
        self.bar.close()
