"""Errors raised for bad input.

Every user mistake (a bad array, an unknown maze, a bad configuration field) raises a subclass of
:class:`InputError`, itself a :class:`ValueError`, whose message names the field and what was expected.
"""

from __future__ import annotations

import threading

__all__ = ["InputError", "ModelError", "ConfigError", "IntractableError", "ExperimentFailed", "Terminated"]


class InputError(ValueError):
    """Bad input: ``field`` names what was wrong, ``problem`` says what was expected."""

    def __init__(self, field: str, problem: str) -> None:
        self.field = field
        self.problem = problem
        super().__init__(f"{field}: {problem}")


class ModelError(InputError):
    """An array of a generative model (A, B, C, D, E, a, b) has the wrong shape or is not a distribution."""


class ConfigError(InputError):
    """A configuration value (agent, environment, experiment, command line) is out of range or unknown."""


class IntractableError(InputError):
    """A planning problem is too large to compute in the memory available (and ``force`` was not given)."""


class ExperimentFailed(RuntimeError):
    """Some batches of an experiment raised; their runs are marked ``failed`` in the store, the others are kept."""


class Terminated(KeyboardInterrupt):
    """The command was asked to stop by SIGTERM (``kill``, a job scheduler): it unwinds as a Ctrl-C does, stopping
    its workers, and exits with status 143."""


_sigterm_received = threading.Event()


def raise_terminated(number: int, frame: object) -> None:
    """A SIGTERM handler: raise :class:`Terminated`, so that the command unwinds (stopping its workers, marking its
    runs stopped) as on a Ctrl-C."""
    _sigterm_received.set()
    raise Terminated


#: A stop whose exception Python dropped: raised inside a callback from C (numba's compiler calls Python back while
#: it compiles), it was printed as unraisable and the command went on. :func:`raise_pending_stop` raises it again.
_dropped_stops: list[KeyboardInterrupt] = []


def keep_dropped_stop(unraisable: object) -> bool:
    """For ``sys.unraisablehook``: keep a dropped Ctrl-C or SIGTERM (to be raised at the next safe point) and say
    so; anything else is not ours to keep."""
    exc = getattr(unraisable, "exc_value", None)
    if isinstance(exc, KeyboardInterrupt):
        _dropped_stops.append(exc)
        return True
    return False


def raise_pending_stop() -> None:
    """Raise a stop that a signal asked for but Python dropped (:func:`keep_dropped_stop`); called where the runner
    may stop, between its steps."""
    if _dropped_stops:
        stop = _dropped_stops[0]
        _dropped_stops.clear()  # one stop, however many signals were dropped
        raise stop


def forget_dropped_stops() -> None:
    """Forget the stops kept by :func:`keep_dropped_stop` (the command has stopped, or ended)."""
    _dropped_stops.clear()


def stop_reason(exc: BaseException) -> str:
    """``"terminated"`` (SIGTERM) or ``"interrupted"`` (Ctrl-C) for a ``KeyboardInterrupt``. Ray turns a
    :class:`Terminated` that lands in one of its waits into a plain ``KeyboardInterrupt``; the handler's record
    keeps what it was."""
    return "terminated" if isinstance(exc, Terminated) or _sigterm_received.is_set() else "interrupted"
