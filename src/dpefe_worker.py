"""The first code a local pool worker runs, outside the package for the reason the console script is: it imports
nothing heavy, so the worker ignores a terminal's Ctrl-C before it starts importing ``dpefe``."""

from __future__ import annotations

import signal


def start_worker(initializer: str, *args: object) -> None:
    """A pool worker's initialiser: ignore SIGINT (the parent stops the workers), then import the real
    initialiser ``"module:function"`` and call it with ``args``."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    import importlib

    module, name = initializer.split(":")
    getattr(importlib.import_module(module), name)(*args)
