"""The ``dpefe`` console script's entry point, outside the package: a Ctrl-C that lands while ``dpefe`` is still
importing ends with the same one line and exit status 130 as one that lands later (see ``dpefe._src.cli``).

Also the first code a local pool worker runs (:func:`start_worker`), for the same reason: it imports nothing
heavy, so the worker ignores a terminal's Ctrl-C before it starts importing ``dpefe``."""

from __future__ import annotations

import signal
import sys


def main() -> int:
    """Import the command line and run it; 130 if interrupted while importing.

    A Ctrl-C during the import is held until the import ends: raised inside a compiled extension's initialisation
    (numpy's), it would surface as an ``ImportError`` rather than as an interrupt.
    """
    caught: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda number, frame: caught.append(number))
    try:
        from dpefe._src.cli import main as run
    finally:
        signal.signal(signal.SIGINT, previous)
    if caught:
        print("dpefe: interrupted before anything ran", file=sys.stderr)
        return 130
    try:
        return run()
    except BrokenPipeError:  # the reader stopped early (``dpefe run ... | head``): what it read stands
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # and Python's own flush at exit is quiet
        return 141  # 128 + SIGPIPE, as a shell reports a command that a closed pipe stopped


def start_worker(initializer: str, *args: object) -> None:
    """A pool worker's initialiser: ignore SIGINT (the parent stops the workers), then import the real
    initialiser ``"module:function"`` and call it with ``args``."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    import importlib

    module, name = initializer.split(":")
    getattr(importlib.import_module(module), name)(*args)
