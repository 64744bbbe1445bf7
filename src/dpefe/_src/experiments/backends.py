"""Where batches of runs are stepped: in this process, in a local process pool, or on a Ray cluster.

A :class:`Batch` is one unit (agent and settings) and some of its seeds, stepped together by
:func:`run_batch_of`. Every backend returns each batch's :class:`RunResult` s to the caller, which alone writes
the store: workers never touch a file. A run's rows depend only on its seed, so every backend gives the same rows.

Workers are spawned (not forked: the compiled kernels' thread pool is not fork-safe) and run their kernels on one
thread each, the pool's processes taking the cores instead. While a batch runs, its start, its agent-steps (about
every half second) and the rows of its finished episodes flow back to the caller, through a queue from the pool's
workers or Ray's.
"""

from __future__ import annotations

import contextlib
import os
import queue as queue_module
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

from ..checks import Choice
from ..errors import ConfigError
from ..seeds import RunSeeds
from .config import Experiment, Unit
from .results import EpisodeRow, RunResult

if TYPE_CHECKING:
    from .progress import Estimate

__all__ = ["Backend", "Batch", "Progress", "Report", "OnProgress", "run_batch_of", "execute", "default_workers"]


class Backend(Choice):
    """Where batches run (``dpefe run --backend``)."""

    SERIAL = "serial"
    PROCESS = "process"
    RAY = "ray"


@dataclass(frozen=True)
class Batch:
    """The seeds of one unit of an experiment, stepped together."""

    experiment: Experiment
    unit: Unit
    seeds: tuple[int, ...]


@dataclass
class Progress:
    """Callbacks for a run's progress, in the calling process: agent-steps taken and episodes finished (each called
    with a count), and the time left (an :class:`~dpefe._src.experiments.progress.Estimate`, about every half
    second and as each batch ends)."""

    steps: Callable[[int], None] = lambda n: None
    episodes: Callable[[int], None] = lambda n: None
    estimate: Callable[[Estimate], None] = lambda estimate: None


#: What a batch reports as it runs: ``(agent-steps, rows)``, the agent-steps taken since its last report and the
#: rows of the episodes just finished as ``(seed, row)`` pairs; ``(0, [])`` once, as it starts.
Report = Callable[[int, list[tuple[int, EpisodeRow]]], None]

#: A batch's report as the caller receives it: ``(batch, agent-steps, rows)``.
OnProgress = Callable[[Batch, int, list[tuple[int, EpisodeRow]]], None]


def default_workers() -> int:
    """The cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def run_batch_of(batch: Batch, report: Report | None = None) -> list[RunResult]:
    """Step the runs of ``batch`` through their episodes, telling ``report`` as they go; their results in the order
    of ``batch.seeds``."""
    from .agents import build_agent
    from .runner import run_batch

    report = report or (lambda steps, rows: None)
    report(0, [])
    exp, unit = batch.experiment, batch.unit
    task = exp.task()
    env = task.make_vector_env(len(batch.seeds))
    agent = build_agent(unit.agent, task, list(batch.seeds), preset=exp.preset, model=exp.model, **unit.options)
    try:
        return run_batch(
            env,
            agent,
            seeds=batch.seeds,
            env_seeds=[RunSeeds(s).env_int for s in batch.seeds],
            episodes=exp.episodes,
            tell_goals=exp.told(unit.agent),
            keep_preferences=exp.keep_preferences,
            on_steps=lambda steps: report(steps, []),
            on_rows=lambda rows: report(0, rows),
        )
    finally:
        env.close()


OnResult = Callable[[Batch, list[RunResult]], None]
OnError = Callable[[Batch, BaseException], None]


class _ReportFailed(BaseException):
    """The caller's ``on_progress`` raised ``error`` inside a serial batch: the caller's error, not the batch's."""

    def __init__(self, error: Exception) -> None:
        super().__init__(error)
        self.error = error


def _guarded(on_progress: OnProgress, batch: Batch) -> Report:
    def report(steps: int, rows: list[tuple[int, EpisodeRow]]) -> None:
        try:
            on_progress(batch, steps, rows)
        except Exception as exc:
            raise _ReportFailed(exc) from exc

    return report


def check_backend(
    backend: Backend | str, workers: int | None = None, address: str | None = None
) -> tuple[Backend, int | None]:
    """The backend and the number of workers, checked; a Ray address must answer (within 5 s).

    Raises:
        ConfigError: naming ``backend``, ``workers`` or ``address``.
    """
    backend, workers = _checked_options(backend, workers, address)
    if address is not None:
        _check_reachable(address)
    return backend, workers


def _checked_options(backend: Backend | str, workers: int | None, address: str | None) -> tuple[Backend, int | None]:
    from .. import checks

    backend = checks.choice("backend", backend, Backend)
    if workers is not None:
        workers = checks.whole_number("workers", workers, low=1, high=4096)
    if address is not None and backend is not Backend.RAY:
        raise ConfigError("address", "is an option of the ray backend (--backend ray)")
    return backend, workers


def execute(
    batches: Sequence[Batch],
    backend: Backend | str,
    *,
    on_result: OnResult,
    on_error: OnError,
    on_progress: OnProgress | None = None,
    workers: int | None = None,
    address: str | None = None,
) -> None:
    """Run every batch on ``backend``, calling ``on_result`` (or ``on_error``) in this process as each ends, and
    ``on_progress`` with each batch's reports (:data:`Report`) as they arrive: at once on the serial backend,
    within a quarter of a second on the others. An error of ``on_progress`` stops every batch and is raised.

    Args:
        workers: processes of the ``process`` backend, or CPUs of a local Ray instance (default: all cores).
        address: the Ray cluster to join (``ray`` backend; default: start a local instance).
    """
    backend, workers = _checked_options(backend, workers, address)  # the address is tried by check_backend
    on_progress = on_progress or (lambda batch, steps, rows: None)
    if backend is Backend.SERIAL or not batches:
        for batch in batches:
            try:
                results = run_batch_of(batch, _guarded(on_progress, batch))
            except (KeyboardInterrupt, SystemExit):
                raise
            except _ReportFailed as failed:
                raise failed.error from None
            except Exception as exc:  # recorded in the store and reported by the caller
                on_error(batch, exc)
            else:
                on_result(batch, results)
    elif backend is Backend.PROCESS:
        _execute_in_pool(batches, on_result, on_error, on_progress, workers or default_workers())
    else:
        _execute_on_ray(batches, on_result, on_error, on_progress, workers, address)


# ---------------------------------------------------------------------------- process pool

_worker_queue = None


def _init_worker(queue, parent: int) -> None:  # a multiprocessing queue
    """A worker (called by ``dpefe_worker.start_worker``, which has already left Ctrl-C to the parent): its progress
    queue, one numba thread, and an exit as soon as the parent ``parent`` (a pid) is gone, e.g. killed with
    SIGKILL, rather than stepping its batch on for hours with nobody to take the result."""
    global _worker_queue
    _worker_queue = queue
    threading.Thread(target=_exit_with_parent, args=(parent,), name="dpefe-parent-watch", daemon=True).start()
    from ..threads import one_thread_per_process

    one_thread_per_process()


def _exit_with_parent(parent: int, every: float = 0.5) -> None:
    while os.getppid() == parent:
        time.sleep(every)
    os._exit(1)


def _queued(queue, index: int) -> Report:
    """A report that puts ``(index, steps, rows)`` on ``queue`` (the batch's index in the caller's list)."""
    return lambda steps, rows: queue.put((index, steps, rows))


def _pool_work(index: int, batch: Batch) -> list[RunResult]:
    return run_batch_of(batch, _queued(_worker_queue, index))


def _drain(queue, batches: Sequence[Batch], on_progress: OnProgress, get: Callable) -> None:
    while True:
        try:
            items = get(queue)
        except queue_module.Empty:
            return
        for index, steps, rows in items:
            on_progress(batches[index], steps, rows)


def _execute_in_pool(batches, on_result, on_error, on_progress, workers) -> None:
    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    from dpefe_worker import start_worker

    context = multiprocessing.get_context("spawn")
    queue = context.Queue()
    pool = ProcessPoolExecutor(
        max_workers=min(workers, len(batches)),
        mp_context=context,
        initializer=start_worker,  # ignores a terminal's Ctrl-C before the worker imports this package
        initargs=(f"{__name__}:_init_worker", queue, os.getpid()),
    )
    pending: dict = {}
    try:
        with _interrupt_deferred():  # a worker half spawned when the parent exits would print a traceback
            pending = {pool.submit(_pool_work, i, b): b for i, b in enumerate(batches)}
        while pending:
            done, _ = wait(pending, timeout=0.25, return_when=FIRST_COMPLETED)
            _drain(queue, batches, on_progress, lambda q: [q.get_nowait()])
            for future in done:
                batch = pending.pop(future)
                try:
                    results = future.result()
                except Exception as exc:
                    on_error(batch, exc)
                else:
                    on_result(batch, results)
        _drain(queue, batches, on_progress, lambda q: [q.get_nowait()])
    finally:
        manager = getattr(pool, "_executor_manager_thread", None)
        if pending:  # interrupted or failed: stop the workers now, not after their batches
            _stop_workers(pool)
        pool.shutdown(wait=not pending, cancel_futures=True)
        if pending:
            _forget_manager(manager)
        queue.close()


def _forget_manager(manager: threading.Thread | None) -> None:
    """After an interrupted pool's shutdown: let its manager thread end (its workers are gone) and take it off the
    list the stdlib wakes at interpreter exit, whose pipe may be closed by then (an ``OSError: Bad file
    descriptor`` traceback printed after the command's one line, cpython#83279)."""
    if manager is None:
        return
    from concurrent.futures import process

    manager.join(timeout=5)
    process._threads_wakeups.pop(manager, None)


@contextlib.contextmanager
def _interrupt_deferred() -> Iterator[None]:
    """Hold a Ctrl-C (SIGINT), or a SIGTERM that a Python handler would raise on, that arrives inside the block
    until its end, then raise it (in the main thread; elsewhere a no-op).

    The signals are caught and recorded, not blocked or ignored: numpy's BLAS threads do not block them, so a
    signal ignored here for the children's sake would be delivered to one of those threads and lost.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []
    held = [s for s in (signal.SIGINT, signal.SIGTERM) if callable(signal.getsignal(s))]
    previous = {s: signal.signal(s, lambda number, frame: caught.append(number)) for s in held}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
    if caught:
        previous[caught[0]](caught[0], None)
        raise KeyboardInterrupt  # the previous handler returned (it did not raise)


def _stop_workers(pool) -> None:  # a ProcessPoolExecutor
    """Terminate the pool's processes and wait for them, so that none is left running, or starting against the
    parent's vanished queue, once the parent exits (``terminate_workers`` from Python 3.14 on)."""
    stop = getattr(pool, "terminate_workers", None)
    if stop is not None:
        stop()
        return
    processes = list((getattr(pool, "_processes", None) or {}).values())
    for process in processes:
        process.terminate()
    for process in processes:
        process.join(timeout=10)


# ---------------------------------------------------------------------------- ray


def _ray_work(index: int, batch: Batch, queue) -> list[RunResult]:  # a ray.util.queue.Queue
    from ..threads import one_thread_per_process

    one_thread_per_process()
    return run_batch_of(batch, _queued(queue, index))


def _execute_on_ray(batches, on_result, on_error, on_progress, workers, address) -> None:
    try:
        import ray
        from ray.util.queue import Queue
    except ImportError:
        raise ConfigError("backend", "the ray backend needs Ray: pip install 'dpefe[ray]'") from None
    started_here = not ray.is_initialized()
    try:
        if started_here:
            _start_ray(ray, address, workers)
        queue = Queue()
        task = ray.remote(num_cpus=1, max_retries=3)(_ray_work)  # a worker that dies is retried
        pending = {task.remote(i, b, queue): b for i, b in enumerate(batches)}
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1, timeout=0.25)
            _drain(queue, batches, on_progress, lambda q: q.get_nowait_batch(q.qsize()) or _empty())
            for ref in done:
                batch = pending.pop(ref)
                try:
                    results = ray.get(ref)
                except Exception as exc:
                    on_error(batch, getattr(exc, "cause", None) or exc)
                else:
                    on_result(batch, results)
        _drain(queue, batches, on_progress, lambda q: q.get_nowait_batch(q.qsize()) or _empty())
        queue.shutdown()
    except BaseException:
        if started_here:  # no Ray process outlives a stopped command, and none of their farewells is printed
            family = _descendants(os.getpid())
            with _stderr_silenced():
                ray.shutdown()
            _end_stragglers(family)
        raise
    if started_here:
        ray.shutdown()


def _start_ray(ray, address: str | None, workers: int | None) -> None:  # the ray module
    """``ray.init``, holding a Ctrl-C or SIGTERM that arrives meanwhile until the start has ended, and keeping the
    command's own SIGTERM handler.

    Stopped half-way, ``ray.init`` leaves agents behind that outlive the command. It replaces the command's SIGTERM
    handler with one that exits with status 15, and the driver's core worker adds a native one that prints a C++
    stack and may abort: either skips the command's one line and 143. Both are switched off for this driver only
    (Ray's workers keep their native handler); where a Ray version lacks the switches, its own handling stands.
    """
    options: dict = {"include_dashboard": False, "log_to_driver": False, "configure_logging": False}
    if address is None:
        options["num_cpus"] = workers or default_workers()
    private = getattr(ray, "_private", None)
    switches = [  # (module, attribute, value while ray.init runs)
        (module, name, value)
        for module, name, value in (
            (getattr(private, "utils", None), "set_sigterm_handler", lambda handler: None),
            (getattr(private, "ray_constants", None), "RAY_DISABLE_FAILURE_SIGNAL_HANDLER", True),
        )
        if hasattr(module, name)
    ]
    saved = [getattr(module, name) for module, name, _ in switches]
    try:
        with _interrupt_deferred():
            for module, name, value in switches:
                setattr(module, name, value)
            try:
                ray.init(address=address, **options)
            finally:
                for (module, name, _), value in zip(switches, saved, strict=True):
                    setattr(module, name, value)
    except (ConnectionError, ValueError, RuntimeError) as exc:  # no cluster there, or no client package
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ConfigError("address", f"cannot join the Ray cluster at {address!r}: {first}") from None


def _check_reachable(address: str, seconds: float = 5.0) -> None:
    """Refuse a ``HOST:PORT`` (or ``ray://HOST:PORT``) address where nothing answers within ``seconds``: Ray
    retries such an address for minutes, printing a warning every few seconds. ``auto`` and other forms are left to
    Ray."""
    import socket
    from urllib.parse import urlsplit

    try:
        parts = urlsplit(address if "://" in address else f"ray://{address}")
        host, port = parts.hostname, parts.port
    except ValueError:
        raise ConfigError("address", f"expected HOST:PORT with a port number, got {address!r}") from None
    if not host or port is None:
        return
    try:
        socket.create_connection((host, port), timeout=seconds).close()
    except OSError as exc:
        why = exc.strerror or type(exc).__name__
        raise ConfigError("address", f"cannot reach the Ray cluster at {address!r}: {why}") from None


def _descendants(pid: int) -> set[int]:
    """The processes descended from ``pid``, read from ``/proc`` (empty where there is none)."""
    parents: dict[int, int] = {}
    with contextlib.suppress(OSError):
        for entry in os.listdir("/proc"):
            if entry.isdigit():
                with contextlib.suppress(OSError, IndexError, ValueError):
                    with open(f"/proc/{entry}/stat") as f:
                        parents[int(entry)] = int(f.read().rsplit(")", 1)[1].split()[1])
    found, frontier = set(), {pid}
    while frontier:
        frontier = {p for p, parent in parents.items() if parent in frontier} - found
        found |= frontier
    return found


def _end_stragglers(pids: set[int], seconds: float = 3.0) -> None:
    """SIGKILL the processes of ``pids`` still alive ``seconds`` after a stopped Ray's shutdown: a worker whose
    raylet was killed by the same signal (a job scheduler signals every process of the job) is left orphaned."""
    deadline = time.monotonic() + seconds
    alive = set(pids)
    while alive and time.monotonic() < deadline:
        alive = {p for p in alive if _alive(p)}
        time.sleep(0.05)
    for p in alive:
        with contextlib.suppress(OSError):
            os.kill(p, signal.SIGKILL)


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):
        return False


@contextlib.contextmanager
def _stderr_silenced() -> Iterator[None]:
    """Send file descriptor 2 to the null device within the block: the C++ logs and thread tracebacks that Ray's
    processes write there while they are torn down after a stop."""
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 2)
        yield
    finally:
        sys.stderr.flush()
        os.dup2(saved, 2)
        os.close(saved)


def _empty():
    raise queue_module.Empty
