"""The ``dpefe`` console script's entry point, outside the package: a Ctrl-C that lands while ``dpefe`` is still
importing ends with the same one line and exit status 130 as one that lands later (see ``dpefe._src.cli``)."""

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
    return run()
