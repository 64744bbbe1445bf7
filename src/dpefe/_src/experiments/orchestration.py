"""Running an experiment: every run (unit, seed) not yet finished in the store, in batches on a backend, each
run written to the store by this process as soon as its batch returns it, and each finished episode handed to the
caller's callbacks as it arrives."""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from ..errors import ConfigError, ExperimentFailed, stop_reason
from .agents import build_agent
from .backends import Backend, Batch, Progress, check_backend, default_workers, execute
from .config import Experiment, Unit
from .progress import FinishedEpisode, ProgressBar, TimeLeft, Work
from .results import EpisodeRow, RunResult
from .store import ResultsStore

__all__ = ["run_experiment", "run_experiments", "plan_batches", "Outcome", "check_units"]

#: What a callback of :func:`run_experiments` is: called with each finished episode.
Callback = Callable[[FinishedEpisode], object]


@dataclass
class Outcome:
    """What :func:`run_experiment` did: the runs it made now, by unit label, and the runs already stored."""

    made: dict[str, list[RunResult]] = field(default_factory=dict)
    already: dict[str, int] = field(default_factory=dict)


def check_units(experiment: Experiment) -> None:
    """Build every unit's agent for one seed, so that a bad option is refused before anything runs or is stored;
    once per experiment (the command line checks before it makes the store, the runner again for Python callers,
    and the second check is free)."""
    experiment.resolved("units checked", lambda: _build_each_unit(experiment))


def _build_each_unit(experiment: Experiment) -> bool:
    task = experiment.task()
    for unit in experiment.units():
        try:
            build_agent(unit.agent, task, [0], preset=experiment.preset, model=experiment.model, **unit.options)
        except ValueError as exc:
            field_name = getattr(exc, "field", None)
            if field_name is None or field_name in ("agent", "preset", "model"):
                raise
            from ..errors import ConfigError

            raise ConfigError(f"{unit.agent}.{field_name}", exc.problem) from None  # type: ignore[attr-defined]
    return True


#: The fewest seeds a parallel backend puts in one batch when it splits a unit (below this, batch steps cost
#: more in per-call overhead than a second core saves).
MIN_SPLIT = 16


def plan_batches(
    experiment: Experiment, todo: list[tuple[Unit, list[int]]], backend: Backend, workers: int
) -> list[Batch]:
    """Split each unit's seeds into batches: ``experiment.batch_size`` seeds each, or else one batch per unit
    (serial, or a unit of fewer than ``2 * MIN_SPLIT`` seeds) or one per worker (parallel backends)."""
    batches = []
    for unit, seeds in todo:
        if not seeds:
            continue
        if experiment.batch_size is not None:
            size = experiment.batch_size
        elif backend is Backend.SERIAL:
            size = len(seeds)
        else:
            size = max(MIN_SPLIT, math.ceil(len(seeds) / workers))
        batches += [Batch(experiment, unit, tuple(seeds[i : i + size])) for i in range(0, len(seeds), size)]
    return batches


def _cost(batch: Batch) -> float:
    """A rough cost of a batch, to start the longest first: its task's states times its time-out."""
    task = batch.experiment.task()
    return task.num_states * task.max_steps * batch.experiment.episodes


def schedule(batches: list[Batch]) -> list[Batch]:
    """The order batches start in: the units by cost, the costliest first, and their batches in turn (each unit's
    first batch, then each unit's second, ...), so that every agent's rows arrive from the first round on rather
    than a cheap baseline's after every costly unit's."""
    queues: dict[tuple[int, str], list[Batch]] = {}
    for b in sorted(batches, key=_cost, reverse=True):  # stable: a unit's batches keep their seed order
        queues.setdefault((id(b.experiment), b.unit.label), []).append(b)
    rounds = max((len(q) for q in queues.values()), default=0)
    return [q[i] for i in range(rounds) for q in queues.values() if i < len(q)]


def run_experiment(experiment: Experiment, store: ResultsStore, **options) -> Outcome:
    """Run every (unit, seed) of ``experiment`` not yet finished in ``store``; see :func:`run_experiments`."""
    return run_experiments([experiment], store, **options)[0]


def run_experiments(
    experiments: Sequence[Experiment],
    store: ResultsStore,
    *,
    backend: Backend | str = Backend.SERIAL,
    workers: int | None = None,
    address: str | None = None,
    progress: bool | Progress | None = None,
    callbacks: Sequence[Callback] = (),
    on_plan: Callable[[Experiment, Outcome, int], None] | None = None,
) -> list[Outcome]:
    """Run every (unit, seed) of ``experiments`` not yet finished in ``store``, all batches on one backend
    (:func:`schedule`: the costliest units first, their batches in turn), each run written to the store as its
    batch returns.

    Args:
        backend: ``"serial"``, ``"process"`` or ``"ray"`` (see :mod:`dpefe._src.experiments.backends`).
        workers: processes (or local Ray CPUs); default all cores.
        address: a Ray cluster's address.
        progress: True: the command line's progress bar on standard error, with the time left
            (:mod:`dpefe._src.experiments.progress`); a :class:`Progress`: its callbacks.
        callbacks: each called in this process with every episode as it finishes (a
            :class:`~dpefe._src.experiments.progress.FinishedEpisode`, which says when); one that raises stops
            every batch, its runs not stored marked ``stopped`` with the error, which is raised here.
        on_plan: called for each experiment before anything runs, with the outcome so far (runs already
            stored) and the number of runs to make.
    Returns:
        One outcome per experiment.
    Raises:
        ConfigError: for a bad option (before anything is stored).
        ExperimentFailed: when a batch raised (after every other batch has run and been stored).
    """
    backend, workers = check_backend(backend, workers, address)
    callbacks = _checked_following(progress, callbacks)
    for experiment in experiments:
        check_units(experiment)
    outcomes, batches = _plan(experiments, store, backend, workers or default_workers(), on_plan)
    at_once = 1 if backend is Backend.SERIAL else workers or default_workers()
    follow = _Follow(batches, at_once, progress, callbacks, experiments)
    writer = _Writer(store, {id(e): o for e, o in zip(experiments, outcomes, strict=True)}, follow)
    try:
        for b in batches:
            store.mark_running(b.experiment.label, b.unit.label, b.seeds, b.experiment.unit_config(b.unit))
        execute(
            batches,
            backend,
            on_result=writer.result,
            on_error=writer.error,
            on_progress=follow.progress,
            workers=workers,
            address=address,
        )
    except BaseException as exc:  # a Ctrl-C, a SIGTERM, a callback's error: no run is left running
        writer.stopped(batches, exc)
        raise
    finally:
        follow.close()
    if writer.failures:
        raise ExperimentFailed(f"{len(writer.failures)} batch(es) failed, first: {writer.failures[0]}")
    return outcomes


def _plan(
    experiments: Sequence[Experiment], store: ResultsStore, backend: Backend, workers: int, on_plan
) -> tuple[list[Outcome], list[Batch]]:
    """Each experiment registered (``on_plan`` told), its outcome so far, and the batches to run, scheduled."""
    outcomes, batches = [], []
    for experiment in experiments:
        outcome, todo = _register(experiment, store)
        outcomes.append(outcome)
        if on_plan is not None:
            on_plan(experiment, outcome, sum(len(s) for _, s in todo))
        batches += plan_batches(experiment, todo, backend, workers)
    return outcomes, schedule(batches)


def _checked_following(progress: object, callbacks: object) -> list[Callback]:
    if progress is not None and not isinstance(progress, (bool, Progress)):
        raise ConfigError("progress", f"expected True, False or a Progress, got {type(progress).__name__}")
    if callable(callbacks) or isinstance(callbacks, (str, bytes)) or not isinstance(callbacks, Sequence):
        raise ConfigError("callbacks", f"expected a list of callables, got {type(callbacks).__name__}")
    for callback in callbacks:
        if not callable(callback):
            raise ConfigError("callbacks", f"expected callables, got {callback!r}")
    return list(callbacks)


class _Follow:
    """What the caller follows while the batches run: each finished episode once, a run's in order (to the
    callbacks, the count of episodes and the time left), the agent-steps, and the time left (shown by the bar,
    handed to ``progress.estimate``)."""

    #: Seconds between two estimates of the time left.
    EVERY = 0.5

    def __init__(
        self,
        batches: list[Batch],
        workers: int,
        progress: bool | Progress | None,
        callbacks: list[Callback],
        experiments: Sequence[Experiment],
    ) -> None:
        self.batches, self.callbacks = batches, callbacks
        label = experiments[0].label if len(experiments) == 1 else f"{len(experiments)} experiments"
        self.index = {id(b): i for i, b in enumerate(batches)}
        self.next_episode: dict[tuple[int, int], int] = {}  # (batch index, seed) -> its next episode to hand on
        self.counts = progress if isinstance(progress, Progress) else Progress()
        self.bar = ProgressBar(label) if progress is True and batches else None
        self.time_left = TimeLeft([_work(b) for b in batches], workers=workers, start=time.perf_counter())
        self.shown = -math.inf

    def progress(self, batch: Batch, steps: int, rows: list[tuple[int, EpisodeRow]]) -> None:
        i, now = self.index[id(batch)], time.perf_counter()
        if steps == 0 and not rows:
            self.time_left.started(i, now)
        if steps:
            self.counts.steps(steps)
            self.time_left.stepped(i, steps, now)
        self._hand_on(i, rows)
        self._show(now)

    def ended(self, batch: Batch, results: list[RunResult] | None) -> None:
        """``batch`` has returned ``results`` (None: it failed): its episodes not handed on yet are, now."""
        i = self.index[id(batch)]
        if results is not None:
            self._hand_on(i, [(r.seed, row) for r in results for row in r.episodes])
        steps = None if results is None else sum(r.steps for r in results)
        now = time.perf_counter()
        self.time_left.ended(i, now, steps)
        self._show(now, force=True)

    def _hand_on(self, i: int, rows: list[tuple[int, EpisodeRow]]) -> None:
        fresh = []
        for seed, row in rows:  # a retried Ray task, or a batch's rows from its result, repeat episodes
            if row.episode == self.next_episode.get((i, seed), 0):
                self.next_episode[(i, seed)] = row.episode + 1
                fresh.append((seed, row))
        if not fresh:
            return
        self.time_left.finished(i, fresh)
        self.counts.episodes(len(fresh))
        batch = self.batches[i]
        for seed, row in fresh if self.callbacks else ():
            episode = FinishedEpisode(batch.experiment.label, batch.unit.label, batch.unit.agent, seed, row)
            for callback in self.callbacks:
                callback(episode)

    def _show(self, now: float, force: bool = False) -> None:
        if not force and now - self.shown < self.EVERY:
            return
        self.shown = now
        estimate = self.time_left.estimate(now)
        self.counts.estimate(estimate)
        if self.bar is not None:
            self.bar.show(estimate)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _work(batch: Batch) -> Work:
    task = batch.experiment.task()
    exp = batch.experiment
    return Work((exp.label, batch.unit.label), batch.unit.agent, len(batch.seeds), exp.episodes, task.max_steps,
                task.num_states)  # fmt: skip


class _Writer:
    """Writes each batch's runs to the store as the backend returns them (and marks failed batches), then tells
    ``follow``."""

    def __init__(self, store: ResultsStore, outcomes: dict[int, Outcome], follow: _Follow) -> None:
        self.store, self.outcomes, self.follow, self.failures = store, outcomes, follow, []
        self.ended: set[int] = set()  # the ids of the batches written or marked failed

    def result(self, batch: Batch, results: list[RunResult]) -> None:
        exp = batch.experiment
        self.store.write_runs(
            exp.label, batch.unit.label, results, preset=exp.preset.value, config=exp.unit_config(batch.unit)
        )
        self.outcomes[id(exp)].made.setdefault(batch.unit.label, []).extend(results)
        self.ended.add(id(batch))
        self.follow.ended(batch, results)

    def stopped(self, batches: Sequence[Batch], exc: BaseException) -> None:
        """Mark the runs of the batches not written (nor failed) ``stopped``, with why: ``interrupted`` or
        ``terminated`` for a signal, else the error's first line."""
        why = stop_reason(exc) if isinstance(exc, KeyboardInterrupt) else f"{type(exc).__name__}: {exc}"
        self.store.mark_stopped(
            ((b.experiment.label, b.unit.label, s) for b in batches if id(b) not in self.ended for s in b.seeds),
            why.splitlines()[0],
        )

    def error(self, batch: Batch, exc: BaseException) -> None:
        message = f"{type(exc).__name__}: {exc}".splitlines()[0]
        self.store.mark_failed(batch.experiment.label, batch.unit.label, batch.seeds, message)
        self.ended.add(id(batch))
        self.failures.append(f"{batch.experiment.label} {batch.unit.label} seeds {batch.seeds[0]}..: {message}")
        self.follow.ended(batch, None)


def _register(experiment: Experiment, store: ResultsStore) -> tuple[Outcome, list[tuple[Unit, list[int]]]]:
    """Register the experiment and its units in the store; the runs already finished and the seeds to run."""
    name = experiment.label
    store.register_experiment(name, experiment.task_config())
    units = experiment.units()
    for unit in units:
        store.register_agent(name, unit.label, experiment.unit_config(unit))
    outcome, todo = Outcome(), []
    for unit in units:
        done = store.finished_seeds(name, unit.label)
        seeds = [s for s in experiment.seed_list() if s not in done]
        todo.append((unit, seeds))
        outcome.already[unit.label] = experiment.seeds - len(seeds)
    return outcome, todo
