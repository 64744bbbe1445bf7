"""Running an experiment: every run (unit, seed) not yet finished in the store, in batches on a backend, each
run written to the store by this process as soon as its batch returns it."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from ..errors import ExperimentFailed, stop_reason
from .agents import build_agent
from .backends import Backend, Batch, Progress, check_backend, default_workers, execute
from .config import Experiment, Unit
from .results import RunResult
from .store import ResultsStore

__all__ = ["run_experiment", "run_experiments", "plan_batches", "Outcome", "check_units"]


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
    progress: Progress | None = None,
    on_plan: Callable[[Experiment, Outcome, int], None] | None = None,
) -> list[Outcome]:
    """Run every (unit, seed) of ``experiments`` not yet finished in ``store``, all batches on one backend
    (:func:`schedule`: the costliest units first, their batches in turn), each run written to the store as its
    batch returns.

    Args:
        backend: ``"serial"``, ``"process"`` or ``"ray"`` (see :mod:`dpefe._src.experiments.backends`).
        workers: processes (or local Ray CPUs); default all cores.
        address: a Ray cluster's address.
        progress: callbacks for agent-steps and episodes as they happen.
        on_plan: called for each experiment before anything runs, with the outcome so far (runs already
            stored) and the number of runs to make.
    Returns:
        One outcome per experiment.
    Raises:
        ConfigError: for a bad option (before anything is stored).
        ExperimentFailed: when a batch raised (after every other batch has run and been stored).
    """

    backend, workers = check_backend(backend, workers, address)
    for experiment in experiments:
        check_units(experiment)
    outcomes, batches = [], []
    for experiment in experiments:
        outcome, todo = _register(experiment, store)
        outcomes.append(outcome)
        if on_plan is not None:
            on_plan(experiment, outcome, sum(len(s) for _, s in todo))
        batches += plan_batches(experiment, todo, backend, workers or default_workers())
    batches = schedule(batches)
    writer = _Writer(store, {id(e): o for e, o in zip(experiments, outcomes, strict=True)})
    try:
        for b in batches:
            store.mark_running(b.experiment.label, b.unit.label, b.seeds, b.experiment.unit_config(b.unit))
        execute(
            batches,
            backend,
            on_result=writer.result,
            on_error=writer.error,
            progress=progress,
            workers=workers,
            address=address,
        )
    except BaseException as exc:  # a Ctrl-C, a SIGTERM, a backend that would not start: no run is left running
        writer.stopped(batches, exc)
        raise
    if writer.failures:
        raise ExperimentFailed(f"{len(writer.failures)} batch(es) failed, first: {writer.failures[0]}")
    return outcomes


class _Writer:
    """Writes each batch's runs to the store as the backend returns them (and marks failed batches)."""

    def __init__(self, store: ResultsStore, outcomes: dict[int, Outcome]) -> None:
        self.store, self.outcomes, self.failures = store, outcomes, []
        self.ended: set[int] = set()  # the ids of the batches written or marked failed

    def result(self, batch: Batch, results: list[RunResult]) -> None:
        exp = batch.experiment
        self.store.write_runs(
            exp.label, batch.unit.label, results, preset=exp.preset.value, config=exp.unit_config(batch.unit)
        )
        self.outcomes[id(exp)].made.setdefault(batch.unit.label, []).extend(results)
        self.ended.add(id(batch))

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
