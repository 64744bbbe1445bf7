"""The ``dpefe`` console script's entry point, outside the package: a Ctrl-C that lands while ``dpefe`` is still
importing ends with the same one line and exit status 130 as one that lands later (see ``dpefe._src.cli``)."""

from __future__ import annotations

import sys


def main() -> int:
    """Import the command line and run it; 130 if interrupted while importing."""
    try:
        from dpefe._src.cli import main as run
    except KeyboardInterrupt:
        print("dpefe: interrupted before anything ran", file=sys.stderr)
        return 130
    return run()
